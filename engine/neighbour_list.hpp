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

    // Force slots: owned sphere i owns slots [row[i], row[i + 1]), one per pair it (or a ghost of
    // it) takes part in, in pair order. Pair k writes the force and torque on its first sphere
    // into slot_first[k] and on its second into slot_second[k]; a sphere's total is the sum of
    // its slots in order.
    std::vector<std::uint32_t> row;
    std::vector<std::uint32_t> slot_first, slot_second;
    std::vector<Vec3> slot_force, slot_torque; // written by the force loop every step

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
