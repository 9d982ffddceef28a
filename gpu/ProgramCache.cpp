#include "gpu/ProgramCache.h"

#include <string>
#include <vector>

namespace gouache::gpu {

GLint CachedProgram::location(const std::string& name) {
    auto it = locations.find(name);
    if (it != locations.end()) return it->second;
    GLint loc = glGetUniformLocation(program.id(), name.c_str());
    locations.emplace(name, loc);
    return loc;
}

const char* ProgramCache::vertexSource() {
    return R"(#version 430 core
out vec2 v_uv;
void main() {
    // One triangle covering the viewport: (0,0), (2,0), (0,2) in uv.
    vec2 p = vec2(float((gl_VertexID << 1) & 2), float(gl_VertexID & 2));
    v_uv = p;
    gl_Position = vec4(p * 2.0 - 1.0, 0.0, 1.0);
}
)";
}

// The same triangle over a region-sized target (TextureRef::stored): the viewport is the stored
// rect, v_uv still the value's whole uv.
const char* ProgramCache::regionVertexSource() {
    return R"(#version 430 core
uniform vec2 u_outSize;
uniform vec2 gx_origin;
uniform vec2 gx_stored;
out vec2 v_uv;
void main() {
    vec2 p = vec2(float((gl_VertexID << 1) & 2), float(gl_VertexID & 2));
    v_uv = (gx_origin + p * gx_stored) / u_outSize;
    gl_Position = vec4(p * 2.0 - 1.0, 0.0, 1.0);
}
)";
}

const char* ProgramCache::fragmentHeader() {
    return R"(#version 430 core
layout(location = 0) out vec4 o_color;
uniform vec2 u_outSize;
in vec2 v_uv;
#line 1
)";
}

const char* ProgramCache::quadVertexHeader(bool regionTarget) {
    // One text for both: only the uniforms and pixelToClip differ.
    auto header = [](const char* uniforms, const char* pixelToClip) {
        return std::string("#version 430 core\nuniform vec2 u_outSize;\n") + uniforms +
               R"(layout(location = 0) in vec4 a_inst0;
layout(location = 1) in vec4 a_inst1;
layout(location = 2) in vec4 a_inst2;
layout(location = 3) in vec4 a_inst3;
// Two triangles, (0,0) (1,0) (0,1) and (0,1) (1,0) (1,1), for gl_VertexID 0..5.
vec2 quadCorner() {
    const vec2 c[6] = vec2[6](vec2(0.0, 0.0), vec2(1.0, 0.0), vec2(0.0, 1.0),
                              vec2(0.0, 1.0), vec2(1.0, 0.0), vec2(1.0, 1.0));
    return c[gl_VertexID];
}
)" + pixelToClip +
               "#line 1\n";
    };
    // Pixel row 0 is the top row, which is GL's window y = 0: no flip.
    static const std::string whole =
        header("", "vec4 pixelToClip(vec2 p) { return vec4(p / u_outSize * 2.0 - 1.0, 0.0, 1.0); }\n");
    // A region-sized target: the value's pixel coordinates into the clip space of the stored rect.
    static const std::string region =
        header("uniform vec2 gx_origin;\nuniform vec2 gx_stored;\n",
               "vec4 pixelToClip(vec2 p) { return vec4((p - gx_origin) / gx_stored * 2.0 - 1.0, 0.0, 1.0); }\n");
    return regionTarget ? region.c_str() : whole.c_str();
}

const char* ProgramCache::standardQuadVertexBody() {
    return R"(out vec2 v_uv;
out vec2 v_quad;
flat out vec4 v_inst1;
flat out vec4 v_inst2;
flat out vec4 v_inst3;
flat out int v_instance;
void main() {
    vec2 c = quadCorner();
    vec2 p = mix(a_inst0.xy, a_inst0.zw, c);
    v_uv = p / u_outSize;
    v_quad = c;
    v_inst1 = a_inst1;
    v_inst2 = a_inst2;
    v_inst3 = a_inst3;
    v_instance = gl_InstanceID;
    gl_Position = pixelToClip(p);
}
)";
}

const char* ProgramCache::computeHeader() {
    return R"(#version 430 core
#line 1
)";
}

static std::string shaderLog(GLuint shader) {
    GLint len = 0;
    glGetShaderiv(shader, GL_INFO_LOG_LENGTH, &len);
    std::vector<char> log(std::size_t(len > 1 ? len : 1), '\0');
    if (len > 1) glGetShaderInfoLog(shader, len, nullptr, log.data());
    return log.data();
}

static std::string oneLine(std::string s) {
    for (auto& c : s)
        if (c == '\n') c = ' ';
    while (!s.empty() && s.back() == ' ') s.pop_back();
    return s;
}

static Result<gl::Shader> compile(GLenum type, const std::string& source, const std::string& label) {
    gl::Shader s = gl::Shader::wrap(glCreateShader(type));
    const char* src = source.c_str();
    glShaderSource(s.id(), 1, &src, nullptr);
    glCompileShader(s.id());
    GLint ok = 0;
    glGetShaderiv(s.id(), GL_COMPILE_STATUS, &ok);
    if (!ok)
        return Error(ErrorKind::Execution, "pass '" + label + "': " +
                                               (type == GL_VERTEX_SHADER    ? "vertex"
                                                : type == GL_COMPUTE_SHADER ? "compute"
                                                                            : "fragment") +
                                               " shader failed to compile: " + oneLine(shaderLog(s.id())));
    return s;
}

Result<CachedProgram*> ProgramCache::get(const std::string& fragmentBody, const std::string& label, bool regionTarget) {
    return link(regionTarget ? regionVertexSource() : vertexSource(), std::string(fragmentHeader()) + fragmentBody,
                label);
}

Result<CachedProgram*> ProgramCache::getQuads(const std::string& vertexBody, const std::string& fragmentBody,
                                              const std::string& label, bool regionTarget) {
    return link(
        std::string(quadVertexHeader(regionTarget)) + (vertexBody.empty() ? standardQuadVertexBody() : vertexBody),
        std::string(fragmentHeader()) + fragmentBody, label);
}

Result<CachedProgram*> ProgramCache::getCompute(const std::string& computeBody, const std::string& label) {
    // Keyed apart from vertex + fragment pairs by a leading '\1' (no GLSL source starts with it).
    const std::string source = std::string(computeHeader()) + computeBody;
    const std::string key = "\1" + source;
    if (auto it = programs_.find(key); it != programs_.end()) return &it->second;
    auto cs = compile(GL_COMPUTE_SHADER, source, label);
    if (!cs.ok()) return cs.error();
    return linkProgram(key, {cs->id()}, "compute '" + label + "'");
}

Result<CachedProgram*> ProgramCache::link(const std::string& vertexSource, const std::string& fragmentSource,
                                          const std::string& label) {
    std::string key = vertexSource;
    key += '\0';
    key += fragmentSource;
    if (auto it = programs_.find(key); it != programs_.end()) return &it->second;
    auto vs = compile(GL_VERTEX_SHADER, vertexSource, label);
    if (!vs.ok()) return vs.error();
    auto fs = compile(GL_FRAGMENT_SHADER, fragmentSource, label);
    if (!fs.ok()) return fs.error();
    return linkProgram(key, {vs->id(), fs->id()}, "pass '" + label + "'");
}

Result<CachedProgram*> ProgramCache::linkProgram(const std::string& key, std::initializer_list<GLuint> shaders,
                                                 const std::string& what) {
    gl::Program p;
    for (GLuint s : shaders) glAttachShader(p.id(), s);
    glLinkProgram(p.id());
    for (GLuint s : shaders) glDetachShader(p.id(), s);
    GLint ok = 0;
    glGetProgramiv(p.id(), GL_LINK_STATUS, &ok);
    if (!ok) {
        GLint len = 0;
        glGetProgramiv(p.id(), GL_INFO_LOG_LENGTH, &len);
        std::vector<char> log(std::size_t(len > 1 ? len : 1), '\0');
        if (len > 1) glGetProgramInfoLog(p.id(), len, nullptr, log.data());
        return Error(ErrorKind::Execution, what + ": program failed to link: " + oneLine(log.data()));
    }
    ++compiles_;
    // Named in GPU captures after the pass that linked it first ("pass 'blur1/horizontal'").
    GLint maxLabel = 256;
    glGetIntegerv(GL_MAX_LABEL_LENGTH, &maxLabel);
    gl::setLabel(GL_PROGRAM, p.id(), what, maxLabel);
    CachedProgram& entry = programs_[key];
    entry.program = std::move(p);
    return &entry;
}

}  // namespace gouache::gpu
