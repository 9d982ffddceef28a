// Test-only node types: `pattern`, a generator of deterministic premultiplied RGBA noise with the
// awkward values (alpha 0 and 1, zero colour) in it, so GPU-vs-reference tests see real data.
#pragma once

#include <functional>
#include <string>
#include <vector>

#include "graph/NodeType.h"

namespace gouache::test {

// The built-in nodes plus `pattern` (params: seed, width, height).
const NodeRegistry& testNodes();

// The pattern the node makes, in float (what the GPU gets) — the reference uses the same values.
ImageF patternImage(Size size, std::int64_t seed);

// A test-only source node type (family "test", exact tolerances): its output is image(size,
// params), uploaded on the GPU and the same values in the reference.
NodeType imageSourceType(std::string name, std::string description, std::function<ImageF(Size, const ParamSet&)> image,
                         std::vector<ParamSpec> params = {});

// testNodes() plus `pixels`: a fixed image the test registers with addPixelsImage (param
// `index`), exact in float (the reference sees the same floats), hashed by its content.
const NodeRegistry& testNodesWithPixels();
std::int64_t addPixelsImage(ImageF image);  // the `index` to give a `pixels` node

}  // namespace gouache::test
