// The local executor: each job a dem-worker process of demd (worker_process.hpp), its events
// read from its stdout pipe, its end from waitpid (SIGCHLD, and every second), a watchdog for
// workers gone silent, and after a restart the workers of an earlier demd stopped.
#pragma once

#include "server/daemon/config.hpp"
#include "server/daemon/executor.hpp"
#include "server/daemon/service.hpp"

#include <boost/asio/signal_set.hpp>

#include <memory>

namespace dem::server::daemon {

class LocalExecutor final : public Executor {
public:
    LocalExecutor(Strand& strand, const Config& config, ExecutorHost& host);

    void check() override {} // main.cpp asks the worker binary at the start
    void run() override;
    void stop() override;
    void start(const JobRecord& r, WorkerLaunch launch) override;
    bool reattach(const JobRecord& r) override;
    void signal(RunningJob& j, int sig) override;
    void poll() override; // reaps
    void kill_stalled() override;
    bool survives_shutdown() const override { return false; }
    std::string describe(const RunningJob& j) const override;
    std::string describe_cancel(const RunningJob& j) const override;
    void add_live_fields(const RunningJob&, nlohmann::json&) const override {}

private:
    void wait_sigchld();
    void read_worker(const std::shared_ptr<RunningJob>& j);
    void maybe_finalize(const std::shared_ptr<RunningJob>& j);

    Strand& strand_;
    const Config& config_;
    ExecutorHost& host_;
    asio::signal_set sigchld_;
    bool stopped_ = false;
};

} // namespace dem::server::daemon
