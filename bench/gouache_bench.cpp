// Run time against error, per node family, algorithm/mode and working format: GPU time of the
// node's own passes (GL_TIME_ELAPSED timer queries, median of the timed repetitions after a
// warm-up), wall time of one evaluation of the node alone (its inputs come from the result cache,
// so only its own passes run; the evaluation waits for the GPU), and the error against the fp64 CPU
// reference (max abs, RMS, PSNR over a [0, 1] range). OpenColorIO cases add a row for OCIO's own
// CPU processor on the same image (single thread), the path a CPU compositor would take.
// Writes <out>/nodes.csv and <out>/nodes.md.
//
//   gouache_bench [--sizes 512,2048] [--ref-sizes SMALLEST] [--reps 5] [--out bench/results]
//                 [--filter TEXT] [--skip NODE,...] [--list]
//
// --sizes: square image sizes. Every case runs at the smallest; cases marked `big` (one or a few
// variants per node type) also run at the larger sizes, to keep a full run near 10 minutes on a
// 2-core llvmpipe machine. --ref-sizes: sizes at which the fp64 reference is computed (default: the
// smallest; the reference is the slow part, and the error of these nodes hardly depends on size). --skip: node types
// left out (e.g. `blur`, which bench/blur_bench sweeps on its own). --filter: only cases whose "node variant" contains
// TEXT.
#include <OpenColorIO/OpenColorIO.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <functional>
#include <optional>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "bench/RunStamp.h"
#include "gpu/GlBackend.h"
#include "graph/Evaluator.h"
#include "nodes/brush/Dabs.h"
#include "nodes/color/Ocio.h"
#include "tests/TestNodes.h"

#ifndef GOUACHE_SOURCE_DIR
#define GOUACHE_SOURCE_DIR "."
#endif

using namespace gouache;
namespace OCIO = OCIO_NAMESPACE;

namespace {

const std::string kOcioConfig = std::string(GOUACHE_SOURCE_DIR) + "/tests/data/ocio/config.ocio";

struct Case {
    std::string family;   // "blend"
    std::string name;     // node type under test: "porter_duff"
    std::string variant;  // algorithm, mode or setting; "" when there is one
    bool big = false;     // also run at the sizes above the smallest
    // Builds the graph at size n×n; the node under test must have id "out".
    std::function<void(Graph&, int n)> build;
    // OCIO cases: the processor, for the CPU-processor row.
    std::function<OCIO::ConstProcessorRcPtr()> ocioCpu;
};

void must(const Status& s) {
    if (!s.ok()) {
        std::fprintf(stderr, "gouache_bench: %s\n", s.geterror().c_str());
        std::exit(1);
    }
}

// The polyline through `corners` (x, y, z each), segment s cut into pieces[s] equal parts, as
// render_mix's flat `points` list.
std::vector<double> subdividedPath(const std::vector<std::array<double, 3>>& corners, const std::vector<int>& pieces) {
    std::vector<double> pts;
    for (std::size_t s = 0; s + 1 < corners.size(); ++s)
        for (int k = 0; k < pieces[s]; ++k)
            for (int j = 0; j < 3; ++j)
                pts.push_back(corners[s][j] + (corners[s + 1][j] - corners[s][j]) * k / pieces[s]);
    pts.insert(pts.end(), corners.back().begin(), corners.back().end());
    return pts;
}

// render_mix "out" in world space along `pts` (position from node "P"): the three renderings with
// the example graph's distances, over `background`.
void worldMix(Graph& g, const std::vector<double>& pts, const std::array<std::string, 3>& renderings,
              const std::string& background) {
    must(g.addNode("render_mix", "out"));
    must(g.setParam("out", "space", std::string("world")));
    must(g.setParam("out", "mode", std::string("polyline")));
    must(g.setParam("out", "points", pts));
    const std::vector<double> dr[3] = {{0, 0, 0.7, 1.1}, {0.7, 1.1, 1.6, 2.0}, {1.6, 2.0, 2.8, 3.4}};
    for (int i = 0; i < 3; ++i) {
        must(g.connect({renderings[std::size_t(i)], ""}, "out", "in" + std::to_string(i)));
        must(g.setParam("out", "dist" + std::to_string(i), dr[i]));
    }
    must(g.connect({background, ""}, "out", "background"));
    must(g.connect({"P", ""}, "out", "position"));
}

void pattern(Graph& g, const std::string& id, std::int64_t seed) {
    must(g.addNode("pattern", id));
    must(g.setParam(id, "seed", seed));
}

using Setter = std::function<void(Graph&, int n)>;

// A one-input node on a pattern plate.
Case unary(std::string family, std::string type, std::string variant, bool big, Setter set) {
    return {family, type, variant, big, [type, set](Graph& g, int n) {
                pattern(g, "a", 1);
                must(g.addNode(type, "out"));
                must(g.connect({"a", ""}, "out", "in"));
                if (set) set(g, n);
            }};
}

// fg onto bg, both patterns of the output's size.
Case binary(std::string family, std::string type, std::string variant, bool big, Setter set) {
    return {family, type, variant, big, [type, set](Graph& g, int n) {
                pattern(g, "a", 1);
                pattern(g, "b", 2);
                must(g.addNode(type, "out"));
                must(g.connect({"a", ""}, "out", "fg"));
                must(g.connect({"b", ""}, "out", "bg"));
                if (set) set(g, n);
            }};
}

Setter param(std::string name, ParamValue v) {
    return [name, v](Graph& g, int) { must(g.setParam("out", name, v)); };
}
Setter params(std::vector<std::pair<std::string, ParamValue>> list) {
    return [list](Graph& g, int) {
        for (const auto& [k, v] : list) must(g.setParam("out", k, v));
    };
}

// One stroke of exactly `dabs` dabs of radius n/32, half a radius apart, snaking across an n×n
// plate in rows (later rows overlap earlier ones, as repeated strokes do).
std::string strokesJson(int n, int dabs, const char* extra, brush::StrokeKind kind = brush::StrokeKind::Paint) {
    const double r = n / 32.0, spacing = 0.5, step = spacing * r;
    double left = (dabs - 1) * step + 1e-6 * r;  // placeDabs: first dab on the first point, then every step
    const double x0 = 0.1 * n, x1 = 0.9 * n, rowGap = 0.02 * n;
    std::vector<std::pair<double, double>> pts{{x0, 0.1 * n}};
    for (int row = 0; left > 0; ++row) {
        const double y = 0.1 * n + (row % 40) * rowGap;
        const double xTo = row % 2 ? x0 : x1;
        const double run = std::min(left, x1 - x0);
        pts.push_back({pts.back().first + (xTo > pts.back().first ? run : -run), y});
        left -= run;
        if (left <= 0) break;
        const double drop = std::min(left, rowGap);
        pts.push_back({pts.back().first, y + drop});
        left -= drop;
    }
    std::ostringstream s;
    s.precision(17);
    s << "[{\"points\": [";
    for (std::size_t i = 0; i < pts.size(); ++i)
        s << (i ? ", " : "") << "[" << pts[i].first << ", " << pts[i].second << "]";
    s << "], \"radius\": " << r << ", \"spacing\": " << spacing << ", \"hardness\": 0.4, \"pressure\": \"none\""
      << extra << "}]";
    // The variant names the dab count: hold the geometry to it.
    auto strokes = brush::parseStrokes(s.str(), kind);
    if (!strokes.ok() || int(brush::placeDabs(*strokes).size()) != dabs) {
        std::fprintf(stderr, "gouache_bench: the %d-dab stroke places %d dabs\n", dabs,
                     strokes.ok() ? int(brush::placeDabs(*strokes).size()) : -1);
        std::exit(1);
    }
    return s.str();
}

OCIO::ConstProcessorRcPtr ocioColorspace(const char* src, const char* dst) {
    auto cfg = OCIO::Config::CreateFromFile(kOcioConfig.c_str());
    return cfg->getProcessor(src, dst);
}

std::vector<Case> cases() {
    std::vector<Case> c;
    // generator + noise: fp32 vs fp16 comes from the format loop; octave count and modes here.
    c.push_back({"generator", "constant", "", true, [](Graph& g, int) {
                     must(g.addNode("constant", "out"));
                     must(g.setParam("out", "color", std::vector<double>{0.3, 0.6, 0.9, 0.5}));
                 }});
    for (int oct : {1, 4, 8})
        c.push_back({"noise", "noise", "fbm " + std::to_string(oct) + " oct", true, [oct](Graph& g, int) {
                         must(g.addNode("noise", "out"));
                         must(g.setParam("out", "octaves", std::int64_t(oct)));
                     }});
    // The classic basis (Perlin's 1985 noise, PerlinNoise3D's): its gradients come from a table.
    c.push_back({"noise", "noise", "classic fbm 4 oct", false, [](Graph& g, int) {
                     must(g.addNode("noise", "out"));
                     must(g.setParam("out", "basis", std::string("classic")));
                     must(g.setParam("out", "octaves", std::int64_t(4)));
                 }});
    for (const char* mode : {"turbulence", "seed_remap"})
        c.push_back({"noise", "noise", std::string(mode) + " 4 oct", false, [mode](Graph& g, int) {
                         must(g.addNode("noise", "out"));
                         must(g.setParam("out", "mode", std::string(mode)));
                         must(g.setParam("out", "octaves", std::int64_t(4)));
                     }});

    // filter: the Gaussian's algorithms (bench/blur_bench sweeps them in depth; --skip blur).
    for (double sigma : {2.0, 8.0})
        for (const char* alg : {"exact", "linear"}) {
            char v[64];
            std::snprintf(v, sizeof v, "%s s=%g", alg, sigma);
            c.push_back(unary("filter", "blur", v, true, params({{"sigma", sigma}, {"algorithm", std::string(alg)}})));
        }
    for (int r : {2, 16})
        c.push_back(unary("filter", "box_blur", "r=" + std::to_string(r), r == 16, param("radius", std::int64_t(r))));
    for (int it : {1, 8}) {
        c.push_back(
            unary("filter", "smooth", std::to_string(it) + " iter", it == 8, param("iterations", std::int64_t(it))));
        c.push_back(
            unary("filter", "sharpen", std::to_string(it) + " iter", it == 1, param("iterations", std::int64_t(it))));
    }
    c.push_back(unary("filter", "unsharp_mask", "r=2", true, params({{"radius", 2.0}, {"amount", 1.5}})));
    c.push_back(unary("filter", "convolve", "3x3 2-D", false, param("kernel", std::string("0 -1 0  -1 5 -1  0 -1 0"))));
    {
        // 7x7: the binomial outer product is rank 1 (2 separable passes); adding a centre spike is not.
        const int b[7] = {1, 6, 15, 20, 15, 6, 1};
        std::string sep, full;
        for (int j = 0; j < 7; ++j)
            for (int i = 0; i < 7; ++i) {
                sep += std::to_string(b[j] * b[i]) + " ";
                full += std::to_string(b[j] * b[i] + (i == 3 && j == 3 ? 1000 : 0)) + " ";
            }
        c.push_back(
            unary("filter", "convolve", "7x7 separable", false, params({{"kernel", sep}, {"normalize", true}})));
        c.push_back(unary("filter", "convolve", "7x7 2-D", true, params({{"kernel", full}, {"normalize", true}})));
        c.push_back(unary("filter", "convolve", "7x7 separable, linear sampling", false,
                          params({{"kernel", sep}, {"normalize", true}, {"sampling", std::string("linear")}})));
        // Jargstorff's kernel from a texture: a 7x7 kernel image (always one 2-D pass).
        c.push_back({"filter", "convolve", "7x7 kernel image", false, [](Graph& g, int) {
                         pattern(g, "src", 1);
                         must(g.addNode("pattern", "k"));
                         must(g.setParam("k", "width", std::int64_t(7)));
                         must(g.setParam("k", "height", std::int64_t(7)));
                         must(g.addNode("convolve", "out"));
                         must(g.connect({"src", ""}, "out", "in"));
                         must(g.connect({"k", ""}, "out", "kernel"));
                         must(g.setParam("out", "normalize", true));
                     }});
    }
    c.push_back(unary("filter", "edge_detect", "gradient", false, param("mode", std::string("gradient"))));
    c.push_back(unary("filter", "edge_detect", "sobel", true, param("mode", std::string("sobel"))));
    // morphology: the separable square against the disc's one 2-D pass, and the two medians.
    for (int r : {2, 8})
        for (const char* shape : {"box", "disc"}) {
            const std::string s = shape;
            c.push_back(unary("filter", "dilate", s + " r=" + std::to_string(r), r == 2,
                              params({{"radius", std::int64_t(r)}, {"shape", s}})));
        }
    c.push_back(unary("filter", "erode", "box r=2", false, param("radius", std::int64_t(2))));
    for (const char* size : {"3x3", "5x5"})
        c.push_back(unary("filter", "median", size, std::string(size) == "5x5", param("size", std::string(size))));
    // The render's AOVs: motion blur along a pattern read as vectors (0 … 8 px), and depth of
    // field from a pattern read as depth (0 … 1 around a focal plane at 0.5, so the radii span
    // 0 … max_radius): cost per sample, and per window (2r + 1)².
    for (int samples : {8, 32})
        c.push_back({"filter", "vector_blur", std::to_string(samples) + " samples, 8 px", samples == 8,
                     [samples](Graph& g, int) {
                         pattern(g, "src", 1);
                         pattern(g, "m", 2);
                         must(g.addNode("vector_blur", "out"));
                         must(g.connect({"src", ""}, "out", "in"));
                         must(g.connect({"m", ""}, "out", "motion"));
                         must(g.setParam("out", "samples", std::int64_t(samples)));
                         must(g.setParam("out", "scale", 8.0));
                         must(g.setParam("out", "shutter", 1.0));
                     }});
    for (const auto& [radius, bokeh] :
         std::vector<std::pair<int, std::string>>{{4, "disc"}, {8, "disc"}, {8, "polygon"}})
        c.push_back({"filter", "z_defocus", bokeh + " r=" + std::to_string(radius), radius == 8 && bokeh == "disc",
                     [radius, bokeh](Graph& g, int) {
                         pattern(g, "src", 1);
                         pattern(g, "z", 3);
                         must(g.addNode("z_defocus", "out"));
                         must(g.connect({"src", ""}, "out", "in"));
                         must(g.connect({"z", ""}, "out", "depth"));
                         must(g.setParam("out", "focal_distance", 0.5));
                         must(g.setParam("out", "size", double(radius)));
                         must(g.setParam("out", "max_radius", std::int64_t(radius)));
                         must(g.setParam("out", "bokeh", bokeh));
                     }});

    // blend
    c.push_back(binary("blend", "over", "", true, nullptr));
    c.push_back({"blend", "over", "opacity+mask", false, [](Graph& g, int) {
                     pattern(g, "a", 1);
                     pattern(g, "b", 2);
                     pattern(g, "m", 3);
                     must(g.addNode("over", "out"));
                     must(g.connect({"a", ""}, "out", "fg"));
                     must(g.connect({"b", ""}, "out", "bg"));
                     must(g.connect({"m", ""}, "out", "mask"));
                     must(g.setParam("out", "opacity", 0.5));
                 }});
    for (const char* op : {"clear", "src", "dst", "src_over", "dst_over", "src_in", "dst_in", "src_out", "dst_out",
                           "src_atop", "dst_atop", "xor", "plus"})
        c.push_back(binary("blend", "porter_duff", op, std::string(op) == "xor", param("operator", std::string(op))));
    for (const char* m :
         {"normal", "multiply", "screen", "overlay", "darken", "lighten", "color_dodge", "color_burn", "hard_light",
          "soft_light", "difference", "exclusion", "hue", "saturation", "color", "luminosity"}) {
        std::string s = m;
        c.push_back(binary("blend", "blend", m, s == "multiply" || s == "soft_light" || s == "hue", param("mode", s)));
    }
    for (const char* e : {"add", "subtract", "min", "max"})
        c.push_back(binary("blend", "blend_equation", e, std::string(e) == "add", param("equation", std::string(e))));

    // colour: the analytic curves, and OpenColorIO's GPU path against its CPU processor.
    c.push_back(unary("color", "gamma", "2.2", true, nullptr));
    c.push_back(unary("color", "degamma", "2.2", false, nullptr));
    c.push_back(unary("color", "srgb", "to-linear", false, param("direction", std::string("to-linear"))));
    c.push_back(unary("color", "srgb", "to-srgb", true, param("direction", std::string("to-srgb"))));
    c.push_back(
        unary("color", "grade", "lift/gain", false,
              params({{"lift", std::vector<double>{0.05, 0.0, 0.02}}, {"gain", std::vector<double>{1.2, 0.9, 1.1}}})));
    c.push_back(unary("color", "grade", "lift/gain/gamma", true,
                      params({{"lift", std::vector<double>{0.05, 0.0, 0.02}},
                              {"gain", std::vector<double>{1.2, 0.9, 1.1}},
                              {"gamma", std::vector<double>{1.3, 1.3, 1.3}}})));
    struct OcioSpace {
        const char* dst;
        const char* what;
    };
    for (OcioSpace o :
         {OcioSpace{"ACEScg", "matrix"}, OcioSpace{"log", "1-D LUT"}, OcioSpace{"film-sRGB", "3-D LUT"}}) {
        Case k = unary("color", "ocio", std::string("linear->") + o.dst + " (" + o.what + ")", true,
                       params({{"config", kOcioConfig}, {"src", std::string("linear")}, {"dst", std::string(o.dst)}}));
        k.ocioCpu = [o] { return ocioColorspace("linear", o.dst); };
        c.push_back(k);
    }

    // transform: every filter on the same downscaling rotation; perspective through cornerpin.
    for (const char* f : {"nearest", "bilinear", "bicubic", "mipmap", "anisotropic"}) {
        std::string s = f;
        c.push_back(unary("transform", "transform", f, s != "nearest",
                          params({{"rotate", 20.0}, {"scale", std::vector<double>{0.45, 0.45}}, {"filter", s}})));
    }
    for (const char* f : {"bilinear", "anisotropic"}) {
        std::string s = f;
        c.push_back(unary("transform", "cornerpin", f, s == "bilinear",
                          params({{"top_left", std::vector<double>{0.1, 0.2}},
                                  {"top_right", std::vector<double>{0.9, 0.05}},
                                  {"bottom_right", std::vector<double>{0.7, 0.95}},
                                  {"bottom_left", std::vector<double>{0.2, 0.8}},
                                  {"filter", s}})));
    }

    // watercolor
    for (int d : {4, 16})
        c.push_back(
            {"watercolor", "watercolor", "3 layers, " + std::to_string(d) + " smoothings", d == 4, [d](Graph& g, int) {
                 pattern(g, "a", 1);
                 pattern(g, "b", 2);
                 must(g.addNode("watercolor", "out"));
                 must(g.connect({"a", ""}, "out", "shading"));
                 must(g.connect({"b", ""}, "out", "noise"));
                 must(g.setParam("out", "unlit_distortions", std::int64_t(d)));
             }});
    for (int layers : {1, 4})
        c.push_back({"watercolor", "glaze", std::to_string(layers) + (layers == 1 ? " layer" : " layers"), layers == 4,
                     [layers](Graph& g, int) {
                         must(g.addNode("glaze", "out"));
                         for (int i = 0; i < layers; ++i) {
                             std::string id = "t" + std::to_string(i);
                             pattern(g, id, 10 + i);
                             must(g.connect({id, ""}, "out", "thickness" + std::to_string(i)));
                         }
                         if (layers > 1) {
                             pattern(g, "paper", 3);
                             must(g.connect({"paper", ""}, "out", "paper"));
                         }
                     }});

    // render_mix: Boyer & Sobczyk report that the number of key points does not change the cost.
    for (int points : {4, 64}) {
        c.push_back({"render_mix", "render_mix", std::to_string(points) + " points", true, [points](Graph& g, int) {
                         for (int i = 0; i < 4; ++i) pattern(g, "r" + std::to_string(i), i + 1);
                         must(g.addNode("render_mix", "out"));
                         std::vector<double> pts;
                         for (int k = 0; k < points; ++k) {  // a polyline along a sine, in normalised space
                             double x = double(k) / (points - 1);
                             pts.insert(pts.end(), {x, 0.5 + 0.3 * std::sin(6.2831853 * x), 0.0});
                         }
                         must(g.setParam("out", "space", std::string("normalized")));
                         must(g.setParam("out", "mode", std::string("polyline")));
                         must(g.setParam("out", "points", pts));
                         for (int i = 0; i < 4; ++i) {
                             std::string in = "in" + std::to_string(i), d = "dist" + std::to_string(i);
                             must(g.connect({"r" + std::to_string(i), ""}, "out", in));
                             must(g.setParam(
                                 "out", d, std::vector<double>{0.1 * i, 0.1 * i + 0.05, 0.1 * i + 0.1, 0.1 * i + 0.2}));
                         }
                     }});
    }

    // render_mix in world space: a P AOV of a ground plane and spheres (benchPositions), a path on
    // the ground as 4 key points or the same path cut into 64 (the same geometry: the same image);
    // "3-D": the path's corners at heights 0.2 to 1 (not in a plane: a 3-D grid).
    for (bool flat : {true, false})
        for (int points : {4, 64}) {
            c.push_back(
                {"render_mix", "render_mix",
                 std::string(flat ? "world, " : "world 3-D, ") + std::to_string(points) + " points", true,
                 [points, flat](Graph& g, int) {
                     for (int i = 0; i < 3; ++i) pattern(g, "r" + std::to_string(i), i + 1);
                     pattern(g, "bg", 9);
                     must(g.addNode("bench_positions", "P"));
                     const double y[4] = {flat ? 0.0 : 0.2, flat ? 0.0 : 0.8, flat ? 0.0 : 0.3, flat ? 0.0 : 1.0};
                     const int per = points == 4 ? 1 : 21;  // 3 · 21 + 1 = 64
                     worldMix(
                         g,
                         subdividedPath({{-3.4, y[0], 3.2}, {-0.1, y[1], 1.6}, {1.9, y[2], -0.2}, {4.5, y[3], -1.8}},
                                        {per, per, per}),
                         {"r0", "r1", "r2"}, "bg");
                 }});
        }

    // The example graph's mix (graphs/render-mix.json) on its scene (256 x 160 whatever the size):
    // its 7 key points, or the same path cut into 64 (each segment into pieces by length).
    for (int points : {7, 64}) {
        c.push_back({"render_mix", "render_mix", "world scene, " + std::to_string(points) + " points", false,
                     [points](Graph& g, int) {
                         const std::string scene = std::string(GOUACHE_SOURCE_DIR) + "/graphs/assets/scene.exr";
                         auto read = [&](const std::string& id, const std::string& channels) {
                             must(g.addNode("read", id));
                             must(g.setParam(id, "path", scene));
                             must(g.setParam(id, "channels", channels));
                         };
                         read("beauty", "beauty.R,beauty.G,beauty.B,beauty.A");
                         read("diffuse", "diffuse.R,diffuse.G,diffuse.B");
                         read("N", "N.X,N.Y,N.Z");
                         read("P", "P.X,P.Y,P.Z");
                         const std::vector<int> pieces =
                             points == 7 ? std::vector<int>(6, 1)
                                         : std::vector<int>{13, 9, 10, 11, 8, 12};  // 63 in all, about one per 0.17
                         worldMix(g,
                                  subdividedPath({{-3.4, 0, 3.2},
                                                  {-1.6, 0, 1.9},
                                                  {-0.1, 0, 1.6},
                                                  {1.6, 0, 1.6},
                                                  {1.9, 0, -0.2},
                                                  {2.6, 0, -1.4},
                                                  {4.5, 0, -1.8}},
                                                 pieces),
                                  {"beauty", "diffuse", "N"}, "diffuse");
                     }});
    }

    // paint: cost per dab (radius n/32).
    for (int dabs : {10, 100, 1000})
        c.push_back(unary("paint", "brush", std::to_string(dabs) + " dabs", true, [dabs](Graph& g, int n) {
            must(g.setParam("out", "strokes",
                            JsonText{strokesJson(n, dabs, ", \"color\": [0.9, 0.3, 0.1, 1], \"opacity\": 0.6")}));
        }));
    c.push_back(
        {"paint", "brush", "100 dabs, 32x32 image tip", false, [](Graph& g, int n) {
             pattern(g, "src", 1);
             must(g.addNode("pattern", "tip"));
             must(g.setParam("tip", "width", std::int64_t(32)));
             must(g.setParam("tip", "height", std::int64_t(32)));
             must(g.addNode("brush", "out"));
             must(g.connect({"src", ""}, "out", "in"));
             must(g.connect({"tip", ""}, "out", "tip"));
             must(g.setParam("out", "strokes",
                             JsonText{strokesJson(n, 100, ", \"color\": [0.9, 0.3, 0.1, 1], \"opacity\": 0.6")}));
         }});
    c.push_back(unary("paint", "clone_brush", "100 dabs", true, [](Graph& g, int n) {
        must(g.setParam("out", "strokes", JsonText{strokesJson(n, 100, "", brush::StrokeKind::Clone)}));
        must(g.setParam("out", "offset", std::vector<double>{n / 16.0, n / 24.0}));
    }));
    c.push_back(unary("paint", "liquefy", "100 dabs", true, [](Graph& g, int n) {
        must(g.setParam("out", "strokes",
                        JsonText{strokesJson(n, 100, ", \"strength\": 0.5", brush::StrokeKind::Liquefy)}));
    }));
    for (const char* f : {"box", "catmull-rom", "lanczos3"}) {
        const std::string filter = f;
        c.push_back(unary("transform", "resize", filter + " 3x down", filter == "lanczos3", [filter](Graph& g, int n) {
            must(g.setParam("out", "width", std::int64_t(n / 3)));
            must(g.setParam("out", "height", std::int64_t(n / 3)));
            must(g.setParam("out", "filter", filter));
        }));
    }
    c.push_back(unary("transform", "resize", "lanczos3 1.5x up", false, [](Graph& g, int n) {
        must(g.setParam("out", "width", std::int64_t(n * 3 / 2)));
        must(g.setParam("out", "height", std::int64_t(n * 3 / 2)));
    }));
    c.push_back(unary("transform", "crop", "centre half", false, [](Graph& g, int n) {
        must(g.setParam("out", "x", std::int64_t(n / 4)));
        must(g.setParam("out", "y", std::int64_t(n / 4)));
        must(g.setParam("out", "width", std::int64_t(n / 2)));
        must(g.setParam("out", "height", std::int64_t(n / 2)));
    }));
    // channel: shuffle across two inputs, and the dissolve under a mask (premultiply,
    // unpremultiply and clamp come from the rows below; switch is a fold, never a pass).
    c.push_back({"channel", "shuffle", "b.g a.a 1 a.r", false, [](Graph& g, int) {
                     pattern(g, "a", 1);
                     pattern(g, "b", 2);
                     must(g.addNode("shuffle", "out"));
                     must(g.connect({"a", ""}, "out", "a"));
                     must(g.connect({"b", ""}, "out", "b"));
                     for (const auto& [k, v] : std::vector<std::pair<std::string, std::string>>{
                              {"red", "b.g"}, {"green", "a.a"}, {"blue", "1"}, {"alpha", "a.r"}})
                         must(g.setParam("out", k, v));
                 }});
    c.push_back({"channel", "mix", "0.5 + mask", false, [](Graph& g, int) {
                     pattern(g, "a", 1);
                     pattern(g, "b", 2);
                     pattern(g, "m", 3);
                     must(g.addNode("mix", "out"));
                     must(g.connect({"a", ""}, "out", "a"));
                     must(g.connect({"b", ""}, "out", "b"));
                     must(g.connect({"m", ""}, "out", "mask"));
                 }});
    // expression: the per-pixel language, compiled to GLSL; a few arithmetic operations and one
    // transcendental over two inputs (the params its type states for the tests).
    c.push_back({"expression", "expression", "exercise (2 inputs, sin, clamp)", false, [](Graph& g, int) {
                     pattern(g, "a", 1);
                     pattern(g, "b", 2);
                     must(g.addNode("expression", "out"));
                     must(g.connect({"a", ""}, "out", "in0"));
                     must(g.connect({"b", ""}, "out", "in1"));
                     must(g.connect({"a", ""}, "out", "in2"));
                     must(g.connect({"b", ""}, "out", "in3"));
                     for (const auto& [k, v] : test::testNodes().find("expression")->exercise.params)
                         must(g.setParam("out", k, v));
                 }});
    // Every other built-in type with one image input `in`, with the params it states for the
    // registry-wide tests (NodeType::Exercise; its defaults where it states none), so that a new
    // node has a row without an entry above (give it one there for variants that matter).
    std::vector<std::string> covered;
    for (const Case& k : c) covered.push_back(k.name);
    for (const NodeType* t : test::testNodes().all()) {
        const bool one = t->inputs.size() == 1 && t->inputs[0].name == "in";
        if (t->family == "test" || t->isSink() || !one ||
            std::find(covered.begin(), covered.end(), t->name) != covered.end())
            continue;
        const auto& stated = t->exercise.params;
        c.push_back(unary(t->family, t->name, stated.empty() ? "defaults" : "exercise", false,
                          stated.empty() ? Setter{} : params(stated)));
    }
    return c;
}

// World positions for the world-space render_mix case: a camera at (0, 1.8, 7) looking at
// (0, 0.6, 0) (as tools/SceneGen) over the ground plane y = 0 with three spheres; the sky is the
// ray's point 1000 away.
ImageF benchPositions(Size s) {
    ImageF img(s.width, s.height);
    const double eye[3] = {0, 1.8, 7},
                 spheres[3][4] = {{-1.5, 0.6, 0.5, 0.6}, {0.8, 0.9, -0.8, 0.9}, {2.4, 0.5, 1.2, 0.5}};
    double f[3] = {0 - eye[0], 0.6 - eye[1], 0 - eye[2]};
    const double fl = std::sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2]);
    for (double& v : f) v /= fl;
    double r[3] = {-f[2], 0, f[0]};  // forward × up
    const double rl = std::sqrt(r[0] * r[0] + r[2] * r[2]);
    r[0] /= rl, r[2] /= rl;
    const double u[3] = {r[1] * f[2] - r[2] * f[1], r[2] * f[0] - r[0] * f[2], r[0] * f[1] - r[1] * f[0]};
    const double th = std::tan(0.5 * 50.0 * 3.14159265358979 / 180.0), aspect = double(s.width) / s.height;
    for (int y = 0; y < s.height; ++y)
        for (int x = 0; x < s.width; ++x) {
            const double sx = (2.0 * (x + 0.5) / s.width - 1.0) * th * aspect,
                         sy = (1.0 - 2.0 * (y + 0.5) / s.height) * th;
            double d[3];
            for (int k = 0; k < 3; ++k) d[k] = f[k] + sx * r[k] + sy * u[k];
            const double dl = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
            for (double& v : d) v /= dl;
            double t = 1000.0;
            if (d[1] < 0) t = std::min(t, -eye[1] / d[1]);
            for (const auto& sp : spheres) {
                const double oc[3] = {eye[0] - sp[0], eye[1] - sp[1], eye[2] - sp[2]};
                const double b = oc[0] * d[0] + oc[1] * d[1] + oc[2] * d[2];
                const double c = oc[0] * oc[0] + oc[1] * oc[1] + oc[2] * oc[2] - sp[3] * sp[3];
                if (b * b - c > 0 && -b - std::sqrt(b * b - c) > 0) t = std::min(t, -b - std::sqrt(b * b - c));
            }
            float* p = img.at(x, y);
            for (int k = 0; k < 3; ++k) p[k] = float(eye[k] + t * d[k]);
            p[3] = 1.0f;
        }
    return img;
}

// The tests' nodes plus bench_positions.
const NodeRegistry& benchNodes() {
    static const NodeRegistry r = [] {
        NodeRegistry reg;
        for (const NodeType* t : test::testNodes().all()) reg.add(*t);
        reg.add(test::imageSourceType("bench_positions", "P of a ground plane and spheres (bench only)",
                                      [](Size size, const ParamSet&) { return benchPositions(size); }));
        return reg;
    }();
    return r;
}

double median(std::vector<double> v) {
    if (v.empty()) return NAN;
    std::sort(v.begin(), v.end());
    return v.size() % 2 ? v[v.size() / 2] : 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]);
}

struct Error3 {
    double maxAbs = NAN, rms = NAN, psnr = NAN;
    double maxRel = NAN;  // max |got − ref| / max(1, |ref|): what a node's tolerance bounds
};

template <class VA, class VB>
Error3 compare(const VA& got, const VB& ref) {
    double maxAbs = 0, maxRel = 0, sum = 0;
    for (std::size_t i = 0; i < got.size(); ++i) {
        double d = std::abs(double(got[i]) - ref[i]);
        if (!(d == d)) d = INFINITY;  // NaN counts as the worst error
        maxAbs = std::max(maxAbs, d);
        maxRel = std::max(maxRel, d / std::max(1.0, std::abs(double(ref[i]))));
        sum += d * d;
    }
    Error3 e;
    e.maxAbs = maxAbs;
    e.maxRel = maxRel;
    e.rms = std::sqrt(sum / double(got.size()));
    e.psnr = e.rms > 0 ? 20 * std::log10(1.0 / e.rms) : INFINITY;
    return e;
}

struct Row {
    std::string family, name, variant, format;
    int size;
    double gpuMs, wallMs;
    Error3 err;
    double tolerance = NAN;  // the node's stated bound for these params and this format
};

// OCIO's CPU processor on the pattern image in float, one thread, with the ocio node's pixel rule
// (un-premultiply where alpha > 0, transform RGB, re-premultiply): the CPU path a compositor takes.
Row ocioCpuRow(const Case& c, int size, int reps, const ImageD* ref) {
    auto proc = c.ocioCpu();
    auto cpu = proc->getOptimizedCPUProcessor(OCIO::BIT_DEPTH_F32, OCIO::BIT_DEPTH_F32, color::ocioOptimization());
    const ImageF src = test::patternImage({size, size}, 1);
    ImageF img;
    std::vector<double> times;
    for (int r = 0; r <= reps; ++r) {  // r = 0 warms up
        img = src;
        auto t0 = std::chrono::steady_clock::now();
        const std::size_t n = std::size_t(size) * size;
        for (std::size_t i = 0; i < n; ++i) {
            float* p = &img.pixels[i * 4];
            if (p[3] > 0)
                for (int k = 0; k < 3; ++k) p[k] /= p[3];
        }
        OCIO::PackedImageDesc desc(img.pixels.data(), size, size, 4);
        cpu->apply(desc);
        for (std::size_t i = 0; i < n; ++i) {
            float* p = &img.pixels[i * 4];
            if (src.pixels[i * 4 + 3] > 0) {
                for (int k = 0; k < 3; ++k) p[k] *= p[3];
            } else {
                for (int k = 0; k < 3; ++k) p[k] = src.pixels[i * 4 + k];  // alpha <= 0 passes unchanged
            }
        }
        double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
        if (r > 0) times.push_back(ms);
    }
    Row row{c.family, c.name, c.variant + " [OCIO CPU]", "cpu-f32", size, NAN, median(times), {}};
    if (ref) row.err = compare(img.pixels, ref->pixels);
    return row;
}

std::string num(double v, const char* fmt = "%.6g") {
    if (std::isnan(v)) return "";
    if (std::isinf(v)) return "inf";
    char b[64];
    std::snprintf(b, sizeof b, fmt, v);
    return b;
}

std::vector<int> parseInts(const std::string& s) {
    std::vector<int> v;
    for (std::size_t p = 0; p < s.size();) {
        std::size_t q = s.find(',', p);
        v.push_back(std::stoi(s.substr(p, q - p)));
        p = q == std::string::npos ? s.size() : q + 1;
    }
    return v;
}

std::vector<std::string> parseList(const std::string& s) {
    std::vector<std::string> v;
    std::stringstream ss(s);
    for (std::string item; std::getline(ss, item, ',');)
        if (!item.empty()) v.push_back(item);
    return v;
}

}  // namespace

int main(int argc, char** argv) {
    std::vector<int> sizes{512, 2048}, refSizes;  // refSizes default: the smallest size
    int reps = 5;
    bool list = false;
    std::string outDir = "bench/results", filter;
    std::vector<std::string> skip;
    for (int i = 1; i < argc; ++i) {
        std::string a = argv[i];
        auto next = [&]() -> std::string { return i + 1 < argc ? argv[++i] : ""; };
        if (a == "--sizes") sizes = parseInts(next());
        else if (a == "--ref-sizes") refSizes = parseInts(next());
        else if (a == "--reps") reps = std::max(1, std::stoi(next()));
        else if (a == "--out") outDir = next();
        else if (a == "--filter") filter = next();
        else if (a == "--skip") skip = parseList(next());
        else if (a == "--list") list = true;
        else {
            std::fprintf(stderr,
                         "usage: gouache_bench [--sizes 512,2048] [--ref-sizes 512] [--reps 5] [--out DIR] "
                         "[--filter TEXT] [--skip NODE,...] [--list]\n");
            return 2;
        }
    }
    if (sizes.empty()) return 2;
    std::sort(sizes.begin(), sizes.end());
    if (refSizes.empty()) refSizes = {sizes.front()};

    std::vector<Case> all;
    for (Case& c : cases()) {
        if (std::find(skip.begin(), skip.end(), c.name) != skip.end()) continue;
        if (!filter.empty() && (c.name + " " + c.variant).find(filter) == std::string::npos) continue;
        all.push_back(std::move(c));
    }
    if (list) {
        for (const Case& c : all)
            std::printf("%-10s %-14s %-28s%s\n", c.family.c_str(), c.name.c_str(), c.variant.c_str(),
                        c.big ? " big" : "");
        return 0;
    }

    auto backend = gpu::GlBackend::create();
    if (!backend.ok()) {
        std::fprintf(stderr, "gouache_bench: %s\n", backend.geterror().c_str());
        return 5;
    }
    std::string device = (*backend)->describe();
    std::printf("device: %s\n", device.c_str());
    const auto start = std::chrono::steady_clock::now();

    std::vector<Row> rows;
    for (const Case& c : all) {
        for (int size : sizes) {
            if (size != sizes.front() && !c.big) continue;
            const bool withRef = std::find(refSizes.begin(), refSizes.end(), size) != refSizes.end();
            std::optional<ImageD> ref;  // the same for both formats
            for (auto fmt : {gpu::Format::RGBA32F, gpu::Format::RGBA16F}) {
                Graph g(benchNodes());
                g.settings().size = {size, size};
                g.settings().format = fmt;
                c.build(g, size);
                g.addOutput({"out", ""});
                // Inputs stay in the result cache, so a timed evaluation runs the node's passes only.
                const Node* out = g.findNode("out");
                const bool hasInputs = !out->inputs.empty();
                Evaluator ev(**backend, EvaluatorOptions{hasInputs ? std::size_t(4) << 30 : 0, true});
                must(ev.evaluate(g, {{"out", ""}}));  // warm-up: compiles programs, makes the inputs
                std::vector<double> gpu, wall;
                for (int r = 0; r < reps; ++r) {
                    if (hasInputs) {
                        // Drop the node's own result: evaluating one input hands `out` to the cache
                        // (from which it is removed) while that input is a cache hit with no passes.
                        const Plan& p = *ev.lastPlan();
                        const std::uint64_t h = p.value(p.outputs[0])->hash;
                        must(ev.evaluate(g, {out->inputs.front().second}));
                        if (auto t = ev.cache().take(h)) ev.backend().releaseTexture(*t);
                    }
                    auto t0 = std::chrono::steady_clock::now();
                    must(ev.evaluate(g, {{"out", ""}}));  // waits for the timer queries, so the GPU is done
                    wall.push_back(
                        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
                    double ms = 0;
                    for (const auto& t : ev.lastStats().timings)
                        if (t.label == "out" || t.label.rfind("out/", 0) == 0) ms += t.gpuMilliseconds;
                    gpu.push_back(ms);
                    if (hasInputs && ev.lastStats().executedNodes != std::vector<std::string>{"out"}) {
                        std::fprintf(stderr, "gouache_bench: %s: a timed run evaluated more than the node\n",
                                     c.name.c_str());
                        return 1;
                    }
                }
                Error3 err;
                if (withRef) {
                    auto img = ev.read({"out", ""});
                    if (!ref) {
                        auto r = evaluateReference(g, {{"out", ""}});
                        if (!r.ok()) {
                            std::fprintf(stderr, "gouache_bench: %s: reference: %s\n", c.name.c_str(),
                                         r.geterror().c_str());
                            return 1;
                        }
                        ref = std::move((*r)[0]);
                    }
                    if (!img.ok()) {
                        std::fprintf(stderr, "gouache_bench: %s: readback: %s\n", c.name.c_str(),
                                     img.geterror().c_str());
                        return 1;
                    }
                    err = compare(img->pixels, ref->pixels);
                }
                const NodeType::Tolerance tol = out->type->tolerance(out->paramSet());
                rows.push_back({c.family, c.name, c.variant, gpu::formatName(fmt), size, median(gpu), median(wall), err,
                                withRef ? (fmt == gpu::Format::RGBA32F ? tol.fp32 : tol.fp16) : NAN});
                const Row& r = rows.back();
                std::printf("%-12s %-28s %-5s %5d²  gpu %9.3f ms  wall %9.3f ms  max %-9s rms %-9s psnr %s\n",
                            r.name.c_str(), r.variant.c_str(), r.format.c_str(), r.size, r.gpuMs, r.wallMs,
                            num(r.err.maxAbs, "%.3g").c_str(), num(r.err.rms, "%.3g").c_str(),
                            num(r.err.psnr, "%.1f").c_str());
                std::fflush(stdout);
            }
            if (c.ocioCpu) {
                rows.push_back(ocioCpuRow(c, size, reps, ref ? &*ref : nullptr));
                const Row& r = rows.back();
                std::printf("%-12s %-28s %-5s %5d²  cpu %9.3f ms  max %s\n", r.name.c_str(), r.variant.c_str(),
                            r.format.c_str(), r.size, r.wallMs, num(r.err.maxAbs, "%.3g").c_str());
            }
        }
    }
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();

    std::filesystem::create_directories(outDir);
    const bench::RunStamp stamp = bench::runStamp();
    std::ofstream csv(outDir + "/nodes.csv");
    csv << "family,node,variant,format,size,gpu_ms,wall_ms,max_abs,rms,psnr_db,max_rel,tolerance,commit,date\n";
    for (const auto& r : rows)
        csv << r.family << ',' << r.name << ",\"" << r.variant << "\"," << r.format << ',' << r.size << ','
            << num(r.gpuMs) << ',' << num(r.wallMs) << ',' << num(r.err.maxAbs) << ',' << num(r.err.rms) << ','
            << num(r.err.psnr) << ',' << num(r.err.maxRel) << ',' << num(r.tolerance) << ',' << stamp.commit << ','
            << stamp.date << '\n';
    std::ofstream md(outDir + "/nodes.md");
    std::string sizeList, refList;
    for (int s : sizes) sizeList += (sizeList.empty() ? "" : ", ") + std::to_string(s) + "²";
    for (int s : refSizes) refList += (refList.empty() ? "" : ", ") + std::to_string(s) + "²";
    md << "# Node run time against error\n\n"
       << stamp.line() << "  \nDevice: " << device << "  \nSizes: " << sizeList
       << " (every case at the smallest; one or a few variants per node type at the larger ones).  \n"
       << "GPU ms: median of " << reps
       << " timed runs after a warm-up, GL timer queries around the node's own passes. Wall ms: one evaluation of "
          "the node alone (its inputs come from the result cache), until the GPU is done. Error: against the "
          "fp64 CPU reference, computed at "
       << refList
       << " only (the reference is the slow part; blank where not computed). PSNR over a [0, 1] range. Inputs are "
          "the tests' `pattern` noise (premultiplied, with alpha 0 and 1 pixels), so half rows include the "
          "rounding of the inputs to half. `cpu-f32` rows: OpenColorIO's own CPU processor (one thread) on the same "
          "image, for the GPU-vs-CPU comparison. Whole run: "
       << num(seconds, "%.0f") << " s.\n\n"
       << "Max rel error: max |GPU − reference| / max(1, |reference|), the measure a node's tolerance bounds; "
          "tolerance: the node's stated bound for the row's params and format (`gouache nodes`); a row above it is "
          "marked **over** (and fails bench/check_tolerances.py, run by the tests).\n\n"
       << "| family | node | variant | format | size | GPU ms | wall ms | max abs error | RMS error | PSNR dB | max "
          "rel error | tolerance |\n"
          "|---|---|---|---|---|---:|---:|---:|---:|---:|---:|---:|\n";
    for (const auto& r : rows)
        md << "| " << r.family << " | " << r.name << " | " << (r.variant.empty() ? "—" : r.variant) << " | " << r.format
           << " | " << r.size << "² | " << (std::isnan(r.gpuMs) ? "—" : num(r.gpuMs, "%.3f")) << " | "
           << num(r.wallMs, "%.3f") << " | " << (std::isnan(r.err.maxAbs) ? "—" : num(r.err.maxAbs, "%.3g")) << " | "
           << (std::isnan(r.err.rms) ? "—" : num(r.err.rms, "%.3g")) << " | "
           << (std::isnan(r.err.psnr) ? "—" : num(r.err.psnr, "%.1f")) << " | "
           << (std::isnan(r.err.maxRel) ? "—" : num(r.err.maxRel, "%.3g")) << " | "
           << (std::isnan(r.tolerance) ? "—"
                                       : num(r.tolerance, "%.3g") + (r.err.maxRel > r.tolerance ? " **over**" : ""))
           << " |\n";
    std::printf("wrote %s/nodes.csv and %s/nodes.md (%zu rows, %.0f s)\n", outDir.c_str(), outDir.c_str(), rows.size(),
                seconds);
    return 0;
}
