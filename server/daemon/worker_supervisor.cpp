// The running jobs: their workers' event lines, the housekeeping tick, and what each worker's
// end does to its job. The executors read the lines and see the ends.
#include "server/daemon/service.hpp"

#include "server/daemon/running_job.hpp"
#include "server/daemon/service_internal.hpp"
#include "server/daemon/util.hpp"
#include "server/daemon/worker_process.hpp"

#include <boost/asio/post.hpp>

#include <sys/wait.h>

#include <filesystem>
#include <fstream>

namespace dem::server::daemon {

namespace fs = std::filesystem;
using nlohmann::json;
using Clock = std::chrono::steady_clock;
namespace wp = proto::worker;

namespace {

std::optional<json> read_json_file(const std::string& path) {
    std::ifstream f(path);
    if (!f)
        return std::nullopt;
    try {
        return json::parse(f);
    } catch (const json::exception&) {
        return std::nullopt;
    }
}

} // namespace

void Service::follow(const std::shared_ptr<RunningJob>& j) {
    running_[j->id] = j;
}

void Service::job_changed(const std::string& id) {
    notify(id, "state");
}

void Service::worker_line(RunningJob& j, const std::string& line) {
    j.last_output = Clock::now();
    const std::optional<wp::Event> e = wp::parse_event(line);
    if (!e)
        return; // not an event line
    if (const auto* p = std::get_if<wp::ProgressEvent>(&*e)) {
        j.progress = wp::progress_json(*p);
        const auto now = Clock::now();
        if (now - j.last_store >= to_ms(config_.progress_store_interval)) {
            store_->set_progress(j.id, j.progress.dump());
            j.last_store = now;
        }
        if (const auto it = running_.find(j.id); it != running_.end())
            notify_progress(it->second);
    } else if (const auto* err = std::get_if<wp::ErrorEvent>(&*e)) {
        j.error_event = *err;
    } else if (const auto* end = std::get_if<wp::EndEvent>(&*e)) {
        j.end_summary = end->summary;
    }
}

void Service::housekeeping() {
    // A safety net beside SIGCHLD (signals coalesce).
    tick_timer_.expires_after(std::chrono::seconds(1));
    tick_timer_.async_wait([this](const boost::system::error_code& ec) {
        if (ec || stopped_)
            return;
        for (const auto& e : executors_) {
            guarded("reap", [&] { e->poll(); });
            guarded("watchdog", [&] { e->kill_stalled(); });
        }
        // After a store error (disk full), ends not yet recorded and jobs not yet started are
        // retried here: nothing else may come to wake them.
        guarded("recording ends", [&] { retry_pending_ends(); });
        if (!shutting_down_) {
            guarded("retention", [&] { apply_retention(); });
            guarded("schedule", [&] { schedule(); });
        }
        if (!stopped_)
            housekeeping();
    });
}

void Service::record_end(const PendingEnd& e) {
    if (e.progress)
        store_->set_progress(e.id, *e.progress);
    if (e.requeue) {
        store_->requeue(e.id);
        log_info("job " + e.id + ": suspended, back in the queue");
    } else {
        store_->finish(e.id, e.outcome, now_ms());
        log_info("job " + e.id + ": " + e.outcome.state +
                 (e.outcome.error_message
                      ? " (" + *e.outcome.error_code + ": " + *e.outcome.error_message + ")"
                      : ""));
    }
}

void Service::retry_pending_ends() {
    while (!pending_ends_.empty()) {
        record_end(pending_ends_.front()); // throws while the store still fails
        const std::string id = pending_ends_.front().id;
        pending_ends_.erase(pending_ends_.begin());
        notify(id, "end");
    }
}

void Service::worker_ended(const std::shared_ptr<RunningJob>& j) {
    j->kill_timer.cancel();
    j->notify_timer.cancel();

    WorkerExit w;
    w.exited = WIFEXITED(j->wait_status);
    w.code = w.exited ? WEXITSTATUS(j->wait_status) : WTERMSIG(j->wait_status);
    w.core_dumped = !w.exited && WCOREDUMP(j->wait_status);
    w.cancel_requested = j->cancel_requested;
    w.suspend_requested = j->suspend_requested;
    w.stalled = j->stalled;
    w.stalled_seconds = config_.worker_stall_seconds;
    w.error_event = j->error_event;
    w.summary = read_json_file(j->dir + "/summary.json");
    if (!w.summary)
        w.summary = j->end_summary;
    w.stderr_tail = file_tail(j->dir + "/worker.stderr", 600);
    const ExitDecision d = classify_worker_exit(w);

    if (!d.requeue && w.summary && w.summary->is_object()) {
        // The last progress event can be a few hundred steps old (the worker reports at most
        // every 250 ms): end on the summary's numbers.
        const json& s = *w.summary;
        if (!j->progress.is_object())
            j->progress = json::object();
        const std::pair<const char*, const char*> from_summary[] = {
            {"step", "steps"},
            {"time", "time"},
            {"kinetic_energy", "kinetic_energy_per_sphere"},
            {"mean_height_normalised", "final_mean_height_normalised"},
            {"mean_height", "final_mean_height"}};
        for (const auto& [to, from] : from_summary)
            if (s.contains(from) && s[from].is_number())
                j->progress[to] = s[from];
        if (d.outcome.state == state::succeeded)
            j->progress["fraction"] = 1.0;
        j->progress["eta_seconds"] = 0.0;
    }
    PendingEnd end{j->id, std::nullopt, d.requeue, d.outcome};
    if (!j->progress.is_null())
        end.progress = j->progress.dump();
    // The worker is gone: whatever the store does, the job leaves the running table, so that
    // neither a stop nor the queue waits on it.
    metrics_.worker_exit(d.label);
    running_.erase(j->id);
    try {
        if (!pending_ends_.empty())
            throw std::runtime_error("earlier ends are still waiting for the store");
        record_end(end);
        notify(j->id, d.requeue ? "state" : "end");
    } catch (const std::exception& e) {
        log_error("job " + j->id + ": its end could not be recorded (" + e.what() +
                  "); retried every second");
        pending_ends_.push_back(std::move(end));
    }
    if (!j->cancel_waiters.empty()) {
        std::optional<JobRecord> r;
        try {
            r = store_->get(j->id);
        } catch (const std::exception& e) {
            log_error("job " + j->id + ": " + e.what());
        }
        for (auto& done : j->cancel_waiters)
            done(Outcome::ok(r ? job_to_json(*r) : json(nullptr)));
        j->cancel_waiters.clear();
    }
    if (shutting_down_)
        check_shutdown_done();
    else
        asio::post(strand_, [this] { guarded("schedule", [&] { schedule(); }); });
}

} // namespace dem::server::daemon
