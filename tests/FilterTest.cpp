// The filter family: every node and algorithm against its fp64 reference in both working
// formats (measured errors printed), plus the properties the references alone would not catch:
// constants stay constant, identities are identities, means survive iteration, separable kernels
// run in two passes, kernel errors name the problem, and linear sampling stays within its bound.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "graph/Evaluator.h"
#include "nodes/Nodes.h"
#include "nodes/filter/Kernels.h"
#include "tests/TestNodes.h"
#include "tests/TestSupport.h"

using namespace gouache;

namespace {

void must(const Status& s) { ASSERT_TRUE(s.ok()) << s.geterror(); }

const std::vector<std::string> kBoundaries{"clamp", "wrap", "black"};

// pattern (seeded premultiplied noise) → node `f` of `type`.
Graph noiseInto(const std::string& type, Size size = {64, 48}, std::int64_t seed = 5) {
    Graph g(test::testNodes());
    g.settings().size = size;
    EXPECT_TRUE(g.addNode("pattern", "p").ok());
    EXPECT_TRUE(g.setParam("p", "seed", seed).ok());
    EXPECT_TRUE(g.addNode(type, "f").ok());
    EXPECT_TRUE(g.connect({"p"}, "f", "in").ok());
    return g;
}

// A flat premultiplied colour → node `f` of `type`.
Graph constantInto(const std::string& type, Size size, std::vector<double> color) {
    Graph g(test::testNodes());
    g.settings().size = size;
    EXPECT_TRUE(g.addNode("constant", "c").ok());
    EXPECT_TRUE(g.setParam("c", "color", std::move(color)).ok());
    EXPECT_TRUE(g.setParam("c", "premultiplied", true).ok());
    EXPECT_TRUE(g.addNode(type, "f").ok());
    EXPECT_TRUE(g.connect({"c"}, "f", "in").ok());
    return g;
}

struct Rendered {
    ImageF image;
    std::uint64_t passes = 0;
};

Rendered render(Graph& g, gpu::Format format = gpu::Format::RGBA32F, const std::string& node = "f") {
    g.settings().format = format;
    Evaluator ev(test::testBackend());
    Status st = ev.evaluate(g, {{node}});
    EXPECT_TRUE(st.ok()) << (st.ok() ? "" : st.geterror());
    Rendered r;
    if (!st.ok()) return r;
    r.image = *ev.read({node});
    r.passes = ev.lastStats().passes;
    g.settings().format = gpu::Format::RGBA32F;
    return r;
}

ImageD reference(const Graph& g, const std::string& node = "f") {
    auto r = evaluateReference(g, {{node}});
    EXPECT_TRUE(r.ok()) << (r.ok() ? "" : r.geterror());
    return r.ok() ? (*r)[0] : ImageD();
}

double maxDiff(const ImageF& a, const ImageF& b) {
    double m = 0;
    for (std::size_t i = 0; i < a.pixels.size(); ++i) m = std::max(m, double(std::abs(a.pixels[i] - b.pixels[i])));
    return m;
}

double mean(const ImageF& img, int channel) {
    double s = 0;
    for (int y = 0; y < img.height; ++y)
        for (int x = 0; x < img.width; ++x) s += img.at(x, y)[channel];
    return s / (double(img.width) * img.height);
}

// Linear blur of `g`'s node f against the reference: the node tolerance plus the 8-bit-fraction
// bound of two linear passes (contrast ≤ 1 for the pattern) — what a device may add on top.
void checkLinear(Graph& g, double sigma) {
    const double bound = 2 * filter::linearErrorBoundPerPass(filter::gaussianKernel(sigma), 1.0);
    const NodeType* t = g.registry().find("blur");
    std::printf("(linear bound %.3g)\n", bound);
    auto errs = test::checkAgainstReference(g, "f", "blur", 1.0 + bound / t->toleranceFloat);
    for (const auto& e : errs)
        EXPECT_LE(e.error.maxRel, bound + (e.format == gpu::Format::RGBA16F ? t->toleranceHalf : t->toleranceFloat))
            << gpu::formatName(e.format);
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Kernel maths (no GPU).

TEST(FilterKernels, GaussianIsNormalisedWithRadiusCeilThreeSigma) {
    for (double sigma : {0.3, 1.0, 2.5, 8.0}) {
        auto k = filter::gaussianKernel(sigma);
        EXPECT_EQ(k.radius, int(std::ceil(3 * sigma)));
        double sum = 0;
        for (double w : k.w) sum += w;
        EXPECT_NEAR(sum, 1.0, 1e-15);
        for (int i = 0; i < k.radius; ++i) EXPECT_DOUBLE_EQ(k.w[i], k.w[2 * k.radius - i]) << "symmetric";
    }
    EXPECT_TRUE(filter::gaussianKernel(0).identity());
}

// The kernel's shape against the analytic sampled Gaussian, computed here in long double and
// independently of filter::gaussianKernel: w_i = exp(−i²/2σ²) / Σ_{|j|≤r} exp(−j²/2σ²), and the
// ratio of neighbouring taps is exp(−(2i−1)/2σ²) — over the schema's whole σ range.
// Float weights of normalised kernels sum to 1 far more closely than weights rounded one by one
// (whose sum is off by up to a few 1e-8, the same at every pixel: a systematic gain per pass),
// none further from its exact value than one ulp of the largest weight, pairs kept equal.
TEST(FilterKernels, FloatWeightsOfNormalisedKernelsSumToOne) {
    double worstPlain = 0, worstOurs = 0;
    for (double sigma : {0.05, 0.3, 0.5, 1.0, 1.5, 2.0, 3.7, 8.0, 16.0, 33.3, 64.0, 100.0}) {
        const filter::Kernel1D k = filter::gaussianKernel(sigma);
        const std::vector<float> f = filter::symmetricFloatWeights(k.w);
        long double plain = 0, ours = 0;
        for (std::size_t i = 0; i < f.size(); ++i) {
            plain += (long double)float(k.w[i]);
            ours += (long double)f[i];
            const double largest = *std::max_element(k.w.begin(), k.w.end());
            const double ulp = double(std::nextafter(float(largest), HUGE_VALF)) - double(float(largest));
            EXPECT_LE(std::fabs(double(f[i]) - k.w[i]), ulp) << "sigma " << sigma << " tap " << i;
            EXPECT_EQ(f[i], f[f.size() - 1 - i]) << "sigma " << sigma << ": symmetric";
        }
        worstPlain = std::max(worstPlain, std::fabs(double(plain - 1.0L)));
        worstOurs = std::max(worstOurs, std::fabs(double(ours - 1.0L)));
        EXPECT_LE(std::fabs(double(ours - 1.0L)), 1e-9) << "sigma " << sigma;
        // The linear-sampling taps (centre once, the rest at ±o) too.
        const filter::LinearTaps t = filter::linearTaps(k);
        std::vector<int> count(t.weight.size(), 2);
        count[0] = 1;
        const std::vector<float> lw = filter::floatWeightsSummingToOne(t.weight, count);
        long double ls = 0;
        for (std::size_t i = 0; i < lw.size(); ++i) ls += (long double)lw[i] * count[i];
        EXPECT_LE(std::fabs(double(ls - 1.0L)), 1e-9) << "sigma " << sigma << " (linear taps)";
    }
    std::printf("[kernel] |sum of float weights - 1| over sigma 0.05..100: rounded one by one %.3g, ours %.3g\n",
                worstPlain, worstOurs);
    EXPECT_GT(worstPlain, 1e-8);  // what the plain rounding leaves, so the check above can fail
    // A kernel that does not sum to 1 is rounded plainly.
    const std::vector<float> g = filter::floatWeightsSummingToOne({0.5, 0.75}, {1, 2});
    EXPECT_EQ(g[0], 0.5f);
    EXPECT_EQ(g[1], 0.75f);
}

TEST(FilterKernels, GaussianIsTheAnalyticSampledGaussian) {
    for (double sigma : {0.05, 0.3, 0.5, 1.0, 1.7, 2.5, 8.0, 33.3, 99.9, filter::kMaxSigma}) {
        const auto k = filter::gaussianKernel(sigma);
        const int r = int(std::ceil(3.0L * sigma));
        ASSERT_EQ(k.radius, r) << sigma;
        ASSERT_LE(k.radius, filter::kMaxRadius);
        long double sum = 0;
        for (int j = -r; j <= r; ++j) sum += std::exp(-(long double)(j)*j / (2.0L * sigma * sigma));
        for (int i = -r; i <= r; ++i) {
            const long double want = std::exp(-(long double)(i)*i / (2.0L * sigma * sigma)) / sum;
            EXPECT_NEAR(double(k.w[std::size_t(i + r)] / want), 1.0, 1e-13) << "sigma " << sigma << " tap " << i;
        }
        for (int i = 1; i <= r; ++i) {
            const double ratio = k.w[std::size_t(i + r)] / k.w[std::size_t(i - 1 + r)];
            const double want = double(std::exp(-(2.0L * i - 1) / (2.0L * sigma * sigma)));
            if (want > 1e-300) EXPECT_NEAR(ratio / want, 1.0, 1e-12) << "sigma " << sigma << " ratio at " << i;
        }
        // The taps reach 3σ: the last one is exp(−r²/2σ²) ≤ exp(−4.5) of the centre, the one beyond
        // (not taken) would be smaller still.
        EXPECT_LE(k.w[0] / k.w[std::size_t(r)], std::exp(-4.5) * (1 + 1e-12)) << sigma;
    }
}

TEST(FilterKernels, LinearTapsReproduceTheKernelExactlyWithExactFractions) {
    // Spreading each merged tap back over its two texels by (1 − α, α) gives the kernel back.
    for (double sigma : {0.7, 2.0, 3.3}) {
        auto k = filter::gaussianKernel(sigma);
        auto t = filter::linearTaps(k);
        EXPECT_EQ(t.offset.size(), std::size_t(1 + (k.radius + 1) / 2));
        std::vector<double> back(k.w.size() + 2, 0.0);
        back[k.radius] += t.weight[0];
        for (std::size_t i = 1; i < t.offset.size(); ++i) {
            int lo = int(std::floor(t.offset[i]));
            double a = t.offset[i] - lo;
            back[k.radius + lo] += t.weight[i] * (1 - a);
            back[k.radius + lo + 1] += t.weight[i] * a;
        }
        for (int i = 0; i <= k.radius; ++i) EXPECT_NEAR(back[k.radius + i], k.w[k.radius + i], 1e-15) << i;
    }
}

TEST(FilterKernels, RankOneTestSeparatesOuterProductsOnly) {
    auto sep = filter::parseKernel("1 2 1 2 4 2 1 2 1", 3, true);
    ASSERT_TRUE(sep.ok());
    auto parts = filter::separate(*sep);
    ASSERT_TRUE(parts.has_value());
    for (int j = 0; j < 3; ++j)
        for (int i = 0; i < 3; ++i) EXPECT_NEAR(parts->second.w[j] * parts->first.w[i], sep->at(j, i), 1e-15);
    auto lap = filter::parseKernel("0 1 0; 1 -4 1; 0 1 0", 0, false);
    ASSERT_TRUE(lap.ok());
    EXPECT_FALSE(filter::separate(*lap).has_value());
    // Rank 1 up to a 1e-9 perturbation passes; 1e-3 does not.
    auto nearly = filter::parseKernel("1 2 1 2 4.000000001 2 1 2 1", 3, false);
    EXPECT_TRUE(filter::separate(*nearly).has_value());
    auto off = filter::parseKernel("1 2 1 2 4.004 2 1 2 1", 3, false);
    EXPECT_FALSE(filter::separate(*off).has_value());
}

// ---------------------------------------------------------------------------------------------
// blur

GPU_TEST(FilterBlur, ExactMatchesReferenceForEveryBoundary) {
    for (const auto& b : kBoundaries) {
        Graph g = noiseInto("blur");
        must(g.setParam("f", "sigma_x", 2.5));
        must(g.setParam("f", "sigma_y", 1.2));
        must(g.setParam("f", "boundary", b));
        must(g.setParam("f", "algorithm", std::string("exact")));
        std::printf("boundary %s\n", b.c_str());
        test::checkAgainstReference(g, "f", "blur");
    }
    Graph big = noiseInto("blur", {48, 40});
    must(big.setParam("f", "sigma", 8.0));  // radius 24: reaches past the image's half-height
    must(big.setParam("f", "boundary", std::string("wrap")));
    must(big.setParam("f", "algorithm", std::string("exact")));
    test::checkAgainstReference(big, "f", "blur");
}

GPU_TEST(FilterBlur, LinearMatchesReferenceWithinItsBound) {
    // Linear's own error is bounded by the hardware's fraction precision (Kernels.h): 2 passes ×
    // 2^-8 × (1 − w0) × contrast, contrast ≤ 1 for this noise, on top of the node tolerance.
    for (const auto& b : kBoundaries) {
        Graph g = noiseInto("blur");
        must(g.setParam("f", "sigma", 3.0));
        must(g.setParam("f", "boundary", b));
        must(g.setParam("f", "algorithm", std::string("linear")));
        std::printf("boundary %s ", b.c_str());
        checkLinear(g, 3.0);
    }
}

GPU_TEST(FilterBlur, AutoMatchesReferenceAtTheNodeTolerance) {
    // auto: exact in fp32; linear in half (radius 9 here), which must meet the half tolerance.
    for (const auto& b : kBoundaries) {
        Graph g = noiseInto("blur");
        must(g.setParam("f", "sigma", 3.0));
        must(g.setParam("f", "boundary", b));
        std::printf("boundary %s\n", b.c_str());
        test::checkAgainstReference(g, "f", "blur");
    }
}

GPU_TEST(FilterBlur, AutoPicksByFormatAndRadius) {
    // The rule of filter::autoUsesLinear, seen in the pixels: auto renders bit for bit what the
    // algorithm it picks renders.
    struct Case {
        double sigma;
        gpu::Format format;
        const char* same;
    };
    for (const Case cs : {Case{3.0, gpu::Format::RGBA32F, "exact"}, Case{3.0, gpu::Format::RGBA16F, "linear"},
                          Case{1.0, gpu::Format::RGBA16F, "exact"}}) {
        Graph g = noiseInto("blur");
        must(g.setParam("f", "sigma", cs.sigma));
        ImageF autoImg = render(g, cs.format).image;
        must(g.setParam("f", "algorithm", std::string(cs.same)));
        ImageF picked = render(g, cs.format).image;
        EXPECT_EQ(autoImg.pixels, picked.pixels) << "sigma " << cs.sigma << " " << gpu::formatName(cs.format);
        EXPECT_EQ(filter::autoUsesLinear(cs.format, filter::gaussianRadius(cs.sigma)),
                  std::string(cs.same) == "linear");
    }
}

GPU_TEST(FilterBlur, LargestSigmaOnASmallImage) {
    // sigma 100: radius 300 (the uniform arrays' full length) on a 20x12 image, far wider than it.
    for (const std::string algorithm : {"exact", "linear"})
        for (const auto& b : kBoundaries) {
            Graph g = noiseInto("blur", {20, 12});
            must(g.setParam("f", "sigma", filter::kMaxSigma));
            must(g.setParam("f", "algorithm", algorithm));
            must(g.setParam("f", "boundary", b));
            std::printf("%s boundary %s\n", algorithm.c_str(), b.c_str());
            if (algorithm == "linear") checkLinear(g, filter::kMaxSigma);
            else test::checkAgainstReference(g, "f", "blur");
        }
}

GPU_TEST(FilterBlur, BilinearSubTexelPrecision) {
    // The hardware fact the linear algorithm rests on: fetch between texels 0 and 1 of a [0, 1]
    // ramp at 65536 fractions α = (i + 0.5) / 65536 and see how far the result is from α, and
    // how many distinct weights the filter unit has (NVIDIA documents 256).
    gpu::Backend& be = test::testBackend();
    for (auto fmt : {gpu::Format::RGBA32F, gpu::Format::RGBA16F}) {
        auto src = be.acquireTexture({2, 1}, fmt);
        auto dst = be.acquireTexture({256, 256}, gpu::Format::RGBA32F);
        ASSERT_TRUE(src.ok() && dst.ok());
        ImageF ramp(2, 1);
        for (int c = 0; c < 4; ++c) ramp.at(1, 0)[c] = 1.0f;
        must(be.upload(*src, ramp));
        gpu::PassDesc pass;
        pass.label = "probe";
        pass.fragmentSource = R"(
uniform sampler2D u_src;
void main() {
    float a = (floor(gl_FragCoord.y) * 256.0 + gl_FragCoord.x) / 65536.0;  // (i + 0.5) / 65536, exact
    o_color = texture(u_src, vec2((0.5 + a) / 2.0, 0.5));
}
)";
        pass.samplers = {{"u_src", *src, gpu::Filter::Linear, gpu::Wrap::Clamp}};
        pass.target = *dst;
        must(be.runPass(pass));
        auto out = be.download(*dst);
        ASSERT_TRUE(out.ok());
        double worst = 0;
        int distinct = 1;
        for (int i = 0; i < 65536; ++i) {
            float v = out->pixels[std::size_t(i) * 4];
            worst = std::max(worst, std::abs(double(v) - (i + 0.5) / 65536.0));
            if (i > 0 && v != out->pixels[std::size_t(i - 1) * 4]) ++distinct;
        }
        std::printf(
            "[bilinear] %s texture: max |lerp - alpha| %.3g over 65536 fractions, %d distinct weights "
            "(~%.1f bits)\n",
            gpu::formatName(fmt), worst, distinct, std::log2(double(distinct)));
        EXPECT_LE(worst, filter::kLinearFractionStep) << "the bound Kernels.h assumes";
        be.releaseTexture(*src);
        be.releaseTexture(*dst);
    }
}

GPU_TEST(FilterBlur, LinearVersusExact) {
    // The difference between the two algorithms is the hardware's bilinear weight rounding;
    // report it on pixel noise (contrast up to 1) and on a smooth image, and bound it.
    for (double sigma : {1.5, 3.0, 6.0}) {
        Graph g = noiseInto("blur", {64, 64}, 11);
        must(g.setParam("f", "sigma", sigma));
        must(g.setParam("f", "algorithm", std::string("exact")));
        ImageF exact = render(g).image;
        must(g.setParam("f", "algorithm", std::string("linear")));
        Rendered lin = render(g);
        double d = maxDiff(exact, lin.image);
        double bound = 2 * filter::linearErrorBoundPerPass(filter::gaussianKernel(sigma), 1.0);
        std::printf("[linear-vs-exact] noise  sigma %.1f: max |linear - exact| %.3g (8-bit-fraction bound %.3g)\n",
                    sigma, d, bound);
        EXPECT_LE(d, bound);
        EXPECT_EQ(lin.passes, 2u);
    }
    // Smooth input: blur the noise first (sigma 4), then compare the algorithms on that.
    Graph g = noiseInto("blur", {64, 64}, 11);
    must(g.setParam("f", "sigma", 4.0));
    must(g.setParam("f", "algorithm", std::string("exact")));
    must(g.addNode("blur", "g"));
    must(g.connect({"f"}, "g", "in"));
    must(g.setParam("g", "sigma", 3.0));
    must(g.setParam("g", "algorithm", std::string("exact")));
    ImageF exact = render(g, gpu::Format::RGBA32F, "g").image;
    must(g.setParam("g", "algorithm", std::string("linear")));
    ImageF lin = render(g, gpu::Format::RGBA32F, "g").image;
    double contrast = 0;
    ImageF smooth = render(g, gpu::Format::RGBA32F, "f").image;
    for (int y = 0; y < 64; ++y)
        for (int x = 0; x + 1 < 64; ++x)
            for (int c = 0; c < 4; ++c)
                contrast = std::max(contrast, double(std::abs(smooth.at(x + 1, y)[c] - smooth.at(x, y)[c])));
    double d = maxDiff(exact, lin);
    double bound = 2 * filter::linearErrorBoundPerPass(filter::gaussianKernel(3.0), contrast);
    std::printf("[linear-vs-exact] smooth sigma 3.0 (contrast %.3g): max |linear - exact| %.3g (bound %.3g)\n",
                contrast, d, bound);
    EXPECT_LE(d, bound + 1e-6);
}

GPU_TEST(FilterBlur, ConstantStaysConstant) {
    const std::vector<double> col{0.3, 0.6, 0.9, 1.0};
    const Size size{40, 30};
    for (const std::string algorithm : {"exact", "linear"})
        for (const auto& b : kBoundaries) {
            Graph g = constantInto("blur", size, col);
            must(g.setParam("f", "sigma", 3.0));  // radius 9
            must(g.setParam("f", "boundary", b));
            must(g.setParam("f", "algorithm", algorithm));
            ImageF img = render(g).image;
            const int r = filter::gaussianRadius(3.0);
            double worst = 0;
            for (int y = 0; y < size.height; ++y)
                for (int x = 0; x < size.width; ++x) {
                    bool interior = x >= r && y >= r && x < size.width - r && y < size.height - r;
                    if (b == "black" && !interior) continue;
                    for (int c = 0; c < 4; ++c) worst = std::max(worst, std::abs(img.at(x, y)[c] - col[c]));
                }
            std::printf("[constant] %-6s %-5s max |blur - c| %.3g\n", algorithm.c_str(), b.c_str(), worst);
            EXPECT_LE(worst, 1e-6) << algorithm << " " << b;
            if (b == "black") {
                // Black darkens the edges: the corner keeps about (1/2)² of the colour, as the
                // reference says.
                ImageD ref = reference(g);
                for (auto [x, y] : {std::pair{0, 0}, std::pair{size.width - 1, 5}, std::pair{7, size.height - 1}})
                    for (int c = 0; c < 4; ++c) {
                        EXPECT_NEAR(img.at(x, y)[c], ref.at(x, y)[c], algorithm == "exact" ? 1e-6 : 1e-5)
                            << algorithm << " edge (" << x << "," << y << ")";
                        EXPECT_LT(img.at(x, y)[c], 0.8 * col[c]);
                    }
                // Independent of the reference: at a corner each axis keeps the centre tap and
                // one half of the rest, (w0 + (1 − w0)/2)².
                const double w0 = filter::gaussianKernel(3.0).w[r];
                EXPECT_NEAR(ref.at(0, 0)[3], std::pow(w0 + (1 - w0) / 2, 2), 1e-12);
                EXPECT_NEAR(img.at(0, 0)[3], std::pow(w0 + (1 - w0) / 2, 2), 1e-6);
            }
        }
}

GPU_TEST(FilterBlur, SigmaZeroIsIdentityAndOneAxisRunsOnePass) {
    Graph g = noiseInto("blur");
    must(g.setParam("f", "sigma", 0.0));
    Rendered r = render(g);
    auto in = test::patternImage({64, 48}, 5);
    EXPECT_EQ(r.image.pixels, in.pixels) << "sigma 0 is the input, bit for bit";
    EXPECT_EQ(r.passes, 0u) << "folded onto its input (NodeType::passthrough)";
    test::checkAgainstReference(g, "f", "blur");
    // sigma_x 0: only the vertical pass runs, and no pixel mixes with its horizontal neighbours.
    must(g.setParam("f", "sigma", 2.0));
    must(g.setParam("f", "sigma_x", 0.0));
    must(g.setParam("f", "algorithm", std::string("exact")));
    r = render(g);
    EXPECT_EQ(r.passes, 1u);
    ImageD vert = filter::convolve1D(in.cast<double>(), filter::gaussianKernel(2.0), 1, filter::Boundary::Clamp);
    EXPECT_LE(test::compare(r.image, vert).maxRel, 1e-6);
    test::checkAgainstReference(g, "f", "blur");
    must(g.setParam("f", "sigma_x", -1.0));
    EXPECT_EQ(render(g).passes, 2u);
}

// ---------------------------------------------------------------------------------------------
// box_blur

GPU_TEST(FilterBoxBlur, MatchesReferenceForEveryBoundary) {
    for (const auto& b : kBoundaries) {
        Graph g = noiseInto("box_blur");
        must(g.setParam("f", "radius_x", std::int64_t(3)));
        must(g.setParam("f", "radius_y", std::int64_t(1)));
        must(g.setParam("f", "boundary", b));
        std::printf("boundary %s\n", b.c_str());
        test::checkAgainstReference(g, "f", "box_blur");
    }
}

GPU_TEST(FilterBoxBlur, IsTheWindowMean) {
    Graph g = noiseInto("box_blur");
    must(g.setParam("f", "radius", std::int64_t(2)));
    Rendered r = render(g);
    EXPECT_EQ(r.passes, 2u);
    auto in = test::patternImage({64, 48}, 5);
    for (auto [x, y] : {std::pair{10, 10}, std::pair{33, 20}, std::pair{61, 45}})
        for (int c = 0; c < 4; ++c) {
            double s = 0;
            for (int j = -2; j <= 2; ++j)
                for (int i = -2; i <= 2; ++i) s += in.at(std::clamp(x + i, 0, 63), std::clamp(y + j, 0, 47))[c];
            EXPECT_NEAR(r.image.at(x, y)[c], s / 25, 1e-6) << x << "," << y;
        }
    must(g.setParam("f", "radius", std::int64_t(0)));
    r = render(g);
    EXPECT_EQ(r.image.pixels, in.pixels) << "radius 0 is the identity";
    EXPECT_EQ(r.passes, 0u);
}

// ---------------------------------------------------------------------------------------------
// smooth and sharpen

GPU_TEST(FilterSmooth, MatchesReferenceForEveryBoundary) {
    for (std::int64_t n : {1, 4, 16})
        for (const auto& b : kBoundaries) {
            Graph g = noiseInto("smooth");
            must(g.setParam("f", "iterations", n));
            must(g.setParam("f", "boundary", b));
            std::printf("iterations %d boundary %s\n", int(n), b.c_str());
            test::checkAgainstReference(g, "f", "smooth", double(n));  // tolerance per iteration
            EXPECT_EQ(render(g).passes, std::uint64_t(n)) << "one pass per iteration";
        }
}

GPU_TEST(FilterSmooth, FiftyIterationsKeepTheMean) {
    Graph g = noiseInto("smooth", {64, 64}, 9);
    must(g.setParam("f", "iterations", std::int64_t(50)));
    must(g.setParam("f", "boundary", std::string("wrap")));
    Rendered r = render(g);
    EXPECT_EQ(r.passes, 50u);
    auto in = test::patternImage({64, 64}, 9);
    for (int c = 0; c < 4; ++c) {
        double before = mean(in, c), after = mean(r.image, c);
        std::printf("[mean] channel %d: %.9f -> %.9f (diff %.3g)\n", c, before, after, after - before);
        EXPECT_NEAR(after, before, 1e-4);
    }
    // And it did smooth: the pixel-to-pixel variation collapsed.
    EXPECT_LT(maxDiff(r.image, in), 1.0);
    double var = 0;
    for (int x = 0; x + 1 < 64; ++x)
        var = std::max(var, double(std::abs(r.image.at(x + 1, 7)[0] - r.image.at(x, 7)[0])));
    EXPECT_LT(var, 0.02);
}

GPU_TEST(FilterSmooth, ZeroIterationsIsIdentity) {
    Graph g = noiseInto("smooth");
    must(g.setParam("f", "iterations", std::int64_t(0)));
    Rendered r = render(g);
    EXPECT_EQ(r.image.pixels, test::patternImage({64, 48}, 5).pixels);
    EXPECT_EQ(r.passes, 0u);
}

GPU_TEST(FilterSharpen, MatchesReferenceForEveryBoundary) {
    // Sharpening amplifies earlier passes' rounding (up to 2x per iteration at the highest
    // frequency): the tolerance is per iteration, scaled by the count.
    for (const auto& b : kBoundaries) {
        Graph g = noiseInto("sharpen");
        must(g.setParam("f", "iterations", std::int64_t(3)));
        must(g.setParam("f", "boundary", b));
        std::printf("boundary %s\n", b.c_str());
        test::checkAgainstReference(g, "f", "sharpen", 3.0);
    }
    Graph one = noiseInto("sharpen");
    test::checkAgainstReference(one, "f", "sharpen");
}

GPU_TEST(FilterSharpen, KeepsTheMeanAndRaisesContrast) {
    Graph g = noiseInto("sharpen", {64, 64}, 9);
    must(g.setParam("f", "iterations", std::int64_t(2)));
    must(g.setParam("f", "boundary", std::string("wrap")));
    ImageF out = render(g).image;
    auto in = test::patternImage({64, 64}, 9);
    for (int c = 0; c < 4; ++c) EXPECT_NEAR(mean(out, c), mean(in, c), 1e-5);
    double vin = 0, vout = 0;
    for (int x = 0; x + 1 < 64; ++x) {
        vin += std::abs(in.at(x + 1, 3)[1] - in.at(x, 3)[1]);
        vout += std::abs(out.at(x + 1, 3)[1] - out.at(x, 3)[1]);
    }
    EXPECT_GT(vout, 1.5 * vin);
}

// ---------------------------------------------------------------------------------------------
// unsharp_mask

GPU_TEST(FilterUnsharpMask, MatchesReferenceWithoutThreshold) {
    for (const std::string mode : {"channel", "luminance"})
        for (const auto& b : kBoundaries) {
            Graph g = noiseInto("unsharp_mask");
            must(g.setParam("f", "amount", 1.5));
            must(g.setParam("f", "radius", 2.0));
            must(g.setParam("f", "threshold_mode", mode));
            must(g.setParam("f", "boundary", b));
            std::printf("mode %s boundary %s\n", mode.c_str(), b.c_str());
            test::checkAgainstReference(g, "f", "unsharp_mask");
            EXPECT_EQ(render(g).passes, 3u);
        }
}

GPU_TEST(FilterUnsharpMask, ThresholdLeavesSmallDifferencesAlone) {
    // Pixels whose difference sits within 2e-3 of the threshold may fall either side on the GPU
    // (its blur is off by up to the tolerance); compare everywhere else.
    for (const std::string mode : {"channel", "luminance"})
        for (auto fmt : {gpu::Format::RGBA32F, gpu::Format::RGBA16F}) {
            Graph g = noiseInto("unsharp_mask");
            must(g.setParam("f", "amount", 2.0));
            must(g.setParam("f", "threshold", 0.15));
            must(g.setParam("f", "threshold_mode", mode));
            ImageD ref = reference(g);
            ImageF out = render(g, fmt).image;
            ImageD in = test::patternImage({64, 48}, 5).cast<double>();
            ImageD blurred =
                filter::convolve1D(filter::convolve1D(in, filter::gaussianKernel(2.0), 0, filter::Boundary::Clamp),
                                   filter::gaussianKernel(2.0), 1, filter::Boundary::Clamp);
            const double tol = fmt == gpu::Format::RGBA32F ? 1e-6 : 3e-3;
            int compared = 0, untouched = 0, skipped = 0;
            double worst = 0;
            for (std::size_t i = 0; i < in.pixels.size(); i += 4) {
                double d[4];
                for (int c = 0; c < 4; ++c) d[c] = in.pixels[i + c] - blurred.pixels[i + c];
                double y = 0.2126 * d[0] + 0.7152 * d[1] + 0.0722 * d[2];
                for (int c = 0; c < 4; ++c) {
                    double v = mode == "luminance" ? std::abs(y) : std::abs(d[c]);
                    if (std::abs(v - 0.15) < 2e-3) {
                        ++skipped;
                        continue;
                    }
                    ++compared;
                    if (v <= 0.15) {
                        ++untouched;
                        EXPECT_DOUBLE_EQ(ref.pixels[i + c], in.pixels[i + c]);
                    }
                    double e =
                        std::abs(out.pixels[i + c] - ref.pixels[i + c]) / std::max(1.0, std::abs(ref.pixels[i + c]));
                    worst = std::max(worst, e);
                }
            }
            std::printf("[threshold] %-9s %-5s max rel %.3g over %d values (%d untouched, %d near the threshold)\n",
                        mode.c_str(), gpu::formatName(fmt), worst, compared, untouched, skipped);
            EXPECT_LE(worst, tol);
            EXPECT_GT(untouched, compared / 10);
            EXPECT_LT(untouched, compared);
        }
}

GPU_TEST(FilterUnsharpMask, ZeroAmountOrRadiusIsIdentity) {
    auto in = test::patternImage({64, 48}, 5);
    Graph g = noiseInto("unsharp_mask");
    must(g.setParam("f", "radius", 0.0));
    Rendered r = render(g);
    EXPECT_EQ(r.image.pixels, in.pixels);
    EXPECT_EQ(r.passes, 0u);
    must(g.setParam("f", "radius", 2.0));
    must(g.setParam("f", "amount", 0.0));
    r = render(g);
    EXPECT_EQ(r.image.pixels, in.pixels);
    EXPECT_EQ(r.passes, 0u);
    must(g.setParam("f", "amount", 0.5));
    EXPECT_EQ(render(g).passes, 3u);
}

// ---------------------------------------------------------------------------------------------
// convolve

GPU_TEST(FilterConvolve, SeparableKernelsRunTwoPassesOthersOne) {
    struct Case {
        const char* kernel;
        int size;
        bool normalize;
        std::uint64_t passes;
    };
    const Case cases[] = {
        {"1 2 1  2 4 2  1 2 1", 3, true, 2},      // binomial: rank 1
        {"-1 0 1; -2 0 2; -1 0 1", 0, false, 2},  // Sobel x = [1 2 1]ᵀ ⊗ [−1 0 1]
        {"0 1 0  1 -4 1  0 1 0", 3, false, 1},    // Laplacian: rank 2
        {"0.1 0.3 -0.2 0.05 0.7  1 2 0.5 -1 0.25  0.3 -0.6 0.9 0.2 0.1  0 0 1 0 0  2 -1 0.5 0.4 0.3", 5, false, 1},
        {"1 2 3 2 1  2 4 6 4 2  3 6 9 6 3  2 4 6 4 2  1 2 3 2 1", 5, true, 2},
    };
    for (const auto& cs : cases) {
        for (const auto& b : kBoundaries) {
            Graph g = noiseInto("convolve");
            must(g.setParam("f", "kernel", std::string(cs.kernel)));
            must(g.setParam("f", "size", std::int64_t(cs.size)));
            must(g.setParam("f", "normalize", cs.normalize));
            must(g.setParam("f", "boundary", b));
            std::printf("kernel '%s' boundary %s\n", cs.kernel, b.c_str());
            test::checkAgainstReference(g, "f", "convolve");
            EXPECT_EQ(render(g).passes, cs.passes) << cs.kernel;
        }
    }
}

GPU_TEST(FilterConvolve, KernelRowZeroReachesUpAndColumnZeroLeft) {
    // Only the entry right of centre: out(x, y) = in(x + 1, y). Only the one above: in(x, y − 1).
    auto in = test::patternImage({64, 48}, 5);
    Graph g = noiseInto("convolve");
    must(g.setParam("f", "kernel", std::string("0 0 0  0 0 1  0 0 0")));
    ImageF right = render(g).image;
    must(g.setParam("f", "kernel", std::string("0 1 0  0 0 0  0 0 0")));
    ImageF up = render(g).image;
    for (int c = 0; c < 4; ++c) {
        EXPECT_EQ(right.at(10, 7)[c], in.at(11, 7)[c]);
        EXPECT_EQ(right.at(63, 7)[c], in.at(63, 7)[c]) << "clamp";
        EXPECT_EQ(up.at(10, 7)[c], in.at(10, 6)[c]);
        EXPECT_EQ(up.at(10, 0)[c], in.at(10, 0)[c]) << "clamp";
    }
    // Wrap: the right neighbour of the last column is the first column; black: zero.
    must(g.setParam("f", "kernel", std::string("0 0 0  0 0 1  0 0 0")));
    must(g.setParam("f", "boundary", std::string("wrap")));
    EXPECT_EQ(render(g).image.at(63, 7)[2], in.at(0, 7)[2]);
    must(g.setParam("f", "boundary", std::string("black")));
    EXPECT_EQ(render(g).image.at(63, 7)[3], 0.0f);
}

// Linear sampling of the separable kernels: the results of the exact taps up to the rounding of
// the fetch positions (llvmpipe's bilinear weights are exact), in two passes, for kernels of one sign, of mixed signs
// (the Sobel's [-1 0 1] keeps one fetch per tap) and with zeros (skipped).
GPU_TEST(FilterConvolve, LinearSamplingMatchesTheReference) {
    for (const char* kernel :
         {"1 2 1  2 4 2  1 2 1", "-1 0 1; -2 0 2; -1 0 1", "1 2 3 2 1  2 4 6 4 2  3 6 9 6 3  2 4 6 4 2  1 2 3 2 1",
          "0 0 0 0 0  1 3 -2 -2 1  0 0 0 0 0  2 6 -4 -4 2  0 0 0 0 0"})
        for (const auto& b : kBoundaries) {
            Graph g = noiseInto("convolve");
            must(g.setParam("f", "kernel", std::string(kernel)));
            must(g.setParam("f", "sampling", std::string("linear")));
            std::printf("linear kernel '%s' boundary %s\n", kernel, b.c_str());
            test::checkAgainstReference(g, "f", "convolve");
            must(g.setParam("f", "sampling", std::string("exact")));
            const ImageF exact = render(g).image;
            must(g.setParam("f", "sampling", std::string("linear")));
            const Rendered linear = render(g);
            EXPECT_EQ(linear.passes, 2u);
            // Not bit-equal: a merged fetch's position is a normalised coordinate, rounded in fp32 to
            // 2^-24 of the image (64 px: 4e-6 of a texel), times the kernel's weights and contrast.
            EXPECT_LT(maxDiff(linear.image, exact), 64 * 0x1p-24 * 16 * 2) << kernel;
        }
}

// The kernel from an image (Jargstorff samples it from a texture): its chosen channel, row 0 at
// the top, odd sides up to 15, rectangular allowed, normalised on the GPU.
GPU_TEST(FilterConvolve, KernelFromAnImage) {
    auto graphWith = [](ImageF kernel, const std::vector<std::pair<std::string, ParamValue>>& params) {
        const std::int64_t index = test::addPixelsImage(std::move(kernel));
        Graph g(test::testNodesWithPixels());
        g.settings().size = {96, 64};
        must(g.addNode("pattern", "p"));
        must(g.setParam("p", "seed", std::int64_t(7)));
        must(g.addNode("pixels", "k"));
        must(g.setParam("k", "index", index));
        must(g.addNode("convolve", "f"));
        must(g.connect({"p"}, "f", "in"));
        must(g.connect({"k"}, "f", "kernel"));
        for (const auto& [name, v] : params) must(g.setParam("f", name, v));
        return g;
    };
    // A 3×1 kernel image whose right tap is 1: out(x, y) = in(x + 1, y) exactly.
    ImageF shift(3, 1, 0.0f);
    shift.at(2, 0)[0] = 1.0f;
    const ImageF in = test::patternImage({96, 64}, 7);
    Graph g = graphWith(shift, {});
    const Rendered r = render(g);
    EXPECT_EQ(r.passes, 1u);
    for (int k = 0; k < 4; ++k) {
        EXPECT_EQ(r.image.at(10, 7)[k], in.at(11, 7)[k]);
        EXPECT_EQ(r.image.at(95, 7)[k], in.at(95, 7)[k]) << "clamp";
    }
    // Patterned kernels of several shapes, every channel choice, normalised or not.
    for (const auto& [w, h] : std::vector<std::pair<int, int>>{{3, 3}, {5, 3}, {15, 9}, {1, 7}})
        for (const char* channel : {"red", "alpha", "luminance"})
            for (bool normalize : {false, true}) {
                SCOPED_TRACE(std::to_string(w) + "x" + std::to_string(h) + " " + channel + (normalize ? " n" : ""));
                Graph k = graphWith(test::patternImage({w, h}, w * 31 + h),
                                    {{"kernel_channel", std::string(channel)}, {"normalize", normalize}});
                test::checkAgainstReference(k, "f", "convolve");
            }
    // Even sides are refused at the input's pointer.
    Graph bad = graphWith(ImageF(4, 3, 0.5f), {});
    Evaluator ev(test::testBackend());
    const Status st = ev.evaluate(bad, {{"f"}});
    ASSERT_FALSE(st.ok());
    EXPECT_EQ(st.error().kind, ErrorKind::InvalidGraph);
    EXPECT_NE(st.geterror().find("/nodes/f/inputs/kernel"), std::string::npos) << st.geterror();
    EXPECT_NE(st.geterror().find("4x3"), std::string::npos) << st.geterror();
}

GPU_TEST(FilterConvolve, IdentityKernelIsTheInput) {
    Graph g = noiseInto("convolve");  // the default kernel is the 3x3 identity
    Rendered r = render(g);
    EXPECT_EQ(r.image.pixels, test::patternImage({64, 48}, 5).pixels);
    EXPECT_EQ(r.passes, 0u);
    test::checkAgainstReference(g, "f", "convolve");
}

GPU_TEST(FilterConvolve, BadKernelsAreInvalidGraphErrorsNamingTheProblem) {
    struct Case {
        const char* kernel;
        int size;
        bool normalize;
        const char* expect;
    };
    const Case cases[] = {
        {"1 2 1 2 4 2 1 2", 3, false, "needs 9 numbers, found 8"},
        {"1 1 1 1", 4, false, "must be odd-sized"},
        {"1 1 1 1", 0, false, "4 numbers is not an odd square"},
        {"1 2 x 2 4 2 1 2 1", 3, false, "'x' (number 3) is not a number"},
        {"", 0, false, "0 numbers"},
        {"0 1 0 1 -4 1 0 1 0", 3, true, "sum to 0"},
    };
    for (const auto& cs : cases) {
        Graph g = noiseInto("convolve");
        must(g.setParam("f", "kernel", std::string(cs.kernel)));
        must(g.setParam("f", "size", std::int64_t(cs.size)));
        must(g.setParam("f", "normalize", cs.normalize));
        Evaluator ev(test::testBackend());
        Status st = ev.evaluate(g, {{"f"}});
        ASSERT_FALSE(st.ok()) << cs.kernel;
        EXPECT_EQ(st.error().kind, ErrorKind::InvalidGraph);
        EXPECT_NE(st.geterror().find(cs.expect), std::string::npos) << st.geterror();
        EXPECT_NE(st.geterror().find("/nodes/f"), std::string::npos) << st.geterror();
        std::printf("[error] %s\n", st.geterror().c_str());
        EXPECT_FALSE(evaluateReference(g, {{"f"}}).ok());
    }
}

// ---------------------------------------------------------------------------------------------
// edge_detect

GPU_TEST(FilterEdgeDetect, MatchesReference) {
    for (const std::string mode : {"gradient", "sobel"})
        for (const std::string alpha : {"one", "keep", "zero"})
            for (const auto& b : kBoundaries) {
                Graph g = noiseInto("edge_detect");
                must(g.setParam("f", "mode", mode));
                must(g.setParam("f", "alpha", alpha));
                must(g.setParam("f", "boundary", b));
                std::printf("mode %s alpha %s boundary %s\n", mode.c_str(), alpha.c_str(), b.c_str());
                test::checkAgainstReference(g, "f", "edge_detect");
            }
}

GPU_TEST(FilterEdgeDetect, StepEdgeValues) {
    // A vertical step 1 | 0 (opaque white left of column 8, black right): the gradient at the columns
    // beside it is |1 − 0| = 1; Sobel's is 1 + 2 + 1 = 4; flat areas give 0.
    Graph g(test::testNodes());
    g.settings().size = {16, 8};
    must(g.addNode("constant", "white"));
    must(g.setParam("white", "color", std::vector<double>{1, 1, 1, 1}));
    must(g.setParam("white", "width", std::int64_t(8)));
    must(g.addNode("constant", "black"));
    must(g.setParam("black", "color", std::vector<double>{0, 0, 0, 1}));
    must(g.addNode("over", "step"));  // white left half over black: 1 for x < 8, 0 beyond
    must(g.connect({"white"}, "step", "fg"));
    must(g.connect({"black"}, "step", "bg"));
    must(g.addNode("edge_detect", "f"));
    must(g.connect({"step"}, "f", "in"));
    ImageF grad = render(g).image;
    must(g.setParam("f", "mode", std::string("sobel")));
    ImageF sob = render(g).image;
    for (int y : {0, 4, 7}) {
        EXPECT_FLOAT_EQ(grad.at(7, y)[0], 1.0f);
        EXPECT_FLOAT_EQ(grad.at(8, y)[1], 1.0f);
        EXPECT_FLOAT_EQ(grad.at(3, y)[2], 0.0f);
        EXPECT_FLOAT_EQ(grad.at(7, y)[3], 1.0f) << "alpha one";
        EXPECT_FLOAT_EQ(sob.at(7, y)[3], 1.0f) << "alpha one";
        EXPECT_FLOAT_EQ(sob.at(7, y)[0], 4.0f);
        EXPECT_FLOAT_EQ(sob.at(12, y)[0], 0.0f);
    }
}

// Jargstorff's vdeltaU / vdeltaV as `step`: taps 3 pixels out mark the 3 columns each side of the
// step (5 … 10), and nothing beyond; on noise, every step matches the reference in both modes.
GPU_TEST(FilterEdgeDetect, StepSetsHowFarTheTapsReach) {
    Graph g(test::testNodes());
    g.settings().size = {16, 8};
    must(g.addNode("constant", "white"));
    must(g.setParam("white", "color", std::vector<double>{1, 1, 1, 1}));
    must(g.setParam("white", "width", std::int64_t(8)));
    must(g.addNode("constant", "black"));
    must(g.setParam("black", "color", std::vector<double>{0, 0, 0, 1}));
    must(g.addNode("over", "step"));
    must(g.connect({"white"}, "step", "fg"));
    must(g.connect({"black"}, "step", "bg"));
    must(g.addNode("edge_detect", "f"));
    must(g.connect({"step"}, "f", "in"));
    must(g.setParam("f", "step", std::int64_t(3)));
    const ImageF grad = render(g).image;
    for (int x = 0; x < 16; ++x) EXPECT_FLOAT_EQ(grad.at(x, 4)[0], x >= 5 && x <= 10 ? 1.0f : 0.0f) << x;
    for (const std::string mode : {"gradient", "sobel"})
        for (std::int64_t step : {2, 5, 64}) {
            Graph n = noiseInto("edge_detect");
            must(n.setParam("f", "mode", mode));
            must(n.setParam("f", "step", step));
            std::printf("mode %s step %d\n", mode.c_str(), int(step));
            test::checkAgainstReference(n, "f", "edge_detect");
        }
}
