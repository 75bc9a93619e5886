// Love-Weber stress of loaded columns of spheres, per-sphere stress and the invariants.
#include "engine/analysis/contacts.hpp"
#include "engine/analysis/region.hpp"
#include "engine/analysis/stress.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <numbers>
#include <vector>

namespace {

using dem::engine::BoxContainer;
using dem::engine::ContactParams;
using dem::engine::Container;
using dem::engine::Vec3;
namespace an = dem::engine::analysis;

constexpr double kn = 1e5;
constexpr double radius = 0.5;
constexpr double half_side = 0.6; // the column's box: cross-section A = 1.2 x 1.2

struct Column {
    std::vector<Vec3> x;
    std::vector<double> r;
    std::vector<std::uint8_t> fixed;
    std::vector<double> load; // load[k]: force between sphere k and the body below it
    an::PackingView view() const { return {x, r, fixed}; }
};

// n spheres of radius 0.5 (mass m = d^3 = 1) stacked on the plane z = 0. The overlap under each
// sphere is the Hertz overlap of its static load: (load / k_n)^{2/3}.
//  - gravity column: load[k] = (n - k) m g, the weight of sphere k and those above it;
//  - lid column (no gravity): every contact carries `press`, also the lid at the top.
Column make_column(int n, double g, double press) {
    Column c;
    double z = 0;
    for (int k = 0; k < n; ++k) {
        const double load = g * (n - k) + press;
        const double xi = std::pow(load / kn, 2.0 / 3.0);
        z += k == 0 ? radius - xi : 2 * radius - xi;
        c.x.push_back({0, 0, z});
        c.r.push_back(radius);
        c.fixed.push_back(0);
        c.load.push_back(load);
    }
    return c;
}

BoxContainer column_box(double top) {
    BoxContainer b;
    b.lo = {-half_side, -half_side, 0};
    b.hi = {half_side, half_side, top};
    return b; // walls 0..3 on the sides (not touched), 4 = bottom, 5 = lid
}

double stress_zz(const an::StressResult& s) {
    return s.sigma[8];
}

TEST(AnalysisStress, GravityColumnOnAPlane) {
    const int n = 6;
    const Column col = make_column(n, 1.0, 0.0);
    const double top = 20;
    const BoxContainer box = column_box(top);
    const an::ContactList c = an::find_contacts(col.view(), box);
    ASSERT_EQ(c.size(), static_cast<std::size_t>(n)); // n - 1 pairs and the bottom
    ASSERT_EQ(c.n_pairs, static_cast<std::size_t>(n - 1));
    ContactParams p;
    p.k_n = kn;
    const an::ContactForces f = an::contact_forces(c, p);
    // The contact law gives back the static loads: contact (k, k+1) carries the weight of the
    // n - k - 1 spheres above, the bottom carries all n.
    for (std::size_t k = 0; k + 1 < static_cast<std::size_t>(n); ++k) {
        EXPECT_NEAR(f.normal[k], col.load[k + 1], 1e-9 * n);
        EXPECT_NEAR(f.force[k].z, -col.load[k + 1], 1e-9 * n); // on the lower sphere i = k
    }
    EXPECT_EQ(c.wall.back(), 4);
    EXPECT_NEAR(f.normal.back(), n, 1e-9 * n);
    // Every sphere is in equilibrium: contact forces balance its weight m g = 1.
    std::vector<double> net(static_cast<std::size_t>(n), -1.0);
    for (std::size_t k = 0; k < c.size(); ++k) {
        net[static_cast<std::size_t>(c.i[k])] += f.force[k].z;
        if (!c.is_wall(k))
            net[static_cast<std::size_t>(c.j[k])] -= f.force[k].z;
    }
    for (double v : net)
        EXPECT_NEAR(v, 0.0, 1e-9 * n);

    // Region: the whole box, cross-section A = 1.44 and height H = 20 from the bottom plane;
    // every sphere inside, so the bottom contact counts with the arm from sphere 0 to the
    // plane and every pair with its full branch vector.
    const an::Interior in = an::interior(col.view(), an::Region{an::BoxRegion{box.lo, box.hi, {}}});
    ASSERT_EQ(in.count, static_cast<std::size_t>(n));
    const double area = 4 * half_side * half_side, volume = area * top;
    EXPECT_NEAR(in.volume, volume, 1e-12);
    const an::StressResult s = an::love_weber_stress(col.view(), c, f.force, in.mask, in.volume);
    EXPECT_EQ(s.n_contacts, c.size());
    // By hand: sum_c f_c l_c / V = (n z_0 + sum_k (n - k - 1)(z_(k+1) - z_k)) / V ...
    double by_hand = n * col.x[0].z;
    for (int k = 0; k + 1 < n; ++k)
        by_hand += (n - k - 1) * (col.x[static_cast<std::size_t>(k + 1)].z -
                                  col.x[static_cast<std::size_t>(k)].z);
    EXPECT_NEAR(stress_zz(s), by_hand / volume, 1e-9);
    // ... which is the first moment of the weight: sigma_zz A H = sum_i m g z_i, i.e. the mean
    // over the column of the weight above each level per unit area, W(z) / A. At the base it is
    // the whole weight over the area: the bottom contact alone carries W / A.
    double moment = 0;
    for (const Vec3& x : col.x)
        moment += x.z;
    EXPECT_NEAR(stress_zz(s), moment / volume, 1e-9);
    EXPECT_NEAR(f.normal.back() / area, n / area, 1e-9);
    for (std::size_t k = 0; k < 8; ++k) {
        EXPECT_NEAR(s.sigma[k], 0.0, 1e-12) << k;
    }
    EXPECT_GT(stress_zz(s), 0); // compression positive
    EXPECT_NEAR(s.pressure, stress_zz(s) / 3, 1e-12);
    EXPECT_NEAR(s.q, stress_zz(s), 1e-12);

    // A region holding the centres of spheres 2..n-1 only: pairs among them count with their
    // branch vectors, the pair (1, 2) with sphere 2's arm to the contact point only.
    std::vector<std::uint8_t> mask(static_cast<std::size_t>(n), 1);
    mask[0] = mask[1] = 0;
    const an::StressResult upper = an::love_weber_stress(col.view(), c, f.force, mask, 7.0);
    double upper_hand = 0;
    for (int k = 2; k + 1 < n; ++k)
        upper_hand += (n - k - 1) * (col.x[static_cast<std::size_t>(k + 1)].z -
                                     col.x[static_cast<std::size_t>(k)].z);
    const double arm_2 = col.x[2].z - c.point[1].z; // contact (1, 2) is c[1]
    EXPECT_NEAR(arm_2, radius - 0.5 * c.overlap[1], 1e-12);
    upper_hand += (n - 2) * arm_2;
    EXPECT_EQ(upper.n_contacts, static_cast<std::size_t>(n - 2));
    EXPECT_NEAR(stress_zz(upper), upper_hand / 7.0, 1e-9);
}

TEST(AnalysisStress, ColumnBetweenPlatesGivesLoadOverArea) {
    // No gravity, every contact carries P, also the lid: sum_c f l = P (lid - bottom), so the
    // average over the box between the plates is exactly sigma_zz = P / A.
    const int n = 5;
    const double press = 3.0;
    Column col = make_column(n, 0.0, press);
    const double xi = std::pow(press / kn, 2.0 / 3.0);
    const double lid = col.x.back().z + radius - xi;
    const BoxContainer box = column_box(lid);
    const an::ContactList c = an::find_contacts(col.view(), box);
    ASSERT_EQ(c.size(), static_cast<std::size_t>(n + 1));
    ContactParams p;
    p.k_n = kn;
    const an::ContactForces f = an::contact_forces(c, p);
    for (double fn : f.normal)
        EXPECT_NEAR(fn, press, 1e-9);
    const an::Interior in = an::interior(col.view(), an::Region{an::BoxRegion{box.lo, box.hi, {}}});
    const double area = 4 * half_side * half_side;
    const an::StressResult s = an::love_weber_stress(col.view(), c, f.force, in.mask, in.volume);
    EXPECT_NEAR(in.volume, area * lid, 1e-12);
    EXPECT_NEAR(stress_zz(s), press / area, 1e-9);
    EXPECT_NEAR(s.q, press / area, 1e-9);

    // Per-sphere stress: V_i = (4/3 pi R^3) / phi; a sphere between two contacts carrying P at
    // arms a_below, a_above along z has sigma_zz = P (a_below + a_above) / V_i.
    const double phi = 0.6;
    const auto per = an::per_sphere_stress(col.view(), c, f.force, phi);
    ASSERT_EQ(per.size(), static_cast<std::size_t>(n));
    const double vi = 4.0 / 3.0 * std::numbers::pi * radius * radius * radius / phi;
    for (std::size_t k = 0; k < per.size(); ++k) {
        // A sphere-sphere arm is R - xi / 2 (the middle of the overlap), a wall arm R - xi (the
        // contact point is on the wall surface).
        const bool end = k == 0 || k + 1 == per.size();
        const double arms = end ? 2 * radius - 1.5 * xi : 2 * radius - xi;
        EXPECT_NEAR(per[k][8], press * arms / vi, 1e-9) << k;
        EXPECT_NEAR(per[k][0], 0.0, 1e-12);
    }
    // Sum_i V_i sigma_i = V sigma when every sphere is in the region.
    double sum = 0;
    for (const auto& t : per)
        sum += t[8] * vi;
    EXPECT_NEAR(sum, stress_zz(s) * in.volume, 1e-9);
    EXPECT_THROW(an::per_sphere_stress(col.view(), c, f.force, 0.0), std::invalid_argument);
    EXPECT_THROW(an::love_weber_stress(col.view(), c, {}, in.mask, 1.0), std::invalid_argument);
}

TEST(AnalysisStress, TangentialForcesAndSymmetrisation) {
    // One pair along x with a normal force and a tangential force along y on sphere 0.
    std::vector<Vec3> x{{0, 0, 0}, {0.98, 0, 0}};
    std::vector<double> r{0.5, 0.5};
    std::vector<std::uint8_t> fixed;
    const an::PackingView view{x, r, fixed};
    BoxContainer open;
    open.lo = {-5, -5, -5};
    open.hi = {5, 5, 5};
    open.walls = false;
    const an::ContactList c = an::find_contacts(view, open);
    ASSERT_EQ(c.size(), 1u);
    ContactParams p;
    const an::ContactForces f = an::contact_forces(c, p, {{0, 2.0, 0}});
    const double fn = f.normal[0];
    const an::StressResult s = an::love_weber_stress(view, c, f.force, {1, 1}, 10.0);
    // f on 0 = (-fn, 2, 0), branch l = x_0 - x_1 = (-0.98, 0, 0): sigma_ab = f_a l_b / V.
    EXPECT_NEAR(s.sigma_raw[0], fn * 0.98 / 10, 1e-12);
    EXPECT_NEAR(s.sigma_raw[3], -2.0 * 0.98 / 10, 1e-12); // yx
    EXPECT_NEAR(s.sigma_raw[1], 0.0, 1e-12);              // xy
    EXPECT_NEAR(s.sigma[1], -0.98 / 10, 1e-12);
    EXPECT_NEAR(s.sigma[3], -0.98 / 10, 1e-12);
    EXPECT_NEAR(s.pressure, fn * 0.98 / 30, 1e-12);
}

TEST(AnalysisStress, Invariants) {
    double p = 0, q = 0;
    an::stress_invariants({2, 0, 0, 0, 2, 0, 0, 0, 2}, p, q);
    EXPECT_DOUBLE_EQ(p, 2);
    EXPECT_NEAR(q, 0, 1e-15);
    an::stress_invariants({0, 0, 0, 0, 0, 0, 0, 0, 3}, p, q);
    EXPECT_DOUBLE_EQ(p, 1);
    EXPECT_NEAR(q, 3, 1e-14);
    an::stress_invariants({0, 1, 0, 1, 0, 0, 0, 0, 0}, p, q); // pure shear tau = 1: q = sqrt 3
    EXPECT_NEAR(q, std::sqrt(3.0), 1e-14);
}

} // namespace
