#include "engine/simulation.hpp"

#include "engine/pair_geometry.hpp"
#include "engine/parallel.hpp"
#include "engine/state_io.hpp"
#include "engine/vector_room.hpp"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <sstream>
#include <stdexcept>
#include <type_traits>
#include <utility>

namespace dem::engine {

namespace {
// The top bit of an entry of a range's `listed`: the entry holds a halo copy's index, not a plan
// number (the plan numbers stay below it).
constexpr std::uint32_t halo_mark = std::uint32_t{1} << 31;

// Room for n entries in the spheres' arrays and a few per cent more, for the halo copies: not the
// twice as many that appends to full arrays would give, which would move large arrays into fresh
// pages at every reorder.
std::size_t with_room_for_copies(std::size_t n) {
    return n + n / 32;
}
} // namespace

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

namespace {

// Everything the pair loop reads and writes, as plain pointers. Spring is double for the step
// (which stores the springs back) and const double for an evaluation (which only reads them).
template <class Spring>
struct PairLoop {
    PairGeometryInputs in; // the spheres' data and the pairs' indices (engine/pair_geometry.hpp)
    Spring *sx, *sy, *sz;
};

// The results of a block of pairs, in L1 until they are added to the spheres: the force on the
// first sphere, and n x F_t (the torque on a sphere of radius R is -R times it). Not kept per pair
// beyond the block: that would be 48 bytes a pair written and read again every step.
struct alignas(64) BlockResults {
    double fx[pair_block_size], fy[pair_block_size], fz[pair_block_size];
    double tx[pair_block_size], ty[pair_block_size], tz[pair_block_size];
    double touch[pair_block_size]; // 1 for a pair in contact; written by an evaluation only
};

// Pairs [k0, k1): the contact law on every pair, without branches, so that the loop vectorises;
// pairs not in contact get zero force. Returns the largest overlap. With advance_springs (the
// step) the springs are stored back (reset for pairs not in contact); without, they are only
// read: an evaluation of the current state that changes nothing.
template <bool hertzian, bool advance_springs>
double pair_block(const ContactParams& params, double dt,
                  const PairLoop<std::conditional_t<advance_springs, double, const double>>& L,
                  std::ptrdiff_t k0, std::ptrdiff_t k1, BlockResults& out) noexcept {
    using Spring = std::conditional_t<advance_springs, double, const double>;
    // Local copies: the loop must not reload them through L (its stores could alias L).
    const ContactParams cp = params;
    Spring* __restrict sx = L.sx;
    Spring* __restrict sy = L.sy;
    Spring* __restrict sz = L.sz;
    // Two vector loops over the block: the geometry and relative velocities, which gather sphere
    // data, into block arrays (in L1); then the contact law on those, with contiguous loads only.
    // Split, each loop keeps its values in registers (one loop would spill).
    PairGeometry geo;
    const std::ptrdiff_t len = k1 - k0;
    pair_geometry<hertzian>(L.in, k0, len, geo);

    {
        const double* __restrict gnx = geo.nx;
        const double* __restrict gny = geo.ny;
        const double* __restrict gnz = geo.nz;
        const double* __restrict gxi = geo.xi;
        const double* __restrict gtouch = geo.touch;
        const double* __restrict gm = geo.m_eff;
        const double* __restrict gvx = geo.vx;
        const double* __restrict gvy = geo.vy;
        const double* __restrict gvz = geo.vz;
        Spring* __restrict ssx = sx + k0;
        Spring* __restrict ssy = sy + k0;
        Spring* __restrict ssz = sz + k0;
        double* __restrict ofx = out.fx;
        double* __restrict ofy = out.fy;
        double* __restrict ofz = out.fz;
        double* __restrict otx = out.tx;
        double* __restrict oty = out.ty;
        double* __restrict otz = out.tz;
#pragma GCC ivdep
        for (std::ptrdiff_t q = 0; q < len; ++q) {
            const bool touching = gtouch[q] != 0;
            const Vec3 n{gnx[q], gny[q], gnz[q]};
            const Vec3 v_rel{gvx[q], gvy[q], gvz[q]};
            Vec3 spring{ssx[q], ssy[q], ssz[q]};
            const ContactForce c = contact_force(cp, n, gxi[q], v_rel, gm[q], dt, spring);
            if constexpr (advance_springs) {
                ssx[q] = touching ? spring.x : 0.0;
                ssy[q] = touching ? spring.y : 0.0;
                ssz[q] = touching ? spring.z : 0.0;
            }
            ofx[q] = touching ? c.force.x : 0.0;
            ofy[q] = touching ? c.force.y : 0.0;
            ofz[q] = touching ? c.force.z : 0.0;
            otx[q] = touching ? c.n_x_ft.x : 0.0;
            oty[q] = touching ? c.n_x_ft.y : 0.0;
            otz[q] = touching ? c.n_x_ft.z : 0.0;
        }
    }
    if constexpr (!advance_springs)
        std::copy_n(geo.touch, len, out.touch);
    double worst = 0;
    for (std::ptrdiff_t q = 0; q < len; ++q)
        worst = std::max(worst, geo.xi[q]);
    return worst;
}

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

void Simulation::plan_scatter(int ranges) {
    // Pairs [range_start[r], range_start[r + 1]) form range r. A sphere's force is summed in pair
    // order (gravity first), as one thread would: the lowest range that touches a sphere adds to it
    // directly, higher ranges queue their terms, which are added afterwards in range order.
    const double started = omp_get_wtime();
    const std::size_t n_pairs = nl_.first.size();
    ScatterPlan& plan = plan_;
    const auto n_ranges = static_cast<std::size_t>(ranges);
    p_.keep_ghosts(ghosts_without_halo()); // the last plan's copies (a build has dropped them)
    // Shares: equal at first, then moved halfway towards what would have balanced the time of
    // the ranges since the last plan.
    const bool measured = plan.share.size() == n_ranges && plan.queued.size() == n_ranges &&
                          std::all_of(plan.queued.begin(), plan.queued.end(),
                                      [](const ScatterPlan::Queue& q) { return q.busy > 0; });
    if (!measured) {
        plan.share.assign(n_ranges, 1.0 / static_cast<double>(ranges));
    } else {
        double total_speed = 0;
        for (std::size_t r = 0; r < n_ranges; ++r)
            total_speed += plan.share[r] / plan.queued[r].busy;
        for (std::size_t r = 0; r < n_ranges; ++r) {
            const double balanced = plan.share[r] / plan.queued[r].busy / total_speed;
            // Bounded, so that one disturbed measurement cannot starve a range.
            plan.share[r] =
                std::clamp(0.5 * (plan.share[r] + balanced), 0.25 / static_cast<double>(ranges),
                           4.0 / static_cast<double>(ranges));
        }
        const double sum = std::accumulate(plan.share.begin(), plan.share.end(), 0.0);
        for (double& f : plan.share)
            f /= sum;
    }
    plan.range_start.resize(n_ranges + 1);
    double cumulative = 0;
    plan.range_start[0] = 0;
    for (std::size_t r = 1; r < n_ranges; ++r) {
        cumulative += plan.share[r - 1];
        plan.range_start[r] = static_cast<std::uint32_t>(
            std::min(static_cast<double>(n_pairs), cumulative * static_cast<double>(n_pairs)));
    }
    plan.range_start[n_ranges] = static_cast<std::uint32_t>(n_pairs);
    // Where the ranges' first spheres start: the split of kick and drift.
    plan.sphere_split.assign(n_ranges + 1, mobile_end_);
    plan.sphere_split[0] = 0;
    for (std::size_t r = 1; r < n_ranges; ++r)
        plan.sphere_split[r] =
            std::max(plan.sphere_split[r - 1], plan.range_start[r] < n_pairs
                                                   ? std::size_t{nl_.first[plan.range_start[r]]}
                                                   : mobile_end_);
    constexpr std::uint16_t none = std::numeric_limits<std::uint16_t>::max();
    // The last plan's marks, kept for the fixed spheres' weights (see last_range).
    const bool same_order = plan.reorders == nl_.reorders && plan.first_range.size() == p_.n_owned;
    std::swap(plan.first_range, plan.last_range);
    // Unmarked at first: each part's mobile spheres by its own range below (the lines of its marks
    // are then in its thread's cache), every sphere here when fixed spheres lie among the mobile
    // ones (no reorder yet). The fixed spheres get their ranges in the counting pass.
    plan.first_range.resize(p_.n_owned);
    if (!mobile_first_)
        std::fill(plan.first_range.begin(), plan.first_range.end(), none);
    // Each range lists another part's sphere or a ghost once, at its first pair: a sphere is listed
    // when its entry in the range's `listed` is not this plan's number.
    if (++plan.epoch == halo_mark) { // wrapped: forget every earlier plan's numbers
        for (std::vector<std::uint32_t>& l : plan.listed)
            std::fill(l.begin(), l.end(), 0u);
        plan.epoch = 1;
    }
    plan.listed.resize(n_ranges);
    for (std::vector<std::uint32_t>& l : plan.listed)
        l.resize(p_.size(), 0u);
    const std::uint32_t epoch = plan.epoch;
    // Each range marks the spheres it touches; a sphere keeps the lowest mark (with one range
    // too: the marks also tell which spheres no pair touches). A range's first spheres are its own
    // part, and so are most of its second spheres (a mobile-mobile pair is listed by the later
    // sphere): those it marks with plain stores, as no other range marks them in this loop.
    // Fixed spheres, which any range may touch, are noted in the range's own `listed` with this
    // plan's number, and the counting pass below gives each the lowest range that noted it, each
    // thread over its share: no atomic minimum in the shared marks, whose cache lines every core
    // would write. The spheres of another part (a few per cent, near the split; ghosts' owners
    // too) are listed and marked after the loop, range by range, for the same reason.
    std::vector<std::vector<std::uint32_t>> owners_elsewhere(n_ranges);
    // Per range, the pairs that may have a queued end (a fixed sphere, another part's sphere, or
    // the part's first sphere, whose run may begin in the range before); the others cannot.
    std::vector<std::vector<std::uint32_t>> may_queue(n_ranges);
    // With halo copies (see ScatterPlan), each range lists the pairs whose second sphere is
    // another part's, to point them at the copies.
    const bool halo = ranges > 1 && mobile_first_;
    std::vector<std::vector<std::uint32_t>> other_part_pairs(n_ranges);
    const auto mark_range = [&](int r) {
        const auto mine = static_cast<std::uint16_t>(r);
        const auto part = static_cast<std::size_t>(r);
        const std::size_t lo = plan.sphere_split[part], hi = plan.sphere_split[part + 1];
        std::uint16_t* marks = plan.first_range.data();
        const auto own = [&](std::size_t i) { return i >= lo && i < hi; };
        std::vector<ScatterPlan::RemoteSphere>& remote = plan.remote[part];
        std::vector<std::uint32_t>& ghosts = plan.own_ghosts[part];
        std::vector<std::uint32_t>& owners = owners_elsewhere[part];
        std::vector<std::uint32_t>& maybe = may_queue[part];
        std::uint32_t* listed = plan.listed[part].data();
        const auto first_time = [&](std::uint32_t i) {
            const bool first = listed[i] != epoch;
            listed[i] = epoch;
            return first;
        };
        remote.clear();
        ghosts.clear();
        if (mobile_first_)
            std::fill(marks + lo, marks + hi, none);
        std::vector<std::uint32_t>& other_pairs = other_part_pairs[part];
        for (std::uint32_t k = plan.range_start[part]; k < plan.range_start[part + 1]; ++k) {
            const std::uint32_t a = nl_.first[k], b = nl_.second[k];
            if (own(a))
                marks[a] = mine; // else the first sphere of the next part, whose run starts here
            const bool ghost = b >= p_.n_owned;
            const auto o = static_cast<std::uint32_t>(p_.owner_of(b));
            if (ghost && first_time(b))
                ghosts.push_back(b - static_cast<std::uint32_t>(p_.n_owned));
            if (p_.fixed[o])
                listed[o] = epoch; // its lowest range is found after the loop
            else if (own(o))
                marks[o] = mine;
            else if (ghost) // the range reads the ghost, which it updates itself
                owners.push_back(o);
            else {
                if (first_time(b))
                    remote.push_back({b, k});
                if (halo)
                    other_pairs.push_back(k);
            }
            if (r > 0 && (p_.fixed[o] || !own(o) || o == lo || a == lo))
                maybe.push_back(k);
        }
    };
    plan.remote.resize(n_ranges);
    plan.own_ghosts.resize(n_ranges);
    if (ranges > 1) {
#pragma omp parallel for schedule(static, 1)
        for (int r = 0; r < ranges; ++r)
            mark_range(r);
    } else {
        mark_range(0);
    }
    for (std::size_t r = 0; r < n_ranges; ++r) {
        const auto lower = [&](std::size_t i) {
            plan.first_range[i] = std::min(plan.first_range[i], static_cast<std::uint16_t>(r));
        };
        for (const ScatterPlan::RemoteSphere& i : plan.remote[r])
            lower(i.sphere);
        for (const std::uint32_t i : owners_elsewhere[r])
            lower(i);
        if (plan.range_start[r] < plan.range_start[r + 1]) // a run that goes on in the next part
            lower(nl_.first[plan.range_start[r + 1] - 1]);
    }
    // The pairs of each range with a queued end, now that every sphere has its lowest range (range
    // 0 has none: it is the lowest range of every sphere it touches).
    plan.queued_ends.resize(n_ranges);
    const auto list_queued_ends = [&](int r) {
        const auto part = static_cast<std::size_t>(r);
        std::vector<ScatterPlan::QueuedEnds>& ends = plan.queued_ends[part];
        ends.clear();
        if (r == 0)
            return;
        const auto mine = static_cast<std::uint16_t>(r);
        for (const std::uint32_t k : may_queue[part]) {
            const bool first = plan.first_range[nl_.first[k]] != mine;
            const bool second = plan.first_range[p_.owner_of(nl_.second[k])] != mine;
            if (first || second)
                ends.push_back({k, first, second});
        }
    };
    // Each range also sets gravity on its spheres (a mobile sphere of no pair: range 0), so that a
    // sphere's force lives in the cache of the thread that sums it. A fixed sphere of no pair
    // (most of a thick fixed shell) keeps no range: its force is its weight, set here (when a
    // pair touched it in the last plan, or the spheres were renumbered since) and left out of
    // the step. The ranges' sphere lists are made in chunks, one per thread, in chunk order (the
    // order does not matter: each sets gravity): chunk c is part c's mobile spheres and an equal
    // share of the fixed ones (before a first reorder, when they lie among the mobile ones, an
    // equal share of all), so that each thread reads the marks its range wrote. The counting
    // pass gives the chunk's fixed spheres their ranges; the placing pass, after it, lists the
    // range's queued ends.
    const std::size_t n_owned = p_.n_owned;
    const auto for_chunk = [&](std::size_t c, auto&& body) {
        const auto share = [&](std::size_t lo, std::size_t hi) {
            for (std::size_t i = lo + (hi - lo) * c / n_ranges;
                 i < lo + (hi - lo) * (c + 1) / n_ranges; ++i)
                body(i);
        };
        if (!mobile_first_)
            return share(0, n_owned);
        for (std::size_t i = plan.sphere_split[c]; i < plan.sphere_split[c + 1]; ++i)
            body(i);
        share(mobile_end_, n_owned);
    };
    // Each chunk counts and places its spheres with counters of its own, written back once: the
    // chunks' counters share cache lines, which stores into them, one a sphere, would pass back and
    // forth between the cores (false sharing).
    std::vector<std::uint32_t> count(n_ranges * n_ranges, 0); // [chunk * n_ranges + range]
    const auto lowest_noting = [&](std::size_t i) {           // of a fixed sphere
        for (std::size_t r = 0; r < n_ranges; ++r)
            if (plan.listed[r][i] == epoch)
                return static_cast<std::uint16_t>(r);
        return none;
    };
    parallel_for_static(ranges, ranges > 1, [&](std::ptrdiff_t cc) {
        const auto c = static_cast<std::size_t>(cc);
        std::vector<std::uint32_t> in_range(n_ranges, 0);
        for_chunk(c, [&](std::size_t i) {
            std::uint16_t& r = plan.first_range[i];
            if (p_.fixed[i]) {
                r = lowest_noting(i);
                if (r == none) {
                    if (!same_order || plan.last_range[i] != none) {
                        p_.force[i] = p_.mass[i] * cfg_.gravity;
                        p_.torque[i] = Vec3{};
                    }
                    return;
                }
            }
            if (r == none)
                r = 0;
            ++in_range[r];
        });
        std::copy(in_range.begin(), in_range.end(),
                  count.begin() + static_cast<std::ptrdiff_t>(c * n_ranges));
    });
    plan.sphere_start.assign(n_ranges + 1, 0);
    std::vector<std::uint32_t> slot(n_ranges * n_ranges); // each chunk's first, per range
    for (std::size_t r = 0; r < n_ranges; ++r) {
        std::uint32_t at = plan.sphere_start[r];
        for (std::size_t c = 0; c < n_ranges; ++c) {
            slot[c * n_ranges + r] = at;
            at += count[c * n_ranges + r];
        }
        plan.sphere_start[r + 1] = at;
    }
    plan.spheres.resize(plan.sphere_start.back());
    parallel_for_static(ranges, ranges > 1, [&](std::ptrdiff_t cc) {
        const auto c = static_cast<std::size_t>(cc);
        list_queued_ends(static_cast<int>(c)); // every fixed sphere has its range now
        std::vector<std::uint32_t> next(slot.begin() + static_cast<std::ptrdiff_t>(c * n_ranges),
                                        slot.begin() +
                                            static_cast<std::ptrdiff_t>((c + 1) * n_ranges));
        std::uint32_t* const spheres = plan.spheres.data();
        for_chunk(c, [&](std::size_t i) {
            const std::uint16_t r = plan.first_range[i];
            if (r != none)
                spheres[next[r]++] = static_cast<std::uint32_t>(i);
        });
    });
    // A ghost read by one range is updated by it; the rest before the ranges start.
    const std::size_t n_ghosts = p_.n_ghosts();
    plan.other_ghosts.clear();
    if (n_ghosts > 0) {
        constexpr std::uint16_t several = none - 1;
        std::vector<std::uint16_t> reader(n_ghosts, none);
        for (std::size_t r = 0; r < n_ranges; ++r)
            for (const std::uint32_t k : plan.own_ghosts[r])
                reader[k] = reader[k] == none ? static_cast<std::uint16_t>(r) : several;
        for (std::size_t r = 0; r < n_ranges; ++r)
            std::erase_if(plan.own_ghosts[r], [&](std::uint32_t k) { return reader[k] != r; });
        for (std::size_t k = 0; k < n_ghosts; ++k)
            if (reader[k] >= several)
                plan.other_ghosts.push_back(static_cast<std::uint32_t>(k));
    }
    plan.queued.resize(n_ranges);
    for (ScatterPlan::Queue& q : plan.queued)
        q.busy = 0;
    if (plan.builds != nl_.builds)
        plan.m_eff.clear(); // recomputed for the new list when the law needs it
    plan_halo(halo, other_part_pairs);
    plan.builds = nl_.builds;
    plan.reorders = nl_.reorders;
    plan.seconds = omp_get_wtime() - started;
}

std::size_t Simulation::ghosts_without_halo() const noexcept {
    const std::size_t ghosts = p_.n_ghosts();
    return plan_.builds == nl_.builds ? std::min(plan_.halo_begin, ghosts) : ghosts;
}

void Simulation::plan_halo(bool halo,
                           const std::vector<std::vector<std::uint32_t>>& other_part_pairs) {
    ScatterPlan& plan = plan_;
    const std::size_t n_ranges = plan.range_start.size() - 1;
    plan.halo_begin = p_.n_ghosts();
    plan.halo_written = false;
    plan.halo_copies.resize(n_ranges);
    for (std::vector<ScatterPlan::HaloCopy>& c : plan.halo_copies)
        c.clear();
    plan.halo_second.resize(n_ranges);
    for (std::vector<std::uint32_t>& s : plan.halo_second)
        s.clear(); // a range without copies reads the pair list itself
    if (!halo)
        return;
    // The copies, range by range, each range's in the order it reads them; each part's list in
    // copy order. Room for them with a little to spare, so that the arrays are not moved again for
    // a few more at the next plan.
    const std::vector<std::size_t>& split = plan.sphere_split;
    std::size_t copies = 0;
    for (const std::vector<ScatterPlan::RemoteSphere>& remote : plan.remote)
        copies += remote.size();
    const std::size_t needed = p_.size() + copies;
    if (needed > p_.position.capacity())
        p_.set_capacity(with_room_for_copies(needed));
    std::vector<std::uint32_t> first_copy(n_ranges), owners;
    owners.reserve(copies);
    for (std::size_t r = 0; r < n_ranges; ++r) {
        first_copy[r] = static_cast<std::uint32_t>(p_.size() + owners.size());
        for (const ScatterPlan::RemoteSphere& s : plan.remote[r]) {
            const auto part = static_cast<std::size_t>(
                std::upper_bound(split.begin(), split.end(), std::size_t{s.sphere}) -
                split.begin() - 1);
            plan.halo_copies[part].push_back(
                {s.sphere, static_cast<std::uint32_t>(p_.size() + owners.size())});
            owners.push_back(s.sphere);
        }
    }
    p_.add_ghosts(owners, Vec3{});
    // Each range points its pairs with another part's sphere at the copies, by its own thread.
    // Its `listed` marks, which this plan no longer needs, hold each owner's copy with the top bit
    // set, which no plan number has.
    const std::uint32_t* second = nl_.second.data();
    std::vector<char> missing(n_ranges, 0); // a pair without a copy: thrown outside the team
    const auto point_at_copies = [&](std::ptrdiff_t rr) {
        const auto r = static_cast<std::size_t>(rr);
        std::vector<ScatterPlan::RemoteSphere>& remote = plan.remote[r];
        if (remote.empty())
            return;
        std::uint32_t* copy_of = plan.listed[r].data();
        for (std::size_t j = 0; j < remote.size(); ++j) {
            const auto copy = first_copy[r] + static_cast<std::uint32_t>(j);
            copy_of[remote[j].sphere] = copy | halo_mark;
            remote[j].sphere = copy; // read ahead the copy
        }
        const std::uint32_t k0 = plan.range_start[r], k1 = plan.range_start[r + 1];
        std::vector<std::uint32_t>& own_second = plan.halo_second[r];
        size_for_overwrite(own_second, k1 - k0);
        std::copy(second + k0, second + k1, own_second.begin());
        std::uint32_t* seconds = own_second.data();
        bool missed = false; // kept here: the ranges' flags share a cache line
        for (const std::uint32_t k : other_part_pairs[r]) {
            const std::uint32_t mark = copy_of[second[k]];
            missed |= (mark & halo_mark) == 0;
            seconds[k - k0] = mark & ~halo_mark;
        }
        missing[r] = static_cast<char>(missed);
    };
    parallel_for_static(static_cast<std::ptrdiff_t>(n_ranges), true, point_at_copies);
    if (std::find(missing.begin(), missing.end(), 1) != missing.end())
        throw std::logic_error("scatter plan: another part's sphere without a halo copy");
}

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
        plan_scatter(ranges);
    }
    const ContactParams cp = cfg_.contact;
    const double dt = cfg_.dt;
    static_assert(sizeof(Vec3) == 3 * sizeof(double));
    const double* rad = p_.radius.data();
    const double* mass = p_.mass.data();
    Vec3* f = p_.force.data();
    Vec3* t = p_.torque.data();
    const bool hertzian = cp.tangential_damping == TangentialDamping::hertzian;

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
            const double wb =
                hertzian ? pair_block<true, true>(cp, dt, view, k0 - base, k1 - base, res)
                         : pair_block<false, true>(cp, dt, view, k0 - base, k1 - base, res);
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
    const std::ptrdiff_t n_pairs = static_cast<std::ptrdiff_t>(nl_.first.size());
    for (std::ptrdiff_t k0 = 0; k0 < n_pairs; k0 += pair_block_size) {
        const std::ptrdiff_t k1 = std::min(n_pairs, k0 + pair_block_size);
        if (hertzian)
            pair_block<true, false>(cp, spring_dt, L, k0, k1, res);
        else
            pair_block<false, false>(cp, spring_dt, L, k0, k1, res);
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
    const std::size_t ghosts = ghosts_without_halo(), n = p_.n_owned + ghosts;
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
