#include "core/ImageFile.h"

#include <dlfcn.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <mutex>

#include "core/AtomicFile.h"

#ifndef GOUACHE_OIIO_MODULE_BUILD_PATH
#define GOUACHE_OIIO_MODULE_BUILD_PATH ""
#endif
#ifndef GOUACHE_OIIO_MODULE_INSTALL_PATH
#define GOUACHE_OIIO_MODULE_INSTALL_PATH ""
#endif

namespace gouache::imagefile {

namespace fs = std::filesystem;

const char* pixelTypeName(PixelType t) {
    switch (t) {
        case PixelType::UInt8: return "uint8";
        case PixelType::Int8: return "int8";
        case PixelType::UInt16: return "uint16";
        case PixelType::Int16: return "int16";
        case PixelType::UInt32: return "uint32";
        case PixelType::Int32: return "int32";
        case PixelType::Half: return "half";
        case PixelType::Float: return "float";
        case PixelType::Double: return "double";
        case PixelType::Unknown: break;
    }
    return "unknown";
}

bool isSmallInteger(PixelType t) {
    return t == PixelType::UInt8 || t == PixelType::Int8 || t == PixelType::UInt16 || t == PixelType::Int16;
}

namespace {

std::string lowerExtension(const std::string& path) {
    std::string ext = fs::path(path).extension().string();
    for (char& c : ext) c = char(std::tolower(static_cast<unsigned char>(c)));
    return ext;
}

struct Module {
    std::once_flag once;
    std::atomic<ImageCodec*> codec{nullptr};
    std::string error;
};

Module& module() {
    static Module m;
    return m;
}

std::vector<std::string> moduleCandidates() {
    std::vector<std::string> c;
    // An explicit path is the only one tried (a packager's override, and how tests hide the module).
    if (const char* env = std::getenv("GOUACHE_OIIO_MODULE"); env && *env) return {env};
    std::error_code ec;
    const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
    if (!ec) {
        c.push_back((exe.parent_path() / "libgouache_oiio.so").string());
        c.push_back((exe.parent_path().parent_path() / "lib" / "gouache" / "libgouache_oiio.so").string());
    }
    if (*GOUACHE_OIIO_MODULE_BUILD_PATH) c.push_back(GOUACHE_OIIO_MODULE_BUILD_PATH);
    if (*GOUACHE_OIIO_MODULE_INSTALL_PATH) c.push_back(GOUACHE_OIIO_MODULE_INSTALL_PATH);
    return c;
}

void loadModule(Module& m) {
    std::string tried;
    for (const std::string& path : moduleCandidates()) {
        std::error_code ec;
        if (!fs::is_regular_file(path, ec)) {
            tried += (tried.empty() ? "" : ", ") + path;
            continue;
        }
        void* handle = dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL);
        if (!handle) {
            const char* why = dlerror();
            m.error = "cannot load the OpenImageIO module " + path + ": " + (why ? why : "dlopen failed");
            return;
        }
        using Entry = ImageCodec* (*)();
        auto entry = reinterpret_cast<Entry>(dlsym(handle, "gouache_oiio_codec_v1"));
        ImageCodec* codec = entry ? entry() : nullptr;
        m.codec.store(codec);
        if (!codec) {
            m.error = "the OpenImageIO module " + path + " has no gouache_oiio_codec_v1 entry point";
            return;
        }
        return;
    }
    m.error = "this format needs the OpenImageIO module libgouache_oiio.so, which was not found (looked for " + tried +
              "; set $GOUACHE_OIIO_MODULE to its path)";
}

}  // namespace

ImageCodec* oiioCodec(std::string& error) {
    Module& m = module();
    std::call_once(m.once, [&] { loadModule(m); });
    ImageCodec* codec = m.codec.load();
    if (!codec) error = m.error;
    return codec;
}

bool oiioModuleLoaded() { return module().codec.load() != nullptr; }

std::unique_ptr<ImageReader> openImage(const std::string& path, std::string& error) {
    if (std::string why = notARegularFile(path); !why.empty()) {  // never read a device or a FIFO
        error = path + ": " + why;
        return nullptr;
    }
    switch (sniffFormat(path)) {
        case FileFormat::Exr: return exrCodec().open(path, error);
        case FileFormat::Tiff: return tiffCodec().open(path, error);
        case FileFormat::Png: return pngCodec().open(path, error);
        case FileFormat::Jpeg: return jpegCodec().open(path, error);
        default: break;  // the module decides, and says why it will not read the rest
    }
    ImageCodec* codec = oiioCodec(error);
    if (!codec) return nullptr;
    return codec->open(path, error);
}

ImageCodec* codecForWriting(const std::string& path, std::string& error) {
    const std::string ext = lowerExtension(path);
    if (ext == ".exr") return &exrCodec();
    if (ext == ".tif" || ext == ".tiff") return &tiffCodec();
    if (ext == ".png") return &pngCodec();
    if (ext == ".jpg" || ext == ".jpeg") return &jpegCodec();
    return oiioCodec(error);
}

bool readsRowsByName(const std::string& path) {
    const std::string ext = lowerExtension(path);
    return ext == ".exr" || ext == ".tif" || ext == ".tiff" || ext == ".png" || ext == ".jpg" || ext == ".jpeg";
}

bool tiledWriterSupports(const std::string& path, const std::vector<ImagePart>& parts) {
    const std::string ext = lowerExtension(path);
    if (parts.empty()) return false;
    if (ext == ".exr") return true;
    if (ext == ".tif" || ext == ".tiff") return parts.size() == 1 && tiffNativeWrites(parts);
    return false;
}

std::unique_ptr<TiledImageWriter> TiledImageWriter::create(const std::string& path, const std::vector<ImagePart>& parts,
                                                           int tileSide, std::string& error) {
    const std::string ext = lowerExtension(path);
    if (ext == ".exr") return createTiledExr(path, parts, tileSide, error);
    if ((ext == ".tif" || ext == ".tiff") && parts.size() == 1 && tiffNativeWrites(parts))
        return createTiledTiff(path, parts[0], tileSide, error);
    error = "no tiled writer for '" + ext + "' files of this layout (tiled EXR and TIFF are written)";
    return nullptr;
}

}  // namespace gouache::imagefile
