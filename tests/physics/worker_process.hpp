// dem-worker as a child process, for the physics tests built with DEM_WORKER (its path).
#pragma once

#include <cstdio>
#include <string>
#include <vector>

#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

namespace dem::test {

// Runs dem-worker with args, its stdout to /dev/null; returns its exit status (minus the signal
// that ended it), or -1 at once when not wait_for_it. pid_out: the child's pid.
inline int run_worker(const std::vector<std::string>& args, pid_t* pid_out = nullptr,
                      bool wait_for_it = true) {
    const pid_t pid = fork();
    if (pid == 0) {
        std::vector<char*> argv;
        std::string bin = DEM_WORKER;
        argv.push_back(bin.data());
        std::vector<std::string> copy = args;
        for (auto& a : copy)
            argv.push_back(a.data());
        argv.push_back(nullptr);
        std::freopen("/dev/null", "w", stdout);
        execv(bin.c_str(), argv.data());
        _exit(127);
    }
    if (pid_out)
        *pid_out = pid;
    if (!wait_for_it)
        return -1;
    int status = 0;
    waitpid(pid, &status, 0);
    return WIFEXITED(status) ? WEXITSTATUS(status) : -WTERMSIG(status);
}

} // namespace dem::test
