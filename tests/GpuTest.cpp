// The EGL/OpenGL backend itself: context, pool, program cache, errors, transfers, timers.
#include <gtest/gtest.h>

#include <cmath>

#include "gpu/EglContext.h"
#include "gpu/GlBackend.h"
#include "graph/Evaluator.h"
#include "nodes/Nodes.h"
#include "tests/TestNodes.h"
#include "tests/TestSupport.h"

using namespace gouache;

namespace {
gpu::GlBackend& gl() { return static_cast<gpu::GlBackend&>(test::testBackend()); }
}  // namespace

GPU_TEST(Gpu, ContextIsOpenGL43CoreOrLaterAndSaysWhichPlatform) {
    const auto& ctx = gl().context();
    EXPECT_TRUE(ctx.platform() == "surfaceless" || ctx.platform() == "device") << ctx.platform();
    EXPECT_TRUE(ctx.glMajor() > 4 || (ctx.glMajor() == 4 && ctx.glMinor() >= 3)) << ctx.glVersion();
    EXPECT_FALSE(ctx.glRenderer().empty());
    std::printf("backend: %s (%s)\n", gl().describe().c_str(), ctx.selectionNote().c_str());
}

TEST(Gpu, GpuOptionParsing) {
    EXPECT_EQ(gpu::parseGpuOption("auto")->platform, gpu::EglOptions::Platform::Auto);
    EXPECT_EQ(gpu::parseGpuOption("surfaceless")->platform, gpu::EglOptions::Platform::Surfaceless);
    auto d = gpu::parseGpuOption("device:2");
    ASSERT_TRUE(d.ok());
    EXPECT_EQ(d->platform, gpu::EglOptions::Platform::Device);
    EXPECT_EQ(d->device, 2);
    EXPECT_FALSE(gpu::parseGpuOption("device:x").ok());
    EXPECT_FALSE(gpu::parseGpuOption("cuda").ok());
}

GPU_TEST(Gpu, MissingDeviceIndexIsAGpuError) {
    gpu::EglOptions o;
    o.platform = gpu::EglOptions::Platform::Device;
    o.device = 999;
    auto b = gpu::GlBackend::create(o);
    ASSERT_FALSE(b.ok());
    EXPECT_EQ(b.error().kind, ErrorKind::Gpu);
    test::testBackend().resetPeaks();  // the test context must still work afterwards
    EXPECT_TRUE(gl().context().platform().size() > 0);
}

GPU_TEST(Gpu, PoolReusesTexturesBySizeAndFormat) {
    auto& b = gl();
    auto before = b.stats().texturesCreated;
    auto t1 = b.acquireTexture({17, 9}, gpu::Format::RGBA16F);
    ASSERT_TRUE(t1.ok());
    b.releaseTexture(*t1);
    auto t2 = b.acquireTexture({17, 9}, gpu::Format::RGBA16F);
    ASSERT_TRUE(t2.ok());
    EXPECT_EQ(t2->id, t1->id) << "same key → same texture back";
    auto t3 = b.acquireTexture({17, 9}, gpu::Format::RGBA32F);
    ASSERT_TRUE(t3.ok());
    EXPECT_NE(t3->id, t2->id) << "another format is another key";
    EXPECT_EQ(b.stats().texturesCreated - before, 2u);
    b.releaseTexture(*t2);
    b.releaseTexture(*t3);
}

GPU_TEST(Gpu, UploadDownloadRoundTripsInBothFormats) {
    auto& b = gl();
    ImageF img = test::patternImage({13, 7}, 5);
    img.at(0, 0)[0] = 1e6f;  // beyond half's range: fp32 keeps it
    for (auto fmt : {gpu::Format::RGBA32F, gpu::Format::RGBA16F}) {
        auto t = *b.acquireTexture(img.size(), fmt);
        ASSERT_TRUE(b.upload(t, img).ok());
        auto back = b.download(t);
        ASSERT_TRUE(back.ok()) << back.geterror();
        auto err = test::compare(*back, img.cast<double>());
        if (fmt == gpu::Format::RGBA32F) {
            EXPECT_EQ(err.maxAbs, 0.0);
        } else {
            // Above 65504 a driver may give inf or saturate to the largest half.
            float big = back->at(0, 0)[0];
            EXPECT_TRUE(std::isinf(big) || big == 65504.0f) << big;
            back->at(0, 0)[0] = img.at(0, 0)[0];
            err = test::compare(*back, img.cast<double>());
            EXPECT_LE(err.maxAbs, 1.0 / 2048) << "half rounding";
        }
        b.releaseTexture(t);
    }
    auto t = *b.acquireTexture({4, 4}, gpu::Format::RGBA32F);
    EXPECT_FALSE(b.upload(t, ImageF(5, 4)).ok()) << "size mismatch is refused";
    b.releaseTexture(t);
}

// Floats uploaded into a half texture round to nearest, ties to even (the backend converts; a
// driver may truncate, as llvmpipe does), as the fp64 reference's half rounding assumes.
GPU_TEST(Gpu, FloatUploadsIntoHalfTexturesRoundToNearestEven) {
    auto& b = gl();
    const float u = 1.0f / 1024;  // half's ulp at 1
    const std::vector<std::pair<float, float>> cases = {
        {1.0f + 0.75f * u, 1.0f + u},        // above the midpoint: up (truncation gives 1)
        {1.0f + 0.5f * u, 1.0f},             // a tie: to the even 1
        {1.0f + 1.5f * u, 1.0f + 2 * u},     // a tie: to the even 1 + 2u
        {-(1.0f + 0.75f * u), -(1.0f + u)},  // the same below zero
        {0.1f, 0.0999755859375f},            // 0.1 in half, to nearest
    };
    ImageF img(int(cases.size()), 1);
    for (std::size_t i = 0; i < cases.size(); ++i)
        for (int c = 0; c < 4; ++c) img.at(int(i), 0)[c] = cases[i].first;
    auto t = *b.acquireTexture(img.size(), gpu::Format::RGBA16F);
    ASSERT_TRUE(b.upload(t, img).ok());
    auto back = b.download(t);
    ASSERT_TRUE(back.ok());
    for (std::size_t i = 0; i < cases.size(); ++i)
        for (int c = 0; c < 4; ++c) EXPECT_EQ(back->at(int(i), 0)[c], cases[i].second) << "case " << i;
    b.releaseTexture(t);
}

GPU_TEST(Gpu, ProgramCacheCompilesEachSourceOnce) {
    auto& b = gl();
    auto t = *b.acquireTexture({4, 4}, gpu::Format::RGBA32F);
    gpu::PassDesc p;
    p.label = "cache-test";
    p.fragmentSource = "uniform float u_v; void main() { o_color = vec4(u_v); } // cache-test";
    p.target = t;
    p.uniforms = {gpu::Uniform::scalar("u_v", 0.25)};
    auto compiles = b.programs().compiles();
    ASSERT_TRUE(b.runPass(p).ok());
    p.uniforms = {gpu::Uniform::scalar("u_v", 0.5)};
    ASSERT_TRUE(b.runPass(p).ok());
    EXPECT_EQ(b.programs().compiles() - compiles, 1u);
    auto img = *b.download(t);
    EXPECT_FLOAT_EQ(img.at(3, 3)[2], 0.5f);
    b.releaseTexture(t);
}

GPU_TEST(Gpu, ShaderErrorsNameThePass) {
    auto& b = gl();
    auto t = *b.acquireTexture({4, 4}, gpu::Format::RGBA32F);
    gpu::PassDesc p;
    p.label = "blur1/horizontal";
    p.fragmentSource = "void main() { o_color = vec4(undefined_thing); }";
    p.target = t;
    auto s = b.runPass(p);
    ASSERT_FALSE(s.ok());
    EXPECT_EQ(s.error().kind, ErrorKind::Execution);
    EXPECT_NE(s.geterror().find("blur1/horizontal"), std::string::npos) << s.geterror();
    EXPECT_NE(s.geterror().find("undefined_thing"), std::string::npos) << s.geterror();

    p.fragmentSource = "uniform sampler2D u_s; void main() { o_color = texture(u_s, v_uv); }";
    p.samplers = {{"u_s", t}};
    auto loop = b.runPass(p);
    EXPECT_FALSE(loop.ok()) << "sampling the target is a feedback loop";
    b.releaseTexture(t);
}

GPU_TEST(Gpu, PixelCentresAndOrientation) {
    // Row 0 is the top row everywhere: gl_FragCoord.y = 0.5 lands in image row 0.
    auto& b = gl();
    auto t = *b.acquireTexture({4, 3}, gpu::Format::RGBA32F);
    gpu::PassDesc p;
    p.label = "coords";
    p.fragmentSource = "void main() { o_color = vec4(gl_FragCoord.xy, v_uv); }";
    p.target = t;
    ASSERT_TRUE(b.runPass(p).ok());
    auto img = *b.download(t);
    const float* px = img.at(1, 2);
    EXPECT_FLOAT_EQ(px[0], 1.5f);
    EXPECT_FLOAT_EQ(px[1], 2.5f);
    EXPECT_NEAR(px[2], 1.5f / 4, 1e-6);
    EXPECT_NEAR(px[3], 2.5f / 3, 1e-6);
    b.releaseTexture(t);
}

GPU_TEST(Gpu, TimerQueriesReportEveryPass) {
    Graph g(builtinNodes());
    g.settings().size = {16, 16};
    ASSERT_TRUE(g.addNode("constant", "a").ok());
    ASSERT_TRUE(g.addNode("constant", "b").ok());
    ASSERT_TRUE(g.addNode("over", "o").ok());
    ASSERT_TRUE(g.connect({"a"}, "o", "fg").ok());
    ASSERT_TRUE(g.connect({"b"}, "o", "bg").ok());
    g.addOutput({"o"});
    Evaluator ev(test::testBackend(), test::unfused(0, true));
    ASSERT_TRUE(ev.evaluate(g).ok());
    const auto& timings = ev.lastStats().timings;
    ASSERT_EQ(timings.size(), 3u);
    EXPECT_EQ(timings.back().label, "o");
    for (const auto& t : timings) EXPECT_GT(t.gpuMilliseconds, 0.0) << t.label;
    test::testBackend().setTimingEnabled(false);
}

// A timer measures the work: the same pass over 4× the pixels takes longer (the least of three
// runs each, so that a stall of the machine does not decide it).
GPU_TEST(Gpu, TimerQueriesGrowWithTheWork) {
    auto passMs = [](int side) {
        Graph g(builtinNodes());
        g.settings().size = {side, side};
        EXPECT_TRUE(g.addNode("noise", "n").ok());
        EXPECT_TRUE(g.setParam("n", "octaves", std::int64_t(4)).ok());
        g.addOutput({"n"});
        double least = 1e300;
        for (int run = 0; run < 3; ++run) {
            Evaluator ev(test::testBackend(), test::unfused(0, true));
            EXPECT_TRUE(ev.evaluate(g).ok());
            const auto& timings = ev.lastStats().timings;
            EXPECT_EQ(timings.size(), 1u);
            if (!timings.empty()) least = std::min(least, timings.back().gpuMilliseconds);
        }
        return least;
    };
    const double small = passMs(256), large = passMs(512);
    test::testBackend().setTimingEnabled(false);
    EXPECT_GT(small, 0.0);
    EXPECT_GT(large, small) << "256²: " << small << " ms, 512²: " << large << " ms";
}

// A GPU capture reads like the plan: each pass inside a debug group named by its label (what the
// driver echoes back as GL_DEBUG_TYPE_PUSH_GROUP), value textures named by their node.
GPU_TEST(Gpu, PassesRunInDebugGroupsAndValueTexturesCarryTheirNodesNames) {
    auto t = gl().acquireTexture({4, 4}, gpu::Format::RGBA32F);
    ASSERT_TRUE(t.ok());
    gl().labelTexture(*t, "some/value");
    EXPECT_EQ(gl().objectLabel(*t), "some/value");
    gl().captureDebugGroups(true);
    gpu::PassDesc p;
    p.label = "node1/the pass";
    p.fragmentSource = "void main() { o_color = vec4(1.0); }\n";
    p.target = *t;
    ASSERT_TRUE(gl().runPass(p).ok());
    EXPECT_EQ(gl().takeDebugGroups(), std::vector<std::string>{"node1/the pass"});
    gl().releaseTexture(*t);

    Graph g(builtinNodes());
    ASSERT_TRUE(g.addNode("constant", "paint").ok());
    ASSERT_TRUE(g.addNode("blur", "soften").ok());
    ASSERT_TRUE(g.setParam("soften", "sigma", 2.0).ok());
    ASSERT_TRUE(g.connect({"paint"}, "soften", "in").ok());
    g.addOutput({"soften"});
    g.settings().size = {32, 32};
    Evaluator ev(gl(), test::unfused());
    ASSERT_TRUE(ev.evaluate(g).ok());
    const auto groups = gl().takeDebugGroups();
    gl().captureDebugGroups(false);
    ASSERT_FALSE(groups.empty());
    bool paint = false, soften = false;
    for (const auto& name : groups) {
        paint |= name.rfind("paint", 0) == 0;
        soften |= name.rfind("soften", 0) == 0;
    }
    EXPECT_TRUE(paint && soften) << ::testing::PrintToString(groups);
    auto out = ev.texture({"soften"});
    ASSERT_TRUE(out.ok());
    EXPECT_EQ(gl().objectLabel(*out), "soften");
    EXPECT_TRUE(gl().takeDebugGroups().empty());  // capture off: nothing recorded
}
