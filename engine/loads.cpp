// The loads of a Simulation that change with time (engine/simulation.hpp): gravity, walls that
// move, and the affine deformation of the periodic cell.
#include "engine/simulation.hpp"

#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace dem::engine {

namespace {

bool is_zero(const Vec3& v) noexcept {
    return v.x == 0 && v.y == 0 && v.z == 0;
}

// a * b per component.
Vec3 scaled(const Vec3& a, const Vec3& b) noexcept {
    return {a.x * b.x, a.y * b.y, a.z * b.z};
}

} // namespace

void Simulation::set_gravity(const Vec3& gravity) {
    if (gravity.x == cfg_.gravity.x && gravity.y == cfg_.gravity.y && gravity.z == cfg_.gravity.z)
        return;
    cfg_.gravity = gravity;
    constexpr std::uint16_t none = std::numeric_limits<std::uint16_t>::max();
    for (std::size_t i = 0; i < p_.n_owned; ++i)
        if (p_.fixed[i] && (i >= plan_.first_range.size() || plan_.first_range[i] == none)) {
            p_.force[i] = p_.mass[i] * gravity;
            p_.torque[i] = Vec3{};
        }
}

std::size_t Simulation::add_wall(const Wall& wall) {
    cfg_.walls.push_back(wall);
    wall_point_at_build_.push_back(wall.point);
    walls_move_ = walls_move_ || !is_zero(wall.velocity);
    force_rebuild_ = true; // its pairs come with the next build
    return cfg_.walls.size() - 1;
}

void Simulation::set_wall_velocity(std::size_t wall, const Vec3& velocity) {
    if (wall >= cfg_.walls.size())
        throw std::out_of_range("set_wall_velocity: no wall " + std::to_string(wall));
    cfg_.walls[wall].velocity = velocity;
    walls_move_ = false;
    for (const Wall& w : cfg_.walls)
        walls_move_ = walls_move_ || !is_zero(w.velocity);
}

void Simulation::set_cell_strain_rate(const Vec3& rate) {
    for (int a = 0; a < 3; ++a)
        if (rate[a] != 0 && !cfg_.domain.periodic[static_cast<std::size_t>(a)])
            throw std::invalid_argument("set_cell_strain_rate: axis " + std::to_string(a) +
                                        " is not periodic");
    cell_rate_ = rate;
    const double dt = cfg_.dt;
    cell_step_scale_ = {std::exp(rate.x * dt), std::exp(rate.y * dt), std::exp(rate.z * dt)};
    deforming_ = !is_zero(rate);
}

bool Simulation::move_boundaries() {
    bool rebuild = false;
    const double dt = cfg_.dt;
    const double skin = nl_.skin;
    for (std::size_t k = 0; k < cfg_.walls.size(); ++k) {
        Wall& w = cfg_.walls[k];
        if (is_zero(w.velocity))
            continue;
        w.point += dt * w.velocity;
        rebuild = rebuild || moved_beyond_half_skin(w.point, wall_point_at_build_[k], skin);
    }
    if (!deforming_)
        return rebuild;
    // The cell and the centres scaled about the lower corner; the images' shifts and the
    // unwrapped offsets (multiples of the cell) with them.
    const Vec3 s = cell_step_scale_;
    Domain& d = cfg_.domain;
    d.hi = d.lo + scaled(s, d.hi - d.lo);
    const bool built = nl_.position_at_build.size() == p_.n_owned;
    for (std::size_t i = 0; i < p_.n_owned; ++i) {
        p_.position[i] = d.lo + scaled(s, p_.position[i] - d.lo);
        p_.wrap_offset[i] = scaled(s, p_.wrap_offset[i]);
        rebuild = rebuild || !built ||
                  moved_beyond_half_skin(p_.position[i], nl_.position_at_build[i], skin);
    }
    for (Vec3& shift : p_.ghost_shift)
        shift = scaled(s, shift);
    plan_.halo_written = false; // the drift wrote the copies before the scaling
    return rebuild;
}

} // namespace dem::engine
