// What every stage's driver shares (docs/experiments.md): the stop criteria and run controls, the
// reasons a run ends, the sample, interruptions, the clock, the caps, the next stop, and the loop
// itself, `drive`, which steps a Simulation for a stage type (Relax, Tilt, Compress, Tap) until
// its own rule ends it or a cap, a cancel, a suspend or a blow-up does.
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
    // flags (every pass of the loop: each 16 steps and each sample).
    std::int64_t suspend_at_step = std::numeric_limits<std::int64_t>::max();

    // Continuing from a checkpoint (the stage's state is its own): the wall time already spent;
    // the sample of the current step was taken before the checkpoint.
    bool resumed = false;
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

// Every criterion of `c` that is set holds for these observables.
bool stop_criteria_hold(const StopCriteria& c, const Observables& o);
// Some criterion is set (none: the stop rule never holds, the run goes to its cap).
bool any_stop_criterion(const std::optional<StopCriteria>& c);

// What ends a driver's loop before its next steps, in this order: a blow-up, a cancel, a
// suspend; nullopt when none holds. The message says why.
struct Interruption {
    StopReason reason;
    std::string message;
};
std::optional<Interruption> interruption(const Simulation& sim, const RunControls& controls);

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

// A stage's caps: the step cap reached (with `step_cap_message`), or (at steps that are multiples
// of `clock_every`) the wall-clock cap passed; nullopt while neither.
std::optional<Interruption>
stage_cap(const Simulation& sim, const RunControls& controls, double wall_seconds,
          std::int64_t clock_every,
          const char* step_cap_message = "step cap reached before the stage's end");

// A stage's end by its own rule: what it says, and its stop_reason ("avalanche", "held", ...).
struct StageEnd {
    std::string message;
    std::string stop_reason;
};

// The observables' frame of every sample: displacements from reference_by_id (unwrapped
// positions by global id), heights normalised by initial_mean_height.
struct SampleFrame {
    const std::vector<Vec3>& reference_by_id;
    double initial_mean_height = 1;
};

template <class KindSample>
struct DriverCallbacks {
    std::function<void(const KindSample&)> on_sample; // every sample_every steps and at the end
    // After the steps of each pass of the loop (at most 16 steps apart, and at every check and
    // sample step), once its checks and samples are done: a consistent point for a checkpoint.
    std::function<void(const Simulation&, double wall_seconds)> on_step;
};

// The end of a driver's run: the reason (converged: the stage's own rule), its stop_reason (the
// stage's, or the reason's name) and the last sample.
template <class KindSample>
struct DriverResult {
    StopReason reason = StopReason::max_steps;
    std::string message;
    std::string stop_reason;
    double wall_seconds = 0;
    KindSample last;
};

// The relaxation's sample inside a kind's sample (its member `sample`), or the sample itself.
inline const Sample& base_sample(const Sample& s) {
    return s;
}
template <class KindSample>
const Sample& base_sample(const KindSample& s) {
    return s.sample;
}

// A stage type supplies its sample type and, of the loop's pieces, only those it has:
//   sample_type                        its sample (engine::Sample, or one with a member `sample`)
//   Vec3 vertical(sim)                 the gravity the heights are measured along
//   sample_type sample(sim, Sample)    its quantities added to the relaxation's sample
//   std::optional<StageEnd> done(sim)  its own end
// and, where it has them:
//   void start(sim)                    once, after the first sample
//   bool loads(sim, controls)          before each pass: set its loads for the pass (false: the
//                                      loads ended the stage, no steps)
//   void advance(sim, steps)           the steps of a pass (default: sim.run_steps)
//   std::int64_t check_period()        the period of its stop-rule checks now (0: none)
//   bool check_due(sim)                after the steps: a check is due at this step
//   void check(sim, observables)       the stop rule's check
//   void observe(const sample_type&)   every sample the loop emits, in order
//   void end(sim, reason)              before the last sample
//   const char* step_cap_message()     what the step cap says
template <class Stage>
concept DriverStage = requires(Stage& stage, Simulation& sim, const Sample& s) {
    typename Stage::sample_type;
    { stage.vertical(sim) } -> std::convertible_to<Vec3>;
    { stage.sample(sim, s) } -> std::convertible_to<typename Stage::sample_type>;
    { stage.done(sim) } -> std::convertible_to<std::optional<StageEnd>>;
};

// Steps between two reads of the wall clock, the flags and the stage's loads.
inline constexpr std::int64_t driver_chunk_steps = 16;

// The loop of every stage: interruption, its own end, the caps, the loads of the pass, the steps
// to the nearest of the pass's end, a sample, a check and the cap, then the sample, the check,
// and the report (on_step). The first sample is taken at the start unless resumed (it was taken
// before the checkpoint); the last one at the end, unless suspended.
template <DriverStage Stage>
DriverResult<typename Stage::sample_type>
drive(Simulation& sim, Stage& stage, const RunControls& controls, const SampleFrame& frame,
      const DriverCallbacks<typename Stage::sample_type>& callbacks = {}) {
    using KindSample = typename Stage::sample_type;
    const DriverClock clock(controls.wall_seconds_before);
    const auto sample_now = [&] {
        return stage.sample(sim, take_sample(sim, stage.vertical(sim), frame.reference_by_id,
                                             frame.initial_mean_height, clock.seconds()));
    };

    DriverResult<KindSample> result;
    std::int64_t last_sampled = controls.resumed ? sim.step_count() : -1;
    const auto emit = [&](const KindSample& s) {
        last_sampled = base_sample(s).step;
        if constexpr (requires { stage.observe(s); })
            stage.observe(s);
        if (callbacks.on_sample)
            callbacks.on_sample(s);
    };
    const auto finish = [&](StopReason reason, std::string message, std::string stop_reason) {
        if constexpr (requires { stage.end(sim, reason); })
            stage.end(sim, reason);
        result.reason = reason;
        result.message = std::move(message);
        result.stop_reason = std::move(stop_reason);
        result.wall_seconds = clock.seconds();
        result.last = sample_now();
        if (last_sampled != base_sample(result.last).step && reason != StopReason::suspended)
            emit(result.last);
        return result;
    };
    const auto check_period = [&]() -> std::int64_t {
        if constexpr (requires { stage.check_period(); })
            return stage.check_period();
        return 0;
    };
    const char* step_cap_message = "step cap reached before the stage's end";
    if constexpr (requires { stage.step_cap_message(); })
        step_cap_message = stage.step_cap_message();

    if (!controls.resumed && sim.step_count() % controls.sample_every == 0)
        emit(sample_now());
    if constexpr (requires { stage.start(sim); })
        stage.start(sim);
    for (;;) {
        if (auto stop = interruption(sim, controls))
            return finish(stop->reason, std::move(stop->message), to_string(stop->reason));
        if (std::optional<StageEnd> end = stage.done(sim))
            return finish(StopReason::converged, std::move(end->message),
                          std::move(end->stop_reason));
        if (auto cap =
                stage_cap(sim, controls, clock.seconds(), driver_chunk_steps, step_cap_message))
            return finish(cap->reason, std::move(cap->message), to_string(cap->reason));
        if constexpr (requires { stage.loads(sim, controls); })
            if (!stage.loads(sim, controls))
                continue;

        // The steps up to the next one the loop must see (the pass's end, a sample, a check, the
        // cap) in one call, which saves a pass over the spheres a step.
        const std::int64_t now = sim.step_count();
        const std::int64_t until = next_stop(
            now, controls.max_steps, {driver_chunk_steps, controls.sample_every, check_period()});
        if constexpr (requires { stage.advance(sim, until - now); })
            stage.advance(sim, until - now);
        else
            sim.run_steps(until - now);

        bool check = false;
        if constexpr (requires { stage.check_due(sim); })
            check = stage.check_due(sim);
        const bool sampled = sim.step_count() % controls.sample_every == 0;
        if (check || sampled) {
            sim.check_finite();
            if (!sim.blow_up().empty())
                continue;
            const Sample base = take_sample(sim, stage.vertical(sim), frame.reference_by_id,
                                            frame.initial_mean_height, clock.seconds());
            if (sampled)
                emit(stage.sample(sim, base));
            if constexpr (requires { stage.check(sim, base.obs); })
                if (check)
                    stage.check(sim, base.obs);
            if (std::optional<StageEnd> end = stage.done(sim))
                return finish(StopReason::converged, std::move(end->message),
                              std::move(end->stop_reason));
        }
        if (callbacks.on_step)
            callbacks.on_step(sim, clock.seconds());
    }
}

} // namespace dem::engine
