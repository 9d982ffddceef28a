// libgouache_oiio.so: every image format but EXR, through OpenImageIO, behind core/ImageFile.h's
// ImageCodec. Loaded with dlopen on first use (core/ImageFile.cpp), so a process that reads and
// writes only EXR, or none, never loads OpenImageIO and its 263 shared libraries.
//
// Files are opened with oiio:UnassociatedAlpha=1: OpenImageIO hands back the stored numbers, and
// ImagePart::unassociated says when colour is straight. Writes set it back for straight parts.
// Self-contained: it uses only the header's types, never the gouache library.
#include <OpenImageIO/filesystem.h>
#include <OpenImageIO/imageio.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <memory>
#include <vector>

#include "core/ImageFile.h"

namespace {

using gouache::imagefile::FileFormat;
using gouache::imagefile::ImageCodec;
using gouache::imagefile::ImagePart;
using gouache::imagefile::ImageReader;
using gouache::imagefile::PixelType;
using gouache::imagefile::sniffFormat;

// OpenImageIO messages can span lines; ours are one.
std::string oneLine(std::string msg) {
    for (char& c : msg)
        if (c == '\n' || c == '\r') c = ' ';
    std::size_t b = msg.find_first_not_of(' '), e = msg.find_last_not_of(' ');
    msg = b == std::string::npos ? std::string() : msg.substr(b, e - b + 1);
    return msg.empty() ? "unknown OpenImageIO error" : msg;
}

PixelType fromOiio(OIIO::TypeDesc t) {
    switch (t.basetype) {
        case OIIO::TypeDesc::UINT8: return PixelType::UInt8;
        case OIIO::TypeDesc::INT8: return PixelType::Int8;
        case OIIO::TypeDesc::UINT16: return PixelType::UInt16;
        case OIIO::TypeDesc::INT16: return PixelType::Int16;
        case OIIO::TypeDesc::UINT32: return PixelType::UInt32;
        case OIIO::TypeDesc::INT32: return PixelType::Int32;
        case OIIO::TypeDesc::HALF: return PixelType::Half;
        case OIIO::TypeDesc::FLOAT: return PixelType::Float;
        case OIIO::TypeDesc::DOUBLE: return PixelType::Double;
        default: return PixelType::Unknown;
    }
}

OIIO::TypeDesc toOiio(PixelType t) {
    switch (t) {
        case PixelType::UInt8: return OIIO::TypeDesc::UINT8;
        case PixelType::Int8: return OIIO::TypeDesc::INT8;
        case PixelType::UInt16: return OIIO::TypeDesc::UINT16;
        case PixelType::Int16: return OIIO::TypeDesc::INT16;
        case PixelType::UInt32: return OIIO::TypeDesc::UINT32;
        case PixelType::Int32: return OIIO::TypeDesc::INT32;
        case PixelType::Half: return OIIO::TypeDesc::HALF;
        case PixelType::Double: return OIIO::TypeDesc::DOUBLE;
        default: return OIIO::TypeDesc::FLOAT;
    }
}

ImagePart partOf(const OIIO::ImageSpec& spec) {
    ImagePart p;
    p.name = spec.get_string_attribute("oiio:subimagename");
    p.x = spec.x;
    p.y = spec.y;
    p.width = spec.width;
    p.height = spec.height;
    p.fullX = spec.full_x;
    p.fullY = spec.full_y;
    p.fullWidth = spec.full_width;
    p.fullHeight = spec.full_height;
    p.channels = spec.channelnames;
    for (int c = 0; c < spec.nchannels; ++c) p.channelTypes.push_back(fromOiio(spec.channelformat(c)));
    p.type = fromOiio(spec.format);
    p.alpha = spec.alpha_channel;
    p.unassociated = spec.get_int_attribute("oiio:UnassociatedAlpha", 0) != 0;
    p.deep = spec.deep;
    p.depth = spec.depth;
    for (const auto& a : spec.extra_attribs)
        if (a.type() == OIIO::TypeDesc::STRING) p.attributes.emplace_back(a.name().string(), a.get_string());
    return p;
}

class OiioReader final : public ImageReader {
public:
    OiioReader(std::unique_ptr<OIIO::ImageInput> in, std::vector<ImagePart> parts, std::string path)
        : in_(std::move(in)), parts_(std::move(parts)), path_(std::move(path)) {}
    const std::vector<ImagePart>& parts() const override { return parts_; }
    std::string error() const override { return error_; }
    bool read(int part, int begin, int end, PixelType as, void* out) override {
        if (as == PixelType::UInt8)  // only where every channel asked is stored as 8-bit
            for (int c = begin; c < end; ++c) {
                const bool stored8 = part >= 0 && std::size_t(part) < parts_.size() && c >= 0 &&
                                     std::size_t(c) < parts_[std::size_t(part)].channelTypes.size() &&
                                     parts_[std::size_t(part)].channelTypes[std::size_t(c)] == PixelType::UInt8;
                if (!stored8) {
                    error_ = path_ + ": channel " + std::to_string(c) + " is not stored as 8-bit";
                    return false;
                }
            }
        const OIIO::TypeDesc type = as == PixelType::Double  ? OIIO::TypeDesc::DOUBLE
                                    : as == PixelType::UInt8 ? OIIO::TypeDesc::UINT8
                                                             : OIIO::TypeDesc::FLOAT;
        if (!in_->read_image(part, 0, begin, end, type, out)) {
            error_ = path_ + ": " + oneLine(in_->geterror());
            return false;
        }
        return true;
    }

    bool readsBytes() const override { return true; }

private:
    std::unique_ptr<OIIO::ImageInput> in_;
    std::vector<ImagePart> parts_;
    std::string path_, error_;
};

OIIO::ImageSpec specOf(const ImagePart& p) {
    OIIO::ImageSpec spec(p.width, p.height, int(p.channels.size()), toOiio(p.type));
    spec.x = p.x;
    spec.y = p.y;
    spec.full_x = p.fullX;
    spec.full_y = p.fullY;
    spec.full_width = p.fullWidth > 0 ? p.fullWidth : p.width;
    spec.full_height = p.fullHeight > 0 ? p.fullHeight : p.height;
    spec.channelnames = p.channels;
    if (p.mixedTypes())
        for (PixelType t : p.channelTypes) spec.channelformats.push_back(toOiio(t));
    spec.alpha_channel = p.alpha;
    if (p.unassociated) spec.attribute("oiio:UnassociatedAlpha", 1);  // already straight: do not divide again
    if (!p.name.empty()) spec.attribute("oiio:subimagename", p.name);
    for (const auto& [k, v] : p.attributes) spec.attribute(k, v);
    if (!p.compression.empty()) spec.attribute("compression", p.compression);
    return spec;
}

// The OpenImageIO reader for the file's first bytes, or null for a format not read.
const char* formatOf(const std::string& path) {
    switch (sniffFormat(path)) {
        case FileFormat::Png: return "png";
        case FileFormat::Jpeg: return "jpeg";
        case FileFormat::Tiff: return "tiff";  // the layouts libtiff's own reader declines
        case FileFormat::Exr: return "openexr";
        case FileFormat::Unopened: return "png";  // let the reader say why it cannot open it
        case FileFormat::Other: break;
    }
    return nullptr;
}

class OiioCodec final : public ImageCodec {
public:
    std::unique_ptr<ImageReader> open(const std::string& path, std::string& error) override {
        // Only formats whose decoders are hardened against damaged files (libpng, libjpeg-turbo,
        // libtiff: all fuzzed continuously), chosen by the file's first bytes, and no fallback:
        // OpenImageIO's open() tries every reader it has on a file its first pick declines, and
        // some (its IFF reader) corrupt the heap on a damaged file.
        const char* format = formatOf(path);
        if (!format) {
            error = path +
                    ": not a PNG, JPEG, TIFF or EXR file (Gouache reads no other formats: their decoders are "
                    "not hardened against damaged files)";
            return nullptr;
        }
        OIIO::ImageSpec config;
        config.attribute("oiio:UnassociatedAlpha", 1);  // hand back what is stored: straight stays straight
        auto in = OIIO::ImageInput::create(format, false, &config);
        OIIO::ImageSpec opened;
        if (!in || !in->open(path, opened, config)) {
            std::string why = in ? in->geterror() : std::string();
            if (why.empty()) why = OIIO::geterror();
            error = oneLine(why.empty() ? path + ": cannot be opened as " + format : why);
            return nullptr;
        }
        std::vector<ImagePart> parts{partOf(in->spec())};
        while (in->seek_subimage(int(parts.size()), 0)) parts.push_back(partOf(in->spec()));
        (void)in->geterror();
        return std::make_unique<OiioReader>(std::move(in), std::move(parts), path);
    }

    bool write(const std::string& path, const std::vector<ImagePart>& parts, const std::vector<const void*>& pixels,
               std::string& error) override {
        if (refusesHalfPixels(path, parts, error)) return false;
        for (const ImagePart& p : parts)
            if (p.bytePixels && !takesBytes(p)) {
                error = path + ": byte pixels for a part not stored as 8-bit";
                return false;
            }
        for (const ImagePart& p : parts)  // OpenImageIO writes from the whole image
            if (!p.rowsArrived(p.height)) {
                error = path + ": the pixels did not arrive (readback failed)";
                return false;
            }
        auto out = OIIO::ImageOutput::create(path);
        if (!out) {
            error = oneLine(OIIO::geterror());
            return false;
        }
        // OpenImageIO does not report libpng's or libjpeg's own write errors: on a full disk it
        // left a truncated PNG and said it had written it. So the encoder writes into memory
        // where the format allows a proxy, and the bytes go to the file with every write
        // checked; other formats are read back whole once written.
        std::vector<unsigned char> bytes;
        std::unique_ptr<OIIO::Filesystem::IOVecOutput> proxy;
        if (out->supports("ioproxy")) {
            proxy = std::make_unique<OIIO::Filesystem::IOVecOutput>(bytes);
            if (!out->set_ioproxy(proxy.get())) proxy.reset();
        }
        std::vector<OIIO::ImageSpec> specs;
        for (const ImagePart& p : parts) specs.push_back(specOf(p));
        for (std::size_t s = 0; s < specs.size(); ++s) {
            const bool opened = s == 0 ? out->open(path, int(specs.size()), specs.data())
                                       : out->open(path, specs[s], OIIO::ImageOutput::AppendSubimage);
            if (!opened) {
                error = oneLine(out->geterror());
                if (s > 0) out->close();
                return false;
            }
            if (!out->write_image(parts[s].bytePixels ? OIIO::TypeDesc::UINT8 : OIIO::TypeDesc::FLOAT, pixels[s])) {
                error = oneLine(out->geterror());
                out->close();
                (void)out->geterror();
                return false;
            }
        }
        if (!out->close()) {
            error = oneLine(out->geterror());
            return false;
        }
        return proxy ? writeChecked(path, bytes, error) : readsBackWhole(path, error);
    }

    // The encoded bytes to the file: every write, the flush and the close checked.
    static bool writeChecked(const std::string& path, const std::vector<unsigned char>& bytes, std::string& error) {
        std::FILE* f = std::fopen(path.c_str(), "wb");
        if (!f) {
            error = path + ": cannot create the file: " + std::strerror(errno);
            return false;
        }
        bool ok = bytes.empty() || std::fwrite(bytes.data(), 1, bytes.size(), f) == bytes.size();
        int err = ok ? 0 : errno;
        if (ok && std::fflush(f) != 0) ok = false, err = errno;
        if (std::fclose(f) != 0 && ok) ok = false, err = errno;
        if (!ok) error = path + ": write failed: " + std::strerror(err);
        return ok;
    }

    // For formats whose encoder writes the file itself: the file must decode completely.
    static bool readsBackWhole(const std::string& path, std::string& error) {
        auto in = OIIO::ImageInput::open(path);
        bool ok = bool(in);
        if (in) {
            const OIIO::ImageSpec& spec = in->spec();
            std::vector<float> pixels(std::size_t(spec.width) * std::size_t(spec.height) * std::size_t(spec.nchannels));
            ok = in->read_image(0, 0, 0, spec.nchannels, OIIO::TypeDesc::FLOAT, pixels.data());
            in->close();
        }
        (void)OIIO::geterror();
        if (!ok) error = path + ": write failed: the written file does not read back whole (a full disk?)";
        return ok;
    }

    bool takesBytes(const ImagePart& part) const override { return gouache::imagefile::storesBytes(part); }
    bool formatSupports(const std::string& path, const std::string& feature, bool& supported,
                        std::string& error) override {
        auto out = OIIO::ImageOutput::create(path);
        if (!out) {
            error = oneLine(OIIO::geterror());
            return false;
        }
        supported = out->supports(feature) != 0;
        return true;
    }
};

}  // namespace

extern "C" __attribute__((visibility("default"))) gouache::imagefile::ImageCodec* gouache_oiio_codec_v1() {
    static OiioCodec codec;
    return &codec;
}
