#include "engine/protocol/driver.hpp"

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
                                      double wall_seconds, std::int64_t clock_every,
                                      const char* step_cap_message) {
    if (sim.step_count() >= controls.max_steps)
        return Interruption{StopReason::max_steps, step_cap_message};
    if (sim.step_count() % clock_every == 0 && wall_seconds > controls.max_wall_seconds)
        return Interruption{StopReason::max_wall_seconds, "wall-clock cap reached"};
    return std::nullopt;
}

} // namespace dem::engine
