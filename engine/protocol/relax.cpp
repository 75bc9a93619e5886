#include "engine/protocol/relax.hpp"

#include <algorithm>

namespace dem::engine {

const char* to_string(StopReason r) {
    switch (r) {
    case StopReason::converged:
        return "converged";
    case StopReason::max_steps:
        return "max_steps";
    case StopReason::max_wall_seconds:
        return "max_wall_seconds";
    case StopReason::cancelled:
        return "cancelled";
    case StopReason::blow_up:
        return "blow_up";
    case StopReason::suspended:
        return "suspended";
    }
    return "unknown";
}

namespace {

// Steps between two reads of the wall clock (and of the cancel and suspend flags).
constexpr std::int64_t wall_clock_every = 16;

} // namespace

bool stop_criteria_hold(const StopCriteria& c, const Observables& o) {
    if (c.kinetic_energy_per_sphere &&
        !(o.kinetic_energy_per_sphere < *c.kinetic_energy_per_sphere))
        return false;
    if (c.max_velocity && !(o.max_velocity < *c.max_velocity))
        return false;
    if (c.max_force && !(o.max_force < *c.max_force))
        return false;
    return true;
}

bool any_stop_criterion(const std::optional<StopCriteria>& c) {
    return c && (c->kinetic_energy_per_sphere || c->max_velocity || c->max_force);
}

std::optional<Interruption> interruption(const Simulation& sim, const RunControls& controls) {
    if (!sim.blow_up().empty())
        return Interruption{StopReason::blow_up, sim.blow_up()};
    if (controls.cancel && controls.cancel->load(std::memory_order_relaxed))
        return Interruption{StopReason::cancelled, "cancelled"};
    if (controls.suspend && controls.suspend->load(std::memory_order_relaxed))
        return Interruption{StopReason::suspended, "suspended for a checkpoint"};
    if (sim.step_count() >= controls.suspend_at_step)
        return Interruption{StopReason::suspended, "suspended for a checkpoint at step " +
                                                       std::to_string(sim.step_count())};
    return std::nullopt;
}

Sample take_sample(const Simulation& sim, const Vec3& gravity,
                   const std::vector<Vec3>& reference_by_id, double initial_mean_height,
                   double wall_seconds) {
    Sample s;
    s.step = sim.step_count();
    s.time = sim.time();
    s.obs = measure(sim.particles(), gravity, reference_by_id);
    s.mean_height_normalised =
        initial_mean_height != 0 ? s.obs.mean_height / initial_mean_height : 1.0;
    s.wall_seconds = wall_seconds;
    return s;
}

std::int64_t next_stop(std::int64_t now, std::int64_t cap,
                       std::initializer_list<std::int64_t> periods) {
    std::int64_t until = cap;
    for (const std::int64_t every : periods)
        if (every > 0)
            until = std::min(until, (now / every + 1) * every);
    return until;
}

std::optional<Interruption> stage_cap(const Simulation& sim, const RunControls& controls,
                                      double wall_seconds, std::int64_t clock_every) {
    if (sim.step_count() >= controls.max_steps)
        return Interruption{StopReason::max_steps, "step cap reached before the stage's end"};
    if (sim.step_count() % clock_every == 0 && wall_seconds > controls.max_wall_seconds)
        return Interruption{StopReason::max_wall_seconds, "wall-clock cap reached"};
    return std::nullopt;
}

RelaxationResult relax(Simulation& sim, const RunControls& controls,
                       const std::vector<Vec3>& reference_by_id, double initial_mean_height,
                       const RelaxationCallbacks& callbacks) {
    const DriverClock clock(controls.wall_seconds_before);
    const auto elapsed = [&] { return clock.seconds(); };
    const Vec3 g = sim.config().gravity;
    const bool stopping = any_stop_criterion(controls.stop);
    const std::int64_t check_every = stopping ? controls.stop->check_every : 0;

    auto sample = [&] {
        return take_sample(sim, g, reference_by_id, initial_mean_height, elapsed());
    };

    RelaxationResult result;
    std::int64_t held = controls.held_at_start;
    std::int64_t last_sampled = controls.resumed ? sim.step_count() : -1;
    auto emit = [&](const Sample& s) {
        last_sampled = s.step;
        if (callbacks.on_sample)
            callbacks.on_sample(s);
    };
    auto finish = [&](StopReason reason, std::string message) {
        result.reason = reason;
        result.message = std::move(message);
        result.steps = sim.step_count();
        result.wall_seconds = elapsed();
        result.held = held;
        result.last = sample();
        if (last_sampled != result.last.step && reason != StopReason::suspended)
            emit(result.last);
        return result;
    };

    if (!controls.resumed && sim.step_count() % controls.sample_every == 0)
        emit(sample());
    for (;;) {
        if (auto stop = interruption(sim, controls))
            return finish(stop->reason, std::move(stop->message));
        if (sim.step_count() >= controls.max_steps)
            return finish(StopReason::max_steps, stopping
                                                     ? "step cap reached before the stop criterion"
                                                     : "ran the requested number of steps");
        if (sim.step_count() % wall_clock_every == 0 && elapsed() > controls.max_wall_seconds)
            return finish(StopReason::max_wall_seconds, "wall-clock cap reached");

        // The steps up to the next one this loop must see (a check, a sample, the wall clock's
        // test, the cap) in one call, which saves a pass over the spheres a step. The flags above
        // are read at least every wall_clock_every steps.
        const std::int64_t now = sim.step_count();
        const std::int64_t until = next_stop(
            now, controls.max_steps, {wall_clock_every, controls.sample_every, check_every});
        sim.run_steps(until - now);
        const std::int64_t step = sim.step_count();
        const bool check = stopping && step % check_every == 0;
        const bool sampled = step % controls.sample_every == 0;
        if (check || sampled) {
            sim.check_finite();
            if (!sim.blow_up().empty())
                continue;
            const Sample s = sample();
            if (sampled)
                emit(s);
            if (check) {
                held = stop_criteria_hold(*controls.stop, s.obs) ? held + 1 : 0;
                if (held >= controls.stop->consecutive)
                    return finish(StopReason::converged, "stop criterion met");
            }
        }
        if (callbacks.on_step)
            callbacks.on_step(sim, elapsed(), held);
    }
}

} // namespace dem::engine
