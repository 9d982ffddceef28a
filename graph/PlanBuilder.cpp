// Plan::build: a graph and the outputs asked of it into the steps the evaluator runs. GL-free.
// Its phases, in order (each a member function of PlanBuilder, below, named as here):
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
#include <algorithm>
#include <cstdio>
#include <functional>
#include <map>
#include <set>

#include "core/DeepStack.h"
#include "graph/Fusion.h"
#include "graph/Plan.h"

namespace gouache {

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
                problems.push_back({nodePointer(n.id),
                                    "output '" + t.outputs[o] + "' would be " + std::to_string(info.sizes[o].width) +
                                        "x" + std::to_string(info.sizes[o].height) + "; sizes must be 1..65536"});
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
                problems.push_back(
                    {nodePointer(n.id), "internal: '" + t.name + "' folds onto an input it cannot forward"});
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
            const bool dies =
                std::find(step.releaseAfter.begin(), step.releaseAfter.end(), k) != step.releaseAfter.end();
            const bool timeDependent = k.node >= 0 && std::size_t(k.node) < plan.timeDependent.size() &&
                                       plan.timeDependent[std::size_t(k.node)];
            if (!dies || v.fused || v.requested || v.fromCache || !(v.size == out.size) ||
                !mayOverwrite(v, timeDependent))
                continue;
            step.inPlaceOf = k;
            break;
        }
    }
}

// The phases of Plan::build over one graph, each a member function named as in the diagram at the
// top of this file. The members are what the phases hand on: the resolver's per-node facts, the
// regions, the demand, the order; `plan` is filled part by part.
class PlanBuilder {
public:
    PlanBuilder(const Graph& graph, const PlanOptions& options)
        : graph_(graph),
          options_(options),
          nodes_(graph.nodes()),
          resolver_(graph),
          regionFold_(nodes_.size()),
          regionNeeded_(nodes_.size()),
          outsideRegion_(nodes_.size(), false),
          nodeRegion_(nodes_.size()),
          domains_(nodes_.size()),
          executes_(nodes_.size(), false),
          weight_(nodes_.size(), -1),
          visited_(nodes_.size(), false),
          frame_(graph.settings().frame) {}

    Result<Plan> run() {
        GOUACHE_TRY(validate());
        plan_.settings = graph_.settings();
        plan_.nodeHashes.assign(nodes_.size(), 0);
        plan_.timeDependent.assign(nodes_.size(), false);
        regions();
        GOUACHE_TRY(demand());
        order();
        stepsAndLifetimes();
        // Fused units (graph/Fusion.h): their links are never allocated; releases move to the unit's end.
        if (options_.fuse) plan_.fused = fusion::findUnits(graph_, plan_.steps, values_, plan_.outputs);
        // 8-bit values: before in place, which never writes over one.
        if (options_.keepBytes) assignKeptBytes(graph_, plan_, values_);
        // In place: pixel-wise steps that write into an input dying there.
        if (options_.inPlace) assignInPlace(graph_, plan_, values_, options_.inPlace);
        storage();
        peakEstimate();
        for (auto& [k, v] : values_) plan_.values.push_back(v);
        skipReasons();
        return std::move(plan_);
    }

private:
    // --- validate: the graph's own problems, and outputs asked of it that it does not have.
    Status validate() {
        auto problems = graph_.validate();
        requested_ = options_.outputs.empty() ? graph_.effectiveOutputs() : options_.outputs;
        if (!options_.outputs.empty()) {
            // Explicit outputs replace the graph's own, so its "nothing to render" does not apply.
            std::erase_if(problems, [](const Problem& p) { return p.where == "/outputs"; });
            for (const auto& o : options_.outputs) {
                const Node* n = graph_.findNode(o.node);
                if (!n) problems.push_back({"", "requested output '" + o.str() + "': no such node"});
                else if (!o.port.empty() && n->type->findOutput(o.port) < 0)
                    problems.push_back(
                        {nodePointer(o.node), "requested output '" + o.str() + "': no such output port"});
            }
        }
        if (!problems.empty()) return problemsError(problems, ErrorKind::InvalidGraph);
        return {};
    }

    // --- resolve: sizes, hashes and folds of every node the outputs reach (memoised, on demand).
    const NodeInfo* info(int i) {
        const NodeInfo* r = resolver_.resolve(i);
        if (!r) resolvedAll_ = false;
        else {
            plan_.nodeHashes[i] = r->hash;
            plan_.timeDependent[i] = r->timeDependent;
        }
        return r;
    }
    // The link on a port, as written in the graph.
    std::optional<ValueKey> rawSource(const Node& n, std::size_t port) const {
        const PortRef* src = n.inputFor(n.type->inputs[port].name);
        if (!src) return std::nullopt;
        int j = graph_.indexOf(src->node);
        int out = src->port.empty() ? 0 : nodes_[j].type->findOutput(src->port);
        return ValueKey{j, out};
    }
    std::optional<int> foldOf(int i, const NodeInfo* ni) const {
        return ni->passthrough ? ni->passthrough : regionFold_[i];
    }
    // Follows folded (passthrough) nodes to the value that really holds the pixels.
    std::optional<ValueKey> unfold(ValueKey v) {
        for (int guard = 0; guard <= int(nodes_.size()); ++guard) {
            const NodeInfo* ni = info(v.node);
            if (!ni) return std::nullopt;
            auto fold = foldOf(v.node, ni);
            if (!fold) return v;
            auto next = rawSource(nodes_[v.node], std::size_t(*fold));
            if (!next) return std::nullopt;
            v = *next;
        }
        return std::nullopt;
    }
    // The value a port reads at run time: nothing when the node does not need it.
    std::optional<ValueKey> sourceOf(int node, std::size_t port) {
        const NodeInfo* ni = info(node);
        if (!ni || !ni->inputNeeded[port] || outsideRegion_[node]) return std::nullopt;
        if (!regionNeeded_[node].empty() && !regionNeeded_[node][port]) return std::nullopt;
        auto raw = rawSource(nodes_[node], port);
        return raw ? unfold(*raw) : std::nullopt;
    }
    ValueKey requestedValue(const PortRef& o) const {
        int i = graph_.indexOf(o.node);
        return {i, o.port.empty() ? 0 : nodes_[i].type->findOutput(o.port)};
    }
    static Rect extentOf(const NodeInfo* ni) {
        Rect r;
        for (const auto& sz : ni->sizes) r = r.unite(Rect::of(sz));
        return r;
    }
    std::vector<std::optional<Size>> inputSizesOf(int i) {
        const Node& n = nodes_[i];
        std::vector<std::optional<Size>> sizes(n.type->inputs.size());
        for (std::size_t p = 0; p < sizes.size(); ++p)
            if (auto s = rawSource(n, p))
                if (const NodeInfo* si = info(s->node)) sizes[p] = si->sizes.at(s->output);
        return sizes;
    }
    // Where a node's pixels can be non-transparent (NodeType::domain), memoised.
    Rect domainOf(int i) {
        if (domains_[i]) return *domains_[i];
        const Node& n = nodes_[i];
        const NodeInfo* ni = info(i);
        Rect d;
        if (ni) {
            std::vector<Rect> ins(n.type->inputs.size());
            for (std::size_t p = 0; p < ins.size(); ++p)
                if (auto s = rawSource(n, p)) ins[p] = domainOf(s->node);
            if (ni->passthrough) d = ins.at(std::size_t(*ni->passthrough));
            else if (n.type->domain) {
                ParamSet params = n.paramSet(frame_);
                SizeContext sc{params, inputSizesOf(i), graph_.settings(), graph_.baseDir(), std::nullopt};
                d = n.type->domain(sc, ins).intersect(extentOf(ni));
            } else d = extentOf(ni);
        }
        domains_[i] = d;
        return d;
    }

    // --- regions: requests flow from the outputs to the sources, consumers first (reverse
    // topological order over the needed links), so a node's region is the union of every
    // consumer's request before it asks its own inputs (NodeType::inputRegion). Per node: the port
    // it folds onto within its region, the inputs it needs there, whether the region misses its domain.
    void regions() {
        std::vector<int> topo;
        std::vector<bool> seen(nodes_.size(), false);
        std::function<void(int)> visit = [&](int i) {
            if (seen[i]) return;
            seen[i] = true;
            if (const NodeInfo* ni = info(i))
                for (std::size_t p = 0; p < nodes_[i].type->inputs.size(); ++p)
                    if (ni->inputNeeded[p])
                        if (auto s = rawSource(nodes_[i], p)) visit(s->node);
            topo.push_back(i);
        };
        for (const auto& o : requested_) visit(graph_.indexOf(o.node));
        std::vector<std::vector<std::optional<Rect>>> asked(nodes_.size());  // per node, per output
        auto ask = [&](ValueKey v, Rect r) {
            const NodeInfo* ni = info(v.node);
            if (!ni) return;
            auto& a = asked[v.node];
            if (a.empty()) a.resize(ni->sizes.size());
            r = r.intersect(Rect::of(ni->sizes.at(v.output)));
            a[v.output] = a[v.output] ? a[v.output]->unite(r) : r;
        };
        for (const auto& o : requested_) {
            ValueKey v = requestedValue(o);
            if (nodes_[v.node].type->isSink() || !info(v.node)) continue;
            ask(v, options_.roi ? *options_.roi : Rect::of(info(v.node)->sizes.at(v.output)));
        }
        for (auto it = topo.rbegin(); it != topo.rend(); ++it) {
            const int i = *it;
            const Node& n = nodes_[i];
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
            nodeRegion_[i] = r;
            const bool whole = r == extentOf(ni);
            const auto inSizes = inputSizesOf(i);
            ParamSet params = n.paramSet(frame_);
            SizeContext sc{params, inSizes, graph_.settings(), graph_.baseDir(), r};
            std::optional<int> fold = ni->passthrough;
            if (!fold && !whole && t.passthrough) {
                auto p = t.passthrough(sc);
                if (p && *p >= 0 && *p < int(t.inputs.size()) && inSizes[*p] && ni->sizes.size() == 1 &&
                    *inSizes[*p] == ni->sizes[0])
                    fold = regionFold_[i] = p;
            }
            if (fold) {
                if (auto s = rawSource(n, std::size_t(*fold))) ask(*s, r);
                continue;
            }
            if (r.empty() || !r.intersects(domainOf(i))) {
                outsideRegion_[i] = true;
                continue;
            }
            std::vector<bool> needed = ni->inputNeeded;
            if (!whole && t.inputsNeeded) {
                auto rn = t.inputsNeeded(sc);
                for (std::size_t p = 0; p < needed.size() && p < rn.size(); ++p) needed[p] = needed[p] && rn[p];
                regionNeeded_[i] = needed;
            }
            for (std::size_t p = 0; p < t.inputs.size(); ++p)
                if (auto s = rawSource(n, p); s && needed[p]) ask(*s, t.inputRegion ? t.inputRegion(sc, r, int(p)) : r);
        }
    }

    // --- demand: which nodes execute, which values come from the cache.
    ValueInfo* describeValue(ValueKey v) {
        const NodeInfo* ni = info(v.node);
        auto& vi = values_[v];
        vi.key = v;
        vi.size = ni->sizes.at(v.output);
        vi.hash = valueHash(ni->hash, v.output);
        vi.region = nodeRegion_[v.node] ? nodeRegion_[v.node]->intersect(Rect::of(vi.size)) : Rect::of(vi.size);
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
    }
    void demandValue(ValueKey v) {
        if (!info(v.node)) return;
        ValueInfo* vi = describeValue(v);
        if (executes_[v.node]) return;
        if (options_.cacheHas && !outsideRegion_[v.node] && options_.cacheHas(vi->hash)) {
            vi->fromCache = true;
            return;
        }
        execute(v.node);
    }
    void execute(int i) {
        if (executes_[i]) return;
        executes_[i] = true;
        for (std::size_t p = 0; p < nodes_[i].type->inputs.size(); ++p)
            if (auto src = sourceOf(i, p)) demandValue(*src);
    }
    Status demand() {
        for (const auto& o : requested_) {
            int i = graph_.indexOf(o.node);
            if (nodes_[i].type->isSink()) {
                if (!info(i)) continue;
                execute(i);
                if (std::find(plan_.sinks.begin(), plan_.sinks.end(), i) == plan_.sinks.end()) plan_.sinks.push_back(i);
                continue;
            }
            auto v = unfold(requestedValue(o));
            if (!v) continue;
            demandValue(*v);
            const Node& rn = nodes_[i];
            std::string name = rn.id + "." + rn.type->outputs[requestedValue(o).output];
            if (std::find(plan_.outputNames.begin(), plan_.outputNames.end(), name) == plan_.outputNames.end()) {
                plan_.outputs.push_back(*v);
                plan_.outputNames.push_back(name);
            }
        }
        if (!resolvedAll_ || !resolver_.problems.empty()) return problemsError(resolver_.problems, resolver_.kind);
        for (auto k : plan_.outputs) values_[k].requested = true;
        // A value demanded from the cache whose node runs anyway is produced, not fetched.
        for (auto& [k, v] : values_)
            if (executes_[k.node]) v.fromCache = false;
        return {};
    }

    // --- order: depth first from the outputs, heaviest input first, so that a long chain's side
    // inputs are made just before they are consumed (fewest textures alive at once).
    int weigh(int i) {
        if (weight_[i] >= 0) return weight_[i];
        int w = 1;
        std::set<int> seen;
        for (std::size_t p = 0; p < nodes_[i].type->inputs.size(); ++p)
            if (auto s = sourceOf(i, p); s && executes_[s->node] && seen.insert(s->node).second) w += weigh(s->node);
        return weight_[i] = w;
    }
    void schedule(int i) {
        if (visited_[i]) return;
        visited_[i] = true;
        std::vector<int> ins;
        for (std::size_t p = 0; p < nodes_[i].type->inputs.size(); ++p)
            if (auto s = sourceOf(i, p); s && executes_[s->node] && !values_[*s].fromCache) ins.push_back(s->node);
        std::stable_sort(ins.begin(), ins.end(), [&](int a, int b) { return weigh(a) > weigh(b); });
        for (int j : ins) schedule(j);
        order_.push_back(i);
    }
    void order() {
        for (const auto& o : requested_) {
            int i = graph_.indexOf(o.node);
            if (nodes_[i].type->isSink()) schedule(i);
            else if (auto v = unfold(requestedValue(o)); v && executes_[v->node]) schedule(v->node);
        }
    }

    // --- steps and lifetimes: a step per ordered node (but those folded to a constant), their
    // scratch, folded values filled for the consumers that need a texture, last uses and releases.
    void stepsAndLifetimes() {
        std::map<ValueKey, int> lastUse;
        for (std::size_t s = 0; s < order_.size(); ++s) {
            const Node& n = nodes_[order_[s]];
            PlanStep step;
            step.node = order_[s];
            for (std::size_t p = 0; p < n.type->inputs.size(); ++p) step.inputs.push_back(sourceOf(order_[s], p));
            for (std::size_t o = 0; o < n.type->outputs.size(); ++o) {
                ValueKey k{order_[s], int(o)};
                step.outputs.push_back(k);
                describeValue(k);
            }
            const NodeInfo* ni = info(order_[s]);
            step.region = nodeRegion_[order_[s]] ? *nodeRegion_[order_[s]] : extentOf(ni);
            step.outsideRegion = outsideRegion_[order_[s]];
            if (!step.outsideRegion && (n.type->scratchSizes || n.type->scissorScratch)) {
                // What the node sees at run time: sizes of the inputs it reads, and its region.
                std::vector<std::optional<Size>> inSizes(n.type->inputs.size());
                for (std::size_t p = 0; p < inSizes.size(); ++p)
                    if (step.inputs[p]) inSizes[p] = info(step.inputs[p]->node)->sizes.at(step.inputs[p]->output);
                ParamSet params = n.paramSet(frame_);
                SizeContext sc{params, inSizes, graph_.settings(), graph_.baseDir(), step.region};
                if (n.type->scratchSizes) step.scratch = n.type->scratchSizes(sc);
                if (n.type->scissorScratch && !ni->sizes.empty() && !step.region.covers(ni->sizes[0])) {
                    const Rect out = Rect::of(ni->sizes[0]);
                    step.scratchRegion =
                        (n.type->inputRegion ? n.type->inputRegion(sc, step.region, 0) : step.region).intersect(out);
                }
            }
            if (options_.foldConstants && !ni->sizes.empty())
                if (auto c = foldedColour(graph_, step, values_, ni->sizes[0])) {
                    values_[step.outputs[0]].constant = *c;
                    foldedNodes_.push_back(step.node);
                    continue;  // no step: consumers read the colour, or a texture filled with it
                }
            for (const auto& src : step.inputs)
                if (src) lastUse[*src] = int(plan_.steps.size());
            plan_.steps.push_back(std::move(step));
        }
        // Folded values a consumer needs as a texture: filled before its first such consumer.
        {
            std::set<ValueKey> filled;
            for (auto& st : plan_.steps) {
                const bool pixel = pixelWiseStep(graph_, st);
                for (const auto& in : st.inputs)
                    if (in && values_[*in].constant && !pixel && filled.insert(*in).second)
                        st.materialize.push_back(*in);
            }
            for (auto k : plan_.outputs)
                if (values_[k].constant && !filled.count(k)) plan_.materializeOutputs.push_back(k);
        }
        for (std::size_t s = 0; s < plan_.steps.size(); ++s) {
            auto& st = plan_.steps[s];
            const bool optional = nodes_[st.node].type->optionalOutputs;
            for (auto k : st.outputs) {
                const bool read = lastUse.count(k) || values_[k].requested;
                st.outputUsed.push_back(read || !optional);
                if (!lastUse.count(k)) lastUse[k] = int(s);  // produced, never read: free at once
            }
        }
        for (auto& [k, s] : lastUse)
            if (!values_[k].requested) plan_.steps[s].releaseAfter.push_back(k);
    }

    // --- storage: what region-sized textures hold of each step's outputs (PlanStep::storage).
    // Sinks (writes) read their inputs back whole: those are stored whole too.
    void storage() {
        std::map<ValueKey, std::size_t> producer;
        for (std::size_t s = 0; s < plan_.steps.size(); ++s) {
            PlanStep& step = plan_.steps[s];
            for (auto k : step.outputs) producer[k] = s;
            const NodeInfo* ni = info(step.node);
            step.storage = step.region;
            if (ni->sizes.empty() || step.region.covers(ni->sizes[0])) continue;
            const Size out = ni->sizes[0];
            // What this step reads of each same-size input (not what all its readers need of it).
            const Node& n = nodes_[std::size_t(step.node)];
            if (!n.type->scissorOutputs) {  // it reads its own output back outside its region
                step.storage = Rect::of(out);
                continue;
            }
            std::vector<std::optional<Size>> inSizes(n.type->inputs.size());
            for (std::size_t p = 0; p < inSizes.size(); ++p)
                if (step.inputs[p]) inSizes[p] = values_[*step.inputs[p]].size;
            const ParamSet params = n.paramSet(frame_);
            const SizeContext sc{params, inSizes, graph_.settings(), graph_.baseDir(), step.region};
            for (std::size_t p = 0; p < step.inputs.size(); ++p) {
                if (!step.inputs[p] || !(values_[*step.inputs[p]].size == out)) continue;
                const Rect reads = n.type->inputRegion ? n.type->inputRegion(sc, step.region, int(p)) : step.region;
                if (reads.covers(out)) step.storage = Rect::of(out);
            }
        }
        for (const auto& step : plan_.steps) {
            if (!nodes_[std::size_t(step.node)].type->isSink()) continue;
            for (const auto& in : step.inputs)
                if (in)
                    if (auto p = producer.find(*in); p != producer.end()) {
                        PlanStep& src = plan_.steps[p->second];
                        const NodeInfo* si = info(src.node);
                        if (!si->sizes.empty()) src.storage = Rect::of(si->sizes[0]);
                    }
        }
        // In place: the output's texture is its input's (region-sized, where that stores enough).
        for (auto& step : plan_.steps) {
            if (!step.inPlaceOf) continue;
            const auto p = producer.find(*step.inPlaceOf);
            const Rect input = p != producer.end() ? plan_.steps[p->second].storage : values_[*step.inPlaceOf].region;
            const Rect need = step.storage.intersect(Rect::of(values_[*step.inPlaceOf].size));
            if (input.contains(need)) step.storage = input;
            else if (options_.regionSizedValues) step.inPlaceOf.reset();
        }
    }

    // --- peak estimate: outputs are allocated before a step runs; cache hits are taken at the start.
    void peakEstimate() {
        auto fullBytes = [&](ValueKey k) { return valueBytes(values_[k], plan_.settings.format); };
        // As the evaluator allocates them (EvaluatorOptions::regionSizedValues): a step's outputs
        // store the step's storage (its region, or whole), clipped to the value; an empty
        // region stores one pixel; 8-bit values are whole.
        std::map<ValueKey, Rect> stepRegion;
        for (const auto& step : plan_.steps)
            for (auto k : step.outputs) stepRegion[k] = step.storage;
        auto regionBytes = [&](ValueKey k) {
            const ValueInfo& v = values_[k];
            const std::size_t full = valueBytes(v, plan_.settings.format);
            const std::size_t area = std::size_t(v.size.width) * std::size_t(v.size.height);
            if (!area || v.keptAsBytes) return full;
            const auto it = stepRegion.find(k);
            return full / area * gpu::storedRectFor(it != stepRegion.end() ? it->second : v.region, v.size).area();
        };
        plan_.peakLiveBytes = peakOf(fullBytes, [&](const PlanStep&, const ScratchTexture& sc) {
            return std::size_t(sc.size.width) * sc.size.height *
                   gpu::bytesPerPixel(sc.format.value_or(plan_.settings.format));
        });
        plan_.peakRegionBytes = peakOf(regionBytes, [&](const PlanStep& step, const ScratchTexture& sc) {
            const std::size_t full = std::size_t(sc.size.width) * sc.size.height *
                                     gpu::bytesPerPixel(sc.format.value_or(plan_.settings.format));
            const bool outputSized = !step.outputs.empty() && values_[step.outputs[0]].size == sc.size;
            const std::size_t area = std::size_t(sc.size.width) * sc.size.height;
            // Passes into it are scissored to what the step reads of its input (scratchRegion, set
            // where the type scissors its scratch); other scratch is written and read whole.
            const bool partial = outputSized && !step.storage.covers(sc.size);
            return partial && area && step.scratchRegion
                       ? full / area * gpu::storedRectFor(*step.scratchRegion, sc.size).area()
                       : full;
        });
    }

    // The live-texture peak over the steps (outputs allocated before a step runs, cache hits taken
    // at the start), with bytesOf per value and scratchBytesOf per scratch texture; sets
    // peakLiveTextures on the way.
    template <class ValueBytes, class ScratchBytes>
    std::size_t peakOf(ValueBytes bytesOf, ScratchBytes scratchBytesOf) {
        std::set<ValueKey> live;
        std::size_t liveBytes = 0, peak = 0;
        for (const auto& [k, v] : values_)
            if (v.fromCache && live.insert(k).second) liveBytes += bytesOf(k);
        plan_.peakLiveTextures = int(live.size());
        peak = liveBytes;
        for (const auto& step : plan_.steps) {
            for (auto k : step.materialize)
                if (live.insert(k).second) liveBytes += bytesOf(k);
            for (std::size_t o = 0; o < step.outputs.size(); ++o) {
                const ValueKey k = step.outputs[o];
                if (step.outputUsed[o] && !values_[k].fused && live.insert(k).second) liveBytes += bytesOf(k);
            }
            // An in-place output took over its input's texture (released at this step anyway).
            if (step.inPlaceOf && live.erase(*step.inPlaceOf)) liveBytes -= bytesOf(*step.inPlaceOf);
            // Scratch is acquired while the node runs and returned when it ends.
            std::size_t scratchBytes = 0;
            for (const auto& sc : step.scratch) scratchBytes += scratchBytesOf(step, sc);
            plan_.peakLiveTextures = std::max(plan_.peakLiveTextures, int(live.size() + step.scratch.size()));
            peak = std::max(peak, liveBytes + scratchBytes);
            for (auto k : step.releaseAfter)
                if (live.erase(k)) liveBytes -= bytesOf(k);
        }
        for (auto k : plan_.materializeOutputs)
            if (live.insert(k).second) {
                liveBytes += bytesOf(k);
                plan_.peakLiveTextures = std::max(plan_.peakLiveTextures, int(live.size()));
                peak = std::max(peak, liveBytes);
            }
        return peak;
    }

    // --- skip reasons: why each other node does not run.
    void skipReasons() {
        std::vector<bool> linked(nodes_.size(), false), needed(nodes_.size(), false);
        std::function<void(int)> reachLinked = [&](int i) {
            if (linked[i]) return;
            linked[i] = true;
            for (std::size_t p = 0; p < nodes_[i].type->inputs.size(); ++p)
                if (auto s = rawSource(nodes_[i], p)) reachLinked(s->node);
        };
        std::function<void(int)> reachNeeded = [&](int i) {
            if (needed[i]) return;
            needed[i] = true;
            const NodeInfo* ni = info(i);
            for (std::size_t p = 0; p < nodes_[i].type->inputs.size(); ++p) {
                if (!ni || !ni->inputNeeded[p] || (ni->passthrough && *ni->passthrough != int(p))) continue;
                if (auto s = rawSource(nodes_[i], p)) reachNeeded(s->node);
            }
        };
        for (const auto& o : requested_) {
            reachLinked(graph_.indexOf(o.node));
            reachNeeded(graph_.indexOf(o.node));
        }
        for (int i : foldedNodes_) plan_.skipped.push_back({i, SkipReason::FoldedToConstant, std::nullopt, Rect{}});
        for (std::size_t i = 0; i < nodes_.size(); ++i) {
            if (executes_[i] && outsideRegion_[i])
                plan_.skipped.push_back({int(i), SkipReason::OutsideRegion, std::nullopt, Rect{}});
            if (executes_[i]) continue;
            bool cached = false;
            for (const auto& [k, v] : values_)
                if (k.node == int(i) && v.fromCache) cached = true;
            const NodeInfo* ni = needed[i] ? info(int(i)) : nullptr;
            SkipReason why = cached                                               ? SkipReason::CacheHit
                             : regionFold_[i]                                     ? SkipReason::FoldedInRegion
                             : (ni && ni->passthrough)                            ? SkipReason::Folded
                             : (needed[i] && !nodeRegion_[i] && !ni->passthrough) ? SkipReason::OutsideRegion
                             : needed[i]                                          ? SkipReason::CoveredByCache
                             : linked[i]                                          ? SkipReason::NotNeeded
                                                                                  : SkipReason::Unreachable;
            SkippedNode skip{int(i), why, std::nullopt, Rect{}};
            if (why == SkipReason::FoldedInRegion || why == SkipReason::Folded) {
                skip.passesThrough = unfold(ValueKey{int(i), 0});
                if (ni) skip.region = nodeRegion_[i] ? nodeRegion_[i]->intersect(extentOf(ni)) : extentOf(ni);
            }
            plan_.skipped.push_back(skip);
        }
    }

    const Graph& graph_;
    const PlanOptions& options_;
    const std::vector<Node>& nodes_;
    Plan plan_;
    std::vector<PortRef> requested_;
    Resolver resolver_;
    bool resolvedAll_ = true;
    // regions
    std::vector<std::optional<int>> regionFold_;
    std::vector<std::vector<bool>> regionNeeded_;  // empty: as the resolver says
    std::vector<bool> outsideRegion_;
    std::vector<std::optional<Rect>> nodeRegion_;  // unset: the whole outputs
    std::vector<std::optional<Rect>> domains_;
    // demand
    std::vector<bool> executes_;
    std::map<ValueKey, ValueInfo> values_;
    // order
    std::vector<int> weight_;
    std::vector<bool> visited_;
    std::vector<int> order_;
    // steps
    std::vector<int> foldedNodes_;
    const int frame_;
};

Result<Plan> buildUnbounded(const Graph& graph, const PlanOptions& options) {
    return PlanBuilder(graph, options).run();
}

}  // namespace

}  // namespace gouache
