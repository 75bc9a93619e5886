// The job object both APIs answer with (docs/service.md).
#include "server/daemon/service.hpp"

#include "server/daemon/util.hpp"

namespace dem::server::daemon {

namespace fs = std::filesystem;
using nlohmann::json;
using Clock = std::chrono::steady_clock;
namespace wp = proto::worker;

json job_to_json(const JobRecord& r, const json* live_progress) {
    auto time_or_null = [](const std::optional<std::int64_t>& t) -> json {
        return t ? json(format_rfc3339(*t)) : json(nullptr);
    };
    json j = {{"id", r.id},
              {"name", r.name},
              {"state", r.state},
              {"priority", r.priority},
              {"submitted_at", format_rfc3339(r.submitted_at)},
              {"started_at", time_or_null(r.started_at)},
              {"finished_at", time_or_null(r.finished_at)},
              {"progress", live_progress ? *live_progress : parse_json_or_null(r.progress)},
              {"stop_reason", r.stop_reason ? json(*r.stop_reason) : json(nullptr)},
              {"error", nullptr},
              {"summary", parse_json_or_null(r.summary)},
              {"cancel_requested", r.cancel_requested},
              {"attempts", r.attempts},
              {"sweep", r.sweep_id ? json(*r.sweep_id) : json(nullptr)},
              {"parameters", parse_json_or_null(r.parameters)},
              {"executor", r.executor ? json(*r.executor) : json(nullptr)},
              {"slurm_job_id", r.slurm_job_id ? json(*r.slurm_job_id) : json(nullptr)},
              {"slurm_state", nullptr}};
    if (r.error_code)
        j["error"] = {{"code", *r.error_code}, {"message", r.error_message.value_or("")}};
    return j;
}

} // namespace dem::server::daemon
