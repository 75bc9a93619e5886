// The compress stage (engine/protocol/compress.hpp) on cases with known answers.
//
// Isotropic: an FCC lattice at contact (nearest neighbours at d) in a periodic cell, no gravity,
// compressed affinely to engineering strain eps. Every contact has overlap eps d and Hertz force
// k_n eps^{3/2}; each sphere has 12 contacts, and the Love-Weber pressure over the cell,
// p = (1/V) sum_c f_c . l_c / 3 with 6 contacts a sphere, l = (1 - eps) d and a volume per
// sphere of (1 - eps)^3 d^3 / sqrt 2, is p = 2 sqrt(2) k_n eps^{3/2} (1 - eps)^{-2} (the affine
// Hertz result; Makse et al.). By symmetry every sphere stays where the affine flow puts it.
//
// Piston: a column of spheres in a box of their width under gravity; at rest under a piston
// that holds stress sigma over area A, the contact below the k-th sphere from the top carries
// sigma A + k m g (m = d^3 = 1 for d = 1).
#include "engine/protocol/compress.hpp"
#include "engine/protocol/relax.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

using namespace dem::engine;

namespace {

constexpr double k_n = 1e5;

double affine_hertz_pressure(double eps) {
    return 2 * std::sqrt(2.0) * k_n * std::pow(eps, 1.5) / ((1 - eps) * (1 - eps));
}

ContactParams params() {
    ContactParams c;
    c.k_n = k_n;
    c.k_t = 0.4 * k_n;
    c.mu = 0.4;
    c.gamma_n = 50;
    c.gamma_t = 2;
    return c;
}

// n^3 cubic cells of FCC, lattice constant sqrt(2) d: nearest neighbours exactly at d.
Simulation fcc_cell(int n) {
    const double a = std::sqrt(2.0);
    const double l = n * a;
    SimulationConfig cfg;
    cfg.contact = params();
    cfg.gravity = {0, 0, 0};
    cfg.dt = 2e-4;
    cfg.domain = {{0, 0, 0}, {l, l, l}, {true, true, true}};
    Particles p;
    const Vec3 basis[4] = {{0, 0, 0}, {0.5, 0.5, 0}, {0.5, 0, 0.5}, {0, 0.5, 0.5}};
    std::int64_t id = 0;
    for (int i = 0; i < n; ++i)
        for (int j = 0; j < n; ++j)
            for (int k = 0; k < n; ++k)
                for (const Vec3& b : basis)
                    p.add(id++, {(i + b.x + 0.25) * a, (j + b.y + 0.25) * a, (k + b.z + 0.25) * a},
                          1.0, false);
    return Simulation(std::move(p), cfg);
}

RunControls hold_controls(std::int64_t max_steps) {
    RunControls c;
    c.max_steps = max_steps;
    c.stop = StopCriteria{1e-12, std::nullopt, std::nullopt, 100, 5};
    c.sample_every = 20;
    return c;
}

struct CompressRun {
    CompressResult result;
    CompressState state;
    std::vector<CompressSample> samples;
};

CompressRun run_compress(Simulation& sim, CompressSettings s, const Container& container,
                         const RunControls& controls) {
    CompressRun run;
    s.container = container;
    run.state = begin_compress(sim, s);
    CompressCallbacks cb;
    cb.on_sample = [&](const CompressSample& c) { run.samples.push_back(c); };
    run.result = compress(sim, s, controls, run.state, {}, 1.0, cb);
    return run;
}

BoxContainer periodic_box(const Simulation& sim) {
    BoxContainer b;
    b.lo = sim.config().domain.lo;
    b.hi = sim.config().domain.hi;
    b.periodic = {true, true, true};
    return b;
}

} // namespace

TEST(CompressIsotropic, FccPressureIsTheAffineHertzResult) {
    Simulation sim = fcc_cell(3);
    CompressSettings s;
    s.mode = CompressSettings::Mode::isotropic;
    s.strain_rate = 2e-3;
    s.target_strain = 0.005;
    const CompressRun run = run_compress(sim, s, periodic_box(sim), hold_controls(200000));
    ASSERT_EQ(run.result.reason, StopReason::converged) << run.result.message;
    EXPECT_EQ(run.result.stop_reason, "held");
    int checked = 0;
    for (const CompressSample& c : run.samples) {
        if (c.strain < 0.001 || c.strain > 0.005 + 1e-9)
            continue;
        const double expected = affine_hertz_pressure(c.strain);
        EXPECT_NEAR(c.stress, expected, 0.01 * expected) << "at strain " << c.strain;
        // Isotropic: the three normal stresses equal, no shear.
        EXPECT_NEAR(c.stress_tensor[0], c.stress_tensor[2], 1e-6 * expected);
        EXPECT_NEAR(c.stress_tensor[3], 0, 1e-6 * expected);
        ++checked;
    }
    EXPECT_GT(checked, 50);
    // The target is met exactly (the last chunk takes the strain left) and held.
    EXPECT_NEAR(run.result.last.strain, 0.005, 1e-9);
    ASSERT_TRUE(run.state.strain_at_target.has_value());
    // d p / d eps of the affine result at 0.005.
    const double e = 0.005;
    const double slope = 2 * std::sqrt(2.0) * k_n *
                         (1.5 * std::sqrt(e) / ((1 - e) * (1 - e)) +
                          2 * std::pow(e, 1.5) / ((1 - e) * (1 - e) * (1 - e)));
    const std::optional<double> m = tangent_modulus(run.state);
    ASSERT_TRUE(m.has_value());
    EXPECT_NEAR(*m, slope, 0.02 * slope);
    // Packing fraction of FCC, pi / (3 sqrt 2), over (1 - eps)^3.
    const double phi = 3.14159265358979323846 / (3 * std::sqrt(2.0)) / std::pow(1 - e, 3);
    EXPECT_NEAR(run.result.last.packing_fraction, phi, 1e-9);
    EXPECT_NEAR(run.result.last.contact_number, 12, 1e-12);
}

TEST(CompressIsotropic, ServoHoldsTheTargetPressureWithoutOvershootAndUnloads) {
    Simulation sim = fcc_cell(3);
    CompressSettings s;
    s.mode = CompressSettings::Mode::isotropic;
    s.strain_rate = 2e-3;
    s.target_stress = affine_hertz_pressure(0.003);
    s.unload = true;
    const CompressRun run = run_compress(sim, s, periodic_box(sim), hold_controls(400000));
    ASSERT_EQ(run.result.reason, StopReason::converged) << run.result.message;
    EXPECT_EQ(run.result.stop_reason, "unloaded");
    double peak = 0;
    for (const CompressSample& c : run.samples)
        peak = std::max(peak, c.stress);
    EXPECT_LE(peak, 1.01 * *s.target_stress);
    ASSERT_TRUE(run.state.loaded_stress && run.state.loaded_strain);
    EXPECT_NEAR(*run.state.loaded_stress, *s.target_stress, 0.01 * *s.target_stress);
    EXPECT_NEAR(*run.state.loaded_strain, 0.003, 0.0001);
    // An elastic lattice unloads to zero stress where it started.
    ASSERT_TRUE(run.state.residual_strain.has_value());
    EXPECT_NEAR(*run.state.residual_strain, 0, 1e-5);
}

namespace {

// A column of n spheres of diameter 1 in a box exactly as wide, on its floor, under gravity.
Simulation column(int n, BoxContainer& box) {
    box.lo = {-0.5, -0.5, 0};
    box.hi = {0.5, 0.5, 3.0 * n};
    box.periodic = {false, false, false};
    SimulationConfig cfg;
    cfg.contact = params();
    // A quarter of critical damping at the column's overlaps: a chain of five spheres with
    // gamma_n 50 rings for hundreds of time units (it bounces apart, undamped in the air).
    cfg.contact.gamma_n = 1000;
    cfg.gravity = {0, 0, -1};
    cfg.dt = 2e-4;
    cfg.domain = make_domain(box);
    cfg.walls = make_walls(box);
    Particles p;
    for (int k = 0; k < n; ++k)
        p.add(k, {0, 0, 0.5 + k}, 1.0, false);
    return Simulation(std::move(p), cfg);
}

} // namespace

TEST(CompressPiston, EachContactCarriesThePistonForcePlusTheWeightAbove) {
    constexpr int n = 5;
    BoxContainer box;
    Simulation sim = column(n, box);
    RunControls settle = hold_controls(200000);
    const RelaxationResult settled = relax(sim, settle, {}, 1.0);
    ASSERT_EQ(settled.reason, StopReason::converged)
        << settled.message << ", kinetic energy " << settled.last.obs.kinetic_energy_per_sphere
        << " at step " << settled.steps;

    CompressSettings s;
    s.mode = CompressSettings::Mode::piston;
    s.strain_rate = 1e-3;
    s.target_stress = 20; // m g / d^2 over the 1 d^2 of the column: 20 m g
    RunControls c = hold_controls(sim.step_count() + 2'000'000);
    const CompressRun run = run_compress(sim, s, box, c);
    ASSERT_EQ(run.result.reason, StopReason::converged) << run.result.message;
    double peak = 0;
    for (const CompressSample& x : run.samples)
        peak = std::max(peak, x.stress);
    EXPECT_LE(peak, 1.01 * *s.target_stress);
    EXPECT_NEAR(run.result.last.stress, 20, 0.2);

    // The contacts from the top down: the piston's, then each pair, then the floor's.
    const ContactForceList f = sim.evaluate_contact_forces();
    const Particles& p = sim.particles();
    std::vector<double> below(n, 0); // force on sphere id k from the sphere or floor below it
    for (const PairContactForce& pc : f.pairs) {
        const bool first_above = p.position[pc.first].z > p.position[pc.second].z;
        const auto upper = static_cast<std::size_t>(p.id[first_above ? pc.first : pc.second]);
        below[upper] = first_above ? pc.force.z : -pc.force.z;
    }
    double piston = 0;
    for (const WallContactForce& wc : f.walls) {
        if (wc.wall == run.state.piston_wall)
            piston = -wc.force.z;
        else if (wc.force.z > 0)
            below[static_cast<std::size_t>(p.id[wc.sphere])] = wc.force.z;
    }
    const double load = run.result.last.stress * run.state.piston.area;
    EXPECT_NEAR(piston, load, 1e-9 * load);
    for (int k = 0; k < n; ++k) { // sphere id k has n - k spheres above it, itself included
        const double expected = load + (n - k);
        EXPECT_NEAR(below[static_cast<std::size_t>(k)], expected, 0.01 * expected)
            << "the contact below sphere " << k;
    }
    EXPECT_GT(run.result.last.strain, 0);
    // The packing fraction of the region under the piston: n spheres of pi/6 over 1 d^2 x H (the
    // top sphere's overlap with the piston, cut off, is below 1e-3 of its volume).
    const double h = sim.config().walls[run.state.piston_wall].point.z;
    EXPECT_NEAR(run.result.last.packing_fraction, n * 3.14159265358979323846 / 6 / h,
                1e-3 * run.result.last.packing_fraction);
}

TEST(CompressPiston, RefusesAContainerWithoutAnOpenTopAlongGravity) {
    CylinderContainer lid;
    lid.top = 10.0;
    EXPECT_THROW(piston_geometry(lid, {0, 0, -1}), std::invalid_argument);
    CylinderContainer open;
    open.radius = 2;
    EXPECT_NEAR(piston_geometry(open, {0, 0, -1}).area, 4 * 3.14159265358979323846, 1e-12);
    // Walls act on mobile spheres only: inside a fixed shell the piston bears on the core.
    CylinderContainer vessel;
    vessel.radius = 15.2;
    EXPECT_NEAR(piston_geometry(vessel, {0, 0, -1}, 4).area, 3.14159265358979323846 * 11.2 * 11.2,
                1e-9);
    BoxContainer walled;
    walled.lo = {0, 0, 0};
    walled.hi = {10, 12, 20};
    walled.periodic = {true, false, false};
    EXPECT_NEAR(piston_geometry(walled, {0, 0, -1}, 2).area, 10 * 8, 1e-12);
    EXPECT_THROW(piston_geometry(vessel, {0, 0, -1}, 16), std::invalid_argument);
    EXPECT_THROW(piston_geometry(open, {1, 0, -1}), std::invalid_argument);
    BoxContainer periodic_z;
    periodic_z.periodic = {false, false, true};
    EXPECT_THROW(piston_geometry(periodic_z, {0, 0, -1}), std::invalid_argument);
    EXPECT_THROW(piston_geometry(open, {0, 0, 0}), std::invalid_argument);
}
