// checkpoint.bin (docs/results.md, "Checkpoints"): what a job needs to continue bit for bit —
// the spec it belongs to, the run's provenance, the wall time spent, the series so far, the
// stage records and the simulation state with its loads. Written atomically; read back by the
// same build on the same machine kind.
#pragma once

#include "engine/simulation.hpp"
#include "proto/job_spec.hpp"
#include "server/worker/series.hpp"
#include "server/worker/stages.hpp"

#include <chrono>
#include <cstddef>
#include <optional>
#include <string>
#include <vector>

namespace dem::server {

// The format this worker writes; each change of the layout takes the next one.
constexpr int checkpoint_format = 5;

struct CheckpointContent {
    const std::string& spec_text;       // proto::to_json(spec).dump()
    const std::string& provenance_text; // JSON: created_at, input_sha256
    double wall_seconds = 0;
    const Series& series;
    const std::vector<StageRecord>& stages;
    std::size_t current = 0; // the stage running
};

// Writes path through path.tmp, fsynced and renamed. Throws std::runtime_error naming the file
// and the cause when it cannot.
void write_checkpoint(const std::string& path, const CheckpointContent& content,
                      const engine::Simulation& sim);

// The job's checkpoints: written every `every_seconds` of wall time (asked at each consistent
// point a stage reports) and when the run is suspended.
class Checkpointer {
public:
    Checkpointer(std::string path, double every_seconds)
        : path_(std::move(path)), every_seconds_(every_seconds) {}

    const std::string& path() const { return path_; }
    bool due() const {
        return std::chrono::duration<double>(std::chrono::steady_clock::now() - last_).count() >=
               every_seconds_;
    }
    void write(const CheckpointContent& content, const engine::Simulation& sim) {
        write_checkpoint(path_, content, sim);
        last_ = std::chrono::steady_clock::now();
    }
    // The interval counts from now (the run starts or resumes).
    void start_clock() { last_ = std::chrono::steady_clock::now(); }

private:
    std::string path_;
    double every_seconds_ = 0;
    std::chrono::steady_clock::time_point last_ = std::chrono::steady_clock::now();
};

struct Resumed {
    double wall_seconds = 0;
    std::size_t stage = 0;
    std::optional<std::string> created_at; // the run's
};

// What reading a checkpoint gave: the state to continue from, or why the job starts again from
// step 0 (a checkpoint of an older format, which this worker does not read).
struct CheckpointRead {
    std::optional<Resumed> resumed;
    std::string restart_reason;
};

// Reads `path` into sim, series and stages (records made for `spec`'s protocol). A checkpoint
// of another spec (the stored spec, read by this version, differs from `spec`; a default added
// since does not count) or of another packing (input_sha256) is refused with
// std::invalid_argument; a damaged one with std::runtime_error.
CheckpointRead read_checkpoint(const std::string& path, const proto::JobSpec& spec,
                               const std::string& spec_text, const std::string& input_sha256,
                               engine::Simulation& sim, Series& series,
                               std::vector<StageRecord>& stages);

} // namespace dem::server
