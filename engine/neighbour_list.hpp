// Verlet neighbour list: a flat half list of sphere pairs within R_i + R_j + skin, built from a
// cell list, with the tangential spring history stored beside each pair and carried across
// rebuilds (matched by the pair's spheres, which keep their local order between builds; a ghost
// stands for its owner), and the sphere-wall pairs with their history.
//
// Each physical pair appears once; `first` is an owned mobile sphere (when both are mobile, the
// one later in the local order, by the owner's index for a ghost), `second` may be fixed or a
// ghost (periodic image). So the force loop, which runs over `first` in order, finds the data of
// a mobile `second` among the spheres it has just passed, still in cache. A reorder turns pairs
// round; their springs are carried over with the sign turned. Pairs of
// two fixed spheres are left out: they exert no force that matters (neither moves). The force loop
// adds one result per pair to both spheres, and every sphere sums its pairs in pair order, so the
// forces are bit-identical for any thread count and Newton's third law holds exactly. Pairs are
// sorted by `first`.
#pragma once

#include "engine/boundaries.hpp"
#include "engine/particles.hpp"

#include <cstddef>
#include <cstdint>
#include <vector>

namespace dem::engine {

struct NeighbourSettings {
    double skin = 0.1;     // in d; rebuild when a sphere moved more than skin / 2
    int reorder_every = 8; // spatially reorder the spheres every this many rebuilds (0: never)
};

// Pairs found for one chunk of spheres in the build: the second spheres [0, used), and how many
// pairs each sphere of the chunk lists (its first sphere, written when the chunks are joined).
// One cache line each: threads update theirs all the time.
struct alignas(64) PairChunk {
    std::vector<std::uint32_t> second;
    std::vector<std::uint32_t> partners;
    std::size_t used = 0;
};

// Spheres per chunk of the parallel search (a chunk is the unit a free thread takes).
constexpr std::size_t search_chunk = 512;

struct NeighbourList {
    // Sphere pairs.
    std::vector<std::uint32_t> first, second; // local indices
    // Tangential history xi_t of each pair, in first's frame (structure of arrays: the force loop
    // reads and writes it with vector loads).
    std::vector<double> shear_x, shear_y, shear_z;

    // (The forces of the pairs are not kept: the force loop adds them to the spheres block by
    // block; Simulation::evaluate_contact_forces gives them for the results.)

    Vec3 spring(std::size_t k) const noexcept { return {shear_x[k], shear_y[k], shear_z[k]}; }
    void set_spring(std::size_t k, const Vec3& s) noexcept {
        shear_x[k] = s.x;
        shear_y[k] = s.y;
        shear_z[k] = s.z;
    }

    // Sphere-wall pairs, sorted by sphere.
    std::vector<std::uint32_t> wall_sphere; // owned local index
    std::vector<std::uint32_t> wall_index;  // index into the wall list
    std::vector<Vec3> wall_shear;

    std::vector<Vec3> position_at_build; // owned spheres
    double skin = 0.1;
    std::int64_t builds = 0;
    std::int64_t reorders = 0; // spatial reorders so far (each renumbers the spheres)

    // Scratch of the build, kept to spare allocations (and the faults of fresh pages): the chunks'
    // pair buffers, the reorder's buffer (one array of the spheres) and its sort, the cell grid's
    // arrays and the candidates in cell order.
    std::vector<PairChunk> scratch;
    std::vector<std::byte> reorder_buffer;
    struct Sort { // the reorder's: per sphere, its key, the order and the sort's other buffer;
                  // the new number of each old sphere and the old springs' runs by new number
        std::vector<std::uint64_t> key;
        std::vector<std::uint32_t> order, next, new_index, run_begin, run_end;
    } sort;
    struct Grid { // engine/neighbour_list.cpp
        std::vector<std::uint32_t> start, items, cell_of, count;
    } grid;
    struct Binned {
        std::vector<double> x, y, z, radius;
        std::vector<std::int32_t> key; // the pair rule's (see rebuild_neighbours)
    } binned;
    struct History {                                   // the last list's springs, during a build
        std::vector<std::uint32_t> run_begin, run_end; // by first sphere: its pairs
        std::vector<std::uint32_t> other; // per pair, the second sphere (a ghost's owner)
        std::vector<double> x, y, z;
    } history;

    // Frees the build's scratch (the next build allocates it again).
    void release_scratch() noexcept {
        scratch = {};
        reorder_buffer = {};
        sort = {};
        grid = {};
        binned = {};
        history = {};
    }
};

// The rebuild rule: a sphere at x moved more than half the skin from x_build, its position at the
// last build (the step applies it while it drifts the spheres).
inline bool moved_beyond_half_skin(const Vec3& x, const Vec3& x_build, double skin) noexcept {
    return 4 * norm2(x - x_build) > skin * skin;
}

// Some mobile owned sphere moved more than half the skin since the last build.
bool needs_rebuild(const Particles& p, const NeighbourList& nl);

// Rebuilds everything: wraps positions into the periodic box, reorders the spheres spatially
// (every reorder_every builds), recreates the periodic ghosts, bins, lists the pairs and the
// sphere-wall pairs, carries the spring history over and rebuilds the incidence rows.
void rebuild_neighbours(Particles& p, const Domain& domain, const std::vector<Wall>& walls,
                        const NeighbourSettings& settings, NeighbourList& nl);

// Copies the owners' positions and velocities to the listed ghosts (numbered from 0, the first
// ghost after the owned spheres); the force computation calls it for every ghost before the pairs.
void update_ghosts(Particles& p, const std::vector<std::uint32_t>& ghosts);

// The largest interaction distance between two spheres' centres for this packing.
double interaction_range(const Particles& p, double skin);

} // namespace dem::engine
