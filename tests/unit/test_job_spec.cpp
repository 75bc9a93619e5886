// The job spec reader (proto/job_spec.hpp) against docs/job-spec.md, and its documentation
// (proto/job_spec.schema.json, docs/job-spec.md) against the code.
#include "proto/job_spec.hpp"

#include <gtest/gtest.h>

#include <fstream>
#include <functional>
#include <limits>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

namespace dem::proto {
namespace {

using json = nlohmann::json;

// The SpecError a call throws (fails the test when it throws none).
template <typename F>
SpecError error_of(F&& f) {
    try {
        f();
    } catch (const SpecError& e) {
        return e;
    }
    ADD_FAILURE() << "no SpecError thrown";
    return SpecError("<none>", "<none>");
}

SpecError spec_error(const json& j, const SpecLimits& limits = {}) {
    return error_of([&] { parse_job_spec(j, limits); });
}

std::string what_of(const json& j, const SpecLimits& limits = {}) {
    return spec_error(j, limits).what();
}

bool starts_with(const std::string& s, const std::string& prefix) {
    return s.rfind(prefix, 0) == 0;
}

// Removes // comments (the annotated docs/job-spec.md example has no "//" inside strings).
std::string strip_comments(const std::string& text) {
    std::istringstream in(text);
    std::string out, line;
    while (std::getline(in, line)) {
        out += line.substr(0, line.find("//")) + "\n";
    }
    return out;
}

json minimal() {
    return {{"packing", {{"path", "cylinder-36k.txt"}}}};
}

std::string read_source_file(const std::string& relative) {
    std::ifstream in(std::string(DEM_SOURCE_DIR) + "/" + relative);
    EXPECT_TRUE(in.good()) << "cannot open " << relative;
    std::ostringstream s;
    s << in.rdbuf();
    return s.str();
}

// ---------------------------------------------------------------------------------------------
// The annotated example of docs/job-spec.md (a copy of its text).

const char* const design_example = R"({
  "name": "acrylic-36k",
  "packing": {"path": "cylinder-36k.txt"},            // text file: x y z [d] per line, # comments
  "length_unit": 1.81,       // input length of one reduced unit; default: mean diameter, else 1
  "monodisperse": true,      // give every sphere diameter 1 (the paper's ideal packing)
  "model": {"kn": 1e5, "kt_over_kn": 0.4, "mu": 0.4, "gamma_n": 50, "gamma_t": 2,
            "restitution": null, "restitution_velocity": 1.0,
            "tangential_damping": "viscous", "gravity": [0, 0, -1]},
  "container": {"type": "cylinder", "axis": "z", "center": [0.5, -0.25], "radius": 15.2,
                "bottom": 0, "top": null, "walls": true},
  "fixed": {"boundary_distance": 4.0},    // fix spheres within 4 d of side wall and bottom
  "run": {"dt": null, "max_steps": 2000000, "max_wall_seconds": 86400, "threads": 0,
          "stop": {"kinetic_energy_per_sphere": 1e-8, "max_velocity": null,
                   "max_force": null, "check_every": 100, "consecutive": 10},
          "sample_every": 100, "checkpoint_every_seconds": 60},
  "analysis": {"interior_margin": 4.0, "rdf": {"r_max": 4.0, "bins": 400},
               "neighbours": {"r_max": 3.0, "bins": 600}, "contacts": true, "stress": true}
})";

TEST(JobSpec, DesignExampleParses) {
    const JobSpec s = parse_job_spec_text(strip_comments(design_example));
    EXPECT_EQ(s.name, "acrylic-36k");
    EXPECT_EQ(s.packing.kind, PackingSource::Kind::path);
    EXPECT_EQ(s.packing.path, "cylinder-36k.txt");
    EXPECT_EQ(s.length_unit, 1.81);
    EXPECT_TRUE(s.monodisperse);
    EXPECT_EQ(s.model.kn, 1e5);
    EXPECT_EQ(s.model.kt_over_kn, 0.4);
    EXPECT_EQ(s.model.mu, 0.4);
    EXPECT_EQ(s.model.gamma_n, 50);
    EXPECT_EQ(s.model.gamma_t, 2);
    EXPECT_FALSE(s.model.restitution);
    EXPECT_EQ(s.model.restitution_velocity, 1.0);
    EXPECT_EQ(s.model.tangential_damping, ModelSpec::TangentialDamping::viscous);
    EXPECT_EQ(s.model.gravity, (std::array<double, 3>{0, 0, -1}));
    EXPECT_EQ(s.container.type, ContainerSpec::Type::cylinder);
    EXPECT_EQ(s.container.axis, 2);
    EXPECT_EQ(s.container.center, (std::array<double, 2>{0.5, -0.25}));
    EXPECT_EQ(s.container.radius, 15.2);
    EXPECT_EQ(s.container.bottom, 0.0);
    EXPECT_FALSE(s.container.top);
    EXPECT_TRUE(s.container.walls);
    EXPECT_EQ(s.fixed.boundary_distance, 4.0);
    EXPECT_FALSE(s.run.dt);
    EXPECT_EQ(s.run.max_steps, 2000000);
    EXPECT_EQ(s.run.max_wall_seconds, 86400);
    EXPECT_EQ(s.run.threads, 0);
    ASSERT_TRUE(s.run.stop);
    EXPECT_EQ(s.run.stop->kinetic_energy_per_sphere, 1e-8);
    EXPECT_FALSE(s.run.stop->max_velocity);
    EXPECT_FALSE(s.run.stop->max_force);
    EXPECT_EQ(s.run.stop->check_every, 100);
    EXPECT_EQ(s.run.stop->consecutive, 10);
    EXPECT_EQ(s.run.sample_every, 100);
    EXPECT_EQ(s.run.checkpoint_every_seconds, 60);
    EXPECT_EQ(s.analysis.interior_margin, 4.0);
    EXPECT_EQ(s.analysis.rdf.r_max, 4.0);
    EXPECT_EQ(s.analysis.rdf.bins, 400);
    EXPECT_EQ(s.analysis.neighbours.r_max, 3.0);
    EXPECT_EQ(s.analysis.neighbours.bins, 600);
    EXPECT_TRUE(s.analysis.contacts);
    EXPECT_TRUE(s.analysis.stress);
}

TEST(JobSpec, DesignBoxContainerParses) {
    json j = minimal();
    j["container"] = json::parse(R"({"type": "box", "lo": [0, 0, 0], "hi": [10, 12, 30],
                                      "periodic": [true, true, false], "walls": true})");
    const JobSpec s = parse_job_spec(j);
    EXPECT_EQ(s.container.type, ContainerSpec::Type::box);
    EXPECT_EQ(s.container.lo, (std::array<double, 3>{0, 0, 0}));
    EXPECT_EQ(s.container.hi, (std::array<double, 3>{10, 12, 30}));
    EXPECT_EQ(s.container.periodic, (std::array<bool, 3>{true, true, false}));
}

// ---------------------------------------------------------------------------------------------
// Defaults

TEST(JobSpec, DefaultsFilledInWhenAbsent) {
    const JobSpec s = parse_job_spec(minimal());
    JobSpec expected;
    expected.packing.kind = PackingSource::Kind::path;
    expected.packing.path = "cylinder-36k.txt";
    StageSpec relax; // the default protocol: one relax stage to run.stop
    relax.name = "relax";
    expected.protocol = {relax};
    EXPECT_EQ(s, expected);

    // The defaults are the numbers of docs/job-spec.md.
    EXPECT_EQ(s.name, "job");
    EXPECT_FALSE(s.length_unit);
    EXPECT_FALSE(s.monodisperse);
    EXPECT_EQ(s.model.kn, 1e5);
    EXPECT_EQ(s.model.kt_over_kn, 0.4);
    EXPECT_EQ(s.model.mu, 0.4);
    EXPECT_EQ(s.model.gamma_n, 50);
    EXPECT_EQ(s.model.gamma_t, 2);
    EXPECT_FALSE(s.model.restitution);
    EXPECT_EQ(s.model.gravity, (std::array<double, 3>{0, 0, -1}));
    EXPECT_EQ(s.container.type, ContainerSpec::Type::cylinder);
    EXPECT_EQ(s.container.axis, 2);
    EXPECT_FALSE(s.container.center || s.container.radius || s.container.bottom ||
                 s.container.top || s.container.lo || s.container.hi);
    EXPECT_TRUE(s.container.walls);
    EXPECT_EQ(s.fixed.boundary_distance, 4.0);
    EXPECT_TRUE(s.fixed.indices.empty());
    EXPECT_FALSE(s.run.dt);
    EXPECT_EQ(s.run.max_steps, 2'000'000);
    EXPECT_EQ(s.run.max_wall_seconds, 86400);
    EXPECT_EQ(s.run.threads, 0);
    ASSERT_TRUE(s.run.stop);
    EXPECT_EQ(*s.run.stop, StopSpec{});
    EXPECT_EQ(s.run.stop->kinetic_energy_per_sphere, 1e-8);
    EXPECT_EQ(s.run.sample_every, 100);
    EXPECT_EQ(s.run.checkpoint_every_seconds, 60);
    EXPECT_FALSE(s.run.skin);
    EXPECT_EQ(s.analysis.interior_margin, 4.0);
    EXPECT_EQ(s.analysis.rdf, (HistogramSpec{4.0, 400}));
    EXPECT_EQ(s.analysis.neighbours, (HistogramSpec{3.0, 600}));
}

TEST(JobSpec, PartialSectionsKeepTheirOtherDefaults) {
    json j = minimal();
    j["model"] = {{"mu", 0.1}};
    j["analysis"] = {{"neighbours", {{"bins", 50}}}, {"rdf", {{"r_max", 2.5}}}};
    j["run"] = {{"stop", {{"consecutive", 3}}}};
    const JobSpec s = parse_job_spec(j);
    EXPECT_EQ(s.model.mu, 0.1);
    EXPECT_EQ(s.model.kn, 1e5);
    EXPECT_EQ(s.analysis.neighbours, (HistogramSpec{3.0, 50}));
    EXPECT_EQ(s.analysis.rdf, (HistogramSpec{2.5, 400}));
    ASSERT_TRUE(s.run.stop);
    EXPECT_EQ(s.run.stop->consecutive, 3);
    EXPECT_EQ(s.run.stop->kinetic_energy_per_sphere, 1e-8);
    EXPECT_EQ(s.run.stop->check_every, 100);
}

TEST(JobSpec, IntegralNumbersAcceptedForCounts) {
    json j = minimal();
    j["run"] = {{"max_steps", 2e6}, {"sample_every", 50.0}};
    const JobSpec s = parse_job_spec(j);
    EXPECT_EQ(s.run.max_steps, 2'000'000);
    EXPECT_EQ(s.run.sample_every, 50);
}

TEST(JobSpec, AxisNames) {
    for (const auto& [name, axis] : {std::pair{"x", 0}, std::pair{"y", 1}, std::pair{"z", 2}}) {
        json j = minimal();
        j["container"] = {{"axis", name}};
        EXPECT_EQ(parse_job_spec(j).container.axis, axis);
    }
}

// ---------------------------------------------------------------------------------------------
// stop: null vs {}

TEST(JobSpec, StopNullMeansNoCriterion) {
    json j = minimal();
    j["run"] = {{"stop", nullptr}};
    const JobSpec s = parse_job_spec(j);
    EXPECT_FALSE(s.run.stop);
    EXPECT_TRUE(to_json(s)["run"]["stop"].is_null());
    EXPECT_EQ(parse_job_spec(to_json(s)), s);
}

TEST(JobSpec, StopEmptyObjectMeansDefaults) {
    json j = minimal();
    j["run"] = {{"stop", json::object()}};
    const JobSpec s = parse_job_spec(j);
    ASSERT_TRUE(s.run.stop);
    EXPECT_EQ(*s.run.stop, StopSpec{});
}

TEST(JobSpec, StopThresholdNullDisablesIt) {
    json j = minimal();
    j["run"] = {{"stop", {{"kinetic_energy_per_sphere", nullptr}, {"max_velocity", 1e-3}}}};
    const JobSpec s = parse_job_spec(j);
    ASSERT_TRUE(s.run.stop);
    EXPECT_FALSE(s.run.stop->kinetic_energy_per_sphere);
    EXPECT_EQ(s.run.stop->max_velocity, 1e-3);
    EXPECT_FALSE(s.run.stop->max_force);
}

// ---------------------------------------------------------------------------------------------
// Round trip

// A spec with every field away from its default.
json everything_changed() {
    return json::parse(R"({
      "name": "run-2.b_C",
      "packing": {"input": "in-0123abcd"},
      "length_unit": 1.81,
      "monodisperse": true,
      "model": {"kn": 2e5, "kt_over_kn": 0.5, "mu": 0.3, "gamma_n": 40, "gamma_t": 1.5,
                "restitution": 0.7, "restitution_velocity": 0.5,
                "tangential_damping": "hertzian", "gravity": [0.1, -0.2, -0.9]},
      "container": {"type": "cylinder", "axis": "x", "center": [1.5, -2.25], "radius": 6.5,
                    "bottom": -0.5, "top": 40.125, "walls": false},
      "fixed": {"boundary_distance": 2.5, "indices": [0, 5, 17]},
      "run": {"dt": 1e-4, "max_steps": 12345, "max_wall_seconds": 3600.5, "threads": 3,
              "stop": {"kinetic_energy_per_sphere": 1e-9, "max_velocity": 1e-4,
                       "max_force": 0.01, "check_every": 7, "consecutive": 2},
              "sample_every": 9, "checkpoint_every_seconds": 12.5, "skin": 0.3},
      "analysis": {"interior_margin": 3.0, "rdf": {"r_max": 5.0, "bins": 123},
                   "neighbours": {"r_max": 2.0, "bins": 77}, "contacts": false,
                   "stress": false}
    })");
}

void expect_round_trip(const JobSpec& s) {
    const json j = to_json(s);
    EXPECT_EQ(parse_job_spec(j), s) << j.dump(2);
    EXPECT_EQ(to_json(parse_job_spec(j)), j);
    // Through text too: doubles are written exactly.
    EXPECT_EQ(parse_job_spec_text(j.dump()), s);
}

TEST(JobSpec, RoundTripDefaults) {
    const JobSpec s = parse_job_spec(minimal());
    expect_round_trip(s);
    // to_json writes every field, with nulls.
    const json j = to_json(s);
    EXPECT_TRUE(j["length_unit"].is_null());
    EXPECT_TRUE(j["model"]["restitution"].is_null());
    EXPECT_TRUE(j["container"]["top"].is_null());
    EXPECT_TRUE(j["run"]["dt"].is_null());
    EXPECT_TRUE(j["run"]["stop"]["max_force"].is_null());
    EXPECT_EQ(j["run"]["max_steps"], 2000000);
    EXPECT_EQ(j["container"]["axis"], "z");
    EXPECT_EQ(j["analysis"]["neighbours"]["bins"], 600);
}

TEST(JobSpec, RoundTripEverythingChanged) {
    const JobSpec s = parse_job_spec(everything_changed());
    EXPECT_EQ(s.container.axis, 0);
    EXPECT_EQ(s.model.tangential_damping, ModelSpec::TangentialDamping::hertzian);
    EXPECT_EQ(s.fixed.indices, (std::vector<std::size_t>{0, 5, 17}));
    expect_round_trip(s);
    // Every field given is written back unchanged, and the default protocol (one relax stage
    // to run.stop) and the absent material are written out.
    json expected = everything_changed();
    expected["material"] = nullptr;
    expected["protocol"] = {{{"kind", "relax"}, {"name", "relax"}, {"max_steps", nullptr}}};
    EXPECT_EQ(to_json(s), expected);
}

TEST(JobSpec, RoundTripBoxAndEveryPackingKind) {
    json j = everything_changed();
    j["container"] = {{"type", "box"},
                      {"lo", {-1.5, 0, 0.25}},
                      {"hi", {1.5, 10, 20}},
                      {"periodic", {false, true, true}},
                      {"walls", true}};
    j["fixed"]["indices"] = {0, 1};
    const std::vector<json> packings = {
        {{"path", "data/cyl-2k.txt"}},
        {{"input", "abc"}},
        {{"text", "# comment\n0 0 0 1\n1.5, 0, 0, 1.25\n"}},
        {{"positions", {{0, 0, 0}, {0.1, 2.5, -3}}}},
        {{"positions", {{0, 0, 0}, {0.1, 2.5, -3}}}, {"diameters", {1.0, 0.875}}},
    };
    for (const json& packing : packings) {
        j["packing"] = packing;
        const JobSpec s = parse_job_spec(j);
        expect_round_trip(s);
        EXPECT_EQ(to_json(s)["packing"], packing); // as given
    }
}

TEST(JobSpec, InlinePackingsAreParsed) {
    json j = minimal();
    j["packing"] = {{"text", "# c\n0 0 0 1\n\n1.5, 0, 0, 1.25\n"}};
    JobSpec s = parse_job_spec(j);
    EXPECT_EQ(s.packing.kind, PackingSource::Kind::text);
    EXPECT_EQ(s.packing.arrays.positions,
              (std::vector<std::array<double, 3>>{{0, 0, 0}, {1.5, 0, 0}}));
    EXPECT_EQ(s.packing.arrays.diameters, (std::vector<double>{1, 1.25}));
    EXPECT_EQ(s.packing.arrays.lines, (std::vector<std::size_t>{2, 4}));

    j["packing"] = {{"positions", {{0, 0, 0}, {2, 0, 0}}}};
    s = parse_job_spec(j);
    EXPECT_EQ(s.packing.kind, PackingSource::Kind::arrays);
    EXPECT_EQ(s.packing.arrays.positions.size(), 2u);
    EXPECT_TRUE(s.packing.arrays.diameters.empty());
    EXPECT_TRUE(s.packing.arrays.lines.empty());

    j["packing"] = {{"positions", {{0, 0, 0}}}, {"diameters", nullptr}};
    EXPECT_TRUE(parse_job_spec(j).packing.arrays.diameters.empty());
}

// ---------------------------------------------------------------------------------------------
// Rejections, table-driven: set values (JSON pointer -> value) on a valid spec, expect what().

struct Case {
    std::vector<std::pair<std::string, json>> set;
    std::string what; // expected what(), or its start when prefix
    bool prefix = false;
};

json apply(const Case& c) {
    json j = minimal();
    for (const auto& [pointer, value] : c.set) {
        j[json::json_pointer(pointer)] = value;
    }
    return j;
}

void check_cases(const std::vector<Case>& cases) {
    for (const Case& c : cases) {
        const json j = apply(c);
        const SpecError e = spec_error(j);
        const std::string what = e.what();
        if (c.prefix) {
            EXPECT_TRUE(starts_with(what, c.what)) << what << "\n  expected: " << c.what << "...";
        } else {
            EXPECT_EQ(what, c.what) << j.dump();
        }
        EXPECT_EQ(what, e.field + ": " + e.message);
    }
}

TEST(JobSpecErrors, ModelRanges) {
    check_cases({
        {{{"/model/kn", -1}}, "model.kn: must be > 0, got -1"},
        {{{"/model/kn", 0}}, "model.kn: must be > 0, got 0"},
        {{{"/model/kn", "1e5"}}, "model.kn: expected a number, got string"},
        {{{"/model/kn", nullptr}}, "model.kn: expected a number, got null"},
        {{{"/model/kt_over_kn", -0.1}}, "model.kt_over_kn: must be >= 0, got -0.1"},
        {{{"/model/mu", -1}}, "model.mu: must be >= 0, got -1"},
        {{{"/model/mu", "0.4"}}, "model.mu: expected a number, got string"},
        {{{"/model/mu", true}}, "model.mu: expected a number, got boolean"},
        {{{"/model/gamma_n", -5}}, "model.gamma_n: must be >= 0, got -5"},
        {{{"/model/gamma_t", -0.5}}, "model.gamma_t: must be >= 0, got -0.5"},
        {{{"/model/restitution", 0}}, "model.restitution: must be in (0, 1], got 0"},
        {{{"/model/restitution", 1.5}}, "model.restitution: must be in (0, 1], got 1.5"},
        {{{"/model/restitution", "high"}},
         "model.restitution: expected a number or null, got string"},
        {{{"/model/restitution_velocity", 0}}, "model.restitution_velocity: must be > 0, got 0"},
        {{{"/model/tangential_damping", "viscus"}},
         "model.tangential_damping: must be \"viscous\" or \"hertzian\", got \"viscus\""},
        {{{"/model/tangential_damping", 1}},
         "model.tangential_damping: expected a string, got number"},
        {{{"/model/gravity", {0, 0}}},
         "model.gravity: expected an array of 3 numbers, got 2 values"},
        {{{"/model/gravity", {0, "down", 0}}}, "model.gravity[1]: expected a number, got string"},
        {{{"/model/gravity", -1}}, "model.gravity: expected an array of 3 numbers, got number"},
        {{{"/model/gravity", {0, 0, std::numeric_limits<double>::infinity()}}},
         "model.gravity[2]: must be a finite number, got inf"},
        {{{"/model/kn", std::numeric_limits<double>::quiet_NaN()}},
         "model.kn: must be a finite number, got nan"},
        {{{"/model", "hertz"}}, "model: expected an object, got string"},
    });
}

TEST(JobSpecErrors, ContainerRanges) {
    check_cases({
        {{{"/container/type", "sphere"}},
         "container.type: must be \"cylinder\" or \"box\", got \"sphere\""},
        {{{"/container/axis", "w"}}, "container.axis: must be \"x\", \"y\" or \"z\", got \"w\""},
        {{{"/container/axis", 2}}, "container.axis: expected a string, got number"},
        {{{"/container/radius", 0}}, "container.radius: must be > 0, got 0"},
        {{{"/container/radius", -6}}, "container.radius: must be > 0, got -6"},
        {{{"/container/center", {1}}},
         "container.center: expected an array of 2 numbers, got 1 values"},
        {{{"/container/center", {1, "0"}}}, "container.center[1]: expected a number, got string"},
        {{{"/container/bottom", "floor"}},
         "container.bottom: expected a number or null, got string"},
        {{{"/container/bottom", 5}, {"/container/top", 5}},
         "container.top: must be > container.bottom (5), got 5"},
        {{{"/container/walls", "yes"}}, "container.walls: expected true or false, got string"},
        {{{"/container/type", "box"}, {"/container/lo", {0, 0, 0}}, {"/container/hi", {1, 1, 0}}},
         "container.hi[2]: must be > container.lo[2] (0), got 0"},
        {{{"/container/type", "box"}, {"/container/lo", {0, 5, 0}}, {"/container/hi", {1, 1, 1}}},
         "container.hi[1]: must be > container.lo[1] (5), got 1"},
        {{{"/container/type", "box"}, {"/container/lo", {0, 0}}},
         "container.lo: expected an array of 3 numbers, got 2 values"},
        {{{"/container/type", "box"}, {"/container/periodic", {true}}},
         "container.periodic: expected an array of 3 booleans, got 1 values"},
        {{{"/container/type", "box"}, {"/container/periodic", {1, 0, 0}}},
         "container.periodic[0]: expected true or false, got number"},
        {{{"/container", {1, 2}}}, "container: expected an object, got array"},
    });
}

TEST(JobSpecErrors, FixedRanges) {
    check_cases({
        {{{"/fixed/boundary_distance", -1}}, "fixed.boundary_distance: must be >= 0, got -1"},
        {{{"/fixed/indices", {0, -1}}}, "fixed.indices[1]: must be >= 0, got -1"},
        {{{"/fixed/indices", {1.5}}}, "fixed.indices[0]: expected an integer, got 1.5"},
        {{{"/fixed/indices", "all"}},
         "fixed.indices: expected an array of sphere indices, got string"},
        {{{"/fixed/indices", {"3"}}}, "fixed.indices[0]: expected an integer, got string"},
    });
}

TEST(JobSpecErrors, RunRanges) {
    check_cases({
        {{{"/run/dt", 0}}, "run.dt: must be > 0, got 0"},
        {{{"/run/dt", -1e-3}}, "run.dt: must be > 0, got -0.001"},
        {{{"/run/max_steps", -1}}, "run.max_steps: must be >= 0, got -1"},
        {{{"/run/max_steps", 2.5}}, "run.max_steps: expected an integer, got 2.5"},
        {{{"/run/max_steps", "100"}}, "run.max_steps: expected an integer, got string"},
        {{{"/run/max_steps", 5000000000LL}},
         "run.max_steps: 5000000000 exceeds the limit of 1000000000 (limit max_steps)"},
        {{{"/run/max_wall_seconds", 0}}, "run.max_wall_seconds: must be > 0, got 0"},
        {{{"/run/threads", -1}}, "run.threads: must be >= 0, got -1"},
        {{{"/run/threads", 1.5}}, "run.threads: expected an integer, got 1.5"},
        {{{"/run/threads", 100000}}, "run.threads: must be <= 4096, got 100000"},
        {{{"/run/stop/kinetic_energy_per_sphere", 0}},
         "run.stop.kinetic_energy_per_sphere: must be > 0, got 0"},
        {{{"/run/stop/max_velocity", -1}}, "run.stop.max_velocity: must be > 0, got -1"},
        {{{"/run/stop/max_force", 0}}, "run.stop.max_force: must be > 0, got 0"},
        {{{"/run/stop/check_every", 0}}, "run.stop.check_every: must be >= 1, got 0"},
        {{{"/run/stop/consecutive", 0}}, "run.stop.consecutive: must be >= 1, got 0"},
        {{{"/run/stop/consecutive", 1.25}}, "run.stop.consecutive: expected an integer, got 1.25"},
        {{{"/run/stop", json::array()}}, "run.stop: expected an object, got array"},
        {{{"/run/stop", false}}, "run.stop: expected an object, got boolean"},
        {{{"/run/sample_every", 0}}, "run.sample_every: must be >= 1, got 0"},
        {{{"/run/checkpoint_every_seconds", 0}},
         "run.checkpoint_every_seconds: must be > 0, got 0"},
        {{{"/run/skin", 0}}, "run.skin: must be > 0, got 0"},
        {{{"/run/skin", "auto"}}, "run.skin: expected a number or null, got string"},
    });
}

TEST(JobSpecErrors, AnalysisRanges) {
    check_cases({
        {{{"/analysis/interior_margin", -1}}, "analysis.interior_margin: must be >= 0, got -1"},
        {{{"/analysis/rdf/r_max", 0}}, "analysis.rdf.r_max: must be > 0, got 0"},
        {{{"/analysis/rdf/bins", 0}}, "analysis.rdf.bins: must be >= 1, got 0"},
        {{{"/analysis/rdf/bins", 1000001}}, "analysis.rdf.bins: must be <= 1000000, got 1000001"},
        {{{"/analysis/neighbours/bins", 2.5}},
         "analysis.neighbours.bins: expected an integer, got 2.5"},
        {{{"/analysis/neighbours/r_max", -3}}, "analysis.neighbours.r_max: must be > 0, got -3"},
        {{{"/analysis/contacts", 1}}, "analysis.contacts: expected true or false, got number"},
        {{{"/analysis/stress", nullptr}}, "analysis.stress: expected true or false, got null"},
        {{{"/analysis/rdf", 400}}, "analysis.rdf: expected an object, got number"},
    });
}

TEST(JobSpecErrors, TopLevelRanges) {
    check_cases({
        {{{"/length_unit", 0}}, "length_unit: must be > 0, got 0"},
        {{{"/length_unit", -1.81}}, "length_unit: must be > 0, got -1.81"},
        {{{"/length_unit", "1.81 mm"}}, "length_unit: expected a number or null, got string"},
        {{{"/monodisperse", "true"}}, "monodisperse: expected true or false, got string"},
        {{{"/name", ""}}, "name: must be 1 to 200 characters of A-Z a-z 0-9 . _ -, got \"\""},
        {{{"/name", "my job"}},
         "name: must be 1 to 200 characters of A-Z a-z 0-9 . _ -, got \"my job\""},
        {{{"/name", "../etc"}}, "name: must be 1 to 200", true},
        {{{"/name", "n\xC3\xA9v"}}, "name: must be 1 to 200", true},
        {{{"/name", std::string(201, 'a')}}, "name: must be 1 to 200", true},
        {{{"/name", 5}}, "name: expected a string, got number"},
    });
    EXPECT_EQ(parse_job_spec(apply({{{"/name", std::string(200, 'a')}}, ""})).name.size(), 200u);
    EXPECT_EQ(what_of(json::array()), "spec: expected an object, got array");
    EXPECT_EQ(what_of(json::object()),
              "packing: missing: every spec names its packing (path, text, input or positions)");
}

TEST(JobSpecErrors, Packing) {
    json none = json::object();
    check_cases({
        {{{"/packing", none}},
         "packing: exactly one of path, text, input, positions must be given, got none"},
        {{{"/packing/text", "0 0 0\n"}},
         "packing: exactly one of path, text, input, positions must be given, got path and text"},
        {{{"/packing", "cylinder.txt"}}, "packing: expected an object, got string"},
        {{{"/packing/diameters", {1}}}, "packing.diameters: only allowed with positions"},
        {{{"/packing/path", ""}}, "packing.path: must not be empty"},
        {{{"/packing/path", 3}}, "packing.path: expected a string, got number"},
        {{{"/packing/path", "a\nb"}}, "packing.path: must not contain control characters", true},
        {{{"/packing", {{"input", 5}}}}, "packing.input: expected a string, got number"},
        {{{"/packing", {{"text", 5}}}}, "packing.text: expected a string, got number"},
        {{{"/packing", {{"text", "0 0 0\n1 2 abc\n"}}}},
         "packing.text: line 2: column 3 'abc' is not a number"},
        {{{"/packing", {{"text", "# only a comment\n"}}}},
         "packing.text: empty packing: no sphere lines"},
        {{{"/packing", {{"text", "0 0 0\n5 5 5\n0 0 1e-7\n"}}}},
         "packing.text: lines 1 and 3: centres 1e-07 apart (closer than 1e-06)"},
        {{{"/packing", {{"positions", {{0, 0, 0}, {1, "a", 0}}}}}},
         "packing.positions[1][1]: expected a number, got string"},
        {{{"/packing", {{"positions", {{0, 0}}}}}},
         "packing.positions[0]: expected an array of 3 numbers, got 2 values"},
        {{{"/packing", {{"positions", {{0, 0, 0}, 7}}}}},
         "packing.positions[1]: expected an array of 3 numbers, got number"},
        {{{"/packing", {{"positions", "0 0 0"}}}},
         "packing.positions: expected an array of [x, y, z], got string"},
        {{{"/packing", {{"positions", json::array()}}}},
         "packing.positions: empty packing: no spheres"},
        {{{"/packing", {{"positions", {{0, 0, 0}, {1, 0, 0}}}, {"diameters", {1}}}}},
         "packing.diameters: 1 diameters for 2 positions"},
        {{{"/packing", {{"positions", {{0, 0, 0}, {1, 0, 0}}}, {"diameters", {1, -1}}}}},
         "packing.diameters[1]: must be > 0, got -1"},
        {{{"/packing", {{"positions", {{0, 0, 0}, {1, 0, 0}}}, {"diameters", "1"}}}},
         "packing.diameters: expected an array of numbers, got string"},
        {{{"/packing", {{"positions", {{0, 0, 0}, {1, 0, 0}, {0, 0, 1e-9}}}}}},
         "packing.positions[2]: too close to packing.positions[0]: centres 1e-09 apart (closer "
         "than 1e-06)"},
    });
}

// The close-centre threshold follows the length unit: given, else the mean diameter.
TEST(JobSpecErrors, CloseCentreThresholdScalesWithLengthUnit) {
    json j = minimal();
    j["packing"] = {{"text", "0 0 0\n0 0 1e-4\n"}};
    EXPECT_NO_THROW(parse_job_spec(j)); // 1e-4 apart, threshold 1e-6 (unit 1)
    j["length_unit"] = 1000;
    EXPECT_EQ(what_of(j), "packing.text: lines 1 and 2: centres 0.0001 apart (closer than 0.001)");
    j.erase("length_unit");
    j["packing"] = {{"positions", {{0, 0, 0}, {0, 0, 5e-5}}}, {"diameters", {100, 100}}};
    EXPECT_EQ(what_of(j), "packing.positions[1]: too close to packing.positions[0]: centres "
                          "5e-05 apart (closer than 0.0001)");
}

TEST(JobSpecErrors, FixedIndicesCheckedAgainstInlinePackings) {
    json j = minimal();
    j["fixed"] = {{"indices", {0, 2}}};
    EXPECT_NO_THROW(parse_job_spec(j)); // path: the count is not known yet
    j["packing"] = {{"positions", {{0, 0, 0}, {2, 0, 0}}}};
    EXPECT_EQ(what_of(j), "fixed.indices[1]: 2 is out of range: the packing has 2 spheres "
                          "(indices are 0-based)");
    j["fixed"]["indices"] = {1, 0};
    EXPECT_NO_THROW(parse_job_spec(j));
}

// ---------------------------------------------------------------------------------------------
// Unknown fields and the other container type's fields

TEST(JobSpecErrors, UnknownFieldsAtEveryDepth) {
    check_cases({
        {{{"/nmae", "x"}}, "nmae: unknown field (did you mean \"name\"?)"},
        {{{"/zzz", 1}}, "zzz: unknown field"},
        {{{"/model/kN", 1}}, "model.kN: unknown field (did you mean \"kn\"?)"},
        {{{"/model/friction", 0.4}}, "model.friction: unknown field"},
        {{{"/run/stop/consecutve", 3}},
         "run.stop.consecutve: unknown field (did you mean \"consecutive\"?)"},
        {{{"/run/steps", 3}}, "run.steps: unknown field", true},
        {{{"/analysis/rdf/binz", 3}}, "analysis.rdf.binz: unknown field (did you mean \"bins\"?)"},
        {{{"/analysis/neighbours/r", 3}}, "analysis.neighbours.r: unknown field", true},
        {{{"/packing/diameter", {1}}}, "packing.diameter: unknown field", true},
        {{{"/fixed/radius", 3}}, "fixed.radius: unknown field"},
        {{{"/container/radious", 3}}, "container.radious: unknown field", true},
    });
}

TEST(JobSpecErrors, ContainerFieldsOfTheOtherType) {
    check_cases({
        {{{"/container/type", "cylinder"}, {"/container/lo", {0, 0, 0}}},
         "container.lo: a box field, not allowed with container type \"cylinder\""},
        {{{"/container/periodic", {true, true, false}}},
         "container.periodic: a box field, not allowed with container type \"cylinder\""},
        {{{"/container/type", "box"}, {"/container/radius", 5}},
         "container.radius: a cylinder field, not allowed with container type \"box\""},
        {{{"/container/type", "box"}, {"/container/axis", "z"}},
         "container.axis: a cylinder field, not allowed with container type \"box\""},
        {{{"/container/type", "box"}, {"/container/top", nullptr}},
         "container.top: a cylinder field, not allowed with container type \"box\""},
    });
}

// ---------------------------------------------------------------------------------------------
// Limits

TEST(JobSpecLimits, MaxSteps) {
    SpecLimits limits;
    limits.max_steps = 1000;
    json j = minimal();
    EXPECT_EQ(parse_job_spec(j, limits).run.max_steps, 1000); // the default is capped
    j["run"] = {{"max_steps", 1000}};
    EXPECT_EQ(parse_job_spec(j, limits).run.max_steps, 1000);
    j["run"] = {{"max_steps", 1001}};
    EXPECT_EQ(what_of(j, limits),
              "run.max_steps: 1001 exceeds the limit of 1000 (limit max_steps)");
}

TEST(JobSpecLimits, MaxSpheresThroughText) {
    SpecLimits limits;
    limits.max_spheres = 3;
    json j = minimal();
    j["packing"] = {{"text", "# c\n0 0 0\n1 0 0\n2 0 0\n"}};
    EXPECT_EQ(parse_job_spec(j, limits).packing.arrays.positions.size(), 3u);
    j["packing"] = {{"text", "# c\n0 0 0\n1 0 0\n2 0 0\n3 0 0\n"}};
    EXPECT_EQ(what_of(j, limits),
              "packing.text: line 5: sphere 4 exceeds the limit of 3 spheres (limit max_spheres)");
}

TEST(JobSpecLimits, MaxSpheresThroughPositionsAndIndices) {
    SpecLimits limits;
    limits.max_spheres = 3;
    json j = minimal();
    j["packing"] = {{"positions", {{0, 0, 0}, {1, 0, 0}, {2, 0, 0}, {3, 0, 0}}}};
    EXPECT_EQ(what_of(j, limits),
              "packing.positions: 4 spheres exceed the limit of 3 (limit max_spheres)");
    j = minimal();
    j["fixed"] = {{"indices", {0, 1, 2, 3}}};
    EXPECT_EQ(what_of(j, limits),
              "fixed.indices: 4 indices exceed the limit of 3 (limit max_spheres)");
}

TEST(JobSpecLimits, MaxTextBytes) {
    SpecLimits limits;
    limits.max_text_bytes = 10;
    json j = minimal();
    j["packing"] = {{"text", "0 0 0\n1 0 0\n"}}; // 12 bytes
    EXPECT_EQ(what_of(j, limits),
              "packing.text: 12 bytes exceed the limit of 10 (limit max_text_bytes)");
    limits.max_text_bytes = 12;
    EXPECT_NO_THROW(parse_job_spec(j, limits));
}

// ---------------------------------------------------------------------------------------------
// JSON text

TEST(JobSpecText, MalformedJson) {
    const SpecError e = error_of([] { parse_job_spec_text(R"({"name": "a", "run": })"); });
    EXPECT_EQ(e.field, "spec");
    EXPECT_TRUE(starts_with(e.what(), "spec: invalid JSON at byte 22 (line 1, column 22): "))
        << e.what();
    EXPECT_TRUE(starts_with(
        error_of([] { parse_job_spec_text("{\n  \"name\": \"a\",\n  oops\n}"); }).what(),
        "spec: invalid JSON at byte 20 (line 3, column 3): "));
    EXPECT_TRUE(starts_with(error_of([] { parse_job_spec_text(""); }).what(),
                            "spec: invalid JSON at byte 1"));
}

TEST(JobSpecText, DuplicateKeysRejected) {
    EXPECT_EQ(std::string(error_of([] {
                              parse_job_spec_text(
                                  R"({"packing": {"path": "a"}, "model": {"kn": 1, "kn": 2}})");
                          }).what()),
              "model.kn: duplicate key");
    EXPECT_EQ(std::string(error_of([] {
                              parse_job_spec_text(
                                  R"({"name": "a", "packing": {"path": "a"}, "name": "b"})");
                          }).what()),
              "name: duplicate key");
    EXPECT_EQ(std::string(error_of([] {
                              parse_json_strict(
                                  R"({"p": {"q": [1, [2], {"a": 1}, {"b": 1, "b": 2}]}})");
                          }).what()),
              "p.q[3].b: duplicate key");
    // The same key in sibling objects is fine.
    EXPECT_NO_THROW(parse_json_strict(R"([{"a": 1}, {"a": 2}, {"x": {"a": 3}, "a": 4}])"));
}

// ---------------------------------------------------------------------------------------------
// Material and protocol (docs/experiments.md)

TEST(JobSpecMaterial, DerivesKnByHertzAndTheSiUnits) {
    json j = minimal();
    j["material"] = {{"youngs_modulus", 1e7},
                     {"poisson_ratio", 0.35},
                     {"density", 1190.0},
                     {"diameter", 1.81e-3}};
    const JobSpec s = parse_job_spec(j);
    ASSERT_TRUE(s.material);
    const double pi = 3.141592653589793;
    const double expected = 2 * 1e7 / ((1 - 0.35 * 0.35) * pi * 1190.0 * 9.81 * 1.81e-3);
    EXPECT_DOUBLE_EQ(s.model.kn, expected);
    // Hertz for two equal spheres: F = E sqrt(d) xi^(3/2) / (3 (1 - nu^2)), in units of m g.
    const double mass = 1190.0 * pi * std::pow(1.81e-3, 3) / 6;
    EXPECT_NEAR(s.model.kn, 1e7 * 1.81e-3 * 1.81e-3 / (3 * (1 - 0.35 * 0.35) * mass * 9.81),
                1e-9 * s.model.kn);
    const SiUnits u = si_units(*s.material);
    EXPECT_EQ(u.length_m, 1.81e-3);
    EXPECT_DOUBLE_EQ(u.time_s, std::sqrt(1.81e-3 / 9.81));
    EXPECT_DOUBLE_EQ(u.force_n, mass * 9.81);
    EXPECT_DOUBLE_EQ(u.stress_pa, mass * 9.81 / (1.81e-3 * 1.81e-3));
    // The stored spec shows the derived k_n and reads back to the same spec.
    const json stored = to_json(s);
    EXPECT_EQ(stored["model"]["kn"], s.model.kn);
    EXPECT_EQ(parse_job_spec(stored), s);
    EXPECT_EQ(parse_job_spec_text(stored.dump()), s);
}

TEST(JobSpecMaterial, ErrorsNameTheField) {
    auto message = [](json material, json model = nullptr) {
        json j = minimal();
        j["material"] = std::move(material);
        if (!model.is_null())
            j["model"] = std::move(model);
        return std::string(error_of([&] { parse_job_spec(j); }).what());
    };
    const json ok = {
        {"youngs_modulus", 1e8}, {"poisson_ratio", 0.3}, {"density", 1000}, {"diameter", 0.002}};
    EXPECT_NE(message(ok, {{"kn", 1e5}}).find("model.kn: given with material, which derives"),
              std::string::npos);
    json bad = ok;
    bad.erase("density");
    EXPECT_EQ(message(bad).rfind("material.density: missing", 0), 0u);
    bad = ok;
    bad["poisson_ratio"] = 0.5;
    EXPECT_EQ(message(bad), "material.poisson_ratio: must be in [0, 0.5), got 0.5");
    bad = ok;
    bad["youngs_modulus"] = -1;
    EXPECT_EQ(message(bad).rfind("material.youngs_modulus:", 0), 0u);
    bad = ok;
    bad["colour"] = "red";
    EXPECT_EQ(message(bad).rfind("material.colour: unknown field", 0), 0u);
}

TEST(JobSpecProtocol, StagesWithTheirDefaults) {
    json j = minimal();
    j["run"] = {{"stop", {{"kinetic_energy_per_sphere", 1e-7}}}};
    j["protocol"] = json::parse(R"([{"kind": "relax"},
        {"kind": "tilt", "name": "toward-y", "axis": [1, 0, 0]},
        {"kind": "relax", "stop": null, "max_steps": 500},
        {"kind": "tilt", "rate": 0.5, "max_angle": 30, "axis": [0, 2, 0],
         "avalanche": {"kinetic_energy_per_sphere": 1e-3}, "after_avalanche": 0}])");
    const JobSpec s = parse_job_spec(j);
    ASSERT_EQ(s.protocol.size(), 4u);
    EXPECT_EQ(s.protocol[0].name, "relax");
    EXPECT_TRUE(s.protocol[0].stop_from_run); // run.stop, whatever it becomes
    EXPECT_FALSE(s.protocol[2].stop_from_run);
    EXPECT_EQ(stage_kind(s.protocol[1]), "tilt");
    EXPECT_EQ(s.protocol[1].name, "toward-y");
    const TiltStage& t = std::get<TiltStage>(s.protocol[1].kind);
    EXPECT_EQ(t.rate, 0.1);
    EXPECT_EQ(t.max_angle, 60);
    EXPECT_EQ(t.avalanche_kinetic_energy, 1e-4);
    EXPECT_EQ(t.precursor_kinetic_energy, 1e-6);
    EXPECT_EQ(t.after_avalanche, 5);
    EXPECT_FALSE(s.protocol[2].stop);
    EXPECT_EQ(s.protocol[2].max_steps, 500);
    EXPECT_EQ(std::get<TiltStage>(s.protocol[3].kind).after_avalanche, 0);
    expect_round_trip(s);
}

TEST(JobSpecProtocol, ErrorsNameTheStageAndField) {
    auto message = [](const char* protocol, json gravity = {0, 0, -1}) {
        json j = minimal();
        j["model"] = {{"gravity", gravity}};
        j["protocol"] = json::parse(protocol);
        return std::string(error_of([&] { parse_job_spec(j); }).what());
    };
    EXPECT_EQ(message("[]").rfind("protocol: empty", 0), 0u);
    EXPECT_EQ(message(R"({"kind": "relax"})"), "protocol: expected an array of stages, got object");
    EXPECT_EQ(message(R"([{"name": "x"}])").rfind("protocol[0].kind: missing", 0), 0u);
    EXPECT_EQ(message(R"([{"kind": "relax"}, {"kind": "shake"}])").rfind("protocol[1].kind:", 0),
              0u);
    EXPECT_EQ(message(R"([{"kind": "tilt", "axis": [0, 0, 1]}])"),
              "protocol[0].axis: must be normal to model.gravity (the angle between them is 180 "
              "degrees)");
    EXPECT_EQ(message(R"([{"kind": "tilt", "axis": [0, 0, 0]}])"),
              "protocol[0].axis: must not be the zero vector");
    EXPECT_EQ(message(R"([{"kind": "tilt"}])", {0, 0, 0}),
              "protocol[0].kind: a tilt turns gravity, and model.gravity is zero");
    EXPECT_EQ(message(R"([{"kind": "tilt", "max_angle": 200}])"),
              "protocol[0].max_angle: must be at most 180 degrees, got 200");
    EXPECT_EQ(message(R"([{"kind": "tilt", "rate": 0}])").rfind("protocol[0].rate:", 0), 0u);
    EXPECT_EQ(message(R"([{"kind": "relax", "name": "a b"}])").rfind("protocol[0].name: must", 0),
              0u);
    EXPECT_EQ(message(R"([{"kind": "tilt", "stop": null}])"), "protocol[0].stop: unknown field");
    EXPECT_EQ(message(R"([{"kind": "relax", "stop": {"check_every": 0}}])")
                  .rfind("protocol[0].stop.check_every:", 0),
              0u);
    EXPECT_EQ(message(R"([{"kind": "tilt", "avalanche": {"kinetic_energy_per_sphere": 1e-7}}])")
                  .rfind("protocol[0].avalanche.precursor_kinetic_energy_per_sphere: must be "
                         "below",
                         0),
              0u);
}

TEST(JobSpecPacking, ColumnsGiveTheTextsLayout) {
    json j = {
        {"packing", {{"text", "10 0.5 0 0\n11 2 0 0\n"}, {"columns", {"id", "x", "y", "z"}}}}};
    const JobSpec s = parse_job_spec(j);
    EXPECT_EQ(s.packing.columns, (std::vector<std::string>{"id", "x", "y", "z"}));
    ASSERT_EQ(s.packing.arrays.positions.size(), 2u);
    EXPECT_EQ(s.packing.arrays.positions[1][0], 2);
    expect_round_trip(s);
    j = {{"packing", {{"path", "tomo.txt"}, {"columns", {"id", "x", "y", "z", "d"}}}}};
    expect_round_trip(parse_job_spec(j));
    const auto message = [](json packing) {
        return std::string(error_of([&] { parse_job_spec({{"packing", packing}}); }).what());
    };
    EXPECT_EQ(message({{"positions", {{0, 0, 0}}}, {"columns", {"x", "y", "z"}}}),
              "packing.columns: only allowed with path, text or input (a text's layout)");
    EXPECT_EQ(message({{"path", "a.txt"}, {"columns", {"x", "y", "q"}}}),
              "packing.columns: column 3 'q': the names are x, y, z, d, and _ or id to skip one");
    EXPECT_EQ(message({{"path", "a.txt"}, {"columns", "x y z"}}),
              "packing.columns: expected an array of column names, got string");
    // Without columns, an id column is refused at submission, with the layout to give.
    EXPECT_EQ(message({{"text", "1 0.5 0.5 0.7\n2 1.6 0.5 0.5\n3 2.7 0.5 0.6\n"}})
                  .rfind("packing.text: line 1: the first column counts 1 by 1", 0),
              0u);
}

TEST(JobSpecProtocol, CompressAndTapWithTheirDefaults) {
    json j = minimal();
    j["protocol"] = json::parse(R"([{"kind": "relax"},
        {"kind": "compress", "target_stress": 50, "unload": true},
        {"kind": "compress", "name": "to-1pc", "target_strain": 0.01, "strain_rate": 1e-3,
         "stop": {"kinetic_energy_per_sphere": 1e-7}},
        {"kind": "tap", "taps": 5, "gamma": 2.5}])");
    const JobSpec s = parse_job_spec(j);
    ASSERT_EQ(s.protocol.size(), 4u);
    EXPECT_EQ(stage_kind(s.protocol[1]), "compress");
    EXPECT_EQ(s.protocol[1].name, "compress");
    EXPECT_TRUE(s.protocol[1].stop_from_run);
    const CompressStage& c = std::get<CompressStage>(s.protocol[1].kind);
    EXPECT_EQ(c.mode, CompressStage::Mode::piston);
    EXPECT_EQ(c.strain_rate, 1e-4);
    EXPECT_EQ(c.target_stress, 50);
    EXPECT_FALSE(c.target_strain);
    EXPECT_TRUE(c.unload);
    const CompressStage& c2 = std::get<CompressStage>(s.protocol[2].kind);
    EXPECT_EQ(c2.target_strain, 0.01);
    EXPECT_FALSE(c2.unload);
    ASSERT_TRUE(s.protocol[2].stop);
    EXPECT_EQ(s.protocol[2].stop->kinetic_energy_per_sphere, 1e-7);
    EXPECT_EQ(stage_kind(s.protocol[3]), "tap");
    const TapStage& t = std::get<TapStage>(s.protocol[3].kind);
    EXPECT_EQ(t.taps, 5);
    EXPECT_EQ(t.gamma, 2.5);
    EXPECT_EQ(t.frequency, 0.4);
    expect_round_trip(s);

    // Isotropic needs a fully periodic box.
    json iso = minimal();
    iso["container"] = {{"type", "box"}, {"periodic", {true, true, true}}};
    iso["model"] = {{"gravity", {0, 0, 0}}};
    iso["protocol"] =
        json::parse(R"([{"kind": "compress", "mode": "isotropic", "target_strain": 0.005}])");
    const JobSpec si = parse_job_spec(iso);
    EXPECT_EQ(std::get<CompressStage>(si.protocol[0].kind).mode, CompressStage::Mode::isotropic);
    expect_round_trip(si);
}

TEST(JobSpecProtocol, CompressAndTapErrorsNameTheField) {
    auto message = [](const char* protocol, json model = json::object(),
                      json container = json::object()) {
        json j = minimal();
        if (!model.empty()) {
            j["model"] = model;
        }
        if (!container.empty()) {
            j["container"] = container;
        }
        j["protocol"] = json::parse(protocol);
        return std::string(error_of([&] { parse_job_spec(j); }).what());
    };
    EXPECT_EQ(message(R"([{"kind": "compress"}])"),
              "protocol[0]: give exactly one of target_strain and target_stress");
    EXPECT_EQ(message(R"([{"kind": "compress", "target_strain": 0.1, "target_stress": 5}])"),
              "protocol[0]: give exactly one of target_strain and target_stress");
    EXPECT_EQ(message(R"([{"kind": "compress", "target_strain": 1.5}])"),
              "protocol[0].target_strain: must be below 1 (1 - L/L0), got 1.5");
    EXPECT_EQ(message(R"([{"kind": "compress", "target_stress": -2}])"),
              "protocol[0].target_stress: must be > 0, got -2");
    EXPECT_EQ(message(R"([{"kind": "compress", "target_stress": 2, "mode": "shear"}])"),
              "protocol[0].mode: must be \"piston\" or \"isotropic\", got \"shear\"");
    EXPECT_EQ(message(R"([{"kind": "compress", "target_stress": 2, "strain_rate": 3}])")
                  .rfind("protocol[0].strain_rate: must be at most 1", 0),
              0u);
    EXPECT_EQ(message(R"([{"kind": "compress", "target_stress": 2, "mode": "isotropic"}])")
                  .rfind("protocol[0].mode: isotropic compression needs a box periodic", 0),
              0u);
    EXPECT_EQ(message(R"([{"kind": "compress", "target_stress": 2}])", {{"gravity", {1, 0, -1}}}),
              "protocol[0].mode: a piston moves against gravity, which must point along x, y or z "
              "(model.gravity is [1, 0, -1])");
    EXPECT_EQ(message(R"([{"kind": "compress", "target_stress": 2, "mode": "isotropic"}])",
                      {{"gravity", {0, 0, -1}}},
                      {{"type", "box"}, {"periodic", {true, true, true}}}),
              "protocol[0].mode: isotropic compression of a periodic cell needs model.gravity "
              "[0, 0, 0] (under gravity the cell free-falls and never rests), got [0, 0, -1]");
    EXPECT_EQ(message(R"([{"kind": "compress", "target_stress": 2}])", json::object(),
                      {{"type", "cylinder"}, {"top", 30}}),
              "protocol[0].mode: a piston needs an open top, and the cylinder has a lid "
              "(container.top)");
    EXPECT_EQ(message(R"([{"kind": "compress", "target_stress": 2}])", json::object(),
                      {{"type", "box"}, {"periodic", {false, false, true}}}),
              "protocol[0].mode: a piston needs a bottom, and the box is periodic along gravity");
    EXPECT_EQ(message(R"([{"kind": "compress", "target_stress": 2, "taps": 3}])"),
              "protocol[0].taps: unknown field");
    EXPECT_EQ(message(R"([{"kind": "tap", "taps": 0}])"), "protocol[0].taps: must be >= 1, got 0");
    EXPECT_EQ(message(R"([{"kind": "tap", "gamma": 0}])"), "protocol[0].gamma: must be > 0, got 0");
    EXPECT_EQ(message(R"([{"kind": "tap"}])", {{"gravity", {0, 0, 0}}}),
              "protocol[0].kind: a tap moves the vessel against gravity, and model.gravity is "
              "zero");
    EXPECT_EQ(message(R"([{"kind": "tap", "stop": null}])"),
              "protocol[0].stop: a tap stage relaxes after each tap and needs a stop criterion "
              "(this one has none)");
}

TEST(JobSpecLimits, AHugeMaxStepsNamesTheLimit) {
    json j = minimal();
    j["run"] = {{"max_steps", 1e30}};
    EXPECT_EQ(std::string(error_of([&] { parse_job_spec(j); }).what()),
              "run.max_steps: 1e+30 exceeds the limit of 1000000000 (limit max_steps)");
    j["run"] = {{"max_steps", 18446744073709551615ull}};
    EXPECT_EQ(std::string(error_of([&] { parse_job_spec(j); }).what())
                  .rfind("run.max_steps: 18446744073709551615 exceeds the limit of 1000000000", 0),
              0u);
}

TEST(JobSpecText, NumbersBeyondADoubleAreNamedErrors) {
    // nlohmann throws out_of_range (not parse_error) for these; it must become a SpecError.
    auto message = [](std::string_view text) {
        return std::string(error_of([text] { parse_json_strict(text); }).what());
    };
    EXPECT_EQ(message(R"({"packing": {"positions": [[0, 0, 1e309]]}})"),
              "packing.positions[0][2]: number out of the range of a double (about 1.8e308)");
    EXPECT_EQ(message(R"({"jsonrpc": "2.0", "id": 1e309, "method": "ping"})"),
              "id: number out of the range of a double (about 1.8e308)");
    EXPECT_EQ(message(R"([1, [2, 3], -1e400])"),
              "[2]: number out of the range of a double (about 1.8e308)");
    EXPECT_EQ(message("1e309"), "spec: number out of the range of a double (about 1.8e308)");
    EXPECT_EQ(std::string(error_of([] {
                              parse_job_spec_text(R"({"packing": {"path": "a"},
                                                      "model": {"kn": 1e999}})");
                          }).what()),
              "model.kn: number out of the range of a double (about 1.8e308)");
}

TEST(JobSpecText, NotAnObject) {
    EXPECT_EQ(std::string(error_of([] { parse_job_spec_text("[1, 2]"); }).what()),
              "spec: expected an object, got array");
}

// ---------------------------------------------------------------------------------------------
// The documentation: proto/job_spec.schema.json and docs/job-spec.md describe exactly the
// fields that to_json writes, with the defaults the code uses.

// Every leaf field of a spec as (dotted path, value); packing is left out.
void leaves(const json& j, const std::string& path,
            std::vector<std::pair<std::string, json>>& out) {
    for (const auto& [key, value] : j.items()) {
        const std::string p = path.empty() ? key : path + "." + key;
        if (p == "packing") {
            continue;
        }
        if (value.is_object()) {
            leaves(value, p, out);
        } else {
            out.emplace_back(p, value);
        }
    }
}

const json& resolve(const json& schema, const json& node) {
    if (node.contains("$ref")) {
        const std::string ref = node["$ref"];
        EXPECT_TRUE(starts_with(ref, "#/")) << ref;
        return schema.at(json::json_pointer(ref.substr(1)));
    }
    return node;
}

// The schema of the value at `path` in a spec whose container type is `type`.
const json* schema_for(const json& schema, const std::string& path, const std::string& type) {
    const json* node = &schema;
    std::istringstream parts(path);
    std::string key;
    while (std::getline(parts, key, '.')) {
        node = &resolve(schema, *node);
        if (node->contains("oneOf")) { // the container: pick the branch of this type
            const json* branch = nullptr;
            for (const json& b : (*node)["oneOf"]) {
                const json& r = resolve(schema, b);
                if (r["properties"]["type"].value("const", "") == type) {
                    branch = &r;
                }
            }
            if (branch == nullptr) {
                return nullptr;
            }
            node = branch;
        }
        if (!node->contains("properties") || !(*node)["properties"].contains(key)) {
            return nullptr;
        }
        node = &resolve(schema, (*node)["properties"][key]);
    }
    return node;
}

JobSpec default_spec(ContainerSpec::Type type) {
    JobSpec s = parse_job_spec(minimal());
    s.container.type = type;
    return s;
}

TEST(JobSpecDocs, SchemaHasEveryFieldWithItsDefault) {
    const json schema = json::parse(read_source_file("proto/job_spec.schema.json"));
    EXPECT_EQ(schema.value("$schema", ""), "https://json-schema.org/draft/2020-12/schema");
    for (const auto type : {ContainerSpec::Type::cylinder, ContainerSpec::Type::box}) {
        const std::string type_name(to_string(type));
        std::vector<std::pair<std::string, json>> fields;
        leaves(to_json(default_spec(type)), "", fields);
        for (const auto& [path, value] : fields) {
            const json* node = schema_for(schema, path, type_name);
            ASSERT_NE(node, nullptr) << path << " (" << type_name << ") is not in the schema";
            EXPECT_TRUE(node->contains("description")) << path << " has no description";
            if (path == "container.type" && type == ContainerSpec::Type::box) {
                continue; // the box branch has "const": "box"; the default type is cylinder
            }
            ASSERT_TRUE(node->contains("default")) << path << " has no default";
            EXPECT_EQ((*node)["default"], value) << path;
        }
        // run.stop has the stop object as its default too.
        const json* stop = schema_for(schema, "run.stop", type_name);
        ASSERT_NE(stop, nullptr);
        EXPECT_EQ(stop->value("default", json()), to_json(default_spec(type))["run"]["stop"]);
    }
}

// The schema lists no field that the reader does not know.
void schema_fields(const json& schema, const json& node_in, const std::string& path,
                   std::set<std::string>& out) {
    const json& node = resolve(schema, node_in);
    if (node.contains("oneOf") && path != "packing") {
        for (const json& b : node["oneOf"]) {
            schema_fields(schema, b, path, out);
        }
    }
    if (node.contains("properties")) {
        for (const auto& [key, value] : node["properties"].items()) {
            const std::string p = path.empty() ? key : path + "." + key;
            // packing, material and protocol are one field each here (their own tests check
            // their members); run.stop's members are listed.
            if (p == "packing" || p == "run.stop" || p == "material" || p == "protocol") {
                out.insert(p);
                if (p == "run.stop") {
                    schema_fields(schema, value, p, out);
                }
                continue;
            }
            schema_fields(schema, value, p, out);
        }
    } else if (!path.empty() && !node.contains("oneOf")) {
        out.insert(path);
    }
}

TEST(JobSpecDocs, SchemaHasNoExtraField) {
    const json schema = json::parse(read_source_file("proto/job_spec.schema.json"));
    std::set<std::string> documented;
    schema_fields(schema, schema, "", documented);
    std::set<std::string> written = {"packing", "run.stop"};
    for (const auto type : {ContainerSpec::Type::cylinder, ContainerSpec::Type::box}) {
        std::vector<std::pair<std::string, json>> fields;
        leaves(to_json(default_spec(type)), "", fields);
        for (const auto& f : fields) {
            written.insert(f.first);
        }
    }
    for (const auto& p : documented) {
        EXPECT_TRUE(written.count(p)) << p << " is in the schema but not in the spec";
    }
    // The packing kinds.
    const json& packing = resolve(schema, schema["properties"]["packing"]);
    std::set<std::string> kinds;
    for (const json& b : packing["oneOf"]) {
        for (const auto& [key, value] : resolve(schema, b)["properties"].items()) {
            kinds.insert(key);
        }
    }
    EXPECT_EQ(kinds, (std::set<std::string>{"path", "text", "input", "positions", "diameters",
                                            "columns"}));
}

TEST(JobSpecDocs, UserPageNamesEveryField) {
    const std::string page = read_source_file("docs/job-spec.md");
    std::set<std::string> paths = {"packing.path", "packing.text", "packing.input",
                                   "packing.positions", "packing.diameters"};
    for (const auto type : {ContainerSpec::Type::cylinder, ContainerSpec::Type::box}) {
        std::vector<std::pair<std::string, json>> fields;
        leaves(to_json(default_spec(type)), "", fields);
        for (const auto& f : fields) {
            paths.insert(f.first);
        }
    }
    for (const auto& p : paths) {
        EXPECT_NE(page.find("`" + p + "`"), std::string::npos)
            << p << " is not in docs/job-spec.md";
    }
}

} // namespace
} // namespace dem::proto
