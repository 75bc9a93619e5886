// Whole-packing measurements used by the stop criteria and the time series. Sums run
// sequentially in local order, so they are the same for any thread count.
#pragma once

#include "engine/particles.hpp"

#include <cstddef>
#include <vector>

namespace dem::engine {

struct Observables {
    std::size_t n_mobile = 0;
    double kinetic_translational = 0; // sum over mobile spheres of m v^2 / 2
    double kinetic_rotational = 0;    // sum over mobile spheres of I w^2 / 2
    double kinetic_energy = 0;        // translational + rotational
    double kinetic_energy_per_sphere = 0;
    double max_velocity = 0;      // largest |v| of a mobile sphere
    double max_force = 0;         // largest |net force| / (m |g|) of a mobile sphere
    double mean_force = 0;        // mean |net force| / (m |g|) over mobile spheres
    double mean_height = 0;       // mean centre height of mobile spheres along -g
    double mean_displacement = 0; // mean |x - x0| of mobile spheres (x0: reference positions)
    double max_displacement = 0;
};

// `reference_by_id` holds each sphere's unwrapped reference (initial) position by global id;
// pass an empty vector to skip the displacements.
Observables measure(const Particles& p, const Vec3& gravity,
                    const std::vector<Vec3>& reference_by_id);

// Height of a point along -gravity (z when there is no gravity).
Vec3 up_direction(const Vec3& gravity);

} // namespace dem::engine
