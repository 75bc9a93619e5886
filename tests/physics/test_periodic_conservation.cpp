// Conservation in a fully periodic box of undamped, frictionless spheres: total energy
// (kinetic + Hertz elastic, 2/5 k_n xi^{5/2} per contact) is conserved by velocity Verlet up to
// its O(dt^2) error, total momentum exactly (to rounding, Newton's third law holds per pair), and
// the dynamics is invariant under translation of the whole system through the periodic box.
#include "engine/setup.hpp"
#include "engine/simulation.hpp"
#include "engine/timestep.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

using namespace dem::engine;

namespace {

constexpr double box_length = 10.0;

struct Gas {
    std::vector<Vec3> x, v;
};

// 300 unit spheres at random non-overlapping places (volume fraction 0.16), random velocities
// plus a common drift so that the total momentum is not zero.
Gas make_gas() {
    std::mt19937_64 rng(42);
    std::uniform_real_distribution<double> u(0, box_length), w(-1, 1);
    Gas g;
    while (g.x.size() < 300) {
        const Vec3 c{u(rng), u(rng), u(rng)};
        bool ok = true;
        for (const Vec3& o : g.x) {
            Vec3 d = c - o;
            for (int a = 0; a < 3; ++a)
                d[a] -= box_length * std::round(d[a] / box_length);
            ok = ok && norm(d) > 1.05;
        }
        if (ok)
            g.x.push_back(c);
    }
    for (std::size_t i = 0; i < g.x.size(); ++i)
        g.v.push_back(Vec3{w(rng), w(rng), w(rng)} + Vec3{0.3, 0.1, -0.2});
    return g;
}

Simulation make_sim(const Gas& g, const Vec3& translate, double dt, int threads = 0) {
    BoxContainer box;
    box.lo = {0, 0, 0};
    box.hi = {box_length, box_length, box_length};
    box.periodic = {true, true, true};
    Particles p;
    for (std::size_t i = 0; i < g.x.size(); ++i) {
        Vec3 x = g.x[i] + translate;
        for (int a = 0; a < 3; ++a)
            x[a] -= box_length * std::floor(x[a] / box_length);
        p.add(static_cast<std::int64_t>(i), x, 1.0, false);
        p.velocity.back() = g.v[i];
    }
    SimulationConfig cfg;
    cfg.contact.k_n = 1e5;
    cfg.contact.k_t = 0;
    cfg.contact.mu = 0;
    cfg.contact.gamma_n = 0;
    cfg.contact.gamma_t = 0;
    cfg.gravity = {0, 0, 0};
    cfg.domain = make_domain(box);
    cfg.walls = make_walls(box);
    cfg.dt = dt;
    cfg.threads = threads;
    return Simulation(std::move(p), cfg);
}

double default_dt(const Gas& g) {
    Simulation probe = make_sim(g, {}, 1e-3);
    const auto& c = probe.config();
    return default_time_step(time_step_inputs(probe.particles(), c.contact, c.gravity));
}

double total_energy(const Simulation& s) {
    const auto& p = s.particles();
    double e = s.normal_elastic_energy();
    for (std::size_t i = 0; i < p.n_owned; ++i)
        e += 0.5 * p.mass[i] * norm2(p.velocity[i]) +
             0.5 / p.inv_inertia[i] * norm2(p.angular_velocity[i]);
    return e;
}

Vec3 total_momentum(const Simulation& s) {
    const auto& p = s.particles();
    Vec3 m{};
    for (std::size_t i = 0; i < p.n_owned; ++i)
        m += p.mass[i] * p.velocity[i];
    return m;
}

} // namespace

TEST(PeriodicBox, EnergyAndMomentumConserved) {
    const Gas g = make_gas();
    const double dt = default_dt(g);
    Simulation sim = make_sim(g, {}, dt);
    const double e0 = total_energy(sim);
    const Vec3 p0 = total_momentum(sim);
    double worst_e = 0, worst_p = 0;
    int contacts_seen = 0;
    for (int s = 1; s <= 100000; ++s) {
        sim.step();
        if (s % 100 == 0) {
            worst_e = std::max(worst_e, std::abs(total_energy(sim) - e0) / e0);
            worst_p = std::max(worst_p, norm(total_momentum(sim) - p0) / norm(p0));
            if (sim.max_overlap_fraction() > 0)
                ++contacts_seen;
        }
    }
    EXPECT_GT(contacts_seen, 100) << "the gas must collide for the test to mean anything";
    EXPECT_LT(worst_e, 1e-4) << "dt = " << dt;
    EXPECT_LT(worst_p, 1e-12);
    std::cout << "dt " << dt << " energy drift " << worst_e << " momentum " << worst_p << "\n";
}

TEST(PeriodicBox, TranslationInvariance) {
    const Gas g = make_gas();
    const double dt = default_dt(g);
    const Vec3 shift{3.7131, -8.2213, 5.5};
    Simulation a = make_sim(g, {}, dt);
    Simulation b = make_sim(g, shift, dt);
    for (int s = 0; s < 1000; ++s) {
        a.step();
        b.step();
    }
    std::vector<Vec3> xa(g.x.size()), xb(g.x.size());
    for (std::size_t i = 0; i < a.particles().n_owned; ++i)
        xa[a.particles().id[i]] = a.particles().position[i];
    for (std::size_t i = 0; i < b.particles().n_owned; ++i)
        xb[b.particles().id[i]] = b.particles().position[i];
    double worst = 0;
    for (std::size_t i = 0; i < g.x.size(); ++i) {
        Vec3 d = xb[i] - shift - xa[i];
        for (int k = 0; k < 3; ++k)
            d[k] -= box_length * std::round(d[k] / box_length);
        worst = std::max(worst, norm(d));
    }
    EXPECT_LT(worst, 1e-9);
    // And the spheres really crossed the box faces.
    double travelled = 0;
    for (std::size_t i = 0; i < a.particles().n_owned; ++i)
        travelled = std::max(travelled, norm(a.particles().wrap_offset[i]));
    EXPECT_GT(travelled, 0.0);
}
