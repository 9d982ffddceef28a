// Image files on disk: headers, pixels in, pixels out. The one place that knows file formats.
//
// These codecs stand behind this interface, chosen so that a process loads only what its files need:
//  * EXR through OpenEXR directly (core/ExrFile.cpp): multi-part, layers, data/display windows,
//    per-channel types, luminance/chroma and luminance-only files, mip/rip level 0, deep refused.
//    OpenEXR loads in a few milliseconds.
//  * TIFF through libtiff (core/TiffFile.cpp) for one-image strip files of 8/16-bit or float
//    RGB(A)/grey(+alpha); other TIFFs go to the module below.
//  * PNG through libpng (core/PngFile.cpp), every PNG; JPEG through libjpeg (core/JpegFile.cpp),
//    grey and RGB files.
//  * What is left (CMYK JPEGs, the TIFFs above) through OpenImageIO in a separate module,
//    libgouache_oiio.so, loaded with dlopen on first use. Debian's OpenImageIO pulls in 263 shared
//    libraries (~0.3 s per process), so `--version`, `validate`, `plan` and an EXR-only render
//    never pay for it.
//
// The shared contract: pixels are interleaved, row 0 the top row of the data window, channels in
// the order of ImagePart::channels. Reads convert to float or double as OpenImageIO does
// (integers normalised to [0, 1]; EXR's 32-bit UINT channels keep their integer values). Writes
// take float and convert to each channel's stored type (integers clamped and rounded). Errors are
// one line, naming the file the caller gave.
#pragma once

#include <algorithm>
#include <condition_variable>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <limits>
#include <memory>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

namespace gouache::imagefile {

// The largest image side any file may claim, stored or displayed (a texture's limit on every
// device Gouache knows is at most this; graph/Plan.cpp refuses larger outputs the same way).
constexpr int kMaxImageSide = 65536;

enum class PixelType : int { Unknown, UInt8, Int8, UInt16, Int16, UInt32, Int32, Half, Float, Double };

const char* pixelTypeName(PixelType t);
bool isSmallInteger(PixelType t);  // 8 or 16 bits: what sRGB-encoded files store

// Rows of a part's pixels that arrive top-down while it is written (a readback in bands, so that
// encoding overlaps it). A codec reads rows [0, y) only after waitFor(y) returned true (false:
// the producer failed, no more rows will come, and the write fails), finds row y at row(y), and
// says with release(y) that it will not read rows [0, y) again. Over a ring (setRing) the
// producer reuses released rows, so an image of any height passes through a few MiB; a codec
// that streams (ImageCodec::streams) reads each row once, in order, and a strip or chunk never
// straddles the ring's end (its row count divides the ring's). Without a ring, row y is at
// base + y·rowBytes. The rows hold floats, or half bits where the part says so
// (ImagePart::halfPixels). Header-only: the OpenImageIO module uses it too.
class RowsReady {
public:
    RowsReady(void* base, std::size_t rowBytes) : base_(static_cast<unsigned char*>(base)), rowBytes_(rowBytes) {}
    // Row y at base + (y mod ringRows)·rowBytes.
    void setRing(int ringRows) { ringRows_ = ringRows; }
    int ringRows() const { return ringRows_; }
    const void* rowData(int y) const { return base_ + std::size_t(ringRows_ > 0 ? y % ringRows_ : y) * rowBytes_; }
    const float* row(int y) const { return static_cast<const float*>(rowData(y)); }
    const std::uint16_t* halfRow(int y) const { return static_cast<const std::uint16_t*>(rowData(y)); }
    void* rowForWriting(int y) { return base_ + std::size_t(ringRows_ > 0 ? y % ringRows_ : y) * rowBytes_; }

    // Producer side.
    void publish(int rows) {
        update([&] { rows_ = std::max(rows_, rows); });
    }
    void fail() {
        update([&] { failed_ = true; });
    }
    // Waits until rows [0, end) can be written: over a ring, until the rows they overwrite were
    // released. False: the consumer gave up (released everything before the end) — stop.
    bool waitForRoom(int end) {
        std::unique_lock<std::mutex> lock(mutex_);
        if (ringRows_ <= 0) return !abandoned_;
        cv_.wait(lock, [&] { return abandoned_ || released_ >= end - ringRows_; });
        return !abandoned_;
    }

    // Consumer side.
    bool waitFor(int rows) const {
        std::unique_lock<std::mutex> lock(mutex_);
        cv_.wait(lock, [&] { return failed_ || rows_ >= rows; });
        return rows_ >= rows;
    }
    void release(int rows) {
        update([&] { released_ = std::max(released_, rows); });
    }
    // The consumer is done (written or failed): the producer never waits for it again.
    void abandon() {
        update([&] { abandoned_ = true; });
    }

private:
    template <class F>
    void update(F&& change) {
        {
            std::lock_guard<std::mutex> lock(mutex_);
            change();
        }
        cv_.notify_all();
    }

    unsigned char* base_;
    std::size_t rowBytes_;
    int ringRows_ = 0;
    mutable std::mutex mutex_;
    mutable std::condition_variable cv_;
    int rows_ = 0, released_ = 0;
    bool failed_ = false, abandoned_ = false;
};

// One part (subimage) of a file: what `read` needs to choose channels, and what a writer stores.
struct ImagePart {
    std::string name;  // a multi-part EXR's part name; empty otherwise
    // Data window (the stored pixels) and display window, in pixels.
    int x = 0, y = 0, width = 0, height = 0;
    int fullX = 0, fullY = 0, fullWidth = 0, fullHeight = 0;
    std::vector<std::string> channels;
    std::vector<PixelType> channelTypes;  // one per channel
    PixelType type = PixelType::Float;    // the part's type: the channels' own when they agree, else the widest
    int alpha = -1;                       // index of the alpha channel, -1: none
    bool unassociated = false;            // colour is stored straight (PNG, unassociated TIFF)
    bool deep = false;
    int depth = 1;  // > 1: a volume
    // String metadata: read from the file; on writing, stored in its header.
    std::vector<std::pair<std::string, std::string>> attributes;
    std::string compression;  // writing: "" (the format's default), "zip", "dwaa:45", ...
    // Writing: set when the pixels are still arriving (see RowsReady); unset, every row is there.
    RowsReady* rows = nullptr;
    // Writing: the pixels are the channels' half bits (IEEE binary16), not floats: only for a
    // codec whose takesHalf() says so, every channel stored as half, values written as they are.
    bool halfPixels = false;
    // Writing: the pixels are the channels' stored bytes (8-bit files), for a codec whose
    // takesBytes() says so: the caller did the rounding (storedInteger), the codec copies.
    bool bytePixels = false;
    bool rowsArrived(int y) const { return !rows || rows->waitFor(y); }

    int channelIndex(const std::string& n) const {
        for (std::size_t c = 0; c < channels.size(); ++c)
            if (channels[c] == n) return int(c);
        return -1;
    }
    std::string attribute(const std::string& n) const {  // empty when absent
        for (const auto& [k, v] : attributes)
            if (k == n) return v;
        return {};
    }
    bool mixedTypes() const {
        for (PixelType t : channelTypes)
            if (t != channelTypes.front()) return true;
        return false;
    }
};

// An open file, headers read; pixels on request.
class ImageReader {
public:
    virtual ~ImageReader() = default;
    virtual const std::vector<ImagePart>& parts() const = 0;
    // Channels [begin, end) of part `part` (level 0) into `out` (width × height × (end − begin)
    // values of `as`, Float or Double). False with error() set on failure. Where readsHalf(),
    // `as` may also be Half when every channel asked for is stored as half: the stored 16-bit
    // patterns, unconverted (half the bytes, and a half texture takes them as they are).
    // Where readsBytes(), `as` may be UInt8 when every channel asked for is stored as 8-bit: the
    // stored bytes (a quarter of float's, decoded on the GPU: gpu::Backend::uploadRgba8).
    virtual bool read(int part, int begin, int end, PixelType as, void* out) = 0;
    // Rows [y0, y1) of the same (full width, as Float), for a tile that needs only those: false
    // without error() where the reader cannot (the caller then reads the whole part).
    virtual bool readRows(int part, int begin, int end, int y0, int y1, float* out) {
        (void)part, (void)begin, (void)end, (void)y0, (void)y1, (void)out;
        return false;
    }
    virtual bool readsHalf() const { return false; }
    virtual bool readsBytes() const { return false; }
    virtual std::string error() const = 0;
    // When the file stores part `part` exactly as interleaved RGBA float rows, top row first, in
    // this machine's byte order and uncompressed (the channels R, G, B, A in that order): those
    // bytes, mapped read-only (and pre-faulted), with what keeps the mapping alive. Else null.
    struct Mapped {
        const void* pixels = nullptr;  // any alignment (TIFF strips may start at any byte)
        std::shared_ptr<const void> mapping;
    };
    virtual Mapped mapRgbaFloat(int part) { return {}; }
};

// A family of formats. Implemented by the EXR codec and the OpenImageIO module.
class ImageCodec {
public:
    virtual ~ImageCodec() = default;
    virtual std::unique_ptr<ImageReader> open(const std::string& path, std::string& error) = 0;
    // Writes every part (one unless the format holds several) to `path`, whose extension picks
    // the format; pixels[i] holds part i's channels as float (half bits where parts[i].halfPixels).
    // The file is written where asked: atomicity (temporary + rename) is the caller's.
    virtual bool write(const std::string& path, const std::vector<ImagePart>& parts,
                       const std::vector<const void*>& pixels, std::string& error) = 0;
    // Whether write() takes this part's pixels as half bits (ImagePart::halfPixels): a half file
    // from a half texture, with no conversion on either side.
    virtual bool takesHalf(const ImagePart& part) const {
        (void)part;
        return false;
    }
    // Whether write() takes this part's pixels as its stored bytes (ImagePart::bytePixels).
    virtual bool takesBytes(const ImagePart& part) const {
        (void)part;
        return false;
    }
    // What the format of `path`'s extension can store. False with error() for an unknown one.
    virtual bool formatSupports(const std::string& path, const std::string& feature, bool& supported,
                                std::string& error) = 0;
    // Whether write() reads this part's rows once each, in order, through ImagePart::rows (so a
    // ring of rows is enough, see RowsReady). Others need the whole image at the pixels pointer.
    virtual bool streams(const std::string& path, const ImagePart& part) const {
        (void)path;
        (void)part;
        return false;
    }
};

// What a file's first bytes say it is (extensions lie): the magic numbers of the formats Gouache
// reads. Unopened: the file cannot be opened (the reader then says why). Header-only: the
// OpenImageIO module uses it too.
enum class FileFormat { Exr, Tiff, Png, Jpeg, Other, Unopened };
inline FileFormat sniffFormat(const std::string& path) {
    std::FILE* f = std::fopen(path.c_str(), "rb");
    if (!f) return FileFormat::Unopened;
    unsigned char m[8] = {};
    const std::size_t n = std::fread(m, 1, sizeof m, f);
    std::fclose(f);
    static const unsigned char png[8] = {0x89, 'P', 'N', 'G', 0x0d, 0x0a, 0x1a, 0x0a};
    if (n >= 4 && m[0] == 0x76 && m[1] == 0x2f && m[2] == 0x31 && m[3] == 0x01) return FileFormat::Exr;
    if (n >= 4 && ((m[0] == 'I' && m[1] == 'I' && (m[2] == 42 || m[2] == 43) && m[3] == 0) ||
                   (m[0] == 'M' && m[1] == 'M' && m[2] == 0 && (m[3] == 42 || m[3] == 43))))
        return FileFormat::Tiff;
    if (n >= 8 && std::memcmp(m, png, 8) == 0) return FileFormat::Png;
    if (n >= 3 && m[0] == 0xff && m[1] == 0xd8 && m[2] == 0xff) return FileFormat::Jpeg;
    return FileFormat::Other;
}

// A float as every codec stores it in an integer channel (OpenImageIO's rule): scaled, rounded
// half away from zero, clamped, NaN as 0. Branch-free (selects only), so that loops vectorise.
template <class T>
T storedInteger(float v) {
    constexpr float maxv = float(std::numeric_limits<T>::max());
    float s = v * maxv;
    s += s < 0 ? -0.5f : 0.5f;
    s = s == s ? s : 0.0f;
    s = std::clamp(s, 0.0f, maxv);
    return T(s);
}

// A stored integer as every reader hands it on (OpenImageIO's rule): scaled to [0, 1] in float,
// v · (1 / max); a double read takes that float as it is. The GPU's 8-bit decode table uses it
// too, so that both give the same values.
template <class T>
float normalisedInteger(T v) {
    constexpr float scale = 1.0f / float(std::numeric_limits<T>::max());
    return float(v) * scale;
}

// Every channel of the part stored as 8-bit (what takesBytes asks of a part).
inline bool storesBytes(const ImagePart& p) {
    for (std::size_t c = 0; c < p.channels.size(); ++c)
        if ((c < p.channelTypes.size() ? p.channelTypes[c] : p.type) != PixelType::UInt8) return false;
    return !p.channels.empty();
}

// For the codecs that take floats only: true, with `error` set, when a part says halfPixels.
inline bool refusesHalfPixels(const std::string& path, const std::vector<ImagePart>& parts, std::string& error) {
    for (const ImagePart& p : parts)
        if (p.halfPixels) {
            error = path + ": this format's writer takes float pixels, not half";
            return true;
        }
    return false;
}

// Opens a file with the codec its first bytes call for (EXR's magic number: OpenEXR; TIFF's:
// libtiff, falling back to the module; anything else: the OpenImageIO module). Null with `error` set when it cannot be
// opened.
std::unique_ptr<ImageReader> openImage(const std::string& path, std::string& error);

// The codec that writes files with `path`'s extension (.exr: OpenEXR), or null with `error` set
// when the OpenImageIO module is needed and cannot be loaded.
ImageCodec* codecForWriting(const std::string& path, std::string& error);

ImageCodec& exrCodec();

// A tiled image file written region by region as the regions finish (tiled evaluation: the
// image is never whole in memory): a tiled EXR of one or more parts (core/ExrFile.cpp: tiles of
// `tileSide`² in random-Y line order, so each region's tiles go to disk as they come and OpenEXR
// buffers none; float pixels are converted to the part's half channels by OpenEXR; several parts:
// a multi-part file, each part named) or a one-part tiled TIFF (core/TiffFile.cpp: tiles of
// `tileSide`², a multiple of 16 as TIFF requires, each encoded as it arrives; 8, 16-bit or float
// samples, the layouts tiledWriterSupports names). Each part is as for ImageCodec::write():
// channels, types, compression, windows, attributes; part.rows and part.halfPixels are not used.
// Every part has the first's size. The file is written where asked (atomicity is the caller's)
// and every write and the close are checked.
class TiledImageWriter {
public:
    virtual ~TiledImageWriter() = default;
    // By `path`'s extension (.exr, .tif, .tiff). Null with `error` set when the format has no
    // tiled writer here for these parts, the file cannot be created or a header is refused.
    static std::unique_ptr<TiledImageWriter> create(const std::string& path, const std::vector<ImagePart>& parts,
                                                    int tileSide, std::string& error);
    static std::unique_ptr<TiledImageWriter> create(const std::string& path, const ImagePart& part, int tileSide,
                                                    std::string& error) {
        return create(path, std::vector<ImagePart>{part}, tileSide, error);
    }
    // Pixels [x, x + w) × [y, y + h) of part `part`'s data window (0, 0 at its corner) as floats,
    // the part's channels interleaved, rows `rowFloats` apart. x and y are multiples of the tile
    // side; w and h are too, or reach the image's right and bottom edges. Each tile of each part
    // is written once.
    virtual bool writePartRegion(std::size_t part, int x, int y, int w, int h, const float* pixels,
                                 std::size_t rowFloats, std::string& error) = 0;
    bool writeRegion(int x, int y, int w, int h, const float* pixels, std::size_t rowFloats, std::string& error) {
        return writePartRegion(0, x, y, w, h, pixels, rowFloats, error);
    }
    // Every tile of every part written: the file is complete and closed. False with `error` otherwise.
    virtual bool finish(std::string& error) = 0;
};
// Whether a readRows ask of a one-part reader (PNG, JPEG) names part 0, a span of its channels
// and a non-empty range of its rows.
inline bool rowsAskFits(const ImagePart& p, int part, int begin, int end, int y0, int y1) {
    return part == 0 && begin >= 0 && end <= int(p.channels.size()) && begin < end && y0 >= 0 && y1 <= p.height &&
           y0 < y1;
}

// Whether a file named `path` is read by a reader that reads rows (ImageReader::readRows: EXR,
// TIFF, PNG and JPEG, by extension), so a tile decodes only its rows (others are decoded whole,
// and so is an interlaced PNG).
bool readsRowsByName(const std::string& path);
// Whether TiledImageWriter::create takes these parts for `path` (an EXR of any number of parts;
// a TIFF of one part of 1, 3 or 4 channels, alpha last, 8, 16-bit or float, none/zip/lzw/packbits).
bool tiledWriterSupports(const std::string& path, const std::vector<ImagePart>& parts);
inline bool tiledWriterSupports(const std::string& path, const ImagePart& part) {
    return tiledWriterSupports(path, std::vector<ImagePart>{part});
}
std::unique_ptr<TiledImageWriter> createTiledExr(const std::string& path, const std::vector<ImagePart>& parts,
                                                 int tileSide, std::string& error);
std::unique_ptr<TiledImageWriter> createTiledTiff(const std::string& path, const ImagePart& part, int tileSide,
                                                  std::string& error);
// PNG through libpng (core/PngFile.cpp): every PNG, read and written.
ImageCodec& pngCodec();
// An 8-bit RGBA PNG in memory (sRGB chunk, zlib level 6), for pages that embed images
// (`render --report`); false with `error` when libpng fails.
bool encodePngRgba8(int width, int height, const unsigned char* rgba, std::vector<unsigned char>& png,
                    std::string& error);
// JPEG through libjpeg (core/JpegFile.cpp): grey and RGB files; CMYK/YCCK go to the module.
ImageCodec& jpegCodec();
// TIFF through libtiff for the layouts pipelines use (core/TiffFile.cpp), the module for the rest.
ImageCodec& tiffCodec();
// The native TIFF reader alone: null with an empty `error` when it declines the file's layout
// (separate planes, palettes, several directories, ...; tiffCodec() then asks the module).
std::unique_ptr<ImageReader> openTiffNative(const std::string& path, std::string& error);
// Whether the native TIFF writer stores these parts (else the OpenImageIO module does).
bool tiffNativeWrites(const std::vector<ImagePart>& parts);
// The native JPEG reader alone: null with an empty `error` when it declines the file (CMYK,
// YCCK: jpegCodec() then asks the module).
std::unique_ptr<ImageReader> openJpegNative(const std::string& path, std::string& error);
// The OpenImageIO module, loaded on first call; null with `error` when it cannot be found.
// Searched for as $GOUACHE_OIIO_MODULE (when set, the only place), else beside the executable, in
// ../lib/gouache from it, in the build tree and in the install prefix it was configured with.
ImageCodec* oiioCodec(std::string& error);
bool oiioModuleLoaded();  // whether this process has loaded OpenImageIO (render --stats says)

}  // namespace gouache::imagefile

// The module's one entry point (C linkage, looked up with dlsym).
extern "C" gouache::imagefile::ImageCodec* gouache_oiio_codec_v1();
