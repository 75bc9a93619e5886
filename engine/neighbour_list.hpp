// Verlet neighbour list: a flat half list of sphere pairs within R_i + R_j + skin, built from a
// cell list, with the tangential spring history stored beside each pair and carried across
// rebuilds (matched by the pair's global ids), and the sphere-wall pairs with their history.
//
// Each physical pair appears once; `first` is an owned mobile sphere (the one with the lower
// global id when both are mobile), `second` may be fixed or a ghost (periodic image). Pairs of
// two fixed spheres are left out: they exert no force that matters (neither moves). The force loop
// writes one result per pair; the incidence rows then let every owned sphere sum its pairs in a
// fixed order, so the forces are bit-identical for any thread count and Newton's third law holds
// exactly.
#pragma once

#include "engine/boundaries.hpp"
#include "engine/particles.hpp"

#include <cstdint>
#include <vector>

namespace dem::engine {

struct NeighbourSettings {
    double skin = 0.1;     // in d; rebuild when a sphere moved more than skin / 2
    int reorder_every = 8; // spatially reorder the spheres every this many rebuilds (0: never)
};

struct NeighbourList {
    // Sphere pairs.
    std::vector<std::uint32_t> first, second; // local indices
    std::vector<Vec3> shear;                  // tangential history xi_t, in first's frame

    // This step's result of each pair (structure of arrays, written by the vectorised force
    // loop): the force on first, and n x F_t (the torque on a sphere of radius R is -R times it).
    std::vector<double> force_x, force_y, force_z, nft_x, nft_y, nft_z;

    // Incidence rows over owned spheres: entries [row[i], row[i + 1]) are (pair << 1) | role,
    // role 0 when i is the pair's first, 1 when i (or a ghost of it) is its second. A sphere
    // sums its pairs in this order: the same bits for any thread count.
    std::vector<std::uint32_t> row, entry;

    Vec3 pair_force(std::size_t k) const noexcept { return {force_x[k], force_y[k], force_z[k]}; }

    // Sphere-wall pairs, sorted by sphere.
    std::vector<std::uint32_t> wall_sphere; // owned local index
    std::vector<std::uint32_t> wall_index;  // index into the wall list
    std::vector<Vec3> wall_shear;
    std::vector<Vec3> wall_force; // force of the wall on the sphere (this step)

    std::vector<Vec3> position_at_build; // owned spheres
    double skin = 0.1;
    std::int64_t builds = 0;

    std::vector<std::vector<std::uint32_t>> scratch; // per-thread pair buffers of the build
};

// Largest displacement of a mobile owned sphere since the last build exceeds skin / 2.
bool needs_rebuild(const Particles& p, const NeighbourList& nl);

// Rebuilds everything: wraps positions into the periodic box, reorders the spheres spatially
// (every reorder_every builds), recreates the periodic ghosts, bins, lists the pairs and the
// sphere-wall pairs, carries the spring history over and rebuilds the incidence rows.
void rebuild_neighbours(Particles& p, const Domain& domain, const std::vector<Wall>& walls,
                        const NeighbourSettings& settings, NeighbourList& nl);

// Copies owners' positions and velocities to their ghosts (after every drift).
void update_ghosts(Particles& p);

// The largest interaction distance between two spheres' centres for this packing.
double interaction_range(const Particles& p, double skin);

} // namespace dem::engine
