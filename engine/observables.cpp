#include "engine/observables.hpp"

#include <algorithm>
#include <cmath>

namespace dem::engine {

Vec3 up_direction(const Vec3& gravity) {
    const double g = norm(gravity);
    return g > 0 ? (-1.0 / g) * gravity : Vec3{0, 0, 1};
}

Observables measure(const Particles& p, const Vec3& gravity,
                    const std::vector<Vec3>& reference_by_id) {
    Observables o;
    const Vec3 up = up_direction(gravity);
    const double g = norm(gravity) > 0 ? norm(gravity) : 1.0;
    double height = 0, force = 0, displacement = 0;
    for (std::size_t i = 0; i < p.n_owned; ++i) {
        if (p.fixed[i])
            continue;
        ++o.n_mobile;
        const double v2 = norm2(p.velocity[i]);
        o.kinetic_translational += 0.5 * p.mass[i] * v2;
        o.kinetic_rotational += 0.5 / p.inv_inertia[i] * norm2(p.angular_velocity[i]);
        o.max_velocity = std::max(o.max_velocity, std::sqrt(v2));
        const double f = norm(p.force[i]) * p.inv_mass[i] / g;
        o.max_force = std::max(o.max_force, f);
        force += f;
        height += dot(p.position[i], up);
        if (!reference_by_id.empty()) {
            // The references are in id order, the spheres in local order: fetch a few spheres
            // ahead, so that the scattered reads of the references do not wait one by one.
            constexpr std::size_t ahead = 16;
            if (i + ahead < p.n_owned)
                __builtin_prefetch(&reference_by_id[static_cast<std::size_t>(p.id[i + ahead])]);
            const double d = norm(p.position[i] + p.wrap_offset[i] - reference_by_id[p.id[i]]);
            displacement += d;
            o.max_displacement = std::max(o.max_displacement, d);
        }
    }
    o.kinetic_energy = o.kinetic_translational + o.kinetic_rotational;
    if (o.n_mobile > 0) {
        const double n = static_cast<double>(o.n_mobile);
        o.kinetic_energy_per_sphere = o.kinetic_energy / n;
        o.mean_force = force / n;
        o.mean_height = height / n;
        o.mean_displacement = displacement / n;
    }
    return o;
}

} // namespace dem::engine
