#include "tests/TestNodes.h"

#include <random>

#include "nodes/Nodes.h"

namespace gouache::test {

ImageF patternImage(Size size, std::int64_t seed) {
    std::mt19937_64 rng(std::uint64_t(seed) * 7919 + 17);
    std::uniform_real_distribution<float> u(0.0f, 1.0f);
    ImageF img(size.width, size.height);
    for (int y = 0; y < size.height; ++y)
        for (int x = 0; x < size.width; ++x) {
            float a = u(rng);
            int pick = (x + 3 * y + int(seed)) % 7;
            if (pick == 0) a = 0.0f;
            if (pick == 1) a = 1.0f;
            float* p = img.at(x, y);
            for (int k = 0; k < 3; ++k) p[k] = u(rng) * a;  // premultiplied: colour ≤ alpha
            p[3] = a;
        }
    return img;
}

NodeType imageSourceType(std::string name, std::string description, std::function<ImageF(Size, const ParamSet&)> image,
                         std::vector<ParamSpec> params) {
    NodeType t;
    t.name = std::move(name);
    t.family = "test";
    t.description = std::move(description);
    t.params = std::move(params);
    t.toleranceFloat = 0;
    t.toleranceHalf = 0;
    t.gpu = [image](NodeGpuContext& c) -> Status { return c.upload(c.output(), image(c.output().size, c.params())); };
    t.cpu = [image](const NodeCpuContext& c) -> Result<std::vector<ImageD>> {
        return std::vector<ImageD>{image(c.outputSizes[0], c.params).cast<double>()};
    };
    return t;
}

const NodeRegistry& testNodes() {
    static const NodeRegistry registry = [] {
        NodeRegistry r;
        registerBuiltinNodes(r);
        NodeType t;
        t.name = "pattern";
        t.family = "test";
        t.description = "deterministic premultiplied RGBA noise (tests only)";
        t.params = {intParam("seed", 1, 0, 1e9, "random seed"), intParam("width", 0, 0, 4096, "0: graph width"),
                    intParam("height", 0, 0, 4096, "0: graph height")};
        t.toleranceFloat = 0;
        t.toleranceHalf = 5e-4;
        t.outputSizes = [](const SizeContext& c) -> Result<std::vector<Size>> {
            Size s = c.settings.size;
            if (auto w = c.params.getInt("width")) s.width = int(w);
            if (auto h = c.params.getInt("height")) s.height = int(h);
            return std::vector<Size>{s};
        };
        t.gpu = [](NodeGpuContext& c) -> Status {
            return c.upload(c.output(), patternImage(c.output().size, c.params().getInt("seed")));
        };
        t.cpu = [](const NodeCpuContext& c) -> Result<std::vector<ImageD>> {
            return std::vector<ImageD>{patternImage(c.outputSizes[0], c.params.getInt("seed")).cast<double>()};
        };
        r.add(std::move(t));
        return r;
    }();
    return registry;
}

namespace {
std::vector<ImageF>& pixelsImages() {
    static std::vector<ImageF> images;
    return images;
}
}  // namespace

std::int64_t addPixelsImage(ImageF image) {
    pixelsImages().push_back(std::move(image));
    return std::int64_t(pixelsImages().size() - 1);
}

const NodeRegistry& testNodesWithPixels() {
    static const NodeRegistry registry = [] {
        NodeRegistry r;
        for (const NodeType* t : testNodes().all()) r.add(*t);
        auto imageOf = [](const ParamSet& p) -> const ImageF& {
            return pixelsImages().at(std::size_t(p.getInt("index")));
        };
        NodeType t = imageSourceType("pixels", "a fixed test image (tests only)",
                                     [imageOf](Size, const ParamSet& p) { return imageOf(p); },
                                     {intParam("index", 0, 0, 1e6, "which image addPixelsImage registered")});
        t.outputSizes = [imageOf](const SizeContext& c) -> Result<std::vector<Size>> {
            return std::vector<Size>{imageOf(c.params).size()};
        };
        t.hashExtra = [imageOf](const ParamSet& ps, const GraphSettings&, const std::string&, Hasher& h) {
            const ImageF& img = imageOf(ps);
            h.bytes(img.pixels.data(), img.pixels.size() * sizeof(float));
        };
        r.add(std::move(t));
        return r;
    }();
    return registry;
}

}  // namespace gouache::test
