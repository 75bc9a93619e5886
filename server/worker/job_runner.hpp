// Runs one prepared job to its end and writes its result files into a folder:
// result.h5, summary.json and log.txt (docs/results.md). Result files are written however the run
// ends (converged, step or wall-clock cap, cancelled); a numerical blow-up writes summary.json
// with the error and log.txt, never result.h5.
#pragma once

#include "proto/job_spec.hpp"
#include "proto/worker_protocol.hpp"
#include "server/worker/job_setup.hpp"

#include <nlohmann/json.hpp>

#include <atomic>
#include <chrono>
#include <functional>
#include <optional>
#include <string>
#include <string_view>

namespace dem::server {

// dem-worker's exit status and events are the worker protocol's (proto/worker_protocol.hpp).
using proto::worker::Exit;

// What made a result, beside the spec, the packing's hash (PreparedJob::input_sha256) and the
// engine version: written into summary.json and as root attributes of result.h5 (docs/results.md,
// "Provenance"). The daemon gives the first four (proto::worker::flag); standalone they are null
// or their defaults.
struct Provenance {
    std::optional<std::string> job_id;     // nullopt: null
    std::optional<std::string> sweep_id;   // nullopt: null (not in a sweep)
    std::optional<std::string> created_at; // RFC 3339 UTC; nullopt: `started`, kept on a resume
    std::optional<std::string> input_name; // nullopt: PreparedJob::input_name
    std::chrono::system_clock::time_point started = std::chrono::system_clock::now();
};

struct RunOptions {
    const std::atomic<bool>* cancel = nullptr;   // stop, write results, Exit::cancelled
    const std::atomic<bool>* suspend = nullptr;  // write a checkpoint and stop, Exit::suspended
    std::optional<std::int64_t> suspend_at_step; // suspend there too (engine::RunControls)
    bool resume = false; // continue from out_dir/checkpoint.bin when it exists
    Provenance provenance;
};

struct JobOutcome {
    nlohmann::json summary;
    Exit exit = Exit::ok;
};

using EventSink = std::function<void(const proto::worker::Event&)>;

// Runs the job (job_run.hpp): writes out_dir/checkpoint.bin (atomically) every
// run.checkpoint_every_seconds of wall time and on suspend; removes it once the result files are
// written.
JobOutcome run_job(const proto::JobSpec& spec, PreparedJob job, const std::string& out_dir,
                   const RunOptions& options, const EventSink& on_event);

const char* engine_version();

} // namespace dem::server
