#include "engine/protocol/tap.hpp"

#include "engine/analysis/contacts.hpp"
#include "engine/analysis/packing_fraction.hpp"
#include "engine/analysis/region.hpp"
#include "engine/observables.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace dem::engine {

namespace {

constexpr double pi = 3.141592653589793;
// Steps between two reads of the wall clock and the flags (as relax's loop).
constexpr std::int64_t chunk_steps = 16;

double omega(const TapSettings& s) {
    return 2 * pi * s.frequency;
}

// The vessel's acceleration along the vertical at time tau into a tap, in g: z''/g for
// z = A (1 - cos w tau), A = gamma g / w^2; zero outside the period.
double vessel_acceleration(const TapSettings& s, double tau) {
    return tau >= 0 && tau < 1 / s.frequency ? s.gamma * std::cos(omega(s) * tau) : 0.0;
}

double vessel_displacement(const TapSettings& s, const Vec3& gravity0, double tau) {
    if (!(tau >= 0 && tau < 1 / s.frequency))
        return 0;
    const double w = omega(s);
    return s.gamma * norm(gravity0) / (w * w) * (1 - std::cos(w * tau));
}

} // namespace

TapRecord measure_tap(const Simulation& sim, const TapSettings& settings, const Vec3& gravity0) {
    namespace an = analysis;
    const Particles& p = sim.particles();
    const std::size_t n = p.n_owned;
    const std::vector<Vec3> x(p.position.begin(), p.position.begin() + static_cast<long>(n));
    const std::vector<double> r(p.radius.begin(), p.radius.begin() + static_cast<long>(n));
    const std::vector<std::uint8_t> fixed(p.fixed.begin(), p.fixed.begin() + static_cast<long>(n));
    const an::PackingView view{x, r, fixed};
    const an::Interior inner =
        an::interior(view, settings.container, settings.interior_margin, gravity0);
    const an::ContactList contacts = an::find_contacts(view, settings.container);
    TapRecord t;
    t.step = sim.step_count();
    t.packing_fraction = an::packing_fraction(view, inner.region).fraction;
    t.contact_number = an::coordination(view, contacts, inner.mask).mean_interior;
    t.mean_height = measure(p, gravity0, {}).mean_height;
    return t;
}

TapState begin_tap(const Simulation& sim, const TapSettings& settings) {
    TapState st;
    st.start_step = sim.step_count();
    st.start_time = sim.time();
    st.gravity0 = sim.config().gravity;
    if (!(norm(st.gravity0) > 0))
        throw std::invalid_argument("a tap moves the vessel against gravity, and there is none");
    st.before = measure_tap(sim, settings, st.gravity0);
    return st;
}

TapResult tap(Simulation& sim, const TapSettings& settings, const RunControls& controls,
              TapState& state, const std::vector<Vec3>& reference_by_id, double initial_mean_height,
              const TapCallbacks& callbacks) {
    if (!any_stop_criterion(controls.stop))
        throw std::invalid_argument("a tap stage relaxes after each tap: it needs a stop rule");
    const DriverClock clock(controls.wall_seconds_before);
    const auto elapsed = [&] { return clock.seconds(); };
    const StopCriteria& stop = *controls.stop;
    const double period = 1 / settings.frequency;
    const double dt = sim.config().dt;

    auto sample = [&] {
        TapSample t;
        Sample& s = t.sample;
        s = take_sample(sim, state.gravity0, reference_by_id, initial_mean_height, elapsed());
        t.tap = state.tap;
        if (state.shaking) {
            const double tau = s.time - state.shake_start;
            t.vessel_displacement = vessel_displacement(settings, state.gravity0, tau);
            t.vessel_acceleration = vessel_acceleration(settings, tau);
        }
        return t;
    };

    TapResult result;
    std::int64_t last_sampled = controls.resumed ? sim.step_count() : -1;
    auto emit = [&](const TapSample& t) {
        last_sampled = t.sample.step;
        if (callbacks.on_sample)
            callbacks.on_sample(t);
    };
    auto finish = [&](StopReason reason, std::string message, std::string stop_reason) {
        if (reason != StopReason::suspended)
            sim.set_gravity(state.gravity0);
        result.reason = reason;
        result.message = std::move(message);
        result.stop_reason = std::move(stop_reason);
        result.wall_seconds = elapsed();
        result.last = sample();
        if (last_sampled != result.last.sample.step && reason != StopReason::suspended)
            emit(result.last);
        return result;
    };
    auto begin_next_tap = [&] {
        ++state.tap;
        state.shaking = true;
        state.shake_start = sim.time();
        state.held = 0;
    };

    if (!controls.resumed && sim.step_count() % controls.sample_every == 0)
        emit(sample());
    if (state.tap == 0 && settings.taps > 0)
        begin_next_tap();
    for (;;) {
        if (auto stop_now = interruption(sim, controls))
            return finish(stop_now->reason, std::move(stop_now->message),
                          to_string(stop_now->reason));
        if (!state.shaking && static_cast<std::int64_t>(state.taps.size()) >= settings.taps)
            return finish(StopReason::converged, "every tap done and relaxed", "tapped");
        if (auto cap = stage_cap(sim, controls, elapsed(), chunk_steps))
            return finish(cap->reason, std::move(cap->message), to_string(cap->reason));

        const std::int64_t now = sim.step_count();
        const std::int64_t until =
            next_stop(now, controls.max_steps,
                      {chunk_steps, controls.sample_every, state.shaking ? 0 : stop.check_every});
        if (state.shaking) {
            // Step by step: each force computation with the gravity of its own time.
            for (std::int64_t k = now; k < until && state.shaking; ++k) {
                const double tau = sim.time() + dt - state.shake_start;
                const double a = vessel_acceleration(settings, tau);
                sim.set_gravity((1 + a) * state.gravity0);
                sim.run_steps(1);
                if (sim.time() - state.shake_start >= period * (1 - 1e-12)) {
                    state.shaking = false; // the vessel is back, at rest: relax
                    sim.set_gravity(state.gravity0);
                }
                if (!sim.blow_up().empty())
                    break;
            }
        } else {
            sim.run_steps(until - now);
        }
        const std::int64_t step = sim.step_count();
        const bool check =
            !state.shaking && step % stop.check_every == 0 && step > state.start_step;
        const bool sampled = step % controls.sample_every == 0;
        if (check || sampled) {
            sim.check_finite();
            if (!sim.blow_up().empty())
                continue;
            const TapSample s = sample();
            if (sampled)
                emit(s);
            if (check && !state.shaking) {
                state.held = stop_criteria_hold(stop, s.sample.obs) ? state.held + 1 : 0;
                if (state.held >= stop.consecutive) {
                    state.taps.push_back(measure_tap(sim, settings, state.gravity0));
                    if (static_cast<std::int64_t>(state.taps.size()) < settings.taps)
                        begin_next_tap();
                }
            }
        }
        if (callbacks.on_step)
            callbacks.on_step(sim, elapsed());
    }
}

} // namespace dem::engine
