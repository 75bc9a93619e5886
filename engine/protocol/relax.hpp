// The relax stage (docs/experiments.md): steps a Simulation until its stop criteria hold for a
// number of consecutive checks, or a cap (steps, wall clock) is reached, or another thread
// cancels.
#pragma once

#include "engine/protocol/driver.hpp"
#include "engine/simulation.hpp"

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

namespace dem::engine {

// What the relax stage carries from step to step: consecutive checks that met the stop rule.
struct RelaxState {
    std::int64_t held = 0;
};

// The relax stage for drive(): the stop rule's checks every check_every steps, its end when
// they held `consecutive` times in a row.
struct Relax {
    using sample_type = Sample;

    const std::optional<StopCriteria>& stop;
    RelaxState& state;

    Vec3 vertical(const Simulation& sim) const { return sim.config().gravity; }
    Sample sample(const Simulation&, const Sample& s) const { return s; }
    std::int64_t check_period() const { return stopping() ? stop->check_every : 0; }
    bool check_due(const Simulation& sim) const {
        return stopping() && sim.step_count() % stop->check_every == 0;
    }
    void check(const Simulation&, const Observables& o) {
        state.held = stop_criteria_hold(*stop, o) ? state.held + 1 : 0;
    }
    std::optional<StageEnd> done(const Simulation&) const;
    const char* step_cap_message() const {
        return stopping() ? "step cap reached before the stop criterion"
                          : "ran the requested number of steps";
    }

private:
    bool stopping() const { return any_stop_criterion(stop); }
};

using RelaxationCallbacks = DriverCallbacks<Sample>;

struct RelaxationResult {
    StopReason reason = StopReason::max_steps;
    std::string message;
    std::int64_t steps = 0;
    double wall_seconds = 0; // including wall_seconds_before
    Sample last;
};

// Relaxes a new stage (the stop rule not yet met). `reference_by_id`:
// unwrapped initial positions by global id (displacements); the initial mean height normalises
// the height series.
RelaxationResult relax(Simulation& sim, const RunControls& controls,
                       const std::vector<Vec3>& reference_by_id, double initial_mean_height,
                       const RelaxationCallbacks& callbacks = {});

} // namespace dem::engine
