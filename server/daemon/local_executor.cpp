// The local executor: dem-worker processes of demd, their stdout pipes, their reaping, the
// watchdog, and the workers an earlier demd left running.
#include "server/daemon/local_executor.hpp"

#include "server/daemon/log.hpp"
#include "server/daemon/running_job.hpp"
#include "server/daemon/service_internal.hpp"
#include "server/daemon/worker_process.hpp"

#include <boost/asio/read_until.hpp>

#include <sys/wait.h>

#include <csignal>
#include <thread>

namespace dem::server::daemon {

using nlohmann::json;
using Clock = std::chrono::steady_clock;
namespace wp = proto::worker;

LocalExecutor::LocalExecutor(Strand& strand, const Config& config, ExecutorHost& host)
    : strand_(strand), config_(config), host_(host), sigchld_(strand, SIGCHLD) {}

void LocalExecutor::run() {
    wait_sigchld();
}

void LocalExecutor::stop() {
    stopped_ = true;
    boost::system::error_code ignored;
    sigchld_.cancel(ignored);
}

void LocalExecutor::wait_sigchld() {
    sigchld_.async_wait([this](const boost::system::error_code& ec, int) {
        if (ec || stopped_)
            return;
        guarded("reap", [&] { poll(); });
        if (!stopped_)
            wait_sigchld();
    });
}

void LocalExecutor::start(const JobRecord& r, WorkerLaunch launch) {
    const std::string dir = host_.job_dir(r.id);
    SpawnedWorker w;
    try {
        w = spawn_worker(launch.argv, dir + "/worker.stderr", wp::suspend_signal);
    } catch (const std::exception& e) {
        throw std::runtime_error(std::string("cannot start dem-worker: ") + e.what());
    }
    try {
        host_.store().set_worker_pid(r.id, w.pid); // for a restarted demd to recognise it
        host_.store().set_executor(r.id, to_string(ExecutorKind::local), std::nullopt);
    } catch (const std::exception& e) {
        log_warning("job " + r.id + ": cannot record its worker's pid: " + e.what());
    }
    auto j = std::make_shared<RunningJob>(*this, strand_, std::in_place_type<LocalHandle>, strand_,
                                          w.pid, w.stdout_fd);
    j->id = r.id;
    j->dir = dir;
    j->cancel_requested = r.cancel_requested;
    j->last_store = j->last_output = Clock::now();
    if (r.progress) {
        try {
            j->progress = json::parse(*r.progress);
        } catch (const json::exception&) {
        }
    }
    host_.follow(j);
    log_info("job " + r.id + ": started (pid " + std::to_string(w.pid) + ", attempt " +
             std::to_string(r.attempts + 1) + (launch.resuming ? ", resuming" : "") + ")");
    host_.job_changed(r.id);
    read_worker(j);
}

bool LocalExecutor::reattach(const JobRecord& r) {
    if (!r.worker_pid)
        return false;
    // Its worker may still run (demd was killed): ask it to checkpoint, then make sure it is
    // gone, so that the job runs once.
    const auto pid = static_cast<pid_t>(*r.worker_pid);
    const std::vector<std::string> needles{"dem-worker", host_.job_dir(r.id)};
    if (process_matches(pid, needles)) {
        log_info("job " + r.id + ": worker " + std::to_string(pid) +
                 " of an earlier demd is still running: asking it to checkpoint");
        ::kill(pid, wp::suspend_signal);
        const auto deadline = Clock::now() + to_ms(config_.shutdown_grace);
        while (process_matches(pid, needles) && Clock::now() < deadline)
            std::this_thread::sleep_for(std::chrono::milliseconds(50));
        if (process_matches(pid, needles)) {
            ::kill(pid, SIGKILL);
            for (int k = 0; k < 100 && process_matches(pid, needles); ++k)
                std::this_thread::sleep_for(std::chrono::milliseconds(20));
        }
    }
    return false;
}

// Only a child not yet reaped is signalled: once waitpid has returned, its pid may be reused.
void LocalExecutor::signal(RunningJob& j, int sig) {
    if (!j.exited)
        ::kill(std::get<LocalHandle>(j.handle).pid, sig);
}

std::string LocalExecutor::describe(const RunningJob& j) const {
    return "worker " + std::to_string(std::get<LocalHandle>(j.handle).pid);
}

std::string LocalExecutor::describe_cancel(const RunningJob& j) const {
    return "SIGTERM to " + describe(j);
}

void LocalExecutor::read_worker(const std::shared_ptr<RunningJob>& j) {
    LocalHandle& h = std::get<LocalHandle>(j->handle);
    asio::async_read_until(
        h.pipe, h.buf, '\n', [this, j, &h](const boost::system::error_code& ec, std::size_t n) {
            if (!ec) {
                const auto data = h.buf.data();
                std::string line(asio::buffers_begin(data),
                                 asio::buffers_begin(data) + static_cast<std::ptrdiff_t>(n));
                h.buf.consume(n);
                guarded("worker output", [&] { host_.worker_line(*j, line); });
                read_worker(j);
                return;
            }
            if (ec == asio::error::not_found) { // a line longer than the buffer: drop it
                h.buf.consume(h.buf.size());
                read_worker(j);
                return;
            }
            h.eof = true;
            guarded("worker end", [&] { maybe_finalize(j); });
        });
}

void LocalExecutor::poll() {
    std::vector<std::shared_ptr<RunningJob>> jobs;
    for (const auto& [id, j] : host_.running())
        if (!j->exited && std::holds_alternative<LocalHandle>(j->handle))
            jobs.push_back(j);
    for (const auto& j : jobs) {
        const pid_t pid = std::get<LocalHandle>(j->handle).pid;
        int status = 0;
        const pid_t r = ::waitpid(pid, &status, WNOHANG);
        if (r == pid) {
            j->exited = true;
            j->wait_status = status;
            maybe_finalize(j);
        } else if (r < 0 && errno == ECHILD) {
            j->exited = true;
            j->wait_status = W_EXITCODE(255, 0);
            maybe_finalize(j);
        }
    }
}

void LocalExecutor::maybe_finalize(const std::shared_ptr<RunningJob>& j) {
    if (!j->exited || j->finalized)
        return;
    LocalHandle& h = std::get<LocalHandle>(j->handle);
    if (!h.eof) {
        // Exited, but the pipe is still open (a grandchild holding it?): wait a little.
        h.eof_timer.expires_after(std::chrono::seconds(2));
        h.eof_timer.async_wait([this, j, &h](const boost::system::error_code& ec) {
            if (ec || j->finalized)
                return;
            h.eof = true;
            boost::system::error_code ignored;
            h.pipe.close(ignored);
            guarded("worker end", [&] { maybe_finalize(j); });
        });
        return;
    }
    j->finalized = true;
    boost::system::error_code ignored;
    h.pipe.close(ignored);
    h.eof_timer.cancel();
    host_.worker_ended(j);
}

void LocalExecutor::kill_stalled() {
    const auto now = Clock::now();
    for (const auto& [id, j] : host_.running()) {
        if (!std::holds_alternative<LocalHandle>(j->handle) || j->exited || j->stalled ||
            now - j->last_output < to_ms(config_.worker_stall_seconds))
            continue;
        j->stalled = true;
        log_error("job " + id + ": its " + describe(*j) + " wrote nothing for " +
                  std::to_string(config_.worker_stall_seconds) +
                  " s (stopped or hung): killing it");
        signal(*j, SIGKILL);
    }
}

} // namespace dem::server::daemon
