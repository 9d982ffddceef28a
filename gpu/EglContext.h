// Headless EGL: Mesa's surfaceless platform (llvmpipe on CPU-only machines) or the EGL device
// platform (EGL_EXT_device_enumeration + EGL_EXT_platform_device, as on NVIDIA), with an
// OpenGL 4.5 core context (4.3 at least) current on the creating thread.
#pragma once

#include <memory>
#include <string>

#include "core/Result.h"

namespace gouache::gpu {

struct EglOptions {
    enum class Platform { Auto, Surfaceless, Device };
    Platform platform = Platform::Auto;
    int device = -1;    // with Device: which enumerated device; -1 = the first hardware one
    bool debug = true;  // a debug context, so GL errors arrive with messages
};

// "auto", "surfaceless", "device" or "device:N".
Result<EglOptions> parseGpuOption(const std::string& text);

class EglContext {
public:
    // Auto picks the first enumerated hardware device on the device platform and falls back to
    // surfaceless when there is none (or it fails); $GOUACHE_GPU overrides auto.
    static Result<std::unique_ptr<EglContext>> create(const EglOptions& options = {});
    ~EglContext();
    EglContext(const EglContext&) = delete;
    EglContext& operator=(const EglContext&) = delete;

    const std::string& platform() const { return platform_; }      // "surfaceless" or "device"
    int deviceIndex() const { return deviceIndex_; }               // -1 on surfaceless
    const std::string& deviceInfo() const { return deviceInfo_; }  // device extensions / DRM file
    const std::string& eglVersion() const { return eglVersion_; }
    const std::string& eglVendor() const { return eglVendor_; }
    const std::string& glRenderer() const { return glRenderer_; }
    const std::string& glVersion() const { return glVersion_; }
    const std::string& glVendor() const { return glVendor_; }
    int glMajor() const { return glMajor_; }
    int glMinor() const { return glMinor_; }
    // Why auto chose what it chose (or what it tried first).
    const std::string& selectionNote() const { return selectionNote_; }

    std::string describe() const;
    bool makeCurrent();

private:
    EglContext() = default;
    static Result<std::unique_ptr<EglContext>> openOn(unsigned platform, void* nativeDisplay, const EglOptions& options,
                                                      const std::string& label);
    void* display_ = nullptr;
    void* context_ = nullptr;
    std::string platform_, deviceInfo_, eglVersion_, eglVendor_, glRenderer_, glVersion_, glVendor_, selectionNote_;
    int deviceIndex_ = -1;
    int glMajor_ = 0, glMinor_ = 0;
};

}  // namespace gouache::gpu
