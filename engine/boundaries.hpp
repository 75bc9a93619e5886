// Boundaries: the periodic box (domain) and rigid walls. A wall acts on a sphere with the same
// contact law as a sphere of infinite radius and mass (m_eff = m of the sphere); a moving wall
// (a piston) translates with its velocity, which enters the contact's relative velocity.
#pragma once

#include "engine/vec3.hpp"

#include <array>
#include <cmath>
#include <vector>

namespace dem::engine {

// Axis-aligned box; along periodic axes positions are wrapped into [lo, hi).
struct Domain {
    Vec3 lo, hi;
    std::array<bool, 3> periodic{false, false, false};

    bool any_periodic() const noexcept { return periodic[0] || periodic[1] || periodic[2]; }
    Vec3 length() const noexcept { return hi - lo; }
};

struct Wall {
    enum class Kind { plane, cylinder };
    Kind kind = Kind::plane;
    // plane: a point on it and the unit normal pointing into the domain.
    // cylinder: a point on its axis, the axis (0, 1, 2) and the inner radius; spheres are inside.
    Vec3 point;
    Vec3 normal;
    int axis = 2;
    double radius = 0;
    Vec3 velocity; // translation per unit time (Simulation::set_wall_velocity)
};

// Signed distance of a sphere centre from the wall surface (positive inside the domain) and
// the unit normal from the wall towards the centre.
struct WallGap {
    double distance;
    Vec3 normal;
};

inline WallGap wall_gap(const Wall& w, const Vec3& x) noexcept {
    if (w.kind == Wall::Kind::plane)
        return {dot(x - w.point, w.normal), w.normal};
    Vec3 rho = x - w.point;
    rho[w.axis] = 0;
    const double r = norm(rho);
    if (r == 0) // on the axis: any radial direction is as good; the sphere cannot touch anyway
        return {w.radius, Vec3{}};
    return {w.radius - r, (-1.0 / r) * rho};
}

inline Wall plane_wall(const Vec3& point, const Vec3& inward_normal) {
    return {Wall::Kind::plane, point, (1.0 / norm(inward_normal)) * inward_normal, 2, 0, {}};
}

inline Wall cylinder_wall(const Vec3& point_on_axis, int axis, double radius) {
    return {Wall::Kind::cylinder, point_on_axis, Vec3{}, axis, radius, {}};
}

} // namespace dem::engine
