#include "gpu/EglContext.h"

#include <epoxy/egl.h>
#include <epoxy/gl.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <vector>

// LeakSanitizer builds (GOUACHE_SANITIZE=address): see pinDriverModules.
#if defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(leak_sanitizer)
#define GOUACHE_PIN_DRIVER_MODULES 1
#endif
#endif
#if !defined(GOUACHE_PIN_DRIVER_MODULES) && defined(__SANITIZE_ADDRESS__)
#define GOUACHE_PIN_DRIVER_MODULES 1
#endif
#ifdef GOUACHE_PIN_DRIVER_MODULES
#include <dlfcn.h>
#include <link.h>
#endif

namespace gouache::gpu {

namespace {

bool hasExtension(const char* list, const char* name) {
    if (!list) return false;
    std::size_t n = std::strlen(name);
    for (const char* p = list; (p = std::strstr(p, name)); p += n)
        if ((p == list || p[-1] == ' ') && (p[n] == ' ' || p[n] == '\0')) return true;
    return false;
}

// In instrumented builds only: the GL driver (Mesa's llvmpipe and its LLVM, or a vendor's) keeps
// some allocations until exit and unloads itself before LeakSanitizer looks, so the report could
// not name the module they came from and no suppression could match them. Once a context is
// current, every loaded shared object is pinned (RTLD_NODELETE): what the driver keeps stays
// mapped and reachable from its globals, so it is not reported, while a leak of ours still is
// (GOUACHE_LEAK_CHECK=1 bash scripts/sanitize.sh: the suite leak-checked, no suppressions). A
// release build does nothing here.
void pinDriverModules() {
#ifdef GOUACHE_PIN_DRIVER_MODULES
    dl_iterate_phdr(
        [](dl_phdr_info* info, size_t, void*) {
            // RTLD_NOLOAD: only what is loaded already. The handle is the pin: never closed.
            if (info->dlpi_name && info->dlpi_name[0]) dlopen(info->dlpi_name, RTLD_NOW | RTLD_NOLOAD | RTLD_NODELETE);
            return 0;
        },
        nullptr);
#endif
}

std::string eglErrorName(EGLint e) {
    switch (e) {
        case EGL_SUCCESS: return "EGL_SUCCESS";
        case EGL_NOT_INITIALIZED: return "EGL_NOT_INITIALIZED";
        case EGL_BAD_ACCESS: return "EGL_BAD_ACCESS";
        case EGL_BAD_ALLOC: return "EGL_BAD_ALLOC";
        case EGL_BAD_ATTRIBUTE: return "EGL_BAD_ATTRIBUTE";
        case EGL_BAD_CONFIG: return "EGL_BAD_CONFIG";
        case EGL_BAD_CONTEXT: return "EGL_BAD_CONTEXT";
        case EGL_BAD_DISPLAY: return "EGL_BAD_DISPLAY";
        case EGL_BAD_MATCH: return "EGL_BAD_MATCH";
        case EGL_BAD_PARAMETER: return "EGL_BAD_PARAMETER";
        default: {
            char buf[32];
            std::snprintf(buf, sizeof buf, "EGL error 0x%04x", unsigned(e));
            return buf;
        }
    }
}

struct DeviceEntry {
    EGLDeviceEXT device;
    std::string extensions;
    std::string drmFile;
    bool software;
};

std::vector<DeviceEntry> enumerateDevices(const char* clientExt) {
    std::vector<DeviceEntry> out;
    if (!hasExtension(clientExt, "EGL_EXT_device_enumeration") && !hasExtension(clientExt, "EGL_EXT_device_base"))
        return out;
    EGLint n = 0;
    if (!eglQueryDevicesEXT(0, nullptr, &n) || n <= 0) return out;
    std::vector<EGLDeviceEXT> devs(n);
    if (!eglQueryDevicesEXT(n, devs.data(), &n)) return out;
    for (EGLint i = 0; i < n; ++i) {
        DeviceEntry d{devs[i], "", "", false};
        if (const char* e = eglQueryDeviceStringEXT(devs[i], EGL_EXTENSIONS)) d.extensions = e;
        if (hasExtension(d.extensions.c_str(), "EGL_EXT_device_drm"))
            if (const char* f = eglQueryDeviceStringEXT(devs[i], EGL_DRM_DEVICE_FILE_EXT)) d.drmFile = f;
        d.software = hasExtension(d.extensions.c_str(), "EGL_MESA_device_software");
        out.push_back(std::move(d));
    }
    return out;
}

}  // namespace

Result<EglOptions> parseGpuOption(const std::string& text) {
    EglOptions o;
    if (text == "auto" || text.empty()) return o;
    if (text == "surfaceless") {
        o.platform = EglOptions::Platform::Surfaceless;
        return o;
    }
    if (text == "device") {
        o.platform = EglOptions::Platform::Device;
        return o;
    }
    if (text.rfind("device:", 0) == 0) {
        o.platform = EglOptions::Platform::Device;
        char* end = nullptr;
        errno = 0;
        long n = std::strtol(text.c_str() + 7, &end, 10);
        if (end && *end == '\0' && end != text.c_str() + 7) {
            // An index past any machine's devices (or one that overflows) is a typo, not device 0.
            if (errno == ERANGE || n < 0 || n > 65535)
                return Error(ErrorKind::Usage, "--gpu device:N: N must be 0..65535, found '" + text.substr(7) + "'");
            o.device = int(n);
            return o;
        }
    }
    return Error(ErrorKind::Usage, "--gpu must be auto, surfaceless, device or device:N, found '" + text + "'");
}

EglContext::~EglContext() {
    if (display_) {
        auto dpy = static_cast<EGLDisplay>(display_);
        eglMakeCurrent(dpy, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
        if (context_) eglDestroyContext(dpy, static_cast<EGLContext>(context_));
        eglTerminate(dpy);
    }
}

bool EglContext::makeCurrent() {
    return eglMakeCurrent(static_cast<EGLDisplay>(display_), EGL_NO_SURFACE, EGL_NO_SURFACE,
                          static_cast<EGLContext>(context_)) == EGL_TRUE;
}

std::string EglContext::describe() const {
    std::string where = platform_ == "device" ? "EGL device platform, device " + std::to_string(deviceIndex_)
                                              : std::string("EGL surfaceless platform");
    return where + " | " + glRenderer_ + " | OpenGL " + glVersion_;
}

// Opens a display on one platform and makes a core context current on it.
Result<std::unique_ptr<EglContext>> EglContext::openOn(unsigned platform, void* nativeDisplay,
                                                       const EglOptions& options, const std::string& label) {
    EGLDisplay dpy = eglGetPlatformDisplayEXT(platform, nativeDisplay, nullptr);
    if (dpy == EGL_NO_DISPLAY)
        return Error(ErrorKind::Gpu, "eglGetPlatformDisplayEXT(" + label + "): " + eglErrorName(eglGetError()));
    EGLint major = 0, minor = 0;
    if (!eglInitialize(dpy, &major, &minor))
        return Error(ErrorKind::Gpu, "eglInitialize(" + label + "): " + eglErrorName(eglGetError()));
    auto fail = [&](const std::string& what) {
        std::string msg = what + "(" + label + "): " + eglErrorName(eglGetError());
        eglTerminate(dpy);
        return Error(ErrorKind::Gpu, msg);
    };
    if (!eglBindAPI(EGL_OPENGL_API)) return fail("eglBindAPI(EGL_OPENGL_API)");
    const char* dispExt = eglQueryString(dpy, EGL_EXTENSIONS);

    EGLConfig config = nullptr;
    if (!hasExtension(dispExt, "EGL_KHR_no_config_context")) {
        const EGLint want[] = {EGL_SURFACE_TYPE, EGL_PBUFFER_BIT, EGL_RENDERABLE_TYPE, EGL_OPENGL_BIT, EGL_NONE};
        EGLint count = 0;
        if (!eglChooseConfig(dpy, want, &config, 1, &count) || count < 1) return fail("eglChooseConfig");
    }
    EGLContext ctx = EGL_NO_CONTEXT;
    int gotMajor = 0, gotMinor = 0;
    for (auto [ma, mi] : {std::pair{4, 6}, std::pair{4, 5}, std::pair{4, 3}}) {
        const EGLint attrs[] = {EGL_CONTEXT_MAJOR_VERSION,
                                ma,
                                EGL_CONTEXT_MINOR_VERSION,
                                mi,
                                EGL_CONTEXT_OPENGL_PROFILE_MASK,
                                EGL_CONTEXT_OPENGL_CORE_PROFILE_BIT,
                                EGL_CONTEXT_OPENGL_DEBUG,
                                options.debug ? EGL_TRUE : EGL_FALSE,
                                EGL_NONE};
        ctx = eglCreateContext(dpy, config ? config : EGL_NO_CONFIG_KHR, EGL_NO_CONTEXT, attrs);
        if (ctx != EGL_NO_CONTEXT) {
            gotMajor = ma;
            gotMinor = mi;
            break;
        }
    }
    if (ctx == EGL_NO_CONTEXT) return fail("eglCreateContext(OpenGL 4.3+ core)");
    if (!eglMakeCurrent(dpy, EGL_NO_SURFACE, EGL_NO_SURFACE, ctx)) {
        eglDestroyContext(dpy, ctx);
        return fail("eglMakeCurrent(surfaceless)");
    }
    pinDriverModules();
    std::unique_ptr<EglContext> c(new EglContext());
    c->display_ = dpy;
    c->context_ = ctx;
    c->eglVersion_ = std::to_string(major) + "." + std::to_string(minor);
    if (const char* v = eglQueryString(dpy, EGL_VENDOR)) c->eglVendor_ = v;
    auto str = [](GLenum e) {
        const GLubyte* s = glGetString(e);
        return s ? std::string(reinterpret_cast<const char*>(s)) : std::string("?");
    };
    c->glRenderer_ = str(GL_RENDERER);
    c->glVersion_ = str(GL_VERSION);
    c->glVendor_ = str(GL_VENDOR);
    glGetIntegerv(GL_MAJOR_VERSION, &c->glMajor_);
    glGetIntegerv(GL_MINOR_VERSION, &c->glMinor_);
    (void)gotMajor;
    (void)gotMinor;
    if (c->glMajor_ < 4 || (c->glMajor_ == 4 && c->glMinor_ < 3))
        return Error(ErrorKind::Gpu, "EglContext::create(" + label + "): OpenGL " + c->glVersion_ +
                                         " is older than the 4.3 Gouache needs");
    return c;
}

Result<std::unique_ptr<EglContext>> EglContext::create(const EglOptions& requested) {
    EglOptions options = requested;
    if (options.platform == EglOptions::Platform::Auto) {
        if (const char* env = std::getenv("GOUACHE_GPU"); env && *env) {
            auto parsed = parseGpuOption(env);
            if (!parsed.ok()) return Error(ErrorKind::Usage, "$GOUACHE_GPU: " + parsed.error().message);
            options = *parsed;
            options.debug = requested.debug;
        }
    }
    const char* clientExt = eglQueryString(EGL_NO_DISPLAY, EGL_EXTENSIONS);
    if (!clientExt) return Error(ErrorKind::Gpu, "EglContext::create: EGL client extensions unavailable (no EGL 1.5?)");
    const bool haveSurfaceless = hasExtension(clientExt, "EGL_MESA_platform_surfaceless");
    const bool haveDevicePlatform = hasExtension(clientExt, "EGL_EXT_platform_device");
    auto devices = enumerateDevices(clientExt);

    auto onDevice = [&](int index) -> Result<std::unique_ptr<EglContext>> {
        if (!haveDevicePlatform)
            return Error(ErrorKind::Gpu, "EglContext::create: EGL_EXT_platform_device is not supported");
        if (index < 0 || index >= int(devices.size()))
            return Error(ErrorKind::Gpu, "EglContext::create: EGL device " + std::to_string(index) + " requested, " +
                                             std::to_string(devices.size()) + " enumerated");
        auto r = EglContext::openOn(EGL_PLATFORM_DEVICE_EXT, devices[index].device, options,
                                    "device " + std::to_string(index));
        if (r.ok()) {
            (*r)->platform_ = "device";
            (*r)->deviceIndex_ = index;
            const auto& d = devices[index];
            (*r)->deviceInfo_ =
                (d.drmFile.empty() ? "" : d.drmFile + " ") + (d.software ? "(software) " : "") + d.extensions;
        }
        return r;
    };
    auto onSurfaceless = [&]() -> Result<std::unique_ptr<EglContext>> {
        if (!haveSurfaceless)
            return Error(ErrorKind::Gpu, "EglContext::create: EGL_MESA_platform_surfaceless is not supported");
        auto r = EglContext::openOn(EGL_PLATFORM_SURFACELESS_MESA, EGL_DEFAULT_DISPLAY, options, "surfaceless");
        if (r.ok()) (*r)->platform_ = "surfaceless";
        return r;
    };

    switch (options.platform) {
        case EglOptions::Platform::Surfaceless: return onSurfaceless();
        case EglOptions::Platform::Device: {
            int index = options.device;
            if (index < 0) {
                for (std::size_t i = 0; i < devices.size(); ++i)
                    if (!devices[i].software) {
                        index = int(i);
                        break;
                    }
                if (index < 0) index = 0;
            }
            return onDevice(index);
        }
        case EglOptions::Platform::Auto: break;
    }
    // Auto: a hardware device first; otherwise (or if it fails) Mesa's surfaceless platform.
    std::string note;
    for (std::size_t i = 0; i < devices.size(); ++i) {
        if (devices[i].software) continue;
        auto r = onDevice(int(i));
        if (r.ok()) {
            (*r)->selectionNote_ = "auto: hardware EGL device " + std::to_string(i);
            return r;
        }
        note += "device " + std::to_string(i) + " failed (" + r.error().message + "); ";
    }
    auto r = onSurfaceless();
    if (r.ok()) {
        (*r)->selectionNote_ = note + (devices.empty() ? "auto: no EGL devices enumerated; surfaceless"
                                                       : "auto: no hardware EGL device; surfaceless");
        return r;
    }
    // Last resort: a software device on the device platform.
    for (std::size_t i = 0; i < devices.size(); ++i) {
        auto d = onDevice(int(i));
        if (d.ok()) {
            (*d)->selectionNote_ = note + "auto: surfaceless failed; software EGL device " + std::to_string(i);
            return d;
        }
    }
    return Error(ErrorKind::Gpu, note + r.error().message);
}

}  // namespace gouache::gpu
