#include "nodes/Nodes.h"

namespace gouache {

void registerBuiltinNodes(NodeRegistry& r) {
    registerConstantNode(r);
    registerOverNode(r);
    registerImageIONodes(r);
    registerNoiseNodes(r);
    registerFilterNodes(r);
    registerBlendNodes(r);
    registerColorNodes(r);
    registerTransformNodes(r);
    registerWatercolorNodes(r);
    registerGlazeNodes(r);
    registerRenderMixNodes(r);
    registerBrushNodes(r);
    registerCropNode(r);
    registerResizeNode(r);
    registerChannelNodes(r);
    registerExpressionNode(r);
}

const NodeRegistry& builtinNodes() {
    static const NodeRegistry registry = [] {
        NodeRegistry r;
        registerBuiltinNodes(r);
        return r;
    }();
    return registry;
}

}  // namespace gouache
