// Loops shorter than this run on one thread: forking a team costs more than it saves, and small
// test systems must not oversubscribe the cores when tests run side by side. Results do not
// depend on it (every parallel loop writes disjoint slots).
#pragma once

#include <cstddef>

namespace dem::engine {
inline constexpr std::ptrdiff_t parallel_threshold = 16384;
}
