// Binary collisions against the analytic Hertz solution and the damping's exact scaling.
//
// Undamped head-on impact at relative speed v, effective mass m_eff, force F = k_n xi^{3/2}:
// energy conservation, m_eff v^2 / 2 = m_eff xi'^2 / 2 + (2/5) k_n xi^{5/2}, gives the maximum
// overlap xi_max = (5 m_eff v^2 / (4 k_n))^{2/5}; the duration is twice the time to reach it,
// t_c = 2 (xi_max / v) int_0^1 du / sqrt(1 - u^{5/2}) = 2.9432 xi_max / v
// (the integral is (2/5) B(2/5, 1/2) = 1.47159).
#include "engine/restitution.hpp"
#include "engine/simulation.hpp"

#include <gtest/gtest.h>

#include <cmath>

using namespace dem::engine;

namespace {

struct CollisionResult {
    double duration = 0;    // s, interpolated at the contact's start and end
    double max_overlap = 0; // d
    double restitution = 0; // |v_rel after| / v_rel before
};

// Two unit spheres approaching along x at relative speed v, no gravity, no walls.
CollisionResult collide(double v, double gamma_n, double dt_fraction = 1e-3) {
    ContactParams cp;
    cp.k_n = 1e5;
    cp.k_t = 0.4e5;
    cp.mu = 0.4;
    cp.gamma_n = gamma_n;
    cp.gamma_t = 0;
    const double m_eff = 0.5;
    const double t_c =
        hertz_contact_time_at_overlap(hertz_max_overlap(v, cp.k_n, m_eff), cp.k_n, m_eff);
    SimulationConfig cfg;
    cfg.contact = cp;
    cfg.gravity = {0, 0, 0};
    cfg.dt = t_c * dt_fraction;
    cfg.neighbour.skin = 0.1;
    const double gap = 0.5 * v * cfg.dt * 10; // touch after about ten steps
    Particles p;
    p.add(0, {0, 0, 0}, 1.0, false);
    p.add(1, {1 + gap, 0, 0}, 1.0, false);
    p.velocity[0] = {0.5 * v, 0, 0};
    p.velocity[1] = {-0.5 * v, 0, 0};
    Simulation sim(std::move(p), cfg);

    CollisionResult r;
    auto overlap = [&] {
        const auto& q = sim.particles();
        return 1.0 - norm(q.position[0] - q.position[1]);
    };
    double prev = overlap(), t_start = -1;
    for (int s = 0; s < 100000; ++s) {
        sim.step();
        const double xi = overlap();
        r.max_overlap = std::max(r.max_overlap, xi);
        if (prev <= 0 && xi > 0)
            t_start = sim.time() - cfg.dt * xi / (xi - prev);
        if (prev > 0 && xi <= 0) {
            r.duration = sim.time() - cfg.dt * xi / (xi - prev) - t_start;
            break;
        }
        prev = xi;
    }
    // Run on a little so the (released) spheres fly apart freely.
    for (int s = 0; s < 5; ++s)
        sim.step();
    const auto& q = sim.particles();
    r.restitution = -(q.velocity[0].x - q.velocity[1].x) / v;
    return r;
}

} // namespace

TEST(HertzCollision, DurationAndMaxOverlapMatchTheory) {
    for (double v : {0.1, 1.0, 10.0}) {
        const CollisionResult r = collide(v, 0);
        const double xi_max = hertz_max_overlap(v, 1e5, 0.5);
        const double t_c = 2.9432 * xi_max / v;
        EXPECT_NEAR(r.max_overlap / xi_max, 1.0, 0.01) << "v = " << v;
        EXPECT_NEAR(r.duration / t_c, 1.0, 0.01) << "v = " << v;
        EXPECT_NEAR(r.restitution, 1.0, 1e-3) << "undamped, v = " << v;
    }
}

TEST(HertzCollision, RestitutionDependsOnTheScalingGroupOnly) {
    // beta = gamma_n m_eff^{-2/5} k_n^{-3/5} v^{1/5}: halving gamma_n and multiplying v by
    // 2^5 = 32 leaves beta, and so e, unchanged.
    for (double gamma_n : {20.0, 50.0, 200.0}) {
        const double e1 = collide(0.3, gamma_n).restitution;
        const double e2 = collide(0.3 * 32, gamma_n / 2).restitution;
        EXPECT_NEAR(e2 / e1, 1.0, 0.005) << "gamma_n = " << gamma_n;
        EXPECT_LT(e1, 0.99);
    }
}

TEST(HertzCollision, DissipationGrowsWithImpactSpeed) {
    // With xi^{1/2} damping 1 - e grows like v^{1/5} (for small beta); xi^{1/4} damping would
    // make it constant.
    const double gamma_n = 50;
    const double e_slow = collide(0.1, gamma_n).restitution;
    const double e_mid = collide(1.0, gamma_n).restitution;
    const double e_fast = collide(10.0, gamma_n).restitution;
    EXPECT_GT(e_slow, e_mid);
    EXPECT_GT(e_mid, e_fast);
    // Each decade of speed multiplies beta by 10^{1/5} = 1.585, and 1 - e roughly with it.
    const double ratio = (1 - e_fast) / (1 - e_mid);
    EXPECT_GT(ratio, 1.3);
    EXPECT_LT(ratio, 1.7);
    // The simulated e agrees with the solver of the dimensionless equation.
    EXPECT_NEAR(e_mid / restitution_coefficient(gamma_n, 1.0, 1e5, 0.5), 1.0, 0.003);
}

TEST(HertzCollision, SolvedDampingGivesTheRequestedRestitution) {
    for (double e : {0.3, 0.7, 0.9}) {
        for (double v : {0.5, 2.0}) {
            const double gamma_n = gamma_n_for_restitution(e, v, 1e5, 0.5);
            EXPECT_NEAR(collide(v, gamma_n).restitution / e, 1.0, 0.01)
                << "e = " << e << " v = " << v;
        }
    }
    EXPECT_EQ(gamma_n_for_restitution(1.0, 1.0, 1e5, 0.5), 0.0);
    EXPECT_THROW(gamma_n_for_restitution(0.0, 1.0, 1e5, 0.5), std::invalid_argument);
}
