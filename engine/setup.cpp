#include "engine/setup.hpp"

#include "engine/observables.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace dem::engine {

CylinderContainer fit_cylinder(const std::vector<Vec3>& x, const std::vector<double>& diameters,
                               int axis, std::optional<Vec3> center, std::optional<double> radius,
                               std::optional<double> bottom) {
    CylinderContainer c;
    c.axis = axis;
    const int a1 = (axis + 1) % 3, a2 = (axis + 2) % 3;
    if (center) {
        c.center = *center;
    } else {
        double lo1 = std::numeric_limits<double>::max(), hi1 = -lo1, lo2 = lo1, hi2 = -lo1;
        for (const Vec3& p : x) {
            lo1 = std::min(lo1, p[a1]);
            hi1 = std::max(hi1, p[a1]);
            lo2 = std::min(lo2, p[a2]);
            hi2 = std::max(hi2, p[a2]);
        }
        c.center[a1] = 0.5 * (lo1 + hi1);
        c.center[a2] = 0.5 * (lo2 + hi2);
    }
    c.center[axis] = 0;
    double r_fit = 0, b_fit = std::numeric_limits<double>::max();
    for (std::size_t i = 0; i < x.size(); ++i) {
        Vec3 rho = x[i] - c.center;
        rho[axis] = 0;
        r_fit = std::max(r_fit, norm(rho) + 0.5 * diameters[i]);
        b_fit = std::min(b_fit, x[i][axis] - 0.5 * diameters[i]);
    }
    c.radius = radius ? *radius : r_fit;
    c.bottom = bottom ? *bottom : b_fit;
    return c;
}

BoxContainer fit_box(const std::vector<Vec3>& x, const std::vector<double>& diameters,
                     std::optional<Vec3> lo, std::optional<Vec3> hi, std::array<bool, 3> periodic) {
    BoxContainer b;
    b.periodic = periodic;
    Vec3 l{std::numeric_limits<double>::max(), std::numeric_limits<double>::max(),
           std::numeric_limits<double>::max()};
    Vec3 h = -l;
    for (std::size_t i = 0; i < x.size(); ++i)
        for (int a = 0; a < 3; ++a) {
            l[a] = std::min(l[a], x[i][a] - 0.5 * diameters[i]);
            h[a] = std::max(h[a], x[i][a] + 0.5 * diameters[i]);
        }
    b.lo = lo ? *lo : l;
    b.hi = hi ? *hi : h;
    for (int a = 0; a < 3; ++a)
        if (!(b.lo[a] < b.hi[a]))
            throw std::invalid_argument("container: box lo must be below hi on every axis");
    return b;
}

std::vector<Wall> make_walls(const Container& c) {
    std::vector<Wall> walls;
    if (const auto* cyl = std::get_if<CylinderContainer>(&c)) {
        if (!cyl->walls)
            return walls;
        Vec3 up{};
        up[cyl->axis] = 1;
        walls.push_back(cylinder_wall(cyl->center, cyl->axis, cyl->radius));
        Vec3 base = cyl->center;
        base[cyl->axis] = cyl->bottom;
        walls.push_back(plane_wall(base, up));
        if (cyl->top) {
            Vec3 lid = cyl->center;
            lid[cyl->axis] = *cyl->top;
            walls.push_back(plane_wall(lid, -up));
        }
        return walls;
    }
    const auto& box = std::get<BoxContainer>(c);
    if (!box.walls)
        return walls;
    for (int a = 0; a < 3; ++a) {
        if (box.periodic[a])
            continue;
        Vec3 n{};
        n[a] = 1;
        walls.push_back(plane_wall(box.lo, n));
        walls.push_back(plane_wall(box.hi, -n));
    }
    return walls;
}

Domain make_domain(const Container& c) {
    Domain d;
    if (const auto* box = std::get_if<BoxContainer>(&c)) {
        d.lo = box->lo;
        d.hi = box->hi;
        d.periodic = box->periodic;
    }
    return d;
}

std::vector<std::uint8_t> select_fixed(const std::vector<Vec3>& x, const Container& c,
                                       double distance, const std::vector<std::size_t>& indices,
                                       const Vec3& gravity) {
    std::vector<std::uint8_t> fixed(x.size(), 0);
    if (distance > 0) {
        if (const auto* cyl = std::get_if<CylinderContainer>(&c)) {
            for (std::size_t i = 0; i < x.size(); ++i) {
                Vec3 rho = x[i] - cyl->center;
                rho[cyl->axis] = 0;
                if (cyl->radius - norm(rho) < distance || x[i][cyl->axis] - cyl->bottom < distance)
                    fixed[i] = 1;
            }
        } else {
            const auto& box = std::get<BoxContainer>(c);
            const Vec3 up = up_direction(gravity);
            const bool has_gravity = norm(gravity) > 0;
            for (std::size_t i = 0; i < x.size(); ++i)
                for (int a = 0; a < 3; ++a) {
                    if (box.periodic[a])
                        continue;
                    // The face gravity points away from is the open top.
                    const bool hi_is_top = has_gravity && up[a] > 0.5;
                    const bool lo_is_top = has_gravity && up[a] < -0.5;
                    if ((!lo_is_top && x[i][a] - box.lo[a] < distance) ||
                        (!hi_is_top && box.hi[a] - x[i][a] < distance))
                        fixed[i] = 1;
                }
        }
    }
    for (std::size_t k : indices) {
        if (k >= x.size())
            throw std::invalid_argument("fixed.indices: index " + std::to_string(k) +
                                        " is beyond the packing's " + std::to_string(x.size()) +
                                        " spheres");
        fixed[k] = 1;
    }
    return fixed;
}

Particles make_particles(const std::vector<Vec3>& x, const std::vector<double>& diameters,
                         const std::vector<std::uint8_t>& fixed) {
    Particles p;
    for (std::size_t i = 0; i < x.size(); ++i)
        p.add(static_cast<std::int64_t>(i), x[i], diameters[i], fixed[i] != 0);
    return p;
}

} // namespace dem::engine
