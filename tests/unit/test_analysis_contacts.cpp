// Contact detection, static contact forces, contact numbers and the force distribution on
// hand-made configurations.
#include "engine/analysis/contacts.hpp"
#include "engine/analysis/region.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <set>
#include <tuple>
#include <vector>

namespace {

using dem::engine::BoxContainer;
using dem::engine::ContactParams;
using dem::engine::Container;
using dem::engine::CylinderContainer;
using dem::engine::Vec3;
namespace an = dem::engine::analysis;

struct Spheres {
    std::vector<Vec3> x;
    std::vector<double> r;
    std::vector<std::uint8_t> fixed;
    an::PackingView view() const { return {x, r, fixed}; }
    void add(const Vec3& p, double radius = 0.5, bool is_fixed = false) {
        x.push_back(p);
        r.push_back(radius);
        fixed.push_back(is_fixed ? 1 : 0);
    }
};

// A big box without walls: only sphere-sphere contacts.
Container open_space() {
    BoxContainer b;
    b.lo = {-100, -100, -100};
    b.hi = {100, 100, 100};
    b.walls = false;
    return b;
}

void expect_vec(const Vec3& a, const Vec3& b, double tol = 1e-12) {
    EXPECT_NEAR(a.x, b.x, tol);
    EXPECT_NEAR(a.y, b.y, tol);
    EXPECT_NEAR(a.z, b.z, tol);
}

TEST(AnalysisContacts, Chain) {
    Spheres s;
    s.add({0, 0, 0});
    s.add({0.99, 0, 0});
    s.add({1.98, 0, 0});
    s.add({3.5, 0, 0}); // apart from the chain
    const an::ContactList c = an::find_contacts(s.view(), open_space());
    ASSERT_EQ(c.size(), 2u);
    EXPECT_EQ(c.n_pairs, 2u);
    EXPECT_EQ(c.i, (std::vector<std::int64_t>{0, 1}));
    EXPECT_EQ(c.j, (std::vector<std::int64_t>{1, 2}));
    EXPECT_EQ(c.wall, (std::vector<int>{-1, -1}));
    for (std::size_t k = 0; k < 2; ++k) {
        EXPECT_NEAR(c.overlap[k], 0.01, 1e-12);
        expect_vec(c.normal[k], {-1, 0, 0}); // from j to i
        expect_vec(c.branch[k], {-0.99, 0, 0});
    }
    expect_vec(c.point[0], {0.495, 0, 0});
    expect_vec(c.point[1], {1.485, 0, 0});
}

TEST(AnalysisContacts, TriangleAndCoordination) {
    Spheres s;
    const double d = 0.98;
    s.add({0, 0, 0});
    s.add({d, 0, 0}, 0.5, true);
    s.add({0.5 * d, std::sqrt(3.0) / 2 * d, 0});
    s.add({10, 0, 0}); // a rattler
    const an::ContactList c = an::find_contacts(s.view(), open_space());
    ASSERT_EQ(c.size(), 3u);
    std::set<std::pair<std::int64_t, std::int64_t>> pairs;
    for (std::size_t k = 0; k < c.size(); ++k) {
        pairs.insert({c.i[k], c.j[k]});
        EXPECT_NEAR(c.overlap[k], 0.02, 1e-12);
        EXPECT_NEAR(std::sqrt(dem::engine::norm2(c.normal[k])), 1.0, 1e-14);
    }
    EXPECT_EQ(pairs, (std::set<std::pair<std::int64_t, std::int64_t>>{{0, 1}, {0, 2}, {1, 2}}));

    const std::vector<std::uint8_t> interior{1, 1, 0, 0};
    const an::Coordination z = an::coordination(s.view(), c, interior);
    EXPECT_EQ(z.per_sphere, (std::vector<int>{2, 2, 2, 0}));
    EXPECT_EQ(z.n_mobile, 3u); // sphere 1 is fixed
    EXPECT_DOUBLE_EQ(z.mean_mobile, 4.0 / 3.0);
    EXPECT_EQ(z.n_interior, 2u);
    EXPECT_DOUBLE_EQ(z.mean_interior, 2.0);
    EXPECT_EQ(z.histogram_mobile[0], 1);
    EXPECT_EQ(z.histogram_mobile[2], 2);
    EXPECT_EQ(z.histogram_interior[2], 2);
    EXPECT_EQ(z.histogram_interior[0], 0);
    // Contacts whose spheres are all interior: only the pair (0, 1).
    const auto in = an::contacts_in(c, interior);
    for (std::size_t k = 0; k < c.size(); ++k)
        EXPECT_EQ(in[k], c.i[k] == 0 && c.j[k] == 1 ? 1 : 0);
}

TEST(AnalysisContacts, PolydispersePairContactPoint) {
    Spheres s;
    s.add({1, 2, 3}, 0.6);
    s.add({1, 2, 3.88}, 0.3);
    const an::ContactList c = an::find_contacts(s.view(), open_space());
    ASSERT_EQ(c.size(), 1u);
    EXPECT_NEAR(c.overlap[0], 0.02, 1e-12);
    expect_vec(c.normal[0], {0, 0, -1});
    // Middle of the overlap region: from 3.88 - 0.3 = 3.58 to 3 + 0.6 = 3.6.
    expect_vec(c.point[0], {1, 2, 3.59});
}

TEST(AnalysisContacts, SpheresAgainstTheBottomAndTheSideOfACylinder) {
    CylinderContainer cyl;
    cyl.radius = 3;
    cyl.bottom = 0;
    const Container container = cyl;
    Spheres s;
    s.add({2.51, 0, 0.49});         // touches side and bottom
    s.add({0, -2.505, 2});          // touches the side only
    s.add({0, 0, 0.5 + 1e-9});      // just above the bottom: no contact
    s.add({0, 2.5 - 1e-9, 5}, 0.5); // just inside the side: no contact
    const an::ContactList c = an::find_contacts(s.view(), container);
    // walls of make_walls: 0 = the side, 1 = the bottom
    ASSERT_EQ(c.size(), 3u);
    EXPECT_EQ(c.n_pairs, 0u);
    EXPECT_EQ(c.i, (std::vector<std::int64_t>{0, 0, 1}));
    EXPECT_EQ(c.j, (std::vector<std::int64_t>{-1, -1, -1}));
    EXPECT_EQ(c.wall, (std::vector<int>{0, 1, 0}));
    EXPECT_NEAR(c.overlap[0], 0.01, 1e-12);
    expect_vec(c.normal[0], {-1, 0, 0});
    expect_vec(c.point[0], {3, 0, 0.49});
    expect_vec(c.branch[0], {-0.49, 0, 0});
    EXPECT_NEAR(c.overlap[1], 0.01, 1e-12);
    expect_vec(c.normal[1], {0, 0, 1});
    expect_vec(c.point[1], {2.51, 0, 0});
    EXPECT_NEAR(c.overlap[2], 0.005, 1e-12);
    expect_vec(c.normal[2], {0, 1, 0});
    expect_vec(c.point[2], {0, -3, 2});

    const an::Coordination z = an::coordination(s.view(), c, {});
    EXPECT_EQ(z.walls, (std::vector<int>{2, 1, 0, 0}));
    EXPECT_EQ(z.per_sphere, (std::vector<int>{0, 0, 0, 0}));

    // With a gap tolerance the near misses are listed, with negative overlap and no force, and
    // do not count as contacts.
    const an::ContactList near = an::find_contacts(s.view(), container, 1e-6);
    ASSERT_EQ(near.size(), 5u);
    EXPECT_EQ(near.i, (std::vector<std::int64_t>{0, 0, 1, 2, 3}));
    EXPECT_NEAR(near.overlap[3], -1e-9, 1e-15);
    EXPECT_NEAR(near.overlap[4], -1e-9, 1e-15);
    const an::ContactForces f = an::contact_forces(near, ContactParams{});
    EXPECT_EQ(f.normal[3], 0.0);
    EXPECT_EQ(f.normal[4], 0.0);
    const an::Coordination zn = an::coordination(s.view(), near, {});
    EXPECT_EQ(zn.walls, z.walls);
    const an::Coordination zt = an::coordination(s.view(), near, {}, 1e-6);
    EXPECT_EQ(zt.walls, (std::vector<int>{2, 1, 1, 1}));
}

TEST(AnalysisContacts, PairJustNotTouching) {
    Spheres s;
    s.add({0, 0, 0});
    s.add({0, 1 + 1e-9, 0});
    EXPECT_EQ(an::find_contacts(s.view(), open_space()).size(), 0u);
    s.x[1].y = 1.0; // touching exactly: xi = 0 is not a contact
    EXPECT_EQ(an::find_contacts(s.view(), open_space()).size(), 0u);
    s.x[1].y = 1 - 1e-9;
    const an::ContactList c = an::find_contacts(s.view(), open_space());
    ASSERT_EQ(c.size(), 1u);
    EXPECT_NEAR(c.overlap[0], 1e-9, 1e-15);
}

TEST(AnalysisContacts, AcrossAPeriodicBoundary) {
    BoxContainer box;
    box.lo = {0, 0, 0};
    box.hi = {5, 5, 5};
    box.periodic = {true, false, false};
    box.walls = false;
    Spheres s;
    s.add({0.49, 2, 2});
    s.add({4.52, 2, 2}); // image at -0.48: 0.97 apart
    const an::ContactList c = an::find_contacts(s.view(), box);
    ASSERT_EQ(c.size(), 1u);
    EXPECT_NEAR(c.overlap[0], 0.03, 1e-12);
    expect_vec(c.normal[0], {1, 0, 0});
    expect_vec(c.branch[0], {0.97, 0, 0});
    expect_vec(c.point[0], {0.005, 2, 2}); // in the frame of sphere i
}

TEST(AnalysisContacts, MatchesBruteForceOnARandomDensePeriodicSet) {
    BoxContainer box;
    box.lo = {0, 0, 0};
    box.hi = {6, 7, 8};
    box.periodic = {true, true, false};
    Spheres s;
    std::uint64_t state = 42;
    auto rnd = [&] {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        return static_cast<double>(state >> 11) * 0x1.0p-53;
    };
    for (int k = 0; k < 600; ++k)
        s.add({6 * rnd() - 3, 7 * rnd(), 8 * rnd()}, 0.4 + 0.2 * rnd()); // x partly unwrapped
    const an::ContactList c = an::find_contacts(s.view(), box);
    std::vector<std::tuple<std::int64_t, std::int64_t, double>> brute;
    std::size_t walls = 0;
    for (std::size_t i = 0; i < s.x.size(); ++i) {
        for (std::size_t j = i + 1; j < s.x.size(); ++j) {
            Vec3 d = s.x[i] - s.x[j];
            d.x -= 6 * std::round(d.x / 6);
            d.y -= 7 * std::round(d.y / 7);
            const double xi = s.r[i] + s.r[j] - std::sqrt(dem::engine::norm2(d));
            if (xi > 0)
                brute.emplace_back(static_cast<std::int64_t>(i), static_cast<std::int64_t>(j), xi);
        }
        walls += (s.x[i].z < s.r[i]) + (8 - s.x[i].z < s.r[i]);
    }
    ASSERT_EQ(c.n_pairs, brute.size());
    ASSERT_GT(brute.size(), 1000u);
    for (std::size_t k = 0; k < brute.size(); ++k) {
        EXPECT_EQ(c.i[k], std::get<0>(brute[k]));
        EXPECT_EQ(c.j[k], std::get<1>(brute[k]));
        EXPECT_NEAR(c.overlap[k], std::get<2>(brute[k]), 1e-12);
    }
    EXPECT_EQ(c.size() - c.n_pairs, walls);
}

TEST(AnalysisContacts, StaticForcesFromTheContactLaw) {
    Spheres s;
    s.add({0, 0, 0});
    s.add({0, 0, 0.99});
    s.add({0, 0.98, 0});
    const an::ContactList c = an::find_contacts(s.view(), open_space());
    ASSERT_EQ(c.size(), 2u);
    ContactParams p;
    p.k_n = 2e5;
    const an::ContactForces f = an::contact_forces(c, p);
    EXPECT_NEAR(f.normal[0], 2e5 * std::pow(0.01, 1.5), 1e-9);
    EXPECT_NEAR(f.normal[1], 2e5 * std::pow(0.02, 1.5), 1e-9);
    expect_vec(f.force[0], {0, 0, -f.normal[0]}, 1e-9); // on sphere 0 from sphere 1 above it
    expect_vec(f.tangential[0], {0, 0, 0});
    // Tangential forces from the engine's springs are added as given.
    const std::vector<Vec3> ft{{0.5, 0, 0}, {0, 0, -0.25}};
    const an::ContactForces g = an::contact_forces(c, p, ft);
    expect_vec(g.force[0], {0.5, 0, -f.normal[0]}, 1e-9);
    expect_vec(g.force[1], {0, -f.normal[1], -0.25}, 1e-9);
    expect_vec(g.tangential[1], {0, 0, -0.25});
    EXPECT_THROW(an::contact_forces(c, p, std::vector<Vec3>(1)), std::invalid_argument);
}

TEST(AnalysisContacts, ForceDistribution) {
    const std::vector<double> f{1, 1, 2, 4, 0, 12};
    const an::ForceDistribution d = an::force_distribution(f, {1, 1, 1, 1, 1, 0}, 5, 5.0);
    EXPECT_EQ(d.count, 4u); // the zero force and the unselected one are left out
    EXPECT_DOUBLE_EQ(d.mean, 2.0);
    ASSERT_EQ(d.p.size(), 5u);
    EXPECT_DOUBLE_EQ(d.x[0], 0.5);
    EXPECT_DOUBLE_EQ(d.p[0], 0.5);  // f/<f> = 0.5, 0.5
    EXPECT_DOUBLE_EQ(d.p[1], 0.25); // 1
    EXPECT_DOUBLE_EQ(d.p[2], 0.25); // 2
    EXPECT_DOUBLE_EQ(d.p[3], 0.0);
    EXPECT_EQ(d.above, 0u);
    const an::ForceDistribution all = an::force_distribution(f, {}, 10, 2.0);
    EXPECT_EQ(all.count, 5u);
    EXPECT_DOUBLE_EQ(all.mean, 4.0);
    EXPECT_EQ(all.above, 1u); // 12 / 4 = 3 > 2
    double integral = 0;
    for (double p : all.p)
        integral += p * 0.2;
    EXPECT_NEAR(integral, 0.8, 1e-12);
}

TEST(AnalysisContacts, RejectsMismatchedInput) {
    Spheres s;
    s.add({0, 0, 0});
    s.add({0.9, 0, 0});
    const an::ContactList c = an::find_contacts(s.view(), open_space());
    ASSERT_EQ(c.size(), 1u);
    const std::vector<double> short_radii{0.5};
    EXPECT_THROW(an::find_contacts({s.x, short_radii, s.fixed}, open_space()),
                 std::invalid_argument);
    Spheres one;
    one.add({0, 0, 0});
    EXPECT_THROW(an::coordination(one.view(), c, {}), std::invalid_argument);
    EXPECT_THROW(an::find_contacts(s.view(), open_space(), -1.0), std::invalid_argument);
}

} // namespace
