#include "gpu/GlBackend.h"

#include <algorithm>
#include <cstdio>
#include <cstdlib>

#include "core/HalfFloat.h"
#include "core/Hash.h"
#include "core/HostMemory.h"
#include "core/Phases.h"
#include "gpu/RegionShader.h"

namespace gouache::gpu {

namespace {

const char* glErrorName(GLenum e) {
    switch (e) {
        case GL_INVALID_ENUM: return "GL_INVALID_ENUM";
        case GL_INVALID_VALUE: return "GL_INVALID_VALUE";
        case GL_INVALID_OPERATION: return "GL_INVALID_OPERATION";
        case GL_INVALID_FRAMEBUFFER_OPERATION: return "GL_INVALID_FRAMEBUFFER_OPERATION";
        case GL_OUT_OF_MEMORY: return "GL_OUT_OF_MEMORY";
        default: return "GL error";
    }
}

void GLAPIENTRY onDebugMessage(GLenum, GLenum type, GLuint, GLenum severity, GLsizei length, const GLchar* message,
                               const void* user) {
    auto* self = static_cast<GlBackend*>(const_cast<void*>(user));
    if (type == GL_DEBUG_TYPE_PUSH_GROUP) {
        if (self->capturingDebugGroups) self->captureDebugGroup(std::string(message, std::size_t(length)));
        return;
    }
    // Errors and high-severity messages fail the pass; performance notes are not our business here.
    if (type != GL_DEBUG_TYPE_ERROR && severity != GL_DEBUG_SEVERITY_HIGH) return;
    if (self->debugMessages.size() < 16) self->debugMessages.emplace_back(message);
}

// A KHR_debug group around one pass: its label on the capture's timeline.
class DebugGroup {
public:
    DebugGroup(const std::string& label, GLint maxLength) {
        glPushDebugGroup(GL_DEBUG_SOURCE_APPLICATION, 0, gl::labelLength(label, maxLength), label.c_str());
    }
    ~DebugGroup() { glPopDebugGroup(); }
    DebugGroup(const DebugGroup&) = delete;
    DebugGroup& operator=(const DebugGroup&) = delete;
};

GLenum internalFormat(Format f) { return f == Format::RGBA16F ? GL_RGBA16F : GL_RGBA32F; }

GLenum glFactor(BlendFactor f) {
    switch (f) {
        case BlendFactor::Zero: return GL_ZERO;
        case BlendFactor::One: return GL_ONE;
        case BlendFactor::SrcColor: return GL_SRC_COLOR;
        case BlendFactor::OneMinusSrcColor: return GL_ONE_MINUS_SRC_COLOR;
        case BlendFactor::DstColor: return GL_DST_COLOR;
        case BlendFactor::OneMinusDstColor: return GL_ONE_MINUS_DST_COLOR;
        case BlendFactor::SrcAlpha: return GL_SRC_ALPHA;
        case BlendFactor::OneMinusSrcAlpha: return GL_ONE_MINUS_SRC_ALPHA;
        case BlendFactor::DstAlpha: return GL_DST_ALPHA;
        case BlendFactor::OneMinusDstAlpha: return GL_ONE_MINUS_DST_ALPHA;
    }
    return GL_ONE;
}

GLenum glBlendOp(BlendOp o) {
    switch (o) {
        case BlendOp::Add: return GL_FUNC_ADD;
        case BlendOp::Subtract: return GL_FUNC_SUBTRACT;
        case BlendOp::ReverseSubtract: return GL_FUNC_REVERSE_SUBTRACT;
        case BlendOp::Min: return GL_MIN;
        case BlendOp::Max: return GL_MAX;
    }
    return GL_FUNC_ADD;
}

// llvmpipe or softpipe: a CPU rasteriser, its textures and buffers in host memory.
bool softwareRenderer() {
    const char* renderer = reinterpret_cast<const char*>(glGetString(GL_RENDERER));
    const std::string r = renderer ? renderer : "";
    return r.find("llvmpipe") != std::string::npos || r.find("softpipe") != std::string::npos;
}

// Readbacks into mapped pixel buffers (acquireStaging) unless $GOUACHE_READBACK is "host". On
// llvmpipe, where the buffer is host memory too, the two measure the same
// (bench/results/readback.md), so every device takes the same path.
bool mappedReadbackWanted() {
    const char* env = std::getenv("GOUACHE_READBACK");
    return !(env && std::string(env) == "host");
}

// The largest texture, and the memory textures may take: NVIDIA's dedicated video memory
// (GL_NVX_gpu_memory_info), AMD's free texture memory (GL_ATI_meminfo), and on a software
// rasteriser (llvmpipe, softpipe: textures in host memory) the host's available memory, bounded
// by the process's memory cgroup (core/HostMemory.h).
DeviceLimits deviceLimits() {
    DeviceLimits l;
    GLint side = 0;
    glGetIntegerv(GL_MAX_TEXTURE_SIZE, &side);
    l.maxTextureSide = side;
    // A proxy texture asks the driver whether it would create a texture, allocating nothing.
    auto accepts = [](GLsizei w, GLsizei h) {
        glTexImage2D(GL_PROXY_TEXTURE_2D, 0, GL_RGBA32F, w, h, 0, GL_RGBA, GL_FLOAT, nullptr);
        GLint got = 0;
        glGetTexLevelParameteriv(GL_PROXY_TEXTURE_2D, 0, GL_TEXTURE_WIDTH, &got);
        return got == w;
    };
    if (side > 0 && !accepts(side, side)) {
        GLsizei lo = 1, hi = side;  // accepts(side, lo) holds, accepts(side, hi) does not
        if (accepts(side, lo)) {
            while (hi - lo > 1) {
                const GLsizei mid = lo + (hi - lo) / 2;
                (accepts(side, mid) ? lo : hi) = mid;
            }
            l.maxTextureBytes = std::size_t(side) * std::size_t(lo) * 16;
        }
    }
    while (glGetError() != GL_NO_ERROR) {
    }
    if (epoxy_has_gl_extension("GL_NVX_gpu_memory_info")) {
        GLint kib = 0;
        glGetIntegerv(0x9047 /* GL_GPU_MEMORY_INFO_DEDICATED_VIDMEM_NVX */, &kib);
        if (kib > 0) l.memoryBytes = std::size_t(kib) * 1024, l.memorySource = "the device's video memory";
    } else if (epoxy_has_gl_extension("GL_ATI_meminfo")) {
        GLint info[4] = {0, 0, 0, 0};
        glGetIntegerv(0x87FC /* GL_TEXTURE_FREE_MEMORY_ATI */, info);
        if (info[0] > 0)
            l.memoryBytes = std::size_t(info[0]) * 1024, l.memorySource = "the device's free texture memory";
    } else {
        if (softwareRenderer()) {
            const AvailableMemory host = hostMemoryAvailable();
            l.memoryBytes = host.known ? std::max<std::size_t>(host.availableBytes, 1) : 0;  // 0: not known
            l.memorySource = host.source + " (a software rasteriser keeps textures there)";
            l.hostMemoryTextures = true;
        }
    }
    return l;
}

// The uniforms of a pass or a dispatch, into the bound program (one switch for both).
void bindUniforms(CachedProgram& p, const std::vector<Uniform>& uniforms) {
    for (const auto& u : uniforms) {
        const GLint loc = p.location(u.name);
        if (loc < 0) continue;  // optimised out by the compiler
        switch (u.kind) {
            case Uniform::Kind::Int: glUniform1i(loc, u.i); break;
            case Uniform::Kind::Float: glUniform1f(loc, u.f.at(0)); break;
            case Uniform::Kind::Vec2: glUniform2fv(loc, 1, u.f.data()); break;
            case Uniform::Kind::Vec3: glUniform3fv(loc, 1, u.f.data()); break;
            case Uniform::Kind::Vec4: glUniform4fv(loc, 1, u.f.data()); break;
            case Uniform::Kind::Mat3: glUniformMatrix3fv(loc, 1, GL_FALSE, u.f.data()); break;
            case Uniform::Kind::FloatArray: glUniform1fv(loc, GLsizei(u.f.size()), u.f.data()); break;
            case Uniform::Kind::Vec4Array: glUniform4fv(loc, GLsizei(u.f.size() / 4), u.f.data()); break;
            case Uniform::Kind::IntArray: glUniform1iv(loc, GLsizei(u.ints.size()), u.ints.data()); break;
        }
    }
}

}  // namespace

Result<std::unique_ptr<GlBackend>> GlBackend::create(const EglOptions& options) {
    auto egl = EglContext::create(options);
    if (!egl.ok()) return egl.error();
    std::unique_ptr<GlBackend> b(new GlBackend());
    b->egl_ = std::move(egl.value());
    GlBackend* self = b.get();
    b->pool_ = std::make_unique<TexturePool>([self](Size s, Format f) { return self->createTexture(s, f); },
                                             [self](TextureRef t) { self->textures_.erase(t.id); });
    if (epoxy_gl_version() >= 43 || epoxy_has_gl_extension("GL_KHR_debug")) {
        glEnable(GL_DEBUG_OUTPUT);
        glEnable(GL_DEBUG_OUTPUT_SYNCHRONOUS);
        glDebugMessageCallback(onDebugMessage, self);
        // Every pass pushes a group; the driver need not echo them to the callback but for a test.
        glDebugMessageControl(GL_DONT_CARE, GL_DEBUG_TYPE_PUSH_GROUP, GL_DONT_CARE, 0, nullptr, GL_FALSE);
        glDebugMessageControl(GL_DONT_CARE, GL_DEBUG_TYPE_POP_GROUP, GL_DONT_CARE, 0, nullptr, GL_FALSE);
    }
    glGetIntegerv(GL_MAX_LABEL_LENGTH, &b->maxLabelLength_);
    if (b->maxLabelLength_ < 2) b->maxLabelLength_ = 2;
    b->fbo_ = gl::Framebuffer();
    b->vao_ = gl::VertexArray();
    b->quadVao_ = gl::VertexArray();
    b->instanceBuffer_ = gl::Buffer();
    glDisable(GL_BLEND);
    glDisable(GL_DEPTH_TEST);
    glDisable(GL_DITHER);
    glPixelStorei(GL_PACK_ALIGNMENT, 4);
    glPixelStorei(GL_UNPACK_ALIGNMENT, 4);
    glGetIntegerv(GL_MAX_TEXTURE_IMAGE_UNITS, &b->maxTextureUnits_);
    b->limits_ = deviceLimits();
    b->mappedReadback_ =
        mappedReadbackWanted() && (epoxy_gl_version() >= 44 || epoxy_has_gl_extension("GL_ARB_buffer_storage"));
    for (GLuint i = 0; i < 3; ++i) glGetIntegeri_v(GL_MAX_COMPUTE_WORK_GROUP_COUNT, i, &b->maxComputeGroups_[i]);
    {
        // llvmpipe reports nonsense for the first timed draw of a context: spend it on a 1x1 pass.
        auto t = b->acquireTexture({1, 1}, Format::RGBA32F);
        if (t.ok()) {
            b->timing_ = true;
            PassDesc warm;
            warm.label = "warm-up";
            warm.fragmentSource = "void main() { o_color = vec4(0.0); }";
            warm.target = *t;
            (void)b->runPass(warm);
            b->takeTimings();
            b->timing_ = false;
            b->passes_ = 0;
            b->releaseTexture(*t);
            b->pool_->resetPeaks();
        }
    }
    GOUACHE_TRY(b->check("GlBackend::create"));
    return b;
}

GlBackend::~GlBackend() {
    egl_->makeCurrent();
    pendingTimings_.clear();
    samplers_.clear();
    luts_.clear();
    staging_.clear();
    pool_.reset();  // destroys pooled textures through textures_
    textures_.clear();
    programs_.clear();
    fbo_ = gl::Framebuffer(gl::NoCreate);
    vao_ = gl::VertexArray(gl::NoCreate);
    quadVao_ = gl::VertexArray(gl::NoCreate);
    instanceBuffer_ = gl::Buffer(gl::NoCreate);
}

Status GlBackend::check(const std::string& what) {
    std::string msg;
    for (GLenum e; (e = glGetError()) != GL_NO_ERROR;) {
        msg += (msg.empty() ? "" : ", ") + std::string(glErrorName(e));
        if (msg.size() > 200) break;
    }
    for (const auto& m : debugMessages) msg += (msg.empty() ? "" : "; ") + m;
    debugMessages.clear();
    if (msg.empty()) return {};
    for (auto& c : msg)
        if (c == '\n') c = ' ';
    return Error(ErrorKind::Execution, what + ": " + msg);
}

Result<TextureRef> GlBackend::createTexture(Size size, Format format) {
    gl::Texture t;
    glBindTexture(GL_TEXTURE_2D, t.id());
    glTexStorage2D(GL_TEXTURE_2D, 1, internalFormat(format), size.width, size.height);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_NEAREST);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_NEAREST);
    glBindTexture(GL_TEXTURE_2D, 0);
    GOUACHE_TRY(check("GlBackend::acquireTexture(" + std::to_string(size.width) + "x" + std::to_string(size.height) +
                      " " + formatName(format) + ")"));
    TextureRef ref{t.id(), size, format, nullptr, {}};
    textures_.emplace(t.id(), std::move(t));
    return ref;
}

Result<TextureRef> GlBackend::acquireTexture(Size size, Format format) {
    if (size.empty()) return Error(ErrorKind::Internal, "GlBackend::acquireTexture: empty size");
    return pool_->acquire(size, format);
}

void GlBackend::releaseTexture(TextureRef texture) {
    texture = texture.allocated();
    if (texture.decode) {
        if (byteTextures_.erase(texture.id)) pool_->uncountOutside(texture);
    } else {
        pool_->release(texture);
    }
}

void GlBackend::labelTexture(TextureRef texture, const std::string& label) {
    if (!texture.valid()) return;
    gl::setLabel(GL_TEXTURE, texture.id, label, maxLabelLength_);
}

std::string GlBackend::objectLabel(TextureRef texture) const {
    std::vector<char> buf(std::size_t(maxLabelLength_), '\0');
    GLsizei length = 0;
    glGetObjectLabel(GL_TEXTURE, texture.id, GLsizei(buf.size()), &length, buf.data());
    return std::string(buf.data(), std::size_t(length));
}

void GlBackend::captureDebugGroups(bool on) {
    capturingDebugGroups = on;
    glDebugMessageControl(GL_DEBUG_SOURCE_APPLICATION, GL_DEBUG_TYPE_PUSH_GROUP, GL_DONT_CARE, 0, nullptr,
                          on ? GL_TRUE : GL_FALSE);
}

Status GlBackend::upload(TextureRef target, const ImageF& image) {
    PhaseScope phase(Phase::Upload);
    if (image.size() != target.size)
        return Error(ErrorKind::Internal, "GlBackend::upload: image is " + std::to_string(image.width) + "x" +
                                              std::to_string(image.height) + ", texture is " +
                                              std::to_string(target.size.width) + "x" +
                                              std::to_string(target.size.height));
    return uploadRgba(target, image.pixels.data());
}

Status GlBackend::copyTexture(TextureRef from, TextureRef to, const std::string& label) {
    if (from.size != to.size || from.format != to.format || !(from.storage() == to.storage()))
        return Error(ErrorKind::Internal, "copy '" + label + "': the textures differ in size, region or format");
    from = from.allocated();
    DebugGroup group(label, maxLabelLength_);
    gl::Query query{gl::NoCreate};
    if (timing_) {
        query = gl::Query();
        glBeginQuery(GL_TIME_ELAPSED, query.id());
    }
    glCopyImageSubData(from.id, GL_TEXTURE_2D, 0, 0, 0, 0, to.id, GL_TEXTURE_2D, 0, 0, 0, 0, from.size.width,
                       from.size.height, 1);
    if (timing_) {
        glEndQuery(GL_TIME_ELAPSED);
        pendingTimings_.emplace_back(label, std::move(query));
    }
    return check("copy '" + label + "'");
}

Status GlBackend::uploadRgba(TextureRef target, const void* rgba) {
    return uploadPixels(target, GL_FLOAT, 16, rgba, "GlBackend::upload");
}

Status GlBackend::uploadRgbaHalf(TextureRef target, const std::uint16_t* rgba) {
    // Half rows are 8 bytes a pixel: any width keeps the default 4-byte row alignment.
    return uploadPixels(target, GL_HALF_FLOAT, 8, rgba, "GlBackend::uploadRgbaHalf");
}

Status GlBackend::uploadRgba8(TextureRef target, const std::uint8_t* rgba, const ByteDecodeTable& table) {
    // A texture for the one pass only: not in the live figures (the plan counts the value once).
    // A region-sized target: only its stored rect of the bytes goes up.
    auto bytes = uploadByteTexture(target.size, target.format, rgba, table, target.stored);
    if (!bytes.ok()) return bytes.error();
    Status st = decodeBytes(*bytes, target);
    byteTextures_.erase(bytes->id);
    return st;
}

// Rect `r` of a whole image `rowLength` pixels wide at `pixels` into the bound texture's (0, 0):
// how a region-sized texture takes its stored pixels.
static void uploadRect(Rect r, int rowLength, GLenum format, GLenum type, const void* pixels) {
    glPixelStorei(GL_UNPACK_ROW_LENGTH, rowLength);
    glPixelStorei(GL_UNPACK_SKIP_PIXELS, r.x);
    glPixelStorei(GL_UNPACK_SKIP_ROWS, r.y);
    glTexSubImage2D(GL_TEXTURE_2D, 0, 0, 0, r.w, r.h, format, type, pixels);
    glPixelStorei(GL_UNPACK_ROW_LENGTH, 0);
    glPixelStorei(GL_UNPACK_SKIP_PIXELS, 0);
    glPixelStorei(GL_UNPACK_SKIP_ROWS, 0);
}

Result<TextureRef> GlBackend::uploadBytes(Size size, Format format, const std::uint8_t* rgba,
                                          const ByteDecodeTable& table) {
    auto ref = uploadByteTexture(size, format, rgba, table);
    if (ref.ok()) pool_->countOutside(*ref);
    return ref;
}

Result<TextureRef> GlBackend::uploadByteTexture(Size size, Format format, const std::uint8_t* rgba,
                                                const ByteDecodeTable& table, Rect stored) {
    constexpr int n = ByteDecodeTable::kSize;
    if (table.values.size() != std::size_t(n) * (n + 1))
        return Error(ErrorKind::Internal, "uploadBytes: the decode table has " + std::to_string(table.values.size()) +
                                              " values, not " + std::to_string(n * (n + 1)));
    if (size.empty()) return Error(ErrorKind::Internal, "uploadBytes: empty size");
    PhaseScope phase(Phase::Upload);
    auto entry = std::make_unique<ByteTexture>(ByteTexture{gl::Texture(), table});
    glBindTexture(GL_TEXTURE_2D, entry->texture.id());
    const Rect r = stored.empty() ? Rect::of(size) : stored;  // `rgba` is the whole image either way
    glTexStorage2D(GL_TEXTURE_2D, 1, GL_RGBA8UI, r.w, r.h);
    uploadRect(r, size.width, GL_RGBA_INTEGER, GL_UNSIGNED_BYTE, rgba);
    glBindTexture(GL_TEXTURE_2D, 0);
    ++uploads_;
    uploadBytes_ += std::uint64_t(r.w) * std::uint64_t(r.h) * 4;
    GOUACHE_TRY(check("GlBackend::uploadBytes"));
    TextureRef ref{entry->texture.id(), size, format, &entry->table, {}};
    if (!stored.empty()) ref.stored = stored;
    byteTextures_.emplace(ref.id, std::move(entry));
    return ref;
}

Status GlBackend::decodeBytes(TextureRef bytes, TextureRef target) {
    if (!bytes.decode || bytes.size != target.size || target.decode || !bytes.storage().contains(target.storage()))
        return Error(ErrorKind::Internal, "decodeBytes: not an 8-bit texture and a target of its size");
    // The table's floats are written as they are (rounded to half by a half target).
    PassDesc pass;
    pass.label = "read/decode 8-bit";
    pass.fragmentSource = "uniform usampler2D u_bytes;\nuniform sampler2D u_table;\n" +
                          byteDecodeGlsl("decoded", "u_bytes", "u_table") +
                          "void main() { o_color = decoded(ivec2(gl_FragCoord.xy)); }\n";
    TextureRef source = bytes;
    source.decode = nullptr;  // bound as the integer texture it is
    pass.samplers.push_back({"u_bytes", source, Filter::Nearest, Wrap::Clamp});
    pass.luts.push_back(byteDecodeLut(*bytes.decode, "u_table"));
    pass.target = target;
    return runPass(pass);
}

Status GlBackend::uploadPixels(TextureRef target, GLenum type, std::size_t bytesPerPixel, const void* pixels,
                               const char* label) {
    PhaseScope phase(Phase::Upload);
    glBindTexture(GL_TEXTURE_2D, target.id);
    // `pixels` is the whole value; a region-sized texture takes its stored rect of it.
    const Rect stored = target.storage();
    const std::size_t wholeRowBytes = std::size_t(target.size.width) * bytesPerPixel;
    if (type == GL_FLOAT && target.format == Format::RGBA16F) {
        // Floats into a half texture are rounded here, to nearest even, band by band: a driver's
        // own conversion may truncate (llvmpipe's does), and half moves half the bytes.
        const int w = stored.w, h = stored.h;
        const std::size_t rowFloats = std::size_t(w) * 4;
        const int band = bandRowsFor(rowFloats * 2, std::size_t(2) << 20, 1);
        std::vector<std::uint16_t> halves(rowFloats * std::size_t(std::min(band, h)));
        std::vector<float> row(rowFloats);  // the source may be unaligned (a mapped TIFF strip)
        for (int y = 0; y < h; y += band) {
            const int rows = std::min(band, h - y);
            for (int r = 0; r < rows; ++r) {
                std::memcpy(row.data(),
                            static_cast<const char*>(pixels) + std::size_t(stored.y + y + r) * wholeRowBytes +
                                std::size_t(stored.x) * bytesPerPixel,
                            rowFloats * 4);
                floatsToHalves(row.data(), halves.data() + std::size_t(r) * rowFloats, rowFloats);
            }
            glTexSubImage2D(GL_TEXTURE_2D, 0, 0, y, w, rows, GL_RGBA, GL_HALF_FLOAT, halves.data());
        }
    } else if (target.partial()) {
        uploadRect(stored, target.size.width, GL_RGBA, type, pixels);
    } else {
        glTexSubImage2D(GL_TEXTURE_2D, 0, 0, 0, target.size.width, target.size.height, GL_RGBA, type, pixels);
    }
    glBindTexture(GL_TEXTURE_2D, 0);
    ++uploads_;
    uploadBytes_ += std::uint64_t(stored.w) * std::uint64_t(stored.h) * bytesPerPixel;
    return check(label);
}

void GlBackend::finishQueuedPasses() {
    // A readback waits for the passes queued before it: that wait is the passes' time.
    PhaseScope passes(Phase::Passes);
    glFinish();
}

Status GlBackend::readPixels(TextureRef source, GLenum type, void* pixels, std::size_t bytes, const char* label) {
    finishQueuedPasses();
    PhaseScope phase(Phase::Readback);
    glGetTextureImage(source.id, 0, GL_RGBA, type, GLsizei(bytes), pixels);
    ++downloads_;
    downloadBytes_ += bytes;
    return check(label);
}

// A region-sized texture gives its stored pixels (TextureRef::stored says where they lie).
Result<ImageF> GlBackend::download(TextureRef source) {
    source = source.allocated();
    ImageF img(source.size.width, source.size.height, ImageF::NoInit{});  // the readback writes every texel
    GOUACHE_TRY(
        readPixels(source, GL_FLOAT, img.pixels.data(), img.pixels.size() * sizeof(float), "GlBackend::download"));
    return img;
}

Result<ImageH> GlBackend::downloadHalf(TextureRef source) {
    source = source.allocated();
    ImageH img(source.size.width, source.size.height, ImageH::NoInit{});
    GOUACHE_TRY(readPixels(source, GL_HALF_FLOAT, img.pixels.data(), img.pixels.size() * sizeof(std::uint16_t),
                           "GlBackend::downloadHalf"));
    return img;
}

Result<Backend::StagingArea> GlBackend::acquireStaging(std::size_t bytes) {
    if (!mappedReadback_) return Backend::acquireStaging(bytes);
    for (auto& s : staging_)
        if (!s.inUse && s.area.bytes == bytes) {
            s.inUse = true;
            return s.area;
        }
    MappedStaging s;
    s.buffer = gl::Buffer();
    constexpr GLbitfield flags = GL_MAP_READ_BIT | GL_MAP_PERSISTENT_BIT | GL_MAP_COHERENT_BIT;
    glBindBuffer(GL_PIXEL_PACK_BUFFER, s.buffer.id());
    glBufferStorage(GL_PIXEL_PACK_BUFFER, GLsizeiptr(std::max<std::size_t>(bytes, 1)), nullptr, flags);
    void* data = glMapBufferRange(GL_PIXEL_PACK_BUFFER, 0, GLsizeiptr(std::max<std::size_t>(bytes, 1)), flags);
    glBindBuffer(GL_PIXEL_PACK_BUFFER, 0);
    if (!data) {
        (void)check("");
        return Backend::acquireStaging(bytes);  // the driver would not map it: plain memory will do
    }
    s.area = {data, bytes, nextMappedId_++, true};
    s.inUse = true;
    staging_.push_back(std::move(s));
    return staging_.back().area;
}

void GlBackend::releaseStaging(const StagingArea& area) {
    if (!area.mappedBuffer) return Backend::releaseStaging(area);
    for (auto& s : staging_)
        if (s.area.id == area.id) s.inUse = false;
    // Keep two free buffers (a sequence's frames reuse them), drop the rest.
    std::size_t free = 0;
    for (auto it = staging_.rbegin(); it != staging_.rend(); ++it) free += !it->inUse;
    for (auto it = staging_.begin(); it != staging_.end() && free > 2;)
        if (!it->inUse) it = staging_.erase(it), --free;
        else ++it;
}

const GlBackend::MappedStaging* GlBackend::mappedStagingHolding(const void* p, std::size_t bytes) const {
    const auto* c = static_cast<const unsigned char*>(p);
    for (const auto& s : staging_) {
        const auto* base = static_cast<const unsigned char*>(s.area.data);
        if (s.inUse && c >= base && c + bytes <= base + s.area.bytes) return &s;
    }
    return nullptr;
}

Status GlBackend::downloadRows(TextureRef source, int channels, Sample sample, int bandRows,
                               const BandDestination& destination, const std::function<void(int)>& rowsDone) {
    if (channels != 1 && channels != 3 && channels != 4)
        return Error(ErrorKind::Internal, "downloadRows: channels must be 1, 3 or 4, not " + std::to_string(channels));
    const GLenum format = channels == 1 ? GL_RED : channels == 3 ? GL_RGB : GL_RGBA;
    const GLenum type = sample == Sample::Half ? GL_HALF_FLOAT : GL_FLOAT;
    finishQueuedPasses();
    PhaseScope phase(Phase::Readback);
    const int w = source.storedSize().width, h = source.storedSize().height;  // the stored rows
    const std::size_t rowBytes = std::size_t(w) * std::size_t(channels) * (sample == Sample::Half ? 2 : 4);
    // Rows of half RGB or grey need not be a multiple of 4 bytes: pack them tightly.
    glPixelStorei(GL_PACK_ALIGNMENT, 1);
    // Bands of ~2 MiB by default: small enough that the consumer starts early, large enough that
    // the per-call cost (a map of the texture on llvmpipe) stays negligible.
    const int band = bandRows > 0 ? bandRows : bandRowsFor(rowBytes, std::size_t(2) << 20, 1);
    // Bands into a mapped staging buffer are copies the GPU runs on its own: each is fenced, and
    // its rows are handed on once the fence has signalled, while the next band is being copied.
    struct InFlight {
        GLsync fence;
        int end;
    };
    std::deque<InFlight> inFlight;
    const auto handOn = [&](const InFlight& f) -> Status {
        const GLenum waited = glClientWaitSync(f.fence, GL_SYNC_FLUSH_COMMANDS_BIT, GLuint64(60) * 1000000000u);
        glDeleteSync(f.fence);
        if (waited != GL_ALREADY_SIGNALED && waited != GL_CONDITION_SATISFIED)
            return Error(ErrorKind::Execution, "GlBackend::downloadRows: the GPU's copy did not finish");
        if (rowsDone) rowsDone(f.end);
        return {};
    };
    Status result;
    for (int y = 0; y < h && result.ok(); y += band) {
        const int rows = std::min(band, h - y);
        void* dst = destination(y, rows);
        if (!dst) {
            result = Error(ErrorKind::Execution, "readback stopped: its consumer gave up");
            break;
        }
        const std::size_t bytes = std::size_t(rows) * rowBytes;
        if (const MappedStaging* staged = mappedStagingHolding(dst, bytes)) {
            const std::size_t offset =
                std::size_t(static_cast<unsigned char*>(dst) - static_cast<unsigned char*>(staged->area.data));
            glBindBuffer(GL_PIXEL_PACK_BUFFER, staged->buffer.id());
            glGetTextureSubImage(source.id, 0, 0, y, 0, w, rows, 1, format, type, GLsizei(bytes),
                                 reinterpret_cast<void*>(offset));
            glBindBuffer(GL_PIXEL_PACK_BUFFER, 0);
            inFlight.push_back({glFenceSync(GL_SYNC_GPU_COMMANDS_COMPLETE, 0), y + rows});
        } else {
            glGetTextureSubImage(source.id, 0, 0, y, 0, w, rows, 1, format, type, GLsizei(bytes), dst);
        }
        result = check("GlBackend::downloadRows");
        if (!result.ok()) break;
        downloadBytes_ += bytes;
        while (result.ok() && inFlight.size() > 1) {  // one band behind the copies
            result = handOn(inFlight.front());
            inFlight.pop_front();
        }
        if (result.ok() && inFlight.empty() && rowsDone) rowsDone(y + rows);
    }
    for (const InFlight& f : inFlight) {  // the last band; on failure, the fences are still deleted
        Status st = handOn(f);
        if (result.ok()) result = st;
    }
    glPixelStorei(GL_PACK_ALIGNMENT, 4);
    if (result.ok()) ++downloads_;
    return result;
}

Status GlBackend::downloadRegion(TextureRef source, Rect region, int channels, float* destination,
                                 std::size_t rowFloats) {
    const Rect stored = source.storage();
    if ((channels != 1 && channels != 3 && channels != 4) || region.empty() || !stored.contains(region) ||
        rowFloats < std::size_t(region.w) * std::size_t(channels) || rowFloats % std::size_t(channels))
        return Error(ErrorKind::Internal, "downloadRegion: region " + region.str() + " of " + stored.str() + ", " +
                                              std::to_string(channels) + " channel(s)");
    finishQueuedPasses();
    PhaseScope phase(Phase::Readback);
    const GLenum format = channels == 1 ? GL_RED : channels == 3 ? GL_RGB : GL_RGBA;
    glPixelStorei(GL_PACK_ALIGNMENT, 1);
    glPixelStorei(GL_PACK_ROW_LENGTH, GLint(rowFloats / std::size_t(channels)));
    const std::size_t bytes =
        (std::size_t(region.h - 1) * rowFloats + std::size_t(region.w) * std::size_t(channels)) * sizeof(float);
    glGetTextureSubImage(source.id, 0, region.x - stored.x, region.y - stored.y, 0, region.w, region.h, 1, format,
                         GL_FLOAT, GLsizei(bytes), destination);
    glPixelStorei(GL_PACK_ROW_LENGTH, 0);
    glPixelStorei(GL_PACK_ALIGNMENT, 4);
    GOUACHE_TRY(check("GlBackend::downloadRegion"));
    downloadBytes_ += std::size_t(region.w) * std::size_t(region.h) * std::size_t(channels) * sizeof(float);
    ++downloads_;
    return {};
}

GLuint GlBackend::sampler(Filter f, Wrap w) {
    auto key = std::pair{int(f), int(w)};
    auto it = samplers_.find(key);
    if (it != samplers_.end()) return it->second.id();
    gl::Sampler s;
    GLint filter = f == Filter::Linear ? GL_LINEAR : GL_NEAREST;
    GLint wrap = w == Wrap::Repeat   ? GL_REPEAT
                 : w == Wrap::Mirror ? GL_MIRRORED_REPEAT
                 : w == Wrap::Border ? GL_CLAMP_TO_BORDER
                                     : GL_CLAMP_TO_EDGE;
    glSamplerParameteri(s.id(), GL_TEXTURE_MIN_FILTER, filter);
    glSamplerParameteri(s.id(), GL_TEXTURE_MAG_FILTER, filter);
    glSamplerParameteri(s.id(), GL_TEXTURE_WRAP_S, wrap);
    glSamplerParameteri(s.id(), GL_TEXTURE_WRAP_T, wrap);
    const float transparent[4] = {0, 0, 0, 0};
    glSamplerParameterfv(s.id(), GL_TEXTURE_BORDER_COLOR, transparent);
    GLuint id = s.id();
    samplers_.emplace(key, std::move(s));
    return id;
}

Result<const GlBackend::CachedLut*> GlBackend::lutTexture(const LutTexture& lut, const std::string& label) {
    const std::string what = "pass '" + label + "': LUT '" + lut.samplerName + "'";
    const int d = lut.dimensions;
    if (d < 1 || d > 3)
        return Error(ErrorKind::Internal, what + ": dimensions must be 1, 2 or 3, not " + std::to_string(d));
    if (lut.channels != 1 && lut.channels != 3 && lut.channels != 4)
        return Error(ErrorKind::Internal, what + ": channels must be 1, 3 or 4, not " + std::to_string(lut.channels));
    if (lut.width < 1 || lut.height < 1 || lut.depth < 1 || (d < 2 && lut.height != 1) || (d < 3 && lut.depth != 1))
        return Error(ErrorKind::Internal, what + ": bad shape " + std::to_string(lut.width) + "x" +
                                              std::to_string(lut.height) + "x" + std::to_string(lut.depth) + " for a " +
                                              std::to_string(d) + "-D texture");
    const std::size_t count = std::size_t(lut.width) * lut.height * lut.depth * lut.channels;
    if (lut.data.size() != count)
        return Error(ErrorKind::Internal, what + ": has " + std::to_string(lut.data.size()) +
                                              " floats, its shape needs " + std::to_string(count));

    Hasher h;
    h.str("lut").i64(d).i64(lut.width).i64(lut.height).i64(lut.depth).i64(lut.channels).i64(int(lut.filter));
    if (lut.contentKey != 0) h.str("key").u64(lut.contentKey);
    else h.bytes(lut.data.data(), count * sizeof(float));
    const std::uint64_t key = h.digest();
    auto it = luts_.find(key);
    if (it != luts_.end()) {
        it->second.lastUse = lutClock_;
        return &it->second;
    }

    const GLenum target = d == 1 ? GL_TEXTURE_1D : d == 2 ? GL_TEXTURE_2D : GL_TEXTURE_3D;
    const GLenum internal = lut.channels == 1 ? GL_R32F : lut.channels == 3 ? GL_RGB32F : GL_RGBA32F;
    const GLenum format = lut.channels == 1 ? GL_RED : lut.channels == 3 ? GL_RGB : GL_RGBA;
    CachedLut c;
    c.texture = gl::Texture();
    c.target = target;
    c.bytes = count * sizeof(float);
    c.lastUse = lutClock_;
    glBindTexture(target, c.texture.id());
    if (d == 1) {
        glTexStorage1D(target, 1, internal, lut.width);
        glTexSubImage1D(target, 0, 0, lut.width, format, GL_FLOAT, lut.data.data());
    } else if (d == 2) {
        glTexStorage2D(target, 1, internal, lut.width, lut.height);
        glTexSubImage2D(target, 0, 0, 0, lut.width, lut.height, format, GL_FLOAT, lut.data.data());
    } else {
        glTexStorage3D(target, 1, internal, lut.width, lut.height, lut.depth);
        glTexSubImage3D(target, 0, 0, 0, 0, lut.width, lut.height, lut.depth, format, GL_FLOAT, lut.data.data());
    }
    // The filter and wrap live on the texture itself: LUT units get no sampler object, and the
    // shared samplers do not set the R wrap a 3-D LUT needs.
    const GLint filter = lut.filter == Filter::Linear ? GL_LINEAR : GL_NEAREST;
    glTexParameteri(target, GL_TEXTURE_MIN_FILTER, filter);
    glTexParameteri(target, GL_TEXTURE_MAG_FILTER, filter);
    glTexParameteri(target, GL_TEXTURE_WRAP_S, GL_CLAMP_TO_EDGE);
    glTexParameteri(target, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE);
    glTexParameteri(target, GL_TEXTURE_WRAP_R, GL_CLAMP_TO_EDGE);
    glTexParameteri(target, GL_TEXTURE_BASE_LEVEL, 0);
    glTexParameteri(target, GL_TEXTURE_MAX_LEVEL, 0);
    glBindTexture(target, 0);
    const std::string name = "LUT '" + lut.samplerName + "' (first for " + label + ")";
    gl::setLabel(GL_TEXTURE, c.texture.id(), name, maxLabelLength_);
    GOUACHE_TRY(check(what + " (" + std::to_string(lut.width) + "x" + std::to_string(lut.height) + "x" +
                      std::to_string(lut.depth) + ", " + std::to_string(lut.channels) + " channels)"));
    ++lutUploads_;
    lutBytes_ += c.bytes;
    auto [pos, inserted] = luts_.emplace(key, std::move(c));
    return &pos->second;
}

void GlBackend::trimLutCache() {
    // Entries used by the pass that just ran (lastUse == lutClock_) stay, whatever the budget.
    while (lutBytes_ > kLutCacheBudget) {
        auto victim = luts_.end();
        for (auto it = luts_.begin(); it != luts_.end(); ++it)
            if (it->second.lastUse != lutClock_ &&
                (victim == luts_.end() || it->second.lastUse < victim->second.lastUse))
                victim = it;
        if (victim == luts_.end()) break;
        lutBytes_ -= victim->second.bytes;
        luts_.erase(victim);
    }
}

// Whether a pass samples the texture it renders into (an in-place pass).
static bool samplesItsTarget(const PassDesc& pass) {
    bool samplesTarget = false;
    for (const auto& s : pass.samplers) samplesTarget |= s.texture.id == pass.target.id;
    return samplesTarget;
}

// What a pass description must satisfy before any GL call; the errors name the pass.
Status GlBackend::checkPass(const PassDesc& pass) const {
    const std::string& label = pass.label;
    if (!pass.target.valid()) return Error(ErrorKind::Internal, "pass '" + label + "': no target texture");
    const bool samplesTarget = samplesItsTarget(pass);
    if (samplesTarget && !pass.readsTargetAtOwnPixel)
        return Error(ErrorKind::Internal, "pass '" + label + "': samples its own target (feedback loop)");
    if (samplesTarget && (pass.quads || pass.blend.enabled || pass.clear))
        return Error(ErrorKind::Internal,
                     "pass '" + label + "': an in-place pass draws one full-frame triangle, unblended, uncleared");
    const QuadInstances* quads = pass.quads ? &*pass.quads : nullptr;
    if (quads) {
        if (quads->count < 0)
            return Error(ErrorKind::Internal,
                         "pass '" + label + "': negative quad count " + std::to_string(quads->count));
        if (quads->floatsPerInstance < 1 || quads->floatsPerInstance > 16)
            return Error(ErrorKind::Internal, "pass '" + label + "': floatsPerInstance must be 1..16, not " +
                                                  std::to_string(quads->floatsPerInstance));
        const std::size_t need = std::size_t(quads->count) * std::size_t(quads->floatsPerInstance);
        if (quads->data.size() < need)
            return Error(ErrorKind::Internal, "pass '" + label + "': " + std::to_string(quads->count) + " quads of " +
                                                  std::to_string(quads->floatsPerInstance) + " floats need " +
                                                  std::to_string(need) + " floats, data has " +
                                                  std::to_string(quads->data.size()));
    }
    // Before compiling: a shader with too many samplers fails to link with a vaguer message.
    const std::size_t units = pass.samplers.size() + pass.luts.size();
    if (units > std::size_t(maxTextureUnits_))
        return Error(ErrorKind::Execution, "pass '" + label + "': needs " + std::to_string(units) +
                                               " texture units, the GPU has " + std::to_string(maxTextureUnits_));
    return {};
}

// The instanced quads of a pass: per-instance floats streamed into attributes 0..3.
void GlBackend::drawInstancedQuads(const QuadInstances& quads) {
    const int stride = quads.floatsPerInstance;
    const std::size_t bytes = std::size_t(quads.count) * std::size_t(stride) * sizeof(float);
    glBindVertexArray(quadVao_.id());
    glBindBuffer(GL_ARRAY_BUFFER, instanceBuffer_.id());
    // Orphan and refill: a fresh store each pass, so an earlier draw never waits on this one.
    if (bytes > instanceBufferBytes_) instanceBufferBytes_ = bytes;
    glBufferData(GL_ARRAY_BUFFER, GLsizeiptr(instanceBufferBytes_), nullptr, GL_STREAM_DRAW);
    glBufferSubData(GL_ARRAY_BUFFER, 0, GLsizeiptr(bytes), quads.data.data());
    for (int k = 0; k < 4; ++k) {
        const int components = std::min(4, stride - 4 * k);
        if (components <= 0) {
            glDisableVertexAttribArray(GLuint(k));
            glVertexAttrib4f(GLuint(k), 0.f, 0.f, 0.f, 1.f);
            continue;
        }
        glEnableVertexAttribArray(GLuint(k));
        glVertexAttribPointer(GLuint(k), components, GL_FLOAT, GL_FALSE, GLsizei(stride * sizeof(float)),
                              reinterpret_cast<const void*>(std::size_t(4 * k) * sizeof(float)));
        glVertexAttribDivisor(GLuint(k), 1);
    }
    glDrawArraysInstanced(GL_TRIANGLES, 0, 6, quads.count);
    glBindBuffer(GL_ARRAY_BUFFER, 0);
}

Status GlBackend::runPass(const PassDesc& pass) {
    DebugGroup group(pass.label, maxLabelLength_);
    const std::string& label = pass.label;
    GOUACHE_TRY(checkPass(pass));
    const bool samplesTarget = samplesItsTarget(pass);
    const QuadInstances* quads = pass.quads ? &*pass.quads : nullptr;
    // Region-sized target or inputs: the bodies are rewritten to the values' coordinates.
    RegionPlacement placement;
    placement.target = pass.target.partial();
    for (const auto& s : pass.samplers) {
        placement.bound.insert(s.name);
        if (!s.texture.partial()) continue;
        if (s.wrap == Wrap::Repeat || s.wrap == Wrap::Mirror)
            return Error(ErrorKind::Internal,
                         "pass '" + label + "': sampler '" + s.name + "' repeats or mirrors a region-sized texture");
        placement.partial.insert(s.name);
    }
    for (const auto& l : pass.luts) placement.bound.insert(l.samplerName);
    std::string fragment, vertex;
    if (placement.any()) {
        auto f = placeRegions(pass.fragmentSource, placement, label);
        if (!f.ok()) return f.error();
        fragment = std::move(*f);
        if (quads && !quads->vertexSource.empty()) {
            RegionPlacement vp = placement;
            vp.target = false;  // no gl_FragCoord in a vertex stage
            auto v = placeRegions(quads->vertexSource, vp, label);
            if (!v.ok()) return v.error();
            vertex = std::move(*v);
        }
    }
    const std::string& fragmentSource = placement.any() ? fragment : pass.fragmentSource;
    const std::string& quadVertex = !vertex.empty() ? vertex : quads ? quads->vertexSource : vertex;
    auto prog = quads ? programs_.getQuads(quadVertex, fragmentSource, label, placement.target)
                      : programs_.get(fragmentSource, label, placement.target);
    if (!prog.ok()) {
        (void)check("");  // the compiler's debug messages are already in the error
        return prog.error();
    }
    CachedProgram& p = **prog;

    ++lutClock_;
    std::vector<const CachedLut*> luts;
    for (const auto& l : pass.luts) {
        auto t = lutTexture(l, label);
        if (!t.ok()) return t.error();
        luts.push_back(*t);
    }

    glBindFramebuffer(GL_FRAMEBUFFER, fbo_.id());
    glFramebufferTexture2D(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_TEXTURE_2D, pass.target.id, 0);
    GLenum fbStatus = glCheckFramebufferStatus(GL_FRAMEBUFFER);
    if (fbStatus != GL_FRAMEBUFFER_COMPLETE) {
        char buf[64];
        std::snprintf(buf, sizeof buf, "framebuffer incomplete (0x%04x)", unsigned(fbStatus));
        glBindFramebuffer(GL_FRAMEBUFFER, 0);
        return Error(ErrorKind::Execution, "pass '" + label + "': " + buf);
    }
    const Rect stored = pass.target.storage();
    glViewport(0, 0, stored.w, stored.h);
    glUseProgram(p.program.id());
    glUniform2f(p.location("u_outSize"), float(pass.target.size.width), float(pass.target.size.height));
    if (placement.target) {
        glUniform2f(p.location("gx_origin"), float(stored.x), float(stored.y));
        glUniform2f(p.location("gx_stored"), float(stored.w), float(stored.h));
    }
    for (std::size_t i = 0; i < pass.samplers.size(); ++i) {
        const auto& s = pass.samplers[i];
        glActiveTexture(GL_TEXTURE0 + GLenum(i));
        glBindTexture(GL_TEXTURE_2D, s.texture.id);
        glBindSampler(GLuint(i), sampler(s.filter, s.wrap));
        glUniform1i(p.location(s.name), GLint(i));
        if (s.texture.partial()) {
            const Rect r = s.texture.stored;
            glUniform2i(p.location(regionOriginUniform(s.name)), r.x, r.y);
            glUniform2i(p.location(regionWholeUniform(s.name)), s.texture.size.width, s.texture.size.height);
            glUniform2i(p.location(regionStoredUniform(s.name)), r.w, r.h);
        }
    }
    for (std::size_t j = 0; j < luts.size(); ++j) {
        const GLuint unit = GLuint(pass.samplers.size() + j);
        glActiveTexture(GL_TEXTURE0 + unit);
        glBindTexture(luts[j]->target, luts[j]->texture.id());
        glBindSampler(unit, 0);
        glUniform1i(p.location(pass.luts[j].samplerName), GLint(unit));
    }
    bindUniforms(p, pass.uniforms);
    gl::Query query{gl::NoCreate};
    if (timing_) {
        query = gl::Query();
        glBeginQuery(GL_TIME_ELAPSED, query.id());
    }
    // Image rows run top-down and so do the framebuffer's (row 0 = window y 0): no flip.
    if (pass.scissor) {
        // In the value's pixels; the framebuffer holds the stored rect.
        const Rect r = pass.scissor->translate(-stored.x, -stored.y).intersect(Rect{0, 0, stored.w, stored.h});
        glEnable(GL_SCISSOR_TEST);
        glScissor(r.x, r.y, std::max(r.w, 0), std::max(r.h, 0));
    }
    if (pass.clear) {
        glClearColor((*pass.clear)[0], (*pass.clear)[1], (*pass.clear)[2], (*pass.clear)[3]);
        glClear(GL_COLOR_BUFFER_BIT);
    }
    if (pass.blend.enabled) {
        glEnable(GL_BLEND);
        glBlendFuncSeparate(glFactor(pass.blend.srcColor), glFactor(pass.blend.dstColor), glFactor(pass.blend.srcAlpha),
                            glFactor(pass.blend.dstAlpha));
        glBlendEquationSeparate(glBlendOp(pass.blend.opColor), glBlendOp(pass.blend.opAlpha));
    }
    // Earlier writes to the target must land before this pass reads it (ARB_texture_barrier).
    if (samplesTarget) glTextureBarrier();
    if (!quads) {
        glBindVertexArray(vao_.id());
        glDrawArrays(GL_TRIANGLES, 0, 3);
    } else if (quads->count > 0) {
        drawInstancedQuads(*quads);
    }
    if (pass.blend.enabled) glDisable(GL_BLEND);
    if (pass.scissor) glDisable(GL_SCISSOR_TEST);
    if (timing_) {
        glEndQuery(GL_TIME_ELAPSED);
        pendingTimings_.emplace_back(label, std::move(query));
    }
    // Unbind, so the next pass may render into a texture this one sampled.
    for (std::size_t i = 0; i < pass.samplers.size(); ++i) {
        glActiveTexture(GL_TEXTURE0 + GLenum(i));
        glBindTexture(GL_TEXTURE_2D, 0);
        glBindSampler(GLuint(i), 0);
    }
    for (std::size_t j = 0; j < luts.size(); ++j) {
        glActiveTexture(GL_TEXTURE0 + GLenum(pass.samplers.size() + j));
        glBindTexture(luts[j]->target, 0);
    }
    glActiveTexture(GL_TEXTURE0);
    glFramebufferTexture2D(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_TEXTURE_2D, 0, 0);
    glBindFramebuffer(GL_FRAMEBUFFER, 0);
    trimLutCache();
    GOUACHE_TRY(check("pass '" + label + "'"));
    ++passes_;
    return {};
}

// Compute dispatches: images on image units 0.., samplers on texture units 0.., uniforms as in
// runPass, timed like passes (their timings carry the label), counted apart from passes.
Status GlBackend::runCompute(const ComputeDesc& c) {
    DebugGroup group(c.label, maxLabelLength_);
    const std::string& label = c.label;
    const std::string what = "compute '" + label + "'";
    for (int i = 0; i < 3; ++i)
        if (c.groups[i] < 1 || c.groups[i] > maxComputeGroups_[i])
            return Error(ErrorKind::Internal, what + ": work-group count " + std::to_string(c.groups[i]) + " on axis " +
                                                  std::to_string(i) + " is outside 1.." +
                                                  std::to_string(maxComputeGroups_[i]));
    // Compute bodies address texels themselves: a region-sized texture would be misplaced.
    for (const auto& im : c.images)
        if (im.texture.partial()) return Error(ErrorKind::Internal, what + ": image '" + im.name + "' is region-sized");
    for (const auto& s : c.samplers)
        if (s.texture.partial()) return Error(ErrorKind::Internal, what + ": sampler '" + s.name + "' is region-sized");
    for (const auto& im : c.images) {
        if (!im.texture.valid()) return Error(ErrorKind::Internal, what + ": image '" + im.name + "' has no texture");
        if (im.access != ImageBinding::Access::Read)
            for (const auto& s : c.samplers)
                if (s.texture.id == im.texture.id)
                    return Error(ErrorKind::Internal,
                                 what + ": samples texture of image '" + im.name + "' that it writes");
    }
    if (c.samplers.size() > std::size_t(maxTextureUnits_))
        return Error(ErrorKind::Execution, what + ": needs " + std::to_string(c.samplers.size()) +
                                               " texture units, the GPU has " + std::to_string(maxTextureUnits_));
    auto prog = programs_.getCompute(c.computeSource, label);
    if (!prog.ok()) {
        (void)check("");
        return prog.error();
    }
    CachedProgram& p = **prog;
    glUseProgram(p.program.id());
    for (std::size_t i = 0; i < c.samplers.size(); ++i) {
        const auto& s = c.samplers[i];
        glActiveTexture(GL_TEXTURE0 + GLenum(i));
        glBindTexture(GL_TEXTURE_2D, s.texture.id);
        glBindSampler(GLuint(i), sampler(s.filter, s.wrap));
        glUniform1i(p.location(s.name), GLint(i));
    }
    for (std::size_t i = 0; i < c.images.size(); ++i) {
        const auto& im = c.images[i];
        const GLenum access = im.access == ImageBinding::Access::Read    ? GL_READ_ONLY
                              : im.access == ImageBinding::Access::Write ? GL_WRITE_ONLY
                                                                         : GL_READ_WRITE;
        glBindImageTexture(GLuint(i), im.texture.id, 0, GL_FALSE, 0, access, internalFormat(im.texture.format));
        glUniform1i(p.location(im.name), GLint(i));
    }
    bindUniforms(p, c.uniforms);
    gl::Query query{gl::NoCreate}, end{gl::NoCreate};
    if (timing_) {
        query = gl::Query();
        glQueryCounter(query.id(), GL_TIMESTAMP);
    }
    glDispatchCompute(GLuint(c.groups[0]), GLuint(c.groups[1]), GLuint(c.groups[2]));
    // Image stores are incoherent: make them visible to later fetches, image loads, uploads and
    // readbacks (glGetTexImage) before anything else touches these textures.
    glMemoryBarrier(GL_TEXTURE_FETCH_BARRIER_BIT | GL_SHADER_IMAGE_ACCESS_BARRIER_BIT | GL_TEXTURE_UPDATE_BARRIER_BIT |
                    GL_FRAMEBUFFER_BARRIER_BIT | GL_PIXEL_BUFFER_BARRIER_BIT);
    if (timing_) {
        end = gl::Query();
        glQueryCounter(end.id(), GL_TIMESTAMP);
        pendingTimings_.emplace_back(label, std::move(query), std::move(end));
    }
    for (std::size_t i = 0; i < c.samplers.size(); ++i) {
        glActiveTexture(GL_TEXTURE0 + GLenum(i));
        glBindTexture(GL_TEXTURE_2D, 0);
        glBindSampler(GLuint(i), 0);
    }
    for (std::size_t i = 0; i < c.images.size(); ++i)
        glBindImageTexture(GLuint(i), 0, 0, GL_FALSE, 0, GL_READ_ONLY, GL_RGBA32F);
    glActiveTexture(GL_TEXTURE0);
    GOUACHE_TRY(check(what));
    ++computeDispatches_;
    return {};
}

std::vector<PassTiming> GlBackend::takeTimings() {
    std::vector<PassTiming> out;
    for (auto& t : pendingTimings_) {
        GLuint64 ns = 0;
        glGetQueryObjectui64v(t.query.id(), GL_QUERY_RESULT, &ns);
        if (t.end) {  // timestamps: end − start
            GLuint64 e = 0;
            glGetQueryObjectui64v(t.end.id(), GL_QUERY_RESULT, &e);
            ns = e > ns ? e - ns : 0;
        }
        out.push_back({t.label, double(ns) / 1e6});
    }
    pendingTimings_.clear();
    return out;
}

BackendStats GlBackend::stats() const {
    BackendStats s;
    s.passes = passes_;
    s.computeDispatches = computeDispatches_;
    s.uploads = uploads_;
    s.downloads = downloads_;
    s.uploadBytes = uploadBytes_;
    s.downloadBytes = downloadBytes_;
    s.texturesCreated = pool_->created();
    s.liveTextures = pool_->live();
    s.peakLiveTextures = pool_->peakLive();
    s.liveBytes = pool_->liveBytes();
    s.peakLiveBytes = pool_->peakLiveBytes();
    s.pooledBytes = pool_->freeBytes();
    return s;
}

}  // namespace gouache::gpu
