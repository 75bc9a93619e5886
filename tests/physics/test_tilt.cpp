// The tilt stage (engine/protocol/tilt.hpp) on a case with a known answer: a sphere resting in
// the pocket of three touching fixed spheres (centres an equilateral triangle of side d). Its
// contact normals span a cone about the vertical; it stays while -g lies inside that cone
// (friction adds no static equilibrium: nothing resists rolling), so it leaves when gravity has
// turned by the angle between the vertical and the cone's boundary:
//   toward an edge (a face of the cone, the plane through the sphere and two supports):
//     arctan(d/(2 sqrt 3) / (d sqrt(2/3))) = arctan(1/(2 sqrt 2)) = 19.47 degrees;
//   toward a vertex (an edge of the cone, the normal of one support):
//     arctan(d/sqrt 3 / (d sqrt(2/3))) = arctan(1/sqrt 2) = 35.26 degrees.
#include "engine/protocol/tilt.hpp"
#include "engine/protocol/relax.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

using namespace dem::engine;

namespace {

constexpr double pi = 3.14159265358979323846;

// The pocket with the downhill direction (+y for a tilt about +x from -z) toward a vertex of
// the triangle, or toward the middle of an edge.
Simulation pocket(bool toward_vertex, double mu) {
    SimulationConfig cfg;
    cfg.contact.k_n = 1e5;
    cfg.contact.k_t = 0.4e5;
    cfg.contact.mu = mu;
    cfg.contact.gamma_n = 50;
    cfg.contact.gamma_t = 2;
    cfg.gravity = {0, 0, -1};
    cfg.dt = 5e-4;
    Particles p;
    const double r = 1 / std::sqrt(3.0); // centroid to vertex
    const double first = toward_vertex ? 90.0 : -90.0;
    for (int k = 0; k < 3; ++k) {
        const double a = (first + 120.0 * k) * pi / 180;
        p.add(k, {r * std::cos(a), r * std::sin(a), 0}, 1.0, true);
    }
    p.add(3, {0, 0, std::sqrt(2.0 / 3.0)}, 1.0, false);
    return Simulation(std::move(p), cfg);
}

// Settles the sphere in the pocket, then tilts about +x until it rolls out.
TiltResult tilt_out(Simulation& sim, TiltState& state, double rate) {
    RunControls settle;
    settle.max_steps = 200000;
    settle.stop = StopCriteria{1e-14, std::nullopt, std::nullopt, 100, 10};
    const RelaxationResult r = relax(sim, settle, {}, 1.0);
    EXPECT_EQ(r.reason, StopReason::converged);
    TiltSettings t;
    t.axis = {1, 0, 0};
    t.rate = rate;
    t.max_angle = 60;
    t.avalanche_kinetic_energy = 1e-6;
    t.precursor_kinetic_energy = 1e-9;
    t.after_avalanche = 1;
    RunControls c;
    c.max_steps = sim.step_count() + 2'000'000;
    c.stop.reset();
    c.sample_every = 20;
    state = begin_tilt(sim);
    return tilt(sim, t, c, state, {}, 1.0);
}

} // namespace

TEST(Tilt, GravityTurnsAboutTheAxisByTheRightHandRule) {
    const Vec3 g = turned_gravity({0, 0, -1}, {1, 0, 0}, 30);
    EXPECT_NEAR(g.x, 0, 1e-15);
    EXPECT_NEAR(g.y, 0.5, 1e-15); // x cross (-z) = +y: gravity leans toward +y
    EXPECT_NEAR(g.z, -std::sqrt(3.0) / 2, 1e-15);
    EXPECT_NEAR(norm(turned_gravity({0, 0, -2}, {0, 3, 0}, 77)), 2, 1e-14);
    TiltSettings s;
    s.rate = 0.5;
    s.max_angle = 10;
    EXPECT_DOUBLE_EQ(tilt_angle(s, 4, 10), 3);
    EXPECT_DOUBLE_EQ(tilt_angle(s, 4, 100), 10);
}

TEST(Tilt, PocketSphereRollsOutTowardAnEdgeAt19Point47Degrees) {
    const double expected = std::atan(1 / (2 * std::sqrt(2.0))) * 180 / pi;
    for (const double mu : {0.1, 0.4, 1.0}) {
        Simulation sim = pocket(false, mu);
        TiltState state;
        const TiltResult r = tilt_out(sim, state, 0.25);
        EXPECT_EQ(r.stop_reason, "avalanche") << "mu " << mu;
        ASSERT_TRUE(state.avalanche_angle) << "mu " << mu;
        EXPECT_NEAR(*state.avalanche_angle, expected, 1.0) << "mu " << mu;
        std::printf("edge, mu %.1f: avalanche at %.3f degrees (expected %.3f)\n", mu,
                    *state.avalanche_angle, expected);
        // It is leaving toward the downhill edge (+y), between the two supports there.
        const Particles& q = sim.particles();
        for (std::size_t i = 0; i < q.n_owned; ++i) {
            if (!q.fixed[i]) {
                EXPECT_GT(q.position[i].y, 0) << "mu " << mu;
                EXPECT_GT(q.velocity[i].y, 0) << "mu " << mu;
                EXPECT_NEAR(q.velocity[i].x, 0, 1e-9) << "mu " << mu;
            }
        }
    }
}

TEST(Tilt, PocketSphereRollsOutTowardAVertexAt35Point26Degrees) {
    const double expected = std::atan(1 / std::sqrt(2.0)) * 180 / pi;
    for (const double mu : {0.1, 0.4, 1.0}) {
        Simulation sim = pocket(true, mu);
        TiltState state;
        const TiltResult r = tilt_out(sim, state, 0.25);
        EXPECT_EQ(r.stop_reason, "avalanche") << "mu " << mu;
        ASSERT_TRUE(state.avalanche_angle) << "mu " << mu;
        EXPECT_NEAR(*state.avalanche_angle, expected, 1.0) << "mu " << mu;
        std::printf("vertex, mu %.1f: avalanche at %.3f degrees (expected %.3f)\n", mu,
                    *state.avalanche_angle, expected);
    }
}

TEST(Tilt, WithoutAnAvalancheTheStageEndsAtTheLargestAngle) {
    Simulation sim = pocket(true, 0.4);
    TiltState state;
    RunControls settle;
    settle.stop = StopCriteria{1e-14, std::nullopt, std::nullopt, 100, 10};
    relax(sim, settle, {}, 1.0);
    TiltSettings t;
    t.rate = 2;
    t.max_angle = 10; // well inside the pocket's 35 degrees
    RunControls c;
    c.stop.reset();
    c.sample_every = 50;
    state = begin_tilt(sim);
    const TiltResult r = tilt(sim, t, c, state, {}, 1.0);
    EXPECT_EQ(r.stop_reason, "max_angle");
    EXPECT_FALSE(state.avalanche_angle);
    EXPECT_NEAR(r.last.angle, 10, 1e-12);
    const Vec3 g = sim.config().gravity;
    EXPECT_NEAR(std::atan2(g.y, -g.z) * 180 / pi, 10, 1e-9);
    EXPECT_TRUE(state.precursors.empty());
}
