#include "engine/protocol/relax.hpp"

namespace dem::engine {

std::optional<StageEnd> Relax::done(const Simulation&) const {
    if (stopping() && state.held >= stop->consecutive)
        return StageEnd{"stop criterion met", to_string(StopReason::converged)};
    return std::nullopt;
}

RelaxationResult relax(Simulation& sim, const RunControls& controls,
                       const std::vector<Vec3>& reference_by_id, double initial_mean_height,
                       const RelaxationCallbacks& callbacks) {
    RelaxState state;
    Relax stage{controls.stop, state};
    const DriverResult<Sample> r =
        drive(sim, stage, controls, SampleFrame{reference_by_id, initial_mean_height}, callbacks);
    return {r.reason, r.message, sim.step_count(), r.wall_seconds, r.last};
}

} // namespace dem::engine
