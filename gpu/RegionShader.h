// Region-sized textures in passes (TextureRef::stored): a pass body is written for the value's
// whole coordinates, and the backend rewrites it so that the same source computes the same pixels
// when its target or its inputs store only a region. Plain text in, plain text out: no GL here,
// so the rewrite is tested without a context (tests/RegionShaderTest.cpp).
//
// With the target region-sized, gl_FragCoord becomes the value's pixel (+ the target's origin,
// uniform gx_origin). With a sampler NAME region-sized:
//   texelFetch(NAME, P, L)    → texelFetch(NAME, (P) - gx_o_NAME, L)
//   textureSize(NAME, L)      → gx_f_NAME                       (the value's whole size)
//   texture(NAME, UV...)      → texture(NAME, ((UV) * whole - origin) / stored...)  (uv → stored uv)
//   textureLod(NAME, UV, L)   → the same for its uv
// Other lookups of a region-sized sampler, and any lookup through a name that is not a bound
// sampler (a sampler passed as a function parameter) while some sampler is region-sized, are
// refused: the rewrite cannot tell where such a texture sits, so it fails rather than guess.
// Not caught: a function parameter that shadows a bound region-sized sampler's name is rewritten
// as that sampler (no pass body does this; name helpers' parameters apart).
#pragma once

#include <set>
#include <string>

#include "core/Result.h"

namespace gouache::gpu {

struct RegionPlacement {
    bool target = false;            // the target is region-sized: move gl_FragCoord
    std::set<std::string> partial;  // region-sized samplers (uniform names)
    std::set<std::string> bound;    // every sampler name the pass binds (LUTs included)
    bool any() const { return target || !partial.empty(); }
};

// The body with the declarations of the uniforms it now reads prepended (then `#line 1`).
// `label` names the pass in errors.
Result<std::string> placeRegions(const std::string& body, const RegionPlacement& placement, const std::string& label);

// The uniform names the rewritten body reads for a region-sized sampler.
inline std::string regionOriginUniform(const std::string& sampler) { return "gx_o_" + sampler; }
inline std::string regionWholeUniform(const std::string& sampler) { return "gx_f_" + sampler; }
inline std::string regionStoredUniform(const std::string& sampler) { return "gx_s_" + sampler; }

}  // namespace gouache::gpu
