// Loads that change with time (engine/loads.cpp): walls that move, the affine deformation of
// the periodic cell, and their place in a saved state.
#include "engine/setup.hpp"
#include "engine/simulation.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <sstream>
#include <vector>

using namespace dem::engine;

namespace {

SimulationConfig no_gravity() {
    SimulationConfig cfg;
    cfg.contact.k_n = 1e5;
    cfg.contact.k_t = 4e4;
    cfg.contact.mu = 0.5;
    cfg.contact.gamma_n = 50;
    cfg.contact.gamma_t = 2;
    cfg.gravity = {0, 0, 0};
    cfg.dt = 2e-4;
    return cfg;
}

} // namespace

TEST(MovingWall, AWallFromBeyondTheSkinIsListedWhenItArrives) {
    // A free sphere 2 d above a floor that rises at 1 d per unit time: far outside the skin at
    // the start, the floor must reach it and push it up, not pass through it.
    SimulationConfig cfg = no_gravity();
    Particles p;
    p.add(0, {0, 0, 2.5}, 1.0, false);
    Simulation sim(std::move(p), cfg);
    const std::size_t floor = sim.add_wall(plane_wall({0, 0, 0}, {0, 0, 1}));
    sim.set_wall_velocity(floor, {0, 0, 1});
    sim.run_steps(20000); // 4 time units: the floor has risen to z = 4
    EXPECT_NEAR(sim.config().walls[floor].point.z, 4, 1e-9);
    const Particles& q = sim.particles();
    EXPECT_GT(q.position[0].z, 4.4); // above the floor, not through it
    EXPECT_GT(q.velocity[0].z, 0.9); // carried (or thrown) upward
}

TEST(MovingWall, ItsVelocityEntersTheContactsRelativeVelocity) {
    // A sphere pressed on a floor that slides along x: friction drags it along +x.
    SimulationConfig cfg = no_gravity();
    cfg.gravity = {0, 0, -1};
    Particles p;
    p.add(0, {0, 0, 0.499}, 1.0, false);
    Simulation sim(std::move(p), cfg);
    const std::size_t floor = sim.add_wall(plane_wall({0, 0, 0}, {0, 0, 1}));
    sim.run_steps(5000);
    EXPECT_NEAR(sim.particles().velocity[0].x, 0, 1e-12);
    sim.set_wall_velocity(floor, {0.5, 0, 0});
    sim.run_steps(5000);
    EXPECT_GT(sim.particles().velocity[0].x, 0.1);
    EXPECT_LT(sim.particles().velocity[0].x, 0.5 + 1e-9);
}

namespace {

// Spheres on a cubic lattice of spacing 1.5 d (no contacts) in a periodic cell.
Simulation loose_cell() {
    SimulationConfig cfg = no_gravity();
    cfg.domain = {{0, 0, 0}, {6, 6, 6}, {true, true, true}};
    Particles p;
    std::int64_t id = 0;
    for (int i = 0; i < 4; ++i)
        for (int j = 0; j < 4; ++j)
            for (int k = 0; k < 4; ++k)
                p.add(id++, {0.75 + 1.5 * i, 0.75 + 1.5 * j, 0.75 + 1.5 * k}, 1.0, false);
    p.velocity[5] = {0.01, 0, 0}; // a peculiar velocity, kept by the deformation
    return Simulation(std::move(p), cfg);
}

} // namespace

TEST(CellDeformation, ScalesTheCellAndTheCentresAffinelyAndKeepsVelocities) {
    Simulation sim = loose_cell();
    std::vector<Vec3> before(sim.particles().n_owned); // by id (the engine reorders spheres)
    for (std::size_t i = 0; i < before.size(); ++i)
        before[static_cast<std::size_t>(sim.particles().id[i])] = sim.particles().position[i];
    const double rate = -0.01;
    sim.set_cell_strain_rate({rate, rate, rate});
    const int steps = 5000;
    sim.run_steps(steps);
    const double s = std::exp(rate * steps * sim.config().dt);
    EXPECT_NEAR(sim.config().domain.length().x, 6 * s, 1e-12);
    EXPECT_NEAR(sim.config().domain.length().z, 6 * s, 1e-12);
    const Particles& p = sim.particles();
    for (std::size_t i = 0; i < p.n_owned; ++i) {
        const auto id = static_cast<std::size_t>(p.id[i]);
        const Vec3 expected = s * before[id];
        if (id == 5) // it also drifted with its own velocity, scaled as it went
            continue;
        const Vec3 unwrapped = p.position[i] + p.wrap_offset[i];
        EXPECT_NEAR(unwrapped.x, expected.x, 1e-9);
        EXPECT_NEAR(unwrapped.y, expected.y, 1e-9);
        EXPECT_NEAR(unwrapped.z, expected.z, 1e-9);
        EXPECT_EQ(p.velocity[i].x, 0);
    }
    // Only a periodic axis can deform (a walled one would need its walls moved too).
    BoxContainer walled;
    walled.lo = {0, 0, 0};
    walled.hi = {6, 6, 6};
    SimulationConfig cfg = no_gravity();
    cfg.domain = make_domain(walled);
    Particles q;
    q.add(0, {3, 3, 3}, 1.0, false);
    Simulation closed(std::move(q), cfg);
    EXPECT_THROW(closed.set_cell_strain_rate({-0.01, 0, 0}), std::invalid_argument);
}

TEST(Loads, ASavedStateCarriesThemAndContinuesBitForBit) {
    // A cell under compression, run straight or through a save and a restore halfway: the same
    // bits at the end.
    const auto run = [](bool through_state) {
        Simulation a = loose_cell();
        a.set_cell_strain_rate({-0.05, -0.05, -0.05});
        a.run_steps(3000);
        if (through_state) {
            std::stringstream saved;
            a.save_state(saved);
            Simulation b = loose_cell(); // as built from the spec, then restored
            b.restore_state(saved);
            b.run_steps(3000);
            return b.particles();
        }
        a.run_steps(3000);
        return a.particles();
    };
    const Particles x = run(false), y = run(true);
    ASSERT_EQ(x.n_owned, y.n_owned);
    for (std::size_t i = 0; i < x.n_owned; ++i) {
        EXPECT_EQ(x.position[i].x, y.position[i].x);
        EXPECT_EQ(x.position[i].y, y.position[i].y);
        EXPECT_EQ(x.velocity[i].z, y.velocity[i].z);
    }

    // A moving wall: its point and velocity come back with the state.
    SimulationConfig cfg = no_gravity();
    Particles p;
    p.add(0, {0, 0, 2.5}, 1.0, false);
    Simulation w(std::move(p), cfg);
    w.set_wall_velocity(w.add_wall(plane_wall({0, 0, 0}, {0, 0, 1})), {0, 0, 1});
    w.run_steps(7000);
    std::stringstream saved;
    w.save_state(saved);
    Particles fresh;
    fresh.add(0, {0, 0, 2.5}, 1.0, false);
    Simulation r(std::move(fresh), cfg);
    r.restore_state(saved);
    ASSERT_EQ(r.config().walls.size(), 1u);
    EXPECT_EQ(r.config().walls[0].point.z, w.config().walls[0].point.z);
    w.run_steps(7000);
    r.run_steps(7000);
    EXPECT_EQ(r.particles().position[0].z, w.particles().position[0].z);
    EXPECT_EQ(r.particles().velocity[0].z, w.particles().velocity[0].z);
}
