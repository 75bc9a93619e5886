// The tap stage (engine/protocol/tap.hpp) on the shipped 2k packing, relaxed first. A sphere
// resting in a vessel whose downward acceleration never exceeds g stays pressed on its supports:
// at gamma 0.5 nothing lifts off (no mobile sphere loses its last contact during the tap, and
// none ends 0.01 d from where it was: the displacements stay at the overlap scale, ~0.01 d of
// elastic compression for this bed at k_n 1e5 under 1.5 g); at gamma 3 the vessel drops away
// faster than gravity for part of the period and the packing rearranges. The vessel (walls and
// fixed spheres) is where it started after every tap.
#include "engine/protocol/tap.hpp"
#include "engine/protocol/relax.hpp"
#include "server/worker/job_setup.hpp"
#include "shipped_examples.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <sstream>
#include <string>
#include <vector>

using namespace dem;
using engine::Vec3;

namespace {

engine::RunControls rest_controls(std::int64_t max_steps) {
    engine::RunControls c;
    c.max_steps = max_steps;
    c.stop = engine::StopCriteria{1e-8, std::nullopt, std::nullopt, 100, 10};
    c.sample_every = 100;
    return c;
}

server::PreparedJob example_job() {
    return server::prepare_job(test::example_spec(), test::example_dir, {}, 2);
}

// The example relaxed to rest, once for the tests: its saved state, restored into a fresh
// simulation for each.
engine::Simulation relaxed_example() {
    static const std::string saved = [] {
        server::PreparedJob job = example_job();
        engine::Simulation s(std::move(job.particles), job.config);
        const engine::RelaxationResult r = engine::relax(s, rest_controls(600000), {}, 1.0);
        EXPECT_EQ(r.reason, engine::StopReason::converged);
        std::ostringstream out;
        s.save_state(out);
        return out.str();
    }();
    server::PreparedJob job = example_job();
    engine::Simulation s(std::move(job.particles), job.config);
    std::istringstream in(saved);
    s.restore_state(in);
    return s;
}

std::vector<Vec3> by_id(const engine::Particles& p) {
    std::vector<Vec3> x(p.n_owned);
    for (std::size_t i = 0; i < p.n_owned; ++i)
        x[static_cast<std::size_t>(p.id[i])] = p.position[i] + p.wrap_offset[i];
    return x;
}

struct TapRun {
    engine::TapResult result;
    engine::TapState state;
    double largest_displacement = 0; // of a mobile sphere, at any sample
    double largest_acceleration = 0;
    int most_without_contact = 0; // mobile spheres without a contact, at any sample
    int without_contact_before = 0;
    std::vector<Vec3> before, after;
    std::vector<std::uint8_t> fixed; // by id
};

TapRun run_taps(double gamma, std::int64_t taps) {
    engine::Simulation sim = relaxed_example();
    server::PreparedJob job = example_job();
    engine::TapSettings s;
    s.taps = taps;
    s.gamma = gamma;
    s.frequency = 0.5;
    s.container = job.container;
    s.interior_margin = 2;
    TapRun run;
    run.before = by_id(sim.particles());
    run.fixed = job.fixed;
    run.state = engine::begin_tap(sim, s);
    const auto without_contact = [&] {
        const std::vector<int> counts = sim.contact_counts();
        int n = 0;
        for (std::size_t i = 0; i < counts.size(); ++i)
            n += !sim.particles().fixed[i] && counts[i] == 0 ? 1 : 0;
        return n;
    };
    run.without_contact_before = without_contact();
    engine::TapCallbacks cb;
    cb.on_sample = [&](const engine::TapSample& t) {
        run.most_without_contact = std::max(run.most_without_contact, without_contact());
        run.largest_displacement =
            std::max(run.largest_displacement, t.sample.obs.max_displacement);
        run.largest_acceleration = std::max(run.largest_acceleration, t.vessel_acceleration);
    };
    engine::RunControls c = rest_controls(sim.step_count() + 600000);
    c.sample_every = 20;
    run.result = engine::tap(sim, s, c, run.state, run.before, 1.0, cb);
    run.after = by_id(sim.particles());
    return run;
}

} // namespace

TEST(Tap, AtHalfGNothingLiftsOff) {
    const TapRun run = run_taps(0.5, 2);
    ASSERT_EQ(run.result.reason, engine::StopReason::converged) << run.result.message;
    EXPECT_EQ(run.result.stop_reason, "tapped");
    ASSERT_EQ(run.state.taps.size(), 2u);
    EXPECT_NEAR(run.largest_acceleration, 0.5, 0.01);                // the samples saw the peak
    EXPECT_LT(run.largest_displacement, 0.02);                       // the overlap scale
    EXPECT_EQ(run.most_without_contact, run.without_contact_before); // no lift-off
    for (std::size_t i = 0; i < run.after.size(); ++i) {
        if (!run.fixed[i]) {
            EXPECT_LT(engine::norm(run.after[i] - run.before[i]), 0.01) << "sphere " << i;
        }
    }
}

TEST(Tap, AtThreeGThePackingRearrangesAndTheVesselStays) {
    const TapRun run = run_taps(3, 1);
    ASSERT_EQ(run.result.reason, engine::StopReason::converged) << run.result.message;
    ASSERT_EQ(run.state.taps.size(), 1u);
    double largest = 0, fixed_moved = 0;
    for (std::size_t i = 0; i < run.after.size(); ++i) {
        const double d = engine::norm(run.after[i] - run.before[i]);
        if (run.fixed[i])
            fixed_moved = std::max(fixed_moved, d);
        else
            largest = std::max(largest, d);
    }
    EXPECT_GT(largest, 0.1); // spheres left their places
    EXPECT_GT(run.largest_displacement, 0.1);
    EXPECT_EQ(fixed_moved, 0.0); // the vessel's frame: the shell ends where it started
    const engine::TapRecord& t = run.state.taps[0];
    EXPECT_GT(t.packing_fraction, 0.3);
    EXPECT_LT(t.packing_fraction, 0.75);
    EXPECT_GT(t.contact_number, 3);
}

TEST(Tap, NeedsAStopRuleToRelaxAfterEachTap) {
    engine::Simulation sim = relaxed_example();
    server::PreparedJob job = example_job();
    engine::TapSettings s;
    s.container = job.container;
    engine::TapState st = engine::begin_tap(sim, s);
    engine::RunControls c;
    c.stop.reset();
    EXPECT_THROW(engine::tap(sim, s, c, st, {}, 1.0), std::invalid_argument);
}

namespace {

// 64 spheres on a loose lattice in a closed box of walls, no fixed spheres, settled.
engine::Simulation box_of_spheres(engine::BoxContainer& box) {
    box.lo = {0, 0, 0};
    box.hi = {4.3, 4.3, 10};
    engine::SimulationConfig cfg;
    cfg.contact.k_n = 1e5;
    cfg.contact.k_t = 4e4;
    cfg.contact.mu = 0.4;
    cfg.contact.gamma_n = 50;
    cfg.contact.gamma_t = 2;
    cfg.gravity = {0, 0, -1};
    cfg.dt = 2e-4;
    cfg.domain = engine::make_domain(box);
    cfg.walls = engine::make_walls(box);
    engine::Particles p;
    std::int64_t id = 0;
    for (int i = 0; i < 4; ++i)
        for (int j = 0; j < 4; ++j)
            for (int k = 0; k < 4; ++k)
                p.add(id++,
                      {0.55 + 1.05 * i, 0.55 + 1.05 * j, 0.55 + 1.05 * k + 0.01 * ((i + j) % 2)},
                      1.0, false);
    engine::Simulation sim(std::move(p), cfg);
    sim.run_steps(100000);
    return sim;
}

} // namespace

// The tap in the vessel's frame (gravity g (1 + gamma cos 2 pi f t)) against the same tap in the
// laboratory: every wall moved along z(t) = A (1 - cos 2 pi f t), gravity constant. After one
// period (z back at 0) the spheres must be where the other frame put them, to the time
// discretisation's difference of the two (the inertial term at t_{n+1} against wall steps of
// z(t_{n+1}) - z(t_n)): far below the tap's amplitude A.
TEST(Tap, TheVesselFrameAgreesWithMovingTheWalls) {
    const double gamma = 0.8, f = 1.0;
    engine::BoxContainer box;
    engine::Simulation vessel = box_of_spheres(box);
    std::ostringstream saved;
    vessel.save_state(saved);
    const std::int64_t start = vessel.step_count();
    const double dt = vessel.config().dt;
    const auto period_steps = static_cast<std::int64_t>(std::llround(1 / (f * dt)));

    engine::TapSettings s;
    s.taps = 1;
    s.gamma = gamma;
    s.frequency = f;
    s.container = box;
    s.interior_margin = 0;
    engine::TapState st = engine::begin_tap(vessel, s);
    engine::RunControls c = rest_controls(start + period_steps);
    c.sample_every = period_steps;
    std::vector<Vec3> in_vessel;
    engine::TapCallbacks cb;
    cb.on_sample = [&](const engine::TapSample& t) {
        if (t.sample.step == start + period_steps)
            in_vessel = by_id(vessel.particles());
    };
    engine::tap(vessel, s, c, st, {}, 1.0, cb);
    ASSERT_EQ(in_vessel.size(), 64u);

    engine::BoxContainer unused;
    engine::Simulation lab = box_of_spheres(unused);
    std::istringstream in(saved.str());
    lab.restore_state(in);
    const double w = 2 * 3.14159265358979323846 * f, a = gamma / (w * w);
    const auto z = [&](std::int64_t n) {
        return a * (1 - std::cos(w * static_cast<double>(n) * dt));
    };
    const double wall_z0 = lab.config().walls[0].point.z;
    double largest_rise = 0;
    for (std::int64_t n = 0; n < period_steps; ++n) {
        const Vec3 u{0, 0, (z(n + 1) - z(n)) / dt};
        for (std::size_t k = 0; k < lab.config().walls.size(); ++k)
            lab.set_wall_velocity(k, u);
        lab.run_steps(1);
        largest_rise = std::max(largest_rise, z(n + 1));
    }
    EXPECT_NEAR(largest_rise, 2 * a, 1e-6);
    const std::vector<Vec3> in_lab = by_id(lab.particles());
    const double shift = lab.config().walls[0].point.z - wall_z0; // z(T), ~0 up to rounding
    EXPECT_NEAR(shift, 0, 1e-9);
    double worst = 0;
    for (std::size_t i = 0; i < in_lab.size(); ++i)
        worst = std::max(worst, engine::norm(in_lab[i] - Vec3{0, 0, shift} - in_vessel[i]));
    EXPECT_LT(worst, 1e-3 * a) << "A = " << a;
}
