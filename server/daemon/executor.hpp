// Where jobs run: the seam between Service (the store, the queue, the watchers) and what runs
// a job's dem-worker: local processes (local_executor.hpp) or Slurm batch jobs
// (slurm_executor.hpp). Everything here runs on the service's strand.
#pragma once

#include "server/daemon/job_store.hpp"

#include <nlohmann/json.hpp>

#include <map>
#include <memory>
#include <string>
#include <vector>

namespace dem::server::daemon {

struct RunningJob;

// What the queue hands an executor to start one job.
struct WorkerLaunch {
    std::vector<std::string> argv; // worker_binary and its flags for this job
    int threads = 1;
    double max_wall_seconds = 0; // run.max_wall_seconds; 0: none
    bool resuming = false;       // argv has --resume: the job continues from its checkpoint
};

// What an executor reaches of the service.
class ExecutorHost {
public:
    virtual JobStore& store() = 0;
    virtual std::string job_dir(const std::string& id) const = 0;
    // The running table, every executor's jobs; follow adds one to it.
    virtual const std::map<std::string, std::shared_ptr<RunningJob>>& running() const = 0;
    virtual void follow(const std::shared_ptr<RunningJob>& j) = 0;
    // One line of the worker's stdout (an event line, or anything else it printed).
    virtual void worker_line(RunningJob& j, const std::string& line) = 0;
    // The worker is gone (j's wait_status says how): the job ends or goes back to the queue.
    virtual void worker_ended(const std::shared_ptr<RunningJob>& j) = 0;
    // The job's object changed (its state, its batch job): its watchers hear of it.
    virtual void job_changed(const std::string& id) = 0;

protected:
    ~ExecutorHost() = default;
};

class Executor {
public:
    virtual ~Executor() = default;

    // At demd's start, when it is the configured executor: throws on a configuration error
    // (tools missing, a folder the workers cannot write).
    virtual void check() = 0;
    // Starts watching its workers (SIGCHLD, polls); stop ends that, at the end of a stop.
    virtual void run() = 0;
    virtual void stop() = 0;
    // Starts the job's worker and follows it; throws std::runtime_error (the message says
    // what failed) when it cannot.
    virtual void start(const JobRecord& r, WorkerLaunch launch) = 0;
    // A job an earlier demd left running on this executor: true when it follows the job on;
    // false once nothing of it runs any more (the job goes back to the queue).
    virtual bool reattach(const JobRecord& r) = 0;
    // Sends sig to the job's worker (SIGTERM: cancel, SIGKILL, the suspend signal).
    virtual void signal(RunningJob& j, int sig) = 0;
    // Every second: collects the workers that ended.
    virtual void poll() = 0;
    // Every second: kills the workers silent for worker_stall_seconds.
    virtual void kill_stalled() = 0;
    // Whether its jobs run on without demd: left running at a stop, re-attached at the next
    // start; otherwise a stop asks them to checkpoint and exit.
    virtual bool survives_shutdown() const = 0;
    // For the log: "worker 1234", "Slurm job 4711"; and what a cancel sends it.
    virtual std::string describe(const RunningJob& j) const = 0;
    virtual std::string describe_cancel(const RunningJob& j) const = 0;
    // Adds what only this executor knows to the job object (the batch job's state).
    virtual void add_live_fields(const RunningJob& j, nlohmann::json& job) const = 0;
};

} // namespace dem::server::daemon
