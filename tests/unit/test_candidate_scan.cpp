// Each vector path's candidate scan of the neighbour search (engine/kernels.hpp) that this CPU
// has, against the portable loop: the same partners in the same order for rows of every length
// around the vector width, with candidates at and either side of the cut-off and of the key rule,
// and a row that ends at the arrays' end (the masked loads read nothing past it).
#include "engine/kernels.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

using namespace dem::engine;

namespace {

struct Candidates {
    std::vector<double> x, y, z, radius;
    std::vector<std::int32_t> key;
    std::vector<std::uint32_t> item;
    CandidateRows rows() const {
        return {x.data(), y.data(), z.data(), radius.data(), key.data(), item.data()};
    }
};

// n candidates around the origin, about half of them within reach of a sphere there; every
// fifth exactly at the cut-off distance along x (the strict test must reject it in both paths).
Candidates random_candidates(std::size_t n, double reach, unsigned seed) {
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<double> u(-1.2, 1.2), r(0.4, 0.6);
    std::uniform_int_distribution<std::int32_t> k(-1, 40);
    Candidates c;
    for (std::size_t s = 0; s < n; ++s) {
        const double rad = r(rng);
        if (s % 5 == 0) {
            c.x.push_back(reach + rad);
            c.y.push_back(0);
            c.z.push_back(0);
        } else {
            c.x.push_back(u(rng));
            c.y.push_back(u(rng));
            c.z.push_back(u(rng));
        }
        c.radius.push_back(rad);
        c.key.push_back(k(rng));
        c.item.push_back(static_cast<std::uint32_t>(1000 + s));
    }
    return c;
}

} // namespace

TEST(CandidateScan, EveryVectorPathListsThePortablePartners) {
    for (const Isa isa : available_isas()) {
        SCOPED_TRACE(to_string(isa));
        const Kernels::Scan scan_candidates = kernels_for(isa).scan_candidates;
        const double reach = 0.55;
        const Candidates c = random_candidates(400, reach, 11);
        std::size_t partners = 0, rejected = 0;
        for (std::uint32_t begin : {0u, 3u, 17u})
            for (std::uint32_t len = 0; len <= 33; ++len) {
                const std::uint32_t end = begin + len;
                for (std::int32_t key : {-1, 0, 20, 41}) {
                    std::vector<std::uint32_t> fast(len + 5 + candidate_scan_slack, 7u);
                    std::vector<std::uint32_t> portable(fast);
                    // Appended after 5 entries already there: the earlier ones must stay.
                    const std::size_t n_fast = scan_candidates(c.rows(), begin, end, 0.01, -0.02,
                                                               0.03, reach, key, fast.data(), 5);
                    const std::size_t n_portable = scan_candidates_portable(
                        c.rows(), begin, end, 0.01, -0.02, 0.03, reach, key, portable.data(), 5);
                    ASSERT_EQ(n_fast, n_portable) << "begin " << begin << " len " << len;
                    for (std::size_t q = 0; q < n_fast; ++q)
                        EXPECT_EQ(fast[q], portable[q]) << "entry " << q << " len " << len;
                    partners += n_fast - 5;
                    rejected += len - (n_fast - 5);
                }
            }
        EXPECT_GT(partners, 500u); // both outcomes were exercised
        EXPECT_GT(rejected, 500u);
        // The last candidates of the arrays, in a row with a tail (masked loads).
        std::vector<std::uint32_t> fast(32, 0), portable(32, 0);
        const std::size_t n_fast =
            scan_candidates(c.rows(), 387, 400, 0, 0, 0, reach, 41, fast.data(), 0);
        const std::size_t n_portable =
            scan_candidates_portable(c.rows(), 387, 400, 0, 0, 0, reach, 41, portable.data(), 0);
        ASSERT_EQ(n_fast, n_portable);
        for (std::size_t q = 0; q < n_fast; ++q)
            EXPECT_EQ(fast[q], portable[q]);
    }
}

TEST(CandidateScan, PartnersAreThoseWithinReachAndBelowTheKey) {
    // The rule itself, on the path the build uses: within reach + radius (strictly) and of a
    // smaller key.
    const double reach = 0.55;
    const Candidates c = random_candidates(64, reach, 3);
    std::vector<std::uint32_t> out(64 + candidate_scan_slack);
    const std::size_t n =
        active_kernels().scan_candidates(c.rows(), 0, 64, 0, 0, 0, reach, 20, out.data(), 0);
    std::vector<std::uint32_t> expected;
    for (std::size_t s = 0; s < 64; ++s) {
        const double d = std::sqrt(c.x[s] * c.x[s] + c.y[s] * c.y[s] + c.z[s] * c.z[s]);
        if (c.key[s] < 20 && d < reach + c.radius[s] && s % 5 != 0)
            expected.push_back(c.item[s]);
    }
    ASSERT_EQ(n, expected.size());
    for (std::size_t q = 0; q < n; ++q)
        EXPECT_EQ(out[q], expected[q]);
}
