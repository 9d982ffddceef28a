// `read`: a file → one premultiplied RGBA value (conventions: nodes/imageio/ImageIO.cpp).
#include <algorithm>
#include <array>
#include <atomic>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <limits>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <system_error>
#include <thread>
#include <tuple>
#include <vector>

#include "core/AtomicFile.h"
#include "core/ColorMath.h"
#include "core/DateStamp.h"
#include "core/FramePattern.h"
#include "core/HalfFloat.h"
#include "core/Hash.h"
#include "core/ImageFile.h"
#include "core/Phases.h"
#include "core/RowBand.h"
#include "graph/Graph.h"
#include "nodes/Nodes.h"
#include "nodes/color/Ocio.h"
#include "nodes/imageio/AsyncIO.h"
#include "nodes/imageio/Colourspace.h"
#include "nodes/imageio/FileErrors.h"
#include "nodes/imageio/ImageIOTypes.h"
#include "nodes/imageio/SrgbToBytes.h"
#include "nodes/imageio/WriteFile.h"

namespace gouache::imageio {

namespace fs = std::filesystem;

// ---------------------------------------------------------------------------------------------
// read

// Which file channel feeds each of R, G, B, A (-1: a constant, 0 for colour and 1 for alpha).
struct ChannelMap {
    std::array<int, 4> source{-1, -1, -1, -1};
    // The span of file channels [begin, end) the read covers (a multi-layer EXR may hold many
    // more); begin >= end when no channel is read.
    std::pair<int, int> span(int fileChannels) const {
        int begin = fileChannels, end = 0;
        for (int s : source)
            if (s >= 0) begin = std::min(begin, s), end = std::max(end, s + 1);
        return {begin, end};
    }
};

std::string channelList(const imagefile::ImagePart& spec) {
    std::string s;
    for (std::size_t c = 0; c < spec.channels.size(); ++c) {
        if (c) s += ",";
        s += spec.channels[c];
    }
    return s;
}

// The names in a `channels` param ("diffuse.R, diffuse.G"), checked.
Result<std::vector<std::string>> splitChannels(const std::string& channels, const std::string& path) {
    std::vector<std::string> names;
    std::size_t start = 0;
    while (true) {
        std::size_t comma = channels.find(',', start);
        names.push_back(trim(channels.substr(start, comma == std::string::npos ? std::string::npos : comma - start)));
        if (comma == std::string::npos) break;
        start = comma + 1;
    }
    if (names.size() > 4)
        return Error(ErrorKind::InvalidGraph,
                     path + ": channels \"" + channels + "\" names more than 4 channels (they map to R,G,B,A)");
    for (const auto& n : names)
        if (n.empty())
            return Error(ErrorKind::InvalidGraph, path + ": channels \"" + channels + "\" has an empty name");
    return names;
}

// Automatic: R,G,B(,A) by name when present, else by position.
ChannelMap mapAutomatic(const imagefile::ImagePart& spec) {
    ChannelMap m;
    const int n = int(spec.channels.size());
    int r = spec.channelIndex("R"), g = spec.channelIndex("G"), b = spec.channelIndex("B");
    int y = spec.channelIndex("Y");
    if (r >= 0 && g >= 0 && b >= 0) {
        int a = spec.channelIndex("A");
        if (a < 0) a = spec.alpha;
        m.source = {r, g, b, a};
    } else if (n == 1) {
        m.source = {0, 0, 0, -1};  // luminance (or any lone channel) replicated, opaque
    } else if (n == 2 && spec.alpha == 1) {
        m.source = {0, 0, 0, 1};  // luminance + alpha, e.g. a grey PNG with alpha ("Y","A")
    } else if (y >= 0) {
        // Luminance-only, e.g. a multi-view file's default view (Y beside right.Y): grey from Y.
        int a = spec.channelIndex("A");
        if (a < 0) a = spec.alpha;
        m.source = {y, y, y, a};
    } else {
        for (int c = 0; c < std::min(n, 4); ++c) m.source[c] = c;
    }
    return m;
}

// Explicit names in one part; `missing` gets the names the part lacks.
std::optional<ChannelMap> mapNamed(const imagefile::ImagePart& spec, const std::vector<std::string>& names,
                                   std::vector<std::string>& missing) {
    ChannelMap m;
    missing.clear();
    for (std::size_t i = 0; i < names.size(); ++i) {
        m.source[i] = spec.channelIndex(names[i]);
        if (m.source[i] < 0) missing.push_back(names[i]);
    }
    if (!missing.empty()) return std::nullopt;
    return m;
}

// A layer "L" of one part: the channels "L.<suffix>", with R,G,B,A found by the usual suffixes
// (R/G/B/A, r/g/b/a, red/green/blue/alpha, X/Y/Z, x/y/z, U/V) and a lone non-alpha channel
// replicated like a grey image; or a lone channel named "L" itself (e.g. Z); or, in a part whose
// name is L (multi-part files that keep bare channel names inside each part), the part's own
// channels as an automatic read. Nothing when the part has no such layer.
std::optional<ChannelMap> mapLayer(const imagefile::ImagePart& spec, const std::string& layer) {
    const std::string prefix = layer + ".";
    std::vector<std::pair<std::string, int>> members;  // suffix, channel index
    for (int c = 0; c < int(spec.channels.size()); ++c) {
        const std::string& n = spec.channels[std::size_t(c)];
        if (n.size() > prefix.size() && n.compare(0, prefix.size(), prefix) == 0) {
            std::string suffix = n.substr(prefix.size());
            if (suffix.find('.') == std::string::npos) members.emplace_back(suffix, c);  // not a sub-layer
        }
    }
    if (members.empty()) {
        int lone = spec.channelIndex(layer);
        if (lone >= 0) {
            ChannelMap m;
            m.source = {lone, lone, lone, -1};
            return m;
        }
        if (!spec.name.empty() && spec.name == layer) return mapAutomatic(spec);
        return std::nullopt;
    }
    auto pick = [&](std::initializer_list<const char*> suffixes) -> int {
        for (const char* s : suffixes)
            for (const auto& [suffix, c] : members)
                if (suffix == s) return c;
        return -1;
    };
    ChannelMap m;
    const int a = pick({"A", "a", "alpha"});
    std::vector<int> colour;
    for (const auto& [suffix, c] : members)
        if (c != a) colour.push_back(c);
    if (colour.size() == 1) {
        m.source = {colour[0], colour[0], colour[0], a};
        return m;
    }
    m.source = {pick({"R", "r", "red", "X", "x", "U", "u"}), pick({"G", "g", "green", "Y", "y", "V", "v"}),
                pick({"B", "b", "blue", "Z", "z"}), a};
    if (m.source[0] < 0 && m.source[1] < 0 && m.source[2] < 0)  // unknown suffixes: file order
        for (std::size_t i = 0; i < colour.size() && i < 3; ++i) m.source[i] = colour[i];
    return m;
}

std::string partLabel(const imagefile::ImagePart& spec, int index) {
    const std::string& name = spec.name;
    return "part " + std::to_string(index) + (name.empty() ? "" : " \"" + name + "\"");
}

struct OpenedFile {
    std::unique_ptr<imagefile::ImageReader> in;
    imagefile::ImagePart spec;
    std::string path;  // resolved
    int subimage = 0;
    ChannelMap map;
    bool srgb = false;
};

// Opens the file and reads its headers only: enough for sizes, channel checks and the transfer.
// The part (subimage) is the one named by `part`, else the one `subimage` sets explicitly, else
// the first part that holds the requested layer or channels (multi-part EXRs keep each layer in
// its own part).
using imagefile::kMaxImageSide;

// The readers that region-sized reads (tiles) leave open for the node's next tile, one per read
// node, in the evaluator's NodeServices (and the whole decode of a file that has no rows to read): a PNG reader keeps
// its decoder and the rows it decoded last, so the tiles of one row of tiles decode those rows once between them and
// the next row of tiles goes on down the file; no tile parses the header again. A reader is taken only for the same
// file as it was opened on (fileStamp: path, size and modification time).
struct KeptReader {
    std::string stamp;  // fileStamp of the file it reads
    std::unique_ptr<imagefile::ImageReader> reader;
    imagefile::RowBand band;  // the rows the node's last tile read (core/RowBand.h)
};

struct OpenRowReaders {
    static constexpr std::size_t kKept = 64;  // readers kept at most (each an open file)
    std::mutex mutex;
    std::map<std::string, KeptReader> readers;  // by node id
    // A file that cannot be read by rows, decoded whole for the frame (by node id; the key adds the frame).
    std::map<std::string, std::pair<std::string, std::shared_ptr<const ReadPixels>>> wholes;
};

// Uploads a decoded file to the read's output (its region where the texture stores only that).
Status uploadReadPixels(NodeGpuContext& ctx, const ReadPixels& px) {
    gpu::TextureRef target = ctx.output(0);
    if (target.size != px.size) {
        return inputError(imageio::nodeFilePath(ctx.params(), ctx.settings(), ctx.baseDir()),
                          "file changed size since the graph was planned");
    }
    if (px.mapped) return ctx.uploadRgba(target, px.mapped);
    if (!px.half.pixels.empty()) return ctx.uploadRgbaHalf(target, px.half.pixels.data());
    if (!px.bytes.pixels.empty()) {
        // Where every reader is a pixel pass, they decode as they sample: no float copy at all.
        if (ctx.mayKeepBytes(0)) return ctx.keepBytes(0, px.bytes.pixels.data(), *px.decode);
        return ctx.uploadRgba8(target, px.bytes.pixels.data(), *px.decode);
    }
    return ctx.upload(target, px.image);
}

// The path with its size and modification time; empty where it cannot be read (not kept then).
std::string fileStamp(const std::string& path) {
    std::error_code ec;
    const auto size = fs::file_size(path, ec);
    if (ec) return {};
    const auto mtime = fs::last_write_time(path, ec);
    if (ec) return {};
    return path + "\n" + std::to_string(size) + "\n" + std::to_string(mtime.time_since_epoch().count());
}

// `reuse`: a reader of this file left open earlier (OpenRowReaders), taken instead of opening it again.
Result<OpenedFile> openHeader(const ParamSet& ps, const GraphSettings& settings, const std::string& baseDir,
                              std::unique_ptr<imagefile::ImageReader>* reuse = nullptr) {
    const std::string& param = ps.getString("path");
    if (param.empty()) return Error(ErrorKind::Input, "read: the path param is empty").about("path");
    OpenedFile f;
    f.path = imageio::nodeFilePath(ps, settings, baseDir);  // frame patterns expanded at settings.frame
    if (Status allowed = allowedToRead(settings, f.path, "path"); !allowed.ok()) return allowed.error();

    std::error_code ec;
    auto st = fs::status(f.path, ec);
    if (ec || !fs::exists(st)) return inputError(f.path, "file does not exist").about("path");
    if (fs::is_directory(st)) return inputError(f.path, "is a folder, not an image file").about("path");

    const std::string& channels = ps.getString("channels");
    const std::string layer = trim(ps.getString("layer"));
    if (!trim(channels).empty() && !layer.empty())
        return Error(ErrorKind::InvalidGraph, f.path + ": set either channels or layer, not both").about("channels");
    std::vector<std::string> names;
    if (!trim(channels).empty()) {
        auto n = splitChannels(channels, f.path);
        if (!n.ok()) return Error(n.error()).about("channels");
        names = *n;
    }

    std::string openError;
    f.in = reuse && *reuse ? std::move(*reuse) : imagefile::openImage(f.path, openError);
    if (!f.in) return inputError(f.path, tidyIoError(stripPathPrefix(openError, f.path))).about("path");

    // Every part's header (cheap: no pixels).
    const std::vector<imagefile::ImagePart>& parts = f.in->parts();

    std::vector<int> candidates;
    const std::string part = trim(ps.getString("part"));
    if (!part.empty()) {
        std::string have;
        for (std::size_t i = 0; i < parts.size(); ++i) {
            const std::string& n = parts[i].name;
            if (n == part) candidates.push_back(int(i));
            have += std::string(i ? ", " : "") + (n.empty() ? "(unnamed)" : "\"" + n + "\"");
        }
        if (candidates.empty())
            return inputError(f.path, "has no part named \"" + part + "\" (its parts: " + have + ")").about("part");
        candidates.resize(1);
    } else if (ps.isSet("subimage") || ps.getInt("subimage") != 0) {
        std::int64_t sub = ps.getInt("subimage");
        if (sub >= std::int64_t(parts.size()))
            return inputError(f.path, "has no subimage " + std::to_string(sub) + " (it has " +
                                          std::to_string(parts.size()) +
                                          (parts.size() == 1 ? " subimage)" : " subimages)"))
                .about("subimage");
        candidates.push_back(int(sub));
    } else {
        for (std::size_t i = 0; i < parts.size(); ++i) candidates.push_back(int(i));
    }

    std::optional<ChannelMap> found;
    std::vector<std::string> missing;
    for (int c : candidates) {
        const imagefile::ImagePart& spec = parts[std::size_t(c)];
        if (!names.empty()) found = mapNamed(spec, names, missing);
        else if (!layer.empty()) found = mapLayer(spec, layer);
        else found = mapAutomatic(spec);
        if (found) {
            f.subimage = c;
            break;
        }
    }
    if (!found) {
        std::string what;
        if (!names.empty()) {
            what = "no channel";
            for (std::size_t i = 0; i < missing.size(); ++i) what += (i ? ", \"" : " \"") + missing[i] + "\"";
        } else {
            what = "no layer \"" + layer + "\"";
        }
        if (candidates.size() == 1 && parts.size() == 1) {
            what += " (the file has " + channelList(parts[0]) + ")";
        } else {
            what += candidates.size() == 1 ? " in " + partLabel(parts[candidates[0]], candidates[0]) : " in any part";
            what += " (";
            for (std::size_t i = 0; i < candidates.size(); ++i)
                what += (i ? "; " : "") + partLabel(parts[candidates[i]], candidates[i]) + ": " +
                        channelList(parts[candidates[i]]);
            what += ")";
        }
        return inputError(f.path, what).about(names.empty() ? "layer" : "channels");
    }
    f.map = *found;
    f.spec = parts[f.subimage];
    if (f.spec.deep) return inputError(f.path, "deep images are not supported").about("path");
    if (f.spec.depth > 1) return inputError(f.path, "volume images are not supported").about("path");
    if (f.spec.width <= 0 || f.spec.height <= 0 || f.spec.channels.empty())
        return inputError(f.path, "image is empty").about("path");
    // Headers can claim anything (a damaged file, a fuzzer's): the stored pixels and the frame
    // must fit what a texture can hold before anything is allocated for them (validate sees it).
    const auto tooLarge = [](int w, int h) { return w > kMaxImageSide || h > kMaxImageSide; };
    if (tooLarge(f.spec.width, f.spec.height))
        return inputError(f.path, "its header claims " + std::to_string(f.spec.width) + "x" +
                                      std::to_string(f.spec.height) + " stored pixels; at most " +
                                      std::to_string(kMaxImageSide) + " on a side")
            .about("path");
    if (tooLarge(f.spec.fullWidth, f.spec.fullHeight))
        return inputError(f.path, "its header claims a " + std::to_string(f.spec.fullWidth) + "x" +
                                      std::to_string(f.spec.fullHeight) + " display window; at most " +
                                      std::to_string(kMaxImageSide) + " on a side")
            .about("path");

    const std::string& transfer = ps.getString("transfer");
    // With a colour space the OCIO conversion owns the curve: auto means no sRGB decode of its own.
    const bool managed = !trim(ps.getString("colorspace")).empty();
    f.srgb = transfer == "srgb" || (transfer == "auto" && !managed && isIntegerFormat(f.spec.type));
    return f;
}

// The read node's output size: the display window, or the data window with window = data.
bool usesDisplayWindow(const ParamSet& ps, const imagefile::ImagePart& spec) {
    return ps.getString("window") == "display" && spec.fullWidth > 0 && spec.fullHeight > 0 &&
           (spec.x != spec.fullX || spec.y != spec.fullY || spec.width != spec.fullWidth ||
            spec.height != spec.fullHeight);
}
Size readSize(const ParamSet& ps, const imagefile::ImagePart& spec) {
    return usesDisplayWindow(ps, spec) ? Size{spec.fullWidth, spec.fullHeight} : Size{spec.width, spec.height};
}

// The data window's pixels placed in the display window: transparent where the data window has
// none, cut where it reaches beyond (overscan).
template <class T>
Image<T> placeInDisplay(const Image<T>& data, const imagefile::ImagePart& spec) {
    Image<T> out(spec.fullWidth, spec.fullHeight, T(0));  // 0 is 0.0 in half bits too
    const int dx = spec.x - spec.fullX, dy = spec.y - spec.fullY;
    const int x0 = std::max(0, dx), x1 = std::min(out.width, dx + data.width);
    for (int y = std::max(0, dy); y < std::min(out.height, dy + data.height); ++y)
        if (x1 > x0) std::copy_n(data.at(x0 - dx, y - dy), std::size_t(x1 - x0) * 4, out.at(x0, y));
    return out;
}

Result<ImageF> loadStored(OpenedFile& f, const ParamSet& ps, const GraphSettings& settings, const std::string& baseDir);
// srgbDecode(v), from a table where v is an 8 or 16-bit sample as the readers give it
// (imagefile::normalisedInteger): the same function's results for each code, looked up only where
// the code's value is exactly v, so the table changes no result; anything else (0 and -0 among
// them: -0 decodes to -0) takes the function.
template <class T>
struct SrgbDecodeTable {
    std::vector<double> key, value;  // per code: its sample, srgbDecode of it
    SrgbDecodeTable() {
        const std::size_t codes = std::size_t(std::numeric_limits<T>::max()) + 1;
        key.resize(codes);
        value.resize(codes);
        for (std::size_t k = 0; k < codes; ++k) {
            key[k] = double(imagefile::normalisedInteger(T(k)));
            value[k] = srgbDecode(key[k]);
        }
    }
    const double* find(double v) const {
        if (!(v > 0.0 && v <= 1.0)) return nullptr;
        const std::size_t k = std::size_t(v * double(key.size() - 1) + 0.5);
        return key[k] == v ? &value[k] : nullptr;
    }
};

double srgbDecodeSample(double v) {
    static const SrgbDecodeTable<std::uint8_t> bytes;
    if (const double* d = bytes.find(v)) return *d;
    static const SrgbDecodeTable<std::uint16_t> words;
    if (const double* d = words.find(v)) return *d;
    return srgbDecode(v);
}

// A stored pixel (RGBA in double) as linear premultiplied: a straight file's colour decoded and
// multiplied by alpha, an associated sRGB file's decoded under its alpha. The whole read and the
// rows of a tile both take it.
void toPremultipliedLinear(double v[4], bool straight, bool srgb) {
    const double a = v[3];
    if (straight) {
        for (int c = 0; c < 3; ++c) v[c] = (srgb ? srgbDecodeSample(v[c]) : v[c]) * a;
    } else if (srgb) {
        // An opaque pixel's v / a is v (a table's code); a translucent one's is not.
        for (int c = 0; c < 3; ++c)
            v[c] = a == 1.0 ? srgbDecodeSample(v[c]) : a > 0 ? srgbDecode(v[c] / a) * a : srgbDecodeSample(v[c]);
    }
}

// The file's own bytes when they are the texture's: RGBA float as stored, premultiplied, no
// transfer, no colour space, the data window the whole image (an uncompressed float TIFF such
// as renderers and other tools write). Else nothing, and the file is decoded.
std::optional<imageio::ReadPixels> mapAsStored(OpenedFile& f, const ParamSet& ps) {
    const imagefile::ImagePart& spec = f.spec;
    const auto& src = f.map.source;
    if (spec.unassociated || f.srgb || !trim(ps.getString("colorspace")).empty() || usesDisplayWindow(ps, spec) ||
        spec.channels.size() != 4 || src != std::array<int, 4>{0, 1, 2, 3})
        return std::nullopt;
    for (imagefile::PixelType t : spec.channelTypes)
        if (t != imagefile::PixelType::Float) return std::nullopt;
    auto m = f.in->mapRgbaFloat(f.subimage);
    if (!m.pixels) return std::nullopt;
    imageio::ReadPixels px;
    px.mapped = m.pixels;
    px.mapping = std::move(m.mapping);
    px.size = {spec.width, spec.height};
    return px;
}

// Half files into a half working format: the stored half bits as they are, RGBA interleaved,
// when they need no conversion (premultiplied, no transfer, no colour space) and every channel
// read is half. Nothing when the file or the reader does not qualify: it is decoded to float.
// The values are the float path's exactly (a half is exact in float, and back).
std::optional<Result<ImageH>> loadStoredHalf(OpenedFile& f, const ParamSet& ps) {
    using imagefile::PixelType;
    const imagefile::ImagePart& spec = f.spec;
    const auto& src = f.map.source;
    if (!f.in->readsHalf() || spec.unassociated || f.srgb || !trim(ps.getString("colorspace")).empty())
        return std::nullopt;
    const auto [chBegin, chEnd] = f.map.span(int(spec.channels.size()));
    for (int c = chBegin; c < chEnd; ++c)  // the span read may hold channels not used
        if (spec.channelTypes[std::size_t(c)] != PixelType::Half) return std::nullopt;
    const int w = spec.width, h = spec.height;
    const std::size_t npix = std::size_t(w) * std::size_t(h);
    ImageH img(w, h, ImageH::NoInit{});  // every channel of every pixel is written below
    auto failed = [&] {
        return Result<ImageH>(inputError(f.path, tidyIoError(stripPathPrefix(f.in->error(), f.path))));
    };
    const bool direct = src[0] >= 0 && src[1] == src[0] + 1 && src[2] == src[0] + 2 && src[3] == src[0] + 3;
    if (direct) {
        if (!f.in->read(f.subimage, src[0], src[0] + 4, PixelType::Half, img.pixels.data())) return failed();
    } else {
        constexpr std::uint16_t kHalfOne = 0x3C00, kHalfZero = 0;
        std::vector<std::uint16_t, PixelAllocator<std::uint16_t>> data;
        const int span = chEnd > chBegin ? chEnd - chBegin : 0;
        if (span) {
            data.resize(npix * std::size_t(span));
            if (!f.in->read(f.subimage, chBegin, chEnd, PixelType::Half, data.data())) return failed();
        }
        for (std::size_t p = 0; p < npix; ++p)
            for (int c = 0; c < 4; ++c)
                img.pixels[p * 4 + std::size_t(c)] = src[c] >= 0
                                                         ? data[p * std::size_t(span) + std::size_t(src[c] - chBegin)]
                                                         : (c == 3 ? kHalfOne : kHalfZero);
    }
    f.in.reset();
    if (usesDisplayWindow(ps, spec)) return placeInDisplay(img, spec);
    return img;
}

// What each byte stands for, exactly as loadStored's double path computes it (bytes normalised
// through float as the readers do, the sRGB curve and a straight file's premultiply in double,
// rounded to float once): the GPU decode through this table gives the same floats. For a half
// texture the floats are rounded to half here, to nearest even as a float upload is: a GPU may
// round a shader's output otherwise (llvmpipe truncates), and a half-exact value has one rounding.
gpu::ByteDecodeTable byteDecodeTable(bool straight, bool srgb, gpu::Format format) {
    constexpr int n = gpu::ByteDecodeTable::kSize;
    gpu::ByteDecodeTable t;
    t.values.resize(std::size_t(n) * (n + 1));
    double v[n], decoded[n];
    for (int b = 0; b < n; ++b) {
        v[b] = double(imagefile::normalisedInteger(std::uint8_t(b)));
        decoded[b] = srgb ? srgbDecode(v[b]) : v[b];
    }
    for (int a = 0; a < n; ++a) {
        for (int c = 0; c < n; ++c) {
            double x = v[c];
            if (straight) x = decoded[c] * v[a];
            else if (srgb) x = v[a] > 0 ? srgbDecode(v[c] / v[a]) * v[a] : decoded[c];
            t.values[std::size_t(c) + std::size_t(n) * std::size_t(a)] = float(x);
        }
        t.values[std::size_t(a) + std::size_t(n) * n] = float(v[a]);
    }
    if (format == gpu::Format::RGBA16F) {
        std::vector<std::uint16_t> halves(t.values.size());
        floatsToHalves(t.values.data(), halves.data(), halves.size());
        halvesToFloats(halves.data(), t.values.data(), halves.size());
    }
    t.key = Hasher().str("byte-decode").i64(straight).i64(srgb).i64(int(format)).digest();
    return t;
}

// byteDecodeTable, built once per kind (a table for an associated sRGB file costs 65536 pow).
const gpu::ByteDecodeTable& sharedByteDecodeTable(bool straight, bool srgb, gpu::Format format) {
    static std::mutex mutex;
    static std::map<std::tuple<bool, bool, int>, std::unique_ptr<gpu::ByteDecodeTable>> tables;
    std::lock_guard lock(mutex);
    auto& t = tables[{straight, srgb, int(format)}];
    if (!t) t = std::make_unique<gpu::ByteDecodeTable>(byteDecodeTable(straight, srgb, format));
    return *t;
}

// 8-bit files (PNG, JPEG, 8-bit TIFF) as their own bytes, RGBA interleaved, for the GPU to decode
// (byteDecodeTable), when the reader gives bytes, every channel read is 8-bit and no OCIO
// conversion follows. A missing colour channel is byte 0 and a missing alpha 255, which decode to
// the 0 and 1 of the float path. Nothing when the file does not qualify: it is decoded to float.
// The span of channels read [begin, end) where the file qualifies (also the plan's
// NodeType::comesAsBytes, from the header alone).
std::optional<std::pair<int, int>> storedBytesSpan(const OpenedFile& f, const ParamSet& ps) {
    const imagefile::ImagePart& spec = f.spec;
    if (!f.in->readsBytes() || !trim(ps.getString("colorspace")).empty()) return std::nullopt;
    const auto [chBegin, chEnd] = f.map.span(int(spec.channels.size()));
    if (chEnd <= chBegin) return std::nullopt;
    for (int c = chBegin; c < chEnd; ++c)  // the span read may hold channels not used
        if (spec.channelTypes[std::size_t(c)] != imagefile::PixelType::UInt8) return std::nullopt;
    return std::pair{chBegin, chEnd};
}

std::optional<Result<imageio::ReadPixels>> loadStoredBytes(OpenedFile& f, const ParamSet& ps, gpu::Format format) {
    using imagefile::PixelType;
    const imagefile::ImagePart& spec = f.spec;
    const auto& src = f.map.source;
    const auto qualifies = storedBytesSpan(f, ps);
    if (!qualifies) return std::nullopt;
    const auto [chBegin, chEnd] = *qualifies;
    const int w = spec.width, h = spec.height, span = chEnd - chBegin;
    const std::size_t npix = std::size_t(w) * std::size_t(h);
    ImageU8 img(w, h, ImageU8::NoInit{});  // every channel of every pixel is written below
    auto failed = [&] {
        return Result<imageio::ReadPixels>(inputError(f.path, tidyIoError(stripPathPrefix(f.in->error(), f.path))));
    };
    const bool direct = span == 4 && src == std::array<int, 4>{chBegin, chBegin + 1, chBegin + 2, chBegin + 3};
    if (direct) {
        if (!f.in->read(f.subimage, chBegin, chEnd, PixelType::UInt8, img.pixels.data())) return failed();
    } else {
        std::vector<std::uint8_t, PixelAllocator<std::uint8_t>> data(npix * std::size_t(span));
        if (!f.in->read(f.subimage, chBegin, chEnd, PixelType::UInt8, data.data())) return failed();
        for (std::size_t p = 0; p < npix; ++p)
            for (int c = 0; c < 4; ++c)
                img.pixels[p * 4 + std::size_t(c)] =
                    src[c] >= 0 ? data[p * std::size_t(span) + std::size_t(src[c] - chBegin)] : (c == 3 ? 255 : 0);
    }
    f.in.reset();
    imageio::ReadPixels px;
    px.bytes = usesDisplayWindow(ps, spec) ? placeInDisplay(img, spec) : std::move(img);
    px.size = px.bytes.size();
    px.decode = &sharedByteDecodeTable(spec.unassociated, f.srgb, format);
    return px;
}

// What the read node uploads: the mapped file where it can be, an 8-bit file's bytes, half bits
// for a half texture where they need no conversion, else the decoded float image (forUpload
// false: always that).
Result<imageio::ReadPixels> loadPixels(const ParamSet& ps, const GraphSettings& settings, const std::string& baseDir,
                                       bool forUpload = true) {
    PhaseScope phase(Phase::Decode);
    auto opened = openHeader(ps, settings, baseDir);
    if (!opened.ok()) return opened.error();
    if (forUpload) {
        if (auto mapped = mapAsStored(*opened, ps)) return std::move(*mapped);
        if (auto bytes = loadStoredBytes(*opened, ps, settings.format)) return std::move(*bytes);
        if (settings.format == gpu::Format::RGBA16F)
            if (auto half = loadStoredHalf(*opened, ps)) {
                if (!half->ok()) return half->error();
                imageio::ReadPixels px;
                px.half = std::move(**half);
                px.size = px.half.size();
                return px;
            }
    }
    auto img = loadStored(*opened, ps, settings, baseDir);
    if (!img.ok()) return img.error();
    imageio::ReadPixels px;
    px.image = usesDisplayWindow(ps, opened->spec) ? placeInDisplay(*img, opened->spec) : std::move(*img);
    px.size = px.image.size();
    return px;
}

// Header, then pixels: the file's values as linear premultiplied RGBA in float, in the display
// window unless the node asks for the data window.
Result<ImageF> loadImage(const ParamSet& ps, const GraphSettings& settings, const std::string& baseDir) {
    auto px = loadPixels(ps, settings, baseDir, /*forUpload=*/false);
    if (!px.ok()) return px.error();
    return std::move(px->image);
}

// The data window's pixels.
Result<ImageF> loadStored(OpenedFile& f, const ParamSet& ps, const GraphSettings& settings,
                          const std::string& baseDir) {
    const imagefile::ImagePart& spec = f.spec;

    // Read only the span of channels used (a multi-layer EXR may hold many more). Plain ints, not
    // a structured binding: a lambda below captures them (clang 14 refuses a binding's capture).
    const std::pair<int, int> channels = f.map.span(int(spec.channels.size()));
    const int chBegin = channels.first, chEnd = channels.second;

    const int w = spec.width, h = spec.height;
    const std::size_t npix = std::size_t(w) * h;
    // The stored colour is straight where the reader says so (PNG, unassociated TIFF); EXR and
    // associated TIFF are premultiplied already.
    const bool straight = spec.unassociated;
    const std::string colorspace = trim(ps.getString("colorspace"));

    // The hot path of EXR sequences: half/float premultiplied data taken as it is. Half and
    // float are exact in float, so decoding straight to float into the final image gives the
    // same bits as the double path below, without a double buffer and two conversions. Four
    // contiguous channels (R,G,B,A in file order) are decoded into the image itself; otherwise
    // into a float span that is then shuffled.
    using imagefile::PixelType;
    const bool exactInFloat = spec.type == PixelType::Half || spec.type == PixelType::Float;
    bool channelsExact = true;
    for (PixelType t : spec.channelTypes)
        channelsExact = channelsExact && (t == PixelType::Half || t == PixelType::Float);
    if (exactInFloat && channelsExact && !straight && !f.srgb && colorspace.empty()) {
        ImageF img(w, h, ImageF::NoInit{});  // every channel of every pixel is written below
        const auto& src = f.map.source;
        const bool direct = src[0] >= 0 && src[1] == src[0] + 1 && src[2] == src[0] + 2 && src[3] == src[0] + 3;
        if (direct) {
            if (!f.in->read(f.subimage, src[0], src[0] + 4, PixelType::Float, img.pixels.data()))
                return inputError(f.path, tidyIoError(stripPathPrefix(f.in->error(), f.path)));
        } else {
            std::vector<float, PixelAllocator<float>> data;  // the reader writes every sample
            int span = 0;
            if (chEnd > chBegin) {
                span = chEnd - chBegin;
                data.resize(npix * span);
                if (!f.in->read(f.subimage, chBegin, chEnd, PixelType::Float, data.data()))
                    return inputError(f.path, tidyIoError(stripPathPrefix(f.in->error(), f.path)));
            }
            for (std::size_t p = 0; p < npix; ++p) {
                float* out = &img.pixels[p * 4];
                for (int c = 0; c < 4; ++c) {
                    const int s = src[c];
                    out[c] = s >= 0 ? data[p * span + (s - chBegin)] : (c == 3 ? 1.0f : 0.0f);
                }
            }
        }
        f.in.reset();
        return img;
    }

    // The samples are widened to double for the conversions below. A reader hands an 8/16-bit
    // sample scaled in float and a double read takes that float as it is (imagefile::
    // normalisedInteger), and half and float are exact in float: such spans are read as float,
    // half the memory (and page faults) of a double buffer, to the same values. Others (double,
    // 32-bit and signed integers) are read as double.
    bool floatExact = true;
    for (int c = chBegin; c < chEnd; ++c) {
        const PixelType t = spec.channelTypes[std::size_t(c)];
        floatExact = floatExact &&
                     (t == PixelType::UInt8 || t == PixelType::UInt16 || t == PixelType::Half || t == PixelType::Float);
    }
    const int span = std::max(0, chEnd - chBegin);
    std::vector<float, PixelAllocator<float>> floats;     // the reader writes every sample
    std::vector<double, PixelAllocator<double>> doubles;  // of one of these
    if (span) {
        const bool ok = floatExact ? (floats.resize(npix * std::size_t(span)),
                                      f.in->read(f.subimage, chBegin, chEnd, PixelType::Float, floats.data()))
                                   : (doubles.resize(npix * std::size_t(span)),
                                      f.in->read(f.subimage, chBegin, chEnd, PixelType::Double, doubles.data()));
        if (!ok) return inputError(f.path, tidyIoError(stripPathPrefix(f.in->error(), f.path)));
    }
    f.in.reset();

    // Pixel p's stored values through the transfer and premultiply, in double, into `out`.
    const auto decode = [&](std::size_t p, auto* out) {
        const std::size_t at = p * std::size_t(span);
        double v[4];
        for (int c = 0; c < 4; ++c) {
            const int s = f.map.source[c];
            v[c] = s < 0        ? (c == 3 ? 1.0 : 0.0)
                   : floatExact ? double(floats[at + std::size_t(s - chBegin)])
                                : doubles[at + std::size_t(s - chBegin)];
        }
        toPremultipliedLinear(v, straight, f.srgb);
        for (int c = 0; c < 4; ++c) out[c] = decltype(+*out)(v[c]);
    };
    if (colorspace.empty()) {
        // Rounded to float once, as below, without a double image (twice the float image's size).
        ImageF img(w, h, ImageF::NoInit{});  // every channel of every pixel is written below
        for (std::size_t p = 0; p < npix; ++p) decode(p, &img.pixels[p * 4]);
        return img;
    }
    ImageD img(w, h, ImageD::NoInit{});
    for (std::size_t p = 0; p < npix; ++p) decode(p, &img.pixels[p * 4]);
    // The colour space conversion works in double and the result is rounded to float once.
    Status cs = convertColour(img, colorspace, true, settings, baseDir);
    if (!cs.ok()) return Error(cs.error().kind, f.path + ": " + cs.error().message);
    return img.cast<float>();
}

// What of the data window a rect of the read's value (in readSize's coordinates) covers, with
// its rows' samples: full-width rows [d0, d1) of channels [chBegin, chEnd) as floats, `span` a
// pixel, through the node's band (core/RowBand.h).
struct RectSamples {
    int dx = 0, dy = 0;  // the data window's place in the value
    int d0 = 0, d1 = 0, c0 = 0, c1 = 0, chBegin = 0, chEnd = 0, span = 0;
    const float* data = nullptr;
    bool empty() const { return d1 <= d0 || c1 <= c0; }
};

// Nothing where the reader has no rows to read (the whole image is read instead).
std::optional<Result<RectSamples>> rectSamples(OpenedFile& f, const ParamSet& ps, Rect rect, imagefile::RowBand& band) {
    const imagefile::ImagePart& spec = f.spec;
    RectSamples s;
    std::tie(s.chBegin, s.chEnd) = f.map.span(int(spec.channels.size()));
    if (usesDisplayWindow(ps, spec)) s.dx = spec.x - spec.fullX, s.dy = spec.y - spec.fullY;
    s.d0 = std::max(0, rect.y - s.dy), s.d1 = std::min(spec.height, rect.y1() - s.dy);
    s.c0 = std::max(0, rect.x - s.dx), s.c1 = std::min(spec.width, rect.x1() - s.dx);
    s.span = std::max(0, s.chEnd - s.chBegin);
    if (s.empty() || s.span == 0) return Result<RectSamples>(s);
    const std::size_t rowFloats = std::size_t(spec.width) * std::size_t(s.span);
    s.data = band.rows(f.subimage, s.chBegin, s.chEnd, s.d0, s.d1, rowFloats, [&](int y0, int y1, float* out) {
        return f.in->readRows(f.subimage, s.chBegin, s.chEnd, y0, y1, out);
    });
    if (!s.data) {
        if (f.in->error().empty()) return std::nullopt;
        return Result<RectSamples>(inputError(f.path, tidyIoError(stripPathPrefix(f.in->error(), f.path))));
    }
    return Result<RectSamples>(s);
}

// The pixels of `rect` (in the value's coordinates, of readSize: the display window, or the data
// window) of the read's value, for a region-sized texture (a tile: TextureRef::stored) that needs
// only those: the values loadStored and placeInDisplay give there (half and float as stored;
// integer samples, straight alpha, the sRGB curve and a colour space through the same double
// path, per pixel), through a reader that reads rows (EXR, TIFF, PNG, JPEG): the rect's rows are
// read whole across into `band` (or taken from it where the node's last tile read them), only its
// columns converted. Nothing where the reader cannot: the whole image is read instead.
std::optional<Result<ImageF>> loadValueRect(OpenedFile& f, const ParamSet& ps, const GraphSettings& settings,
                                            const std::string& baseDir, Rect rect, imagefile::RowBand& band) {
    using imagefile::PixelType;
    const imagefile::ImagePart& spec = f.spec;
    const auto& src = f.map.source;
    auto got = rectSamples(f, ps, rect, band);
    if (!got) return std::nullopt;
    if (!got->ok()) return Result<ImageF>(got->error());
    // Plain copies: lambdas below use them (clang before 16 does not capture structured bindings).
    const RectSamples& rs = **got;
    const int dx = rs.dx, dy = rs.dy, d0 = rs.d0, d1 = rs.d1, c0 = rs.c0, c1 = rs.c1, chBegin = rs.chBegin,
              span = rs.span;
    const float* data = rs.data;
    ImageF img(rect.w, rect.h, 0.0f);  // transparent where the data window has nothing
    if (got->value().empty()) return Result<ImageF>(std::move(img));
    const int rows = d1 - d0, columns = c1 - c0;
    // Sample c of data pixel (row, x), row counted from d0.
    auto sample = [&](int row, int x, int c) {
        const std::size_t p = std::size_t(row) * std::size_t(spec.width) + std::size_t(x);
        return src[c] >= 0 ? data[p * std::size_t(span) + std::size_t(src[c] - chBegin)] : (c == 3 ? 1.0f : 0.0f);
    };
    // Where data pixel (row, x) lands in `img`.
    auto place = [&](int row, int x) {
        return img.pixels.data() +
               (std::size_t(d0 + row + dy - rect.y) * std::size_t(rect.w) + std::size_t(x + dx - rect.x)) * 4;
    };
    const bool straight = spec.unassociated;
    const std::string colorspace = trim(ps.getString("colorspace"));
    bool exact = spec.type == PixelType::Half || spec.type == PixelType::Float;
    for (PixelType t : spec.channelTypes) exact = exact && (t == PixelType::Half || t == PixelType::Float);
    if (exact && !straight && !f.srgb && colorspace.empty()) {  // loadStored's hot path: as stored
        for (int r = 0; r < rows; ++r)
            for (int x = c0; x < c1; ++x) {
                float* out = place(r, x);
                for (int c = 0; c < 4; ++c) out[c] = sample(r, x, c);
            }
        return Result<ImageF>(std::move(img));
    }
    // loadStored's double path on these pixels (a float sample is what a double read gives).
    ImageD conv(columns, rows);
    for (int r = 0; r < rows; ++r)
        for (int x = c0; x < c1; ++x) {
            double v[4];
            for (int c = 0; c < 4; ++c) v[c] = double(sample(r, x, c));
            toPremultipliedLinear(v, straight, f.srgb);
            double* to = &conv.pixels[(std::size_t(r) * std::size_t(columns) + std::size_t(x - c0)) * 4];
            for (int c = 0; c < 4; ++c) to[c] = v[c];
        }
    if (Status cs = convertColour(conv, colorspace, true, settings, baseDir); !cs.ok())
        return Result<ImageF>(Error(cs.error().kind, f.path + ": " + cs.error().message));
    for (int r = 0; r < rows; ++r)
        for (int x = c0; x < c1; ++x) {
            float* out = place(r, x);
            const double* in = &conv.pixels[(std::size_t(r) * std::size_t(columns) + std::size_t(x - c0)) * 4];
            for (int c = 0; c < 4; ++c) out[c] = float(in[c]);
        }
    return Result<ImageF>(std::move(img));
}

// The same rect as its 8-bit samples, RGBA (a missing colour channel 0, a missing alpha 255, as
// loadStoredBytes), where the file qualifies for the GPU's byte decode (storedBytesSpan): the
// texture then takes them through byteDecodeTable, as an untiled read does, instead of a double
// conversion on the host. Each sample goes back to its byte exactly (normalisedInteger's inverse,
// checked); nothing where one does not, or where the reader has no rows.
std::optional<Result<ImageU8>> loadValueRectBytes(OpenedFile& f, const ParamSet& ps, Rect rect,
                                                  imagefile::RowBand& band) {
    if (!storedBytesSpan(f, ps)) return std::nullopt;
    const auto& src = f.map.source;
    auto got = rectSamples(f, ps, rect, band);
    if (!got) return std::nullopt;
    if (!got->ok()) return Result<ImageU8>(got->error());
    const RectSamples& s = **got;
    ImageU8 img(rect.w, rect.h);  // 0: transparent where the data window has nothing
    if (s.empty()) return Result<ImageU8>(std::move(img));
    const std::size_t width = std::size_t(f.spec.width), span = std::size_t(s.span);
    for (int r = s.d0; r < s.d1; ++r) {
        const float* row = s.data + std::size_t(r - s.d0) * width * span;
        std::uint8_t* out =
            img.pixels.data() +
            (std::size_t(r + s.dy - rect.y) * std::size_t(rect.w) + std::size_t(s.c0 + s.dx - rect.x)) * 4;
        for (int x = s.c0; x < s.c1; ++x, out += 4)
            for (int c = 0; c < 4; ++c) {
                if (src[c] < 0) {
                    out[c] = c == 3 ? 255 : 0;
                    continue;
                }
                const float v = row[std::size_t(x) * span + std::size_t(src[c] - s.chBegin)];
                const long b = std::lrint(v * 255.0f);
                if (b < 0 || b > 255 || imagefile::normalisedInteger(std::uint8_t(b)) != v) return std::nullopt;
                out[c] = std::uint8_t(b);
            }
    }
    return Result<ImageU8>(std::move(img));
}

NodeType makeReadType() {
    NodeType t;
    t.name = "read";
    t.family = "image";
    t.description = "Reads an image file (PNG, TIFF, EXR, JPEG, ...) as linear premultiplied RGBA";
    t.version = 2;  // 2: EXR display windows (window = display)
    t.inputs = {};
    t.outputs = {"out"};
    t.params = {
        pathParam("path", "",
                  "image file to read: EXR, TIFF, PNG or JPEG, known by its first bytes; relative paths resolve "
                  "against the graph file's folder"),
        stringParam("channels", "",
                    "empty: R,G,B,A when present (one channel is replicated to RGB, missing alpha is 1); "
                    "or up to 4 comma-separated file channels mapped to R,G,B,A, e.g. diffuse.R,diffuse.G,diffuse.B"),
        enumParam("transfer", "auto", {"auto", "linear", "srgb"},
                  "how stored colour maps to linear: auto = srgb for 8/16-bit integer files, linear for half/float"),
        stringParam("layer", "",
                    "a layer by name instead of channels: \"diffuse\" reads diffuse.R/G/B(/A) (also .X/.Y/.Z, "
                    ".r/.g/.b/.a; one channel is replicated; a lone channel named like the layer, e.g. Z, too), "
                    "searching every part of a multi-part file"),
        stringParam("part", "",
                    "the part (subimage) of a multi-part EXR by name; empty: subimage if set, else the "
                    "first part holding the channels or layer asked for"),
        intParam("subimage", 0, 0.0, std::nullopt, "subimage (part) of a multi-part file by index"),
        stringParam("colorspace", "",
                    "OCIO colour space of the file, converted to the working space (the config's scene_linear "
                    "role; config: graph setting ocio_config / --ocio, else $OCIO); empty: no conversion. With a "
                    "colour space, transfer auto does no sRGB decoding of its own"),
        enumParam("window", "display", {"display", "data"},
                  "display: the file's display window (EXR's full frame), the stored pixels placed where their data "
                  "window sits in it, transparent elsewhere, overscan cut; data: the stored pixels alone, their "
                  "top-left as pixel 0,0. The same for files whose windows agree"),
    };
    // An upload: exact in float; half rounds to 11 significant bits (< 1e-3 for values <= 1).
    t.toleranceFloat = 0.0;
    t.toleranceHalf = 1e-3;

    // Header only: this runs at plan time, before any GL. The size is the display window (EXR's
    // full frame: a crop's data window lands where it was, overscan is cut), or with window =
    // data the stored pixels alone, the data window's top-left pixel becoming pixel (0,0).
    t.outputSizes = [](const SizeContext& ctx) -> Result<std::vector<Size>> {
        auto f = openHeader(ctx.params, ctx.settings, ctx.baseDir);
        if (!f.ok()) return f.error();
        if (const std::string cs = trim(ctx.params.getString("colorspace")); !cs.empty()) {
            auto proc = ioProcessor(cs, true, ctx.settings, ctx.baseDir);  // a bad name fails at validation
            if (!proc.ok()) return Error(proc.error().kind, f->path + ": " + proc.error().message);
        }
        return std::vector<Size>{readSize(ctx.params, f->spec)};
    };

    t.comesAsBytes = [](const SizeContext& ctx) {
        auto f = openHeader(ctx.params, ctx.settings, ctx.baseDir);
        return f.ok() && storedBytesSpan(*f, ctx.params).has_value();
    };

    // The params say which file; this says which version of it, so an edit on disk (new size or
    // new mtime) gives a new hash and a stale cached texture is never reused.
    t.hashExtra = [](const ParamSet& ps, const GraphSettings& settings, const std::string& baseDir, Hasher& h) {
        hashColorConfig(ps.getString("colorspace"), settings, baseDir, h);
        const std::string& param = ps.getString("path");
        if (param.empty()) return;
        // The expanded file: a sequence read is frame-dependent, a static read is not.
        std::string resolved = imageio::nodeFilePath(ps, settings, baseDir);
        h.str(resolved);
        if (!allowedToRead(settings, resolved, "path").ok()) return;  // never looked at: the node reports it
        std::error_code ec;
        auto size = fs::file_size(resolved, ec);
        h.u64(ec ? ~std::uint64_t(0) : std::uint64_t(size));
        auto mtime = fs::last_write_time(resolved, ec);
        h.i64(ec ? std::int64_t(-1) : std::int64_t(mtime.time_since_epoch().count()));
    };
    // A path with a frame pattern (core/FramePattern.h) reads another file at every frame.
    t.timeVarying = [](const ParamSet& ps) { return hasFramePattern(ps.getString("path")); };

    t.gpu = [](NodeGpuContext& ctx) -> Status {
        // Sequences: the file may have been decoded already on an I/O thread (AsyncIO.h).
        std::optional<Result<imageio::ReadPixels>> pre;
        if (imageio::AsyncIO* io = ctx.services().lent<imageio::AsyncIO>())
            pre = io->takePrefetched(ctx.nodeId(), ctx.params(), ctx.settings(), ctx.baseDir());
        // A region-sized output (a tile): only the rows it stores are read, where the file allows,
        // through the reader the node's last tile left open (OpenRowReaders).
        if (const gpu::TextureRef target = ctx.output(0); !pre && target.partial()) {
            PhaseScope phase(Phase::Decode);
            OpenRowReaders& open = ctx.services().cache<OpenRowReaders>();
            const std::string stamp = fileStamp(nodeFilePath(ctx.params(), ctx.settings(), ctx.baseDir()));
            std::unique_ptr<imagefile::ImageReader> kept;
            imagefile::RowBand band;
            {
                std::lock_guard lock(open.mutex);
                auto it = open.readers.find(ctx.nodeId());
                if (it != open.readers.end() && it->second.stamp == stamp) {
                    kept = std::move(it->second.reader);
                    band = std::move(it->second.band);
                }
                if (it != open.readers.end()) open.readers.erase(it);
            }
            auto opened = openHeader(ctx.params(), ctx.settings(), ctx.baseDir(), &kept);
            if (!opened.ok()) return opened.error();
            if (!(readSize(ctx.params(), opened->spec) == target.size))
                return inputError(opened->path, "file changed size since the graph was planned");
            const Rect r = target.stored;
            auto keep = [&] {
                if (stamp.empty()) return;
                std::lock_guard lock(open.mutex);
                // Open files stay well within the process's limit: a graph of more reads than
                // kKept opens the rest per tile, as before.
                if (open.readers.size() < OpenRowReaders::kKept || open.readers.count(ctx.nodeId()))
                    open.readers[ctx.nodeId()] = {stamp, std::move(opened->in), std::move(band)};
            };
            // The rect's pixels, each the texture's whole: an 8-bit file's bytes decoded on the
            // GPU as an untiled read decodes them, else floats.
            if (auto bytes = loadValueRectBytes(*opened, ctx.params(), r, band)) {
                if (!bytes->ok()) return bytes->error();
                const bool straight = opened->spec.unassociated, srgb = opened->srgb;
                keep();
                return ctx.uploadRgba8(target.allocated(), (*bytes)->pixels.data(),
                                       sharedByteDecodeTable(straight, srgb, ctx.settings().format));
            }
            if (auto rows = loadValueRect(*opened, ctx.params(), ctx.settings(), ctx.baseDir(), r, band)) {
                if (!rows->ok()) return rows->error();
                keep();
                return ctx.upload(target.allocated(), **rows);
            }
            // No rows to read (an interlaced PNG, a format of the OpenImageIO module): decoded
            // whole once for the frame and kept for the node's other tiles, not once per tile.
            // The file at this frame, and what its pixels are made with (params, the OCIO config).
            std::string key = stamp + "\n" + std::to_string(ctx.settings().frame) + "\n" + ctx.settings().ocioConfig;
            for (const char* param : {"channels", "transfer", "layer", "part", "subimage", "colorspace", "window"})
                key += "\n" + paramValueToString(ctx.params().get(param));
            std::shared_ptr<const ReadPixels> whole;
            {
                std::lock_guard lock(open.mutex);
                auto it = open.wholes.find(ctx.nodeId());
                if (it != open.wholes.end() && it->second.first == key) whole = it->second.second;
                else if (it != open.wholes.end()) open.wholes.erase(it);  // another file's or frame's
            }
            if (!whole) {
                auto px = loadPixels(ctx.params(), ctx.settings(), ctx.baseDir());
                if (!px.ok()) return px.error();
                whole = std::make_shared<const ReadPixels>(std::move(*px));
                if (!stamp.empty()) {
                    std::lock_guard lock(open.mutex);
                    open.wholes[ctx.nodeId()] = {key, whole};
                }
            }
            return uploadReadPixels(ctx, *whole);
        }
        auto px = pre ? std::move(*pre) : loadPixels(ctx.params(), ctx.settings(), ctx.baseDir());
        if (!px.ok()) return px.error();
        return uploadReadPixels(ctx, *px);
    };

    t.cpu = [](const NodeCpuContext& ctx) -> Result<std::vector<ImageD>> {
        auto img = loadImage(ctx.params, ctx.settings, ctx.baseDir);
        if (!img.ok()) return img.error();
        std::vector<ImageD> out;
        out.push_back(img->cast<double>());
        return out;
    };
    t.exercise.params = {{"path", std::string("graphs/assets/checker.png")}};
    return t;
}

Result<ReadPixels> loadReadNode(const ParamSet& params, const GraphSettings& settings, const std::string& baseDir) {
    return loadPixels(params, settings, baseDir);
}

}  // namespace gouache::imageio
