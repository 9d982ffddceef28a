// `write_layers`: several images into one multi-layer EXR.
#include <nlohmann/json.hpp>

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

namespace gouache::imageio {

namespace fs = std::filesystem;

// ---------------------------------------------------------------------------------------------
// write_layers: several images into one EXR, as named layers (what a renderer writes and what
// Nuke's Write with several channel sets, or oiiotool's multi-layer output, makes): the `in`
// image is the main layer R,G,B,A, and input layerN becomes the layer named by layers[N-1], e.g.
// diffuse.R/G/B/A. One part with every channel (the classic multi-layer EXR, readable by every
// EXR reader), or with `multipart` one part per layer named after it (channels keep their layer
// prefix, as Nuke writes them; the main part is named "rgba"). Per-layer pixel type half or float.

constexpr int kMaxLayers = kWriteLayersPorts - 1;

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
        return Error(ErrorKind::InvalidGraph, "layers: at most " + std::to_string(kMaxLayers) +
                                                  " layers (inputs layer1..layer" + std::to_string(kMaxLayers) +
                                                  "), found " + std::to_string(j.size()));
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
                    return Error(ErrorKind::InvalidGraph,
                                 where + ": unknown key \"" + k + "\" (expected name, channels, pixel_type)");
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
                return Error(ErrorKind::InvalidGraph,
                             where + ": the name has a control character (" + std::to_string(int(ch)) + ")");
        if (l.channels != "rgba" && l.channels != "rgb" && l.channels != "xyz" && l.channels != "mono")
            return Error(ErrorKind::InvalidGraph,
                         where + ".channels: \"" + l.channels + "\" is not rgba, rgb, xyz or mono");
        if (!l.pixelType.empty() && l.pixelType != "half" && l.pixelType != "float")
            return Error(ErrorKind::InvalidGraph, where + ".pixel_type: \"" + l.pixelType + "\" is not half or float");
        for (const auto& o : out)
            if (o.name == l.name)
                return Error(ErrorKind::InvalidGraph, where + ": layer \"" + l.name + "\" appears twice");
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

Result<PreparedLayers> prepareLayers(const ParamSet& ps, const GraphSettings& settings, const std::string& baseDir,
                                     const std::vector<bool>& connected, Size size, const std::string& graphHash) {
    PreparedLayers out;
    out.path = imageio::nodeFilePath(ps, settings, baseDir);  // frame patterns expanded, as write
    const std::string& path = out.path;
    GOUACHE_TRY(allowedToWrite(settings, path, "path"));
    GOUACHE_TRY(checkOutputPath(path));
    auto layers = parseLayers(ps.getJson("layers"));
    if (!layers.ok()) return Error(ErrorKind::InvalidGraph, layers.error().message);
    using imagefile::PixelType;
    const PixelType defaultType = ps.getString("pixel_type") == "float" ? PixelType::Float : PixelType::Half;
    const bool multipart = ps.getBool("multipart");
    out.colorspace = trim(ps.getString("colorspace"));
    auto isConnected = [&](std::size_t p) { return p < connected.size() && connected[p]; };

    struct PartLayout {
        std::string name;  // multipart: the part's name
        std::vector<std::string> channels;
        std::vector<PixelType> formats;
        std::vector<LayerChannel> sources;
        int alpha = -1;
    };
    std::vector<PartLayout> parts;
    if (isConnected(0)) {
        PartLayout p;
        p.name = "rgba";
        for (int c = 0; c < 4; ++c) {
            p.channels.push_back(std::string(1, "RGBA"[c]));
            p.formats.push_back(defaultType);
            p.sources.push_back({0, c});
        }
        p.alpha = 3;
        parts.push_back(std::move(p));
    }
    for (std::size_t i = 0; i < layers->size(); ++i) {
        const LayerEntry& l = (*layers)[i];
        if (!isConnected(i + 1)) return writeError(path, "input layer" + std::to_string(i + 1) + " is not connected");
        if (multipart || parts.empty()) parts.push_back(PartLayout{l.name, {}, {}, {}, -1});
        PartLayout& p = parts.back();
        const PixelType type = l.pixelType.empty()      ? defaultType
                               : l.pixelType == "float" ? PixelType::Float
                                                        : PixelType::Half;
        for (const auto& [name, comp] : layerChannels(l)) {
            p.channels.push_back(name);
            p.formats.push_back(type);
            p.sources.push_back({int(i) + 1, comp});
        }
        if (l.channels == "rgba" || l.channels == "rgb") out.colourPorts.push_back(int(i) + 1);
    }
    if (isConnected(0)) out.colourPorts.push_back(0);
    if (parts.empty()) return writeError(path, "nothing to write: connect in or a layer input");

    for (const PartLayout& p : parts) {
        const bool anyFloat =
            std::any_of(p.formats.begin(), p.formats.end(), [](auto f) { return f == PixelType::Float; });
        imagefile::ImagePart spec;
        spec.width = size.width;
        spec.height = size.height;
        spec.type = anyFloat ? PixelType::Float : PixelType::Half;
        spec.channels = p.channels;
        spec.channelTypes = p.formats;
        spec.alpha = p.alpha;
        if (multipart) spec.name = p.name;
        spec.attributes.emplace_back("oiio:ColorSpace", out.colorspace.empty() ? "Linear" : out.colorspace);
        if (!out.colorspace.empty()) spec.attributes.emplace_back("gouache/colorspace", out.colorspace);
        stampHeader(spec, graphHash);
        spec.compression = ps.getString("compression");
        applyWindow(spec, ps, "exr");
        out.parts.push_back(std::move(spec));
        out.sources.push_back(p.sources);
    }
    out.tmp = temporaryPathFor(path);
    return out;
}

Status writeLayersFile(const std::vector<std::optional<ImageF>>& images, const ParamSet& ps,
                       const GraphSettings& settings, const std::string& baseDir, const std::string& graphHash) {
    PhaseScope phase(Phase::Encode);
    std::vector<bool> connected;
    Size size;
    for (const auto& img : images) {
        connected.push_back(img.has_value());
        if (img && size.width == 0) size = {img->width, img->height};
    }
    auto prepared = prepareLayers(ps, settings, baseDir, connected, size, graphHash);
    if (!prepared.ok()) return prepared.error();
    const PreparedLayers& w = *prepared;
    const std::string& path = w.path;

    // Colour spaces convert colour, never data: the main layer and rgb/rgba layers only.
    // The conversion runs in double and is rounded to float once, as the file stores it.
    std::vector<std::optional<ImageF>> conv(images.size());
    if (!w.colorspace.empty())
        for (int i : w.colourPorts) {
            const ImageF& img = *images[std::size_t(i)];
            ImageF& to = conv[std::size_t(i)].emplace(img.width, img.height, ImageF::NoInit{});
            if (Status cs = convertColourFloats(img.pixels.data(), img.width, img.height, to.pixels.data(),
                                                w.colorspace, false, settings, baseDir);
                !cs.ok()) {
                discardTemporary(w.tmp);
                return Error(cs.error().kind, path + ": " + cs.error().message);
            }
        }
    auto imageOf = [&](int i) -> const ImageF& {
        return conv[std::size_t(i)] ? *conv[std::size_t(i)] : *images[std::size_t(i)];
    };

    const std::size_t npix = std::size_t(size.width) * size.height;
    std::vector<std::vector<float>> data(w.parts.size());
    std::vector<const void*> pixels;
    for (std::size_t s = 0; s < w.parts.size(); ++s) {
        const std::vector<LayerChannel>& src = w.sources[s];
        const std::size_t nch = src.size();
        data[s].resize(npix * nch);
        for (std::size_t c = 0; c < nch; ++c) {
            const float* from = imageOf(src[c].port).pixels.data() + src[c].component;
            for (std::size_t px = 0; px < npix; ++px) data[s][px * nch + c] = from[px * 4];
        }
        pixels.push_back(data[s].data());
    }
    std::string err;
    if (!imagefile::exrCodec().write(w.tmp, w.parts, pixels, err)) {
        discardTemporary(w.tmp);
        return writeError(path, tidyIoError(stripPathPrefix(err, w.tmp), w.tmp, path));
    }
    return commitTemporary(w.tmp, path);
}

// The content hash of everything a write_layers node writes (its inputs in port order).
std::string layersHash(const NodeGpuContext& ctx, std::size_t ports) {
    std::vector<std::uint64_t> hashes;
    for (std::size_t p = 0; p < ports; ++p) hashes.push_back(ctx.hasInput(p) ? ctx.inputHash(p) : 0);
    return layersHashOf(hashes);
}

std::string layersHashOf(const std::vector<std::uint64_t>& inputHashes) {
    Hasher h;
    h.str("gouache-write-layers");
    for (std::uint64_t v : inputHashes) h.u64(v);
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
        t.inputs.push_back(
            PortSpec{"layer" + std::to_string(i), true, "the layer named by layers[" + std::to_string(i - 1) + "]"});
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
        compressionParam(
            "zip", true,
            "EXR compression: none, rle, zip, zips, piz, pxr24, b44, b44a, dwaa, dwab (dwaa:45 sets a level)"),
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
            return Error(ErrorKind::InvalidGraph,
                         "write_layers: path \"" + path + "\" must end in .exr (layers are an EXR feature)");
        auto layers = parseLayers(ctx.params.getJson("layers"));
        if (!layers.ok()) return layers.error();
        auto connected = [&](std::size_t p) { return p < ctx.inputs.size() && ctx.inputs[p].has_value(); };
        std::optional<Size> size;
        std::vector<std::string> channels =
            connected(0) ? std::vector<std::string>{"R", "G", "B", "A"} : std::vector<std::string>{};
        if (connected(0)) size = ctx.inputs[0];
        for (std::size_t p = 1; p <= std::size_t(kMaxLayers); ++p) {
            const std::string port = "layer" + std::to_string(p);
            if (p <= layers->size()) {
                if (!connected(p))
                    return Error(ErrorKind::InvalidGraph, "write_layers: layers names \"" + (*layers)[p - 1].name +
                                                              "\" for input " + port + ", which is not connected");
                for (const auto& [name, comp] : layerChannels((*layers)[p - 1])) {
                    if (std::find(channels.begin(), channels.end(), name) != channels.end())
                        return Error(ErrorKind::InvalidGraph,
                                     "write_layers: channel " + name + " would be written twice");
                    channels.push_back(name);
                }
            } else if (connected(p)) {
                return Error(ErrorKind::InvalidGraph, "write_layers: input " + port +
                                                          " is connected but layers has no entry " +
                                                          std::to_string(p - 1) + " naming it");
            }
            if (connected(p)) {
                if (size && !(*size == *ctx.inputs[p]))
                    return Error(ErrorKind::InvalidGraph,
                                 "write_layers: input " + port + " is " + std::to_string(ctx.inputs[p]->width) + "x" +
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
            return io->submitWrite(
                [images = std::move(images), ps = ctx.params(), settings = ctx.settings(), baseDir = ctx.baseDir(),
                 hash = layersHash(ctx, ports)] { return writeLayersFile(images, ps, settings, baseDir, hash); });
        return writeLayersFile(images, ctx.params(), ctx.settings(), ctx.baseDir(), layersHash(ctx, ports));
    };
    t.cpu = [](const NodeCpuContext&) -> Result<std::vector<ImageD>> { return std::vector<ImageD>{}; };
    return t;
}

}  // namespace gouache::imageio
