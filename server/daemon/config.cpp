#include "server/daemon/config.hpp"
#include "proto/version.hpp"

#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <limits>
#include <thread>

namespace dem::server::daemon {

namespace fs = std::filesystem;

namespace {

std::string trim(const std::string& s) {
    const auto b = s.find_first_not_of(" \t\r\n");
    if (b == std::string::npos)
        return "";
    const auto e = s.find_last_not_of(" \t\r\n");
    return s.substr(b, e - b + 1);
}

long long integer(const std::string& v, const std::string& where, long long lo, long long hi) {
    std::size_t used = 0;
    long long x = 0;
    try {
        x = std::stoll(v, &used);
    } catch (const std::exception&) {
        used = 0;
    }
    if (used != v.size() || v.empty())
        throw ConfigError(where + ": expected an integer, got '" + v + "'");
    if (x < lo || x > hi)
        throw ConfigError(where + ": " + v + " is out of range [" + std::to_string(lo) + ", " +
                          std::to_string(hi) + "]");
    return x;
}

// Byte counts accept the suffixes k, M, G (powers of 1024).
std::size_t bytes(const std::string& v, const std::string& where) {
    std::string digits = v;
    long long scale = 1;
    if (!digits.empty()) {
        switch (digits.back()) {
        case 'k':
        case 'K':
            scale = 1LL << 10;
            break;
        case 'M':
            scale = 1LL << 20;
            break;
        case 'G':
            scale = 1LL << 30;
            break;
        default:
            break;
        }
        if (scale != 1)
            digits.pop_back();
    }
    return static_cast<std::size_t>(integer(digits, where, 1, (1LL << 40) / scale) * scale);
}

// A positive, finite number no larger than `most`, or an error naming what was expected.
double positive_number(const std::string& v, const std::string& where, const char* what,
                       double most) {
    std::size_t used = 0;
    double x = 0;
    try {
        x = std::stod(v, &used);
    } catch (const std::exception&) {
        used = 0;
    }
    if (used != v.size() || v.empty() || !std::isfinite(x) || x <= 0 || x > most)
        throw ConfigError(where + ": expected a positive number of " + what + ", got '" + v + "'");
    return x;
}

double seconds(const std::string& v, const std::string& where) {
    return positive_number(v, where, "seconds", std::numeric_limits<double>::max());
}

double days(const std::string& v, const std::string& where) {
    return positive_number(v, where, "days (or off)", 1e6);
}

bool boolean(const std::string& v, const std::string& where) {
    if (v == "true" || v == "yes" || v == "on" || v == "1")
        return true;
    if (v == "false" || v == "no" || v == "off" || v == "0")
        return false;
    throw ConfigError(where + ": expected true or false, got '" + v + "'");
}

// A browser origin, scheme://host[:port] without a path, or "*"; "off" or "" for none. It is
// sent back verbatim in Access-Control-Allow-Origin, so nothing else may pass.
std::string cors_origin(const std::string& v, const std::string& where) {
    if (v.empty() || v == "off")
        return "";
    if (v == "*")
        return v;
    const auto scheme = v.find("://");
    bool ok = scheme != std::string::npos &&
              (v.substr(0, scheme) == "http" || v.substr(0, scheme) == "https");
    ok = ok && v.size() > scheme + 3;
    for (std::size_t i = scheme + 3; ok && i < v.size(); ++i) {
        const char c = v[i];
        ok = std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '-' || c == ':' ||
             c == '[' || c == ']';
    }
    if (!ok)
        throw ConfigError(where +
                          ": expected an origin like https://lab.example.org or "
                          "http://localhost:8888 (no path), or *, got '" +
                          v + "'");
    return v;
}

// A partition or account name: passed to sbatch as one argument.
std::string slurm_word(const std::string& v, const std::string& where) {
    const bool ok = !v.empty() && std::all_of(v.begin(), v.end(), [](char ch) {
        return std::isalnum(static_cast<unsigned char>(ch)) || ch == '_' || ch == '-' || ch == '.';
    });
    if (!ok)
        throw ConfigError(where + ": expected a Slurm name (letters, digits, _ - .), got '" + v +
                          "'");
    return v;
}

// sbatch options as words (split at blanks; no shell: each word is one argument).
std::vector<std::string> split_words(const std::string& v) {
    std::vector<std::string> out;
    std::string word;
    for (const char ch : v + " ") {
        if (ch == ' ' || ch == '\t') {
            if (!word.empty())
                out.push_back(word);
            word.clear();
        } else {
            word += ch;
        }
    }
    return out;
}

// Flags that take no value on the command line.
bool is_switch(const std::string& key) {
    return key == "allow-packing-paths";
}

} // namespace

std::string to_string(ExecutorKind k) {
    return k == ExecutorKind::slurm ? "slurm" : "local";
}

std::optional<ExecutorKind> parse_executor_kind(const std::string& word) {
    if (word == "local")
        return ExecutorKind::local;
    if (word == "slurm")
        return ExecutorKind::slurm;
    return std::nullopt;
}

std::string Endpoint::to_string() const {
    if (!enabled)
        return "off";
    if (host.find(':') != std::string::npos)
        return "[" + host + "]:" + std::to_string(port);
    return host + ":" + std::to_string(port);
}

Endpoint parse_endpoint(const std::string& text, const std::string& where) {
    Endpoint e;
    if (text == "off" || text == "none") {
        e.enabled = false;
        return e;
    }
    std::string host, port;
    if (!text.empty() && text.front() == '[') {
        const auto close = text.find(']');
        if (close == std::string::npos || close + 1 >= text.size() || text[close + 1] != ':')
            throw ConfigError(where + ": expected [HOST]:PORT, got '" + text + "'");
        host = text.substr(1, close - 1);
        port = text.substr(close + 2);
    } else {
        const auto colon = text.rfind(':');
        if (colon == std::string::npos)
            throw ConfigError(where + ": expected HOST:PORT (port 0: any free port), got '" + text +
                              "'");
        host = text.substr(0, colon);
        port = text.substr(colon + 1);
    }
    if (host.empty())
        throw ConfigError(where + ": empty host in '" + text + "'");
    e.host = host;
    e.port = static_cast<std::uint16_t>(integer(port, where, 0, 65535));
    return e;
}

void apply_setting(Config& c, const std::string& key, const std::string& value,
                   const std::string& where) {
    const std::string w = where + ": " + key;
    if (key == "data-dir")
        c.data_dir = value;
    else if (key == "rpc-listen")
        c.rpc = parse_endpoint(value, w);
    else if (key == "http-listen")
        c.http = parse_endpoint(value, w);
    else if (key == "workers")
        c.workers = static_cast<int>(integer(value, w, 1, 1024));
    else if (key == "threads-per-worker")
        c.threads_per_worker = static_cast<int>(integer(value, w, 0, 1024));
    else if (key == "token-file")
        c.token_file = value;
    else if (key == "worker-binary")
        c.worker_binary = value;
    else if (key == "allow-packing-paths")
        c.allow_packing_paths = boolean(value, w);
    else if (key == "io-threads")
        c.io_threads = static_cast<int>(integer(value, w, 1, 2));
    else if (key == "max-request-bytes")
        c.max_request_bytes = bytes(value, w);
    else if (key == "max-buffered-bytes")
        c.max_buffered_bytes = bytes(value, w);
    else if (key == "max-line-bytes")
        c.max_line_bytes = bytes(value, w);
    else if (key == "max-connections")
        c.max_connections = static_cast<std::size_t>(integer(value, w, 1, 100000));
    else if (key == "max-spheres")
        c.max_spheres = static_cast<std::size_t>(integer(value, w, 1, 1LL << 40));
    else if (key == "max-steps")
        c.max_steps = integer(value, w, 1, 1LL << 62);
    else if (key == "max-batch")
        c.max_batch = static_cast<std::size_t>(integer(value, w, 1, 100000));
    else if (key == "max-inflight")
        c.max_inflight = static_cast<std::size_t>(integer(value, w, 1, 100000));
    else if (key == "max-queued-jobs")
        c.max_queued_jobs = static_cast<std::size_t>(integer(value, w, 1, 100'000'000));
    else if (key == "max-sweep-jobs")
        c.max_sweep_jobs = static_cast<std::size_t>(integer(value, w, 1, 10'000'000));
    else if (key == "max-series-samples")
        c.max_series_samples = static_cast<std::size_t>(integer(value, w, 1, 100'000'000));
    else if (key == "cors-origin")
        c.cors_origin = cors_origin(value, w);
    else if (key == "executor") {
        const auto kind = parse_executor_kind(value);
        if (!kind)
            throw ConfigError(w + ": expected local or slurm, got '" + value + "'");
        c.executor = *kind;
    } else if (key == "slurm.partition")
        c.slurm.partition = slurm_word(value, w);
    else if (key == "slurm.account")
        c.slurm.account = slurm_word(value, w);
    else if (key == "slurm.extra_args")
        c.slurm.extra_args = split_words(value);
    else if (key == "slurm.poll_seconds")
        c.slurm.poll_seconds = positive_number(value, w, "seconds", 3600);
    else if (key == "slurm.worker")
        c.slurm.worker = value;
    else if (key == "slurm.signal_seconds")
        c.slurm.signal_seconds = static_cast<int>(integer(value, w, 1, 65535));
    else if (key == "retention-days")
        c.retention_days = value == "off" || value == "0" ? 0 : days(value, w);
    else if (key == "retention-interval")
        c.retention_interval = seconds(value, w);
    else if (key == "orphan-input-grace")
        c.orphan_input_grace = seconds(value, w);
    else if (key == "request-timeout")
        c.request_timeout = seconds(value, w);
    else if (key == "idle-timeout")
        c.idle_timeout = seconds(value, w);
    else if (key == "cancel-grace")
        c.cancel_grace = seconds(value, w);
    else if (key == "shutdown-grace")
        c.shutdown_grace = seconds(value, w);
    else if (key == "worker-stall-seconds")
        c.worker_stall_seconds = seconds(value, w);
    else if (key == "progress-store-interval")
        c.progress_store_interval = seconds(value, w);
    else if (key == "watch-interval")
        c.watch_interval = seconds(value, w);
    else
        throw ConfigError(where + ": unknown setting '" + key + "' (see demd --help)");
}

void apply_config_file(Config& c, const std::string& path) {
    std::ifstream f(path);
    if (!f)
        throw ConfigError("cannot read config file '" + path + "'");
    std::string line;
    int n = 0;
    while (std::getline(f, line)) {
        ++n;
        const std::string where = path + ":" + std::to_string(n);
        const auto hash = line.find('#');
        if (hash != std::string::npos)
            line.erase(hash);
        line = trim(line);
        if (line.empty())
            continue;
        const auto eq = line.find('=');
        if (eq == std::string::npos)
            throw ConfigError(where + ": expected 'key = value', got '" + line + "'");
        const std::string key = trim(line.substr(0, eq)), value = trim(line.substr(eq + 1));
        if (key == "config")
            throw ConfigError(where + ": 'config' cannot be set in a config file");
        apply_setting(c, key, value, where);
    }
}

std::optional<Config> parse_command_line(int argc, char** argv) {
    // Two passes: the config file first, then every flag over it.
    std::vector<std::pair<std::string, std::string>> flags;
    std::string config_file;
    for (int k = 1; k < argc; ++k) {
        std::string a = argv[k];
        if (a == "--help" || a == "-h") {
            std::cout << usage_text();
            return std::nullopt;
        }
        if (a == "--version") {
            std::cout << "demd " << proto::version() << '\n';
            return std::nullopt;
        }
        if (a.rfind("--", 0) != 0)
            throw ConfigError("unexpected argument '" + a + "' (see demd --help)");
        std::string key = a.substr(2), value;
        const auto eq = key.find('=');
        if (eq != std::string::npos) {
            value = key.substr(eq + 1);
            key.erase(eq);
        } else if (is_switch(key)) {
            value = "true";
        } else {
            if (k + 1 >= argc)
                throw ConfigError("--" + key + " needs a value");
            value = argv[++k];
        }
        if (key == "config")
            config_file = value;
        else
            flags.emplace_back(key, value);
    }
    Config c;
    if (!config_file.empty())
        apply_config_file(c, config_file);
    for (const auto& [key, value] : flags)
        apply_setting(c, key, value, "--" + key);
    return c;
}

void finish_config(Config& c, const std::string& argv0) {
    if (c.data_dir.empty())
        throw ConfigError("--data-dir is required (the folder for the job database and results)");
    if (!c.rpc.enabled && !c.http.enabled)
        throw ConfigError("both listeners are off: enable --rpc-listen or --http-listen");
    if (c.threads_per_worker == 0) {
        const int hw = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
        c.threads_per_worker = std::max(1, hw / c.workers);
    }
    if (c.worker_binary.empty()) {
        // Next to demd (build/server/worker/dem-worker beside build/server/daemon/demd, or the same
        // bin folder when installed), else on PATH.
        std::error_code ec;
        const fs::path self = fs::read_symlink("/proc/self/exe", ec);
        const fs::path dir = ec ? fs::path(argv0).parent_path() : self.parent_path();
        for (const fs::path& p :
             {dir / "dem-worker", dir.parent_path() / "worker" / "dem-worker"}) {
            if (::access(p.c_str(), X_OK) == 0) {
                c.worker_binary = p.string();
                break;
            }
        }
        if (c.worker_binary.empty())
            c.worker_binary = "dem-worker";
    }
    if (c.worker_binary.find('/') == std::string::npos) {
        // Resolve from PATH now: the daemon execs by absolute path.
        const char* path = std::getenv("PATH");
        std::string p = path ? path : "/usr/local/bin:/usr/bin:/bin";
        std::string found;
        std::size_t start = 0;
        while (start <= p.size()) {
            const auto end = p.find(':', start);
            const std::string d = p.substr(start, end == std::string::npos ? end : end - start);
            const std::string cand = (d.empty() ? "." : d) + "/" + c.worker_binary;
            if (::access(cand.c_str(), X_OK) == 0) {
                found = cand;
                break;
            }
            if (end == std::string::npos)
                break;
            start = end + 1;
        }
        if (found.empty())
            throw ConfigError("worker binary '" + c.worker_binary +
                              "' not found (set --worker-binary PATH)");
        c.worker_binary = found;
    }
    if (::access(c.worker_binary.c_str(), X_OK) != 0)
        throw ConfigError("worker binary '" + c.worker_binary + "' is not executable");
    c.worker_binary = fs::absolute(c.worker_binary).string();
    if (c.slurm.worker.empty())
        c.slurm.worker = c.worker_binary;
    if (c.executor == ExecutorKind::slurm && c.slurm.worker.front() != '/')
        throw ConfigError("slurm.worker: expected an absolute path (as the compute nodes see "
                          "it), got '" +
                          c.slurm.worker + "'");
    if (!c.token_file.empty()) {
        std::ifstream f(c.token_file);
        if (!f)
            throw ConfigError("cannot read token file '" + c.token_file + "'");
        std::string t;
        std::getline(f, t);
        c.token = trim(t);
        if (c.token.empty())
            throw ConfigError("token file '" + c.token_file + "' is empty");
        if (c.token.size() < 16)
            throw ConfigError("token in '" + c.token_file +
                              "' is too short: use at least 16 characters");
        struct stat st {};
        if (::stat(c.token_file.c_str(), &st) == 0 && (st.st_mode & 077) != 0)
            std::cerr << "demd: warning: token file '" << c.token_file
                      << "' is readable by group or others (chmod 600 it)\n";
    }
}

std::string usage_text() {
    return R"(usage: demd --data-dir DIR [options]

Runs DEM relaxation jobs (dem-worker processes) behind a JSON-RPC 2.0 (TCP, one request per
line) and an HTTP/JSON API. Both listen on 127.0.0.1 by default. See docs/service.md.

  --config FILE              read settings from FILE ("key = value", same names as the flags)
  --data-dir DIR             job database, uploads and job folders (required)
  --rpc-listen HOST:PORT     JSON-RPC listener (default 127.0.0.1:8740; port 0: any free port;
                             "off" disables it)
  --http-listen HOST:PORT    HTTP listener (default 127.0.0.1:8741)
  --workers N                jobs run at the same time (default 1)
  --threads-per-worker T     threads of each dem-worker (default: cores / workers)
  --token-file F             require the bearer token in F (first line) on every request
  --worker-binary PATH       dem-worker to run (default: next to demd, else on PATH)
  --allow-packing-paths      accept {"packing": {"path": ...}} specs (files on this server)
  --io-threads N             network threads, 1 or 2 (default 1)
  --max-request-bytes B      HTTP request body limit (default 64M; suffixes k, M, G)
  --max-buffered-bytes B     HTTP bodies being received by all connections (default 256M)
  --max-line-bytes B         JSON-RPC request line limit (default 16M)
  --max-connections N        open connections, both APIs (default 64)
  --max-spheres N            spheres per job or upload (default 2000000)
  --max-steps N              run.max_steps per job (default 1000000000)
  --max-batch N              requests per JSON-RPC batch (default 100)
  --max-inflight N           unanswered requests per JSON-RPC connection (default 32)
  --max-queued-jobs N        jobs waiting in the queue (default 10000)
  --max-sweep-jobs N         jobs one sweep may make (default 1000)
  --max-series-samples N     samples in one answer of job.series (default 100000; ask again
                             from the last step for the rest)
  --executor local|slurm     run jobs as local dem-worker processes (default) or as Slurm
                             batch jobs (docs/cluster.md; the data folder must be shared)
  --slurm.partition P        sbatch --partition (default: the cluster's)
  --slurm.account A          sbatch --account
  --slurm.extra_args "..."   more sbatch options, e.g. "--qos=long --time=720"
  --slurm.poll_seconds S     how often squeue/sacct are asked (default 5)
  --slurm.worker PATH        dem-worker as the compute nodes see it (default: worker-binary)
  --slurm.signal_seconds S   checkpoint S seconds before the time limit (default 120)
  --cors-origin ORIGIN       let pages of ORIGIN (https://host[:port], or *) call the HTTP
                             API from a browser (default: off, same origin only)
  --retention-days N         delete ended jobs (records and files) N days after they ended
                             (fractions allowed; default off)
  --retention-interval S     how often to look for them, and for uploaded inputs that no
                             job reads any more (default 3600)
  --orphan-input-grace S     such an input is removed once it was last uploaded S seconds
                             ago (default 600)
  --request-timeout S        seconds to receive a request once started, and the first one
                             of a connection at all (default 10)
  --idle-timeout S           idle connections are closed after S seconds (default 300)
  --cancel-grace S           SIGTERM to SIGKILL of a cancelled job's worker (default 30)
  --shutdown-grace S         SIGUSR1 (checkpoint) to SIGKILL of workers at stop (default 60)
  --worker-stall-seconds S   a worker that writes nothing for S seconds (stopped, hung) is
                             killed and its job fails as worker_stalled (default 3600)
  --progress-store-interval S  progress written to the database at most every S (default 1)
  --watch-interval S         progress notifications at most every S per job (default 0.2)
  --help, --version

Signals: SIGTERM/SIGINT stop gracefully (running jobs checkpoint and are resumed at the next
start). The ports in use are printed on stdout and written to DIR/demd.json.
Exit status: 0 stopped cleanly, 1 runtime error, 2 bad configuration.
)";
}

} // namespace dem::server::daemon
