// The image family's node types, one file each (Read.cpp, Write.cpp, WriteLayers.cpp), registered
// by nodes/imageio/ImageIO.cpp.
#pragma once

#include "graph/NodeType.h"
#include "nodes/imageio/AsyncIO.h"

namespace gouache::imageio {

NodeType makeReadType();
NodeType makeWriteType();
NodeType makeWriteLayersType();

}  // namespace gouache::imageio
