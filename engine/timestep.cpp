#include "engine/timestep.hpp"

#include "engine/restitution.hpp"

#include <algorithm>

namespace dem::engine {

double expected_overlap(const TimeStepInputs& in) {
    const double collision = hertz_max_overlap(in.reference_speed, in.k_n, in.m_eff);
    return std::max({in.initial_max_overlap, in.weight_overlap, collision, 1e-6});
}

double contact_time(const TimeStepInputs& in) {
    return hertz_contact_time_at_overlap(expected_overlap(in), in.k_n, in.m_eff);
}

double default_time_step(const TimeStepInputs& in) {
    return contact_time(in) / in.safety;
}

} // namespace dem::engine

#include "engine/neighbour_list.hpp"
#include "engine/observables.hpp"

#include <cmath>
#include <limits>

namespace dem::engine {

TimeStepInputs time_step_inputs(const Particles& p, const ContactParams& c, const Vec3& gravity,
                                double reference_speed) {
    TimeStepInputs in;
    in.k_n = c.k_n;
    double m_min = std::numeric_limits<double>::max(), d_min = m_min, v_max = 0;
    double lo = m_min, hi = -m_min;
    const Vec3 up = up_direction(gravity);
    for (std::size_t i = 0; i < p.n_owned; ++i) {
        m_min = std::min(m_min, p.mass[i]);
        d_min = std::min(d_min, 2 * p.radius[i]);
        v_max = std::max(v_max, norm(p.velocity[i]));
        lo = std::min(lo, dot(p.position[i], up));
        hi = std::max(hi, dot(p.position[i], up));
    }
    if (p.n_owned == 0)
        return in;
    in.m_eff = 0.5 * m_min;
    // Largest initial overlap, from a throwaway neighbour list without skin.
    Particles copy = p;
    NeighbourList nl;
    NeighbourSettings ns;
    ns.skin = 0;
    ns.reorder_every = 0;
    rebuild_neighbours(copy, Domain{}, {}, ns, nl);
    for (std::size_t k = 0; k < nl.first.size(); ++k) {
        const std::uint32_t i = nl.first[k], j = nl.second[k];
        const double xi =
            copy.radius[i] + copy.radius[j] - norm(copy.position[i] - copy.position[j]);
        in.initial_max_overlap = std::max(in.initial_max_overlap, xi);
    }
    const double g = norm(gravity);
    in.weight_overlap = std::pow(m_min * g * (hi - lo) / c.k_n, 2.0 / 3.0);
    in.reference_speed = std::max({v_max, std::sqrt(g * d_min), reference_speed});
    if (!(in.reference_speed > 0))
        in.reference_speed = 1;
    return in;
}

} // namespace dem::engine
