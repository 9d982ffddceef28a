// Colour spaces at the file boundary: the `colorspace` param of read and the writers (nodes/imageio/Colourspace.h).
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
        return Error(ErrorKind::Input,
                     "colorspace \"" + printable(colorspace) +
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

Status convertColourFloats(const float* in, int width, int height, float* out, const std::string& colorspace,
                           bool toWorking, const GraphSettings& settings, const std::string& baseDir) {
    const std::size_t n = std::size_t(width) * std::size_t(height) * 4;
    if (trim(colorspace).empty()) {
        if (out != in) std::copy(in, in + n, out);
        return {};
    }
    ImageD d(width, height, ImageD::NoInit{});
    std::copy(in, in + n, d.pixels.begin());
    GOUACHE_TRY(convertColour(d, colorspace, toWorking, settings, baseDir));
    std::copy(d.pixels.begin(), d.pixels.end(), out);
    return {};
}

}  // namespace gouache::imageio
