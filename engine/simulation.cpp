// The state of a run and its velocity-Verlet step (engine/simulation.hpp): construction, the
// neighbour builds, kick and drift, the halo copies the drift writes, the checks of the state.
// The force loop is force_loop.cpp, its plan scatter_plan.cpp, the saved state
// simulation_state.cpp.
#include "engine/simulation.hpp"

#include "engine/vector_room.hpp"

#include <omp.h>

#include <algorithm>
#include <limits>
#include <sstream>
#include <utility>

namespace dem::engine {

Simulation::Simulation(Particles particles, SimulationConfig config)
    : p_(std::move(particles)), cfg_(std::move(config)) {
    if (cfg_.threads > 0)
        omp_set_num_threads(cfg_.threads);
    p_.set_capacity(with_room_for_copies(p_.size()));
    for (std::size_t i = 0; i < p_.n_owned; ++i)
        if (p_.fixed[i]) {
            p_.velocity[i] = {};
            p_.angular_velocity[i] = {};
        }
    min_radius_ = std::numeric_limits<double>::max();
    for (std::size_t i = 0; i < p_.n_owned; ++i)
        min_radius_ = std::min(min_radius_, p_.radius[i]);
    rebuild();
    compute_forces();
}

void Simulation::rebuild() {
    rebuild_neighbours(p_, cfg_.domain, cfg_.walls, cfg_.neighbour, nl_);
    find_mobile_end();
    wall_point_at_build_.resize(cfg_.walls.size());
    for (std::size_t k = 0; k < cfg_.walls.size(); ++k)
        wall_point_at_build_[k] = cfg_.walls[k].point;
}

void Simulation::find_mobile_end() {
    mobile_end_ = 0;
    std::size_t n_mobile = 0;
    for (std::size_t i = 0; i < p_.n_owned; ++i)
        if (!p_.fixed[i]) {
            mobile_end_ = i + 1;
            ++n_mobile;
        }
    mobile_first_ = n_mobile == mobile_end_;
}

// Mobile spheres [0, mobile_end_) in parts, one per thread: split where the pair ranges of the
// force loop split their first spheres, so that a thread integrates the spheres whose forces it
// summed (a sphere's data then stays in one core's cache).
template <class Part>
int Simulation::for_mobile_parts(Part&& part) {
    const std::vector<std::size_t>& split = plan_.sphere_split;
    const int parts = static_cast<int>(split.size()) - 1;
    if (parts <= 1 || split.back() != mobile_end_)
        return part(all_parts, std::size_t{0}, mobile_end_);
    int any = 0;
#pragma omp parallel for schedule(static, 1) reduction(| : any)
    for (int r = 0; r < parts; ++r)
        any |= part(r, split[static_cast<std::size_t>(r)], split[static_cast<std::size_t>(r) + 1]);
    return any;
}

void Simulation::write_halo(int part) {
    Vec3* x = p_.position.data();
    Vec3* v = p_.velocity.data();
    Vec3* w = p_.angular_velocity.data();
    const auto write = [&](const std::vector<ScatterPlan::HaloCopy>& copies) {
        for (const ScatterPlan::HaloCopy& c : copies) {
            x[c.copy] = x[c.owner];
            v[c.copy] = v[c.owner];
            w[c.copy] = w[c.owner];
        }
    };
    if (part != all_parts) {
        if (static_cast<std::size_t>(part) < plan_.halo_copies.size())
            write(plan_.halo_copies[static_cast<std::size_t>(part)]);
        return;
    }
    for (const std::vector<ScatterPlan::HaloCopy>& copies : plan_.halo_copies)
        write(copies);
}

template <int kicks, bool with_drift>
bool Simulation::integrate(double half_dt) {
    // `kicks` half kicks of every mobile sphere (two: the last of one step and the first of the
    // next, with the same forces), with the drift after them in the same pass when asked (each
    // sphere's own arithmetic, as separate passes would do it); the drift also checks whether a
    // sphere moved more than half the skin since the last build.
    const double dt = cfg_.dt;
    const double skin = nl_.skin;
    const Vec3* __restrict x0 = nl_.position_at_build.data();
    Vec3* __restrict x = p_.position.data();
    Vec3* __restrict v = p_.velocity.data();
    Vec3* __restrict w = p_.angular_velocity.data();
    const Vec3* __restrict f = p_.force.data();
    const Vec3* __restrict t = p_.torque.data();
    const double* __restrict inv_m = p_.inv_mass.data();
    const double* __restrict inv_i = p_.inv_inertia.data();
    const std::uint8_t* fixed = p_.fixed.data();
    const bool mobile_first = mobile_first_;
    const auto advance = [&](std::size_t i) {
        for (int k = 0; k < kicks; ++k) {
            v[i] += (half_dt * inv_m[i]) * f[i];
            w[i] += (half_dt * inv_i[i]) * t[i];
        }
        if constexpr (with_drift) {
            x[i] += dt * v[i];
            return moved_beyond_half_skin(x[i], x0[i], skin);
        }
        return false;
    };
    const bool moved =
        for_mobile_parts([&](int part, std::size_t lo, std::size_t hi) {
            int moved_here = 0;
            if (mobile_first) { // no fixed sphere below mobile_end_: no test, and it vectorises
                for (std::size_t i = lo; i < hi; ++i)
                    moved_here |= advance(i);
            } else {
                for (std::size_t i = lo; i < hi; ++i)
                    if (!fixed[i])
                        moved_here |= advance(i);
            }
            if constexpr (with_drift) // the part's halo copies, from its thread's cache
                write_halo(part);
            return moved_here;
        }) != 0;
    if constexpr (with_drift)
        plan_.halo_written = true;
    return moved;
}

void Simulation::kick(double half_dt) {
    integrate<1, false>(half_dt);
}

template <int kicks>
bool Simulation::kick_and_drift(double half_dt) {
    if (nl_.position_at_build.size() != p_.n_owned) { // before a first build
        for (int k = 0; k < kicks; ++k)
            kick(half_dt);
        return true;
    }
    return integrate<kicks, true>(half_dt);
}

void Simulation::step() {
    run_steps(1);
}

void Simulation::run_steps(std::int64_t n) {
    // Velocity Verlet. A step ends with a half kick by its forces and the next begins with one by
    // the same forces: between two steps of this call both are made in the pass that drifts (one
    // pass over the spheres instead of two, the same bits).
    const double half_dt = 0.5 * cfg_.dt;
    for (std::int64_t s = 0; s < n; ++s) {
        bool moved = s == 0 ? kick_and_drift<1>(half_dt) : kick_and_drift<2>(half_dt);
        if (walls_move_ || deforming_)
            moved |= move_boundaries();
        if (force_rebuild_ || moved) {
            rebuild();
            force_rebuild_ = false;
        }
        compute_forces(); // updates the ghosts first
        ++step_;
        time_ = static_cast<double>(step_) * cfg_.dt;
        if (!blow_up_.empty()) // the caller stops at a blow-up: no step past it
            break;
    }
    if (n > 0) {
        kick(half_dt);
        // The ghosts (images and halo copies) with their owners' velocities at the full step, as
        // the results' evaluation of the contact forces reads them (they had the half step's).
        Vec3* v = p_.velocity.data();
        Vec3* w = p_.angular_velocity.data();
        for (std::size_t k = 0; k < p_.n_ghosts(); ++k) {
            v[p_.n_owned + k] = v[p_.ghost_owner[k]];
            w[p_.n_owned + k] = w[p_.ghost_owner[k]];
        }
    }
}

void Simulation::check_finite() {
    if (!blow_up_.empty())
        return;
    for (std::size_t i = 0; i < p_.n_owned; ++i)
        if (!is_finite(p_.position[i]) || !is_finite(p_.velocity[i]) ||
            !is_finite(p_.angular_velocity[i])) {
            std::ostringstream s;
            s << "non-finite state of sphere " << p_.id[i] << " at step " << step_;
            blow_up_ = s.str();
            return;
        }
}

} // namespace dem::engine
