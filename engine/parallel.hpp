// Loops shorter than this run on one thread: forking a team costs more than it saves, and small
// test systems must not oversubscribe the cores when tests run side by side. Results do not
// depend on it (every parallel loop writes disjoint slots).
//
// A loop that stays on one thread must not enter an OpenMP region at all: a region with a false
// if clause still sets up a team of one (libgomp), a fixed cost that a small system, whose steps
// are short and whose neighbour builds are frequent, would pay a dozen times a build.
#pragma once

#include <omp.h>

#include <algorithm>
#include <atomic>
#include <cstddef>
#include <vector>

namespace dem::engine {

inline constexpr std::ptrdiff_t parallel_threshold = 16384;

// body(i) for i in [0, n), in order, on this thread.
template <class Body>
void run_in_order(std::ptrdiff_t n, Body&& body) {
    for (std::ptrdiff_t i = 0; i < n; ++i)
        body(i);
}

// body(i) for i in [0, n): on the team in chunks of `chunk` taken by free threads when
// `parallel`, else in order on this thread.
template <class Body>
void parallel_for(std::ptrdiff_t n, bool parallel, std::ptrdiff_t chunk, Body&& body) {
    if (!parallel)
        return run_in_order(n, body);
#pragma omp parallel for schedule(dynamic, chunk)
    for (std::ptrdiff_t i = 0; i < n; ++i)
        body(i);
}

// body(i) for i in [0, n): when `parallel`, each thread of the team runs the chunks of its own
// equal contiguous share first, in order, then helps with the others' shares from their next
// untaken chunk; else in order on this thread. What a share writes stays in its thread's cache,
// as in a static split (which matters where the cores share no cache), and a slower core still
// gets help.
template <class Body>
void parallel_for_shares(std::ptrdiff_t n, bool parallel, std::ptrdiff_t chunk, Body&& body) {
    if (!parallel)
        return run_in_order(n, body);
    struct alignas(64) Share { // one cache line each: the threads take chunks concurrently
        std::atomic<std::ptrdiff_t> next{0};
        std::ptrdiff_t end = 0;
    };
    std::vector<Share> shares(static_cast<std::size_t>(omp_get_max_threads()));
#pragma omp parallel
    {
        const int team = omp_get_num_threads(), me = omp_get_thread_num();
        Share& mine = shares[static_cast<std::size_t>(me)];
        mine.next.store(n * me / team, std::memory_order_relaxed);
        mine.end = n * (me + 1) / team;
#pragma omp barrier
        for (int k = 0; k < team; ++k) {
            Share& share = shares[static_cast<std::size_t>((me + k) % team)];
            for (;;) {
                const std::ptrdiff_t lo = share.next.fetch_add(chunk, std::memory_order_relaxed);
                if (lo >= share.end)
                    break;
                for (std::ptrdiff_t i = lo, hi = std::min(share.end, lo + chunk); i < hi; ++i)
                    body(i);
            }
        }
    }
}

// body(i) for i in [0, n): on the team in equal contiguous shares when `parallel` (for loops whose
// shares should meet the same data as another loop's), else in order on this thread.
template <class Body>
void parallel_for_static(std::ptrdiff_t n, bool parallel, Body&& body) {
    if (!parallel)
        return run_in_order(n, body);
#pragma omp parallel for schedule(static)
    for (std::ptrdiff_t i = 0; i < n; ++i)
        body(i);
}

} // namespace dem::engine
