// The built-in node library. Each family lives in its own file and registers itself here.
#pragma once

#include "graph/NodeType.h"

namespace gouache {

// The registry with every built-in node type (built once, on first use).
const NodeRegistry& builtinNodes();
// Adds every built-in type to `registry` (tests build registries with extra types on top).
void registerBuiltinNodes(NodeRegistry& registry);

// One registration function per node family file; a new family adds one line here and one in
// registerBuiltinNodes().
void registerConstantNode(NodeRegistry& registry);  // nodes/Constant.cpp
void registerOverNode(NodeRegistry& registry);      // nodes/blend/Over.cpp
void registerImageIONodes(NodeRegistry& registry);  // nodes/imageio/: read, write, write_layers, image
// Host memory a one-frame `write` of an image of `size` stages its readback in (nodes/imageio/Write.cpp:
// the stored channels, through a ring of rows where the codec streams): what to prefault.
std::size_t writeStagingBytes(const ParamSet& params, const GraphSettings& settings, const std::string& baseDir,
                              Size size);
void registerNoiseNodes(NodeRegistry& registry);       // nodes/Noise.cpp
void registerFilterNodes(NodeRegistry& registry);      // nodes/filter/Filter.cpp
void registerBlendNodes(NodeRegistry& registry);       // nodes/blend/Blend.cpp
void registerColorNodes(NodeRegistry& registry);       // nodes/color/Color.cpp
void registerTransformNodes(NodeRegistry& registry);   // nodes/transform/Transform.cpp
void registerWatercolorNodes(NodeRegistry& registry);  // nodes/Watercolor.cpp
void registerGlazeNodes(NodeRegistry& registry);       // nodes/glaze/Glaze.cpp (Kubelka-Munk)
void registerRenderMixNodes(NodeRegistry& registry);   // nodes/rendermix/RenderMix.cpp
void registerBrushNodes(NodeRegistry& registry);       // nodes/brush/Brush.cpp
void registerCropNode(NodeRegistry& registry);         // nodes/transform/Crop.cpp
void registerResizeNode(NodeRegistry& registry);       // nodes/transform/Resize.cpp
void registerChannelNodes(NodeRegistry& registry);     // nodes/channel/: shuffle, premultiply, clamp, mix, switch
void registerExpressionNode(NodeRegistry& registry);   // nodes/expression/: the per-pixel expression language

}  // namespace gouache
