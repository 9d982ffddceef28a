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
#include "core/EveryCore.h"
#include "core/HalfFloat.h"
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
#include <ImfTiledOutputFile.h>
#include <ImfTiledOutputPart.h>

#include <fcntl.h>
#include <immintrin.h>
#include <libdeflate.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <functional>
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
    static const char* special[] = {"R",     "Red", "G",  "Green", "B",  "Blue", "Y",  "real", "imag",  "A",
                                    "Alpha", "AR",  "RA", "AG",    "GA", "AB",   "BA", "Z",    "Depth", "Zback"};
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

// The stored size of OpenEXR's fixed-size attribute types; -1: variable or unknown.
int fixedSizeOfExrType(const std::string& type) {
    static const std::pair<const char*, int> sizes[] = {{"box2i", 16},
                                                        {"box2f", 16},
                                                        {"compression", 1},
                                                        {"envmap", 1},
                                                        {"lineOrder", 1},
                                                        {"deepImageState", 1},
                                                        {"int", 4},
                                                        {"float", 4},
                                                        {"double", 8},
                                                        {"rational", 8},
                                                        {"timecode", 8},
                                                        {"keycode", 28},
                                                        {"chromaticities", 32},
                                                        {"tiledesc", 9},
                                                        {"v2i", 8},
                                                        {"v2f", 8},
                                                        {"v2d", 16},
                                                        {"v3i", 12},
                                                        {"v3f", 12},
                                                        {"v3d", 24},
                                                        {"m33f", 36},
                                                        {"m33d", 72},
                                                        {"m44f", 64},
                                                        {"m44d", 128}};
    for (const auto& [name, size] : sizes)
        if (type == name) return size;
    return -1;
}

// The chunks of a tiled part: its tiles over every level, as OpenEXR's tile description counts
// them (level mode and rounding in the low and high nibble of `mode`); -1: a mode it does not know.
std::int64_t tileChunks(std::int64_t width, std::int64_t height, std::uint32_t tileX, std::uint32_t tileY,
                        unsigned mode) {
    if (tileX == 0 || tileY == 0) return -1;
    const unsigned levelMode = mode & 0x0f, rounding = mode >> 4;
    if (levelMode > 2 || rounding > 1) return -1;
    auto levels = [&](std::int64_t side) {  // floor or ceil of log2(side), plus one
        int n = 0;
        while ((std::int64_t(1) << (n + 1)) <= side) ++n;
        if (rounding == 1 && (std::int64_t(1) << n) < side) ++n;
        return n + 1;
    };
    auto sideAt = [&](std::int64_t side, int level) {
        const std::int64_t d = std::int64_t(1) << level;
        return std::max<std::int64_t>(1, rounding == 1 ? (side + d - 1) / d : side / d);
    };
    auto tiles = [&](std::int64_t w, std::int64_t h) { return ((w + tileX - 1) / tileX) * ((h + tileY - 1) / tileY); };
    if (levelMode == 0) return tiles(width, height);
    std::int64_t n = 0;
    if (levelMode == 1) {
        for (int l = 0, count = levels(std::max(width, height)); l < count; ++l)
            n += tiles(sideAt(width, l), sideAt(height, l));
    } else {
        for (int ly = 0, cy = levels(height); ly < cy; ++ly)
            for (int lx = 0, cx = levels(width); lx < cx; ++lx) n += tiles(sideAt(width, lx), sideAt(height, ly));
    }
    return n;
}

// OpenEXR's C++ reader allocates what a file declares before it reads it: an attribute's size,
// the chunk offset tables (one entry per chunk of the data window), line buffers as wide as the
// data window, and, when an offset table is damaged, each chunk's declared size while it
// rebuilds the table. A damaged or hostile file of a few bytes can so make `validate` take
// gigabytes. This walks the headers and offset tables first, as the file format document lays
// them out, and refuses a file whose attributes run past its end or disagree with their type's
// size, whose data window is empty or wider or taller than kMaxImageSide, whose offset tables
// could not fit in it, or whose offset table points outside it (OpenEXR would rebuild that one
// table; here the file is refused as damaged). Deep files are refused (Gouache reads none).
// What it cannot interpret it leaves to OpenEXR. Empty: the file may be opened.
std::string exrHeaderProblem(const std::string& path) {
    const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
    if (fd < 0) return {};  // OpenEXR's own open reports it
    struct stat st {};
    if (fstat(fd, &st) != 0 || !S_ISREG(st.st_mode) || st.st_size < 8) {
        ::close(fd);
        return {};
    }
    const std::size_t size = std::size_t(st.st_size);
    void* map = ::mmap(nullptr, size, PROT_READ, MAP_PRIVATE, fd, 0);
    ::close(fd);
    if (map == MAP_FAILED) return {};
    const unsigned char* b = static_cast<const unsigned char*>(map);
    struct Unmap {
        void* p;
        std::size_t n;
        ~Unmap() { ::munmap(p, n); }
    } unmap{map, size};

    auto u32 = [&](std::size_t at) {
        return std::uint32_t(b[at]) | std::uint32_t(b[at + 1]) << 8 | std::uint32_t(b[at + 2]) << 16 |
               std::uint32_t(b[at + 3]) << 24;
    };
    auto i32 = [&](std::size_t at) { return std::int32_t(u32(at)); };
    auto u64 = [&](std::size_t at) { return std::uint64_t(u32(at)) | std::uint64_t(u32(at + 4)) << 32; };
    const std::uint32_t version = u32(4);
    const bool singleTiled = version & 0x200, multiPart = version & 0x1000;
    std::size_t at = 8;
    // A name as OpenEXR's Xdr reads one: up to and including its null byte, but never more than
    // 256 bytes (with or without the long-names flag: OpenEXR 3.1 reads long names either way),
    // so that a longer one runs into what follows, as it does in OpenEXR. False: the file ends
    // first.
    const std::size_t maxName = 255;
    auto name = [&](std::string& out) {
        out.clear();
        while (out.size() <= maxName) {
            if (at >= size) return false;
            const unsigned char c = b[at++];
            if (c == 0) return true;
            out.push_back(char(c));
        }
        return true;
    };
    struct PartChunks {
        std::uint64_t atLeast = 0;  // a lower bound on its chunks
        std::int64_t exactly = -1;  // its offset table's length; -1: not known here
        bool tiled = false;
    };
    std::vector<PartChunks> parts;
    std::string attribute, type;
    for (int part = 0;; ++part) {
        if (multiPart && at < size && b[at] == 0) break;  // the empty header ends the list
        // What OpenEXR's default header holds where the file says nothing: a 64 x 64 data
        // window, zip compression.
        bool tiled = singleTiled && !multiPart;
        std::int64_t width = 64, height = 64, chunkCount = -1;
        int compression = 3;
        std::uint32_t tileX = 0, tileY = 0;
        unsigned tileMode = 0;
        for (;;) {
            if (!name(attribute)) return "its header is cut short or malformed";
            if (attribute.empty()) break;
            if (!name(type) || at + 4 > size) return "its header is cut short or malformed";
            const std::int32_t bytes = i32(at);
            at += 4;
            if (bytes < 0 || std::size_t(bytes) > size - at)
                return "its header's attribute \"" + attribute + "\" claims " + std::to_string(bytes) +
                       " bytes, more than the file holds";
            const std::size_t value = at;
            at += std::size_t(bytes);
            // OpenEXR reads a fixed-size type's value whatever size the file gives, and a preview
            // allocates its width x height before reading: both must agree with the size.
            if (const int expected = fixedSizeOfExrType(type); expected >= 0 && bytes != expected)
                return "its header's attribute \"" + attribute + "\" has " + std::to_string(bytes) + " bytes; a " +
                       type + " has " + std::to_string(expected);
            // OpenEXR reads a channel list up to its empty name, whatever size the file gives:
            // it must end exactly where the size says (name, then type, pLinear, 3 reserved
            // bytes, x and y sampling), or OpenEXR would read on into what follows.
            if (type == "chlist") {
                std::size_t c = value;
                const std::size_t end = value + std::size_t(bytes);
                bool fits = false;
                while (c < end) {
                    std::size_t n = 0;
                    while (c + n < end && b[c + n] != 0 && n <= 255) ++n;
                    if (c + n >= end || b[c + n] != 0) break;
                    if (n == 0) {
                        fits = c + 1 == end;
                        break;
                    }
                    c += n + 1 + 16;
                }
                if (!fits)
                    return "its header's channel list \"" + attribute + "\" does not end where its " +
                           std::to_string(bytes) + " bytes do";
            }
            if (type == "preview" &&
                (bytes < 8 || std::uint64_t(u32(value)) * u32(value + 4) * 4 != std::uint64_t(bytes) - 8))
                return "its header's preview image \"" + attribute + "\" does not match its " + std::to_string(bytes) +
                       " bytes";
            // OpenEXR keeps the last of repeated attributes; so does this.
            if (attribute == "dataWindow" && type == "box2i") {
                width = std::int64_t(i32(value + 8)) - i32(value) + 1;
                height = std::int64_t(i32(value + 12)) - i32(value + 4) + 1;
            } else if (attribute == "compression" && type == "compression") {
                compression = b[value];
            } else if (attribute == "tiles" && type == "tiledesc") {
                tileX = u32(value);
                tileY = u32(value + 4);
                tileMode = b[value + 8];
            } else if (attribute == "type" && type == "string") {
                const std::string t(reinterpret_cast<const char*>(b + value), std::size_t(bytes));
                if (t == "deepscanline" || t == "deeptile") return "deep images are not supported";
                tiled = t == "tiledimage";
            } else if (attribute == "chunkCount" && type == "int") {
                chunkCount = i32(value);
            }
        }
        PartChunks pc;
        pc.tiled = tiled;
        if (width <= 0 || height <= 0)
            return "its header's data window is empty (" + std::to_string(width) + "x" + std::to_string(height) + ")";
        if (width > kMaxImageSide || height > kMaxImageSide)
            return "its header claims " + std::to_string(width) + "x" + std::to_string(height) +
                   " stored pixels; at most " + std::to_string(kMaxImageSide) + " on a side";
        if (tiled) {
            pc.exactly = tileChunks(width, height, tileX, tileY, tileMode);
            if (tileX > 0 && tileY > 0)
                pc.atLeast =
                    ((std::uint64_t(width) + tileX - 1) / tileX) * ((std::uint64_t(height) + tileY - 1) / tileY);
        } else {
            // Lines per chunk of each compression (OpenEXR's numbering); an unknown one
            // (newer than this reader) counts as the largest, so that the bound stays a lower one.
            static const int linesPerChunk[] = {1, 1, 1, 16, 32, 16, 32, 32, 32, 256};
            const bool known = compression >= 0 && compression < 10;
            const int lines = known ? linesPerChunk[compression] : 256;
            pc.atLeast = (std::uint64_t(height) + lines - 1) / std::uint64_t(lines);
            if (known) pc.exactly = std::int64_t(pc.atLeast);
        }
        if (multiPart) pc.exactly = chunkCount;  // what OpenEXR takes a part's table length to be
        if (chunkCount > 0) pc.atLeast = std::max<std::uint64_t>(pc.atLeast, std::uint64_t(chunkCount));
        parts.push_back(pc);
        if (!multiPart || part >= 100000) break;
        if (at >= size) return "its header is cut short or malformed";
    }
    if (multiPart) ++at;  // the empty header
    std::uint64_t chunks = 0;
    for (const PartChunks& pc : parts) chunks += pc.atLeast;
    if (at > size || chunks > (size - at) / 8)
        return "its header claims " + std::to_string(chunks) + " chunks, more than the file's " + std::to_string(size) +
               " bytes can index";

    // The offset tables, when every length is known: each entry must point at a chunk inside the
    // file whose declared size fits in it.
    std::uint64_t entries = 0;
    for (const PartChunks& pc : parts) {
        if (pc.exactly < 0) return {};
        entries += std::uint64_t(pc.exactly);
    }
    if (entries > (size - at) / 8)
        return "its offset tables (" + std::to_string(entries) + " entries) do not fit in the file's " +
               std::to_string(size) + " bytes";
    const std::uint64_t tablesEnd = at + entries * 8;
    for (std::size_t p = 0; p < parts.size(); ++p) {
        // A chunk starts with its part number (multi-part), its tile's x, y and levels or its first
        // line, then the size of its data.
        const std::uint64_t head = (multiPart ? 4 : 0) + (parts[p].tiled ? 16 : 4) + 4;
        for (std::int64_t k = 0; k < parts[p].exactly; ++k, at += 8) {
            const std::uint64_t offset = u64(at);
            if (offset < tablesEnd || offset > size || size - offset < head)
                return "its chunk offset table is damaged (part " + std::to_string(p) + ", entry " + std::to_string(k) +
                       " points outside the file)";
            const std::int32_t data = i32(std::size_t(offset + head - 4));
            if (data < 0 || std::uint64_t(data) > size - offset - head)
                return "its chunk " + std::to_string(k) + " (part " + std::to_string(p) + ") claims " +
                       std::to_string(data) + " bytes, more than the file holds";
        }
    }
    return {};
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
    bool readsHalf() const override { return true; }

    bool read(int partIndex, int begin, int end, PixelType as, void* out) override {
        if (partIndex < 0 || partIndex >= int(parts_.size()) || begin < 0 ||
            end > int(parts_[partIndex].channels.size()) || begin >= end ||
            (as != PixelType::Float && as != PixelType::Double && as != PixelType::Half)) {
            error_ = path_ + ": bad channel range or type asked of the EXR reader";
            return false;
        }
        const ImagePart& p = parts_[partIndex];
        const bool halves = as == PixelType::Half;  // the stored bits, into `out` as they are
        if (halves)
            for (int c = begin; c < end; ++c)
                if (p.channelTypes[std::size_t(c)] != PixelType::Half) {
                    error_ = path_ + ": channel " + p.channels[std::size_t(c)] + " is not stored as half";
                    return false;
                }
        const std::size_t span = std::size_t(end - begin);
        const std::size_t count = std::size_t(p.width) * std::size_t(p.height) * span;
        std::vector<float> staging;
        void* dst = out;
        if (as == PixelType::Double) {
            staging.resize(count);
            dst = staging.data();
        }
        try {
            if (layouts_[partIndex].lumaChroma) readLumaChroma(p, begin, end, dst, halves);
            else readChannels(partIndex, begin, end, dst, halves);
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

    // OpenEXR reads only the chunks (scanline blocks or tiles) that hold the rows.
    bool readRows(int partIndex, int begin, int end, int y0, int y1, float* out) override {
        if (partIndex < 0 || partIndex >= int(parts_.size()) || layouts_[partIndex].lumaChroma || begin < 0 ||
            end > int(parts_[partIndex].channels.size()) || begin >= end || y0 < 0 || y1 <= y0 ||
            y1 > parts_[partIndex].height)
            return false;
        const ImagePart& p = parts_[partIndex];
        try {
            Imf::InputPart part(*file_, partIndex);
            const Imath::Box2i dw = part.header().dataWindow();
            const Imath::Box2i rows(Imath::V2i(dw.min.x, dw.min.y + y0), Imath::V2i(dw.max.x, dw.min.y + y1 - 1));
            const std::size_t span = std::size_t(end - begin);
            const std::size_t xStride = sizeof(float) * span, yStride = xStride * std::size_t(p.width);
            Imf::FrameBuffer fb;
            for (int c = begin; c < end; ++c)
                fb.insert(layouts_[partIndex].fileNames[std::size_t(c)],
                          Imf::Slice::Make(Imf::FLOAT, out + (c - begin), rows, xStride, yStride));
            part.setFrameBuffer(fb);
            part.readPixels(rows.min.y, rows.max.y);
        } catch (const std::exception& e) {
            error_ = path_ + ": " + oneLine(e.what());
            return false;
        }
        return true;
    }

private:
    // ZIP/ZIPS scanline files of half/float channels, one part: the chunks inflated with
    // libdeflate on every core, straight into `dst` (the mirror of writeFastZip). False when the
    // file is anything else or anything in it looks wrong: OpenEXR then reads it (and reports).
    // `dst` holds floats, or with `halves` the channels' own half bits (every one asked is half).
    bool readFastZip(int partIndex, int begin, int end, void* dst, bool halves) {
        if (file_->parts() != 1) return false;
        const Imf::Header& h = file_->header(partIndex);
        if (h.hasType() && h.type() != Imf::SCANLINEIMAGE) return false;
        const int linesPerChunk = h.compression() == Imf::ZIP_COMPRESSION    ? 16
                                  : h.compression() == Imf::ZIPS_COMPRESSION ? 1
                                                                             : 0;
        if (!linesPerChunk) return false;
        const ImagePart& p = parts_[partIndex];
        struct Chan {
            int target;  // index in dst's pixel (-1: not asked for)
            int bytes;   // 2 half, 4 float
        };
        std::vector<Chan> chans;  // in file order
        std::size_t lineBytes = 0;
        for (auto c = h.channels().begin(); c != h.channels().end(); ++c) {
            if (c.channel().xSampling != 1 || c.channel().ySampling != 1) return false;
            if (c.channel().type != Imf::HALF && c.channel().type != Imf::FLOAT) return false;
            int target = -1;
            for (int k = begin; k < end; ++k)
                if (layouts_[std::size_t(partIndex)].fileNames[std::size_t(k)] == c.name()) target = k - begin;
            chans.push_back({target, c.channel().type == Imf::HALF ? 2 : 4});
            lineBytes += std::size_t(p.width) * std::size_t(chans.back().bytes);
        }
        const int fd = ::open(path_.c_str(), O_RDONLY | O_CLOEXEC);
        if (fd < 0) return false;
        struct stat st {};
        if (fstat(fd, &st) != 0 || st.st_size < 8) {
            ::close(fd);
            return false;
        }
        const std::size_t size = std::size_t(st.st_size);
        void* base = mmap(nullptr, size, PROT_READ, MAP_PRIVATE, fd, 0);
        ::close(fd);
        if (base == MAP_FAILED) return false;
        const auto* f = static_cast<const unsigned char*>(base);
        auto u32 = [&](std::size_t at) {
            std::uint32_t v = 0;
            for (int i = 3; i >= 0; --i) v = (v << 8) | f[at + std::size_t(i)];
            return v;
        };
        bool ok = (u32(4) & 0x1e00) == 0;  // no tiles, long names are fine, no deep, one part
        std::size_t at = 8;
        // The header's attributes: name\0 type\0 size value, ended by an empty name.
        while (ok) {
            const void* z = at < size ? std::memchr(f + at, 0, size - at) : nullptr;
            if (!z) {
                ok = false;
                break;
            }
            const std::size_t nameEnd = std::size_t(static_cast<const unsigned char*>(z) - f);
            if (nameEnd == at) {
                ++at;
                break;
            }
            const void* z2 = std::memchr(f + nameEnd + 1, 0, size - nameEnd - 1);
            if (!z2) {
                ok = false;
                break;
            }
            const std::size_t typeEnd = std::size_t(static_cast<const unsigned char*>(z2) - f);
            if (typeEnd + 5 > size) {
                ok = false;
                break;
            }
            const std::size_t len = u32(typeEnd + 1);
            at = typeEnd + 5 + len;
            if (at > size) ok = false;
        }
        const int chunks = (p.height + linesPerChunk - 1) / linesPerChunk;
        if (ok && at + std::size_t(chunks) * 8 > size) ok = false;
        std::atomic<int> next{0};
        std::atomic<bool> bad{!ok};
        auto work = [&] {
            libdeflate_decompressor* z = libdeflate_alloc_decompressor();
            if (!z) {
                bad = true;
                return;
            }
            std::vector<unsigned char> packed, raw;
            std::vector<std::uint16_t> rowHalves;
            std::vector<float> rowFloats;
            const std::size_t span = std::size_t(end - begin);
            for (int k = next.fetch_add(1); k < chunks && !bad; k = next.fetch_add(1)) {
                std::uint64_t off = 0;
                for (int i = 7; i >= 0; --i) off = (off << 8) | f[at + std::size_t(k) * 8 + std::size_t(i)];
                if (off > size || size - off < 8) {
                    bad = true;
                    break;
                }  // (off + 8 could wrap)
                const std::int64_t y = std::int32_t(u32(std::size_t(off)));
                const std::size_t n = u32(std::size_t(off) + 4);
                const std::int64_t line = y - p.y;  // (in 64 bits: a hostile y minus p.y must not overflow)
                if (line < 0 || line >= p.height || line % linesPerChunk != 0 || off + 8 + n > size) {
                    bad = true;
                    break;
                }
                const int y0 = int(line);
                const int rows = std::min(linesPerChunk, p.height - y0);
                const std::size_t rawSize = lineBytes * std::size_t(rows);
                const unsigned char* src = f + off + 8;
                raw.resize(rawSize);
                if (n < rawSize) {
                    packed.resize(rawSize);
                    std::size_t got = 0;
                    if (libdeflate_zlib_decompress(z, src, n, packed.data(), rawSize, &got) != LIBDEFLATE_SUCCESS ||
                        got != rawSize) {
                        bad = true;
                        break;
                    }
                    // Undo the predictor, then interleave the two halves again.
                    unsigned char acc = packed[0];
                    for (std::size_t i = 1; i < rawSize; ++i) packed[i] = acc = (unsigned char)(acc + packed[i] - 128);
                    const std::size_t half = (rawSize + 1) / 2;
                    const unsigned char* even = packed.data();
                    const unsigned char* odd = packed.data() + half;
                    for (std::size_t i = 0; i < rawSize / 2; ++i) {
                        raw[2 * i] = even[i];
                        raw[2 * i + 1] = odd[i];
                    }
                    if (rawSize & 1) raw[rawSize - 1] = even[rawSize / 2];
                } else if (n == rawSize) {
                    std::memcpy(raw.data(), src, rawSize);
                } else {
                    bad = true;
                    break;
                }
                const unsigned char* q = raw.data();
                for (int r = 0; r < rows; ++r) {
                    const std::size_t rowStart = (std::size_t(y0 + r) * std::size_t(p.width)) * span;
                    for (const Chan& c : chans) {
                        if (c.target < 0) {
                            q += std::size_t(p.width) * std::size_t(c.bytes);
                            continue;
                        }
                        if (halves) {
                            if (c.bytes != 2) {
                                bad = true;
                                break;
                            }
                            std::uint16_t* o = static_cast<std::uint16_t*>(dst) + rowStart + std::size_t(c.target);
                            for (int x = 0; x < p.width; ++x, q += 2) std::memcpy(&o[std::size_t(x) * span], q, 2);
                            continue;
                        }
                        float* o = static_cast<float*>(dst) + rowStart + std::size_t(c.target);
                        if (c.bytes == 2) {
                            rowHalves.resize(std::size_t(p.width));
                            rowFloats.resize(std::size_t(p.width));
                            std::memcpy(rowHalves.data(), q, std::size_t(p.width) * 2);  // little-endian host
                            halvesToFloats(rowHalves.data(), rowFloats.data(), std::size_t(p.width));
                            for (int x = 0; x < p.width; ++x) o[std::size_t(x) * span] = rowFloats[std::size_t(x)];
                            q += std::size_t(p.width) * 2;
                        } else {
                            for (int x = 0; x < p.width; ++x, q += 4) std::memcpy(&o[std::size_t(x) * span], q, 4);
                        }
                    }
                }
            }
            libdeflate_free_decompressor(z);
        };
        onEveryCore(chunks, work);
        munmap(base, size);
        return !bad;
    }

    void readChannels(int partIndex, int begin, int end, void* dst, bool halves) {
        if (readFastZip(partIndex, begin, end, dst, halves)) return;
        const ImagePart& p = parts_[partIndex];
        Imf::InputPart part(*file_, partIndex);
        const Imath::Box2i dw = part.header().dataWindow();
        const std::size_t span = std::size_t(end - begin);
        const std::size_t bytes = halves ? 2 : sizeof(float);
        const std::size_t xStride = bytes * span, yStride = xStride * std::size_t(p.width);
        Imf::FrameBuffer fb;
        for (int c = begin; c < end; ++c)
            fb.insert(layouts_[partIndex].fileNames[std::size_t(c)],
                      Imf::Slice::Make(halves ? Imf::HALF : Imf::FLOAT,
                                       static_cast<char*>(dst) + std::size_t(c - begin) * bytes, dw, xStride, yStride));
        part.setFrameBuffer(fb);
        part.readPixels(dw.min.y, dw.max.y);
    }

    // R, G, B(, A) from luminance and subsampled chroma, as OpenEXR's RGBA interface converts them.
    void readLumaChroma(const ImagePart& p, int begin, int end, void* out, bool halves) {
        Imf::RgbaInputFile in(path_.c_str());
        const Imath::Box2i dw = in.dataWindow();
        std::vector<Imf::Rgba> rgba(std::size_t(p.width) * std::size_t(p.height));
        in.setFrameBuffer(rgba.data() - dw.min.x - std::ptrdiff_t(dw.min.y) * p.width, 1, std::size_t(p.width));
        in.readPixels(dw.min.y, dw.max.y);
        const std::size_t span = std::size_t(end - begin);
        for (std::size_t i = 0; i < rgba.size(); ++i) {
            const half v[4] = {rgba[i].r, rgba[i].g, rgba[i].b, rgba[i].a};
            for (int c = begin; c < end; ++c) {
                const std::string& n = p.channels[std::size_t(c)];
                const half h = n == "R" ? v[0] : n == "G" ? v[1] : n == "B" ? v[2] : v[3];
                const std::size_t at = i * span + std::size_t(c - begin);
                if (halves) static_cast<std::uint16_t*>(out)[at] = h.bits();
                else static_cast<float*>(out)[at] = float(h);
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
    explicit CheckedOStream(const std::string& path)
        : Imf::OStream(path.c_str()), file_(std::fopen(path.c_str(), "wb")) {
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
        {"none", Imf::NO_COMPRESSION},  {"rle", Imf::RLE_COMPRESSION},   {"zips", Imf::ZIPS_COMPRESSION},
        {"zip", Imf::ZIP_COMPRESSION},  {"piz", Imf::PIZ_COMPRESSION},   {"pxr24", Imf::PXR24_COMPRESSION},
        {"b44", Imf::B44_COMPRESSION},  {"b44a", Imf::B44A_COMPRESSION}, {"dwaa", Imf::DWAA_COMPRESSION},
        {"dwab", Imf::DWAB_COMPRESSION}};
    if (name.empty()) name = "zip";
    for (const auto& [n, c] : names)
        if (name == n) {
            h.compression() = c;
            if (!level.empty()) {
                try {
                    if (c == Imf::ZIP_COMPRESSION || c == Imf::ZIPS_COMPRESSION)
                        h.zipCompressionLevel() = std::stoi(level);
                    else if (c == Imf::DWAA_COMPRESSION || c == Imf::DWAB_COMPRESSION)
                        h.dwaCompressionLevel() = std::stof(level);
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
Imf::FrameBuffer frameBufferFor(const ImagePart& p, const Imf::Header& h, const void* data,
                                std::vector<Imath::half>& halves) {
    Imf::FrameBuffer fb;
    const std::size_t nch = p.channels.size();
    if (p.halfPixels) {  // every channel is half (takesHalf): OpenEXR reads the bits as they are
        const char* base = static_cast<const char*>(data);
        for (std::size_t c = 0; c < nch; ++c)
            fb.insert(p.channels[c],
                      Imf::Slice::Make(Imf::HALF, base + c * sizeof(Imath::half), h.dataWindow(),
                                       sizeof(Imath::half) * nch, sizeof(Imath::half) * nch * std::size_t(p.width)));
        return fb;
    }
    const float* pixels = static_cast<const float*>(data);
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
            fb.insert(p.channels[c],
                      Imf::Slice::Make(Imf::HALF, halves.data() + c, h.dataWindow(), sizeof(Imath::half) * nch,
                                       sizeof(Imath::half) * nch * std::size_t(p.width)));
        else
            fb.insert(p.channels[c], Imf::Slice::Make(Imf::FLOAT, pixels + c, h.dataWindow(), sizeof(float) * nch,
                                                      sizeof(float) * nch * std::size_t(p.width)));
    }
    return fb;
}

// ---------------------------------------------------------------------------------------------
// The fast path for the files sequences write most: one scanline part, ZIP (16 lines a chunk) or
// ZIPS (1 line), half/float channels. OpenEXR 3.1 deflates with zlib, which is most of a frame's
// CPU time; this writes the same format (OpenEXR's chunk layout, byte split and predictor, zlib
// streams) with libdeflate, which compresses the same bytes about twice as fast. Every reader of
// OpenEXR files reads it; the tests read it back with OpenEXR itself.

void put32(std::vector<unsigned char>& o, std::uint32_t v) {
    for (int i = 0; i < 4; ++i) o.push_back((unsigned char)(v >> (8 * i)));
}
void putF(std::vector<unsigned char>& o, float f) {
    std::uint32_t v;
    std::memcpy(&v, &f, 4);
    put32(o, v);
}
void putAttr(std::vector<unsigned char>& o, const std::string& name, const char* type,
             const std::vector<unsigned char>& value) {
    o.insert(o.end(), name.begin(), name.end());
    o.push_back(0);
    o.insert(o.end(), type, type + std::strlen(type));
    o.push_back(0);
    put32(o, std::uint32_t(value.size()));
    o.insert(o.end(), value.begin(), value.end());
}

bool fastZipApplies(const ImagePart& p, int& linesPerChunk, int& level) {
    std::string name = p.compression, lv;
    if (auto c = name.find(':'); c != std::string::npos) {
        lv = name.substr(c + 1);
        name = name.substr(0, c);
    }
    if (name.empty()) name = "zip";
    if (name != "zip" && name != "zips") return false;
    linesPerChunk = name == "zip" ? 16 : 1;
    level = 4;  // OpenEXR 3.1's default zip level
    if (!lv.empty()) {
        try {
            level = std::clamp(std::stoi(lv), 1, 9);
        } catch (const std::exception&) {
            return false;
        }
    }
    for (std::size_t c = 0; c < p.channels.size(); ++c) {
        const PixelType t = c < p.channelTypes.size() ? p.channelTypes[c] : p.type;
        if (t != PixelType::Half && t != PixelType::Float) return false;
        if (p.channels[c].empty() || p.channels[c].size() > 31) return false;  // long names need the flag
    }
    for (const auto& [k, v] : p.attributes)
        if (k.size() > 31) return false;
    return !p.channels.empty() && p.width > 0 && p.height > 0;
}

bool writeFastZip(const std::string& path, const ImagePart& p, const void* pixels, int linesPerChunk, int level,
                  std::string& error) {
    const std::size_t nch = p.channels.size();
    // Channels in the file's (alphabetical) order, with their source column and type.
    std::vector<std::size_t> order(nch);
    for (std::size_t i = 0; i < nch; ++i) order[i] = i;
    std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return p.channels[a] < p.channels[b]; });
    auto typeOf = [&](std::size_t c) { return c < p.channelTypes.size() ? p.channelTypes[c] : p.type; };
    std::size_t lineBytes = 0;
    bool anyHalf = false;
    for (std::size_t c : order) {
        lineBytes += std::size_t(p.width) * (typeOf(c) == PixelType::Half ? 2 : 4);
        anyHalf = anyHalf || typeOf(c) == PixelType::Half;
    }

    // Header: attributes sorted by name, as OpenEXR writes them.
    std::vector<std::pair<std::string, std::pair<std::string, std::vector<unsigned char>>>> attrs;
    {
        std::vector<unsigned char> v;
        for (std::size_t c : order) {
            v.insert(v.end(), p.channels[c].begin(), p.channels[c].end());
            v.push_back(0);
            put32(v, typeOf(c) == PixelType::Half ? 1 : 2);
            v.insert(v.end(), {0, 0, 0, 0});  // pLinear, reserved
            put32(v, 1);
            put32(v, 1);
        }
        v.push_back(0);
        attrs.push_back({"channels", {"chlist", v}});
    }
    attrs.push_back({"compression", {"compression", {(unsigned char)(linesPerChunk == 16 ? 3 : 2)}}});
    auto box = [](int x0, int y0, int x1, int y1) {
        std::vector<unsigned char> v;
        for (int k : {x0, y0, x1, y1}) put32(v, std::uint32_t(k));
        return v;
    };
    const int fw = p.fullWidth > 0 ? p.fullWidth : p.width, fh = p.fullHeight > 0 ? p.fullHeight : p.height;
    attrs.push_back({"dataWindow", {"box2i", box(p.x, p.y, p.x + p.width - 1, p.y + p.height - 1)}});
    attrs.push_back({"displayWindow", {"box2i", box(p.fullX, p.fullY, p.fullX + fw - 1, p.fullY + fh - 1)}});
    attrs.push_back({"lineOrder", {"lineOrder", {0}}});
    {
        std::vector<unsigned char> v;
        putF(v, 1.0f);
        attrs.push_back({"pixelAspectRatio", {"float", v}});
        std::vector<unsigned char> c;
        putF(c, 0.0f);
        putF(c, 0.0f);
        attrs.push_back({"screenWindowCenter", {"v2f", c}});
        attrs.push_back({"screenWindowWidth", {"float", v}});
    }
    const std::string type = "scanlineimage";
    attrs.push_back({"type", {"string", std::vector<unsigned char>(type.begin(), type.end())}});
    if (!p.name.empty())
        attrs.push_back({"name", {"string", std::vector<unsigned char>(p.name.begin(), p.name.end())}});
    for (const auto& [key, value] : p.attributes) {
        if (key.rfind("oiio:", 0) == 0) continue;
        const std::string k = key == "DateTime" ? "capDate" : key;
        attrs.push_back({k, {"string", std::vector<unsigned char>(value.begin(), value.end())}});
    }
    std::stable_sort(attrs.begin(), attrs.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
    std::vector<unsigned char> head = {0x76, 0x2f, 0x31, 0x01, 2, 0, 0, 0};
    for (const auto& [name, tv] : attrs) putAttr(head, name, tv.first.c_str(), tv.second);
    head.push_back(0);

    // Chunks, compressed on every core.
    const int chunks = (p.height + linesPerChunk - 1) / linesPerChunk;
    std::vector<std::vector<unsigned char>> data(static_cast<std::size_t>(chunks));
    std::atomic<int> next{0};
    std::atomic<bool> failed{false}, starved{false};
    std::mutex releaseMutex;  // chunks finish out of order; rows are released in order
    std::vector<char> copied(std::size_t(chunks), 0);
    int releasedChunks = 0;
    auto work = [&] {
        libdeflate_compressor* z = libdeflate_alloc_compressor(level);
        if (!z) {
            failed = true;
            return;
        }
        std::vector<unsigned char> raw, split, pred;
        std::vector<std::uint16_t> rowHalves;
        for (int k = next.fetch_add(1); k < chunks; k = next.fetch_add(1)) {
            const int y0 = k * linesPerChunk, rows = std::min(linesPerChunk, p.height - y0);
            if (!p.rowsArrived(y0 + rows)) {  // chunks are taken in order: rows arrive in order
                starved = true;
                break;
            }
            raw.resize(lineBytes * std::size_t(rows));
            unsigned char* o = raw.data();
            const std::size_t rowBytes = std::size_t(p.width) * nch * (p.halfPixels ? 2 : 4);
            for (int y = y0; y < y0 + rows; ++y) {
                const void* rowData =
                    p.rows ? p.rows->rowData(y) : static_cast<const char*>(pixels) + std::size_t(y) * rowBytes;
                const float* row = static_cast<const float*>(rowData);  // unless halfPixels
                const std::uint16_t* halves = static_cast<const std::uint16_t*>(rowData);
                if (anyHalf && !p.halfPixels) {
                    rowHalves.resize(std::size_t(p.width) * nch);
                    floatsToHalves(row, rowHalves.data(), rowHalves.size());
                    halves = rowHalves.data();
                }
                for (std::size_t c : order) {
                    if (typeOf(c) == PixelType::Half) {
                        for (int x = 0; x < p.width; ++x) {
                            const std::uint16_t b = halves[std::size_t(x) * nch + c];
                            *o++ = (unsigned char)(b & 0xff);
                            *o++ = (unsigned char)(b >> 8);
                        }
                    } else {
                        for (int x = 0; x < p.width; ++x) {
                            std::memcpy(o, &row[std::size_t(x) * nch + c], 4);
                            o += 4;
                        }
                    }
                }
            }
            if (p.rows) {  // the chunk's rows are copied: release what is done, in order
                std::lock_guard<std::mutex> lock(releaseMutex);
                copied[std::size_t(k)] = 1;
                while (releasedChunks < chunks && copied[std::size_t(releasedChunks)]) ++releasedChunks;
                p.rows->release(std::min(p.height, releasedChunks * linesPerChunk));
            }
            // OpenEXR's ZIP: bytes split into even and odd halves, then each byte as its
            // difference from the one before (+128).
            const std::size_t n = raw.size();
            split.resize(n);
            const std::size_t half = (n + 1) / 2;
            for (std::size_t i = 0; i < n / 2; ++i) {
                split[i] = raw[2 * i];
                split[half + i] = raw[2 * i + 1];
            }
            if (n & 1) split[n / 2] = raw[n - 1];
            // The predictor, from the unmodified split bytes into a third buffer: vectorisable.
            pred.resize(n);
            pred[0] = split[0];
            for (std::size_t i = 1; i < n; ++i) pred[i] = (unsigned char)(split[i] - split[i - 1] + 128);
            std::vector<unsigned char>& out = data[std::size_t(k)];
            out.resize(8 + libdeflate_zlib_compress_bound(z, n));
            std::size_t m = libdeflate_zlib_compress(z, pred.data(), n, out.data() + 8, out.size() - 8);
            if (m == 0 || m >= n) {  // no gain: OpenEXR stores such a chunk as it is
                std::memcpy(out.data() + 8, raw.data(), n);
                m = n;
            }
            out.resize(8 + m);
            const std::uint32_t yy = std::uint32_t(p.y + y0), mm = std::uint32_t(m);
            for (int i = 0; i < 4; ++i) out[std::size_t(i)] = (unsigned char)(yy >> (8 * i));
            for (int i = 0; i < 4; ++i) out[std::size_t(4 + i)] = (unsigned char)(mm >> (8 * i));
        }
        libdeflate_free_compressor(z);
    };
    onEveryCore(chunks, work);
    if (failed) {
        error = path + ": cannot start the compressor";
        return false;
    }
    if (starved) {
        error = path + ": the pixels did not arrive (readback failed)";
        return false;
    }

    CheckedOStream stream(path);
    if (!stream.opened()) {
        error = path + ": cannot create the file: " + stream.error();
        return false;
    }
    stream.write(reinterpret_cast<const char*>(head.data()), int(head.size()));
    std::uint64_t offset = head.size() + std::uint64_t(chunks) * 8;
    std::vector<unsigned char> table;
    for (const auto& d : data) {
        for (int i = 0; i < 8; ++i) table.push_back((unsigned char)(offset >> (8 * i)));
        offset += d.size();
    }
    stream.write(reinterpret_cast<const char*>(table.data()), int(table.size()));
    for (const auto& d : data) stream.write(reinterpret_cast<const char*>(d.data()), int(d.size()));
    if (std::string why = stream.finish(); !why.empty()) {
        error = path + ": write failed: " + why;
        return false;
    }
    return true;
}

class ExrCodec final : public ImageCodec {
public:
    std::unique_ptr<ImageReader> open(const std::string& path, std::string& error) override {
        initThreads();
        if (std::string problem = exrHeaderProblem(path); !problem.empty()) {
            error = path + ": " + problem;
            return nullptr;
        }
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
                Named n{c.name(),
                        "",
                        c.name(),
                        0,
                        int(chans.size()),
                        c.channel().type,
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
                    error = path +
                            ": subsampled channels other than a single-part luminance/chroma image (Y, RY, BY) "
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

    bool write(const std::string& path, const std::vector<ImagePart>& parts, const std::vector<const void*>& pixels,
               std::string& error) override {
        initThreads();
        if (parts.empty() || pixels.size() != parts.size()) {
            error = path + ": nothing to write";
            return false;
        }
        for (const ImagePart& p : parts)
            if (p.bytePixels || (p.halfPixels && !takesHalf(p))) {
                error = path +
                        ": half pixels for a part that does not store every channel as half, or bytes (EXR stores no "
                        "8-bit)";
                return false;
            }
        const bool multipart = parts.size() > 1;
        int linesPerChunk = 0, level = 0;
        if (!multipart && fastZipApplies(parts[0], linesPerChunk, level))
            return writeFastZip(path, parts[0], pixels[0], linesPerChunk, level, error);
        for (const ImagePart& p : parts)  // OpenEXR's own writer takes the whole image (streams() is false)
            if (!p.rowsArrived(p.height)) {
                error = path + ": the pixels did not arrive (readback failed)";
                return false;
            }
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
                Imf::MultiPartOutputFile out(stream, headers.data(), int(headers.size()), false,
                                             Imf::globalThreadCount());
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
    bool streams(const std::string&, const ImagePart& part) const override {
        int lines = 0, level = 0;
        return fastZipApplies(part, lines, level);
    }
    bool takesHalf(const ImagePart& part) const override {
        for (std::size_t c = 0; c < part.channels.size(); ++c)
            if ((c < part.channelTypes.size() ? part.channelTypes[c] : part.type) != PixelType::Half) return false;
        return !part.channels.empty();
    }
};

class TiledWriter final : public TiledImageWriter {
public:
    TiledWriter(const std::string& path, const std::vector<ImagePart>& parts, int tileSide)
        : stream_(path), parts_(parts), side_(tileSide) {}

    bool open(std::string& error) {
        error.clear();  // makeHeader reports through it
        if (!stream_.opened()) {
            error = stream_.error();
            return false;
        }
        const bool multipart = parts_.size() > 1;
        std::vector<Imf::Header> headers;
        for (const ImagePart& p : parts_) {
            if (p.width != parts_[0].width || p.height != parts_[0].height) {
                error = "every part of a tiled file has the first part's size";
                return false;
            }
            Imf::Header h = makeHeader(p, multipart, error);
            if (!error.empty()) return false;
            h.setType(Imf::TILEDIMAGE);
            h.setTileDescription(Imf::TileDescription(unsigned(side_), unsigned(side_), Imf::ONE_LEVEL));
            h.lineOrder() = Imf::RANDOM_Y;
            headers.push_back(std::move(h));
        }
        try {
            initThreads();
            // One part: the classic single-part file every reader opens (as the scanline writer).
            if (!multipart) {
                file_ = std::make_unique<Imf::TiledOutputFile>(stream_, headers[0], Imf::globalThreadCount());
                total_ = std::int64_t(file_->numXTiles(0)) * file_->numYTiles(0);
            } else {
                multi_ = std::make_unique<Imf::MultiPartOutputFile>(stream_, headers.data(), int(headers.size()), false,
                                                                    Imf::globalThreadCount());
                for (std::size_t i = 0; i < parts_.size(); ++i) {
                    partFiles_.emplace_back(*multi_, int(i));
                    total_ += std::int64_t(partFiles_.back().numXTiles(0)) * partFiles_.back().numYTiles(0);
                }
            }
        } catch (const std::exception& e) {
            error = oneLine(e.what());
            return false;
        }
        return streamOk(error);
    }

    bool writePartRegion(std::size_t part, int x, int y, int w, int h, const float* pixels, std::size_t rowFloats,
                         std::string& error) override {
        if (!file_ && !multi_) return (error = "the file is not open"), false;
        if (part >= parts_.size())
            return (error = "part " + std::to_string(part) + " of " + std::to_string(parts_.size())), false;
        const ImagePart& p = parts_[part];
        const int width = p.width, height = p.height;
        const bool alignedEnd = (w % side_ == 0 || x + w == width) && (h % side_ == 0 || y + h == height);
        if (x < 0 || y < 0 || w <= 0 || h <= 0 || x % side_ || y % side_ || x + w > width || y + h > height ||
            !alignedEnd) {
            error = "region " + std::to_string(x) + "," + std::to_string(y) + "," + std::to_string(w) + "x" +
                    std::to_string(h) + " is not whole tiles of " + std::to_string(side_);
            return false;
        }
        const std::size_t nch = p.channels.size();
        // The slices' origin is the region's corner in the data window.
        const Imath::Box2i region(Imath::V2i(p.x + x, p.y + y), Imath::V2i(p.x + x + w - 1, p.y + y + h - 1));
        // A tiled file takes each channel from a slice of its own type: half channels are rounded
        // here (Imath's round-to-nearest-even, as the scanline writer rounds), tightly packed.
        Imf::FrameBuffer fb;
        const std::size_t rowHalves = std::size_t(w) * nch;
        bool anyHalf = false;
        for (std::size_t c = 0; c < nch; ++c)
            anyHalf |= toExr(c < p.channelTypes.size() ? p.channelTypes[c] : p.type) == Imf::HALF;
        if (anyHalf) halves_.resize(rowHalves * std::size_t(h));
        for (std::size_t c = 0; c < nch; ++c) {
            const Imf::PixelType t = toExr(c < p.channelTypes.size() ? p.channelTypes[c] : p.type);
            if (t == Imf::HALF) {
                for (int r = 0; r < h; ++r)
                    for (int i = 0; i < w; ++i)
                        halves_[std::size_t(r) * rowHalves + std::size_t(i) * nch + c] =
                            Imath::half(pixels[std::size_t(r) * rowFloats + std::size_t(i) * nch + c]);
                fb.insert(p.channels[c], Imf::Slice::Make(Imf::HALF, halves_.data() + c, region,
                                                          sizeof(Imath::half) * nch, sizeof(Imath::half) * rowHalves));
            } else if (t == Imf::FLOAT) {
                fb.insert(p.channels[c], Imf::Slice::Make(Imf::FLOAT, pixels + c, region, sizeof(float) * nch,
                                                          sizeof(float) * rowFloats));
            } else {
                error = "channel " + p.channels[c] + ": tiled files are written in half or float";
                return false;
            }
        }
        try {
            const int tx0 = x / side_, ty0 = y / side_;
            const int tx1 = (x + w - 1) / side_, ty1 = (y + h - 1) / side_;
            if (file_) {
                file_->setFrameBuffer(fb);
                file_->writeTiles(tx0, tx1, ty0, ty1);
            } else {
                partFiles_[part].setFrameBuffer(fb);
                partFiles_[part].writeTiles(tx0, tx1, ty0, ty1);
            }
            written_ += std::int64_t(tx1 - tx0 + 1) * (ty1 - ty0 + 1);
        } catch (const std::exception& e) {
            error = oneLine(e.what());
            return false;
        }
        return streamOk(error);
    }

    bool finish(std::string& error) override {
        if (!file_ && !multi_) return (error = "the file is not open"), false;
        if (written_ < total_) {
            error = std::to_string(total_ - written_) + " of " + std::to_string(total_) + " tiles were not written";
            return false;
        }
        try {
            file_.reset();  // writes the tile offsets
            partFiles_.clear();
            multi_.reset();
        } catch (const std::exception& e) {
            error = oneLine(e.what());
            return false;
        }
        error = stream_.finish();
        return error.empty();
    }

private:
    bool streamOk(std::string& error) const {
        if (stream_.error().empty()) return true;
        error = stream_.error();
        return false;
    }
    CheckedOStream stream_;
    std::vector<ImagePart> parts_;
    int side_;
    std::unique_ptr<Imf::TiledOutputFile> file_;       // one part
    std::unique_ptr<Imf::MultiPartOutputFile> multi_;  // several
    std::vector<Imf::TiledOutputPart> partFiles_;      // multi_'s parts
    std::vector<Imath::half> halves_;                  // the region's half channels
    std::int64_t total_ = 0, written_ = 0;
};

}  // namespace

std::unique_ptr<TiledImageWriter> createTiledExr(const std::string& path, const std::vector<ImagePart>& parts,
                                                 int tileSide, std::string& error) {
    if (tileSide < 1 || parts.empty() || parts[0].width < 1 || parts[0].height < 1) {
        error = "no tiles to write";
        return nullptr;
    }
    auto w = std::make_unique<TiledWriter>(path, parts, tileSide);
    if (!w->open(error)) return nullptr;
    return w;
}

ImageCodec& exrCodec() {
    static ExrCodec codec;
    return codec;
}

}  // namespace gouache::imagefile
