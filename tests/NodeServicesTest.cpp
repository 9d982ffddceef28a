// One owner for what nodes keep (graph/NodeServices.h): caches per evaluator, lent objects, and
// the read node taking a prefetched frame only from the I/O threads lent to its own evaluator.
#include <gtest/gtest.h>

#include <OpenImageIO/imageio.h>

#include <filesystem>
#include <string>
#include <unistd.h>

#include "core/FramePattern.h"
#include "graph/Evaluator.h"
#include "graph/NodeServices.h"
#include "nodes/Nodes.h"
#include "nodes/imageio/AsyncIO.h"
#include "tests/TestSupport.h"

using namespace gouache;
namespace fs = std::filesystem;

namespace {
struct Counter {
    int n = 0;
};
struct Other {
    int n = 0;
};
}  // namespace

TEST(NodeServices, OneCachePerTypePerOwnerMadeOnFirstUseAndDroppedByClear) {
    NodeServices a, b;
    a.cache<Counter>().n = 3;
    EXPECT_EQ(a.cache<Counter>().n, 3);  // the same instance again
    EXPECT_EQ(&a.cache<Counter>(), &a.cache<Counter>());
    EXPECT_EQ(a.cache<Other>().n, 0);    // another type: another instance
    EXPECT_EQ(b.cache<Counter>().n, 0);  // another owner: its own
    a.clear();
    EXPECT_EQ(a.cache<Counter>().n, 0);
}

TEST(NodeServices, LentObjectsAreSeenWhileLentOnly) {
    NodeServices s;
    Counter c;
    EXPECT_EQ(s.lent<Counter>(), nullptr);
    {
        Loan<Counter> loan(s, &c);
        EXPECT_EQ(s.lent<Counter>(), &c);
        EXPECT_EQ(s.lent<Other>(), nullptr);
    }
    EXPECT_EQ(s.lent<Counter>(), nullptr);
}

// The read node takes a prefetched decode from the I/O threads lent to the evaluator running it,
// and from no other: an evaluator without the loan decodes the file itself.
GPU_TEST(NodeServices, ReadsTakePrefetchedFramesOnlyFromTheirEvaluatorsIO) {
    const fs::path dir = fs::temp_directory_path() / ("gouache-services-" + std::to_string(::getpid()));
    fs::create_directories(dir);
    const std::string file = (dir / expandFramePattern("in.####.exr", 1)).string();
    {
        std::vector<float> px(16 * 8 * 4, 0.5f);
        auto out = OIIO::ImageOutput::create(file);
        ASSERT_TRUE(out);
        ASSERT_TRUE(out->open(file, OIIO::ImageSpec(16, 8, 4, OIIO::TypeDesc::HALF)));
        ASSERT_TRUE(out->write_image(OIIO::TypeDesc::FLOAT, px.data()));
        out->close();
    }
    Graph g(builtinNodes());
    ASSERT_TRUE(g.addNode("read", "plate").ok());
    ASSERT_TRUE(g.setParam("plate", "path", (dir / "in.####.exr").string()).ok());
    g.addOutput({"plate"});
    g.settings().frame = 1;
    const std::vector<int> reads{0};

    imageio::AsyncIO io;
    io.prefetch(g, reads, g.settings());
    Evaluator without(test::testBackend());
    ASSERT_TRUE(without.evaluate(g).ok());
    EXPECT_EQ(io.prefetchHits(), 0u);  // not lent to this evaluator: decoded synchronously

    Evaluator with(test::testBackend());
    Loan<imageio::AsyncIO> loan(with.services(), &io);
    ASSERT_TRUE(with.evaluate(g).ok());
    EXPECT_EQ(io.prefetchHits(), 1u);
    auto img = with.read({"plate"});
    ASSERT_TRUE(img.ok());
    EXPECT_FLOAT_EQ(img->pixels[0], 0.5f);
    fs::remove_all(dir);
}
