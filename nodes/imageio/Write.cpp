// `write`: a sink that encodes its input into a file, atomically (conventions: nodes/imageio/ImageIO.cpp).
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

NodeType makeWriteType() {
    NodeType t;
    t.name = "write";
    t.family = "image";
    t.description = "Writes its input to an image file (atomically: a temporary file renamed into place)";
    t.version = 1;
    t.inputs = {PortSpec{"in", false, "the image to write (linear premultiplied RGBA)"}};
    t.outputs = {};  // a sink
    t.params = {
        pathParam("path", "",
                  "file to write: .exr, .tif/.tiff, .png or .jpg/.jpeg, the extension picks the format; the folder "
                  "must exist"),
        enumParam("datatype", "auto", {"auto", "uint8", "uint16", "half", "float"},
                  "stored type: auto = uint8 for png/jpg, uint16 for tif, half for exr, float otherwise"),
        enumParam("transfer", "auto", {"auto", "linear", "srgb"},
                  "how linear colour is stored: auto = srgb for integer datatypes, linear for half/float"),
        compressionParam(
            "", false,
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
        if (Status f = checkWritableFormat(ctx.params.getString("path")); !f.ok())
            return Error(f.error()).about("path");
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

}  // namespace gouache::imageio

namespace gouache {

std::size_t writeStagingBytes(const ParamSet& params, const GraphSettings& settings, const std::string& baseDir,
                              Size size) {
    auto w = imageio::prepareWrite(params, settings, baseDir, {}, size);
    if (!w.ok()) return std::size_t(size.width) * std::size_t(size.height) * 16;  // the write will report it
    discardTemporary(w->tmp);  // never created: only its registration goes
    return imageio::stagingFor(*w, size, settings.format).bytes;
}

}  // namespace gouache
