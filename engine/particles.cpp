#include "engine/particles.hpp"

#include "engine/parallel.hpp"

#include <algorithm>
#include <cassert>
#include <stdexcept>

namespace dem::engine {

void Particles::add(std::int64_t global_id, const Vec3& x, double diameter, bool is_fixed) {
    if (n_ghosts() != 0)
        throw std::logic_error("Particles::add with ghosts present");
    const double r = 0.5 * diameter;
    const double m = diameter * diameter * diameter;
    id.push_back(global_id);
    position.push_back(x);
    velocity.push_back({});
    angular_velocity.push_back({});
    force.push_back({});
    torque.push_back({});
    radius.push_back(r);
    mass.push_back(m);
    inv_mass.push_back(1.0 / m);
    inv_inertia.push_back(1.0 / (0.4 * m * r * r));
    fixed.push_back(is_fixed ? 1 : 0);
    wrap_offset.push_back({});
    ++n_owned;
}

template <class T>
static void truncate(std::vector<T>& v, std::size_t n) {
    v.resize(n);
}

void Particles::keep_ghosts(std::size_t ghosts) {
    if (ghosts > n_ghosts())
        throw std::logic_error("Particles::keep_ghosts: more ghosts than there are");
    const std::size_t n = n_owned + ghosts;
    truncate(id, n);
    truncate(position, n);
    truncate(velocity, n);
    truncate(angular_velocity, n);
    truncate(force, n);
    truncate(torque, n);
    truncate(radius, n);
    truncate(mass, n);
    truncate(inv_mass, n);
    truncate(inv_inertia, n);
    truncate(fixed, n);
    truncate(wrap_offset, n);
    truncate(ghost_owner, ghosts);
    truncate(ghost_shift, ghosts);
}

template <class T>
static void set_capacity_of(std::vector<T>& v, std::size_t n) {
    n = std::max(n, v.size());
    if (v.capacity() == n)
        return;
    std::vector<T> room;
    room.reserve(n);
    room.assign(v.begin(), v.end());
    v.swap(room);
}

void Particles::set_capacity(std::size_t n) {
    set_capacity_of(id, n);
    set_capacity_of(position, n);
    set_capacity_of(velocity, n);
    set_capacity_of(angular_velocity, n);
    set_capacity_of(force, n);
    set_capacity_of(torque, n);
    set_capacity_of(radius, n);
    set_capacity_of(mass, n);
    set_capacity_of(inv_mass, n);
    set_capacity_of(inv_inertia, n);
    set_capacity_of(fixed, n);
    set_capacity_of(wrap_offset, n);
    set_capacity_of(ghost_owner, n - std::min(n, n_owned));
    set_capacity_of(ghost_shift, n - std::min(n, n_owned));
}

void Particles::add_ghost(std::size_t owner, const Vec3& shift) {
    assert(owner < n_owned);
    id.push_back(id[owner]);
    position.push_back(position[owner] + shift);
    velocity.push_back(velocity[owner]);
    angular_velocity.push_back(angular_velocity[owner]);
    force.push_back({});
    torque.push_back({});
    radius.push_back(radius[owner]);
    mass.push_back(mass[owner]);
    inv_mass.push_back(inv_mass[owner]);
    inv_inertia.push_back(inv_inertia[owner]);
    fixed.push_back(fixed[owner]);
    wrap_offset.push_back(wrap_offset[owner]);
    ghost_owner.push_back(static_cast<std::uint32_t>(owner));
    ghost_shift.push_back(shift);
}

// Appends v[owner] for each owner.
template <class T>
static void append_of(std::vector<T>& v, std::span<const std::uint32_t> owners) {
    const std::size_t at = v.size();
    v.resize(at + owners.size());
    for (std::size_t k = 0; k < owners.size(); ++k)
        v[at + k] = v[owners[k]];
}

void Particles::add_ghosts(std::span<const std::uint32_t> owners, const Vec3& shift) {
    for (const std::uint32_t o : owners)
        if (o >= n_owned)
            throw std::logic_error("Particles::add_ghosts: owner is not an owned sphere");
    const std::size_t at = size();
    append_of(id, owners);
    append_of(position, owners);
    for (std::size_t k = at; k < size(); ++k)
        position[k] += shift;
    append_of(velocity, owners);
    append_of(angular_velocity, owners);
    force.resize(at + owners.size());
    torque.resize(at + owners.size());
    append_of(radius, owners);
    append_of(mass, owners);
    append_of(inv_mass, owners);
    append_of(inv_inertia, owners);
    append_of(fixed, owners);
    append_of(wrap_offset, owners);
    ghost_owner.insert(ghost_owner.end(), owners.begin(), owners.end());
    ghost_shift.resize(ghost_shift.size() + owners.size(), shift);
}

template <class T>
static void apply_order(std::vector<T>& v, const std::vector<std::uint32_t>& order) {
    // With the capacity kept: the ghosts appended after a reorder would otherwise move every
    // array of the spheres again (14 ms at 36k, twice its size, in fresh pages).
    std::vector<T> out;
    out.reserve(v.capacity());
    out.resize(order.size());
    const auto n = static_cast<std::ptrdiff_t>(order.size());
    parallel_for_static(n, n > parallel_threshold, [&](std::ptrdiff_t k) {
        out[static_cast<std::size_t>(k)] = v[order[static_cast<std::size_t>(k)]];
    });
    v.swap(out);
}

void Particles::permute_owned(const std::vector<std::uint32_t>& order) {
    if (n_ghosts() != 0 || order.size() != n_owned)
        throw std::logic_error("Particles::permute_owned needs owned spheres only");
    apply_order(id, order);
    apply_order(position, order);
    apply_order(velocity, order);
    apply_order(angular_velocity, order);
    apply_order(force, order);
    apply_order(torque, order);
    apply_order(radius, order);
    apply_order(mass, order);
    apply_order(inv_mass, order);
    apply_order(inv_inertia, order);
    apply_order(fixed, order);
    apply_order(wrap_offset, order);
}

} // namespace dem::engine
