// From a packing in reduced units and a container description to the pieces of a Simulation:
// the container's walls and periodic box, the fixed spheres, and the containers' defaults fitted
// to the packing when the user leaves them out.
#pragma once

#include "engine/boundaries.hpp"
#include "engine/particles.hpp"

#include <array>
#include <cstdint>
#include <optional>
#include <variant>
#include <vector>

namespace dem::engine {

// Inner side of a cylinder along `axis`, a flat bottom at coordinate `bottom` along the axis,
// an optional lid at `top`; the top is open when absent.
struct CylinderContainer {
    int axis = 2;
    Vec3 center; // a point on the axis (its axis coordinate is ignored)
    double radius = 1;
    double bottom = 0;
    std::optional<double> top;
    bool walls = true;
};

// Axis-aligned box; walls on the faces of the non-periodic axes.
struct BoxContainer {
    Vec3 lo, hi;
    std::array<bool, 3> periodic{false, false, false};
    bool walls = true;
};

using Container = std::variant<CylinderContainer, BoxContainer>;

// The smallest cylinder along `axis`, centred on the bounding box, that holds every sphere, with
// its bottom under the lowest sphere; given values are kept.
CylinderContainer fit_cylinder(const std::vector<Vec3>& x, const std::vector<double>& diameters,
                               int axis, std::optional<Vec3> center, std::optional<double> radius,
                               std::optional<double> bottom);
// The bounding box of the spheres (surfaces), for the values not given.
BoxContainer fit_box(const std::vector<Vec3>& x, const std::vector<double>& diameters,
                     std::optional<Vec3> lo, std::optional<Vec3> hi, std::array<bool, 3> periodic);

std::vector<Wall> make_walls(const Container& c);
Domain make_domain(const Container& c);

// Spheres whose centre lies within `distance` of the side wall or the bottom (the top stays
// open; for a box: the faces of non-periodic axes but the one gravity points away from), plus
// the listed indices.
std::vector<std::uint8_t> select_fixed(const std::vector<Vec3>& x, const Container& c,
                                       double distance, const std::vector<std::size_t>& indices,
                                       const Vec3& gravity);

// Owned spheres with ids 0..N-1 in input order.
Particles make_particles(const std::vector<Vec3>& x, const std::vector<double>& diameters,
                         const std::vector<std::uint8_t>& fixed);

} // namespace dem::engine
