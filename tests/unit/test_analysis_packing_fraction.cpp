// Exact sphere-volume accounting at region boundaries, and the packing fraction of FCC.
#include "engine/analysis/packing_fraction.hpp"
#include "engine/analysis/region.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numbers>
#include <vector>

namespace {

using dem::engine::Vec3;
namespace an = dem::engine::analysis;

constexpr double pi = std::numbers::pi;
constexpr double big = 1e3;

double ball(double r) {
    return 4.0 / 3.0 * pi * r * r * r;
}
// Cap of height h of a sphere of radius r.
double cap(double r, double h) {
    return pi * h * h * (3 * r - h) / 3;
}

an::Region box(Vec3 lo, Vec3 hi, std::array<bool, 3> periodic = {false, false, false}) {
    return an::BoxRegion{lo, hi, periodic};
}
an::Region cylinder(Vec3 centre, double radius, double lo, double hi, int axis = 2) {
    return an::CylinderRegion{axis, centre, radius, lo, hi};
}

TEST(AnalysisPackingFraction, WholeAndMissedSpheres) {
    const Vec3 x{0.3, -0.2, 0.7};
    EXPECT_DOUBLE_EQ(an::sphere_volume_in(x, 0.5, box({-1, -1, 0}, {1, 1, 2})), ball(0.5));
    EXPECT_DOUBLE_EQ(an::sphere_volume_in(x, 0.5, cylinder({0, 0, 0}, 1, 0, 2)), ball(0.5));
    EXPECT_EQ(an::sphere_volume_in(x, 0.5, box({1, -1, 0}, {2, 1, 2})), 0.0);
    EXPECT_EQ(an::sphere_volume_in(x, 0.5, cylinder({3, 0, 0}, 1, 0, 2)), 0.0);
}

TEST(AnalysisPackingFraction, SphereCutByPlanes) {
    const double r = 0.5;
    const Vec3 x{0.1, 0.2, 0.3};
    // A plane through the centre, along the slice axis (z) and across it (x, y): half.
    EXPECT_NEAR(an::sphere_volume_in(x, r, box({-big, -big, 0.3}, {big, big, big})), ball(r) / 2,
                1e-14);
    EXPECT_NEAR(an::sphere_volume_in(x, r, box({0.1, -big, -big}, {big, big, big})), ball(r) / 2,
                1e-14);
    EXPECT_NEAR(an::sphere_volume_in(x, r, box({-big, -big, -big}, {big, 0.2, big})), ball(r) / 2,
                1e-14);
    // Off-centre planes: caps.
    for (double h : {0.01, 0.13, 0.37, 0.5, 0.71, 0.99}) {
        EXPECT_NEAR(an::sphere_volume_in(x, r, box({-big, -big, 0.8 - h}, {big, big, big})),
                    cap(r, h), 1e-13)
            << h;
        EXPECT_NEAR(an::sphere_volume_in(x, r, box({-big, -big, -big}, {0.6 - h, big, big})),
                    ball(r) - cap(r, h), 1e-13)
            << h;
        EXPECT_NEAR(an::sphere_volume_in(x, r, box({-big, -0.3 + h, -big}, {big, big, big})),
                    ball(r) - cap(r, h), 1e-13)
            << h;
    }
    // A slab |x - 0.1| < a across the slice axis: pi (2 r^2 a - 2 a^3 / 3).
    const double a = 0.27;
    EXPECT_NEAR(an::sphere_volume_in(x, r, box({0.1 - a, -big, -big}, {0.1 + a, big, big})),
                pi * (2 * r * r * a - 2 * a * a * a / 3), 1e-13);
    // Centre on an edge and on a corner of the box: a quarter and an eighth.
    EXPECT_NEAR(an::sphere_volume_in(x, r, box({0.1, 0.2, -big}, {big, big, big})), ball(r) / 4,
                1e-13);
    EXPECT_NEAR(an::sphere_volume_in(x, r, box({0.1, -big, 0.3}, {big, big, big})), ball(r) / 4,
                1e-13);
    EXPECT_NEAR(an::sphere_volume_in(x, r, box({0.1, 0.2, 0.3}, {big, big, big})), ball(r) / 8,
                1e-13);
    EXPECT_NEAR(an::sphere_volume_in(x, r, box({-big, -big, -big}, {0.1, 0.2, 0.3})), ball(r) / 8,
                1e-13);
    // A periodic axis does not clip: a sphere across the periodic boundary counts whole.
    EXPECT_NEAR(
        an::sphere_volume_in({0.1, 0.2, 0.3}, r, box({0, 0, 0}, {5, 5, 5}, {true, true, true})),
        ball(r), 1e-14);
    EXPECT_NEAR(
        an::sphere_volume_in({0.1, 2, 2}, r, box({0, 0, 0}, {5, 5, 5}, {true, false, false})),
        ball(r), 1e-14);
    EXPECT_NEAR(
        an::sphere_volume_in({2, 2, 0.3}, r, box({0, 0, 0}, {5, 5, 5}, {true, true, false})),
        ball(r) - cap(r, 0.2), 1e-13);
}

// Volume of a sphere (radius r, centre at distance s from the axis) inside an unbounded
// cylinder of radius a, by an independent 2-D integral in polar coordinates about the sphere's
// centre in the cross-section: the chord along the axis through a point at distance q from the
// centre has length 2 sqrt(r^2 - q^2) and lies in the cylinder when its foot does; along a ray at
// angle theta the foot is in the disk for q in [q_lo, q_hi], so
// V = int dtheta (2/3) [(r^2 - q_lo^2)^{3/2} - (r^2 - q_hi^2)^{3/2}]  (q clamped to [0, r]).
double sphere_in_cylinder_polar(double r, double a, double s) {
    const int n = 400000;
    double sum = 0;
    for (int k = 0; k < n; ++k) {
        const double t = 2 * pi * (k + 0.5) / n;
        const double b = s * std::cos(t); // |(s, 0) + q u|^2 = q^2 + 2 b q + s^2 = a^2
        const double disc = b * b - (s * s - a * a);
        if (disc <= 0)
            continue;
        const double q_lo = std::clamp(-b - std::sqrt(disc), 0.0, r);
        const double q_hi = std::clamp(-b + std::sqrt(disc), 0.0, r);
        sum +=
            2.0 / 3.0 * (std::pow(r * r - q_lo * q_lo, 1.5) - std::pow(r * r - q_hi * q_hi, 1.5));
    }
    return sum * 2 * pi / n;
}

TEST(AnalysisPackingFraction, SphereCutByACylinderSide) {
    const double r = 0.5;
    // On the axis with a thinner cylinder: the sphere minus a napkin ring,
    // 4/3 pi (r^3 - (r^2 - a^2)^{3/2}).
    for (double a : {0.1, 0.3, 0.45}) {
        const double exact = 4.0 / 3.0 * pi * (r * r * r - std::pow(r * r - a * a, 1.5));
        EXPECT_NEAR(an::sphere_volume_in({2, 3, 4}, r, cylinder({2, 3, 0}, a, -big, big)), exact,
                    1e-13)
            << a;
    }
    // Off the axis, cut by the side, centre inside or outside: against the polar integral.
    for (double s : {1.75, 2.0, 2.2, 2.3, 2.6}) {
        const double a = 2.2;
        const double v = an::sphere_volume_in({s, 0, 0}, r, cylinder({0, 0, 0}, a, -big, big));
        EXPECT_NEAR(v, sphere_in_cylinder_polar(r, a, s), 1e-8 * ball(r)) << s;
        EXPECT_GT(v, 0);
        EXPECT_LT(v, ball(r));
    }
    // The same with the cylinder along y and its end planes cutting the sphere in half.
    EXPECT_NEAR(an::sphere_volume_in({2.0, 0.4, 0}, r, cylinder({0, 0, 0}, 2.2, 0.4, big, 1)),
                sphere_in_cylinder_polar(r, 2.2, 2.0) / 2, 1e-8 * ball(r));
    // Along other axes and cut by the end planes too: a sphere on the rim of the top face
    // of a cylinder along x; half of it is below the top plane (by symmetry of the cut).
    const double rim = an::sphere_volume_in({1.0, 0, 0}, r, cylinder({0, 0, 0}, 50, -big, 1.0, 0));
    EXPECT_NEAR(rim, ball(r) / 2, 1e-13);
    // Centre exactly on a huge cylinder's surface: nearly half (the surface is nearly flat).
    const double flat = an::sphere_volume_in({0, 1000, 0}, r, cylinder({0, 0, 0}, 1000, -big, big));
    EXPECT_NEAR(flat, ball(r) / 2, 1e-4);
}

// FCC of spheres of diameter 1 touching (nearest-neighbour distance 1), filling [-1, l + 1)^3.
std::vector<Vec3> fcc_block(double l) {
    const double a = std::sqrt(2.0);
    const Vec3 basis[4] = {{0, 0, 0}, {0.5, 0.5, 0}, {0.5, 0, 0.5}, {0, 0.5, 0.5}};
    std::vector<Vec3> x;
    const int n = static_cast<int>(std::ceil((l + 2) / a)) + 1;
    for (int i = 0; i < n; ++i)
        for (int j = 0; j < n; ++j)
            for (int k = 0; k < n; ++k)
                for (const Vec3& b : basis)
                    x.push_back(Vec3{-1, -1, -1} + a * (Vec3{i + 0.0, j + 0.0, k + 0.0} + b));
    return x;
}

TEST(AnalysisPackingFraction, FccInCutRegions) {
    const double exact = pi / (3 * std::sqrt(2.0));
    const std::vector<Vec3> x = fcc_block(12);
    const std::vector<double> r(x.size(), 0.5);
    const std::vector<std::uint8_t> fixed;
    const an::PackingView view{x, r, fixed};
    // Box and cylinder regions cut at planes that do not match the lattice.
    const an::PackingFraction b =
        an::packing_fraction(view, box({1.3, 0.7, 1.1}, {9.1, 8.2, 10.4}));
    EXPECT_NEAR(b.fraction, exact, 0.005 * exact);
    EXPECT_GT(b.n_cut, 100u);
    EXPECT_GT(b.n_inside, 100u);
    const an::PackingFraction c =
        an::packing_fraction(view, cylinder({5.1, 4.9, 0}, 3.7, 1.2, 9.7));
    EXPECT_NEAR(c.fraction, exact, 0.005 * exact);
    EXPECT_NEAR(c.region_volume, pi * 3.7 * 3.7 * 8.5, 1e-9);
    const an::PackingFraction cx =
        an::packing_fraction(view, cylinder({0, 5.3, 6.1}, 4.1, 0.9, 10.2, 0));
    EXPECT_NEAR(cx.fraction, exact, 0.005 * exact);
    // Counting whole spheres by their centres instead of exact accounting is much worse in a
    // small region, so the exact accounting is what keeps the above within 0.5 %.
    const an::PackingFraction small =
        an::packing_fraction(view, box({2.05, 2.05, 2.05}, {4.2, 4.2, 4.2}));
    EXPECT_NEAR(small.fraction, exact, 0.05 * exact);

    // A whole periodic cell: exact.
    const double a = std::sqrt(2.0);
    std::vector<Vec3> cell;
    const Vec3 basis[4] = {{0, 0, 0}, {0.5, 0.5, 0}, {0.5, 0, 0.5}, {0, 0.5, 0.5}};
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j)
            for (int k = 0; k < 3; ++k)
                for (const Vec3& bb : basis)
                    cell.push_back(a * (Vec3{i + 0.0, j + 0.0, k + 0.0} + bb));
    const std::vector<double> rc(cell.size(), 0.5);
    const an::PackingView cv{cell, rc, fixed};
    const an::PackingFraction pc =
        an::packing_fraction(cv, box({0, 0, 0}, {3 * a, 3 * a, 3 * a}, {true, true, true}));
    EXPECT_NEAR(pc.fraction, exact, 1e-14);
    EXPECT_EQ(pc.n_inside, cell.size());
}

TEST(AnalysisPackingFraction, EmptyRegion) {
    const std::vector<Vec3> x{{0, 0, 0}};
    const std::vector<double> r{0.5};
    const std::vector<std::uint8_t> fixed;
    const an::PackingFraction p =
        an::packing_fraction({x, r, fixed}, cylinder({0, 0, 0}, -1, 0, 1));
    EXPECT_EQ(p.fraction, 0.0);
    EXPECT_EQ(p.region_volume, 0.0);
}

} // namespace
