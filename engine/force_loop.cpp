// The force computation of a step (Simulation::compute_forces): the pair loop in vectorised
// blocks over the scatter plan's ranges, the scatter of each pair's result to both spheres in
// pair order, the wall contacts; and the evaluations of the same law for the results.
#include "engine/simulation.hpp"

#include "engine/kernels.hpp"
#include "engine/parallel.hpp"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <sstream>
#include <type_traits>

namespace dem::engine {

namespace {

// Wall pair k at the current positions and velocities: the overlap, and when it is positive the
// contact force, with the spring advanced by dt v_t (dt = 0: only read).
struct WallContact {
    double xi = 0;
    ContactForce force;
};
WallContact wall_contact(const SimulationConfig& cfg, const Particles& p, const NeighbourList& nl,
                         std::size_t k, double dt, Vec3& spring) noexcept {
    const std::uint32_t i = nl.wall_sphere[k];
    const WallGap gap = wall_gap(cfg.walls[nl.wall_index[k]], p.position[i]);
    WallContact c;
    c.xi = p.radius[i] - gap.distance;
    if (c.xi > 0) {
        const Wall& w = cfg.walls[nl.wall_index[k]];
        const Vec3 v_rel =
            p.velocity[i] - w.velocity - p.radius[i] * cross(p.angular_velocity[i], gap.normal);
        c.force = contact_force(cfg.contact, gap.normal, c.xi, v_rel, p.mass[i], dt, spring);
    }
    return c;
}

// Effective masses of the listed pairs, for hertzian tangential damping. A fixed sphere is an
// infinite mass, as a wall is (the first sphere is never fixed).
std::vector<double> pair_effective_masses(const Particles& p, const NeighbourList& nl) {
    std::vector<double> m(nl.first.size());
    for (std::size_t k = 0; k < m.size(); ++k) {
        const double ma = p.mass[nl.first[k]], mb = p.mass[nl.second[k]];
        m[k] = p.fixed[nl.second[k]] ? ma : ma * mb / (ma + mb);
    }
    return m;
}

} // namespace

namespace {

// Adds the results of pairs [k0, k1) to both spheres of each pair, in pair order, except the ends
// listed in `ends` (pairs of [k0, k1), in order), whose terms are queued: a lower range touches
// those spheres and adds to them directly, so their terms must come after (the order of one
// thread's sum). Fixed spheres get their sums too (they are not integrated, but the results report
// the forces on them), which also keeps the loop free of a branch on fixed or mobile that no
// predictor could guess.
void scatter_block(const Particles& p, const NeighbourList& nl,
                   std::span<const ScatterPlan::QueuedEnds> ends, std::ptrdiff_t k0,
                   std::ptrdiff_t k1, const BlockResults& res, TermQueue& queued,
                   Vec3* __restrict f, Vec3* __restrict t) {
    const std::size_t n_owned = p.n_owned;
    // Pair k's terms on both spheres, each added or queued (t - x and t + -x have the same bits).
    const auto scatter_pair = [&](std::ptrdiff_t k, bool queue_first, bool queue_second) {
        const std::ptrdiff_t q = k - k0;
        const Vec3 fk{res.fx[q], res.fy[q], res.fz[q]};
        const Vec3 nk{res.tx[q], res.ty[q], res.tz[q]};
        const std::uint32_t a = nl.first[k], b = nl.second[k];
        const std::uint32_t o = b < n_owned ? b : p.ghost_owner[b - n_owned];
        const auto add = [&](std::uint32_t i, const Vec3& force, const Vec3& torque, bool queue) {
            if (queue) {
                queued.push(i, force, torque);
            } else {
                f[i] += force;
                t[i] += torque;
            }
        };
        add(a, fk, -(p.radius[a] * nk), queue_first);
        add(o, -fk, -(p.radius[b] * nk), queue_second);
    };
    std::ptrdiff_t k = k0;
    for (const ScatterPlan::QueuedEnds& e : ends) {
        for (; k < e.pair; ++k)
            scatter_pair(k, false, false);
        scatter_pair(k++, e.first, e.second);
    }
    for (; k < k1; ++k)
        scatter_pair(k, false, false);
}

} // namespace

// Reads a word of each listed sphere's position, velocity and spin: independent loads, many in
// flight at once, that bring the lines into this core's cache before the pair loop needs them.
void Simulation::read_ahead(std::span<const ScatterPlan::RemoteSphere> spheres) const {
    const Vec3* x = p_.position.data();
    const Vec3* v = p_.velocity.data();
    const Vec3* w = p_.angular_velocity.data();
    double sum = 0;
    for (const ScatterPlan::RemoteSphere& s : spheres)
        sum += x[s.sphere].x + v[s.sphere].x + w[s.sphere].x;
    asm volatile("" : : "g"(sum)); // the loads must happen; their sum is not used
}

void Simulation::compute_forces() {
    // The plan first: its halo copies are appended to the spheres' arrays, which may move them.
    const std::ptrdiff_t n_pairs = static_cast<std::ptrdiff_t>(nl_.first.size());
    const int ranges = n_pairs > parallel_threshold ? std::min(omp_get_max_threads(), 4096) : 1;
    // A new plan for a new list, or for the same list to balance the ranges again, when the wall
    // time lost to the slowest range since the plan was made (its time above the ranges' mean)
    // exceeds twice what the last plan took: a settled packing rebuilds rarely, and with the plans
    // of the builds alone its ranges would stay apart for many steps. The bits do not depend on
    // the split.
    const auto unbalanced = [&] { // (a plan for `ranges` ranges exists: tested before it)
        if (ranges < 2)
            return false;
        double slowest = 0, sum = 0;
        for (const ScatterPlan::Queue& q : plan_.queued) {
            slowest = std::max(slowest, q.busy);
            sum += q.busy;
        }
        return slowest - sum / ranges > 2 * plan_.seconds;
    };
    if (plan_.builds != nl_.builds ||
        plan_.range_start.size() != static_cast<std::size_t>(ranges) + 1 || force_replan_ ||
        unbalanced()) {
        force_replan_ = false;
        plan_scatter(plan_, {p_, nl_, mobile_end_, mobile_first_, cfg_.gravity}, ranges);
    }
    const ContactParams cp = cfg_.contact;
    const double dt = cfg_.dt;
    static_assert(sizeof(Vec3) == 3 * sizeof(double));
    const double* rad = p_.radius.data();
    const double* mass = p_.mass.data();
    Vec3* f = p_.force.data();
    Vec3* t = p_.torque.data();
    const bool hertzian = cp.tangential_damping == TangentialDamping::hertzian;
    const Kernels::StepBlock step_block = active_kernels().step_block[hertzian ? 1 : 0];

    // Each pair once, in contiguous ranges of pairs, one per thread: gravity on the range's
    // spheres, then the contact law in vectorised blocks, and each pair's force and torque added to
    // both spheres in pair order.
    const Vec3 g = cfg_.gravity;
    if (hertzian && plan_.m_eff.size() != nl_.first.size())
        plan_.m_eff = pair_effective_masses(p_, nl_); // they change only with the list
    if (!plan_.halo_written) // no drift since the last forces (or a new plan): copy them here
        write_halo(all_parts);
    plan_.halo_written = false;
    const PairLoop<double> L{{&p_.position.data()->x, &p_.velocity.data()->x,
                              &p_.angular_velocity.data()->x, p_.radius.data(), plan_.m_eff.data(),
                              nl_.first.data(), nl_.second.data()},
                             nl_.shear_x.data(),
                             nl_.shear_y.data(),
                             nl_.shear_z.data()};
    // Range r: gravity on its spheres, its pairs; returns its largest overlap.
    const auto run_range = [&](int r) {
        const double started = omp_get_wtime();
        // The range's view of the pairs when it reads halo copies: numbered from its first pair,
        // with its own second spheres.
        const std::vector<std::uint32_t>& halo_second =
            plan_.halo_second[static_cast<std::size_t>(r)];
        PairLoop<double> view = L;
        std::ptrdiff_t base = 0;
        if (!halo_second.empty()) {
            base = plan_.range_start[static_cast<std::size_t>(r)];
            view.in.first += base;
            view.in.second = halo_second.data();
            if (view.in.m_eff != nullptr)
                view.in.m_eff += base;
            view.sx += base;
            view.sy += base;
            view.sz += base;
        }
        double worst_here = 0;
        auto& queued = plan_.queued[static_cast<std::size_t>(r)].terms;
        queued.clear();
        update_ghosts(p_, plan_.own_ghosts[static_cast<std::size_t>(r)]);
        const std::vector<ScatterPlan::RemoteSphere>& remote =
            plan_.remote[static_cast<std::size_t>(r)];
        std::size_t read = 0; // remote spheres read ahead so far
        const std::vector<ScatterPlan::QueuedEnds>& ends =
            plan_.queued_ends[static_cast<std::size_t>(r)];
        std::size_t ends_done = 0; // queued ends of the blocks before this one
        for (std::uint32_t q = plan_.sphere_start[static_cast<std::size_t>(r)];
             q < plan_.sphere_start[static_cast<std::size_t>(r) + 1]; ++q) {
            const std::uint32_t i = plan_.spheres[q];
            f[i] = mass[i] * g;
            t[i] = Vec3{};
        }
        const std::ptrdiff_t end = plan_.range_start[static_cast<std::size_t>(r) + 1];
        BlockResults res;
        for (std::ptrdiff_t k0 = plan_.range_start[static_cast<std::size_t>(r)]; k0 < end;
             k0 += pair_block_size) {
            const std::ptrdiff_t k1 = std::min(end, k0 + pair_block_size);
            // The other parts' spheres of this block and the next (this block's are late only in
            // the first): a block ahead, so that they are still in cache when they are used.
            std::size_t upto = read;
            while (upto < remote.size() && remote[upto].first_pair < k1 + pair_block_size)
                ++upto;
            read_ahead(std::span(remote).subspan(read, upto - read));
            read = upto;
            const double wb = step_block(cp, dt, view, k0 - base, k1 - base, res);
            worst_here = std::max(worst_here, wb);
            std::size_t ends_upto = ends_done;
            while (ends_upto < ends.size() && ends[ends_upto].pair < k1)
                ++ends_upto;
            scatter_block(p_, nl_, std::span(ends).subspan(ends_done, ends_upto - ends_done), k0,
                          k1, res, queued, f, t);
            ends_done = ends_upto;
        }
        queued.publish();
        plan_.queued[static_cast<std::size_t>(r)].busy += omp_get_wtime() - started;
        return worst_here;
    };
    update_ghosts(p_, plan_.other_ghosts);
    double worst = 0;
    if (ranges > 1) {
#pragma omp parallel for schedule(static, 1) reduction(max : worst)
        for (int r = 0; r < ranges; ++r)
            worst = std::max(worst, run_range(r));
    } else {
        worst = run_range(0);
    }
    // Terms of spheres shared with a lower range, in range order: the sum of every sphere has
    // the order of one thread's, so the forces have the same bits for any thread count.
    for (int r = 1; r < ranges; ++r)
        for (const QueuedTerm& q : plan_.queued[static_cast<std::size_t>(r)].terms) {
            f[q.sphere] += q.force;
            t[q.sphere] += q.torque;
        }
    // Overlaps are compared with the smallest sum of radii (a bound; exact for monodisperse).
    worst /= 2 * min_radius_;

    // 3. Walls, after every pair term, each sphere's in list order. A bed on a floor has a wall
    // pair for every sphere of its bottom layer, too many in a large bed for one thread: then parts
    // of the list run in parallel, each of whole runs of one sphere's pairs (the list is sorted by
    // sphere), so that a sphere's walls are added by one thread, in order.
    const std::uint32_t* wall_sphere = nl_.wall_sphere.data();
    const auto n_walls = static_cast<std::ptrdiff_t>(nl_.wall_sphere.size());
    const int wall_parts = n_walls > parallel_threshold / 4 ? 4 * omp_get_max_threads() : 1;
    const auto run_start = [&](std::ptrdiff_t k) {
        while (k > 0 && k < n_walls && wall_sphere[k] == wall_sphere[k - 1])
            ++k;
        return k;
    };
    const auto wall_part = [&](std::ptrdiff_t lo, std::ptrdiff_t hi) {
        double worst_here = 0;
        for (std::ptrdiff_t q = lo; q < hi; ++q) {
            const auto k = static_cast<std::size_t>(q);
            const std::uint32_t i = wall_sphere[k];
            const WallContact c = wall_contact(cfg_, p_, nl_, k, dt, nl_.wall_shear[k]);
            if (!(c.xi > 0)) {
                nl_.wall_shear[k] = Vec3{};
                continue;
            }
            worst_here = std::max(worst_here, c.xi / rad[i]);
            f[i] += c.force.force;
            t[i] -= rad[i] * c.force.n_x_ft;
        }
        return worst_here;
    };
    if (wall_parts > 1) {
#pragma omp parallel for schedule(dynamic, 1) reduction(max : worst)
        for (int part = 0; part < wall_parts; ++part)
            worst = std::max(worst, wall_part(run_start(n_walls * part / wall_parts),
                                              run_start(n_walls * (part + 1) / wall_parts)));
    } else {
        worst = std::max(worst, wall_part(0, n_walls));
    }

    max_overlap_ = worst;
    if (blow_up_.empty() && (worst > cfg_.max_overlap_fraction || std::isnan(worst))) {
        std::ostringstream s;
        s << "runaway overlap at step " << step_ << ": " << worst << " of the sum of radii (limit "
          << cfg_.max_overlap_fraction << "); dt too large for the stiffness?";
        blow_up_ = s.str();
    }
}

ContactForceList Simulation::evaluate_contact_forces() const {
    return contact_forces(0.0);
}

ContactForceList Simulation::trial_contact_forces() const {
    return contact_forces(cfg_.dt);
}

Vec3 Simulation::wall_force(std::size_t wall) const {
    Vec3 sum;
    for (std::size_t k = 0; k < nl_.wall_sphere.size(); ++k) {
        if (nl_.wall_index[k] != wall)
            continue;
        Vec3 spring = nl_.wall_shear[k]; // a copy: read, not advanced
        const WallContact c = wall_contact(cfg_, p_, nl_, k, 0.0, spring);
        if (c.xi > 0)
            sum += c.force.force;
    }
    return sum;
}

ContactForceList Simulation::contact_forces(double spring_dt) const {
    // The step's law on the current state with the springs only read, advanced by spring_dt v_t
    // in a copy (0: the force each spring and overlap give at these positions and velocities).
    const ContactParams cp = cfg_.contact;
    const bool hertzian = cp.tangential_damping == TangentialDamping::hertzian;
    std::vector<double> own_m_eff; // when the step's are not at hand (released, or not made)
    const double* m_eff = plan_.m_eff.data();
    if (hertzian && plan_.m_eff.size() != nl_.first.size()) {
        own_m_eff = pair_effective_masses(p_, nl_);
        m_eff = own_m_eff.data();
    }
    const PairLoop<const double> L{{&p_.position.data()->x, &p_.velocity.data()->x,
                                    &p_.angular_velocity.data()->x, p_.radius.data(), m_eff,
                                    nl_.first.data(), nl_.second.data()},
                                   nl_.shear_x.data(),
                                   nl_.shear_y.data(),
                                   nl_.shear_z.data()};
    ContactForceList out;
    BlockResults res;
    const Kernels::EvalBlock eval_block = active_kernels().eval_block[hertzian ? 1 : 0];
    const std::ptrdiff_t n_pairs = static_cast<std::ptrdiff_t>(nl_.first.size());
    for (std::ptrdiff_t k0 = 0; k0 < n_pairs; k0 += pair_block_size) {
        const std::ptrdiff_t k1 = std::min(n_pairs, k0 + pair_block_size);
        eval_block(cp, spring_dt, L, k0, k1, res);
        for (std::ptrdiff_t q = 0; q < k1 - k0; ++q)
            if (res.touch[q] != 0)
                out.pairs.push_back(
                    {nl_.first[k0 + q], nl_.second[k0 + q], {res.fx[q], res.fy[q], res.fz[q]}});
    }
    for (std::size_t k = 0; k < nl_.wall_sphere.size(); ++k) {
        Vec3 spring = nl_.wall_shear[k]; // a copy: read, not advanced
        const WallContact c = wall_contact(cfg_, p_, nl_, k, spring_dt, spring);
        if (c.xi > 0)
            out.walls.push_back({nl_.wall_sphere[k], nl_.wall_index[k], c.force.force});
    }
    return out;
}

} // namespace dem::engine
