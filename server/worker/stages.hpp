// The stages of a job's protocol as the worker runs and records them (docs/experiments.md):
// each kind's settings from the spec, how it starts and runs (engine/protocol), its series, its
// outcome, its share of the job's progress, where it goes in result.h5 (/stages/{k}) and
// summary.json ("stages"), and its place in a checkpoint. A kind is one alternative of
// proto::StageSpec::kind; every function here visits it.
#pragma once

#include "engine/protocol/compress.hpp"
#include "engine/protocol/tap.hpp"
#include "engine/protocol/tilt.hpp"
#include "engine/protocol/relax.hpp"
#include "engine/setup.hpp"
#include "proto/job_spec.hpp"
#include "proto/worker_protocol.hpp"
#include "server/h5/h5_file.hpp"

#include <nlohmann/json.hpp>

#include <cstdint>
#include <functional>
#include <istream>
#include <ostream>
#include <string>
#include <vector>

namespace dem::server {

// One row per sample of the stage; a kind's own columns are empty for the others.
struct StageSeries {
    std::vector<std::int64_t> step;
    std::vector<double> time, kinetic_energy, mean_height;
    std::vector<double> angle, sliding_fraction;                          // tilt
    std::vector<double> strain, stress, packing_fraction, contact_number; // compress
    std::vector<double> stress_tensor; // compress: 6 a row (xx, yy, zz, yz, xz, xy)
    std::vector<std::int64_t> tap;     // tap: the tap under way
    std::vector<double> vessel_displacement, vessel_acceleration; // tap

    void add(const engine::Sample& s);
    void add(const engine::TiltSample& s);
    void add(const engine::CompressSample& s);
    void add(const engine::TapSample& s);
};

struct StageRecord {
    bool started = false;
    bool ended = false;
    std::string kind, name;
    std::int64_t start_step = 0, end_step = 0;
    std::string stop_reason;
    double mean_displacement = 0, max_displacement = 0; // mobile spheres, stage start to end
    std::vector<engine::Vec3> start_position;           // by id, unwrapped
    std::vector<engine::Vec3> final_position;           // by id, at the stage's end
    StageSeries series;
    // The state of the stage's own kind (the others stay default).
    engine::TiltState tilt;
    engine::CompressState compress;
    engine::TapState tap;
};

// What a stage runs against: the simulation, the job's controls (the stage's cap and stop
// already set), the references of the observables, the container, and what to do with each
// sample (the stage's main quantity in `progress`) and at each consistent point (a checkpoint).
struct StageContext {
    engine::Simulation& sim;
    const std::vector<engine::Vec3>& reference;
    double initial_mean_height = 0;
    const engine::Container& container;
    double interior_margin = 4; // of the analysis (a tap's measurements)
    double fixed_shell = 0;     // fixed.boundary_distance (a piston's area)
    std::function<void(const engine::Sample&, const proto::worker::StageProgress& progress)>
        on_sample;
    std::function<void(const engine::Simulation&, double wall_seconds, std::int64_t held)> on_step;
};

struct StageOutcome {
    engine::StopReason reason = engine::StopReason::max_steps;
    std::string message;
    std::string stop_reason; // the kind's own ("avalanche", "held", "tapped", ...) or the reason
    double wall_seconds = 0;
    std::int64_t held = 0; // relax: the stop rule's state, for a checkpoint
    engine::Sample last;
};

// The kind's state at the stage's start (a tilt notes gravity, a piston is placed, ...).
void begin_stage(const proto::StageSpec& stage, StageRecord& record, StageContext& context);

// Runs the stage until its own end, a cap, a cancel, a suspend or a blow-up. `controls`: the
// job's, with the stage's cap as max_steps and its stop rule (relax, compress, tap).
StageOutcome run_stage(const proto::StageSpec& stage, std::size_t index, StageRecord& record,
                       StageContext& context, const engine::RunControls& controls);

// The progress of a stage in [0, 1] at a sample: relax by the kinetic energy's way from its
// peak (`energy_peak`, kept by the caller) down to the stop threshold on a log scale; tilt by
// its angle; compress by its strain or stress towards the target, then the hold and the
// unloading; tap by its taps. `steps_fraction` (steps over the stage's cap) is the floor.
double stage_fraction(const proto::StageSpec& stage, const StageRecord& record,
                      const engine::Sample& sample, const proto::worker::StageProgress& progress,
                      const std::optional<proto::StopSpec>& stop, double steps_fraction,
                      double& energy_peak);

// The stage's main quantity of its last sample, for the progress report of the job's end.
proto::worker::StageProgress last_progress(const proto::StageSpec& stage, std::size_t index,
                                           const StageRecord& record);

// The stage's object in summary.json: kind, name, steps, stop_reason, the displacements, and
// its kind's outcome (docs/experiments.md).
nlohmann::json stage_summary(const StageRecord& s);

// /stages/{k}: attributes kind, name and stop_reason, series/*, final/position.
void write_stage(H5File& h5, std::size_t k, const StageRecord& s);

// The records in a checkpoint (same build, same machine kind).
void save_stages(std::ostream& out, const std::vector<StageRecord>& stages, std::size_t current);
std::size_t load_stages(std::istream& in, std::vector<StageRecord>& stages);

} // namespace dem::server
