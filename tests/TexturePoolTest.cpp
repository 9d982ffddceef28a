// gpu/TexturePool.h with counted create/destroy functions, no GL: textures reused by size and
// format, trim, and the capacity a tiled render sets (Backend::setPoolCapacity).
#include <gtest/gtest.h>

#include <set>

#include "gpu/TexturePool.h"

using namespace gouache;
using gouache::gpu::Format;
using gouache::gpu::TexturePool;
using gouache::gpu::TextureRef;

namespace {

struct Counted {
    std::uint32_t next = 1;
    std::set<std::uint32_t> alive;
    TexturePool pool{[this](Size s, Format f) -> Result<TextureRef> {
                         TextureRef t;
                         t.id = next++;
                         t.size = s;
                         t.format = f;
                         alive.insert(t.id);
                         return t;
                     },
                     [this](TextureRef t) { alive.erase(t.id); }};
};

constexpr std::size_t kMiB = std::size_t(1) << 20;

}  // namespace

TEST(TexturePool, ReusesBySizeAndFormatAndTrims) {
    Counted c;
    auto a = c.pool.acquire({512, 512}, Format::RGBA32F);  // 4 MiB
    ASSERT_TRUE(a.ok());
    c.pool.release(*a);
    auto b = c.pool.acquire({512, 512}, Format::RGBA32F);
    EXPECT_EQ(b->id, a->id) << "the free texture of that key";
    auto h = c.pool.acquire({512, 512}, Format::RGBA16F);
    EXPECT_NE(h->id, a->id) << "another format is another key";
    c.pool.release(*b);
    c.pool.release(*h);
    EXPECT_EQ(c.pool.freeBytes(), 6 * kMiB);
    c.pool.trim(3 * kMiB);
    EXPECT_LE(c.pool.freeBytes(), 3 * kMiB);
    EXPECT_LE(c.alive.size(), 1u);
    c.pool.trim(0);
    EXPECT_EQ(c.alive.size(), 0u);
}

// Tiles whose regions differ in size: without a cap each set stays pooled beside the next; with
// one, a texture the pool must create first destroys free ones (the largest first) until live +
// free fit, so a tile's textures replace the last tile's.
TEST(TexturePool, ACapacityReplacesFreeTexturesOfOtherSizes) {
    for (bool capped : {false, true}) {
        Counted c;
        // Each tile takes side² and side × side/2 floats (6 MiB at 512, 6.4 MiB at 528).
        if (capped) c.pool.setCapacity(6 * kMiB + kMiB / 2);
        for (int tile = 0; tile < 3; ++tile) {
            const int side = 512 + 8 * tile;  // a new size every tile
            auto x = c.pool.acquire({side, side}, Format::RGBA32F);
            auto y = c.pool.acquire({side, side / 2}, Format::RGBA32F);
            ASSERT_TRUE(x.ok() && y.ok());
            c.pool.release(*x);
            c.pool.release(*y);
        }
        const std::size_t pooled = c.pool.liveBytes() + c.pool.freeBytes();
        if (capped) {
            EXPECT_LE(pooled, 6 * kMiB + kMiB / 2) << "live + free within the cap";
            EXPECT_EQ(c.alive.size(), 2u) << "the last tile's two textures";
        } else {
            EXPECT_EQ(c.alive.size(), 6u) << "every tile's textures kept";
        }
        // A live set larger than the cap is still served: the cap bounds only what is free.
        auto big = c.pool.acquire({2048, 2048}, Format::RGBA32F);  // 64 MiB
        ASSERT_TRUE(big.ok());
        if (capped) EXPECT_EQ(c.alive.size(), 1u) << "every free texture made room";
    }
}
