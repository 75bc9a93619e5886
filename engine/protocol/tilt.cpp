#include "engine/protocol/tilt.hpp"

#include "engine/observables.hpp"

#include <algorithm>
#include <cmath>

namespace dem::engine {

namespace {

constexpr double pi = 3.141592653589793;
// Steps between two reads of the wall clock, the flags and the angle (as relax's loop).
constexpr std::int64_t chunk_steps = 16;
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

TiltResult tilt(Simulation& sim, const TiltSettings& settings, const RunControls& controls,
                TiltState& state, const std::vector<Vec3>& reference_by_id,
                double initial_mean_height, const TiltCallbacks& callbacks) {
    const DriverClock clock(controls.wall_seconds_before);
    const auto elapsed = [&] { return clock.seconds(); };
    auto sample = [&] {
        TiltSample t;
        Sample& s = t.sample;
        s = take_sample(sim, state.gravity0, reference_by_id, initial_mean_height, elapsed());
        t.angle = tilt_angle(settings, state.start_time, s.time);
        t.sliding_fraction = sliding_fraction(sim);
        return t;
    };
    // The avalanche and its precursors, read off each sample in order.
    auto observe = [&](const TiltSample& t) {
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
    };

    TiltResult result;
    std::int64_t last_sampled = controls.resumed ? sim.step_count() : -1;
    auto emit = [&](const TiltSample& t) {
        last_sampled = t.sample.step;
        observe(t);
        if (callbacks.on_sample)
            callbacks.on_sample(t);
    };
    auto finish = [&](StopReason reason, std::string message, std::string stop_reason) {
        result.reason = reason;
        result.message = std::move(message);
        result.stop_reason = std::move(stop_reason);
        result.wall_seconds = elapsed();
        result.last = sample();
        if (last_sampled != result.last.sample.step && reason != StopReason::suspended)
            emit(result.last);
        return result;
    };

    if (!controls.resumed && sim.step_count() % controls.sample_every == 0)
        emit(sample());
    for (;;) {
        if (auto stop = interruption(sim, controls))
            return finish(stop->reason, std::move(stop->message), to_string(stop->reason));
        if (state.avalanche_angle && sim.time() - state.avalanche_time >= settings.after_avalanche)
            return finish(StopReason::converged, "avalanche recorded", "avalanche");
        if (!state.avalanche_angle && state.reached_max_angle)
            return finish(StopReason::converged, "largest angle reached without an avalanche",
                          "max_angle");
        if (auto cap = stage_cap(sim, controls, elapsed(), chunk_steps))
            return finish(cap->reason, std::move(cap->message), to_string(cap->reason));

        // Gravity for the next steps: the angle at their start, held over at most chunk_steps.
        const double angle_now = settings.rate * (sim.time() - state.start_time);
        if (angle_now >= settings.max_angle)
            state.reached_max_angle = true;
        sim.set_gravity(
            turned_gravity(state.gravity0, settings.axis, std::min(angle_now, settings.max_angle)));

        const std::int64_t now = sim.step_count();
        const std::int64_t until =
            next_stop(now, controls.max_steps, {chunk_steps, controls.sample_every});
        sim.run_steps(until - now);
        if (sim.step_count() % controls.sample_every == 0) {
            sim.check_finite();
            if (!sim.blow_up().empty())
                continue;
            emit(sample());
        }
        if (callbacks.on_step)
            callbacks.on_step(sim, elapsed());
    }
}

} // namespace dem::engine
