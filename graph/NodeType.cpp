#include "graph/NodeType.h"

#include <algorithm>
#include <stdexcept>

namespace gouache {

Status allowedToRead(const GraphSettings& settings, const std::string& path, const std::string& param) {
    if (!settings.paths) return {};
    if (auto why = settings.paths->refuseRead(path)) return Error(ErrorKind::Forbidden, *why).about(param);
    return {};
}

Status allowedToWrite(const GraphSettings& settings, const std::string& path, const std::string& param) {
    if (!settings.paths) return {};
    if (auto why = settings.paths->refuseWrite(path)) return Error(ErrorKind::Forbidden, *why).about(param);
    return {};
}

// ParamSet getters are called with names from the node's own schema; a wrong name or type is a
// programming error in the node file, so it throws (never on user input, which is validated).
const ParamValue& ParamSet::get(const std::string& name) const {
    for (const auto& [n, v] : *explicit_)
        if (n == name) return v;
    if (const ParamSpec* s = type_->findParam(name)) return s->defaultValue;
    throw std::logic_error("node type '" + type_->name + "' has no param '" + name + "'");
}

bool ParamSet::isSet(const std::string& name) const {
    for (const auto& [n, v] : *explicit_)
        if (n == name) return true;
    return false;
}

double ParamSet::getFloat(const std::string& name) const {
    const ParamValue& v = get(name);
    if (auto* i = std::get_if<std::int64_t>(&v)) return double(*i);
    return std::get<double>(v);
}
std::int64_t ParamSet::getInt(const std::string& name) const { return std::get<std::int64_t>(get(name)); }
bool ParamSet::getBool(const std::string& name) const { return std::get<bool>(get(name)); }
const std::string& ParamSet::getString(const std::string& name) const { return std::get<std::string>(get(name)); }
const std::vector<double>& ParamSet::getVector(const std::string& name) const {
    return std::get<std::vector<double>>(get(name));
}
std::array<double, 4> ParamSet::getColor(const std::string& name) const {
    const auto& v = getVector(name);
    return {v.at(0), v.at(1), v.at(2), v.at(3)};
}

const std::string& ParamSet::getJson(const std::string& name) const { return std::get<JsonText>(get(name)).text; }

NodeServices& NodeGpuContext::services() {
    if (services_) return *services_;
    if (!ownServices_) ownServices_ = std::make_unique<NodeServices>();
    return *ownServices_;
}

NodeGpuContext::~NodeGpuContext() {
    for (auto t : scratch_) backend_.releaseTexture(t);
    for (const auto& t : kept_)
        if (t) backend_.releaseTexture(*t);
}

Status NodeGpuContext::keepBytes(std::size_t index, const std::uint8_t* rgba, const gpu::ByteDecodeTable& table) {
    if (!mayKeepBytes(index))
        return Error(ErrorKind::Internal, "node '" + nodeId_ + "': output kept as bytes without leave");
    // The output texture goes back first (never written), so that the peak counts one of the two.
    const gpu::TextureRef out = output(index);
    backend_.releaseTexture(out);
    outputs_[index] = gpu::TextureRef{};
    auto bytes = backend_.uploadBytes(out.size, out.format, rgba, table);
    if (!bytes.ok()) return bytes.error();
    if (kept_.size() <= index) kept_.resize(index + 1);
    if (kept_[index]) backend_.releaseTexture(*kept_[index]);
    kept_[index] = *bytes;
    return {};
}

Status NodeGpuContext::runPass(gpu::PassDesc pass) {
    pass.label = pass.label.empty() ? nodeId_ : nodeId_ + "/" + pass.label;
    // Regions: outputs are computed only inside the node's region, same-size scratch (when the
    // type asks for it) only inside what the node reads of its first input. A scissor the node
    // set itself wins.
    if (regionSet_ && !pass.scissor) {
        bool isOutput = false;
        for (const auto& o : outputs_) isOutput = isOutput || o.id == pass.target.id;
        if (isOutput) {
            if (scissorOutputs_ && !region_.covers(pass.target.size)) pass.scissor = region_;
        } else if (scratchRegion_ && !outputs_.empty() && pass.target.size == outputs_[0].size) {
            for (const auto& t : scratch_)
                if (t.id == pass.target.id && !scratchRegion_->covers(pass.target.size)) pass.scissor = *scratchRegion_;
        }
    }
    return backend_.runPass(pass);
}

Result<gpu::TextureRef> NodeGpuContext::scratch(Size size) { return scratch(size, settings_.format); }

Status NodeGpuContext::runCompute(gpu::ComputeDesc compute) {
    compute.label = compute.label.empty() ? nodeId_ : nodeId_ + "/" + compute.label;
    return backend_.runCompute(compute);
}

Result<gpu::TextureRef> NodeGpuContext::scratch(Size size, gpu::Format format) {
    const bool regionSized =
        regionSizedScratch_ && regionSet_ && scratchRegion_ && !outputs_.empty() && size == outputs_[0].size;
    auto t =
        regionSized ? backend_.acquireRegion(size, format, *scratchRegion_) : backend_.acquireTexture(size, format);
    if (t.ok()) scratch_.push_back(*t);
    return t;
}

const ParamSpec* NodeType::findParam(const std::string& n) const {
    for (const auto& p : params)
        if (p.name == n) return &p;
    return nullptr;
}

int NodeType::findInput(const std::string& n) const {
    for (std::size_t i = 0; i < inputs.size(); ++i)
        if (inputs[i].name == n) return int(i);
    return -1;
}

int NodeType::findOutput(const std::string& n) const {
    for (std::size_t i = 0; i < outputs.size(); ++i)
        if (outputs[i] == n) return int(i);
    return -1;
}

bool NodeRegistry::add(NodeType type) {
    if (types_.count(type.name)) return false;
    std::string name = type.name;
    types_[name] = std::make_unique<NodeType>(std::move(type));
    return true;
}

const NodeType* NodeRegistry::find(const std::string& name) const {
    auto it = types_.find(name);
    return it == types_.end() ? nullptr : it->second.get();
}

std::vector<const NodeType*> NodeRegistry::all() const {
    std::vector<const NodeType*> out;
    for (const auto& [n, t] : types_) out.push_back(t.get());
    std::stable_sort(out.begin(), out.end(), [](const NodeType* a, const NodeType* b) {
        return a->family != b->family ? a->family < b->family : a->name < b->name;
    });
    return out;
}

}  // namespace gouache
