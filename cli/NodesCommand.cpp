// `gouache nodes` (the node docs, as text, JSON or docs/nodes.md) and `gouache info`.
#include <CLI/CLI.hpp>

#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <list>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <set>
#include <thread>

#include "cli/Batch.h"
#include "cli/Commands.h"
#include "cli/Farm.h"
#include "cli/Sequence.h"
#include "cli/Validators.h"
#include "core/AtomicFile.h"
#include "core/ImageFile.h"
#include "core/Phases.h"
#include "core/PixelAllocator.h"
#include "gpu/GlBackend.h"
#include "graph/DiskCache.h"
#include "graph/Evaluator.h"
#include "graph/Plan.h"
#include "nodes/Nodes.h"
#include "nodes/imageio/AsyncIO.h"
#include "serialization/GraphJson.h"

namespace gouache::cli {

nlohmann::ordered_json paramJson(const ParamValue& v) {
    return std::visit(
        [](const auto& x) {
            if constexpr (std::is_same_v<std::decay_t<decltype(x)>, JsonText>)
                return nlohmann::ordered_json::parse(x.text);
            else return nlohmann::ordered_json(x);
        },
        v);
}

// docs/nodes.md is this output; a test keeps the file in step with the schema.
int printNodesMarkdown(const std::vector<const NodeType*>& types) {
    auto cell = [](std::string s) {
        std::string out;
        for (char c : s) out += c == '|' ? std::string("\\|") : std::string(1, c);
        return out;
    };
    std::printf(
        "# Node reference\n\nGenerated from the node schema by `gouache nodes --markdown`; do not edit by hand.\n"
        "Tolerances bound |GPU − fp64 reference| ≤ tol · max(1, |ref|) per working format.\n");
    std::string family;
    for (const NodeType* t : types) {
        if (t->family != family) {
            family = t->family;
            std::printf("\n## %s\n", family.c_str());
        }
        std::printf("\n### `%s`\n\n%s\n\n", t->name.c_str(), t->description.c_str());
        if (!t->inputs.empty()) {
            std::printf("Inputs:\n");
            for (const auto& p : t->inputs)
                std::printf("- `%s`%s: %s\n", p.name.c_str(), p.optional ? " (optional)" : "", p.description.c_str());
            std::printf("\n");
        }
        std::printf("%s\n", t->outputs.empty() ? "Outputs: none (a sink: it writes files).\n" : "Outputs:");
        for (const auto& o : t->outputs) std::printf("- `%s`\n", o.c_str());
        if (!t->outputs.empty()) std::printf("\n");
        if (!t->params.empty()) {
            std::printf("| param | type | default | range | description |\n|---|---|---|---|---|\n");
            for (const auto& p : t->params) {
                std::string range;
                char b[64];
                if (p.min || p.max) {
                    std::string lo = p.min ? (std::snprintf(b, sizeof b, "%g", *p.min), std::string(b)) : "";
                    std::string hi = p.max ? (std::snprintf(b, sizeof b, "%g", *p.max), std::string(b)) : "";
                    range = "[" + lo + ", " + hi + "]";
                }
                for (std::size_t i = 0; i < p.enumValues.size(); ++i) range += (i ? ", " : "") + p.enumValues[i];
                std::printf("| `%s` | %s | `%s` | %s | %s |\n", p.name.c_str(), paramTypeName(p.type),
                            cell(paramValueToString(p.defaultValue)).c_str(), cell(range).c_str(),
                            cell(p.description).c_str());
            }
            std::printf("\n");
        }
        std::printf("Tolerance (max |GPU - fp64 reference| / max(1, |reference|)): %g (float), %g (half)%s.\n",
                    t->toleranceFloat, t->toleranceHalf,
                    t->toleranceNote.empty() ? "" : ("; " + t->toleranceNote).c_str());
    }
    return 0;
}

int cmdNodes(const std::string& only, bool json, bool markdown) {
    auto types = builtinNodes().all();
    std::erase_if(types, [&](const NodeType* t) { return !only.empty() && t->name != only; });
    if (types.empty())
        return report("",
                      Error(ErrorKind::Usage, "unknown node type '" + only + "'; run `gouache nodes` for the list"));
    if (markdown) return printNodesMarkdown(types);
    if (json) {
        nlohmann::ordered_json out = nlohmann::ordered_json::array();
        for (const NodeType* t : types) {
            nlohmann::ordered_json j;
            j["name"] = t->name;
            j["family"] = t->family;
            j["description"] = t->description;
            j["inputs"] = nlohmann::ordered_json::array();
            for (const auto& p : t->inputs)
                j["inputs"].push_back({{"name", p.name}, {"optional", p.optional}, {"description", p.description}});
            j["outputs"] = t->outputs;
            j["params"] = nlohmann::ordered_json::array();
            for (const auto& p : t->params) {
                nlohmann::ordered_json pj{
                    {"name", p.name}, {"type", paramTypeName(p.type)}, {"default", paramJson(p.defaultValue)}};
                if (p.min) pj["min"] = *p.min;
                if (p.max) pj["max"] = *p.max;
                if (!p.enumValues.empty()) pj["values"] = p.enumValues;
                pj["description"] = p.description;
                j["params"].push_back(pj);
            }
            j["tolerance"] = {{"float", t->toleranceFloat}, {"half", t->toleranceHalf}};
            if (!t->toleranceNote.empty()) j["tolerance"]["note"] = t->toleranceNote;
            out.push_back(j);
        }
        std::printf("%s\n", out.dump(2).c_str());
        return 0;
    }
    std::string family;
    for (const NodeType* t : types) {
        if (t->family != family) {
            family = t->family;
            std::printf("%s[%s]\n", family.empty() ? "" : "\n", family.c_str());
        }
        std::printf("%s — %s\n", t->name.c_str(), t->description.c_str());
        for (const auto& p : t->inputs)
            std::printf("  input  %-12s %s%s\n", p.name.c_str(), p.optional ? "(optional) " : "",
                        p.description.c_str());
        for (const auto& o : t->outputs) std::printf("  output %s\n", o.c_str());
        for (const auto& p : t->params) {
            std::string range;
            if (p.min || p.max) {
                auto num = [](double v) {
                    char b[32];
                    std::snprintf(b, sizeof b, "%g", v);
                    return std::string(b);
                };
                range = " [" + (p.min ? num(*p.min) : "") + ".." + (p.max ? num(*p.max) : "") + "]";
            }
            if (!p.enumValues.empty()) {
                range = " {";
                for (std::size_t i = 0; i < p.enumValues.size(); ++i) range += (i ? "|" : "") + p.enumValues[i];
                range += "}";
            }
            std::printf("  param  %-12s %-6s = %s%s — %s\n", p.name.c_str(), paramTypeName(p.type),
                        paramValueToString(p.defaultValue).c_str(), range.c_str(), p.description.c_str());
        }
        std::printf("  tolerance vs fp64 reference: %.2g (float), %.2g (half)%s\n", t->toleranceFloat, t->toleranceHalf,
                    t->toleranceNote.empty() ? "" : ("; " + t->toleranceNote).c_str());
    }
    return 0;
}

int cmdInfo(const std::string& gpuOption) {
    auto opts = gpu::parseGpuOption(gpuOption);
    if (!opts.ok()) return report("", opts.error());
    auto ctx = gpu::EglContext::create(*opts);
    if (!ctx.ok()) return report("", ctx.error());
    const auto& c = **ctx;
    std::printf("gouache %s\n", GOUACHE_VERSION);
    std::printf("EGL platform: %s%s\n", c.platform().c_str(),
                c.platform() == "device" ? (" (device " + std::to_string(c.deviceIndex()) + ")").c_str() : "");
    if (!c.selectionNote().empty()) std::printf("selection:    %s\n", c.selectionNote().c_str());
    if (!c.deviceInfo().empty()) std::printf("device:       %s\n", c.deviceInfo().c_str());
    std::printf("EGL:          %s (%s)\n", c.eglVersion().c_str(), c.eglVendor().c_str());
    std::printf("GL renderer:  %s\n", c.glRenderer().c_str());
    std::printf("GL version:   %s\n", c.glVersion().c_str());
    std::printf("GL vendor:    %s\n", c.glVendor().c_str());
    return 0;
}

}  // namespace gouache::cli
