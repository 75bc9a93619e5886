// The Slurm executor's pure parts (docs/cluster.md): the batch script that runs dem-worker in
// a job's folder, the sbatch command line, and reading what sbatch, squeue and sacct print. The
// executor (slurm_executor.hpp) runs the commands (run_command.hpp) and drives them.
#pragma once

#include "server/daemon/config.hpp"

#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace dem::server::daemon::slurm {

// Files of a job's folder on the Slurm executor, besides the worker's own.
inline constexpr std::string_view script_file = "slurm-job.sh"; // the batch script
inline constexpr std::string_view events_file = "events.jsonl"; // the worker's stdout
inline constexpr std::string_view exit_file = "worker.exit";    // its exit status, at its end
inline constexpr std::string_view log_file = "slurm.out";       // the batch job's own output

// The path of one of those files in a job's folder.
inline std::string file_in(const std::string& dir, std::string_view name) {
    return dir + "/" + std::string(name);
}

// The batch script: in `dir`, removes the last attempt's exit file, runs worker_argv with its
// stdout appended to events.jsonl and its stderr to worker.stderr, passes on USR1 (the time
// limit's warning) and INT (demd's cancel), and writes the worker's exit status into
// worker.exit (written then renamed) before exiting with it.
std::string batch_script(const std::vector<std::string>& worker_argv, const std::string& dir);

// sbatch's arguments (without "sbatch"): --parsable, the job's name (demd-ID), threads as
// --cpus-per-task, the time limit in minutes, the warning signal, --requeue, the partition and
// account, the output file, the extra arguments last, then the script.
std::vector<std::string> sbatch_args(const SlurmSettings& s, const std::string& job_id,
                                     const std::string& dir, int threads, int time_minutes);
// The time limit of a job: its run.max_wall_seconds plus the time to start, analyse and write
// (5 minutes), and the warning's seconds, in whole minutes.
int time_limit_minutes(double max_wall_seconds, int signal_seconds);

// The job id in sbatch --parsable's output ("1234" or "1234;cluster"), or nullopt.
std::optional<std::string> parse_sbatch_id(std::string_view out);
// squeue -h -o "%i %T": job id -> state (PENDING, RUNNING, COMPLETING, ...).
std::map<std::string, std::string> parse_squeue(std::string_view out);

struct SacctRecord {
    std::string state; // COMPLETED, FAILED, CANCELLED, TIMEOUT, NODE_FAIL, ...
    int exit_code = 0;
    int signal = 0;
};
// sacct -n -P -o JobID,State,ExitCode: the line of the job itself (not its steps), or
// nullopt. A state such as "CANCELLED by 0" is cut to its first word.
std::optional<SacctRecord> parse_sacct(std::string_view out, const std::string& job_id);

} // namespace dem::server::daemon::slurm
