// A finished run's result files (docs/results.md): summary.json always; result.h5 (the particles,
// the series, the stages, the analyses) and result.xdmf unless the run blew up.
#pragma once

#include "engine/protocol/driver.hpp"
#include "engine/simulation.hpp"
#include "proto/job_spec.hpp"
#include "proto/worker_protocol.hpp"
#include "server/worker/job_setup.hpp"
#include "server/worker/series.hpp"
#include "server/worker/stages.hpp"

#include <nlohmann/json.hpp>

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace dem::server {

// How the run ended: the last stage's reason and message, the steps, the wall time, the last
// sample, whether every stage ended by its own rule, and the exit status.
struct RunEnd {
    engine::StopReason reason = engine::StopReason::max_steps;
    std::string message;
    std::int64_t steps = 0;
    double wall_seconds = 0;
    engine::Sample last;
    bool completed = false;
    proto::worker::Exit exit = proto::worker::Exit::ok;
};

// The provenance written beside the results (docs/results.md, "Provenance"); nullopt: null.
struct RunProvenance {
    std::optional<std::string> job_id, sweep_id;
    std::string created_at;
    std::optional<std::string> input_name, host;
    int threads = 1;
};

struct ResultInputs {
    const std::string& out_dir;
    const proto::JobSpec& spec;
    const PreparedJob& job;
    engine::Simulation& sim; // its build buffers are released for the analyses
    const Series& series;
    const std::vector<StageRecord>& stages;
    double initial_mean_height = 0;
    const RunProvenance& provenance;
    const RunEnd& end;
};

// Writes the files (each atomically) and returns summary.json's content.
nlohmann::json write_results(const ResultInputs& in);

} // namespace dem::server
