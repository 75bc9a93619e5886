#include "engine/protocol/tilt.hpp"

#include "engine/observables.hpp"

#include <algorithm>
#include <cmath>

namespace dem::engine {

namespace {

constexpr double pi = 3.141592653589793;
// The relative tolerance of "at the Coulomb limit".
constexpr double sliding_tolerance = 1e-6;

} // namespace

double tilt_angle(const TiltSettings& s, double start_time, double t) {
    return std::min(s.rate * (t - start_time), s.max_angle);
}

Vec3 turned_gravity(const Vec3& gravity0, const Vec3& axis, double degrees) {
    const Vec3 k = (1.0 / norm(axis)) * axis;
    const double a = degrees * pi / 180.0;
    const double c = std::cos(a), s = std::sin(a);
    return c * gravity0 + s * cross(k, gravity0) + ((1 - c) * dot(k, gravity0)) * k;
}

double sliding_fraction(const Simulation& sim) {
    const ContactForceList forces = sim.trial_contact_forces();
    const Particles& p = sim.particles();
    const double mu = sim.config().contact.mu;
    std::size_t contacts = 0, sliding = 0;
    for (const PairContactForce& c : forces.pairs) {
        const Vec3 d = p.position[c.first] - p.position[c.second];
        const double r = norm(d);
        if (!(r > 0))
            continue;
        const Vec3 n = (1.0 / r) * d;
        const double f_n = dot(c.force, n);
        if (!(f_n > 0))
            continue;
        ++contacts;
        const double f_t = norm(c.force - f_n * n);
        if (f_t >= (1 - sliding_tolerance) * mu * f_n)
            ++sliding;
    }
    return contacts > 0 ? static_cast<double>(sliding) / static_cast<double>(contacts) : 0.0;
}

TiltState begin_tilt(const Simulation& sim) {
    TiltState s;
    s.start_step = sim.step_count();
    s.start_time = sim.time();
    s.gravity0 = sim.config().gravity;
    return s;
}

TiltSample Tilt::sample(const Simulation& sim, const Sample& s) const {
    TiltSample t;
    t.sample = s;
    t.angle = tilt_angle(settings, state.start_time, s.time);
    t.sliding_fraction = sliding_fraction(sim);
    return t;
}

bool Tilt::loads(Simulation& sim, const RunControls&) {
    // Gravity for the next steps: the angle at their start, held over the pass.
    const double angle_now = settings.rate * (sim.time() - state.start_time);
    if (angle_now >= settings.max_angle)
        state.reached_max_angle = true;
    sim.set_gravity(
        turned_gravity(state.gravity0, settings.axis, std::min(angle_now, settings.max_angle)));
    return true;
}

void Tilt::observe(const TiltSample& t) {
    if (state.avalanche_angle)
        return;
    const double e = t.sample.obs.kinetic_energy_per_sphere;
    if (e > settings.avalanche_kinetic_energy) {
        state.avalanche_angle = t.angle;
        state.avalanche_time = t.sample.time;
        state.sliding_fraction_before =
            t.sample.step > state.start_step ? state.last_sliding_fraction : t.sliding_fraction;
        state.in_burst = false; // a burst that grows into the avalanche is part of it
        return;
    }
    state.last_sliding_fraction = t.sliding_fraction;
    if (e > settings.precursor_kinetic_energy) {
        if (!state.in_burst || e > state.burst.kinetic_energy)
            state.burst = {t.angle, e};
        state.in_burst = true;
    } else if (state.in_burst) {
        state.precursors.push_back(state.burst);
        state.in_burst = false;
    }
}

std::optional<StageEnd> Tilt::done(const Simulation& sim) const {
    if (state.avalanche_angle && sim.time() - state.avalanche_time >= settings.after_avalanche)
        return StageEnd{"avalanche recorded", "avalanche"};
    if (!state.avalanche_angle && state.reached_max_angle)
        return StageEnd{"largest angle reached without an avalanche", "max_angle"};
    return std::nullopt;
}

TiltResult tilt(Simulation& sim, const TiltSettings& settings, const RunControls& controls,
                TiltState& state, const std::vector<Vec3>& reference_by_id,
                double initial_mean_height, const TiltCallbacks& callbacks) {
    Tilt stage{settings, state};
    return drive(sim, stage, controls, SampleFrame{reference_by_id, initial_mean_height},
                 callbacks);
}

} // namespace dem::engine
