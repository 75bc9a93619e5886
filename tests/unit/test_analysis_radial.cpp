// n_t(r), g(r) and the interior region on lattices and Poisson point sets.
#include "engine/analysis/radial.hpp"
#include "engine/analysis/region.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <numbers>
#include <vector>

namespace {

using dem::engine::BoxContainer;
using dem::engine::Container;
using dem::engine::CylinderContainer;
using dem::engine::Vec3;
namespace an = dem::engine::analysis;

struct Points {
    std::vector<Vec3> x;
    std::vector<double> r;
    std::vector<std::uint8_t> fixed;
    an::PackingView view() const { return {x, r, fixed}; }
    void add(const Vec3& p) {
        x.push_back(p);
        r.push_back(0.5);
    }
};

// Simple cubic lattice of spacing 1 filling [0, n)^3.
Points simple_cubic(int n) {
    Points p;
    for (int i = 0; i < n; ++i)
        for (int j = 0; j < n; ++j)
            for (int k = 0; k < n; ++k)
                p.add({i + 0.0, j + 0.0, k + 0.0});
    return p;
}

// FCC with nearest-neighbour distance 1 (cubic cell a = sqrt 2), n cells per side from `origin`.
Points fcc(int n, const Vec3& origin = {}) {
    const double a = std::sqrt(2.0);
    const Vec3 basis[4] = {{0, 0, 0}, {0.5, 0.5, 0}, {0.5, 0, 0.5}, {0, 0.5, 0.5}};
    Points p;
    for (int i = 0; i < n; ++i)
        for (int j = 0; j < n; ++j)
            for (int k = 0; k < n; ++k)
                for (const Vec3& b : basis)
                    p.add(origin + a * (Vec3{i + 0.0, j + 0.0, k + 0.0} + b));
    return p;
}

// Portable deterministic uniform numbers in [0, 1).
struct Rng {
    std::uint64_t s;
    double operator()() {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        return static_cast<double>(s >> 11) * 0x1.0p-53;
    }
};

BoxContainer periodic_box(double l) {
    BoxContainer b;
    b.lo = {0, 0, 0};
    b.hi = {l, l, l};
    b.periodic = {true, true, true};
    return b;
}

TEST(AnalysisRadial, SimpleCubicPeriodicShells) {
    const Points p = simple_cubic(8);
    const Container c = periodic_box(8);
    const an::Interior in = an::interior(p.view(), c, 0.0);
    ASSERT_EQ(in.count, p.x.size());
    EXPECT_DOUBLE_EQ(in.volume, 512.0);
    // shells: 6 at 1, 12 at sqrt 2, 8 at sqrt 3, 6 at 2
    const auto n =
        an::neighbour_counts(p.view(), c, in, {0.99, 1.01, 1.40, 1.42, 1.72, 1.74, 2.01});
    EXPECT_DOUBLE_EQ(n[0], 0);
    EXPECT_DOUBLE_EQ(n[1], 6);
    EXPECT_DOUBLE_EQ(n[2], 6);
    EXPECT_DOUBLE_EQ(n[3], 18);
    EXPECT_DOUBLE_EQ(n[4], 18);
    EXPECT_DOUBLE_EQ(n[5], 26);
    EXPECT_DOUBLE_EQ(n[6], 32);
}

TEST(AnalysisRadial, FccPeriodicShellsAndGrid) {
    const Points p = fcc(5); // 500 points, L = 5 sqrt 2 = 7.07
    const double l = 5 * std::sqrt(2.0);
    const Container c = periodic_box(l);
    const an::Interior in = an::interior(p.view(), c, 0.0);
    ASSERT_EQ(in.count, 500u);
    // shells: 12 at 1, 6 at sqrt 2, 24 at sqrt 3, 12 at 2, 24 at sqrt 5
    const auto n = an::neighbour_counts(p.view(), c, in, {1.01, 0.99, 1.42, 1.74, 2.01, 2.25});
    EXPECT_DOUBLE_EQ(n[1], 0);
    EXPECT_DOUBLE_EQ(n[0], 12);
    EXPECT_DOUBLE_EQ(n[2], 18);
    EXPECT_DOUBLE_EQ(n[3], 42);
    EXPECT_DOUBLE_EQ(n[4], 54);
    EXPECT_DOUBLE_EQ(n[5], 78);

    // The same on the binned grid: r_k = (k + 1) 0.03, so r_32 = 0.99, r_33 = 1.02.
    const an::RadialResult rr = an::radial_distribution(p.view(), c, in, 3.0, 100);
    ASSERT_EQ(rr.r.size(), 100u);
    EXPECT_NEAR(rr.r[32], 0.99, 1e-12);
    EXPECT_DOUBLE_EQ(rr.n_t[32], 0);
    EXPECT_DOUBLE_EQ(rr.n_t[33], 12);
    EXPECT_DOUBLE_EQ(rr.n_t[46], 12); // r = 1.41
    EXPECT_DOUBLE_EQ(rr.n_t[47], 18); // r = 1.44
    EXPECT_DOUBLE_EQ(rr.density, 500 / (l * l * l));
    // g is a delta train: the first peak is the bin holding r = 1, zero below.
    std::size_t peak = 0;
    for (std::size_t k = 0; k < rr.g.size(); ++k)
        if (rr.g[k] > rr.g[peak])
            peak = k;
    EXPECT_EQ(peak, 33u);
    EXPECT_NEAR(rr.r_centre[peak], 1.005, 1e-12);
    for (std::size_t k = 0; k < 33; ++k)
        EXPECT_EQ(rr.g[k], 0.0);
    // Paper eq. 3: n_t(r_k) = sum_m g_m rho 4/3 pi (r_m^3 - r_(m-1)^3), exactly.
    double integral = 0;
    for (std::size_t k = 0; k < rr.g.size(); ++k) {
        const double r1 = rr.r[k], r0 = r1 - 0.03;
        integral +=
            rr.g[k] * rr.density * 4.0 / 3.0 * std::numbers::pi * (r1 * r1 * r1 - r0 * r0 * r0);
        EXPECT_NEAR(integral, rr.n_t[k], 1e-9 * (1 + rr.n_t[k])) << k;
    }
    // The jump of n_t across r = 1 is the contact number of the lattice, for every eps.
    const an::NeighbourJump jump = an::neighbour_jump(p.view(), c, in);
    ASSERT_EQ(jump.jump.size(), 4u);
    for (double j : jump.jump)
        EXPECT_DOUBLE_EQ(j, 12);
}

TEST(AnalysisRadial, PeriodicImagesOfASmallBoxAreAllCounted) {
    // One point in a periodic cube of side 1: its images are a simple cubic lattice, so the
    // shells must be those of simple cubic even though the box is shorter than r.
    Points p;
    p.add({0.3, 0.4, 0.5});
    const Container c = periodic_box(1.0);
    const an::Interior in = an::interior(p.view(), c, 0.0);
    const auto n = an::neighbour_counts(p.view(), c, in, {1.01, 1.42, 1.74});
    EXPECT_DOUBLE_EQ(n[0], 6);
    EXPECT_DOUBLE_EQ(n[1], 18);
    EXPECT_DOUBLE_EQ(n[2], 26);
}

TEST(AnalysisRadial, PoissonPeriodicGivesOne) {
    const double l = 30;
    const std::size_t npts = 30000;
    Points p;
    Rng rng{0x9E3779B97F4A7C15ull};
    for (std::size_t i = 0; i < npts; ++i)
        p.add({l * rng(), l * rng(), l * rng()});
    const Container c = periodic_box(l);
    const an::Interior in = an::interior(p.view(), c, 0.0);
    const an::RadialResult rr = an::radial_distribution(p.view(), c, in, 3.0, 20);
    // Each bin count C_k is a sum over ordered pairs (every unordered pair counted twice), so
    // Var(C_k) ~ 2 E[C_k]: tolerance 5 sigma = 5 sqrt(2 / E[C_k]) on g.
    for (std::size_t k = 0; k < rr.g.size(); ++k) {
        const double r1 = rr.r[k], r0 = r1 - 0.15;
        const double expected = static_cast<double>(npts) * rr.density * 4.0 / 3.0 *
                                std::numbers::pi * (r1 * r1 * r1 - r0 * r0 * r0);
        EXPECT_NEAR(rr.g[k], 1.0, 5 * std::sqrt(2 / expected)) << "bin " << k;
    }
    EXPECT_NEAR(rr.n_t.back(), rr.density * 4.0 / 3.0 * std::numbers::pi * 27, 0.05 * 113);
}

TEST(AnalysisRadial, PoissonInACylinderWithMargin) {
    // Uniform points in a cylinder of radius 12 and height 30; references 3 from the side,
    // the bottom and the top (highest point), so that every counting sphere of r_max = 3 lies
    // inside the cylinder.
    CylinderContainer cyl;
    cyl.radius = 12;
    cyl.bottom = 0;
    Points p;
    Rng rng{12345};
    const double h = 30;
    const std::size_t npts = 13572; // density ~1
    while (p.x.size() < npts) {
        const double x = 24 * rng() - 12, y = 24 * rng() - 12, z = h * rng();
        if (x * x + y * y < 144)
            p.add({x, y, z});
    }
    const Container c = cyl;
    const an::Interior in = an::interior(p.view(), c, 3.0);
    const auto& region = std::get<an::CylinderRegion>(in.region);
    EXPECT_DOUBLE_EQ(region.radius, 9);
    EXPECT_DOUBLE_EQ(region.lo, 3);
    EXPECT_GT(region.hi, 26.9);
    EXPECT_LT(region.hi, 27);
    ASSERT_GT(in.count, 5000u);
    const an::RadialResult rr = an::radial_distribution(p.view(), c, in, 3.0, 15);
    // Bin counts as above, plus the noise of the density estimate N_interior / V_interior,
    // which scales every bin alike (relative variance 1 / N_interior).
    for (std::size_t k = 0; k < rr.g.size(); ++k) {
        const double r1 = rr.r[k], r0 = r1 - 0.2;
        const double expected = static_cast<double>(in.count) * rr.density * 4.0 / 3.0 *
                                std::numbers::pi * (r1 * r1 * r1 - r0 * r0 * r0);
        const double sigma = std::sqrt(2 / expected + 1 / static_cast<double>(in.count));
        EXPECT_NEAR(rr.g[k], 1.0, 5 * sigma) << "bin " << k;
    }
}

TEST(AnalysisRadial, FccInACylinderWithMargin) {
    // A finite FCC block cut to a cylinder of radius 8.2, in a container of radius 8.7: interior
    // references (margin 3) have all their neighbours up to r = 2.01 in the block.
    const Points block = fcc(14, {-9.9, -9.9, 0.5});
    Points p;
    for (const Vec3& x : block.x)
        if (x.x * x.x + x.y * x.y < 8.2 * 8.2)
            p.add(x);
    CylinderContainer cyl;
    cyl.radius = 8.7;
    cyl.bottom = 0;
    const Container c = cyl;
    const an::Interior in = an::interior(p.view(), c, 3.0);
    ASSERT_GT(in.count, 500u);
    const auto n = an::neighbour_counts(p.view(), c, in, {0.99, 1.01, 1.42, 1.74, 2.01});
    EXPECT_DOUBLE_EQ(n[0], 0);
    EXPECT_DOUBLE_EQ(n[1], 12);
    EXPECT_DOUBLE_EQ(n[2], 18);
    EXPECT_DOUBLE_EQ(n[3], 42);
    EXPECT_DOUBLE_EQ(n[4], 54);
    // Without a margin the wall spheres lower the mean: the bias the margin removes.
    const an::Interior all = an::interior(p.view(), c, 0.0);
    EXPECT_LT(an::neighbour_counts(p.view(), c, all, {1.01})[0], 11.5);
}

TEST(AnalysisRadial, SimpleCubicInAWalledBoxWithFreeTop) {
    // Simple cubic block in a box with walls; gravity -z: the top of the interior is the
    // highest centre minus the margin, not the lid.
    const Points p = simple_cubic(10); // centres 0..9
    BoxContainer box;
    box.lo = {-0.5, -0.5, -0.5};
    box.hi = {9.5, 9.5, 30};
    const Container c = box;
    const an::Interior in = an::interior(p.view(), c, 2.5, {0, 0, -1});
    const auto& region = std::get<an::BoxRegion>(in.region);
    EXPECT_DOUBLE_EQ(region.lo.z, 2.0);
    EXPECT_DOUBLE_EQ(region.hi.z, 6.5); // highest centre 9 - 2.5
    EXPECT_DOUBLE_EQ(region.hi.x, 7.0);
    EXPECT_EQ(in.count, 5u * 5u * 5u); // 2 <= x < 7 -> 2..6, same for y; z 2..6
    const auto n = an::neighbour_counts(p.view(), c, in, {1.01, 1.42, 1.74, 2.01});
    EXPECT_DOUBLE_EQ(n[0], 6);
    EXPECT_DOUBLE_EQ(n[1], 18);
    EXPECT_DOUBLE_EQ(n[2], 26);
    EXPECT_DOUBLE_EQ(n[3], 32);
}

TEST(AnalysisRadial, InteriorRegions) {
    Points p;
    p.add({0, 0, 1});
    p.add({3.5, 0, 5}); // R = 6, margin 2: inside radius 4
    p.add({4.5, 0, 5}); // outside radius 4
    p.add({0, 0, 10});  // the highest centre: top = 10 - 2 = 8, so it is out
    p.add({0, 0, 7.9});
    CylinderContainer cyl;
    cyl.radius = 6;
    cyl.bottom = 0;
    const auto mask = an::interior_mask(p.view(), cyl, 2.0);
    EXPECT_EQ(mask, (std::vector<std::uint8_t>{0, 1, 0, 0, 1}));
    // A lid lower than the highest centre is the top instead.
    cyl.top = 9.5;
    const auto region = std::get<an::CylinderRegion>(an::interior_region(p.view(), cyl, 2.0));
    EXPECT_DOUBLE_EQ(region.hi, 7.5);
    EXPECT_NEAR(an::region_volume(region), std::numbers::pi * 16 * 5.5, 1e-12);

    // A box with periodic x and y and gravity along -z: margins on z only.
    BoxContainer box;
    box.lo = {0, 0, 0};
    box.hi = {10, 10, 10};
    box.periodic = {true, true, false};
    const auto b = std::get<an::BoxRegion>(an::interior_region(p.view(), box, 2.0, {0, 0, -1}));
    EXPECT_DOUBLE_EQ(b.lo.x, 0);
    EXPECT_DOUBLE_EQ(b.hi.y, 10);
    EXPECT_DOUBLE_EQ(b.lo.z, 2);
    EXPECT_DOUBLE_EQ(b.hi.z, 8); // highest centre 10 - 2
    EXPECT_DOUBLE_EQ(an::region_volume(b), 600);
    // Gravity along +x: the free surface is the lowest x.
    box.periodic = {false, true, true};
    const auto bx = std::get<an::BoxRegion>(an::interior_region(p.view(), box, 1.0, {1, 0, 0}));
    EXPECT_DOUBLE_EQ(bx.lo.x, 1); // lowest x = 0, the face at 0: max(0, 0) + 1
    EXPECT_DOUBLE_EQ(bx.hi.x, 9);
    // No gravity: plain margins; fully periodic: the whole box.
    box.periodic = {true, true, true};
    const an::Interior all = an::interior(p.view(), box, 3.0, {0, 0, 0});
    EXPECT_EQ(all.count, p.x.size());
    EXPECT_DOUBLE_EQ(all.volume, 1000);
}

TEST(AnalysisRadial, NoReferenceSphereGivesZeros) {
    Points p;
    p.add({0, 0, 0.5});
    CylinderContainer cyl;
    cyl.radius = 2;
    const an::Interior in = an::interior(p.view(), cyl, 4.0);
    EXPECT_EQ(in.count, 0u);
    const an::RadialResult rr = an::radial_distribution(p.view(), cyl, in, 2.0, 10);
    for (std::size_t k = 0; k < 10; ++k) {
        EXPECT_EQ(rr.n_t[k], 0.0);
        EXPECT_EQ(rr.g[k], 0.0);
    }
    EXPECT_THROW(an::radial_distribution(p.view(), cyl, in, 0.0, 10), std::invalid_argument);
    EXPECT_THROW(an::radial_distribution(p.view(), cyl, in, 1.0, 0), std::invalid_argument);
}

} // namespace
