#include "server/daemon/slurm.hpp"

#include <cmath>
#include <cstring>

namespace dem::server::daemon::slurm {

namespace {

// One word for bash: in single quotes, a quote as '\''.
std::string shell_quote(const std::string& s) {
    std::string out = "'";
    for (const char c : s)
        out += c == '\'' ? std::string("'\\''") : std::string(1, c);
    return out + "'";
}

std::vector<std::string_view> lines_of(std::string_view text) {
    std::vector<std::string_view> out;
    std::size_t at = 0;
    while (at < text.size()) {
        std::size_t nl = text.find('\n', at);
        if (nl == std::string_view::npos)
            nl = text.size();
        std::string_view line = text.substr(at, nl - at);
        while (!line.empty() && (line.back() == '\r' || line.back() == ' '))
            line.remove_suffix(1);
        while (!line.empty() && line.front() == ' ')
            line.remove_prefix(1);
        if (!line.empty())
            out.push_back(line);
        at = nl + 1;
    }
    return out;
}

bool all_digits(std::string_view s) {
    if (s.empty())
        return false;
    for (const char c : s)
        if (c < '0' || c > '9')
            return false;
    return true;
}

} // namespace

std::string batch_script(const std::vector<std::string>& worker_argv, const std::string& dir) {
    std::string command;
    for (const std::string& a : worker_argv) {
        if (!command.empty())
            command += ' ';
        command += shell_quote(a);
    }
    return "#!/bin/bash\n"
           "# Written by demd (docs/cluster.md): runs dem-worker in the job's folder. Its events\n"
           "# go to events.jsonl, which demd reads; its exit status to worker.exit.\n"
           "cd " +
           shell_quote(dir) +
           " || exit 1\n"
           "rm -f worker.exit\n" +
           command +
           " >>events.jsonl 2>>worker.stderr &\n"
           "pid=$!\n"
           "trap 'kill -USR1 $pid 2>/dev/null' USR1\n"
           "trap 'kill -INT $pid 2>/dev/null' INT\n"
           "trap 'kill -TERM $pid 2>/dev/null' TERM\n"
           "while :; do\n"
           "  wait \"$pid\"\n"
           "  status=$?\n"
           "  kill -0 \"$pid\" 2>/dev/null || break\n"
           "done\n"
           "echo \"$status\" >worker.exit.tmp && mv -f worker.exit.tmp worker.exit\n"
           "exit \"$status\"\n";
}

int time_limit_minutes(double max_wall_seconds, int signal_seconds) {
    const double seconds = max_wall_seconds + 300.0 + signal_seconds;
    return static_cast<int>(std::min(std::ceil(seconds / 60.0), 525600.0)); // a year at most
}

std::vector<std::string> sbatch_args(const SlurmSettings& s, const std::string& job_id,
                                     const std::string& dir, int threads, int time_minutes) {
    std::vector<std::string> a = {"--parsable",
                                  "--job-name=demd-" + job_id,
                                  "--chdir=" + dir,
                                  "--output=" + file_in(dir, log_file),
                                  "--open-mode=append", // a requeued run adds to the log
                                  "--ntasks=1",
                                  "--cpus-per-task=" + std::to_string(threads),
                                  "--time=" + std::to_string(time_minutes),
                                  "--signal=B:USR1@" + std::to_string(s.signal_seconds),
                                  "--requeue"};
    if (!s.partition.empty())
        a.push_back("--partition=" + s.partition);
    if (!s.account.empty())
        a.push_back("--account=" + s.account);
    a.insert(a.end(), s.extra_args.begin(), s.extra_args.end());
    a.push_back(file_in(dir, script_file));
    return a;
}

std::optional<std::string> parse_sbatch_id(std::string_view out) {
    for (const std::string_view line : lines_of(out)) {
        const std::string_view id = line.substr(0, line.find(';'));
        if (all_digits(id))
            return std::string(id);
    }
    return std::nullopt;
}

std::map<std::string, std::string> parse_squeue(std::string_view out) {
    std::map<std::string, std::string> states;
    for (const std::string_view line : lines_of(out)) {
        const std::size_t sp = line.find(' ');
        if (sp == std::string_view::npos)
            continue;
        const std::string_view id = line.substr(0, sp);
        std::string_view st = line.substr(sp + 1);
        while (!st.empty() && st.front() == ' ')
            st.remove_prefix(1);
        if (all_digits(id) && !st.empty())
            states[std::string(id)] = std::string(st);
    }
    return states;
}

std::optional<SacctRecord> parse_sacct(std::string_view out, const std::string& job_id) {
    std::optional<SacctRecord> found;
    for (const std::string_view line : lines_of(out)) {
        const std::size_t a = line.find('|');
        const std::size_t b = a == std::string_view::npos ? a : line.find('|', a + 1);
        if (b == std::string_view::npos || line.substr(0, a) != job_id)
            continue;
        SacctRecord r;
        const std::string_view st = line.substr(a + 1, b - a - 1);
        r.state = std::string(st.substr(0, st.find(' ')));
        std::string_view code = line.substr(b + 1);
        code = code.substr(0, code.find('|'));
        const std::size_t colon = code.find(':');
        const std::string_view status = code.substr(0, colon);
        const std::string_view sig =
            colon == std::string_view::npos ? std::string_view() : code.substr(colon + 1);
        if (all_digits(status))
            r.exit_code = std::stoi(std::string(status));
        if (all_digits(sig))
            r.signal = std::stoi(std::string(sig));
        found = r; // the last line of the job: its latest run after a requeue
    }
    return found;
}

} // namespace dem::server::daemon::slurm
