// The queue of a force range's terms (engine/term_queue.hpp): every term comes back, in order and
// with its exact values, across the growth of its storage, and each fills its own cache line.
#include "engine/term_queue.hpp"

#include <gtest/gtest.h>

#include <cstdint>
#include <vector>

namespace dem::engine {
namespace {

Vec3 force_of(std::uint32_t k) {
    return {1.0 / (k + 1), -0.5 * k, 1e-300 * k};
}
Vec3 torque_of(std::uint32_t k) {
    return {-1.0 * k, 3.0 / (k + 7), 0.1 + k};
}

TEST(TermQueue, KeepsEveryTermInOrderAcrossGrowth) {
    TermQueue queue;
    EXPECT_EQ(queue.begin(), queue.end());
    for (int round = 0; round < 2; ++round) { // the second round reuses the storage
        queue.clear();
        const std::uint32_t n = round == 0 ? 5000 : 3;
        for (std::uint32_t k = 0; k < n; ++k)
            queue.push(7 * k, force_of(k), torque_of(k));
        queue.publish();
        ASSERT_EQ(queue.end() - queue.begin(), static_cast<std::ptrdiff_t>(n));
        std::uint32_t k = 0;
        for (const QueuedTerm& term : queue) {
            EXPECT_EQ(reinterpret_cast<std::uintptr_t>(&term) % 64, 0u);
            EXPECT_EQ(term.sphere, 7 * k);
            for (int a = 0; a < 3; ++a) {
                EXPECT_EQ(term.force[a], force_of(k)[a]);
                EXPECT_EQ(term.torque[a], torque_of(k)[a]);
            }
            ++k;
        }
    }
}

} // namespace
} // namespace dem::engine
