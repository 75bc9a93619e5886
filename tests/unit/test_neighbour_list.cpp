// The neighbour list against a brute-force search, with and without periodic images, and its
// invariants: each pair once, listed by a mobile sphere, no fixed-fixed pairs, springs carried over
// a rebuild that reorders the spheres.
#include "engine/neighbour_list.hpp"
#include "engine/setup.hpp"

#include <gtest/gtest.h>
#include <omp.h>

#include <cmath>
#include <map>
#include <random>
#include <set>

using namespace dem::engine;

namespace {

Particles random_spheres(std::size_t n, double box, unsigned seed, double fixed_fraction = 0) {
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<double> u(0, box), d(0.8, 1.2), f(0, 1);
    Particles p;
    for (std::size_t i = 0; i < n; ++i)
        p.add(static_cast<std::int64_t>(i), {u(rng), u(rng), u(rng)}, d(rng),
              f(rng) < fixed_fraction);
    return p;
}

// Pairs (id_a < id_b) within R_a + R_b + skin, by brute force with minimum images.
std::set<std::pair<std::int64_t, std::int64_t>> brute_pairs(const Particles& p, double skin,
                                                            const Domain& d) {
    std::set<std::pair<std::int64_t, std::int64_t>> out;
    const Vec3 len = d.length();
    for (std::size_t i = 0; i < p.n_owned; ++i)
        for (std::size_t j = i + 1; j < p.n_owned; ++j) {
            if (p.fixed[i] && p.fixed[j])
                continue;
            Vec3 r = p.position[i] - p.position[j];
            for (int a = 0; a < 3; ++a)
                if (d.periodic[a])
                    r[a] -= len[a] * std::round(r[a] / len[a]);
            const double cut = p.radius[i] + p.radius[j] + skin;
            if (norm2(r) < cut * cut)
                out.insert({std::min(p.id[i], p.id[j]), std::max(p.id[i], p.id[j])});
        }
    return out;
}

std::set<std::pair<std::int64_t, std::int64_t>> listed_pairs(const Particles& p,
                                                             const NeighbourList& nl) {
    std::set<std::pair<std::int64_t, std::int64_t>> out;
    for (std::size_t k = 0; k < nl.first.size(); ++k) {
        const std::int64_t a = p.id[nl.first[k]], b = p.id[nl.second[k]];
        EXPECT_LT(nl.first[k], p.n_owned) << "first must be owned";
        EXPECT_FALSE(p.fixed[nl.first[k]]) << "first must be mobile";
        if (!p.fixed[nl.second[k]]) {
            EXPECT_LT(p.owner_of(nl.second[k]), nl.first[k])
                << "a mobile pair is listed by the sphere later in the local order";
        }
        EXPECT_TRUE(out.insert({std::min(a, b), std::max(a, b)}).second)
            << "pair listed twice: " << a << " " << b;
    }
    return out;
}

} // namespace

TEST(NeighbourList, MatchesBruteForceInAnOpenBox) {
    Particles p = random_spheres(3000, 14, 1, 0.3);
    NeighbourList nl;
    NeighbourSettings s;
    s.skin = 0.15;
    rebuild_neighbours(p, Domain{}, {}, s, nl);
    EXPECT_EQ(listed_pairs(p, nl), brute_pairs(p, s.skin, Domain{}));
    EXPECT_GT(nl.first.size(), 1000u);
}

TEST(NeighbourList, MatchesBruteForceWithPeriodicImages) {
    for (auto periodic :
         {std::array<bool, 3>{true, true, true}, std::array<bool, 3>{true, false, true},
          std::array<bool, 3>{false, false, true}}) {
        Particles p = random_spheres(2500, 13, 2);
        Domain d;
        d.lo = {0, 0, 0};
        d.hi = {13, 13, 13};
        d.periodic = periodic;
        NeighbourList nl;
        NeighbourSettings s;
        s.skin = 0.2;
        rebuild_neighbours(p, d, {}, s, nl);
        EXPECT_EQ(listed_pairs(p, nl), brute_pairs(p, s.skin, d));
        EXPECT_GT(p.n_ghosts(), 0u);
        // Ghosts sit exactly one period away from their owners.
        for (std::size_t k = 0; k < p.n_ghosts(); ++k) {
            const Vec3 diff = p.position[p.n_owned + k] - p.position[p.ghost_owner[k]];
            EXPECT_EQ(diff.x, p.ghost_shift[k].x);
            EXPECT_EQ(p.id[p.n_owned + k], p.id[p.ghost_owner[k]]);
        }
    }
}

TEST(NeighbourList, PairsAreSortedByTheirMobileFirstSphere) {
    Particles p = random_spheres(2000, 12, 3, 0.2);
    Domain d;
    d.lo = {0, 0, 0};
    d.hi = {12, 12, 12};
    d.periodic = {true, true, false};
    NeighbourList nl;
    rebuild_neighbours(p, d, {}, NeighbourSettings{}, nl);
    ASSERT_GT(nl.first.size(), 1000u);
    for (std::size_t k = 0; k < nl.first.size(); ++k) {
        EXPECT_LT(nl.first[k], p.n_owned);
        EXPECT_FALSE(p.fixed[nl.first[k]]);
        if (k > 0) {
            EXPECT_LE(nl.first[k - 1], nl.first[k]);
        }
    }
}

TEST(NeighbourList, SpringsFollowTheirPairsThroughReordering) {
    Particles p = random_spheres(3000, 14, 4);
    NeighbourList nl;
    NeighbourSettings s;
    s.reorder_every = 0; // first build in input (random) order
    rebuild_neighbours(p, Domain{}, {}, s, nl);
    s.reorder_every = 1; // then reorder spatially
    std::map<std::pair<std::int64_t, std::int64_t>, Vec3> expected;
    for (std::size_t k = 0; k < nl.first.size(); ++k) {
        const Vec3 spring{0.001 * static_cast<double>(k), 1e-4, -2e-4};
        nl.set_spring(k, spring);
        expected[{p.id[nl.first[k]], p.id[nl.second[k]]}] = spring;
    }
    const std::vector<std::int64_t> ids_before = p.id;
    rebuild_neighbours(p, Domain{}, {}, s, nl);
    EXPECT_NE(ids_before, p.id) << "the rebuild was meant to reorder";
    // The orientation follows the local order, so the reorder turned some pairs round: their
    // springs, in the first sphere's frame, change sign.
    std::size_t matched = 0, turned = 0;
    for (std::size_t k = 0; k < nl.first.size(); ++k) {
        const std::int64_t a = p.id[nl.first[k]], b = p.id[nl.second[k]];
        auto it = expected.find({a, b});
        double sign = 1;
        if (it == expected.end()) {
            it = expected.find({b, a});
            sign = -1;
            ++turned;
        }
        ASSERT_NE(it, expected.end());
        EXPECT_EQ(nl.spring(k).x, sign * it->second.x);
        EXPECT_EQ(nl.spring(k).y, sign * it->second.y);
        EXPECT_EQ(nl.spring(k).z, sign * it->second.z);
        ++matched;
    }
    EXPECT_EQ(matched, expected.size());
    EXPECT_GT(turned, matched / 4) << "a reorder from random order turns about half the pairs";
}

TEST(NeighbourList, ParallelBuildIsTheSerialOne) {
    // Large enough for every parallel part of the build (binning, the reorder's sort and
    // permutation, the chunked search, the spring lookup), with periodic images: 1, 2 and 3
    // threads must give the same order, ghosts and list.
    const Particles start = random_spheres(40000, 33, 6, 0.2);
    Domain d;
    d.lo = {0, 0, 0};
    d.hi = {33, 33, 33};
    d.periodic = {true, true, false};
    std::vector<Particles> ps;
    std::vector<NeighbourList> lists;
    const int threads_before = omp_get_max_threads();
    for (int threads : {1, 2, 3}) {
        omp_set_num_threads(threads);
        Particles p = start;
        NeighbourList nl;
        rebuild_neighbours(p, d, {}, NeighbourSettings{}, nl);
        for (std::size_t k = 0; k < nl.first.size(); k += 3) // springs for the second build
            nl.set_spring(k, {1e-3 * static_cast<double>(k % 7), 0, -1e-4});
        for (std::size_t i = 0; i < p.n_owned; ++i)
            p.position[i].z += 0.01 * static_cast<double>(i % 5);
        rebuild_neighbours(p, d, {}, NeighbourSettings{}, nl);
        ps.push_back(std::move(p));
        lists.push_back(std::move(nl));
    }
    omp_set_num_threads(threads_before);
    ASSERT_GT(lists[0].first.size(), 100000u);
    EXPECT_NE(ps[0].id, start.id) << "the first build was meant to reorder";
    for (std::size_t t = 1; t < ps.size(); ++t) {
        EXPECT_EQ(ps[t].id, ps[0].id);
        EXPECT_EQ(ps[t].ghost_owner, ps[0].ghost_owner);
        EXPECT_EQ(lists[t].first, lists[0].first);
        EXPECT_EQ(lists[t].second, lists[0].second);
        EXPECT_EQ(lists[t].shear_x, lists[0].shear_x);
        EXPECT_EQ(lists[t].shear_y, lists[0].shear_y);
        EXPECT_EQ(lists[t].shear_z, lists[0].shear_z);
    }
    // And the serial list is the brute-force one for the spheres of the lowest ids.
    std::set<std::pair<std::int64_t, std::int64_t>> listed;
    for (const auto& [a, b] : listed_pairs(ps[0], lists[0]))
        if (a < 300)
            listed.insert({a, b});
    std::set<std::pair<std::int64_t, std::int64_t>> brute;
    const Particles& p = ps[0];
    const Vec3 len = d.length();
    for (std::size_t i = 0; i < p.n_owned; ++i) {
        if (p.id[i] >= 300)
            continue;
        for (std::size_t j = 0; j < p.n_owned; ++j) {
            if (j == i || (p.fixed[i] && p.fixed[j]) || p.id[j] < p.id[i])
                continue;
            Vec3 r = p.position[i] - p.position[j];
            for (int a = 0; a < 2; ++a)
                r[a] -= len[a] * std::round(r[a] / len[a]);
            const double cut = p.radius[i] + p.radius[j] + NeighbourSettings{}.skin;
            if (norm2(r) < cut * cut)
                brute.insert({p.id[i], p.id[j]});
        }
    }
    EXPECT_EQ(listed, brute);
    EXPECT_GT(brute.size(), 500u);
}

TEST(NeighbourList, RebuildWhenASphereMovedHalfTheSkin) {
    Particles p = random_spheres(100, 8, 5);
    NeighbourList nl;
    NeighbourSettings s;
    s.skin = 0.2;
    s.reorder_every = 0;
    rebuild_neighbours(p, Domain{}, {}, s, nl);
    EXPECT_FALSE(needs_rebuild(p, nl));
    p.position[7].x += 0.099;
    EXPECT_FALSE(needs_rebuild(p, nl));
    p.position[7].x += 0.002;
    EXPECT_TRUE(needs_rebuild(p, nl));
}

TEST(NeighbourList, ListOfOtherSpheresIsAnError) {
    // The springs are carried over by the pairs' local indices: a list that does not belong to
    // the spheres (fewer of them now, or turned out of order) is refused, not misread.
    Particles p = random_spheres(400, 8, 7);
    NeighbourList nl;
    rebuild_neighbours(p, Domain{}, {}, NeighbourSettings{}, nl);
    ASSERT_GT(nl.first.size(), 10u);
    Particles fewer = random_spheres(100, 8, 7);
    NeighbourList copy = nl;
    EXPECT_THROW(rebuild_neighbours(fewer, Domain{}, {}, NeighbourSettings{}, copy),
                 std::logic_error);
    std::swap(nl.first.front(), nl.first.back());
    EXPECT_THROW(rebuild_neighbours(p, Domain{}, {}, NeighbourSettings{}, nl), std::logic_error);
}

TEST(NeighbourList, TooSmallPeriodicBoxIsAnError) {
    Particles p = random_spheres(10, 2, 6);
    Domain d;
    d.lo = {0, 0, 0};
    d.hi = {2, 2, 2};
    d.periodic = {true, true, true};
    NeighbourList nl;
    EXPECT_THROW(rebuild_neighbours(p, d, {}, NeighbourSettings{}, nl), std::invalid_argument);
}

TEST(Setup, FixedShellOfACylinder) {
    // Centres at radius 1..5 on the x axis at heights 1..5: fixed within 2 of the side
    // (r > 4 for R = 6) or of the bottom (z < 2).
    std::vector<Vec3> x;
    for (int k = 1; k <= 5; ++k)
        x.push_back({static_cast<double>(k), 0, static_cast<double>(k)});
    CylinderContainer c;
    c.radius = 6;
    c.bottom = 0;
    const auto fixed = select_fixed(x, c, 2.0, {}, {0, 0, -1});
    EXPECT_EQ(fixed, (std::vector<std::uint8_t>{1, 0, 0, 0, 1}));
    EXPECT_THROW(select_fixed(x, c, 2.0, {7}, {0, 0, -1}), std::invalid_argument);
    const auto with_index = select_fixed(x, c, 0.0, {2}, {0, 0, -1});
    EXPECT_EQ(with_index, (std::vector<std::uint8_t>{0, 0, 1, 0, 0}));
}

TEST(Setup, FittedCylinderHoldsEverySphere) {
    const std::vector<Vec3> x{{-2, 1, 0.5}, {2, 1, 3}, {0, -1, 1}};
    const std::vector<double> d{1, 1, 2};
    const CylinderContainer c = fit_cylinder(x, d, 2, std::nullopt, std::nullopt, std::nullopt);
    EXPECT_DOUBLE_EQ(c.center.x, 0);
    EXPECT_DOUBLE_EQ(c.center.y, 0);
    EXPECT_DOUBLE_EQ(c.bottom, 0);
    EXPECT_NEAR(c.radius, std::sqrt(5.0) + 0.5, 1e-12);
}
