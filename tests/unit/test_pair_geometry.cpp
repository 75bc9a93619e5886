// The AVX-512 pair geometry against the portable loop: the same bits for every pair, in contact
// or not, with and without the per-pair masses, for block lengths that are and are not multiples
// of the vector width, and with pairs on the last sphere of the arrays (the masked loads).
#include "engine/pair_geometry.hpp"

#include <gtest/gtest.h>

#include <cstring>
#include <random>
#include <vector>

using namespace dem::engine;

namespace {

struct Spheres {
    std::vector<double> x, v, w, rad, m_eff;
    std::vector<std::uint32_t> first, second;
};

Spheres random_pairs(std::size_t n_spheres, std::size_t n_pairs, unsigned seed) {
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<double> box(0, 4), speed(-1, 1), r(0.4, 0.6), m(0.1, 1);
    std::uniform_int_distribution<std::uint32_t> pick(0, static_cast<std::uint32_t>(n_spheres - 1));
    Spheres s;
    for (std::size_t i = 0; i < 3 * n_spheres; ++i) {
        s.x.push_back(box(rng));
        s.v.push_back(speed(rng));
        s.w.push_back(speed(rng));
    }
    for (std::size_t i = 0; i < n_spheres; ++i)
        s.rad.push_back(r(rng));
    for (std::size_t k = 0; k < n_pairs; ++k) {
        std::uint32_t a = pick(rng), b = pick(rng);
        if (k % 17 == 0)
            a = static_cast<std::uint32_t>(n_spheres - 1); // the last sphere: no read past it
        if (a == b)                                        // a pair is two spheres
            b = (a + 1) % static_cast<std::uint32_t>(n_spheres);
        s.first.push_back(a);
        s.second.push_back(b);
        s.m_eff.push_back(m(rng));
    }
    return s;
}

template <bool hertzian>
void expect_same_bits(const Spheres& s, std::ptrdiff_t k0, std::ptrdiff_t len) {
    const PairGeometryInputs in{s.x.data(),     s.v.data(),     s.w.data(),     s.rad.data(),
                                s.m_eff.data(), s.first.data(), s.second.data()};
    static PairGeometry fast, portable; // 36 KiB each: not on the test's stack
    std::memset(&fast, 0xff, sizeof fast);
    std::memset(&portable, 0xff, sizeof portable);
    pair_geometry<hertzian>(in, k0, len, fast);
    pair_geometry_portable<hertzian>(in, k0, 0, len, portable);
    const auto n = static_cast<std::size_t>(len) * sizeof(double);
    for (const auto member : {&PairGeometry::nx, &PairGeometry::ny, &PairGeometry::nz,
                              &PairGeometry::xi, &PairGeometry::touch, &PairGeometry::m_eff,
                              &PairGeometry::vx, &PairGeometry::vy, &PairGeometry::vz})
        EXPECT_EQ(std::memcmp(fast.*member, portable.*member, n), 0)
            << "k0 " << k0 << " len " << len << " hertzian " << hertzian;
}

} // namespace

TEST(PairGeometry, VectorPathHasThePortableBits) {
#ifndef DEM_AVX512
    GTEST_SKIP() << "built without AVX-512: only the portable loop exists";
#endif
    const Spheres s = random_pairs(200, 4 * pair_block_size, 7);
    std::size_t touching = 0;
    for (std::size_t k = 0; k < s.first.size(); ++k) {
        double d2 = 0;
        for (int a = 0; a < 3; ++a) {
            const double d = s.x[3 * s.first[k] + a] - s.x[3 * s.second[k] + a];
            d2 += d * d;
        }
        const double sum = s.rad[s.first[k]] + s.rad[s.second[k]];
        touching += d2 < sum * sum;
    }
    ASSERT_GT(touching, s.first.size() / 20) << "the sample must have pairs in contact";
    ASSERT_LT(touching, s.first.size()) << "and pairs apart";
    for (const std::ptrdiff_t len : {pair_block_size, std::ptrdiff_t{13}, std::ptrdiff_t{7},
                                     std::ptrdiff_t{8}, std::ptrdiff_t{0}})
        for (const std::ptrdiff_t k0 :
             {std::ptrdiff_t{0}, std::ptrdiff_t{3}, 2 * pair_block_size}) {
            expect_same_bits<false>(s, k0, len);
            expect_same_bits<true>(s, k0, len);
        }
}
