// The tap stage (docs/experiments.md): `taps` times, the vessel (walls and fixed spheres
// together) moves through one period of a sinusoid of amplitude A = gamma g / (2 pi f)^2 against
// gravity, z(t) = A (1 - cos 2 pi f t), which starts and ends at rest with peak acceleration
// gamma g; then the packing relaxes until the stop rule holds, and the tap's packing fraction,
// mean height and contact number are recorded. The run is in the vessel's frame: the vessel
// stays, and gravity carries the frame's inertial term, g (1 + gamma cos 2 pi f t) along g,
// which for a rigid translation is the same mechanics.
#pragma once

#include "engine/protocol/relax.hpp"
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

struct TapCallbacks {
    std::function<void(const TapSample&)> on_sample; // every sample_every steps and at the end
    std::function<void(const Simulation&, double wall_seconds)> on_step; // checkpoint point
};

struct TapResult {
    StopReason reason = StopReason::max_steps;
    std::string message;
    std::string stop_reason; // "tapped", or the reason's name
    double wall_seconds = 0;
    TapSample last;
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
