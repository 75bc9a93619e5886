// dem-worker --spec job.json --out DIR: runs one relaxation without the daemon (and is what the
// daemon launches). Progress goes to stdout as JSON lines; events, exit codes and the
// checkpoint handshake are the worker protocol's (proto/worker_protocol.hpp).
#include "engine/isa.hpp"
#include "proto/codec.hpp"
#include "proto/job_spec.hpp"
#include "proto/rfc3339.hpp"
#include "proto/worker_protocol.hpp"
#include "server/worker/job_runner.hpp"
#include "server/worker/job_setup.hpp"

#include <hdf5.h>
#include <malloc.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <atomic>
#include <csignal>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <optional>
#include <sstream>
#include <string>

namespace {

std::atomic<bool> g_cancel{false};
std::atomic<bool> g_suspend{false};
static_assert(std::atomic<bool>::is_always_lock_free);

extern "C" void on_signal(int) {
    g_cancel.store(true);
}
extern "C" void on_suspend(int) {
    g_suspend.store(true);
}

namespace wp = dem::proto::worker;

void emit(const wp::Event& e) {
    std::cout << wp::to_line(e) << std::flush;
}

const char* usage =
    "usage: dem-worker --spec FILE|- --out DIR [--threads N] [--max-spheres N] [--max-steps N]\n"
    "                  [--resume] [--quiet] [--term-suspends] [--suspend-at-step N]\n"
    "                  [--job-id ID] [--sweep-id ID] [--created-at TIME] [--input-name NAME]\n"
    "       dem-worker --vector-path    (prints the vector path it takes here, as JSON)\n"
    "Runs one DEM relaxation job. Progress: JSON lines on stdout. Writes DIR/checkpoint.bin\n"
    "every run.checkpoint_every_seconds; --resume continues from it when present.\n"
    "Signals: SIGTERM/SIGINT cancel (results written), SIGUSR1 checkpoint and exit.\n"
    "  --term-suspends      SIGTERM checkpoints and exits too (a batch system's requeue,\n"
    "                       preemption or time limit); SIGINT still cancels\n"
    "  --suspend-at-step N  checkpoint and exit 6 once the run reaches step N (at the first\n"
    "                       look at its flags: every 16 steps of a relax stage, every sample)\n"
    "Exit: 0 done, 2 bad input, 3 step or wall-clock cap reached, 4 cancelled,\n"
    "5 numerical blow-up, 6 suspended (checkpoint written), 1 internal or I/O error.\n"
    "Provenance, written into summary.json and result.h5 (a resume is given the same):\n"
    "  --job-id ID        the job's id (default: null)\n"
    "  --sweep-id ID      the id of the sweep the job belongs to (default: null)\n"
    "  --created-at TIME  when the job was made, RFC 3339 UTC, e.g. 2026-12-21T10:00:00.123Z\n"
    "                     (default: when this run started)\n"
    "  --input-name NAME  the uploaded packing file's name (default: packing.path's file name,\n"
    "                     null for an inline packing)\n";

int bad_input(const std::string& message, const nlohmann::json& extra = nlohmann::json::object()) {
    emit(wp::ErrorEvent{"bad_input", message, extra});
    std::cerr << "dem-worker: " << message << '\n';
    return wp::code(wp::Exit::bad_input);
}

long long parse_count(const std::string& flag, const std::string& value) {
    std::size_t used = 0;
    long long v = -1;
    try {
        v = std::stoll(value, &used);
    } catch (const std::exception&) {
        used = 0;
    }
    if (used != value.size() || v < 0)
        throw std::invalid_argument(flag + ": expected a non-negative integer, got '" + value +
                                    "'");
    return v;
}

// An id or a file name for the provenance: 1 to 255 bytes of UTF-8 without control characters
// (the daemon's rule for an upload's name). An id that looks like an option means the value is
// missing (a file's name may begin with "--").
std::string parse_label(const std::string& flag, const std::string& value, bool id) {
    if (id && value.rfind("--", 0) == 0)
        throw std::invalid_argument(flag + " needs a value, got the option '" + value + "'");
    const bool control = std::any_of(value.begin(), value.end(),
                                     [](char c) { return static_cast<unsigned char>(c) < 0x20; });
    if (value.empty() || value.size() > 255 || control || !dem::proto::is_valid_utf8(value))
        throw std::invalid_argument(flag +
                                    ": expected 1 to 255 bytes of UTF-8 text without control "
                                    "characters");
    return value;
}

std::string parse_time(const std::string& flag, const std::string& value) {
    if (!dem::proto::is_rfc3339_utc(value))
        throw std::invalid_argument(flag + ": expected an RFC 3339 UTC time such as " +
                                    "2026-12-21T10:00:00.123Z, got '" + value + "'");
    return value;
}

// The command line. `provenance` is constructed first: its `started` (created_at's default) is
// when the worker started.
struct WorkerArgs {
    dem::server::Provenance provenance;
    std::string spec_path, out_dir;
    int threads = 0;
    bool quiet = false;
    bool resume = false;
    bool term_suspends = false;
    bool print_vector_path = false;
    bool help = false;
    std::optional<std::int64_t> suspend_at_step;
    dem::proto::SpecLimits limits;
};

// Throws std::invalid_argument naming the flag.
WorkerArgs parse_args(int argc, char** argv) {
    WorkerArgs w;
    for (int k = 1; k < argc; ++k) {
        const std::string a = argv[k];
        auto value = [&]() -> std::string {
            if (k + 1 >= argc)
                throw std::invalid_argument(a + " needs a value");
            return argv[++k];
        };
        if (a == wp::flag::spec)
            w.spec_path = value();
        else if (a == wp::flag::out)
            w.out_dir = value();
        else if (a == wp::flag::threads)
            w.threads = static_cast<int>(parse_count(a, value()));
        else if (a == wp::flag::max_spheres)
            w.limits.max_spheres = static_cast<std::size_t>(parse_count(a, value()));
        else if (a == wp::flag::max_steps)
            w.limits.max_steps = parse_count(a, value());
        else if (a == wp::flag::quiet)
            w.quiet = true;
        else if (a == wp::flag::resume)
            w.resume = true;
        else if (a == wp::flag::term_suspends)
            w.term_suspends = true;
        else if (a == wp::flag::vector_path)
            w.print_vector_path = true;
        else if (a == wp::flag::suspend_at_step)
            w.suspend_at_step = parse_count(a, value());
        else if (a == wp::flag::job_id)
            w.provenance.job_id = parse_label(a, value(), true);
        else if (a == wp::flag::sweep_id)
            w.provenance.sweep_id = parse_label(a, value(), true);
        else if (a == wp::flag::created_at)
            w.provenance.created_at = parse_time(a, value());
        else if (a == wp::flag::input_name)
            w.provenance.input_name = parse_label(a, value(), false);
        else if (a == "--help" || a == "-h") {
            w.help = true;
            return w;
        } else
            throw std::invalid_argument("unknown option '" + a + "'");
    }
    if (!w.print_vector_path && (w.spec_path.empty() || w.out_dir.empty()))
        throw std::invalid_argument("--spec and --out are required");
    return w;
}

// --vector-path: the path taken and those the CPU has, as a JSON line.
int print_vector_path() {
    nlohmann::json available = nlohmann::json::array();
    for (const dem::engine::Isa a : dem::engine::available_isas())
        available.push_back(dem::engine::to_string(a));
    std::cout << nlohmann::json{{"isa", dem::engine::to_string(dem::engine::active_isa())},
                                {"available", available}}
                     .dump()
              << '\n';
    return 0;
}

// The spec read and validated and the job prepared; on bad input the exit status.
std::optional<int> load_job(const WorkerArgs& w, dem::proto::JobSpec& spec,
                            dem::server::PreparedJob& job) {
    try {
        std::string text;
        std::string base_dir;
        std::ostringstream s;
        if (w.spec_path == "-") {
            s << std::cin.rdbuf();
        } else {
            std::ifstream f(w.spec_path);
            if (!f)
                return bad_input("cannot read spec '" + w.spec_path + "'");
            s << f.rdbuf();
            base_dir = std::filesystem::path(w.spec_path).parent_path().string();
        }
        text = s.str();
        spec = dem::proto::parse_job_spec_text(text, w.limits);
        job = dem::server::prepare_job(spec, base_dir, {w.limits.max_spheres}, w.threads);
    } catch (const dem::proto::SpecError& e) {
        return bad_input(e.what(), {{"field", e.field}});
    } catch (const dem::proto::PackingError& e) {
        return bad_input(std::string("packing: ") + e.what(),
                         {{"field", "packing"}, {"line", e.line}});
    } catch (const std::invalid_argument& e) {
        return bad_input(e.what());
    }
    return std::nullopt;
}

int run(const WorkerArgs& w, const dem::proto::JobSpec& spec, dem::server::PreparedJob job) {
    try {
        const auto sink = w.quiet ? dem::server::EventSink{} : dem::server::EventSink{emit};
        dem::server::RunOptions options;
        options.cancel = &g_cancel;
        options.suspend = &g_suspend;
        options.suspend_at_step = w.suspend_at_step;
        options.resume = w.resume;
        options.provenance = w.provenance;
        const auto outcome = dem::server::run_job(spec, std::move(job), w.out_dir, options, sink);
        emit(wp::EndEvent{outcome.summary});
        return wp::code(outcome.exit);
    } catch (const std::invalid_argument& e) {
        return bad_input(e.what());
    } catch (const std::exception& e) {
        emit(wp::ErrorEvent{"internal", e.what(), nlohmann::json::object()});
        std::cerr << "dem-worker: " << e.what() << '\n';
        return wp::code(wp::Exit::internal);
    }
}

} // namespace

int main(int argc, char** argv) {
    // Large arrays (a job's particle and pair arrays, the analysis' lists) in their own mappings,
    // which go back to the system when freed: glibc's default raises the threshold to 32 MiB
    // after the first such free, and arrays below it then leave holes in the heap that the peak
    // memory of a large job carried (about a third more).
    mallopt(M_MMAP_THRESHOLD, 1 << 20);
    // Every file is closed explicitly; HDF5's own clean-up at exit would close again a file
    // whose close failed (ENOSPC) and crash inside the library, turning an I/O error that was
    // already reported into a segfault.
    H5dont_atexit();
    WorkerArgs args;
    try {
        args = parse_args(argc, argv);
    } catch (const std::invalid_argument& e) {
        std::cerr << "dem-worker: " << e.what() << '\n' << usage;
        return wp::code(wp::Exit::bad_input);
    }
    if (args.help) {
        std::cout << usage;
        return 0;
    }

    std::signal(SIGTERM, args.term_suspends ? on_suspend : on_signal);
    std::signal(SIGINT, on_signal);
    std::signal(wp::suspend_signal, on_suspend);

    // The vector path (DEM_ISA, else the best the CPU has): a path the CPU lacks is bad input.
    try {
        dem::engine::active_isa();
    } catch (const dem::engine::IsaError& e) {
        return bad_input(e.what(), {{"field", "DEM_ISA"}});
    }
    if (args.print_vector_path)
        return print_vector_path();

    dem::proto::JobSpec spec;
    dem::server::PreparedJob job;
    if (const std::optional<int> failed = load_job(args, spec, job))
        return *failed;
    return run(args, spec, std::move(job));
}
