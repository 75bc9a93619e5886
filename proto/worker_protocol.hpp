// The protocol between demd and a dem-worker process: the command line the daemon starts it
// with, the JSON event lines it writes on stdout, its exit codes, and the checkpoint handshake.
// Both programs use these definitions; docs/service.md and docs/results.md describe them.
#pragma once

#include <nlohmann/json.hpp>

#include <csignal>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <variant>

namespace dem::proto::worker {

// dem-worker's exit status.
enum class Exit : int {
    ok = 0,          // stop criterion met, or exactly max_steps steps with run.stop null
    internal = 1,    // I/O or internal failure
    bad_input = 2,   // spec or packing rejected; nothing written
    cap_reached = 3, // step or wall-clock cap before the stop criterion
    cancelled = 4,   // SIGTERM/SIGINT or cancel flag; results written
    blow_up = 5,     // NaN or runaway overlap; summary.json carries the error, no result.h5
    suspended = 6,   // suspend_signal: checkpoint written, no result files; resume with --resume
};

constexpr int code(Exit e) {
    return static_cast<int>(e);
}
// The Exit of a status, or nullopt for a number dem-worker never exits with.
std::optional<Exit> exit_from_code(int status);

// The checkpoint handshake: the daemon sends suspend_signal; the worker writes checkpoint_file
// in its output folder and exits Exit::suspended. Started again with resume_flag, it continues
// from that file bit for bit. SIGTERM/SIGINT cancel instead (results written, Exit::cancelled).
constexpr int suspend_signal = SIGUSR1;
constexpr std::string_view checkpoint_file = "checkpoint.bin";

// The command-line flags of dem-worker (the daemon uses all but --suspend-at-step).
namespace flag {
constexpr std::string_view spec = "--spec";
constexpr std::string_view out = "--out";
constexpr std::string_view threads = "--threads";
constexpr std::string_view max_spheres = "--max-spheres";
constexpr std::string_view max_steps = "--max-steps";
constexpr std::string_view resume = "--resume";
constexpr std::string_view quiet = "--quiet";
// SIGTERM suspends (checkpoint, Exit::suspended) instead of cancelling, for a batch system that
// sends it to requeue, preempt or end a job at its time limit; SIGINT still cancels.
constexpr std::string_view term_suspends = "--term-suspends";
// Prints the vector path this worker takes here (engine/isa.hpp) as one JSON line, {"isa":
// "avx512", "available": ["portable", "avx2", "avx512"]}, and exits 0; a DEM_ISA that names no
// path or one this CPU lacks is bad input (exit 2, naming DEM_ISA). demd asks at its start.
constexpr std::string_view vector_path = "--vector-path";
// Suspends (checkpoint, Exit::suspended) once the run reaches this step: a state to resume from
// at a chosen step (a benchmark's start in the quiet phase, a reproduction).
constexpr std::string_view suspend_at_step = "--suspend-at-step";
// Provenance written into summary.json and result.h5 (docs/results.md, "Provenance"), each
// with one value: the job's id, its sweep's id (absent: none), when the job was made (an RFC
// 3339 UTC time, e.g. 2026-12-21T10:00:00.123Z; absent: when the worker started the run) and the
// name of the uploaded file it reads (absent: the packing file's name). A resume is given the
// same values again.
constexpr std::string_view job_id = "--job-id";
constexpr std::string_view sweep_id = "--sweep-id";
constexpr std::string_view created_at = "--created-at";
constexpr std::string_view input_name = "--input-name";
} // namespace flag

// ---- events: one JSON object a line on stdout, {"event": KIND, ...} ----

// The run begins: sizes, the time step and the threads actually used.
struct StartEvent {
    std::int64_t spheres = 0;
    std::int64_t mobile = 0;
    double dt = 0;
    int threads = 0;
    std::int64_t max_steps = 0;
};

// The run continues from a checkpoint at `step`.
struct ResumedEvent {
    std::int64_t step = 0;
};

// The stage a progress sample belongs to, in a job with a protocol: its index, kind and name,
// and its main quantity ("angle" of a tilt, in degrees; none for a relax). On the wire
// {"index": 1, "kind": "tilt", "name": "tilt", "angle": 12.5}.
struct StageProgress {
    std::int64_t index = 0;
    std::string kind, name;
    std::string quantity;
    double value = 0;

    bool operator==(const StageProgress&) const = default;
};

// A sample of the run (at most a few a second). The daemon shows these as the job's progress.
struct ProgressEvent {
    std::int64_t step = 0;
    double time = 0;
    double kinetic_energy = 0;         // per mobile sphere, translational + rotational
    double mean_height = 0;            // mean height of the mobile spheres (d)
    double mean_height_normalised = 0; // over its initial value
    double max_velocity = 0;
    double max_force = 0;
    double fraction = 0; // of max_steps done
    double steps_per_second = 0;
    double eta_seconds = -1;            // negative while there is no estimate
    std::optional<StageProgress> stage; // absent for a plain relaxation
};

// checkpoint_file was written at `step`.
struct CheckpointEvent {
    std::int64_t step = 0;
};

// The run ended; `summary` is summary.json's content.
struct EndEvent {
    nlohmann::json summary = nlohmann::json::object();
};

// The run failed: `code` "bad_input" or "internal", a message, and optional members naming
// what is wrong (for bad input: "field" or "line").
struct ErrorEvent {
    std::string code;
    std::string message;
    nlohmann::json details = nlohmann::json::object();
};

using Event =
    std::variant<StartEvent, ResumedEvent, ProgressEvent, CheckpointEvent, EndEvent, ErrorEvent>;

// The event's name on the wire ("start", "progress", ...).
std::string_view event_name(const Event& e);

nlohmann::json to_json(const Event& e);
// One line: the event's JSON without a newline in it, then '\n'.
std::string to_line(const Event& e);

// The event of a line the worker wrote; nullopt for anything else (a line that is not JSON, not
// an object, an unknown event, or members of the wrong type: the daemon ignores those lines).
std::optional<Event> parse_event(std::string_view line);

// The job object's "progress" member, from a progress event.
nlohmann::json progress_json(const ProgressEvent& p);

} // namespace dem::proto::worker
