// The queue: starts queued jobs, highest priority first, while workers are free.
#include "server/daemon/service.hpp"

#include "server/daemon/log.hpp"
#include "server/daemon/running_job.hpp"
#include "server/daemon/util.hpp"

#include "proto/job_spec.hpp"

#include <filesystem>
#include <string>
#include <vector>

namespace dem::server::daemon {

namespace fs = std::filesystem;
using nlohmann::json;
namespace wp = proto::worker;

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
    double max_wall_seconds = 0;
    try {
        const proto::RunSpec run = proto::parse_run_spec(json::parse(r.spec));
        if (run.threads > 0)
            threads = std::min(threads, run.threads);
        max_wall_seconds = run.max_wall_seconds;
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
    // Provenance (docs/results.md): what made the result, written into it by the worker.
    if (worker_has_provenance_) {
        for (const auto& [flag, value] :
             {std::pair{wp::flag::job_id, std::optional<std::string>(r.id)},
              std::pair{wp::flag::sweep_id, r.sweep_id},
              std::pair{wp::flag::created_at,
                        std::optional<std::string>(format_rfc3339(r.submitted_at))},
              std::pair{wp::flag::input_name, r.input_name}}) {
            if (value) {
                argv.emplace_back(flag);
                argv.push_back(*value);
            }
        }
    }
    const bool resuming = worker_can_resume_ && fs::exists(fs::path(dir) / wp::checkpoint_file);
    if (resuming)
        argv.emplace_back(wp::flag::resume);
    try {
        executor(config_.executor)
            .start(r, WorkerLaunch{std::move(argv), threads, max_wall_seconds, resuming});
    } catch (const std::exception& e) {
        running_.erase(r.id);
        fail_to_start(e.what());
    }
}

} // namespace dem::server::daemon
