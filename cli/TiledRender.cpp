#include "cli/TiledRender.h"

#include "cli/RangePlan.h"

#include <chrono>
#include <cstdio>
#include <deque>
#include <filesystem>
#include <memory>
#include <thread>

#include "cli/Report.h"
#include "core/AtomicFile.h"
#include "core/Hash.h"
#include "core/ImageFile.h"
#include "gpu/GlBackend.h"
#include "graph/Evaluator.h"
#include "nodes/imageio/Colourspace.h"
#include "nodes/imageio/WriteFile.h"
#include "serialization/PlanDot.h"

namespace gouache::cli {

Result<Tiling> tilingFromOption(const Graph& graph, const PlanOptions& base, const std::string& tile,
                                const MemoryBudget& budget, const gpu::DeviceLimits* device) {
    TilingOptions to;
    to.align = 16;  // render --tile's EXR tiles (exrTileSide) are at least 16
    if (tile == "auto") {
        to.memoryLimit = budget.bytes;
        if (device) to.maxTextureSide = device->maxTextureSide, to.maxTextureBytes = device->maxTextureBytes;
        if (!to.memoryLimit && !to.maxTextureSide && !to.maxTextureBytes)
            return Error(
                ErrorKind::Usage,
                "--tile auto sizes tiles to the device's memory, not known before it starts: give --memory-limit");
    } else {
        int w = 0, h = 0;
        char x = 0, extra = 0;
        if (std::sscanf(tile.c_str(), "%d%c%d%c", &w, &x, &h, &extra) != 3 || (x != 'x' && x != 'X') || w < 1 ||
            h < 1 || w > 65536 || h > 65536)
            return Error(ErrorKind::Usage,
                         "--tile: expected WxH with sides in [1, 65536] or auto, found '" + printable(tile) + "'");
        to.tile = {w, h};
    }
    auto t = planTiling(graph, base, to);
    if (!t.ok()) return t.error();
    if (budget.given && t->peakBytesPerTile > budget.bytes) {
        char msg[160];
        std::snprintf(msg, sizeof msg, "%dx%d tiles need %.1f MiB at their peak, more than the %.1f MiB of ",
                      t->tile.width, t->tile.height, double(t->peakBytesPerTile) / (1024.0 * 1024.0),
                      double(budget.bytes) / (1024.0 * 1024.0));
        return Error(ErrorKind::InvalidGraph, msg + budget.source + "; try --tile auto");
    }
    return t;
}

namespace {

// The EXR's own tiles: the largest power of two up to 256 that divides the render's tile sides
// along each axis the frame is cut on, so each render tile is whole EXR tiles (the frame's last
// row and column of tiles may end short, and a tile as wide or as tall as the frame is whole).
int exrTileSide(const Tiling& t) {
    int side = 256;
    while (side > 1 && ((t.columns > 1 && t.tile.width % side) || (t.rows > 1 && t.tile.height % side))) side /= 2;
    return side;
}

// One write or write_layers node's file while its tiles arrive.
struct TiledOutput {
    int node = -1;
    bool layers = false;            // write_layers
    std::vector<PortRef> sources;   // the values it writes, each once: write: in; write_layers: its layers'
    std::vector<int> sourceOfPort;  // per input port (0: in, N: layerN): its index in `sources`, or -1
    // Per frame: the file, its parts, and per part and channel the source (an index into
    // `sources`) and the RGBA component stored.
    std::string path, tmp;
    std::vector<imagefile::ImagePart> parts;
    std::vector<std::vector<imageio::LayerChannel>> channels;
    // write_layers with a colorspace: per part and channel, whether it is converted (a colour
    // port's: in, rgb and rgba layers; xyz and mono layers are data), and the space.
    std::vector<std::vector<bool>> converted;
    std::string layersColorspace;
    std::unique_ptr<imagefile::TiledImageWriter> writer;
    // A write whose file stores other values than the texture's (straight alpha, the sRGB curve,
    // a colour space): its rule, applied to each band (the untiled file's values).
    std::unique_ptr<imageio::PreparedWrite> write;
    std::unique_ptr<imageio::StoredValues> stored;
    int readChannels = 0;  // what the stored values are made from (RGBA for a colour space)
    // A PNG or JPEG (no tiled layout): the tiles store the file's values into this tiled TIFF of
    // the same samples (a temporary beside it), which is then read in bands of rows into the
    // codec (streamStage); empty for a file written in tiles directly.
    std::string stage;
    bool committed = false;
    ~TiledOutput() {
        writer.reset();
        if (!tmp.empty() && !committed) discardTemporary(tmp);
        if (!stage.empty()) discardTemporary(stage);
    }
};

// Files whose codec writes rows once each, in order, of 8 or 16-bit samples (PNG, JPEG): tiled
// through a staged TIFF.
bool writesThroughStage(const imageio::PreparedWrite& w) {
    const bool integer = w.spec.type == imagefile::PixelType::UInt8 || w.spec.type == imagefile::PixelType::UInt16;
    return integer && (w.ext == "png" || w.ext == "jpg" || w.ext == "jpeg");
}

// The staged TIFF's rows, in bands, into the output's codec (its file's values as they are: the
// tiles converted them), through a ring of rows the codec reads on a thread of its own.
Status streamStage(const TiledOutput& out) {
    std::string error;
    auto reader = imagefile::openImage(out.stage, error);
    if (!reader) return Error(ErrorKind::Write, out.path + ": the staged rows: " + error);
    imagefile::ImagePart spec = out.write->spec;
    const int n = int(spec.channels.size()), width = spec.width, height = spec.height;
    constexpr int kBand = 64, kRing = 2 * kBand;
    const std::size_t rowFloats = std::size_t(width) * std::size_t(n);
    std::vector<float> ring(rowFloats * kRing);
    imagefile::RowsReady rows(ring.data(), rowFloats * sizeof(float));
    rows.setRing(kRing);
    spec.rows = &rows;
    spec.bytePixels = spec.halfPixels = false;
    bool written = false;
    std::string writeError;
    std::thread encoder([&] {
        written = out.write->codec->write(out.tmp, {spec}, {ring.data()}, writeError);
        rows.abandon();
    });
    Status read;
    for (int y = 0; y < height && read.ok(); y += kBand) {
        const int end = std::min(height, y + kBand);
        if (!rows.waitForRoom(end)) break;  // the codec gave up: its error says why
        if (!reader->readRows(0, 0, n, y, end, static_cast<float*>(rows.rowForWriting(y)))) {
            read = Error(ErrorKind::Write,
                         out.path + ": the staged rows: " + (reader->error().empty() ? "unreadable" : reader->error()));
            rows.fail();
            break;
        }
        rows.publish(end);
    }
    encoder.join();
    if (!read.ok()) return read;  // the codec then only says the rows did not arrive
    if (!written) return Error(ErrorKind::Write, writeError.empty() ? out.path + ": write failed" : writeError);
    return {};
}

// The part's channels are one source's first 1, 3 or 4 components in order (every write, every
// part of a multi-part write_layers without a colorspace): read back as they are stored.
int inOrderChannels(const std::vector<imageio::LayerChannel>& channels) {
    const std::size_t n = channels.size();
    if (n != 1 && n != 3 && n != 4) return 0;
    for (std::size_t c = 0; c < n; ++c)
        if (channels[c].port != channels[0].port || channels[c].component != int(c)) return 0;
    return int(n);
}

// The tile's pixels of `texture` (a region-sized value that stores at least the tile), read back
// in bands of `side` rows and handed to the writer as whole rows of file tiles of part `part`.
Status writeTile(gpu::Backend& backend, gpu::TextureRef texture, Rect tile, int side, int ch, std::size_t part,
                 TiledOutput& out, const Graph& graph) {
    const Rect stored = texture.storage();
    if (!stored.contains(tile))
        return Error(ErrorKind::Internal, "tile " + tile.str() + " is not in the value's texture " + stored.str());
    // A converting write reads readChannels and stores ch.
    const int read = out.stored ? out.readChannels : ch;
    const std::size_t rowFloats = std::size_t(tile.w) * std::size_t(read);
    const std::size_t fileRowFloats = std::size_t(tile.w) * std::size_t(ch);
    std::vector<float> rows(rowFloats * std::size_t(side));
    std::vector<float> converted(out.stored ? fileRowFloats * std::size_t(side) : 0);
    // Rows [top, top + count) of the tile, in `rows`, into the file (converted first where it
    // stores other values).
    auto flush = [&](int top, int count) -> Status {
        const float* band = rows.data();
        if (out.stored) {
            GOUACHE_TRY(out.stored->rows(rows.data(), tile.w, count, read, converted.data(), graph.settings(),
                                         graph.baseDir()));
            band = converted.data();
        }
        std::string error;
        if (!out.writer->writePartRegion(part, tile.x, top, tile.w, count, band, fileRowFloats, error))
            return Error(ErrorKind::Write, out.path + ": " + error);
        return {};
    };
    // A value stored much larger than the tile (whole: the output of a node that stores it so, such
    // as box3): only the tile's rectangle, band by band, not every stored row in every tile.
    if (std::size_t(stored.w) * std::size_t(stored.h) > 2 * tile.area()) {
        for (int y = tile.y; y < tile.y1(); y += side) {
            const int count = std::min(side, tile.y1() - y);
            GOUACHE_TRY(backend.downloadRegion(texture, Rect{tile.x, y, tile.w, count}, read, rows.data(), rowFloats));
            GOUACHE_TRY(flush(y, count));
        }
        return {};
    }
    Status flushed;
    std::vector<float> stage(std::size_t(stored.w) * std::size_t(read) * std::size_t(side));
    int lastEnd = 0, bandTop = tile.y, filled = 0;
    Status st = backend.downloadRows(
        texture, read, gpu::Backend::Sample::Float, side,
        [&](int, int) -> void* { return flushed.ok() ? stage.data() : nullptr; },
        [&](int end) {
            for (int r = lastEnd; r < end && flushed.ok(); ++r) {
                const int y = stored.y + r;
                if (y < tile.y || y >= tile.y1()) continue;
                const float* from = stage.data() +
                                    std::size_t(r - lastEnd) * std::size_t(stored.w) * std::size_t(read) +
                                    std::size_t(tile.x - stored.x) * std::size_t(read);
                std::copy_n(from, rowFloats, rows.data() + std::size_t(filled) * rowFloats);
                if (++filled == side || y + 1 == tile.y1()) {
                    flushed = flush(bandTop, filled);
                    bandTop += filled;
                    filled = 0;
                }
            }
            lastEnd = end;
        });
    if (!flushed.ok()) return flushed;
    return st;
}

// A part whose channels come from several sources (a one-part write_layers), or any part of a
// write_layers through a colour space: blocks of `side` rows and a few file tiles across, each
// source's block read back with the components it gives (RGBA where a channel of it is converted:
// the conversion un-premultiplies by its alpha), converted as the untiled write converts (in
// double, rounded to float once, per pixel), assembled into the part's channels and written. The
// host holds a block per source, not the tile.
Status writeMixedTile(gpu::Backend& backend, const std::vector<gpu::TextureRef>& textures, Rect tile, int side,
                      std::size_t part, TiledOutput& out, const Graph& graph) {
    const std::vector<imageio::LayerChannel>& chans = out.channels[part];
    const std::size_t nch = chans.size();
    auto isConverted = [&](std::size_t c) {
        return part < out.converted.size() && c < out.converted[part].size() && out.converted[part][c];
    };
    std::vector<int> need(textures.size(), 0);          // components read from each source: 1, 3 or 4
    std::vector<bool> convert(textures.size(), false);  // a converted copy of the source's block
    for (std::size_t c = 0; c < nch; ++c) {
        const std::size_t s = std::size_t(chans[c].port);
        need[s] = std::max(need[s], isConverted(c) ? 4 : chans[c].component + 1);
        if (isConverted(c)) convert[s] = true;
    }
    std::size_t floatsPerPixel = nch;
    for (std::size_t s = 0; s < need.size(); ++s) {
        if (need[s] == 2) need[s] = 3;
        floatsPerPixel += std::size_t(need[s]);
        // The conversion's double copy, OCIO's float RGB and the converted floats.
        if (convert[s]) floatsPerPixel += 8 + 3 + 4;
    }
    for (std::size_t s = 0; s < textures.size(); ++s)
        if (need[s] && !textures[s].storage().contains(tile))
            return Error(ErrorKind::Internal,
                         "tile " + tile.str() + " is not in the value's texture " + textures[s].storage().str());
    // Blocks of at most 32 MiB of floats (what farm slurm's --mem counts: cli/RangePlan.cpp), whole
    // file tiles across (or the tile's width).
    const std::size_t budget = std::size_t(32) << 20;
    int across = int(std::max<std::size_t>(1, budget / (std::size_t(side) * std::size_t(side) * floatsPerPixel * 4)));
    const int block = std::min(tile.w, across * side);
    std::vector<std::vector<float>> got(textures.size()), conv(textures.size());
    std::vector<float> assembled(std::size_t(block) * std::size_t(side) * nch);
    std::string error;
    for (int y = tile.y; y < tile.y1(); y += side) {
        const int rows = std::min(side, tile.y1() - y);
        for (int x = tile.x; x < tile.x1(); x += block) {
            const Rect r{x, y, std::min(block, tile.x1() - x), rows};
            const std::size_t pixels = std::size_t(r.w) * std::size_t(r.h);
            for (std::size_t s = 0; s < textures.size(); ++s) {
                if (!need[s]) continue;
                got[s].resize(pixels * std::size_t(need[s]));
                GOUACHE_TRY(backend.downloadRegion(textures[s], r, need[s], got[s].data(),
                                                   std::size_t(r.w) * std::size_t(need[s])));
                if (!convert[s]) continue;
                conv[s].resize(got[s].size());
                if (Status cs =
                        imageio::convertColourFloats(got[s].data(), r.w, r.h, conv[s].data(), out.layersColorspace,
                                                     false, graph.settings(), graph.baseDir());
                    !cs.ok())
                    return Error(cs.error().kind, out.path + ": " + cs.error().message);
            }
            for (std::size_t c = 0; c < nch; ++c) {
                const std::size_t s = std::size_t(chans[c].port), n = std::size_t(need[s]);
                const float* from = (isConverted(c) ? conv[s] : got[s]).data() + chans[c].component;
                for (std::size_t i = 0; i < pixels; ++i) assembled[i * nch + c] = from[i * n];
            }
            if (!out.writer->writePartRegion(part, r.x, r.y, r.w, r.h, assembled.data(), std::size_t(r.w) * nch, error))
                return Error(ErrorKind::Write, out.path + ": " + error);
        }
    }
    return {};
}

// Every part of the output's tile.
Status writeOutputTile(gpu::Backend& backend, const std::vector<gpu::TextureRef>& textures, Rect tile, int side,
                       TiledOutput& out, const Graph& graph) {
    for (std::size_t p = 0; p < out.parts.size(); ++p) {
        const int ch = out.layersColorspace.empty() ? inOrderChannels(out.channels[p]) : 0;
        Status st =
            ch ? writeTile(backend, textures[std::size_t(out.channels[p][0].port)], tile, side, ch, p, out, graph)
               : writeMixedTile(backend, textures, tile, side, p, out, graph);
        if (!st.ok()) return st;
    }
    return {};
}

// The write and write_layers nodes the tiles feed (each once) and the values they write.
Status collectOutputs(const Graph& graph, const std::string& where, std::deque<TiledOutput>& outputs,
                      std::vector<PortRef>& sources) {
    for (const auto& o : graph.effectiveOutputs()) {
        const int i = graph.indexOf(o.node);
        const Node& n = graph.nodes()[std::size_t(i)];
        const bool layers = n.type->name == "write_layers";
        if (n.type->name != "write" && !layers)
            return Error(ErrorKind::Usage, where + "node '" + n.id + "' (" + n.type->name +
                                               "): render --tile writes only through write and write_layers nodes");
        bool seen = false;
        for (const auto& t : outputs) seen = seen || t.node == i;
        if (seen) continue;
        outputs.emplace_back();  // not moved: it owns its temporary file
        TiledOutput& out = outputs.back();
        out.node = i;
        out.layers = layers;
        out.sourceOfPort.assign(n.type->inputs.size(), -1);
        for (std::size_t p = 0; p < n.type->inputs.size(); ++p)
            if (const PortRef* src = n.inputFor(n.type->inputs[p].name)) {
                // A value on several ports (the beauty as a layer too) is read back once per block.
                auto at = std::find(out.sources.begin(), out.sources.end(), *src);
                out.sourceOfPort[p] = int(at - out.sources.begin());
                if (at == out.sources.end()) out.sources.push_back(*src);
            }
        if (out.sources.empty() || (!layers && out.sourceOfPort.front() != 0))
            return Error(
                ErrorKind::InvalidGraph,
                where + "node '" + n.id + "': " + (layers ? "nothing is connected" : "input 'in' is not connected"));
        for (const PortRef& src : out.sources)  // each value once: a value written twice is one output
            if (std::find(sources.begin(), sources.end(), src) == sources.end()) sources.push_back(src);
    }
    if (outputs.empty()) return Error(ErrorKind::Usage, where + "render --tile: the graph writes nothing");
    return {};
}

// Fused, folded, in place where the rule allows, textures region-sized; the result cache keeps
// whole values only (EvaluatorOptions::cacheWholeValuesOnly: what a tile computes whole is the
// same in every tile, its own regions never come again). Tiles are planned as if the cache were
// on, so whole values are not overwritten in place: their peaks hold whatever budget the render
// gives the cache (renderTiled sets it), none included.
EvaluatorOptions tiledEvaluatorOptions() {
    EvaluatorOptions eo;
    eo.regionSizedValues = true;
    eo.fuse = true;
    eo.foldConstants = true;
    eo.cacheBytes = 1;  // on, for the in-place rule; renderTiled sets the budget
    eo.cacheWholeValuesOnly = true;
    eo.keepBytes = false;
    return eo;
}

PlanOptions tiledPlanOptions(const EvaluatorOptions& eo, const std::vector<PortRef>& sources) {
    PlanOptions base;
    base.outputs = sources;
    base.fuse = eo.fuse;
    base.foldConstants = eo.foldConstants;
    base.inPlace = inPlaceRule(eo);
    base.keepBytes = false;
    return base;
}

// The output's file at `frame` (`whole`: that frame's untiled plan, for the values' sizes and
// hashes), refused unless it is an EXR, TIFF, PNG or JPEG of the frame's size.
Status prepareTiledWrite(const Graph& graph, TiledOutput& out, const Plan& whole, Size frameSize, int frame,
                         const std::string& where) {
    const Node& n = graph.nodes()[std::size_t(out.node)];
    out.path.clear();
    out.tmp.clear();
    std::vector<std::uint64_t> hashes(std::size_t(imageio::kWriteLayersPorts), 0);
    std::vector<bool> connected(std::size_t(imageio::kWriteLayersPorts), false);
    std::vector<std::uint64_t> sourceHash(out.sources.size(), 0);
    for (std::size_t s = 0; s < out.sources.size(); ++s) {
        // Two writes of one value share its output (the plan lists it once).
        const PortRef& source = out.sources[s];
        const Node& src = graph.nodes()[std::size_t(graph.indexOf(source.node))];
        const std::string name = source.node + "." + (source.port.empty() ? src.type->outputs.at(0) : source.port);
        const ValueInfo* v = nullptr;
        for (std::size_t i = 0; i < whole.outputs.size(); ++i)
            if (whole.outputNames.at(i) == name) v = whole.value(whole.outputs[i]);
        if (!v || !(v->size == frameSize))
            return Error(ErrorKind::Usage,
                         where + "node '" + n.id + "': render --tile writes images of the tiled frame's size only");
        sourceHash[s] = v->hash;
    }
    for (std::size_t p = 0; p < out.sourceOfPort.size() && p < hashes.size(); ++p)
        if (const int s = out.sourceOfPort[p]; s >= 0) hashes[p] = sourceHash[std::size_t(s)], connected[p] = true;
    auto refuse = [&](const std::string& what) {
        return Error(ErrorKind::Usage,
                     where + "node '" + n.id + "': render --tile writes " + what + ", not '" + out.path + "'");
    };
    auto placed = [&](Error e) {  // the node's own error, after the graph file's name
        e.message = where + e.message;
        return e;
    };
    out.parts.clear();
    out.channels.clear();
    out.converted.clear();
    out.layersColorspace.clear();
    if (out.layers) {
        auto prepared = imageio::prepareLayers(n.paramSet(frame), graph.settings(), graph.baseDir(), connected,
                                               frameSize, imageio::layersHashOf(hashes));
        if (!prepared.ok()) return placed(prepared.error());
        out.path = prepared->path;
        out.tmp = prepared->tmp;
        out.parts = std::move(prepared->parts);
        out.layersColorspace = prepared->colorspace;
        const auto& colour = prepared->colourPorts;
        for (auto& part : prepared->sources) {
            out.converted.emplace_back();
            for (auto& c : part) {  // port → source index
                out.converted.back().push_back(!out.layersColorspace.empty() &&
                                               std::find(colour.begin(), colour.end(), c.port) != colour.end());
                c.port = out.sourceOfPort.at(std::size_t(c.port));
            }
            out.channels.push_back(std::move(part));
        }
        return {};
    }
    auto prepared =
        imageio::prepareWrite(n.paramSet(frame), graph.settings(), graph.baseDir(), hashToHex(hashes[0]), frameSize);
    if (!prepared.ok()) return placed(prepared.error());
    out.path = prepared->path;
    out.tmp = prepared->tmp;
    if (!out.stage.empty()) discardTemporary(out.stage);
    out.stage.clear();
    out.parts = {prepared->spec};
    if (writesThroughStage(*prepared)) {
        // The file's own samples (straight, sRGB-encoded: what the codec would store), deflated at
        // level 1: read once, it is not worth level 6's time (twice the whole render's, for a JPEG).
        imagefile::ImagePart staged = prepared->spec;
        staged.attributes.clear();
        staged.compression = "zip:1";
        out.stage = temporaryPathFor(prepared->path + ".tif");
        out.parts = {staged};
    } else if (!imagefile::tiledWriterSupports(prepared->path, prepared->spec)) {
        return refuse(
            "EXR, TIFF, PNG and JPEG files only (a TIFF of 1, 3 or 4 channels, 8, 16-bit or float, none, zip, lzw or "
            "packbits)");
    }
    out.channels.emplace_back();
    for (int c = 0; c < prepared->channels; ++c) out.channels.back().push_back({0, c});
    out.stored.reset();
    out.write = std::make_unique<imageio::PreparedWrite>(std::move(*prepared));
    if (!out.write->passthrough(out.write->channels)) {  // the stored values are converted band by band
        out.stored = std::make_unique<imageio::StoredValues>(*out.write);
        out.readChannels = out.write->colorspace.empty() ? out.write->channels : 4;
    }
    return {};
}

}  // namespace

PlanOptions tiledPlanBase(const std::vector<PortRef>& outputs) {
    return tiledPlanOptions(tiledEvaluatorOptions(), outputs);
}

Result<Tiling> planTiledRender(const Graph& graph, const std::string& tile, const MemoryBudget& budget,
                               const gpu::DeviceLimits* device) {
    std::deque<TiledOutput> outputs;
    std::vector<PortRef> sources;
    GOUACHE_TRY(collectOutputs(graph, "", outputs, sources));
    return tilingFromOption(graph, tiledPlanOptions(tiledEvaluatorOptions(), sources), tile, budget, device);
}

Status canRenderTiled(const Graph& graph, const GraphOptions& go) {
    std::deque<TiledOutput> outputs;
    std::vector<PortRef> sources;
    GOUACHE_TRY(collectOutputs(graph, "", outputs, sources));
    auto whole = Plan::build(graph, tiledPlanOptions(tiledEvaluatorOptions(), sources));
    if (!whole.ok()) return whole.error();
    const ValueInfo* first = whole->outputs.empty() ? nullptr : whole->value(whole->outputs.front());
    if (!first) return Error(ErrorKind::Internal, "render --tile: the plan has no output");
    for (auto& out : outputs) {
        Status st = prepareTiledWrite(graph, out, *whole, first->size, graph.settings().frame, "");
        if (!out.tmp.empty()) discardTemporary(out.tmp);
        out.tmp.clear();
        if (!st.ok()) return st;
    }
    return {};
}

std::size_t untiledHostExtras(const Graph& graph, const Plan& plan, std::size_t frames) {
    std::size_t bytes = kProcessBaselineBytes;
    const std::size_t queued = std::min<std::size_t>(3, std::max<std::size_t>(frames, 1));
    for (const auto& st : plan.steps) {
        const std::string& type = graph.nodes()[std::size_t(st.node)].type->name;
        if (type == "write" || type == "write_layers") {
            for (const auto& in : st.inputs)
                if (const ValueInfo* v = in ? plan.value(*in) : nullptr)
                    bytes += (queued + 1) * std::size_t(v->size.width) * std::size_t(v->size.height) * 16;
        } else if (type == "read") {
            for (auto k : st.outputs)
                if (const ValueInfo* v = plan.value(k))
                    bytes += 2 * std::size_t(v->size.width) * std::size_t(v->size.height) * 16;
        }
    }
    return bytes;
}

UntiledVerdict judgeUntiled(const Graph& graph, const Plan& plan, const GraphOptions& go, bool softwareLikely,
                            std::size_t frames, bool regionSized) {
    UntiledVerdict v;
    const MemoryBudget budget = textureBudget(go, nullptr, softwareLikely, untiledHostExtras(graph, plan, frames));
    gpu::DeviceLimits anyDevice = anyDeviceLimits();
    anyDevice.memoryBytes = budget.bytes;
    anyDevice.memorySource = budget.source;
    const Status fits = checkPlanFits(graph, plan, anyDevice, regionSized);
    if (fits.ok()) return v;
    const bool sideFits = checkPlanFits(graph, plan, anyDeviceLimits(), regionSized).ok();
    auto refuse = [&](const std::string& why) {
        v.kind = UntiledVerdict::Refused;
        v.error = Error(fits.error().kind, fits.error().message + why);
        return v;
    };
    // Beyond the host's share alone, a frame that tiles cannot help renders untiled, as before.
    const bool hostShareOnly = !budget.given && sideFits;
    if (Status can = canRenderTiled(graph, go); !can.ok()) {
        if (hostShareOnly) return v;
        return refuse("; it cannot be rendered in tiles: " + can.error().message);
    }
    const gpu::DeviceLimits sides = anyDeviceLimits();
    auto tiles = planTiledRender(graph, "auto", textureBudget(go, nullptr, softwareLikely, kTiledHostExtras), &sides);
    if (!tiles.ok()) {
        if (hostShareOnly) return v;
        return refuse("; no tiles fit either: " + tiles.error().message);
    }
    v.kind = UntiledVerdict::Tiles;
    v.reason = "untiled, " + withoutAdvice(fits.error()) + ": rendering it in tiles";
    v.tiling = std::move(*tiles);
    return v;
}

int renderTiled(const GraphOptions& go, Graph& graph, const FrameList& frames, TiledRenderOptions options) {
    const std::string where = go.graphPath + ": ";
    // As renderSequence reports frames: a bar (moving with the tiles) or JSON lines, and the end
    // event, which a failure before the first frame sends too.
    FrameProgress progress(options.progress, frames.size());
    SequenceSummary summary;
    auto fail = [&](const std::string& prefix, const Error& e) {
        summary.errors.push_back(e);
        progress.end(summary);
        return report(prefix, e);
    };
    // Every output is a write: its input is what the tiles compute.
    std::deque<TiledOutput> outputs;  // not moved: each owns its temporary file
    std::vector<PortRef> sources;
    if (Status st = collectOutputs(graph, where, outputs, sources); !st.ok()) return fail("", st.error());
    EvaluatorOptions eo = tiledEvaluatorOptions();
    eo.memoryLimit = memoryLimitOf(go);
    eo.memoryLimitSource = "--memory-limit " + go.memoryLimit;
    const PlanOptions base = tiledPlanOptions(eo, sources);
    const bool quiet = options.quiet;

    // The device first: --tile auto sizes the tiles to its memory and its largest texture.
    const auto t0 = std::chrono::steady_clock::now();
    std::unique_ptr<gpu::Backend> backend = std::move(options.backend);
    if (!backend) {
        auto opts = gpu::parseGpuOption(options.gpuOption);
        if (!opts.ok()) return fail("", opts.error());
        auto started = gpu::GlBackend::create(*opts);
        if (!started.ok()) return fail("", started.error());
        backend = std::move(*started);
        if (!quiet) std::printf("gpu: %s\n", backend->describe().c_str());
    }
    const gpu::DeviceLimits device = backend->limits();
    const MemoryBudget budget = textureBudget(go, &device, false, kTiledHostExtras);
    auto tiling = tilingFromOption(graph, base, options.tile, budget, &device);
    if (!tiling.ok()) {  // the option's own problems are not the graph file's
        const bool option = tiling.error().message.rfind("--tile", 0) == 0;
        return fail(option ? "" : where, tiling.error());
    }
    const int side = exrTileSide(*tiling);
    if (side < 16)
        return fail("", Error(ErrorKind::Usage, "--tile " + options.tile +
                                                    ": tile sides must be multiples of 16 (the file's "
                                                    "tiles are whole within them)"));
    if (!quiet) {
        if (!options.reason.empty()) std::printf("%s\n", options.reason.c_str());
        std::printf("tiles: %dx%d of %dx%d over %dx%d, halo overhead %.2f%%, file tiles of %d", tiling->columns,
                    tiling->rows, tiling->tile.width, tiling->tile.height, tiling->frame.width, tiling->frame.height,
                    100.0 * tiling->haloOverhead(), side);
        if (options.tile == "auto")
            std::printf(", each within %.1f MiB (%s)", double(budget.bytes) / (1024.0 * 1024.0), budget.source.c_str());
        std::printf("\n");
    }
    // The cache of whole values: --cache-size, else as much as they take; within --memory-limit
    // (and by default within the device's or host's budget) only what it leaves beside a tile's
    // peak, so that the textures and the cache together stay within it.
    const std::size_t leftover = budget.bytes > tiling->peakBytesPerTile ? budget.bytes - tiling->peakBytesPerTile : 0;
    eo.cacheBytes = options.cacheMb >= 0 ? std::size_t(options.cacheMb * 1024 * 1024) : tiling->wholeValueBytes;
    if (budget.given || options.cacheMb < 0) eo.cacheBytes = std::min(eo.cacheBytes, leftover);
    // Textures pooled across tiles stay within one tile's peak and the cache: a tile whose
    // regions take other sizes (the frame's last column and row) replaces the free ones instead
    // of adding to them.
    backend->setPoolCapacity(tiling->peakBytesPerTile + eo.cacheBytes);
    // --report and --dot: the last frame's values read back tile by tile, its passes summed.
    const bool reporting = !options.reportPath.empty() || !options.dotPath.empty();
    eo.gpuTiming = reporting;
    std::optional<ReportRecorder> recorder;
    bool recording = false;
    const Evaluator* evaluator = nullptr;  // its lastPlan() is the tile's while the tile runs
    if (!options.reportPath.empty()) {
        recorder.emplace(*backend);
        eo.afterStep = [&](const PlanStep& step, const std::vector<gpu::TextureRef>& outs) {
            if (recording && evaluator->lastPlan()) recorder->afterStep(graph, *evaluator->lastPlan(), step, outs);
        };
    }
    std::vector<gpu::PassTiming> lastTimings;  // per label, summed over the last frame's tiles
    int peakTextures = 0;
    std::optional<Plan> reportPlan;                     // the last frame's untiled plan, the writes included
    std::map<std::pair<int, int>, std::size_t> notRun;  // (node, SkipReason): the last frame's tiles
    Evaluator ev(*backend, eo);
    evaluator = &ev;
    int cacheHits = 0;
    std::size_t peakBytes = 0;
    std::uint64_t passes = 0;
    std::vector<int> writeNodes;
    for (const auto& out : outputs) writeNodes.push_back(out.node);
    int skipped = 0;
    std::vector<std::string> writeIds;
    for (int n : writeNodes) writeIds.push_back(graph.nodes()[std::size_t(n)].id);
    const bool printWrites = !quiet && (frames.size() == 1 || options.progress == ProgressMode::None);
    for (int frame : frames.frames) {
        std::vector<std::string> existing;
        if (options.skipExisting && outputFilesComplete(graph, writeNodes, frame, existing, /*bandAboveFloats=*/0)) {
            ++skipped;
            ++summary.skipped;
            if (printWrites)
                std::printf("skipped frame %d: its output%s exist%s\n", frame, existing.size() == 1 ? "" : "s",
                            existing.size() == 1 ? "s" : "");
            progress.frame(frame, "skipped", writeIds, existing, 0.0);
            continue;
        }
        const auto frameStart = std::chrono::steady_clock::now();
        graph.settings().frame = frame;
        auto whole = Plan::build(graph, base);  // the values' hashes, stamped into the files
        if (!whole.ok()) return fail(where, whole.error());
        recording = reporting && frame == frames.frames.back();
        if (recording) {
            PlanOptions withWrites = base;
            withWrites.outputs.clear();
            auto p = Plan::build(graph, withWrites);
            if (!p.ok()) return fail(where, p.error());
            reportPlan = std::move(*p);
            lastTimings.clear();
            notRun.clear();
            if (recorder) recorder->setWholePlan(&*whole);
        }
        for (TiledOutput& out : outputs) {
            out.committed = false;
            if (Status st = prepareTiledWrite(graph, out, *whole, tiling->frame, frame, where); !st.ok())
                return fail("", st.error());
            std::string error;
            out.writer =
                imagefile::TiledImageWriter::create(out.stage.empty() ? out.tmp : out.stage, out.parts, side, error);
            if (!out.writer) return fail("", Error(ErrorKind::Write, out.path + ": " + error));
        }
        std::size_t tilesDone = 0;
        for (const PlannedTile& t : tiling->tiles) {
            ev.setRegionOfInterest(t.rect);
            if (Status st = ev.evaluate(graph, sources); !st.ok()) return fail(where, st.error());
            peakBytes = std::max(peakBytes, ev.lastStats().peakLiveBytes);
            peakTextures = std::max(peakTextures, ev.lastStats().peakLiveTextures);
            if (recording)
                for (const SkippedNode& skip : ev.lastPlan()->skipped)
                    if (skip.reason != SkipReason::Unreachable && skip.reason != SkipReason::NotNeeded)
                        ++notRun[{skip.node, int(skip.reason)}];
            if (recording)
                for (const auto& timing : ev.lastStats().timings) {
                    auto same = std::find_if(lastTimings.begin(), lastTimings.end(),
                                             [&](const gpu::PassTiming& x) { return x.label == timing.label; });
                    if (same == lastTimings.end()) lastTimings.push_back(timing);
                    else same->gpuMilliseconds += timing.gpuMilliseconds;
                }
            passes += ev.lastStats().passes;
            cacheHits += ev.lastStats().cacheHits;
            for (auto& out : outputs) {
                std::vector<gpu::TextureRef> textures;
                for (const PortRef& src : out.sources) {
                    auto tex = ev.texture(src);
                    if (!tex.ok()) return fail(where, tex.error());
                    textures.push_back(*tex);
                }
                if (Status st = writeOutputTile(*backend, textures, t.rect, side, out, graph); !st.ok())
                    return fail("", st.error());
            }
            // The next tile reuses these textures (region-sized textures round their sides, so
            // tiles whose halos the frame's edges clip take the interior's sizes: storedRectFor);
            // free textures beyond one tile's peak go (sizes no later tile may ask for).
            backend->trimPool(tiling->peakBytesPerTile + eo.cacheBytes);
            progress.tile(frame, ++tilesDone, tiling->tiles.size());
        }
        for (auto& out : outputs) {
            std::string error;
            if (!out.writer->finish(error)) return fail("", Error(ErrorKind::Write, out.path + ": " + error));
            out.writer.reset();
            if (!out.stage.empty()) {
                Status streamed = streamStage(out);
                discardTemporary(out.stage);
                out.stage.clear();
                if (!streamed.ok()) return fail("", streamed.error());
            }
            if (Status st = commitTemporary(out.tmp, out.path); !st.ok()) return fail("", st.error());
            out.committed = true;
            if (printWrites) std::printf("wrote %s\n", out.path.c_str());
        }
        ++summary.rendered;
        std::vector<std::string> paths;
        for (const auto& out : outputs) paths.push_back(out.path);
        progress.frame(frame, "rendered", writeIds, paths,
                       std::chrono::duration<double>(std::chrono::steady_clock::now() - frameStart).count());
    }
    if (recorder) recorder->setWholePlan(nullptr);  // the last frame's plan is gone
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (!quiet && skipped) std::printf("skipped %d frame(s): outputs exist\n", skipped);
    if (!quiet && std::size_t(skipped) < frames.size()) {
        std::printf("rendered %zu frame(s), %zu tile(s) each, %llu pass(es)", frames.size() - std::size_t(skipped),
                    tiling->tiles.size(), static_cast<unsigned long long>(passes));
        if (cacheHits) std::printf(", %d whole value(s) from the cache", cacheHits);
        std::printf(", in %.3f s; peak textures per tile %.1f MiB\n", seconds, double(peakBytes) / (1024.0 * 1024.0));
    }
    if (reportPlan) {
        char tilingText[160];
        std::snprintf(tilingText, sizeof tilingText, "%zu tiles of %dx%d (%d across, %d down), halo overhead %.2f%%",
                      tiling->tiles.size(), tiling->tile.width, tiling->tile.height, tiling->columns, tiling->rows,
                      100.0 * tiling->haloOverhead());
        if (!options.dotPath.empty()) {
            DotOptions d;
            d.title = std::filesystem::path(go.graphPath).filename().string();
            d.gpuMs = gpuMsPerNode(lastTimings);
            if (Status w = writeTextFile(options.dotPath, planToDot(graph, *reportPlan, d)); !w.ok())
                return fail("--dot: ", w.error());
            if (!quiet) std::printf("wrote %s\n", options.dotPath.c_str());
        }
        if (recorder) {
            recorder->finish();
            ReportRun run;
            run.graphPath = go.graphPath;
            run.commandLine = options.commandLine;
            run.gpu = backend->describe();
            run.frames = frames.size() == 1
                             ? std::to_string(frames.frames.front())
                             : std::to_string(frames.frames.front()) + "-" + std::to_string(frames.frames.back()) +
                                   " (" + std::to_string(frames.size()) + " frames)";
            run.seconds = seconds;
            run.peakTextures = peakTextures;
            run.peakBytes = peakBytes;
            run.timings = lastTimings;
            run.tiling = tilingText;
            for (const auto& [what, count] : notRun) {
                std::string& note = run.tileNotes[graph.nodes()[std::size_t(what.first)].id];
                note += (note.empty() ? "" : "; ") + std::string("in ") + std::to_string(count) + " of " +
                        std::to_string(tiling->tiles.size()) + " tiles " + skipReasonName(SkipReason(what.second));
            }
            if (Status w = writeReport(options.reportPath, graph, *reportPlan, *recorder, run); !w.ok())
                return fail("--report: ", w.error());
            if (!quiet) std::printf("wrote %s\n", options.reportPath.c_str());
        }
    } else if (reporting && !quiet) {
        std::printf("no report: the last frame was not rendered\n");
    }
    summary.seconds = progress.elapsed();
    progress.end(summary);
    if (options.stats)
        std::printf("planned peak per tile %.1f MiB; result cache for whole values %.1f MiB (%zu held at the end)\n",
                    double(tiling->peakBytesPerTile) / (1024.0 * 1024.0), double(eo.cacheBytes) / (1024.0 * 1024.0),
                    ev.cache().entries());
    std::fflush(nullptr);
    return finishStdout(0);
}

}  // namespace gouache::cli
