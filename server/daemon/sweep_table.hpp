// The headline of a sweep's jobs: the numbers sweep.status shows for each job and table.csv
// lists one row a job (docs/service.md, "Sweeps"). Read from the jobs' summaries; pure.
#pragma once

#include "server/daemon/job_store.hpp"

#include <nlohmann/json.hpp>

#include <string>
#include <vector>

namespace dem::server::daemon {

// A stage's headline number: its column, the stage's index and the summary key it comes from.
struct StageColumn {
    std::string column; // "avalanche_angle", or "stage2.avalanche_angle" when two stages have it
    std::size_t stage = 0;
    std::string key;
};

// The stage columns of these jobs' protocols, in stage order.
std::vector<StageColumn> stage_columns(const std::vector<JobRecord>& jobs);

// {"steps", "stop_reason", "final_mean_height", "contact_number", "packing_fraction",
//  "pressure", then each stage column}: null where the job has no such number (yet).
nlohmann::json job_headline(const JobRecord& job, const std::vector<StageColumn>& stages);

// table.csv (RFC 4180): the parameter columns by their dotted paths, then id, state and the
// headline, one row a job in sweep order.
std::string sweep_csv(const std::vector<std::string>& parameter_paths,
                      const std::vector<JobRecord>& jobs);

} // namespace dem::server::daemon
