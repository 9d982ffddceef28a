// The TIFF codec (core/ImageFile.h) on libtiff, without OpenImageIO (which costs ~0.3 s of
// start-up per process; libtiff a few milliseconds).
//
// It takes the TIFFs a compositing pipeline writes and reads — one image, strips, contiguous
// samples, RGB(A) or grey(+alpha), 8/16-bit unsigned or 32-bit float, any compression libtiff
// decodes — and gives them exactly as OpenImageIO did: channels R,G,B(,A) or Y(,A), integers
// normalised as float(v) × (1 / max) in float (a double read too), alpha associated or not as ExtraSamples says.
// Anything else (tiles, planes, palettes, YCbCr, several directories, offsets, other depths, alpha not marked) is
// declined, and the OpenImageIO module reads it instead.
//
// Writing stores what OpenImageIO's TIFF writer stored: 32-row strips, deflate by default with
// the horizontal (integers) or floating-point predictor, ExtraSamples associated or not, top-left
// orientation, Software and DateTime; integers rounded half away from zero and clamped. It does
// not write OpenImageIO's EXIF sub-directory (ColorSpace = sRGB for integer files). Deflated
// 8/16-bit strips and tiles are coded on every core with libdeflate (deflatePredicted,
// readDeflatedStrips), libtiff writing and reading them raw; the rest goes through libtiff's codecs.
#include "core/ImageFile.h"

#include <libdeflate.h>

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <tiffio.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <cstring>
#include <limits>
#include <mutex>
#include <thread>
#include <vector>

#include "core/EveryCore.h"

namespace gouache::imagefile {

namespace {

// Messages from libtiff, per open file (no process-wide handler: the OpenImageIO module's libtiff
// use keeps its own).
struct Messages {
    std::string error;
};

int onError(TIFF*, void* user, const char* module, const char* fmt, va_list ap) {
    auto* m = static_cast<Messages*>(user);
    char buf[512];
    std::vsnprintf(buf, sizeof buf, fmt, ap);
    if (m && m->error.empty()) m->error = buf;
    (void)module;
    return 1;
}
int onWarning(TIFF*, void*, const char*, const char*, va_list) { return 1; }

TIFF* openTiff(const std::string& path, const char* mode, Messages& messages) {
    TIFFOpenOptions* opts = TIFFOpenOptionsAlloc();
    TIFFOpenOptionsSetErrorHandlerExtR(opts, onError, &messages);
    TIFFOpenOptionsSetWarningHandlerExtR(opts, onWarning, nullptr);
    TIFF* tif = TIFFOpenExt(path.c_str(), mode, opts);
    TIFFOpenOptionsFree(opts);
    return tif;
}

template <class T>
T field(TIFF* tif, ttag_t tag, T fallback) {
    T v = fallback;
    if (!TIFFGetField(tif, tag, &v)) return fallback;
    return v;
}

std::string stringField(TIFF* tif, ttag_t tag) {
    char* s = nullptr;
    if (!TIFFGetField(tif, tag, &s) || !s) return {};
    return s;
}

struct Layout {
    int width = 0, height = 0, spp = 0, bits = 0, rowsPerStrip = 0;
    bool tiled = false;  // tiles of tileWidth × tileHeight instead of strips
    int tileWidth = 0, tileHeight = 0;
    bool isFloat = false;
};

class TiffReader final : public ImageReader {
public:
    TiffReader(std::string path, TIFF* tif, std::unique_ptr<Messages> messages, ImagePart part, Layout layout)
        : path_(std::move(path)), tif_(tif), messages_(std::move(messages)), parts_{std::move(part)}, layout_(layout) {}
    ~TiffReader() override { TIFFClose(tif_); }

    const std::vector<ImagePart>& parts() const override { return parts_; }
    std::string error() const override { return error_; }

    Mapped mapRgbaFloat(int part) override {
        const Layout& L = layout_;
        if (part != 0 || L.tiled || !L.isFloat || L.spp != 4 || TIFFIsByteSwapped(tif_) ||
            field<std::uint16_t>(tif_, TIFFTAG_COMPRESSION, COMPRESSION_NONE) != COMPRESSION_NONE ||
            field<std::uint16_t>(tif_, TIFFTAG_PREDICTOR, PREDICTOR_NONE) != PREDICTOR_NONE)
            return {};
        // The strips must follow each other with no gap: then the file holds the image as one run.
        std::uint64_t* offsets = nullptr;
        std::uint64_t* counts = nullptr;
        if (!TIFFGetField(tif_, TIFFTAG_STRIPOFFSETS, &offsets) ||
            !TIFFGetField(tif_, TIFFTAG_STRIPBYTECOUNTS, &counts) || !offsets || !counts)
            return {};
        const std::uint64_t rowBytes = std::uint64_t(L.width) * 16;
        const tstrip_t strips = TIFFNumberOfStrips(tif_);
        std::uint64_t next = offsets[0];
        for (tstrip_t s = 0; s < strips; ++s) {
            const int rows = std::min(L.rowsPerStrip, L.height - int(s) * L.rowsPerStrip);
            if (rows <= 0 || offsets[s] != next || counts[s] != rowBytes * std::uint64_t(rows)) return {};
            if (counts[s] > UINT64_MAX - next) return {};  // a hostile offset near 2^64 must not wrap
            next += counts[s];
        }
        const int fd = ::open(path_.c_str(), O_RDONLY | O_CLOEXEC);
        if (fd < 0) return {};
        struct stat st {};
        if (fstat(fd, &st) != 0 || std::uint64_t(st.st_size) < next) {
            ::close(fd);
            return {};
        }
        // MAP_POPULATE: the page tables are filled here, on the thread that opens the file (an I/O
        // thread while EGL starts), not in the upload.
        void* base = mmap(nullptr, std::size_t(next), PROT_READ, MAP_PRIVATE | MAP_POPULATE, fd, 0);
        ::close(fd);
        if (base == MAP_FAILED) return {};
        const std::size_t length = std::size_t(next);
        std::shared_ptr<const void> keep(base, [length](const void* p) { munmap(const_cast<void*>(p), length); });
        return {static_cast<const char*>(base) + offsets[0], std::move(keep)};
    }

    bool read(int part, int begin, int end, PixelType as, void* out) override {
        return readRange(part, begin, end, as, out, 0, layout_.height);
    }

    // Only the strips that hold rows [y0, y1) are decoded.
    bool readRows(int part, int begin, int end, int y0, int y1, float* out) override {
        if (y0 < 0 || y1 > layout_.height || y0 >= y1) {
            error_ = path_ + ": rows " + std::to_string(y0) + ".." + std::to_string(y1) + " asked of a " +
                     std::to_string(layout_.height) + "-row image";
            return false;
        }
        return readRange(part, begin, end, PixelType::Float, out, y0, y1);
    }

    bool readsBytes() const override { return true; }

private:
    // Rows [top, bottom) of channels [begin, end) into `out` (its first row is `top`). A strip is
    // a unit as wide as the image; a tile, one tileWidth × tileHeight unit of a row of them.
    bool readRange(int part, int begin, int end, PixelType as, void* out, int top, int bottom) {
        const Layout& L = layout_;
        const bool bytes = as == PixelType::UInt8 && L.bits == 8 && !L.isFloat;
        if (part != 0 || begin < 0 || end > L.spp || begin >= end ||
            (as != PixelType::Float && as != PixelType::Double && !bytes)) {
            error_ = path_ + ": bad channel range or type asked of the TIFF reader";
            return false;
        }
        const std::size_t span = std::size_t(end - begin);
        const std::size_t bytesPerSample = std::size_t(L.bits / 8);
        const std::size_t pixelBytes = std::size_t(L.spp) * bytesPerSample;
        const std::size_t rowBytes = std::size_t(L.width) * pixelBytes;
        const bool direct = ((as == PixelType::Float && L.isFloat) || bytes) && begin == 0 && end == L.spp;
        const int unitW = L.tiled ? L.tileWidth : L.width, unitH = L.tiled ? L.tileHeight : L.rowsPerStrip;
        const std::size_t unitRowBytes = std::size_t(unitW) * pixelBytes;
        // Rows [from, to) of the unit at (x0, y0), `cols` wide, from its decoded samples into `out`.
        const auto convert = [&](const unsigned char* unit, int y0, int x0, int from, int to, int cols) {
            for (int y = from; y < to; ++y) {
                const unsigned char* src = unit + std::size_t(y - y0) * unitRowBytes;
                const std::size_t firstPixel = std::size_t(y - top) * std::size_t(L.width) + std::size_t(x0);
                if (direct) {
                    std::memcpy(static_cast<unsigned char*>(out) + firstPixel * pixelBytes, src,
                                std::size_t(cols) * pixelBytes);
                    continue;
                }
                for (int x = 0; x < cols; ++x)
                    for (int c = begin; c < end; ++c) {
                        const std::size_t i = std::size_t(x) * std::size_t(L.spp) + std::size_t(c);
                        const std::size_t o = (firstPixel + std::size_t(x)) * span + std::size_t(c - begin);
                        if (bytes) {
                            static_cast<unsigned char*>(out)[o] = src[i];
                            continue;
                        }
                        double v;
                        if (L.isFloat) {
                            float f;
                            std::memcpy(&f, src + i * 4, 4);
                            v = f;
                        } else if (L.bits == 8) {
                            // Through float, as OpenImageIO converts (a double read included).
                            v = double(normalisedInteger(src[i]));
                        } else {
                            std::uint16_t u;
                            std::memcpy(&u, src + i * 2, 2);
                            v = double(normalisedInteger(u));
                        }
                        if (as == PixelType::Double) static_cast<double*>(out)[o] = v;
                        else static_cast<float*>(out)[o] = float(v);
                    }
            }
        };
        // libtiff's decode of one unit into dst (`want` bytes); false with error_ set.
        const auto decodeUnit = [&](int x0, int y0, unsigned char* dst, tmsize_t want) {
            const tmsize_t got =
                L.tiled ? TIFFReadEncodedTile(tif_, TIFFComputeTile(tif_, std::uint32_t(x0), std::uint32_t(y0), 0, 0),
                                              dst, want)
                        : TIFFReadEncodedStrip(tif_, TIFFComputeStrip(tif_, std::uint32_t(y0), 0), dst, want);
            if (got >= want) return true;
            error_ = path_ + ": " +
                     (messages_->error.empty()
                          ? std::string("truncated or corrupt ") + (L.tiled ? "tile" : "strip") + " at row " +
                                std::to_string(y0) + (L.tiled ? ", column " + std::to_string(x0) : "")
                          : messages_->error);
            return false;
        };
        const int firstStrip = top / unitH, strips = (bottom - firstStrip * unitH + unitH - 1) / unitH;
        if (!L.tiled && strips > 1 && std::thread::hardware_concurrency() > 1 && deflatedStrips())
            return readDeflatedStrips(firstStrip, strips, top, bottom, direct, rowBytes, out, convert, decodeUnit);
        std::vector<unsigned char> unit;
        for (int y0 = top / unitH * unitH; y0 < bottom; y0 += unitH)
            for (int x0 = 0; x0 < L.width; x0 += unitW) {
                const int rows = std::min(unitH, L.height - y0);  // a strip's; a tile is always whole
                const int from = std::max(y0, top), to = std::min(y0 + rows, bottom);
                const int cols = std::min(unitW, L.width - x0);
                // A whole strip of the caller's own layout decodes in place.
                const bool inPlace = !L.tiled && direct && from == y0 && to == y0 + rows;
                const tmsize_t want = L.tiled ? tmsize_t(unitRowBytes) * unitH : tmsize_t(rowBytes) * rows;
                if (!inPlace && unit.size() < std::size_t(want)) unit.resize(std::size_t(want));
                unsigned char* dst =
                    inPlace ? static_cast<unsigned char*>(out) + rowBytes * std::size_t(y0 - top) : unit.data();
                if (!decodeUnit(x0, y0, dst, want)) return false;
                if (!inPlace) convert(unit.data(), y0, x0, from, to, cols);
            }
        return true;
    }

    // Whether the strips are deflated with no predictor or the 8/16-bit horizontal one, in the
    // machine's byte order: what readDeflatedStrips inflates itself.
    bool deflatedStrips() const {
        const auto compression = field<std::uint16_t>(tif_, TIFFTAG_COMPRESSION, COMPRESSION_NONE);
        const auto predictor = field<std::uint16_t>(tif_, TIFFTAG_PREDICTOR, PREDICTOR_NONE);
        return (compression == COMPRESSION_ADOBE_DEFLATE || compression == COMPRESSION_DEFLATE) &&
               (predictor == PREDICTOR_NONE ||
                (predictor == PREDICTOR_HORIZONTAL && !layout_.isFloat && (layout_.bits == 8 || layout_.bits == 16))) &&
               !TIFFIsByteSwapped(tif_);
    }

    // Strips [firstStrip, firstStrip + strips) inflated on every core (libtiff decodes one strip
    // at a time): each strip's bytes read raw under a lock, inflated by libdeflate, the horizontal
    // predictor undone per row as libtiff undoes it, and converted into the strip's own rows of
    // `out`. A strip libdeflate does not take whole (a stream longer or shorter than the strip, an
    // implausible byte count) is decoded by libtiff instead, under the lock, with its messages.
    template <class Convert, class DecodeUnit>
    bool readDeflatedStrips(int firstStrip, int strips, int top, int bottom, bool direct, std::size_t rowBytes,
                            void* out, const Convert& convert, const DecodeUnit& decodeUnit) {
        const Layout& L = layout_;
        const bool horizontal = field<std::uint16_t>(tif_, TIFFTAG_PREDICTOR, PREDICTOR_NONE) == PREDICTOR_HORIZONTAL;
        const std::size_t rowSamples = std::size_t(L.width) * std::size_t(L.spp);
        std::mutex handle;  // libtiff's handle is one thread's at a time
        std::atomic<int> next{0};
        std::atomic<bool> failed{false};
        auto work = [&] {
            libdeflate_decompressor* z = libdeflate_alloc_decompressor();
            std::vector<unsigned char> raw, unit;
            for (int k = next.fetch_add(1); k < strips && !failed; k = next.fetch_add(1)) {
                const int y0 = (firstStrip + k) * L.rowsPerStrip, rows = std::min(L.rowsPerStrip, L.height - y0);
                const int from = std::max(y0, top), to = std::min(y0 + rows, bottom);
                const bool inPlace = direct && from == y0 && to == y0 + rows;
                const std::size_t want = rowBytes * std::size_t(rows);
                if (!inPlace && unit.size() < want) unit.resize(want);
                unsigned char* dst =
                    inPlace ? static_cast<unsigned char*>(out) + rowBytes * std::size_t(y0 - top) : unit.data();
                bool inflated = false;
                {
                    std::unique_lock lock(handle);
                    const tstrip_t s = tstrip_t(firstStrip + k);
                    const tmsize_t size = TIFFRawStripSize(tif_, s);
                    // Deflated, a strip is at worst a little larger than its samples: a larger byte
                    // count (a hostile file's) is libtiff's to judge, as before.
                    if (z && size > 0 && std::uint64_t(size) <= std::uint64_t(want) + want / 8 + (1u << 20)) {
                        raw.resize(std::size_t(size));
                        const tmsize_t got = TIFFReadRawStrip(tif_, s, raw.data(), size);
                        lock.unlock();
                        std::size_t n = 0;
                        inflated = got == size &&
                                   libdeflate_zlib_decompress(z, raw.data(), raw.size(), dst, want, &n) ==
                                       LIBDEFLATE_SUCCESS &&
                                   n == want;
                        lock.lock();
                    }
                    if (!inflated) {
                        if (!decodeUnit(0, y0, dst, tmsize_t(want))) {
                            failed = true;
                            break;
                        }
                    }
                }
                if (inflated && horizontal)
                    for (int r = 0; r < rows; ++r) {
                        unsigned char* row = dst + std::size_t(r) * rowBytes;
                        if (L.bits == 16) {
                            for (std::size_t i = std::size_t(L.spp); i < rowSamples; ++i) {
                                std::uint16_t a, b;
                                std::memcpy(&a, row + 2 * i, 2);
                                std::memcpy(&b, row + 2 * (i - std::size_t(L.spp)), 2);
                                a = std::uint16_t(a + b);
                                std::memcpy(row + 2 * i, &a, 2);
                            }
                        } else {
                            for (std::size_t i = std::size_t(L.spp); i < rowSamples; ++i)
                                row[i] = (unsigned char)(row[i] + row[i - std::size_t(L.spp)]);
                        }
                    }
                if (!inPlace) convert(unit.data(), y0, 0, from, to, L.width);
            }
            if (z) libdeflate_free_decompressor(z);
        };
        onEveryCore(strips, work);
        return !failed;
    }

    std::string path_;
    TIFF* tif_;
    std::unique_ptr<Messages> messages_;
    std::vector<ImagePart> parts_;
    Layout layout_;
    std::string error_;
};

}  // namespace

// The native TIFF codec; null with an empty error when it declines the file (the OpenImageIO
// module takes it), null with an error when the file is unreadable.
std::unique_ptr<ImageReader> openTiffNative(const std::string& path, std::string& error) {
    auto messages = std::make_unique<Messages>();
    TIFF* tif = openTiff(path, "rm", *messages);  // "m": no memory mapping (files may change under us)
    if (!tif) {
        error = path + ": " + (messages->error.empty() ? "cannot open as TIFF" : messages->error);
        return nullptr;
    }
    auto decline = [&]() -> std::unique_ptr<ImageReader> {
        TIFFClose(tif);
        return nullptr;
    };
    Layout L;
    L.width = int(field<std::uint32_t>(tif, TIFFTAG_IMAGEWIDTH, 0));
    L.height = int(field<std::uint32_t>(tif, TIFFTAG_IMAGELENGTH, 0));
    L.spp = field<std::uint16_t>(tif, TIFFTAG_SAMPLESPERPIXEL, 1);
    L.bits = field<std::uint16_t>(tif, TIFFTAG_BITSPERSAMPLE, 1);
    const std::uint16_t format = field<std::uint16_t>(tif, TIFFTAG_SAMPLEFORMAT, SAMPLEFORMAT_UINT);
    const std::uint16_t photometric = field<std::uint16_t>(tif, TIFFTAG_PHOTOMETRIC, 0xffff);
    const std::uint16_t planar = field<std::uint16_t>(tif, TIFFTAG_PLANARCONFIG, PLANARCONFIG_CONTIG);
    L.rowsPerStrip =
        int(std::min<std::uint32_t>(field<std::uint32_t>(tif, TIFFTAG_ROWSPERSTRIP, std::uint32_t(L.height)),
                                    std::uint32_t(std::max(L.height, 1))));
    float pos = 0;
    const bool offset = TIFFGetField(tif, TIFFTAG_XPOSITION, &pos) || TIFFGetField(tif, TIFFTAG_YPOSITION, &pos);
    std::uint16_t extraCount = 0;
    std::uint16_t* extra = nullptr;
    TIFFGetField(tif, TIFFTAG_EXTRASAMPLES, &extraCount, &extra);

    L.isFloat = format == SAMPLEFORMAT_IEEEFP && L.bits == 32;
    const bool integer = format == SAMPLEFORMAT_UINT && (L.bits == 8 || L.bits == 16);
    const bool rgb = photometric == PHOTOMETRIC_RGB && (L.spp == 3 || L.spp == 4);
    const bool grey = photometric == PHOTOMETRIC_MINISBLACK && (L.spp == 1 || L.spp == 2);
    const int extras = rgb ? L.spp - 3 : grey ? L.spp - 1 : 0;
    const bool alphaMarked =
        extras == 0 ||
        (extraCount == 1 && extra && (extra[0] == EXTRASAMPLE_ASSOCALPHA || extra[0] == EXTRASAMPLE_UNASSALPHA));
    if (TIFFIsTiled(tif)) {
        L.tiled = true;
        const std::uint64_t tw = field<std::uint32_t>(tif, TIFFTAG_TILEWIDTH, 0);
        const std::uint64_t th = field<std::uint32_t>(tif, TIFFTAG_TILELENGTH, 0);
        // A tile is at most 4096 a side and 256 MiB (a hostile 65536² tile would allocate 64 GiB
        // for each read), and libtiff's own tile size must be what the reads compute (a header
        // that disagrees would overrun the buffer); else the module's.
        const std::uint64_t unitBytes = tw * th * std::uint64_t(std::max(L.spp, 0)) * std::uint64_t(L.bits / 8);
        if (tw == 0 || th == 0 || tw > 4096 || th > 4096 || unitBytes > (std::uint64_t(256) << 20) ||
            std::uint64_t(TIFFTileSize64(tif)) != unitBytes)
            return decline();
        L.tileWidth = int(tw);
        L.tileHeight = int(th);
    }
    if (planar != PLANARCONFIG_CONTIG || !(L.isFloat || integer) || !(rgb || grey) || !alphaMarked || offset ||
        L.width <= 0 || L.height <= 0 || L.rowsPerStrip <= 0 || TIFFNumberOfDirectories(tif) != 1)
        return decline();

    ImagePart p;
    p.width = p.fullWidth = L.width;
    p.height = p.fullHeight = L.height;
    p.channels = rgb ? std::vector<std::string>{"R", "G", "B"} : std::vector<std::string>{"Y"};
    if (extras == 1) {
        p.channels.push_back("A");
        p.alpha = int(p.channels.size()) - 1;
        p.unassociated = extra[0] == EXTRASAMPLE_UNASSALPHA;
    }
    p.type = L.isFloat ? PixelType::Float : L.bits == 8 ? PixelType::UInt8 : PixelType::UInt16;
    p.channelTypes.assign(p.channels.size(), p.type);
    for (auto [tag, name] :
         {std::pair{TIFFTAG_SOFTWARE, "Software"}, std::pair{TIFFTAG_DATETIME, "DateTime"},
          std::pair{TIFFTAG_IMAGEDESCRIPTION, "ImageDescription"}, std::pair{TIFFTAG_ARTIST, "Artist"}})
        if (std::string v = stringField(tif, ttag_t(tag)); !v.empty()) p.attributes.emplace_back(name, v);
    return std::make_unique<TiffReader>(path, tif, std::move(messages), std::move(p), L);
}

// Whether the native writer stores these parts (else the OpenImageIO module does).
bool tiffNativeWrites(const std::vector<ImagePart>& parts) {
    if (parts.size() != 1) return false;
    const ImagePart& p = parts[0];
    const std::string name = p.compression.substr(0, p.compression.find(':'));
    const bool known = name.empty() || name == "none" || name == "zip" || name == "lzw" || name == "packbits";
    const bool types =
        (p.type == PixelType::UInt8 || p.type == PixelType::UInt16 || p.type == PixelType::Float) && !p.mixedTypes();
    const std::size_t n = p.channels.size();
    const bool layout = (n == 1 || n == 3 || n == 4) && p.x == 0 && p.y == 0 && (n != 4 || p.alpha == 3);
    return known && types && layout && p.width > 0 && p.height > 0;
}

namespace {

// The header every native TIFF write sets (strips or tiles are the caller's): size, samples,
// compression and its predictor, alpha, attributes. Returns the bits per sample.
struct TiffHeader {
    int spp = 0, bits = 0, compression = COMPRESSION_NONE;
    int zipLevel = 6;  // deflate's: libtiff's default (with libdeflate, which Debian's libtiff uses)
};
TiffHeader setTiffHeader(TIFF* tif, const ImagePart& p) {
    TiffHeader t;
    t.spp = int(p.channels.size());
    t.bits = p.type == PixelType::UInt8 ? 8 : p.type == PixelType::UInt16 ? 16 : 32;
    const int spp = t.spp, bits = t.bits;
    const std::string name = p.compression.substr(0, p.compression.find(':'));
    const std::string level =
        p.compression.find(':') == std::string::npos ? "" : p.compression.substr(p.compression.find(':') + 1);
    const int compression = name == "none"       ? COMPRESSION_NONE
                            : name == "lzw"      ? COMPRESSION_LZW
                            : name == "packbits" ? COMPRESSION_PACKBITS
                                                 : COMPRESSION_ADOBE_DEFLATE;  // OpenImageIO's default: zip
    t.compression = compression;
    TIFFSetField(tif, TIFFTAG_IMAGEWIDTH, std::uint32_t(p.width));
    TIFFSetField(tif, TIFFTAG_IMAGELENGTH, std::uint32_t(p.height));
    TIFFSetField(tif, TIFFTAG_BITSPERSAMPLE, std::uint16_t(bits));
    TIFFSetField(tif, TIFFTAG_SAMPLEFORMAT, std::uint16_t(bits == 32 ? SAMPLEFORMAT_IEEEFP : SAMPLEFORMAT_UINT));
    TIFFSetField(tif, TIFFTAG_COMPRESSION, std::uint16_t(compression));
    TIFFSetField(tif, TIFFTAG_PHOTOMETRIC, std::uint16_t(spp == 1 ? PHOTOMETRIC_MINISBLACK : PHOTOMETRIC_RGB));
    if (spp == 4) {
        std::uint16_t extra = p.unassociated ? EXTRASAMPLE_UNASSALPHA : EXTRASAMPLE_ASSOCALPHA;
        TIFFSetField(tif, TIFFTAG_EXTRASAMPLES, std::uint16_t(1), &extra);
    }
    TIFFSetField(tif, TIFFTAG_ORIENTATION, std::uint16_t(ORIENTATION_TOPLEFT));
    TIFFSetField(tif, TIFFTAG_SAMPLESPERPIXEL, std::uint16_t(spp));
    TIFFSetField(tif, TIFFTAG_PLANARCONFIG, std::uint16_t(PLANARCONFIG_CONTIG));
    if (compression == COMPRESSION_ADOBE_DEFLATE || compression == COMPRESSION_LZW)
        TIFFSetField(tif, TIFFTAG_PREDICTOR,
                     std::uint16_t(bits == 32 ? PREDICTOR_FLOATINGPOINT : PREDICTOR_HORIZONTAL));
    if (compression == COMPRESSION_ADOBE_DEFLATE && !level.empty()) {
        try {
            t.zipLevel = std::clamp(std::stoi(level), 1, 9);
            TIFFSetField(tif, TIFFTAG_ZIPQUALITY, t.zipLevel);
        } catch (const std::exception&) {
        }
    }
    for (const auto& [key, value] : p.attributes) {
        if (key == "Software") TIFFSetField(tif, TIFFTAG_SOFTWARE, value.c_str());
        else if (key == "DateTime") TIFFSetField(tif, TIFFTAG_DATETIME, value.c_str());
        else if (key == "ImageDescription") TIFFSetField(tif, TIFFTAG_IMAGEDESCRIPTION, value.c_str());
        else if (key == "Artist") TIFFSetField(tif, TIFFTAG_ARTIST, value.c_str());
    }
    return t;
}

// Floats as the file's samples (libtiff's predictors difference the buffer in place: always a copy).
void storeSamples(const float* src, std::size_t n, int bits, unsigned char* out) {
    if (bits == 32) std::memcpy(out, src, n * 4);
    else if (bits == 16)
        for (std::size_t i = 0; i < n; ++i) {
            const std::uint16_t u = storedInteger<std::uint16_t>(src[i]);
            std::memcpy(out + i * 2, &u, 2);
        }
    else
        for (std::size_t i = 0; i < n; ++i) out[i] = storedInteger<std::uint8_t>(src[i]);
}

// One strip or tile of stored 8/16-bit samples (`rows` rows of `rowSamples`, `spp` a pixel) as
// libtiff's deflate codec stores it with the horizontal predictor: each row's samples less the one
// a pixel before (modulo their width, in place, from the end), then deflated into `out` by
// libdeflate (libtiff's own deflate library, at the header's level). False if it does not fit.
bool deflatePredicted(libdeflate_compressor* z, unsigned char* samples, int rows, std::size_t rowSamples, int spp,
                      int bits, std::vector<unsigned char>& out) {
    const std::size_t rowBytes = rowSamples * std::size_t(bits / 8);
    for (int r = 0; r < rows; ++r) {
        unsigned char* row = samples + std::size_t(r) * rowBytes;
        if (bits == 16) {
            for (std::size_t i = rowSamples; i-- > std::size_t(spp);) {
                std::uint16_t a, b;
                std::memcpy(&a, row + 2 * i, 2);
                std::memcpy(&b, row + 2 * (i - std::size_t(spp)), 2);
                a = std::uint16_t(a - b);
                std::memcpy(row + 2 * i, &a, 2);
            }
        } else {
            for (std::size_t i = rowSamples; i-- > std::size_t(spp);)
                row[i] = (unsigned char)(row[i] - row[i - std::size_t(spp)]);
        }
    }
    const std::size_t n = rowBytes * std::size_t(rows);
    out.resize(libdeflate_zlib_compress_bound(z, n));
    const std::size_t m = libdeflate_zlib_compress(z, samples, n, out.data(), out.size());
    out.resize(m);
    return m > 0;
}

// Whether a header's samples are deflated with the horizontal predictor in the machine's byte
// order: what deflatePredicted stores.
bool deflatesPredicted(TIFF* tif, const TiffHeader& header) {
    return header.compression == COMPRESSION_ADOBE_DEFLATE && header.bits != 32 && !TIFFIsByteSwapped(tif);
}

// Deflated 8/16-bit strips, compressed on every core where libtiff compresses one strip at a
// time: each strip's samples stored and deflated as libtiff would (deflatePredicted), then written
// raw in order (TIFFWriteRawStrip).
bool writeDeflatedStrips(TIFF* tif, const ImagePart& p, const void* data, const TiffHeader& header, int rowsPerStrip,
                         std::string& error, int& writeErrno) {
    const int spp = header.spp, bits = header.bits;
    const std::size_t rowSamples = std::size_t(p.width) * std::size_t(spp);
    const std::size_t sampleBytes = std::size_t(bits / 8);
    const int strips = (p.height + rowsPerStrip - 1) / rowsPerStrip;
    std::vector<std::vector<unsigned char>> deflated(static_cast<std::size_t>(strips));
    std::atomic<int> next{0};
    std::atomic<bool> failed{false}, starved{false};
    std::mutex releaseMutex;  // strips finish out of order; a ring's rows are released in order
    std::vector<char> copied(static_cast<std::size_t>(strips), 0);
    int releasedStrips = 0;
    auto work = [&] {
        libdeflate_compressor* z = libdeflate_alloc_compressor(header.zipLevel);
        if (!z) {
            failed = true;
            return;
        }
        std::vector<unsigned char> raw;
        for (int s = next.fetch_add(1); s < strips && !failed; s = next.fetch_add(1)) {
            const int y0 = s * rowsPerStrip, rows = std::min(rowsPerStrip, p.height - y0);
            if (!p.rowsArrived(y0 + rows)) {  // strips are taken in order: rows arrive in order
                starved = true;
                break;
            }
            const std::size_t n = std::size_t(rows) * rowSamples;
            raw.resize(n * sampleBytes);
            // A strip's rows are contiguous in a ring too (RowsReady: 32 divides its rows).
            if (p.bytePixels)  // the stored bytes already (8-bit, takesBytes)
                std::memcpy(raw.data(),
                            p.rows ? static_cast<const unsigned char*>(p.rows->rowData(y0))
                                   : static_cast<const unsigned char*>(data) + std::size_t(y0) * rowSamples,
                            n);
            else
                storeSamples(p.rows ? p.rows->row(y0) : static_cast<const float*>(data) + std::size_t(y0) * rowSamples,
                             n, bits, raw.data());
            if (p.rows) {
                std::lock_guard<std::mutex> lock(releaseMutex);
                copied[std::size_t(s)] = 1;
                while (releasedStrips < strips && copied[std::size_t(releasedStrips)]) ++releasedStrips;
                p.rows->release(std::min(p.height, releasedStrips * rowsPerStrip));
            }
            if (!deflatePredicted(z, raw.data(), rows, rowSamples, spp, bits, deflated[std::size_t(s)])) failed = true;
        }
        libdeflate_free_compressor(z);
    };
    onEveryCore(strips, work);
    if (failed) {
        error = "cannot compress a strip";
        return false;
    }
    if (starved) {
        error = "the pixels did not arrive (readback failed)";
        return false;
    }
    for (int s = 0; s < strips; ++s) {
        std::vector<unsigned char>& out = deflated[std::size_t(s)];
        errno = 0;
        if (TIFFWriteRawStrip(tif, tstrip_t(s), out.data(), tmsize_t(out.size())) < 0) {
            writeErrno = errno;
            return false;
        }
        std::vector<unsigned char>().swap(out);  // written: its memory goes back
    }
    return true;
}

const char* bigTiffMode(const ImagePart& p) {
    return p.width * std::uint64_t(p.height) * p.channels.size() * 4 > (3ull << 30) ? "w8" : "w";
}

}  // namespace

bool writeTiffNative(const std::string& path, const ImagePart& p, const void* data, std::string& error) {
    const float* pixels = static_cast<const float*>(data);  // unless bytePixels
    Messages messages;
    TIFF* tif = openTiff(path, bigTiffMode(p), messages);
    if (!tif) {
        error = path + ": " + (messages.error.empty() ? "cannot create the file" : messages.error);
        return false;
    }
    const TiffHeader header = setTiffHeader(tif, p);
    const int spp = header.spp, bits = header.bits, compression = header.compression;
    constexpr int kRowsPerStrip = 32;
    TIFFSetField(tif, TIFFTAG_ROWSPERSTRIP, std::uint32_t(kRowsPerStrip));

    const std::size_t rowSamples = std::size_t(p.width) * std::size_t(spp);
    const std::size_t rowBytes = rowSamples * std::size_t(bits / 8);
    bool ok = true;
    int writeErrno = 0;  // libtiff's messages do not say why a write failed (a full disk)
    const bool parallel = deflatesPredicted(tif, header);
    std::vector<unsigned char> strip(parallel ? 0 : rowBytes * kRowsPerStrip);
    if (parallel) {
        std::string why;
        ok = writeDeflatedStrips(tif, p, data, header, kRowsPerStrip, why, writeErrno);
        if (!ok && !why.empty()) messages.error = why;
    }
    for (int y0 = 0, s = 0; y0 < p.height && ok && !parallel; y0 += kRowsPerStrip, ++s) {
        const int rows = std::min(kRowsPerStrip, p.height - y0);
        const std::size_t n = std::size_t(rows) * rowSamples;
        if (!p.rowsArrived(y0 + rows)) {
            messages.error = "the pixels did not arrive (readback failed)";
            ok = false;
            break;
        }
        // A strip's rows are contiguous in a ring too (RowsReady: 32 divides its rows).
        if (p.bytePixels) {  // the stored bytes already (8-bit, takesBytes)
            const unsigned char* bytes = p.rows
                                             ? static_cast<const unsigned char*>(p.rows->rowData(y0))
                                             : static_cast<const unsigned char*>(data) + std::size_t(y0) * rowSamples;
            std::memcpy(strip.data(), bytes, n);  // libtiff's predictors work in place: a copy
            if (p.rows) p.rows->release(y0 + rows);
            errno = 0;
            ok = TIFFWriteEncodedStrip(tif, tstrip_t(s), strip.data(), tmsize_t(rowBytes) * rows) >= 0;
            if (!ok) writeErrno = errno;
            continue;
        }
        const float* src = p.rows ? p.rows->row(y0) : pixels + std::size_t(y0) * rowSamples;
        if (bits == 32 && compression == COMPRESSION_NONE && !TIFFIsByteSwapped(tif)) {
            // Stored as given: the caller's rows go to the file without a copy.
            errno = 0;
            ok = TIFFWriteRawStrip(tif, tstrip_t(s), const_cast<float*>(src), tmsize_t(n * 4)) >= 0;
            if (!ok) writeErrno = errno;
            if (p.rows) p.rows->release(y0 + rows);
            continue;
        }
        storeSamples(src, n, bits, strip.data());
        if (p.rows) p.rows->release(y0 + rows);  // the strip holds a copy
        errno = 0;
        ok = TIFFWriteEncodedStrip(tif, tstrip_t(s), strip.data(), tmsize_t(rowBytes) * rows) >= 0;
        if (!ok) writeErrno = errno;
    }
    // TIFFClose writes the directory; a failure there (a full disk) is only seen through
    // TIFFFlush, so flush first and check.
    if (ok) {
        errno = 0;
        ok = TIFFFlush(tif) == 1;
        if (!ok) writeErrno = errno;
    }
    TIFFClose(tif);
    if (!ok || !messages.error.empty()) {
        error = path + ": " + (messages.error.empty() ? "write failed" : messages.error) +
                (writeErrno ? std::string(": ") + std::strerror(writeErrno) : std::string());
        return false;
    }
    return true;
}

namespace {

// A tiled TIFF written tile by tile in any order (libtiff appends each encoded tile and records
// its offset; the directory goes out at the end).
class TiledTiffWriter final : public TiledImageWriter {
public:
    TiledTiffWriter(std::string path, const ImagePart& part, int side)
        : path_(std::move(path)), part_(part), side_(side) {}
    ~TiledTiffWriter() override {
        if (tif_) TIFFClose(tif_);
    }

    bool open(std::string& error) {
        tif_ = openTiff(path_, bigTiffMode(part_), messages_);
        if (!tif_) {
            error = path_ + ": " + (messages_.error.empty() ? "cannot create the file" : messages_.error);
            return false;
        }
        header_ = setTiffHeader(tif_, part_);
        TIFFSetField(tif_, TIFFTAG_TILEWIDTH, std::uint32_t(side_));
        TIFFSetField(tif_, TIFFTAG_TILELENGTH, std::uint32_t(side_));
        if (!messages_.error.empty()) {
            error = path_ + ": " + messages_.error;
            return false;
        }
        total_ = std::int64_t(TIFFNumberOfTiles(tif_));
        written_.assign(std::size_t(total_), false);
        tile_.resize(std::size_t(side_) * std::size_t(side_) * std::size_t(header_.spp));
        encoded_.resize(tile_.size() * std::size_t(header_.bits / 8));
        return true;
    }

    bool writePartRegion(std::size_t part, int x, int y, int w, int h, const float* pixels, std::size_t rowFloats,
                         std::string& error) override {
        if (part != 0) return (error = path_ + ": a TIFF has one part"), false;
        if (x < 0 || y < 0 || w < 1 || h < 1 || x % side_ || y % side_ || x + w > part_.width || y + h > part_.height ||
            (w % side_ && x + w != part_.width) || (h % side_ && y + h != part_.height)) {
            error = path_ + ": region " + std::to_string(x) + "," + std::to_string(y) + " " + std::to_string(w) + "x" +
                    std::to_string(h) + " is not whole tiles of " + std::to_string(side_);
            return false;
        }
        std::vector<RegionTile> tiles;
        for (int ty = y; ty < y + h; ty += side_)
            for (int tx = x; tx < x + w; tx += side_) {
                const ttile_t index = TIFFComputeTile(tif_, std::uint32_t(tx), std::uint32_t(ty), 0, 0);
                if (index >= ttile_t(total_) || written_[index]) {
                    error = path_ + ": tile at " + std::to_string(tx) + "," + std::to_string(ty) + " written twice";
                    return false;
                }
                tiles.push_back({index, tx - x, ty - y, {}});
            }
        const Region region{pixels, rowFloats, x, y};
        if (deflatesPredicted(tif_, header_)) return writeDeflatedTiles(tiles, region, error);
        for (const RegionTile& t : tiles) {
            fillTile(region, t, tile_.data());
            storeSamples(tile_.data(), tile_.size(), header_.bits, encoded_.data());
            errno = 0;
            if (TIFFWriteEncodedTile(tif_, t.index, encoded_.data(), tmsize_t(encoded_.size())) < 0) {
                error = failure("write failed", errno);
                return false;
            }
            written_[t.index] = true;
            ++count_;
        }
        return true;
    }

    bool finish(std::string& error) override {
        if (count_ != total_) {
            error = path_ + ": " + std::to_string(total_ - count_) + " of " + std::to_string(total_) +
                    " tiles were not written";
            return false;
        }
        // TIFFClose writes the directory; a failure there (a full disk) shows only through TIFFFlush.
        errno = 0;
        const bool flushed = TIFFFlush(tif_) == 1;
        const int flushErrno = errno;
        TIFFClose(tif_);
        tif_ = nullptr;
        if (!flushed || !messages_.error.empty()) {
            error = failure("write failed", flushed ? 0 : flushErrno);
            return false;
        }
        return true;
    }

private:
    // A region's pixels (`rowFloats` a row, its top left at x, y) and its file tiles (their place in
    // the region).
    struct Region {
        const float* pixels;
        std::size_t rowFloats;
        int x, y;
    };
    struct RegionTile {
        ttile_t index;
        int dx, dy;
        std::vector<unsigned char> deflated;  // writeDeflatedTiles'
    };

    // The tile's pixels into `tile` (side_ × side_); beyond the image's right and bottom edges, zeros.
    void fillTile(const Region& region, const RegionTile& t, float* tile) const {
        const std::size_t spp = std::size_t(header_.spp), tileRow = std::size_t(side_) * spp;
        std::fill(tile, tile + tileRow * std::size_t(side_), 0.0f);
        const int cols = std::min(side_, part_.width - region.x - t.dx),
                  rows = std::min(side_, part_.height - region.y - t.dy);
        for (int r = 0; r < rows; ++r)
            std::copy_n(region.pixels + std::size_t(t.dy + r) * region.rowFloats + std::size_t(t.dx) * spp,
                        std::size_t(cols) * spp, tile + std::size_t(r) * tileRow);
    }

    // The region's tiles deflated on every core as libtiff would (deflatePredicted), then written
    // raw in order.
    bool writeDeflatedTiles(std::vector<RegionTile>& tiles, const Region& region, std::string& error) {
        const int spp = header_.spp;
        const std::size_t tileSamples = std::size_t(side_) * std::size_t(side_) * std::size_t(spp);
        std::atomic<int> next{0};
        std::atomic<bool> failed{false};
        auto work = [&] {
            libdeflate_compressor* z = libdeflate_alloc_compressor(header_.zipLevel);
            std::vector<float> tile(tileSamples);
            std::vector<unsigned char> stored(tileSamples * std::size_t(header_.bits / 8));
            for (int k = next.fetch_add(1); z && k < int(tiles.size()) && !failed; k = next.fetch_add(1)) {
                RegionTile& t = tiles[std::size_t(k)];
                fillTile(region, t, tile.data());
                storeSamples(tile.data(), tile.size(), header_.bits, stored.data());
                if (!deflatePredicted(z, stored.data(), side_, std::size_t(side_) * std::size_t(spp), spp, header_.bits,
                                      t.deflated))
                    failed = true;
            }
            if (!z) failed = true;
            if (z) libdeflate_free_compressor(z);
        };
        onEveryCore(int(tiles.size()), work);
        if (failed) {
            error = path_ + ": cannot compress a tile";
            return false;
        }
        for (RegionTile& t : tiles) {
            errno = 0;
            if (TIFFWriteRawTile(tif_, t.index, t.deflated.data(), tmsize_t(t.deflated.size())) < 0) {
                error = failure("write failed", errno);
                return false;
            }
            written_[t.index] = true;
            ++count_;
        }
        return true;
    }

    std::string failure(const char* what, int err) const {
        return path_ + ": " + (messages_.error.empty() ? std::string(what) : messages_.error) +
               (err ? std::string(": ") + std::strerror(err) : std::string());
    }
    std::string path_;
    ImagePart part_;
    int side_;
    Messages messages_;
    TIFF* tif_ = nullptr;
    TiffHeader header_;
    std::int64_t total_ = 0, count_ = 0;
    std::vector<bool> written_;
    std::vector<float> tile_;
    std::vector<unsigned char> encoded_;
};

}  // namespace

std::unique_ptr<TiledImageWriter> createTiledTiff(const std::string& path, const ImagePart& part, int tileSide,
                                                  std::string& error) {
    if (tileSide < 16 || tileSide % 16 || part.width < 1 || part.height < 1) {
        error = path + ": TIFF tiles are multiples of 16 (asked: " + std::to_string(tileSide) + ")";
        return nullptr;
    }
    if (!tiffNativeWrites({part})) {
        error = path + ": no tiled TIFF writer for this layout";
        return nullptr;
    }
    auto w = std::make_unique<TiledTiffWriter>(path, part, tileSide);
    if (!w->open(error)) return nullptr;
    return w;
}

}  // namespace gouache::imagefile

namespace gouache::imagefile {

namespace {

// TIFF: the native codec where it applies, the OpenImageIO module for the rest.
class TiffCodec final : public ImageCodec {
public:
    std::unique_ptr<ImageReader> open(const std::string& path, std::string& error) override {
        std::string why;
        if (auto r = openTiffNative(path, why)) return r;
        if (!why.empty()) {
            // libtiff could not parse it: OpenImageIO may say more (or read what libtiff would not).
            ImageCodec* oiio = oiioCodec(error);
            if (!oiio) {
                error = why;
                return nullptr;
            }
            return oiio->open(path, error);
        }
        ImageCodec* oiio = oiioCodec(error);
        return oiio ? oiio->open(path, error) : nullptr;
    }
    bool write(const std::string& path, const std::vector<ImagePart>& parts, const std::vector<const void*>& pixels,
               std::string& error) override {
        if (refusesHalfPixels(path, parts, error)) return false;
        if (tiffNativeWrites(parts) && pixels.size() == 1) return writeTiffNative(path, parts[0], pixels[0], error);
        ImageCodec* oiio = oiioCodec(error);
        return oiio && oiio->write(path, parts, pixels, error);
    }
    bool formatSupports(const std::string&, const std::string& feature, bool& supported, std::string&) override {
        supported = feature == "alpha" || feature == "multiimage";
        return true;
    }
    bool streams(const std::string&, const ImagePart& part) const override { return tiffNativeWrites({part}); }
    // 8-bit files natively, and through the module (which takes bytes too) for the rest.
    bool takesBytes(const ImagePart& part) const override { return storesBytes(part); }
};

}  // namespace

ImageCodec& tiffCodec() {
    static TiffCodec codec;
    return codec;
}

}  // namespace gouache::imagefile
