// The rewrite that places region-sized textures in a pass (gpu/RegionShader.h): plain text, no GL.
#include <gtest/gtest.h>

#include "gpu/RegionShader.h"

using namespace gouache;
using gouache::gpu::placeRegions;
using gouache::gpu::RegionPlacement;

namespace {
RegionPlacement placement(bool target, std::set<std::string> partial, std::set<std::string> bound) {
    RegionPlacement p;
    p.target = target;
    p.partial = std::move(partial);
    p.bound = std::move(bound);
    return p;
}
}  // namespace

TEST(RegionShader, WholeTexturesLeaveTheBodyAsItIs) {
    const std::string body =
        "uniform sampler2D u_src;\nvoid main() { o_color = texelFetch(u_src, ivec2(gl_FragCoord.xy), 0); }\n";
    auto r = placeRegions(body, placement(false, {}, {"u_src"}), "t");
    ASSERT_TRUE(r.ok());
    EXPECT_EQ(*r, body);
}

TEST(RegionShader, MovesFragCoordAndEachLookupOfAPartialSampler) {
    const std::string body =
        "uniform sampler2D u_a;\nuniform sampler2D u_b;\n"
        "// texelFetch(u_a, p, 0) in a comment stays\n"
        "void main() {\n"
        "    ivec2 p = ivec2(gl_FragCoord.xy);\n"
        "    vec4 a = texelFetch(u_a, clamp(p + ivec2(1, 0), ivec2(0), textureSize(u_a, 0) - 1), 0);\n"
        "    vec4 b = texture(u_b, v_uv);\n"
        "    vec4 c = texture(u_a, (vec2(p) + 0.5) / vec2(textureSize(u_a, 0)));\n"
        "    o_color = a + b + c;\n"
        "}\n";
    auto r = placeRegions(body, placement(true, {"u_a"}, {"u_a", "u_b"}), "t");
    ASSERT_TRUE(r.ok()) << r.error().message;
    const std::string& s = *r;
    EXPECT_NE(s.find("uniform vec2 gx_origin;"), std::string::npos);
    EXPECT_NE(s.find("uniform ivec2 gx_o_u_a, gx_f_u_a, gx_s_u_a;"), std::string::npos);
    EXPECT_EQ(s.find("gx_o_u_b"), std::string::npos) << "u_b is whole";
    EXPECT_NE(s.find("ivec2 p = ivec2((gl_FragCoord + vec4(gx_origin, 0.0, 0.0)).xy);"), std::string::npos) << s;
    EXPECT_NE(s.find("texelFetch(u_a, ( clamp(p + ivec2(1, 0), ivec2(0), gx_f_u_a - 1)) - gx_o_u_a,  0)"),
              std::string::npos)
        << s;
    EXPECT_NE(s.find("texture(u_b,  v_uv)"), std::string::npos) << s;
    EXPECT_NE(s.find("texture(u_a, (( (vec2(p) + 0.5) / vec2(gx_f_u_a)) * vec2(gx_f_u_a) - vec2(gx_o_u_a)) / "
                     "vec2(gx_s_u_a))"),
              std::string::npos)
        << s;
    EXPECT_NE(s.find("// texelFetch(u_a, p, 0) in a comment stays"), std::string::npos);
    EXPECT_NE(s.find("#line 1\n"), std::string::npos);
}

TEST(RegionShader, RefusesWhatItCannotPlace) {
    // A sampler handed to a helper: its place is unknown.
    const std::string helper =
        "uniform sampler2D u_a;\nvec4 f(sampler2D s, ivec2 p) { return texelFetch(s, p, 0); }\n"
        "void main() { o_color = f(u_a, ivec2(0)); }\n";
    auto r = placeRegions(helper, placement(false, {"u_a"}, {"u_a"}), "blur1/h");
    ASSERT_FALSE(r.ok());
    EXPECT_NE(r.error().message.find("pass 'blur1/h'"), std::string::npos);
    EXPECT_NE(r.error().message.find("'s'"), std::string::npos);
    // A declared sampler left unbound (an optional input) is whole, not a parameter.
    EXPECT_TRUE(
        placeRegions("uniform sampler2D u_a;\nuniform sampler2D u_opt;\n"
                     "void main() { o_color = texelFetch(u_a, ivec2(0), 0) + texelFetch(u_opt, ivec2(0), 0); }\n",
                     placement(false, {"u_a"}, {"u_a"}), "t")
            .ok());
    // The same helper is fine while every sampler is whole (only the target is region-sized).
    EXPECT_TRUE(placeRegions(helper, placement(true, {}, {"u_a"}), "t").ok());
    // A lookup the rewrite has no rule for.
    auto g = placeRegions("uniform sampler2D u_a;\nvoid main() { o_color = textureGather(u_a, v_uv); }\n",
                          placement(false, {"u_a"}, {"u_a"}), "t");
    EXPECT_FALSE(g.ok());
    auto u = placeRegions("void main() { o_color = texelFetch(u_a, ivec2(0), 0; }\n",
                          placement(false, {"u_a"}, {"u_a"}), "t");
    EXPECT_FALSE(u.ok());
}
