// A node type: typed ports, a params schema, its size rule, its hash, its GPU compute and its
// fp64 CPU reference. Nodes never touch EGL or GL: they describe passes to a gpu::Backend.
#pragma once

#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/Hash.h"
#include "core/Image.h"
#include "core/Result.h"
#include "gpu/Backend.h"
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
    const Explicit* explicit_;
};

struct GraphSettings {
    Size size{256, 256};                          // what generators make unless told otherwise
    gpu::Format format = gpu::Format::RGBA32F;    // the working format of every texture
    std::string ocioConfig;  // OCIO config for colour nodes whose own `config` is empty ("" = $OCIO)
    // The frame being rendered. Not part of any hash by itself: only nodes whose resolved params
    // change with it (keyframes) or that read it (time-varying types, frame patterns in paths)
    // become frame-dependent.
    int frame = 1;
    bool operator==(const GraphSettings&) const = default;
};

struct SizeContext {
    const ParamSet& params;
    std::vector<std::optional<Size>> inputs;  // per input port; empty where unconnected
    const GraphSettings& settings;
    std::string baseDir;  // folder that relative paths resolve against
};

// What a node's GPU compute sees.
class NodeGpuContext {
public:
    NodeGpuContext(std::string nodeId, const ParamSet& params, std::vector<std::optional<gpu::TextureRef>> inputs,
                   std::vector<gpu::TextureRef> outputs, gpu::Backend& backend, const GraphSettings& settings,
                   std::string baseDir)
        : nodeId_(std::move(nodeId)), params_(params), inputs_(std::move(inputs)), outputs_(std::move(outputs)),
          backend_(backend), settings_(settings), baseDir_(std::move(baseDir)) {}
    ~NodeGpuContext();

    const std::string& nodeId() const { return nodeId_; }
    const ParamSet& params() const { return params_; }
    const GraphSettings& settings() const { return settings_; }
    const std::string& baseDir() const { return baseDir_; }

    bool hasInput(std::size_t port) const { return port < inputs_.size() && inputs_[port].has_value(); }
    gpu::TextureRef input(std::size_t port) const { return inputs_.at(port).value(); }
    gpu::TextureRef output(std::size_t index = 0) const { return outputs_.at(index); }

    // Runs a pass; the label gets the node id in front ("blur1/horizontal").
    Status runPass(gpu::PassDesc pass);
    Status upload(gpu::TextureRef target, const ImageF& image) { return backend_.upload(target, image); }
    Result<ImageF> download(gpu::TextureRef source) { return backend_.download(source); }

    // Scratch textures for multi-pass nodes, returned to the pool when the node finishes.
    Result<gpu::TextureRef> scratch(Size size);

private:
    std::string nodeId_;
    const ParamSet& params_;
    std::vector<std::optional<gpu::TextureRef>> inputs_;
    std::vector<gpu::TextureRef> outputs_;
    gpu::Backend& backend_;
    const GraphSettings& settings_;
    std::string baseDir_;
    std::vector<gpu::TextureRef> scratch_;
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

class NodeType {
public:
    std::string name;         // "over"
    std::string family;       // "blend"
    std::string description;  // one line for `gouache nodes`
    int version = 1;          // bump when results change: it is part of the content hash

    std::vector<PortSpec> inputs;
    std::vector<std::string> outputs{"out"};  // empty for sinks such as `write`
    std::vector<ParamSpec> params;

    // Measured bounds of |GPU − fp64 reference| for each working format; tests enforce them.
    double toleranceFloat = 1e-6;
    double toleranceHalf = 1e-3;

    // Output sizes. When unset: the first connected input's size, else the graph size.
    std::function<Result<std::vector<Size>>(const SizeContext&)> outputSizes;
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

    std::function<Status(NodeGpuContext&)> gpu;
    std::function<Result<std::vector<ImageD>>(const NodeCpuContext&)> cpu;

    const ParamSpec* findParam(const std::string& n) const;
    int findInput(const std::string& n) const;   // -1 when absent
    int findOutput(const std::string& n) const;  // -1 when absent
};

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
