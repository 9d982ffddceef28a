// libFuzzer target: an image file's bytes through the codecs Gouache itself drives: EXR through
// OpenEXR and the libdeflate zip path (core/ExrFile.cpp), TIFF through libtiff and the mapped
// strip path (core/TiffFile.cpp), PNG through libpng (core/PngFile.cpp), JPEG through libjpeg
// (core/JpegFile.cpp). Headers are read; every
// part whose size `read` would accept (at most 65536 on a side, and here at most 4 Mi values so
// the run stays fast) is read in float, in double and, where the reader offers it, as half bits
// or 8-bit bytes, and in bands of rows where the reader reads rows (EXR, TIFF strips and tiles:
// what a tile of render --tile reads); a TIFF is also mapped. What the native readers decline
// (CMYK JPEGs, TIFFs of separate planes) is left to the OpenImageIO module, which is not fuzzed here (it is Debian's
// code). A crash, hang, sanitizer report or escaping exception is a finding; a refusal with an error is the expected
// outcome for most inputs.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "core/ImageFile.h"

namespace {

// One scratch file per process, rewritten for each input (the readers take a path).
const std::string& scratchPath() {
    static const std::string path = [] {
        const char* dir = std::getenv("TMPDIR");
        std::string p = std::string(dir && *dir ? dir : "/tmp") + "/gouache-fuzz-image-" + std::to_string(getpid());
        std::atexit([] { std::remove(scratchPath().c_str()); });
        return p;
    }();
    return path;
}

bool writeScratch(const std::uint8_t* data, std::size_t size) {
    std::FILE* f = std::fopen(scratchPath().c_str(), "wb");
    if (!f) return false;
    const bool ok = std::fwrite(data, 1, size, f) == size;
    return std::fclose(f) == 0 && ok;
}

void readEveryPart(gouache::imagefile::ImageReader& in) {
    using namespace gouache::imagefile;
    const std::vector<ImagePart> parts = in.parts();  // a copy: the reader may not change them
    for (std::size_t i = 0; i < parts.size(); ++i) {
        const ImagePart& p = parts[i];
        const int n = int(p.channels.size());
        if (p.deep || n <= 0 || p.width <= 0 || p.height <= 0 || p.width > 65536 || p.height > 65536) continue;
        if (p.channelTypes.size() != p.channels.size()) __builtin_trap();  // the contract of ImagePart
        const std::size_t values = std::size_t(p.width) * std::size_t(p.height) * std::size_t(n);
        if (values > (std::size_t(4) << 20)) continue;
        std::vector<float> f(values);
        (void)in.read(int(i), 0, n, PixelType::Float, f.data());
        // Rows: a band from a third of the way down, and one from a later channel on.
        const int y0 = p.height / 3, y1 = std::min(p.height, y0 + 7);
        (void)in.readRows(int(i), 0, n, y0, y1, f.data());
        if (n > 1) (void)in.readRows(int(i), 1, n, y0, y1, f.data());
        std::vector<double> d(values);
        (void)in.read(int(i), 0, n, PixelType::Double, d.data());
        if (n > 1) {  // a channel range that does not start at 0
            std::vector<float> tail(std::size_t(p.width) * std::size_t(p.height) * std::size_t(n - 1));
            (void)in.read(int(i), 1, n, PixelType::Float, tail.data());
        }
        if (in.readsHalf()) {
            bool allHalf = true;
            for (PixelType t : p.channelTypes) allHalf = allHalf && t == PixelType::Half;
            if (allHalf) {
                std::vector<std::uint16_t> h(values);
                (void)in.read(int(i), 0, n, PixelType::Half, h.data());
            }
        }
        if (in.readsBytes()) {  // 8-bit files as their bytes (what an 8-bit texture upload takes)
            bool allBytes = true;
            for (PixelType t : p.channelTypes) allBytes = allBytes && t == PixelType::UInt8;
            if (allBytes) {
                std::vector<std::uint8_t> b(values);
                (void)in.read(int(i), 0, n, PixelType::UInt8, b.data());
                if (n > 1) (void)in.read(int(i), 1, n, PixelType::UInt8, b.data());
            }
        }
        ImageReader::Mapped m = in.mapRgbaFloat(int(i));
        if (m.pixels) {  // every byte of the mapped rows must be readable
            const std::size_t bytes = std::size_t(p.width) * std::size_t(p.height) * 4 * sizeof(float);
            const unsigned char* b = static_cast<const unsigned char*>(m.pixels);
            unsigned sum = 0;
            for (std::size_t k = 0; k < bytes; k += 4093) sum += b[k];
            sum += b[bytes - 1];
            asm volatile("" : : "r"(sum));
        }
    }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    using namespace gouache::imagefile;
    if (size < 4) return 0;
    const bool exr = data[0] == 0x76 && data[1] == 0x2f && data[2] == 0x31 && data[3] == 0x01;
    const bool tiff = (data[0] == 'I' && data[1] == 'I' && data[2] == 42 && data[3] == 0) ||
                      (data[0] == 'M' && data[1] == 'M' && data[2] == 0 && data[3] == 42);
    static const unsigned char pngMagic[8] = {0x89, 'P', 'N', 'G', 0x0d, 0x0a, 0x1a, 0x0a};
    const bool png = size >= 8 && std::memcmp(data, pngMagic, 8) == 0;
    const bool jpeg = data[0] == 0xff && data[1] == 0xd8 && data[2] == 0xff;
    if (!exr && !tiff && !png && !jpeg) return 0;
    if (!writeScratch(data, size)) return 0;
    std::string error;
    // JPEG through the native codec's own reader (jpegCodec() would hand a CMYK file to the module).
    std::unique_ptr<ImageReader> in = exr    ? exrCodec().open(scratchPath(), error)
                                      : png  ? pngCodec().open(scratchPath(), error)
                                      : jpeg ? openJpegNative(scratchPath(), error)
                                             : openTiffNative(scratchPath(), error);
    if (!in) {
        // A refusal says why, except the native TIFF and JPEG readers' "not my layout" (the module's turn).
        if ((exr || png) && error.empty()) __builtin_trap();
        return 0;
    }
    readEveryPart(*in);
    return 0;
}
