// Golden forces: the force and torque on every sphere of a packing after a fixed number of
// steps, against LAMMPS's gran/hertz/history on the same packing, law, dt and skin
// (tests/physics/data/golden-forces.h5, written once by bench/golden_forces.py; LAMMPS is not
// needed here). The engine runs the spec with 1 and with 2 threads and saved and restored
// midway, and dem-worker runs it suspended midway (--suspend-at-step) and resumed (--resume);
// all must equal each other bit for bit (the engine's guarantee) and LAMMPS's values to within
// the tolerance below.
#include "engine/parallel.hpp"
#include "proto/job_spec.hpp"
#include "server/h5/h5_file.hpp"
#include "server/worker/job_setup.hpp"
#include "worker_process.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include <unistd.h>

using namespace dem;
using test::run_worker;
namespace fs = std::filesystem;

namespace {

const std::string data_dir = std::string(DEM_SOURCE_DIR) + "/tests/physics/data";

// The tolerance, per sphere, on |a - a_LAMMPS| / max(|a_LAMMPS|, scale), with scale m g for a
// force and m g R for a torque (so that a vector near zero, a sphere barely touched, is judged
// against the packing's own scale, not its own size). The two codes integrate the same equations
// with the floating-point operations in another order: they start a rounding apart, and the
// collisions amplify that difference exponentially in the number of steps (bench/README.md, "golden
// forces", has its growth from 100 to 2,000 steps). The tolerance can therefore not be a few
// roundings of one force evaluation: it is the difference at the golden file's step count with a
// margin of about 100, room for another compiler or vector path (each orders the sums its own way
// and starts its own growth), at a step count low enough that it still lies far below what a change
// of the law or of one of its parameters gives (differences of order 1). The runs of demd among
// themselves (threads, a resume) must agree bit for bit: that is the engine's guarantee, not a
// tolerance.
constexpr double tolerance = 1e-5;

struct Vectors {
    std::vector<engine::Vec3> force, torque, spin; // by id
};

std::vector<double> flat(const std::vector<engine::Vec3>& a) {
    std::vector<double> rows;
    for (const engine::Vec3& v : a)
        rows.insert(rows.end(), {v[0], v[1], v[2]});
    return rows;
}

std::vector<engine::Vec3> vectors(const std::vector<double>& rows) {
    std::vector<engine::Vec3> a(rows.size() / 3);
    for (std::size_t i = 0; i < a.size(); ++i)
        a[i] = {rows[3 * i], rows[3 * i + 1], rows[3 * i + 2]};
    return a;
}

proto::JobSpec golden_spec() {
    std::ifstream f(data_dir + "/golden-forces.spec.json");
    std::ostringstream s;
    s << f.rdbuf();
    return proto::parse_job_spec_text(s.str());
}

// LAMMPS's forces and torques, by id.
Vectors read_golden() {
    auto h5 = server::H5File::open_read(data_dir + "/golden-forces.h5");
    const std::vector<std::int64_t> id = h5.read_int64("/id");
    for (std::size_t i = 0; i < id.size(); ++i)
        EXPECT_EQ(id[i], static_cast<std::int64_t>(i)) << "ids in order from 0";
    EXPECT_EQ(h5.read_int64_attribute("/", "steps"), golden_spec().run.max_steps);
    return {vectors(h5.read_doubles("/force")), vectors(h5.read_doubles("/torque")), {}};
}

Vectors by_id(const engine::Simulation& sim) {
    const auto& p = sim.particles();
    Vectors v;
    v.force.resize(p.n_owned);
    v.torque.resize(p.n_owned);
    v.spin.resize(p.n_owned);
    for (std::size_t i = 0; i < p.n_owned; ++i) {
        const auto id = static_cast<std::size_t>(p.id[i]);
        v.force[id] = p.force[i];
        v.torque[id] = p.torque[i];
        v.spin[id] = p.angular_velocity[i];
    }
    return v;
}

// The engine on the golden spec for its run.max_steps, with `threads` threads; with `restored`,
// the state saved midway goes into a new Simulation, which makes the rest of the steps.
Vectors run_engine(int threads, bool restored = false) {
    const proto::JobSpec spec = golden_spec();
    server::PreparedJob job = server::prepare_job(spec, data_dir, {}, threads);
    engine::Simulation sim(job.particles, job.config);
    std::size_t fewest_pairs = sim.neighbours().first.size();
    // n steps in calls of 100 (the bits of one call), reading the list's length after each.
    auto run = [&](engine::Simulation& s, std::int64_t n) {
        for (std::int64_t done = 0; done < n; done += 100) {
            s.run_steps(std::min<std::int64_t>(100, n - done));
            fewest_pairs = std::min(fewest_pairs, s.neighbours().first.size());
        }
    };
    const std::int64_t half = spec.run.max_steps / 2;
    run(sim, half);
    std::optional<engine::Simulation> again;
    if (restored) {
        std::stringstream saved;
        sim.save_state(saved);
        again.emplace(job.particles, job.config);
        again->restore_state(saved);
    }
    engine::Simulation& rest = again ? *again : sim;
    run(rest, spec.run.max_steps - half);
    EXPECT_EQ(rest.blow_up(), "");
    // Enough pairs all through the run that the force loop splits over the threads (else 2
    // threads would run as 1).
    EXPECT_GT(static_cast<std::ptrdiff_t>(fewest_pairs), engine::parallel_threshold);
    std::cout << threads << " thread(s)" << (restored ? ", restored" : "")
              << ": fewest listed pairs " << fewest_pairs << '\n';
    return by_id(rest);
}

// The largest of |a - b| / max(|b|, scale) over the spheres, and of |a - b|.
struct Difference {
    double relative = 0, absolute = 0;
};

Difference largest_difference(const std::vector<engine::Vec3>& a,
                              const std::vector<engine::Vec3>& b, double scale) {
    Difference d;
    for (std::size_t i = 0; i < b.size(); ++i) {
        const double diff = engine::norm(a[i] - b[i]);
        d.absolute = std::max(d.absolute, diff);
        d.relative = std::max(d.relative, diff / std::max(engine::norm(b[i]), scale));
    }
    return d;
}

void expect_near_lammps(const std::string& what, const std::vector<engine::Vec3>& a,
                        const std::vector<engine::Vec3>& lammps, double scale) {
    ASSERT_EQ(a.size(), lammps.size()) << what;
    const Difference d = largest_difference(a, lammps, scale);
    std::cout << what << ": largest relative difference from LAMMPS " << d.relative
              << ", largest absolute " << d.absolute << '\n';
    EXPECT_LE(d.relative, tolerance) << what;
}

constexpr double radius = 0.5; // every d = 1 (the spec's monodisperse)

} // namespace

TEST(GoldenForces, OneAndTwoThreadsAndARestoredRunMatchLammpsAndEachOther) {
    const Vectors lammps = read_golden();
    const Vectors one = run_engine(1);
    const Vectors two = run_engine(2);
    const Vectors restored = run_engine(2, true);
    ASSERT_EQ(one.force.size(), lammps.force.size());
    EXPECT_EQ(flat(one.force), flat(two.force));
    EXPECT_EQ(flat(one.torque), flat(two.torque));
    EXPECT_EQ(flat(one.force), flat(restored.force));
    EXPECT_EQ(flat(one.torque), flat(restored.torque));
    expect_near_lammps("force, 1 thread", one.force, lammps.force, 1.0);
    expect_near_lammps("torque, 1 thread", one.torque, lammps.torque, radius);
    expect_near_lammps("force, 2 threads", two.force, lammps.force, 1.0);
    expect_near_lammps("torque, 2 threads", two.torque, lammps.torque, radius);
    expect_near_lammps("force, restored", restored.force, lammps.force, 1.0);
    expect_near_lammps("torque, restored", restored.torque, lammps.torque, radius);
}

// dem-worker suspended midway on 2 threads and resumed on 1 gives the engine's bits, so its
// forces are the engine's, which the test above holds to LAMMPS's (result.h5 has no torques).
TEST(GoldenForces, DemWorkerSuspendedAndResumedIsTheEnginesRun) {
    const Vectors lammps = read_golden();
    const proto::JobSpec spec = golden_spec();
    const std::string root =
        (fs::temp_directory_path() / ("dem-golden-" + std::to_string(getpid()))).string();
    fs::remove_all(root);
    const std::string spec_path = data_dir + "/golden-forces.spec.json";
    ASSERT_EQ(run_worker({"--spec", spec_path, "--out", root + "/straight", "--threads", "1"}), 0);
    const std::string half = std::to_string(spec.run.max_steps / 2);
    ASSERT_EQ(run_worker({"--spec", spec_path, "--out", root + "/resumed", "--threads", "2",
                          "--suspend-at-step", half}),
              6);
    ASSERT_EQ(
        run_worker({"--spec", spec_path, "--out", root + "/resumed", "--threads", "1", "--resume"}),
        0);
    auto a = server::H5File::open_read(root + "/straight/result.h5");
    auto b = server::H5File::open_read(root + "/resumed/result.h5");
    for (const char* path : {"/particles/final/position", "/particles/final/velocity",
                             "/particles/final/angular_velocity", "/particles/final/force"})
        EXPECT_EQ(a.read_doubles(path), b.read_doubles(path)) << path;
    const Vectors engine = run_engine(1);
    const std::vector<double> force = b.read_doubles("/particles/final/force");
    EXPECT_EQ(force, flat(engine.force));
    EXPECT_EQ(b.read_doubles("/particles/final/angular_velocity"), flat(engine.spin));
    expect_near_lammps("force, dem-worker resumed", vectors(force), lammps.force, 1.0);
    fs::remove_all(root);
}
