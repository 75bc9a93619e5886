// Sweeps on the service strand: one submit stores the sweep and every child in one transaction
// (a kill -9 keeps all or none); the children are ordinary jobs of the queue; the sweep's state
// is read from theirs.
#include "server/daemon/service.hpp"

#include "server/daemon/log.hpp"
#include "server/daemon/service_internal.hpp"
#include "server/daemon/sweep_table.hpp"
#include "server/daemon/util.hpp"

#include <boost/asio/post.hpp>

#include <filesystem>

namespace dem::server::daemon {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// queued while every job waits, running while any runs or waits beside ended ones; once all
// ended: failed if any failed, else cancelled if any was cancelled, else succeeded.
std::string sweep_state(const std::map<std::string, std::int64_t>& n) {
    const std::int64_t ended =
        n.at(state::succeeded) + n.at(state::failed) + n.at(state::cancelled);
    if (n.at(state::running) > 0 || (n.at(state::queued) > 0 && ended > 0))
        return state::running;
    if (n.at(state::queued) > 0)
        return state::queued;
    if (n.at(state::failed) > 0)
        return state::failed;
    if (n.at(state::cancelled) > 0)
        return state::cancelled;
    return state::succeeded;
}

// The sweep's parameters as stored ([[PATH, [VALUES...]], ...]) as {PATH: [VALUES...]}, in
// column order (nlohmann's objects keep their keys sorted, as the paths are).
json stored_parameters(const SweepRecord& s) {
    json out = json::object();
    const json stored = parse_json_or_null(s.parameters);
    if (stored.is_array())
        for (const json& p : stored)
            if (p.is_array() && p.size() == 2 && p[0].is_string())
                out[p[0].get<std::string>()] = p[1];
    return out;
}

ApiError no_sweep(const std::string& id) {
    return ApiError(ErrorCode::not_found, "no sweep '" + id + "'", {{"id", id}});
}

} // namespace

json Service::sweep_json(const SweepRecord& s, bool with_jobs) {
    const std::vector<JobRecord> jobs = store_->sweep_jobs(s.id);
    std::map<std::string, std::int64_t> counts{{state::queued, 0},
                                               {state::running, 0},
                                               {state::succeeded, 0},
                                               {state::failed, 0},
                                               {state::cancelled, 0}};
    for (const JobRecord& j : jobs)
        ++counts[j.state];
    const json parameters = stored_parameters(s);
    json o = {{"id", s.id},
              {"name", s.name},
              {"mode", s.mode},
              {"state", sweep_state(counts)},
              {"priority", s.priority},
              {"created_at", format_rfc3339(s.created_at)},
              {"parameters", parameters},
              {"counts", counts},
              {"size", jobs.size()}};
    if (with_jobs) {
        const std::vector<StageColumn> stages = stage_columns(jobs);
        json list = json::array();
        for (const JobRecord& j : jobs) {
            list.push_back({{"id", j.id},
                            {"parameters", parse_json_or_null(j.parameters)},
                            {"state", j.state},
                            {"headline", job_headline(j, stages)}});
        }
        o["jobs"] = std::move(list);
    }
    return o;
}

Outcome Service::submit_sweep(const PreparedSweep& p) {
    if (shutting_down_)
        return Outcome::fail(
            ApiError(ErrorCode::unavailable, "demd is shutting down: submit again later"));
    if (p.idempotency_key) {
        if (const auto existing = store_->find_sweep_by_idempotency_key(*p.idempotency_key)) {
            if (existing->request_hash == p.request_hash)
                return Outcome::ok(sweep_json(*existing, true), 200);
            return Outcome::fail(ApiError(ErrorCode::conflict,
                                          "idempotency_key '" + *p.idempotency_key +
                                              "' was used for a different sweep (" + existing->id +
                                              ")",
                                          {{"field", "idempotency_key"}, {"sweep", existing->id}}));
        }
    }
    const auto counts = store_->count_by_state();
    if (static_cast<std::size_t>(counts.at(state::queued)) + p.jobs.size() >
        config_.max_queued_jobs)
        return Outcome::fail(ApiError(
            ErrorCode::limit_exceeded,
            "the queue cannot take the sweep's " + std::to_string(p.jobs.size()) +
                " jobs: " + std::to_string(counts.at(state::queued)) + " of at most " +
                std::to_string(config_.max_queued_jobs) + " are waiting (limit max_queued_jobs)",
            {{"limit", "max_queued_jobs"}}, 429));
    SweepRecord s;
    s.id = "sw-" + random_hex(8);
    s.name = p.name;
    s.mode = p.mode;
    s.parameters = p.parameters.dump();
    s.priority = p.priority;
    s.idempotency_key = p.idempotency_key;
    s.request_hash = p.request_hash;
    s.created_at = now_ms();
    std::vector<JobRecord> jobs(p.jobs.size());
    auto remove_folders = [&] {
        std::error_code ec;
        for (const JobRecord& j : jobs)
            if (!j.id.empty())
                fs::remove_all(job_dir(j.id), ec);
    };
    for (std::size_t k = 0; k < p.jobs.size(); ++k) {
        json worker_spec;
        std::optional<ApiError> e = prepare_job(p.jobs[k], jobs[k], worker_spec);
        if (!e)
            e = create_job_folder(jobs[k], worker_spec);
        if (e) {
            remove_folders();
            e->message = "sweep point " + p.jobs[k].parameters.dump() + ": " + e->message;
            e->details["parameters"] = p.jobs[k].parameters;
            return Outcome::fail(std::move(*e));
        }
        jobs[k].sweep_id = s.id;
        jobs[k].idempotency_key.reset(); // the sweep's key stands for all of them
    }
    try {
        store_->insert_sweep(s, jobs);
    } catch (const std::exception& e) {
        remove_folders();
        return Outcome::fail(storage_error("cannot store the sweep", e));
    }
    log_info("sweep " + s.id + ": submitted (" + s.name + ", " + std::to_string(jobs.size()) +
             " jobs, " + s.mode + ")");
    asio::post(strand_, [this] { guarded("schedule", [&] { schedule(); }); });
    return Outcome::ok(sweep_json(s, true), 201);
}

json Service::sweep_status(const std::string& id) {
    const auto s = store_->get_sweep(id);
    if (!s)
        throw no_sweep(id);
    return sweep_json(*s, true);
}

json Service::sweep_list(std::optional<std::int64_t> before_seq, std::int64_t limit) {
    std::vector<SweepRecord> rows = store_->list_sweeps(before_seq, limit + 1);
    json next = nullptr;
    if (static_cast<std::int64_t>(rows.size()) > limit) {
        rows.pop_back();
        next = std::to_string(rows.back().seq);
    }
    json list = json::array();
    for (const SweepRecord& s : rows)
        list.push_back(sweep_json(s, false));
    return {{"sweeps", list}, {"next_cursor", next}};
}

json Service::sweep_cancel(const std::string& id) {
    const auto s = store_->get_sweep(id);
    if (!s)
        throw no_sweep(id);
    // Queued jobs end at once; running ones are asked to stop as job.cancel asks them.
    for (const JobRecord& j : store_->sweep_jobs(id))
        if (!is_terminal(j.state))
            cancel(j.id, [](const Outcome&) {});
    log_info("sweep " + id + ": cancelled");
    return sweep_json(*s, true);
}

json Service::delete_sweep(const std::string& id) {
    const auto s = store_->get_sweep(id);
    if (!s)
        throw no_sweep(id);
    const std::vector<JobRecord> jobs = store_->sweep_jobs(id);
    for (const JobRecord& j : jobs)
        if (j.state == state::running)
            throw ApiError(ErrorCode::conflict,
                           "sweep " + id + " has running jobs (" + j.id +
                               "): cancel it first (sweep.cancel), then delete it",
                           {{"id", id}, {"job", j.id}});
    for (const JobRecord& j : jobs)
        delete_job(j.id);
    try {
        store_->erase_sweep(id);
    } catch (const SqliteError& e) {
        throw storage_error("cannot delete the sweep", e);
    }
    log_info("sweep " + id + ": deleted with its " + std::to_string(jobs.size()) + " jobs");
    return {{"id", id}, {"deleted", true}, {"jobs", jobs.size()}};
}

std::string Service::sweep_table(const std::string& id) {
    const auto s = store_->get_sweep(id);
    if (!s)
        throw no_sweep(id);
    const json parameters = stored_parameters(*s); // kept: items() is a view of it
    std::vector<std::string> paths;
    for (const auto& [path, values] : parameters.items())
        paths.push_back(path);
    return sweep_csv(paths, store_->sweep_jobs(id));
}

} // namespace dem::server::daemon
