#include "engine/particles.hpp"

#include "engine/parallel.hpp"

#include <algorithm>
#include <cstring>
#include <stdexcept>
#include <type_traits>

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
    for_each_sphere_array(*this, [&](auto& v) { truncate(v, n); });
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
    for_each_sphere_array(*this, [&](auto& v) { set_capacity_of(v, n); });
    set_capacity_of(ghost_owner, n - std::min(n, n_owned));
    set_capacity_of(ghost_shift, n - std::min(n, n_owned));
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
    for_each_sphere_array(*this, [&](auto& v) { append_of(v, owners); });
    for (std::size_t k = at; k < size(); ++k) { // a ghost's own: its shift, and no sums yet
        position[k] += shift;
        force[k] = Vec3{};
        torque[k] = Vec3{};
    }
    ghost_owner.insert(ghost_owner.end(), owners.begin(), owners.end());
    ghost_shift.resize(ghost_shift.size() + owners.size(), shift);
}

void Particles::add_ghost(std::size_t owner, const Vec3& shift) {
    const std::uint32_t one[] = {static_cast<std::uint32_t>(owner)};
    add_ghosts(one, shift);
}

// v[k] = v[order[k]] for every k, through `buffer` (bytes, grown when too small and kept): the
// arrays stay where they are, with their capacity (room for the ghosts and halo copies that follow
// a reorder), and no fresh pages are faulted in, as a new array for each of the 12 would be at
// every reorder.
template <class T>
static void apply_order(std::vector<T>& v, const std::vector<std::uint32_t>& order,
                        std::vector<std::byte>& buffer) {
    static_assert(std::is_trivially_copyable_v<T>);
    const std::size_t n = order.size();
    if (buffer.size() < n * sizeof(T))
        buffer.resize(n * sizeof(T));
    std::byte* out = buffer.data();
    const T* in = v.data();
    const auto n_signed = static_cast<std::ptrdiff_t>(n);
    const bool parallel = n_signed > parallel_threshold;
    parallel_for_static(n_signed, parallel, [&](std::ptrdiff_t k) {
        std::memcpy(out + static_cast<std::size_t>(k) * sizeof(T),
                    in + order[static_cast<std::size_t>(k)], sizeof(T));
    });
    // Back in blocks, each thread the block it gathered.
    constexpr std::ptrdiff_t block = 4096;
    const std::ptrdiff_t blocks = (n_signed + block - 1) / block;
    T* back = v.data();
    parallel_for_static(blocks, parallel, [&](std::ptrdiff_t b) {
        const auto lo = static_cast<std::size_t>(b * block);
        const std::size_t count = std::min<std::size_t>(n - lo, block);
        std::memcpy(back + lo, out + lo * sizeof(T), count * sizeof(T));
    });
}

void Particles::permute_owned(const std::vector<std::uint32_t>& order,
                              std::vector<std::byte>& buffer) {
    if (n_ghosts() != 0 || order.size() != n_owned)
        throw std::logic_error("Particles::permute_owned needs owned spheres only");
    for_each_sphere_array(*this, [&](auto& v) { apply_order(v, order, buffer); });
}

} // namespace dem::engine
