// PNG through libpng directly: every PNG Gouache reads or writes, so that a graph with PNG inputs
// or outputs never loads OpenImageIO (its module costs ~0.17 s of start-up per process), and a
// damaged file gives one line of our own (libpng's default handlers print to stderr).
//
// Reading: 1, 2, 4, 8 and 16-bit grey, grey + alpha, RGB, RGBA and palette files, interlaced or
// not; palettes and low bit depths are expanded to 8 bits, a tRNS chunk becomes an alpha channel
// (what OpenImageIO's reader hands back). Channels are Y / Y, A / R, G, B / R, G, B, A, stored
// straight (ImagePart::unassociated); values normalise through float as the other readers do.
// Text chunks and tIME are attributes. Writing: 8 or 16-bit grey, RGB or RGBA, straight, zlib
// level 6 (or compression "zip:N"), an sRGB chunk for sRGB data and gAMA 1.0 for linear, tEXt
// for the attributes, tIME from DateTime; every write is checked, so a full disk is an error.
#include "core/ImageFile.h"
#include "core/RowWindow.h"

#include <png.h>

#include <algorithm>
#include <cerrno>
#include <csetjmp>
#include <cstdio>
#include <cstring>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace gouache::imagefile {

namespace {

// libpng reports through these: the message is kept and the call unwinds with longjmp to the
// setjmp of the libpng call in progress (its documented error model; no C++ objects with
// destructors live between the two).
struct PngMessages {
    std::string error;
};
void onPngError(png_structp png, png_const_charp msg) {
    if (auto* m = static_cast<PngMessages*>(png_get_error_ptr(png))) m->error = msg ? msg : "libpng error";
    png_longjmp(png, 1);
}
void onPngWarning(png_structp, png_const_charp) {}  // warnings (a bad text chunk) are not failures

class PngReader final : public ImageReader {
public:
    static std::unique_ptr<PngReader> open(const std::string& path, std::string& error) {
        auto r = std::unique_ptr<PngReader>(new PngReader(path));
        if (!r->file_) {
            error = path + ": cannot open: " + std::strerror(errno);
            return nullptr;
        }
        if (!r->readHeader()) {
            error = path + ": " + r->error_;
            return nullptr;
        }
        return r;
    }
    ~PngReader() override {
        png_destroy_read_struct(&png_, &info_, nullptr);
        if (file_) std::fclose(file_);
    }
    const std::vector<ImagePart>& parts() const override { return parts_; }
    std::string error() const override { return error_; }
    bool readsBytes() const override { return true; }

    bool read(int part, int begin, int end, PixelType as, void* out) override {
        const ImagePart& p = parts_[0];
        const int n = int(p.channels.size());
        const bool bytes = as == PixelType::UInt8 && bits_ == 8;
        if (part != 0 || begin < 0 || end > n || begin >= end ||
            (as != PixelType::Float && as != PixelType::Double && !bytes)) {
            error_ = path_ + ": bad channel range or type asked of the PNG reader";
            return false;
        }
        if (decodeFailed_) return false;  // libpng's state after an error is not to be used again
        // After readRows the decoder is part way down: the whole image starts from the top.
        if (pixels_.empty() && ((window_ && window_->started() && !restart()) || !decode())) {
            decodeFailed_ = true;
            return false;
        }
        if (window_) window_->release();
        const std::size_t npix = std::size_t(p.width) * std::size_t(p.height), span = std::size_t(end - begin);
        for (std::size_t i = 0; i < npix; ++i)
            for (int c = begin; c < end; ++c) {
                const std::size_t s = i * std::size_t(n) + std::size_t(c), o = i * span + std::size_t(c - begin);
                if (bytes) {
                    static_cast<unsigned char*>(out)[o] = pixels_[s];
                    continue;
                }
                // Through float, as OpenImageIO converts (a double read included).
                float f;
                if (bits_ == 8) {
                    f = normalisedInteger(pixels_[s]);
                } else {
                    const auto v = std::uint16_t(pixels_[2 * s] << 8 | pixels_[2 * s + 1]);  // PNG is big-endian
                    f = normalisedInteger(v);
                }
                if (as == PixelType::Double) static_cast<double*>(out)[o] = f;
                else static_cast<float*>(out)[o] = f;
            }
        return true;
    }

    // Rows [y0, y1) of a non-interlaced PNG through a RowWindow (core/RowWindow.h). Interlaced:
    // false without error (the caller decodes the whole image; Adam7 gives no row until its last
    // pass).
    bool readRows(int part, int begin, int end, int y0, int y1, float* out) override {
        const ImagePart& p = parts_[0];
        const int n = int(p.channels.size());
        if (!rowsAskFits(p, part, begin, end, y0, y1)) {
            error_ = path_ + ": bad channel or row range asked of the PNG reader";
            return false;
        }
        if (decodeFailed_) return false;
        if (interlaced_ && pixels_.empty()) return false;
        const std::size_t rowBytes = std::size_t(p.width) * std::size_t(n) * std::size_t(bits_ / 8);
        if (!window_) window_.emplace(rowBytes);
        const unsigned char* from =
            !pixels_.empty() ? pixels_.data() + std::size_t(y0) * rowBytes
                             : window_->rows(
                                   y0, y1, [&] { return restart(); },
                                   [&](int from, int to, auto rowAt) { return decodeRows(from, to, rowAt); });
        if (!from) {
            decodeFailed_ = true;
            return false;
        }
        const std::size_t npix = std::size_t(p.width) * std::size_t(y1 - y0), span = std::size_t(end - begin);
        for (std::size_t i = 0; i < npix; ++i)
            for (int c = begin; c < end; ++c) {
                const std::size_t s = i * std::size_t(n) + std::size_t(c);
                out[i * span + std::size_t(c - begin)] =
                    bits_ == 8 ? normalisedInteger(from[s])
                               : normalisedInteger(std::uint16_t(from[2 * s] << 8 | from[2 * s + 1]));
            }
        return true;
    }

private:
    // libpng from the top of the image again (its rows come only in order).
    bool restart() {
        png_destroy_read_struct(&png_, &info_, nullptr);
        std::rewind(file_);
        if (!start()) return false;
        png_uint_32 w = 0, h = 0;
        int interlace = 0;
        if (startDecoder(w, h, interlace)) return true;
        error_ = path_ + ": " + error_;
        return false;
    }

    // Rows [from, to), row y into rowAt(y).
    template <class RowAt>
    bool decodeRows(int from, int to, RowAt& rowAt) {
        if (setjmp(png_jmpbuf(png_))) {
            error_ = path_ + ": " + (messages_.error.empty() ? "damaged PNG data" : messages_.error);
            return false;
        }
        for (int y = from; y < to; ++y) png_read_row(png_, rowAt(y), nullptr);
        return true;
    }

    explicit PngReader(std::string path) : path_(std::move(path)), file_(std::fopen(path_.c_str(), "rb")) {}

    bool start() {
        png_ = png_create_read_struct(PNG_LIBPNG_VER_STRING, &messages_, onPngError, onPngWarning);
        if (png_) info_ = png_create_info_struct(png_);
        if (!png_ || !info_) {
            error_ = "out of memory for the PNG reader";
            return false;
        }
        return true;
    }

    // Every chunk's claimed length against what the file holds, before libpng sees it: libpng
    // allocates a text chunk's claimed length before reading it (2 GB for a damaged length field;
    // its chunk size limit did not stop it), so a chunk longer than the rest of the file is refused
    // here. Leaves the file at its start.
    bool chunksFitTheFile() {
        std::fseek(file_, 0, SEEK_END);
        const long size = std::ftell(file_);
        long at = 8;  // the signature
        unsigned char head[8];
        while (size >= 0 && at + 12 <= size) {
            if (std::fseek(file_, at, SEEK_SET) != 0 || std::fread(head, 1, 8, file_) != 8) break;
            const unsigned long length =
                (unsigned long)head[0] << 24 | (unsigned long)head[1] << 16 | (unsigned long)head[2] << 8 | head[3];
            if (length > (unsigned long)(size - at - 12)) {
                error_ = "damaged PNG: chunk '" + std::string(reinterpret_cast<const char*>(head + 4), 4) +
                         "' claims " + std::to_string(length) + " bytes, the file has " +
                         std::to_string(size - at - 12) + " left";
                for (char& c : error_)
                    if (static_cast<unsigned char>(c) < 0x20 || static_cast<unsigned char>(c) > 0x7e) c = '?';
                return false;
            }
            if (std::memcmp(head + 4, "IEND", 4) == 0) break;
            at += 12 + long(length);
        }
        std::rewind(file_);
        return true;
    }

    // libpng's reader at the file's first image data, its transforms set: the header read here,
    // and again where rows are read from the top once more (readRows). w, h, interlace: the IHDR's.
    bool startDecoder(png_uint_32& w, png_uint_32& h, int& interlace) {
        if (setjmp(png_jmpbuf(png_))) {
            error_ = messages_.error.empty() ? "not a readable PNG file" : messages_.error;
            return false;
        }
        png_set_user_limits(png_, kMaxImageSide, kMaxImageSide);
        png_set_chunk_malloc_max(png_, 64u << 20);  // a text or ICC chunk of more is a damaged file
        png_set_chunk_cache_max(png_, 1000);        // and so are thousands of ancillary chunks
        png_init_io(png_, file_);
        png_read_info(png_, info_);
        int depth = 0, colour = 0;
        png_get_IHDR(png_, info_, &w, &h, &depth, &colour, &interlace, nullptr, nullptr);
        // What OpenImageIO hands back: palettes and low bit depths as 8 bits, tRNS as alpha.
        if (colour == PNG_COLOR_TYPE_PALETTE) png_set_palette_to_rgb(png_);
        if (colour == PNG_COLOR_TYPE_GRAY && depth < 8) png_set_expand_gray_1_2_4_to_8(png_);
        if (png_get_valid(png_, info_, PNG_INFO_tRNS)) png_set_tRNS_to_alpha(png_);
        if (interlace != PNG_INTERLACE_NONE) (void)png_set_interlace_handling(png_);  // png_read_image does the passes
        png_read_update_info(png_, info_);
        return true;
    }

    bool readHeader() {
        if (!chunksFitTheFile() || !start()) return false;
        png_uint_32 w = 0, h = 0;
        int interlace = 0;
        if (!startDecoder(w, h, interlace)) return false;
        interlaced_ = interlace != PNG_INTERLACE_NONE;
        if (setjmp(png_jmpbuf(png_))) {
            error_ = messages_.error.empty() ? "not a readable PNG file" : messages_.error;
            return false;
        }
        const int channels = png_get_channels(png_, info_);
        bits_ = png_get_bit_depth(png_, info_);
        if ((bits_ != 8 && bits_ != 16) || channels < 1 || channels > 4) {
            error_ = "unsupported PNG layout (" + std::to_string(channels) + " channels of " + std::to_string(bits_) +
                     " bits)";
            return false;
        }
        ImagePart p;
        p.width = p.fullWidth = int(w);
        p.height = p.fullHeight = int(h);
        p.channels = channels == 1   ? std::vector<std::string>{"Y"}
                     : channels == 2 ? std::vector<std::string>{"Y", "A"}
                     : channels == 3 ? std::vector<std::string>{"R", "G", "B"}
                                     : std::vector<std::string>{"R", "G", "B", "A"};
        p.type = bits_ == 8 ? PixelType::UInt8 : PixelType::UInt16;
        p.channelTypes.assign(std::size_t(channels), p.type);
        p.alpha = channels == 2 ? 1 : channels == 4 ? 3 : -1;
        p.unassociated = true;  // PNG stores straight colour
        png_textp text = nullptr;
        int texts = 0;
        if (png_get_text(png_, info_, &text, &texts) > 0)
            for (int i = 0; i < texts; ++i)
                if (text[i].key && text[i].text) p.attributes.emplace_back(text[i].key, text[i].text);
        png_timep t = nullptr;
        if (png_get_tIME(png_, info_, &t) && t) {
            char buf[32];
            std::snprintf(buf, sizeof buf, "%04d:%02d:%02d %02d:%02d:%02d", t->year, t->month, t->day, t->hour,
                          t->minute, t->second);
            p.attributes.emplace_back("DateTime", buf);
        }
        p.attributes.emplace_back("oiio:ColorSpace", png_get_valid(png_, info_, PNG_INFO_sRGB) ? "sRGB" : "");
        parts_.push_back(std::move(p));
        return true;
    }

    bool decode() {
        const ImagePart& p = parts_[0];
        const std::size_t rowBytes = std::size_t(p.width) * p.channels.size() * std::size_t(bits_ / 8);
        std::vector<png_bytep> rows(std::size_t(p.height));
        pixels_.resize(rowBytes * std::size_t(p.height));
        for (std::size_t y = 0; y < rows.size(); ++y) rows[y] = pixels_.data() + y * rowBytes;
        if (setjmp(png_jmpbuf(png_))) {
            error_ = path_ + ": " + (messages_.error.empty() ? "damaged PNG data" : messages_.error);
            pixels_.clear();
            return false;
        }
        png_read_image(png_, rows.data());
        return true;
    }

    std::string path_;
    std::FILE* file_ = nullptr;
    png_structp png_ = nullptr;
    png_infop info_ = nullptr;
    PngMessages messages_;
    std::vector<ImagePart> parts_;
    int bits_ = 8;
    bool decodeFailed_ = false;
    bool interlaced_ = false;
    std::vector<unsigned char> pixels_;  // the decoded rows as libpng gives them (16-bit big-endian)
    std::optional<RowWindow> window_;    // readRows' rows (as pixels_ holds them)
    std::string error_;
};

// libpng writes through this: every write and the final flush are checked (a full disk).
struct PngSink {
    std::FILE* file = nullptr;
    int writeErrno = 0;
};
void onPngWrite(png_structp png, png_bytep data, png_size_t n) {
    auto* s = static_cast<PngSink*>(png_get_io_ptr(png));
    if (!s->writeErrno && std::fwrite(data, 1, n, s->file) != n) s->writeErrno = errno ? errno : EIO;
}
void onPngFlush(png_structp png) {
    auto* s = static_cast<PngSink*>(png_get_io_ptr(png));
    if (!s->writeErrno && std::fflush(s->file) != 0) s->writeErrno = errno ? errno : EIO;
}

// What a PNG write hands libpng, all made before the setjmp below (libpng's errors unwind with
// longjmp, past any destructor).
struct PngWriteJob {
    const ImagePart* part;
    const void* pixels;
    int channels, bits, level;
    bool srgb, linear, dated;
    png_time when;
    std::vector<png_text> texts;
    std::vector<unsigned char> row;  // one row in the file's format (16-bit big-endian)
    std::string* failure;            // set when the rows do not arrive
};

// The libpng calls of a write, under one setjmp: false when libpng failed (its message is in the
// error pointer's PngMessages) or the rows did not arrive.
bool runPngWrite(png_structp png, png_infop info, PngSink* sink, PngWriteJob* job) {
    if (setjmp(png_jmpbuf(png))) return false;
    const ImagePart& p = *job->part;
    png_set_write_fn(png, sink, onPngWrite, onPngFlush);
    png_set_compression_level(png, job->level);
    const int colour = job->channels == 1   ? PNG_COLOR_TYPE_GRAY
                       : job->channels == 3 ? PNG_COLOR_TYPE_RGB
                                            : PNG_COLOR_TYPE_RGB_ALPHA;
    png_set_IHDR(png, info, png_uint_32(p.width), png_uint_32(p.height), job->bits, colour, PNG_INTERLACE_NONE,
                 PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
    if (job->srgb) png_set_sRGB_gAMA_and_cHRM(png, info, PNG_sRGB_INTENT_PERCEPTUAL);
    else if (job->linear) png_set_gAMA_fixed(png, info, PNG_FP_1);
    if (!job->texts.empty()) png_set_text(png, info, job->texts.data(), int(job->texts.size()));
    if (job->dated) png_set_tIME(png, info, &job->when);
    png_write_info(png, info);
    const std::size_t rowSamples = std::size_t(p.width) * std::size_t(job->channels);
    unsigned char* row = job->row.data();
    for (int y = 0; y < p.height && !sink->writeErrno; ++y) {
        if (!p.rowsArrived(y + 1)) {
            *job->failure = "the pixels did not arrive (readback failed)";
            return false;
        }
        if (p.bytePixels) {
            const auto* src = p.rows ? static_cast<const unsigned char*>(p.rows->rowData(y))
                                     : static_cast<const unsigned char*>(job->pixels) + std::size_t(y) * rowSamples;
            std::memcpy(row, src, rowSamples);
        } else {
            const float* src =
                p.rows ? p.rows->row(y) : static_cast<const float*>(job->pixels) + std::size_t(y) * rowSamples;
            if (job->bits == 8) {
                for (std::size_t i = 0; i < rowSamples; ++i) row[i] = storedInteger<std::uint8_t>(src[i]);
            } else {
                for (std::size_t i = 0; i < rowSamples; ++i) {
                    const std::uint16_t v = storedInteger<std::uint16_t>(src[i]);
                    row[2 * i] = static_cast<unsigned char>(v >> 8), row[2 * i + 1] = static_cast<unsigned char>(v);
                }
            }
        }
        if (p.rows) p.rows->release(y + 1);  // copied: over a ring the producer may reuse it
        png_write_row(png, row);
    }
    if (!sink->writeErrno) png_write_end(png, info);
    return true;
}

bool writePng(const std::string& path, const ImagePart& p, const void* pixels, std::string& error) {
    const int n = int(p.channels.size());
    const int bits = p.type == PixelType::UInt16 ? 16 : 8;
    if ((n != 1 && n != 3 && n != 4) || (p.type != PixelType::UInt8 && p.type != PixelType::UInt16) || p.width <= 0 ||
        p.height <= 0) {
        error = path + ": PNG stores 1, 3 or 4 channels of 8 or 16 bits";
        return false;
    }
    if (p.bytePixels && bits != 8) {
        error = path + ": byte pixels for a 16-bit PNG";
        return false;
    }
    std::string failure;
    PngWriteJob job{&p, pixels, n, bits, 6, false, false, false, {}, {}, {}, &failure};
    if (auto c = p.compression.find(':'); c != std::string::npos)  // "zip:N"; 6 is OpenImageIO's default
        job.level = std::clamp(std::atoi(p.compression.c_str() + c + 1), 1, 9);
    const std::string colourSpace = p.attribute("oiio:ColorSpace");
    job.srgb = colourSpace == "sRGB";
    job.linear = colourSpace == "Linear" || colourSpace == "linear";
    for (const auto& [key, value] : p.attributes) {
        if (key.rfind("oiio:", 0) == 0 || key == "DateTime" || key.empty() || key.size() > 79) continue;
        png_text t{};
        t.compression = PNG_TEXT_COMPRESSION_NONE;
        t.key = const_cast<char*>(key.c_str());
        t.text = const_cast<char*>(value.c_str());
        t.text_length = value.size();
        job.texts.push_back(t);
    }
    int Y, M, D, h, m, s;  // DateTime is "YYYY:MM:DD HH:MM:SS"
    job.dated = std::sscanf(p.attribute("DateTime").c_str(), "%d:%d:%d %d:%d:%d", &Y, &M, &D, &h, &m, &s) == 6;
    if (job.dated) {
        job.when.year = png_uint_16(Y), job.when.month = png_byte(M), job.when.day = png_byte(D);
        job.when.hour = png_byte(h), job.when.minute = png_byte(m), job.when.second = png_byte(s);
    }
    job.row.resize(std::size_t(p.width) * std::size_t(n) * std::size_t(bits / 8));

    PngSink sink;
    sink.file = std::fopen(path.c_str(), "wb");
    if (!sink.file) {
        error = path + ": cannot create the file: " + std::strerror(errno);
        return false;
    }
    PngMessages messages;
    png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, &messages, onPngError, onPngWarning);
    png_infop info = png ? png_create_info_struct(png) : nullptr;
    const bool ok = png && info && runPngWrite(png, info, &sink, &job);
    png_destroy_write_struct(&png, &info);
    errno = 0;
    const bool closed = std::fclose(sink.file) == 0;
    const int closeErrno = errno;
    if (!ok || sink.writeErrno || !closed) {
        const std::string why = !failure.empty()          ? failure
                                : sink.writeErrno         ? std::strerror(sink.writeErrno)
                                : !messages.error.empty() ? messages.error
                                : !closed                 ? std::strerror(closeErrno ? closeErrno : EIO)
                                : !png || !info           ? "out of memory for the PNG writer"
                                                          : "libpng error";
        error = path + ": write failed: " + why;
        return false;
    }
    return true;
}

class PngCodec final : public ImageCodec {
public:
    std::unique_ptr<ImageReader> open(const std::string& path, std::string& error) override {
        return PngReader::open(path, error);
    }
    bool write(const std::string& path, const std::vector<ImagePart>& parts, const std::vector<const void*>& pixels,
               std::string& error) override {
        if (refusesHalfPixels(path, parts, error)) return false;
        if (parts.size() != 1 || pixels.size() != 1) {
            error = path + ": a PNG holds one image";
            return false;
        }
        return writePng(path, parts[0], pixels[0], error);
    }
    bool formatSupports(const std::string&, const std::string& feature, bool& supported, std::string&) override {
        supported = feature == "alpha";
        return true;
    }
    bool takesBytes(const ImagePart& part) const override { return storesBytes(part); }
};

void onPngAppend(png_structp png, png_bytep data, png_size_t n) {
    auto* out = static_cast<std::vector<unsigned char>*>(png_get_io_ptr(png));
    out->insert(out->end(), data, data + n);
}
void onPngAppendFlush(png_structp) {}

// encodePngRgba8's libpng calls under one setjmp (no destructors between it and them).
bool runPngEncode(png_structp png, png_infop info, int width, int height, const unsigned char* rgba,
                  std::vector<unsigned char>* out) {
    if (setjmp(png_jmpbuf(png))) return false;
    png_set_write_fn(png, out, onPngAppend, onPngAppendFlush);
    png_set_compression_level(png, 6);
    png_set_IHDR(png, info, png_uint_32(width), png_uint_32(height), 8, PNG_COLOR_TYPE_RGB_ALPHA, PNG_INTERLACE_NONE,
                 PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
    png_set_sRGB_gAMA_and_cHRM(png, info, PNG_sRGB_INTENT_PERCEPTUAL);
    png_write_info(png, info);
    for (int y = 0; y < height; ++y)
        png_write_row(png, const_cast<png_bytep>(rgba + std::size_t(y) * std::size_t(width) * 4));
    png_write_end(png, info);
    return true;
}

}  // namespace

bool encodePngRgba8(int width, int height, const unsigned char* rgba, std::vector<unsigned char>& png,
                    std::string& error) {
    png.clear();
    if (width <= 0 || height <= 0) {
        error = "an empty image";
        return false;
    }
    PngMessages messages;
    png_structp w = png_create_write_struct(PNG_LIBPNG_VER_STRING, &messages, onPngError, onPngWarning);
    png_infop info = w ? png_create_info_struct(w) : nullptr;
    const bool ok = info && runPngEncode(w, info, width, height, rgba, &png);
    png_destroy_write_struct(&w, info ? &info : nullptr);
    if (!ok) error = messages.error.empty() ? "libpng could not start" : messages.error;
    return ok;
}

ImageCodec& pngCodec() {
    static PngCodec codec;
    return codec;
}

}  // namespace gouache::imagefile
