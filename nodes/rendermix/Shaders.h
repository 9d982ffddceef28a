// render_mix's GLSL (nodes/rendermix/RenderMix.cpp): the shared distance and weight code, with
// its variants chosen by #defines (WORLD, NORMALIZED, TILED, GRID, SEGMENTS, FINE), and the
// wb_dist pass's main.
#pragma once

namespace gouache::rendermix {

// The key points are a uniform array (Boyer & Sobczyk's loop over key points, one per pixel, never a
// pass per point): 256 vec4 = 1024 components, plus 8 vec4 of distances. That is above the GL
// minimum (1024) but within what desktop implementations give a fragment shader (llvmpipe
// 16384, NVIDIA 4096).
inline constexpr const char* kCommon = R"(
uniform vec4 u_points[256];
uniform int u_count;
uniform int u_mode;   // 0 points, 1 polyline, 2 loop
#ifdef WORLD
uniform sampler2D u_position;
#endif

// Boyer & Sobczyk's segment rule; a zero-length segment is its point.
float segmentDistance(vec3 a, vec3 b, vec3 f) {
    vec3 ab = b - a, af = f - a;
    float t = dot(ab, af);
    float l2 = dot(ab, ab);
    if (t < 0.0 || l2 == 0.0) return length(af);
    if (t > l2) return length(f - b);
    return length(cross(ab, af)) / sqrt(l2);
}

float elementDistance(int i, vec3 f) {
    if (u_mode == 0 || u_count == 1) return length(f - u_points[i].xyz);
    int j = i + 1 == u_count ? 0 : i + 1;
    return segmentDistance(u_points[i].xyz, u_points[j].xyz, f);
}

#ifdef TILED
// Image space: the elements that can matter in this pixel's tile (see buildTiles); none means
// every element is farther than every dr3, and the far value gives weight 0 everywhere.
uniform sampler2D u_tiles;  // per tile: (e0, e1, e2, count) for up to 3 elements, else (e0, offset, -, count)
uniform sampler2D u_list;   // elements 1 .. count − 1 of the tiles with more than 3, u_listWidth per row
uniform int u_listWidth;
uniform int u_tileSize;
uniform vec4 u_segs[256];   // element i as (a.xy, b − a); a point has b − a = 0
// Boyer & Sobczyk's three cases folded into one clamp of the projection (the same distance; for a point
// t = 0 and it is |af|), squared: the loop takes one square root in all.
float recordDistance2(vec4 e, vec2 f) {
    vec2 af = f - e.xy;
    float l2 = dot(e.zw, e.zw);
    float t = l2 > 0.0 ? clamp(dot(e.zw, af) / l2, 0.0, 1.0) : 0.0;
    vec2 v = af - t * e.zw;
    return dot(v, v);
}
float keyDistance(vec3 f) {
    vec4 t = texelFetch(u_tiles, ivec2(gl_FragCoord.xy) / u_tileSize, 0);
    int cnt = int(t.w);
    if (cnt == 0) return 3.402823466e38;
    float d2 = recordDistance2(u_segs[int(t.x)], f.xy);
    if (cnt <= 3) {  // the common case: the indices are in the tile's texel, no list fetch
        if (cnt > 1) d2 = min(d2, recordDistance2(u_segs[int(t.y)], f.xy));
        if (cnt > 2) d2 = min(d2, recordDistance2(u_segs[int(t.z)], f.xy));
        return sqrt(d2);
    }
    int off = int(t.y);  // elements 1 .. cnt − 1 are in the list
    for (int k = off; k < off + cnt - 1; ++k)
        d2 = min(d2, recordDistance2(u_segs[int(texelFetch(u_list, ivec2(k % u_listWidth, k / u_listWidth), 0).r)], f.xy));
    return sqrt(d2);
}
#elif defined(GRID)
// World space: the elements that can matter in P's grid cell (see buildGrid); outside the grid,
// or in a cell that lists none, every element is farther than every dr3 (weight 0 everywhere).
uniform sampler2D u_grid;   // cell c at texel (c·u_gridTexelX, c·u_gridTexelY): one integer, see buildGrid
uniform sampler2D u_list;   // the elements of the cells with more than 2, each list ended by −1, u_listWidth per row
uniform int u_listWidth;
uniform vec3 u_gridOrigin, u_gridScale, u_gridCells, u_gridTexelX, u_gridTexelY;
#ifdef FINE
uniform sampler2D u_fine;   // the blocks of the refined cells, texel i at (i & u_fineMask, i >> u_fineShift)
uniform int u_fineMask, u_fineShift;
#endif
#ifdef SEGMENTS
uniform vec4 u_segD[256];   // segment i is u_points[i] → u_points[i] + u_segD[i]
#endif
// Squared, one square root in all; Boyer & Sobczyk's three cases are one clamp of the projection.
// Points and segments are #defines rather than a branch on u_mode: llvmpipe would run both.
float worldDistance2(int i, vec3 f) {
    vec3 af = f - u_points[i].xyz;
#ifdef SEGMENTS
    vec3 d = u_segD[i].xyz;
    float l2 = dot(d, d);
    af -= (l2 > 0.0 ? clamp(dot(d, af) / l2, 0.0, 1.0) : 0.0) * d;
#endif
    return dot(af, af);
}
float keyDistance(vec3 f) {
    vec3 q = (f - u_gridOrigin) * u_gridScale;
    // NaN fails both tests and is far too (the reference: no element is nearer than +inf).
    if (!(all(greaterThanEqual(q, vec3(0.0))) && all(lessThan(q, u_gridCells)))) return 3.402823466e38;
    vec3 c = floor(q);
    // One R32F texel per cell (a quarter of the bytes of an RGBA table to hash and upload):
    // kind + 4·payload; kind 0 empty, 1 and 2 that many elements inline (8 bits each), 3 a list
    // at offset payload.
    int v = int(texelFetch(u_grid, ivec2(dot(c, u_gridTexelX), dot(c, u_gridTexelY)), 0).r);
#ifdef FINE
    // A refined cell (v = −1 − (offset·64 + lb.x + 4·lb.y + 16·lb.z)): its block of 2^lb sub-cells
    // per axis at texel `offset` of u_fine holds texels of the same encoding. (q − c)·2^lb is
    // exact in fp32 (Sterbenz, a power of 2), so the sub-cell is floor(2^lb·q) − 2^lb·c of the
    // fp32 q, as the host assumes. A loop, not an if (see below): only groups with a refined cell
    // pay the second fetch.
    for (int r = -1 - v; r >= 0; r = -1) {
        ivec3 lb = ivec3(r, r >> 2, r >> 4) & 3;  // log2 of the split per axis
        ivec3 s = ivec3(floor((q - c) * vec3(ivec3(1) << lb)));
        int i = (r >> 6) + s.x + (s.y << lb.x) + (s.z << (lb.x + lb.y));
        v = int(texelFetch(u_fine, ivec2(i & u_fineMask, i >> u_fineShift), 0).r);
    }
#endif
    if (v == 0) return 3.402823466e38;
    int kind = v & 3, pay = v >> 2;
    // Loops, not ifs: llvmpipe runs both sides of an if under a mask, but leaves a loop once no
    // pixel of the group needs another turn (most cells list one element, and neighbours share).
    float d2 = 3.402823466e38;
    for (int k = 0; k < (kind == 3 ? 0 : kind); ++k) d2 = min(d2, worldDistance2((pay >> (8 * k)) & 255, f));
    // (Ended by −1 rather than led by a count: a count would be one more fetch for every pixel.)
    for (int k = kind == 3 ? pay : -1; k >= 0; ++k) {
        int e = int(texelFetch(u_list, ivec2(k % u_listWidth, k / u_listWidth), 0).r);
        if (e < 0) break;
        d2 = min(d2, worldDistance2(e, f));
    }
    return sqrt(d2);
}
#else
// Every element, in runs of 8 with a bounding sphere each (groupUniform): a run whose sphere is
// no nearer than the best distance so far cannot improve it and is skipped. The search starts at
// u_cut, just above every dr3 in use: past it every weight is 0 whatever the exact distance.
uniform vec4 u_groups[32];
uniform float u_cut;
float keyDistance(vec3 f) {
    int n = (u_mode == 0 || u_count == 1) ? u_count : (u_mode == 2 ? u_count : u_count - 1);
    float d = u_cut;
    for (int g = 0; g * 8 < n; ++g) {
        vec4 s = u_groups[g];
        if (length(f - s.xyz) - s.w >= d) continue;
        int end = min(n, g * 8 + 8);
        for (int i = g * 8; i < end; ++i) d = min(d, elementDistance(i, f));
    }
    return d;
}
#endif

// Boyer & Sobczyk's trapezoid weight; r = (dr0, dr1, dr2, dr3).
float mixWeight(float d, vec4 r) {
    if (!(d >= r.x && d <= r.w)) return 0.0;
    if (d < r.y) return r.y > r.x ? (d - r.x) / (r.y - r.x) : 1.0;
    if (d <= r.z) return 1.0;
    return r.w > r.z ? (r.w - d) / (r.w - r.z) : 1.0;
}

float pixelDistance() {
#ifdef WORLD
    vec3 f = texelFetch(u_position, ivec2(gl_FragCoord.xy), 0).xyz;
#elif defined(NORMALIZED)
    vec3 f = vec3(gl_FragCoord.xy / u_outSize, 0.0);
#else
    vec3 f = vec3(gl_FragCoord.xy, 0.0);
#endif
    return keyDistance(f);
}
)";

inline constexpr const char* kWbMain = R"(
uniform vec4 u_wb;
void main() {
    float v = mixWeight(pixelDistance(), u_wb);
    o_color = vec4(vec3(v * v), v);
}
)";

}  // namespace gouache::rendermix
