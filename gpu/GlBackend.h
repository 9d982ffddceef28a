// The real backend: an EglContext, a TexturePool of GL textures, a ProgramCache, sampler objects,
// one framebuffer object that every pass renders through, GL debug output turned into errors
// naming the pass, and optional GL_TIME_ELAPSED timer queries per pass. Passes are full-frame
// triangles or instanced quads, optionally blended with the target and cleared first.
#pragma once

#include <deque>
#include <map>
#include <memory>
#include <unordered_map>

#include "gpu/Backend.h"
#include "gpu/EglContext.h"
#include "gpu/GlHandles.h"
#include "gpu/ProgramCache.h"
#include "gpu/TexturePool.h"

namespace gouache::gpu {

class GlBackend final : public Backend {
public:
    static Result<std::unique_ptr<GlBackend>> create(const EglOptions& options = {});
    ~GlBackend() override;

    std::string describe() const override { return egl_->describe(); }
    Result<TextureRef> acquireTexture(Size size, Format format) override;
    void releaseTexture(TextureRef texture) override;
    Status upload(TextureRef target, const ImageF& image) override;
    Status uploadRgba(TextureRef target, const void* rgba) override;
    Status uploadRgbaHalf(TextureRef target, const std::uint16_t* rgba) override;
    Status uploadRgba8(TextureRef target, const std::uint8_t* rgba, const ByteDecodeTable& table) override;
    bool keepsBytes() const override { return true; }
    bool placesRegions() const override { return true; }
    void trimPool(std::size_t keepBytes) override { pool_->trim(keepBytes); }
    void setPoolCapacity(std::size_t capBytes) override { pool_->setCapacity(capBytes); }
    Result<TextureRef> uploadBytes(Size size, Format format, const std::uint8_t* rgba,
                                   const ByteDecodeTable& table) override;
    Status decodeBytes(TextureRef bytes, TextureRef target) override;
    DeviceLimits limits() const override { return limits_; }
    Status copyTexture(TextureRef from, TextureRef to, const std::string& label) override;
    Result<ImageF> download(TextureRef source) override;
    Result<ImageH> downloadHalf(TextureRef source) override;
    Status downloadRows(TextureRef source, int channels, Sample sample, int bandRows,
                        const BandDestination& destination, const std::function<void(int)>& rowsDone) override;
    Status downloadRegion(TextureRef source, Rect region, int channels, float* destination,
                          std::size_t rowFloats) override;
    Result<StagingArea> acquireStaging(std::size_t bytes) override;
    void releaseStaging(const StagingArea& area) override;
    void labelTexture(TextureRef texture, const std::string& label) override;
    Status runPass(const PassDesc& pass) override;
    Status runCompute(const ComputeDesc& compute) override;
    std::vector<PassTiming> takeTimings() override;
    void setTimingEnabled(bool on) override { timing_ = on; }
    BackendStats stats() const override;
    void resetPeaks() override { pool_->resetPeaks(); }

    // The LUT texture cache (see LutTexture in gpu/Backend.h): entries held now, uploads so far.
    std::size_t lutCacheEntries() const { return luts_.size(); }
    std::uint64_t lutUploads() const { return lutUploads_; }
    // LUTs beyond this many bytes are dropped, least recently used first, after a pass.
    static constexpr std::size_t kLutCacheBudget = std::size_t(256) << 20;

    // GPU captures read like the plan (KHR_debug, core in the OpenGL 4.3 this backend needs): every
    // pass, compute dispatch and copy runs inside a debug group named by its label, programs are
    // named by the pass that first linked them, value textures by labelTexture, LUTs by their
    // sampler. For tests: the label GL holds for a texture, and the debug groups pushed while
    // capturing (the driver's own GL_DEBUG_TYPE_PUSH_GROUP messages, in order).
    std::string objectLabel(TextureRef texture) const;
    void captureDebugGroups(bool on);
    std::vector<std::string> takeDebugGroups() { return std::exchange(debugGroups_, {}); }

    const EglContext& context() const { return *egl_; }
    ProgramCache& programs() { return programs_; }
    TexturePool& pool() { return *pool_; }

private:
    GlBackend() = default;
    Result<TextureRef> createTexture(Size size, Format format);
    Status checkPass(const PassDesc& pass) const;
    void drawInstancedQuads(const QuadInstances& quads);
    GLuint sampler(Filter f, Wrap w);
    // Turns pending GL errors and debug messages into one error naming `what`.
    Status check(const std::string& what);

    struct CachedLut {
        gl::Texture texture{gl::NoCreate};
        GLenum target = 0;
        std::size_t bytes = 0;
        std::uint64_t lastUse = 0;
    };
    // The texture holding `lut`'s contents, uploaded on first use; errors name the pass.
    Result<const CachedLut*> lutTexture(const LutTexture& lut, const std::string& label);
    void trimLutCache();

    std::unique_ptr<EglContext> egl_;
    std::unique_ptr<TexturePool> pool_;
    std::unordered_map<GLuint, gl::Texture> textures_;
    struct ByteTexture {  // uploadBytes: outside the pool, with the table its TextureRef points to
        gl::Texture texture;
        ByteDecodeTable table;
    };
    std::unordered_map<GLuint, std::unique_ptr<ByteTexture>> byteTextures_;
    Result<TextureRef> uploadByteTexture(Size size, Format format, const std::uint8_t* rgba,
                                         const ByteDecodeTable& table, Rect stored = {});
    ProgramCache programs_;
    gl::Framebuffer fbo_{gl::NoCreate};
    gl::VertexArray vao_{gl::NoCreate};
    // Instanced-quad passes: their own vertex array (attributes 0..3 per instance) and the
    // buffer the per-instance floats are streamed into.
    gl::VertexArray quadVao_{gl::NoCreate};
    gl::Buffer instanceBuffer_{gl::NoCreate};
    std::size_t instanceBufferBytes_ = 0;
    std::map<std::pair<int, int>, gl::Sampler> samplers_;
    bool timing_ = false;
    // A pass's GL_TIME_ELAPSED query; compute dispatches use two GL_TIMESTAMP queries instead
    // (start in `query`, end in `end`): llvmpipe's elapsed-time queries see draws only.
    struct PendingTiming {
        PendingTiming(std::string l, gl::Query q, gl::Query e = gl::Query(gl::NoCreate))
            : label(std::move(l)), query(std::move(q)), end(std::move(e)) {}
        std::string label;
        gl::Query query;
        gl::Query end;
    };
    std::deque<PendingTiming> pendingTimings_;
    std::uint64_t passes_ = 0, uploads_ = 0, downloads_ = 0, uploadBytes_ = 0, downloadBytes_ = 0;
    std::uint64_t computeDispatches_ = 0;
    GLint maxComputeGroups_[3] = {65535, 65535, 65535};  // GL_MAX_COMPUTE_WORK_GROUP_COUNT
    std::unordered_map<std::uint64_t, CachedLut> luts_;  // key: hash of shape, filter and texels
    std::size_t lutBytes_ = 0;
    std::uint64_t lutClock_ = 0, lutUploads_ = 0;
    // Interleaved RGBA rows of `type` (GL_FLOAT, GL_HALF_FLOAT) into the whole texture.
    Status uploadPixels(TextureRef target, GLenum type, std::size_t bytesPerPixel, const void* pixels,
                        const char* label);
    // Waits for the queued passes (timed as Phase::Passes), before a readback.
    void finishQueuedPasses();
    // The whole texture as RGBA of `type` into `pixels` (bytes long), after the queued passes.
    Status readPixels(TextureRef source, GLenum type, void* pixels, std::size_t bytes, const char* label);
    // Staging areas as persistently mapped pixel-pack buffers (acquireStaging), in use or kept.
    struct MappedStaging {
        gl::Buffer buffer{gl::NoCreate};
        StagingArea area;
        bool inUse = false;
    };
    std::vector<MappedStaging> staging_;
    std::uint32_t nextMappedId_ = 1u << 31;  // apart from the base class's host areas
    bool mappedReadback_ = false;
    // The mapped staging buffer in use that holds [p, p + bytes), or null.
    const MappedStaging* mappedStagingHolding(const void* p, std::size_t bytes) const;
    DeviceLimits limits_;
    GLint maxTextureUnits_ = 16;  // GL_MAX_TEXTURE_IMAGE_UNITS of the fragment stage

    GLint maxLabelLength_ = 256;  // GL_MAX_LABEL_LENGTH
    std::vector<std::string> debugGroups_;

public:
    std::vector<std::string> debugMessages;  // filled by the GL debug callback
    bool capturingDebugGroups = false;       // read by the GL debug callback
    void captureDebugGroup(std::string label) { debugGroups_.push_back(std::move(label)); }
};

}  // namespace gouache::gpu
