// Runs one prepared job to its end and writes its result files into a folder:
// result.h5 (DESIGN §4), summary.json and log.txt. Result files are written however the run
// ends (converged, step or wall-clock cap, cancelled); a numerical blow-up writes summary.json
// with the error and log.txt, never result.h5.
#pragma once

#include "engine/relaxation.hpp"
#include "proto/job_spec.hpp"
#include "server/worker/job_setup.hpp"

#include <nlohmann/json.hpp>

#include <atomic>
#include <functional>
#include <string>

namespace dem::server {

// dem-worker's exit codes (also what the daemon maps job outcomes from).
enum ExitCode : int {
    exit_ok = 0,          // stop criterion met, or exactly max_steps steps with run.stop null
    exit_internal = 1,    // I/O or internal failure
    exit_bad_input = 2,   // spec or packing rejected; nothing written
    exit_cap_reached = 3, // step or wall-clock cap before the stop criterion
    exit_cancelled = 4,   // SIGTERM/SIGINT or cancel flag
    exit_blow_up = 5,     // NaN or runaway overlap
    exit_suspended = 6,   // SIGUSR1: checkpoint written, no result files; resume with --resume
};

struct RunOptions {
    const std::atomic<bool>* cancel = nullptr;  // stop, write results, exit_cancelled
    const std::atomic<bool>* suspend = nullptr; // write a checkpoint and stop, exit_suspended
    bool resume = false; // continue from out_dir/checkpoint.bin when it exists
};

struct JobOutcome {
    engine::RelaxationResult relaxation;
    nlohmann::json summary;
    int exit_code = exit_ok;
};

using EventSink = std::function<void(const nlohmann::json&)>;

// Writes out_dir/checkpoint.bin (atomically) every run.checkpoint_every_seconds of wall time and
// on suspend; removes it once the result files are written.
JobOutcome run_job(const proto::JobSpec& spec, PreparedJob job, const std::string& out_dir,
                   const RunOptions& options, const EventSink& on_event);

const char* engine_version();

} // namespace dem::server
