// demd's configuration: command-line flags and a config file with the same names
// ("key = value" lines, '#' comments; see deploy/demd.conf.example). Flags override the file.
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace dem::server::daemon {

struct ConfigError : std::runtime_error {
    using std::runtime_error::runtime_error;
};

struct Endpoint {
    std::string host = "127.0.0.1";
    std::uint16_t port = 0; // 0: any free port
    bool enabled = true;    // "off" disables the listener
    std::string to_string() const;
};

// Where jobs run: worker processes on this machine, or one Slurm batch job each.
enum class ExecutorKind { local, slurm };

// "local", "slurm": the flag's word, and the job object's `executor`.
std::string to_string(ExecutorKind k);
// The kind a word names, or nullopt.
std::optional<ExecutorKind> parse_executor_kind(const std::string& word);

// The Slurm executor's settings (docs/cluster.md).
struct SlurmSettings {
    std::string partition;               // sbatch --partition; "": the cluster's default
    std::string account;                 // sbatch --account; "": none
    std::vector<std::string> extra_args; // more sbatch options, after demd's own (they win)
    double poll_seconds = 5;             // how often squeue/sacct are asked, and the events read
    std::string worker;       // dem-worker as the compute nodes see it; "": worker_binary
    int signal_seconds = 120; // --signal=B:USR1@S: checkpoint S s before the time limit
};

struct Config {
    std::string data_dir;
    Endpoint rpc{"127.0.0.1", 8740, true};
    Endpoint http{"127.0.0.1", 8741, true};
    int workers = 1;            // concurrent jobs (dem-worker processes)
    int threads_per_worker = 0; // 0: hardware threads / workers (at least 1)
    std::string token_file;
    std::string token; // loaded from token_file
    std::string worker_binary;
    bool allow_packing_paths = false;
    std::string cors_origin; // the origin (or "*") allowed to call the HTTP API; "": none
    int io_threads = 1;
    ExecutorKind executor = ExecutorKind::local;
    SlurmSettings slurm;

    // Limits, each with its own error (docs/service.md).
    std::size_t max_request_bytes = 64u << 20;   // HTTP request body
    std::size_t max_buffered_bytes = 256u << 20; // HTTP bodies being received, all connections
    std::size_t max_line_bytes = 16u << 20;      // one JSON-RPC line
    std::size_t max_connections = 64;            // open connections, both APIs together
    std::size_t max_spheres = 2'000'000;         // spheres per job or upload
    std::int64_t max_steps = 1'000'000'000;      // run.max_steps per job
    std::size_t max_batch = 100;                 // requests in one JSON-RPC batch
    std::size_t max_inflight = 32;               // unanswered requests per JSON-RPC connection
    std::size_t max_queued_jobs = 10'000;        // queued jobs
    std::size_t max_sweep_jobs = 1'000;          // jobs of one sweep
    std::size_t max_series_samples = 100'000;    // samples in one job.series answer

    // Deadlines and intervals (seconds unless said otherwise).
    double request_timeout = 10;          // to receive a request once started, the first at all
    double idle_timeout = 300;            // idle connection (no request, no watch) is closed
    double cancel_grace = 30;             // SIGTERM -> SIGKILL for a cancelled job's worker
    double shutdown_grace = 60;           // SIGUSR1 -> SIGKILL for running workers at shutdown
    double worker_stall_seconds = 3600;   // a worker silent this long (stopped, hung) is killed
    double progress_store_interval = 1.0; // progress written to SQLite at most this often
    double watch_interval = 0.2;          // progress notifications at most this often per job
    double retention_days = 0;            // ended jobs older than this are deleted; 0: never
    double retention_interval = 3600;     // how often the retention looks for them
    double orphan_input_grace = 600;      // an input no job reads is kept this long after its
                                          // last upload
};

// Parses argv (argv[0] excluded from options). Returns nullopt when --help or --version was
// handled (text printed). Throws ConfigError with a message naming the flag or file line.
std::optional<Config> parse_command_line(int argc, char** argv);

// Applies one setting ("workers", "8"); `where` names its origin for errors.
void apply_setting(Config& c, const std::string& key, const std::string& value,
                   const std::string& where);
// Reads a config file into c. Throws ConfigError ("FILE:LINE: ...").
void apply_config_file(Config& c, const std::string& path);
// Fills defaults that depend on the machine (threads, worker binary), loads the token file,
// and checks the whole. Throws ConfigError.
void finish_config(Config& c, const std::string& argv0);

Endpoint parse_endpoint(const std::string& text, const std::string& where);
std::string usage_text();

} // namespace dem::server::daemon
