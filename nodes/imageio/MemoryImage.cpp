// The in-memory image store and the `image` node that reads it (see MemoryImage.h).
#include "nodes/imageio/MemoryImage.h"

#include <cstdio>
#include <map>
#include <mutex>

#include "core/Hash.h"
#include "nodes/Nodes.h"

namespace gouache {

namespace memimage {

namespace {

std::mutex& storeMutex() {
    static std::mutex m;
    return m;
}

std::map<std::string, std::shared_ptr<const ImageF>>& store() {
    static std::map<std::string, std::shared_ptr<const ImageF>> s;
    return s;
}

}  // namespace

std::string put(ImageF image) {
    Hasher h;
    h.str("gouache-memory-image").i64(image.width).i64(image.height);
    h.bytes(image.pixels.data(), image.pixels.size() * sizeof(float));
    char key[64];
    std::snprintf(key, sizeof key, "%016llx-%dx%d", static_cast<unsigned long long>(h.digest()), image.width,
                  image.height);
    std::lock_guard lock(storeMutex());
    auto& slot = store()[key];
    if (!slot) slot = std::make_shared<const ImageF>(std::move(image));
    return key;
}

std::shared_ptr<const ImageF> find(const std::string& key) {
    std::lock_guard lock(storeMutex());
    auto it = store().find(key);
    return it == store().end() ? nullptr : it->second;
}

bool forget(const std::string& key) {
    std::lock_guard lock(storeMutex());
    return store().erase(key) > 0;
}

void forgetAll() {
    std::lock_guard lock(storeMutex());
    store().clear();
}

}  // namespace memimage

namespace {

// The registry-wide tests' image: a smooth premultiplied gradient, put in the store when the type
// is registered, so `image` has something to read wherever the type exists.
std::string exerciseKey() {
    ImageF img(48, 40);
    for (int y = 0; y < img.height; ++y)
        for (int x = 0; x < img.width; ++x) {
            float* p = img.at(x, y);
            const float a = 0.25f + 0.75f * float(y) / float(img.height - 1);
            p[0] = a * float(x) / float(img.width - 1), p[1] = a * 0.5f, p[2] = a * (1.0f - p[0] / a), p[3] = a;
        }
    return memimage::put(std::move(img));
}

Result<std::shared_ptr<const ImageF>> imageOf(const ParamSet& p) {
    const std::string& key = p.getString("key");
    auto img = memimage::find(key);
    if (!img)
        return Error(ErrorKind::InvalidGraph,
                     key.empty() ? "no image set: an image node's pixels are set from the API (Python: "
                                   "Graph.set_image), not from a graph file"
                                 : "no image '" + key +
                                       "' in this process: an image node's pixels live in the process that set "
                                       "them (Python: Graph.set_image); a graph file cannot carry them")
            .about("key");
    return img;
}

}  // namespace

void registerMemoryImageNode(NodeRegistry& registry) {
    NodeType t;
    t.name = "image";
    t.family = "image";
    t.description =
        "Pixels set from the API (Python's Graph.set_image): premultiplied RGBA held in memory, named by "
        "their content (output: the image's size)";
    t.params = {
        stringParam("key", "", "the image's content key, set by the API when it stores the pixels (\"<hash>-WxH\")")};
    t.toleranceFloat = 0;       // uploaded as they are
    t.toleranceHalf = 0x1p-11;  // rounded to half on upload
    t.outputSizes = [](const SizeContext& c) -> Result<std::vector<Size>> {
        auto img = imageOf(c.params);
        if (!img.ok()) return img.error();
        return std::vector<Size>{(*img)->size()};
    };
    t.gpu = [](NodeGpuContext& c) -> Status {
        auto img = imageOf(c.params());
        if (!img.ok()) return img.error();
        return c.upload(c.output(), **img);
    };
    t.cpu = [](const NodeCpuContext& c) -> Result<std::vector<ImageD>> {
        auto img = imageOf(c.params);
        if (!img.ok()) return img.error();
        return std::vector<ImageD>{(*img)->cast<double>()};
    };
    t.exercise.params = {{"key", exerciseKey()}};
    registry.add(std::move(t));
}

}  // namespace gouache
