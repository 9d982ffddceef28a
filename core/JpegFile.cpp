// JPEG through libjpeg(-turbo) directly, so that a graph with JPEG inputs or outputs never loads
// OpenImageIO (~0.17 s of start-up), and a damaged file gives one line of our own.
//
// Reading: grey and YCbCr/RGB files, baseline or progressive, as libjpeg decodes them with its
// defaults (what OpenImageIO's reader does): channels Y or R, G, B, 8-bit. CMYK and YCCK files
// are declined (null reader, empty error): OpenImageIO's module converts those. Writing: grey or
// RGB, quality 98 (OpenImageIO's default; compression "jpeg:Q" sets it), libjpeg's defaults
// otherwise (4:2:0 chroma, a JFIF header), the attributes in a comment marker; every write is
// checked, so a full disk is an error.
#include "core/ImageFile.h"
#include "core/RowWindow.h"

#include <cstdio>
// jpeglib.h needs size_t and FILE declared first.
#include <jpeglib.h>

#include <algorithm>
#include <cerrno>
#include <csetjmp>
#include <cstring>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace gouache::imagefile {

namespace {

// libjpeg reports through this: the message is kept (nothing is printed) and a fatal error
// unwinds with longjmp to the setjmp of the call in progress (its documented error model).
struct JpegErrors {
    jpeg_error_mgr mgr;
    std::jmp_buf jump;
    char message[JMSG_LENGTH_MAX] = {};
    int savedErrno = 0;  // errno when it failed: a short write's reason (libjpeg's message only guesses)
};
void onJpegError(j_common_ptr c) {
    auto* e = reinterpret_cast<JpegErrors*>(c->err);
    e->savedErrno = errno;
    (*c->err->format_message)(c, e->message);
    std::longjmp(e->jump, 1);
}
void onJpegMessage(j_common_ptr, int) {}  // warnings (a truncated file's end) are not printed
JpegErrors* installErrors(jpeg_common_struct* c, JpegErrors* e) {
    c->err = jpeg_std_error(&e->mgr);
    e->mgr.error_exit = onJpegError;
    e->mgr.emit_message = onJpegMessage;
    return e;
}

class JpegReader final : public ImageReader {
public:
    // Null with `error` set when unreadable; null with `error` empty for a CMYK/YCCK file.
    static std::unique_ptr<JpegReader> open(const std::string& path, std::string& error) {
        auto r = std::unique_ptr<JpegReader>(new JpegReader(path));
        if (!r->file_) {
            error = path + ": cannot open: " + std::strerror(errno);
            return nullptr;
        }
        if (!r->readHeader()) {
            error = r->declined_ ? "" : path + ": " + r->error_;
            return nullptr;
        }
        return r;
    }
    ~JpegReader() override {
        jpeg_destroy_decompress(&cinfo_);
        if (file_) std::fclose(file_);
    }
    const std::vector<ImagePart>& parts() const override { return parts_; }
    std::string error() const override { return error_; }
    bool readsBytes() const override { return true; }

    bool read(int part, int begin, int end, PixelType as, void* out) override {
        const ImagePart& p = parts_[0];
        const int n = int(p.channels.size());
        if (part != 0 || begin < 0 || end > n || begin >= end ||
            (as != PixelType::Float && as != PixelType::Double && as != PixelType::UInt8)) {
            error_ = path_ + ": bad channel range or type asked of the JPEG reader";
            return false;
        }
        if (decodeFailed_) return false;  // libjpeg's state after an error is not to be used again
        if (pixels_.empty() && !decode()) {
            decodeFailed_ = true;
            error_ = path_ + ": " + error_;
            return false;
        }
        const std::size_t npix = std::size_t(p.width) * std::size_t(p.height), span = std::size_t(end - begin);
        for (std::size_t i = 0; i < npix; ++i)
            for (int c = begin; c < end; ++c) {
                const unsigned char b = pixels_[i * std::size_t(n) + std::size_t(c)];
                const std::size_t o = i * span + std::size_t(c - begin);
                if (as == PixelType::UInt8) static_cast<unsigned char*>(out)[o] = b;
                else if (as == PixelType::Double) static_cast<double*>(out)[o] = double(normalisedInteger(b));
                else static_cast<float*>(out)[o] = normalisedInteger(b);
            }
        return true;
    }

    // Rows [y0, y1) through a RowWindow (core/RowWindow.h): libjpeg gives scanlines in order,
    // a progressive file's too (its coefficients buffered, as a whole decode buffers them).
    bool readRows(int part, int begin, int end, int y0, int y1, float* out) override {
        const ImagePart& p = parts_[0];
        const int n = int(p.channels.size());
        if (!rowsAskFits(p, part, begin, end, y0, y1)) {
            error_ = path_ + ": bad channel or row range asked of the JPEG reader";
            return false;
        }
        if (decodeFailed_) return false;
        const std::size_t rowBytes = std::size_t(p.width) * std::size_t(n);
        if (!window_) window_.emplace(rowBytes);
        const unsigned char* from =
            !pixels_.empty() ? pixels_.data() + std::size_t(y0) * rowBytes
                             : window_->rows(
                                   y0, y1, [&] { return restart(); },
                                   [&](int first, int to, auto rowAt) { return scanlineCalls(first, to, rowAt); });
        if (!from) {
            decodeFailed_ = true;
            error_ = path_ + ": " + (errors_.message[0] ? errors_.message : "damaged JPEG data");
            return false;
        }
        const std::size_t npix = std::size_t(p.width) * std::size_t(y1 - y0), span = std::size_t(end - begin);
        for (std::size_t i = 0; i < npix; ++i)
            for (int c = begin; c < end; ++c)
                out[i * span + std::size_t(c - begin)] = normalisedInteger(from[i * std::size_t(n) + std::size_t(c)]);
        return true;
    }

private:
    explicit JpegReader(std::string path) : path_(std::move(path)), file_(std::fopen(path_.c_str(), "rb")) {
        installErrors(reinterpret_cast<jpeg_common_struct*>(&cinfo_), &errors_);
    }

    // The libjpeg calls under one setjmp each (no object with a destructor lives across them).
    bool headerCalls() {
        if (setjmp(errors_.jump)) return false;
        jpeg_create_decompress(&cinfo_);  // its errors (out of memory) unwind here too
        jpeg_stdio_src(&cinfo_, file_);
        jpeg_read_header(&cinfo_, TRUE);
        return true;
    }
    bool decodeCalls(unsigned char* pixels, std::size_t rowBytes) {
        if (setjmp(errors_.jump)) return false;
        jpeg_start_decompress(&cinfo_);
        while (cinfo_.output_scanline < cinfo_.output_height) {
            JSAMPROW row = pixels + std::size_t(cinfo_.output_scanline) * rowBytes;
            jpeg_read_scanlines(&cinfo_, &row, 1);
        }
        jpeg_finish_decompress(&cinfo_);
        return true;
    }

    // Scanlines [first, to) (the decompressor started at the first), row y into rowAt(y).
    template <class RowAt>
    bool scanlineCalls(int first, int to, RowAt& rowAt) {
        if (setjmp(errors_.jump)) return false;
        if (!scanning_) jpeg_start_decompress(&cinfo_);
        scanning_ = true;
        if (cinfo_.output_components != int(parts_[0].channels.size()) || int(cinfo_.output_scanline) != first)
            return false;
        for (int y = first; y < to; ++y) {
            JSAMPROW row = rowAt(y);
            jpeg_read_scanlines(&cinfo_, &row, 1);
        }
        return true;
    }
    // The decompressor back at the file's start, its header read (rows come only in order).
    bool restartCalls() {
        if (setjmp(errors_.jump)) return false;
        jpeg_abort_decompress(&cinfo_);
        std::rewind(file_);
        jpeg_stdio_src(&cinfo_, file_);
        jpeg_read_header(&cinfo_, TRUE);
        cinfo_.out_color_space = cinfo_.num_components == 1 ? JCS_GRAYSCALE : JCS_RGB;
        cinfo_.mem->max_memory_to_use = 1L << 30;
        return true;
    }
    bool restart() {
        scanning_ = false;
        return restartCalls();
    }

    bool readHeader() {
        if (!headerCalls()) {
            error_ = errors_.message[0] ? errors_.message : "not a readable JPEG file";
            return false;
        }
        if (cinfo_.jpeg_color_space == JCS_CMYK || cinfo_.jpeg_color_space == JCS_YCCK) {
            declined_ = true;  // OpenImageIO's module converts these
            return false;
        }
        const bool grey = cinfo_.num_components == 1;
        cinfo_.out_color_space = grey ? JCS_GRAYSCALE : JCS_RGB;
        if (cinfo_.image_width == 0 || cinfo_.image_height == 0 || cinfo_.image_width > unsigned(kMaxImageSide) ||
            cinfo_.image_height > unsigned(kMaxImageSide)) {
            error_ = "damaged JPEG: " + std::to_string(cinfo_.image_width) + "x" + std::to_string(cinfo_.image_height);
            return false;
        }
        cinfo_.mem->max_memory_to_use = 1L << 30;  // a progressive file's coefficients, at most
        ImagePart p;
        p.width = p.fullWidth = int(cinfo_.image_width);
        p.height = p.fullHeight = int(cinfo_.image_height);
        p.channels = grey ? std::vector<std::string>{"Y"} : std::vector<std::string>{"R", "G", "B"};
        p.type = PixelType::UInt8;
        p.channelTypes.assign(p.channels.size(), PixelType::UInt8);
        p.attributes.emplace_back("oiio:ColorSpace", "sRGB");
        parts_.push_back(std::move(p));
        return true;
    }

    bool decode() {
        const ImagePart& p = parts_[0];
        const std::size_t rowBytes = std::size_t(p.width) * p.channels.size();
        // After readRows the decompressor is part way down: the whole image starts from the top.
        if (window_ && window_->started() && !restart()) {
            error_ = errors_.message[0] ? errors_.message : "damaged JPEG data";
            return false;
        }
        if (window_) window_->release();
        pixels_.resize(rowBytes * std::size_t(p.height));
        if (!decodeCalls(pixels_.data(), rowBytes) || cinfo_.output_components != int(p.channels.size())) {
            error_ = errors_.message[0] ? errors_.message : "damaged JPEG data";
            pixels_.clear();
            return false;
        }
        return true;
    }

    std::string path_;
    std::FILE* file_ = nullptr;
    JpegErrors errors_;
    jpeg_decompress_struct cinfo_{};
    std::vector<ImagePart> parts_;
    std::vector<unsigned char> pixels_;
    bool declined_ = false, decodeFailed_ = false;
    bool scanning_ = false;            // jpeg_start_decompress called (readRows)
    std::optional<RowWindow> window_;  // readRows' rows
    std::string error_;
};

// The libjpeg calls of a write under one setjmp: height rows of width·components bytes, or of
// floats rounded into `scratch` row by row; from p->rows where they are still arriving.
bool jpegWriteCalls(jpeg_compress_struct* c, JpegErrors* e, std::FILE* file, int width, int height, int components,
                    int quality, const std::string* comment, const void* pixels, const ImagePart* p,
                    unsigned char* scratch) {
    if (setjmp(e->jump)) return false;
    jpeg_create_compress(c);
    jpeg_stdio_dest(c, file);
    c->image_width = JDIMENSION(width);
    c->image_height = JDIMENSION(height);
    c->input_components = components;
    c->in_color_space = components == 1 ? JCS_GRAYSCALE : JCS_RGB;
    jpeg_set_defaults(c);
    jpeg_set_quality(c, quality, TRUE);
    errno = 0;
    jpeg_start_compress(c, TRUE);
    if (!comment->empty())
        jpeg_write_marker(c, JPEG_COM, reinterpret_cast<const JOCTET*>(comment->data()), unsigned(comment->size()));
    const std::size_t rowBytes = std::size_t(width) * std::size_t(components);
    while (c->next_scanline < c->image_height) {
        const int y = int(c->next_scanline);
        if (!p->rowsArrived(y + 1)) {
            std::snprintf(e->message, sizeof e->message, "the pixels did not arrive (readback failed)");
            return false;
        }
        // Row y as the file stores it: given (bytePixels) or rounded from floats into `scratch`.
        const void* in = p->rows ? p->rows->rowData(y)
                                 : static_cast<const unsigned char*>(pixels) +
                                       std::size_t(y) * rowBytes * (p->bytePixels ? 1 : sizeof(float));
        JSAMPROW row = const_cast<JSAMPROW>(static_cast<const unsigned char*>(in));
        if (!p->bytePixels) {
            const float* f = static_cast<const float*>(in);
            for (std::size_t i = 0; i < rowBytes; ++i) scratch[i] = storedInteger<std::uint8_t>(f[i]);
            row = scratch;
        }
        jpeg_write_scanlines(c, &row, 1);
        if (p->rows) p->rows->release(y + 1);  // written: over a ring the producer may reuse it
    }
    jpeg_finish_compress(c);
    return true;
}

bool writeJpeg(const std::string& path, const ImagePart& p, const void* pixels, std::string& error) {
    const int n = int(p.channels.size());
    if ((n != 1 && n != 3) || p.type != PixelType::UInt8 || p.width <= 0 || p.height <= 0) {
        error = path + ": JPEG stores 1 or 3 channels of 8 bits";
        return false;
    }
    int quality = 98;  // OpenImageIO's default; "jpeg:Q" sets it
    if (auto c = p.compression.find(':'); c != std::string::npos)
        quality = std::clamp(std::atoi(p.compression.c_str() + c + 1), 1, 100);
    // Floats are rounded to the stored bytes a row at a time, as they arrive (a ring of rows will do).
    std::vector<unsigned char> scratch(std::size_t(p.width) * std::size_t(n));
    std::string comment;  // provenance, as the other formats carry it in their headers
    for (const auto& [key, value] : p.attributes)
        if (key.rfind("oiio:", 0) != 0) comment += (comment.empty() ? "" : "\n") + key + ": " + value;
    if (comment.size() > 60000) comment.resize(60000);
    std::FILE* file = std::fopen(path.c_str(), "wb");
    if (!file) {
        error = path + ": cannot create the file: " + std::strerror(errno);
        return false;
    }
    JpegErrors errors;
    jpeg_compress_struct c{};
    installErrors(reinterpret_cast<jpeg_common_struct*>(&c), &errors);
    const bool ok =
        jpegWriteCalls(&c, &errors, file, p.width, p.height, n, quality, &comment, pixels, &p, scratch.data());
    jpeg_destroy_compress(&c);
    errno = 0;
    const bool flushed = std::fflush(file) == 0 && !std::ferror(file);
    const bool closed = std::fclose(file) == 0;
    if (!ok || !flushed || !closed) {
        const int why = errors.savedErrno ? errors.savedErrno : errno;
        error = path + ": write failed: " +
                (why                 ? std::strerror(why)
                 : errors.message[0] ? std::string(errors.message)
                                     : std::strerror(EIO));
        return false;
    }
    return true;
}

class JpegCodec final : public ImageCodec {
public:
    std::unique_ptr<ImageReader> open(const std::string& path, std::string& error) override {
        if (auto r = JpegReader::open(path, error)) return r;
        if (!error.empty()) return nullptr;
        ImageCodec* oiio = oiioCodec(error);  // a CMYK or YCCK file
        return oiio ? oiio->open(path, error) : nullptr;
    }
    bool write(const std::string& path, const std::vector<ImagePart>& parts, const std::vector<const void*>& pixels,
               std::string& error) override {
        if (refusesHalfPixels(path, parts, error)) return false;
        if (parts.size() != 1 || pixels.size() != 1) {
            error = path + ": a JPEG holds one image";
            return false;
        }
        return writeJpeg(path, parts[0], pixels[0], error);
    }
    bool formatSupports(const std::string&, const std::string& feature, bool& supported, std::string&) override {
        supported = false;  // no alpha, one image
        (void)feature;
        return true;
    }
    bool takesBytes(const ImagePart& part) const override { return storesBytes(part); }
};

}  // namespace

std::unique_ptr<ImageReader> openJpegNative(const std::string& path, std::string& error) {
    return JpegReader::open(path, error);
}

ImageCodec& jpegCodec() {
    static JpegCodec codec;
    return codec;
}

}  // namespace gouache::imagefile
