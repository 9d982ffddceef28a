// Plan::build: a graph and the outputs asked of it into the steps the evaluator runs. GL-free.
// Its phases, in order (each marked below by a comment of the same name):
//
//   validate ─▶ resolve ─▶ regions ─▶ demand ─▶ order ─▶ steps and lifetimes
//   (Graph::      (sizes,     (the rect     (what runs,     (depth first,    (inputs, releases,
//    validate)     hashes,     each node     what comes      heaviest input   folded values
//                  folds;      must make,    from the        first)           filled for the
//                  Resolver)   consumers     cache)                           consumers that
//                              first)                                         need a texture)
//      ─▶ fused units ─▶ 8-bit values ─▶ in place ─▶ peak estimate ─▶ skip reasons
//         (Fusion.h)     (keptAsBytes)   (inPlaceOf)  (textures and    (why each other node
//                                                     bytes alive)     does not run)
//
// Each phase reads what the earlier ones decided and writes only its own part of the Plan, so
// the peak is that of the steps as fused, kept as bytes and written in place, and equals what
// the evaluator measures (RegionPeak.PlanPeakEqualsMeasuredOnExampleGraphs).
#include "graph/Plan.h"

#include <algorithm>
#include <cstdio>
#include <functional>
#include <map>
#include <set>

#include "core/DeepStack.h"
#include "graph/Fusion.h"

namespace gouache {

const char* skipReasonName(SkipReason r) {
    switch (r) {
        case SkipReason::Unreachable: return "unreachable from the requested outputs";
        case SkipReason::CacheHit: return "result cache hit";
        case SkipReason::CoveredByCache: return "not needed: its consumers come from the cache";
        case SkipReason::Folded: return "folded: passes an input through unchanged";
        case SkipReason::NotNeeded: return "not needed by its consumers (e.g. zero weight)";
        case SkipReason::OutsideRegion: return "outside region: nothing it makes is visible in the region asked of it";
        case SkipReason::FoldedInRegion: return "folded in its region: passes an input through unchanged there";
        case SkipReason::FoldedToConstant: return "folded to constant";
    }
    return "?";
}

const ValueInfo* Plan::value(ValueKey k) const {
    // values is sorted by key (build() fills it from a map): a binary search, since every step
    // asks for its inputs and a linear one made a 50,000-node plan quadratic.
    auto it = std::lower_bound(values.begin(), values.end(), k,
                               [](const ValueInfo& v, const ValueKey& key) { return v.key < key; });
    return it != values.end() && it->key == k ? &*it : nullptr;
}

std::uint64_t valueHash(std::uint64_t nodeHash, int output) {
    return Hasher().u64(nodeHash).i64(output).str("value").digest();
}

namespace {

void hashParam(Hasher& h, const ParamValue& v) {
    h.i64(std::int64_t(v.index()));
    std::visit(
        [&](const auto& x) {
            using T = std::decay_t<decltype(x)>;
            if constexpr (std::is_same_v<T, bool>) h.i64(x ? 1 : 0);
            else if constexpr (std::is_same_v<T, std::int64_t>) h.i64(x);
            else if constexpr (std::is_same_v<T, double>) h.f64(x);
            else if constexpr (std::is_same_v<T, std::vector<double>>) {
                h.u64(x.size());
                for (double d : x) h.f64(d);
            } else if constexpr (std::is_same_v<T, JsonText>) h.str(x.text);
            else h.str(x);
        },
        v);
}

struct NodeInfo {
    std::vector<Size> sizes;
    std::uint64_t hash = 0;
    bool timeDependent = false;      // the output can change from frame to frame
    std::vector<bool> inputNeeded;   // per input port
    std::optional<int> passthrough;  // the input port this node forwards, when it folds
};

// Resolves output sizes and content hashes depth first, memoised; needs an acyclic graph.
class Resolver {
public:
    explicit Resolver(const Graph& g) : g_(g), memo_(g.nodes().size()), failed_(g.nodes().size(), false) {}

    // Returns nullptr on failure (the problem is recorded once).
    const NodeInfo* resolve(int i) {
        if (memo_[i]) return &*memo_[i];
        if (failed_[i]) return nullptr;
        const Node& n = g_.nodes()[i];
        const NodeType& t = *n.type;
        const int frame = g_.settings().frame;
        if (!n.animations.empty()) {
            auto animProblems = animationProblemsAt(n, frame);
            if (!animProblems.empty()) {
                problems.insert(problems.end(), animProblems.begin(), animProblems.end());
                failed_[i] = true;
                return nullptr;
            }
        }
        ParamSet params = n.paramSet(frame);

        std::vector<std::optional<Size>> inputSizes(t.inputs.size());
        std::vector<std::uint64_t> inputHashes(t.inputs.size(), 0);
        std::vector<bool> inputTime(t.inputs.size(), false);
        bool ok = true;
        for (std::size_t p = 0; p < t.inputs.size(); ++p) {
            const PortRef* src = n.inputFor(t.inputs[p].name);
            if (!src) continue;
            int j = g_.indexOf(src->node);
            const NodeInfo* si = j >= 0 ? resolve(j) : nullptr;
            if (!si) {
                ok = false;
                continue;
            }
            int out = src->port.empty() ? 0 : g_.nodes()[j].type->findOutput(src->port);
            inputSizes[p] = si->sizes.at(out);
            inputHashes[p] = valueHash(si->hash, out);
            inputTime[p] = si->timeDependent;
        }
        if (!ok) {
            failed_[i] = true;
            return nullptr;
        }

        NodeInfo info;
        SizeContext sc{params, inputSizes, g_.settings(), g_.baseDir(), std::nullopt};
        if (t.outputSizes) {
            auto r = t.outputSizes(sc);
            if (!r.ok()) {
                problems.push_back({nodePointer(n.id) + r.error().param, r.error().message});
                // A path the sandbox refuses (exit 9) outranks an unreadable input (4), which
                // outranks a bad graph (3).
                if (r.error().kind == ErrorKind::Forbidden) kind = ErrorKind::Forbidden;
                else if (r.error().kind == ErrorKind::Input && kind != ErrorKind::Forbidden) kind = ErrorKind::Input;
                failed_[i] = true;
                return nullptr;
            }
            info.sizes = *r;
        } else {
            Size s = g_.settings().size;
            for (const auto& in : inputSizes)
                if (in) {
                    s = *in;
                    break;
                }
            info.sizes.assign(t.outputs.size(), s);
        }
        if (info.sizes.size() != t.outputs.size()) {
            problems.push_back({nodePointer(n.id), "internal: size rule of '" + t.name + "' returned " +
                                                       std::to_string(info.sizes.size()) + " sizes for " +
                                                       std::to_string(t.outputs.size()) + " outputs"});
            kind = ErrorKind::Internal;
            failed_[i] = true;
            return nullptr;
        }
        for (std::size_t o = 0; o < info.sizes.size(); ++o)
            if (info.sizes[o].empty() || info.sizes[o].width > 65536 || info.sizes[o].height > 65536) {
                problems.push_back({nodePointer(n.id), "output '" + t.outputs[o] + "' would be " +
                                                           std::to_string(info.sizes[o].width) + "x" +
                                                           std::to_string(info.sizes[o].height) +
                                                           "; sizes must be 1..65536"});
                failed_[i] = true;
                return nullptr;
            }

        info.inputNeeded.assign(t.inputs.size(), true);
        if (t.inputsNeeded) {
            auto needed = t.inputsNeeded(sc);
            for (std::size_t p = 0; p < needed.size() && p < t.inputs.size(); ++p) info.inputNeeded[p] = needed[p];
        }
        for (std::size_t p = 0; p < t.inputs.size(); ++p)
            if (!inputSizes[p]) info.inputNeeded[p] = false;
        if (t.passthrough) info.passthrough = t.passthrough(sc);
        const bool varying = t.timeVarying && t.timeVarying(params);
        info.timeDependent = varying || n.isAnimated();
        for (std::size_t p = 0; p < t.inputs.size(); ++p)
            if (info.inputNeeded[p] && inputTime[p]) info.timeDependent = true;
        if (info.passthrough) {
            int p = *info.passthrough;
            if (p < 0 || p >= int(t.inputs.size()) || !inputSizes[p] || info.sizes.size() != 1 ||
                !(*inputSizes[p] == info.sizes[0])) {
                problems.push_back({nodePointer(n.id), "internal: '" + t.name + "' folds onto an input it cannot forward"});
                kind = ErrorKind::Internal;
                failed_[i] = true;
                return nullptr;
            }
            // The output is the input: same content, same hash, so the cache sees one value.
            info.hash = inputHashes[p];
            memo_[i] = std::move(info);
            return &*memo_[i];
        }

        Hasher h;
        h.str("gouache-node").str(t.name).i64(t.version).i64(int(g_.settings().format));
        for (const auto& spec : t.params) {
            h.str(spec.name);
            hashParam(h, params.get(spec.name));
        }
        for (const auto& s : info.sizes) h.i64(s.width).i64(s.height);
        for (std::size_t p = 0; p < t.inputs.size(); ++p) {
            h.str(t.inputs[p].name);
            if (info.inputNeeded[p]) h.u64(inputHashes[p]);
            else h.str("-");
        }
        if (t.hashExtra) t.hashExtra(params, g_.settings(), g_.baseDir(), h);
        // The frame itself only where the type reads it; animated params are in as resolved values.
        if (varying) h.str("frame").i64(frame);
        info.hash = h.digest();
        memo_[i] = std::move(info);
        return &*memo_[i];
    }

    std::vector<Problem> problems;
    ErrorKind kind = ErrorKind::InvalidGraph;

private:
    const Graph& g_;
    std::vector<std::optional<NodeInfo>> memo_;
    std::vector<bool> failed_;
};

Error problemsError(const std::vector<Problem>& problems, ErrorKind kind) {
    std::string msg;
    for (const auto& p : problems) msg += (msg.empty() ? "" : "\n") + p.line();
    return Error(kind, msg);
}

}  // namespace

namespace {
Result<std::vector<std::uint64_t>> nodeHashesUnbounded(const Graph& graph);
Result<std::vector<bool>> timeDependenceUnbounded(const Graph& graph);
Result<Plan> buildUnbounded(const Graph& graph, const PlanOptions& options);
}  // namespace

bool pixelWiseStep(const Graph& graph, const PlanStep& step) {
    const NodeType& t = *graph.nodes()[step.node].type;
    // A step outside its region runs no node pass (the evaluator only clears it).
    return t.pixel && t.outputs.size() == 1 && step.outputs.size() == 1 && !step.outsideRegion;
}

// The resolution recurses once per node along a chain: on a stack deep enough (core/DeepStack.h).
Result<std::vector<std::uint64_t>> computeNodeHashes(const Graph& graph) {
    return withStackForDepth(graph.nodes().size(), [&] { return nodeHashesUnbounded(graph); });
}
Result<std::vector<bool>> computeTimeDependence(const Graph& graph) {
    return withStackForDepth(graph.nodes().size(), [&] { return timeDependenceUnbounded(graph); });
}
Result<Plan> Plan::build(const Graph& graph, const PlanOptions& options) {
    return withStackForDepth(graph.nodes().size(), [&] { return buildUnbounded(graph, options); });
}

namespace {

Result<std::vector<std::uint64_t>> nodeHashesUnbounded(const Graph& graph) {
    auto problems = graph.validate();
    std::erase_if(problems, [](const Problem& p) { return p.where == "/outputs"; });
    if (!problems.empty()) return problemsError(problems, ErrorKind::InvalidGraph);
    Resolver r(graph);
    std::vector<std::uint64_t> hashes(graph.nodes().size(), 0);
    for (std::size_t i = 0; i < graph.nodes().size(); ++i)
        if (const NodeInfo* info = r.resolve(int(i))) hashes[i] = info->hash;
    if (!r.problems.empty()) return problemsError(r.problems, r.kind);
    return hashes;
}

Result<std::vector<bool>> timeDependenceUnbounded(const Graph& graph) {
    auto problems = graph.validate();
    std::erase_if(problems, [](const Problem& p) { return p.where == "/outputs"; });
    if (!problems.empty()) return problemsError(problems, ErrorKind::InvalidGraph);
    Resolver r(graph);
    std::vector<bool> out(graph.nodes().size(), false);
    for (std::size_t i = 0; i < graph.nodes().size(); ++i)
        if (const NodeInfo* info = r.resolve(int(i))) out[i] = info->timeDependent;
    if (!r.problems.empty()) return problemsError(r.problems, r.kind);
    return out;
}

// PlanOptions::foldConstants: the colour of a pixel-wise step whose inputs are all constants of
// its size, from its fp64 reference on one pixel; nullopt where it does not fold.
std::optional<std::array<double, 4>> foldedColour(const Graph& graph, const PlanStep& step,
                                                 const std::map<ValueKey, ValueInfo>& values, Size out) {
    const Node& n = graph.nodes()[step.node];
    const NodeType& t = *n.type;
    if (!pixelWiseStep(graph, step) || !t.cpu || !step.scratch.empty() || t.timeVarying) return std::nullopt;
    std::vector<ImageD> pixels;
    pixels.reserve(step.inputs.size());
    std::vector<const ImageD*> ins(step.inputs.size(), nullptr);
    for (std::size_t p = 0; p < step.inputs.size(); ++p) {
        if (!step.inputs[p]) continue;
        auto it = values.find(*step.inputs[p]);
        if (it == values.end() || !it->second.constant || !(it->second.size == out)) return std::nullopt;
        ImageD one(1, 1);
        for (int c = 0; c < 4; ++c) one.pixels[std::size_t(c)] = (*it->second.constant)[std::size_t(c)];
        pixels.push_back(std::move(one));
        ins[p] = &pixels.back();
    }
    const ParamSet params = n.paramSet(graph.settings().frame);
    NodeCpuContext ctx{n.id, params, ins, {Size{1, 1}}, graph.settings(), graph.baseDir()};
    auto r = t.cpu(ctx);
    if (!r.ok() || r->size() != 1 || (*r)[0].pixels.size() != 4) return std::nullopt;
    std::array<double, 4> c{};
    for (int k = 0; k < 4; ++k) c[std::size_t(k)] = (*r)[0].pixels[std::size_t(k)];
    return c;
}

// PlanOptions::keepBytes: which values stay as 8-bit texels for the pixel passes that read them.
void assignKeptBytes(const Graph& graph, Plan& plan, std::map<ValueKey, ValueInfo>& values) {
    std::map<ValueKey, std::vector<const PlanStep*>> readers;
    for (const auto& st : plan.steps)
        for (const auto& in : st.inputs)
            if (in) readers[*in].push_back(&st);
    auto unitsTaken = [&](const PlanStep& c) -> std::optional<std::size_t> {  // texture units, at most
        if (c.fusedUnit >= 0) {
            const FusedUnit& u = plan.fused.at(std::size_t(c.fusedUnit));
            std::size_t units = 2 * u.inputs.size();
            for (int m : u.steps) units += fusion::lutUnitsOf(graph, plan.steps[std::size_t(m)]);
            return units;
        }
        if (!pixelWiseStep(graph, c)) return std::nullopt;
        std::size_t units = fusion::lutUnitsOf(graph, c);
        for (const auto& in : c.inputs) units += in ? 2 : 0;
        return units;
    };
    // Candidates: the single output of a step that runs, and values the cache holds (an 8-bit
    // value was cached as its bytes where it was kept so; left as they are, they are not decoded).
    std::vector<ValueKey> candidates;
    for (const auto& st : plan.steps)
        if (st.outputs.size() == 1 && st.outputUsed[0] && !st.outsideRegion) candidates.push_back(st.outputs[0]);
    for (const auto& [k, v] : values)
        if (v.fromCache) candidates.push_back(k);
    for (const ValueKey k : candidates) {
        const Node& node = graph.nodes()[std::size_t(k.node)];
        if (!node.type->comesAsBytes || node.type->outputs.size() != 1) continue;
        ValueInfo& v = values.at(k);
        auto r = readers.find(k);
        if (v.requested || v.constant || r == readers.end()) continue;
        bool ok = true;
        for (const PlanStep* c : r->second) {
            auto units = unitsTaken(*c);
            const bool sampled = c->fusedUnit < 0 || [&] {
                const auto& ins = plan.fused.at(std::size_t(c->fusedUnit)).inputs;
                return std::find(ins.begin(), ins.end(), k) != ins.end();
            }();
            if (!units || *units > fusion::kMaxSamplers || !sampled) ok = false;
        }
        if (!ok) continue;
        const ParamSet params = node.paramSet(graph.settings().frame);
        SizeContext sc{params, {}, graph.settings(), graph.baseDir(), std::nullopt};
        v.keptAsBytes = node.type->comesAsBytes(sc);
    }
}

// PlanOptions::inPlace: which pixel-wise steps write into an input texture that dies there.
void assignInPlace(const Graph& graph, Plan& plan, const std::map<ValueKey, ValueInfo>& values,
                   const std::function<bool(const ValueInfo&, bool)>& mayOverwrite) {
    for (auto& step : plan.steps) {
        const FusedUnit* unit = step.fusedUnit >= 0 ? &plan.fused[std::size_t(step.fusedUnit)] : nullptr;
        if (unit && &step != &plan.steps[std::size_t(unit->steps.back())]) continue;  // runs nothing here
        if (!pixelWiseStep(graph, step) || !step.outputUsed[0]) continue;
        const ValueInfo& out = values.at(step.outputs[0]);
        std::vector<ValueKey> sampled;
        if (unit) sampled = unit->inputs;
        else
            for (const auto& in : step.inputs)
                if (in) sampled.push_back(*in);
        for (ValueKey k : sampled) {
            const ValueInfo& v = values.at(k);
            if (v.constant || v.keptAsBytes) continue;  // a constant operand or a filled texture; 8-bit texels
            const bool dies = std::find(step.releaseAfter.begin(), step.releaseAfter.end(), k) != step.releaseAfter.end();
            const bool timeDependent = k.node >= 0 && std::size_t(k.node) < plan.timeDependent.size() &&
                                       plan.timeDependent[std::size_t(k.node)];
            if (!dies || v.fused || v.requested || v.fromCache || !(v.size == out.size) || !mayOverwrite(v, timeDependent))
                continue;
            step.inPlaceOf = k;
            break;
        }
    }
}

Result<Plan> buildUnbounded(const Graph& graph, const PlanOptions& options) {
    // Validate: the graph's own problems, and outputs asked of it that it does not have.
    auto problems = graph.validate();
    std::vector<PortRef> requested = options.outputs.empty() ? graph.effectiveOutputs() : options.outputs;
    if (!options.outputs.empty()) {
        // Explicit outputs replace the graph's own, so its "nothing to render" does not apply.
        std::erase_if(problems, [](const Problem& p) { return p.where == "/outputs"; });
        for (const auto& o : options.outputs) {
            const Node* n = graph.findNode(o.node);
            if (!n) problems.push_back({"", "requested output '" + o.str() + "': no such node"});
            else if (!o.port.empty() && n->type->findOutput(o.port) < 0)
                problems.push_back({nodePointer(o.node), "requested output '" + o.str() + "': no such output port"});
        }
    }
    if (!problems.empty()) return problemsError(problems, ErrorKind::InvalidGraph);

    const auto& nodes = graph.nodes();
    Plan plan;
    plan.settings = graph.settings();
    plan.nodeHashes.assign(nodes.size(), 0);
    plan.timeDependent.assign(nodes.size(), false);
    // Resolve: sizes, hashes and folds of every node the outputs reach (memoised, on demand).
    Resolver resolver(graph);
    bool resolvedAll = true;
    auto info = [&](int i) -> const NodeInfo* {
        const NodeInfo* r = resolver.resolve(i);
        if (!r) resolvedAll = false;
        else {
            plan.nodeHashes[i] = r->hash;
            plan.timeDependent[i] = r->timeDependent;
        }
        return r;
    };

    // The link on a port, as written in the graph.
    auto rawSource = [&](const Node& n, std::size_t port) -> std::optional<ValueKey> {
        const PortRef* src = n.inputFor(n.type->inputs[port].name);
        if (!src) return std::nullopt;
        int j = graph.indexOf(src->node);
        int out = src->port.empty() ? 0 : nodes[j].type->findOutput(src->port);
        return ValueKey{j, out};
    };
    // Regions (filled in below, before the demand): per node, the port it folds onto within its
    // region, the inputs it needs there, whether the region misses its domain.
    std::vector<std::optional<int>> regionFold(nodes.size());
    std::vector<std::vector<bool>> regionNeeded(nodes.size());  // empty: as the resolver says
    std::vector<bool> outsideRegion(nodes.size(), false);
    std::vector<std::optional<Rect>> nodeRegion(nodes.size());  // unset: the whole outputs
    auto foldOf = [&](int i, const NodeInfo* ni) { return ni->passthrough ? ni->passthrough : regionFold[i]; };
    // Follows folded (passthrough) nodes to the value that really holds the pixels.
    auto unfold = [&](ValueKey v) -> std::optional<ValueKey> {
        for (int guard = 0; guard <= int(nodes.size()); ++guard) {
            const NodeInfo* ni = info(v.node);
            if (!ni) return std::nullopt;
            auto fold = foldOf(v.node, ni);
            if (!fold) return v;
            auto next = rawSource(nodes[v.node], std::size_t(*fold));
            if (!next) return std::nullopt;
            v = *next;
        }
        return std::nullopt;
    };
    // The value a port reads at run time: nothing when the node does not need it.
    auto sourceOf = [&](int node, std::size_t port) -> std::optional<ValueKey> {
        const NodeInfo* ni = info(node);
        if (!ni || !ni->inputNeeded[port] || outsideRegion[node]) return std::nullopt;
        if (!regionNeeded[node].empty() && !regionNeeded[node][port]) return std::nullopt;
        auto raw = rawSource(nodes[node], port);
        return raw ? unfold(*raw) : std::nullopt;
    };
    auto requestedValue = [&](const PortRef& o) -> ValueKey {
        int i = graph.indexOf(o.node);
        return {i, o.port.empty() ? 0 : nodes[i].type->findOutput(o.port)};
    };

    // Regions: requests flow from the outputs to the sources, consumers first (reverse
    // topological order over the needed links), so a node's region is the union of every
    // consumer's request before it asks its own inputs (NodeType::inputRegion).
    const int frame = graph.settings().frame;
    auto extentOf = [&](const NodeInfo* ni) {
        Rect r;
        for (const auto& sz : ni->sizes) r = r.unite(Rect::of(sz));
        return r;
    };
    auto inputSizesOf = [&](int i) {
        const Node& n = nodes[i];
        std::vector<std::optional<Size>> sizes(n.type->inputs.size());
        for (std::size_t p = 0; p < sizes.size(); ++p)
            if (auto s = rawSource(n, p))
                if (const NodeInfo* si = info(s->node)) sizes[p] = si->sizes.at(s->output);
        return sizes;
    };
    std::vector<std::optional<Rect>> domains(nodes.size());
    std::function<Rect(int)> domainOf = [&](int i) -> Rect {
        if (domains[i]) return *domains[i];
        const Node& n = nodes[i];
        const NodeInfo* ni = info(i);
        Rect d;
        if (ni) {
            std::vector<Rect> ins(n.type->inputs.size());
            for (std::size_t p = 0; p < ins.size(); ++p)
                if (auto s = rawSource(n, p)) ins[p] = domainOf(s->node);
            if (ni->passthrough) d = ins.at(std::size_t(*ni->passthrough));
            else if (n.type->domain) {
                ParamSet params = n.paramSet(frame);
                SizeContext sc{params, inputSizesOf(i), graph.settings(), graph.baseDir(), std::nullopt};
                d = n.type->domain(sc, ins).intersect(extentOf(ni));
            } else d = extentOf(ni);
        }
        domains[i] = d;
        return d;
    };
    {
        std::vector<int> topo;
        std::vector<bool> seen(nodes.size(), false);
        std::function<void(int)> visit = [&](int i) {
            if (seen[i]) return;
            seen[i] = true;
            if (const NodeInfo* ni = info(i))
                for (std::size_t p = 0; p < nodes[i].type->inputs.size(); ++p)
                    if (ni->inputNeeded[p])
                        if (auto s = rawSource(nodes[i], p)) visit(s->node);
            topo.push_back(i);
        };
        for (const auto& o : requested) visit(graph.indexOf(o.node));
        std::vector<std::vector<std::optional<Rect>>> asked(nodes.size());  // per node, per output
        auto ask = [&](ValueKey v, Rect r) {
            const NodeInfo* ni = info(v.node);
            if (!ni) return;
            auto& a = asked[v.node];
            if (a.empty()) a.resize(ni->sizes.size());
            r = r.intersect(Rect::of(ni->sizes.at(v.output)));
            a[v.output] = a[v.output] ? a[v.output]->unite(r) : r;
        };
        for (const auto& o : requested) {
            ValueKey v = requestedValue(o);
            if (nodes[v.node].type->isSink() || !info(v.node)) continue;
            ask(v, options.roi ? *options.roi : Rect::of(info(v.node)->sizes.at(v.output)));
        }
        for (auto it = topo.rbegin(); it != topo.rend(); ++it) {
            const int i = *it;
            const Node& n = nodes[i];
            const NodeType& t = *n.type;
            const NodeInfo* ni = info(i);
            if (!ni) continue;
            if (t.isSink()) {  // a sink writes its whole inputs
                for (std::size_t p = 0; p < t.inputs.size(); ++p)
                    if (auto s = rawSource(n, p); s && ni->inputNeeded[p])
                        if (const NodeInfo* si = info(s->node)) ask(*s, Rect::of(si->sizes.at(s->output)));
                continue;
            }
            if (asked[i].empty()) continue;  // nothing reads it (its consumers folded or miss their domain)
            Rect r;
            for (const auto& a : asked[i])
                if (a) r = r.unite(*a);
            nodeRegion[i] = r;
            const bool whole = r == extentOf(ni);
            const auto inSizes = inputSizesOf(i);
            ParamSet params = n.paramSet(frame);
            SizeContext sc{params, inSizes, graph.settings(), graph.baseDir(), r};
            std::optional<int> fold = ni->passthrough;
            if (!fold && !whole && t.passthrough) {
                auto p = t.passthrough(sc);
                if (p && *p >= 0 && *p < int(t.inputs.size()) && inSizes[*p] && ni->sizes.size() == 1 &&
                    *inSizes[*p] == ni->sizes[0])
                    fold = regionFold[i] = p;
            }
            if (fold) {
                if (auto s = rawSource(n, std::size_t(*fold))) ask(*s, r);
                continue;
            }
            if (r.empty() || !r.intersects(domainOf(i))) {
                outsideRegion[i] = true;
                continue;
            }
            std::vector<bool> needed = ni->inputNeeded;
            if (!whole && t.inputsNeeded) {
                auto rn = t.inputsNeeded(sc);
                for (std::size_t p = 0; p < needed.size() && p < rn.size(); ++p) needed[p] = needed[p] && rn[p];
                regionNeeded[i] = needed;
            }
            for (std::size_t p = 0; p < t.inputs.size(); ++p)
                if (auto s = rawSource(n, p); s && needed[p]) ask(*s, t.inputRegion ? t.inputRegion(sc, r, int(p)) : r);
        }
    }

    // Demand: which nodes execute, which values come from the cache.
    std::vector<bool> executes(nodes.size(), false);
    std::map<ValueKey, ValueInfo> values;
    auto describeValue = [&](ValueKey v) {
        const NodeInfo* ni = info(v.node);
        auto& vi = values[v];
        vi.key = v;
        vi.size = ni->sizes.at(v.output);
        vi.hash = valueHash(ni->hash, v.output);
        vi.region = nodeRegion[v.node] ? nodeRegion[v.node]->intersect(Rect::of(vi.size)) : Rect::of(vi.size);
        if (!vi.region.covers(vi.size))  // a partial result is another cache entry than the whole
            vi.hash = Hasher()
                          .u64(vi.hash)
                          .str("region")
                          .i64(vi.region.x)
                          .i64(vi.region.y)
                          .i64(vi.region.w)
                          .i64(vi.region.h)
                          .digest();
        return &vi;
    };
    std::function<void(int)> execute;
    std::function<void(ValueKey)> demand = [&](ValueKey v) {
        if (!info(v.node)) return;
        ValueInfo* vi = describeValue(v);
        if (executes[v.node]) return;
        if (options.cacheHas && !outsideRegion[v.node] && options.cacheHas(vi->hash)) {
            vi->fromCache = true;
            return;
        }
        execute(v.node);
    };
    execute = [&](int i) {
        if (executes[i]) return;
        executes[i] = true;
        for (std::size_t p = 0; p < nodes[i].type->inputs.size(); ++p)
            if (auto src = sourceOf(i, p)) demand(*src);
    };
    for (const auto& o : requested) {
        int i = graph.indexOf(o.node);
        if (nodes[i].type->isSink()) {
            if (!info(i)) continue;
            execute(i);
            if (std::find(plan.sinks.begin(), plan.sinks.end(), i) == plan.sinks.end()) plan.sinks.push_back(i);
            continue;
        }
        auto v = unfold(requestedValue(o));
        if (!v) continue;
        demand(*v);
        const Node& rn = nodes[i];
        std::string name = rn.id + "." + rn.type->outputs[requestedValue(o).output];
        if (std::find(plan.outputNames.begin(), plan.outputNames.end(), name) == plan.outputNames.end()) {
            plan.outputs.push_back(*v);
            plan.outputNames.push_back(name);
        }
    }
    if (!resolvedAll || !resolver.problems.empty()) return problemsError(resolver.problems, resolver.kind);
    for (auto k : plan.outputs) values[k].requested = true;
    // A value demanded from the cache whose node runs anyway is produced, not fetched.
    for (auto& [k, v] : values)
        if (executes[k.node]) v.fromCache = false;

    // Order: depth first from the outputs, heaviest input first, so that a long chain's
    // side inputs are made just before they are consumed (fewest textures alive at once).
    std::vector<int> weight(nodes.size(), -1);
    std::function<int(int)> weigh = [&](int i) -> int {
        if (weight[i] >= 0) return weight[i];
        int w = 1;
        std::set<int> seen;
        for (std::size_t p = 0; p < nodes[i].type->inputs.size(); ++p)
            if (auto s = sourceOf(i, p); s && executes[s->node] && seen.insert(s->node).second) w += weigh(s->node);
        return weight[i] = w;
    };
    std::vector<bool> visited(nodes.size(), false);
    std::vector<int> order;
    std::function<void(int)> schedule = [&](int i) {
        if (visited[i]) return;
        visited[i] = true;
        std::vector<int> ins;
        for (std::size_t p = 0; p < nodes[i].type->inputs.size(); ++p)
            if (auto s = sourceOf(i, p); s && executes[s->node] && !values[*s].fromCache) ins.push_back(s->node);
        std::stable_sort(ins.begin(), ins.end(), [&](int a, int b) { return weigh(a) > weigh(b); });
        for (int j : ins) schedule(j);
        order.push_back(i);
    };
    for (const auto& o : requested) {
        int i = graph.indexOf(o.node);
        if (nodes[i].type->isSink()) schedule(i);
        else if (auto v = unfold(requestedValue(o)); v && executes[v->node]) schedule(v->node);
    }

    // Steps and lifetimes.
    std::map<ValueKey, int> lastUse;
    std::vector<int> foldedNodes;
    for (std::size_t s = 0; s < order.size(); ++s) {
        const Node& n = nodes[order[s]];
        PlanStep step;
        step.node = order[s];
        for (std::size_t p = 0; p < n.type->inputs.size(); ++p) step.inputs.push_back(sourceOf(order[s], p));
        for (std::size_t o = 0; o < n.type->outputs.size(); ++o) {
            ValueKey k{order[s], int(o)};
            step.outputs.push_back(k);
            describeValue(k);
        }
        const NodeInfo* ni = info(order[s]);
        step.region = nodeRegion[order[s]] ? *nodeRegion[order[s]] : extentOf(ni);
        step.outsideRegion = outsideRegion[order[s]];
        if (!step.outsideRegion && (n.type->scratchSizes || n.type->scissorScratch)) {
            // What the node sees at run time: sizes of the inputs it reads, and its region.
            std::vector<std::optional<Size>> inSizes(n.type->inputs.size());
            for (std::size_t p = 0; p < inSizes.size(); ++p)
                if (step.inputs[p]) inSizes[p] = info(step.inputs[p]->node)->sizes.at(step.inputs[p]->output);
            ParamSet params = n.paramSet(frame);
            SizeContext sc{params, inSizes, graph.settings(), graph.baseDir(), step.region};
            if (n.type->scratchSizes) step.scratch = n.type->scratchSizes(sc);
            if (n.type->scissorScratch && !ni->sizes.empty() && !step.region.covers(ni->sizes[0])) {
                const Rect out = Rect::of(ni->sizes[0]);
                step.scratchRegion = (n.type->inputRegion ? n.type->inputRegion(sc, step.region, 0) : step.region)
                                         .intersect(out);
            }
        }
        if (options.foldConstants && !ni->sizes.empty())
            if (auto c = foldedColour(graph, step, values, ni->sizes[0])) {
                values[step.outputs[0]].constant = *c;
                foldedNodes.push_back(step.node);
                continue;  // no step: consumers read the colour, or a texture filled with it
            }
        for (const auto& src : step.inputs)
            if (src) lastUse[*src] = int(plan.steps.size());
        plan.steps.push_back(std::move(step));
    }
    // Folded values a consumer needs as a texture: filled before its first such consumer.
    {
        std::set<ValueKey> filled;
        for (auto& st : plan.steps) {
            const bool pixel = pixelWiseStep(graph, st);
            for (const auto& in : st.inputs)
                if (in && values[*in].constant && !pixel && filled.insert(*in).second) st.materialize.push_back(*in);
        }
        for (auto k : plan.outputs)
            if (values[k].constant && !filled.count(k)) plan.materializeOutputs.push_back(k);
    }
    for (std::size_t s = 0; s < plan.steps.size(); ++s) {
        auto& st = plan.steps[s];
        const bool optional = nodes[st.node].type->optionalOutputs;
        for (auto k : st.outputs) {
            const bool read = lastUse.count(k) || values[k].requested;
            st.outputUsed.push_back(read || !optional);
            if (!lastUse.count(k)) lastUse[k] = int(s);  // produced, never read: free at once
        }
    }
    for (auto& [k, s] : lastUse)
        if (!values[k].requested) plan.steps[s].releaseAfter.push_back(k);

    // Fused units (graph/Fusion.h): their links are never allocated; releases move to the unit's end.
    if (options.fuse) plan.fused = fusion::findUnits(graph, plan.steps, values, plan.outputs);

    // 8-bit values: before in place, which never writes over one.
    if (options.keepBytes) assignKeptBytes(graph, plan, values);
    // In place: pixel-wise steps that write into an input dying there.
    if (options.inPlace) assignInPlace(graph, plan, values, options.inPlace);

    // Peak estimate: outputs are allocated before a step runs; cache hits are taken at the start.
    std::set<ValueKey> live;
    std::size_t liveBytes = 0;
    auto bytesOf = [&](ValueKey k) {
        return valueBytes(values[k], plan.settings.format);
    };
    for (const auto& [k, v] : values)
        if (v.fromCache && live.insert(k).second) liveBytes += bytesOf(k);
    plan.peakLiveTextures = int(live.size());
    plan.peakLiveBytes = liveBytes;
    for (const auto& step : plan.steps) {
        for (auto k : step.materialize)
            if (live.insert(k).second) liveBytes += bytesOf(k);
        for (std::size_t o = 0; o < step.outputs.size(); ++o) {
            const ValueKey k = step.outputs[o];
            if (step.outputUsed[o] && !values[k].fused && live.insert(k).second) liveBytes += bytesOf(k);
        }
        // An in-place output took over its input's texture (released at this step anyway).
        if (step.inPlaceOf && live.erase(*step.inPlaceOf)) liveBytes -= bytesOf(*step.inPlaceOf);
        // Scratch is acquired while the node runs and returned when it ends.
        std::size_t scratchBytes = 0;
        for (const auto& sc : step.scratch)
            scratchBytes += std::size_t(sc.size.width) * sc.size.height *
                            gpu::bytesPerPixel(sc.format.value_or(plan.settings.format));
        plan.peakLiveTextures = std::max(plan.peakLiveTextures, int(live.size() + step.scratch.size()));
        plan.peakLiveBytes = std::max(plan.peakLiveBytes, liveBytes + scratchBytes);
        for (auto k : step.releaseAfter)
            if (live.erase(k)) liveBytes -= bytesOf(k);
    }
    for (auto k : plan.materializeOutputs)
        if (live.insert(k).second) {
            liveBytes += bytesOf(k);
            plan.peakLiveTextures = std::max(plan.peakLiveTextures, int(live.size()));
            plan.peakLiveBytes = std::max(plan.peakLiveBytes, liveBytes);
        }

    for (auto& [k, v] : values) plan.values.push_back(v);

    // Why each other node is skipped.
    std::vector<bool> linked(nodes.size(), false), needed(nodes.size(), false);
    std::function<void(int)> reachLinked = [&](int i) {
        if (linked[i]) return;
        linked[i] = true;
        for (std::size_t p = 0; p < nodes[i].type->inputs.size(); ++p)
            if (auto s = rawSource(nodes[i], p)) reachLinked(s->node);
    };
    std::function<void(int)> reachNeeded = [&](int i) {
        if (needed[i]) return;
        needed[i] = true;
        const NodeInfo* ni = info(i);
        for (std::size_t p = 0; p < nodes[i].type->inputs.size(); ++p) {
            if (!ni || !ni->inputNeeded[p] || (ni->passthrough && *ni->passthrough != int(p))) continue;
            if (auto s = rawSource(nodes[i], p)) reachNeeded(s->node);
        }
    };
    for (const auto& o : requested) {
        reachLinked(graph.indexOf(o.node));
        reachNeeded(graph.indexOf(o.node));
    }
    for (int i : foldedNodes) plan.skipped.push_back({i, SkipReason::FoldedToConstant});
    for (std::size_t i = 0; i < nodes.size(); ++i) {
        if (executes[i] && outsideRegion[i]) plan.skipped.push_back({int(i), SkipReason::OutsideRegion});
        if (executes[i]) continue;
        bool cached = false;
        for (const auto& [k, v] : values)
            if (k.node == int(i) && v.fromCache) cached = true;
        const NodeInfo* ni = needed[i] ? info(int(i)) : nullptr;
        SkipReason why = cached                       ? SkipReason::CacheHit
                         : regionFold[i]              ? SkipReason::FoldedInRegion
                         : (ni && ni->passthrough)    ? SkipReason::Folded
                         : (needed[i] && !nodeRegion[i] && !ni->passthrough) ? SkipReason::OutsideRegion
                         : needed[i]                  ? SkipReason::CoveredByCache
                         : linked[i]                  ? SkipReason::NotNeeded
                                                      : SkipReason::Unreachable;
        plan.skipped.push_back({int(i), why});
    }
    return plan;
}

}  // namespace

Status checkPlanFits(const Graph& graph, const Plan& plan, const gpu::DeviceLimits& limits) {
    auto gib = [](std::size_t b) {
        char buf[32];
        std::snprintf(buf, sizeof buf, b >= (std::size_t(1) << 30) ? "%.1f GiB" : "%.0f MiB",
                      b >= (std::size_t(1) << 30) ? double(b) / double(1 << 30) : double(b) / double(1 << 20));
        return std::string(buf);
    };
    const auto& nodes = graph.nodes();
    auto bytesOf = [&](const ValueInfo& v) {
        return std::size_t(v.size.width) * std::size_t(v.size.height) * gpu::bytesPerPixel(plan.settings.format);
    };
    for (const auto& v : plan.values) {
        // A folded constant has no texture until a consumer that is not pixel-wise, or a
        // requested output, materialises it at its size: held to the same limits.
        if (v.fused) continue;  // no texture of its own
        const std::string image = nodePointer(nodes[std::size_t(v.key.node)].id) + ": its image is " +
                                  std::to_string(v.size.width) + "x" + std::to_string(v.size.height);
        if (limits.maxTextureSide > 0 && (v.size.width > limits.maxTextureSide || v.size.height > limits.maxTextureSide))
            return Error(ErrorKind::InvalidGraph, image + ", larger than the largest texture " + limits.sideSource + " takes (" +
                                                      std::to_string(limits.maxTextureSide) + " a side)");
        if (limits.maxTextureBytes > 0 && bytesOf(v) > limits.maxTextureBytes)
            return Error(ErrorKind::InvalidGraph,
                         image + " " + gpu::formatName(plan.settings.format) + " (" + gib(bytesOf(v)) +
                             "), more than one texture " + limits.sideSource + " takes (" + gib(limits.maxTextureBytes) + ")" +
                             (plan.settings.format == gpu::Format::RGBA32F ? "; use the half working format or a smaller size"
                                                                           : "; use a smaller size"));
    }
    if (limits.memoryBytes > 0 && plan.peakLiveBytes > limits.memoryBytes) {
        std::size_t largest = 0;
        int at = -1;
        for (const auto& v : plan.values)
            if (!v.fused && bytesOf(v) > largest) largest = bytesOf(v), at = v.key.node;
        return Error(ErrorKind::InvalidGraph,
                     "the plan needs " + gib(plan.peakLiveBytes) + " of textures at its peak (" +
                         std::to_string(plan.peakLiveTextures) + " live; the largest, " +
                         (at >= 0 ? "node '" + nodes[std::size_t(at)].id + "', " : std::string()) + gib(largest) +
                         "), more than the " + gib(limits.memoryBytes) + " of " +
                         (limits.memorySource.empty() ? std::string("the limit") : limits.memorySource) +
                         "; lower the size or use the half working format");
    }
    return {};
}

}  // namespace gouache
