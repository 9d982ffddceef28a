// Linked programs keyed by their full vertex + fragment sources, with uniform locations looked up once.
#pragma once

#include <initializer_list>

#include <string>
#include <unordered_map>

#include "core/Result.h"
#include "gpu/GlHandles.h"

namespace gouache::gpu {

struct CachedProgram {
    gl::Program program{gl::NoCreate};
    std::unordered_map<std::string, GLint> locations;
    GLint location(const std::string& name);
};

class ProgramCache {
public:
    // The full-frame triangle every pass draws; writes v_uv with (0,0) at the top-left pixel corner.
    static const char* vertexSource();
    static const char* regionVertexSource();  // over a region-sized target (TextureRef::stored)
    // Prepended to every fragment body (see PassDesc in gpu/Backend.h).
    static const char* fragmentHeader();

    // Prepended to every vertex body of an instanced-quad pass, and the standard quad body
    // (see QuadInstances in gpu/Backend.h).
    static const char* quadVertexHeader(bool regionTarget = false);
    static const char* standardQuadVertexBody();

    // Compiles and links on first use; the error carries the compiler log and `label`.
    // The full-frame program of a fragment body.
    // regionTarget: the target is region-sized (its vertex stage maps the stored rect, see
    // gpu/RegionShader.h; the fragment body comes rewritten).
    Result<CachedProgram*> get(const std::string& fragmentBody, const std::string& label, bool regionTarget = false);
    // The instanced-quad program of a vertex body (empty: the standard quad shader) and a fragment body.
    Result<CachedProgram*> getQuads(const std::string& vertexBody, const std::string& fragmentBody,
                                    const std::string& label, bool regionTarget = false);
    // The compute program of a compute body (header: see ComputeDesc in gpu/Backend.h), keyed by
    // its source like the others.
    static const char* computeHeader();
    Result<CachedProgram*> getCompute(const std::string& computeBody, const std::string& label);
    std::size_t size() const { return programs_.size(); }
    std::uint64_t compiles() const { return compiles_; }
    void clear() { programs_.clear(); }

private:
    // Both sources complete; the key is vertex + '\0' + fragment.
    Result<CachedProgram*> link(const std::string& vertexSource, const std::string& fragmentSource,
                                const std::string& label);
    // Links compiled shaders into the entry for `key`; `what` names it in the error ("pass 'x'").
    Result<CachedProgram*> linkProgram(const std::string& key, std::initializer_list<GLuint> shaders,
                                       const std::string& what);
    std::unordered_map<std::string, CachedProgram> programs_;
    std::uint64_t compiles_ = 0;
};

}  // namespace gouache::gpu
