// Static equilibria with known loads.
// A sphere of weight m g resting on a plane compresses it until k_n xi^{3/2} = m g, so
// xi = (m g / k_n)^{2/3}. In a vertical column of N spheres on a plane, the k-th contact from the
// top carries the weight of the k spheres above it: F_k = k m g.
#include "engine/protocol/relax.hpp"
#include "engine/setup.hpp"
#include "engine/simulation.hpp"

#include <gtest/gtest.h>

#include <cmath>

using namespace dem::engine;

namespace {

SimulationConfig resting_config() {
    SimulationConfig cfg;
    cfg.contact.k_n = 1e5;
    cfg.contact.k_t = 0.4e5;
    cfg.contact.gamma_n = 50;
    cfg.contact.gamma_t = 2;
    cfg.gravity = {0, 0, -1};
    cfg.walls = {plane_wall({0, 0, 0}, {0, 0, 1})};
    cfg.dt = 5e-4;
    return cfg;
}

void settle(Simulation& sim) {
    RunControls rc;
    rc.max_steps = 1000000;
    rc.stop = StopCriteria{};
    rc.stop->kinetic_energy_per_sphere = 1e-15;
    rc.stop->check_every = 100;
    rc.stop->consecutive = 5;
    const RelaxationResult r = relax(sim, rc, {}, 0);
    ASSERT_EQ(r.reason, StopReason::converged)
        << r.message << " after " << r.steps
        << " steps, E/N = " << r.last.obs.kinetic_energy_per_sphere;
}

} // namespace

TEST(StaticLoads, SphereOnPlaneOverlap) {
    for (double k_n : {1e4, 1e5, 1e6}) {
        SimulationConfig cfg = resting_config();
        cfg.contact.k_n = k_n;
        cfg.contact.k_t = 0.4 * k_n;
        Particles p;
        p.add(0, {0, 0, 0.5 + 1e-3}, 1.0, false); // dropped from just above the plane
        Simulation sim(std::move(p), cfg);
        settle(sim);
        const double xi = 0.5 - sim.particles().position[0].z;
        const double expected = std::pow(1.0 / k_n, 2.0 / 3.0);
        EXPECT_NEAR(xi / expected, 1.0, 0.005) << "k_n = " << k_n;
    }
}

TEST(StaticLoads, ColumnOfTenCarriesTheWeightAbove) {
    const int n = 10;
    Particles p;
    for (int k = 0; k < n; ++k)
        p.add(k, {0, 0, 0.5 + 1.0 * k}, 1.0, false);
    SimulationConfig cfg = resting_config();
    // The chain's slow compression mode barely feels gamma_n = 50 (it decays over ~10^3 time
    // units); strong damping settles it quickly and leaves the static loads unchanged.
    cfg.contact.gamma_n = 1000;
    Simulation sim(std::move(p), cfg);
    settle(sim);
    const auto& q = sim.particles();
    // Contact forces from the overlaps, by global id (reordering may have moved the spheres).
    std::vector<double> z(n);
    for (std::size_t i = 0; i < q.n_owned; ++i)
        z[q.id[i]] = q.position[i].z;
    for (int k = 1; k <= n; ++k) {
        // k-th contact from the top: between spheres n-k-1 and n-k, or the plane for k = n.
        const int below = n - k - 1, above = n - k;
        const double xi = below >= 0 ? 1.0 - (z[above] - z[below]) : 0.5 - z[0];
        const double f = cfg.contact.k_n * std::pow(xi, 1.5);
        EXPECT_NEAR(f / k, 1.0, 0.005) << "contact " << k << " from the top";
    }
    // Nothing moved sideways.
    for (std::size_t i = 0; i < q.n_owned; ++i) {
        EXPECT_EQ(q.position[i].x, 0.0);
        EXPECT_EQ(q.position[i].y, 0.0);
    }
}
