#include "graph/Fusion.h"

#include <algorithm>
#include <cstdio>
#include <set>

namespace gouache::fusion {

namespace {

std::string renamed(const std::string& text, const std::string& prefix) {
    std::string out;
    out.reserve(text.size() + 64);
    for (char ch : text) {
        if (ch == '$') out += prefix;
        else out += ch;
    }
    return out;
}

// A float literal GLSL reads back as the same float.
std::string floatLiteral(float v) {
    char buf[48];
    std::snprintf(buf, sizeof buf, "%.9e", double(v));
    return buf;
}

std::array<float, 4> unconnectedValue(const PixelFunction& f, std::size_t port) {
    if (port < f.unconnected.size()) return f.unconnected[port];
    return {1.0f, 1.0f, 1.0f, 1.0f};
}

// Fills m's source, uniforms and LUTs for this evaluation where f's code depends on the params.
Status memberCode(const PixelFunction& f, const ParamSet& params, const GraphSettings& settings,
                  const std::string& baseDir, Member& m) {
    if (!f.code) return {};
    auto code = f.code(params, settings, baseDir);
    if (!code.ok()) return code.error();
    m.glsl = std::move(code->glsl);
    m.uniforms = std::move(code->uniforms);
    m.luts = std::move(code->luts);
    return {};
}

}  // namespace

std::size_t lutUnitsOf(const Graph& graph, const PlanStep& step) {
    const Node& node = graph.nodes()[step.node];
    const auto& px = node.type->pixel;
    if (!px) return 0;
    int units = px->lutUnits;
    if (px->lutCount)
        if (int c = px->lutCount(node.paramSet(graph.settings().frame), graph.settings(), graph.baseDir()); c >= 0)
            units = c;
    return std::size_t(std::max(units, 0));
}

std::vector<FusedUnit> findUnits(const Graph& graph, std::vector<PlanStep>& steps,
                                 std::map<ValueKey, ValueInfo>& values, const std::vector<ValueKey>& requested) {
    const std::size_t n = steps.size();
    std::map<ValueKey, int> producer;
    std::map<ValueKey, std::set<int>> consumers;
    for (std::size_t s = 0; s < n; ++s) {
        for (auto k : steps[s].outputs) producer[k] = int(s);
        for (const auto& in : steps[s].inputs)
            if (in) consumers[*in].insert(int(s));
    }
    const std::set<ValueKey> wanted(requested.begin(), requested.end());

    // owner[s]: the last step of the unit that s belongs to (s itself when alone). A value a unit
    // samples is released at the later of its own release and that unit's last step.
    std::vector<int> owner(n);
    for (std::size_t s = 0; s < n; ++s) owner[s] = int(s);
    std::set<ValueKey> links;
    auto releaseStep = [&](ValueKey k, int at) {
        if (auto it = consumers.find(k); it != consumers.end())
            for (int c : it->second) at = std::max(at, owner[c]);
        return at;
    };
    // The plan's peak rule (outputs allocated before a step, cache hits from the start), for the
    // current grouping: a merge that would raise it is not taken, so fusion never costs memory.
    const std::size_t bpp = gpu::bytesPerPixel(graph.settings().format);
    auto bytesOf = [&](ValueKey k) { return std::size_t(values[k].size.width) * values[k].size.height * bpp; };
    auto peak = [&]() {
        std::vector<std::vector<ValueKey>> rel(n);
        for (std::size_t s = 0; s < n; ++s)
            for (auto k : steps[s].releaseAfter)
                if (!links.count(k)) rel[std::size_t(releaseStep(k, int(s)))].push_back(k);
        std::set<ValueKey> live;
        std::size_t bytes = 0;
        for (const auto& [k, v] : values)
            if (v.fromCache && live.insert(k).second) bytes += bytesOf(k);
        std::pair<std::size_t, std::size_t> worst{live.size(), bytes};
        for (std::size_t s = 0; s < n; ++s) {
            for (auto k : steps[s].outputs)
                if (!links.count(k) && live.insert(k).second) bytes += bytesOf(k);
            worst.first = std::max(worst.first, live.size());
            worst.second = std::max(worst.second, bytes);
            for (auto k : rel[s])
                if (live.erase(k)) bytes -= bytesOf(k);
        }
        return worst;
    };
    const auto unfusedPeak = peak();

    // Each step starts as its own unit; a consumer absorbs the unit of a qualifying input's producer.
    // Steps come in dependency order, so a producer's unit is complete when its consumer looks at it.
    std::vector<std::vector<int>> members(n);
    std::vector<std::vector<ValueKey>> sampled(n), internal(n);  // sampled: first-use order
    std::vector<bool> absorbed(n, false);
    std::vector<std::size_t> lutUnits(n, 0);  // texture units the unit's LUTs may take
    for (std::size_t s = 0; s < n; ++s)
        if (pixelWiseStep(graph, steps[s])) lutUnits[s] = lutUnitsOf(graph, steps[s]);
    auto addSampled = [](std::vector<ValueKey>& list, ValueKey k) {
        if (std::find(list.begin(), list.end(), k) == list.end()) list.push_back(k);
    };
    // A folded constant a pixel-wise step reads is an operand of the generated pass, not a sampler.
    auto constantOperand = [&](std::size_t s, ValueKey k) {
        return pixelWiseStep(graph, steps[s]) && readsAsConstant(values[k]);
    };
    for (std::size_t c = 0; c < n; ++c) {
        members[c] = {int(c)};
        for (const auto& in : steps[c].inputs)
            if (in && !constantOperand(c, *in)) addSampled(sampled[c], *in);
        if (!pixelWiseStep(graph, steps[c])) continue;
        const Size outSize = values[steps[c].outputs[0]].size;
        for (const auto& in : steps[c].inputs) {
            if (!in) continue;
            const ValueKey v = *in;
            auto pit = producer.find(v);
            if (pit == producer.end()) continue;  // from the cache
            const int s = pit->second;
            if (absorbed[s] || !pixelWiseStep(graph, steps[s])) continue;
            const ValueInfo& vi = values[v];
            if (wanted.count(v) || vi.fromCache || consumers[v].size() != 1 || !(vi.size == outSize)) continue;
            if (std::find(sampled[c].begin(), sampled[c].end(), v) == sampled[c].end()) continue;  // done already
            std::vector<ValueKey> merged;
            for (auto k : sampled[s]) addSampled(merged, k);
            for (auto k : sampled[c])
                if (!(k == v)) addSampled(merged, k);
            if (merged.size() + lutUnits[c] + lutUnits[s] > kMaxSamplers ||
                members[c].size() + members[s].size() > kMaxMembers)
                continue;
            for (int m : members[s]) owner[m] = int(c);
            links.insert(v);
            auto tried = peak();
            if (tried.first > unfusedPeak.first || tried.second > unfusedPeak.second) {
                for (int m : members[s]) owner[m] = s;
                links.erase(v);
                continue;
            }
            members[c].insert(members[c].end(), members[s].begin(), members[s].end());
            internal[c].insert(internal[c].end(), internal[s].begin(), internal[s].end());
            internal[c].push_back(v);
            sampled[c] = std::move(merged);
            lutUnits[c] += lutUnits[s];
            absorbed[s] = true;
            members[s].clear();
        }
    }

    std::vector<FusedUnit> units;
    for (std::size_t c = 0; c < n; ++c) {
        if (absorbed[c] || members[c].size() < 2) continue;
        FusedUnit u;
        u.steps = members[c];
        std::sort(u.steps.begin(), u.steps.end());
        u.output = steps[c].outputs[0];
        u.internal = internal[c];
        // Sampler order: as the members read them in execution order (deterministic source).
        std::set<ValueKey> links(u.internal.begin(), u.internal.end());
        for (int s : u.steps)
            for (const auto& in : steps[s].inputs)
                if (in && !links.count(*in) && !constantOperand(std::size_t(s), *in) &&
                    std::find(u.inputs.begin(), u.inputs.end(), *in) == u.inputs.end())
                    u.inputs.push_back(*in);
        units.push_back(std::move(u));
    }

    // Membership, fused links, and releases: a unit samples its inputs at its last step.
    for (std::size_t ui = 0; ui < units.size(); ++ui) {
        for (int s : units[ui].steps) steps[s].fusedUnit = int(ui);
        for (auto k : units[ui].internal) values[k].fused = true;
    }
    std::vector<std::vector<ValueKey>> releases(n);
    for (std::size_t s = 0; s < n; ++s)
        for (auto k : steps[s].releaseAfter)
            if (!values[k].fused) releases[std::size_t(releaseStep(k, int(s)))].push_back(k);
    for (std::size_t s = 0; s < n; ++s) steps[s].releaseAfter = std::move(releases[s]);
    return units;
}

Generated generate(const std::vector<Member>& members, int samplerCount, const std::vector<bool>& covers,
                   const std::vector<const gpu::ByteDecodeTable*>& decodes, Size target) {
    Generated g;
    std::string& src = g.source;
    src += "// generated by graph/Fusion.cpp: " + std::to_string(members.size()) + " pixel-wise node(s) in one pass\n";
    for (const auto& m : members)
        if ((m.glsl.empty() ? m.function->glsl : m.glsl).find("fx_size") != std::string::npos) {
            src += "const vec2 fx_size = vec2(" + std::to_string(target.width) + ".0, " +
                   std::to_string(target.height) + ".0);\n";
            break;
        }
    const auto bytesAt = [&](int i) { return std::size_t(i) < decodes.size() && decodes[std::size_t(i)]; };
    for (int i = 0; i < samplerCount; ++i) {
        const std::string n = std::to_string(i);
        g.samplers.push_back("fx_in" + n);
        if (!bytesAt(i)) {
            src += "uniform sampler2D fx_in" + n + ";\n";
            continue;
        }
        // 8-bit texels decoded through their table as they are fetched (gpu::Backend::uploadBytes).
        src += "uniform usampler2D fx_in" + n + ";\nuniform sampler2D fx_dec" + n + ";\n";
        src += gpu::byteDecodeGlsl("fx_decode" + n, "fx_in" + n, "fx_dec" + n);
    }
    for (std::size_t m = 0; m < members.size(); ++m) {
        const std::string prefix = "m" + std::to_string(m) + "_";
        src += "// ---- " + prefix + ": " + members[m].typeName + "\n";
        std::string body = renamed(members[m].glsl.empty() ? members[m].function->glsl : members[m].glsl, prefix);
        for (const auto& lut : members[m].luts) {
            g.luts.push_back(lut);
            g.luts.back().samplerName = renamed(lut.samplerName, prefix);
        }
        for (const auto& u : members[m].uniforms) {
            gpu::Uniform r = u;
            r.name = renamed(u.name, prefix);
            // Integer uniforms of pixel functions are modes and flags: written into the source as
            // constants, so the compiler drops the branches not taken. Drivers that execute both
            // sides of a uniform branch under a mask (llvmpipe, among others) would otherwise
            // pay for every blend mode in every pixel. The program cache keys on the source, so
            // each mode compiles once.
            if (r.kind == gpu::Uniform::Kind::Int) {
                const std::string decl = "uniform int " + r.name + ";";
                if (auto at = body.find(decl); at != std::string::npos) {
                    body.replace(at, decl.size(), "const int " + r.name + " = " + std::to_string(r.i) + ";");
                    continue;
                }
            }
            g.uniforms.push_back(std::move(r));
        }
        src += body;
        src += "\n";
    }
    src += "void main() {\n    ivec2 p = ivec2(gl_FragCoord.xy);\n";
    for (int i = 0; i < samplerCount; ++i) {
        const std::string n = std::to_string(i);
        const bool whole = std::size_t(i) < covers.size() && covers[std::size_t(i)];
        if (bytesAt(i))
            src += "    vec4 x" + n + " = " +
                   (whole ? "fx_decode" + n + "(p)"
                          : "all(lessThan(p, textureSize(fx_in" + n + ", 0))) ? fx_decode" + n + "(p) : vec4(0.0)") +
                   ";\n";
        else
            src += "    vec4 x" + n + " = " +
                   // The two-input placement rule: transparent black outside the input's extent.
                   // Spelled out per sampler, not through a helper taking a sampler2D, so that a
                   // region-sized input is placed (gpu/RegionShader.h).
                   (whole ? "texelFetch(fx_in" + n + ", p, 0)"
                          : "(all(lessThan(p, textureSize(fx_in" + n + ", 0))) ? texelFetch(fx_in" + n +
                                ", p, 0) : vec4(0.0))") +
                   ";\n";
    }
    for (int i = 0; i < samplerCount; ++i)  // after the members' LUTs
        if (bytesAt(i)) g.luts.push_back(gpu::byteDecodeLut(*decodes[std::size_t(i)], "fx_dec" + std::to_string(i)));
    for (std::size_t m = 0; m < members.size(); ++m) {
        src += "    vec4 v" + std::to_string(m) + " = m" + std::to_string(m) + "_apply(";
        for (std::size_t a = 0; a < members[m].args.size(); ++a) {
            const Operand& op = members[m].args[a];
            if (a) src += ", ";
            switch (op.kind) {
                case Operand::Kind::Sampled: src += "x" + std::to_string(op.index); break;
                case Operand::Kind::Member: src += "v" + std::to_string(op.index); break;
                case Operand::Kind::Constant: {
                    const std::string c = "vec4(" + floatLiteral(op.value[0]) + ", " + floatLiteral(op.value[1]) +
                                          ", " + floatLiteral(op.value[2]) + ", " + floatLiteral(op.value[3]) + ")";
                    if (op.extent.empty()) src += c;
                    else  // placed at the top-left, transparent outside (the two-input rule)
                        src += "(all(lessThan(p, ivec2(" + std::to_string(op.extent.width) + ", " +
                               std::to_string(op.extent.height) + "))) ? " + c + " : vec4(0.0))";
                    break;
                }
            }
        }
        src += ");\n";
    }
    src += "    o_color = v" + std::to_string(members.empty() ? 0 : members.size() - 1) + ";\n}\n";
    return g;
}

Status runUnit(const Graph& graph, const Plan& plan, const FusedUnit& unit,
               const std::function<gpu::TextureRef(ValueKey)>& texture, gpu::TextureRef target, gpu::Backend& backend,
               std::optional<Rect> scissor) {
    const auto& nodes = graph.nodes();
    std::map<ValueKey, int> memberOf;  // value → member position producing it
    std::vector<Member> members;
    std::string label;
    for (std::size_t m = 0; m < unit.steps.size(); ++m) {
        const PlanStep& step = plan.steps[unit.steps[m]];
        const Node& node = nodes[step.node];
        const NodeType& t = *node.type;
        if (!t.pixel) return Error(ErrorKind::Internal, "fused node '" + node.id + "' has no pixel function");
        Member mem;
        mem.function = &*t.pixel;
        mem.typeName = t.name;
        ParamSet params = node.paramSet(plan.settings.frame);
        std::vector<bool> connected(step.inputs.size());
        for (std::size_t p = 0; p < step.inputs.size(); ++p) connected[p] = step.inputs[p].has_value();
        if (t.pixel->uniforms) mem.uniforms = t.pixel->uniforms(params, plan.settings, connected);
        if (Status st = memberCode(*t.pixel, params, plan.settings, graph.baseDir(), mem); !st.ok())
            return Error(st.error().kind, "node '" + node.id + "': " + st.error().message);
        for (std::size_t p = 0; p < step.inputs.size(); ++p) {
            Operand op;
            const ValueInfo* folded = step.inputs[p] ? plan.value(*step.inputs[p]) : nullptr;
            if (!step.inputs[p]) {
                op.kind = Operand::Kind::Constant;
                op.value = unconnectedValue(*t.pixel, p);
            } else if (folded && readsAsConstant(*folded)) {  // folded at plan time
                op.kind = Operand::Kind::Constant;
                for (int k = 0; k < 4; ++k) op.value[std::size_t(k)] = float((*folded->constant)[std::size_t(k)]);
                if (folded->size.width < target.size.width || folded->size.height < target.size.height)
                    op.extent = folded->size;
            } else if (auto it = memberOf.find(*step.inputs[p]); it != memberOf.end()) {
                op.kind = Operand::Kind::Member;
                op.index = it->second;
            } else {
                auto pos = std::find(unit.inputs.begin(), unit.inputs.end(), *step.inputs[p]);
                if (pos == unit.inputs.end())
                    return Error(ErrorKind::Internal, "fused node '" + node.id + "': input not in its unit");
                op.kind = Operand::Kind::Sampled;
                op.index = int(pos - unit.inputs.begin());
            }
            mem.args.push_back(op);
        }
        memberOf[step.outputs.at(0)] = int(m);
        members.push_back(std::move(mem));
        label += (label.empty() ? "" : "+") + node.id;
    }
    std::vector<gpu::TextureRef> inputs;
    std::vector<bool> covers;
    std::vector<const gpu::ByteDecodeTable*> decodes;
    for (auto k : unit.inputs) {
        inputs.push_back(texture(k));
        covers.push_back(inputs.back().size.width >= target.size.width &&
                         inputs.back().size.height >= target.size.height);
        decodes.push_back(inputs.back().decode);
    }
    Generated gen = generate(members, int(unit.inputs.size()), covers, decodes, target.size);
    gpu::PassDesc pass;
    pass.label = nodes[plan.steps[unit.steps.back()].node].id + "/fused[" + label + "]";
    pass.fragmentSource = std::move(gen.source);
    for (std::size_t i = 0; i < inputs.size(); ++i) pass.samplers.push_back({gen.samplers[i], inputs[i]});
    pass.uniforms = std::move(gen.uniforms);
    pass.luts = std::move(gen.luts);
    pass.target = target;
    pass.scissor = scissor;             // the unit's region is its output's region
    pass.readsTargetAtOwnPixel = true;  // in place (PlanStep::inPlaceOf): inputs are read at p only
    return backend.runPass(pass);
}

Status runPixelPass(NodeGpuContext& c, const PixelFunction& f, std::size_t ports) {
    Member mem;
    mem.function = &f;
    mem.typeName = "single";
    std::vector<bool> connected(ports);
    for (std::size_t p = 0; p < ports; ++p) connected[p] = c.hasInput(p);
    if (f.uniforms) mem.uniforms = f.uniforms(c.params(), c.settings(), connected);
    GOUACHE_TRY(memberCode(f, c.params(), c.settings(), c.baseDir(), mem));
    std::vector<gpu::TextureRef> textures;
    for (std::size_t p = 0; p < ports; ++p) {
        Operand op;
        if (auto folded = c.constantInput(p)) {  // folded at plan time: an operand, not a sampler
            op.kind = Operand::Kind::Constant;
            op.value = folded->colour;
            const Size out = c.output().size;
            if (folded->size.width < out.width || folded->size.height < out.height) op.extent = folded->size;
        } else if (c.hasInput(p)) {
            op.kind = Operand::Kind::Sampled;
            op.index = int(textures.size());
            textures.push_back(c.input(p));
        } else {
            op.kind = Operand::Kind::Constant;
            op.value = unconnectedValue(f, p);
        }
        mem.args.push_back(op);
    }
    std::vector<bool> covers;
    std::vector<const gpu::ByteDecodeTable*> decodes;
    const Size out = c.output().size;
    for (const auto& t : textures) {
        covers.push_back(t.size.width >= out.width && t.size.height >= out.height);
        decodes.push_back(t.decode);
    }
    Generated gen = generate({mem}, int(textures.size()), covers, decodes, c.output().size);
    gpu::PassDesc pass;
    pass.fragmentSource = std::move(gen.source);
    for (std::size_t i = 0; i < textures.size(); ++i) pass.samplers.push_back({gen.samplers[i], textures[i]});
    pass.uniforms = std::move(gen.uniforms);
    pass.luts = std::move(gen.luts);
    pass.target = c.output();
    pass.readsTargetAtOwnPixel = true;  // in place (PlanStep::inPlaceOf): inputs are read at p only
    return c.runPass(std::move(pass));
}

void usePixelFunction(NodeType& t, PixelFunction f) {
    const std::size_t ports = t.inputs.size();
    t.pixel = f;
    t.gpu = [f = std::move(f), ports](NodeGpuContext& c) { return runPixelPass(c, f, ports); };
}

}  // namespace gouache::fusion
