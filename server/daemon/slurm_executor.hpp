// The Slurm executor (docs/cluster.md): each job one batch job (sbatch) running dem-worker in
// the job's folder on a shared filesystem. It reads the worker's events from events.jsonl,
// polls squeue and sacct for the batch job's state, scancels it, and re-attaches to it after a
// restart. The commands run on a thread of their own; their answers come back to the strand.
#pragma once

#include "server/daemon/config.hpp"
#include "server/daemon/executor.hpp"
#include "server/daemon/run_command.hpp"
#include "server/daemon/service.hpp"
#include "server/daemon/slurm.hpp"

#include <boost/asio/steady_timer.hpp>
#include <boost/asio/thread_pool.hpp>

#include <map>
#include <memory>
#include <optional>
#include <string>

namespace dem::server::daemon {

class SlurmExecutor final : public Executor {
public:
    SlurmExecutor(Strand& strand, const Config& config, ExecutorHost& host);

    void check() override; // the tools answer, the data folder is writable
    void run() override;   // polls every slurm.poll_seconds
    void stop() override;
    void start(const JobRecord& r, WorkerLaunch launch) override;
    bool reattach(const JobRecord& r) override;
    void signal(RunningJob& j, int sig) override; // scancel
    void poll() override {}                       // on its own timer: run()
    void kill_stalled() override {}               // a batch job may wait in Slurm's queue for hours
    bool survives_shutdown() const override { return true; }
    std::string describe(const RunningJob& j) const override;
    std::string describe_cancel(const RunningJob& j) const override;
    void add_live_fields(const RunningJob& j, nlohmann::json& job) const override;

private:
    // start's work: the batch script, then sbatch on the command thread.
    void submit(const JobRecord& r, WorkerLaunch launch);
    // The running-table entry of a job on Slurm (its batch job's id, "" while sbatch runs).
    std::shared_ptr<RunningJob> follow_batch_job(const JobRecord& r, const std::string& slurm_id);
    void on_sbatch(const std::shared_ptr<RunningJob>& j, const CommandResult& res,
                   std::int64_t attempt);
    void end_batch_job(const std::shared_ptr<RunningJob>& j, int wait_status);
    void read_events(RunningJob& j);
    void poll_slurm(); // every slurm.poll_seconds: events, squeue, sacct
    void on_poll(const std::map<std::string, std::string>& listed,
                 const std::map<std::string, std::optional<slurm::SacctRecord>>& gone);
    void finish(const std::shared_ptr<RunningJob>& j);

    Strand& strand_;
    const Config& config_;
    ExecutorHost& host_;
    asio::steady_timer timer_;
    bool stopped_ = false;
    bool polling_ = false;      // a squeue/sacct round is under way
    asio::thread_pool pool_{1}; // runs the Slurm commands; last: joined first
};

} // namespace dem::server::daemon
