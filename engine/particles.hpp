// Particle data as a structure of arrays. Local index i is the position in these arrays; id[i]
// is the global id (the sphere's 0-based order in the input), which survives reordering and, later,
// migration between MPI ranks. Owned spheres come first, [0, n_owned); ghosts (periodic images
// now, spheres of neighbouring ranks later) follow in [n_owned, size()).
#pragma once

#include "engine/vec3.hpp"

#include <concepts>
#include <cstddef>
#include <cstdint>
#include <span>
#include <type_traits>
#include <vector>

namespace dem::engine {

struct Particles {
    std::vector<std::int64_t> id;
    std::vector<Vec3> position;
    std::vector<Vec3> velocity;
    std::vector<Vec3> angular_velocity;
    std::vector<Vec3> force;
    std::vector<Vec3> torque;
    std::vector<double> radius;
    std::vector<double> mass;        // d^3: one density for all spheres
    std::vector<double> inv_mass;    // 1 / mass
    std::vector<double> inv_inertia; // 1 / (2/5 m R^2)
    std::vector<std::uint8_t> fixed; // 1: excluded from integration, still exerts forces
    // Sum of the periodic wraps applied to the position: the unwrapped (continuous) trajectory
    // is position + wrap_offset. Owned spheres only matter; ghosts copy their owner's.
    std::vector<Vec3> wrap_offset;

    std::size_t n_owned = 0;
    // For ghost g (local index n_owned + k): the owner's local index and the image shift,
    // position[g] = position[ghost_owner[k]] + ghost_shift[k].
    std::vector<std::uint32_t> ghost_owner;
    std::vector<Vec3> ghost_shift;

    std::size_t size() const noexcept { return id.size(); }
    std::size_t n_ghosts() const noexcept { return id.size() - n_owned; }
    // Local index of the owned sphere a local index stands for (itself when owned).
    std::size_t owner_of(std::size_t i) const noexcept {
        return i < n_owned ? i : ghost_owner[i - n_owned];
    }

    // Appends an owned sphere at rest (only before ghosts exist).
    void add(std::int64_t global_id, const Vec3& x, double diameter, bool is_fixed);
    // Drops all ghosts (before they are rebuilt).
    void clear_ghosts() { keep_ghosts(0); }
    // Drops the ghosts after the first `n`.
    void keep_ghosts(std::size_t n);
    // Room for exactly n spheres and ghosts in every array (or their number, if more): appends up
    // to n move nothing, and no array keeps room it will not use.
    void set_capacity(std::size_t n);
    // Appends a ghost image of owned sphere `owner` shifted by `shift`.
    void add_ghost(std::size_t owner, const Vec3& shift);
    // Appends a ghost of each owned sphere of `owners`, all shifted by `shift` (one pass an array).
    void add_ghosts(std::span<const std::uint32_t> owners, const Vec3& shift);
    // Reorders the owned spheres: new index k holds old index order[k]. No ghosts may exist.
    // `buffer` is scratch, kept by the caller from one reorder to the next.
    void permute_owned(const std::vector<std::uint32_t>& order, std::vector<std::byte>& buffer);
};

// f(array) for each array of `p` with an entry per sphere and ghost, in this order (a checkpoint's
// too); ghost_owner and ghost_shift, the ghosts' own, are not among them. One list, so that an
// array added to Particles is added to every pass over all of them.
template <class P, class F>
requires std::same_as<std::remove_const_t<P>, Particles>
void for_each_sphere_array(P& p, F&& f) {
    f(p.id);
    f(p.position);
    f(p.velocity);
    f(p.angular_velocity);
    f(p.force);
    f(p.torque);
    f(p.radius);
    f(p.mass);
    f(p.inv_mass);
    f(p.inv_inertia);
    f(p.fixed);
    f(p.wrap_offset);
}

} // namespace dem::engine
