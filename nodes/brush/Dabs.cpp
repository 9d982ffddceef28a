#include "nodes/brush/Dabs.h"

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>

namespace gouache::brush {

namespace {

using nlohmann::json;

constexpr double kCoordinateLimit = 1e6;  // pixels; keeps positions finite and well inside int range
constexpr double kMaxRadius = 4096;

// A JSON pointer one level down (appended in place: GCC 12 warns falsely on "/" + std::string&&).
std::string child(const std::string& pointer, const std::string& token) {
    std::string s = pointer;
    s += '/';
    s += token;
    return s;
}
std::string child(const std::string& pointer, std::size_t index) { return child(pointer, std::to_string(index)); }

std::string at(const std::string& pointer, const std::string& message) { return pointer + ": " + message; }

std::string numStr(double v) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%g", v);
    return buf;
}

// A number in [lo, hi], or an error naming the pointer.
Result<double> number(const json& v, const std::string& pointer, double lo, double hi) {
    if (!v.is_number()) return Error(ErrorKind::InvalidGraph, at(pointer, "expected a number, found " + v.dump()));
    double d = v.get<double>();
    if (!std::isfinite(d) || d < lo || d > hi)
        return Error(ErrorKind::InvalidGraph,
                     at(pointer, "expected a number in [" + numStr(lo) + ", " + numStr(hi) + "], found " + v.dump()));
    return d;
}

Result<Stroke> parseStroke(const json& s, const std::string& p, StrokeKind kind) {
    if (!s.is_object()) return Error(ErrorKind::InvalidGraph, at(p, "expected a stroke object, found " + s.dump()));
    Stroke st;
    for (auto it = s.begin(); it != s.end(); ++it) {
        const std::string& key = it.key();
        const json& v = it.value();
        const std::string kp = child(p, key);
        if (key == "comment") {
            if (!v.is_string()) return Error(ErrorKind::InvalidGraph, at(kp, "expected a string, found " + v.dump()));
        } else if (key == "points") {
            if (!v.is_array() || v.empty())
                return Error(ErrorKind::InvalidGraph,
                             at(kp, "expected a non-empty array of [x, y] or [x, y, pressure]"));
            for (std::size_t i = 0; i < v.size(); ++i) {
                const json& q = v[i];
                const std::string qp = child(kp, i);
                if (!q.is_array() || (q.size() != 2 && q.size() != 3))
                    return Error(ErrorKind::InvalidGraph,
                                 at(qp, "expected [x, y] or [x, y, pressure], found " + q.dump()));
                StrokePoint pt;
                auto x = number(q[0], qp + "/0", -kCoordinateLimit, kCoordinateLimit);
                if (!x.ok()) return x.error();
                auto y = number(q[1], qp + "/1", -kCoordinateLimit, kCoordinateLimit);
                if (!y.ok()) return y.error();
                pt.x = *x;
                pt.y = *y;
                if (q.size() == 3) {
                    auto pr = number(q[2], qp + "/2", 0, 1);
                    if (!pr.ok()) return pr.error();
                    pt.pressure = *pr;
                }
                st.points.push_back(pt);
            }
        } else if (key == "radius") {
            auto r = number(v, kp, 0, kMaxRadius);
            if (!r.ok()) return r.error();
            st.radius = *r;
        } else if (key == "spacing") {
            auto r = number(v, kp, 0.02, 10);
            if (!r.ok()) return r.error();
            st.spacing = *r;
        } else if (key == "opacity") {
            auto r = number(v, kp, 0, 1);
            if (!r.ok()) return r.error();
            st.opacity = *r;
        } else if (key == "hardness") {
            auto r = number(v, kp, 0, 1);
            if (!r.ok()) return r.error();
            st.hardness = *r;
        } else if (key == "antialias") {
            if (!v.is_boolean())
                return Error(ErrorKind::InvalidGraph, at(kp, "expected true or false, found " + v.dump()));
            st.antialias = v.get<bool>();
        } else if (key == "pressure") {
            const std::string m = v.is_string() ? v.get<std::string>() : "";
            if (m == "none") st.pressure = PressureMode::None;
            else if (m == "radius") st.pressure = PressureMode::Radius;
            else if (m == "opacity") st.pressure = PressureMode::Opacity;
            else if (m == "both") st.pressure = PressureMode::Both;
            else
                return Error(ErrorKind::InvalidGraph,
                             at(kp, "expected one of \"none\", \"radius\", \"opacity\", \"both\", found " + v.dump()));
        } else if (key == "color" && kind == StrokeKind::Paint) {
            if (!v.is_array() || v.size() != 4)
                return Error(ErrorKind::InvalidGraph,
                             at(kp, "expected [r, g, b, a] (straight colour), found " + v.dump()));
            for (std::size_t i = 0; i < 4; ++i) {
                auto c = number(v[i], child(kp, i), 0, i == 3 ? 1 : 1e4);
                if (!c.ok()) return c.error();
                st.color[i] = *c;
            }
        } else if (key == "offset" && kind == StrokeKind::Clone) {
            if (!v.is_array() || v.size() != 2)
                return Error(ErrorKind::InvalidGraph,
                             at(kp, "expected [dx, dy] (source − destination), found " + v.dump()));
            std::array<double, 2> o{};
            for (std::size_t i = 0; i < 2; ++i) {
                auto c = number(v[i], child(kp, i), -kCoordinateLimit, kCoordinateLimit);
                if (!c.ok()) return c.error();
                o[i] = *c;
            }
            st.offset = o;
        } else if (key == "strength" && kind == StrokeKind::Liquefy) {
            auto r = number(v, kp, -10, 10);
            if (!r.ok()) return r.error();
            st.strength = *r;
        } else {
            const char* extra = kind == StrokeKind::Paint   ? ", color"
                                : kind == StrokeKind::Clone ? ", offset"
                                                            : ", strength";
            return Error(ErrorKind::InvalidGraph, at(kp,
                                                     "unknown stroke key (expected points, radius, spacing, opacity, "
                                                     "hardness, antialias, pressure" +
                                                         std::string(extra) + ", comment)"));
        }
    }
    if (st.points.empty()) return Error(ErrorKind::InvalidGraph, at(p, "a stroke needs \"points\""));
    return st;
}

}  // namespace

Result<std::vector<Stroke>> parseStrokes(const std::string& text, StrokeKind kind) {
    json j = json::parse(text, nullptr, false);
    if (j.is_discarded()) return Error(ErrorKind::InvalidGraph, "strokes are not valid JSON");
    if (!j.is_array()) return Error(ErrorKind::InvalidGraph, "expected an array of strokes, found " + j.dump());
    std::vector<Stroke> out;
    for (std::size_t i = 0; i < j.size(); ++i) {
        auto s = parseStroke(j[i], child("", i), kind);
        if (!s.ok()) return s.error();
        out.push_back(std::move(*s));
    }
    return out;
}

std::optional<std::string> checkStrokes(const std::string& text, StrokeKind kind) {
    auto s = parseStrokes(text, kind);
    if (!s.ok()) return s.error().message;
    // Count without keeping the dabs; the limit guards the GPU passes and the reference.
    std::size_t total = 0;
    for (std::size_t i = 0; i < s->size(); ++i) {
        total += placeDabs((*s)[i], int(i)).size();
        if (total > kMaxDabsPerNode)
            return child("", i) + ": the strokes place more than " + std::to_string(kMaxDabsPerNode) +
                   " dabs; raise spacing or radius";
    }
    return std::nullopt;
}

DabProfile dabProfile(const Dab& d) {
    const double r = d.radius;
    if (!(r > 0)) return {};
    if (!d.antialias) return {d.hardness * r, r, 1.0};
    const double inner = std::min(d.hardness * r, r - 0.5);
    return {inner, std::max(r, inner + 1.0), std::min(1.0, 2.0 * r)};
}

double dabAlpha(const DabProfile& p, double rho) {
    if (rho >= p.outer) return 0.0;
    if (rho <= p.inner) return p.gain;  // a hard aliased disc (inner = outer) lands here: no division
    const double t = (p.outer - rho) / (p.outer - p.inner);
    return p.gain * t * t * (3.0 - 2.0 * t);
}

std::vector<Dab> placeDabs(const Stroke& s, int strokeIndex) {
    std::vector<Dab> dabs;
    const double step = s.spacing * s.radius;
    const bool pr = s.pressure == PressureMode::Radius || s.pressure == PressureMode::Both;
    const bool po = s.pressure == PressureMode::Opacity || s.pressure == PressureMode::Both;
    auto make = [&](double x, double y, double pressure, double dirX, double dirY) {
        Dab d;
        d.x = x;
        d.y = y;
        d.radius = s.radius * (pr ? pressure : 1.0);
        d.alpha = s.opacity * (po ? pressure : 1.0);
        d.hardness = s.hardness;
        d.antialias = s.antialias;
        d.motionX = dirX * step;
        d.motionY = dirY * step;
        d.stroke = strokeIndex;
        return d;
    };
    if (s.points.empty()) return dabs;
    // The first dab takes the direction of the first segment of non-zero length.
    double firstDirX = 0, firstDirY = 0;
    for (std::size_t i = 1; i < s.points.size(); ++i) {
        double dx = s.points[i].x - s.points[i - 1].x, dy = s.points[i].y - s.points[i - 1].y;
        double len = std::hypot(dx, dy);
        if (len > 0) {
            firstDirX = dx / len;
            firstDirY = dy / len;
            break;
        }
    }
    dabs.push_back(make(s.points[0].x, s.points[0].y, s.points[0].pressure, firstDirX, firstDirY));
    if (!(step > 0)) return dabs;  // radius 0: the lone first dab, which draws nothing
    double carry = step;           // path length from the segment start to the next dab, in (0, step]
    for (std::size_t i = 1; i < s.points.size(); ++i) {
        const StrokePoint& a = s.points[i - 1];
        const StrokePoint& b = s.points[i];
        const double dx = b.x - a.x, dy = b.y - a.y;
        const double len = std::hypot(dx, dy);
        if (!(len > 0)) continue;
        // Dabs at carry + k·step (not a running sum, so rounding does not drift along the path).
        std::size_t k = 0;
        for (double t = carry; t <= len; t = carry + double(++k) * step) {
            const double f = t / len;
            dabs.push_back(
                make(a.x + dx * f, a.y + dy * f, a.pressure + (b.pressure - a.pressure) * f, dx / len, dy / len));
            if (dabs.size() > kMaxDabsPerNode) return dabs;  // the check reports it
        }
        carry = carry + double(k) * step - len;
    }
    return dabs;
}

std::vector<Dab> placeDabs(const std::vector<Stroke>& strokes) {
    std::vector<Dab> all;
    for (std::size_t i = 0; i < strokes.size(); ++i) {
        auto d = placeDabs(strokes[i], int(i));
        all.insert(all.end(), d.begin(), d.end());
    }
    return all;
}

PixelRect dabRect(const Dab& d, Size image) {
    PixelRect r;
    if (!(d.radius > 0)) return r;
    const double R = dabProfile(d).outer;
    r.x0 = int(std::max(0.0, std::floor(d.x - R)));
    r.y0 = int(std::max(0.0, std::floor(d.y - R)));
    r.x1 = int(std::min(double(image.width), std::ceil(d.x + R)));
    r.y1 = int(std::min(double(image.height), std::ceil(d.y + R)));
    if (r.empty()) r = PixelRect{};
    return r;
}

bool dabTouchesImage(const Dab& d, Size image) {
    PixelRect r = dabRect(d, image);
    if (r.empty()) return false;
    // The pixel centre of the rectangle nearest to the dab's centre.
    const double cx = std::clamp(d.x, r.x0 + 0.5, r.x1 - 0.5);
    const double cy = std::clamp(d.y, r.y0 + 0.5, r.y1 - 0.5);
    const double nx = std::floor(cx - 0.5) + 0.5, ny = std::floor(cy - 0.5) + 0.5;
    // The nearest centre is one of the two centres around the clamped point on each axis.
    double best = 1e300;
    for (double px : {nx, nx + 1})
        for (double py : {ny, ny + 1}) {
            if (px < r.x0 + 0.5 || px > r.x1 - 0.5 || py < r.y0 + 0.5 || py > r.y1 - 0.5) continue;
            best = std::min(best, std::hypot(px - d.x, py - d.y));
        }
    return best < dabProfile(d).outer;
}

}  // namespace gouache::brush
