#include "server/daemon/service.hpp"

#include "server/daemon/files.hpp"
#include "server/daemon/log.hpp"
#include "server/daemon/util.hpp"
#include "server/daemon/worker_process.hpp"

#include "proto/job_spec.hpp"

#include <boost/asio/post.hpp>
#include <boost/asio/read_until.hpp>

#include <sys/wait.h>
#include <unistd.h>

#include <csignal>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>

#ifndef DEM_VERSION
#define DEM_VERSION "0.0.0"
#endif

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

std::optional<std::string> string_member(const std::optional<json>& j, const char* key) {
    if (j && j->is_object()) {
        const auto it = j->find(key);
        if (it != j->end() && it->is_string())
            return it->get<std::string>();
    }
    return std::nullopt;
}

// Completion handlers of the strand must not throw (an exception would end io.run()): a failure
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

std::chrono::milliseconds to_ms(double seconds) {
    return std::chrono::milliseconds(static_cast<std::int64_t>(seconds * 1000.0));
}

} // namespace

// ---------------------------------------------------------------------------------------------

ExitDecision classify_worker_exit(const WorkerExit& w) {
    ExitDecision d;
    JobOutcome& o = d.outcome;
    if (w.summary)
        o.summary = w.summary->dump();
    o.stop_reason = string_member(w.summary, "stop_reason");
    const std::optional<std::string> event_message =
        w.error_event ? std::optional<std::string>(w.error_event->message) : std::nullopt;
    auto fail = [&](const char* code, std::string message) {
        o.state = state::failed;
        o.error_code = code;
        o.error_message = std::move(message);
        d.label = code;
    };
    auto cancelled = [&] {
        o.state = state::cancelled;
        o.stop_reason = "cancelled";
        d.label = "cancelled";
    };
    if (!w.exited) {
        o.exit_code = std::nullopt;
        if (w.cancel_requested) {
            cancelled();
        } else if (w.suspend_requested) {
            d.requeue = true;
            d.label = "suspended";
        } else {
            std::string m = "dem-worker was killed by " + signal_name(w.code) +
                            (w.core_dumped ? " (core dumped)" : "");
            if (w.code == SIGKILL)
                m += " (killed from outside demd, or out of memory)";
            if (!w.stderr_tail.empty())
                m += "; its last output: " + w.stderr_tail;
            fail("worker_crashed", m);
            o.summary.reset();
        }
        return d;
    }
    o.exit_code = w.code;
    const std::optional<wp::Exit> exit = wp::exit_from_code(w.code);
    if (!exit) {
        fail("worker_crashed", "dem-worker exited with unexpected code " + std::to_string(w.code) +
                                   (w.stderr_tail.empty() ? "" : ": " + w.stderr_tail));
    } else {
        switch (*exit) {
        case wp::Exit::ok:
            o.state = state::succeeded;
            d.label = "succeeded";
            break;
        case wp::Exit::cap_reached:
            fail("cap_reached",
                 string_member(w.summary, "stop_message")
                     .value_or("the step or wall-clock cap was reached before the stop criterion"));
            break;
        case wp::Exit::cancelled:
            if (w.suspend_requested && !w.cancel_requested) {
                // SIGTERM from outside while demd was stopping (e.g. a service manager signalling
                // the whole group): not a user's cancel; run it again from its last checkpoint.
                d.requeue = true;
                d.label = "suspended";
            } else {
                cancelled();
            }
            break;
        case wp::Exit::blow_up: {
            std::string m = "numerical blow-up";
            if (w.summary && w.summary->contains("error")) {
                const json& e = (*w.summary)["error"];
                m = e.is_string() ? e.get<std::string>()
                    : e.is_object() && e.contains("message") && e["message"].is_string()
                        ? e["message"].get<std::string>()
                        : e.dump();
            } else if (event_message) {
                m = *event_message;
            }
            fail("blow_up", m);
            break;
        }
        case wp::Exit::bad_input:
            fail("bad_input", event_message.value_or("the worker rejected the job's input"));
            break;
        case wp::Exit::internal:
            fail("internal", event_message.value_or(w.stderr_tail.empty()
                                                        ? "dem-worker failed (exit code 1)"
                                                        : "dem-worker failed: " + w.stderr_tail));
            break;
        case wp::Exit::suspended:
            if (w.cancel_requested) {
                cancelled();
            } else {
                d.requeue = true;
                d.label = "suspended";
            }
            break;
        }
    }
    if (w.cancel_requested && o.state == state::failed && w.code != 0) {
        // Stopped on the way out after a cancel: it is what the user asked for.
        cancelled();
        o.error_code.reset();
        o.error_message.reset();
    }
    return d;
}

json job_to_json(const JobRecord& r, const json* live_progress) {
    auto time_or_null = [](const std::optional<std::int64_t>& t) -> json {
        return t ? json(format_rfc3339(*t)) : json(nullptr);
    };
    auto parse_or_null = [](const std::optional<std::string>& s) -> json {
        if (!s)
            return nullptr;
        try {
            return json::parse(*s);
        } catch (const json::exception&) {
            return nullptr;
        }
    };
    json j = {{"id", r.id},
              {"name", r.name},
              {"state", r.state},
              {"priority", r.priority},
              {"submitted_at", format_rfc3339(r.submitted_at)},
              {"started_at", time_or_null(r.started_at)},
              {"finished_at", time_or_null(r.finished_at)},
              {"progress", live_progress ? *live_progress : parse_or_null(r.progress)},
              {"stop_reason", r.stop_reason ? json(*r.stop_reason) : json(nullptr)},
              {"error", nullptr},
              {"summary", parse_or_null(r.summary)},
              {"cancel_requested", r.cancel_requested},
              {"attempts", r.attempts}};
    if (r.error_code)
        j["error"] = {{"code", *r.error_code}, {"message", r.error_message.value_or("")}};
    return j;
}

// ---------------------------------------------------------------------------------------------

struct Service::RunningJob {
    RunningJob(Strand& s, int fd)
        : pipe(s, fd), buf(1 << 20), notify_timer(s), kill_timer(s), eof_timer(s) {}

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
    json progress;
    std::optional<wp::ErrorEvent> error_event;
    std::optional<json> end_summary;
    Clock::time_point last_store{};
    Clock::time_point last_notify{};
    bool notify_pending = false;
    asio::steady_timer notify_timer;
    asio::steady_timer kill_timer;
    asio::steady_timer eof_timer;
    std::vector<Reply> cancel_waiters;
};

// Only a child not yet reaped is signalled: once waitpid has returned, its pid may be reused.
void Service::signal_worker(const RunningJob& j, int sig) {
    if (!j.exited)
        ::kill(j.pid, sig);
}

Service::Service(asio::io_context& io, const Config& config, Metrics& metrics)
    : io_(io), config_(config), metrics_(metrics), strand_(asio::make_strand(io)),
      sigchld_(strand_, SIGCHLD), sweep_timer_(strand_), shutdown_timer_(strand_),
      started_(Clock::now()) {}

Service::~Service() = default;

std::string Service::job_dir(const std::string& id) const {
    return config_.data_dir + "/jobs/" + id;
}

std::string Service::input_path(const std::string& id) const {
    return config_.data_dir + "/inputs/" + id + ".txt";
}

void Service::start() {
    store_ = std::make_unique<JobStore>(config_.data_dir + "/demd.db");
    const std::string help = run_help(config_.worker_binary);
    if (help.empty())
        throw std::runtime_error("'" + config_.worker_binary +
                                 " --help' printed nothing: is it dem-worker?");
    worker_can_resume_ = help.find(wp::flag::resume) != std::string::npos;
    if (!worker_can_resume_)
        log_warning("dem-worker has no --resume: jobs interrupted by a stop or crash of demd "
                    "restart from the beginning");
    recover();
    wait_sigchld();
    sweep();
    asio::post(strand_, [this] { guarded("schedule", [&] { schedule(); }); });
}

void Service::recover() {
    for (const JobRecord& r : store_->with_state(state::running)) {
        const std::string dir = job_dir(r.id);
        if (r.worker_pid) {
            const auto pid = static_cast<pid_t>(*r.worker_pid);
            const std::vector<std::string> needles{"dem-worker", dir};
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
        }
        if (r.cancel_requested) {
            JobOutcome o;
            o.state = state::cancelled;
            o.stop_reason = "cancelled";
            store_->finish(r.id, o, now_ms());
            log_info("job " + r.id + ": cancelled (requested before the last stop of demd)");
        } else {
            store_->requeue(r.id);
            log_info("job " + r.id + ": was running at the last stop of demd; queued to " +
                     (worker_can_resume_ ? "resume from its checkpoint" : "run again"));
        }
    }
}

// ---- queue and workers ----------------------------------------------------------------------

void Service::schedule() {
    while (!shutting_down_ && running_.size() < static_cast<std::size_t>(config_.workers)) {
        const auto next = store_->next_queued();
        if (!next)
            return;
        start_job(*next);
    }
}

void Service::start_job(const JobRecord& r) {
    const std::string dir = job_dir(r.id);
    store_->mark_running(r.id, now_ms());
    auto fail_to_start = [&](const std::string& message) {
        log_error("job " + r.id + ": " + message);
        JobOutcome o;
        o.state = state::failed;
        o.error_code = "worker_crashed";
        o.error_message = message;
        store_->finish(r.id, o, now_ms());
        metrics_.worker_exit("spawn_failed");
        notify(r.id, "end");
    };
    // The stored spec was validated at submit; reading its run section again cannot fail
    // unless the record was damaged, and then the job fails saying so.
    int threads = config_.threads_per_worker;
    try {
        const int wanted = proto::parse_run_spec(json::parse(r.spec)).threads;
        if (wanted > 0)
            threads = std::min(threads, wanted);
    } catch (const std::exception& e) {
        fail_to_start(std::string("the stored spec cannot be read: ") + e.what());
        return;
    }
    std::vector<std::string> argv = {config_.worker_binary,
                                     std::string(wp::flag::spec),
                                     dir + "/spec.json",
                                     std::string(wp::flag::out),
                                     dir,
                                     std::string(wp::flag::threads),
                                     std::to_string(threads),
                                     std::string(wp::flag::max_spheres),
                                     std::to_string(config_.max_spheres),
                                     std::string(wp::flag::max_steps),
                                     std::to_string(config_.max_steps)};
    const bool resuming = worker_can_resume_ && fs::exists(fs::path(dir) / wp::checkpoint_file);
    if (resuming)
        argv.emplace_back(wp::flag::resume);
    SpawnedWorker w;
    try {
        w = spawn_worker(argv, dir + "/worker.stderr", wp::suspend_signal);
    } catch (const std::exception& e) {
        fail_to_start(std::string("cannot start dem-worker: ") + e.what());
        return;
    }
    store_->set_worker_pid(r.id, w.pid);
    auto j = std::make_shared<RunningJob>(strand_, w.stdout_fd);
    j->id = r.id;
    j->dir = dir;
    j->pid = w.pid;
    j->cancel_requested = r.cancel_requested;
    j->last_store = Clock::now();
    if (r.progress) {
        try {
            j->progress = json::parse(*r.progress);
        } catch (const json::exception&) {
        }
    }
    running_[r.id] = j;
    log_info("job " + r.id + ": started (pid " + std::to_string(w.pid) + ", attempt " +
             std::to_string(r.attempts + 1) + (resuming ? ", resuming" : "") + ")");
    notify(r.id, "state");
    read_worker(j);
}

void Service::read_worker(const std::shared_ptr<RunningJob>& j) {
    asio::async_read_until(
        j->pipe, j->buf, '\n', [this, j](const boost::system::error_code& ec, std::size_t n) {
            if (!ec) {
                const auto data = j->buf.data();
                std::string line(asio::buffers_begin(data),
                                 asio::buffers_begin(data) + static_cast<std::ptrdiff_t>(n));
                j->buf.consume(n);
                guarded("worker output", [&] { on_worker_line(*j, line); });
                read_worker(j);
                return;
            }
            if (ec == asio::error::not_found) { // a line longer than the buffer: drop it
                j->buf.consume(j->buf.size());
                read_worker(j);
                return;
            }
            j->eof = true;
            guarded("worker end", [&] { maybe_finalize(j); });
        });
}

void Service::on_worker_line(RunningJob& j, const std::string& line) {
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

void Service::notify_progress(const std::shared_ptr<RunningJob>& j) {
    if (watchers_.find(j->id) == watchers_.end())
        return;
    const auto now = Clock::now();
    const auto interval = to_ms(config_.watch_interval);
    if (now - j->last_notify >= interval) {
        j->last_notify = now;
        notify(j->id, "progress");
        return;
    }
    if (j->notify_pending)
        return;
    j->notify_pending = true;
    j->notify_timer.expires_at(j->last_notify + interval);
    j->notify_timer.async_wait([this, j](const boost::system::error_code& ec) {
        j->notify_pending = false;
        if (ec || j->finalized)
            return;
        j->last_notify = Clock::now();
        guarded("notify", [&] { notify(j->id, "progress"); });
    });
}

void Service::wait_sigchld() {
    sigchld_.async_wait([this](const boost::system::error_code& ec, int) {
        if (ec || stopped_)
            return;
        guarded("reap", [&] { reap(); });
        if (!stopped_)
            wait_sigchld();
    });
}

void Service::sweep() {
    // A safety net beside SIGCHLD (signals coalesce).
    sweep_timer_.expires_after(std::chrono::seconds(1));
    sweep_timer_.async_wait([this](const boost::system::error_code& ec) {
        if (ec || stopped_)
            return;
        guarded("reap", [&] { reap(); });
        if (!stopped_)
            sweep();
    });
}

void Service::reap() {
    std::vector<std::shared_ptr<RunningJob>> jobs;
    for (const auto& [id, j] : running_)
        if (!j->exited)
            jobs.push_back(j);
    for (const auto& j : jobs) {
        int status = 0;
        const pid_t r = ::waitpid(j->pid, &status, WNOHANG);
        if (r == j->pid) {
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

void Service::maybe_finalize(const std::shared_ptr<RunningJob>& j) {
    if (!j->exited || j->finalized)
        return;
    if (!j->eof) {
        // Exited, but the pipe is still open (a grandchild holding it?): wait a little.
        j->eof_timer.expires_after(std::chrono::seconds(2));
        j->eof_timer.async_wait([this, j](const boost::system::error_code& ec) {
            if (ec || j->finalized)
                return;
            j->eof = true;
            boost::system::error_code ignored;
            j->pipe.close(ignored);
            guarded("worker end", [&] { maybe_finalize(j); });
        });
        return;
    }
    j->finalized = true;
    finalize(j);
}

void Service::finalize(const std::shared_ptr<RunningJob>& j) {
    boost::system::error_code ignored;
    j->pipe.close(ignored);
    j->kill_timer.cancel();
    j->notify_timer.cancel();
    j->eof_timer.cancel();

    WorkerExit w;
    w.exited = WIFEXITED(j->wait_status);
    w.code = w.exited ? WEXITSTATUS(j->wait_status) : WTERMSIG(j->wait_status);
    w.core_dumped = !w.exited && WCOREDUMP(j->wait_status);
    w.cancel_requested = j->cancel_requested;
    w.suspend_requested = j->suspend_requested;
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
    if (!j->progress.is_null())
        store_->set_progress(j->id, j->progress.dump());
    if (d.requeue) {
        store_->requeue(j->id);
        log_info("job " + j->id + ": suspended, back in the queue");
    } else {
        store_->finish(j->id, d.outcome, now_ms());
        log_info("job " + j->id + ": " + d.outcome.state +
                 (d.outcome.error_message
                      ? " (" + *d.outcome.error_code + ": " + *d.outcome.error_message + ")"
                      : ""));
    }
    metrics_.worker_exit(d.label);
    running_.erase(j->id);
    notify(j->id, d.requeue ? "state" : "end");
    if (!j->cancel_waiters.empty()) {
        const auto r = store_->get(j->id);
        for (auto& done : j->cancel_waiters)
            done(Outcome::ok(r ? job_to_json(*r) : json(nullptr)));
        j->cancel_waiters.clear();
    }
    if (shutting_down_)
        check_shutdown_done();
    else
        asio::post(strand_, [this] { guarded("schedule", [&] { schedule(); }); });
}

// ---- watchers -------------------------------------------------------------------------------

json Service::job_json(const JobRecord& r) {
    const auto it = running_.find(r.id);
    if (it != running_.end() && !it->second->progress.is_null())
        return job_to_json(r, &it->second->progress);
    return job_to_json(r);
}

void Service::notify(const std::string& id, const std::string& kind) {
    const auto it = watchers_.find(id);
    if (it == watchers_.end())
        return;
    const auto r = store_->get(id);
    if (!r)
        return;
    const json job = job_json(*r);
    // Copy: a callback must not see the list change under it.
    const std::vector<Watcher> list = it->second;
    const bool end = kind == "end" || is_terminal(r->state);
    if (end) {
        for (const Watcher& w : list)
            watch_jobs_.erase(w.token);
        watchers_.erase(id);
    }
    for (const Watcher& w : list)
        w.fn(end ? "end" : kind, job);
}

std::uint64_t Service::watch(const std::string& id, WatchFn fn) {
    const auto r = store_->get(id);
    if (!r)
        throw ApiError(ErrorCode::not_found, "no job '" + id + "'", {{"id", id}});
    const json job = job_json(*r);
    if (is_terminal(r->state)) {
        fn("end", job);
        return 0;
    }
    const std::uint64_t token = next_token_++;
    watchers_[id].push_back({token, fn});
    watch_jobs_[token] = id;
    fn("state", job);
    return token;
}

void Service::unwatch(std::uint64_t token) {
    const auto it = watch_jobs_.find(token);
    if (it == watch_jobs_.end())
        return;
    auto w = watchers_.find(it->second);
    if (w != watchers_.end()) {
        auto& v = w->second;
        v.erase(std::remove_if(v.begin(), v.end(),
                               [token](const Watcher& x) { return x.token == token; }),
                v.end());
        if (v.empty())
            watchers_.erase(w);
    }
    watch_jobs_.erase(it);
}

// ---- API ------------------------------------------------------------------------------------

Outcome Service::submit(const PreparedSubmit& p) {
    if (shutting_down_)
        return Outcome::fail(
            ApiError(ErrorCode::unavailable, "demd is shutting down: submit again later"));
    if (p.idempotency_key) {
        if (const auto existing = store_->find_by_idempotency_key(*p.idempotency_key)) {
            if (existing->request_hash == p.request_hash)
                return Outcome::ok(job_json(*existing), 200);
            return Outcome::fail(ApiError(ErrorCode::conflict,
                                          "idempotency_key '" + *p.idempotency_key +
                                              "' was used for a different request (job " +
                                              existing->id + ")",
                                          {{"field", "idempotency_key"}, {"job", existing->id}}));
        }
    }
    json worker_spec = p.spec;
    if (p.packing == PreparedSubmit::Packing::input) {
        const auto in = store_->get_input(p.input_id);
        if (!in)
            return Outcome::fail(ApiError(ErrorCode::not_found,
                                          "packing.input: no uploaded input '" + p.input_id +
                                              "' (upload it with input.upload or POST "
                                              "/v1/inputs)",
                                          {{"field", "packing.input"}, {"id", p.input_id}}));
        if (static_cast<std::size_t>(in->spheres) > config_.max_spheres)
            return Outcome::fail(ApiError(
                ErrorCode::limit_exceeded,
                "packing.input: " + std::to_string(in->spheres) + " spheres exceed the limit of " +
                    std::to_string(config_.max_spheres) + " (limit max_spheres)",
                {{"field", "packing.input"}, {"limit", "max_spheres"}}, 422));
        worker_spec["packing"] = {{"path", input_path(p.input_id)}};
    } else if (p.packing == PreparedSubmit::Packing::path) {
        worker_spec["packing"] = {{"path", p.packing_path}};
    }
    const auto counts = store_->count_by_state();
    if (static_cast<std::size_t>(counts.at(state::queued)) >= config_.max_queued_jobs)
        return Outcome::fail(
            ApiError(ErrorCode::limit_exceeded,
                     "the queue is full: " + std::to_string(config_.max_queued_jobs) +
                         " jobs waiting (limit max_queued_jobs)",
                     {{"limit", "max_queued_jobs"}}, 429));

    JobRecord r;
    r.name = p.name;
    r.priority = p.priority;
    r.spec = p.spec.dump();
    r.idempotency_key = p.idempotency_key;
    r.request_hash = p.request_hash;
    r.submitted_at = now_ms();
    for (int attempt = 0;; ++attempt) {
        r.id = random_hex(8);
        const std::string dir = job_dir(r.id);
        std::error_code ec;
        if (!fs::create_directory(dir, ec)) {
            if (attempt < 3 && !ec) // exists: a (very unlikely) id collision
                continue;
            return Outcome::fail(
                ApiError(ErrorCode::internal, "cannot create the job folder: " + ec.message()));
        }
        try {
            write_file_atomically(dir + "/spec.json", worker_spec.dump(2) + "\n");
            store_->insert(r);
        } catch (const std::exception& e) {
            fs::remove_all(dir, ec);
            return Outcome::fail(
                ApiError(ErrorCode::internal, std::string("cannot store the job: ") + e.what()));
        }
        break;
    }
    log_info("job " + r.id + ": submitted (" + r.name + ", priority " + std::to_string(r.priority) +
             ")");
    asio::post(strand_, [this] { guarded("schedule", [&] { schedule(); }); });
    const auto stored = store_->get(r.id);
    return Outcome::ok(job_json(*stored), 201);
}

json Service::status(const std::string& id) {
    const auto r = store_->get(id);
    if (!r)
        throw ApiError(ErrorCode::not_found, "no job '" + id + "'", {{"id", id}});
    return job_json(*r);
}

json Service::list(const std::string& st, std::int64_t limit) {
    json jobs = json::array();
    for (const JobRecord& r : store_->list(st, limit))
        jobs.push_back(job_json(r));
    return {{"jobs", jobs}};
}

void Service::cancel(const std::string& id, Reply done) {
    const auto r = store_->get(id);
    if (!r) {
        done(Outcome::fail(ApiError(ErrorCode::not_found, "no job '" + id + "'", {{"id", id}})));
        return;
    }
    if (r->state == state::queued) {
        store_->cancel_queued(id, now_ms());
        log_info("job " + id + ": cancelled while queued");
        notify(id, "end");
        done(Outcome::ok(job_json(*store_->get(id))));
        return;
    }
    if (r->state == state::cancelled) {
        done(Outcome::ok(job_json(*r)));
        return;
    }
    if (is_terminal(r->state)) {
        done(Outcome::fail(ApiError(ErrorCode::conflict,
                                    "job " + id + " has already " + r->state +
                                        ": only queued or running jobs can be cancelled",
                                    {{"id", id}, {"state", r->state}})));
        return;
    }
    const auto it = running_.find(id);
    if (it == running_.end()) { // cannot happen: running jobs have a worker
        done(Outcome::fail(ApiError(ErrorCode::internal, "job " + id + " has no worker")));
        return;
    }
    const auto j = it->second;
    j->cancel_waiters.push_back(std::move(done));
    if (j->cancel_requested)
        return; // already on its way
    if (!r->cancel_requested)
        store_->request_cancel(id);
    j->cancel_requested = true;
    log_info("job " + id + ": cancelling (SIGTERM to worker " + std::to_string(j->pid) + ")");
    signal_worker(*j, SIGTERM);
    j->kill_timer.expires_after(to_ms(config_.cancel_grace));
    j->kill_timer.async_wait([this, j](const boost::system::error_code& ec) {
        if (ec || j->exited)
            return;
        log_warning("job " + j->id + ": worker ignored SIGTERM for " +
                    std::to_string(config_.cancel_grace) + " s: SIGKILL");
        signal_worker(*j, SIGKILL);
    });
    notify(id, "state");
}

json Service::add_input(const InputRecord& rec) {
    store_->insert_input(rec);
    const auto stored = store_->get_input(rec.id);
    const InputRecord& r = stored ? *stored : rec;
    return {{"id", r.id},
            {"size", r.size},
            {"spheres", r.spheres},
            {"sha256", r.sha256},
            {"created_at", format_rfc3339(r.created_at)}};
}

std::optional<InputRecord> Service::input(const std::string& id) {
    return store_->get_input(id);
}

std::pair<std::string, std::string> Service::job_dir_and_state(const std::string& id) {
    const auto r = store_->get(id);
    if (!r)
        throw ApiError(ErrorCode::not_found, "no job '" + id + "'", {{"id", id}});
    return {job_dir(id), r->state};
}

json Service::health() {
    const auto counts = store_->count_by_state();
    return {{"status", shutting_down_ ? "stopping" : "ok"},
            {"version", DEM_VERSION},
            {"uptime_seconds", std::chrono::duration<double>(Clock::now() - started_).count()},
            {"queued", counts.at(state::queued)},
            {"running", counts.at(state::running)},
            {"workers", config_.workers},
            {"busy_workers", running_.size()},
            {"database", "ok"}};
}

ServiceSnapshot Service::snapshot() {
    ServiceSnapshot s;
    s.jobs_by_state = store_->count_by_state();
    s.queue_length = s.jobs_by_state[state::queued];
    s.running_workers = static_cast<std::int64_t>(running_.size());
    s.worker_slots = config_.workers;
    for (const auto& [id, j] : running_) {
        double v = 0;
        if (j->progress.is_object() && j->progress.contains("steps_per_second") &&
            j->progress["steps_per_second"].is_number())
            v = j->progress["steps_per_second"].get<double>();
        s.steps_per_second += v;
        s.job_steps_per_second.emplace_back(id, v);
    }
    return s;
}

// ---- stop -----------------------------------------------------------------------------------

void Service::shutdown(std::function<void()> done) {
    if (shutting_down_)
        return;
    shutting_down_ = true;
    shutdown_done_ = std::move(done);
    for (const auto& [id, j] : running_) {
        j->suspend_requested = true;
        log_info("job " + id + ": asking worker " + std::to_string(j->pid) +
                 " to checkpoint and stop");
        signal_worker(*j, wp::suspend_signal);
    }
    shutdown_timer_.expires_after(to_ms(config_.shutdown_grace));
    shutdown_timer_.async_wait([this](const boost::system::error_code& ec) {
        if (ec)
            return;
        if (!running_.empty())
            log_warning("workers still running after " + std::to_string(config_.shutdown_grace) +
                        " s: SIGKILL");
        kill_all();
    });
    check_shutdown_done();
}

void Service::kill_all() {
    for (const auto& [id, j] : running_) {
        j->suspend_requested = true;
        signal_worker(*j, SIGKILL);
    }
}

void Service::check_shutdown_done() {
    if (!shutting_down_ || !running_.empty() || !shutdown_done_)
        return;
    stopped_ = true;
    shutdown_timer_.cancel();
    sweep_timer_.cancel();
    boost::system::error_code ignored;
    sigchld_.cancel(ignored);
    auto done = std::move(shutdown_done_);
    shutdown_done_ = nullptr;
    done();
}

} // namespace dem::server::daemon
