#include "server/daemon/worker_process.hpp"

#include <fcntl.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cerrno>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <sstream>
#include <stdexcept>

namespace dem::server::daemon {

namespace {

[[noreturn]] void child_fail(int report_fd, int err) {
    // Only async-signal-safe calls after fork.
    const ssize_t n = ::write(report_fd, &err, sizeof err);
    (void)n;
    ::_exit(127);
}

} // namespace

SpawnedWorker spawn_worker(const std::vector<std::string>& argv, const std::string& stderr_path,
                           int death_signal) {
    if (argv.empty())
        throw std::invalid_argument("spawn_worker: empty argv");
    // Everything the child needs is prepared before fork: no allocation after it.
    std::vector<char*> args;
    args.reserve(argv.size() + 1);
    for (const std::string& a : argv)
        args.push_back(const_cast<char*>(a.c_str()));
    args.push_back(nullptr);

    int out[2], report[2];
    if (::pipe2(out, O_CLOEXEC) != 0)
        throw std::runtime_error(std::string("pipe: ") + std::strerror(errno));
    if (::pipe2(report, O_CLOEXEC) != 0) {
        const int e = errno;
        ::close(out[0]);
        ::close(out[1]);
        throw std::runtime_error(std::string("pipe: ") + std::strerror(e));
    }
    const int err_fd = ::open(stderr_path.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
    if (err_fd < 0) {
        const int e = errno;
        for (int fd : {out[0], out[1], report[0], report[1]})
            ::close(fd);
        throw std::runtime_error("cannot open '" + stderr_path + "': " + std::strerror(e));
    }
    const pid_t parent = ::getpid();
    const pid_t pid = ::fork();
    if (pid < 0) {
        const int e = errno;
        for (int fd : {out[0], out[1], report[0], report[1], err_fd})
            ::close(fd);
        throw std::runtime_error(std::string("fork: ") + std::strerror(e));
    }
    if (pid == 0) {
        // Child.
        if (::prctl(PR_SET_PDEATHSIG, death_signal) != 0)
            child_fail(report[1], errno);
        if (::getppid() != parent) // demd died between fork and prctl
            ::_exit(126);
        ::setpgid(0, 0);
        struct sigaction dfl {};
        dfl.sa_handler = SIG_DFL;
        for (int s = 1; s < NSIG; ++s)
            ::sigaction(s, &dfl, nullptr); // fails harmlessly for SIGKILL/SIGSTOP and RT gaps
        sigset_t none;
        sigemptyset(&none);
        ::sigprocmask(SIG_SETMASK, &none, nullptr);
        const int null_fd = ::open("/dev/null", O_RDONLY);
        if (null_fd < 0 || ::dup2(null_fd, 0) < 0 || ::dup2(out[1], 1) < 0 || ::dup2(err_fd, 2) < 0)
            child_fail(report[1], errno);
        // Keep only 0, 1, 2 and the report pipe (as 3, close-on-exec): sockets and other
        // descriptors of demd (not all opened close-on-exec) must not leak into the worker,
        // where they would outlive a killed demd and hold its listening ports.
        if (report[1] != 3 && ::dup2(report[1], 3) < 0)
            child_fail(report[1], errno);
        ::fcntl(3, F_SETFD, FD_CLOEXEC);
        if (::close_range(4, ~0U, 0) != 0) {
            for (int fd = 4; fd < 65536; ++fd)
                ::close(fd);
        }
        ::execv(args[0], args.data());
        child_fail(3, errno);
    }
    ::close(out[1]);
    ::close(report[1]);
    ::close(err_fd);
    int child_errno = 0;
    ssize_t n;
    do {
        n = ::read(report[0], &child_errno, sizeof child_errno);
    } while (n < 0 && errno == EINTR);
    ::close(report[0]);
    if (n == static_cast<ssize_t>(sizeof child_errno)) {
        ::close(out[0]);
        int status = 0;
        while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
        }
        throw std::runtime_error("cannot start '" + argv[0] + "': " + std::strerror(child_errno));
    }
    const int flags = ::fcntl(out[0], F_GETFL);
    ::fcntl(out[0], F_SETFL, flags | O_NONBLOCK);
    return {pid, out[0]};
}

bool process_matches(pid_t pid, const std::vector<std::string>& needles) {
    if (pid <= 0 || (::kill(pid, 0) != 0 && errno != EPERM))
        return false;
    std::ifstream f("/proc/" + std::to_string(pid) + "/cmdline", std::ios::binary);
    if (!f)
        return false;
    std::ostringstream s;
    s << f.rdbuf();
    std::string cmd = s.str();
    if (cmd.empty()) // a zombie has no command line
        return false;
    for (char& c : cmd)
        if (c == '\0')
            c = ' ';
    for (const std::string& n : needles)
        if (cmd.find(n) == std::string::npos)
            return false;
    return true;
}

std::string signal_name(int sig) {
    const char* abbrev = sigabbrev_np(sig);
    if (abbrev == nullptr)
        return "signal " + std::to_string(sig);
    return std::string("SIG") + abbrev;
}

std::string file_tail(const std::string& path, std::size_t max_bytes) {
    std::ifstream f(path, std::ios::binary | std::ios::ate);
    if (!f)
        return "";
    const auto size = static_cast<std::size_t>(f.tellg());
    const std::size_t start = size > max_bytes ? size - max_bytes : 0;
    f.seekg(static_cast<std::streamoff>(start));
    std::string s(size - start, '\0');
    f.read(s.data(), static_cast<std::streamsize>(s.size()));
    s.resize(static_cast<std::size_t>(f.gcount()));
    if (start > 0) {
        const auto nl = s.find('\n');
        if (nl != std::string::npos)
            s.erase(0, nl + 1);
    }
    while (!s.empty() && (s.back() == '\n' || s.back() == '\r'))
        s.pop_back();
    return s;
}

std::string run_help(const std::string& binary) {
    std::string cmd = "'";
    for (const char c : binary) {
        if (c == '\'')
            cmd += "'\\''";
        else
            cmd += c;
    }
    cmd += "' --help 2>/dev/null";
    FILE* p = ::popen(cmd.c_str(), "r");
    if (p == nullptr)
        return "";
    std::string out;
    std::array<char, 4096> buf{};
    std::size_t n;
    while ((n = std::fread(buf.data(), 1, buf.size(), p)) > 0)
        out.append(buf.data(), n);
    ::pclose(p);
    return out;
}

} // namespace dem::server::daemon
