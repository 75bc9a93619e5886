// A sphere on an incline of angle theta (gravity tilted against a flat plane).
// Rolling without slipping: m a = m g sin(theta) - F, I alpha = F R, a = alpha R with
// I = 2/5 m R^2 gives a = (5/7) g sin(theta) and needs F = (2/7) m g sin(theta) <= mu m g
// cos(theta), i.e. tan(theta) <= (7/2) mu. Above that the sphere slides with a = g (sin(theta) - mu
// cos(theta)).
#include "engine/protocol/relax.hpp"
#include "engine/simulation.hpp"

#include <gtest/gtest.h>

#include <cmath>

using namespace dem::engine;

namespace {

constexpr double pi = 3.14159265358979323846;

SimulationConfig incline_config(double theta, double mu) {
    SimulationConfig cfg;
    cfg.contact.k_n = 1e5;
    cfg.contact.k_t = 0.4e5;
    cfg.contact.mu = mu;
    cfg.contact.gamma_n = 50;
    cfg.contact.gamma_t = 2;
    cfg.gravity = {std::sin(theta), 0, -std::cos(theta)};
    cfg.walls = {plane_wall({0, 0, 0}, {0, 0, 1})};
    cfg.dt = 2e-4;
    return cfg;
}

// Acceleration along the slope from a least-squares fit of v_x(t) over t in [1, 3].
double slope_acceleration(double theta, double mu, double* slip = nullptr) {
    SimulationConfig cfg = incline_config(theta, mu);
    const double xi0 = std::pow(std::cos(theta) / cfg.contact.k_n, 2.0 / 3.0);
    Particles p;
    p.add(0, {0, 0, 0.5 - xi0}, 1.0, false);
    Simulation sim(std::move(p), cfg);
    double st = 0, sv = 0, stt = 0, stv = 0;
    int n = 0;
    while (sim.time() < 3.0) {
        sim.step();
        if (sim.time() < 1.0)
            continue;
        const double t = sim.time(), v = sim.particles().velocity[0].x;
        st += t;
        sv += v;
        stt += t * t;
        stv += t * v;
        ++n;
    }
    const auto& q = sim.particles();
    if (slip) // contact point speed relative to the centre speed
        *slip = (q.velocity[0].x - 0.5 * q.angular_velocity[0].y) / q.velocity[0].x;
    return (n * stv - st * sv) / (n * stt - st * st);
}

} // namespace

TEST(Incline, RollsWithoutSlippingBelowThreshold) {
    for (double deg : {10.0, 25.0, 45.0}) {
        const double theta = deg * pi / 180;
        double slip = 1;
        const double a = slope_acceleration(theta, 0.4, &slip);
        EXPECT_NEAR(a / (5.0 / 7.0 * std::sin(theta)), 1.0, 0.01) << deg << " degrees";
        EXPECT_LT(std::abs(slip), 1e-3) << deg << " degrees";
    }
}

TEST(Incline, SlidesAboveThreshold) {
    for (double deg : {60.0, 70.0}) {
        const double theta = deg * pi / 180;
        double slip = 0;
        const double a = slope_acceleration(theta, 0.4, &slip);
        EXPECT_NEAR(a / (std::sin(theta) - 0.4 * std::cos(theta)), 1.0, 0.01) << deg;
        EXPECT_GT(slip, 0.1) << deg << " degrees: the contact point must slip";
    }
}

TEST(Incline, SpringHistorySurvivesRebuilds) {
    // Rolling needs the spring: if a rebuild dropped the history, the forced-rebuild run would
    // lose its grip. Both runs must agree to rounding.
    const double theta = 25 * pi / 180;
    auto run = [&](bool rebuild_every_step) {
        SimulationConfig cfg = incline_config(theta, 0.4);
        Particles p;
        const double xi0 = std::pow(std::cos(theta) / cfg.contact.k_n, 2.0 / 3.0);
        p.add(0, {0, 0, 0.5 - xi0}, 1.0, false);
        p.add(1, {0, 1.5, 0.5 - xi0}, 1.0, false);
        p.add(2, {0, 1.5, 1.5 - xi0}, 1.0, false); // a stacked pair rolls too
        Simulation sim(std::move(p), cfg);
        for (int s = 0; s < 10000; ++s) {
            if (rebuild_every_step)
                sim.force_rebuild_next_step();
            sim.step();
        }
        std::vector<Vec3> x(3);
        for (std::size_t i = 0; i < 3; ++i)
            x[sim.particles().id[i]] = sim.particles().position[i];
        return std::make_pair(x, sim.neighbours().builds);
    };
    const auto [a, builds_a] = run(false);
    const auto [b, builds_b] = run(true);
    EXPECT_GT(builds_b, 9000);
    EXPECT_LT(builds_a, 100);
    for (int i = 0; i < 3; ++i)
        EXPECT_LT(norm(a[i] - b[i]), 1e-10) << "sphere " << i;
}
