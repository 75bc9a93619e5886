// The force loop's sums over pairs: every sphere (fixed ones included) gets gravity plus the
// terms of its pairs, Newton's third law holds, and the bits do not depend on the number of
// threads, also when the pair list is long enough to be split over threads (the lowest range
// touching a sphere adds to it directly, higher ranges queue their terms).
#include "engine/parallel.hpp"
#include "engine/simulation.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <sstream>

using namespace dem::engine;

namespace {

// A jittered simple cubic lattice of 22^3 unit spheres 0.995 apart (overlaps up to ~0.03), with
// random velocities and spins, the bottom two layers fixed: about 30k listed pairs, far above
// the parallel threshold.
Particles lattice() {
    constexpr int n = 22;
    std::mt19937_64 rng(7);
    std::uniform_real_distribution<double> jitter(-0.005, 0.005), u(-0.2, 0.2);
    Particles p;
    std::int64_t id = 0;
    for (int z = 0; z < n; ++z)
        for (int y = 0; y < n; ++y)
            for (int x = 0; x < n; ++x) {
                const Vec3 c{0.995 * x + jitter(rng), 0.995 * y + jitter(rng),
                             0.995 * z + jitter(rng)};
                p.add(id++, c, 1.0, z < 2);
                if (z >= 2) {
                    p.velocity.back() = {u(rng), u(rng), u(rng)};
                    p.angular_velocity.back() = {u(rng), u(rng), u(rng)};
                }
            }
    return p;
}

// A per-sphere quantity in global id order (the local order is the run's own).
std::vector<Vec3> by_id(const Particles& p, const std::vector<Vec3>& quantity) {
    std::vector<Vec3> out(p.n_owned);
    for (std::size_t i = 0; i < p.n_owned; ++i)
        out[static_cast<std::size_t>(p.id[i])] = quantity[i];
    return out;
}

// Every run's values equal the first run's, bit for bit.
void expect_same_bits(const std::vector<std::vector<Vec3>>& runs) {
    for (std::size_t r = 1; r < runs.size(); ++r)
        for (std::size_t i = 0; i < runs[0].size(); ++i)
            for (int a = 0; a < 3; ++a)
                ASSERT_EQ(runs[0][i][a], runs[r][i][a]) << "sphere " << i << ", run " << r;
}

// The lattice periodic along x and y (its spacing times its width), without gravity.
void make_lattice_periodic(SimulationConfig& cfg) {
    cfg.gravity = {};
    cfg.domain.lo = {-0.4975, -0.4975, -10};
    cfg.domain.hi = {-0.4975 + 22 * 0.995, -0.4975 + 22 * 0.995, 40};
    cfg.domain.periodic = {true, true, false};
}

Simulation make_sim(int threads) {
    SimulationConfig cfg;
    cfg.contact.tangential_damping = TangentialDamping::hertzian;
    cfg.threads = threads;
    return Simulation(lattice(), cfg);
}

} // namespace

TEST(ForceSum, ListIsLongEnoughToSplit) {
    const Simulation s = make_sim(1);
    EXPECT_GT(static_cast<std::ptrdiff_t>(s.neighbours().first.size()), parallel_threshold);
}

TEST(ForceSum, EverySphereSumsGravityAndItsPairs) {
    Simulation s = make_sim(2);
    for (int k = 0; k < 5; ++k)
        s.step();
    // Forces at the state as it is now; the evaluation of the same state (which reads the
    // springs this force computation advanced) gives each pair's term.
    s.compute_forces();
    const Particles& p = s.particles();
    const ContactForceList pairs = s.evaluate_contact_forces();
    ASSERT_GT(pairs.pairs.size(), 1000u);
    // Independent sums in a different order (long double), from the pair forces. The torques
    // follow from the tangential part: -R n x F_t = -R n x F (n x F_n = 0).
    std::vector<long double> f(3 * p.n_owned), t(3 * p.n_owned);
    for (std::size_t i = 0; i < p.n_owned; ++i)
        for (int a = 0; a < 3; ++a)
            f[3 * i + a] = p.mass[i] * s.config().gravity[a];
    double scale = 0;
    for (const PairContactForce& c : pairs.pairs) {
        const std::size_t i = c.first, j = p.owner_of(c.second);
        const Vec3 n = (1.0 / norm(p.position[c.first] - p.position[c.second])) *
                       (p.position[c.first] - p.position[c.second]);
        const Vec3 nk = cross(n, c.force);
        for (int a = 0; a < 3; ++a) {
            f[3 * i + a] += c.force[a];
            f[3 * j + a] -= c.force[a];
            t[3 * i + a] -= p.radius[i] * nk[a];
            t[3 * j + a] -= p.radius[j] * nk[a];
        }
        scale = std::max(scale, norm(c.force));
    }
    ASSERT_GT(scale, 10.0) << "the lattice was meant to be compressed";
    for (std::size_t i = 0; i < p.n_owned; ++i)
        for (int a = 0; a < 3; ++a) {
            // A sphere has at most ~10 terms: rounding of the order of 10 eps of the largest
            // (the evaluation projects each spring once more, which moves it by rounding only).
            ASSERT_NEAR(p.force[i][a], static_cast<double>(f[3 * i + a]), 1e-13 * scale)
                << "sphere " << i << (p.fixed[i] ? " (fixed)" : "");
            ASSERT_NEAR(p.torque[i][a], static_cast<double>(t[3 * i + a]), 1e-13 * scale);
        }
    // Newton's third law: the pair terms cancel in the total, which is the total weight.
    long double total_z = 0, weight = 0;
    for (std::size_t i = 0; i < p.n_owned; ++i) {
        total_z += p.force[i].z;
        weight += p.mass[i] * s.config().gravity.z;
    }
    EXPECT_NEAR(static_cast<double>(total_z), static_cast<double>(weight),
                1e-11 * scale * static_cast<double>(p.n_owned));
}

TEST(ForceSum, FixedSphereThatLosesItsLastPairGetsBackItsWeight) {
    // A fixed sphere no pair touches keeps its weight as its force from plan to plan, without
    // the step setting it: a sphere that loses its pairs must get it back.
    for (int threads : {1, 2}) {
        Simulation s = make_sim(threads);
        s.step();
        Particles& p = s.particles();
        const auto weight = [&](std::size_t i) { return p.mass[i] * s.config().gravity; };
        std::size_t loaded = 0;
        for (std::size_t i = 0; i < p.n_owned; ++i)
            loaded += p.fixed[i] && p.force[i].z != weight(i).z;
        ASSERT_GT(loaded, 100u) << "the mobile spheres were meant to press on the fixed layer";
        // Every mobile sphere out of reach; the build keeps the spheres' order (the path where
        // the last plan's marks say which fixed spheres need their weight again).
        for (std::size_t i = 0; i < p.n_owned; ++i)
            if (!p.fixed[i])
                p.position[i].z += 5;
        const std::int64_t reorders = s.neighbours().reorders;
        s.force_rebuild_next_step();
        s.step();
        ASSERT_EQ(s.neighbours().reorders, reorders);
        for (std::size_t i = 0; i < p.n_owned; ++i)
            if (p.fixed[i]) {
                ASSERT_EQ(p.force[i].x, weight(i).x) << "sphere " << i << ", " << threads;
                ASSERT_EQ(p.force[i].y, weight(i).y) << "sphere " << i << ", " << threads;
                ASSERT_EQ(p.force[i].z, weight(i).z) << "sphere " << i << ", " << threads;
                ASSERT_EQ(norm(p.torque[i]), 0.0) << "sphere " << i << ", " << threads;
            }
    }
}

TEST(ForceSum, SameBitsForAnyNumberOfThreads) {
    std::vector<std::vector<Vec3>> runs;
    for (int threads : {1, 2, 3, 7}) {
        Simulation s = make_sim(threads);
        for (int k = 0; k < 40; ++k)
            s.step();
        ASSERT_TRUE(s.blow_up().empty()) << s.blow_up();
        for (std::size_t i = 0; i < s.particles().n_owned; ++i)
            ASSERT_TRUE(is_finite(s.particles().force[i]));
        runs.push_back(by_id(s.particles(), s.particles().position));
    }
    expect_same_bits(runs);
}

TEST(ForceSum, NewPlansForTheSameListChangeNoBits) {
    // A plan made again between builds (to balance the ranges) drops the last plan's halo copies
    // and makes new ones, which the next force computation must write: a run with a new plan at
    // every step has the bits of one without, on any number of threads, also with periodic
    // ghosts.
    for (bool periodic : {false, true}) {
        std::vector<std::vector<Vec3>> positions, spins;
        for (int threads : {1, 2, 3, 7})
            for (bool replan : {false, true}) {
                SimulationConfig cfg;
                cfg.contact.tangential_damping = TangentialDamping::hertzian; // kept m_eff
                cfg.threads = threads;
                if (periodic)
                    make_lattice_periodic(cfg);
                Simulation s(lattice(), cfg);
                ASSERT_GT(static_cast<std::ptrdiff_t>(s.neighbours().first.size()),
                          parallel_threshold);
                for (int k = 0; k < 30; ++k) {
                    if (replan)
                        s.force_replan_next_step();
                    s.step();
                }
                ASSERT_TRUE(s.blow_up().empty()) << s.blow_up();
                positions.push_back(by_id(s.particles(), s.particles().position));
                spins.push_back(by_id(s.particles(), s.particles().angular_velocity));
            }
        expect_same_bits(positions);
        expect_same_bits(spins);
    }
}

TEST(ForceSum, WallsOfABedSumInListOrderOnAnyNumberOfThreads) {
    // A bed on a floor, against two side walls: a wall pair for every sphere of its bottom layer
    // (enough for the wall loop to run in parts) and two or three for those along the edges,
    // whose runs a part must not split.
    std::vector<std::vector<Vec3>> runs;
    for (int threads : {1, 2, 3, 7}) {
        constexpr int n = 70;
        std::mt19937_64 rng(11);
        std::uniform_real_distribution<double> jitter(-0.004, 0.004);
        Particles p;
        std::int64_t id = 0;
        for (int z = 0; z < 3; ++z)
            for (int y = 0; y < n; ++y)
                for (int x = 0; x < n; ++x)
                    p.add(id++,
                          {0.497 + 0.996 * x + jitter(rng), 0.497 + 0.996 * y + jitter(rng),
                           0.497 + 0.996 * z + jitter(rng)},
                          1.0, false);
        SimulationConfig cfg;
        cfg.threads = threads;
        cfg.walls = {plane_wall({0, 0, 0}, {0, 0, 1}), plane_wall({0, 0, 0}, {1, 0, 0}),
                     plane_wall({0, 0, 0}, {0, 1, 0})};
        Simulation s(std::move(p), cfg);
        ASSERT_GT(static_cast<std::ptrdiff_t>(s.neighbours().wall_sphere.size()),
                  parallel_threshold / 4);
        for (int k = 0; k < 30; ++k)
            s.step();
        ASSERT_TRUE(s.blow_up().empty()) << s.blow_up();
        runs.push_back(by_id(s.particles(), s.particles().velocity));
    }
    expect_same_bits(runs);
}

TEST(ForceSum, ReleasingTheBuildBuffersChangesNothing) {
    // The job runner frees the build's scratch before its analysis; the evaluation of the contact
    // forces and any later step must not depend on it.
    Simulation a = make_sim(2), b = make_sim(2);
    for (int k = 0; k < 5; ++k) {
        a.step();
        b.step();
    }
    const ContactForceList before = b.evaluate_contact_forces();
    b.release_build_buffers();
    const ContactForceList after = b.evaluate_contact_forces();
    ASSERT_EQ(before.pairs.size(), after.pairs.size());
    for (std::size_t c = 0; c < before.pairs.size(); ++c)
        for (int d = 0; d < 3; ++d)
            ASSERT_EQ(before.pairs[c].force[d], after.pairs[c].force[d]) << "contact " << c;
    a.force_rebuild_next_step();
    b.force_rebuild_next_step();
    for (int k = 0; k < 20; ++k) {
        a.step();
        b.step();
    }
    for (std::size_t i = 0; i < a.particles().n_owned; ++i)
        for (int d = 0; d < 3; ++d)
            ASSERT_EQ(a.particles().position[i][d], b.particles().position[i][d]) << "sphere " << i;
}

TEST(ForceSum, GhostsFollowTheirOwnersOnAnyNumberOfThreads) {
    // A lattice periodic along x and y: every ghost read by a pair is updated by the range that
    // reads it, the rest before the ranges start; after each step every ghost sits at its
    // owner's position plus its shift, with its owner's velocity and spin (at the full step, as
    // the results' evaluation of the contact forces reads them), and the run has the same bits
    // on any number of threads.
    std::vector<std::vector<Vec3>> runs;
    for (int threads : {1, 2, 3, 7}) {
        Particles p = lattice();
        SimulationConfig cfg;
        cfg.threads = threads;
        make_lattice_periodic(cfg);
        Simulation s(std::move(p), cfg);
        ASSERT_GT(s.particles().n_ghosts(), 1000u);
        ASSERT_GT(static_cast<std::ptrdiff_t>(s.neighbours().first.size()), parallel_threshold);
        for (int k = 0; k < 40; ++k) {
            s.step();
            ASSERT_TRUE(s.blow_up().empty()) << s.blow_up();
            const Particles& q = s.particles();
            for (std::size_t g = 0; g < q.n_ghosts(); ++g)
                for (int a = 0; a < 3; ++a) {
                    ASSERT_EQ(q.position[q.n_owned + g][a],
                              q.position[q.ghost_owner[g]][a] + q.ghost_shift[g][a])
                        << "ghost " << g << ", step " << k << ", " << threads << " threads";
                    ASSERT_EQ(q.velocity[q.n_owned + g][a], q.velocity[q.ghost_owner[g]][a])
                        << "ghost " << g << ", step " << k << ", " << threads << " threads";
                    ASSERT_EQ(q.angular_velocity[q.n_owned + g][a],
                              q.angular_velocity[q.ghost_owner[g]][a])
                        << "ghost " << g << ", step " << k << ", " << threads << " threads";
                }
        }
        runs.push_back(by_id(s.particles(), s.particles().velocity));
    }
    expect_same_bits(runs);
}

TEST(ForceSum, HaloCopiesFollowTheirOwnersAndStayOutOfCheckpoints) {
    // On 2 threads each range reads the other part's spheres from halo copies: ghosts with a zero
    // shift, written by the owner's thread after its drift. After each step they sit at their
    // owners' positions; a checkpoint leaves them out, and a run resumed from it on 1 thread has
    // the bits of the uninterrupted 2-thread run.
    Simulation a = make_sim(2);
    std::stringstream saved;
    for (int k = 0; k < 30; ++k) {
        if (k == 12)
            a.force_rebuild_next_step(); // a new plan mid-run, with new copies
        a.step();
        ASSERT_TRUE(a.blow_up().empty()) << a.blow_up();
        const Particles& p = a.particles();
        ASSERT_GT(p.n_ghosts(), 20u) << "no halo copies: the lattice has no periodic images";
        for (std::size_t g = 0; g < p.n_ghosts(); ++g)
            for (int d = 0; d < 3; ++d) {
                ASSERT_EQ(p.ghost_shift[g][d], 0.0);
                ASSERT_EQ(p.position[p.n_owned + g][d], p.position[p.ghost_owner[g]][d])
                    << "copy " << g << ", step " << k;
            }
        if (k == 19)
            a.save_state(saved);
    }
    Simulation b = make_sim(1);
    b.restore_state(saved);
    EXPECT_EQ(b.particles().n_ghosts(), 0u) << "the checkpoint kept the halo copies";
    for (int k = 20; k < 30; ++k)
        b.step();
    const std::vector<Vec3> xa = by_id(a.particles(), a.particles().position);
    const std::vector<Vec3> xb = by_id(b.particles(), b.particles().position);
    expect_same_bits({xa, xb});
}
