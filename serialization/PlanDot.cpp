// See PlanDot.h.
#include "serialization/PlanDot.h"

#include <algorithm>
#include <cstdio>
#include <set>
#include <vector>

namespace gouache {

namespace {

std::string html(const std::string& s) { return htmlEscaped(s); }

// A quoted DOT identifier.
std::string quoted(const std::string& s) {
    std::string out = "\"";
    for (char c : s) {
        if (c == '"' || c == '\\') out += '\\';
        out += (static_cast<unsigned char>(c) < 0x20) ? ' ' : c;
    }
    return out + "\"";
}

std::string number(double x) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.6g", x);
    return buf;
}

// A param's value, short enough for a node box (numbers as %g: 10, not 1e+01).
std::string shortValue(const ParamValue& v) {
    std::string s;
    if (const auto* d = std::get_if<double>(&v)) s = number(*d);
    else if (const auto* vec = std::get_if<std::vector<double>>(&v)) {
        s = "[";
        for (std::size_t i = 0; i < vec->size(); ++i) s += (i ? ", " : "") + number((*vec)[i]);
        s += "]";
    } else s = paramValueToString(v);
    if (s.size() > 28) s = s.substr(0, 25) + "...";
    return s;
}

std::string sizeText(Size s) { return std::to_string(s.width) + "x" + std::to_string(s.height); }

// White to orange by the share of the largest cost.
std::string costColour(double share) {
    share = std::clamp(share, 0.0, 1.0);
    char buf[16];
    std::snprintf(buf, sizeof buf, "#ff%02x%02x", int(255 - 110 * share), int(255 - 200 * share));
    return buf;
}

}  // namespace

std::string htmlEscaped(const std::string& text, bool keepNewlines) {
    std::string out;
    out.reserve(text.size());
    for (char c : text) {
        switch (c) {
            case '&': out += "&amp;"; break;
            case '<': out += "&lt;"; break;
            case '>': out += "&gt;"; break;
            case '"': out += "&quot;"; break;
            case '\'': out += "&#39;"; break;
            default: out += static_cast<unsigned char>(c) < 0x20 && !(keepNewlines && c == '\n') ? ' ' : c;
        }
    }
    return out;
}

std::string planToDot(const Graph& graph, const Plan& plan, const DotOptions& options) {
    const auto& nodes = graph.nodes();
    std::vector<int> stepOf(nodes.size(), -1);
    for (std::size_t s = 0; s < plan.steps.size(); ++s) stepOf[std::size_t(plan.steps[s].node)] = int(s);
    std::vector<const SkippedNode*> skipOf(nodes.size(), nullptr);
    for (const auto& sk : plan.skipped) skipOf[std::size_t(sk.node)] = &sk;
    double maxMs = 0;
    for (const auto& [id, ms] : options.gpuMs) maxMs = std::max(maxMs, ms);

    std::string out = "digraph " + quoted(options.title.empty() ? "gouache" : options.title) + " {\n";
    char head[256];
    std::snprintf(head, sizeof head, "%s %s, %s, frame %d; peak %d texture(s), %.2f MiB", options.title.c_str(),
                  sizeText(plan.settings.size).c_str(), formatName(plan.settings.format), plan.settings.frame,
                  plan.peakLiveTextures, double(plan.peakLiveBytes) / (1024.0 * 1024.0));
    out += "  graph [rankdir=LR, fontname=\"Helvetica\", fontsize=11, labelloc=t, label=" + quoted(head) + "];\n";
    out +=
        "  node [shape=box, style=\"rounded,filled\", fillcolor=\"#ffffff\", fontname=\"Helvetica\", fontsize=10];\n";
    out += "  edge [fontname=\"Helvetica\", fontsize=9, color=\"#555555\"];\n";

    // Fused units: a cluster each, holding its nodes.
    std::set<int> inCluster;
    for (std::size_t u = 0; u < plan.fused.size(); ++u) {
        out += "  subgraph cluster_fused_" + std::to_string(u + 1) + " {\n";
        out += "    label=\"fused " + std::to_string(u + 1) +
               ": one pass\"; style=\"dashed,rounded\"; color=\"#3d6fd1\";"
               " fontcolor=\"#3d6fd1\";\n";
        for (int s : plan.fused[u].steps) {
            const int n = plan.steps[std::size_t(s)].node;
            out += "    " + quoted(nodes[std::size_t(n)].id) + ";\n";
            inCluster.insert(n);
        }
        out += "  }\n";
    }

    for (std::size_t i = 0; i < nodes.size(); ++i) {
        const Node& n = nodes[i];
        std::string label = "<<b>" + html(n.id) + "</b><br/><font point-size=\"9\">" + html(n.type->name) + "</font>";
        int shown = 0;
        for (const auto& [name, value] : n.params) {
            if (shown == 4) {
                label += "<br/><font point-size=\"8\">...</font>";
                break;
            }
            label += "<br/><font point-size=\"8\">" + html(name + " = " + shortValue(value)) + "</font>";
            ++shown;
        }
        std::string fill = "#ffffff", font = "#000000", style = "rounded,filled";
        if (const int s = stepOf[i]; s >= 0) {
            const PlanStep& st = plan.steps[std::size_t(s)];
            if (!st.outputs.empty()) {
                const ValueInfo* v = plan.value(st.outputs[0]);
                label += "<br/><font point-size=\"8\" color=\"#3d6fd1\">" + sizeText(v->size) + " " +
                         (v->keptAsBytes ? std::string("8-bit") : std::string(formatName(plan.settings.format))) +
                         (v->constant ? ", folded to a constant" : "") + "</font>";
            } else {
                label += "<br/><font point-size=\"8\" color=\"#3d6fd1\">writes a file</font>";
            }
            if (auto it = options.gpuMs.find(n.id); it != options.gpuMs.end()) {
                char ms[48];
                const bool unitPass = st.fusedUnit >= 0;  // the unit's one pass is labelled by its last node
                std::snprintf(ms, sizeof ms, unitPass ? "%.3f ms GPU (fused pass)" : "%.3f ms GPU", it->second);
                label += "<br/><font point-size=\"9\"><b>" + std::string(ms) + "</b></font>";
                fill = costColour(maxMs > 0 ? it->second / maxMs : 0);
            }
        } else if (const SkippedNode* sk = skipOf[i]) {
            const bool cached = sk->reason == SkipReason::CacheHit || sk->reason == SkipReason::CoveredByCache;
            fill = cached ? "#dff3df" : "#e6e6e6";
            font = cached ? "#1d6b1d" : "#7a7a7a";
            style = cached ? "rounded,filled" : "rounded,filled,dashed";
            label += std::string("<br/><font point-size=\"8\"><i>") + (cached ? "from the cache: " : "skipped: ") +
                     html(skipReasonName(sk->reason)) + "</i></font>";
        } else {
            fill = "#e6e6e6";
            font = "#7a7a7a";
            style = "rounded,filled,dashed";
            label += "<br/><font point-size=\"8\"><i>not planned</i></font>";
        }
        label += ">";
        out += "  " + quoted(n.id) + " [label=" + label + ", fillcolor=\"" + fill + "\", fontcolor=\"" + font +
               "\", style=\"" + style + "\"" + (n.type->isSink() ? ", shape=note" : "") + "];\n";
    }

    // Links: source → consumer, labelled with the consumer's port (and the source's when it is
    // not its first output); links into nodes that do not run are dashed.
    for (std::size_t i = 0; i < nodes.size(); ++i) {
        const Node& n = nodes[i];
        for (const auto& [port, src] : n.inputs) {
            std::string label = port;
            if (!src.port.empty()) label = src.port + " -> " + port;
            const bool runs = stepOf[i] >= 0;
            out += "  " + quoted(src.node) + " -> " + quoted(n.id) + " [label=" + quoted(label) +
                   (runs ? "" : ", style=dashed, color=\"#aaaaaa\", fontcolor=\"#aaaaaa\"") + "];\n";
        }
    }
    out += "}\n";
    return out;
}

}  // namespace gouache
