// ocio: OpenColorIO colour management through OCIO's GPU processor, with OCIO's CPU processor as
// the reference (it is the authoritative implementation; the formulas live in OCIO).
//
// Modes
//   colorspace  src → dst colour-space conversion (names or roles of the config)
//   display     src → (display, view), the config's display/view transform
//   file        a LUT file (.cube, .spi3d, .spi1d, .clf, … anything OCIO reads): Jargstorff's
//               "film stock" 3-D LUT
// Every mode takes `direction` (forward / inverse).
//
// Config: the `config` param, else the graph setting `ocio_config` (both relative to the graph's
// folder; `gouache render --ocio` sets the latter), else $OCIO. There is no silent fallback:
// colorspace and display modes fail with an Input error naming the places tried when none gives
// a config. File mode needs no colour spaces, so without a config
// it uses OCIO's built-in raw config (the LUT path is resolved against the graph's folder by us).
//
// Pixels: the input is premultiplied; with `premultiplied` on (the default) colour is
// un-premultiplied where alpha > 0, transformed and re-premultiplied, and pixels with alpha ≤ 0
// pass unchanged (OCIO transforms need not map black to black). Alpha is never transformed.
//
// Cache identity: the hash takes the config's resolved path, size, mtime and getCacheID() (which
// covers the LUT files the config references, as they were when the config was loaded), and in
// file mode the LUT's path, size and mtime. OCIO caches LUT files by path alone, so when a config
// or a file-mode LUT changes on disk every OCIO cache is cleared and configs are reloaded.
#include "nodes/color/Ocio.h"

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <map>
#include <mutex>
#include <system_error>

#include "graph/Fusion.h"
#include "graph/Graph.h"

namespace gouache::color {

namespace fs = std::filesystem;

namespace {

struct FileStamp {
    bool exists = false;
    std::uintmax_t size = 0;
    std::int64_t mtime = 0;
    bool operator==(const FileStamp&) const = default;
};

FileStamp stampOf(const std::string& path) {
    FileStamp s;
    std::error_code ec;
    if (!fs::is_regular_file(path, ec)) return s;
    s.exists = true;
    s.size = fs::file_size(path, ec);
    auto t = fs::last_write_time(path, ec);
    s.mtime = ec ? -1 : std::int64_t(t.time_since_epoch().count());
    return s;
}

// The one state the colour nodes keep. OpenColorIO caches LUT files and processors process-wide,
// by path (OCIO::ClearAllCaches clears them for every caller), so the configs that mirror those
// caches are process-wide too, in this one object, shared by the ocio node and the read/write
// colour conversions (loadConfigFile). Everything else a node keeps lives in its evaluator's
// services (graph/NodeServices.h).
struct OcioState {
    std::mutex mutex;
    struct CachedConfig {
        FileStamp stamp;
        OCIO::ConstConfigRcPtr config;
    };
    std::map<std::string, CachedConfig> configs;  // by resolved path
    std::map<std::string, FileStamp> lutStamps;   // file-mode LUTs seen so far
    OCIO::ConstConfigRcPtr raw;
    std::map<std::string, int> lutCounts;  // ocioLutCount, by processor cache ID

    // OCIO keeps LUT files (and processors) cached by path: after an edit on disk, start afresh.
    void forgetEverythingLocked() {
        OCIO::ClearAllCaches();
        configs.clear();
        raw.reset();
    }
};
OcioState g_ocio;

struct ConfigChoice {
    std::string path;              // empty: none given
    std::string from;              // "param 'config'" or "$OCIO"
    std::optional<Error> refused;  // by the sandbox (core/PathPolicy.h): never opened
};

ConfigChoice chooseConfig(const ParamSet& ps, const GraphSettings& settings, const std::string& baseDir) {
    const std::string& p = ps.getString("config");
    ConfigChoice c;
    if (!p.empty()) {
        c = {resolvePath(baseDir, p), "param 'config'", std::nullopt};
        if (Status a = allowedToRead(settings, c.path, "config"); !a.ok()) c.refused = a.error();
    } else if (!settings.ocioConfig.empty()) {
        c = {resolvePath(baseDir, settings.ocioConfig), "graph setting 'ocio_config'", std::nullopt};
        if (Status a = allowedToRead(settings, c.path, "config"); !a.ok())
            c.refused = Error(ErrorKind::Forbidden, "/settings/ocio_config: " + a.error().message);
    } else if (const char* env = std::getenv("OCIO"); env && *env) {
        c = {env, "$OCIO", std::nullopt};  // the operator's, not the graph's: the sandbox leaves it alone
    }
    return c;
}

std::string oneLine(std::string s) {
    for (char& c : s)
        if (c == '\n' || c == '\r') c = ' ';
    return s;
}

// Every file a config's transforms read (each FileTransform's source, resolved as OCIO resolves
// it: search paths, context variables), with what names it. Every colour space, look, view
// transform and named transform counts, used or not: what a config may read is judged whole.
std::vector<std::pair<std::string, std::string>> filesOfConfig(const OCIO::ConstConfigRcPtr& cfg) {
    std::vector<std::pair<std::string, std::string>> files;
    const OCIO::ConstContextRcPtr context = cfg->getCurrentContext();
    std::function<void(const OCIO::ConstTransformRcPtr&, const std::string&)> walk =
        [&](const OCIO::ConstTransformRcPtr& t, const std::string& owner) {
            if (!t) return;
            if (auto group = OCIO::DynamicPtrCast<const OCIO::GroupTransform>(t)) {
                for (int i = 0; i < group->getNumTransforms(); ++i) walk(group->getTransform(i), owner);
            } else if (auto file = OCIO::DynamicPtrCast<const OCIO::FileTransform>(t)) {
                try {
                    files.emplace_back(context->resolveFileLocation(file->getSrc()), owner);
                } catch (const std::exception&) {
                    // Not found: OCIO reports it when the processor is built; nothing is read.
                }
            }
        };
    for (int i = 0; i < cfg->getNumColorSpaces(OCIO::SEARCH_REFERENCE_SPACE_ALL, OCIO::COLORSPACE_ALL); ++i) {
        const char* name = cfg->getColorSpaceNameByIndex(OCIO::SEARCH_REFERENCE_SPACE_ALL, OCIO::COLORSPACE_ALL, i);
        if (auto cs = cfg->getColorSpace(name)) {
            const std::string owner = std::string("colour space '") + name + "'";
            walk(cs->getTransform(OCIO::COLORSPACE_DIR_TO_REFERENCE), owner);
            walk(cs->getTransform(OCIO::COLORSPACE_DIR_FROM_REFERENCE), owner);
        }
    }
    for (int i = 0; i < cfg->getNumLooks(); ++i) {
        const char* name = cfg->getLookNameByIndex(i);
        if (auto look = cfg->getLook(name)) {
            walk(look->getTransform(), std::string("look '") + name + "'");
            walk(look->getInverseTransform(), std::string("look '") + name + "'");
        }
    }
    for (int i = 0; i < cfg->getNumViewTransforms(); ++i) {
        const char* name = cfg->getViewTransformNameByIndex(i);
        if (auto vt = cfg->getViewTransform(name)) {
            walk(vt->getTransform(OCIO::VIEWTRANSFORM_DIR_TO_REFERENCE), std::string("view transform '") + name + "'");
            walk(vt->getTransform(OCIO::VIEWTRANSFORM_DIR_FROM_REFERENCE),
                 std::string("view transform '") + name + "'");
        }
    }
    for (int i = 0; i < cfg->getNumNamedTransforms(OCIO::NAMEDTRANSFORM_ALL); ++i) {
        const char* name = cfg->getNamedTransformNameByIndex(OCIO::NAMEDTRANSFORM_ALL, i);
        if (auto nt = cfg->getNamedTransform(name)) {
            walk(nt->getTransform(OCIO::TRANSFORM_DIR_FORWARD), std::string("named transform '") + name + "'");
            walk(nt->getTransform(OCIO::TRANSFORM_DIR_INVERSE), std::string("named transform '") + name + "'");
        }
    }
    return files;
}

// Under the sandbox a config the graph names may read only files the sandbox allows (the
// operator's own, $OCIO or --ocio, reads what it likes).
Status checkConfigFiles(const OCIO::ConstConfigRcPtr& cfg, const ConfigChoice& choice, const GraphSettings& settings) {
    if (!settings.paths || choice.from == "$OCIO" || settings.paths->namedByOperator(choice.path)) return {};
    for (const auto& [file, owner] : filesOfConfig(cfg))
        if (auto why = settings.paths->refuseRead(file)) {
            Error e(ErrorKind::Forbidden,
                    "config '" + choice.path + "' (" + owner + ") reads a LUT file outside the sandbox: " + *why);
            if (choice.from == "param 'config'") return std::move(e).about("config");
            e.message = "/settings/ocio_config: " + e.message;
            return e;
        }
    return {};
}

Result<OCIO::ConstConfigRcPtr> loadConfig(const ConfigChoice& choice) {
    return loadConfigFile(choice.path, "config '" + choice.path + "' (from " + choice.from + ")");
}

OCIO::ConstConfigRcPtr rawConfig() {
    std::lock_guard lock(g_ocio.mutex);
    if (!g_ocio.raw) g_ocio.raw = OCIO::Config::CreateRaw();
    return g_ocio.raw;
}

std::string listOf(const std::vector<std::string>& names) {
    if (names.empty()) return "(none)";
    std::string s;
    const std::size_t shown = std::min<std::size_t>(names.size(), 40);
    for (std::size_t i = 0; i < shown; ++i) s += (i ? ", " : "") + names[i];
    if (names.size() > shown) s += ", … and " + std::to_string(names.size() - shown) + " more";
    return s;
}

std::string colorSpacesOf(const OCIO::ConstConfigRcPtr& cfg) {
    std::vector<std::string> spaces, roles;
    for (int i = 0; i < cfg->getNumColorSpaces(); ++i) spaces.emplace_back(cfg->getColorSpaceNameByIndex(i));
    for (int i = 0; i < cfg->getNumRoles(); ++i) roles.emplace_back(cfg->getRoleName(i));
    return listOf(spaces) + " (roles: " + listOf(roles) + ")";
}

Status checkColorSpace(const OCIO::ConstConfigRcPtr& cfg, const std::string& param, const std::string& name,
                       const ConfigChoice& choice) {
    if (!name.empty() && cfg->getColorSpace(name.c_str())) return {};
    const std::string what = name.empty() ? "is empty" : "names no colour space: '" + name + "'";
    return Error(ErrorKind::InvalidGraph,
                 "param '" + param + "' " + what + "; config '" + choice.path + "' has " + colorSpacesOf(cfg))
        .about(param);
}

OCIO::TransformDirection directionOf(const ParamSet& ps) {
    return ps.getString("direction") == "inverse" ? OCIO::TRANSFORM_DIR_INVERSE : OCIO::TRANSFORM_DIR_FORWARD;
}

OCIO::Interpolation interpolationOf(const ParamSet& ps) {
    const std::string& s = ps.getString("interpolation");
    if (s == "linear") return OCIO::INTERP_LINEAR;
    if (s == "tetrahedral") return OCIO::INTERP_TETRAHEDRAL;
    if (s == "nearest") return OCIO::INTERP_NEAREST;
    return OCIO::INTERP_BEST;
}

// Validates the params against the config and builds the processor; errors name the param and
// list what the config offers.
Result<OCIO::ConstProcessorRcPtr> makeProcessor(const ParamSet& ps, const GraphSettings& settings,
                                                const std::string& baseDir) {
    const std::string& mode = ps.getString("mode");
    const ConfigChoice choice = chooseConfig(ps, settings, baseDir);
    if (choice.refused) return *choice.refused;
    try {
        if (mode == "file") {
            const std::string& param = ps.getString("file");
            if (param.empty())
                return Error(ErrorKind::InvalidGraph, "param 'file' is empty: name a LUT file (.cube, .spi3d, ...)")
                    .about("file");
            const std::string path = resolvePath(baseDir, param);
            GOUACHE_TRY(allowedToRead(settings, path, "file"));
            FileStamp st = stampOf(path);
            if (!st.exists)
                return Error(ErrorKind::Input, "param 'file': '" + path + "' does not exist or is not a file")
                    .about("file");
            {
                std::lock_guard lock(g_ocio.mutex);
                auto it = g_ocio.lutStamps.find(path);
                if (it != g_ocio.lutStamps.end() && !(it->second == st)) g_ocio.forgetEverythingLocked();
                g_ocio.lutStamps[path] = st;
            }
            OCIO::ConstConfigRcPtr cfg;
            if (choice.path.empty()) {
                cfg = rawConfig();
            } else {
                auto c = loadConfig(choice);
                if (!c.ok()) return c.error();
                cfg = *c;
                GOUACHE_TRY(checkConfigFiles(cfg, choice, settings));
            }
            auto t = OCIO::FileTransform::Create();
            t->setSrc(path.c_str());
            t->setInterpolation(interpolationOf(ps));
            t->setDirection(directionOf(ps));
            try {
                return cfg->getProcessor(t);
            } catch (const std::exception& e) {
                return Error(ErrorKind::Input, "param 'file': '" + path + "': " + oneLine(e.what())).about("file");
            }
        }

        if (choice.path.empty())
            return Error(ErrorKind::Input,
                         "no OCIO config: param 'config' and the graph setting 'ocio_config' are empty and $OCIO is "
                         "not set (mode '" +
                             mode + "' needs a config)");
        auto c = loadConfig(choice);
        if (!c.ok()) return c.error();
        const OCIO::ConstConfigRcPtr& cfg = *c;
        GOUACHE_TRY(checkConfigFiles(cfg, choice, settings));
        const std::string& src = ps.getString("src");
        GOUACHE_TRY(checkColorSpace(cfg, "src", src, choice));

        OCIO::ConstTransformRcPtr transform;
        if (mode == "colorspace") {
            const std::string& dst = ps.getString("dst");
            GOUACHE_TRY(checkColorSpace(cfg, "dst", dst, choice));
            auto t = OCIO::ColorSpaceTransform::Create();
            t->setSrc(src.c_str());
            t->setDst(dst.c_str());
            t->setDirection(directionOf(ps));
            transform = t;
        } else {
            std::vector<std::string> displays;
            for (int i = 0; i < cfg->getNumDisplays(); ++i) displays.emplace_back(cfg->getDisplay(i));
            std::string display = ps.getString("display");
            if (display.empty()) display = cfg->getDefaultDisplay();
            if (std::find(displays.begin(), displays.end(), display) == displays.end())
                return Error(ErrorKind::InvalidGraph, "param 'display': '" + display +
                                                          "' is not a display of config '" + choice.path +
                                                          "'; it has " + listOf(displays))
                    .about("display");
            std::vector<std::string> views;
            for (int i = 0; i < cfg->getNumViews(display.c_str()); ++i)
                views.emplace_back(cfg->getView(display.c_str(), i));
            std::string view = ps.getString("view");
            if (view.empty()) view = cfg->getDefaultView(display.c_str());
            if (std::find(views.begin(), views.end(), view) == views.end())
                return Error(ErrorKind::InvalidGraph, "param 'view': '" + view + "' is not a view of display '" +
                                                          display + "' in config '" + choice.path + "'; it has " +
                                                          listOf(views))
                    .about("view");
            auto t = OCIO::DisplayViewTransform::Create();
            t->setSrc(src.c_str());
            t->setDisplay(display.c_str());
            t->setView(view.c_str());
            t->setDirection(directionOf(ps));
            transform = t;
        }
        try {
            return cfg->getProcessor(transform);
        } catch (const std::exception& e) {
            // Typically a LUT the config names that cannot be found or read.
            return Error(ErrorKind::Input, "config '" + choice.path + "': " + oneLine(e.what()));
        }
    } catch (const std::exception& e) {
        return Error(ErrorKind::Input, "OpenColorIO: " + oneLine(e.what()));
    }
}

// The pixel rule around OCIO's function (graph/Fusion.h's $apply): with `premultiplied`,
// un-premultiply where alpha > 0, transform, re-premultiply, and pass alpha <= 0 unchanged.
// u_$premultiplied is written into the generated source as a constant.
const char* kApply = R"(
uniform int u_$premultiplied;
vec4 $apply(vec4 p) {
    if (u_$premultiplied == 0) return vec4($ocio_transform(vec4(p.rgb, 1.0)).rgb, p.a);
    return p.a > 0.0 ? vec4($ocio_transform(vec4(p.rgb / p.a, 1.0)).rgb * p.a, p.a) : p;
}
)";

}  // namespace

OCIO::OptimizationFlags ocioOptimization() {
    return OCIO::OptimizationFlags(OCIO::OPTIMIZATION_DEFAULT & ~OCIO::OPTIMIZATION_FAST_LOG_EXP_POW);
}

Result<PixelCode> ocioPixelCode(const OCIO::ConstProcessorRcPtr& processor, bool premultiplied) {
    try {
        OCIO::ConstGPUProcessorRcPtr gp = processor->getOptimizedGPUProcessor(ocioOptimization());
        OCIO::GpuShaderDescRcPtr desc = OCIO::GpuShaderDesc::CreateShaderDesc();
        desc->setLanguage(OCIO::GPU_LANGUAGE_GLSL_4_0);
        // Every name OCIO declares starts with `$`, which the fusion generator makes unique.
        desc->setFunctionName("$ocio_transform");
        desc->setResourcePrefix("$ocio_");
        gp->extractGpuShaderInfo(desc);

        PixelCode prog;
        // 1-D LUTs: a 1-D texture, or a 2-D one (rows of getTextureMaxWidth texels) when long.
        for (unsigned i = 0; i < desc->getNumTextures(); ++i) {
            const char* textureName = nullptr;
            const char* samplerName = nullptr;
            unsigned width = 0, height = 0;
            OCIO::GpuShaderDesc::TextureType channel = OCIO::GpuShaderDesc::TEXTURE_RGB_CHANNEL;
            OCIO::Interpolation interp = OCIO::INTERP_LINEAR;
            desc->getTexture(i, textureName, samplerName, width, height, channel, interp);
            const float* values = nullptr;
            desc->getTextureValues(i, values);
            gpu::LutTexture lut;
            lut.samplerName = samplerName;
            lut.dimensions = height > 1 ? 2 : 1;
            lut.width = int(width);
            lut.height = int(std::max(height, 1u));
            lut.channels = channel == OCIO::GpuShaderDesc::TEXTURE_RED_CHANNEL ? 1 : 3;
            lut.data.assign(values, values + std::size_t(lut.width) * lut.height * lut.channels);
            lut.filter = interp == OCIO::INTERP_NEAREST ? gpu::Filter::Nearest : gpu::Filter::Linear;
            prog.luts.push_back(std::move(lut));
        }
        for (unsigned i = 0; i < desc->getNum3DTextures(); ++i) {
            const char* textureName = nullptr;
            const char* samplerName = nullptr;
            unsigned edge = 0;
            OCIO::Interpolation interp = OCIO::INTERP_LINEAR;
            desc->get3DTexture(i, textureName, samplerName, edge, interp);
            const float* values = nullptr;
            desc->get3DTextureValues(i, values);
            gpu::LutTexture lut;
            lut.samplerName = samplerName;
            lut.dimensions = 3;
            lut.width = lut.height = lut.depth = int(edge);
            lut.channels = 3;
            lut.data.assign(values, values + std::size_t(edge) * edge * edge * 3);
            // Tetrahedral interpolation is done in OCIO's shader from fetches at texel centres:
            // nearest filtering makes those fetches exact whatever the GPU's filter precision.
            lut.filter = interp == OCIO::INTERP_NEAREST || interp == OCIO::INTERP_TETRAHEDRAL ? gpu::Filter::Nearest
                                                                                              : gpu::Filter::Linear;
            prog.luts.push_back(std::move(lut));
        }
        // Dynamic properties become uniforms; their current values are what the CPU uses too.
        for (unsigned i = 0; i < desc->getNumUniforms(); ++i) {
            OCIO::GpuShaderDesc::UniformData u;
            const std::string name = desc->getUniform(i, u);
            switch (u.m_type) {
                case OCIO::UNIFORM_DOUBLE: prog.uniforms.push_back(gpu::Uniform::scalar(name, u.m_getDouble())); break;
                case OCIO::UNIFORM_BOOL:
                    prog.uniforms.push_back(gpu::Uniform::integer(name, u.m_getBool() ? 1 : 0));
                    break;
                case OCIO::UNIFORM_FLOAT3: {
                    const OCIO::Float3& v = u.m_getFloat3();
                    prog.uniforms.push_back(gpu::Uniform::vec3(name, v[0], v[1], v[2]));
                    break;
                }
                case OCIO::UNIFORM_VECTOR_FLOAT: {
                    const int n = u.m_vectorFloat.m_getSize();
                    const float* v = u.m_vectorFloat.m_getVector();
                    prog.uniforms.push_back(gpu::Uniform::floats(name, std::vector<float>(v, v + std::max(n, 0))));
                    break;
                }
                default:
                    // Only dynamic grading curves make int arrays, and passes have no int-array uniforms.
                    return Error(ErrorKind::Execution, "OpenColorIO shader needs uniform '" + name +
                                                           "' of a kind Gouache cannot bind (an int array, from a "
                                                           "dynamic grading curve)");
            }
        }
        prog.uniforms.push_back(gpu::Uniform::integer("u_$premultiplied", premultiplied ? 1 : 0));
        prog.glsl = std::string(desc->getShaderText()) + kApply;
        return prog;
    } catch (const std::exception& e) {
        return Error(ErrorKind::Execution, "OpenColorIO GPU shader: " + oneLine(e.what()));
    }
}

Result<OCIO::ConstConfigRcPtr> loadConfigFile(const std::string& path, const std::string& where) {
    FileStamp st = stampOf(path);
    if (!st.exists) return Error(ErrorKind::Input, where + " does not exist or is not a file");
    std::lock_guard lock(g_ocio.mutex);
    auto it = g_ocio.configs.find(path);
    if (it != g_ocio.configs.end()) {
        if (it->second.stamp == st) return it->second.config;
        g_ocio.forgetEverythingLocked();
    }
    try {
        OCIO::ConstConfigRcPtr cfg = OCIO::Config::CreateFromFile(path.c_str());
        g_ocio.configs[path] = {st, cfg};
        return cfg;
    } catch (const std::exception& e) {
        return Error(ErrorKind::Input, where + ": " + oneLine(e.what()));
    }
}

int ocioLutCount(const OCIO::ConstProcessorRcPtr& processor) {
    // Plans run per frame: one shader extraction per transform and process (OcioState).
    std::string key;
    try {
        key = processor->getCacheID();
    } catch (const std::exception&) {
        return -1;
    }
    {
        std::lock_guard lock(g_ocio.mutex);
        if (auto it = g_ocio.lutCounts.find(key); it != g_ocio.lutCounts.end()) return it->second;
    }
    auto code = ocioPixelCode(processor, true);
    const int n = code.ok() ? int(code->luts.size()) : -1;
    std::lock_guard lock(g_ocio.mutex);
    g_ocio.lutCounts[key] = n;
    return n;
}

Result<OcioGpuProgram> ocioGpuProgram(const OCIO::ConstProcessorRcPtr& processor, bool premultiplied) {
    PixelFunction f;
    auto code = ocioPixelCode(processor, premultiplied);
    if (!code.ok()) return code.error();
    fusion::Member m;
    m.function = &f;
    m.typeName = "ocio";
    m.glsl = std::move(code->glsl);
    m.uniforms = std::move(code->uniforms);
    m.luts = std::move(code->luts);
    fusion::Operand sampled;
    sampled.kind = fusion::Operand::Kind::Sampled;
    m.args = {sampled};
    fusion::Generated gen = fusion::generate({m}, 1, {true});
    return OcioGpuProgram{std::move(gen.source), gen.samplers.at(0), std::move(gen.uniforms), std::move(gen.luts)};
}

Status ocioApplyCpu(const OCIO::ConstProcessorRcPtr& processor, ImageD& image, bool premultiplied) {
    try {
        OCIO::ConstCPUProcessorRcPtr cpu =
            processor->getOptimizedCPUProcessor(OCIO::BIT_DEPTH_F32, OCIO::BIT_DEPTH_F32, ocioOptimization());
        const std::size_t n = std::size_t(image.width) * image.height;
        if (n == 0) return {};
        std::vector<float> rgb(n * 3);
        for (std::size_t i = 0; i < n; ++i) {
            const double* p = &image.pixels[i * 4];
            const bool un = premultiplied && p[3] > 0.0;
            for (int k = 0; k < 3; ++k) rgb[i * 3 + k] = float(un ? p[k] / p[3] : p[k]);
        }
        OCIO::PackedImageDesc desc(rgb.data(), image.width, image.height, 3);
        cpu->apply(desc);
        for (std::size_t i = 0; i < n; ++i) {
            double* p = &image.pixels[i * 4];
            if (premultiplied && p[3] <= 0.0) continue;  // passes unchanged, as on the GPU
            const double a = premultiplied ? p[3] : 1.0;
            for (int k = 0; k < 3; ++k) p[k] = double(rgb[i * 3 + k]) * a;
        }
        return {};
    } catch (const std::exception& e) {
        return Error(ErrorKind::Execution, "OpenColorIO CPU processor: " + oneLine(e.what()));
    }
}

void registerOcioNode(NodeRegistry& registry) {
    NodeType t;
    t.name = "ocio";
    t.family = "color";
    t.description =
        "OpenColorIO transform on un-premultiplied colour: colour-space conversion, display/view or LUT file "
        "(output has the input's size).";
    t.inputs = {{"in", false, "premultiplied RGBA"}};
    t.params = {
        enumParam("mode", "colorspace", {"colorspace", "display", "file"},
                  "colorspace: src -> dst; display: src -> (display, view); file: apply the LUT file `file`"),
        pathParam("config", "",
                  "OCIO config file; empty: the graph setting ocio_config, else $OCIO. Relative paths resolve against "
                  "the graph's folder. colorspace and "
                  "display modes need a config; file mode uses OCIO's raw config when there is none"),
        stringParam("src", "scene_linear", "colorspace/display modes: the input colour space (a name or a role)"),
        stringParam("dst", "", "colorspace mode: the output colour space (a name or a role)"),
        stringParam("display", "", "display mode: the display; empty: the config's default display"),
        stringParam("view", "", "display mode: the view; empty: the display's default view"),
        pathParam("file", "",
                  "file mode: the LUT file (.cube, .spi3d, .spi1d, .clf, ...), relative to the graph's folder"),
        enumParam(
            "interpolation", "best", {"best", "linear", "tetrahedral", "nearest"},
            "file mode: LUT interpolation (best: tetrahedral for 3-D LUTs, linear for 1-D; OCIO treats nearest as "
            "linear for 3-D LUTs)"),
        enumParam("direction", "forward", {"forward", "inverse"}, "apply the transform or its inverse"),
        boolParam("premultiplied", true,
                  "un-premultiply (alpha > 0) before and re-premultiply after; alpha <= 0 passes unchanged. Off: "
                  "transform the stored RGB as it is"),
    };
    // Measured (tests/ColorTest.cpp; llvmpipe GPU against the fp64 reference of OcioReference.cpp,
    // which evaluates OCIO's parsed operations itself) on 64² ramps and the pattern: fp32 max rel
    // 8.7e-7 ACEScg -> sRGB (matrix + sRGB curve), 6.1e-8 linear -> log (1-D LUT texture), 2.1e-7
    // linear -> monitor (RGB 1-D LUT as a 4096x2 texture), 1.8e-7 display/view Film (3-D LUT),
    // 1.2e-7 .cube tetrahedral and trilinear; 7.7e-7 for the inverse display, whose inverse 1-D LUT
    // the reference leaves to OCIO's CPU processor (ocioReferenceCovers). Bound 2e-6. llvmpipe
    // filters textures with float weights; GPUs that use 8-bit weights err by up to 1/512 of the
    // step between neighbouring LUT entries where OCIO relies on texture filtering (1-D LUTs,
    // trilinear 3-D LUTs): on such a GPU the float bound is 2e-6 + step/512 (toleranceNote; not
    // measured here). Tetrahedral 3-D LUTs are computed in the shader. fp16 max rel 5.0e-3
    // (ACEScg -> sRGB: matrix rows summing to 2.4 amplify the half rounding of c/α, and the
    // output is rounded once more).
    t.toleranceFloat = 2e-6;
    t.toleranceNote =
        "float: on GPUs whose texture filtering uses 8-bit weights, plus 1/512 of the largest step between "
        "neighbouring entries of a 1-D or trilinear 3-D LUT (OCIO samples those through the filter); the bound "
        "above is measured with float filtering";
    t.toleranceHalf = 6e-3;
    t.outputSizes = [](const SizeContext& c) -> Result<std::vector<Size>> {
        auto p = makeProcessor(c.params, c.settings, c.baseDir);  // report config and name problems at validation
        if (!p.ok()) return p.error();
        return std::vector<Size>{c.inputs[0].value()};
    };
    t.hashExtra = [](const ParamSet& ps, const GraphSettings& settings, const std::string& baseDir, Hasher& h) {
        const ConfigChoice choice = chooseConfig(ps, settings, baseDir);
        h.str("ocio-config").str(choice.path);
        if (!choice.path.empty() && !choice.refused) {  // a refused file is never looked at
            FileStamp st = stampOf(choice.path);
            h.u64(st.size).i64(st.exists ? st.mtime : -1);
            auto cfg = loadConfig(choice);
            if (cfg.ok()) {
                try {
                    h.str((*cfg)->getCacheID());
                } catch (const std::exception& e) {
                    h.str(e.what());
                }
            }
        }
        if (ps.getString("mode") == "file") {
            const std::string path = resolvePath(baseDir, ps.getString("file"));
            FileStamp st = allowedToRead(settings, path, "file").ok() ? stampOf(path) : FileStamp{};
            h.str(path).u64(st.size).i64(st.exists ? st.mtime : -1);
        }
        h.str(OCIO::GetVersion());
    };
    // A pixel function whose code comes from the params (the transform's shader and LUTs), so ocio
    // fuses with the colour and blend nodes around it. Its LUT count is known at plan time, so a
    // fused unit never needs more texture units than GL guarantees; where the processor cannot be
    // made (its error surfaces when the node runs), four units are set aside.
    PixelFunction pf;
    pf.lutCount = [](const ParamSet& ps, const GraphSettings& settings, const std::string& baseDir) -> int {
        auto proc = makeProcessor(ps, settings, baseDir);
        return proc.ok() ? ocioLutCount(*proc) : -1;
    };
    pf.code = [](const ParamSet& ps, const GraphSettings& settings, const std::string& baseDir) -> Result<PixelCode> {
        auto proc = makeProcessor(ps, settings, baseDir);
        if (!proc.ok()) return proc.error();
        return ocioPixelCode(*proc, ps.getBool("premultiplied"));
    };
    pf.lutUnits = 4;
    fusion::usePixelFunction(t, std::move(pf));
    t.cpu = [](const NodeCpuContext& c) -> Result<std::vector<ImageD>> {
        auto proc = makeProcessor(c.params, c.settings, c.baseDir);
        if (!proc.ok()) return proc.error();
        ImageD out = *c.inputs[0];
        GOUACHE_TRY(ocioApplyReference(*proc, out, c.params.getBool("premultiplied")));
        return std::vector<ImageD>{std::move(out)};
    };
    t.exercise.params = {{"config", std::string("tests/data/ocio/config.ocio")},
                         {"src", std::string("linear")},
                         {"dst", std::string("sRGB")}};
    registry.add(std::move(t));
}

}  // namespace gouache::color
