// Default time step: a fraction of the Hertz contact time at the overlap the run is expected to
// see, dt = t_c(xi_expected) / safety with t_c = 3.2906 sqrt(m_eff / k_n) xi^{-1/4}
// (see restitution.hpp). The expected overlap is the largest of: the largest overlap in the
// initial packing, the static overlap under the weight of the packing's height of spheres,
// (m g H / k_n)^{2/3}, and the maximum overlap of a collision at the reference speed.
#pragma once

namespace dem::engine {

inline constexpr double default_dt_safety = 40.0;

struct TimeStepInputs {
    double k_n = 1e5;
    double m_eff = 0.5;             // of the smallest pair (two spheres of the smallest diameter)
    double initial_max_overlap = 0; // in d
    double weight_overlap = 0;      // (m g H / k_n)^{2/3}
    double reference_speed = 1;     // largest impact speed expected (sqrt(g d) by default)
    double safety = default_dt_safety;
};

// The overlap the run is expected to see (the largest of the three above, at least 1e-6 d),
// the Hertz contact time there, and the default step, that time over the safety factor.
double expected_overlap(const TimeStepInputs& in);
double contact_time(const TimeStepInputs& in);
double default_time_step(const TimeStepInputs& in);

// A time step resolves the contact when it is a normal positive number and the contact time is
// at least this many steps; fewer and the run is not a simulation of the law.
inline constexpr double min_steps_per_contact = 5.0;
// Below this (a billion steps per unit time sqrt(d/g)) no run reaches a unit of time within the
// step caps: nothing falls, and a stop criterion would hold at once without meaning anything.
inline constexpr double min_time_step = 1e-9;

} // namespace dem::engine

#include "engine/contact_law.hpp"
#include "engine/particles.hpp"

namespace dem::engine {

// The inputs above read off a packing: smallest pair mass, its largest initial overlap, its
// height along -gravity, and the reference speed max(largest initial speed, sqrt(|g| d_min),
// given).
TimeStepInputs time_step_inputs(const Particles& p, const ContactParams& c, const Vec3& gravity,
                                double reference_speed = 0);

} // namespace dem::engine
