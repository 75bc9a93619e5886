// A stage of a job's protocol as the worker runs and records it (docs/experiments.md): the part
// of its record that every kind shares, what a stage runs against, and how it ends. Each kind's
// own part (settings, series columns, summary members, /stages/{k} datasets, checkpoint state,
// progress quantity) is in its file of this folder, and kinds.hpp names them all.
#pragma once

#include "engine/protocol/driver.hpp"
#include "engine/setup.hpp"
#include "engine/simulation.hpp"
#include "proto/job_spec.hpp"

#include <nlohmann/json.hpp>

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

namespace dem::server {

// The columns of every stage's series (/stages/{k}/series), one row per sample of the stage.
struct StageSeries {
    std::vector<std::int64_t> step;
    std::vector<double> time, kinetic_energy, mean_height;

    void add(const engine::Sample& s);
};

// The stage's main quantity at a sample, for the job's progress: "angle", "strain", ...
struct StageQuantity {
    std::string name;
    double value = 0;
};

// What a stage runs against: the simulation, the references of the observables, the container,
// and what the job does with each sample (its series, the progress report) and at each
// consistent point (a checkpoint).
struct StageContext {
    engine::Simulation& sim;
    const std::vector<engine::Vec3>& reference;
    double initial_mean_height = 0;
    const engine::Container& container;
    double interior_margin = 4; // of the analysis (a tap's measurements)
    double fixed_shell = 0;     // fixed.boundary_distance (a piston's area)
};

// A kind's run: the context, the job's controls with the stage's cap and stop rule, and the
// hooks of each sample (after the kind has recorded its own columns) and each consistent point.
struct StageRun {
    StageContext& context;
    const engine::RunControls& controls;
    std::function<void(const engine::Sample&)> on_sample;
    std::function<void(const engine::Simulation&, double wall_seconds)> on_step;

    engine::SampleFrame frame() const { return {context.reference, context.initial_mean_height}; }
};

struct StageOutcome {
    engine::StopReason reason = engine::StopReason::max_steps;
    std::string message;
    std::string stop_reason; // the kind's own ("avalanche", "held", "tapped", ...) or the reason
    double wall_seconds = 0;
    engine::Sample last;
    // The step cap ended a stage that had nothing else to end it (a relax without a stop rule):
    // it ran as asked.
    bool ran_as_asked = false;

    template <class KindSample>
    static StageOutcome of(const engine::DriverResult<KindSample>& r) {
        return {r.reason, r.message, r.stop_reason, r.wall_seconds, engine::base_sample(r.last)};
    }
};

// Runs `stage` with engine::drive(): `record` takes each sample's kind columns, then the job's
// hook sees it.
template <class Stage, class Record>
StageOutcome drive_recorded(Stage& stage, const StageRun& run, Record&& record) {
    using KindSample = typename Stage::sample_type;
    engine::DriverCallbacks<KindSample> cb;
    cb.on_sample = [&](const KindSample& s) {
        record(s);
        run.on_sample(engine::base_sample(s));
    };
    cb.on_step = run.on_step;
    return StageOutcome::of(engine::drive(run.context.sim, stage, run.controls, run.frame(), cb));
}

// An optional number in summary.json: null when absent.
inline nlohmann::json optional_json(const std::optional<double>& v) {
    return v ? nlohmann::json(*v) : nlohmann::json(nullptr);
}

// What a kind's fraction of the job's progress reads (stage_fraction).
struct FractionInput {
    const engine::Sample& sample;
    const std::optional<StageQuantity>& quantity;
    const std::optional<proto::StopSpec>& stop;
    double& energy_peak; // the kinetic energy's peak in the stage so far (relax)
};

} // namespace dem::server
