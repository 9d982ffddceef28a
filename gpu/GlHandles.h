// Move-only owners of OpenGL objects (after Magnum's GL wrappers): one GL name each, deleted with
// the owner, `NoCreate` for an empty handle, `release()` to hand the name elsewhere.
// Creating or destroying one needs a current context.
#pragma once

#include <epoxy/gl.h>

#include <algorithm>
#include <string>
#include <utility>

namespace gouache::gpu::gl {

// A KHR_debug label's length for GL: the label cut to GL_MAX_LABEL_LENGTH - 1 characters.
inline GLsizei labelLength(const std::string& label, GLint maxLength) {
    return GLsizei(std::min<std::size_t>(label.size(), std::size_t(std::max(maxLength, 2) - 1)));
}
// Names a GL object in GPU captures (glObjectLabel), cut to the limit.
inline void setLabel(GLenum identifier, GLuint name, const std::string& label, GLint maxLength) {
    glObjectLabel(identifier, name, labelLength(label, maxLength), label.c_str());
}

struct NoCreateT {
    explicit constexpr NoCreateT() = default;
};
inline constexpr NoCreateT NoCreate{};

template <class Traits>
class Object {
public:
    explicit Object(NoCreateT) noexcept {}
    Object() : id_(Traits::create()) {}
    static Object wrap(GLuint id) {
        Object o{NoCreate};
        o.id_ = id;
        return o;
    }
    ~Object() {
        if (id_) Traits::destroy(id_);
    }
    Object(const Object&) = delete;
    Object& operator=(const Object&) = delete;
    Object(Object&& o) noexcept : id_(std::exchange(o.id_, 0)) {}
    Object& operator=(Object&& o) noexcept {
        std::swap(id_, o.id_);
        return *this;
    }

    GLuint id() const { return id_; }
    explicit operator bool() const { return id_ != 0; }
    // Gives up ownership: the caller deletes the name.
    GLuint release() { return std::exchange(id_, 0); }

private:
    GLuint id_ = 0;
};

struct TextureTraits {
    static GLuint create() {
        GLuint n = 0;
        glGenTextures(1, &n);
        return n;
    }
    static void destroy(GLuint n) { glDeleteTextures(1, &n); }
};
struct FramebufferTraits {
    static GLuint create() {
        GLuint n = 0;
        glGenFramebuffers(1, &n);
        return n;
    }
    static void destroy(GLuint n) { glDeleteFramebuffers(1, &n); }
};
struct BufferTraits {
    static GLuint create() {
        GLuint n = 0;
        glGenBuffers(1, &n);
        return n;
    }
    static void destroy(GLuint n) { glDeleteBuffers(1, &n); }
};
struct VertexArrayTraits {
    static GLuint create() {
        GLuint n = 0;
        glGenVertexArrays(1, &n);
        return n;
    }
    static void destroy(GLuint n) { glDeleteVertexArrays(1, &n); }
};
struct SamplerTraits {
    static GLuint create() {
        GLuint n = 0;
        glGenSamplers(1, &n);
        return n;
    }
    static void destroy(GLuint n) { glDeleteSamplers(1, &n); }
};
struct QueryTraits {
    static GLuint create() {
        GLuint n = 0;
        glGenQueries(1, &n);
        return n;
    }
    static void destroy(GLuint n) { glDeleteQueries(1, &n); }
};
struct ProgramTraits {
    static GLuint create() { return glCreateProgram(); }
    static void destroy(GLuint n) { glDeleteProgram(n); }
};
struct ShaderTraits {
    static GLuint create() = delete;  // use Shader::wrap(glCreateShader(type))
    static void destroy(GLuint n) { glDeleteShader(n); }
};

using Texture = Object<TextureTraits>;
using Framebuffer = Object<FramebufferTraits>;
using Buffer = Object<BufferTraits>;
using VertexArray = Object<VertexArrayTraits>;
using Sampler = Object<SamplerTraits>;
using Query = Object<QueryTraits>;
using Program = Object<ProgramTraits>;
using Shader = Object<ShaderTraits>;

}  // namespace gouache::gpu::gl
