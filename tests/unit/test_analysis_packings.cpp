// All analyses on the shipped cylinder-2k packing, and on cylinder-36k when it is available.
#include "engine/analysis/analysis.hpp"
#include "proto/packing_text.hpp"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <sstream>
#include <string>
#include <vector>

namespace {

using dem::engine::ContactParams;
using dem::engine::Container;
using dem::engine::CylinderContainer;
using dem::engine::Vec3;
namespace an = dem::engine::analysis;

struct Packing {
    std::vector<Vec3> x;
    std::vector<double> r;
    std::vector<std::uint8_t> fixed;
    an::PackingView view() const { return {x, r, fixed}; }
};

Packing load(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    const dem::proto::PackingData data = dem::proto::parse_packing_text(text);
    Packing p;
    for (std::size_t i = 0; i < data.positions.size(); ++i) {
        p.x.push_back({data.positions[i][0], data.positions[i][1], data.positions[i][2]});
        p.r.push_back(0.5 * data.diameters.at(i)); // the true diameters
    }
    return p;
}

// The files' container: axis z through x = y = 0, flat bottom at z = 0, open top.
Container cylinder(double radius) {
    CylinderContainer c;
    c.radius = radius;
    c.bottom = 0;
    return c;
}

double seconds_since(std::chrono::steady_clock::time_point t0) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

TEST(AnalysisPackings, Cylinder2k) {
    const Packing p = load(std::string(DEM_SOURCE_DIR) + "/examples/cylinder-2k/cylinder-2k.txt");
    ASSERT_EQ(p.x.size(), 2500u);
    const Container container = cylinder(6);

    // Packing fraction in the README's sub-cylinder r < 4, 2 < z < 17.5: 0.6381 +- 0.0003 by
    // Monte Carlo.
    const an::PackingFraction pf =
        an::packing_fraction(p.view(), an::CylinderRegion{2, {0, 0, 0}, 4, 2, 17.5});
    std::printf("cylinder-2k: interior packing fraction %.5f (%zu whole, %zu cut spheres)\n",
                pf.fraction, pf.n_inside, pf.n_cut);
    EXPECT_NEAR(pf.fraction, 0.6381, 0.002);

    // The job's default interior: 4 d from the side, the bottom and the top (highest centre).
    const an::Interior in = an::interior(p.view(), container, 4.0);
    const auto& region = std::get<an::CylinderRegion>(in.region);
    EXPECT_DOUBLE_EQ(region.radius, 2.0);
    EXPECT_NEAR(region.hi, 19.40 - 4, 0.01);
    ASSERT_GT(in.count, 100u);

    // g(r): the first peak at contact, r ~ 1, nothing below ~0.9, and g -> 1 beyond a few d.
    const an::RadialResult rdf = an::radial_distribution(p.view(), container, in, 4.0, 400);
    std::size_t peak = 0;
    for (std::size_t k = 0; rdf.r_centre[k] < 1.5; ++k)
        if (rdf.g[k] > rdf.g[peak])
            peak = k;
    std::printf("cylinder-2k: g(r) first peak %.2f at r = %.4f; n_t(1.05) = %.3f\n", rdf.g[peak],
                rdf.r_centre[peak], rdf.n_t[104]);
    EXPECT_NEAR(rdf.r_centre[peak], 1.0, 0.05);
    EXPECT_GT(rdf.g[peak], 5.0);
    EXPECT_EQ(rdf.n_t[84], 0.0); // r = 0.85
    double tail = 0;
    int nt = 0;
    for (std::size_t k = 0; k < rdf.g.size(); ++k)
        if (rdf.r_centre[k] > 3) {
            tail += rdf.g[k];
            ++nt;
        }
    EXPECT_NEAR(tail / nt, 1.0, 0.1);

    // Contacts with the true diameters, their static forces, the contact number.
    const an::ContactList contacts = an::find_contacts(p.view(), container);
    const an::Coordination z = an::coordination(p.view(), contacts, in.mask);
    const an::NeighbourJump jump = an::neighbour_jump(p.view(), container, in);
    std::printf("cylinder-2k: %zu contacts (%zu with walls); mean contacts %.3f (all), %.3f "
                "(interior); n_t jump at d: ",
                contacts.size(), contacts.size() - contacts.n_pairs, z.mean_mobile,
                z.mean_interior);
    for (std::size_t k = 0; k < jump.eps.size(); ++k)
        std::printf("%.3f (eps %.3f) ", jump.jump[k], jump.eps[k]);
    std::printf("\n");
    EXPECT_EQ(z.n_mobile, p.x.size());
    EXPECT_GT(z.mean_interior, 5.0);
    EXPECT_LT(z.mean_interior, 6.8);
    for (std::size_t k = 1; k < jump.jump.size(); ++k)
        EXPECT_GE(jump.jump[k], jump.jump[k - 1]);
    EXPECT_GT(contacts.size() - contacts.n_pairs, 100u); // the bottom and the side

    const an::ContactForces f = an::contact_forces(contacts, ContactParams{});
    const an::StressResult s =
        an::love_weber_stress(p.view(), contacts, f.force, in.mask, in.volume);
    std::printf("cylinder-2k: interior stress p = %.4f, q = %.4f, sigma_zz = %.4f\n", s.pressure,
                s.q, s.sigma[8]);
    EXPECT_GT(s.pressure, 0);
    EXPECT_TRUE(std::isfinite(s.q));
    const auto per = an::per_sphere_stress(p.view(), contacts, f.force, pf.fraction);
    ASSERT_EQ(per.size(), p.x.size());
    const an::ForceDistribution fd =
        an::force_distribution(f.normal, an::contacts_in(contacts, in.mask));
    EXPECT_GT(fd.count, 300u);
    double integral = 0;
    for (double v : fd.p)
        integral += v * 0.1;
    EXPECT_NEAR(integral + static_cast<double>(fd.above) / static_cast<double>(fd.count), 1.0,
                1e-12);
}

// The paper's packing as shipped in examples/paper-36k/ (DEM_DATA_DIR overrides it).
std::string find_36k() {
    if (const char* dir = std::getenv("DEM_DATA_DIR"))
        return std::string(dir) + "/cylinder-36k.txt";
    return std::string(DEM_SOURCE_DIR) + "/examples/paper-36k/cylinder-36k.txt";
}

TEST(AnalysisPackings, Cylinder36k) {
    const std::string path = find_36k();
    ASSERT_TRUE(std::filesystem::exists(path)) << path << " is missing: the test needs it";
    const Packing p = load(path);
    ASSERT_EQ(p.x.size(), 36461u);
    const Container container = cylinder(15.2);

    using clock = std::chrono::steady_clock;
    const auto t0 = clock::now();
    const an::Interior in = an::interior(p.view(), container, 4.0);
    const an::RadialResult rdf = an::radial_distribution(p.view(), container, in, 4.0, 400);
    const an::RadialResult nt = an::radial_distribution(p.view(), container, in, 3.0, 600);
    const double t_radial = seconds_since(t0);

    const auto t1 = clock::now();
    const an::ContactList contacts = an::find_contacts(p.view(), container);
    const an::Coordination z = an::coordination(p.view(), contacts, in.mask);
    const an::NeighbourJump jump = an::neighbour_jump(p.view(), container, in);
    const an::ContactForces f = an::contact_forces(contacts, ContactParams{});
    const an::StressResult s =
        an::love_weber_stress(p.view(), contacts, f.force, in.mask, in.volume);
    const double t_contacts = seconds_since(t1);

    const auto t2 = clock::now();
    const an::PackingFraction pf =
        an::packing_fraction(p.view(), an::CylinderRegion{2, {0, 0, 0}, 12.2, 3, 38.9});
    const double t_fraction = seconds_since(t2);

    std::printf("cylinder-36k: %zu interior spheres; wall time: n_t + g (r_max 4, 400 bins; "
                "r_max 3, 600 bins) %.3f s, contacts + coordination + jump + forces + stress "
                "%.3f s, packing fraction %.3f s; total %.3f s\n",
                in.count, t_radial, t_contacts, t_fraction, t_radial + t_contacts + t_fraction);
    std::printf("cylinder-36k: packing fraction %.5f; contacts per interior sphere %.3f; jump "
                "at d %.3f (eps 0.02); p = %.4f\n",
                pf.fraction, z.mean_interior, jump.jump.back(), s.pressure);
    // README: 0.6411 +- 0.0002 by Monte Carlo in r < 12.2, 3 < z < 38.9.
    EXPECT_NEAR(pf.fraction, 0.6411, 0.001);
    // README: 5.84 contacts per interior sphere in the file with the true diameters (gap < 0),
    // 6.27 with gap < 0.001 d.
    EXPECT_NEAR(z.mean_interior, 5.84, 0.05);
    const an::ContactList near = an::find_contacts(p.view(), container, 0.001);
    const double z_near = an::coordination(p.view(), near, in.mask, 0.001).mean_interior;
    std::printf("cylinder-36k: contacts per interior sphere with gap < 0.001: %.3f\n", z_near);
    EXPECT_NEAR(z_near, 6.27, 0.05);
    std::size_t peak = 0;
    for (std::size_t k = 0; rdf.r_centre[k] < 1.5; ++k)
        if (rdf.g[k] > rdf.g[peak])
            peak = k;
    EXPECT_NEAR(rdf.r_centre[peak], 1.0, 0.03);
    EXPECT_EQ(nt.n_t[nt.n_t.size() - 1], rdf.n_t[299]); // both grids reach r = 3 exactly
}

} // namespace
