// The relaxation driver: steps a Simulation until a stop criterion holds for a number of
// consecutive checks, or a cap (steps, wall clock) is reached, or another thread cancels.
#pragma once

#include "engine/observables.hpp"
#include "engine/simulation.hpp"

#include <atomic>
#include <chrono>
#include <cstdint>
#include <functional>
#include <initializer_list>
#include <limits>
#include <optional>
#include <string>
#include <vector>

namespace dem::engine {

// Every criterion given must hold at once; an absent one is not checked.
struct StopCriteria {
    std::optional<double> kinetic_energy_per_sphere = 1e-8; // translational + rotational
    std::optional<double> max_velocity;
    std::optional<double> max_force; // in units of the sphere's weight m g
    std::int64_t check_every = 100;
    std::int64_t consecutive = 10;
};

struct RunControls {
    std::int64_t max_steps = 2'000'000; // total steps, counted from step 0
    double max_wall_seconds = 86400;
    std::optional<StopCriteria> stop = StopCriteria{}; // none: run exactly max_steps steps
    std::int64_t sample_every = 100;
    const std::atomic<bool>* cancel = nullptr;  // set by another thread to stop early
    const std::atomic<bool>* suspend = nullptr; // stop for a checkpoint (no final sample)
    // Also stop for a checkpoint once the step count reaches this, at the first look at the
    // flags (every pass of a driver's loop: each 16 steps of a relax stage and each sample).
    std::int64_t suspend_at_step = std::numeric_limits<std::int64_t>::max();

    // Continuing from a checkpoint: the state of the stop rule and the wall time already spent;
    // the sample of the current step was taken before the checkpoint.
    bool resumed = false;
    std::int64_t held_at_start = 0;
    double wall_seconds_before = 0;
};

enum class StopReason { converged, max_steps, max_wall_seconds, cancelled, blow_up, suspended };
const char* to_string(StopReason r);

struct Sample {
    std::int64_t step = 0;
    double time = 0;
    Observables obs;
    double mean_height_normalised = 1;
    double wall_seconds = 0;
};

struct RelaxationCallbacks {
    std::function<void(const Sample&)> on_sample; // every sample_every steps and at the end
    // After the steps of each pass of the loop (at most 16 steps apart, and at every check and
    // sample step), once its checks and samples are done: a consistent point for a checkpoint.
    // `held`: consecutive checks that met the stop rule so far.
    std::function<void(const Simulation&, double wall_seconds, std::int64_t held)> on_step;
};

struct RelaxationResult {
    StopReason reason = StopReason::max_steps;
    std::string message;
    std::int64_t steps = 0;
    double wall_seconds = 0; // including wall_seconds_before
    std::int64_t held = 0;   // stop-rule state at the end (for a checkpoint when suspended)
    Sample last;
};

// Every criterion of `c` that is set holds for these observables.
bool stop_criteria_hold(const StopCriteria& c, const Observables& o);
// Some criterion is set (none: the stop rule never holds, the run goes to its cap).
bool any_stop_criterion(const std::optional<StopCriteria>& c);

// What ends any driver's loop before its next steps, in this order: a blow-up, a cancel, a
// suspend; nullopt when none holds. The message says why.
struct Interruption {
    StopReason reason;
    std::string message;
};
std::optional<Interruption> interruption(const Simulation& sim, const RunControls& controls);

// The pieces every driver's loop shares (relax and the stages of engine/protocol).

// Wall seconds of a driver's run, those before a resume included.
class DriverClock {
public:
    explicit DriverClock(double seconds_before) : before_(seconds_before) {}
    double seconds() const {
        return before_ +
               std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
    }

private:
    double before_;
    std::chrono::steady_clock::time_point start_ = std::chrono::steady_clock::now();
};

// A sample of the state: step, time, the observables (heights along -gravity, displacements from
// reference_by_id) and the height normalised by initial_mean_height.
Sample take_sample(const Simulation& sim, const Vec3& gravity,
                   const std::vector<Vec3>& reference_by_id, double initial_mean_height,
                   double wall_seconds);

// The step a driver runs to next: the next multiple of each period after `now` (0: none), at
// most `cap`.
std::int64_t next_stop(std::int64_t now, std::int64_t cap,
                       std::initializer_list<std::int64_t> periods);

// A stage's caps: the step cap reached, or (at steps that are multiples of `clock_every`) the
// wall-clock cap passed; nullopt while neither.
std::optional<Interruption> stage_cap(const Simulation& sim, const RunControls& controls,
                                      double wall_seconds, std::int64_t clock_every);

// `reference_by_id`: unwrapped initial positions by global id (displacements, and the initial mean
// height that normalises the height series is `initial_mean_height`).
RelaxationResult relax(Simulation& sim, const RunControls& controls,
                       const std::vector<Vec3>& reference_by_id, double initial_mean_height,
                       const RelaxationCallbacks& callbacks = {});

} // namespace dem::engine
