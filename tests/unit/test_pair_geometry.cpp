// The hand-written AVX2 and AVX-512 pair geometry against the portable loop, and each vector path's
// pair kernel (engine/kernels.hpp) that this CPU has against the portable one: the same bits for
// every pair, in contact or not, with and without the per-pair masses, for block lengths that are
// and are not multiples of the vector width, and with pairs on the last sphere of the arrays (the
// masked loads).
#include "engine/kernels.hpp"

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
void expect_same_bits(const Spheres& s, std::ptrdiff_t k0, std::ptrdiff_t len, Isa isa) {
    const PairGeometryInputs in{s.x.data(),     s.v.data(),     s.w.data(),     s.rad.data(),
                                s.m_eff.data(), s.first.data(), s.second.data()};
    static PairGeometry fast, portable; // 36 KiB each: not on the test's stack
    std::memset(&fast, 0xff, sizeof fast);
    std::memset(&portable, 0xff, sizeof portable);
#ifdef DEM_AVX512
    if (isa == Isa::avx512)
        pair_geometry_avx512<hertzian>(in, k0, len, fast);
    else
        pair_geometry_avx2<hertzian>(in, k0, len, fast);
#endif
    pair_geometry_portable<hertzian>(in, k0, 0, len, portable);
    const auto n = static_cast<std::size_t>(len) * sizeof(double);
    for (const auto member : {&PairGeometry::nx, &PairGeometry::ny, &PairGeometry::nz,
                              &PairGeometry::xi, &PairGeometry::touch, &PairGeometry::m_eff,
                              &PairGeometry::vx, &PairGeometry::vy, &PairGeometry::vz})
        EXPECT_EQ(std::memcmp(fast.*member, portable.*member, n), 0)
            << to_string(isa) << " k0 " << k0 << " len " << len << " hertzian " << hertzian;
}

} // namespace

TEST(PairGeometry, HandWrittenPathsHaveThePortableBits) {
    if (!cpu_has(Isa::avx2))
        GTEST_SKIP() << "this CPU has neither AVX2 nor AVX-512";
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
            for (const Isa isa : {Isa::avx2, Isa::avx512})
                if (cpu_has(isa)) {
                    expect_same_bits<false>(s, k0, len, isa);
                    expect_same_bits<true>(s, k0, len, isa);
                }
        }
}

// A step's and an evaluation's kernel on every path this CPU has: forces, torques, springs and
// the largest overlap with the portable kernel's bits.
TEST(PairKernel, EveryVectorPathHasThePortableBits) {
    Spheres s = random_pairs(300, 3 * pair_block_size + 37, 11);
    ContactParams cp;
    cp.gamma_t = 3;
    std::mt19937_64 rng(5);
    std::uniform_real_distribution<double> u(-1e-3, 1e-3);
    std::vector<double> spring0(3 * s.first.size());
    for (double& x : spring0)
        x = u(rng);
    const auto n_pairs = static_cast<std::ptrdiff_t>(s.first.size());
    for (const bool hertzian : {false, true}) {
        cp.tangential_damping = hertzian ? TangentialDamping::hertzian : TangentialDamping::viscous;
        // The portable kernel's results, block by block, then each other path's.
        auto run = [&](Isa isa, std::vector<double>& springs, std::vector<double>& results,
                       double& worst) {
            springs = spring0;
            const std::size_t n = s.first.size();
            const PairLoop<double> L{{s.x.data(), s.v.data(), s.w.data(), s.rad.data(),
                                      s.m_eff.data(), s.first.data(), s.second.data()},
                                     springs.data(),
                                     springs.data() + n,
                                     springs.data() + 2 * n};
            const PairLoop<const double> E{L.in, springs.data(), springs.data() + n,
                                           springs.data() + 2 * n};
            static BlockResults res;
            results.clear();
            worst = 0;
            const Kernels& k = kernels_for(isa);
            for (std::ptrdiff_t k0 = 0; k0 < n_pairs; k0 += pair_block_size) {
                const std::ptrdiff_t k1 = std::min(n_pairs, k0 + pair_block_size);
                worst = std::max(worst, k.eval_block[hertzian](cp, 1e-3, E, k0, k1, res));
                for (const double* a : {res.fx, res.fy, res.fz, res.tx, res.ty, res.tz, res.touch})
                    results.insert(results.end(), a, a + (k1 - k0));
                worst = std::max(worst, k.step_block[hertzian](cp, 1e-3, L, k0, k1, res));
                for (const double* a : {res.fx, res.fy, res.fz, res.tx, res.ty, res.tz})
                    results.insert(results.end(), a, a + (k1 - k0));
            }
        };
        std::vector<double> springs_ref, results_ref;
        double worst_ref = 0;
        run(Isa::portable, springs_ref, results_ref, worst_ref);
        ASSERT_GT(worst_ref, 0);
        for (const Isa isa : available_isas()) {
            std::vector<double> springs, results;
            double worst = 0;
            run(isa, springs, results, worst);
            ASSERT_EQ(results.size(), results_ref.size());
            EXPECT_EQ(
                std::memcmp(results.data(), results_ref.data(), results.size() * sizeof(double)), 0)
                << to_string(isa) << " hertzian " << hertzian;
            EXPECT_EQ(
                std::memcmp(springs.data(), springs_ref.data(), springs.size() * sizeof(double)), 0)
                << to_string(isa) << " hertzian " << hertzian;
            EXPECT_EQ(worst, worst_ref);
        }
    }
}
