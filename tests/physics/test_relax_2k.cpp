// The shipped example relaxed the paper's way (monodisperse d = 1, 4 d fixed shell, top open,
// mu 0.4, k_n 1e5, k_t/k_n 0.4, gamma_n 50, gamma_t 0, dt 1e-3), through the same setup and
// runner that dem-worker uses; and the engine's determinism on it.
//
// Reference (examples/cylinder-2k/README.md): LAMMPS's gran/hertz/history with the same law stops
// after about 1.03e5 steps with mean height +0.08 %, contact number 4.96 and mean displacement
// 0.151 d. The bounds below are the issue's: they hold for any correct implementation of this law
// (the path to rest is chaotic in detail, its statistics are not).
#include "engine/isa.hpp"
#include "proto/job_spec.hpp"
#include "server/h5/h5_file.hpp"
#include "server/worker/job_runner.hpp"
#include "server/worker/job_setup.hpp"
#include "shipped_examples.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>

using namespace dem;

namespace {

using test::example_dir;
using test::example_spec;
using test::paper_dir;

std::string temp_dir(const std::string& name) {
    const auto d = std::filesystem::temp_directory_path() /
                   ("dem-test-" + name + "-" + std::to_string(::getpid()));
    std::filesystem::remove_all(d);
    return d.string();
}

// Final positions by id after `steps` steps on `threads` threads.
std::vector<engine::Vec3> run_steps(const std::string& dir, std::int64_t steps, int threads) {
    proto::JobSpec spec = example_spec(dir);
    spec.run.max_steps = steps;
    spec.run.stop.reset();
    server::PreparedJob job = server::prepare_job(spec, dir, {}, threads);
    engine::Simulation sim(std::move(job.particles), job.config);
    for (std::int64_t s = 0; s < steps; ++s)
        sim.step();
    const auto& p = sim.particles();
    std::vector<engine::Vec3> x(p.n_owned);
    for (std::size_t i = 0; i < p.n_owned; ++i)
        x[p.id[i]] = p.position[i];
    return x;
}

} // namespace

TEST(Relax2k, ExampleSetupMatchesThePaperProtocol) {
    const server::PreparedJob job = server::prepare_job(example_spec(), example_dir, {}, 1);
    EXPECT_EQ(job.particles.n_owned, 2500u);
    EXPECT_EQ(job.n_mobile, 222u); // examples/cylinder-2k/README.md: 222 mobile, 2,278 fixed
    EXPECT_DOUBLE_EQ(job.config.dt, 1e-3);
}

TEST(Relax2k, BitIdenticalRunsAndThreadCounts) {
    // The 36k packing: large enough that every engine loop runs in parallel (the 2k one stays
    // below engine::parallel_threshold); 400 steps cross dozens of rebuilds and reorderings.
    const auto a = run_steps(paper_dir, 400, 1);
    const auto b = run_steps(paper_dir, 400, 1);
    const auto c = run_steps(paper_dir, 400, 2);
    ASSERT_EQ(a.size(), c.size());
    for (std::size_t i = 0; i < a.size(); ++i) {
        for (int k = 0; k < 3; ++k) {
            ASSERT_EQ(a[i][k], b[i][k]) << "sphere " << i << ": same input, same threads";
            ASSERT_EQ(a[i][k], c[i][k]) << "sphere " << i << ": 1 vs 2 threads";
        }
    }
}

// Every vector path this CPU has (engine/isa.hpp) gives the portable path's bits on the 36k
// packing, 2 threads (every loop parallel, rebuilds and reorderings). The kernels' hertzian
// branch: tests/unit/test_pair_geometry.cpp.
TEST(Relax2k, EveryVectorPathHasThePortableBits) {
    const engine::Isa before = engine::active_isa();
    engine::use_isa(engine::Isa::portable);
    const auto reference = run_steps(paper_dir, 300, 2);
    for (const engine::Isa isa : engine::available_isas()) {
        engine::use_isa(isa);
        const auto x = run_steps(paper_dir, 300, 2);
        ASSERT_EQ(x.size(), reference.size());
        for (std::size_t i = 0; i < x.size(); ++i)
            for (int k = 0; k < 3; ++k)
                ASSERT_EQ(x[i][k], reference[i][k])
                    << "sphere " << i << ": " << engine::to_string(isa) << " vs portable";
    }
    engine::use_isa(before);
}

// A path the CPU lacks, or a name that is none, is refused with a message naming it.
TEST(Relax2k, AnUnavailableVectorPathIsAClearError) {
    EXPECT_FALSE(engine::isa_from_string("sse9"));
    for (const engine::Isa isa : {engine::Isa::portable, engine::Isa::avx2, engine::Isa::avx512}) {
        if (engine::cpu_has(isa))
            continue;
        try {
            engine::use_isa(isa);
            ADD_FAILURE() << engine::to_string(isa) << " accepted on a CPU without it";
        } catch (const engine::IsaError& e) {
            EXPECT_NE(std::string(e.what()).find(engine::to_string(isa)), std::string::npos);
        }
    }
}

// A run that blows up (here a step far beyond the contact time, which the spec reader would
// refuse, set on the prepared job) ends with exit 5, summary.json carrying the error, and no
// result.h5.
TEST(Relax2k, BlowUpWritesNoResults) {
    proto::JobSpec spec = example_spec();
    spec.run.max_steps = 5000;
    server::PreparedJob job = server::prepare_job(spec, example_dir, {}, 1);
    job.config.dt = 0.2;
    job.config.gravity = {0, 0, -50};
    const std::string out = temp_dir("blowup");
    const server::JobOutcome r = server::run_job(spec, std::move(job), out, {}, {});
    EXPECT_EQ(r.exit, server::Exit::blow_up);
    EXPECT_EQ(r.summary["stop_reason"], "blow_up");
    EXPECT_EQ(r.summary["error"]["code"], "blow_up");
    EXPECT_TRUE(std::filesystem::exists(out + "/summary.json"));
    EXPECT_FALSE(std::filesystem::exists(out + "/result.h5"));
    std::filesystem::remove_all(out);
}

TEST(Relax2k, ReachesRestLikeThePaper) {
    const proto::JobSpec spec = example_spec();
    server::PreparedJob job = server::prepare_job(spec, example_dir, {}, 0);
    const std::string out = temp_dir("relax2k");
    const server::JobOutcome r = server::run_job(spec, std::move(job), out, {}, {});
    const auto& s = r.summary;
    std::cout << "relax 2k: " << s.dump(2) << "\n";
    ASSERT_TRUE(s["converged"].get<bool>()) << s["stop_message"];
    EXPECT_EQ(r.exit, server::Exit::ok);
    EXPECT_LT(s["kinetic_energy_per_sphere"].get<double>(), 1e-8);
    EXPECT_NEAR(s["final_mean_height_normalised"].get<double>(), 1.0, 0.005);
    const double z = s["contact_number_mobile"].get<double>();
    EXPECT_GT(z, 4.5);
    EXPECT_LT(z, 6.5);
    EXPECT_LT(s["mean_displacement"].get<double>(), 0.25);
    EXPECT_TRUE(std::filesystem::exists(out + "/summary.json"));
    EXPECT_TRUE(std::filesystem::exists(out + "/result.xdmf"));

    // Static balance (issue 3): the mobile spheres' weight rests on the fixed spheres and the
    // walls, so the vertical force the mobile spheres exert on them is their weight (internal
    // mobile-mobile forces cancel exactly); the remainder is the sum of the residual net forces.
    auto h5 = server::H5File::open_read(out + "/result.h5");
    const auto ci = h5.read_int64("/contacts/i");
    const auto cj = h5.read_int64("/contacts/j");
    const auto normal = h5.read_doubles("/contacts/normal");
    const auto fn = h5.read_doubles("/contacts/normal_force");
    const auto ft = h5.read_doubles("/contacts/tangential_force");
    const auto fixed = h5.read_int64("/particles/fixed");
    double on_support = 0; // z force on fixed spheres and walls from mobile spheres
    std::size_t mobile = 0;
    for (auto f : fixed)
        mobile += f ? 0 : 1;
    for (std::size_t c = 0; c < ci.size(); ++c) {
        const double fz = fn[c] * normal[3 * c + 2] + ft[3 * c + 2]; // on sphere i
        const bool i_fixed = fixed[ci[c]] != 0;
        if (cj[c] < 0) {
            if (!i_fixed)
                on_support -= fz;
        } else if (!i_fixed && fixed[cj[c]]) {
            on_support -= fz;
        } else if (i_fixed && !fixed[cj[c]]) {
            on_support += fz;
        }
    }
    const double weight = static_cast<double>(mobile); // m g = 1 for d = 1
    EXPECT_NEAR(-on_support / weight, 1.0, 0.01);
    const auto mean_force = h5.read_doubles("/series/mean_force");
    EXPECT_LT(mean_force.back(), 1e-3) << "mean |net force| / m g of the mobile spheres";
    h5.close();
    std::filesystem::remove_all(out);
}
