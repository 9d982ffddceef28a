// blur's approximate algorithms (box3, recursive, pyramid) and `auto` with a tolerance: each
// against the fp64 exact Gaussian in both working formats over its σ range (printing `[error]`
// lines and enforcing filter::kBlurBounds), each GPU implementation against a double model of
// the same algorithm (so an implementation bug cannot hide inside the approximation error), the
// boundary rules, the compute-pass plumbing (NullBackend records dispatches) and the auto pick.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "nodes/filter/Gauss.h"
#include "tests/BlurTestImage.h"
#include "tests/TestNodes.h"
#include "tests/TestSupport.h"

using namespace gouache;
using filter::BlurAlgorithm;
using filter::Boundary;

namespace {

struct Err {
    double maxAbs = 0, rms = 0;
};

Err diff(const ImageF& a, const ImageD& b) {
    Err e;
    double sum = 0;
    for (std::size_t i = 0; i < a.pixels.size(); ++i) {
        double d = std::abs(double(a.pixels[i]) - b.pixels[i]);
        if (!std::isfinite(d)) d = INFINITY;
        e.maxAbs = std::max(e.maxAbs, d);
        sum += d * d;
    }
    e.rms = std::sqrt(sum / double(std::max<std::size_t>(1, a.pixels.size())));
    return e;
}

ImageD exactReference(const ImageF& in, double sx, double sy, Boundary b) {
    ImageD d = in.cast<double>();
    d = filter::convolve1D(d, filter::gaussianKernel(sx), 0, b);
    return filter::convolve1D(d, filter::gaussianKernel(sy), 1, b);
}

ImageF blur(const ImageF& in, gpu::Format f, const std::string& algorithm, double sigma,
            const std::string& boundary = "clamp", double sigmaY = -1) {
    ParamSet::Explicit p{{"sigma", sigma}, {"algorithm", algorithm}, {"boundary", boundary}};
    if (sigmaY >= 0) p.push_back({"sigma_y", sigmaY});
    auto r = test::runBlurNode(test::testNodes(), test::testBackend(), in, f, p);
    EXPECT_TRUE(r.ok()) << (r.ok() ? "" : r.geterror());
    return r.ok() ? *r : ImageF(in.width, in.height, NAN);
}

const char* fmtName(gpu::Format f) { return gpu::formatName(f); }

// GPU vs exact Gaussian, enforcing the algorithm's bound in Gauss.h.
void checkBound(BlurAlgorithm a, const ImageF& in, double sigma, const std::string& boundary = "clamp") {
    const Boundary b = filter::parseBoundary(boundary);
    const ImageD ref = exactReference(in, sigma, sigma, b);
    for (auto f : {gpu::Format::RGBA32F, gpu::Format::RGBA16F}) {
        ImageF out = blur(in, f, filter::blurAlgorithmName(a), sigma, boundary);
        Err e = diff(out, ref);
        auto bound = filter::blurErrorBound(a, sigma, f);
        ASSERT_TRUE(bound.has_value()) << filter::blurAlgorithmName(a) << " sigma " << sigma;
        std::printf("[error] blur %-9s %-5s sigma %5.2f %-5s max abs %.3g  rms %.3g  PSNR %.1f dB  (bound %.3g)\n",
                    filter::blurAlgorithmName(a), fmtName(f), sigma, boundary.c_str(), e.maxAbs, e.rms,
                    e.rms > 0 ? -20 * std::log10(e.rms) : INFINITY, *bound);
        EXPECT_LE(e.maxAbs, *bound) << filter::blurAlgorithmName(a) << " " << fmtName(f) << " sigma " << sigma << " "
                                    << boundary;
    }
}

const Size kSize{96, 80};

}  // namespace

// ---- the set-up maths ----

TEST(BlurAlgorithms, Box3WidthsMatchTheVariance) {
    for (double s : {1.0, 1.5, 2.0, 3.0, 5.0, 8.0, 16.0, 50.0, 100.0}) {
        filter::Box3 b = filter::box3Widths(s);
        // Kovesi's rule: within one width step of σ², i.e. |Δvar| ≤ (w_u² − w_l²)/12 / 2 per box.
        const double step =
            ((2.0 * b.radius[2] + 1) * (2.0 * b.radius[2] + 1) - (2.0 * b.radius[0] + 1) * (2.0 * b.radius[0] + 1)) /
            12.0;
        EXPECT_LE(std::abs(b.variance() - s * s), std::max(step, 8.0 / 12.0)) << s;
        EXPECT_LE(b.radius[2] - b.radius[0], 1) << s;
        filter::Kernel1D k = filter::box3Kernel(b);
        double sum = 0, var = 0;
        for (int i = -k.radius; i <= k.radius; ++i) sum += k.w[i + k.radius], var += i * i * k.w[i + k.radius];
        EXPECT_NEAR(sum, 1.0, 1e-12);
        EXPECT_NEAR(var, b.variance(), 1e-9) << s;
    }
    // The small-σ weak spot the description states: below ~0.8 the three boxes are width 1.
    EXPECT_EQ(filter::box3Widths(0.5).variance(), 0.0);
}

TEST(BlurAlgorithms, TriggsSdikaStartStateEqualsAFilteredLongExtension) {
    // The backward filter's start state from M must equal running both filters over the signal
    // extended far beyond its end by its last value (what Triggs–Sdika's matrix stands for).
    for (double s : {0.7, 2.0, 6.0, 20.0}) {
        filter::Recursive r = filter::recursiveCoefficients(s);
        std::vector<double> x;
        for (int i = 0; i < 40; ++i) x.push_back(std::sin(0.7 * i) + 0.01 * i * i);
        std::vector<double> y = filter::recursiveFilter1D(x, r, Boundary::Clamp);
        const int pad = 20000;
        std::vector<double> ext;
        for (int i = 0; i < pad; ++i) ext.push_back(x.front());
        ext.insert(ext.end(), x.begin(), x.end());
        for (int i = 0; i < pad; ++i) ext.push_back(x.back());
        // Naive filtering with zero state far out (the extension is long enough to forget it).
        std::vector<double> w(ext.size()), v(ext.size());
        double w1 = ext[0], w2 = ext[0], w3 = ext[0];
        for (std::size_t i = 0; i < ext.size(); ++i) {
            w[i] = r.B * ext[i] + r.a1 * w1 + r.a2 * w2 + r.a3 * w3;
            w3 = w2, w2 = w1, w1 = w[i];
        }
        double y1 = ext.back(), y2 = y1, y3 = y1;
        for (std::size_t i = ext.size(); i-- > 0;) {
            v[i] = r.B * w[i] + r.a1 * y1 + r.a2 * y2 + r.a3 * y3;
            y3 = y2, y2 = y1, y1 = v[i];
        }
        double worst = 0;
        for (std::size_t i = 0; i < x.size(); ++i) worst = std::max(worst, std::abs(y[i] - v[pad + i]));
        EXPECT_LT(worst, 1e-9) << "sigma " << s;
        // Unit DC gain: a constant stays constant.
        std::vector<double> c(30, 0.25);
        for (double yy : filter::recursiveFilter1D(c, r, Boundary::Clamp)) EXPECT_NEAR(yy, 0.25, 1e-12);
    }
}

TEST(BlurAlgorithms, PyramidVarianceCorrection) {
    // σ² = lost + 4^k σ_k²: the levels' σ reproduce the requested variance exactly.
    for (double s : {5.0, 10.0, 30.0, 100.0}) {
        auto p = filter::pyramidPlan(s, s, {4096, 4096});
        ASSERT_GT(p.levels, 0) << s;
        EXPECT_GE(p.sigmaX, filter::kPyramidMinLevelSigma);
        EXPECT_NEAR(filter::pyramidLostVariance(p.levels) + std::ldexp(1.0, 2 * p.levels) * p.sigmaX * p.sigmaX, s * s,
                    1e-9);
    }
    EXPECT_EQ(filter::pyramidPlan(3.0, 3.0, {512, 512}).levels, 0);  // too small: exact instead
}

// ---- GPU implementation vs a double model of the same algorithm ----

GPU_TEST(BlurAlgorithms, Box3GpuEqualsItsKernel) {
    const ImageF in = test::blurTestImage(kSize);
    for (const std::string& bname : {"clamp", "wrap", "black"}) {
        const Boundary b = filter::parseBoundary(bname);
        for (double s : {1.5, 4.0, 11.0}) {
            filter::Kernel1D k = filter::box3Kernel(filter::box3Widths(s));
            ImageD model = filter::convolve1D(filter::convolve1D(in.cast<double>(), k, 0, b), k, 1, b);
            Err e = diff(blur(in, gpu::Format::RGBA32F, "box3", s, bname), model);
            std::printf("[impl] box3 %-5s sigma %4.1f vs its own kernel: max abs %.3g\n", bname.c_str(), s, e.maxAbs);
            EXPECT_LE(e.maxAbs, 4e-6) << bname << " " << s;  // fp32 running-sum drift
        }
    }
}

GPU_TEST(BlurAlgorithms, RecursiveGpuEqualsItsDoubleModel) {
    const ImageF in = test::blurTestImage(kSize);
    for (const std::string& bname : {"clamp", "black"}) {
        const Boundary b = filter::parseBoundary(bname);
        for (double s : {0.8, 3.0, 12.0}) {
            filter::Recursive r = filter::recursiveCoefficients(s);
            ImageD m = in.cast<double>();
            for (int axis = 0; axis < 2; ++axis) {
                const int n = axis == 0 ? m.width : m.height, lines = axis == 0 ? m.height : m.width;
                for (int l = 0; l < lines; ++l)
                    for (int ch = 0; ch < 4; ++ch) {
                        std::vector<double> x(static_cast<std::size_t>(n), 0.0);
                        for (int i = 0; i < n; ++i) x[std::size_t(i)] = axis == 0 ? m.at(i, l)[ch] : m.at(l, i)[ch];
                        auto y = filter::recursiveFilter1D(x, r, b);
                        for (int i = 0; i < n; ++i) (axis == 0 ? m.at(i, l) : m.at(l, i))[ch] = y[std::size_t(i)];
                    }
            }
            Err e = diff(blur(in, gpu::Format::RGBA32F, "recursive", s, bname), m);
            std::printf("[impl] recursive %-5s sigma %4.1f vs its double model: max abs %.3g\n", bname.c_str(), s,
                        e.maxAbs);
            // fp32 roundoff of a 3rd-order IIR grows with σ (its poles approach 1): 2e-6 at σ 3,
            // 1.2e-4 at σ 12 — still ~100x below the approximation error there.
            EXPECT_LE(e.maxAbs, s <= 3 ? 5e-6 : 2.5e-4) << bname << " " << s;
        }
    }
}

// ---- each algorithm against the exact Gaussian (the bounds in Gauss.h) ----

GPU_TEST(BlurAlgorithms, Box3Error) {
    const ImageF in = test::blurTestImage(kSize);
    for (double s : {0.5, 1.0, 1.5, 2.0, 3.0, 5.0, 8.0, 16.0}) checkBound(BlurAlgorithm::Box3, in, s);
    checkBound(BlurAlgorithm::Box3, in, 3.0, "wrap");
    checkBound(BlurAlgorithm::Box3, in, 3.0, "black");
}

GPU_TEST(BlurAlgorithms, RecursiveError) {
    const ImageF in = test::blurTestImage(kSize);
    for (double s : {0.5, 1.0, 2.0, 3.0, 5.0, 8.0, 16.0}) checkBound(BlurAlgorithm::Recursive, in, s);
    checkBound(BlurAlgorithm::Recursive, in, 3.0, "black");
    // wrap: the warm-up approximation (the bound covers it).
    checkBound(BlurAlgorithm::Recursive, in, 3.0, "wrap");
    checkBound(BlurAlgorithm::Recursive, in, 16.0, "wrap");
}

GPU_TEST(BlurAlgorithms, PyramidError) {
    const ImageF in = test::blurTestImage({128, 128});
    for (double s : {5.0, 8.0, 16.0, 24.0}) checkBound(BlurAlgorithm::Pyramid, in, s);
    checkBound(BlurAlgorithm::Pyramid, in, 8.0, "black");
    checkBound(BlurAlgorithm::Pyramid, in, 8.0, "wrap");  // 128 = 2^7: the levels keep the period
}

GPU_TEST(BlurAlgorithms, AnisotropicSigmas) {
    const ImageF in = test::blurTestImage(kSize);
    const ImageD ref = exactReference(in, 6.0, 2.0, Boundary::Clamp);
    for (const char* a : {"box3", "recursive"}) {
        Err e = diff(blur(in, gpu::Format::RGBA32F, a, 6.0, "clamp", 2.0), ref);
        std::printf("[error] blur %-9s float sigma 6 x 2: max abs %.3g\n", a, e.maxAbs);
        EXPECT_LE(e.maxAbs, *filter::blurErrorBound(*filter::parseBlurAlgorithm(a), 2.0, gpu::Format::RGBA32F)) << a;
    }
    // One axis σ 0: that axis is untouched.
    const ImageD refX = exactReference(in, 4.0, 0.0, Boundary::Clamp);
    for (const char* a : {"box3", "recursive"}) {
        Err e = diff(blur(in, gpu::Format::RGBA32F, a, 4.0, "clamp", 0.0), refX);
        EXPECT_LE(e.maxAbs, *filter::blurErrorBound(*filter::parseBlurAlgorithm(a), 4.0, gpu::Format::RGBA32F)) << a;
    }
}

GPU_TEST(BlurAlgorithms, ConstantsStayConstant) {
    // Every algorithm has unit DC gain and honours clamp exactly on a flat picture.
    ImageF flat(40, 24);
    for (std::size_t i = 0; i < flat.pixels.size(); i += 4)
        flat.pixels[i] = 0.25f, flat.pixels[i + 1] = 0.5f, flat.pixels[i + 2] = 0.125f, flat.pixels[i + 3] = 1.0f;
    for (const char* a : {"box3", "recursive", "pyramid"}) {
        ImageF out = blur(flat, gpu::Format::RGBA32F, a, 5.0);
        double worst = 0;
        for (std::size_t i = 0; i < out.pixels.size(); ++i)
            worst = std::max(worst, double(std::abs(out.pixels[i] - flat.pixels[i])));
        // recursive: the fp32 IIR's roundoff (its coefficients give unit DC gain exactly).
        EXPECT_LE(worst, std::string(a) == "recursive" ? 1e-5 : 2e-6) << a;
    }
}

// ---- plumbing and auto ----

GPU_TEST(BlurAlgorithms, ComputeDispatchesAreRecordedAndCounted) {
    test::NullBackend null;
    ImageF in(32, 16);
    auto r = test::runBlurNode(test::testNodes(), null, in, gpu::Format::RGBA16F,
                               {{"sigma", 3.0}, {"algorithm", std::string("recursive")}});
    ASSERT_TRUE(r.ok()) << r.geterror();
    EXPECT_EQ(null.computeLabels, (std::vector<std::string>{"blur/recursive-horizontal", "blur/recursive-vertical"}));
    EXPECT_EQ(null.stats().computeDispatches, 2u);
    EXPECT_EQ(null.stats().passes, 0u);
    null.computeLabels.clear();
    ASSERT_TRUE(test::runBlurNode(test::testNodes(), null, in, gpu::Format::RGBA32F,
                                  {{"sigma", 3.0}, {"algorithm", std::string("box3")}})
                    .ok());
    EXPECT_EQ(null.computeLabels, (std::vector<std::string>{"blur/box3-horizontal", "blur/box3-vertical"}));
    // The GL backend counts them apart from passes too.
    gpu::Backend& gl = test::testBackend();
    auto before = gl.stats();
    ImageF img = test::blurTestImage({16, 16});
    ASSERT_TRUE(test::runBlurNode(test::testNodes(), gl, img, gpu::Format::RGBA32F,
                                  {{"sigma", 2.0}, {"algorithm", std::string("box3")}})
                    .ok());
    EXPECT_EQ(gl.stats().computeDispatches - before.computeDispatches, 2u);
    EXPECT_EQ(gl.stats().passes, before.passes);
}

GPU_TEST(BlurAlgorithms, ComputeErrorsNameTheLabel) {
    gpu::ComputeDesc d;
    d.label = "broken/compute";
    d.computeSource = "layout(local_size_x = 1) in;\nvoid main() { this does not compile; }\n";
    Status st = test::testBackend().runCompute(d);
    ASSERT_FALSE(st.ok());
    EXPECT_NE(st.geterror().find("broken/compute"), std::string::npos) << st.geterror();
    d.computeSource = "layout(local_size_x = 1) in;\nvoid main() {}\n";
    d.groups = {0, 1, 1};
    st = test::testBackend().runCompute(d);
    ASSERT_FALSE(st.ok());
    EXPECT_NE(st.geterror().find("broken/compute"), std::string::npos) << st.geterror();
}

GPU_TEST(BlurAlgorithms, InapplicableAlgorithmsRunExactAndSaySo) {
    const NodeType* t = test::testNodes().find("blur");
    ASSERT_NE(t, nullptr);
    ASSERT_TRUE(bool(t->describe));
    GraphSettings gs;
    auto note = [&](ParamSet::Explicit e, Size s = {256, 256}) {
        ParamSet ps(*t, e);
        SizeContext sc{ps, {s}, gs};
        return t->describe(sc);
    };
    EXPECT_EQ(note({{"sigma", 2.0}, {"algorithm", std::string("pyramid")}}).rfind("exact (pyramid needs", 0), 0u);
    EXPECT_EQ(note({{"sigma", 0.3}, {"algorithm", std::string("recursive")}}).rfind("exact (recursive needs", 0), 0u);
    EXPECT_EQ(note({{"sigma", 20.0}, {"algorithm", std::string("pyramid")}}).rfind("pyramid (", 0), 0u);
    EXPECT_EQ(note({{"sigma", 2.0}}), "auto, tolerance 0: exact");
    // And on the GPU: the pyramid request at σ 2 gives the exact result.
    const ImageF in = test::blurTestImage({32, 32});
    Err e = diff(blur(in, gpu::Format::RGBA32F, "pyramid", 2.0), exactReference(in, 2.0, 2.0, Boundary::Clamp));
    EXPECT_LE(e.maxAbs, 1e-6);
}

TEST(BlurAlgorithms, AutoPicksTheFastestWithinTolerance) {
    // Against the checked-in table: whatever auto picks must be within tolerance there, and no
    // faster applicable algorithm within tolerance may exist.
    for (auto f : {gpu::Format::RGBA32F, gpu::Format::RGBA16F}) {
        const char* fmt = f == gpu::Format::RGBA16F ? "half" : "float";
        for (double s : {1.0, 3.0, 8.0, 20.0, 60.0})
            for (double tol : {1e-4, 3e-3, 1e-2, 3e-2, 1e-1}) {
                std::string why;
                BlurAlgorithm a = filter::autoBlurAlgorithm(s, s, f, {2048, 2048}, tol, &why);
                auto picked = filter::blurTableLookup(fmt, a, s);
                if (why.find("nothing in the table") != std::string::npos) {
                    EXPECT_TRUE(a == BlurAlgorithm::Exact || a == BlurAlgorithm::Linear);
                    continue;
                }
                ASSERT_TRUE(picked.found) << why;
                EXPECT_LE(picked.error, tol) << why;
                for (std::size_t i = 0; i < filter::blurAlgorithmNames().size(); ++i) {
                    auto o = filter::blurTableLookup(fmt, BlurAlgorithm(i), s);
                    if (o.found && o.error <= tol &&
                        filter::blurInapplicable(BlurAlgorithm(i), s, s, {2048, 2048}).empty())
                        EXPECT_GE(o.msPerMegapixel, picked.msPerMegapixel)
                            << why << " vs " << filter::blurAlgorithmNames()[i];
                }
            }
    }
    // tolerance 0 is the original rule.
    EXPECT_EQ(filter::autoBlurAlgorithm(3, 3, gpu::Format::RGBA32F, {64, 64}, 0, nullptr), BlurAlgorithm::Exact);
    EXPECT_EQ(filter::autoBlurAlgorithm(3, 3, gpu::Format::RGBA16F, {64, 64}, 0, nullptr), BlurAlgorithm::Linear);
}

GPU_TEST(BlurAlgorithms, AutoWithToleranceRendersWithinIt) {
    // Independent of the table auto reads: whatever it picks is rendered here and its error
    // measured against the fp64 exact Gaussian, for each format, sigma and tolerance, on a 256²
    // picture of the kind the table was measured on (2048²).
    const Size size{256, 256};
    const ImageF in = test::blurTestImage(size);
    int checked = 0;
    for (auto f : {gpu::Format::RGBA32F, gpu::Format::RGBA16F})
        for (double sigma : {1.0, 3.0, 8.0, 20.0}) {
            const ImageD ref = exactReference(in, sigma, sigma, Boundary::Clamp);
            for (double tol : {1e-4, 3e-3, 1e-2, 3e-2}) {
                std::string why;
                filter::autoBlurAlgorithm(sigma, sigma, f, size, tol, &why);
                if (why.find("nothing in the table") != std::string::npos) continue;  // exact/linear: checkBound's
                ParamSet::Explicit p{{"sigma", sigma}, {"tolerance", tol}};
                auto r = test::runBlurNode(test::testNodes(), test::testBackend(), in, f, p);
                ASSERT_TRUE(r.ok());
                Err e = diff(*r, ref);
                std::printf("[error] blur auto %-5s sigma %4.1f tolerance %.3g: %s: max abs %.3g\n", fmtName(f), sigma,
                            tol, why.c_str(), e.maxAbs);
                EXPECT_LE(e.maxAbs, tol) << fmtName(f) << " sigma " << sigma << ": " << why;
                ++checked;
            }
        }
    EXPECT_GE(checked, 20);
}
