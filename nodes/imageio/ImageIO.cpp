// The image family: `read` (a file → one premultiplied RGBA value) and `write` (a sink that
// encodes its input into a file, atomically).
//
// Colour and alpha conventions
// ----------------------------
// Inside Gouache every value is linear, premultiplied (associated) RGBA, row 0 = top row. Files
// are converted at the boundary, and only there:
//
//  * Reading. Files are read through core/ImageFile.h (EXR by OpenEXR, the rest by OpenImageIO
//    with the hint oiio:UnassociatedAlpha=1), which hands back the stored numbers untouched:
//    straight colour for PNG and unassociated TIFF (ImagePart::unassociated), premultiplied colour
//    for EXR and associated TIFF.
//      - transfer "srgb" (the default for uint8/uint16 files) decodes the exact piecewise sRGB
//        curve on straight colour: straight files are decoded and then premultiplied; files that
//        are already premultiplied are un-premultiplied, decoded and re-premultiplied (pixels
//        with alpha <= 0 are decoded as they are, so additive light survives).
//      - transfer "linear" (the default for half/float files) leaves colour as stored; straight
//        files are premultiplied, premultiplied files (EXR) are passed through bit for bit.
//  * Writing. The input is premultiplied linear.
//      - Integer datatypes (except in EXR, which is premultiplied by definition) and PNG store
//        straight alpha: colour is un-premultiplied (alpha <= 0 gives colour 0), sRGB-encoded
//        when transfer is srgb, and the part is marked unassociated so that OIIO does not
//        un-premultiply a second time. Clamping and rounding to the integer type happen in
//        the codec's conversion (OpenImageIO's).
//      - Half/float in EXR, TIFF and the like store premultiplied values unchanged (an explicit
//        transfer=srgb encodes the un-premultiplied colour and re-premultiplies it).
//      - Formats without alpha (JPEG) get 3 channels holding the premultiplied colour, i.e. the
//        image composited over black, which is what a viewer shows for the premultiplied value;
//        un-premultiplying first would turn soft edges into hard opaque fringes.
//
// The fp64 reference of `read` is the very float image the GPU path uploads, converted to
// double: the file is the truth, and this keeps toleranceFloat at 0 (the arithmetic itself is
// done in double precision and rounded once to float).
//
// The family's files: Read.cpp, Write.cpp, WriteLayers.cpp (the types), WriteFile.{h,cpp} (what
// the writers share), Colourspace.{h,cpp} (OCIO at the boundary), FileErrors.h, AsyncIO (I/O
// threads for sequences), SrgbToBytes (8-bit encodes).
#include "nodes/Nodes.h"
#include "nodes/imageio/ImageIOTypes.h"

namespace gouache {

void registerMemoryImageNode(NodeRegistry& registry);  // nodes/imageio/MemoryImage.cpp: image

void registerImageIONodes(NodeRegistry& registry) {
    registerMemoryImageNode(registry);
    registry.add(imageio::makeReadType());
    registry.add(imageio::makeWriteType());
    registry.add(imageio::makeWriteLayersType());
}

}  // namespace gouache
