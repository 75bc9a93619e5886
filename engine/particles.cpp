#include "engine/particles.hpp"

#include "engine/parallel.hpp"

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

void Particles::clear_ghosts() {
    const std::size_t n = n_owned;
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
    ghost_owner.clear();
    ghost_shift.clear();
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

template <class T>
static void apply_order(std::vector<T>& v, const std::vector<std::uint32_t>& order) {
    std::vector<T> out(order.size());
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
