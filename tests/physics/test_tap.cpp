// The tap stage (engine/protocol/tap.hpp) on the shipped 2k packing, relaxed first. A sphere
// resting in a vessel whose downward acceleration never exceeds g stays pressed on its supports:
// at gamma 0.5 nothing lifts off (no mobile sphere loses its last contact during the tap, and
// none ends 0.01 d from where it was: the displacements stay at the overlap scale, ~0.01 d of
// elastic compression for this bed at k_n 1e5 under 1.5 g); at gamma 3 the vessel drops away
// faster than gravity for part of the period and the packing rearranges. The vessel (walls and
// fixed spheres) is where it started after every tap.
#include "engine/protocol/tap.hpp"
#include "engine/relaxation.hpp"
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
        run.largest_displacement = std::max(run.largest_displacement, t.sample.obs.max_displacement);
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
    EXPECT_NEAR(run.largest_acceleration, 0.5, 0.01); // the samples saw the peak
    EXPECT_LT(run.largest_displacement, 0.02); // the overlap scale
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
    EXPECT_GT(largest, 0.1);          // spheres left their places
    EXPECT_GT(run.largest_displacement, 0.1);
    EXPECT_EQ(fixed_moved, 0.0);      // the vessel's frame: the shell ends where it started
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
