// The job spec (docs/job-spec.md): the C++ types, defaults, and the reader that validates a JSON
// spec into them. Field names are the contract; proto/job_spec.schema.json and docs/job-spec.md
// document every field for users. Lengths are in input units unless said otherwise; "d" is the
// reduced length unit (one length_unit).
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <nlohmann/json_fwd.hpp>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

#include "proto/packing_text.hpp"

namespace dem::proto {

// An invalid spec. what() == field + ": " + message, e.g. "model.kn: must be > 0, got -1",
// "run.stop.consecutve: unknown field", "packing: exactly one of path, text, input, positions
// must be given". field is the full path of the offending value ("packing.positions[3][1]";
// "spec" for the document as a whole).
struct SpecError : std::runtime_error {
    SpecError(std::string field, std::string message);
    std::string field;
    std::string message;
};

// Where the spheres come from: exactly one kind.
struct PackingSource {
    enum class Kind { path, text, input, arrays };
    Kind kind = Kind::path;
    std::string path;  // Kind::path: a packing text file, read by the worker
    std::string text;  // Kind::text: the packing text as given
    std::string input; // Kind::input: an id from input.upload, read by the worker
    // Kind::arrays: positions [+ diameters] as given (lines empty). Kind::text: the parsed text,
    // so that nobody has to parse it twice (lines = source lines). Empty for path and input.
    PackingData arrays;
    // packing.columns (path, text, input): the text's layout by column names, e.g. ["id", "x",
    // "y", "z", "d"]; empty: "x y z [d]" (docs/job-spec.md). `layout` is the parsed form.
    std::vector<std::string> columns;
    ColumnLayout layout;

    bool operator==(const PackingSource&) const = default;
};

// Contact model (docs/physics.md). Normal: F_n = k_n xi^{3/2} + gamma_n xi^{1/2} dxi/dt;
// tangential trial force F_t = -k_t xi^{1/2} xi_t - gamma_t v_t, Coulomb cap mu F_n.
struct ModelSpec {
    double kn = 1e5;         // Hertz normal stiffness k_n
    double kt_over_kn = 0.4; // k_t / k_n
    double mu = 0.4;         // Coulomb friction coefficient (sphere-sphere and sphere-wall)
    double gamma_n = 50;     // normal damping; ignored when restitution is given
    double gamma_t = 2;      // tangential damping
    std::optional<double> restitution; // e in (0, 1] at restitution_velocity: solve gamma_n
    double restitution_velocity = 1.0; // the reference impact speed of restitution
    enum class TangentialDamping { viscous, hertzian };
    // viscous: F_t damping -gamma_t v_t; hertzian: -gamma_t xi^{1/2} v_t (scaled like gamma_n)
    TangentialDamping tangential_damping = TangentialDamping::viscous;
    std::array<double, 3> gravity{0, 0, -1}; // in units of g

    bool operator==(const ModelSpec&) const = default;
};

struct ContainerSpec {
    enum class Type { cylinder, box };
    Type type = Type::cylinder;
    // cylinder. axis: 0/1/2 from "x"/"y"/"z". center (the 2 coordinates in the plane normal to
    // the axis, in axis order: (y, z) for x, (x, z) for y, (x, y) for z), radius, bottom (the
    // lowest coordinate along the axis): each nullopt = fit to the packing (the engine fits it).
    // top: nullopt = open top.
    int axis = 2;
    std::optional<std::array<double, 2>> center;
    std::optional<double> radius;
    std::optional<double> bottom;
    std::optional<double> top;
    // box: lo, hi nullopt = fit to the packing; periodic per axis.
    std::optional<std::array<double, 3>> lo;
    std::optional<std::array<double, 3>> hi;
    std::array<bool, 3> periodic{false, false, false};
    bool walls = true; // walls on the container's (non-periodic) faces

    bool operator==(const ContainerSpec&) const = default;
};

struct FixedSpec {
    double boundary_distance = 4.0;   // in d: fix spheres within this of the side wall and bottom
    std::vector<std::size_t> indices; // also fix these: 0-based sphere order in the input

    bool operator==(const FixedSpec&) const = default;
};

// Stop when every criterion that is set holds for `consecutive` checks in a row, one check
// every `check_every` steps. A threshold of nullopt disables that criterion.
struct StopSpec {
    std::optional<double> kinetic_energy_per_sphere = 1e-8; // per mobile sphere, in m g d
    std::optional<double> max_velocity;                     // max |v|, in sqrt(g d)
    std::optional<double> max_force;                        // max net force, in m g
    std::int64_t check_every = 100;
    std::int64_t consecutive = 10;

    bool operator==(const StopSpec&) const = default;
};

struct RunSpec {
    std::optional<double> dt;           // time step in sqrt(d/g); nullopt = from the Hertz time
    std::int64_t max_steps = 2'000'000; // step cap
    double max_wall_seconds = 86400;    // wall-clock cap
    int threads = 0;                    // 0 = all cores
    std::optional<StopSpec> stop = StopSpec{}; // JSON "stop": null => no stop criterion
    std::int64_t sample_every = 100;           // series sample period in steps, from step 0
    double checkpoint_every_seconds = 60;      // wall-clock seconds between checkpoints
    std::optional<double> skin;                // extension: Verlet skin in d; nullopt = default

    bool operator==(const RunSpec&) const = default;
};

struct HistogramSpec {
    double r_max = 4.0; // in d
    std::int64_t bins = 400;

    bool operator==(const HistogramSpec&) const = default;
};

struct AnalysisSpec {
    double interior_margin = 4.0; // in d: reference spheres this far inside walls and free top
    HistogramSpec rdf{4.0, 400};
    HistogramSpec neighbours{3.0, 600};
    bool contacts = true;
    bool stress = true;

    bool operator==(const AnalysisSpec&) const = default;
};

// The grains' material in SI units. Given, it sets model.kn by Hertz for two equal spheres,
// k_n = 2 E / ((1 - nu^2) pi rho g d) in m g / d^(3/2), g = 9.81 m/s^2 (docs/experiments.md).
struct MaterialSpec {
    double youngs_modulus = 0; // E, Pa
    double poisson_ratio = 0;  // nu, in [0, 0.5)
    double density = 0;        // rho, kg/m^3
    double diameter = 0;       // d, m

    bool operator==(const MaterialSpec&) const = default;
};

constexpr double standard_gravity = 9.81; // m/s^2, the g of material and of SI units

// k_n of two equal spheres of the material, in m g / d^(3/2).
double hertz_kn(const MaterialSpec& m);

// The reduced units in SI: length d, time sqrt(d/g), force m g, stress m g / d^2, with
// m = rho pi d^3 / 6.
struct SiUnits {
    double length_m = 0, time_s = 0, force_n = 0, stress_pa = 0;
};
SiUnits si_units(const MaterialSpec& m);

// ---- protocol: the stages of a job, run in order, each from the state the last one left ----

// Relax until the stage's stop criteria hold (default: run.stop).
struct RelaxStage {
    bool operator==(const RelaxStage&) const = default;
};

// Gravity turns about `axis` (normal to gravity, right-hand rule) at `rate` degrees per unit
// time up to `max_angle`; the avalanche angle is where the kinetic energy per mobile sphere
// first exceeds avalanche_kinetic_energy; the stage ends after_avalanche time units later.
struct TiltStage {
    std::array<double, 3> axis{1, 0, 0};
    double rate = 0.1;                      // degrees per sqrt(d/g)
    double max_angle = 60;                  // degrees
    double avalanche_kinetic_energy = 1e-4; // per mobile sphere, m g d
    // A precursor: a burst of kinetic energy above this and back below it before the avalanche.
    double precursor_kinetic_energy = 1e-6;
    double after_avalanche = 5; // sqrt(d/g)

    bool operator==(const TiltStage&) const = default;
};

// Compress at a true strain rate (sqrt(g/d)) to a target strain (engineering) or to a target
// stress (m g / d^2) that a servo holds until the stage's stop holds; unload then goes back to
// zero stress at the same rate. piston: a flat wall normal to gravity placed on the highest
// sphere of a vessel or box with an open top; isotropic: a box periodic on all three axes,
// scaled affinely.
struct CompressStage {
    enum class Mode { piston, isotropic };
    Mode mode = Mode::piston;
    double strain_rate = 1e-4;
    std::optional<double> target_strain; // exactly one of the two targets
    std::optional<double> target_stress;
    bool unload = false;

    bool operator==(const CompressStage&) const = default;
};

// `taps` times: the vessel moves through one period of a sinusoid of amplitude
// A = gamma g / (2 pi f)^2 against gravity, then the packing relaxes to the stage's stop.
struct TapStage {
    std::int64_t taps = 1;
    double gamma = 1;       // peak acceleration over g
    double frequency = 0.4; // sqrt(g/d): about 30 Hz for 1.8 mm grains

    bool operator==(const TapStage&) const = default;
};

// The kinds of stage, one struct each; the worker's records follow this order
// (server/worker/stages/kinds.hpp).
using StageKind = std::variant<RelaxStage, TiltStage, CompressStage, TapStage>;
// Their names in specs, in StageKind's order.
inline constexpr std::array<std::string_view, 4> stage_kind_names = {"relax", "tilt", "compress",
                                                                     "tap"};
static_assert(stage_kind_names.size() == std::variant_size_v<StageKind>);

struct StageSpec {
    std::string name;                      // default: the kind
    std::optional<std::int64_t> max_steps; // the stage's own step cap
    // relax, compress, tap: their stop criteria (compress: the hold's end; tap: the relaxation
    // after each tap); stop_from_run (no "stop" given): run.stop's, whatever it is.
    bool stop_from_run = true;
    std::optional<StopSpec> stop;
    StageKind kind;

    bool operator==(const StageSpec&) const = default;
};

std::string_view stage_kind(const StageSpec& s);   // "relax", "tilt", "compress", "tap"
std::string_view to_string(CompressStage::Mode m); // "piston", "isotropic"

struct JobSpec;
// The protocol is the one relax stage of the default: a plain relaxation, whose progress events
// carry no stage.
bool plain_relaxation(const JobSpec& s);

struct JobSpec {
    std::string name = "job";
    PackingSource packing;
    std::optional<double> length_unit; // input length of d; nullopt = mean diameter, else 1
    bool monodisperse = false;         // give every sphere diameter 1 d
    ModelSpec model;
    ContainerSpec container;
    FixedSpec fixed;
    RunSpec run;
    AnalysisSpec analysis;
    std::optional<MaterialSpec> material;
    std::vector<StageSpec> protocol; // never empty after parsing: default [relax]

    bool operator==(const JobSpec&) const = default;
};

// Operator limits (the daemon's configuration); every violation names its limit.
struct SpecLimits {
    std::size_t max_spheres = 2'000'000;     // inline packings (text, positions)
    std::int64_t max_steps = 1'000'000'000;  // run.max_steps
    std::size_t max_text_bytes = 256u << 20; // packing.text
};

// Validates a spec and fills in the defaults. Inline packings (text, positions) are parsed and
// checked completely (validate_packing, with the length unit the job will use), and
// fixed.indices are checked against their sphere count; path and input are only recorded.
// An absent run.max_steps is the default capped at limits.max_steps. Throws SpecError.
JobSpec parse_job_spec(const nlohmann::json& j, const SpecLimits& limits = {});

// Only the run section of a spec, validated as parse_job_spec does (defaults when absent); what
// the daemon reads from a stored spec to start its worker. Throws SpecError.
RunSpec parse_run_spec(const nlohmann::json& j, const SpecLimits& limits = {});

// The same from JSON text (parse_json_strict, then parse_job_spec). Throws SpecError.
JobSpec parse_job_spec_text(std::string_view json_text, const SpecLimits& limits = {});

// Parses JSON text and rejects duplicate object keys (SpecError "model.kn: duplicate key"),
// which a plain parse would silently resolve. Malformed JSON throws
// SpecError("spec", "invalid JSON at byte N (line L, column C): ...").
nlohmann::json parse_json_strict(std::string_view json_text);

// The complete spec, every default filled in, nulls as JSON null; the packing as given.
// parse_job_spec(to_json(s)) == s for every spec that parse_job_spec returned.
nlohmann::json to_json(const JobSpec& s);

// JSON names of the enums ("viscous", "box", "z").
std::string_view to_string(ModelSpec::TangentialDamping v);
std::string_view to_string(ContainerSpec::Type v);
std::string_view axis_name(int axis);

} // namespace dem::proto
