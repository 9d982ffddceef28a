// The EXR codec (core/ImageFile.h) on OpenEXR's C++ API, without OpenImageIO.
//
// Reading follows what OpenImageIO presented before this codec existed, so `read` chooses the
// same channels: parts are subimages named by their `name` attribute; channels are ordered as
// OpenImageIO orders them (by layer, the part before the last '.', then R, G, B, Y, A, Z, Zback
// and their long names first, then the file's own order), alpha is the channel named A or Alpha.
// What OpenImageIO did not read, this does as OpenEXR's RGBA interface does: luminance/chroma
// files (Y, RY, BY with subsampled chroma) come out as R, G, B(, A), converted by
// Imf::RgbaInputFile. Tiled mip/rip files give level 0; deep parts are refused by the caller.
//
// Writing stores the header attributes OpenImageIO stored (DateTime as capDate, the other
// strings under their own names, oiio:* never), scanline parts, `type` set, zip by default. A
// file is written through a stream that checks every write and the final close, so a full disk
// is an error, never a truncated file reported as written.
#include "core/ImageFile.h"

#include <ImfChannelList.h>
#include <ImfCompression.h>
#include <ImfEnvmapAttribute.h>
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>
#include <ImfIO.h>
#include <ImfInputPart.h>
#include <ImfMultiPartInputFile.h>
#include <ImfMultiPartOutputFile.h>
#include <ImfOutputFile.h>
#include <ImfOutputPart.h>
#include <ImfPartType.h>
#include <ImfRgbaFile.h>
#include <ImfStringAttribute.h>
#include <ImfThreading.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <mutex>
#include <thread>

namespace gouache::imagefile {

namespace {

std::string oneLine(std::string s) {
    for (char& c : s)
        if (c == '\n' || c == '\r') c = ' ';
    while (!s.empty() && s.back() == ' ') s.pop_back();
    return s.empty() ? "unknown OpenEXR error" : s;
}

bool iequals(const std::string& a, const char* b) {
    const std::size_t n = std::strlen(b);
    if (a.size() != n) return false;
    for (std::size_t i = 0; i < n; ++i)
        if (std::tolower(static_cast<unsigned char>(a[i])) != std::tolower(static_cast<unsigned char>(b[i])))
            return false;
    return true;
}

// OpenImageIO's order of well-known channel names within a layer.
int specialIndex(const std::string& suffix) {
    static const char* special[] = {"R", "Red", "G", "Green", "B", "Blue", "Y", "real", "imag", "A", "Alpha",
                                    "AR", "RA", "AG", "GA", "AB", "BA", "Z", "Depth", "Zback"};
    for (int i = 0; i < int(std::size(special)); ++i)
        if (iequals(suffix, special[i])) return i;
    return 1000;
}

PixelType fromExr(Imf::PixelType t) {
    switch (t) {
        case Imf::UINT: return PixelType::UInt32;
        case Imf::HALF: return PixelType::Half;
        case Imf::FLOAT: return PixelType::Float;
        default: return PixelType::Unknown;
    }
}

int widthOf(PixelType t) {
    switch (t) {
        case PixelType::Half: return 2;
        case PixelType::UInt32:
        case PixelType::Float: return 4;
        default: return 0;
    }
}

void initThreads() {
    static std::once_flag once;
    std::call_once(once, [] {
        // As OpenImageIO did: OpenEXR's pool decodes and encodes chunks on every core.
        Imf::setGlobalThreadCount(int(std::max(1u, std::thread::hardware_concurrency())));
    });
}

// One part as read: our channel order mapped to the file's channel names.
struct PartLayout {
    std::vector<std::string> fileNames;  // per channel of ImagePart::channels
    bool lumaChroma = false;             // read through Imf::RgbaInputFile (Y, RY, BY)
};

class ExrReader final : public ImageReader {
public:
    ExrReader(std::string path, std::unique_ptr<Imf::MultiPartInputFile> file, std::vector<ImagePart> parts,
              std::vector<PartLayout> layouts)
        : path_(std::move(path)), file_(std::move(file)), parts_(std::move(parts)), layouts_(std::move(layouts)) {}

    const std::vector<ImagePart>& parts() const override { return parts_; }
    std::string error() const override { return error_; }

    bool read(int partIndex, int begin, int end, PixelType as, void* out) override {
        if (partIndex < 0 || partIndex >= int(parts_.size()) || begin < 0 || end > int(parts_[partIndex].channels.size()) ||
            begin >= end || (as != PixelType::Float && as != PixelType::Double)) {
            error_ = path_ + ": bad channel range or type asked of the EXR reader";
            return false;
        }
        const ImagePart& p = parts_[partIndex];
        const std::size_t span = std::size_t(end - begin);
        const std::size_t count = std::size_t(p.width) * std::size_t(p.height) * span;
        std::vector<float> staging;
        float* dst = static_cast<float*>(out);
        if (as == PixelType::Double) {
            staging.resize(count);
            dst = staging.data();
        }
        try {
            if (layouts_[partIndex].lumaChroma) readLumaChroma(p, begin, end, dst);
            else readChannels(partIndex, begin, end, dst);
        } catch (const std::exception& e) {
            error_ = path_ + ": " + oneLine(e.what());
            return false;
        }
        if (as == PixelType::Double) {
            double* d = static_cast<double*>(out);
            for (std::size_t i = 0; i < count; ++i) d[i] = double(staging[i]);
        }
        return true;
    }

private:
    void readChannels(int partIndex, int begin, int end, float* dst) {
        const ImagePart& p = parts_[partIndex];
        Imf::InputPart part(*file_, partIndex);
        const Imath::Box2i dw = part.header().dataWindow();
        const std::size_t span = std::size_t(end - begin);
        const std::size_t xStride = sizeof(float) * span, yStride = xStride * std::size_t(p.width);
        Imf::FrameBuffer fb;
        for (int c = begin; c < end; ++c)
            fb.insert(layouts_[partIndex].fileNames[std::size_t(c)],
                      Imf::Slice::Make(Imf::FLOAT, dst + (c - begin), dw, xStride, yStride));
        part.setFrameBuffer(fb);
        part.readPixels(dw.min.y, dw.max.y);
    }

    // R, G, B(, A) from luminance and subsampled chroma, as OpenEXR's RGBA interface converts them.
    void readLumaChroma(const ImagePart& p, int begin, int end, float* dst) {
        Imf::RgbaInputFile in(path_.c_str());
        const Imath::Box2i dw = in.dataWindow();
        std::vector<Imf::Rgba> rgba(std::size_t(p.width) * std::size_t(p.height));
        in.setFrameBuffer(rgba.data() - dw.min.x - std::ptrdiff_t(dw.min.y) * p.width, 1, std::size_t(p.width));
        in.readPixels(dw.min.y, dw.max.y);
        const std::size_t span = std::size_t(end - begin);
        for (std::size_t i = 0; i < rgba.size(); ++i) {
            const float v[4] = {float(rgba[i].r), float(rgba[i].g), float(rgba[i].b), float(rgba[i].a)};
            for (int c = begin; c < end; ++c) {
                const std::string& n = p.channels[std::size_t(c)];
                dst[i * span + std::size_t(c - begin)] = n == "R" ? v[0] : n == "G" ? v[1] : n == "B" ? v[2] : v[3];
            }
        }
    }

    std::string path_;
    std::unique_ptr<Imf::MultiPartInputFile> file_;
    std::vector<ImagePart> parts_;
    std::vector<PartLayout> layouts_;
    std::string error_;
};

// A file output stream whose every failure is remembered, the final flush and close included
// (OpenEXR writes its offset table in a destructor, where errors cannot be thrown).
class CheckedOStream final : public Imf::OStream {
public:
    explicit CheckedOStream(const std::string& path) : Imf::OStream(path.c_str()), file_(std::fopen(path.c_str(), "wb")) {
        if (!file_) error_ = std::strerror(errno);
    }
    ~CheckedOStream() override {
        if (file_) std::fclose(file_);
    }
    bool opened() const { return file_ != nullptr; }
    void write(const char c[], int n) override {
        if (file_ && error_.empty() && std::fwrite(c, 1, std::size_t(n), file_) != std::size_t(n))
            error_ = std::strerror(errno);
    }
    uint64_t tellp() override { return file_ ? uint64_t(std::ftell(file_)) : 0; }
    void seekp(uint64_t pos) override {
        if (file_ && error_.empty() && std::fseek(file_, long(pos), SEEK_SET) != 0) error_ = std::strerror(errno);
    }
    // Flushes and closes; the first error seen, or empty.
    std::string finish() {
        if (file_) {
            if (std::fflush(file_) != 0 && error_.empty()) error_ = std::strerror(errno);
            if (std::fclose(file_) != 0 && error_.empty()) error_ = std::strerror(errno);
            file_ = nullptr;
        }
        return error_;
    }
    const std::string& error() const { return error_; }

private:
    std::FILE* file_;
    std::string error_;
};

bool parseCompression(const std::string& value, Imf::Header& h, std::string& error) {
    std::string name = value, level;
    if (auto colon = value.find(':'); colon != std::string::npos) {
        name = value.substr(0, colon);
        level = value.substr(colon + 1);
    }
    static const std::pair<const char*, Imf::Compression> names[] = {
        {"none", Imf::NO_COMPRESSION},     {"rle", Imf::RLE_COMPRESSION},     {"zips", Imf::ZIPS_COMPRESSION},
        {"zip", Imf::ZIP_COMPRESSION},     {"piz", Imf::PIZ_COMPRESSION},     {"pxr24", Imf::PXR24_COMPRESSION},
        {"b44", Imf::B44_COMPRESSION},     {"b44a", Imf::B44A_COMPRESSION},   {"dwaa", Imf::DWAA_COMPRESSION},
        {"dwab", Imf::DWAB_COMPRESSION}};
    if (name.empty()) name = "zip";
    for (const auto& [n, c] : names)
        if (name == n) {
            h.compression() = c;
            if (!level.empty()) {
                try {
                    if (c == Imf::ZIP_COMPRESSION || c == Imf::ZIPS_COMPRESSION) h.zipCompressionLevel() = std::stoi(level);
                    else if (c == Imf::DWAA_COMPRESSION || c == Imf::DWAB_COMPRESSION) h.dwaCompressionLevel() = std::stof(level);
                } catch (const std::exception&) {
                    error = "compression level in \"" + value + "\" is not a number";
                    return false;
                }
            }
            return true;
        }
    error = "unknown EXR compression \"" + value + "\"";
    return false;
}

Imf::PixelType toExr(PixelType t) {
    if (t == PixelType::Half) return Imf::HALF;
    if (t == PixelType::UInt32) return Imf::UINT;
    return Imf::FLOAT;
}

Imf::Header makeHeader(const ImagePart& p, bool multipart, std::string& error) {
    const Imath::Box2i data(Imath::V2i(p.x, p.y), Imath::V2i(p.x + p.width - 1, p.y + p.height - 1));
    const int fw = p.fullWidth > 0 ? p.fullWidth : p.width, fh = p.fullHeight > 0 ? p.fullHeight : p.height;
    const Imath::Box2i display(Imath::V2i(p.fullX, p.fullY), Imath::V2i(p.fullX + fw - 1, p.fullY + fh - 1));
    Imf::Header h(display, data);
    for (std::size_t c = 0; c < p.channels.size(); ++c)
        h.channels().insert(p.channels[c], Imf::Channel(toExr(c < p.channelTypes.size() ? p.channelTypes[c] : p.type)));
    parseCompression(p.compression, h, error);
    for (const auto& [key, value] : p.attributes) {
        if (key.rfind("oiio:", 0) == 0) continue;
        h.insert(key == "DateTime" ? "capDate" : key, Imf::StringAttribute(value));
    }
    h.setType(Imf::SCANLINEIMAGE);
    if (multipart || !p.name.empty()) h.setName(p.name);
    return h;
}

// OpenEXR writes each channel from a slice of its own type: half channels are converted here
// (Imath's round-to-nearest-even, as OpenImageIO converts), into `halves`.
Imf::FrameBuffer frameBufferFor(const ImagePart& p, const Imf::Header& h, const float* pixels,
                                std::vector<Imath::half>& halves) {
    Imf::FrameBuffer fb;
    const std::size_t nch = p.channels.size();
    const std::size_t npix = std::size_t(p.width) * std::size_t(p.height);
    std::vector<std::size_t> halfChannels;
    for (std::size_t c = 0; c < nch; ++c)
        if (toExr(c < p.channelTypes.size() ? p.channelTypes[c] : p.type) == Imf::HALF) halfChannels.push_back(c);
    if (!halfChannels.empty()) {
        halves.resize(npix * nch);
        if (halfChannels.size() == nch) {
            for (std::size_t i = 0; i < npix * nch; ++i) halves[i] = Imath::half(pixels[i]);
        } else {
            for (std::size_t i = 0; i < npix; ++i)
                for (std::size_t c : halfChannels) halves[i * nch + c] = Imath::half(pixels[i * nch + c]);
        }
    }
    for (std::size_t c = 0; c < nch; ++c) {
        const bool half = std::find(halfChannels.begin(), halfChannels.end(), c) != halfChannels.end();
        if (half)
            fb.insert(p.channels[c], Imf::Slice::Make(Imf::HALF, halves.data() + c, h.dataWindow(),
                                                      sizeof(Imath::half) * nch, sizeof(Imath::half) * nch * std::size_t(p.width)));
        else
            fb.insert(p.channels[c], Imf::Slice::Make(Imf::FLOAT, pixels + c, h.dataWindow(), sizeof(float) * nch,
                                                      sizeof(float) * nch * std::size_t(p.width)));
    }
    return fb;
}

class ExrCodec final : public ImageCodec {
public:
    std::unique_ptr<ImageReader> open(const std::string& path, std::string& error) override {
        initThreads();
        std::unique_ptr<Imf::MultiPartInputFile> file;
        try {
            file = std::make_unique<Imf::MultiPartInputFile>(path.c_str(), Imf::globalThreadCount());
        } catch (const std::exception& e) {
            error = path + ": " + oneLine(e.what());
            return nullptr;
        }
        std::vector<ImagePart> parts;
        std::vector<PartLayout> layouts;
        for (int i = 0; i < file->parts(); ++i) {
            const Imf::Header& h = file->header(i);
            ImagePart p;
            PartLayout layout;
            if (h.hasName()) p.name = h.name();
            const Imath::Box2i dw = h.dataWindow(), disp = h.displayWindow();
            p.x = dw.min.x;
            p.y = dw.min.y;
            p.width = dw.max.x - dw.min.x + 1;
            p.height = dw.max.y - dw.min.y + 1;
            p.fullX = disp.min.x;
            p.fullY = disp.min.y;
            p.fullWidth = disp.max.x - disp.min.x + 1;
            p.fullHeight = disp.max.y - disp.min.y + 1;
            p.deep = h.hasType() && Imf::isDeepData(h.type());
            for (auto it = h.begin(); it != h.end(); ++it)
                if (const auto* s = dynamic_cast<const Imf::StringAttribute*>(&it.attribute()))
                    p.attributes.emplace_back(std::string(it.name()) == "capDate" ? "DateTime" : it.name(), s->value());
            if (const auto* env = h.findTypedAttribute<Imf::EnvmapAttribute>("envmap"))
                p.attributes.emplace_back("exr:envmap", env->value() == Imf::ENVMAP_CUBE ? "cube" : "latlong");

            struct Named {
                std::string name, layer, suffix;
                int special, order;
                Imf::PixelType type;
                bool subsampled;
            };
            std::vector<Named> chans;
            bool subsampled = false;
            for (auto c = h.channels().begin(); c != h.channels().end(); ++c) {
                Named n{c.name(), "", c.name(), 0, int(chans.size()), c.channel().type,
                        c.channel().xSampling != 1 || c.channel().ySampling != 1};
                if (auto dot = n.name.rfind('.'); dot != std::string::npos) {
                    n.layer = n.name.substr(0, dot);
                    n.suffix = n.name.substr(dot + 1);
                }
                n.special = specialIndex(n.suffix);
                subsampled = subsampled || n.subsampled;
                chans.push_back(std::move(n));
            }
            auto has = [&](const char* name) {
                return std::any_of(chans.begin(), chans.end(), [&](const Named& n) { return n.name == name; });
            };
            if (subsampled) {
                // Luminance/chroma (Y, RY, BY; chroma at half resolution) is what OpenEXR's RGBA
                // interface converts; any other subsampled layout is refused.
                if (!(has("Y") && has("RY") && has("BY")) || i != 0 || file->parts() != 1) {
                    error = path + ": subsampled channels other than a single-part luminance/chroma image (Y, RY, BY) "
                                   "are not supported";
                    return nullptr;
                }
                layout.lumaChroma = true;
                for (const char* n : {"R", "G", "B"}) {
                    p.channels.push_back(n);
                    p.channelTypes.push_back(PixelType::Half);
                }
                if (has("A")) {
                    p.channels.push_back("A");
                    p.channelTypes.push_back(PixelType::Half);
                    p.alpha = 3;
                }
                p.type = PixelType::Half;
                parts.push_back(std::move(p));
                layouts.push_back(std::move(layout));
                continue;
            }
            std::stable_sort(chans.begin(), chans.end(), [](const Named& a, const Named& b) {
                if (a.layer != b.layer) return a.layer < b.layer;
                if (a.special != b.special) return a.special < b.special;
                return a.order < b.order;
            });
            PixelType widest = PixelType::Unknown;
            for (const Named& n : chans) {
                const PixelType t = fromExr(n.type);
                p.channels.push_back(n.name);
                p.channelTypes.push_back(t);
                layout.fileNames.push_back(n.name);
                if (widest == PixelType::Unknown || widthOf(t) > widthOf(widest) ||
                    (widthOf(t) == widthOf(widest) && t == PixelType::Float))
                    widest = t;
                if (p.alpha < 0 && (n.name == "A" || n.name == "Alpha" || n.name == "alpha"))
                    p.alpha = int(p.channels.size()) - 1;
            }
            p.type = widest == PixelType::Unknown ? PixelType::Half : widest;
            parts.push_back(std::move(p));
            layouts.push_back(std::move(layout));
        }
        return std::make_unique<ExrReader>(path, std::move(file), std::move(parts), std::move(layouts));
    }

    bool write(const std::string& path, const std::vector<ImagePart>& parts, const std::vector<const float*>& pixels,
               std::string& error) override {
        initThreads();
        if (parts.empty() || pixels.size() != parts.size()) {
            error = path + ": nothing to write";
            return false;
        }
        const bool multipart = parts.size() > 1;
        std::vector<Imf::Header> headers;
        for (const ImagePart& p : parts) {
            std::string why;
            headers.push_back(makeHeader(p, multipart, why));
            if (!why.empty()) {
                error = path + ": " + why;
                return false;
            }
        }
        CheckedOStream stream(path);
        if (!stream.opened()) {
            error = path + ": cannot create the file: " + stream.error();
            return false;
        }
        try {
            if (!multipart) {
                std::vector<Imath::half> halves;
                Imf::OutputFile out(stream, headers[0], Imf::globalThreadCount());
                out.setFrameBuffer(frameBufferFor(parts[0], headers[0], pixels[0], halves));
                out.writePixels(parts[0].height);
            } else {
                Imf::MultiPartOutputFile out(stream, headers.data(), int(headers.size()), false, Imf::globalThreadCount());
                for (std::size_t i = 0; i < parts.size(); ++i) {
                    std::vector<Imath::half> halves;
                    Imf::OutputPart part(out, int(i));
                    part.setFrameBuffer(frameBufferFor(parts[i], headers[i], pixels[i], halves));
                    part.writePixels(parts[i].height);
                }
            }
        } catch (const std::exception& e) {
            stream.finish();
            error = path + ": " + oneLine(e.what());
            return false;
        }
        if (std::string why = stream.finish(); !why.empty()) {
            error = path + ": write failed: " + why;
            return false;
        }
        return true;
    }

    bool formatSupports(const std::string&, const std::string& feature, bool& supported, std::string&) override {
        supported = feature == "alpha" || feature == "multiimage";
        return true;
    }
};

}  // namespace

ImageCodec& exrCodec() {
    static ExrCodec codec;
    return codec;
}

}  // namespace gouache::imagefile
