// See Report.h.
#include "cli/Report.h"

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "cli/Farm.h"
#include "core/AtomicFile.h"
#include "core/ColorMath.h"
#include "core/ImageFile.h"
#include "serialization/PlanDot.h"

extern char** environ;

namespace gouache::cli {

namespace {

std::string html(const std::string& s) { return htmlEscaped(s, /*keepNewlines=*/true); }

std::string base64(const std::vector<unsigned char>& data) {
    static const char* digits = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    std::string out;
    out.reserve((data.size() + 2) / 3 * 4);
    for (std::size_t i = 0; i < data.size(); i += 3) {
        const unsigned v = unsigned(data[i]) << 16 | (i + 1 < data.size() ? unsigned(data[i + 1]) << 8 : 0u) |
                           (i + 2 < data.size() ? unsigned(data[i + 2]) : 0u);
        out += digits[v >> 18 & 63];
        out += digits[v >> 12 & 63];
        out += i + 1 < data.size() ? digits[v >> 6 & 63] : '=';
        out += i + 2 < data.size() ? digits[v & 63] : '=';
    }
    return out;
}

std::string fmt(const char* format, double x) {
    char buf[64];
    std::snprintf(buf, sizeof buf, format, x);
    return buf;
}

std::string bytesText(std::size_t b) {
    if (b < 1024) return std::to_string(b) + " B";
    if (b < (std::size_t(1) << 20)) return fmt("%.1f KiB", double(b) / 1024.0);
    return fmt("%.2f MiB", double(b) / (1024.0 * 1024.0));
}

std::string sizeText(Size s) { return std::to_string(s.width) + "&times;" + std::to_string(s.height); }

// An 8-bit sRGB channel of a linear value.
unsigned char srgbByte(double v) {
    if (!(v > 0)) return 0;
    if (v >= 1) return 255;
    return static_cast<unsigned char>(std::lround(srgbEncode(v) * 255.0));
}

}  // namespace

namespace {

// The parts of `a` outside `b` (at most four, disjoint).
void subtract(const Rect& a, const Rect& b, std::vector<Rect>& out) {
    const Rect c = a.intersect(b);
    if (c.empty()) {
        out.push_back(a);
        return;
    }
    for (Rect r : {Rect::corners(a.x, a.y, a.x1(), c.y), Rect::corners(a.x, c.y1(), a.x1(), a.y1()),
                   Rect::corners(a.x, c.y, c.x, c.y1()), Rect::corners(c.x1(), c.y, a.x1(), c.y1())})
        if (!r.empty()) out.push_back(r);
}

}  // namespace

void ReportRecorder::afterStep(const Graph& graph, const Plan& plan, const PlanStep& step,
                               const std::vector<gpu::TextureRef>& outputs) {
    if (step.outsideRegion && step.region.empty()) return;  // nothing asked of it: not even cleared
    for (std::size_t o = 0; o < outputs.size() && o < step.outputs.size(); ++o) {
        if (!outputs[o].valid()) continue;
        const ValueInfo* info = plan.value(step.outputs[o]);
        if (!info) continue;
        const Rect region = step.region.empty() ? Rect::of(info->size) : step.region;
        record(graph, step.node, int(o), info->size, outputs[o], region, step.region);
        // Nodes this plan folds onto the value (a tile where a brush has no stroke passes its
        // input through): their pixels there are the value's.
        for (const SkippedNode& skip : plan.skipped)
            if (skip.passesThrough == step.outputs[o] && !skip.region.empty() && whole_)
                record(graph, skip.node, 0, info->size, outputs[o], skip.region, skip.region);
    }
}

// Adds the pixels of `texture` over `region` that no earlier step gave to the thumbnail of
// (node, output); `canvas`: the region a thumbnail made here for the first time covers when
// there is no untiled plan (empty: the whole value).
void ReportRecorder::record(const Graph& graph, int nodeIndex, int output, Size size, gpu::TextureRef texture,
                            Rect region, Rect canvas) {
    const Node& node = graph.nodes()[std::size_t(nodeIndex)];
    // The node's region in the untiled plan: what the thumbnail covers; only what that plan
    // stores in a texture (not a value inside its fused pass there: a tile's plan may end a unit
    // early where it folds the unit's last node).
    if (whole_) {
        const ValueInfo* untiled = whole_->value(ValueKey{nodeIndex, output});
        if (!untiled || untiled->fused || untiled->constant) return;
        canvas = untiled->region;
        for (const auto& s : whole_->steps)
            if (s.node == nodeIndex) canvas = s.region;
    }
    const std::string key = output == 0 ? node.id : node.id + "." + node.type->outputs[std::size_t(output)];
    auto [at, fresh] = partial_.try_emplace(key);
    Partial& p = at->second;
    if (fresh) {
        p.node = node.id;
        p.thumbnail.size = size;
        p.thumbnail.region = (canvas.empty() ? Rect::of(size) : canvas).intersect(Rect::of(size));
        const Rect r = p.thumbnail.region;
        if (r.empty()) return;
        // Box average over blocks of `stride` pixels; the range over every sample of the region.
        p.stride = std::max(1, (std::max(r.w, r.h) + side_ - 1) / side_);
        p.thumbnail.width = std::max(1, r.w / p.stride);
        p.thumbnail.height = std::max(1, r.h / p.stride);
        p.sum.assign(std::size_t(p.thumbnail.width) * std::size_t(p.thumbnail.height) * 4, 0.0);
        p.count.assign(std::size_t(p.thumbnail.width) * std::size_t(p.thumbnail.height), 0);
        for (int c = 0; c < 4; ++c) p.min[c] = HUGE_VAL, p.max[c] = -HUGE_VAL;
    }
    // The pixels of the region that no earlier step gave.
    std::vector<Rect> parts{region.intersect(texture.storage()).intersect(p.thumbnail.region)}, rest;
    for (const Rect& done : p.added) {
        rest.clear();
        for (const Rect& r : parts)
            if (!r.empty()) subtract(r, done, rest);
        parts.swap(rest);
    }
    for (const Rect& r : parts)
        if (!r.empty() && add(p, texture, r)) p.added.push_back(r);
}

// Sums `part` of the texture (in the value's coordinates) into `p`, read back in bands; false
// (failure_ says why) when the readback failed.
bool ReportRecorder::add(Partial& p, gpu::TextureRef texture, Rect part) {
    ValueThumbnail& t = p.thumbnail;
    const Rect& r = t.region;
    const int bandRows = int(std::clamp<std::size_t>((std::size_t(8) << 20) / (std::size_t(part.w) * 16), 1, 256));
    std::vector<float> band(std::size_t(part.w) * 4 * std::size_t(std::min(bandRows, part.h)));
    for (int y0 = part.y; y0 < part.y1(); y0 += bandRows) {
        const int rows = std::min(bandRows, part.y1() - y0);
        if (Status read = backend_.downloadRegion(texture, Rect{part.x, y0, part.w, rows}, 4, band.data(),
                                                  std::size_t(part.w) * 4);
            !read.ok()) {
            if (failure_.empty()) failure_ = p.node + ": " + read.error().message;
            return false;
        }
        for (int y = y0; y < y0 + rows; ++y) {
            const int ty = std::min((y - r.y) / p.stride, t.height - 1);
            const float* row = band.data() + std::size_t(y - y0) * std::size_t(part.w) * 4;
            for (int x = part.x; x < part.x1(); ++x) {
                const int tx = std::min((x - r.x) / p.stride, t.width - 1);
                const float* px = row + std::size_t(x - part.x) * 4;
                const std::size_t ti = std::size_t(ty) * std::size_t(t.width) + std::size_t(tx);
                ++p.count[ti];
                for (int c = 0; c < 4; ++c) {
                    const double v = px[c];
                    if (!std::isfinite(v)) {
                        ++t.nonFinite;
                        continue;
                    }
                    p.sum[ti * 4 + std::size_t(c)] += v;
                    p.total[c] += v;
                    ++p.finite[c];
                    p.min[c] = std::min(p.min[c], v);
                    p.max[c] = std::max(p.max[c], v);
                }
            }
        }
    }
    return true;
}

void ReportRecorder::finish() {
    for (auto& [key, p] : partial_) {
        ValueThumbnail t = p.thumbnail;
        if (t.region.empty()) continue;
        std::size_t summed = 0;
        for (const Rect& r : p.added) summed += r.area();
        t.notComputed = t.region.area() - summed;
        for (int c = 0; c < 4; ++c) {
            t.mean[c] = p.finite[c] ? p.total[c] / double(p.finite[c]) : 0.0;
            t.min[c] = p.finite[c] ? p.min[c] : 0.0;
            t.max[c] = p.finite[c] ? p.max[c] : 0.0;
        }
        // Premultiplied linear → straight sRGB bytes (what a browser shows over the page). Data far
        // outside [0, 1] (depth, positions, motion vectors) is shown opaque, its range stretched
        // from black to white, or it would be one flat colour.
        double lo = std::min({t.min[0], t.min[1], t.min[2]}), hi = std::max({t.max[0], t.max[1], t.max[2]});
        t.stretched = hi > 4.0 || lo < -0.5 || t.max[3] > 1.5 || t.min[3] < -0.5;
        std::vector<unsigned char> rgba(p.count.size() * 4);
        for (std::size_t i = 0; i < p.count.size(); ++i) {
            const double n = std::max<std::uint32_t>(1, p.count[i]);
            const double a = t.stretched ? 1.0 : std::clamp(p.sum[i * 4 + 3] / n, 0.0, 1.0);
            for (int c = 0; c < 3; ++c) {
                const double v = p.sum[i * 4 + std::size_t(c)] / n;
                rgba[i * 4 + std::size_t(c)] =
                    t.stretched ? static_cast<unsigned char>(
                                      std::lround(255.0 * std::clamp(hi > lo ? (v - lo) / (hi - lo) : 0.0, 0.0, 1.0)))
                                : srgbByte(a > 0 ? v / a : v);
            }
            rgba[i * 4 + 3] = static_cast<unsigned char>(std::lround(a * 255.0));
        }
        t.shownFrom = lo;
        t.shownTo = hi;
        std::string why;
        if (!imagefile::encodePngRgba8(t.width, t.height, rgba.data(), t.png, why) && failure_.empty())
            failure_ = p.node + ": PNG thumbnail: " + why;
        values_[key] = std::move(t);
    }
    partial_.clear();
}

std::map<std::string, double> gpuMsPerNode(const std::vector<gpu::PassTiming>& timings) {
    std::map<std::string, double> ms;
    for (const auto& t : timings) ms[t.label.substr(0, t.label.find('/'))] += t.gpuMilliseconds;
    return ms;
}

std::string drawWithGraphviz(const std::string& dot, std::string& why) {
    // A private folder (mkdtemp: mode 0700) under $TMPDIR holds the DOT text and dot's SVG, so no
    // other user can stand a file of their own in for either.
    const char* tmp = std::getenv("TMPDIR");
    std::string folder = std::string(tmp && *tmp ? tmp : "/tmp") + "/gouache-report-XXXXXX";
    if (!mkdtemp(folder.data())) {
        why = "could not make a temporary folder for Graphviz";
        return {};
    }
    const std::string dotPath = folder + "/plan.dot", svgPath = folder + "/plan.svg";
    std::string svg;
    {
        std::ofstream out(dotPath, std::ios::binary);
        out << dot;
        if (!out.flush()) why = "could not write the DOT text for Graphviz";
    }
    if (why.empty()) {
        posix_spawn_file_actions_t actions;
        posix_spawn_file_actions_init(&actions);
        posix_spawn_file_actions_addopen(&actions, 0, "/dev/null", O_RDONLY, 0);
        posix_spawn_file_actions_addopen(&actions, 1, "/dev/null", O_WRONLY, 0);
        posix_spawn_file_actions_addopen(&actions, 2, "/dev/null", O_WRONLY, 0);
        std::string a0 = "dot", a1 = "-Tsvg", a2 = dotPath, a3 = "-o", a4 = svgPath;
        char* argv[] = {a0.data(), a1.data(), a2.data(), a3.data(), a4.data(), nullptr};
        pid_t pid = 0;
        const int spawned = posix_spawnp(&pid, "dot", &actions, nullptr, argv, environ);
        posix_spawn_file_actions_destroy(&actions);
        if (spawned != 0) {
            why = "Graphviz's dot was not found (apt-get install graphviz)";
        } else {
            // Layout time grows with the graph; a report waits a minute for its picture at most.
            int status = 0;
            pid_t done = 0;
            for (int waited = 0; (done = waitpid(pid, &status, WNOHANG)) == 0 && waited < 6000; ++waited) usleep(10000);
            if (done == 0) {
                kill(pid, SIGKILL);
                waitpid(pid, &status, 0);
                why = "Graphviz's dot took longer than a minute";
            } else if (done < 0 || !WIFEXITED(status) || WEXITSTATUS(status) != 0) {
                why = "Graphviz's dot failed";
            } else {
                std::ifstream in(svgPath, std::ios::binary);
                std::stringstream text;
                text << in.rdbuf();
                svg = text.str();
                const std::size_t start = svg.find("<svg"), end = svg.rfind("</svg>");
                svg = start == std::string::npos || end == std::string::npos || end < start
                          ? std::string()
                          : svg.substr(start, end + 6 - start);
                if (svg.empty()) why = "Graphviz's dot wrote no SVG";
            }
        }
    }
    std::remove(dotPath.c_str());
    std::remove(svgPath.c_str());
    rmdir(folder.c_str());
    return svg;
}

std::string shellCommandLine(int argc, const char* const* argv) {
    std::string line;
    for (int i = 0; i < argc; ++i) line += (i ? " " : "") + shellQuote(argv[i] ? argv[i] : "");
    return line;
}

Status writeTextFile(const std::string& path, const std::string& text) {
    const std::string tmp = temporaryPathFor(path);
    std::FILE* f = std::fopen(tmp.c_str(), "wb");
    if (!f) return Error(ErrorKind::Write, path + ": cannot create the file: " + std::strerror(errno));
    const bool ok = std::fwrite(text.data(), 1, text.size(), f) == text.size();
    const int err = errno;
    if (std::fclose(f) != 0 || !ok) {
        discardTemporary(tmp);
        return Error(ErrorKind::Write, path + ": write failed: " + std::strerror(ok ? errno : err));
    }
    return commitTemporary(tmp, path);
}

Status writeReport(const std::string& path, const Graph& graph, const Plan& plan, const ReportRecorder& recorder,
                   const ReportRun& run) {
    const auto& nodes = graph.nodes();
    const std::map<std::string, double> ms = gpuMsPerNode(run.timings);
    double totalMs = 0, maxMs = 0;
    for (const auto& [id, t] : ms) totalMs += t, maxMs = std::max(maxMs, t);
    std::vector<int> stepOf(nodes.size(), -1);
    for (std::size_t s = 0; s < plan.steps.size(); ++s) stepOf[std::size_t(plan.steps[s].node)] = int(s);
    std::vector<const SkippedNode*> skipOf(nodes.size(), nullptr);
    for (const auto& sk : plan.skipped) skipOf[std::size_t(sk.node)] = &sk;
    const std::size_t pixelBytes = bytesPerPixel(plan.settings.format);
    const std::string title = std::filesystem::path(run.graphPath).filename().string();

    DotOptions dotOptions;
    dotOptions.title = title;
    dotOptions.gpuMs = ms;
    std::string why;
    const std::string svg = drawWithGraphviz(planToDot(graph, plan, dotOptions), why);

    std::string page;
    page.reserve(1 << 20);
    page += "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n";
    page += "<meta name=\"generator\" content=\"gouache " GOUACHE_VERSION "\">\n";
    page += "<title>gouache report: " + html(title) + "</title>\n<style>\n";
    page += R"(body{font:14px/1.4 Helvetica,Arial,sans-serif;margin:24px;color:#222;background:#fafafa}
h1{font-size:22px;margin:0 0 4px}h2{font-size:17px;margin:28px 0 8px;border-bottom:1px solid #ddd}
.meta{color:#555;margin:2px 0}pre.cmd{background:#262b33;color:#e8e8e8;padding:8px 10px;border-radius:4px;white-space:pre-wrap;word-break:break-all}
#picture svg{max-width:100%;height:auto;background:#fff;border:1px solid #ddd;border-radius:4px}
.cards{display:flex;flex-wrap:wrap;gap:12px}
.node{background:#fff;border:1px solid #ccc;border-radius:6px;padding:8px;width:220px}
.node h3{font-size:14px;margin:0}.node .type{color:#3d6fd1;font-size:12px}
.node.skipped{background:#eee;color:#777;border-style:dashed}.node.cached{background:#e6f5e6}
.node .status{font-size:12px;margin:4px 0}.node table{font-size:11px;border-collapse:collapse;width:100%}
.node td{padding:0 4px 0 0;vertical-align:top}.node td.k{color:#666;white-space:nowrap}
.thumb{display:block;margin:6px 0;max-width:204px;cursor:zoom-in;image-rendering:pixelated;border:1px solid #ccc;
background:repeating-conic-gradient(#ccc 0% 25%,#fff 0% 50%) 0 0/12px 12px}
.thumb.big{max-width:none;width:640px;cursor:zoom-out;position:relative;z-index:2}
.swatch{display:inline-block;width:40px;height:16px;border:1px solid #999;vertical-align:middle}
table.list{border-collapse:collapse;font-size:13px}table.list td,table.list th{border-bottom:1px solid #e3e3e3;padding:2px 10px 2px 0;text-align:left}
table.list td.n{text-align:right;font-variant-numeric:tabular-nums}
.bar{display:inline-block;height:9px;background:#ff9137;vertical-align:middle}
.warn{color:#a33}
)";
    page += "</style>\n</head>\n<body>\n";

    // Header: what ran, where, how long.
    page += "<h1>" + html(title) + "</h1>\n";
    page += "<p class=\"meta\">graph <code>" + html(run.graphPath) + "</code> &middot; " +
            sizeText(plan.settings.size) + " &middot; " + formatName(plan.settings.format) +
            " working format &middot; frame" + (run.frames.find_first_of("-,") == std::string::npos ? " " : "s ") +
            html(run.frames) + "</p>\n";
    char when[64] = "";
    const std::time_t now = std::time(nullptr);
    std::strftime(when, sizeof when, "%Y-%m-%d %H:%M:%S UTC", std::gmtime(&now));
    page += "<p class=\"meta\">rendered in " + fmt("%.3f", run.seconds) + " s (wall, GPU start-up and I/O included); " +
            fmt("%.3f", totalMs) + " ms of GPU passes in the last frame; peak " + std::to_string(run.peakTextures) +
            " live texture(s), " + bytesText(run.peakBytes) + (run.tiling.empty() ? "" : " per tile") + "</p>\n";
    if (!run.tiling.empty())
        page += "<p class=\"meta\" id=\"tiling\">rendered in " + html(run.tiling) +
                "; the pictures and numbers below are each value's whole region, assembled from the tiles</p>\n";
    page += "<p class=\"meta\">gouache " GOUACHE_VERSION " on " + html(run.gpu) + " &middot; " + when + "</p>\n";
    page += "<pre class=\"cmd\">" + html(run.commandLine) + "</pre>\n";
    if (!recorder.failure().empty())
        page += "<p class=\"warn\">some thumbnails are missing: " + html(recorder.failure()) + "</p>\n";

    page += "<h2>Graph</h2>\n<div id=\"picture\">\n";
    if (!svg.empty()) page += svg + "\n";
    else page += "<p class=\"warn\">no picture: " + html(why) + "; the cards below list every node and link.</p>\n";
    page += "</div>\n";

    // A card per node, in plan order, then the nodes that do not run.
    page += "<h2>Nodes</h2>\n<div class=\"cards\" id=\"nodes\">\n";
    std::vector<int> order;
    for (const auto& st : plan.steps) order.push_back(st.node);
    for (std::size_t i = 0; i < nodes.size(); ++i)
        if (stepOf[i] < 0) order.push_back(int(i));
    std::vector<int> ran;  // nodes that computed a value: the tolerance table
    for (int i : order) {
        const Node& n = nodes[std::size_t(i)];
        const PlanStep* st = stepOf[std::size_t(i)] >= 0 ? &plan.steps[std::size_t(stepOf[std::size_t(i)])] : nullptr;
        const SkippedNode* sk = skipOf[std::size_t(i)];
        const bool cached = sk && (sk->reason == SkipReason::CacheHit || sk->reason == SkipReason::CoveredByCache);
        std::string cls = "node";
        if (!st) cls += cached ? " cached" : " skipped";
        page += "<div class=\"" + cls + "\" id=\"node-" + html(n.id) + "\" data-node=\"" + html(n.id) + "\">\n";
        page += "<h3>" + html(n.id) + "</h3><div class=\"type\">" + html(n.type->name) + " (" + html(n.type->family) +
                ")</div>\n";
        std::string status;
        if (st) {
            if (!n.type->isSink()) ran.push_back(i);
            if (st->fusedUnit >= 0) {
                const FusedUnit& u = plan.fused[std::size_t(st->fusedUnit)];
                const bool last = &plan.steps[std::size_t(u.steps.back())] == st;
                status = "fused unit " + std::to_string(st->fusedUnit + 1) +
                         (last ? ": runs the unit's one pass" : ": computed inside the unit's pass (no texture)");
            } else if (n.type->isSink()) {
                status = "writes a file";
            } else {
                status = "ran";
            }
            if (auto t = ms.find(n.id); t != ms.end()) status += "; " + fmt("%.3f", t->second) + " ms GPU";
            if (auto t = run.tileNotes.find(n.id); t != run.tileNotes.end()) status += "; " + t->second;
        } else if (sk) {
            status = std::string(cached ? "from the cache: " : "skipped: ") + skipReasonName(sk->reason);
        } else {
            status = "not planned";
        }
        page += "<div class=\"status\">" + html(status) + "</div>\n";
        if (st)
            for (std::size_t o = 0; o < st->outputs.size(); ++o) {
                const std::string key = o == 0 ? n.id : n.id + "." + n.type->outputs[o];
                const ValueInfo* v = plan.value(st->outputs[o]);
                if (auto th = recorder.values().find(key); th != recorder.values().end() && !th->second.png.empty()) {
                    const ValueThumbnail& t = th->second;
                    page += "<img class=\"thumb\" alt=\"" + html(key) + "\" width=\"" + std::to_string(t.width) +
                            "\" height=\"" + std::to_string(t.height) + "\" src=\"data:image/png;base64," +
                            base64(t.png) + "\">\n";
                    if (t.stretched)
                        page += "<div class=\"status\">shown stretched: " + fmt("%.4g", t.shownFrom) + " black, " +
                                fmt("%.4g", t.shownTo) + " white, opaque</div>\n";
                    page += "<table>";
                    if (n.type->outputs.size() > 1)
                        page += "<tr><td class=k>port</td><td>" + html(n.type->outputs[o]) + "</td></tr>";
                    page += "<tr><td class=k>size</td><td>" + sizeText(t.size) + " " +
                            formatName(plan.settings.format) + ", " +
                            bytesText(std::size_t(t.size.width) * std::size_t(t.size.height) * pixelBytes) +
                            "</td></tr>";
                    if (t.region.w != t.size.width || t.region.h != t.size.height)
                        page += "<tr><td class=k>region</td><td>" + std::to_string(t.region.w) + "&times;" +
                                std::to_string(t.region.h) + " at " + std::to_string(t.region.x) + "," +
                                std::to_string(t.region.y) + "</td></tr>";
                    static const char* names[4] = {"R", "G", "B", "A"};
                    for (int c = 0; c < 4; ++c)
                        page += std::string("<tr><td class=k>") + names[c] + "</td><td>" + fmt("%.4g", t.min[c]) +
                                " &hellip; " + fmt("%.4g", t.max[c]) + " (mean " + fmt("%.4g", t.mean[c]) +
                                ")</td></tr>";
                    if (t.nonFinite)
                        page += "<tr><td class=k>non-finite</td><td class=warn>" + std::to_string(t.nonFinite) +
                                " sample(s)</td></tr>";
                    if (t.notComputed)
                        page += "<tr><td class=k>not computed</td><td>" + std::to_string(t.notComputed) +
                                " pixel(s) of the untiled region: no tile computed them</td></tr>";
                    page += "</table>\n";
                } else if (v && v->constant) {
                    const auto& c = *v->constant;
                    const double a = std::clamp(c[3], 0.0, 1.0);
                    char colour[32];
                    std::snprintf(colour, sizeof colour, "rgba(%d,%d,%d,%.3f)", srgbByte(a > 0 ? c[0] / a : 0),
                                  srgbByte(a > 0 ? c[1] / a : 0), srgbByte(a > 0 ? c[2] / a : 0), a);
                    page += "<div class=\"status\">folded to the constant <span class=\"swatch\" style=\"background:" +
                            std::string(colour) + "\"></span> (" + fmt("%.4g", c[0]) + ", " + fmt("%.4g", c[1]) + ", " +
                            fmt("%.4g", c[2]) + ", " + fmt("%.4g", c[3]) + ")</div>\n";
                } else if (v) {
                    page += "<div class=\"status\">" + sizeText(v->size) + (v->fused ? ", inside a fused pass" : "") +
                            "</div>\n";
                }
            }
        // Params set on the node and its inputs: the structure without the picture.
        page += "<table>";
        for (const auto& [port, src] : n.inputs)
            page += "<tr><td class=k>&larr; " + html(port) + "</td><td>" + html(src.node) +
                    (src.port.empty() ? "" : "." + html(src.port)) + "</td></tr>";
        for (const auto& [name, value] : n.params) {
            std::string text = paramValueToString(value);
            if (text.size() > 60) text = text.substr(0, 57) + "...";
            page += "<tr><td class=k>" + html(name) + "</td><td>" + html(text) + "</td></tr>";
        }
        page += "</table>\n</div>\n";
    }
    page += "</div>\n";

    // The passes of the last frame, most expensive first.
    page += "<h2>GPU passes</h2>\n";
    if (run.timings.empty()) {
        page += "<p>no pass ran in the last frame (every value folded or from the cache).</p>\n";
    } else {
        std::vector<gpu::PassTiming> passes = run.timings;
        std::stable_sort(passes.begin(), passes.end(),
                         [](const auto& a, const auto& b) { return a.gpuMilliseconds > b.gpuMilliseconds; });
        double maxPass = passes.front().gpuMilliseconds;
        page += "<table class=\"list\" id=\"passes\"><tr><th>pass</th><th>GPU ms</th><th></th></tr>\n";
        for (const auto& p : passes)
            page += "<tr><td>" + html(p.label) + "</td><td class=n>" + fmt("%.3f", p.gpuMilliseconds) +
                    "</td><td><span class=\"bar\" style=\"width:" +
                    fmt("%.0f", maxPass > 0 ? 200.0 * p.gpuMilliseconds / maxPass : 0.0) + "px\"></span></td></tr>\n";
        page += "</table>\n";
    }

    page += "<h2>Skipped</h2>\n";
    if (plan.skipped.empty()) {
        page += "<p>nothing: every node ran.</p>\n";
    } else {
        page += "<table class=\"list\" id=\"skipped\"><tr><th>node</th><th>why</th></tr>\n";
        for (const auto& s : plan.skipped)
            page += "<tr><td>" + html(nodes[std::size_t(s.node)].id) + "</td><td>" + html(skipReasonName(s.reason)) +
                    "</td></tr>\n";
        page += "</table>\n";
    }

    // Tolerances of the nodes that ran, for their params, against their fp64 references.
    page +=
        "<h2>Tolerances</h2>\n<p>the largest difference from each node's fp64 reference that its tests allow "
        "for these params, in the working format (docs/numerics.md).</p>\n";
    page +=
        "<table class=\"list\" id=\"tolerances\"><tr><th>node</th><th>type</th><th>float</th><th>half</th>"
        "<th>depends on</th></tr>\n";
    for (int i : ran) {
        const Node& n = nodes[std::size_t(i)];
        const NodeType::Tolerance t = n.type->tolerance(n.paramSet(plan.settings.frame));
        page += "<tr><td>" + html(n.id) + "</td><td>" + html(n.type->name) + "</td><td class=n>" + fmt("%.3g", t.fp32) +
                "</td><td class=n>" + fmt("%.3g", t.fp16) + "</td><td>" + html(n.type->toleranceNote) + "</td></tr>\n";
    }
    page += "</table>\n";

    // Click a thumbnail to see it larger.
    page += R"(<script>
document.querySelectorAll("img.thumb").forEach(function (img) {
  img.addEventListener("click", function () { img.classList.toggle("big"); });
});
document.body.dataset.nodes = String(document.querySelectorAll("div.node").length);
</script>
)";
    page += "</body>\n</html>\n";
    return writeTextFile(path, page);
}

}  // namespace gouache::cli
