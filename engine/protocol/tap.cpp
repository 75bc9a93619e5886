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

namespace {

const StopCriteria& required_stop(const RunControls& controls) {
    if (!any_stop_criterion(controls.stop))
        throw std::invalid_argument("a tap stage relaxes after each tap: it needs a stop rule");
    return *controls.stop;
}

} // namespace

Tap::Tap(const TapSettings& settings, const RunControls& controls, TapState& state)
    : settings_(&settings), stop_(&required_stop(controls)), state_(&state) {}

TapSample Tap::sample(const Simulation&, const Sample& s) const {
    const TapState& state = *state_;
    TapSample t;
    t.sample = s;
    t.tap = state.tap;
    if (state.shaking) {
        const double tau = s.time - state.shake_start;
        t.vessel_displacement = vessel_displacement(*settings_, state.gravity0, tau);
        t.vessel_acceleration = vessel_acceleration(*settings_, tau);
    }
    return t;
}

void Tap::begin_next_tap(const Simulation& sim) {
    ++state_->tap;
    state_->shaking = true;
    state_->shake_start = sim.time();
    state_->held = 0;
}

void Tap::start(Simulation& sim) {
    if (state_->tap == 0 && settings_->taps > 0)
        begin_next_tap(sim);
}

void Tap::advance(Simulation& sim, std::int64_t steps) {
    TapState& state = *state_;
    if (!state.shaking) {
        sim.run_steps(steps);
        return;
    }
    // Step by step: each force computation with the gravity of its own time.
    const double period = 1 / settings_->frequency;
    const double dt = sim.config().dt;
    for (std::int64_t k = 0; k < steps && state.shaking; ++k) {
        const double tau = sim.time() + dt - state.shake_start;
        const double a = vessel_acceleration(*settings_, tau);
        sim.set_gravity((1 + a) * state.gravity0);
        sim.run_steps(1);
        if (sim.time() - state.shake_start >= period * (1 - 1e-12)) {
            state.shaking = false; // the vessel is back, at rest: relax
            sim.set_gravity(state.gravity0);
        }
        if (!sim.blow_up().empty())
            break;
    }
}

bool Tap::check_due(const Simulation& sim) const {
    const std::int64_t step = sim.step_count();
    return !state_->shaking && step % stop_->check_every == 0 && step > state_->start_step;
}

void Tap::check(const Simulation& sim, const Observables& o) {
    TapState& state = *state_;
    state.held = stop_criteria_hold(*stop_, o) ? state.held + 1 : 0;
    if (state.held < stop_->consecutive)
        return;
    state.taps.push_back(measure_tap(sim, *settings_, state.gravity0));
    if (static_cast<std::int64_t>(state.taps.size()) < settings_->taps)
        begin_next_tap(sim);
}

std::optional<StageEnd> Tap::done(const Simulation&) const {
    if (!state_->shaking && static_cast<std::int64_t>(state_->taps.size()) >= settings_->taps)
        return StageEnd{"every tap done and relaxed", "tapped"};
    return std::nullopt;
}

void Tap::end(Simulation& sim, StopReason reason) {
    if (reason != StopReason::suspended)
        sim.set_gravity(state_->gravity0);
}

TapResult tap(Simulation& sim, const TapSettings& settings, const RunControls& controls,
              TapState& state, const std::vector<Vec3>& reference_by_id, double initial_mean_height,
              const TapCallbacks& callbacks) {
    Tap stage(settings, controls, state);
    return drive(sim, stage, controls, SampleFrame{reference_by_id, initial_mean_height},
                 callbacks);
}

} // namespace dem::engine
