// The job store: one SQLite database (WAL) holding jobs, sweeps and uploaded inputs. The schema is
// versioned in the table schema_version; each migration and its version bump run in one
// transaction, so a failed migration leaves the previous version intact. State transitions are
// checked in SQL (UPDATE ... WHERE state = expected): a transition from the wrong state throws
// StateError and changes nothing. Owned by one thread/strand (see service.hpp).
#pragma once

#include "server/daemon/sqlite.hpp"

#include <cstdint>
#include <functional>
#include <map>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace dem::server::daemon {

// Job states (docs/service.md).
namespace state {
inline constexpr const char* queued = "queued";
inline constexpr const char* running = "running";
inline constexpr const char* succeeded = "succeeded";
inline constexpr const char* failed = "failed";
inline constexpr const char* cancelled = "cancelled";
} // namespace state

bool is_state(const std::string& s);
bool is_terminal(const std::string& s);

struct JobRecord {
    std::int64_t seq = 0; // submission order
    std::string id;
    std::string name;
    std::string state = state::queued;
    std::int64_t priority = 0;
    std::string spec; // JSON text: the validated spec, every default filled in
    std::optional<std::string> idempotency_key;
    std::optional<std::string> request_hash; // SHA-256 of the canonical submit request
    std::int64_t submitted_at = 0;           // ms since the epoch
    std::optional<std::int64_t> started_at;
    std::optional<std::int64_t> finished_at;
    std::optional<std::string> progress; // JSON text
    std::optional<std::string> stop_reason;
    std::optional<std::string> error_code;
    std::optional<std::string> error_message;
    std::optional<std::string> summary; // JSON text (summary.json)
    std::optional<std::int64_t> exit_code;
    std::int64_t attempts = 0; // worker starts (restarts after a daemon stop included)
    bool cancel_requested = false;
    std::optional<std::int64_t> worker_pid;
    std::optional<std::string> sweep_id;     // the sweep it belongs to
    std::optional<std::string> parameters;   // JSON text: {"model.kn": 1e5, ...} of its sweep
    std::optional<std::string> input_id;     // the uploaded input it reads
    std::optional<std::string> input_name;   // that input's file name, as uploaded
    std::optional<std::string> executor;     // "local" or "slurm": where it last started
    std::optional<std::string> slurm_job_id; // its Slurm batch job, on the slurm executor
};

// A sweep: N jobs made from one spec by a table of parameters (docs/service.md, "Sweeps").
struct SweepRecord {
    std::int64_t seq = 0;
    std::string id;
    std::string name;
    std::string mode;       // "product" or "zip"
    std::string parameters; // JSON text: [[PATH, [VALUES...]], ...] in column order
    std::int64_t priority = 0;
    std::optional<std::string> idempotency_key;
    std::optional<std::string> request_hash;
    std::int64_t created_at = 0; // ms since the epoch
};

// job.list's filters and page (all optional): newest first, before `before_seq` (the cursor).
struct JobFilter {
    std::string state;
    std::string name_prefix;
    std::string sweep_id;
    std::optional<std::int64_t> since; // submitted at or after (ms since the epoch)
    std::optional<std::int64_t> before_seq;
    std::int64_t limit = 100;
};

struct InputRecord {
    std::string id;
    std::int64_t size = 0;
    std::int64_t spheres = 0;
    std::string sha256;
    std::int64_t created_at = 0;
    std::optional<std::string> name; // the file's name, when the upload gave one
};

// How a running job ended.
struct JobOutcome {
    std::string state; // succeeded, failed or cancelled
    std::optional<std::string> stop_reason;
    std::optional<std::string> error_code;
    std::optional<std::string> error_message;
    std::optional<std::string> summary;
    std::optional<std::int64_t> exit_code;
};

struct Migration {
    int version;
    std::string sql;
};

class StateError : public std::runtime_error {
public:
    using std::runtime_error::runtime_error;
};

class JobStore {
public:
    // Opens (creating) the database at path (":memory:" for tests), sets WAL and
    // synchronous=FULL, and applies the migrations newer than the stored version. Throws
    // SqliteError, or std::runtime_error for a database newer than this program.
    explicit JobStore(const std::string& path,
                      const std::vector<Migration>& migrations = default_migrations());

    static const std::vector<Migration>& default_migrations();
    int schema_version() const;
    Database& database() { return db_; }

    // Inserts a new job (state queued). Throws SqliteError (constraint) on a duplicate id or
    // idempotency key.
    void insert(const JobRecord& r);
    std::optional<JobRecord> get(const std::string& id) const;
    std::optional<JobRecord> find_by_idempotency_key(const std::string& key) const;
    // Newest first, at most filter.limit.
    std::vector<JobRecord> list(const JobFilter& filter) const;
    // The next job to run: highest priority, then first submitted.
    std::optional<JobRecord> next_queued() const;
    std::vector<JobRecord> with_state(const std::string& s) const;
    std::map<std::string, std::int64_t> count_by_state() const;

    // queued -> running: started_at (kept from an earlier start), attempts + 1.
    void mark_running(const std::string& id, std::int64_t now);
    void set_worker_pid(const std::string& id, std::optional<std::int64_t> pid);
    void set_executor(const std::string& id, const std::string& executor,
                      const std::optional<std::string>& slurm_job_id);
    void set_progress(const std::string& id, const std::string& progress_json);
    // Marks a running job for cancellation (survives a daemon restart).
    void request_cancel(const std::string& id);
    // running -> succeeded | failed | cancelled.
    void finish(const std::string& id, const JobOutcome& o, std::int64_t now);
    // queued -> cancelled.
    void cancel_queued(const std::string& id, std::int64_t now);
    // running -> queued (the worker stopped to be resumed later); the pid is cleared.
    void requeue(const std::string& id);

    // Deletes the job's record (any state but running: StateError).
    void erase(const std::string& id);
    // Inputs a job has read, that no job reads any more and that were last uploaded before
    // `uploaded_before`; erase_input deletes one of them (false: it is in use or new again).
    std::vector<std::string> orphan_inputs(std::int64_t uploaded_before) const;
    bool erase_input(const std::string& id, std::int64_t uploaded_before);
    // Ended jobs that finished before `before` (ms since the epoch), oldest first.
    std::vector<std::string> ended_before(std::int64_t before, std::int64_t limit) const;

    // Inserts a sweep and its jobs (each as insert() would) in one transaction: all or none.
    void insert_sweep(const SweepRecord& s, const std::vector<JobRecord>& jobs);
    std::optional<SweepRecord> get_sweep(const std::string& id) const;
    std::optional<SweepRecord> find_sweep_by_idempotency_key(const std::string& key) const;
    // Newest first, before `before_seq` when given.
    std::vector<SweepRecord> list_sweeps(std::optional<std::int64_t> before_seq,
                                         std::int64_t limit) const;
    // The sweep's jobs in the order they were made.
    std::vector<JobRecord> sweep_jobs(const std::string& sweep_id) const;
    void erase_sweep(const std::string& id); // its record only; the jobs are erased one by one
    // Sweeps that have no job left and were created before `before`.
    std::vector<std::string> empty_sweeps_before(std::int64_t before) const;

    // Inputs are content-addressed: inserting an existing id only adds a name it lacked and
    // records the upload's time (created_at) as its last.
    void insert_input(const InputRecord& r);
    std::optional<InputRecord> get_input(const std::string& id) const;

private:
    void migrate(const std::vector<Migration>& migrations);
    void transition(const std::string& id, const char* from, const std::string& sql_set,
                    const std::function<void(Statement&)>& bind_extra);

    Database db_;
};

} // namespace dem::server::daemon
