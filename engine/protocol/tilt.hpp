// The tilt stage (docs/experiments.md): gravity turns about an axis normal to it at a constant
// rate, as tilting the vessel would (the vessel frame stays), until the packing avalanches or
// a largest angle is reached. Records the angle at which the kinetic energy per mobile sphere
// first exceeds a threshold (the avalanche angle), the bursts of kinetic energy before it (the
// precursors) and the fraction of contacts at the Coulomb limit.
#pragma once

#include "engine/protocol/driver.hpp"
#include "engine/simulation.hpp"

#include <cstdint>
#include <functional>
#include <optional>
#include <vector>

namespace dem::engine {

struct TiltSettings {
    Vec3 axis{1, 0, 0};    // normal to the gravity at the stage's start; right-hand rule
    double rate = 0.1;     // degrees per unit time sqrt(d/g)
    double max_angle = 60; // degrees
    double avalanche_kinetic_energy = 1e-4; // per mobile sphere
    double precursor_kinetic_energy = 1e-6; // a burst above this and back below: a precursor
    double after_avalanche = 5;             // time recorded after the avalanche angle
};

struct Precursor {
    double angle = 0;          // degrees, at the burst's peak
    double kinetic_energy = 0; // the peak, per mobile sphere
};

// Everything the stage carries from step to step, so that a checkpoint can hold it: a resumed
// stage continues bit for bit.
struct TiltState {
    std::int64_t start_step = 0;
    double start_time = 0;
    Vec3 gravity0{0, 0, -1}; // gravity when the stage began
    std::optional<double> avalanche_angle;
    double avalanche_time = 0;
    std::optional<double> sliding_fraction_before; // at the last sample before the avalanche
    double last_sliding_fraction = 0;
    bool in_burst = false;
    Precursor burst; // the running peak of the current burst
    std::vector<Precursor> precursors;
    bool reached_max_angle = false;
};

// One sample of the stage: the relaxation's sample plus the tilt's own quantities.
struct TiltSample {
    Sample sample;
    double angle = 0;            // degrees
    double sliding_fraction = 0; // of sphere-sphere contacts, |F_t| >= (1 - 1e-6) mu F_n
};

using TiltCallbacks = DriverCallbacks<TiltSample>;

// The stage's end: the reason (converged: the avalanche was recorded for after_avalanche, or
// max_angle was reached without one; else a cap, a cancel, a suspend or a blow-up), its
// stop_reason ("avalanche", "max_angle", or the reason's name) and the last sample.
using TiltResult = DriverResult<TiltSample>;

// The tilt stage for drive(): gravity for each pass from the angle at its start; the avalanche
// and its precursors read off each sample in order; its end after_avalanche after the avalanche,
// or at max_angle without one. Heights are measured along -state.gravity0, the vessel's
// vertical.
struct Tilt {
    using sample_type = TiltSample;

    const TiltSettings& settings;
    TiltState& state;

    Vec3 vertical(const Simulation&) const { return state.gravity0; }
    TiltSample sample(const Simulation& sim, const Sample& s) const;
    bool loads(Simulation& sim, const RunControls& controls);
    void observe(const TiltSample& t);
    std::optional<StageEnd> done(const Simulation& sim) const;
};

// The angle of gravity at time t of a stage that began at `start_time` (degrees).
double tilt_angle(const TiltSettings& s, double start_time, double t);
// Gravity turned by `degrees` about `axis` from `gravity0` (Rodrigues' rotation).
Vec3 turned_gravity(const Vec3& gravity0, const Vec3& axis, double degrees);
// Fraction of the sphere-sphere contacts whose tangential force is at the Coulomb limit,
// |F_t| >= (1 - 1e-6) mu F_n, in the next step's law (trial_contact_forces).
double sliding_fraction(const Simulation& sim);

// Runs the stage from `state` (a new stage: start_step, start_time and gravity0 set from the
// simulation by begin_tilt). `controls`: caps, sample cadence, cancel and suspend, as for relax
// (stop is not used).
TiltResult tilt(Simulation& sim, const TiltSettings& settings, const RunControls& controls,
                TiltState& state, const std::vector<Vec3>& reference_by_id,
                double initial_mean_height, const TiltCallbacks& callbacks = {});

// The state of a tilt that starts now.
TiltState begin_tilt(const Simulation& sim);

} // namespace dem::engine
