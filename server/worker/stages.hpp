// The stages of a job's protocol as the worker records them (docs/experiments.md): each
// stage's own series, its start and end, its outcome, and where they go in result.h5
// (/stages/{k}) and summary.json ("stages"); and their place in a checkpoint.
#pragma once

#include "engine/protocol/tilt.hpp"
#include "engine/relaxation.hpp"
#include "proto/job_spec.hpp"
#include "server/worker/h5_file.hpp"

#include <nlohmann/json.hpp>

#include <cstdint>
#include <istream>
#include <ostream>
#include <string>
#include <vector>

namespace dem::server {

// One row per sample of the stage; the tilt columns are empty for other kinds.
struct StageSeries {
    std::vector<std::int64_t> step;
    std::vector<double> time, kinetic_energy, mean_height, angle, sliding_fraction;

    void add(const engine::Sample& s);
    void add(const engine::TiltSample& s);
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
    engine::TiltState tilt; // tilt stages
};

engine::TiltSettings tilt_settings(const proto::TiltStage& t);

// The stage's object in summary.json: kind, name, steps, stop_reason, the displacements, and
// for a tilt avalanche_angle, sliding_fraction_before and precursors.
nlohmann::json stage_summary(const StageRecord& s);

// /stages/{k}: attributes kind and name, series/*, final/position.
void write_stage(H5File& h5, std::size_t k, const StageRecord& s);

// The records in a checkpoint (same build, same machine kind).
void save_stages(std::ostream& out, const std::vector<StageRecord>& stages, std::size_t current);
std::size_t load_stages(std::istream& in, std::vector<StageRecord>& stages);

} // namespace dem::server
