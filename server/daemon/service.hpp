// The core of demd: the job store, the queue and the table of running jobs. Everything here
// runs on one strand (strand()): the SQLite connection, the running table and the watchers are
// only touched from it. The executors (executor.hpp) run the workers and report their lines
// and ends back here; progress is pushed to watchers from here, and the transports post the
// answers back to their own connection strands.
#pragma once

#include "server/daemon/config.hpp"
#include "server/daemon/errors.hpp"
#include "server/daemon/executor.hpp"
#include "server/daemon/job_store.hpp"
#include "server/daemon/metrics.hpp"

#include "proto/worker_protocol.hpp"

#include <boost/asio/io_context.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/strand.hpp>
#include <nlohmann/json.hpp>

#include <array>
#include <chrono>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace dem::server::daemon {

namespace asio = boost::asio;
using Strand = asio::strand<asio::io_context::executor_type>;

// The answer to one API call: a result (with the HTTP status to use) or an error.
struct Outcome {
    std::optional<ApiError> error;
    nlohmann::json result;
    int http_status = 200;

    static Outcome ok(nlohmann::json r, int status = 200) {
        return Outcome{std::nullopt, std::move(r), status};
    }
    static Outcome fail(ApiError e) { return Outcome{std::move(e), nullptr, 0}; }
};
// Called exactly once, on any thread.
using Reply = std::function<void(Outcome)>;

// A submission validated off the strand (api.cpp), ready to be stored.
struct PreparedSubmit {
    nlohmann::json spec; // the validated spec, every default filled in; packing as given
    std::string name;
    enum class Packing { inline_data, input, path } packing = Packing::inline_data;
    std::string input_id;     // Packing::input
    std::string packing_path; // Packing::path: absolute
    std::int64_t priority = 0;
    std::optional<std::string> idempotency_key;
    std::string request_hash;  // SHA-256 of {"spec", "priority"}
    nlohmann::json parameters; // a sweep's child: its point ({"model.kn": 1e5, ...}); else null
};

// A sweep validated off the strand (api.cpp): every child spec already checked.
struct PreparedSweep {
    std::string name;
    std::string mode;          // "product" or "zip"
    nlohmann::json parameters; // [[PATH, [VALUES...]], ...] in column order
    std::int64_t priority = 0;
    std::optional<std::string> idempotency_key;
    std::string request_hash;
    std::vector<PreparedSubmit> jobs; // one a point
};

// How a worker process ended, and what the daemon makes of it (docs/service.md, "Job states").
struct WorkerExit {
    bool exited = true; // false: killed by a signal
    int code = 0;       // exit code, or the signal number when !exited
    bool core_dumped = false;
    bool cancel_requested = false;
    bool suspend_requested = false; // demd is stopping and asked for a checkpoint
    bool stalled = false;           // killed by demd: silent for worker_stall_seconds
    double stalled_seconds = 0;
    std::optional<nlohmann::json> summary;                // summary.json (or the "end" event's)
    std::optional<proto::worker::ErrorEvent> error_event; // the worker's error line
    std::string stderr_tail;
};

struct ExitDecision {
    bool requeue = false; // back to queued, to be resumed from its checkpoint
    JobOutcome outcome;   // when !requeue
    std::string label;    // metrics: succeeded, cap_reached, cancelled, ...
};

ExitDecision classify_worker_exit(const WorkerExit& w);

// The job object of both APIs (docs/service.md). live_progress overrides the stored progress.
nlohmann::json job_to_json(const JobRecord& r, const nlohmann::json* live_progress = nullptr);

class Service : private ExecutorHost {
public:
    using Strand = daemon::Strand;
    // kind: "state" (first event, and on every state change), "progress", "end" (final job).
    using WatchFn = std::function<void(const std::string& kind, const nlohmann::json& job)>;

    Service(asio::io_context& io, const Config& config, Metrics& metrics);
    ~Service();
    Service(const Service&) = delete;
    Service& operator=(const Service&) = delete;

    Strand& strand() { return strand_; }
    const Config& config() const { return config_; }

    // Before the I/O threads run: opens the store, recovers jobs left running by an earlier
    // demd (orphaned workers are stopped; the jobs go back to the queue), starts the queue.
    void start();

    // ---- everything below: on strand() only ----
    Outcome submit(const PreparedSubmit& p);
    nlohmann::json status(const std::string& id);
    // Newest first; "next_cursor" names the next page (null on the last).
    nlohmann::json list(const JobFilter& filter);
    void cancel(const std::string& id, Reply done);
    // Removes an ended or queued job's record and folder (a running one: conflict), and the
    // inputs no job reads any more.
    nlohmann::json delete_job(const std::string& id);

    // Sweeps (sweeps.cpp): every child stored in one transaction, or none.
    Outcome submit_sweep(const PreparedSweep& p);
    nlohmann::json sweep_status(const std::string& id);
    nlohmann::json sweep_list(std::optional<std::int64_t> before_seq, std::int64_t limit);
    nlohmann::json sweep_cancel(const std::string& id);
    nlohmann::json delete_sweep(const std::string& id);
    std::string sweep_table(const std::string& id); // table.csv
    nlohmann::json add_input(const InputRecord& rec);
    std::optional<InputRecord> input(const std::string& id);
    // The job's folder and state; throws ApiError not_found.
    std::pair<std::string, std::string> job_dir_and_state(const std::string& id);
    // Calls fn("state", job) at once (or fn("end", job) for a finished job, returning 0).
    std::uint64_t watch(const std::string& id, WatchFn fn);
    void unwatch(std::uint64_t token);
    nlohmann::json health();
    ServiceSnapshot snapshot();
    // Stops starting jobs, asks running workers to checkpoint and exit (SIGUSR1), then calls
    // done once none is left (SIGKILL after shutdown_grace).
    void shutdown(std::function<void()> done);
    void kill_all(); // a second stop signal: SIGKILL the workers now (jobs stay queued)
    bool shutting_down() const { return shutting_down_; }

    std::string job_dir(const std::string& id) const override;
    std::string input_path(const std::string& id) const;

private:
    // What the executors call (ExecutorHost).
    JobStore& store() override { return *store_; }
    const std::map<std::string, std::shared_ptr<RunningJob>>& running() const override {
        return running_;
    }
    void follow(const std::shared_ptr<RunningJob>& j) override;
    void worker_line(RunningJob& j, const std::string& line) override;
    void worker_ended(const std::shared_ptr<RunningJob>& j) override; // -> the job's end
    void job_changed(const std::string& id) override;

    // The executor of that kind: the configured one starts jobs; a job an earlier demd left
    // running goes back to the one that started it.
    Executor& executor(ExecutorKind k) { return *executors_[static_cast<std::size_t>(k)]; }
    void schedule();
    void start_job(const JobRecord& r);
    void housekeeping(); // every second: reap, watchdog, retries, retention
    void notify(const std::string& id, const std::string& kind);
    // Tells the job's watchers of its end with this object, and drops them.
    void end_watchers(const std::string& id, const nlohmann::json& job);
    void notify_progress(const std::shared_ptr<RunningJob>& j);
    nlohmann::json job_json(const JobRecord& r);
    void recover();
    void check_shutdown_done();

    // The checks and the worker's spec of one job to be stored; its folder with spec.json.
    std::optional<ApiError> prepare_job(const PreparedSubmit& p, JobRecord& r,
                                        nlohmann::json& worker_spec);
    std::optional<ApiError> create_job_folder(JobRecord& r, const nlohmann::json& worker_spec);
    void remove_job_files(const std::string& id);
    void remove_orphan_inputs();
    // Every retention_interval: ended jobs older than retention_days are deleted (when set),
    // and inputs no job reads any more.
    void apply_retention();
    nlohmann::json sweep_json(const SweepRecord& s, bool with_jobs);

    // A job's end as the store must record it. When the store cannot (disk full, I/O error) it
    // waits here, retried every second, and the daemon goes on: the worker is gone either way.
    struct PendingEnd {
        std::string id;
        std::optional<std::string> progress;
        bool requeue = false;
        JobOutcome outcome;
    };
    void record_end(const PendingEnd& e);
    void retry_pending_ends();
    std::vector<PendingEnd> pending_ends_;

    asio::io_context& io_;
    Config config_;
    Metrics& metrics_;
    Strand strand_;
    std::unique_ptr<JobStore> store_;
    asio::steady_timer tick_timer_;
    std::chrono::steady_clock::time_point last_retention_{};
    asio::steady_timer shutdown_timer_;
    bool worker_can_resume_ = false;
    bool worker_has_provenance_ = false; // dem-worker takes --job-id and the like
    bool shutting_down_ = false;
    bool stopped_ = false; // shutdown complete: no timers re-armed
    std::function<void()> shutdown_done_;
    std::map<std::string, std::shared_ptr<RunningJob>> running_;

    struct Watcher {
        std::uint64_t token;
        WatchFn fn;
    };
    std::map<std::string, std::vector<Watcher>> watchers_;
    std::map<std::uint64_t, std::string> watch_jobs_;
    std::uint64_t next_token_ = 1;
    std::chrono::steady_clock::time_point started_;

    // Indexed by ExecutorKind; last: destroyed first (the Slurm executor's command thread
    // joined before what its answers reach).
    std::array<std::unique_ptr<Executor>, 2> executors_;
};

} // namespace dem::server::daemon
