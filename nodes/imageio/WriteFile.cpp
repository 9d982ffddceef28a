// What write and write_layers share: compression names, header stamps, windows, the prepared
// write and its atomic run (nodes/imageio/WriteFile.h).
#include <algorithm>
#include <array>
#include <atomic>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <system_error>
#include <thread>
#include <vector>

#include "core/AtomicFile.h"
#include "core/ColorMath.h"
#include "core/DateStamp.h"
#include "core/FramePattern.h"
#include "core/HalfFloat.h"
#include "core/Hash.h"
#include "core/ImageFile.h"
#include "core/Phases.h"
#include "graph/Graph.h"
#include "nodes/Nodes.h"
#include "nodes/color/Ocio.h"
#include "nodes/imageio/AsyncIO.h"
#include "nodes/imageio/Colourspace.h"
#include "nodes/imageio/FileErrors.h"
#include "nodes/imageio/ImageIOTypes.h"
#include "nodes/imageio/SrgbToBytes.h"
#include "nodes/imageio/WriteFile.h"

#ifndef GOUACHE_VERSION
#define GOUACHE_VERSION "unknown"
#endif

namespace gouache::imageio {

namespace fs = std::filesystem;

// ---------------------------------------------------------------------------------------------
// compression names (checked by the schema, so a typo is reported at load with its JSON pointer)

const std::vector<std::string>& exrCompressions() {
    static const std::vector<std::string> names = {"none",  "rle", "zip",  "zips", "piz",
                                                   "pxr24", "b44", "b44a", "dwaa", "dwab"};
    return names;
}

// "name" or "name:level" (zip, zips, dwaa, dwab and jpeg take a level). Empty: the default.
std::optional<std::string> checkCompressionName(const std::string& value, bool exrOnly) {
    if (value.empty()) return std::nullopt;
    std::string name = value, level;
    const auto colon = value.find(':');
    if (colon != std::string::npos) {
        name = value.substr(0, colon);
        level = value.substr(colon + 1);
    }
    std::vector<std::string> allowed = exrCompressions();
    if (!exrOnly)
        for (const char* n : {"lzw", "packbits", "jpeg"}) allowed.push_back(n);  // TIFF / JPEG
    if (std::find(allowed.begin(), allowed.end(), name) == allowed.end()) {
        std::string list;
        for (const auto& n : allowed) list += (list.empty() ? "" : ", ") + n;
        return "unknown compression \"" + value + "\"; expected one of " + list + " (optionally name:level)";
    }
    if (colon != std::string::npos) {
        const bool takesLevel = name == "zip" || name == "zips" || name == "dwaa" || name == "dwab" || name == "jpeg";
        if (!takesLevel) return "compression \"" + name + "\" takes no level";
        if (level.empty() || level.find_first_not_of("0123456789.") != std::string::npos)
            return "compression level in \"" + value + "\" is not a number";
    }
    return std::nullopt;
}

// The compression a write asks for must be one its file's format has, with a level in range:
// a PNG asked for "piz", a TIFF for "rle", or zip:99 used to be written with something else.
// The formats write stores: those whose encoders Gouache drives and checks (OpenEXR, libtiff,
// libpng and libjpeg through OpenImageIO). Others are refused at validation: OpenImageIO's other
// writers are not held to the same checks (its JPEG 2000 writer leaves a file that does not open
// for images under 32 pixels and reports success).
Status checkWritableFormat(const std::string& path) {
    std::string ext = lower(fs::path(path).extension().string());
    for (const char* ok : {".exr", ".tif", ".tiff", ".png", ".jpg", ".jpeg"})
        if (ext == ok) return {};
    return Error(ErrorKind::InvalidGraph, (ext.empty() ? std::string("a path without an extension") : "'" + ext + "'") +
                                              " is not a format write stores (exr, tif, tiff, png, jpg, jpeg)");
}

Status checkCompressionForFormat(const ParamSet& ps) {
    const std::string value = ps.getString("compression");
    if (value.empty()) return {};
    std::string ext = lower(fs::path(ps.getString("path")).extension().string());
    if (!ext.empty() && ext[0] == '.') ext.erase(0, 1);
    const auto colon = value.find(':');
    const std::string name = value.substr(0, colon);
    const std::string level = colon == std::string::npos ? "" : value.substr(colon + 1);
    std::vector<std::string> allowed;
    std::string format;
    if (ext == "exr") allowed = exrCompressions(), format = "EXR";
    else if (ext == "tif" || ext == "tiff") allowed = {"none", "lzw", "zip", "packbits"}, format = "TIFF";
    else if (ext == "png") allowed = {"zip"}, format = "PNG";
    else if (ext == "jpg" || ext == "jpeg") allowed = {"jpeg"}, format = "JPEG";
    else return {};  // other formats: OpenImageIO takes what it knows
    if (std::find(allowed.begin(), allowed.end(), name) == allowed.end()) {
        std::string list;
        for (const auto& n : allowed) list += (list.empty() ? "" : ", ") + n;
        return Error(ErrorKind::InvalidGraph,
                     "compression \"" + value + "\" is not a compression " + format + " files have (" + list + ")");
    }
    if (!level.empty()) {
        const double v = std::strtod(level.c_str(), nullptr);
        const bool zip = name == "zip" || name == "zips";
        const double lo = zip || name == "jpeg" ? 1 : 0, hi = zip ? 9 : name == "jpeg" ? 100 : 1e6;
        if (!(v >= lo && v <= hi) || (name != "dwaa" && name != "dwab" && v != std::floor(v)))
            return Error(ErrorKind::InvalidGraph, "compression level in \"" + value + "\" is outside " +
                                                      std::to_string(int(lo)) + ".." + std::to_string(int(hi)));
    }
    return {};
}

ParamSpec compressionParam(std::string def, bool exrOnly, std::string description) {
    ParamSpec p = stringParam("compression", std::move(def), std::move(description));
    p.check = [exrOnly](const ParamValue& v) -> std::optional<std::string> {
        const auto* s = std::get_if<std::string>(&v);
        return s ? checkCompressionName(*s, exrOnly) : std::nullopt;
    };
    return p;
}

// ---------------------------------------------------------------------------------------------
// write

std::string extensionOf(const std::string& path) {
    std::string ext = lower(fs::path(path).extension().string());
    if (!ext.empty() && ext[0] == '.') ext.erase(0, 1);
    return ext;
}

imagefile::PixelType datatypeFor(const std::string& datatype, const std::string& ext) {
    std::string d = datatype;
    if (d == "auto") {
        if (ext == "png" || ext == "jpg" || ext == "jpeg") d = "uint8";
        else if (ext == "tif" || ext == "tiff") d = "uint16";
        else if (ext == "exr") d = "half";
        else d = "float";
    }
    if (d == "uint8") return imagefile::PixelType::UInt8;
    if (d == "uint16") return imagefile::PixelType::UInt16;
    if (d == "half") return imagefile::PixelType::Half;
    return imagefile::PixelType::Float;
}

// The header attributes every Gouache EXR (and TIFF, ...) carries: the engine version and the
// content hash of what was written (hex, as `gouache plan` prints hashes), so a file can be traced
// back to the graph state that made it.
// DateTime is deterministic (core/DateStamp.h: $SOURCE_DATE_EPOCH, else 1970:01:01 00:00:00) so
// that the same graph gives the same bytes; OIIO would otherwise stamp the current time.
void stampHeader(imagefile::ImagePart& spec, const std::string& graphHash) {
    spec.attributes.emplace_back("DateTime", headerDateTime());
    spec.attributes.emplace_back("gouache:version", GOUACHE_VERSION);
    spec.attributes.emplace_back("gouache/version", GOUACHE_VERSION);
    if (!graphHash.empty()) spec.attributes.emplace_back("gouache/graph_hash", graphHash);
    spec.attributes.emplace_back("Software", "Gouache " GOUACHE_VERSION);
}

// The data window's place in the display window (`origin`, `display_size`): where the written
// rect sits in the full frame, as a renderer's crop or a compositor's bounding box is stored.
// OpenEXR keeps it (dataWindow / displayWindow); the other formats store the rect alone.
std::vector<ParamSpec> windowParams() {
    return {vec2Param("origin", {0, 0}, -1e9, 1e9,
                      "EXR: the data window's top-left corner in the display window, in whole pixels (y from the top; "
                      "`render --roi x,y,w,h` sets it to x, y); other formats store the image alone"),
            vec2Param("display_size", {0, 0}, 0, 65536,
                      "EXR: the display window's width and height in whole pixels; 0, 0 = the image's own size "
                      "(`render --roi` sets the full frame's)")};
}

Status checkWindowParams(const ParamSet& ps) {
    for (const char* name : {"origin", "display_size"}) {
        const auto& v = ps.getVector(name);
        for (double x : v)
            if (x != std::floor(x))
                return Error(ErrorKind::InvalidGraph,
                             std::string(name) + " must be whole pixels, found " + std::to_string(x));
    }
    const auto& d = ps.getVector("display_size");
    if ((d[0] == 0) != (d[1] == 0))
        return Error(ErrorKind::InvalidGraph, "display_size: give both width and height, or 0, 0 for the image's size");
    return {};
}

// Sets the spec's data window origin and display window from the params (EXR only).
void applyWindow(imagefile::ImagePart& spec, const ParamSet& ps, const std::string& ext) {
    if (ext != "exr") return;
    const auto& o = ps.getVector("origin");
    const auto& d = ps.getVector("display_size");
    spec.x = int(o[0]);
    spec.y = int(o[1]);
    spec.fullX = 0;
    spec.fullY = 0;
    spec.fullWidth = d[0] > 0 ? int(d[0]) : spec.width;
    spec.fullHeight = d[1] > 0 ? int(d[1]) : spec.height;
}

// Checks the destination folder (never created behind the user's back) and that the path is no folder.
Status checkOutputPath(const std::string& path) {
    fs::path parent = fs::path(path).parent_path();
    if (!parent.empty()) {
        std::error_code ec;
        auto st = fs::status(parent, ec);
        if (!fs::exists(st)) return writeError(path, "folder does not exist: " + parent.string());
        if (!fs::is_directory(st)) return writeError(path, "not a folder: " + parent.string());
    }
    std::error_code ec;
    if (fs::is_directory(path, ec)) return writeError(path, "is a folder");
    return {};
}

Result<PreparedWrite> prepareWrite(const ParamSet& ps, const GraphSettings& settings, const std::string& baseDir,
                                   const std::string& graphHash, Size size) {
    PreparedWrite w;
    const std::string& param = ps.getString("path");
    if (param.empty()) return Error(ErrorKind::Write, "write: the path param is empty");
    w.path = imageio::nodeFilePath(ps, settings, baseDir);  // frame patterns expanded
    GOUACHE_TRY(allowedToWrite(settings, w.path, "path"));
    // Folders are never created behind the user's back: a typo in a folder name is an error.
    GOUACHE_TRY(checkOutputPath(w.path));

    w.ext = extensionOf(w.path);
    const imagefile::PixelType type = datatypeFor(ps.getString("datatype"), w.ext);
    // What the format stores, refused here (before any pass) rather than by its encoder.
    if ((w.ext == "png" && type != imagefile::PixelType::UInt8 && type != imagefile::PixelType::UInt16) ||
        ((w.ext == "jpg" || w.ext == "jpeg") && type != imagefile::PixelType::UInt8))
        return Error(ErrorKind::InvalidGraph,
                     w.path + ": " +
                         (w.ext == "png" ? "PNG stores uint8 or uint16 samples" : "JPEG stores uint8 samples") +
                         ", not datatype " + ps.getString("datatype"))
            .about("datatype");
    const bool integer = isIntegerFormat(type);
    const std::string& transfer = ps.getString("transfer");
    w.colorspace = trim(ps.getString("colorspace"));
    // With a colour space the OCIO conversion owns the curve: auto means no sRGB encode of its own.
    w.srgb = transfer == "srgb" || (transfer == "auto" && integer && w.colorspace.empty());

    std::string codecError;
    w.codec = imagefile::codecForWriting(w.path, codecError);
    bool hasAlpha = false;
    if (!w.codec || !w.codec->formatSupports(w.path, "alpha", hasAlpha, codecError))
        return writeError(w.path, tidyIoError(codecError, w.path, w.path));
    const std::string& chans = ps.getString("channels");
    w.channels = chans == "y" ? 1 : chans == "rgb" || !hasAlpha ? 3 : 4;
    // PNG can only store straight alpha; integer data elsewhere follows the same convention (what
    // 8/16-bit consumers expect). Float/half keep premultiplied values, and EXR is premultiplied
    // by definition whatever the datatype asked for.
    w.straight = w.channels == 4 && w.ext != "exr" && (integer || w.ext == "png");

    imagefile::ImagePart& spec = w.spec;
    spec.width = size.width;
    spec.height = size.height;
    spec.type = type;
    spec.channels = w.channels == 4   ? std::vector<std::string>{"R", "G", "B", "A"}
                    : w.channels == 3 ? std::vector<std::string>{"R", "G", "B"}
                                      : std::vector<std::string>{"Y"};
    spec.channelTypes.assign(std::size_t(w.channels), type);
    spec.alpha = w.channels == 4 ? 3 : -1;
    spec.unassociated = w.straight;  // already straight: do not divide again
    spec.attributes.emplace_back("oiio:ColorSpace", !w.colorspace.empty() ? w.colorspace : w.srgb ? "sRGB" : "Linear");
    if (!w.colorspace.empty())
        spec.attributes.emplace_back("gouache/colorspace", w.colorspace);  // oiio:ColorSpace is not stored in EXR
    stampHeader(spec, graphHash);
    spec.compression = ps.getString("compression");
    applyWindow(spec, ps, w.ext);
    // Same folder, same extension: the rename is atomic and the codec still picks the right
    // format. Registered (core/AtomicFile.h) until runWrite commits or discards it.
    w.tmp = temporaryPathFor(w.path);
    return w;
}

StoredValues::StoredValues(const PreparedWrite& w) : w_(w) {
    // sRGB into 8 bits: the stored bytes without a pow per sample. The premultiplied-sRGB branch
    // multiplies after encoding, so only the straight and alpha-less ones take it (every integer
    // file with alpha is straight).
    if (w.srgb && w.spec.type == imagefile::PixelType::UInt8 && (w.channels < 4 || w.straight))
        srgbBytes_ = std::make_shared<SrgbToBytes>();
}

void StoredValues::pixel(double v[4]) const {
    const auto encode = [&](double x) { return srgbBytes_ ? srgbBytes_->encode(x) : srgbEncode(x); };
    const double a = v[3];
    if (w_.channels < 4) {
        // No alpha in the file: the premultiplied colour is the image over black.
        if (w_.srgb)
            for (int c = 0; c < 3; ++c) v[c] = encode(v[c]);
    } else if (w_.straight) {
        for (int c = 0; c < 3; ++c) {
            double s = a > 0 ? v[c] / a : (std::isnan(a) ? v[c] / a : 0.0);
            v[c] = w_.srgb ? encode(s) : s;
        }
    } else if (w_.srgb) {
        for (int c = 0; c < 3; ++c) v[c] = a > 0 ? srgbEncode(v[c] / a) * a : srgbEncode(v[c]);
    }
}

Status StoredValues::rows(const float* in, int width, int rows, int sourceChannels, float* out,
                          const GraphSettings& settings, const std::string& baseDir) const {
    const std::size_t npix = std::size_t(width) * std::size_t(rows), sch = std::size_t(sourceChannels);
    const std::size_t nch = std::size_t(w_.channels);
    // The double copy exists only for the OCIO conversion (done in double, rounded once).
    std::optional<ImageD> converted;
    if (!w_.colorspace.empty()) {
        if (sourceChannels != 4) return Error(ErrorKind::Internal, w_.path + ": a colour conversion needs RGBA pixels");
        converted.emplace(width, rows, ImageD::NoInit{});
        std::copy(in, in + npix * 4, converted->pixels.begin());
        if (Status cs = convertColour(*converted, w_.colorspace, false, settings, baseDir); !cs.ok())
            return Error(cs.error().kind, w_.path + ": " + cs.error().message);
    }
    for (std::size_t p = 0; p < npix; ++p) {
        double v[4] = {0, 0, 0, 1};
        if (converted)
            for (std::size_t c = 0; c < 4; ++c) v[c] = converted->pixels[p * 4 + c];
        else
            for (std::size_t c = 0; c < sch; ++c) v[c] = in[p * sch + c];
        pixel(v);
        for (std::size_t c = 0; c < nch; ++c) out[p * nch + c] = float(v[c]);
    }
    return {};
}

Status runWriteUnguarded(const PreparedWrite& w, const PixelsToWrite& src, const GraphSettings& settings,
                         const std::string& baseDir);

// Commits the temporary, or on any failure removes it (and its registration).
Status runWrite(const PreparedWrite& w, const PixelsToWrite& src, const GraphSettings& settings,
                const std::string& baseDir) {
    Status st = runWriteUnguarded(w, src, settings, baseDir);
    if (!st.ok()) discardTemporary(w.tmp);
    return st;
}

Status runWriteUnguarded(const PreparedWrite& w, const PixelsToWrite& src, const GraphSettings& settings,
                         const std::string& baseDir) {
    PhaseScope phase(Phase::Encode);
    imagefile::RowsReady* rows = src.rows;
    const auto notArrived = [&] { return writeError(w.path, "the pixels did not arrive (readback failed)"); };
    const float* floats = static_cast<const float*>(src.data);  // unless half, which passes through
    const auto row = [&](int y) {
        return rows ? rows->row(y) : floats + std::size_t(y) * std::size_t(src.width) * std::size_t(src.channels);
    };
    if (src.channels < w.channels) return Error(ErrorKind::Internal, w.path + ": fewer channels read back than stored");
    if (src.half && !w.takesHalf(src.channels))
        return Error(ErrorKind::Internal, w.path + ": half pixels for a write that converts");
    if (rows && rows->ringRows() > 0 && !w.streams(src.channels))
        return Error(ErrorKind::Internal, w.path + ": a ring of rows for a write that needs the whole image");
    const int width = src.width, h = src.height;
    // The double copy exists only for the OCIO conversion (done in double, rounded once).
    std::optional<ImageD> converted;
    if (!w.colorspace.empty()) {
        if (src.channels != 4) return Error(ErrorKind::Internal, w.path + ": a colour conversion needs RGBA pixels");
        if (rows && !rows->waitFor(h)) return notArrived();
        converted = ImageD(width, h, ImageD::NoInit{});
        for (int y = 0; y < h; ++y)
            std::copy(row(y), row(y) + std::size_t(width) * 4,
                      converted->pixels.begin() + std::ptrdiff_t(y) * width * 4);
        if (Status cs = convertColour(*converted, w.colorspace, false, settings, baseDir); !cs.ok())
            return Error(cs.error().kind, w.path + ": " + cs.error().message);
    }

    const int nch = w.channels;
    const std::size_t sch = std::size_t(src.channels);
    const bool passthrough = w.passthrough(src.channels);
    std::optional<StoredValues> storedValues;
    if (!passthrough) storedValues.emplace(w);
    const SrgbToBytes* srgbBytes = storedValues ? storedValues->srgbBytes() : nullptr;
    // An 8-bit file gets its bytes rounded here (as the codec would round the floats), a quarter
    // of the memory of a float copy, where its codec takes them.
    const bool storeBytes = !passthrough && w.spec.type == imagefile::PixelType::UInt8 && w.codec->takesBytes(w.spec);
    // Uninitialised (PixelAllocator): every sample is written below, and zeroing 64 MiB first
    // costs more than converting it.
    std::vector<float, PixelAllocator<float>> data(passthrough || storeBytes ? 0 : std::size_t(width) * h * nch);
    std::vector<std::uint8_t, PixelAllocator<std::uint8_t>> stored(storeBytes ? std::size_t(width) * h * nch : 0);
    // The common 8-bit case (straight sRGB RGBA, or sRGB RGB, into bytes) in one tight loop: the
    // same bytes as the general loop below (byteOf(v / a) is what encode() then storedInteger
    // give), without the double round trip through k/255 and the per-sample branches.
    const bool srgbToBytes =
        storeBytes && srgbBytes && !converted && ((nch == 3 && sch >= 3) || (nch == 4 && sch == 4 && w.straight));
    const auto bytesOfRows = [&](int y0, int y1) {
        const imageio::SrgbToBytes::Lookup byteOf = srgbBytes->lookup();
        for (int y = y0; y < y1; ++y) {
            const float* in = row(y);
            std::uint8_t* out = stored.data() + std::size_t(y) * width * nch;
            if (nch == 4) {
                srgbBytes->straightRgbaRow(in, out, width);
                continue;
            }
            for (int x = 0; x < width; ++x, in += sch, out += 3) {
                const int r = byteOf(in[0]), g = byteOf(in[1]), b = byteOf(in[2]);
                out[0] = std::uint8_t(r), out[1] = std::uint8_t(g), out[2] = std::uint8_t(b);
            }
        }
    };
    const auto convertRows = [&](int y0, int y1) {
        if (srgbToBytes) return bytesOfRows(y0, y1);
        for (int y = y0; y < y1; ++y) {
            const float* in = converted ? nullptr : row(y);
            for (int x = 0; x < width; ++x) {
                double v[4] = {0, 0, 0, 1};
                if (converted)
                    for (int c = 0; c < 4; ++c) v[c] = converted->pixels[(std::size_t(y) * width + x) * 4 + c];
                else
                    for (std::size_t c = 0; c < sch; ++c) v[c] = in[std::size_t(x) * sch + c];
                storedValues->pixel(v);
                const std::size_t at = (std::size_t(y) * width + x) * nch;
                if (storeBytes)
                    for (int c = 0; c < nch; ++c) stored[at + c] = imagefile::storedInteger<std::uint8_t>(float(v[c]));
                else
                    for (int c = 0; c < nch; ++c) data[at + c] = float(v[c]);
            }
        }
    };
    if (!passthrough) {
        // Bands of rows on every core, taken in order as the rows arrive (no ring here: the rows
        // stay until the codec has the converted copy).
        constexpr int kBand = 16;
        const int bands = (h + kBand - 1) / kBand;
        std::atomic<int> next{0};
        std::atomic<bool> starved{false};
        const auto work = [&] {
            for (int b = next.fetch_add(1); b < bands && !starved; b = next.fetch_add(1)) {
                const int y0 = b * kBand, y1 = std::min(h, y0 + kBand);
                if (rows && !converted && !rows->waitFor(y1)) {
                    starved = true;
                    return;
                }
                convertRows(y0, y1);
            }
        };
        const int helpers = std::clamp(int(std::thread::hardware_concurrency()), 1, std::max(1, bands)) - 1;
        std::vector<std::thread> threads;
        for (int i = 0; i < helpers; ++i) threads.emplace_back(work);
        work();
        for (auto& t : threads) t.join();
        if (starved) return notArrived();
        if (rows && !converted) rows->release(h);
    }

    imagefile::ImagePart spec = w.spec;
    spec.width = width;
    spec.height = h;
    if (passthrough) spec.rows = rows;  // the codec waits for them; a converted copy is complete
    spec.halfPixels = src.half;
    spec.bytePixels = storeBytes;
    const void* pixels = passthrough ? src.data : storeBytes ? static_cast<const void*>(stored.data()) : data.data();
    std::string err;
    if (!w.codec->write(w.tmp, {spec}, {pixels}, err)) {
        discardTemporary(w.tmp);
        return writeError(w.path, tidyIoError(stripPathPrefix(err, w.tmp), w.tmp, w.path));
    }
    return commitTemporary(w.tmp, w.path);
}

WriteStaging stagingFor(const PreparedWrite& w, Size size, gpu::Format textureFormat) {
    WriteStaging s;
    s.channels = w.colorspace.empty() ? w.channels : 4;
    s.half = textureFormat == gpu::Format::RGBA16F && w.takesHalf(s.channels);
    s.rowBytes = std::size_t(size.width) * std::size_t(s.channels) * (s.half ? 2 : 4);
    s.bandRows = gpu::Backend::bandRowsFor(s.rowBytes, std::size_t(2) << 20, 32);
    if (w.streams(s.channels) && size.height > 4 * s.bandRows) s.ringRows = 4 * s.bandRows;
    s.bytes = s.rowBytes * std::size_t(s.ringRows > 0 ? s.ringRows : size.height);
    return s;
}

}  // namespace gouache::imageio
