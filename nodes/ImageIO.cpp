// The image family: `read` (a file → one premultiplied RGBA value) and `write` (a sink that
// encodes its input into a file, atomically).
//
// Colour and alpha conventions
// ----------------------------
// Inside Gouache every value is linear, premultiplied (associated) RGBA, row 0 = top row. Files
// are converted at the boundary, and only there:
//
//  * Reading. Files are read through core/ImageFile.h (EXR by OpenEXR, the rest by OpenImageIO
//    with the hint oiio:UnassociatedAlpha=1), which hands back the stored numbers untouched:
//    straight colour for PNG and unassociated TIFF (ImagePart::unassociated), premultiplied colour
//    for EXR and associated TIFF.
//      - transfer "srgb" (the default for uint8/uint16 files) decodes the exact piecewise sRGB
//        curve on straight colour: straight files are decoded and then premultiplied; files that
//        are already premultiplied are un-premultiplied, decoded and re-premultiplied (pixels
//        with alpha <= 0 are decoded as they are, so additive light survives).
//      - transfer "linear" (the default for half/float files) leaves colour as stored; straight
//        files are premultiplied, premultiplied files (EXR) are passed through bit for bit.
//  * Writing. The input is premultiplied linear.
//      - Integer datatypes (except in EXR, which is premultiplied by definition) and PNG store
//        straight alpha: colour is un-premultiplied (alpha <= 0 gives colour 0), sRGB-encoded
//        when transfer is srgb, and the part is marked unassociated so that OIIO does not
//        un-premultiply a second time. Clamping and rounding to the integer type happen in
//        the codec's conversion (OpenImageIO's).
//      - Half/float in EXR, TIFF and the like store premultiplied values unchanged (an explicit
//        transfer=srgb encodes the un-premultiplied colour and re-premultiplies it).
//      - Formats without alpha (JPEG) get 3 channels holding the premultiplied colour, i.e. the
//        image composited over black, which is what a viewer shows for the premultiplied value;
//        un-premultiplying first would turn soft edges into hard opaque fringes.
//
// The fp64 reference of `read` is the very float image the GPU path uploads, converted to
// double: the file is the truth, and this keeps toleranceFloat at 0 (the arithmetic itself is
// done in double precision and rounded once to float).
#include <nlohmann/json.hpp>

#include <algorithm>
#include <atomic>
#include <array>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <system_error>
#include <vector>

#include "core/AtomicFile.h"
#include "core/ColorMath.h"
#include "core/DateStamp.h"
#include "core/HalfFloat.h"
#include "core/Hash.h"
#include "core/ImageFile.h"
#include "core/Phases.h"
#include "graph/Graph.h"
#include "nodes/Nodes.h"
#include "core/FramePattern.h"
#include "nodes/imageio/AsyncIO.h"
#include "nodes/imageio/SrgbToBytes.h"
#include "nodes/color/Ocio.h"

#ifndef GOUACHE_VERSION
#define GOUACHE_VERSION "unknown"
#endif

namespace gouache {

namespace fs = std::filesystem;

namespace {

// Transfer curves: srgbDecode / srgbEncode from core/ColorMath.h.

std::string trim(const std::string& s) {
    std::size_t b = s.find_first_not_of(" \t");
    if (b == std::string::npos) return {};
    std::size_t e = s.find_last_not_of(" \t");
    return s.substr(b, e - b + 1);
}

std::string lower(std::string s) {
    for (char& c : s) c = char(std::tolower(static_cast<unsigned char>(c)));
    return s;
}

// Codec messages can span lines and mention the temporary file; errors are one line and name the
// file the user asked for.
std::string tidyIoError(std::string msg, const std::string& tmpPath = {}, const std::string& finalPath = {}) {
    if (!tmpPath.empty()) {
        for (std::size_t pos = msg.find(tmpPath); pos != std::string::npos; pos = msg.find(tmpPath, pos)) {
            msg.replace(pos, tmpPath.size(), finalPath);
            pos += finalPath.size();
        }
    }
    for (char& c : msg)
        if (c == '\n' || c == '\r') c = ' ';
    msg = trim(msg);
    return msg.empty() ? "unknown image I/O error" : msg;
}

// The codecs' messages start with the path they were given; ours add it themselves.
std::string stripPathPrefix(const std::string& msg, const std::string& path) {
    const std::string prefix = path + ": ";
    return msg.compare(0, prefix.size(), prefix) == 0 ? msg.substr(prefix.size()) : msg;
}

Error inputError(const std::string& path, const std::string& what) {
    return Error(ErrorKind::Input, path + ": " + what);
}

Error writeError(const std::string& path, const std::string& what) {
    return Error(ErrorKind::Write, path + ": " + what);
}

// ---------------------------------------------------------------------------------------------
// Colour spaces (the `colorspace` param of read and the writers)
//
// The working space is the config's scene_linear role. read converts colorspace → scene_linear
// after decoding the file, the writers scene_linear → colorspace before encoding; empty means no
// conversion. The config is the graph setting ocio_config (`gouache render --ocio`), else $OCIO.
// The conversion runs on the CPU with OCIO's CPU processor (the pixels pass through the CPU on
// their way to or from the file anyway), on un-premultiplied colour where alpha > 0 (pixels with
// alpha <= 0 pass unchanged), like the `ocio` node.

struct IoConfig {
    std::string path;  // empty: none given
    std::string from;
    std::optional<std::string> refused;  // the sandbox's reason (core/PathPolicy.h): never opened
};

IoConfig chooseIoConfig(const GraphSettings& settings, const std::string& baseDir) {
    if (!settings.ocioConfig.empty()) {
        IoConfig c{resolvePath(baseDir, settings.ocioConfig), "graph setting 'ocio_config'", std::nullopt};
        if (settings.paths) c.refused = settings.paths->refuseRead(c.path);
        return c;
    }
    // $OCIO is the operator's, not the graph's: the sandbox leaves it alone.
    if (const char* env = std::getenv("OCIO"); env && *env) return {env, "$OCIO", std::nullopt};
    return {};
}

struct IoConfigStamp {
    std::uintmax_t size = 0;
    std::int64_t mtime = 0;
    bool operator==(const IoConfigStamp&) const = default;
};

std::optional<IoConfigStamp> stampFile(const std::string& path) {
    std::error_code ec;
    if (!fs::is_regular_file(path, ec)) return std::nullopt;
    IoConfigStamp s;
    s.size = fs::file_size(path, ec);
    auto t = fs::last_write_time(path, ec);
    s.mtime = ec ? -1 : std::int64_t(t.time_since_epoch().count());
    return s;
}

std::string oneLine(std::string s) {
    for (char& c : s)
        if (c == '\n' || c == '\r') c = ' ';
    return s;
}

// The shared config cache (nodes/color/Ocio.h), reloaded when the file changes.
Result<color::OCIO::ConstConfigRcPtr> loadIoConfig(const IoConfig& choice) {
    return color::loadConfigFile(choice.path, "OCIO config '" + choice.path + "' (from " + choice.from + ")");
}

// The processor between `colorspace` and the working space (toWorking: file → working).
Result<color::OCIO::ConstProcessorRcPtr> ioProcessor(const std::string& colorspace, bool toWorking,
                                                     const GraphSettings& settings, const std::string& baseDir) {
    const IoConfig choice = chooseIoConfig(settings, baseDir);
    if (choice.refused) return Error(ErrorKind::Forbidden, "/settings/ocio_config: " + *choice.refused);
    if (choice.path.empty())
        return Error(ErrorKind::Input, "colorspace \"" + colorspace +
                                           "\" needs an OCIO config: set ocio_config in the graph, pass --ocio, or set $OCIO");
    auto cfg = loadIoConfig(choice);
    if (!cfg.ok()) return cfg.error();
    try {
        if (!(*cfg)->getColorSpace(colorspace.c_str())) {
            std::string spaces;
            for (int i = 0; i < (*cfg)->getNumColorSpaces(); ++i)
                spaces += std::string(i ? ", " : "") + (*cfg)->getColorSpaceNameByIndex(i);
            return Error(ErrorKind::InvalidGraph, "colorspace \"" + colorspace + "\" is not a colour space of " +
                                                      choice.path + " (it has " + spaces + ")");
        }
        if (!(*cfg)->getColorSpace(color::OCIO::ROLE_SCENE_LINEAR))
            return Error(ErrorKind::InvalidGraph, choice.path + " has no scene_linear role (the working space)");
        return toWorking ? (*cfg)->getProcessor(colorspace.c_str(), color::OCIO::ROLE_SCENE_LINEAR)
                         : (*cfg)->getProcessor(color::OCIO::ROLE_SCENE_LINEAR, colorspace.c_str());
    } catch (const std::exception& e) {
        return Error(ErrorKind::Input, choice.path + ": " + oneLine(e.what()));
    }
}

// Part of the hash of a node with a colorspace: which config, which version of it.
void hashColorConfig(const std::string& colorspace, const GraphSettings& settings, const std::string& baseDir,
                     Hasher& h) {
    if (trim(colorspace).empty()) return;
    const IoConfig choice = chooseIoConfig(settings, baseDir);
    h.str("ocio").str(choice.path);
    if (choice.refused) return;  // never looked at: the node reports it
    auto st = stampFile(choice.path);
    h.u64(st ? std::uint64_t(st->size) : ~std::uint64_t(0)).i64(st ? st->mtime : -1);
    if (st)
        if (auto cfg = loadIoConfig(choice); cfg.ok()) {
            try {
                h.str((*cfg)->getCacheID());
            } catch (const std::exception& e) {
                h.str(e.what());
            }
        }
    h.str(color::OCIO::GetVersion());
}

// Converts premultiplied pixels in place (nothing when colorspace is empty).
Status convertColour(ImageD& img, const std::string& colorspace, bool toWorking, const GraphSettings& settings,
                     const std::string& baseDir) {
    if (trim(colorspace).empty()) return {};
    auto proc = ioProcessor(trim(colorspace), toWorking, settings, baseDir);
    if (!proc.ok()) return proc.error();
    return color::ocioApplyCpu(*proc, img, true);
}

// ---------------------------------------------------------------------------------------------
// read

// Which file channel feeds each of R, G, B, A (-1: a constant, 0 for colour and 1 for alpha).
struct ChannelMap {
    std::array<int, 4> source{-1, -1, -1, -1};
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
        return Error(ErrorKind::InvalidGraph, path + ": channels \"" + channels +
                                                  "\" names more than 4 channels (they map to R,G,B,A)");
    for (const auto& n : names)
        if (n.empty()) return Error(ErrorKind::InvalidGraph, path + ": channels \"" + channels + "\" has an empty name");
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

bool isIntegerFormat(imagefile::PixelType t) { return imagefile::isSmallInteger(t); }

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

Result<OpenedFile> openHeader(const ParamSet& ps, const GraphSettings& settings, const std::string& baseDir) {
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
    f.in = imagefile::openImage(f.path, openError);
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
        if (candidates.empty()) return inputError(f.path, "has no part named \"" + part + "\" (its parts: " + have + ")").about("part");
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
    if (f.spec.width <= 0 || f.spec.height <= 0 || f.spec.channels.empty()) return inputError(f.path, "image is empty").about("path");
    // Headers can claim anything (a damaged file, a fuzzer's): the stored pixels and the frame
    // must fit what a texture can hold before anything is allocated for them (validate sees it).
    const auto tooLarge = [](int w, int h) { return w > kMaxImageSide || h > kMaxImageSide; };
    if (tooLarge(f.spec.width, f.spec.height))
        return inputError(f.path, "its header claims " + std::to_string(f.spec.width) + "x" + std::to_string(f.spec.height) +
                                      " stored pixels; at most " + std::to_string(kMaxImageSide) + " on a side").about("path");
    if (tooLarge(f.spec.fullWidth, f.spec.fullHeight))
        return inputError(f.path, "its header claims a " + std::to_string(f.spec.fullWidth) + "x" +
                                      std::to_string(f.spec.fullHeight) + " display window; at most " +
                                      std::to_string(kMaxImageSide) + " on a side").about("path");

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
    int chBegin = int(spec.channels.size()), chEnd = 0;
    for (int s : src) {
        if (s < 0) continue;
        if (spec.channelTypes[std::size_t(s)] != PixelType::Half) return std::nullopt;
        chBegin = std::min(chBegin, s), chEnd = std::max(chEnd, s + 1);
    }
    for (int c = chBegin; c < chEnd; ++c)  // the span read may hold channels not used
        if (spec.channelTypes[std::size_t(c)] != PixelType::Half) return std::nullopt;
    const int w = spec.width, h = spec.height;
    const std::size_t npix = std::size_t(w) * std::size_t(h);
    ImageH img(w, h, ImageH::NoInit{});  // every channel of every pixel is written below
    auto failed = [&] { return Result<ImageH>(inputError(f.path, tidyIoError(stripPathPrefix(f.in->error(), f.path)))); };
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
                img.pixels[p * 4 + std::size_t(c)] = src[c] >= 0 ? data[p * std::size_t(span) + std::size_t(src[c] - chBegin)]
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

// 8-bit files (PNG, JPEG, 8-bit TIFF) as their own bytes, RGBA interleaved, for the GPU to decode
// (byteDecodeTable), when the reader gives bytes, every channel read is 8-bit and no OCIO
// conversion follows. A missing colour channel is byte 0 and a missing alpha 255, which decode to
// the 0 and 1 of the float path. Nothing when the file does not qualify: it is decoded to float.
// The span of channels read [begin, end) where the file qualifies (also the plan's
// NodeType::comesAsBytes, from the header alone).
std::optional<std::pair<int, int>> storedBytesSpan(const OpenedFile& f, const ParamSet& ps) {
    const imagefile::ImagePart& spec = f.spec;
    if (!f.in->readsBytes() || !trim(ps.getString("colorspace")).empty()) return std::nullopt;
    int chBegin = int(spec.channels.size()), chEnd = 0;
    for (int s : f.map.source)
        if (s >= 0) chBegin = std::min(chBegin, s), chEnd = std::max(chEnd, s + 1);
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
    px.decode = byteDecodeTable(spec.unassociated, f.srgb, format);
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
Result<ImageF> loadStored(OpenedFile& f, const ParamSet& ps, const GraphSettings& settings, const std::string& baseDir) {
    const imagefile::ImagePart& spec = f.spec;

    // Read only the span of channels used (a multi-layer EXR may hold many more).
    int chBegin = int(spec.channels.size()), chEnd = 0;
    for (int s : f.map.source)
        if (s >= 0) chBegin = std::min(chBegin, s), chEnd = std::max(chEnd, s + 1);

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
    for (PixelType t : spec.channelTypes) channelsExact = channelsExact && (t == PixelType::Half || t == PixelType::Float);
    if (exactInFloat && channelsExact && !straight && !f.srgb && colorspace.empty()) {
        ImageF img(w, h, ImageF::NoInit{});  // every channel of every pixel is written below
        const auto& src = f.map.source;
        const bool direct = src[0] >= 0 && src[1] == src[0] + 1 && src[2] == src[0] + 2 && src[3] == src[0] + 3;
        if (direct) {
            if (!f.in->read(f.subimage, src[0], src[0] + 4, PixelType::Float, img.pixels.data()))
                return inputError(f.path, tidyIoError(stripPathPrefix(f.in->error(), f.path)));
        } else {
            std::vector<float> data;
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

    std::vector<double> data;
    int span = 0;
    if (chEnd > chBegin) {
        span = chEnd - chBegin;
        data.resize(npix * span);
        if (!f.in->read(f.subimage, chBegin, chEnd, imagefile::PixelType::Double, data.data()))
            return inputError(f.path, tidyIoError(stripPathPrefix(f.in->error(), f.path)));
    }
    f.in.reset();

    ImageD img(w, h);
    for (std::size_t p = 0; p < npix; ++p) {
        double v[4];
        for (int c = 0; c < 4; ++c) {
            int s = f.map.source[c];
            v[c] = s >= 0 ? data[p * span + (s - chBegin)] : (c == 3 ? 1.0 : 0.0);
        }
        const double a = v[3];
        if (straight) {
            for (int c = 0; c < 3; ++c) v[c] = (f.srgb ? srgbDecode(v[c]) : v[c]) * a;
        } else if (f.srgb) {
            for (int c = 0; c < 3; ++c) v[c] = a > 0 ? srgbDecode(v[c] / a) * a : srgbDecode(v[c]);
        }
        double* out = &img.pixels[p * 4];
        for (int c = 0; c < 4; ++c) out[c] = v[c];
    }
    // The colour space conversion works in double and the result is rounded to float once.
    Status cs = convertColour(img, colorspace, true, settings, baseDir);
    if (!cs.ok()) return Error(cs.error().kind, f.path + ": " + cs.error().message);
    return img.cast<float>();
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
        pathParam("path", "", "image file to read: EXR, TIFF, PNG or JPEG, known by its first bytes; relative paths resolve against the graph file's folder"),
        stringParam("channels", "",
                    "empty: R,G,B,A when present (one channel is replicated to RGB, missing alpha is 1); "
                    "or up to 4 comma-separated file channels mapped to R,G,B,A, e.g. diffuse.R,diffuse.G,diffuse.B"),
        enumParam("transfer", "auto", {"auto", "linear", "srgb"},
                  "how stored colour maps to linear: auto = srgb for 8/16-bit integer files, linear for half/float"),
        stringParam("layer", "",
                    "a layer by name instead of channels: \"diffuse\" reads diffuse.R/G/B(/A) (also .X/.Y/.Z, "
                    ".r/.g/.b/.a; one channel is replicated; a lone channel named like the layer, e.g. Z, too), "
                    "searching every part of a multi-part file"),
        stringParam("part", "", "the part (subimage) of a multi-part EXR by name; empty: subimage if set, else the "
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
        auto px = pre ? std::move(*pre) : loadPixels(ctx.params(), ctx.settings(), ctx.baseDir());
        if (!px.ok()) return px.error();
        gpu::TextureRef target = ctx.output(0);
        if (target.size != px->size) {
            return inputError(imageio::nodeFilePath(ctx.params(), ctx.settings(), ctx.baseDir()),
                              "file changed size since the graph was planned");
        }
        if (px->mapped) return ctx.uploadRgba(target, px->mapped);
        if (!px->half.pixels.empty()) return ctx.uploadRgbaHalf(target, px->half.pixels.data());
        if (!px->bytes.pixels.empty()) {
            // Where every reader is a pixel pass, they decode as they sample: no float copy at all.
            if (ctx.mayKeepBytes(0)) return ctx.keepBytes(0, px->bytes.pixels.data(), px->decode);
            return ctx.uploadRgba8(target, px->bytes.pixels.data(), px->decode);
        }
        return ctx.upload(target, px->image);
    };

    t.cpu = [](const NodeCpuContext& ctx) -> Result<std::vector<ImageD>> {
        auto img = loadImage(ctx.params, ctx.settings, ctx.baseDir);
        if (!img.ok()) return img.error();
        std::vector<ImageD> out;
        out.push_back(img->cast<double>());
        return out;
    };
    return t;
}

// ---------------------------------------------------------------------------------------------
// compression names (checked by the schema, so a typo is reported at load with its JSON pointer)

const std::vector<std::string>& exrCompressions() {
    static const std::vector<std::string> names = {"none", "rle",  "zip",  "zips", "piz",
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
        return Error(ErrorKind::InvalidGraph, "compression \"" + value + "\" is not a compression " + format + " files have (" + list + ")");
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
                return Error(ErrorKind::InvalidGraph, std::string(name) + " must be whole pixels, found " + std::to_string(x));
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

// A write decided before its pixels exist: the file, its codec, and what is stored.
struct PreparedWrite {
    std::string path, tmp, ext;
    imagefile::ImageCodec* codec = nullptr;
    imagefile::ImagePart spec;  // everything but the pixels
    // Stored: rgba (rgb where the format has no alpha), rgb, or y: the red channel alone, as one
    // grey channel (a height map, a mask, a noise).
    int channels = 4;
    bool srgb = false, straight = false;
    std::string colorspace;     // the OCIO conversion, done in double on a copy
    // The given pixels go to the codec as they are (premultiplied RGBA in EXR or float TIFF,
    // linear grey or RGB read back with just those channels); the codec converts to the file's
    // type (half) on its own, the same bits as a float copy would give.
    bool passthrough(int sourceChannels) const {
        return channels == sourceChannels && !straight && !srgb && colorspace.empty();
    }
    // And the codec reads them once each, in order: a ring of rows will do (RowsReady).
    bool streams(int sourceChannels) const { return passthrough(sourceChannels) && codec->streams(tmp, spec); }
    // And it takes them as half bits (a half EXR): a half texture is read back as it is, half
    // the bytes of float and no conversion on either side (the same file: half → float → half is exact).
    bool takesHalf(int sourceChannels) const { return passthrough(sourceChannels) && codec->takesHalf(spec); }
};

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
    if (!w.colorspace.empty()) spec.attributes.emplace_back("gouache/colorspace", w.colorspace);  // oiio:ColorSpace is not stored in EXR
    stampHeader(spec, graphHash);
    spec.compression = ps.getString("compression");
    applyWindow(spec, ps, w.ext);
    // Same folder, same extension: the rename is atomic and the codec still picks the right
    // format. Registered (core/AtomicFile.h) until runWrite commits or discards it.
    w.tmp = temporaryPathFor(w.path);
    return w;
}

// The pixels a write encodes: `channels` interleaved floats per pixel (the first of RGBA), row 0
// at the top, at `data`; or, with `rows` set, rows that are still arriving (a banded readback,
// maybe through a ring: RowsReady), every read waiting for its rows, so that the conversion and
// the encoder overlap the readback. With `half`, half bits instead of floats, for a write that
// takesHalf().
struct PixelsToWrite {
    const void* data = nullptr;
    int width = 0, height = 0, channels = 4;
    imagefile::RowsReady* rows = nullptr;
    bool half = false;
};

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
    const auto row = [&](int y) { return rows ? rows->row(y) : floats + std::size_t(y) * std::size_t(src.width) * std::size_t(src.channels); };
    if (src.channels < w.channels) return Error(ErrorKind::Internal, w.path + ": fewer channels read back than stored");
    if (src.half && !w.takesHalf(src.channels)) return Error(ErrorKind::Internal, w.path + ": half pixels for a write that converts");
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
            std::copy(row(y), row(y) + std::size_t(width) * 4, converted->pixels.begin() + std::ptrdiff_t(y) * width * 4);
        if (Status cs = convertColour(*converted, w.colorspace, false, settings, baseDir); !cs.ok())
            return Error(cs.error().kind, w.path + ": " + cs.error().message);
    }

    const int nch = w.channels;
    const std::size_t sch = std::size_t(src.channels);
    const bool passthrough = w.passthrough(src.channels);
    // sRGB into 8 bits: the stored bytes without a pow per sample. The premultiplied-sRGB branch
    // below multiplies after encoding, so only the straight and alpha-less ones take it (every
    // integer file with alpha is straight).
    std::optional<imageio::SrgbToBytes> srgbBytes;
    if (w.srgb && !passthrough && w.spec.type == imagefile::PixelType::UInt8 && (nch < 4 || w.straight)) srgbBytes.emplace();
    const auto encode = [&](double x) { return srgbBytes ? srgbBytes->encode(x) : srgbEncode(x); };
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
    const bool srgbToBytes = storeBytes && srgbBytes && !converted &&
                             ((nch == 3 && sch >= 3) || (nch == 4 && sch == 4 && w.straight));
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
                const double a = v[3];
                if (nch < 4) {
                    // No alpha in the file: the premultiplied colour is the image over black.
                    if (w.srgb)
                        for (int c = 0; c < 3; ++c) v[c] = encode(v[c]);
                } else if (w.straight) {
                    for (int c = 0; c < 3; ++c) {
                        double s = a > 0 ? v[c] / a : (std::isnan(a) ? v[c] / a : 0.0);
                        v[c] = w.srgb ? encode(s) : s;
                    }
                } else if (w.srgb) {
                    for (int c = 0; c < 3; ++c) v[c] = a > 0 ? srgbEncode(v[c] / a) * a : srgbEncode(v[c]);
                }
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

// Where a one-frame write stages its readback: only the channels the file stores (all four where
// a colour conversion needs them), and where the codec writes rows once each, in order, a ring of
// four bands instead of an image-sized buffer. Bands are multiples of 32 rows, so a TIFF strip
// (32) or an EXR chunk (16, 1) never straddles the ring's end.
// A half texture bound for a half EXR is read back as half bits (half the bytes).
struct WriteStaging {
    int channels = 4;
    bool half = false;
    std::size_t rowBytes = 0;
    int bandRows = 0;
    int ringRows = 0;  // 0: the whole image
    std::size_t bytes = 0;
};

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

NodeType makeWriteType() {
    NodeType t;
    t.name = "write";
    t.family = "image";
    t.description = "Writes its input to an image file (atomically: a temporary file renamed into place)";
    t.version = 1;
    t.inputs = {PortSpec{"in", false, "the image to write (linear premultiplied RGBA)"}};
    t.outputs = {};  // a sink
    t.params = {
        pathParam("path", "", "file to write: .exr, .tif/.tiff, .png or .jpg/.jpeg, the extension picks the format; the folder must exist"),
        enumParam("datatype", "auto", {"auto", "uint8", "uint16", "half", "float"},
                  "stored type: auto = uint8 for png/jpg, uint16 for tif, half for exr, float otherwise"),
        enumParam("transfer", "auto", {"auto", "linear", "srgb"},
                  "how linear colour is stored: auto = srgb for integer datatypes, linear for half/float"),
        compressionParam("", false,
                         "compression: EXR none, rle, zip, zips, piz, pxr24, b44, b44a, dwaa, dwab (dwaa:45, zip:6 set a "
                         "level); TIFF lzw, zip, packbits, none; jpeg:90 for JPEG quality; empty: the format's default"),
        enumParam("channels", "rgba", {"rgba", "rgb", "y"},
                  "what is stored: rgba (rgb for formats without alpha, e.g. JPEG), rgb (the image over black), or y: "
                  "the red channel alone as one grey channel (Y), for masks, height maps and noise"),
        stringParam("colorspace", "",
                    "OCIO colour space to store (converted from the working space, the config's scene_linear role; "
                    "config: graph setting ocio_config / --ocio, else $OCIO); empty: no conversion. With a colour "
                    "space, transfer auto does no sRGB encoding of its own"),
    };
    for (auto& w : windowParams()) t.params.push_back(std::move(w));
    t.toleranceFloat = 0.0;
    t.toleranceHalf = 1e-3;

    t.outputSizes = [](const SizeContext& ctx) -> Result<std::vector<Size>> {
        if (ctx.inputs.empty() || !ctx.inputs[0].has_value())
            return Error(ErrorKind::InvalidGraph, "write: input 'in' has no image (not connected)");
        if (ctx.params.getString("path").empty())
            return Error(ErrorKind::InvalidGraph, "write: the path param is empty").about("path");
        GOUACHE_TRY(allowedToWrite(ctx.settings, imageio::nodeFilePath(ctx.params, ctx.settings, ctx.baseDir), "path"));
        GOUACHE_TRY(checkWindowParams(ctx.params));
        if (Status f = checkWritableFormat(ctx.params.getString("path")); !f.ok()) return Error(f.error()).about("path");
        if (Status c = checkCompressionForFormat(ctx.params); !c.ok()) return Error(c.error()).about("compression");
        if (const std::string cs = trim(ctx.params.getString("colorspace")); !cs.empty()) {
            auto proc = ioProcessor(cs, false, ctx.settings, ctx.baseDir);  // a bad name fails at validation
            if (!proc.ok()) return proc.error();
        }
        return std::vector<Size>{};
    };
    t.hashExtra = [](const ParamSet& ps, const GraphSettings& settings, const std::string& baseDir, Hasher& h) {
        hashColorConfig(ps.getString("colorspace"), settings, baseDir, h);
    };

    t.gpu = [](NodeGpuContext& ctx) -> Status {
        if (!ctx.hasInput(0)) return Error(ErrorKind::InvalidGraph, "write: input 'in' is not connected");
        // Sequences: encode + write on an I/O thread while the GPU goes on (AsyncIO.h); the
        // params view stays valid because the owner drains before touching the graph.
        const gpu::TextureRef source = ctx.input(0);
        const std::string hash = hashToHex(ctx.inputHash(0));
        auto prepared = prepareWrite(ctx.params(), ctx.settings(), ctx.baseDir(), hash, source.size);
        if (!prepared.ok()) return prepared.error();
        const int w = source.size.width, h = source.size.height;
        if (imageio::AsyncIO* io = ctx.services().lent<imageio::AsyncIO>(); io && io->asyncWrites()) {
            auto submit = [&](auto img, bool half) {
                return io->submitWrite([img = std::move(img), half, w, h, prepared = std::move(*prepared),
                                        settings = ctx.settings(), baseDir = ctx.baseDir()] {
                    return runWrite(prepared, {img.pixels.data(), w, h, 4, nullptr, half}, settings, baseDir);
                });
            };
            const auto failed = [&](const Error& e) {
                discardTemporary(prepared->tmp);  // never created: only its registration goes
                return e;
            };
            if (source.format == gpu::Format::RGBA16F && prepared->takesHalf(4)) {
                auto img = ctx.downloadHalf(source);
                return img.ok() ? submit(std::move(*img), true) : failed(img.error());
            }
            auto img = ctx.download(source);
            return img.ok() ? submit(std::move(*img), false) : failed(img.error());
        }
        // Otherwise the encoder runs on a thread of its own while the rows are read back in
        // bands (stagingFor), starting on the first band; this thread then waits for it.
        const WriteStaging staging = stagingFor(*prepared, source.size, source.format);
        const int channels = staging.channels, band = staging.bandRows;
        // Where the backend can, the rows land in a mapped buffer that the GPU copies into on its
        // own, and the encoder reads them there.
        auto area = ctx.acquireStaging(staging.bytes);
        if (!area.ok()) return area.error();
        struct Release {
            NodeGpuContext& ctx;
            gpu::Backend::StagingArea area;
            ~Release() { ctx.releaseStaging(area); }
        } release{ctx, *area};
        void* pixels = area->data;
        imagefile::RowsReady rows(pixels, staging.rowBytes);
        if (staging.ringRows > 0) rows.setRing(staging.ringRows);
        Status written;
        std::thread encoder([&] {
            written = runWrite(*prepared, {pixels, w, h, channels, &rows, staging.half}, ctx.settings(), ctx.baseDir());
            rows.abandon();  // done either way: the readback never waits for room again
        });
        Status got = ctx.downloadRows(
            source, channels, staging.half ? gpu::Backend::Sample::Half : gpu::Backend::Sample::Float, band,
            [&](int y, int n) { return rows.waitForRoom(y + n) ? rows.rowForWriting(y) : nullptr; },
            [&](int y) { rows.publish(y); });
        if (!got.ok()) rows.fail();
        {
            PhaseScope waiting(Phase::Encode);
            encoder.join();
        }
        if (!written.ok()) return written;  // the encoder's error (a full disk) says more than a stopped readback
        return got;
    };

    // Sinks produce nothing in the reference.
    t.cpu = [](const NodeCpuContext&) -> Result<std::vector<ImageD>> { return std::vector<ImageD>{}; };
    return t;
}

// ---------------------------------------------------------------------------------------------
// write_layers: several images into one EXR, as named layers (what a renderer writes and what
// Nuke's Write with several channel sets, or oiiotool's multi-layer output, makes): the `in`
// image is the main layer R,G,B,A, and input layerN becomes the layer named by layers[N-1], e.g.
// diffuse.R/G/B/A. One part with every channel (the classic multi-layer EXR, readable by every
// EXR reader), or with `multipart` one part per layer named after it (channels keep their layer
// prefix, as Nuke writes them; the main part is named "rgba"). Per-layer pixel type half or float.

constexpr int kMaxLayers = 8;

struct LayerEntry {
    std::string name;
    std::string channels = "rgba";  // rgba | rgb | xyz | mono
    std::string pixelType;          // "" = the node's pixel_type
};

Result<std::vector<LayerEntry>> parseLayers(const std::string& text) {
    nlohmann::json j;
    try {
        j = nlohmann::json::parse(text);
    } catch (const std::exception& e) {
        return Error(ErrorKind::InvalidGraph, std::string("layers: not JSON: ") + e.what());
    }
    if (!j.is_array()) return Error(ErrorKind::InvalidGraph, "layers: expected an array of layer names or objects");
    if (j.size() > std::size_t(kMaxLayers))
        return Error(ErrorKind::InvalidGraph, "layers: at most " + std::to_string(kMaxLayers) + " layers (inputs layer1..layer" +
                                                  std::to_string(kMaxLayers) + "), found " + std::to_string(j.size()));
    std::vector<LayerEntry> out;
    for (std::size_t i = 0; i < j.size(); ++i) {
        const auto& e = j[i];
        const std::string where = "layers[" + std::to_string(i) + "]";
        LayerEntry l;
        if (e.is_string()) {
            l.name = e.get<std::string>();
        } else if (e.is_object()) {
            for (const auto& [k, v] : e.items()) {
                if (k != "name" && k != "channels" && k != "pixel_type")
                    return Error(ErrorKind::InvalidGraph, where + ": unknown key \"" + k + "\" (expected name, channels, pixel_type)");
                if (!v.is_string()) return Error(ErrorKind::InvalidGraph, where + "." + k + ": expected a string");
            }
            if (!e.contains("name")) return Error(ErrorKind::InvalidGraph, where + ": needs a \"name\"");
            l.name = e["name"].get<std::string>();
            if (e.contains("channels")) l.channels = e["channels"].get<std::string>();
            if (e.contains("pixel_type")) l.pixelType = e["pixel_type"].get<std::string>();
        } else {
            return Error(ErrorKind::InvalidGraph, where + ": expected a layer name or {name, channels, pixel_type}");
        }
        if (trim(l.name).empty() || trim(l.name) != l.name)
            return Error(ErrorKind::InvalidGraph, where + ": the name is empty or has surrounding spaces");
        // EXR channel names are C strings: a NUL would cut the name (to nothing, a file no reader opens).
        for (unsigned char ch : l.name)
            if (ch < 0x20 || ch == 0x7f)
                return Error(ErrorKind::InvalidGraph, where + ": the name has a control character (" +
                                                          std::to_string(int(ch)) + ")");
        if (l.channels != "rgba" && l.channels != "rgb" && l.channels != "xyz" && l.channels != "mono")
            return Error(ErrorKind::InvalidGraph, where + ".channels: \"" + l.channels + "\" is not rgba, rgb, xyz or mono");
        if (!l.pixelType.empty() && l.pixelType != "half" && l.pixelType != "float")
            return Error(ErrorKind::InvalidGraph, where + ".pixel_type: \"" + l.pixelType + "\" is not half or float");
        for (const auto& o : out)
            if (o.name == l.name) return Error(ErrorKind::InvalidGraph, where + ": layer \"" + l.name + "\" appears twice");
        out.push_back(std::move(l));
    }
    return out;
}

// The file channels of a layer and the RGBA component each takes (mono: the layer name itself,
// e.g. Z, from R; xyz: L.X, L.Y, L.Z from R, G, B).
std::vector<std::pair<std::string, int>> layerChannels(const LayerEntry& l) {
    if (l.channels == "mono") return {{l.name, 0}};
    if (l.channels == "xyz") return {{l.name + ".X", 0}, {l.name + ".Y", 1}, {l.name + ".Z", 2}};
    std::vector<std::pair<std::string, int>> c = {{l.name + ".R", 0}, {l.name + ".G", 1}, {l.name + ".B", 2}};
    if (l.channels == "rgba") c.push_back({l.name + ".A", 3});
    return c;
}

// One part's worth of channels.
struct PartData {
    std::string name;  // multipart: the part's name
    std::vector<std::string> channels;
    std::vector<imagefile::PixelType> formats;
    std::vector<const ImageF*> images;  // per channel
    std::vector<int> components;        // per channel
    int alpha = -1;
};

Status writeLayersFile(const std::vector<std::optional<ImageF>>& images, const ParamSet& ps, const GraphSettings& settings,
                       const std::string& baseDir, const std::string& graphHash) {
    PhaseScope phase(Phase::Encode);
    const std::string path = imageio::nodeFilePath(ps, settings, baseDir);  // frame patterns expanded, as write
    GOUACHE_TRY(allowedToWrite(settings, path, "path"));
    GOUACHE_TRY(checkOutputPath(path));
    auto layers = parseLayers(ps.getJson("layers"));
    if (!layers.ok()) return Error(ErrorKind::InvalidGraph, layers.error().message);
    using imagefile::PixelType;
    const PixelType defaultType = ps.getString("pixel_type") == "float" ? PixelType::Float : PixelType::Half;
    const bool multipart = ps.getBool("multipart");

    // Colour spaces convert colour, never data: the main layer and rgb/rgba layers only.
    const std::string colorspace = trim(ps.getString("colorspace"));
    // The conversion runs in double and is rounded to float once, as the file stores it.
    std::vector<std::optional<ImageF>> conv(images.size());
    for (std::size_t i = 0; i < images.size(); ++i) {
        if (!images[i]) continue;
        const bool colour = i == 0 || (*layers)[i - 1].channels == "rgba" || (*layers)[i - 1].channels == "rgb";
        if (colour && !colorspace.empty()) {
            ImageD d = images[i]->cast<double>();
            if (Status cs = convertColour(d, colorspace, false, settings, baseDir); !cs.ok())
                return Error(cs.error().kind, path + ": " + cs.error().message);
            conv[i] = d.cast<float>();
        }
    }
    auto imageOf = [&](std::size_t i) -> const ImageF* { return conv[i] ? &*conv[i] : &*images[i]; };

    std::vector<PartData> parts;
    if (images[0]) {
        PartData p;
        p.name = "rgba";
        for (int c = 0; c < 4; ++c) {
            p.channels.push_back(std::string(1, "RGBA"[c]));
            p.formats.push_back(defaultType);
            p.images.push_back(imageOf(0));
            p.components.push_back(c);
        }
        p.alpha = 3;
        parts.push_back(std::move(p));
    }
    for (std::size_t i = 0; i < layers->size(); ++i) {
        const LayerEntry& l = (*layers)[i];
        if (!images[i + 1]) return writeError(path, "input layer" + std::to_string(i + 1) + " is not connected");
        if (multipart || parts.empty()) parts.push_back(PartData{l.name, {}, {}, {}, {}, -1});
        PartData& p = parts.back();
        const PixelType type = l.pixelType.empty() ? defaultType
                               : l.pixelType == "float" ? PixelType::Float
                                                        : PixelType::Half;
        for (const auto& [name, comp] : layerChannels(l)) {
            p.channels.push_back(name);
            p.formats.push_back(type);
            p.images.push_back(imageOf(i + 1));
            p.components.push_back(comp);
        }
    }
    if (parts.empty()) return writeError(path, "nothing to write: connect in or a layer input");
    const int w = parts[0].images[0]->width, h = parts[0].images[0]->height;

    std::vector<imagefile::ImagePart> specs;
    for (const PartData& p : parts) {
        const bool anyFloat = std::any_of(p.formats.begin(), p.formats.end(), [](auto f) { return f == PixelType::Float; });
        imagefile::ImagePart spec;
        spec.width = w;
        spec.height = h;
        spec.type = anyFloat ? PixelType::Float : PixelType::Half;
        spec.channels = p.channels;
        spec.channelTypes = p.formats;
        spec.alpha = p.alpha;
        if (multipart) spec.name = p.name;
        spec.attributes.emplace_back("oiio:ColorSpace", colorspace.empty() ? "Linear" : colorspace);
        if (!colorspace.empty()) spec.attributes.emplace_back("gouache/colorspace", colorspace);
        stampHeader(spec, graphHash);
        spec.compression = ps.getString("compression");
        applyWindow(spec, ps, "exr");
        specs.push_back(std::move(spec));
    }

    const std::string tmp = temporaryPathFor(path);
    const std::size_t npix = std::size_t(w) * h;
    std::vector<std::vector<float>> data(parts.size());
    std::vector<const void*> pixels;
    for (std::size_t s = 0; s < parts.size(); ++s) {
        const PartData& p = parts[s];
        const std::size_t nch = p.channels.size();
        data[s].resize(npix * nch);
        for (std::size_t px = 0; px < npix; ++px)
            for (std::size_t c = 0; c < nch; ++c) data[s][px * nch + c] = p.images[c]->pixels[px * 4 + p.components[c]];
        pixels.push_back(data[s].data());
    }
    std::string err;
    if (!imagefile::exrCodec().write(tmp, specs, pixels, err)) {
        discardTemporary(tmp);
        return writeError(path, tidyIoError(stripPathPrefix(err, tmp), tmp, path));
    }
    return commitTemporary(tmp, path);
}

// The content hash of everything a write_layers node writes (its inputs in port order).
std::string layersHash(const NodeGpuContext& ctx, std::size_t ports) {
    Hasher h;
    h.str("gouache-write-layers");
    for (std::size_t p = 0; p < ports; ++p) h.u64(ctx.hasInput(p) ? ctx.inputHash(p) : 0);
    return hashToHex(h.digest());
}

NodeType makeWriteLayersType() {
    NodeType t;
    t.name = "write_layers";
    t.family = "image";
    t.description =
        "Writes several images into one multi-layer EXR: `in` as the main R,G,B,A and layerN as the layer "
        "named by layers[N-1] (e.g. diffuse.R/G/B/A); one part, or one part per layer (atomically written)";
    t.version = 1;
    t.inputs = {PortSpec{"in", true, "the main (beauty) layer, stored as R,G,B,A"}};
    for (int i = 1; i <= kMaxLayers; ++i)
        t.inputs.push_back(PortSpec{"layer" + std::to_string(i), true,
                                    "the layer named by layers[" + std::to_string(i - 1) + "]"});
    t.outputs = {};  // a sink
    t.params = {
        pathParam("path", "", "EXR file to write (.exr); the folder must exist"),
        jsonParam("layers", "[]",
                  "one entry per connected layerN input, in order: a name (\"diffuse\" → diffuse.R/G/B/A) or "
                  "{\"name\", \"channels\": rgba|rgb|xyz|mono, \"pixel_type\": half|float}; xyz stores R,G,B as "
                  "name.X/Y/Z (normals, positions), mono stores R as the channel `name` itself (e.g. Z)",
                  [](const ParamValue& v) -> std::optional<std::string> {
                      const auto* j = std::get_if<JsonText>(&v);
                      if (!j) return std::nullopt;
                      auto r = parseLayers(j->text);
                      if (!r.ok()) return r.error().message;
                      return std::nullopt;
                  }),
        enumParam("pixel_type", "half", {"half", "float"}, "stored type of every layer without its own pixel_type"),
        compressionParam("zip", true, "EXR compression: none, rle, zip, zips, piz, pxr24, b44, b44a, dwaa, dwab (dwaa:45 sets a level)"),
        boolParam("multipart", false,
                  "one part per layer (the part named after the layer, the main layer's part \"rgba\"); off: one part "
                  "with every channel"),
        stringParam("colorspace", "",
                    "OCIO colour space to store the main layer and rgb/rgba layers in (from the working space, the "
                    "config's scene_linear role); xyz and mono layers are data and never converted; empty: none"),
    };
    for (auto& w : windowParams()) t.params.push_back(std::move(w));
    t.toleranceFloat = 0.0;
    t.toleranceHalf = 1e-3;

    t.outputSizes = [](const SizeContext& ctx) -> Result<std::vector<Size>> {
        const std::string& path = ctx.params.getString("path");
        if (path.empty()) return Error(ErrorKind::InvalidGraph, "write_layers: the path param is empty").about("path");
        GOUACHE_TRY(allowedToWrite(ctx.settings, imageio::nodeFilePath(ctx.params, ctx.settings, ctx.baseDir), "path"));
        if (extensionOf(path) != "exr")
            return Error(ErrorKind::InvalidGraph, "write_layers: path \"" + path + "\" must end in .exr (layers are an EXR feature)");
        auto layers = parseLayers(ctx.params.getJson("layers"));
        if (!layers.ok()) return layers.error();
        auto connected = [&](std::size_t p) { return p < ctx.inputs.size() && ctx.inputs[p].has_value(); };
        std::optional<Size> size;
        std::vector<std::string> channels = connected(0) ? std::vector<std::string>{"R", "G", "B", "A"}
                                                         : std::vector<std::string>{};
        if (connected(0)) size = ctx.inputs[0];
        for (std::size_t p = 1; p <= std::size_t(kMaxLayers); ++p) {
            const std::string port = "layer" + std::to_string(p);
            if (p <= layers->size()) {
                if (!connected(p))
                    return Error(ErrorKind::InvalidGraph, "write_layers: layers names \"" + (*layers)[p - 1].name +
                                                              "\" for input " + port + ", which is not connected");
                for (const auto& [name, comp] : layerChannels((*layers)[p - 1])) {
                    if (std::find(channels.begin(), channels.end(), name) != channels.end())
                        return Error(ErrorKind::InvalidGraph, "write_layers: channel " + name + " would be written twice");
                    channels.push_back(name);
                }
            } else if (connected(p)) {
                return Error(ErrorKind::InvalidGraph, "write_layers: input " + port + " is connected but layers has no entry " +
                                                          std::to_string(p - 1) + " naming it");
            }
            if (connected(p)) {
                if (size && !(*size == *ctx.inputs[p]))
                    return Error(ErrorKind::InvalidGraph, "write_layers: input " + port + " is " +
                                                              std::to_string(ctx.inputs[p]->width) + "x" +
                                                              std::to_string(ctx.inputs[p]->height) + ", the others " +
                                                              std::to_string(size->width) + "x" + std::to_string(size->height) +
                                                              " (every layer of an EXR has one size)");
                size = ctx.inputs[p];
            }
        }
        if (!size) return Error(ErrorKind::InvalidGraph, "write_layers: nothing to write: connect in or layer1..");
        GOUACHE_TRY(checkWindowParams(ctx.params));
        if (const std::string cs = trim(ctx.params.getString("colorspace")); !cs.empty()) {
            auto proc = ioProcessor(cs, false, ctx.settings, ctx.baseDir);
            if (!proc.ok()) return proc.error();
        }
        return std::vector<Size>{};
    };
    t.hashExtra = [](const ParamSet& ps, const GraphSettings& settings, const std::string& baseDir, Hasher& h) {
        hashColorConfig(ps.getString("colorspace"), settings, baseDir, h);
    };

    t.gpu = [](NodeGpuContext& ctx) -> Status {
        const std::size_t ports = std::size_t(kMaxLayers) + 1;
        std::vector<std::optional<ImageF>> images(ports);
        for (std::size_t p = 0; p < ports; ++p) {
            if (!ctx.hasInput(p)) continue;
            auto img = ctx.download(ctx.input(p));
            if (!img.ok()) return img.error();
            images[p] = std::move(*img);
        }
        // Sequences: encode + write on an I/O thread, as `write` does (AsyncIO.h).
        if (imageio::AsyncIO* io = ctx.services().lent<imageio::AsyncIO>(); io && io->asyncWrites())
            return io->submitWrite([images = std::move(images), ps = ctx.params(), settings = ctx.settings(),
                                    baseDir = ctx.baseDir(), hash = layersHash(ctx, ports)] {
                return writeLayersFile(images, ps, settings, baseDir, hash);
            });
        return writeLayersFile(images, ctx.params(), ctx.settings(), ctx.baseDir(), layersHash(ctx, ports));
    };
    t.cpu = [](const NodeCpuContext&) -> Result<std::vector<ImageD>> { return std::vector<ImageD>{}; };
    return t;
}

}  // namespace

Result<imageio::ReadPixels> imageio::loadReadNode(const ParamSet& params, const GraphSettings& settings,
                                                  const std::string& baseDir) {
    return loadPixels(params, settings, baseDir);
}

std::size_t writeStagingBytes(const ParamSet& params, const GraphSettings& settings, const std::string& baseDir,
                              Size size) {
    auto w = prepareWrite(params, settings, baseDir, {}, size);
    if (!w.ok()) return std::size_t(size.width) * std::size_t(size.height) * 16;  // the write will report it
    discardTemporary(w->tmp);  // never created: only its registration goes
    return stagingFor(*w, size, settings.format).bytes;
}

void registerImageIONodes(NodeRegistry& registry) {
    registry.add(makeReadType());
    registry.add(makeWriteType());
    registry.add(makeWriteLayersType());
}

}  // namespace gouache
