#include "server/worker/job_runner.hpp"

#include "server/worker/job_run.hpp"

#include "dem_build_version.hpp"

namespace dem::server {

const char* engine_version() {
    return DEM_GIT_DESCRIBE;
}

JobOutcome run_job(const proto::JobSpec& spec, PreparedJob job, const std::string& out_dir,
                   const RunOptions& options, const EventSink& on_event) {
    JobRun run(spec, std::move(job), out_dir, options, on_event);
    run.begin();
    run.resume();
    run.run_stages();
    return run.finish();
}

} // namespace dem::server
