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
// not write OpenImageIO's EXIF sub-directory (ColorSpace = sRGB for integer files).
#include "core/ImageFile.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <tiffio.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <cstring>
#include <limits>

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
        if (part != 0 || !L.isFloat || L.spp != 4 || TIFFIsByteSwapped(tif_) ||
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
    // Rows [top, bottom) of channels [begin, end) into `out` (its first row is `top`).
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
        const std::size_t rowBytes = std::size_t(L.width) * std::size_t(L.spp) * bytesPerSample;
        const bool direct = ((as == PixelType::Float && L.isFloat) || bytes) && begin == 0 && end == L.spp;
        std::vector<unsigned char> strip;
        const tstrip_t strips = TIFFNumberOfStrips(tif_);
        // A strip the range cuts goes through the buffer; whole strips decode in place.
        const bool partialRange = top > 0 || bottom < L.height;
        if (!direct || partialRange) strip.resize(rowBytes * std::size_t(L.rowsPerStrip));
        for (tstrip_t s = tstrip_t(top / L.rowsPerStrip); s < strips; ++s) {
            const int y0 = int(s) * L.rowsPerStrip;
            if (y0 >= bottom) break;
            const int rows = std::min(L.rowsPerStrip, L.height - y0);
            const tmsize_t want = tmsize_t(rowBytes) * rows;
            const bool inPlace = direct && y0 >= top && y0 + rows <= bottom;
            unsigned char* dst =
                inPlace ? static_cast<unsigned char*>(out) + rowBytes * std::size_t(y0 - top) : strip.data();
            if (TIFFReadEncodedStrip(tif_, s, dst, want) < want) {
                error_ =
                    path_ + ": " +
                    (messages_->error.empty() ? "truncated or corrupt strip " + std::to_string(s) : messages_->error);
                return false;
            }
            if (inPlace) continue;
            const int from = std::max(y0, top), to = std::min(y0 + rows, bottom);  // rows of this strip kept
            if (direct) {
                std::memcpy(static_cast<unsigned char*>(out) + rowBytes * std::size_t(from - top),
                            strip.data() + rowBytes * std::size_t(from - y0), rowBytes * std::size_t(to - from));
                continue;
            }
            const std::size_t n = std::size_t(to - from) * std::size_t(L.width);
            const std::size_t skip =
                std::size_t(from - y0) * std::size_t(L.width);  // pixels of the strip before `from`
            const std::size_t first = std::size_t(from - top) * std::size_t(L.width) * span;
            if (bytes) {
                unsigned char* o = static_cast<unsigned char*>(out) + first;
                for (std::size_t p = 0; p < n; ++p)
                    for (int c = begin; c < end; ++c) *o++ = strip[(skip + p) * std::size_t(L.spp) + std::size_t(c)];
                continue;
            }
            for (std::size_t p = 0; p < n; ++p)
                for (int c = begin; c < end; ++c) {
                    const std::size_t i = (skip + p) * std::size_t(L.spp) + std::size_t(c);
                    double v;
                    if (L.isFloat) {
                        float f;
                        std::memcpy(&f, strip.data() + i * 4, 4);
                        v = f;
                    } else if (L.bits == 8) {
                        // Through float, as OpenImageIO converts (a double read included).
                        v = double(normalisedInteger(strip[i]));
                    } else {
                        std::uint16_t u;
                        std::memcpy(&u, strip.data() + i * 2, 2);
                        v = double(normalisedInteger(u));
                    }
                    const std::size_t o = first + p * span + std::size_t(c - begin);
                    if (as == PixelType::Double) static_cast<double*>(out)[o] = v;
                    else static_cast<float*>(out)[o] = float(v);
                }
        }
        return true;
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
    if (TIFFIsTiled(tif) || planar != PLANARCONFIG_CONTIG || !(L.isFloat || integer) || !(rgb || grey) ||
        !alphaMarked || offset || L.width <= 0 || L.height <= 0 || L.rowsPerStrip <= 0 ||
        TIFFNumberOfDirectories(tif) != 1)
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

bool writeTiffNative(const std::string& path, const ImagePart& p, const void* data, std::string& error) {
    const float* pixels = static_cast<const float*>(data);  // unless bytePixels
    Messages messages;
    TIFF* tif =
        openTiff(path, p.width * std::uint64_t(p.height) * p.channels.size() * 4 > (3ull << 30) ? "w8" : "w", messages);
    if (!tif) {
        error = path + ": " + (messages.error.empty() ? "cannot create the file" : messages.error);
        return false;
    }
    const int spp = int(p.channels.size());
    const int bits = p.type == PixelType::UInt8 ? 8 : p.type == PixelType::UInt16 ? 16 : 32;
    const std::string name = p.compression.substr(0, p.compression.find(':'));
    const std::string level =
        p.compression.find(':') == std::string::npos ? "" : p.compression.substr(p.compression.find(':') + 1);
    const int compression = name == "none"       ? COMPRESSION_NONE
                            : name == "lzw"      ? COMPRESSION_LZW
                            : name == "packbits" ? COMPRESSION_PACKBITS
                                                 : COMPRESSION_ADOBE_DEFLATE;  // OpenImageIO's default: zip
    constexpr int kRowsPerStrip = 32;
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
    TIFFSetField(tif, TIFFTAG_ROWSPERSTRIP, std::uint32_t(kRowsPerStrip));
    TIFFSetField(tif, TIFFTAG_PLANARCONFIG, std::uint16_t(PLANARCONFIG_CONTIG));
    if (compression == COMPRESSION_ADOBE_DEFLATE || compression == COMPRESSION_LZW)
        TIFFSetField(tif, TIFFTAG_PREDICTOR,
                     std::uint16_t(bits == 32 ? PREDICTOR_FLOATINGPOINT : PREDICTOR_HORIZONTAL));
    if (compression == COMPRESSION_ADOBE_DEFLATE && !level.empty()) {
        try {
            TIFFSetField(tif, TIFFTAG_ZIPQUALITY, std::clamp(std::stoi(level), 1, 9));
        } catch (const std::exception&) {
        }
    }
    for (const auto& [key, value] : p.attributes) {
        if (key == "Software") TIFFSetField(tif, TIFFTAG_SOFTWARE, value.c_str());
        else if (key == "DateTime") TIFFSetField(tif, TIFFTAG_DATETIME, value.c_str());
        else if (key == "ImageDescription") TIFFSetField(tif, TIFFTAG_IMAGEDESCRIPTION, value.c_str());
        else if (key == "Artist") TIFFSetField(tif, TIFFTAG_ARTIST, value.c_str());
    }

    const std::size_t rowSamples = std::size_t(p.width) * std::size_t(spp);
    const std::size_t rowBytes = rowSamples * std::size_t(bits / 8);
    std::vector<unsigned char> strip(rowBytes * kRowsPerStrip);
    bool ok = true;
    int writeErrno = 0;  // libtiff's messages do not say why a write failed (a full disk)
    for (int y0 = 0, s = 0; y0 < p.height && ok; y0 += kRowsPerStrip, ++s) {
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
        // libtiff's predictors difference the buffer in place: always hand it a copy.
        if (bits == 32) std::memcpy(strip.data(), src, n * 4);
        else if (bits == 16)
            for (std::size_t i = 0; i < n; ++i) {
                const std::uint16_t u = storedInteger<std::uint16_t>(src[i]);
                std::memcpy(strip.data() + i * 2, &u, 2);
            }
        else
            for (std::size_t i = 0; i < n; ++i) strip[i] = storedInteger<std::uint8_t>(src[i]);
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
