// The complete dynamic state of a simulation, saved and restored for checkpoints
// (Simulation::save_state, restore_state).
#include "engine/simulation.hpp"

#include "engine/state_io.hpp"

#include <stdexcept>
#include <string>

namespace dem::engine {

namespace {
constexpr std::uint64_t state_magic = 0x33544154534d4544ULL; // "DEMSTAT3" (2: without loads)

void put_wall(std::ostream& out, const Wall& w) {
    using namespace state_io;
    put(out, static_cast<std::int32_t>(w.kind));
    put(out, w.point);
    put(out, w.normal);
    put(out, static_cast<std::int32_t>(w.axis));
    put(out, w.radius);
    put(out, w.velocity);
}

Wall get_wall(std::istream& in) {
    using namespace state_io;
    Wall w;
    std::int32_t kind = 0, axis = 0;
    get(in, kind);
    get(in, w.point);
    get(in, w.normal);
    get(in, axis);
    get(in, w.radius);
    get(in, w.velocity);
    if ((kind != 0 && kind != 1) || axis < 0 || axis > 2)
        throw std::runtime_error("simulation state corrupt: wall");
    w.kind = static_cast<Wall::Kind>(kind);
    w.axis = axis;
    return w;
}
} // namespace

void Simulation::save_state(std::ostream& out) const {
    using namespace state_io;
    put(out, state_magic);
    put(out, step_);
    put(out, time_);
    // The loads of the moment (engine/loads.cpp).
    put(out, cfg_.gravity);
    put(out, static_cast<std::uint64_t>(cfg_.walls.size()));
    for (const Wall& w : cfg_.walls)
        put_wall(out, w);
    put_vec(out, wall_point_at_build_);
    put(out, cfg_.domain.lo);
    put(out, cfg_.domain.hi);
    put(out, cell_rate_);
    // Without the halo copies, which the plan remakes.
    const std::size_t ghosts = ghosts_without_halo(plan_, p_, nl_), n = p_.n_owned + ghosts;
    put(out, static_cast<std::uint64_t>(p_.n_owned));
    for_each_sphere_array(p_, [&](const auto& v) { put_prefix(out, v, n); });
    put_prefix(out, p_.ghost_owner, ghosts);
    put_prefix(out, p_.ghost_shift, ghosts);
    put_vec(out, nl_.first);
    put_vec(out, nl_.second);
    put_vec(out, nl_.shear_x);
    put_vec(out, nl_.shear_y);
    put_vec(out, nl_.shear_z);
    put_vec(out, nl_.wall_sphere);
    put_vec(out, nl_.wall_index);
    put_vec(out, nl_.wall_shear);
    put_vec(out, nl_.position_at_build);
    put(out, nl_.skin);
    put(out, nl_.builds);
    put(out, max_overlap_);
    put(out, state_magic);
}

void Simulation::restore_state(std::istream& in) {
    using namespace state_io;
    std::uint64_t magic = 0, n_owned = 0;
    get(in, magic);
    if (magic != state_magic)
        throw std::runtime_error("not a simulation state");
    get(in, step_);
    get(in, time_);
    get(in, cfg_.gravity);
    std::uint64_t n_walls = 0;
    get(in, n_walls);
    if (n_walls > 1'000'000)
        throw std::runtime_error("simulation state corrupt: " + std::to_string(n_walls) + " walls");
    cfg_.walls.clear();
    for (std::uint64_t k = 0; k < n_walls; ++k)
        cfg_.walls.push_back(get_wall(in));
    get_vec(in, wall_point_at_build_);
    if (wall_point_at_build_.size() != cfg_.walls.size())
        throw std::runtime_error("simulation state inconsistent: walls");
    get(in, cfg_.domain.lo);
    get(in, cfg_.domain.hi);
    Vec3 rate;
    get(in, rate);
    set_cell_strain_rate(rate);
    walls_move_ = false;
    for (const Wall& w : cfg_.walls)
        walls_move_ = walls_move_ || w.velocity.x != 0 || w.velocity.y != 0 || w.velocity.z != 0;
    get(in, n_owned);
    for_each_sphere_array(p_, [&](auto& v) { get_vec(in, v); });
    get_vec(in, p_.ghost_owner);
    get_vec(in, p_.ghost_shift);
    p_.n_owned = static_cast<std::size_t>(n_owned);
    get_vec(in, nl_.first);
    get_vec(in, nl_.second);
    get_vec(in, nl_.shear_x);
    get_vec(in, nl_.shear_y);
    get_vec(in, nl_.shear_z);
    get_vec(in, nl_.wall_sphere);
    get_vec(in, nl_.wall_index);
    get_vec(in, nl_.wall_shear);
    get_vec(in, nl_.position_at_build);
    get(in, nl_.skin);
    get(in, nl_.builds);
    get(in, max_overlap_);
    get(in, magic);
    if (magic != state_magic)
        throw std::runtime_error("simulation state corrupt (end marker)");
    const std::size_t n = p_.id.size();
    bool arrays_agree = true; // every sphere array has an entry per sphere and ghost
    for_each_sphere_array(p_, [&](const auto& v) { arrays_agree = arrays_agree && v.size() == n; });
    if (!arrays_agree || p_.n_owned > n || p_.ghost_owner.size() != n - p_.n_owned ||
        p_.ghost_shift.size() != p_.ghost_owner.size() || nl_.first.size() != nl_.second.size() ||
        nl_.shear_x.size() != nl_.first.size() || nl_.shear_y.size() != nl_.first.size() ||
        nl_.shear_z.size() != nl_.first.size())
        throw std::runtime_error("simulation state inconsistent");
    for (std::size_t k = 0; k < nl_.first.size(); ++k)
        if (nl_.first[k] >= p_.n_owned || nl_.second[k] >= n ||
            (k > 0 && nl_.first[k] < nl_.first[k - 1]))
            throw std::runtime_error("simulation state inconsistent: pair index");
    for (std::size_t k = 0; k < nl_.wall_sphere.size(); ++k)
        if (nl_.wall_sphere[k] >= p_.n_owned || nl_.wall_index[k] >= cfg_.walls.size())
            throw std::runtime_error("simulation state inconsistent: wall pair");
    for (std::uint32_t o : p_.ghost_owner)
        if (o >= p_.n_owned)
            throw std::runtime_error("simulation state inconsistent: ghost owner");
    plan_ = ScatterPlan{};
    find_mobile_end();
    blow_up_.clear();
}

} // namespace dem::engine
