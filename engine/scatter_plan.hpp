// The scatter plan of the force loop (engine/force_loop.cpp): how the pair list splits over
// threads so that every sphere's force is summed in pair order, as one thread would, and the
// free functions that make it for a pair list.
#pragma once

#include "engine/neighbour_list.hpp"
#include "engine/particles.hpp"
#include "engine/term_queue.hpp"
#include "engine/vec3.hpp"

#include <cstddef>
#include <cstdint>
#include <vector>

namespace dem::engine {

// How the force loop splits the pair list over threads: contiguous ranges of pairs, and for each
// owned sphere the lowest range with a pair on it (that range adds to the sphere directly).
struct ScatterPlan {
    std::vector<std::uint32_t> range_start;
    std::vector<std::uint16_t> first_range;
    // The last plan's first_range, and the reorders of the list it was made after: a fixed sphere
    // no pair touches keeps its weight as its force from plan to plan, set again only when a pair
    // touched it in the last plan or the spheres were renumbered since.
    std::vector<std::uint16_t> last_range;
    std::int64_t reorders = -1;
    std::vector<std::uint32_t> sphere_start,
        spheres;               // range r's spheres: [sphere_start[r], ..[r+1])
    struct alignas(64) Queue { // one cache line each: the ranges append to theirs concurrently
        TermQueue terms;
        double busy = 0; // seconds the range took since the plan was made
    };
    std::vector<Queue> queued; // per range, the terms for lower ranges' spheres
    // Per range, in pair order, its pairs with an end whose term is queued (a lower range touches
    // that sphere): the scatter adds the terms of every other pair directly, without looking up
    // either sphere's range and branching on it at every pair. Range 0 has none.
    struct QueuedEnds {
        std::uint32_t pair;
        bool first, second; // which ends are queued
    };
    std::vector<std::vector<QueuedEnds>> queued_ends;
    // Fraction of the pairs each range gets, balanced by the measured speed of the ranges (a core
    // that is slower or busier gets less). The bits do not depend on the split.
    std::vector<double> share;
    std::vector<std::size_t> sphere_split; // kick and drift: part r is [split[r], split[r + 1])
    // Per range, the mobile spheres of other parts it reads (their last writer is another
    // thread), each with its first pair, in pair order. Before each block of pairs the range reads
    // those the next block needs, so that their cache lines, each held by the other core, come
    // over many at a time instead of one miss at a time in the pair loop. `sphere` is the owned
    // sphere, or its halo copy once the plan has made one.
    struct RemoteSphere {
        std::uint32_t sphere, first_pair;
    };
    std::vector<std::vector<RemoteSphere>> remote;
    // Halo copies: when the mobile spheres come first, each range reads the other parts' spheres
    // from copies of their position, velocity and spin, ghosts with a zero shift (no periodic image
    // has one) after the periodic ones, which the owner's thread writes after its drift. Without
    // them the drift would store into the spheres' own lines, scattered and each last read by the
    // other core, which must hand each back first; the copies are packed, in the order the range
    // reads them, and written in one pass. The pair geometry of such a range reads `halo_second`,
    // its pairs' second spheres with the copies in place of the owners (the scatter, the results
    // and the next build keep the owners of nl.second).
    struct HaloCopy {
        std::uint32_t owner, copy;
    };
    std::vector<std::vector<HaloCopy>> halo_copies;      // per part, in copy order
    std::vector<std::vector<std::uint32_t>> halo_second; // per range: pairs [range_start[r], ..)
    std::size_t halo_begin = 0; // the ghost number of the first copy (the ghosts before: images)
    bool halo_written = false;  // the drift wrote the copies since the last force computation
    // Per range and local index, the number of the last plan that listed that sphere or ghost for
    // the range (in `remote` or `own_ghosts`), so that each is listed once without a sort; for a
    // fixed sphere, of the last plan in which the range touched it (its lowest range is found
    // from these).
    std::vector<std::vector<std::uint32_t>> listed;
    std::uint32_t epoch = 0;
    // Ghosts (numbered from 0) that only range r reads, updated by it before its pairs, so that
    // they are written in the cache that reads them; the others (read by several ranges or by
    // none) are updated before the ranges start.
    std::vector<std::vector<std::uint32_t>> own_ghosts;
    std::vector<std::uint32_t> other_ghosts;
    std::vector<double> m_eff; // per pair, for hertzian tangential damping
    std::int64_t builds = -1;  // neighbour build the plan was made for
    double seconds = 0;        // the time plan_scatter took to make it
};

// What a plan is made from: the spheres (the plan adds its halo copies to them as ghosts, and
// gives a fixed sphere that no pair touches its weight as its force), the pair list, where the
// mobile spheres end (they come first when `mobile_first`) and gravity.
struct ScatterInput {
    Particles& particles;
    const NeighbourList& nl;
    std::size_t mobile_end = 0;
    bool mobile_first = false;
    Vec3 gravity;
};

// A new plan of `ranges` ranges for the list, its shares moved towards what balanced the last
// plan's measured times.
void plan_scatter(ScatterPlan& plan, const ScatterInput& in, int ranges);

// The ghosts before the plan's halo copies (all of them when the plan is of an older list).
std::size_t ghosts_without_halo(const ScatterPlan& plan, const Particles& p,
                                const NeighbourList& nl) noexcept;

} // namespace dem::engine
