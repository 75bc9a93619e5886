// The loop helpers of engine/parallel.hpp: every index runs exactly once, whatever the length,
// the chunk and the number of threads (a thread that finishes its share helps with the others').
#include "engine/parallel.hpp"

#include <gtest/gtest.h>

#include <omp.h>

#include <vector>

using namespace dem::engine;

TEST(Parallel, SharesRunEveryIndexOnce) {
    const int threads_before = omp_get_max_threads();
    for (int threads : {1, 2, 3, 7})
        for (std::ptrdiff_t n : {0, 1, 5, 511, 4096, 100003})
            for (std::ptrdiff_t chunk : {1, 7, 4096}) {
                omp_set_num_threads(threads);
                std::vector<int> runs(static_cast<std::size_t>(n), 0);
                parallel_for_shares(n, true, chunk, [&](std::ptrdiff_t i) {
                    // Uneven work, so that some thread runs out of its share early.
                    volatile double sink = 0;
                    for (std::ptrdiff_t k = 0; k < i % 13 * 20; ++k)
                        sink = sink + 1.0;
                    ++runs[static_cast<std::size_t>(i)]; // one thread per index: no race
                });
                for (std::ptrdiff_t i = 0; i < n; ++i)
                    ASSERT_EQ(runs[static_cast<std::size_t>(i)], 1)
                        << "index " << i << " of " << n << ", chunk " << chunk << ", " << threads
                        << " threads";
            }
    omp_set_num_threads(threads_before);
}

TEST(Parallel, SharesRunInOrderOnOneThreadWhenNotParallel) {
    std::vector<std::ptrdiff_t> order;
    parallel_for_shares(100, false, 7, [&](std::ptrdiff_t i) { order.push_back(i); });
    ASSERT_EQ(order.size(), 100u);
    for (std::ptrdiff_t i = 0; i < 100; ++i)
        EXPECT_EQ(order[static_cast<std::size_t>(i)], i);
}
