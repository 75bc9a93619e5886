#include "engine/simulation.hpp"

#include "engine/parallel.hpp"
#include "engine/state_io.hpp"

#include <omp.h>

#include <cmath>
#include <limits>
#include <sstream>
#include <utility>

namespace dem::engine {

Simulation::Simulation(Particles particles, SimulationConfig config)
    : p_(std::move(particles)), cfg_(std::move(config)) {
    if (cfg_.threads > 0)
        omp_set_num_threads(cfg_.threads);
    for (std::size_t i = 0; i < p_.n_owned; ++i)
        if (p_.fixed[i]) {
            p_.velocity[i] = {};
            p_.angular_velocity[i] = {};
        }
    min_radius_ = std::numeric_limits<double>::max();
    for (std::size_t i = 0; i < p_.n_owned; ++i)
        min_radius_ = std::min(min_radius_, p_.radius[i]);
    rebuild_neighbours(p_, cfg_.domain, cfg_.walls, cfg_.neighbour, nl_);
    compute_forces();
}

void Simulation::kick(double half_dt) {
    const std::ptrdiff_t n = static_cast<std::ptrdiff_t>(p_.n_owned);
#pragma omp parallel for schedule(static) if (n > parallel_threshold)
    for (std::ptrdiff_t i = 0; i < n; ++i) {
        if (p_.fixed[i])
            continue;
        p_.velocity[i] += (half_dt * p_.inv_mass[i]) * p_.force[i];
        p_.angular_velocity[i] += (half_dt * p_.inv_inertia[i]) * p_.torque[i];
    }
}

void Simulation::drift() {
    const std::ptrdiff_t n = static_cast<std::ptrdiff_t>(p_.n_owned);
    const double dt = cfg_.dt;
#pragma omp parallel for schedule(static) if (n > parallel_threshold)
    for (std::ptrdiff_t i = 0; i < n; ++i)
        if (!p_.fixed[i])
            p_.position[i] += dt * p_.velocity[i];
}

void Simulation::step() {
    kick(0.5 * cfg_.dt);
    drift();
    if (force_rebuild_ || needs_rebuild(p_, nl_)) {
        rebuild_neighbours(p_, cfg_.domain, cfg_.walls, cfg_.neighbour, nl_);
        force_rebuild_ = false;
    } else {
        update_ghosts(p_);
    }
    compute_forces();
    kick(0.5 * cfg_.dt);
    ++step_;
    time_ = static_cast<double>(step_) * cfg_.dt;
}

namespace {

// Everything the pair loop reads and writes, as plain pointers.
struct PairLoop {
    const double* x; // positions, 3 per sphere
    const double* v; // velocities
    const double* w; // angular velocities
    const double* rad;
    const double* mass;
    const std::uint8_t* fixed;
    const std::uint32_t* first;
    const std::uint32_t* second;
    double* shear; // 3 per pair
    double *fx, *fy, *fz, *tx, *ty, *tz;
};

// Pairs [k0, k1): the contact law on every pair, without branches, so that the loop vectorises;
// pairs not in contact get zero force and their spring is reset. Returns the largest overlap.
constexpr std::ptrdiff_t pair_block_size = 512;

template <bool hertzian>
double pair_block(const ContactParams& params, double dt, const PairLoop& L, std::ptrdiff_t k0,
                  std::ptrdiff_t k1) noexcept {
    // Local copies: the loop must not reload them through L (its stores could alias L).
    const ContactParams cp = params;
    const double* __restrict x = L.x;
    const double* __restrict v = L.v;
    const double* __restrict w = L.w;
    const double* __restrict rad = L.rad;
    const double* __restrict mass = L.mass;
    const std::uint8_t* __restrict fixed = L.fixed;
    const std::uint32_t* __restrict first = L.first;
    const std::uint32_t* __restrict second = L.second;
    double* __restrict shear = L.shear;
    double* __restrict fx = L.fx;
    double* __restrict fy = L.fy;
    double* __restrict fz = L.fz;
    double* __restrict tx = L.tx;
    double* __restrict ty = L.ty;
    double* __restrict tz = L.tz;
    // Overlaps of the block, for the largest one (kept out of the vector loop).
    double overlap[pair_block_size];
    double* __restrict ov = overlap - k0;
#pragma GCC ivdep
    for (std::ptrdiff_t k = k0; k < k1; ++k) {
        const int a = static_cast<int>(first[k]), b = static_cast<int>(second[k]);
        const int i = 3 * a, j = 3 * b;
        const Vec3 d{x[i] - x[j], x[i + 1] - x[j + 1], x[i + 2] - x[j + 2]};
        const double r2 = norm2(d);
        const double ri = rad[a], rj = rad[b];
        const double sum_r = ri + rj;
        const bool touching = r2 < sum_r * sum_r;
        const double r = std::sqrt(r2);
        const Vec3 n = (1.0 / r) * d;
        const double xi = touching ? sum_r - r : 0.0;
        ov[k] = xi;
        // A fixed sphere is an infinite mass, as a wall is (the first sphere is never fixed).
        double m_eff = 0;
        if constexpr (hertzian)
            m_eff = fixed[b] ? mass[a] : mass[a] * mass[b] / (mass[a] + mass[b]);
        const Vec3 wi{w[i], w[i + 1], w[i + 2]}, wj{w[j], w[j + 1], w[j + 2]};
        const Vec3 v_rel = Vec3{v[i] - v[j], v[i + 1] - v[j + 1], v[i + 2] - v[j + 2]} -
                           cross(ri * wi + rj * wj, n);
        Vec3 spring{shear[3 * k], shear[3 * k + 1], shear[3 * k + 2]};
        const ContactForce c = contact_force(cp, n, xi, v_rel, m_eff, dt, spring);
        shear[3 * k] = touching ? spring.x : 0.0;
        shear[3 * k + 1] = touching ? spring.y : 0.0;
        shear[3 * k + 2] = touching ? spring.z : 0.0;
        fx[k] = touching ? c.force.x : 0.0;
        fy[k] = touching ? c.force.y : 0.0;
        fz[k] = touching ? c.force.z : 0.0;
        tx[k] = touching ? c.n_x_ft.x : 0.0;
        ty[k] = touching ? c.n_x_ft.y : 0.0;
        tz[k] = touching ? c.n_x_ft.z : 0.0;
    }
    double worst = 0;
    for (std::ptrdiff_t k = 0; k < k1 - k0; ++k)
        worst = std::max(worst, overlap[k]);
    return worst;
}

} // namespace

void Simulation::compute_forces() {
    const ContactParams cp = cfg_.contact;
    const double dt = cfg_.dt;
    static_assert(sizeof(Vec3) == 3 * sizeof(double));
    const PairLoop L{&p_.position.data()->x, &p_.velocity.data()->x, &p_.angular_velocity.data()->x,
                     p_.radius.data(),       p_.mass.data(),         p_.fixed.data(),
                     nl_.first.data(),       nl_.second.data(),      &nl_.shear.data()->x,
                     nl_.force_x.data(),     nl_.force_y.data(),     nl_.force_z.data(),
                     nl_.nft_x.data(),       nl_.nft_y.data(),       nl_.nft_z.data()};
    const Vec3* x = p_.position.data();
    const Vec3* v = p_.velocity.data();
    const Vec3* w = p_.angular_velocity.data();
    const double* rad = p_.radius.data();
    const double* mass = p_.mass.data();
    const bool hertzian = cp.tangential_damping == TangentialDamping::hertzian;

    // 1. Each pair once, in blocks of pairs spread over the threads.
    constexpr std::ptrdiff_t block = pair_block_size;
    double worst = 0;
    const std::ptrdiff_t n_pairs = static_cast<std::ptrdiff_t>(nl_.first.size());
    const std::ptrdiff_t n_blocks = (n_pairs + block - 1) / block;
#pragma omp parallel for schedule(static) reduction(max : worst) if (n_pairs > parallel_threshold)
    for (std::ptrdiff_t b = 0; b < n_blocks; ++b) {
        const std::ptrdiff_t k0 = b * block, k1 = std::min(n_pairs, k0 + block);
        const double wb =
            hertzian ? pair_block<true>(cp, dt, L, k0, k1) : pair_block<false>(cp, dt, L, k0, k1);
        worst = std::max(worst, wb);
    }
    // Overlaps are compared with the smallest sum of radii (a bound; exact for monodisperse).
    worst /= 2 * min_radius_;

    // 2. Every mobile sphere sums its pairs in a fixed order: the same bits for any thread count.
    // (Fixed spheres need their forces only for the results: sum_fixed_forces.)
    gather_pair_forces(false);
    Vec3* f = p_.force.data();
    Vec3* t = p_.torque.data();

    // 3. Walls (few contacts, near the boundary): in list order.
    for (std::size_t k = 0; k < nl_.wall_sphere.size(); ++k) {
        const std::uint32_t i = nl_.wall_sphere[k];
        const WallGap gap = wall_gap(cfg_.walls[nl_.wall_index[k]], x[i]);
        const double xi = rad[i] - gap.distance;
        if (!(xi > 0)) {
            nl_.wall_shear[k] = Vec3{};
            nl_.wall_force[k] = Vec3{};
            continue;
        }
        worst = std::max(worst, xi / rad[i]);
        const Vec3 v_rel = v[i] - rad[i] * cross(w[i], gap.normal);
        const ContactForce c =
            contact_force(cp, gap.normal, xi, v_rel, mass[i], dt, nl_.wall_shear[k]);
        f[i] += c.force;
        t[i] -= rad[i] * c.n_x_ft;
        nl_.wall_force[k] = c.force;
    }

    max_overlap_ = worst;
    if (blow_up_.empty() && (worst > cfg_.max_overlap_fraction || std::isnan(worst))) {
        std::ostringstream s;
        s << "runaway overlap at step " << step_ << ": " << worst << " of the sum of radii (limit "
          << cfg_.max_overlap_fraction << "); dt too large for the stiffness?";
        blow_up_ = s.str();
    }
}

void Simulation::gather_pair_forces(bool fixed_spheres) {
    const Vec3 g = cfg_.gravity;
    const double* rad = p_.radius.data();
    const double* mass = p_.mass.data();
    const std::uint8_t* fixed = p_.fixed.data();
    const std::uint32_t* row = nl_.row.data();
    const std::uint32_t* entry = nl_.entry.data();
    const double *fx = nl_.force_x.data(), *fy = nl_.force_y.data(), *fz = nl_.force_z.data();
    const double *tx = nl_.nft_x.data(), *ty = nl_.nft_y.data(), *tz = nl_.nft_z.data();
    Vec3* f = p_.force.data();
    Vec3* t = p_.torque.data();
    const std::ptrdiff_t n = static_cast<std::ptrdiff_t>(p_.n_owned);
#pragma omp parallel for schedule(static) if (n > parallel_threshold)
    for (std::ptrdiff_t i = 0; i < n; ++i) {
        if ((fixed[i] != 0) != fixed_spheres)
            continue;
        Vec3 fi = mass[i] * g;
        Vec3 ti{};
        for (std::uint32_t s = row[i]; s < row[i + 1]; ++s) {
            const std::uint32_t e = entry[s];
            const std::uint32_t k = e >> 1;
            const Vec3 fk{fx[k], fy[k], fz[k]};
            if (e & 1u)
                fi -= fk;
            else
                fi += fk;
            ti -= rad[i] * Vec3{tx[k], ty[k], tz[k]};
        }
        f[i] = fi;
        t[i] = ti;
    }
}

void Simulation::sum_fixed_forces() {
    gather_pair_forces(true);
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

namespace dem::engine {

double Simulation::normal_elastic_energy() const {
    double e = 0;
    const double k = cfg_.contact.k_n;
    for (std::size_t q = 0; q < nl_.first.size(); ++q) {
        const std::uint32_t i = nl_.first[q], j = nl_.second[q];
        const double xi = p_.radius[i] + p_.radius[j] - norm(p_.position[i] - p_.position[j]);
        if (xi > 0)
            e += 0.4 * k * xi * xi * std::sqrt(xi);
    }
    for (std::size_t q = 0; q < nl_.wall_sphere.size(); ++q) {
        const std::uint32_t i = nl_.wall_sphere[q];
        const double xi =
            p_.radius[i] - wall_gap(cfg_.walls[nl_.wall_index[q]], p_.position[i]).distance;
        if (xi > 0)
            e += 0.4 * k * xi * xi * std::sqrt(xi);
    }
    return e;
}

std::vector<int> Simulation::contact_counts() const {
    std::vector<int> c(p_.n_owned, 0);
    for (std::size_t q = 0; q < nl_.first.size(); ++q) {
        const std::uint32_t i = nl_.first[q], j = nl_.second[q];
        if (norm(p_.position[i] - p_.position[j]) < p_.radius[i] + p_.radius[j]) {
            ++c[i];
            ++c[p_.owner_of(j)];
        }
    }
    for (std::size_t q = 0; q < nl_.wall_sphere.size(); ++q) {
        const std::uint32_t i = nl_.wall_sphere[q];
        if (wall_gap(cfg_.walls[nl_.wall_index[q]], p_.position[i]).distance < p_.radius[i])
            ++c[i];
    }
    return c;
}

} // namespace dem::engine

namespace dem::engine {

namespace {
constexpr std::uint64_t state_magic = 0x31544154534d4544ULL; // "DEMSTAT1"
}

void Simulation::save_state(std::ostream& out) const {
    using namespace state_io;
    put(out, state_magic);
    put(out, step_);
    put(out, time_);
    put(out, static_cast<std::uint64_t>(p_.n_owned));
    put_vec(out, p_.id);
    put_vec(out, p_.position);
    put_vec(out, p_.velocity);
    put_vec(out, p_.angular_velocity);
    put_vec(out, p_.force);
    put_vec(out, p_.torque);
    put_vec(out, p_.radius);
    put_vec(out, p_.mass);
    put_vec(out, p_.inv_mass);
    put_vec(out, p_.inv_inertia);
    put_vec(out, p_.fixed);
    put_vec(out, p_.wrap_offset);
    put_vec(out, p_.ghost_owner);
    put_vec(out, p_.ghost_shift);
    put_vec(out, nl_.first);
    put_vec(out, nl_.second);
    put_vec(out, nl_.shear);
    put_vec(out, nl_.row);
    put_vec(out, nl_.entry);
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
    get(in, n_owned);
    get_vec(in, p_.id);
    get_vec(in, p_.position);
    get_vec(in, p_.velocity);
    get_vec(in, p_.angular_velocity);
    get_vec(in, p_.force);
    get_vec(in, p_.torque);
    get_vec(in, p_.radius);
    get_vec(in, p_.mass);
    get_vec(in, p_.inv_mass);
    get_vec(in, p_.inv_inertia);
    get_vec(in, p_.fixed);
    get_vec(in, p_.wrap_offset);
    get_vec(in, p_.ghost_owner);
    get_vec(in, p_.ghost_shift);
    p_.n_owned = static_cast<std::size_t>(n_owned);
    get_vec(in, nl_.first);
    get_vec(in, nl_.second);
    get_vec(in, nl_.shear);
    get_vec(in, nl_.row);
    get_vec(in, nl_.entry);
    get_vec(in, nl_.wall_sphere);
    get_vec(in, nl_.wall_index);
    get_vec(in, nl_.wall_shear);
    nl_.wall_force.assign(nl_.wall_shear.size(), Vec3{});
    get_vec(in, nl_.position_at_build);
    get(in, nl_.skin);
    get(in, nl_.builds);
    get(in, max_overlap_);
    get(in, magic);
    if (magic != state_magic)
        throw std::runtime_error("simulation state corrupt (end marker)");
    const std::size_t n = p_.id.size();
    if (p_.position.size() != n || p_.fixed.size() != n || p_.n_owned > n ||
        p_.ghost_owner.size() != n - p_.n_owned || nl_.first.size() != nl_.second.size() ||
        nl_.shear.size() != nl_.first.size() || nl_.row.size() != p_.n_owned + 1)
        throw std::runtime_error("simulation state inconsistent");
    for (std::size_t k = 0; k < nl_.first.size(); ++k)
        if (nl_.first[k] >= p_.n_owned || nl_.second[k] >= n)
            throw std::runtime_error("simulation state inconsistent: pair index");
    if (nl_.entry.size() != 2 * nl_.first.size())
        throw std::runtime_error("simulation state inconsistent: incidence");
    for (std::uint32_t e : nl_.entry)
        if ((e >> 1) >= nl_.first.size())
            throw std::runtime_error("simulation state inconsistent: incidence");
    for (std::size_t k = 0; k < nl_.wall_sphere.size(); ++k)
        if (nl_.wall_sphere[k] >= p_.n_owned || nl_.wall_index[k] >= cfg_.walls.size())
            throw std::runtime_error("simulation state inconsistent: wall pair");
    for (std::uint32_t o : p_.ghost_owner)
        if (o >= p_.n_owned)
            throw std::runtime_error("simulation state inconsistent: ghost owner");
    for (auto* v : {&nl_.force_x, &nl_.force_y, &nl_.force_z, &nl_.nft_x, &nl_.nft_y, &nl_.nft_z})
        v->assign(nl_.first.size(), 0.0);
    blow_up_.clear();
}

} // namespace dem::engine
