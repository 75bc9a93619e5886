#include "engine/analysis/packing_fraction.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numbers>
#include <vector>

namespace dem::engine::analysis {

namespace {

constexpr double pi = std::numbers::pi;
constexpr double inf = std::numeric_limits<double>::infinity();

// Gauss-Legendre nodes and weights on [-1, 1] (Newton on the Legendre polynomial).
template <std::size_t N>
struct GaussLegendre {
    std::array<double, N> x{}, w{};
    GaussLegendre() {
        for (std::size_t k = 0; k < N; ++k) {
            double z =
                std::cos(pi * (static_cast<double>(k) + 0.75) / (static_cast<double>(N) + 0.5));
            double dp = 0;
            for (int it = 0; it < 100; ++it) {
                double p0 = 1, p1 = z;
                for (std::size_t n = 2; n <= N; ++n) {
                    const double dn = static_cast<double>(n);
                    const double p2 = ((2 * dn - 1) * z * p1 - (dn - 1) * p0) / dn;
                    p0 = p1;
                    p1 = p2;
                }
                dp = static_cast<double>(N) * (z * p1 - p0) / (z * z - 1);
                const double dz = p1 / dp;
                z -= dz;
                if (std::abs(dz) < 1e-16)
                    break;
            }
            x[k] = z;
            w[k] = 2 / ((1 - z * z) * dp * dp);
        }
    }
};

const GaussLegendre<24>& gauss() {
    static const GaussLegendre<24> g;
    return g;
}

// Integral of f over [a, b] with t = a + (b - a)(1 - cos theta)/2: a function with (t - a)^{k/2}
// behaviour at the ends becomes smooth in theta.
template <class F>
double integrate_piece(F&& f, double a, double b) {
    if (!(b > a))
        return 0;
    const auto& g = gauss();
    double sum = 0;
    for (std::size_t k = 0; k < g.x.size(); ++k) {
        const double theta = 0.5 * pi * (g.x[k] + 1);
        const double t = a + 0.5 * (b - a) * (1 - std::cos(theta));
        sum += g.w[k] * f(t) * 0.5 * (b - a) * std::sin(theta);
    }
    return 0.5 * pi * sum;
}

// Integral of f over [a, b] split at the breakpoints (kinks of the slice area).
template <class F>
double integrate(F&& f, double a, double b, std::vector<double> breaks) {
    breaks.push_back(a);
    breaks.push_back(b);
    std::sort(breaks.begin(), breaks.end());
    double sum = 0;
    for (std::size_t k = 0; k + 1 < breaks.size(); ++k) {
        const double lo = std::max(a, breaks[k]), hi = std::min(b, breaks[k + 1]);
        sum += integrate_piece(f, lo, hi);
    }
    return sum;
}

// Area of a disk of radius rho with its centre at distance s from the centre of a disk of
// radius big.
double lens_area(double rho, double big, double s) {
    if (rho <= 0 || big <= 0)
        return 0;
    if (s + rho <= big)
        return pi * rho * rho;
    if (s + big <= rho)
        return pi * big * big;
    if (s >= rho + big)
        return 0;
    const double c1 = std::clamp((s * s + rho * rho - big * big) / (2 * s * rho), -1.0, 1.0);
    const double c2 = std::clamp((s * s + big * big - rho * rho) / (2 * s * big), -1.0, 1.0);
    const double k = (-s + rho + big) * (s + rho - big) * (s - rho + big) * (s + rho + big);
    return rho * rho * std::acos(c1) + big * big * std::acos(c2) -
           0.5 * std::sqrt(std::max(0.0, k));
}

// Area of the disk x^2 + y^2 < rho^2 with x <= a and y <= b (a, b may be infinite).
double quadrant_area(double rho, double a, double b) {
    if (rho <= 0)
        return 0;
    const double r2 = rho * rho;
    // S(x): area of the whole vertical strip of the disk left of x.
    auto strip = [&](double x) {
        const double h = std::sqrt(std::max(0.0, r2 - x * x));
        return 0.5 * (x * h + r2 * std::asin(std::clamp(x / rho, -1.0, 1.0))) + 0.25 * pi * r2;
    };
    const double u = std::clamp(a, -rho, rho);
    if (b >= rho)
        return 2 * strip(u); // S(-rho) = 0
    if (b <= -rho)
        return 0;
    const double c = std::sqrt(std::max(0.0, r2 - b * b));
    const double uc = std::clamp(u, -c, c);
    if (b >= 0)
        return 2 * strip(u) - (strip(uc) - strip(-c)) + b * (uc + c);
    return strip(uc) - strip(-c) + b * (uc + c);
}

// Area of the disk x^2 + y^2 < rho^2 inside [x0, x1] x [y0, y1].
double rectangle_area(double rho, double x0, double x1, double y0, double y1) {
    if (rho <= 0 || !(x1 > x0) || !(y1 > y0))
        return 0;
    const double a = quadrant_area(rho, x1, y1) - quadrant_area(rho, x0, y1) -
                     quadrant_area(rho, x1, y0) + quadrant_area(rho, x0, y0);
    return std::clamp(a, 0.0, pi * rho * rho);
}

// t where the slice radius sqrt(r^2 - t^2) equals v (both signs), when 0 < v < r.
void add_breaks(std::vector<double>& breaks, double r, double v) {
    v = std::abs(v);
    if (v > 0 && v < r && std::isfinite(v)) {
        const double t = std::sqrt(r * r - v * v);
        breaks.push_back(t);
        breaks.push_back(-t);
    }
}

double sphere_in_cylinder(const Vec3& x, double r, const CylinderRegion& c) {
    const int ax = c.axis;
    Vec3 rho = x - c.center;
    rho[ax] = 0;
    const double s = norm(rho);
    const double zc = x[ax];
    const double t0 = std::max(-r, c.lo - zc), t1 = std::min(r, c.hi - zc);
    if (!(t1 > t0) || s >= r + c.radius || c.radius <= 0)
        return 0;
    const double whole = 4.0 / 3.0 * pi * r * r * r;
    if (t0 <= -r && t1 >= r && s + r <= c.radius)
        return whole;
    std::vector<double> breaks;
    add_breaks(breaks, r, c.radius - s);
    add_breaks(breaks, r, c.radius + s);
    auto area = [&](double t) {
        return lens_area(std::sqrt(std::max(0.0, r * r - t * t)), c.radius, s);
    };
    return std::clamp(integrate(area, t0, t1, breaks), 0.0, whole);
}

double sphere_in_box(const Vec3& x, double r, const BoxRegion& b) {
    std::array<double, 3> lo{}, hi{}; // the box relative to the centre
    bool whole_inside = true;
    for (int a = 0; a < 3; ++a) {
        if (b.periodic[a]) {
            if (!(b.hi[a] > b.lo[a]))
                return 0;
            lo[static_cast<std::size_t>(a)] = -inf;
            hi[static_cast<std::size_t>(a)] = inf;
            continue;
        }
        const double l = b.lo[a] - x[a], h = b.hi[a] - x[a];
        if (!(h > l) || h <= -r || l >= r)
            return 0;
        whole_inside = whole_inside && l <= -r && h >= r;
        lo[static_cast<std::size_t>(a)] = l;
        hi[static_cast<std::size_t>(a)] = h;
    }
    const double whole = 4.0 / 3.0 * pi * r * r * r;
    if (whole_inside)
        return whole;
    std::vector<double> breaks;
    for (double ex : {lo[0], hi[0]}) {
        add_breaks(breaks, r, ex);
        for (double ey : {lo[1], hi[1]})
            add_breaks(breaks, r, std::hypot(ex, ey));
    }
    for (double ey : {lo[1], hi[1]})
        add_breaks(breaks, r, ey);
    auto area = [&](double t) {
        return rectangle_area(std::sqrt(std::max(0.0, r * r - t * t)), lo[0], hi[0], lo[1], hi[1]);
    };
    const double t0 = std::max(-r, lo[2]), t1 = std::min(r, hi[2]);
    return std::clamp(integrate(area, t0, t1, breaks), 0.0, whole);
}

} // namespace

double sphere_volume_in(const Vec3& x, double r, const Region& region) {
    if (!(r > 0))
        return 0;
    if (const auto* c = std::get_if<CylinderRegion>(&region))
        return sphere_in_cylinder(x, r, *c);
    return sphere_in_box(x, r, std::get<BoxRegion>(region));
}

PackingFraction packing_fraction(const PackingView& packing, const Region& region) {
    check_view(packing, "packing_fraction");
    PackingFraction out;
    out.region_volume = region_volume(region);
    if (out.region_volume == 0)
        return out;
    for (std::size_t i = 0; i < packing.size(); ++i) {
        const double r = packing.radius[i];
        const double v = sphere_volume_in(packing.position[i], r, region);
        if (v <= 0)
            continue;
        out.sphere_volume += v;
        if (v >= 4.0 / 3.0 * pi * r * r * r)
            ++out.n_inside;
        else
            ++out.n_cut;
    }
    out.fraction = out.sphere_volume / out.region_volume;
    return out;
}

} // namespace dem::engine::analysis
