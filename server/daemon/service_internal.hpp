// What the parts of Service share inside the daemon (not an interface): a running job's state,
// and the helpers its strand's handlers use.
#pragma once

#include "server/daemon/log.hpp"
#include "server/daemon/service.hpp"

#include "proto/worker_protocol.hpp"

#include <boost/asio/posix/stream_descriptor.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/streambuf.hpp>

#include <sys/types.h>

#include <chrono>
#include <optional>
#include <string>
#include <vector>

namespace dem::server::daemon {

// of the store there (disk full, I/O error) is logged, and the daemon goes on.
template <class F>
void guarded(const char* what, F&& f) noexcept {
    try {
        f();
    } catch (const std::exception& e) {
        log_error(std::string(what) + ": " + e.what());
    } catch (...) {
        log_error(std::string(what) + ": unknown exception");
    }
}

inline std::chrono::milliseconds to_ms(double seconds) {
    return std::chrono::milliseconds(static_cast<std::int64_t>(seconds * 1000.0));
}

// A worker process and what the daemon knows of it, from its start to its reaping; on the
// Slurm executor a batch job, which has no pid and no pipe (slurm_executor.cpp).
struct Service::RunningJob {
    RunningJob(Strand& s, int fd)
        : pipe(s), buf(1 << 20), notify_timer(s), kill_timer(s), eof_timer(s) {
        if (fd >= 0)
            pipe.assign(fd);
    }

    std::string id;
    std::string dir;
    pid_t pid = -1;
    asio::posix::stream_descriptor pipe;
    asio::streambuf buf;
    bool exited = false;
    bool eof = false;
    bool finalized = false;
    int wait_status = 0;
    bool cancel_requested = false;
    bool suspend_requested = false;
    bool stalled = false; // demd killed it after worker_stall_seconds of silence
    nlohmann::json progress;
    std::optional<proto::worker::ErrorEvent> error_event;
    std::optional<nlohmann::json> end_summary;
    std::chrono::steady_clock::time_point last_store{};
    std::chrono::steady_clock::time_point last_output{}; // any line on its stdout
    std::chrono::steady_clock::time_point last_notify{};
    bool notify_pending = false;
    asio::steady_timer notify_timer;
    asio::steady_timer kill_timer;
    asio::steady_timer eof_timer;
    std::vector<Reply> cancel_waiters;

    // The Slurm executor: the batch job, and how far its events file has been read.
    bool on_slurm = false;
    std::string slurm_id;           // "" while sbatch is under way
    std::uintmax_t events_read = 0; // bytes of events.jsonl read
    std::string events_partial;     // a last line without its newline yet
    std::string slurm_state;        // squeue's, at the last poll
    int slurm_misses = 0;           // polls in a row that found it in neither squeue nor sacct
};

} // namespace dem::server::daemon
