// The end of a job's life: deletion on request (job.delete, sweep.delete) and by retention
// (--retention-days). The record goes first, then the folder: a demd killed between the two
// leaves a folder no record names (only disk), never a record without its files. An input that
// jobs read and none reads any more goes too, once it was last uploaded orphan-input-grace ago
// (a client that has just uploaded it again is about to submit the job that reads it).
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
    try {
        store_->erase(id);
    } catch (const StateError& e) {
        throw ApiError(ErrorCode::conflict, e.what(), {{"id", id}});
    } catch (const SqliteError& e) {
        throw storage_error("cannot delete the job", e);
    }
    remove_job_files(id);
    log_info("job " + id + ": deleted (was " + r->state + ")");
    guarded("removing inputs", [&] { remove_orphan_inputs(); });
    // Watchers of a queued job hear its end: the last object, marked deleted.
    json job = job_json(*r);
    job["deleted"] = true;
    end_watchers(id, job);
    return {{"id", id}, {"deleted", true}, {"state", r->state}};
}

void Service::remove_job_files(const std::string& id) {
    std::error_code ec;
    fs::remove_all(job_dir(id), ec);
    if (ec)
        log_warning("job " + id + ": its record is deleted but its folder is not: " + ec.message());
}

void Service::remove_orphan_inputs() {
    const std::int64_t before =
        now_ms() - static_cast<std::int64_t>(config_.orphan_input_grace * 1000);
    for (const std::string& in : store_->orphan_inputs(before)) {
        if (!store_->erase_input(in, before))
            continue;
        std::error_code ec;
        fs::remove(input_path(in), ec);
        if (ec)
            log_warning("input " + in + ": cannot remove its file: " + ec.message());
        else
            log_info("input " + in + ": removed (no job reads it any more)");
    }
}

void Service::apply_retention() {
    const auto now = Clock::now();
    if (last_retention_ != Clock::time_point{} &&
        now - last_retention_ < to_ms(config_.retention_interval))
        return;
    last_retention_ = now;
    if (config_.retention_days > 0) {
        const auto cutoff =
            now_ms() - static_cast<std::int64_t>(config_.retention_days * 86'400'000.0);
        // A bounded batch a pass: a first start over years of jobs does not hold the strand.
        const std::vector<std::string> ids = store_->ended_before(cutoff, 500);
        for (const std::string& id : ids) {
            store_->erase(id);
            remove_job_files(id);
        }
        for (const std::string& sweep : store_->empty_sweeps_before(cutoff))
            store_->erase_sweep(sweep);
        if (!ids.empty())
            log_info("retention: deleted " + std::to_string(ids.size()) +
                     " job(s) ended more than " + std::to_string(config_.retention_days) +
                     " days ago");
        if (ids.size() == 500)
            last_retention_ = {}; // more are due: go on at the next tick
    }
    remove_orphan_inputs();
}

} // namespace dem::server::daemon
