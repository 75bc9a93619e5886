// The tap stage (docs/experiments.md): `taps` times, the vessel (walls and fixed spheres
// together) moves through one period of a sinusoid of amplitude A = gamma g / (2 pi f)^2 against
// gravity, z(t) = A (1 - cos 2 pi f t), which starts and ends at rest with peak acceleration
// gamma g; then the packing relaxes until the stop rule holds, and the tap's packing fraction,
// mean height and contact number are recorded. The run is in the vessel's frame: the vessel
// stays, and gravity carries the frame's inertial term, g (1 + gamma cos 2 pi f t) along g,
// which for a rigid translation is the same mechanics.
#pragma once

#include "engine/protocol/driver.hpp"
#include "engine/setup.hpp"
#include "engine/simulation.hpp"

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

namespace dem::engine {

struct TapSettings {
    std::int64_t taps = 1;
    double gamma = 1;     // peak acceleration of the vessel over g
    double frequency = 1; // of the sinusoid, in sqrt(g/d)
    // The per-tap measurements' interior region: the container and the margin of the analysis.
    Container container;
    double interior_margin = 4;
};

// After one tap and its relaxation (or before the first, at the stage's start).
struct TapRecord {
    std::int64_t step = 0;
    double packing_fraction = 0; // of the interior region
    double mean_height = 0;      // of the mobile spheres, along -g
    double contact_number = 0;   // sphere-sphere contacts per interior sphere
};

struct TapState {
    std::int64_t start_step = 0;
    double start_time = 0;
    Vec3 gravity0{0, 0, -1};
    std::int64_t tap = 0;        // taps begun so far (the current one while shaking or relaxing)
    bool shaking = false;        // the current tap's period is under way
    double shake_start = 0;      // its start time
    std::int64_t held = 0;       // consecutive checks of the stop rule met while relaxing
    TapRecord before;            // at the stage's start
    std::vector<TapRecord> taps; // one per tap completed
};

struct TapSample {
    Sample sample;
    std::int64_t tap = 0;           // the tap under way (1-based; 0 before the first)
    double vessel_displacement = 0; // z(t) of the vessel in the laboratory, in d
    double vessel_acceleration = 0; // z''(t), in g
};

using TapCallbacks = DriverCallbacks<TapSample>;
// stop_reason: "tapped", or the reason's name.
using TapResult = DriverResult<TapSample>;

// The tap stage for drive(): step by step while the vessel shakes (each force computation with
// the gravity of its own time), then the relaxation to the stop rule, each tap's measurements,
// the next tap; at its end gravity is the stage's start's again.
class Tap {
public:
    using sample_type = TapSample;

    // `controls.stop`: the relaxation after each tap (required: throws std::invalid_argument
    // when it has no criterion).
    Tap(const TapSettings& settings, const RunControls& controls, TapState& state);

    Vec3 vertical(const Simulation&) const { return state_->gravity0; }
    TapSample sample(const Simulation& sim, const Sample& s) const;
    void start(Simulation& sim);
    void advance(Simulation& sim, std::int64_t steps);
    std::int64_t check_period() const { return state_->shaking ? 0 : stop_->check_every; }
    bool check_due(const Simulation& sim) const;
    void check(const Simulation& sim, const Observables& o);
    std::optional<StageEnd> done(const Simulation& sim) const;
    void end(Simulation& sim, StopReason reason);

private:
    void begin_next_tap(const Simulation& sim);

    const TapSettings* settings_;
    const StopCriteria* stop_;
    TapState* state_;
};

// The per-tap measurements of the current state.
TapRecord measure_tap(const Simulation& sim, const TapSettings& settings, const Vec3& gravity0);

// The state of a tap stage that starts now (throws std::invalid_argument without gravity).
TapState begin_tap(const Simulation& sim, const TapSettings& settings);

// Runs the stage from `state`. `controls.stop`: the relaxation after each tap (required: throws
// std::invalid_argument when it has no criterion).
TapResult tap(Simulation& sim, const TapSettings& settings, const RunControls& controls,
              TapState& state, const std::vector<Vec3>& reference_by_id, double initial_mean_height,
              const TapCallbacks& callbacks = {});

} // namespace dem::engine
