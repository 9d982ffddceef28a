#include "gpu/Backend.h"

#include "core/HalfFloat.h"

namespace gouache::gpu {

Rect storedRectFor(Rect region, Size size) {
    Rect r = region.intersect(Rect::of(size));
    if (r.empty())  // nothing of the value is needed: one pixel stands for it
        return Rect{std::clamp(region.x, 0, std::max(size.width - 1, 0)),
                    std::clamp(region.y, 0, std::max(size.height - 1, 0)), 1, 1};
    // Sides rounded up to a multiple of a power of two near 1/32 of the side (within ~3%), the
    // rect moved back inside the value where that pushes it out: tiles whose halos the frame's
    // edges clip then take textures of the interior tiles' size, and their memory is reused
    // instead of fragmenting the heap (on llvmpipe textures are host memory).
    auto rounded = [](int side, int whole) {
        int granule = 1;
        while (granule * 64 <= side) granule *= 2;
        return std::min(whole, (side + granule - 1) / granule * granule);
    };
    const int w = rounded(r.w, size.width), h = rounded(r.h, size.height);
    return Rect{std::min(r.x, size.width - w), std::min(r.y, size.height - h), w, h};
}

Result<TextureRef> Backend::acquireRegion(Size size, Format format, Rect region) {
    const Rect r = storedRectFor(region, size);
    if (r.covers(size) || !placesRegions()) return acquireTexture(size, format);
    auto t = acquireTexture(Size{r.w, r.h}, format);
    if (!t.ok()) return t;
    t->size = size;
    t->stored = r;
    return t;
}

Status Backend::uploadRgbaHalf(TextureRef target, const std::uint16_t* rgba) {
    ImageF img(target.size.width, target.size.height, ImageF::NoInit{});
    halvesToFloats(rgba, img.pixels.data(), img.pixels.size());
    return upload(target, img);
}

Status Backend::uploadRgba8(TextureRef target, const std::uint8_t* rgba, const ByteDecodeTable& table) {
    ImageF img(target.size.width, target.size.height, ImageF::NoInit{});
    for (std::size_t p = 0; p < img.pixels.size(); p += 4) {
        const int a = rgba[p + 3];
        for (std::size_t c = 0; c < 3; ++c) img.pixels[p + c] = table.value(rgba[p + c], a);
        img.pixels[p + 3] = table.alpha(a);
    }
    return upload(target, img);
}

Result<TextureRef> Backend::uploadBytes(Size, Format, const std::uint8_t*, const ByteDecodeTable&) {
    return Error(ErrorKind::Internal, "this backend does not keep 8-bit textures (Backend::keepsBytes)");
}

Status Backend::decodeBytes(TextureRef, TextureRef) {
    return Error(ErrorKind::Internal, "this backend does not keep 8-bit textures (Backend::keepsBytes)");
}

std::string byteDecodeGlsl(const std::string& function, const std::string& bytes, const std::string& table) {
    // Integer texels: no filtering, no normalisation by the driver. Row 256 of the table: alpha.
    return "vec4 " + function +
           "(ivec2 p) {\n"
           "    const uvec4 b = texelFetch(" +
           bytes +
           ", p, 0);\n"
           "    const int a = int(b.a);\n"
           "    return vec4(texelFetch(" +
           table + ", ivec2(int(b.r), a), 0).r, texelFetch(" + table +
           ", ivec2(int(b.g), a), 0).r,\n"
           "                texelFetch(" +
           table + ", ivec2(int(b.b), a), 0).r, texelFetch(" + table +
           ", ivec2(a, 256), 0).r);\n"
           "}\n";
}

LutTexture byteDecodeLut(const ByteDecodeTable& table, const std::string& samplerName) {
    LutTexture lut;
    lut.samplerName = samplerName;
    lut.dimensions = 2;
    lut.width = ByteDecodeTable::kSize;
    lut.height = ByteDecodeTable::kSize + 1;
    lut.channels = 1;
    lut.data = table.values;
    lut.filter = Filter::Nearest;
    lut.contentKey = table.key;
    return lut;
}

Result<Backend::StagingArea> Backend::acquireStaging(std::size_t bytes) {
    auto memory = std::unique_ptr<unsigned char[]>(new (std::nothrow) unsigned char[std::max<std::size_t>(bytes, 1)]);
    if (!memory) return Error(ErrorKind::Execution, "no host memory for a " + std::to_string(bytes) + "-byte readback");
    StagingArea area{memory.get(), bytes, nextStagingId_++, false};
    hostStaging_.emplace(area.id, std::move(memory));
    return area;
}

void Backend::releaseStaging(const StagingArea& area) { hostStaging_.erase(area.id); }

int Backend::bandRowsFor(std::size_t rowBytes, std::size_t bytes, int multiple) {
    const std::size_t m = std::size_t(std::max(1, multiple));
    return int(std::max<std::size_t>(1, bytes / std::max<std::size_t>(1, rowBytes * m)) * m);
}

Result<ImageH> Backend::downloadHalf(TextureRef source) {
    auto img = download(source);
    if (!img.ok()) return img.error();
    ImageH half(img->width, img->height, ImageH::NoInit{});
    floatsToHalves(img->pixels.data(), half.pixels.data(), half.pixels.size());
    return half;
}

Status Backend::downloadRows(TextureRef source, int channels, Sample sample, int bandRows,
                             const BandDestination& destination, const std::function<void(int)>& rowsDone) {
    if (channels != 1 && channels != 3 && channels != 4)
        return Error(ErrorKind::Internal, "downloadRows: channels must be 1, 3 or 4, not " + std::to_string(channels));
    auto img = download(source);
    if (!img.ok()) return img.error();
    const int w = img->width, h = img->height;
    const std::size_t sampleBytes = sample == Sample::Half ? 2 : 4;
    if (bandRows <= 0)
        bandRows = bandRowsFor(std::size_t(w) * std::size_t(channels) * sampleBytes, std::size_t(2) << 20, 1);
    std::vector<float> band;
    for (int y = 0; y < h; y += bandRows) {
        const int rows = std::min(bandRows, h - y);
        void* dst = destination(y, rows);
        if (!dst) return Error(ErrorKind::Execution, "readback stopped: its consumer gave up");
        const std::size_t n = std::size_t(rows) * std::size_t(w) * std::size_t(channels);
        band.resize(n);
        float* out = sample == Sample::Float ? static_cast<float*>(dst) : band.data();
        for (std::size_t p = 0; p < std::size_t(rows) * std::size_t(w); ++p)
            for (int c = 0; c < channels; ++c)
                out[p * std::size_t(channels) + std::size_t(c)] =
                    img->pixels[(std::size_t(y) * std::size_t(w) + p) * 4 + std::size_t(c)];
        if (sample == Sample::Half) floatsToHalves(band.data(), static_cast<std::uint16_t*>(dst), n);
        if (rowsDone) rowsDone(y + rows);
    }
    return {};
}

Status Backend::downloadRegion(TextureRef source, Rect region, int channels, float* destination,
                               std::size_t rowFloats) {
    const Rect stored = source.storage();
    if ((channels != 1 && channels != 3 && channels != 4) || region.empty() || !stored.contains(region) ||
        rowFloats < std::size_t(region.w) * std::size_t(channels))
        return Error(ErrorKind::Internal, "downloadRegion: region " + region.str() + " of " + stored.str() + ", " +
                                              std::to_string(channels) + " channel(s)");
    auto img = download(source);
    if (!img.ok()) return img.error();
    for (int r = 0; r < region.h; ++r) {
        const float* from =
            img->pixels.data() +
            (std::size_t(region.y - stored.y + r) * std::size_t(img->width) + std::size_t(region.x - stored.x)) * 4;
        float* to = destination + std::size_t(r) * rowFloats;
        for (int i = 0; i < region.w; ++i)
            for (int c = 0; c < channels; ++c)
                to[std::size_t(i) * std::size_t(channels) + std::size_t(c)] = from[std::size_t(i) * 4 + std::size_t(c)];
    }
    return {};
}

}  // namespace gouache::gpu
