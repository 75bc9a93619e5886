// The end of a job's life: deletion on request (job.delete, sweep.delete) and by retention
// (--retention-days). The record goes first, in one transaction with the input it alone read;
// then the folder. A demd killed between the two leaves a folder no record names (only disk),
// never a record without its files.
#include "server/daemon/service.hpp"

#include "server/daemon/log.hpp"
#include "server/daemon/service_internal.hpp"
#include "server/daemon/util.hpp"

#include <filesystem>

namespace dem::server::daemon {

namespace fs = std::filesystem;
using nlohmann::json;
using Clock = std::chrono::steady_clock;

json Service::delete_job(const std::string& id) {
    const auto r = store_->get(id);
    if (!r)
        throw ApiError(ErrorCode::not_found, "no job '" + id + "'", {{"id", id}});
    if (r->state == state::running)
        throw ApiError(ErrorCode::conflict,
                       "job " + id + " is running: cancel it first (job.cancel), then delete it",
                       {{"id", id}, {"state", r->state}});
    std::optional<std::string> orphan;
    try {
        orphan = store_->erase(id);
    } catch (const StateError& e) {
        throw ApiError(ErrorCode::conflict, e.what(), {{"id", id}});
    } catch (const SqliteError& e) {
        throw storage_error("cannot delete the job", e);
    }
    remove_job_files(id, orphan);
    log_info("job " + id + ": deleted (was " + r->state + ")" +
             (orphan ? ", and its input " + *orphan : ""));
    // Watchers of a queued job hear its end: the last object, marked deleted.
    if (const auto it = watchers_.find(id); it != watchers_.end()) {
        json job = job_json(*r);
        job["deleted"] = true;
        const std::vector<Watcher> list = it->second;
        for (const Watcher& w : list)
            watch_jobs_.erase(w.token);
        watchers_.erase(id);
        for (const Watcher& w : list)
            w.fn("end", job);
    }
    return {{"id", id}, {"deleted", true}, {"state", r->state}};
}

void Service::remove_job_files(const std::string& id,
                               const std::optional<std::string>& orphan_input) {
    std::error_code ec;
    fs::remove_all(job_dir(id), ec);
    if (ec)
        log_warning("job " + id + ": its record is deleted but its folder is not: " + ec.message());
    if (orphan_input) {
        fs::remove(input_path(*orphan_input), ec);
        if (ec)
            log_warning("input " + *orphan_input + ": cannot remove its file: " + ec.message());
    }
}

void Service::apply_retention() {
    if (config_.retention_days <= 0)
        return;
    const auto now = Clock::now();
    if (last_retention_ != Clock::time_point{} &&
        now - last_retention_ < to_ms(config_.retention_interval))
        return;
    last_retention_ = now;
    const auto cutoff = now_ms() - static_cast<std::int64_t>(config_.retention_days * 86'400'000.0);
    // A bounded batch a tick: a first start over years of jobs does not hold the strand.
    const std::vector<std::string> ids = store_->ended_before(cutoff, 500);
    for (const std::string& id : ids) {
        const auto orphan = store_->erase(id);
        remove_job_files(id, orphan);
    }
    for (const std::string& sweep : store_->empty_sweeps_before(cutoff))
        store_->erase_sweep(sweep);
    if (!ids.empty())
        log_info("retention: deleted " + std::to_string(ids.size()) + " job(s) ended more than " +
                 std::to_string(config_.retention_days) + " days ago");
    if (ids.size() == 500)
        last_retention_ = {}; // more are due: go on at the next tick
}

} // namespace dem::server::daemon
