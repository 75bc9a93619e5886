// Loops shorter than this run on one thread: forking a team costs more than it saves, and small
// test systems must not oversubscribe the cores when tests run side by side. Results do not
// depend on it (every parallel loop writes disjoint slots).
//
// A loop that stays on one thread must not enter an OpenMP region at all: a region with a false
// if clause still costs about 1.5 us (libgomp sets up a team of one), and a 2k-sphere system
// makes a step in ~25 us, with a dozen such loops in each of its frequent neighbour builds.
#pragma once

#include <cstddef>

namespace dem::engine {

inline constexpr std::ptrdiff_t parallel_threshold = 16384;

// body(i) for i in [0, n): on the team in chunks of `chunk` taken by free threads when
// `parallel`, else in order on this thread.
template <class Body>
void parallel_for(std::ptrdiff_t n, bool parallel, std::ptrdiff_t chunk, Body&& body) {
    if (!parallel) {
        for (std::ptrdiff_t i = 0; i < n; ++i)
            body(i);
        return;
    }
#pragma omp parallel for schedule(dynamic, chunk)
    for (std::ptrdiff_t i = 0; i < n; ++i)
        body(i);
}

// body(i) for i in [0, n): on the team in equal contiguous shares when `parallel` (for loops whose
// shares should meet the same data as another loop's), else in order on this thread.
template <class Body>
void parallel_for_static(std::ptrdiff_t n, bool parallel, Body&& body) {
    if (!parallel) {
        for (std::ptrdiff_t i = 0; i < n; ++i)
            body(i);
        return;
    }
#pragma omp parallel for schedule(static)
    for (std::ptrdiff_t i = 0; i < n; ++i)
        body(i);
}

} // namespace dem::engine
