// See SceneGen.h for the scene and the layers.
#include "tools/SceneGen.h"

#include <OpenImageIO/imageio.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <memory>

namespace gouache::scene {

namespace {

struct V3 {
    double x = 0, y = 0, z = 0;
};
V3 operator+(V3 a, V3 b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
V3 operator-(V3 a, V3 b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
V3 operator*(V3 a, double s) { return {a.x * s, a.y * s, a.z * s}; }
V3 operator*(V3 a, V3 b) { return {a.x * b.x, a.y * b.y, a.z * b.z}; }
double dot(V3 a, V3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
V3 cross(V3 a, V3 b) { return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x}; }
V3 normalize(V3 a) { return a * (1.0 / std::sqrt(dot(a, a))); }
V3 mix(V3 a, V3 b, double t) { return a * (1.0 - t) + b * t; }

struct Material {
    V3 albedo;
    double specular = 0;  // Blinn-Phong weight
    double shininess = 1;
    double mirror = 0;  // share of one reflected ray
};

struct Sphere {
    V3 centre;
    double radius;
    Material material;
    V3 velocity;  // metres per frame (the motion layer); the ground and the camera stand still
};

// Colours are linear. The mirror sphere is dark so its reflection dominates.
const std::array<Sphere, 6> kSpheres = {{
    {{-2.3, 0.75, -0.6}, 0.75, {{0.80, 0.12, 0.10}, 0.05, 8, 0}, {0.30, 0.0, 0.0}},    // red matte
    {{-0.7, 0.55, 1.0}, 0.55, {{0.10, 0.25, 0.85}, 0.60, 80, 0}, {0.0, 0.0, 0.45}},    // blue glossy plastic
    {{0.8, 1.0, -1.0}, 1.0, {{0.12, 0.12, 0.13}, 0.80, 200, 0.75}, {0.12, 0.0, 0.0}},  // chrome mirror
    {{2.5, 0.5, 0.7}, 0.5, {{0.15, 0.65, 0.20}, 0.25, 30, 0}, {0.0, 0.25, 0.0}},       // green satin
    {{0.6, 0.35, 2.1}, 0.35, {{0.90, 0.70, 0.10}, 0.40, 50, 0}, {-0.35, 0.0, 0.1}},    // yellow glossy
    {{3.4, 0.85, -2.6}, 0.85, {{0.55, 0.20, 0.70}, 0.10, 12, 0}, {0.0, 0.0, 0.0}},     // purple matte
}};

const V3 kEye{0.0, 1.8, 7.0};
const V3 kTarget{0.0, 0.6, 0.0};
const double kFovY = 40.0 * 3.14159265358979323846 / 180.0;
const V3 kToLight = normalize(V3{-0.55, 1.0, 0.65});  // towards the light
const V3 kLight{1.05, 0.98, 0.90};
const V3 kAmbient{0.16, 0.18, 0.23};

V3 sky(V3 dir) {
    double t = std::clamp(dir.y, 0.0, 1.0);
    return mix(V3{0.85, 0.88, 0.95}, V3{0.22, 0.40, 0.80}, std::sqrt(t));
}

struct Hit {
    double t = 0;
    V3 p, n;
    Material material;
    V3 velocity;
};

// Nearest hit with t > tMin; the ground is the plane y = 0 (facing up).
bool trace(V3 o, V3 d, double tMin, Hit& hit) {
    bool found = false;
    double best = 1e30;
    for (const Sphere& s : kSpheres) {
        V3 oc = o - s.centre;
        double b = dot(oc, d);
        double c = dot(oc, oc) - s.radius * s.radius;
        double disc = b * b - c;
        if (disc < 0) continue;
        double q = std::sqrt(disc);
        double t = -b - q;
        if (t <= tMin) t = -b + q;
        if (t <= tMin || t >= best) continue;
        best = t;
        hit.t = t;
        hit.p = o + d * t;
        hit.n = normalize(hit.p - s.centre);
        hit.material = s.material;
        hit.velocity = s.velocity;
        found = true;
    }
    if (d.y < 0) {
        double t = -o.y / d.y;
        if (t > tMin && t < best) {
            best = t;
            hit.t = t;
            hit.p = o + d * t;
            hit.p.y = 0.0;
            hit.n = {0, 1, 0};
            // 1-metre checker, faded to its mean far away (keeps the horizon from aliasing).
            bool odd = (int(std::floor(hit.p.x)) + int(std::floor(hit.p.z))) & 1;
            V3 a = odd ? V3{0.70, 0.66, 0.58} : V3{0.38, 0.36, 0.33};
            double fade = std::clamp((t - 10.0) / 30.0, 0.0, 1.0);
            hit.material = {mix(a, V3{0.54, 0.51, 0.455}, fade), 0.0, 1, 0};
            hit.velocity = {};
            found = true;
        }
    }
    return found;
}

bool inShadow(V3 p, V3 n) {
    Hit h;
    return trace(p + n * 1e-6, kToLight, 1e-6, h);
}

struct Shade {
    V3 beauty, diffuse;
};

Shade shadeLocal(const Hit& h, V3 d) {
    const Material& m = h.material;
    double shadow = inShadow(h.p, h.n) ? 0.0 : 1.0;
    double nl = std::max(dot(h.n, kToLight), 0.0);
    V3 diffuse = m.albedo * kLight * (nl * shadow);
    V3 half = normalize(kToLight - d);
    double spec = nl > 0 ? m.specular * std::pow(std::max(dot(h.n, half), 0.0), m.shininess) * shadow : 0.0;
    V3 beauty = m.albedo * kAmbient + diffuse + kLight * spec;
    return {beauty, diffuse};
}

Shade shade(V3 o, V3 d) {
    Hit h;
    if (!trace(o, d, 0.0, h)) return {sky(d), {0, 0, 0}};
    Shade s = shadeLocal(h, d);
    if (h.material.mirror > 0) {
        V3 r = d - h.n * (2.0 * dot(d, h.n));
        Hit h2;
        V3 reflected = trace(h.p + h.n * 1e-6, r, 1e-6, h2) ? shadeLocal(h2, r).beauty : sky(r);
        s.beauty = mix(s.beauty, reflected, h.material.mirror);
    }
    return s;
}

}  // namespace

SceneLayers renderScene(int width, int height) {
    SceneLayers out;
    out.width = width;
    out.height = height;
    out.channels = {"beauty.R", "beauty.G", "beauty.B", "beauty.A", "diffuse.R", "diffuse.G", "diffuse.B", "N.X",
                    "N.Y",      "N.Z",      "P.X",      "P.Y",      "P.Z",       "Z",         "motion.X",  "motion.Y"};
    const std::size_t nch = out.channels.size();
    out.data.assign(std::size_t(width) * height * nch, 0.0f);

    const V3 forward = normalize(kTarget - kEye);
    const V3 right = normalize(cross(forward, V3{0, 1, 0}));
    const V3 up = cross(right, forward);
    const double th = std::tan(kFovY * 0.5);
    const double aspect = double(width) / double(height);
    // The ray through image point (sx, sy) in pixels, (0,0) = top-left corner.
    auto ray = [&](double sx, double sy) {
        double u = (sx / width * 2.0 - 1.0) * th * aspect;
        double v = (1.0 - sy / height * 2.0) * th;
        return normalize(forward + right * u + up * v);
    };
    // Its inverse: the image point (pixels, from the top-left corner) where world point w projects.
    auto project = [&](V3 w) {
        V3 rel = w - kEye;
        double zc = dot(rel, forward);
        double u = dot(rel, right) / zc, v = dot(rel, up) / zc;
        return std::array<double, 2>{(u / (th * aspect) + 1.0) * 0.5 * width, (1.0 - v / th) * 0.5 * height};
    };

    constexpr int kSub = 4;
    for (int y = 0; y < height; ++y)
        for (int x = 0; x < width; ++x) {
            float* px = &out.data[(std::size_t(y) * width + x) * nch];
            V3 beauty, diffuse;
            for (int j = 0; j < kSub; ++j)
                for (int i = 0; i < kSub; ++i) {
                    Shade s = shade(kEye, ray(x + (i + 0.5) / kSub, y + (j + 0.5) / kSub));
                    beauty = beauty + s.beauty;
                    diffuse = diffuse + s.diffuse;
                }
            beauty = beauty * (1.0 / (kSub * kSub));
            diffuse = diffuse * (1.0 / (kSub * kSub));

            V3 d = ray(x + 0.5, y + 0.5);
            Hit h;
            V3 n, p;
            double z, mx = 0, my = 0;
            if (trace(kEye, d, 0.0, h)) {
                n = h.n;
                p = h.p;
                z = dot(p - kEye, forward);
                const auto a = project(p), b = project(p + h.velocity);
                mx = b[0] - a[0];
                my = a[1] - b[1];  // y up
            } else {
                z = kFar;
                p = kEye + d * (kFar / dot(d, forward));
            }
            const double v[16] = {beauty.x, beauty.y, beauty.z, 1.0, diffuse.x, diffuse.y, diffuse.z, n.x,
                                  n.y,      n.z,      p.x,      p.y, p.z,       z,         mx,        my};
            for (std::size_t c = 0; c < nch; ++c) px[c] = float(v[c]);
        }
    return out;
}

std::string writeSceneExr(const std::string& path, int width, int height) {
    SceneLayers layers = renderScene(width, height);
    auto out = OIIO::ImageOutput::create(path);
    if (!out) return OIIO::geterror();
    OIIO::ImageSpec spec(layers.width, layers.height, int(layers.channels.size()), OIIO::TypeDesc::HALF);
    spec.channelnames = layers.channels;
    spec.alpha_channel = 3;
    spec.z_channel = 13;
    spec.attribute("compression", "zip");
    spec.attribute("oiio:ColorSpace", "Linear");
    spec.attribute("Software", "gouache tools/make_scene");
    // OIIO stamps the current time unless told otherwise: a fixed stamp keeps the file
    // byte-for-byte reproducible, so regenerating it does not show up as a change.
    spec.attribute("DateTime", "2000:01:01 00:00:00");
    if (!out->open(path, spec)) return out->geterror();
    if (!out->write_image(OIIO::TypeDesc::FLOAT, layers.data.data())) {
        std::string e = out->geterror();
        out->close();
        return e;
    }
    if (!out->close()) return out->geterror();
    return {};
}

}  // namespace gouache::scene
