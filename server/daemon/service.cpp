// Service: its start (recovery of an earlier demd's jobs), the API's rules for submit, cancel
// and inputs, and the stop. The queue is in scheduler.cpp, the workers' lines and ends in
// worker_supervisor.cpp, the watchers in watchers.cpp; the executors run the workers.
#include "server/daemon/service.hpp"
#include "proto/version.hpp"

#include "server/daemon/files.hpp"
#include "server/daemon/local_executor.hpp"
#include "server/daemon/log.hpp"
#include "server/daemon/running_job.hpp"
#include "server/daemon/service_internal.hpp"
#include "server/daemon/slurm_executor.hpp"
#include "server/daemon/util.hpp"
#include "server/daemon/worker_process.hpp"

#include "proto/job_spec.hpp"

#include <boost/asio/post.hpp>

#include <csignal>
#include <filesystem>
#include <fstream>
#include <sstream>

namespace dem::server::daemon {

namespace fs = std::filesystem;
using nlohmann::json;
using Clock = std::chrono::steady_clock;
namespace wp = proto::worker;

Service::Service(asio::io_context& io, const Config& config, Metrics& metrics)
    : io_(io), config_(config), metrics_(metrics), strand_(asio::make_strand(io)),
      tick_timer_(strand_), shutdown_timer_(strand_), started_(Clock::now()) {
    ExecutorHost& host = *this;
    executors_[static_cast<std::size_t>(ExecutorKind::local)] =
        std::make_unique<LocalExecutor>(strand_, config_, host);
    executors_[static_cast<std::size_t>(ExecutorKind::slurm)] =
        std::make_unique<SlurmExecutor>(strand_, config_, host);
}

Service::~Service() = default;

std::string Service::job_dir(const std::string& id) const {
    return config_.data_dir + "/jobs/" + id;
}

std::string Service::input_path(const std::string& id) const {
    return config_.data_dir + "/inputs/" + id + ".txt";
}

void Service::start() {
    // A database emptied or truncated to nothing beside job folders would start a new, empty
    // store and hide every job: refuse, saying what was found.
    const std::string db = config_.data_dir + "/demd.db";
    std::error_code ec;
    if (fs::exists(db, ec) && fs::file_size(db, ec) == 0 && !ec) {
        std::size_t folders = 0;
        for (const auto& entry : fs::directory_iterator(config_.data_dir + "/jobs", ec))
            folders += entry.is_directory() ? 1 : 0;
        if (folders > 0)
            throw std::runtime_error(
                db + " is empty (0 bytes) but " + config_.data_dir + "/jobs holds " +
                std::to_string(folders) +
                " job folder(s): the database was lost or truncated. Restore it from a backup, "
                "or move the jobs folder aside to start with an empty store");
    }
    store_ = std::make_unique<JobStore>(db);
    const std::string help = run_help(config_.worker_binary);
    if (help.empty())
        throw std::runtime_error("'" + config_.worker_binary +
                                 " --help' printed nothing: is it dem-worker?");
    worker_can_resume_ = help.find(wp::flag::resume) != std::string::npos;
    worker_has_provenance_ = help.find(wp::flag::job_id) != std::string::npos;
    if (!worker_can_resume_)
        log_warning("dem-worker has no --resume: jobs interrupted by a stop or crash of demd "
                    "restart from the beginning");
    executor(config_.executor).check();
    recover();
    for (const auto& e : executors_)
        e->run();
    housekeeping();
    asio::post(strand_, [this] { guarded("schedule", [&] { schedule(); }); });
}

void Service::recover() {
    for (const JobRecord& r : store_->with_state(state::running)) {
        // A batch job of an earlier demd runs on: followed again. A worker process is stopped.
        // No executor recorded (a store older than v4): a local worker.
        const auto kind = parse_executor_kind(r.executor.value_or(""));
        if (executor(kind.value_or(ExecutorKind::local)).reattach(r))
            continue;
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
    JobRecord r;
    json worker_spec;
    if (auto e = prepare_job(p, r, worker_spec))
        return Outcome::fail(std::move(*e));
    const auto counts = store_->count_by_state();
    if (static_cast<std::size_t>(counts.at(state::queued)) >= config_.max_queued_jobs)
        return Outcome::fail(
            ApiError(ErrorCode::limit_exceeded,
                     "the queue is full: " + std::to_string(config_.max_queued_jobs) +
                         " jobs waiting (limit max_queued_jobs)",
                     {{"limit", "max_queued_jobs"}}, 429));
    if (auto e = create_job_folder(r, worker_spec))
        return Outcome::fail(std::move(*e));
    try {
        store_->insert(r);
    } catch (const std::exception& e) {
        std::error_code ec;
        fs::remove_all(job_dir(r.id), ec);
        return Outcome::fail(storage_error("cannot store the job", e));
    }
    log_info("job " + r.id + ": submitted (" + r.name + ", priority " + std::to_string(r.priority) +
             ")");
    asio::post(strand_, [this] { guarded("schedule", [&] { schedule(); }); });
    const auto stored = store_->get(r.id);
    return Outcome::ok(job_json(*stored), 201);
}

std::optional<ApiError> Service::prepare_job(const PreparedSubmit& p, JobRecord& r,
                                             json& worker_spec) {
    worker_spec = p.spec;
    if (p.packing == PreparedSubmit::Packing::input) {
        const auto in = store_->get_input(p.input_id);
        if (!in)
            return ApiError(ErrorCode::not_found,
                            "packing.input: no uploaded input '" + p.input_id +
                                "' (upload it with input.upload or POST /v1/inputs)",
                            {{"field", "packing.input"}, {"id", p.input_id}});
        if (static_cast<std::size_t>(in->spheres) > config_.max_spheres)
            return ApiError(ErrorCode::limit_exceeded,
                            "packing.input: " + std::to_string(in->spheres) +
                                " spheres exceed the limit of " +
                                std::to_string(config_.max_spheres) + " (limit max_spheres)",
                            {{"field", "packing.input"}, {"limit", "max_spheres"}}, 422);
        worker_spec["packing"]["path"] = input_path(p.input_id);
        worker_spec["packing"].erase("input");
        r.input_id = p.input_id;
        r.input_name = in->name.value_or(in->id);
    } else if (p.packing == PreparedSubmit::Packing::path) {
        worker_spec["packing"]["path"] = p.packing_path; // its layout (columns) stays
        r.input_name = fs::path(p.packing_path).filename().string();
    }
    r.name = p.name;
    r.priority = p.priority;
    r.spec = p.spec.dump();
    r.idempotency_key = p.idempotency_key;
    r.request_hash = p.request_hash;
    r.submitted_at = now_ms();
    if (!p.parameters.is_null())
        r.parameters = p.parameters.dump();
    return std::nullopt;
}

std::optional<ApiError> Service::create_job_folder(JobRecord& r, const json& worker_spec) {
    for (int attempt = 0;; ++attempt) {
        r.id = random_hex(8);
        const std::string dir = job_dir(r.id);
        std::error_code ec;
        if (!fs::create_directory(dir, ec)) {
            if (attempt < 3 && !ec) // exists: a (very unlikely) id collision
                continue;
            return ApiError(ErrorCode::internal, "cannot create the job folder: " + ec.message());
        }
        try {
            write_file_atomically(dir + "/spec.json", worker_spec.dump(2) + "\n");
        } catch (const std::exception& e) {
            fs::remove_all(dir, ec);
            return storage_error("cannot store the job", e);
        }
        return std::nullopt;
    }
}

json Service::status(const std::string& id) {
    const auto r = store_->get(id);
    if (!r)
        throw ApiError(ErrorCode::not_found, "no job '" + id + "'", {{"id", id}});
    return job_json(*r);
}

json Service::list(const JobFilter& filter) {
    JobFilter f = filter;
    f.limit = filter.limit + 1; // one more: is there a next page?
    std::vector<JobRecord> rows = store_->list(f);
    json next = nullptr;
    if (static_cast<std::int64_t>(rows.size()) > filter.limit) {
        rows.pop_back();
        next = std::to_string(rows.back().seq);
    }
    json jobs = json::array();
    for (const JobRecord& r : rows)
        jobs.push_back(job_json(r));
    return {{"jobs", jobs}, {"next_cursor", next}};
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
    log_info("job " + id + ": cancelling (" + j->executor.describe_cancel(*j) + ")");
    j->executor.signal(*j, SIGTERM);
    j->kill_timer.expires_after(to_ms(config_.cancel_grace));
    j->kill_timer.async_wait([this, j](const boost::system::error_code& ec) {
        if (ec || j->exited)
            return;
        log_warning("job " + j->id + ": worker ignored SIGTERM for " +
                    std::to_string(config_.cancel_grace) + " s: SIGKILL");
        j->executor.signal(*j, SIGKILL);
    });
    notify(id, "state");
}

json Service::add_input(const InputRecord& rec) {
    store_->insert_input(rec);
    const auto stored = store_->get_input(rec.id);
    const InputRecord& r = stored ? *stored : rec;
    return {{"id", r.id},         {"name", r.name ? json(*r.name) : json(nullptr)},
            {"size", r.size},     {"spheres", r.spheres},
            {"sha256", r.sha256}, {"created_at", format_rfc3339(r.created_at)}};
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
            {"version", proto::version()},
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
    for (auto it = running_.begin(); it != running_.end();) {
        const auto& [id, j] = *it;
        if (j->executor.survives_shutdown()) {
            // It runs on without demd; the next start re-attaches to it.
            log_info("job " + id + ": left running as " + j->executor.describe(*j));
            j->finalized = true;
            it = running_.erase(it);
            continue;
        }
        j->suspend_requested = true;
        log_info("job " + id + ": asking " + j->executor.describe(*j) + " to checkpoint and stop");
        j->executor.signal(*j, wp::suspend_signal);
        ++it;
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
        j->executor.signal(*j, SIGKILL);
    }
}

void Service::check_shutdown_done() {
    if (!shutting_down_ || !running_.empty() || !shutdown_done_)
        return;
    guarded("recording ends", [&] { retry_pending_ends(); });
    for (const PendingEnd& e : pending_ends_)
        log_warning("job " + e.id +
                    ": its end is not recorded; the next start of demd finds it "
                    "running and runs it again");
    stopped_ = true;
    shutdown_timer_.cancel();
    tick_timer_.cancel();
    for (const auto& e : executors_)
        e->stop();
    auto done = std::move(shutdown_done_);
    shutdown_done_ = nullptr;
    done();
}

} // namespace dem::server::daemon
