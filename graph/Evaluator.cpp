#include "graph/Evaluator.h"

#include <algorithm>
#include <set>

#include "core/Phases.h"
#include "graph/DiskCache.h"
#include "graph/Fusion.h"

namespace gouache {

// ---- Evaluator ----

std::function<bool(const ValueInfo&, bool)> inPlaceRule(const EvaluatorOptions& o) {
    if (!o.inPlace) return {};
    // Only where retire() hands the released texture back to the pool instead of caching it.
    const bool cacheOn = o.cacheBytes > 0, cacheTimeDependent = o.cacheTimeDependent;
    const bool wholeOnly = o.cacheWholeValuesOnly;
    return [cacheOn, cacheTimeDependent, wholeOnly](const ValueInfo& v, bool timeDependent) {
        return !cacheOn || (timeDependent && !cacheTimeDependent) || (wholeOnly && !v.region.covers(v.size));
    };
}

Evaluator::Evaluator(gpu::Backend& backend, EvaluatorOptions options)
    : backend_(backend), options_(options), cache_(backend, options.cacheBytes) {
    backend_.setTimingEnabled(options.gpuTiming);
}

Evaluator::~Evaluator() {
    // Outputs go straight back to the pool: the cache is dropped with the evaluator.
    for (const auto& [key, texture] : held_) backend_.releaseTexture(texture);
    held_.clear();
}

namespace {
bool timeDependentValue(const Plan& plan, ValueKey k) {
    return k.node >= 0 && std::size_t(k.node) < plan.timeDependent.size() && plan.timeDependent[std::size_t(k.node)];
}
}  // namespace

void Evaluator::retire(const Plan& plan, ValueKey k, gpu::TextureRef texture) {
    const ValueInfo* v = plan.value(k);
    if ((!options_.cacheTimeDependent && timeDependentValue(plan, k)) ||
        (options_.cacheWholeValuesOnly && !v->region.covers(v->size)))
        backend_.releaseTexture(texture);
    else cache_.put(v->hash, texture);
}

void Evaluator::releaseHeld() {
    // Requested outputs of the last run become ordinary cache entries (or pool textures).
    // plan_ is still the plan that produced them.
    for (const auto& [key, texture] : held_) {
        if (plan_) retire(*plan_, key, texture);
        else backend_.releaseTexture(texture);
    }
    held_.clear();
    heldNames_.clear();
}

// One evaluate(): the textures alive in it and what the plan found in the disk cache.
// Whatever way evaluate() leaves (an error at any step included), every texture still live goes
// back: the run's destructor, not a release before each return.
struct Evaluator::Run {
    explicit Run(Evaluator& e) : ev(e) {}
    ~Run() { releaseAll(); }
    Run(const Run&) = delete;
    Run& operator=(const Run&) = delete;

    void releaseAll() {
        if (handedOver) live.erase(*handedOver);
        for (const auto& [k, t] : live) ev.backend_.releaseTexture(t);
        live.clear();
    }
    // An 8-bit value (a cache hit) for a reader that needs floats: decoded into a texture first.
    Result<gpu::TextureRef> decodedForFloatReaders(const Plan& plan, ValueKey k, gpu::TextureRef t) {
        if (!t.decode || plan.value(k)->keptAsBytes) return t;
        auto f = ev.backend_.acquireTexture(t.size, t.format);
        if (!f.ok()) {
            ev.backend_.releaseTexture(t);
            return f.error();
        }
        Status st = ev.backend_.decodeBytes(t, *f);
        ev.backend_.releaseTexture(t);
        if (!st.ok()) {
            ev.backend_.releaseTexture(*f);
            return st.error();
        }
        return *f;
    }
    // A folded value as a texture, for a consumer that is not pixel-wise (or a requested output).
    Status materialize(const Graph& graph, const Plan& plan, ValueKey k);

    Evaluator& ev;
    std::map<std::uint64_t, ImageF> fromDisk;
    std::set<std::uint64_t> refused;  // read back with the wrong size: recompute
    std::map<ValueKey, gpu::TextureRef> live;
    // While an in-place step runs, its dying input and its output name the same texture.
    std::optional<ValueKey> handedOver;
};

// A folded value as a texture, for a consumer that is not pixel-wise (or a requested output).
Status Evaluator::Run::materialize(const Graph& graph, const Plan& plan, ValueKey k) {
    if (live.count(k)) return {};
    const ValueInfo* v = plan.value(k);
    auto t = ev.options_.regionSizedValues ? ev.backend_.acquireRegion(v->size, plan.settings.format, v->region)
                                           : ev.backend_.acquireTexture(v->size, plan.settings.format);
    if (!t.ok()) return t.error();
    live[k] = *t;
    gpu::PassDesc fill;
    fill.label = graph.nodes()[std::size_t(k.node)].id + "/fill (folded to constant)";
    fill.fragmentSource = "uniform vec4 u_color;\nvoid main() { o_color = u_color; }\n";
    const auto& c = *v->constant;
    fill.uniforms = {gpu::Uniform::vec4("u_color", {c[0], c[1], c[2], c[3]})};
    fill.target = *t;
    return ev.backend_.runPass(fill);
}

// Evaluation in its phases: plan (with the caches' answers), pin the cache hits, run the steps,
// hold the requested outputs.
Status Evaluator::evaluate(const Graph& graph, const std::vector<PortRef>& outputs) {
    PhaseScope phase(Phase::Passes);  // uploads, readbacks and file I/O inside charge their own phases
    releaseHeld();
    stats_ = {};
    backend_.takeTimings();
    backend_.resetPeaks();
    const std::uint64_t passesBefore = backend_.stats().passes;
    Run run(*this);
    GOUACHE_TRY(planFor(graph, outputs, run));
    GOUACHE_TRY(takeCacheHits(run));
    for (const auto& step : plan_->steps) GOUACHE_TRY(runStep(graph, step, run));
    GOUACHE_TRY(holdOutputs(graph, run));

    auto bs = backend_.stats();
    stats_.passes = bs.passes - passesBefore;
    stats_.peakLiveTextures = bs.peakLiveTextures;
    stats_.peakLiveBytes = bs.peakLiveBytes;
    stats_.timings = backend_.takeTimings();
    return {};
}

// The plan, asking the memory cache and the disk cache (graph/DiskCache.h) about each hash: a file
// is read (and checked) when the plan asks about it, so an unusable file makes its node run instead.
Status Evaluator::planFor(const Graph& graph, const std::vector<PortRef>& outputs, Run& run) {
    PlanOptions po;
    po.outputs = outputs;
    po.roi = roi_;
    DiskCache* disk = options_.diskCache;
    const gpu::Format diskFormat = graph.settings().format;
    if (cache_.enabled() || disk)
        po.cacheHas = [&, this](std::uint64_t h) {
            if (cache_.enabled() && cache_.contains(h)) return true;
            if (!disk || run.refused.count(h)) return false;
            if (run.fromDisk.count(h)) return true;
            auto img = disk->load(h, diskFormat);
            if (!img) return false;
            run.fromDisk.emplace(h, std::move(*img));
            return true;
        };
    po.fuse = options_.fuse;
    po.inPlace = inPlaceRule(options_);
    // 8-bit textures are whole; region-sized floats are what tiles want.
    po.keepBytes = options_.keepBytes && backend_.keepsBytes() && !options_.regionSizedValues;
    po.regionSizedValues = options_.regionSizedValues;
    po.foldConstants = options_.foldConstants;
    for (int attempt = 0;; ++attempt) {
        auto planned = [&] {
            PhaseScope planning(Phase::LoadPlan);
            return Plan::build(graph, po);
        }();
        if (!planned.ok()) return planned.error();
        bool again = false;
        for (const auto& v : planned->values)
            if (auto d = run.fromDisk.find(v.hash); v.fromCache && d != run.fromDisk.end() &&
                                                    !(d->second.size() == v.size) &&
                                                    !(cache_.enabled() && cache_.contains(v.hash))) {
                run.refused.insert(v.hash);
                run.fromDisk.erase(d);
                again = true;
            }
        plan_ = std::move(planned.value());
        if (!again || attempt >= 3) break;
    }
    const Plan& plan = *plan_;
    {
        const gpu::DeviceLimits limits = backend_.limits().cappedAt(options_.memoryLimit, options_.memoryLimitSource);
        GOUACHE_TRY(checkPlanFits(graph, plan, limits, options_.regionSizedValues));
    }
    return {};
}

// Pin cache hits first, so that what this run puts in the cache cannot evict them.
Status Evaluator::takeCacheHits(Run& run) {
    const Plan& plan = *plan_;
    for (const auto& v : plan.values)
        if (v.fromCache) {
            auto t = cache_.take(v.hash);
            if (auto d = run.fromDisk.find(v.hash); !t && d != run.fromDisk.end() && d->second.size() == v.size) {
                auto nt = backend_.acquireTexture(v.size, plan.settings.format);
                if (!nt.ok()) {
                    return nt.error();
                }
                run.live[v.key] = *nt;
                if (Status up = backend_.upload(*nt, d->second); !up.ok()) {
                    return up.error();
                }
                ++stats_.diskHits;
                continue;
            }
            if (!t) {
                return Error(ErrorKind::Internal, "Evaluator::evaluate: cache entry vanished before use");
            }
            auto usable = run.decodedForFloatReaders(plan, v.key, *t);
            if (!usable.ok()) {
                return usable.error();
            }
            run.live[v.key] = *usable;
            ++stats_.cacheHits;
        }
    return {};
}

namespace {
// An error from a step, prefixed with the node it came from.
Error stepError(const Node& node, const Error& e) {
    return Error(e.kind, "node '" + node.id + "' (" + node.type->name + "): " + e.message);
}
}  // namespace

// One step: its inputs gathered, its outputs acquired, then either the clear of a step outside
// its region, a fused unit's one pass, or the node's own GPU hook; then the disk cache and the
// releases the plan put after it.
Status Evaluator::runStep(const Graph& graph, const PlanStep& step, Run& run) {
    const Plan& plan = *plan_;
    const Node& node = graph.nodes()[step.node];
    // A fused unit runs as one generated pass at its last step (graph/Fusion.h).
    const FusedUnit* unit = step.fusedUnit >= 0 ? &plan.fused.at(std::size_t(step.fusedUnit)) : nullptr;
    if (unit && &step != &plan.steps[std::size_t(unit->steps.back())]) return {};
    for (auto k : step.materialize)
        if (Status m = run.materialize(graph, plan, k); !m.ok()) return stepError(node, m.error());
    auto outs = acquireOutputs(step, node, run);
    if (!outs.ok()) return outs.error();
    if (step.outsideRegion) {
        GOUACHE_TRY(clearOutsideRegion(step, node, *outs));
    } else {
        if (!node.type->gpu)
            return Error(ErrorKind::Internal,
                         "node '" + node.id + "' (" + node.type->name + ") has no GPU implementation");
        Status st = unit ? runUnit(graph, step, *unit, *outs, run) : runNode(graph, step, *outs, run);
        if (!st.ok()) return stepError(node, st.error());
        storeOnDisk(graph, step, run);
    }
    if (options_.afterStep) options_.afterStep(step, *outs);  // cleared or computed
    releaseAfter(step, run);
    return {};
}

// The step's output textures, in output order: an invalid ref for an output nobody reads, the
// dying input's texture for a step in place, else one from the pool named by node (and port).
Result<std::vector<gpu::TextureRef>> Evaluator::acquireOutputs(const PlanStep& step, const Node& node, Run& run) {
    const Plan& plan = *plan_;
    std::vector<gpu::TextureRef> outs;
    for (std::size_t o = 0; o < step.outputs.size(); ++o) {
        const ValueKey k = step.outputs[o];
        if (!step.outputUsed[o]) {  // nobody reads it: not allocated (NodeType::optionalOutputs)
            outs.push_back(gpu::TextureRef{});
            continue;
        }
        // The output takes over a dying input's texture (PlanOptions::inPlace), where that texture
        // stores what the output must (region-sized, it may hold less).
        if (step.inPlaceOf) {
            auto in = run.live.find(*step.inPlaceOf);
            if (in == run.live.end())
                return Error(ErrorKind::Internal, "node '" + node.id + "': in-place input is not run.live");
            if (in->second.decode)  // the plan never writes over 8-bit texels (ValueInfo::keptAsBytes)
                return Error(ErrorKind::Internal, "node '" + node.id + "': in place of an 8-bit value");
            if (!in->second.storage().contains(step.storage.intersect(Rect::of(in->second.size))))
                return Error(ErrorKind::Internal, "node '" + node.id + "': in place of a texture that stores less");
            run.live[k] = in->second;
            outs.push_back(in->second);
            run.handedOver = *step.inPlaceOf;  // still sampled by the step; dropped after it
            continue;
        }
        auto t = options_.regionSizedValues
                     ? backend_.acquireRegion(plan.value(k)->size, plan.settings.format, step.storage)
                     : backend_.acquireTexture(plan.value(k)->size, plan.settings.format);
        if (!t.ok()) return stepError(node, t.error());
        run.live[k] = *t;
        outs.push_back(*t);
        const auto& ports = node.type->outputs;
        backend_.labelTexture(*t, ports.size() > 1 ? node.id + "/" + ports[o] : node.id);
    }
    return outs;
}

// Nothing of the node shows in its region: transparent there, no node pass.
Status Evaluator::clearOutsideRegion(const PlanStep& step, const Node& node, const std::vector<gpu::TextureRef>& outs) {
    if (step.region.empty()) return {};
    for (const auto& o : outs) {
        if (!o.valid()) continue;
        gpu::PassDesc clear;
        clear.label = node.id + "/clear (outside region)";
        clear.fragmentSource = "void main() { o_color = vec4(0.0); }\n";
        clear.target = o;
        clear.scissor = step.region;
        if (Status cs = backend_.runPass(clear); !cs.ok()) return stepError(node, cs.error());
    }
    return {};
}

// A fused unit's one generated pass; every member counts as executed (in execution order).
Status Evaluator::runUnit(const Graph& graph, const PlanStep& step, const FusedUnit& unit,
                          const std::vector<gpu::TextureRef>& outs, Run& run) {
    const Plan& plan = *plan_;
    // The unit's region is its output's region (the last step's).
    std::optional<Rect> scissor;
    if (!step.region.covers(outs.at(0).size)) scissor = step.region;
    Status st = fusion::runUnit(
        graph, plan, unit, [&](ValueKey k) { return run.live.at(k); }, outs.at(0), backend_, scissor);
    for (int s : unit.steps) {
        const std::string& id = graph.nodes()[plan.steps[std::size_t(s)].node].id;
        ++executionCounts_[id];
        stats_.executedNodes.push_back(id);
    }
    return st;
}

// The node's own GPU hook, with its inputs (textures, or folded constants a pixel function reads
// as operands), its region, the 8-bit outputs the plan keeps and the hashes writers stamp.
Status Evaluator::runNode(const Graph& graph, const PlanStep& step, const std::vector<gpu::TextureRef>& outs,
                          Run& run) {
    const Plan& plan = *plan_;
    const Node& node = graph.nodes()[step.node];
    const NodeType& type = *node.type;
    std::vector<std::optional<gpu::TextureRef>> inputs;
    std::vector<std::optional<NodeGpuContext::ConstantInput>> constants;
    for (const auto& in : step.inputs) {
        const ValueInfo* v = in ? plan.value(*in) : nullptr;
        if (v && type.pixel && !run.live.count(*in) && readsAsConstant(*v)) {
            inputs.push_back(std::nullopt);
            const auto& c = *v->constant;
            constants.push_back(
                NodeGpuContext::ConstantInput{{float(c[0]), float(c[1]), float(c[2]), float(c[3])}, v->size});
            continue;
        }
        constants.push_back(std::nullopt);
        if (in) inputs.push_back(run.live.at(*in));
        else inputs.push_back(std::nullopt);
    }
    ParamSet params = node.paramSet(plan.settings.frame);
    NodeGpuContext ctx(node.id, params, inputs, outs, backend_, plan.settings, graph.baseDir());
    ctx.setServices(services_);
    ctx.setConstantInputs(std::move(constants));
    DiskCache* disk = options_.diskCache;
    std::vector<bool> keep(step.outputs.size(), false);  // planned 8-bit (PlanOptions::keepBytes)
    for (std::size_t o = 0; o < step.outputs.size(); ++o)
        keep[o] = outs[o].valid() && plan.value(step.outputs[o])->keptAsBytes &&
                  !(disk && diskCacheWorthy(graph, plan, step, *plan.value(step.outputs[o])));
    ctx.allowKeepingBytes(std::move(keep));
    if (!outs.empty() && !step.region.covers(outs[0].size))
        ctx.setRegion(step.region, step.scratchRegion, type.scissorOutputs);
    ctx.setRegionSizedScratch(options_.regionSizedValues && !outs.empty() && !step.storage.covers(outs[0].size));
    std::vector<std::uint64_t> inputHashes;  // writers stamp them into file headers
    for (const auto& in : step.inputs) inputHashes.push_back(in ? plan.value(*in)->hash : 0);
    ctx.setInputHashes(std::move(inputHashes));
    Status st = type.gpu(ctx);
    for (std::size_t o = 0; st.ok() && o < step.outputs.size(); ++o)
        if (auto kept = ctx.takeKeptBytes(o)) run.live[step.outputs[o]] = *kept;  // outs[o] went back (keepBytes)
    ++executionCounts_[node.id];
    stats_.executedNodes.push_back(node.id);
    return st;
}

// Values worth keeping across processes go to the disk cache as soon as they exist.
void Evaluator::storeOnDisk(const Graph& graph, const PlanStep& step, Run& run) {
    DiskCache* disk = options_.diskCache;
    if (!disk) return;
    const gpu::Format format = graph.settings().format;
    for (auto k : step.outputs) {
        const ValueInfo* v = plan_->value(k);
        auto it = run.live.find(k);
        if (!v || it == run.live.end() || it->second.partial() || !diskCacheWorthy(graph, *plan_, step, *v) ||
            disk->has(v->hash, format))
            continue;
        auto img = backend_.download(it->second);
        if (img.ok() && disk->store(v->hash, format, *img).ok()) ++stats_.diskStores;
    }
}

// The values whose last reader was this step go to the cache (or the pool).
void Evaluator::releaseAfter(const PlanStep& step, Run& run) {
    if (run.handedOver) {  // its texture is the output's now
        run.live.erase(*run.handedOver);
        run.handedOver.reset();
    }
    for (auto k : step.releaseAfter) {
        auto it = run.live.find(k);
        if (it == run.live.end()) continue;
        retire(*plan_, k, it->second);
        run.live.erase(it);
    }
}

// The requested outputs stay readable (read(), texture()) until the next evaluate().
Status Evaluator::holdOutputs(const Graph& graph, Run& run) {
    const Plan& plan = *plan_;
    const auto& nodes = graph.nodes();
    for (auto k : plan.materializeOutputs)
        if (Status m = run.materialize(graph, plan, k); !m.ok()) {
            return m.error();
        }
    for (std::size_t o = 0; o < plan.outputs.size(); ++o) {
        ValueKey k = plan.outputs[o];
        auto it = run.live.find(k);
        if (it != run.live.end()) {
            held_[k] = it->second;
            run.live.erase(it);
        }
        if (held_.count(k)) {
            const std::string& name = plan.outputNames[o];
            heldNames_[name] = k;
            auto dot = name.find('.');
            const Node& n = nodes[graph.indexOf(name.substr(0, dot))];
            if (n.type->outputs.at(0) == name.substr(dot + 1)) heldNames_[n.id] = k;  // "node" = first output
        }
    }
    run.releaseAll();  // nothing should be left; be safe
    return {};
}

Result<gpu::TextureRef> Evaluator::texture(const PortRef& output) const {
    auto it = heldNames_.find(output.str());
    if (it == heldNames_.end())
        return Error(ErrorKind::Usage,
                     "Evaluator::read: '" + output.str() + "' is not an output of the last evaluation");
    return held_.at(it->second);
}

Result<ImageF> Evaluator::read(const PortRef& output) const {
    auto t = texture(output);
    if (!t.ok()) return t.error();
    auto img = backend_.download(*t);
    if (!img.ok() || !t->partial()) return img;
    // A region-sized value: its stored pixels in place, transparent elsewhere.
    ImageF whole(t->size.width, t->size.height);
    const Rect r = t->stored;
    for (int y = 0; y < r.h; ++y)
        std::copy_n(img->pixels.begin() + std::ptrdiff_t(y) * r.w * 4, std::size_t(r.w) * 4,
                    whole.pixels.begin() + (std::ptrdiff_t(r.y + y) * whole.width + r.x) * 4);
    return whole;
}

// ---- fp64 reference ----
//
// Independent of the plan's decisions: Plan::build only validates the graph (the same errors as
// render). Then every node reachable from the requested outputs through every link is evaluated
// in full, by its `cpu` function, at its whole size: no fold (passthrough), no skipped input
// (inputsNeeded), no region or domain, no constant folding, no cache. So each of the plan's skips
// is checked against the node's own maths (tests/FoldTest.cpp, FoldsAndSkipsGiveTheReference...).

Result<std::vector<ImageD>> evaluateReference(const Graph& graph, const std::vector<PortRef>& outputs) {
    PlanOptions po;
    po.outputs = outputs;
    auto planned = Plan::build(graph, po);
    if (!planned.ok()) return planned.error();
    const GraphSettings& settings = graph.settings();
    const auto& nodes = graph.nodes();
    const std::vector<PortRef> requested = outputs.empty() ? graph.effectiveOutputs() : outputs;

    // The source node of each input port (-1: unconnected) and its output index.
    auto sourceOf = [&](int i, std::size_t port) -> std::pair<int, int> {
        const Node& n = nodes[std::size_t(i)];
        const PortRef* src = n.inputFor(n.type->inputs[port].name);
        if (!src) return {-1, 0};
        const int j = graph.indexOf(src->node);
        return {j, src->port.empty() ? 0 : nodes[std::size_t(j)].type->findOutput(src->port)};
    };

    // What the requested outputs reach, in dependency order (iterative: any depth), and how many
    // links read each node, so a value is dropped after its last reader.
    std::vector<int> order, readers(nodes.size(), 0);
    std::vector<char> state(nodes.size(), 0);  // 0 unseen, 1 open, 2 ordered
    std::vector<std::pair<int, bool>> stack;
    std::vector<int> roots;
    for (const auto& o : requested) {
        const int i = graph.indexOf(o.node);
        if (i >= 0 && !nodes[std::size_t(i)].type->isSink()) roots.push_back(i);
    }
    for (int root : roots) {
        stack.push_back({root, false});
        while (!stack.empty()) {
            auto [i, expanded] = stack.back();
            stack.pop_back();
            if (expanded) {
                state[std::size_t(i)] = 2;
                order.push_back(i);
                continue;
            }
            if (state[std::size_t(i)] != 0) continue;
            state[std::size_t(i)] = 1;
            stack.push_back({i, true});
            for (std::size_t p = 0; p < nodes[std::size_t(i)].type->inputs.size(); ++p) {
                const int j = sourceOf(i, p).first;
                if (j >= 0 && state[std::size_t(j)] == 0) stack.push_back({j, false});
            }
        }
    }
    for (int i : order)
        for (std::size_t p = 0; p < nodes[std::size_t(i)].type->inputs.size(); ++p)
            if (const int j = sourceOf(i, p).first; j >= 0) ++readers[std::size_t(j)];
    std::vector<char> keep(nodes.size(), 0);
    for (int r : roots) keep[std::size_t(r)] = 1;

    std::vector<std::vector<ImageD>> live(nodes.size());
    for (int i : order) {
        const Node& node = nodes[std::size_t(i)];
        const NodeType& t = *node.type;
        if (!t.cpu) return Error(ErrorKind::Internal, "node '" + node.id + "' (" + t.name + ") has no CPU reference");
        const ParamSet params = node.paramSet(settings.frame);
        std::vector<const ImageD*> ins(t.inputs.size(), nullptr);
        std::vector<std::optional<Size>> inSizes(t.inputs.size());
        for (std::size_t p = 0; p < t.inputs.size(); ++p) {
            const auto [j, out] = sourceOf(i, p);
            if (j < 0) continue;
            const ImageD& img = live[std::size_t(j)].at(std::size_t(out));
            ins[p] = &img;
            inSizes[p] = Size{img.width, img.height};
        }
        // Output sizes by the type's own rule (else the first connected input's, else the frame's).
        std::vector<Size> sizes;
        SizeContext sc{params, inSizes, settings, graph.baseDir(), std::nullopt};
        if (t.outputSizes) {
            auto r = t.outputSizes(sc);
            if (!r.ok()) return Error(r.error().kind, "node '" + node.id + "' (" + t.name + "): " + r.error().message);
            sizes = *r;
        } else {
            Size s = settings.size;
            for (const auto& in : inSizes)
                if (in) {
                    s = *in;
                    break;
                }
            sizes.assign(t.outputs.size(), s);
        }
        NodeCpuContext ctx{node.id, params, ins, sizes, settings, graph.baseDir()};
        auto r = t.cpu(ctx);
        if (!r.ok()) return Error(r.error().kind, "node '" + node.id + "' (" + t.name + "): " + r.error().message);
        if (r->size() != t.outputs.size())
            return Error(ErrorKind::Internal,
                         "node '" + node.id + "': CPU reference returned the wrong number of images");
        live[std::size_t(i)] = std::move(*r);
        for (std::size_t p = 0; p < t.inputs.size(); ++p)
            if (const int j = sourceOf(i, p).first; j >= 0 && --readers[std::size_t(j)] == 0 && !keep[std::size_t(j)])
                live[std::size_t(j)].clear();
    }

    // One image per requested output that is not a sink, once per name (as Plan::outputNames).
    std::vector<ImageD> result;
    std::vector<std::string> names;
    for (const auto& o : requested) {
        const int i = graph.indexOf(o.node);
        if (i < 0 || nodes[std::size_t(i)].type->isSink()) continue;
        const int out = o.port.empty() ? 0 : nodes[std::size_t(i)].type->findOutput(o.port);
        const std::string name = o.node + "." + nodes[std::size_t(i)].type->outputs[std::size_t(out)];
        if (std::find(names.begin(), names.end(), name) != names.end()) continue;
        names.push_back(name);
        result.push_back(live[std::size_t(i)].at(std::size_t(out)));
    }
    return result;
}

}  // namespace gouache
