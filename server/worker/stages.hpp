// The stages of a job's protocol as the worker runs and records them (docs/experiments.md): the
// record of a stage (the common part, and its kind's own, stages/<kind>.hpp), and the dispatch to
// its kind: its start and run, its share of the job's progress, its object in summary.json
// ("stages"), /stages/{k} in result.h5, and its place in a checkpoint. Each function visits the
// kind once; no kind is named here.
#pragma once

#include "engine/protocol/driver.hpp"
#include "proto/job_spec.hpp"
#include "proto/worker_protocol.hpp"
#include "server/h5/h5_file.hpp"
#include "server/worker/stages/kinds.hpp"
#include "server/worker/stages/stage_record.hpp"

#include <nlohmann/json.hpp>

#include <cstdint>
#include <functional>
#include <istream>
#include <optional>
#include <ostream>
#include <string>
#include <string_view>
#include <vector>

namespace dem::server {

struct StageRecord {
    bool started = false;
    bool ended = false;
    std::string name;
    std::int64_t start_step = 0, end_step = 0;
    std::string stop_reason;
    double mean_displacement = 0, max_displacement = 0; // mobile spheres, stage start to end
    std::vector<engine::Vec3> start_position;           // by id, unwrapped
    std::vector<engine::Vec3> final_position;           // by id, at the stage's end
    StageSeries series;
    KindRecord own; // the kind's own part: its state and its series columns
};

// A record of the stage's kind, not started.
StageRecord make_stage_record(const proto::StageSpec& stage);
// Its kind's name in specs ("relax", "tilt", ...).
std::string_view kind_name(const StageRecord& record);

// The kind's state at the stage's start (a tilt notes gravity, a piston is placed, ...).
void begin_stage(const proto::StageSpec& stage, StageRecord& record, StageContext& context);

// What the job does with each sample of a stage (with the stage's progress: its index, kind,
// name and main quantity) and at each consistent point.
struct StageHooks {
    std::function<void(const engine::Sample&, const proto::worker::StageProgress&)> on_sample;
    std::function<void(const engine::Simulation&, double wall_seconds)> on_step;
};

// Runs the stage until its own end, a cap, a cancel, a suspend or a blow-up. `controls`: the
// job's, with the stage's cap as max_steps and its stop rule.
StageOutcome run_stage(const proto::StageSpec& stage, std::size_t index, StageRecord& record,
                       StageContext& context, const engine::RunControls& controls,
                       const StageHooks& hooks);

// The progress of a stage in [0, 1] at a sample: its kind's estimate (stages/<kind>.hpp), with
// `steps_fraction` (steps over the stage's cap) as the floor. `energy_peak`: kept by the caller
// through the stage.
double stage_fraction(const proto::StageSpec& stage, const StageRecord& record,
                      const engine::Sample& sample, const std::optional<proto::StopSpec>& stop,
                      double steps_fraction, double& energy_peak);

// The stage's progress at its last sample, for the report of the job's end.
proto::worker::StageProgress stage_progress(const proto::StageSpec& stage, std::size_t index,
                                            const StageRecord& record);

// The stage's object in summary.json: kind, name, steps, stop_reason, the displacements, and
// its kind's outcome (docs/experiments.md).
nlohmann::json stage_summary(const StageRecord& record);

// /stages/{k}: attributes kind, name and stop_reason, series/*, final/position.
void write_stage(H5File& h5, std::size_t k, const StageRecord& record);

// The records in a checkpoint (same build, same machine kind): the stage running, then each
// record's common part and its kind's own state. load_stages reads into records made for the
// job's protocol and refuses one whose kind is not the protocol's.
void save_stages(std::ostream& out, const std::vector<StageRecord>& stages, std::size_t current);
std::size_t load_stages(std::istream& in, std::vector<StageRecord>& stages);

} // namespace dem::server
