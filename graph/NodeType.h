// A node type: typed ports, a params schema, its size rule, its hash, its GPU compute and its
// fp64 CPU reference. Nodes never touch EGL or GL: they describe passes to a gpu::Backend.
#pragma once

#include <array>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "core/Hash.h"
#include "core/Image.h"
#include "core/PathPolicy.h"
#include "core/Rect.h"
#include "core/Result.h"
#include "gpu/Backend.h"
#include "graph/NodeServices.h"
#include "graph/Param.h"

namespace gouache {

struct PortSpec {
    std::string name;
    bool optional = false;
    std::string description;
};

class NodeType;

// A node's parameters with defaults filled in from its type's schema.
class ParamSet {
public:
    using Explicit = std::vector<std::pair<std::string, ParamValue>>;
    ParamSet(const NodeType& type, const Explicit& explicitValues) : type_(&type), explicit_(&explicitValues) {}
    // Owns its values: animated params resolved at a frame (Node::paramSet(frame)).
    ParamSet(const NodeType& type, std::shared_ptr<const Explicit> owned)
        : type_(&type), owned_(std::move(owned)), explicit_(owned_.get()) {}

    const ParamValue& get(const std::string& name) const;  // explicit value, else the default
    bool isSet(const std::string& name) const;

    double getFloat(const std::string& name) const;
    std::int64_t getInt(const std::string& name) const;
    bool getBool(const std::string& name) const;
    const std::string& getString(const std::string& name) const;  // String, Enum and Path
    const std::vector<double>& getVector(const std::string& name) const;
    std::array<double, 4> getColor(const std::string& name) const;
    const std::string& getJson(const std::string& name) const;  // canonical JSON text

private:
    const NodeType* type_;
    std::shared_ptr<const Explicit> owned_;  // empty when the values live in the node
    const Explicit* explicit_;
};

struct GraphSettings {
    Size size{256, 256};                            // what generators make unless told otherwise
    WorkingFormat format = WorkingFormat::RGBA32F;  // the working format of every value (core/WorkingFormat.h)
    std::string ocioConfig;  // OCIO config for colour nodes whose own `config` is empty ("" = $OCIO)
    // The frame being rendered. Not part of any hash by itself: only nodes whose resolved params
    // change with it (keyframes) or that read it (time-varying types, frame patterns in paths)
    // become frame-dependent.
    int frame = 1;
    // The sandbox for graphs from elsewhere (core/PathPolicy.h); null: no restriction. Set by the
    // caller (the CLI's --allow-read / --allow-write), never by the graph file.
    std::shared_ptr<const PathPolicy> paths;
    bool operator==(const GraphSettings&) const = default;
};

// The sandbox on a file a node reads / writes (`path` as resolved against the graph's folder):
// Ok, or an Error of kind Forbidden about param `param` (its JSON pointer).
Status allowedToRead(const GraphSettings& settings, const std::string& path, const std::string& param);
Status allowedToWrite(const GraphSettings& settings, const std::string& path, const std::string& param);

struct SizeContext {
    const ParamSet& params;
    std::vector<std::optional<Size>> inputs;  // per input port; empty where unconnected
    const GraphSettings& settings;
    std::string baseDir;  // folder that relative paths resolve against
    // The part of the output being computed (graph/PlanBuilder.cpp regions); unset = the whole output.
    // Unset for sizes and hashes; set when the plan asks inputsNeeded / passthrough about a region
    // (e.g. a brush with no dab inside it passes its input through).
    std::optional<Rect> region;
};

// What a node's GPU compute sees.
class NodeGpuContext {
public:
    NodeGpuContext(std::string nodeId, const ParamSet& params, std::vector<std::optional<gpu::TextureRef>> inputs,
                   std::vector<gpu::TextureRef> outputs, gpu::Backend& backend, const GraphSettings& settings,
                   std::string baseDir)
        : nodeId_(std::move(nodeId)),
          params_(params),
          inputs_(std::move(inputs)),
          outputs_(std::move(outputs)),
          backend_(backend),
          settings_(settings),
          baseDir_(std::move(baseDir)) {}
    ~NodeGpuContext();

    const std::string& nodeId() const { return nodeId_; }
    const ParamSet& params() const { return params_; }
    const GraphSettings& settings() const { return settings_; }
    const std::string& baseDir() const { return baseDir_; }
    // The caches and lent objects of the evaluator running this node (graph/NodeServices.h); a
    // context made outside an evaluator (a bench) gets services of its own.
    NodeServices& services();
    void setServices(NodeServices& services) { services_ = &services; }

    // Connected and needed: a texture, or a constant folded at plan time (constantInput).
    bool hasInput(std::size_t port) const {
        return (port < inputs_.size() && inputs_[port].has_value()) || constantInput(port).has_value();
    }
    // Pixel-wise nodes only (PlanOptions::foldConstants): an input folded to this colour, given
    // as a constant operand instead of a texture (input(port) has none).
    struct ConstantInput {
        std::array<float, 4> colour{};
        Size size;  // placed at the top-left like any input: transparent outside it
    };
    std::optional<ConstantInput> constantInput(std::size_t port) const {
        return port < constants_.size() ? constants_[port] : std::nullopt;
    }
    void setConstantInputs(std::vector<std::optional<ConstantInput>> constants) { constants_ = std::move(constants); }
    gpu::TextureRef input(std::size_t port) const { return inputs_.at(port).value(); }
    gpu::TextureRef output(std::size_t index = 0) const { return outputs_.at(index); }
    // False for an output nobody reads, of a type with NodeType::optionalOutputs (not allocated).
    bool hasOutput(std::size_t index) const { return index < outputs_.size() && outputs_[index].valid(); }

    // Runs a pass; the label gets the node id in front ("blur1/horizontal").
    Status runPass(gpu::PassDesc pass);
    // Runs a compute dispatch (gpu::ComputeDesc), labelled like passes.
    Status runCompute(gpu::ComputeDesc compute);
    Status upload(gpu::TextureRef target, const ImageF& image) { return backend_.upload(target, image); }
    // Interleaved RGBA float rows of target's size, top row first (e.g. a mapped file).
    Status uploadRgba(gpu::TextureRef target, const void* rgba) { return backend_.uploadRgba(target, rgba); }
    // The same from half floats (IEEE binary16 bits, as a half EXR stores them).
    Status uploadRgbaHalf(gpu::TextureRef target, const std::uint16_t* rgba) {
        return backend_.uploadRgbaHalf(target, rgba);
    }
    // 8-bit RGBA decoded on the GPU (gpu::Backend::uploadRgba8).
    Status uploadRgba8(gpu::TextureRef target, const std::uint8_t* rgba, const gpu::ByteDecodeTable& table) {
        return backend_.uploadRgba8(target, rgba, table);
    }
    // Whether output `index` may stay as 8-bit texels (EvaluatorOptions::keepBytes: every reader is
    // a generated pixel pass, which decodes as it samples). keepBytes uploads them instead of a
    // decoded output(index) (gpu::Backend::uploadBytes); the evaluator then hands that texture to
    // the readers, and output(index) is never written.
    bool mayKeepBytes(std::size_t index = 0) const {
        return index < keepBytesAllowed_.size() && keepBytesAllowed_[index];
    }
    Status keepBytes(std::size_t index, const std::uint8_t* rgba, const gpu::ByteDecodeTable& table);
    void allowKeepingBytes(std::vector<bool> allowed) { keepBytesAllowed_ = std::move(allowed); }
    std::optional<gpu::TextureRef> takeKeptBytes(std::size_t index) {  // released with the context if not taken
        if (index >= kept_.size()) return std::nullopt;
        return std::exchange(kept_[index], std::nullopt);
    }
    // Readbacks give a texture's stored pixels; nodes read values back whole (sinks' inputs are
    // stored whole: PlanStep::storage), so a region-sized one here is refused, never misread.
    Result<ImageF> download(gpu::TextureRef source) {
        GOUACHE_TRY(wholeForReadback(source));
        return backend_.download(source);
    }
    Result<ImageH> downloadHalf(gpu::TextureRef source) {
        GOUACHE_TRY(wholeForReadback(source));
        return backend_.downloadHalf(source);
    }
    // Host memory for downloadRows to land in, maybe read back asynchronously (gpu::Backend::acquireStaging).
    Result<gpu::Backend::StagingArea> acquireStaging(std::size_t bytes) { return backend_.acquireStaging(bytes); }
    void releaseStaging(const gpu::Backend::StagingArea& area) { backend_.releaseStaging(area); }
    Status downloadRows(gpu::TextureRef source, int channels, gpu::Backend::Sample sample, int bandRows,
                        const gpu::Backend::BandDestination& destination, const std::function<void(int)>& rowsDone) {
        GOUACHE_TRY(wholeForReadback(source));
        return backend_.downloadRows(source, channels, sample, bandRows, destination, rowsDone);
    }
    // Content hash of the value on an input port (0 where unconnected or not set by the caller):
    // writers stamp it into file headers (gouache/graph_hash).
    std::uint64_t inputHash(std::size_t port) const { return port < inputHashes_.size() ? inputHashes_[port] : 0; }
    void setInputHashes(std::vector<std::uint64_t> hashes) { inputHashes_ = std::move(hashes); }

    // Scratch textures for multi-pass nodes, returned to the pool when the node finishes.
    Result<gpu::TextureRef> scratch(Size size);

    // The part of the outputs this run must compute (the plan's region; the whole output unless
    // a region of interest or a consumer asks for less). Outside it the outputs' contents are
    // undefined and nobody reads there. Passes into the outputs are scissored to it unless the
    // type turns that off (NodeType::scissorOutputs); passes into same-size scratch textures are
    // scissored to scratchRegion() when the type asks for it (NodeType::scissorScratch).
    Rect region() const { return regionSet_ || outputs_.empty() ? region_ : Rect::of(outputs_[0].size); }
    const std::optional<Rect>& scratchRegion() const { return scratchRegion_; }
    void setRegion(Rect region, std::optional<Rect> scratchRegion, bool scissorOutputs) {
        region_ = region;
        scratchRegion_ = scratchRegion;
        scissorOutputs_ = scissorOutputs;
        regionSet_ = true;
    }
    // A scratch texture in a given format (e.g. RGBA32F intermediates of a half-format graph).
    Result<gpu::TextureRef> scratch(Size size, gpu::Format format);
    // Scratch of the output's size stores only scratchRegion() where the type scissors its
    // scratch (EvaluatorOptions::regionSizedValues); other scratch stays whole.
    void setRegionSizedScratch(bool on) { regionSizedScratch_ = on; }

private:
    Status wholeForReadback(const gpu::TextureRef& t) const {
        if (!t.partial()) return {};
        return Error(ErrorKind::Internal, "node '" + nodeId_ + "': reads back a region-sized texture");
    }
    std::string nodeId_;
    const ParamSet& params_;
    std::vector<std::optional<gpu::TextureRef>> inputs_;
    std::vector<std::optional<ConstantInput>> constants_;
    std::vector<gpu::TextureRef> outputs_;
    gpu::Backend& backend_;
    const GraphSettings& settings_;
    std::string baseDir_;
    std::vector<gpu::TextureRef> scratch_;
    std::vector<std::uint64_t> inputHashes_;  // per input port (setInputHashes)
    std::vector<bool> keepBytesAllowed_;
    std::vector<std::optional<gpu::TextureRef>> kept_;  // keepBytes; the evaluator takes them over
    Rect region_;
    std::optional<Rect> scratchRegion_;
    bool scissorOutputs_ = true;
    bool regionSet_ = false;  // unset: whole outputs, no scissor
    bool regionSizedScratch_ = false;
    NodeServices* services_ = nullptr;
    std::unique_ptr<NodeServices> ownServices_;  // when none was set
};

// What a node's fp64 CPU reference sees.
struct NodeCpuContext {
    std::string nodeId;
    const ParamSet& params;
    std::vector<const ImageD*> inputs;  // per input port; nullptr where unconnected
    std::vector<Size> outputSizes;
    const GraphSettings& settings;
    std::string baseDir;
};

// A pixel-wise node's maths as a GLSL function, so that runs of such nodes can be compiled into one
// generated pass (graph/Fusion.h) whose links never touch memory. `glsl` defines
//     vec4 $apply(vec4 in0, ..., vec4 inN)   // one vec4 per input port, in port order
// and everything else it needs at global scope (uniforms, consts, helpers). Every global name
// contains `$`: the generator replaces each `$` with a prefix unique to the node within the pass
// ("m0_", "m1_", ...), so names never collide when several nodes are fused. Inputs are read at the
// pixel being written, transparent black outside the input's extent (the two-input placement
// rule); an unconnected optional input reads as `unconnected[port]` (all ones when not given).
// `uniforms` gives the uniforms' values from the params and which input ports carry a value in this
// evaluation (connected and needed); their names contain `$` too.
// The node's own gpu() must run the same function (fusion::usePixelFunction does both), so the
// maths exists once and fused == unfused up to the working format's rounding of the links.
// What a pixel function's code callback gives for one evaluation.
struct PixelCode {
    std::string glsl;                    // as PixelFunction::glsl
    std::vector<gpu::Uniform> uniforms;  // names contain `$`
    std::vector<gpu::LutTexture> luts;   // sampler names contain `$`; declared by glsl
};

struct PixelFunction {
    using Uniforms = std::function<std::vector<gpu::Uniform>(const ParamSet&, const GraphSettings&,
                                                             const std::vector<bool>& connected)>;
    // The common case: a fixed shader and its uniforms, every other member at its default.
    static PixelFunction of(std::string glsl, Uniforms uniforms) {
        PixelFunction f;
        f.glsl = std::move(glsl);
        f.uniforms = std::move(uniforms);
        return f;
    }
    std::string glsl;
    Uniforms uniforms;
    std::vector<std::array<float, 4>> unconnected;  // per input port; missing entries: (1, 1, 1, 1)
    // Set where the code itself depends on the params (an OpenColorIO transform's shader and LUT
    // textures): it replaces glsl and uniforms. Its LUTs are bound after the pass's samplers; in
    // a fused unit they count against fusion::kMaxSamplers: lutCount's answer for the params
    // where it is set and gives one (≥ 0), else lutUnits.
    std::function<Result<PixelCode>(const ParamSet&, const GraphSettings&, const std::string& baseDir)> code;
    std::function<int(const ParamSet&, const GraphSettings&, const std::string& baseDir)> lutCount;  // -1: unknown
    int lutUnits = 0;
};

// One scratch texture a node acquires (NodeType::scratchSizes).
struct ScratchTexture {
    Size size;
    std::optional<gpu::Format> format;  // unset: the graph's working format
};

class NodeType {
public:
    std::string name;         // "over"
    std::string family;       // "blend"
    std::string description;  // one line for `gouache nodes`
    int version = 1;          // bump when results change: it is part of the content hash

    std::vector<PortSpec> inputs;
    std::vector<std::string> outputs{"out"};  // empty for sinks such as `write`
    std::vector<ParamSpec> params;

    // Measured bounds of |GPU − fp64 reference| / max(1, |reference|) for each working format,
    // over the whole legal parameter range; tests and the bench check them.
    double toleranceFloat = 1e-6;
    double toleranceHalf = 1e-3;
    // Where the bound depends on the params (iterations that compound the error, ...): the bound
    // for these params; unset: the two constants above, whatever the params.
    struct Tolerance {
        double fp32, fp16;
    };
    std::function<Tolerance(const ParamSet&)> toleranceFor;
    std::string toleranceNote;  // how toleranceFor depends on the params, for `gouache nodes`

    // How the registry-wide tests exercise the type (tests/StressFormatsTest.cpp: every format,
    // NaN and Inf inputs), stated beside the schema so that a new node brings its own.
    struct Exercise {
        using Params = std::vector<std::pair<std::string, ParamValue>>;
        // Values that make the type do real work on a 48×40 image (the defaults where empty).
        // Paths are relative to the source tree, which the tests make the graph's folder.
        Params params;
        // The params under which `reach` holds, where they are not `params` (a transform stays an
        // identity map there, so that a bad pixel's reach is its filter footprint).
        std::optional<Params> localParams;
        // How far (Chebyshev distance in pixels) a pixel of input `port` can reach in the outputs
        // under localParams; -1: not local (no bound promised). Unset: 0 for a pixel function,
        // which reads its inputs at the pixel it writes by construction; every other type with
        // image inputs must state it (test StressNanInf.EveryTypeWithInputsStatesItsReach).
        std::function<int(const std::string& port)> reach;
    };
    Exercise exercise;
    Tolerance tolerance(const ParamSet& ps) const {
        return toleranceFor ? toleranceFor(ps) : Tolerance{toleranceFloat, toleranceHalf};
    }

    // Output sizes. When unset: the first connected input's size, else the graph size.
    std::function<Result<std::vector<Size>>(const SizeContext&)> outputSizes;
    // Whether output 0's value will come as 8-bit texels that a pixel pass decodes as it samples
    // (NodeGpuContext::keepBytes: the read of an 8-bit file). At plan time, from the header only;
    // the plan keeps such a value as bytes where every reader is a pixel pass (PlanOptions::keepBytes).
    std::function<bool(const SizeContext&)> comesAsBytes;
    // Extra content for the hash beyond type, params and inputs (e.g. a read file's mtime).
    std::function<void(const ParamSet&, const GraphSettings&, const std::string& baseDir, Hasher&)> hashExtra;
    // Which inputs the output depends on, given params and input sizes (unset: all). An input
    // that is not needed is not evaluated, is not part of the hash, and its node reads as
    // unconnected (e.g. a render-mix input whose weight is 0 everywhere).
    std::function<std::vector<bool>(const SizeContext&)> inputsNeeded;
    // When it returns a port, the output *is* that input (a blend at opacity 0, a blur with σ 0):
    // the node runs no pass and consumers read the input directly. That input must be connected
    // and have the output's size.
    std::function<std::optional<int>(const SizeContext&)> passthrough;
    // Sinks have side effects (files) and run whenever they are requested, cache or not.
    bool isSink() const { return outputs.empty(); }
    // Outputs that no consumer reads and no one requested are not allocated and the gpu function
    // must skip them (NodeGpuContext::hasOutput): e.g. render_mix's wb_dist pass when unused.
    bool optionalOutputs = false;

    // ---- Regions (graph/PlanBuilder.cpp): requests flow from the outputs to the sources ----
    // Where the output can be non-transparent, in output pixels, given the domains of the input
    // ports (an empty Rect where unconnected). Unset: the whole output (always safe). A node whose
    // requested region misses its domain runs nothing (its region is cleared to transparent).
    std::function<Rect(const SizeContext&, const std::vector<Rect>& inputDomains)> domain;
    // The part of input `port` (in that input's pixels) that computing `region` of the output
    // reads. Unset: the same rect (pixel-wise nodes, inputs placed at the top-left). The plan
    // clips it to the input's extent.
    std::function<Rect(const SizeContext&, const Rect& region, int port)> inputRegion;
    // The scratch textures gpu() acquires (NodeGpuContext::scratch), all alive until the node
    // ends, so the plan's peak memory counts them. Unset: none. Keep it in step with gpu().
    std::function<std::vector<ScratchTexture>(const SizeContext&)> scratchSizes;
    // Passes into the outputs are scissored to the node's region. Off for nodes that read their
    // own output back outside the region (clone_brush).
    bool scissorOutputs = true;
    // Passes into scratch textures of the output's size are scissored to inputRegion(region, 0)
    // ∩ the output (filters, whose intermediates are read only within what they read of port 0).
    bool scissorScratch = false;
    // Set for types whose output changes with GraphSettings::frame by itself (they read
    // settings.frame, e.g. a frame-numbered file); returns whether it does for these params.
    // Only such nodes get the frame in their hash; animated params need nothing here (their
    // resolved values are hashed).
    std::function<bool(const ParamSet&)> timeVarying;

    // A line for `gouache plan` about what the node will run for these params and input sizes
    // (e.g. which blur algorithm `auto` picked and why). Unset: nothing to add.
    std::function<std::string(const SizeContext&)> describe;

    std::function<Status(NodeGpuContext&)> gpu;
    // Set for pixel-wise nodes (see PixelFunction); such nodes may be fused into one pass.
    std::optional<PixelFunction> pixel;
    std::function<Result<std::vector<ImageD>>(const NodeCpuContext&)> cpu;

    const ParamSpec* findParam(const std::string& n) const;
    int findInput(const std::string& n) const;   // -1 when absent
    int findOutput(const std::string& n) const;  // -1 when absent
};

// NodeType::domain for nodes whose inputs all sit at the top-left of the output and that leave
// transparent pixels transparent: the union of the input domains, clipped to the output.
inline Rect domainOfInputs(const SizeContext& c, const std::vector<Rect>& inputDomains) {
    Rect r;
    for (const auto& d : inputDomains) r = r.unite(d);
    return r;  // the plan clips domains to the output's extent
}

class NodeRegistry {
public:
    // Fails (returns false) on a duplicate name.
    bool add(NodeType type);
    const NodeType* find(const std::string& name) const;
    std::vector<const NodeType*> all() const;  // sorted by family, then name

private:
    std::map<std::string, std::unique_ptr<NodeType>> types_;
};

}  // namespace gouache
