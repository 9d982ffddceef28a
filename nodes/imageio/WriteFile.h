// What `write` and `write_layers` share (nodes/imageio/WriteFile.cpp).
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "core/ImageFile.h"
#include "core/Result.h"
#include "graph/NodeType.h"

namespace gouache::imageio {

// A write decided before its pixels exist: the file, its codec, and what is stored.
struct PreparedWrite {
    std::string path, tmp, ext;
    imagefile::ImageCodec* codec = nullptr;
    imagefile::ImagePart spec;  // everything but the pixels
    // Stored: rgba (rgb where the format has no alpha), rgb, or y: the red channel alone, as one
    // grey channel (a height map, a mask, a noise).
    int channels = 4;
    bool srgb = false, straight = false;
    std::string colorspace;  // the OCIO conversion, done in double on a copy
    // The given pixels go to the codec as they are (premultiplied RGBA in EXR or float TIFF,
    // linear grey or RGB read back with just those channels); the codec converts to the file's
    // type (half) on its own, the same bits as a float copy would give.
    bool passthrough(int sourceChannels) const {
        return channels == sourceChannels && !straight && !srgb && colorspace.empty();
    }
    // And the codec reads them once each, in order: a ring of rows will do (RowsReady).
    bool streams(int sourceChannels) const { return passthrough(sourceChannels) && codec->streams(tmp, spec); }
    // And it takes them as half bits (a half EXR): a half texture is read back as it is, half
    // the bytes of float and no conversion on either side (the same file: half → float → half is exact).
    bool takesHalf(int sourceChannels) const { return passthrough(sourceChannels) && codec->takesHalf(spec); }
};

class SrgbToBytes;
// How a converting write (not passthrough) turns premultiplied linear RGBA into the values its
// file stores, per pixel: un-premultiplied where the file is straight, the sRGB curve where
// asked (runWrite's rule; a colour space is converted before, in double). The tiled writer
// (render --tile) stores rows of a tile through it: the untiled file's values.
class StoredValues {
public:
    explicit StoredValues(const PreparedWrite& w);
    // v: the pixel in; its first w.channels values are the stored ones out.
    void pixel(double v[4]) const;
    // `rows` rows of `width` pixels of `sourceChannels` floats (RGBA where a colour space
    // converts) into w.channels floats per pixel at `out`, the colour space converted first.
    Status rows(const float* in, int width, int rows, int sourceChannels, float* out, const GraphSettings& settings,
                const std::string& baseDir) const;
    const SrgbToBytes* srgbBytes() const { return srgbBytes_.get(); }

private:
    const PreparedWrite& w_;
    std::shared_ptr<SrgbToBytes> srgbBytes_;  // 8-bit sRGB straight or alpha-less: exact bytes, no pow
};

// The pixels a write encodes: `channels` interleaved floats per pixel (the first of RGBA), row 0
// at the top, at `data`; or, with `rows` set, rows that are still arriving (a banded readback,
// maybe through a ring: RowsReady), every read waiting for its rows, so that the conversion and
// the encoder overlap the readback. With `half`, half bits instead of floats, for a write that
// takesHalf().
struct PixelsToWrite {
    const void* data = nullptr;
    int width = 0, height = 0, channels = 4;
    imagefile::RowsReady* rows = nullptr;
    bool half = false;
};

// Where a one-frame write stages its readback: only the channels the file stores (all four where
// a colour conversion needs them), and where the codec writes rows once each, in order, a ring of
// four bands instead of an image-sized buffer. Bands are multiples of 32 rows, so a TIFF strip
// (32) or an EXR chunk (16, 1) never straddles the ring's end.
// A half texture bound for a half EXR is read back as half bits (half the bytes).
struct WriteStaging {
    int channels = 4;
    bool half = false;
    std::size_t rowBytes = 0;
    int bandRows = 0;
    int ringRows = 0;  // 0: the whole image
    std::size_t bytes = 0;
};

// The compression a write asks for must be one its file's format has, with a level in range:
// a PNG asked for "piz", a TIFF for "rle", or zip:99 used to be written with something else.
// The formats write stores: those whose encoders Gouache drives and checks (OpenEXR, libtiff,
// libpng and libjpeg through OpenImageIO). Others are refused at validation: OpenImageIO's other
// writers are not held to the same checks (its JPEG 2000 writer leaves a file that does not open
// for images under 32 pixels and reports success).
Status checkWritableFormat(const std::string& path);
Status checkCompressionForFormat(const ParamSet& ps);
ParamSpec compressionParam(std::string def, bool exrOnly, std::string description);
std::string extensionOf(const std::string& path);

// The header attributes every Gouache EXR (and TIFF, ...) carries: the engine version and the
// content hash of what was written (hex, as `gouache plan` prints hashes), so a file can be traced
// back to the graph state that made it.
// DateTime is deterministic (core/DateStamp.h: $SOURCE_DATE_EPOCH, else 1970:01:01 00:00:00) so
// that the same graph gives the same bytes; OIIO would otherwise stamp the current time.
void stampHeader(imagefile::ImagePart& spec, const std::string& graphHash);

// The data window's place in the display window (`origin`, `display_size`): where the written
// rect sits in the full frame, as a renderer's crop or a compositor's bounding box is stored.
// OpenEXR keeps it (dataWindow / displayWindow); the other formats store the rect alone.
std::vector<ParamSpec> windowParams();
Status checkWindowParams(const ParamSet& ps);

// Sets the spec's data window origin and display window from the params (EXR only).
void applyWindow(imagefile::ImagePart& spec, const ParamSet& ps, const std::string& ext);

// Checks the destination folder (never created behind the user's back) and that the path is no folder.
Status checkOutputPath(const std::string& path);
Result<PreparedWrite> prepareWrite(const ParamSet& ps, const GraphSettings& settings, const std::string& baseDir,
                                   const std::string& graphHash, Size size);

// Commits the temporary, or on any failure removes it (and its registration).
Status runWrite(const PreparedWrite& w, const PixelsToWrite& src, const GraphSettings& settings,
                const std::string& baseDir);
WriteStaging stagingFor(const PreparedWrite& w, Size size, gpu::Format textureFormat);

// A write_layers node's file decided before its pixels exist (nodes/imageio/WriteLayers.cpp):
// the parts (one with every channel, or one per layer with `multipart`) and, per part and
// channel, the input port (0: in, N: layerN) and the RGBA component it stores.
struct LayerChannel {
    int port = 0;
    int component = 0;
};
struct PreparedLayers {
    std::string path, tmp;
    std::vector<imagefile::ImagePart> parts;
    std::vector<std::vector<LayerChannel>> sources;  // per part, per channel
    std::string colorspace;                          // the OCIO conversion of colourPorts
    std::vector<int> colourPorts;                    // the ports holding colour (in, rgb and rgba layers)
};
// `connected`: per port (in, layer1..); `size`: every connected input's.
Result<PreparedLayers> prepareLayers(const ParamSet& ps, const GraphSettings& settings, const std::string& baseDir,
                                     const std::vector<bool>& connected, Size size, const std::string& graphHash);
// The content hash a write_layers node stamps into its file: of its inputs' hashes in port
// order (0 for a port not connected), every port from in to layer8.
std::string layersHashOf(const std::vector<std::uint64_t>& inputHashes);
inline constexpr int kWriteLayersPorts = 9;  // in, layer1..layer8

}  // namespace gouache::imageio
