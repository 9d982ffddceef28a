// The GPU as the evaluator sees it: textures, full-frame passes, upload and readback.
// No GL types leak out of this header, so graph logic can run against a recording no-op backend
// (gpu/NullBackend.h) as well as the real EGL/OpenGL one (gpu/GlBackend).
#pragma once

#include <algorithm>
#include <array>
#include <cstdint>
#include <cstring>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/Image.h"
#include "core/Rect.h"
#include "core/Result.h"
#include "core/WorkingFormat.h"

namespace gouache::gpu {

// Textures are in the graph's working format (core/WorkingFormat.h).
using Format = WorkingFormat;
using gouache::bytesPerPixel;
using gouache::formatName;
using gouache::parseFormat;

struct ByteDecodeTable;

// The rect a region-sized texture stores for `region` of a value of `size` (Backend::acquireRegion,
// and the plan's model of it): the region within the value, its sides rounded up a little so
// that neighbouring tiles' textures share sizes; one pixel for an empty region.
Rect storedRectFor(Rect region, Size size);

struct TextureRef {
    std::uint32_t id = 0;             // backend-specific name; 0 = none
    Size size;                        // the value's size: what passes, uniforms and nodes see
    Format format = Format::RGBA32F;  // the values' format as a pass sees them
    // Set: the texture holds 8-bit RGBA (RGBA8UI) that stands for the table's values in `format`
    // (Backend::uploadBytes); only generated pixel passes sample it (graph/Fusion.h), decoding as
    // they fetch. The backend owns the table until the texture is released.
    const ByteDecodeTable* decode = nullptr;
    // Not empty: a region-sized texture (Backend::acquireRegion) that stores only these pixels
    // of the value, in the value's coordinates; empty: it stores the whole `size`. Passes see
    // such a texture at its place in the whole: the backend moves gl_FragCoord, texelFetch,
    // texture() and textureSize() of the pass to the value's coordinates, so a node's shader
    // computes the same pixels wherever its region sits.
    Rect stored;
    bool valid() const { return id != 0; }
    bool partial() const { return !stored.empty(); }
    Rect storage() const { return partial() ? stored : Rect::of(size); }
    Size storedSize() const { return partial() ? Size{stored.w, stored.h} : size; }
    std::size_t bytes() const {
        const Size s = storedSize();
        return std::size_t(s.width) * s.height * (decode ? 4 : bytesPerPixel(format));
    }
    // The texture as the backend allocated it: its stored size, no place in a whole.
    TextureRef allocated() const {
        TextureRef t = *this;
        t.size = storedSize();
        t.stored = {};
        return t;
    }
};

enum class Filter { Nearest, Linear };
// Clamp: edge texels repeat. Repeat: tile. Border: transparent black outside the image.
enum class Wrap { Clamp, Repeat, Mirror, Border };

struct SamplerBinding {
    std::string name;  // the sampler2D uniform in the fragment source
    TextureRef texture;
    Filter filter = Filter::Nearest;
    Wrap wrap = Wrap::Clamp;
};

struct Uniform {
    enum class Kind { Int, Float, Vec2, Vec3, Vec4, Mat3, FloatArray, Vec4Array, IntArray };
    std::string name;
    Kind kind = Kind::Float;
    int i = 0;
    std::vector<float> f;
    std::vector<std::int32_t> ints;  // IntArray

    static Uniform integer(std::string n, int v) { return {std::move(n), Kind::Int, v, {}, {}}; }
    static Uniform scalar(std::string n, double v) { return {std::move(n), Kind::Float, 0, {float(v)}, {}}; }
    static Uniform vec2(std::string n, double x, double y) {
        return {std::move(n), Kind::Vec2, 0, {float(x), float(y)}, {}};
    }
    static Uniform vec3(std::string n, double x, double y, double z) {
        return {std::move(n), Kind::Vec3, 0, {float(x), float(y), float(z)}, {}};
    }
    static Uniform vec4(std::string n, const std::array<double, 4>& v) {
        return {std::move(n), Kind::Vec4, 0, {float(v[0]), float(v[1]), float(v[2]), float(v[3])}, {}};
    }
    static Uniform mat3(std::string n, const std::array<double, 9>& columnMajor) {
        std::vector<float> m(columnMajor.begin(), columnMajor.end());
        return {std::move(n), Kind::Mat3, 0, std::move(m), {}};
    }
    static Uniform floats(std::string n, std::vector<float> v) {
        return {std::move(n), Kind::FloatArray, 0, std::move(v), {}};
    }
    static Uniform vec4s(std::string n, std::vector<float> v) {
        return {std::move(n), Kind::Vec4Array, 0, std::move(v), {}};
    }
    static Uniform integers(std::string n, std::vector<std::int32_t> v) {
        return {std::move(n), Kind::IntArray, 0, {}, std::move(v)};
    }
};

// A lookup table sampled by a pass (OpenColorIO's 1-D, 2-D and 3-D LUTs): plain float texels that
// the backend uploads itself, bound after the regular samplers on the following texture units.
// Sampled with clamp-to-edge on every axis and the given filter (no mipmaps). GlBackend keeps the
// uploaded textures in a cache keyed by a hash of the contents, so a big 3-D LUT that every pass
// (or every evaluation) uses is uploaded once.
struct LutTexture {
    std::string samplerName;               // the sampler1D / sampler2D / sampler3D uniform in the fragment source
    int dimensions = 1;                    // 1, 2 or 3
    int width = 1, height = 1, depth = 1;  // texels; height and depth are 1 below their dimension
    int channels = 1;                      // 1 (R32F), 3 (RGB32F) or 4 (RGBA32F)
    std::vector<float> data;               // width·height·depth·channels floats, x fastest, then y, then z
    Filter filter = Filter::Linear;
    // Nonzero: the caller's key for `data` (equal keys ⇒ equal data, e.g. a hash of what the data
    // was built from), used by the backend's LUT cache instead of hashing the data every pass.
    std::uint64_t contentKey = 0;
};

// What each byte of an 8-bit RGBA image stands for: value(c, a) is colour byte c under alpha byte
// a (so a straight file's premultiply and an sRGB curve are in it), alpha(a) alpha byte a. The
// caller computes the table in double and rounds once, so a GPU decode through it gives exactly
// the CPU's floats.
struct ByteDecodeTable {
    static constexpr int kSize = 256;
    std::vector<float> values;  // kSize × (kSize + 1): [c + kSize·a] colour, [a + kSize·kSize] alpha
    std::uint64_t key = 0;      // equal keys ⇒ equal tables (the LUT cache's key)
    float value(int c, int a) const { return values[std::size_t(c) + std::size_t(kSize) * std::size_t(a)]; }
    float alpha(int a) const { return values[std::size_t(a) + std::size_t(kSize) * kSize]; }
};
// The GLSL that decodes through a table: `vec4 <function>(ivec2 p)` fetches texel p of the
// usampler2D <bytes> and looks it up in the sampler2D <table> (byteDecodeLut). One text for the
// backend's own decode pass and for the pixel passes that sample bytes, so they cannot differ.
std::string byteDecodeGlsl(const std::string& function, const std::string& bytes, const std::string& table);
LutTexture byteDecodeLut(const ByteDecodeTable& table, const std::string& samplerName);

// Fixed-function blending of a pass's fragments with what the target holds (GL's
// glBlendFuncSeparate + glBlendEquationSeparate): result = op(src·srcFactor, dst·dstFactor), with
// separate factors and operators for colour (RGB) and alpha. Off by default: fragments replace texels.
// On RGBA32F targets the blend runs in fp32; on RGBA16F targets dst is read as half and the result
// rounded to half, like a pass that writes half.
enum class BlendFactor {
    Zero,
    One,
    SrcColor,
    OneMinusSrcColor,
    DstColor,
    OneMinusDstColor,
    SrcAlpha,
    OneMinusSrcAlpha,
    DstAlpha,
    OneMinusDstAlpha
};
enum class BlendOp { Add, Subtract, ReverseSubtract, Min, Max };  // Min/Max ignore the factors (GL)

struct BlendState {
    bool enabled = false;
    BlendFactor srcColor = BlendFactor::One, dstColor = BlendFactor::Zero;
    BlendFactor srcAlpha = BlendFactor::One, dstAlpha = BlendFactor::Zero;
    BlendOp opColor = BlendOp::Add, opAlpha = BlendOp::Add;

    // Porter-Duff source-over of premultiplied fragments: dst = src + dst·(1 − src.a) on all four.
    static BlendState premultipliedOver() {
        return {true,
                BlendFactor::One,
                BlendFactor::OneMinusSrcAlpha,
                BlendFactor::One,
                BlendFactor::OneMinusSrcAlpha,
                BlendOp::Add,
                BlendOp::Add};
    }
    // dst = src + dst on all four (accumulating offsets, weights, ...).
    static BlendState additive() {
        return {true,         BlendFactor::One, BlendFactor::One, BlendFactor::One, BlendFactor::One,
                BlendOp::Add, BlendOp::Add};
    }
    bool operator==(const BlendState&) const = default;
};

// Instanced quads, drawn instead of the full-frame triangle: `count` quads (two triangles each,
// one instance per quad, drawn in instance order, so blending composites them in that order).
// Per-instance data: `floatsPerInstance` floats per instance (1..16) in `data`; floats 4k..4k+3
// of an instance feed the vertex attribute `a_inst<k>` (k = 0..3; components beyond the stride
// read 0, and a w beyond it reads 1, as GL's defaults).
//
// The vertex source is a body; empty selects the standard quad shader. The backend prepends:
//   #version 430 core
//   uniform vec2 u_outSize;
//   layout(location = 0..3) in vec4 a_inst0 .. a_inst3;
//   vec2 quadCorner();           // this vertex's corner of the quad: (0,0), (1,0), (0,1) or (1,1)
//   vec4 pixelToClip(vec2 p);    // target pixel coordinates ((0,0) top-left corner, y down) → clip
// The standard quad shader takes a_inst0 = (x0, y0, x1, y1), the quad's corners in target pixel
// coordinates, and writes
//   out vec2 v_uv;               // target uv, as in the full-frame pass
//   out vec2 v_quad;             // (0,0) at (x0, y0) to (1,1) at (x1, y1)
//   flat out vec4 v_inst1, v_inst2, v_inst3;  // a_inst1..3 passed on
//   flat out int v_instance;     // gl_InstanceID
// The fragment body gets the usual header (o_color, u_outSize, in vec2 v_uv) and declares what
// else it reads (e.g. `flat in vec4 v_inst1;`). Fragments are the pixels whose centres the quad
// covers (GL's rasterisation rules), so a quad with integer corners covers exactly the pixels
// [x0, x1) × [y0, y1). The target keeps its contents outside the quads.
struct QuadInstances {
    int count = 0;              // quads to draw; 0 draws nothing (a clear still happens)
    int floatsPerInstance = 4;  // the stride, 1..16
    std::vector<float> data;    // at least count · floatsPerInstance floats
    std::string vertexSource;   // vertex body; empty = the standard quad shader
};

// One pass into `target`: a full-frame fragment pass, or instanced quads (`quads`).
//
// The fragment source is a body; the backend prepends this header:
//   #version 430 core
//   layout(location = 0) out vec4 o_color;
//   uniform vec2 u_outSize;      // target size in pixels
//   in vec2 v_uv;                // (0,0) top-left corner, (1,1) bottom-right corner
// and gl_FragCoord.xy is the pixel centre (x + 0.5, y + 0.5), y counted from the top row.
struct PassDesc {
    std::string label;  // names the node and pass in errors and timings, e.g. "blur1/horizontal"
    std::string fragmentSource;
    std::vector<SamplerBinding> samplers;
    std::vector<Uniform> uniforms;
    TextureRef target;
    std::vector<LutTexture> luts;  // on texture units samplers.size(), samplers.size() + 1, ...
    // Optional additions (their defaults keep the full-frame pass as it always was):
    std::optional<QuadInstances> quads;         // set: draw these quads instead of the full frame
    BlendState blend;                           // fixed-function blending with the target (off)
    std::optional<std::array<float, 4>> clear;  // set: clear the target to this RGBA first
    // Set: only these target pixels (x, y, w, h from the top-left, y down) are written, by the
    // clear and the draw alike (GL's scissor test); an empty rect writes nothing.
    std::optional<Rect> scissor;
    // Set: samplers may be the target itself, each read with texelFetch only at the pixel the
    // fragment writes (a pixel-wise pass in place). GL defines that after a texture barrier
    // (ARB_texture_barrier, core in 4.5), which the backend issues; unset, sampling the target
    // is refused as a feedback loop.
    bool readsTargetAtOwnPixel = false;
};

// A compute dispatch (GL 4.3 compute shaders), for work that a full-frame fragment pass does
// badly: recursive (IIR) filters and running sums, one thread per row or column.
//
// The compute source is a body; the backend prepends this header:
//   #version 430 core
//   #line 1
// and nothing else: the body declares its own `layout(local_size_x = ...) in;`, its samplers
// (`uniform sampler2D name;`), its images (`layout(rgba32f) uniform image2D name;` — the format
// qualifier must match the bound texture's format: rgba32f for RGBA32F, rgba16f for RGBA16F;
// `readonly` / `writeonly` as it likes) and its uniforms. Images are bound to image units 0, 1, …
// in the order of `images`, samplers to texture units 0, 1, … in the order of `samplers`.
// After the dispatch the backend issues glMemoryBarrier for texture fetches, image access and
// texture updates, so any later pass, compute dispatch or download sees the writes.
struct ImageBinding {
    enum class Access { Read, Write, ReadWrite };
    std::string name;  // the image2D uniform in the compute source
    TextureRef texture;
    Access access = Access::ReadWrite;
};

struct ComputeDesc {
    std::string label;  // as PassDesc::label
    std::string computeSource;
    std::vector<SamplerBinding> samplers;
    std::vector<ImageBinding> images;
    std::vector<Uniform> uniforms;
    std::array<int, 3> groups{1, 1, 1};  // work groups dispatched along x, y, z (each ≥ 1)
};

struct PassTiming {
    std::string label;
    double gpuMilliseconds = 0;
};

struct BackendStats {
    std::uint64_t passes = 0;             // runPass calls that succeeded
    std::uint64_t computeDispatches = 0;  // runCompute calls that succeeded (not in `passes`)
    std::uint64_t uploads = 0;
    std::uint64_t downloads = 0;
    std::uint64_t uploadBytes = 0;      // host bytes handed to uploads (a half source moves half of float's)
    std::uint64_t downloadBytes = 0;    // host bytes read back
    std::uint64_t texturesCreated = 0;  // real allocations (a pool reuse does not count)
    int liveTextures = 0;               // acquired and not yet released
    int peakLiveTextures = 0;
    std::size_t liveBytes = 0;
    std::size_t peakLiveBytes = 0;
    std::size_t pooledBytes = 0;  // free textures kept for reuse
};

// What a device can hold, for refusing a plan before any work (graph/Plan.h checkPlanFits).
// 0: not known (no limit applied).
struct DeviceLimits {
    int maxTextureSide = 0;                  // GL_MAX_TEXTURE_SIZE
    std::string sideSource = "this device";  // whose maxTextureSide it is, for messages
    // The largest single texture in bytes the driver accepts (GL proxy textures: llvmpipe takes
    // at most 1 GiB, so 16384² float fails with GL_OUT_OF_MEMORY though its side is allowed).
    std::size_t maxTextureBytes = 0;
    std::size_t memoryBytes = 0;      // texture memory the plan's peak must fit in
    std::string memorySource;         // where memoryBytes comes from, for messages
    bool hostMemoryTextures = false;  // a software rasteriser: textures are host memory (memoryBytes: the host's)
    // These limits with memory held to `bytes` too where it is lower (or none was known); 0: as they are.
    DeviceLimits cappedAt(std::size_t bytes, const std::string& source) const {
        DeviceLimits l = *this;
        if (bytes && (!l.memoryBytes || bytes < l.memoryBytes)) l.memoryBytes = bytes, l.memorySource = source;
        return l;
    }
};

class Backend {
public:
    virtual ~Backend() = default;

    // "EGL surfaceless / llvmpipe (LLVM 15.0.6, 256 bits) / OpenGL 4.5 (Core Profile) Mesa 22.3.6"
    virtual std::string describe() const = 0;

    // Textures come from a pool keyed by (size, format); contents are undefined until written.
    virtual Result<TextureRef> acquireTexture(Size size, Format format) = 0;
    // Released textures go back to the pool by their stored size (TextureRef::allocated).
    virtual void releaseTexture(TextureRef texture) = 0;
    // A texture for a value of `size` that stores only `region` of it (clipped to the value; an
    // empty region stores one pixel at its corner): a whole texture where the region covers the
    // value. Uploads into it take the region's pixels from a whole-size image; downloads give the
    // stored pixels; compute dispatches refuse it.
    Result<TextureRef> acquireRegion(Size size, Format format, Rect region);
    // The contents of a pass's target, sampler or download as they lie in the texture (its
    // stored rect), for backends that place partial textures: see TextureRef::stored.
    virtual bool placesRegions() const { return false; }

    virtual Status upload(TextureRef target, const ImageF& image) = 0;  // sizes must match
    // target.size's RGBA float pixels from memory the caller owns (a mapped file; any alignment):
    // no ImageF. The default copies into an ImageF and uploads that.
    virtual Status uploadRgba(TextureRef target, const void* rgba) {
        ImageF img(target.size.width, target.size.height);
        std::memcpy(img.pixels.data(), rgba, img.pixels.size() * sizeof(float));
        return upload(target, img);
    }
    // The same from half floats (RGBA interleaved IEEE binary16, as a half EXR stores them): a
    // half texture takes them as they are, half the bytes of float. The default converts to float
    // (exactly) and uploads that.
    virtual Status uploadRgbaHalf(TextureRef target, const std::uint16_t* rgba);
    // 8-bit RGBA (as a PNG, JPEG or 8-bit TIFF stores it) decoded on the GPU through `table`, so
    // the host moves 4 bytes a pixel instead of 16 and does no per-pixel work. The default
    // decodes on the CPU with the same table and uploads floats: the same values.
    virtual Status uploadRgba8(TextureRef target, const std::uint8_t* rgba, const ByteDecodeTable& table);
    // The same bytes kept as bytes: a texture of `size` whose TextureRef::decode is a copy of
    // `table` (values in `format`), for the evaluator to hand to pixel passes that decode as they
    // sample, so no float copy of the image is ever written (EvaluatorOptions::keepBytes). Released
    // with releaseTexture. decodeBytes writes the decoded values into a texture of the working
    // format for any other reader. Backends that cannot (keepsBytes() false) refuse both.
    virtual bool keepsBytes() const { return false; }
    virtual Result<TextureRef> uploadBytes(Size size, Format format, const std::uint8_t* rgba,
                                           const ByteDecodeTable& table);
    virtual Status decodeBytes(TextureRef bytes, TextureRef target);
    virtual Result<ImageF> download(TextureRef source) = 0;
    // The same as half floats (IEEE binary16 bits): a half texture's values exactly, in half the
    // bytes. The default downloads float and rounds (exact for a half texture).
    virtual Result<ImageH> downloadHalf(TextureRef source);
    // The first `channels` (1: R, 3: RGB, 4: RGBA) of the same pixels, interleaved, as float or
    // (Sample::Half) as half bits, row 0 at the top, in bands of `bandRows` rows top-down (≤ 0:
    // ~2 MiB each): destination(y, rows) says where band [y, y + rows) goes (contiguous rows; it
    // may wait for room, and null stops the readback), and rowsDone(y) follows once rows [0, y)
    // are there. So a consumer on another thread (an encoder) starts on the first rows while the
    // rest arrive, a grey or RGB file moves only the channels it stores, a half file from a half
    // texture moves half the bytes, and a ring of a few bands can stand for the image. The
    // default downloads the whole image, then copies band by band.
    enum class Sample { Float, Half };
    using BandDestination = std::function<void*(int y, int rows)>;
    virtual Status downloadRows(TextureRef source, int channels, Sample sample, int bandRows,
                                const BandDestination& destination, const std::function<void(int)>& rowsDone);
    // The first `channels` (1, 3 or 4) of `region`'s pixels (in the value's coordinates, within
    // the stored rect) as floats, interleaved, rows `rowFloats` apart (at least region.w ·
    // channels), row 0 at the region's top; synchronous. For consumers that take a few rows of
    // several textures at once (a tiled multi-layer file). The default downloads the whole
    // stored image and copies.
    virtual Status downloadRegion(TextureRef source, Rect region, int channels, float* destination,
                                  std::size_t rowFloats);
    // Host memory for readbacks to land in, owned by the backend until released: downloadRows
    // into it may run asynchronously. On GL (unless $GOUACHE_READBACK=host) it is a
    // persistently mapped pixel-pack buffer:
    // each band is a copy the GPU runs on its own, fenced, so the next band's copy, the queued
    // passes and the consumer's work on earlier rows overlap, and the consumer (an encoder) reads
    // the rows where they landed, with no copy of its own. rowsDone(y) then follows once band's
    // fence has signalled, one band behind the copies: a ring over it needs at least 3 bands.
    // GlBackend keeps released buffers for reuse (a sequence's frames land in the same pages).
    // The default is plain host memory.
    struct StagingArea {
        void* data = nullptr;
        std::size_t bytes = 0;
        std::uint32_t id = 0;
        bool mappedBuffer = false;  // a GL buffer (the asynchronous path), not plain host memory
    };
    virtual Result<StagingArea> acquireStaging(std::size_t bytes);
    virtual void releaseStaging(const StagingArea& area);
    // Rows per band of about `bytes` for rows of `rowBytes`, a multiple of `multiple`.
    static int bandRowsFor(std::size_t rowBytes, std::size_t bytes, int multiple);
    // Names `texture` after what it holds now ("blur1", "mix/wb_dist") in GPU captures (RenderDoc,
    // Nsight, apitrace); a pooled texture is renamed as it is reused. The default names nothing.
    virtual void labelTexture(TextureRef texture, const std::string& label) {}
    virtual Status runPass(const PassDesc& pass) = 0;
    // One compute dispatch (see ComputeDesc); timed like passes when timing is on. The default
    // fails: a backend without compute shaders (a test double) says so by label.
    virtual Status runCompute(const ComputeDesc& compute) {
        return Error(ErrorKind::Execution, "compute '" + compute.label + "': this backend has no compute shaders");
    }

    // The device's own copy of one texture into another of the same size and format (no shader:
    // glCopyImageSubData), timed like passes under `label`. The default fails: a test double has none.
    virtual Status copyTexture(TextureRef from, TextureRef to, const std::string& label) {
        return Error(ErrorKind::Execution, "copy '" + label + "': this backend has no texture copy");
    }

    // GPU time per pass, gathered since the last call (empty where timer queries are off).
    virtual std::vector<PassTiming> takeTimings() { return {}; }
    virtual void setTimingEnabled(bool) {}

    // Destroys free pooled textures until at most keepBytes of them remain: tiles whose regions
    // differ in size would otherwise each leave a set of free textures behind.
    virtual void trimPool(std::size_t keepBytes) { (void)keepBytes; }
    // Live and free pooled textures together stay within capBytes where they can: a texture the
    // pool must create first destroys free ones of other sizes until it fits (0: no cap). A tiled
    // render caps the pool at one tile's peak, so a tile whose regions take other sizes than the
    // last one's replaces those textures instead of adding to them.
    virtual void setPoolCapacity(std::size_t capBytes) { (void)capBytes; }
    virtual DeviceLimits limits() const { return {}; }
    virtual BackendStats stats() const = 0;
    virtual void resetPeaks() = 0;  // peak counters restart from the current live values

private:
    std::map<std::uint32_t, std::unique_ptr<unsigned char[]>> hostStaging_;  // the default staging
    std::uint32_t nextStagingId_ = 1;
};

}  // namespace gouache::gpu
