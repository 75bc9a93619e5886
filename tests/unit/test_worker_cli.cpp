// dem-worker as a program: exit codes, what it writes (and does not write) for each way a run
// can end, and the errors it gives for bad input.
#include "proto/codec.hpp"
#include "proto/worker_protocol.hpp"
#include "server/h5/h5_file.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <chrono>
#include <csignal>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <optional>
#include <sstream>
#include <thread>

#include <sys/wait.h>
#include <unistd.h>

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

class WorkerCli : public ::testing::Test {
protected:
    void SetUp() override {
        dir_ = fs::temp_directory_path() /
               ("dem-cli-" + std::to_string(getpid()) + "-" +
                ::testing::UnitTest::GetInstance()->current_test_info()->name());
        fs::remove_all(dir_);
        fs::create_directories(dir_);
    }
    void TearDown() override { fs::remove_all(dir_); }

    // A small column of spheres on a 3 x 3 grid in a cylinder of radius 2.5, 4 layers.
    static std::string column_text() {
        std::ostringstream s;
        s << "# x y z d\n";
        for (int k = 0; k < 4; ++k)
            for (int i = -1; i <= 1; ++i)
                for (int j = -1; j <= 1; ++j)
                    s << i * 1.01 << ' ' << j * 1.01 << ' ' << 0.5 + 1.01 * k << " 1.0\n";
        return s.str();
    }

    static json base_spec() {
        return json{{"name", "cli"},
                    {"packing", {{"text", column_text()}}},
                    {"container", {{"type", "cylinder"}, {"radius", 2.5}, {"center", {0, 0}}}},
                    {"fixed", {{"boundary_distance", 0.0}}},
                    {"run", {{"dt", 1e-3}, {"max_steps", 3000}, {"threads", 1}}}};
    }

    struct Result {
        int code = -1;
        std::vector<json> events;
        std::string err;
    };

    Result run(const json& spec, const std::vector<std::string>& extra = {}) {
        const fs::path spec_path = dir_ / "spec.json";
        std::ofstream(spec_path) << spec.dump();
        std::string cmd = std::string(DEM_WORKER) + " --spec " + spec_path.string() + " --out " +
                          (dir_ / "out").string();
        for (const auto& e : extra)
            cmd += " " + e;
        cmd += " > " + (dir_ / "stdout").string() + " 2> " + (dir_ / "stderr").string();
        const int status = std::system(cmd.c_str());
        return collect(WIFEXITED(status) ? WEXITSTATUS(status) : -1);
    }

    Result collect(int code) {
        Result r;
        r.code = code;
        std::ifstream out(dir_ / "stdout");
        for (std::string line; std::getline(out, line);)
            r.events.push_back(json::parse(line));
        std::ifstream err(dir_ / "stderr");
        std::ostringstream e;
        e << err.rdbuf();
        r.err = e.str();
        return r;
    }

    json summary() const {
        std::ifstream f(dir_ / "out" / "summary.json");
        return json::parse(f);
    }
    bool exists(const std::string& name) const { return fs::exists(dir_ / "out" / name); }

    // Until the worker started in the background has written an event of this kind to
    // dir_/stdout (30 s at most): signalled after it, it has its handlers set.
    void wait_for_event(const std::string& kind) const {
        for (int k = 0; k < 3000; ++k) {
            std::ifstream out(dir_ / "stdout");
            const std::string text((std::istreambuf_iterator<char>(out)),
                                   std::istreambuf_iterator<char>());
            if (text.find("\"event\":\"" + kind + "\"") != std::string::npos)
                return;
            std::this_thread::sleep_for(std::chrono::milliseconds(10));
        }
    }

    fs::path dir_;
};

} // namespace

TEST_F(WorkerCli, ConvergesAndWritesEverything) {
    json spec = base_spec();
    spec["run"]["max_steps"] = 200000;
    const Result r = run(spec);
    ASSERT_EQ(r.code, 0) << r.err;
    EXPECT_TRUE(exists("result.h5"));
    EXPECT_TRUE(exists("log.txt"));
    EXPECT_EQ(summary()["stop_reason"], "converged");
    EXPECT_LT(summary()["kinetic_energy_per_sphere"].get<double>(), 1e-8);
    EXPECT_EQ(r.events.front()["event"], "start");
    EXPECT_EQ(r.events.back()["event"], "end");
    bool progress = false;
    for (const auto& e : r.events)
        progress = progress || (e["event"] == "progress" && e.contains("eta_seconds"));
    EXPECT_TRUE(progress);
}

TEST_F(WorkerCli, ExactStepCountWithoutStopRule) {
    json spec = base_spec();
    spec["run"]["stop"] = nullptr;
    spec["run"]["max_steps"] = 1234;
    const Result r = run(spec);
    ASSERT_EQ(r.code, 0) << r.err;
    EXPECT_EQ(summary()["steps"], 1234);
    EXPECT_EQ(summary()["stop_reason"], "max_steps");
}

TEST_F(WorkerCli, StepCapBeforeTheStopRuleIsExit3WithResults) {
    json spec = base_spec();
    spec["run"]["max_steps"] = 500;
    const Result r = run(spec);
    EXPECT_EQ(r.code, 3);
    EXPECT_TRUE(exists("result.h5"));
    EXPECT_EQ(summary()["stop_reason"], "max_steps");
    EXPECT_EQ(summary()["steps"], 500);
}

TEST_F(WorkerCli, WallClockCapIsExit3) {
    json spec = base_spec();
    spec["run"]["max_steps"] = 100000000;
    spec["run"]["max_wall_seconds"] = 0.3;
    spec["run"]["stop"] = {{"kinetic_energy_per_sphere", 1e-30}};
    const Result r = run(spec);
    EXPECT_EQ(r.code, 3);
    EXPECT_EQ(summary()["stop_reason"], "max_wall_seconds");
    EXPECT_TRUE(exists("result.h5"));
}

TEST_F(WorkerCli, SigtermCancelsAndKeepsResults) {
    json spec = base_spec();
    spec["run"]["max_steps"] = 100000000;
    spec["run"]["stop"] = nullptr;
    std::ofstream(dir_ / "spec.json") << spec.dump();
    const pid_t pid = fork();
    if (pid == 0) {
        std::freopen((dir_ / "stdout").c_str(), "w", stdout);
        execl(DEM_WORKER, DEM_WORKER, "--spec", (dir_ / "spec.json").c_str(), "--out",
              (dir_ / "out").c_str(), static_cast<char*>(nullptr));
        _exit(127);
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(400));
    kill(pid, SIGTERM);
    int status = 0;
    waitpid(pid, &status, 0);
    ASSERT_TRUE(WIFEXITED(status));
    EXPECT_EQ(WEXITSTATUS(status), 4);
    EXPECT_EQ(summary()["stop_reason"], "cancelled");
    EXPECT_TRUE(exists("result.h5"));
}

// A time step that cannot resolve the contact is refused before the run, naming the field: it
// once made runs that spun at step 0 (dt 1e300) or "converged" at time 0 (dt 0 from gravity
// 1e300, dt 1e-320, k_n 1e300). The blow-up path itself: Relax2k.BlowUpWritesNoResults.
TEST_F(WorkerCli, TimeStepsThatCannotResolveTheContactAreBadInput) {
    struct Case {
        json run, model;
        std::string field, expect;
    };
    const std::vector<Case> cases = {
        {{{"dt", 1e300}}, json::object(), "run.dt", "cannot resolve the contact"},
        {{{"dt", 0.2}}, json::object(), "run.dt", "cannot resolve the contact"},
        {{{"dt", 1e-320}}, json::object(), "run.dt", "is not a usable time step"},
        {{{"dt", 1e-12}}, json::object(), "run.dt", "below the floor"},
        {json::object(), {{"gravity", {0, 0, -1e300}}}, "model.kn", "too soft"},
        {json::object(), {{"kn", 1e300}}, "model.kn", "below the floor"},
        {{{"dt", 1e-3}}, {{"kn", 1e300}}, "run.dt", "cannot resolve the contact"},
    };
    for (const Case& c : cases) {
        json spec = base_spec();
        spec["run"].erase("dt"); // the default time step, unless the case gives one
        spec["run"].update(c.run);
        spec["model"] = c.model;
        fs::remove_all(dir_ / "out");
        const Result r = run(spec);
        const std::string what = c.run.dump() + " " + c.model.dump();
        EXPECT_EQ(r.code, 2) << what << ": " << r.err;
        ASSERT_FALSE(r.events.empty()) << what;
        EXPECT_EQ(r.events.back()["field"], c.field) << what;
        EXPECT_NE(r.events.back()["message"].get<std::string>().find(c.expect), std::string::npos)
            << what << ": " << r.events.back()["message"];
        EXPECT_FALSE(exists("result.h5")) << what;
    }
}

TEST_F(WorkerCli, BadInputWritesNothing) {
    struct Case {
        std::string what;
        json spec;
        std::string expect; // in the error message
    };
    std::vector<Case> cases;
    json s = base_spec();
    s["model"] = {{"kN", 1e5}};
    cases.push_back({"unknown field", s, "model.kN"});
    s = base_spec();
    s["packing"] = {{"text", "0 0 0.5 1\n1 1 abc 1\n"}};
    cases.push_back({"bad number", s, "line 2"});
    s = base_spec();
    s["packing"] = {{"text", "0 0 0.5 1\n0 0 0.5 1\n"}};
    cases.push_back({"coincident centres", s, "apart"});
    s = base_spec();
    s["packing"] = {{"path", "no-such-file.txt"}};
    cases.push_back({"missing file", s, "no-such-file.txt"});
    s = base_spec();
    s["fixed"] = {{"indices", {1000}}};
    cases.push_back({"fixed index out of range", s, "fixed.indices"});
    for (const auto& c : cases) {
        fs::remove_all(dir_ / "out");
        const Result r = run(c.spec);
        EXPECT_EQ(r.code, 2) << c.what;
        EXPECT_FALSE(fs::exists(dir_ / "out")) << c.what << ": nothing may be written";
        ASSERT_FALSE(r.events.empty()) << c.what;
        EXPECT_EQ(r.events.back()["event"], "error") << c.what;
        EXPECT_NE(r.events.back()["message"].get<std::string>().find(c.expect), std::string::npos)
            << c.what << ": " << r.events.back()["message"];
    }
}

TEST_F(WorkerCli, SphereLimitIsItsOwnError) {
    const Result r = run(base_spec(), {"--max-spheres", "10"});
    EXPECT_EQ(r.code, 2);
    ASSERT_FALSE(r.events.empty());
    EXPECT_NE(r.events.back()["message"].get<std::string>().find("max_spheres"), std::string::npos)
        << r.events.back()["message"];
    EXPECT_FALSE(fs::exists(dir_ / "out"));
}

TEST_F(WorkerCli, UnknownOptionIsExit2) {
    const Result r = run(base_spec(), {"--frobnicate"});
    EXPECT_EQ(r.code, 2);
    EXPECT_NE(r.err.find("--frobnicate"), std::string::npos);
}

// The worker's stdout, read as the daemon reads it (proto/worker_protocol.hpp): every line is an
// event, in the order start, progress..., end, and the values are the run's.
TEST_F(WorkerCli, EventsParseOnTheDaemonSide) {
    namespace wp = dem::proto::worker;
    json spec = base_spec();
    spec["run"]["max_steps"] = 2000;
    spec["run"]["stop"] = nullptr;
    spec["run"]["sample_every"] = 10;
    const Result r = run(spec);
    ASSERT_EQ(r.code, wp::code(wp::Exit::ok)) << r.err;
    std::vector<wp::Event> events;
    std::ifstream out(dir_ / "stdout");
    for (std::string line; std::getline(out, line);) {
        const auto e = wp::parse_event(line);
        ASSERT_TRUE(e.has_value()) << "the daemon would drop this line: " << line;
        events.push_back(*e);
    }
    ASSERT_GE(events.size(), 3u);
    const auto* start = std::get_if<wp::StartEvent>(&events.front());
    ASSERT_NE(start, nullptr);
    EXPECT_EQ(start->spheres, 36);
    EXPECT_EQ(start->threads, 1);
    EXPECT_EQ(start->max_steps, 2000);
    EXPECT_DOUBLE_EQ(start->dt, 1e-3);
    const auto* end = std::get_if<wp::EndEvent>(&events.back());
    ASSERT_NE(end, nullptr);
    EXPECT_EQ(end->summary, summary());
    std::int64_t last_step = -1;
    for (std::size_t k = 1; k + 1 < events.size(); ++k) {
        const auto* p = std::get_if<wp::ProgressEvent>(&events[k]);
        if (p == nullptr)
            continue;
        EXPECT_GT(p->step, last_step);
        last_step = p->step;
        EXPECT_GT(p->mean_height, 0);
        EXPECT_GE(p->fraction, 0);
        EXPECT_LE(p->fraction, 1);
    }
    EXPECT_EQ(last_step, 2000) << "the last sample is always reported";

    // A bad input: one error event naming the field, and exit 2.
    spec["model"] = {{"kn", -1}};
    const Result bad = run(spec);
    EXPECT_EQ(bad.code, wp::code(wp::Exit::bad_input));
    std::ifstream bad_out(dir_ / "stdout");
    std::string line;
    ASSERT_TRUE(std::getline(bad_out, line));
    const auto e = wp::parse_event(line);
    ASSERT_TRUE(e && std::holds_alternative<wp::ErrorEvent>(*e)) << line;
    EXPECT_EQ(std::get<wp::ErrorEvent>(*e).code, "bad_input");
    EXPECT_EQ(std::get<wp::ErrorEvent>(*e).details.at("field"), "model.kn");
}

// A job with a protocol names the stage in its progress, and summary.json lists the stages.
TEST_F(WorkerCli, ProtocolStagesInProgressAndSummary) {
    namespace wp = dem::proto::worker;
    json spec = base_spec();
    spec["run"]["max_steps"] = 200000;
    spec["run"]["sample_every"] = 50;
    spec["protocol"] = json::parse(R"([
        {"kind": "relax", "name": "settle"},
        {"kind": "tilt", "rate": 20, "max_angle": 10, "after_avalanche": 0}])");
    const Result r = run(spec);
    ASSERT_EQ(r.code, 0) << r.err;
    std::ifstream out(dir_ / "stdout");
    bool relax_seen = false;
    for (std::string line; std::getline(out, line);) {
        const auto e = wp::parse_event(line);
        ASSERT_TRUE(e) << line;
        if (const auto* p = std::get_if<wp::ProgressEvent>(&*e)) {
            ASSERT_TRUE(p->stage) << line;
            relax_seen = relax_seen || (p->stage->index == 0 && p->stage->kind == "relax" &&
                                        p->stage->name == "settle");
            if (p->stage->kind == "tilt") {
                EXPECT_EQ(p->stage->quantity, "angle");
            }
        }
    }
    EXPECT_TRUE(relax_seen);
    const json s = summary();
    ASSERT_EQ(s.at("stages").size(), 2u);
    EXPECT_EQ(s["stages"][0]["stop_reason"], "converged");
    EXPECT_EQ(s["stages"][1]["start_step"], s["stages"][0]["end_step"]);
    EXPECT_EQ(s["stages"][1]["kind"], "tilt");
    // Spheres on a flat floor, none fixed: nothing resists rolling, so the column gives way
    // early in the tilt, and the stage records it.
    EXPECT_EQ(s["stages"][1]["stop_reason"], "avalanche");
    ASSERT_TRUE(s["stages"][1]["avalanche_angle"].is_number());
    EXPECT_GT(s["stages"][1]["avalanche_angle"].get<double>(), 0);
    EXPECT_LT(s["stages"][1]["avalanche_angle"].get<double>(), 10);
    EXPECT_EQ(s["stop_reason"], "avalanche");
}

// summary.json names the commit dem-worker was built from (git describe, taken at the build).
TEST_F(WorkerCli, EngineVersionIsTheBuiltCommit) {
    const std::string cmd = "git -C " + std::string(DEM_SOURCE_DIR) +
                            " describe --always --tags 2>/dev/null > " +
                            (dir_ / "describe").string();
    if (std::system(cmd.c_str()) != 0)
        GTEST_SKIP() << "the source tree is not a git checkout: no commit to compare with";
    std::ifstream f(dir_ / "describe");
    std::string describe;
    std::getline(f, describe);
    json spec = base_spec();
    spec["run"]["max_steps"] = 10;
    spec["run"]["stop"] = nullptr;
    ASSERT_EQ(run(spec).code, 0);
    const std::string version = summary().at("engine_version");
    EXPECT_EQ(version.rfind(describe, 0), 0u) << version << " vs " << describe;
}

// A disk that fills while result.h5 is written: an I/O error with its message (exit 1), not a
// crash, and no partial result file left. Needs a small tmpfs (root); says why it skips.
TEST_F(WorkerCli, FullDiskIsAnIoErrorNotACrash) {
    const fs::path small = dir_ / "small";
    fs::create_directories(small);
    if (std::system(
            ("mount -t tmpfs -o size=800k tmpfs " + small.string() + " 2>/dev/null").c_str()) != 0)
        GTEST_SKIP() << "cannot mount a tmpfs here (not root?): the full-disk test needs one";
    // The 2k example for 2,000 steps, no checkpoint on the way: the disk fills in result.h5.
    std::ifstream in(std::string(DEM_SOURCE_DIR) + "/examples/cylinder-2k/spec.json");
    json s = json::parse(in);
    s["packing"]["path"] = std::string(DEM_SOURCE_DIR) + "/examples/cylinder-2k/cylinder-2k.txt";
    s["run"]["max_steps"] = 2000;
    s["run"]["stop"] = nullptr;
    s["run"]["checkpoint_every_seconds"] = 1e6;
    const std::string spec = (dir_ / "full-disk.json").string();
    std::ofstream(spec) << s.dump();
    const std::string cmd = std::string(DEM_WORKER) + " --spec " + spec + " --out " +
                            (small / "out").string() + " > " + (dir_ / "stdout").string() + " 2> " +
                            (dir_ / "stderr").string();
    const int status = std::system(cmd.c_str());
    const Result r = collect(WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status));
    EXPECT_FALSE(fs::exists(small / "out" / "result.h5"));
    EXPECT_FALSE(fs::exists(small / "out" / "result.h5.tmp"));
    std::system(("umount -l " + small.string()).c_str());
    EXPECT_EQ(r.code, 1) << r.err;
    ASSERT_FALSE(r.events.empty());
    EXPECT_EQ(r.events.back()["event"], "error");
    EXPECT_EQ(r.events.back()["code"], "internal");
    EXPECT_NE(r.events.back()["message"].get<std::string>().find("No space left on device"),
              std::string::npos)
        << r.events.back()["message"];
}

// The progress fraction of a relaxation follows the kinetic energy toward its threshold (log
// scale), never goes back, and is near 1 when the run converges (it was steps over max_steps:
// "29 %" and then done).
TEST_F(WorkerCli, ProgressFractionFollowsTheKineticEnergy) {
    json spec = base_spec();
    spec["run"]["max_steps"] = 2'000'000;
    const Result r = run(spec);
    ASSERT_EQ(r.code, 0) << r.err;
    double last = 0;
    int progress = 0;
    for (const auto& e : r.events) {
        if (e["event"] != "progress")
            continue;
        ++progress;
        const double f = e["fraction"];
        EXPECT_GE(f, last) << e.dump();
        last = f;
    }
    ASSERT_GT(progress, 0);
    EXPECT_GE(last, 0.9) << "converged after " << summary()["steps"] << " of 2,000,000 steps";
}

namespace {

// Milliseconds since the epoch of an RFC 3339 UTC time with 0 to 9 fraction digits
// ("2026-12-21T10:00:00.123Z"), read with strptime and timegm; nullopt for anything else.
std::optional<std::int64_t> rfc3339_utc_ms(const std::string& t) {
    std::tm tm{};
    const char* rest = strptime(t.c_str(), "%Y-%m-%dT%H:%M:%S", &tm);
    if (rest == nullptr || t.size() < 20)
        return std::nullopt;
    std::int64_t ms = 0;
    if (*rest == '.') {
        ++rest;
        int digits = 0;
        for (; *rest >= '0' && *rest <= '9'; ++rest, ++digits)
            if (digits < 3)
                ms = ms * 10 + (*rest - '0');
        if (digits == 0)
            return std::nullopt;
        for (; digits < 3; ++digits)
            ms *= 10;
    }
    if (std::string(rest) != "Z")
        return std::nullopt;
    return static_cast<std::int64_t>(timegm(&tm)) * 1000 + ms;
}

std::int64_t now_ms() {
    using namespace std::chrono;
    return duration_cast<milliseconds>(system_clock::now().time_since_epoch()).count();
}

std::string this_host() {
    char buf[256] = {};
    gethostname(buf, sizeof buf - 1);
    return buf;
}

bool is_sha256_hex(const std::string& s) {
    return s.size() == 64 && s.find_first_not_of("0123456789abcdef") == std::string::npos;
}

std::string file_bytes(const fs::path& p) {
    std::ifstream f(p, std::ios::binary);
    std::ostringstream s;
    s << f.rdbuf();
    return s.str();
}

} // namespace

// The provenance the daemon passes (--job-id, --sweep-id, --created-at, --input-name), with the
// packing's hash, the host and the threads: top-level keys of summary.json and root attributes
// of result.h5, so that the result file alone says what made it.
TEST_F(WorkerCli, ProvenanceFromTheFlagsInSummaryAndResult) {
    std::ofstream(dir_ / "column.txt") << column_text();
    json spec = base_spec();
    spec["packing"] = {{"path", "column.txt"}}; // next to the spec
    spec["run"]["max_steps"] = 10;
    spec["run"]["stop"] = nullptr;
    const Result r =
        run(spec, {std::string(dem::proto::worker::flag::job_id), "3f2a9c01d4e5b6a7",
                   std::string(dem::proto::worker::flag::sweep_id), "sweep-42",
                   std::string(dem::proto::worker::flag::created_at), "2026-12-21T10:00:00.123Z",
                   std::string(dem::proto::worker::flag::input_name), "'tomo scan \xc3\x85.txt'"});
    ASSERT_EQ(r.code, 0) << r.err;
    const std::string sha = dem::proto::sha256_hex(file_bytes(dir_ / "column.txt"));
    const json s = summary();
    EXPECT_EQ(s.at("job_id"), "3f2a9c01d4e5b6a7");
    EXPECT_EQ(s.at("sweep_id"), "sweep-42");
    EXPECT_EQ(s.at("created_at"), "2026-12-21T10:00:00.123Z");
    EXPECT_EQ(s.at("input_name"), "tomo scan \xc3\x85.txt");
    EXPECT_EQ(s.at("input_sha256"), sha);
    EXPECT_TRUE(is_sha256_hex(s.at("input_sha256"))) << s.at("input_sha256");
    ASSERT_TRUE(s.at("host").is_string());
    EXPECT_FALSE(s.at("host").get<std::string>().empty());
    EXPECT_EQ(s.at("host"), this_host());
    EXPECT_EQ(s.at("threads"), 1);
    ASSERT_TRUE(s.at("engine_version").is_string());

    auto h5 = dem::server::H5File::open_read((dir_ / "out" / "result.h5").string());
    for (const char* key : {"job_id", "sweep_id", "created_at", "input_name", "input_sha256",
                            "host", "engine_version"})
        EXPECT_EQ(h5.read_string_attribute("/", key), s.at(key).get<std::string>()) << key;
    EXPECT_EQ(h5.read_int64_attribute("/", "threads"), 1);
    EXPECT_EQ(json::parse(h5.read_string_attribute("/", "summary")), s);
    EXPECT_EQ(json::parse(h5.read_string_attribute("/", "spec")).at("packing").at("path"),
              "column.txt");
}

// Standalone, without the flags: job_id and sweep_id null (HDF5: ""), created_at when the run
// started, input_name the packing file's name, or null for an inline packing, whose hash is
// that of its text, or of the packing object's compact JSON (as the spec attribute holds it).
TEST_F(WorkerCli, ProvenanceDefaultsWithoutTheFlags) {
    const fs::path sub = dir_ / "packings";
    fs::create_directories(sub);
    std::ofstream(sub / "column.txt") << column_text();
    json spec = base_spec();
    spec["packing"] = {{"path", (sub / "column.txt").string()}};
    spec["run"]["max_steps"] = 10;
    spec["run"]["stop"] = nullptr;
    const std::int64_t before = now_ms();
    const Result r = run(spec);
    const std::int64_t after = now_ms();
    ASSERT_EQ(r.code, 0) << r.err;
    json s = summary();
    EXPECT_TRUE(s.at("job_id").is_null());
    EXPECT_TRUE(s.at("sweep_id").is_null());
    EXPECT_EQ(s.at("input_name"), "column.txt");
    EXPECT_EQ(s.at("input_sha256"), dem::proto::sha256_hex(file_bytes(sub / "column.txt")));
    ASSERT_TRUE(s.at("created_at").is_string());
    const std::string created = s.at("created_at");
    EXPECT_EQ(created.size(), 24u) << created << ": milliseconds and Z";
    const auto t = rfc3339_utc_ms(created);
    ASSERT_TRUE(t.has_value()) << created;
    EXPECT_GE(*t, before) << created;
    EXPECT_LE(*t, after) << created;
    EXPECT_FALSE(s.at("host").get<std::string>().empty());
    {
        auto h5 = dem::server::H5File::open_read((dir_ / "out" / "result.h5").string());
        EXPECT_EQ(h5.read_string_attribute("/", "job_id"), "");
        EXPECT_EQ(h5.read_string_attribute("/", "sweep_id"), "");
        EXPECT_EQ(h5.read_string_attribute("/", "input_name"), "column.txt");
        EXPECT_EQ(h5.read_string_attribute("/", "created_at"), created);
        EXPECT_EQ(h5.read_int64_attribute("/", "threads"), 1);
    }

    // Inline text: the text's bytes.
    spec["packing"] = {{"text", column_text()}};
    fs::remove_all(dir_ / "out");
    ASSERT_EQ(run(spec).code, 0);
    s = summary();
    EXPECT_TRUE(s.at("input_name").is_null());
    EXPECT_EQ(s.at("input_sha256"), dem::proto::sha256_hex(column_text()));
    {
        auto h5 = dem::server::H5File::open_read((dir_ / "out" / "result.h5").string());
        EXPECT_EQ(h5.read_string_attribute("/", "input_name"), "");
    }

    // Inline positions: the compact JSON of the spec attribute's packing object.
    json positions = json::array();
    for (int k = 0; k < 4; ++k)
        for (int i = -1; i <= 1; ++i)
            for (int j = -1; j <= 1; ++j)
                positions.push_back({i * 1.01, j * 1.01, 0.5 + 1.01 * k});
    spec["packing"] = {{"positions", positions}};
    fs::remove_all(dir_ / "out");
    ASSERT_EQ(run(spec).code, 0);
    s = summary();
    EXPECT_TRUE(s.at("input_name").is_null());
    auto h5 = dem::server::H5File::open_read((dir_ / "out" / "result.h5").string());
    const json packing = json::parse(h5.read_string_attribute("/", "spec")).at("packing");
    EXPECT_EQ(s.at("input_sha256"), dem::proto::sha256_hex(packing.dump()));
    EXPECT_TRUE(is_sha256_hex(s.at("input_sha256")));
}

// A provenance flag without its value, or with a value it cannot take, is a usage error: exit
// 2, a message naming the flag, nothing written.
TEST_F(WorkerCli, BadProvenanceFlagsAreUsageErrors) {
    const std::vector<std::vector<std::string>> cases = {
        {"--created-at"},
        {"--created-at", "2026-12-21"},
        {"--created-at", "2026-13-01T00:00:00Z"},
        {"--created-at", "2026-02-30T00:00:00Z"},
        {"--created-at", "2026-12-21T10:00:00+01:00"},
        {"--created-at", "2026-12-21T10:00:00.Z"},
        {"--job-id"},
        {"--job-id", "''"},
        {"--job-id", "--quiet"},
        {"--sweep-id", "\"$(printf 'a\\tb')\""},       // a tab (run() goes through sh)
        {"--input-name", "\"$(printf '\\377.txt')\""}, // not UTF-8
        {"--input-name", std::string(256, 'n')},
    };
    for (const auto& c : cases) {
        fs::remove_all(dir_ / "out");
        const Result r = run(base_spec(), c);
        const std::string what = c.size() > 1 ? c[0] + " " + c[1] : c[0];
        EXPECT_EQ(r.code, 2) << what;
        EXPECT_NE(r.err.find(c[0]), std::string::npos) << what << ": " << r.err;
        EXPECT_FALSE(fs::exists(dir_ / "out")) << what;
    }
    // --help lists them.
    const int status =
        std::system((std::string(DEM_WORKER) + " --help > " + (dir_ / "help").string()).c_str());
    EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0);
    std::ifstream out(dir_ / "help");
    std::ostringstream text;
    text << out.rdbuf();
    for (const auto flag :
         {dem::proto::worker::flag::job_id, dem::proto::worker::flag::sweep_id,
          dem::proto::worker::flag::created_at, dem::proto::worker::flag::input_name})
        EXPECT_NE(text.str().find(flag), std::string::npos) << flag;
}

// A run suspended and resumed without the flags keeps its created_at (from the checkpoint); a
// resume whose packing file changed meanwhile is refused.
// --term-suspends (a batch system's requeue or time limit): SIGTERM checkpoints and exits 6,
// and the run resumes from it; SIGINT still cancels.
TEST_F(WorkerCli, TermSuspendsWhenAsked) {
    std::ofstream(dir_ / "column.txt") << column_text();
    json spec = base_spec();
    spec["packing"] = {{"path", "column.txt"}};
    spec["run"]["max_steps"] = 100000000;
    spec["run"]["stop"] = nullptr;
    std::ofstream(dir_ / "spec.json") << spec.dump();
    auto start_and_signal = [&](int sig) {
        std::filesystem::remove(dir_ / "stdout");
        const pid_t pid = fork();
        if (pid == 0) {
            std::freopen((dir_ / "stdout").c_str(), "w", stdout);
            execl(DEM_WORKER, DEM_WORKER, "--spec", (dir_ / "spec.json").c_str(), "--out",
                  (dir_ / "out").c_str(), "--term-suspends", "--resume",
                  static_cast<char*>(nullptr));
            _exit(127);
        }
        wait_for_event("progress");
        kill(pid, sig);
        int status = 0;
        waitpid(pid, &status, 0);
        return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
    };
    EXPECT_EQ(start_and_signal(SIGTERM),
              dem::proto::worker::code(dem::proto::worker::Exit::suspended));
    EXPECT_TRUE(exists("checkpoint.bin"));
    EXPECT_FALSE(exists("result.h5"));
    EXPECT_EQ(start_and_signal(SIGINT),
              dem::proto::worker::code(dem::proto::worker::Exit::cancelled));
    EXPECT_TRUE(exists("result.h5"));
    std::ifstream log(dir_ / "out" / "log.txt");
    const std::string text((std::istreambuf_iterator<char>(log)), std::istreambuf_iterator<char>());
    EXPECT_NE(text.find("resumed from checkpoint"), std::string::npos) << text;
    // series.csv, written again from the checkpoint at the resume, holds every sample of
    // /series once, to the bit.
    auto h5 = dem::server::H5File::open_read((dir_ / "out" / "result.h5").string());
    const std::vector<std::int64_t> steps = h5.read_int64("/series/step");
    const std::vector<double> energy = h5.read_doubles("/series/kinetic_energy");
    std::ifstream csv(dir_ / "out" / "series.csv");
    std::string line;
    std::getline(csv, line);
    EXPECT_EQ(line.substr(0, 10), "step,time,");
    std::size_t rows = 0;
    while (std::getline(csv, line)) {
        ASSERT_LT(rows, steps.size());
        std::stringstream fields(line);
        std::string step, time, height, height_normalised, kinetic;
        std::getline(fields, step, ',');
        std::getline(fields, time, ',');
        std::getline(fields, height, ',');
        std::getline(fields, height_normalised, ',');
        std::getline(fields, kinetic, ',');
        EXPECT_EQ(std::stoll(step), steps[rows]);
        EXPECT_EQ(std::strtod(kinetic.c_str(), nullptr), energy[rows]) << rows;
        ++rows;
    }
    EXPECT_EQ(rows, steps.size());
}

// --suspend-at-step N checkpoints at step N and exits 6; resumed, the run ends with the bits
// of the same run without a stop. A value that is not a count is a usage error.
TEST_F(WorkerCli, SuspendAtStepResumesToTheSameBits) {
    json spec = base_spec();
    spec["run"]["max_steps"] = 2000;
    spec["run"]["stop"] = nullptr;
    spec["run"]["sample_every"] = 100;
    const auto final_state = [&] {
        auto h5 = dem::server::H5File::open_read((dir_ / "out" / "result.h5").string());
        std::vector<double> x = h5.read_doubles("/particles/final/position");
        const std::vector<double> v = h5.read_doubles("/particles/final/velocity");
        x.insert(x.end(), v.begin(), v.end());
        return std::make_pair(x, h5.read_int64("/series/step"));
    };
    const Result whole = run(spec);
    ASSERT_EQ(whole.code, 0) << whole.err;
    const auto expected = final_state();
    fs::remove_all(dir_ / "out");

    const Result first = run(spec, {"--suspend-at-step", "1200"});
    ASSERT_EQ(first.code, dem::proto::worker::code(dem::proto::worker::Exit::suspended))
        << first.err;
    EXPECT_TRUE(exists("checkpoint.bin"));
    EXPECT_FALSE(exists("result.h5"));
    ASSERT_FALSE(first.events.empty());
    EXPECT_EQ(first.events.back()["summary"]["steps"], 1200) << first.events.back();
    const Result rest = run(spec, {"--resume"});
    ASSERT_EQ(rest.code, 0) << rest.err;
    const auto resumed = final_state();
    EXPECT_EQ(resumed.second, expected.second);
    ASSERT_EQ(resumed.first.size(), expected.first.size());
    for (std::size_t k = 0; k < expected.first.size(); ++k)
        ASSERT_EQ(resumed.first[k], expected.first[k]) << k;

    for (const char* bad : {"-5", "12x", "--resume"}) {
        const Result r = run(spec, {"--suspend-at-step", bad});
        EXPECT_EQ(r.code, 2) << bad;
        EXPECT_NE(r.err.find("--suspend-at-step"), std::string::npos) << r.err;
    }
}

namespace {

// checkpoint.bin as its three parts: the magic, the spec text it stores, and the rest.
struct CheckpointParts {
    std::string magic, spec, rest;
};

CheckpointParts read_checkpoint_parts(const fs::path& path) {
    std::ifstream f(path, std::ios::binary);
    const std::string all((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
    std::uint64_t n = 0;
    std::memcpy(&n, all.data() + 8, sizeof n);
    return {all.substr(0, 8), all.substr(16, n), all.substr(16 + n)};
}

void write_checkpoint_parts(const fs::path& path, const CheckpointParts& p) {
    std::ofstream f(path, std::ios::binary | std::ios::trunc);
    const std::uint64_t n = p.spec.size();
    f << p.magic;
    f.write(reinterpret_cast<const char*>(&n), sizeof n);
    f << p.spec << p.rest;
}

} // namespace

// A job queued across an upgrade still runs: a checkpoint of an older format is not misread but
// restarts the job from step 0, with a line in log.txt saying why, and ends with the bits of a
// run without a stop; a checkpoint whose printed spec lacks a field that has its default now is
// the same spec and resumes; one of another spec is refused.
TEST_F(WorkerCli, CheckpointsOfOlderFormatsAndSpecsAreNeverMisread) {
    json spec = base_spec();
    spec["run"]["max_steps"] = 2000;
    spec["run"]["stop"] = nullptr;
    const auto final_state = [&] {
        auto h5 = dem::server::H5File::open_read((dir_ / "out" / "result.h5").string());
        return std::make_pair(h5.read_doubles("/particles/final/position"),
                              h5.read_int64("/series/step"));
    };
    const auto log_text = [&] {
        std::ifstream f(dir_ / "out" / "log.txt");
        return std::string((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
    };
    const int suspended = dem::proto::worker::code(dem::proto::worker::Exit::suspended);
    ASSERT_EQ(run(spec).code, 0);
    const auto expected = final_state();
    const fs::path checkpoint = dir_ / "out" / "checkpoint.bin";

    // Format 4's magic: the job starts again from step 0.
    fs::remove_all(dir_ / "out");
    ASSERT_EQ(run(spec, {"--suspend-at-step", "1200"}).code, suspended);
    CheckpointParts parts = read_checkpoint_parts(checkpoint);
    ASSERT_EQ(parts.magic, "DEMPCKT5");
    parts.magic = "DEMPCKT4";
    write_checkpoint_parts(checkpoint, parts);
    Result r = run(spec, {"--resume"});
    ASSERT_EQ(r.code, 0) << r.err;
    EXPECT_NE(log_text().find("is of format 4, which this worker (format 5) does not read: the "
                              "job restarts from step 0"),
              std::string::npos)
        << log_text();
    EXPECT_EQ(final_state(), expected);
    for (const json& e : r.events)
        EXPECT_NE(e["event"], "resumed") << e;

    // The stored spec without a field at its default: the same spec, resumed at step 1200.
    fs::remove_all(dir_ / "out");
    ASSERT_EQ(run(spec, {"--suspend-at-step", "1200"}).code, suspended);
    parts = read_checkpoint_parts(checkpoint);
    json stored = json::parse(parts.spec);
    ASSERT_TRUE(stored["run"].contains("checkpoint_every_seconds"));
    stored["run"].erase("checkpoint_every_seconds");
    parts.spec = stored.dump();
    write_checkpoint_parts(checkpoint, parts);
    r = run(spec, {"--resume"});
    ASSERT_EQ(r.code, 0) << r.err;
    bool resumed = false;
    for (const json& e : r.events)
        resumed = resumed || (e["event"] == "resumed" && e["step"] == 1200);
    EXPECT_TRUE(resumed);
    EXPECT_EQ(final_state(), expected);

    // Another spec (another friction coefficient) is refused, as bad input.
    fs::remove_all(dir_ / "out");
    ASSERT_EQ(run(spec, {"--suspend-at-step", "1200"}).code, suspended);
    parts = read_checkpoint_parts(checkpoint);
    stored = json::parse(parts.spec);
    stored["model"]["mu"] = 0.3;
    parts.spec = stored.dump();
    write_checkpoint_parts(checkpoint, parts);
    r = run(spec, {"--resume"});
    EXPECT_EQ(r.code, 2);
    ASSERT_FALSE(r.events.empty());
    EXPECT_NE(r.events.back().dump().find("belongs to another spec"), std::string::npos)
        << r.events.back();
}

// --vector-path prints the path the worker takes and the paths this CPU has; DEM_ISA chooses
// among them, and one that names no path is bad input naming DEM_ISA.
TEST_F(WorkerCli, VectorPathNamesThePathTaken) {
    const auto ask = [&](const std::string& isa) {
        const std::string cmd = (isa.empty() ? "" : "DEM_ISA=" + isa + " ") + DEM_WORKER +
                                " --vector-path > " + (dir_ / "stdout").string() + " 2> " +
                                (dir_ / "stderr").string();
        const int status = std::system(cmd.c_str());
        return collect(WIFEXITED(status) ? WEXITSTATUS(status) : -1);
    };
    const Result best = ask("");
    ASSERT_EQ(best.code, 0) << best.err;
    ASSERT_EQ(best.events.size(), 1u);
    const json available = best.events[0].at("available");
    ASSERT_FALSE(available.empty());
    EXPECT_EQ(available.front(), "portable");
    EXPECT_EQ(best.events[0].at("isa"), available.back()) << "the best path the CPU has";
    const Result portable = ask("portable");
    ASSERT_EQ(portable.code, 0) << portable.err;
    EXPECT_EQ(portable.events.at(0).at("isa"), "portable");
    const Result bad = ask("avx9");
    EXPECT_EQ(bad.code, 2);
    ASSERT_EQ(bad.events.size(), 1u);
    EXPECT_EQ(bad.events[0].at("field"), "DEM_ISA");
}

TEST_F(WorkerCli, ResumeKeepsTheProvenance) {
    std::ofstream(dir_ / "column.txt") << column_text();
    json spec = base_spec();
    spec["packing"] = {{"path", "column.txt"}};
    spec["run"]["max_steps"] = 100000000;
    spec["run"]["stop"] = nullptr;
    spec["run"]["max_wall_seconds"] = 0.8;
    std::ofstream(dir_ / "spec.json") << spec.dump();
    const std::int64_t before = now_ms();
    const pid_t pid = fork();
    if (pid == 0) {
        std::freopen((dir_ / "stdout").c_str(), "w", stdout);
        execl(DEM_WORKER, DEM_WORKER, "--spec", (dir_ / "spec.json").c_str(), "--out",
              (dir_ / "out").c_str(), static_cast<char*>(nullptr));
        _exit(127);
    }
    // Signalled once it runs (its handlers are set before the start event), not after a fixed
    // wait that a loaded machine or a sanitizer build can outlast.
    wait_for_event("start");
    kill(pid, dem::proto::worker::suspend_signal);
    int status = 0;
    waitpid(pid, &status, 0);
    ASSERT_TRUE(WIFEXITED(status));
    ASSERT_EQ(WEXITSTATUS(status), dem::proto::worker::code(dem::proto::worker::Exit::suspended));
    ASSERT_TRUE(exists("checkpoint.bin"));
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    const std::int64_t suspended = now_ms();

    std::ofstream(dir_ / "column.txt", std::ios::app) << "# edited\n";
    const Result other = run(spec, {"--resume"});
    EXPECT_EQ(other.code, 2) << other.err;
    ASSERT_FALSE(other.events.empty());
    EXPECT_NE(other.events.back()["message"].get<std::string>().find("another input"),
              std::string::npos)
        << other.events.back()["message"];
    EXPECT_TRUE(exists("checkpoint.bin"));

    std::ofstream(dir_ / "column.txt", std::ios::trunc) << column_text();
    const Result r = run(spec, {"--resume"});
    ASSERT_EQ(r.code, 3) << r.err; // the wall-clock cap, counted across the resume
    const json s = summary();
    const auto t = rfc3339_utc_ms(s.at("created_at"));
    ASSERT_TRUE(t.has_value()) << s.at("created_at");
    EXPECT_GE(*t, before);
    EXPECT_LT(*t, suspended) << "created_at is the first run's start, not the resume's";
    EXPECT_EQ(s.at("input_name"), "column.txt");
    EXPECT_EQ(s.at("input_sha256"), dem::proto::sha256_hex(column_text()));
    EXPECT_TRUE(s.at("job_id").is_null());
    auto h5 = dem::server::H5File::open_read((dir_ / "out" / "result.h5").string());
    EXPECT_EQ(h5.read_string_attribute("/", "created_at"), s.at("created_at").get<std::string>());
}
