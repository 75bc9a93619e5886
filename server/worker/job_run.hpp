// One job's run, stage by stage (docs/experiments.md): the simulation, the series and its live
// log, the stage records, the progress reports (ProgressReporter) and the checkpoints
// (Checkpointer, checkpoint.hpp). run_job (job_runner.hpp) drives it: begin, resume,
// run_stages, finish.
#pragma once

#include "engine/simulation.hpp"
#include "proto/job_spec.hpp"
#include "server/worker/checkpoint.hpp"
#include "server/worker/job_runner.hpp"
#include "server/worker/job_setup.hpp"
#include "server/worker/series.hpp"
#include "server/worker/stages.hpp"

#include <chrono>
#include <cstdint>
#include <fstream>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace dem::server {

// The job's progress events: the fraction done (stages weighing equally, each by its kind's
// estimate, never going back), the rate and the ETA, a few a second at most.
class ProgressReporter {
public:
    ProgressReporter(const proto::JobSpec& spec, const engine::RunControls& controls,
                     const std::vector<StageRecord>& stages, const Series& series,
                     const EventSink& on_event);

    // Every sample (the fraction tracks the kinetic energy's peak); an event unless one was
    // sent less than 250 ms ago (`force`, or the job's step cap: always). `before_event` runs
    // before an event is sent (the live series is flushed, so that it has what the event says).
    void sample(const engine::Sample& s, const proto::worker::StageProgress& stage, bool force,
                const std::function<void()>& before_event);

    // The step at which stage k ends by its own cap: its max_steps after its start, or the job's.
    std::int64_t stage_cap(std::size_t k) const;

private:
    double fraction(const engine::Sample& s, const proto::worker::StageProgress& stage);

    const proto::JobSpec& spec_;
    const engine::RunControls& controls_;
    const std::vector<StageRecord>& stages_;
    const Series& series_;
    const EventSink& on_event_;
    double energy_peak_ = 0, reported_fraction_ = 0;
    std::size_t peak_stage_;
    std::int64_t last_reported_step_ = -1;
    std::chrono::steady_clock::time_point last_report_ =
        std::chrono::steady_clock::now() - std::chrono::seconds(10);
};

class JobRun {
public:
    JobRun(const proto::JobSpec& spec, PreparedJob job, const std::string& out_dir,
           const RunOptions& options, const EventSink& on_event);
    JobRun(const JobRun&) = delete;
    JobRun& operator=(const JobRun&) = delete;
    ~JobRun();

    // The log's header and the start event.
    void begin();
    // Continues from out_dir/checkpoint.bin when asked to and it exists; a checkpoint of an older
    // format starts the job again from step 0, with a line in log.txt saying why.
    void resume();
    // The protocol from the stage running: each stage from the state the last one left, until
    // all have ended by their own rule, or a job cap, a cancel, a suspend or a blow-up.
    void run_stages();
    // Suspended: the checkpoint. Otherwise the result files (results.hpp) and the last report.
    JobOutcome finish();

private:
    void say(const std::string& line);
    void on_sample(const engine::Sample& s, const proto::worker::StageProgress& stage);
    void checkpoint_if_due(const engine::Simulation& sim, double wall_seconds);
    void write_checkpoint_now(const engine::Simulation& sim, double wall_seconds);
    std::string provenance_text() const;
    std::vector<engine::Vec3> positions_by_id(bool unwrapped) const;
    void end_stage(std::size_t k);

    const proto::JobSpec& spec_;
    PreparedJob job_;
    std::string out_dir_;
    Checkpointer checkpointer_;
    const RunOptions& options_;
    const EventSink& on_event_;
    bool resuming_ = false;
    std::ofstream log_;
    std::size_t n_ = 0;
    double initial_mean_height_ = 0;
    engine::RunControls controls_;
    std::string spec_text_;
    std::string created_at_;
    std::optional<std::string> input_name_, host_;
    engine::Simulation sim_;
    int threads_ = 1;
    Series series_;
    std::vector<StageRecord> stages_;
    std::size_t current_ = 0; // the stage running, or stages_.size() once all have ended
    std::unique_ptr<SeriesLog> series_log_;
    ProgressReporter progress_;
    StageOutcome last_;     // of the last stage run
    bool completed_ = true; // every stage ended by its own rule
};

} // namespace dem::server
