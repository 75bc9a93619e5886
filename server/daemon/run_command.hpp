// Running a program and collecting what it prints: the Slurm executor's sbatch, squeue, sacct
// and scancel (server/daemon/slurm_executor.cpp).
#pragma once

#include <string>
#include <vector>

namespace dem::server::daemon {

struct CommandResult {
    int status = -1; // the exit status; -1: could not run, or killed at the timeout
    std::string out, err;
};
// Runs argv (no shell) with stdin from /dev/null, waits at most timeout_seconds.
CommandResult run_command(const std::vector<std::string>& argv, double timeout_seconds);

} // namespace dem::server::daemon
