// Runs one prepared job to its end and writes its result files into a folder:
// result.h5, summary.json and log.txt (docs/results.md). Result files are written however the run
// ends (converged, step or wall-clock cap, cancelled); a numerical blow-up writes summary.json
// with the error and log.txt, never result.h5.
#pragma once

#include "engine/relaxation.hpp"
#include "proto/job_spec.hpp"
#include "proto/worker_protocol.hpp"
#include "server/worker/job_setup.hpp"

#include <nlohmann/json.hpp>

#include <atomic>
#include <functional>
#include <string>

namespace dem::server {

// dem-worker's exit status and events are the worker protocol's (proto/worker_protocol.hpp).
using proto::worker::Exit;

struct RunOptions {
    const std::atomic<bool>* cancel = nullptr;  // stop, write results, Exit::cancelled
    const std::atomic<bool>* suspend = nullptr; // write a checkpoint and stop, Exit::suspended
    bool resume = false; // continue from out_dir/checkpoint.bin when it exists
};

struct JobOutcome {
    engine::RelaxationResult relaxation;
    nlohmann::json summary;
    Exit exit = Exit::ok;
};

using EventSink = std::function<void(const proto::worker::Event&)>;

// Writes out_dir/checkpoint.bin (atomically) every run.checkpoint_every_seconds of wall time and
// on suspend; removes it once the result files are written.
JobOutcome run_job(const proto::JobSpec& spec, PreparedJob job, const std::string& out_dir,
                   const RunOptions& options, const EventSink& on_event);

const char* engine_version();

} // namespace dem::server
