// Sizing the arrays that a pass overwrites entirely, which the step's builds and plans make again
// and again.
#pragma once

#include <cstddef>
#include <vector>

namespace dem::engine {

// Sizes v to n elements for a pass that writes every one of them. When it must grow, the old
// contents are not copied (a resize would copy them and double the room; an assign would take
// exactly n, and so move again at the next growth), and the new room has 1/16 to spare: a packing
// that compacts lists a few more pairs at each build, and a plan's ranges change size with their
// shares. Each move also faults in fresh pages, on one thread: for the per-pair arrays of a large
// packing, a large part of a build's time.
template <class T>
void size_for_overwrite(std::vector<T>& v, std::size_t n) {
    if (n > v.capacity()) {
        std::vector<T>().swap(v); // freed first: the old and the new room are never both held
        v.reserve(n + n / 16);
    }
    v.resize(n);
}

// Room for n entries in the spheres' arrays and a few per cent more, for the halo copies: not the
// twice as many that appends to full arrays would give, which would move large arrays into fresh
// pages at every reorder.
inline std::size_t with_room_for_copies(std::size_t n) {
    return n + n / 32;
}

} // namespace dem::engine
