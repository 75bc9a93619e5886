// The scatter plan of the force loop (engine/scatter_plan.hpp): how the pair list
// splits over threads, which sphere each range adds to directly and which terms it queues, the
// ghosts each range updates, and the halo copies of the spheres another part owns.
#include "engine/scatter_plan.hpp"

#include "engine/parallel.hpp"
#include "engine/vector_room.hpp"

#include <omp.h>

#include <algorithm>
#include <limits>
#include <numeric>
#include <stdexcept>

namespace dem::engine {

namespace {
// The top bit of an entry of a range's `listed`: the entry holds a halo copy's index, not a plan
// number (the plan numbers stay below it).
constexpr std::uint32_t halo_mark = std::uint32_t{1} << 31;

// The halo copies of a new plan, if `halo` (the marking listed other_part_pairs: per range, its
// pairs whose second sphere another part owns).
void plan_halo(ScatterPlan& plan, Particles& p, const NeighbourList& nl, bool halo,
               const std::vector<std::vector<std::uint32_t>>& other_part_pairs);
} // namespace

void plan_scatter(ScatterPlan& plan, const ScatterInput& in, int ranges) {
    Particles& p = in.particles;
    const NeighbourList& nl = in.nl;
    // Pairs [range_start[r], range_start[r + 1]) form range r. A sphere's force is summed in pair
    // order (gravity first), as one thread would: the lowest range that touches a sphere adds to it
    // directly, higher ranges queue their terms, which are added afterwards in range order.
    const double started = omp_get_wtime();
    const std::size_t n_pairs = nl.first.size();
    const auto n_ranges = static_cast<std::size_t>(ranges);
    p.keep_ghosts(
        ghosts_without_halo(plan, p, nl)); // the last plan's copies (a build has dropped them)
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
    plan.sphere_split.assign(n_ranges + 1, in.mobile_end);
    plan.sphere_split[0] = 0;
    for (std::size_t r = 1; r < n_ranges; ++r)
        plan.sphere_split[r] =
            std::max(plan.sphere_split[r - 1], plan.range_start[r] < n_pairs
                                                   ? std::size_t{nl.first[plan.range_start[r]]}
                                                   : in.mobile_end);
    constexpr std::uint16_t none = std::numeric_limits<std::uint16_t>::max();
    // The last plan's marks, kept for the fixed spheres' weights (see last_range).
    const bool same_order = plan.reorders == nl.reorders && plan.first_range.size() == p.n_owned;
    std::swap(plan.first_range, plan.last_range);
    // Unmarked at first: each part's mobile spheres by its own range below (the lines of its marks
    // are then in its thread's cache), every sphere here when fixed spheres lie among the mobile
    // ones (no reorder yet). The fixed spheres get their ranges in the counting pass.
    plan.first_range.resize(p.n_owned);
    if (!in.mobile_first)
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
        l.resize(p.size(), 0u);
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
    const bool halo = ranges > 1 && in.mobile_first;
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
        if (in.mobile_first)
            std::fill(marks + lo, marks + hi, none);
        std::vector<std::uint32_t>& other_pairs = other_part_pairs[part];
        for (std::uint32_t k = plan.range_start[part]; k < plan.range_start[part + 1]; ++k) {
            const std::uint32_t a = nl.first[k], b = nl.second[k];
            if (own(a))
                marks[a] = mine; // else the first sphere of the next part, whose run starts here
            const bool ghost = b >= p.n_owned;
            const auto o = static_cast<std::uint32_t>(p.owner_of(b));
            if (ghost && first_time(b))
                ghosts.push_back(b - static_cast<std::uint32_t>(p.n_owned));
            if (p.fixed[o])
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
            if (r > 0 && (p.fixed[o] || !own(o) || o == lo || a == lo))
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
            lower(nl.first[plan.range_start[r + 1] - 1]);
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
            const bool first = plan.first_range[nl.first[k]] != mine;
            const bool second = plan.first_range[p.owner_of(nl.second[k])] != mine;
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
    const std::size_t n_owned = p.n_owned;
    const auto for_chunk = [&](std::size_t c, auto&& body) {
        const auto share = [&](std::size_t lo, std::size_t hi) {
            for (std::size_t i = lo + (hi - lo) * c / n_ranges;
                 i < lo + (hi - lo) * (c + 1) / n_ranges; ++i)
                body(i);
        };
        if (!in.mobile_first)
            return share(0, n_owned);
        for (std::size_t i = plan.sphere_split[c]; i < plan.sphere_split[c + 1]; ++i)
            body(i);
        share(in.mobile_end, n_owned);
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
            if (p.fixed[i]) {
                r = lowest_noting(i);
                if (r == none) {
                    if (!same_order || plan.last_range[i] != none) {
                        p.force[i] = p.mass[i] * in.gravity;
                        p.torque[i] = Vec3{};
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
    const std::size_t n_ghosts = p.n_ghosts();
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
    if (plan.builds != nl.builds)
        plan.m_eff.clear(); // recomputed for the new list when the law needs it
    plan_halo(plan, p, nl, halo, other_part_pairs);
    plan.builds = nl.builds;
    plan.reorders = nl.reorders;
    plan.seconds = omp_get_wtime() - started;
}

std::size_t ghosts_without_halo(const ScatterPlan& plan, const Particles& p,
                                const NeighbourList& nl) noexcept {
    const std::size_t ghosts = p.n_ghosts();
    return plan.builds == nl.builds ? std::min(plan.halo_begin, ghosts) : ghosts;
}

namespace {

void plan_halo(ScatterPlan& plan, Particles& p, const NeighbourList& nl, bool halo,
               const std::vector<std::vector<std::uint32_t>>& other_part_pairs) {
    const std::size_t n_ranges = plan.range_start.size() - 1;
    plan.halo_begin = p.n_ghosts();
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
    const std::size_t needed = p.size() + copies;
    if (needed > p.position.capacity())
        p.set_capacity(with_room_for_copies(needed));
    std::vector<std::uint32_t> first_copy(n_ranges), owners;
    owners.reserve(copies);
    for (std::size_t r = 0; r < n_ranges; ++r) {
        first_copy[r] = static_cast<std::uint32_t>(p.size() + owners.size());
        for (const ScatterPlan::RemoteSphere& s : plan.remote[r]) {
            const auto part = static_cast<std::size_t>(
                std::upper_bound(split.begin(), split.end(), std::size_t{s.sphere}) -
                split.begin() - 1);
            plan.halo_copies[part].push_back(
                {s.sphere, static_cast<std::uint32_t>(p.size() + owners.size())});
            owners.push_back(s.sphere);
        }
    }
    p.add_ghosts(owners, Vec3{});
    // Each range points its pairs with another part's sphere at the copies, by its own thread.
    // Its `listed` marks, which this plan no longer needs, hold each owner's copy with the top bit
    // set, which no plan number has.
    const std::uint32_t* second = nl.second.data();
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

} // namespace

} // namespace dem::engine
