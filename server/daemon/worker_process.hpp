// Starting and recognising dem-worker processes. The caller owns the returned pid (reaps it
// with waitpid) and the stdout pipe's read end.
#pragma once

#include <sys/types.h>

#include <string>
#include <vector>

namespace dem::server::daemon {

struct SpawnedWorker {
    pid_t pid = -1;
    int stdout_fd = -1; // read end of the worker's stdout (close-on-exec, non-blocking)
};

// fork + exec of argv (argv[0] an absolute path). The child: stdin /dev/null, stdout a pipe,
// stderr appended to stderr_path, its own process group (a Ctrl-C at demd's terminal reaches
// only demd, which stops its workers itself), default signal dispositions and an empty signal
// mask, and PR_SET_PDEATHSIG(death_signal) so that it hears of demd's death (even kill -9).
// Throws std::runtime_error when the program cannot be started (the exec error is reported
// through a close-on-exec pipe).
SpawnedWorker spawn_worker(const std::vector<std::string>& argv, const std::string& stderr_path,
                           int death_signal);

// Whether pid is alive and its command line contains every needle (to recognise a worker left
// running by an earlier demd before signalling it).
bool process_matches(pid_t pid, const std::vector<std::string>& needles);

// "SIGKILL"; "signal 42" for unknown ones.
std::string signal_name(int sig);

// The last max_bytes of a text file (from a line start when possible); "" if unreadable.
std::string file_tail(const std::string& path, std::size_t max_bytes);

// Runs `binary --help` and returns its stdout ("" on failure).
std::string run_help(const std::string& binary);

} // namespace dem::server::daemon
