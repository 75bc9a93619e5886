// A running job as the daemon follows it, from its start to its end: what Service knows of
// every job (progress, cancel, watchers' timers), and the executor's handle on its worker.
#pragma once

#include "server/daemon/service.hpp"

#include "proto/worker_protocol.hpp"

#include <boost/asio/posix/stream_descriptor.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/streambuf.hpp>
#include <nlohmann/json.hpp>

#include <sys/types.h>

#include <chrono>
#include <cstdint>
#include <optional>
#include <string>
#include <utility>
#include <variant>
#include <vector>

namespace dem::server::daemon {

class Executor;

// A worker process of the local executor: its pid (reaped with waitpid) and its stdout pipe.
struct LocalHandle {
    LocalHandle(Strand& s, pid_t p, int fd) : pid(p), pipe(s), buf(1 << 20), eof_timer(s) {
        pipe.assign(fd);
    }

    pid_t pid = -1;
    asio::posix::stream_descriptor pipe;
    asio::streambuf buf;
    bool eof = false;
    asio::steady_timer eof_timer; // exited with its pipe still open: how long to wait
};

// A batch job of the Slurm executor: no pid and no pipe; its id, and how far its events file
// has been read.
struct BatchHandle {
    std::string slurm_id;           // "" while sbatch is under way
    std::uintmax_t events_read = 0; // bytes of events.jsonl read
    std::string events_partial;     // a last line without its newline yet
    std::string slurm_state;        // squeue's, at the last poll
    int slurm_misses = 0;           // polls in a row that found it in neither squeue nor sacct
};

using JobHandle = std::variant<LocalHandle, BatchHandle>;

struct RunningJob {
    template <class Handle, class... Args>
    RunningJob(Executor& e, Strand& s, std::in_place_type_t<Handle> h, Args&&... args)
        : executor(e), handle(h, std::forward<Args>(args)...), notify_timer(s), kill_timer(s) {}

    Executor& executor; // the one that started it, or re-attached to it
    std::string id;
    std::string dir;
    JobHandle handle;
    bool exited = false; // its end is known: reaped, or the batch job ended
    bool finalized = false;
    int wait_status = 0; // as waitpid gives it
    bool cancel_requested = false;
    bool suspend_requested = false;
    bool stalled = false; // demd killed it after worker_stall_seconds of silence
    nlohmann::json progress;
    std::optional<proto::worker::ErrorEvent> error_event;
    std::optional<nlohmann::json> end_summary;
    std::chrono::steady_clock::time_point last_store{};
    std::chrono::steady_clock::time_point last_output{}; // any line of its output
    std::chrono::steady_clock::time_point last_notify{};
    bool notify_pending = false;
    asio::steady_timer notify_timer;
    asio::steady_timer kill_timer;
    std::vector<Reply> cancel_waiters;
};

} // namespace dem::server::daemon
