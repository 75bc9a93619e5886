#include "engine/neighbour_list.hpp"

#include "engine/kernels.hpp"
#include "engine/parallel.hpp"
#include "engine/vector_room.hpp"

#include <omp.h>

#include <algorithm>
#include <atomic>
#include <bit>
#include <cmath>
#include <limits>
#include <numeric>
#include <stdexcept>
#include <string>
#include <utility>

namespace dem::engine {

namespace {

// Uniform grid of cubic cells, each at least `cell` wide, over the spheres' bounding box.
struct CellGrid {
    Vec3 origin;
    double inv_cell = 1;
    int dims[3] = {1, 1, 1};
    // In NeighbourList::grid, kept from build to build (new arrays at every build would fault in
    // fresh pages each time, the more the larger the packing).
    std::uint32_t* start = nullptr; // cell c holds items [start[c], start[c + 1])
    std::uint32_t* items = nullptr; // local sphere indices, sorted by cell, then index

    int coord(double x, int a) const noexcept {
        const int c = static_cast<int>((x - origin[a]) * inv_cell);
        return std::clamp(c, 0, dims[a] - 1);
    }
    std::size_t cell_of(const Vec3& x) const noexcept {
        return (static_cast<std::size_t>(coord(x.z, 2)) * static_cast<std::size_t>(dims[1]) +
                static_cast<std::size_t>(coord(x.y, 1))) *
                   static_cast<std::size_t>(dims[0]) +
               static_cast<std::size_t>(coord(x.x, 0));
    }
};

// A counting sort of the spheres by cell. With several threads each computes the cells of a
// contiguous share of the spheres, then counts and places the spheres of a contiguous share of
// the cells; the items of a cell come in index order either way, so the grid is the same for any
// number of threads.
CellGrid make_grid(const std::vector<Vec3>& x, std::size_t n, double cell,
                   NeighbourList::Grid& arrays) {
    CellGrid g;
    const auto n_signed = static_cast<std::ptrdiff_t>(n);
    const bool parallel = n_signed > parallel_threshold;
    constexpr double huge = std::numeric_limits<double>::max();
    Vec3 lo{huge, huge, huge}, hi{-huge, -huge, -huge};
    const auto bound = [&](std::size_t lo_i, std::size_t hi_i, Vec3& l, Vec3& h) {
        for (std::size_t i = lo_i; i < hi_i; ++i)
            for (int a = 0; a < 3; ++a) {
                l[a] = std::min(l[a], x[i][a]);
                h[a] = std::max(h[a], x[i][a]);
            }
    };
    if (parallel) {
#pragma omp parallel
        {
            const auto t = static_cast<std::size_t>(omp_get_thread_num());
            const auto nt = static_cast<std::size_t>(omp_get_num_threads());
            Vec3 l = lo, h = hi;
            bound(n * t / nt, n * (t + 1) / nt, l, h);
#pragma omp critical
            for (int a = 0; a < 3; ++a) { // min and max: the same in any order
                lo[a] = std::min(lo[a], l[a]);
                hi[a] = std::max(hi[a], h[a]);
            }
        }
    } else {
        bound(0, n, lo, hi);
    }
    // Keep the number of cells of the order of the number of spheres for sparse systems.
    double size = cell;
    for (;;) {
        double cells = 1;
        for (int a = 0; a < 3; ++a)
            cells *= std::floor((hi[a] - lo[a]) / size) + 1;
        if (cells <= 4.0 * static_cast<double>(n) + 64)
            break;
        size *= 1.25;
    }
    g.origin = lo;
    g.inv_cell = 1.0 / size;
    for (int a = 0; a < 3; ++a)
        g.dims[a] = static_cast<int>(std::floor((hi[a] - lo[a]) / size)) + 1;
    const std::size_t n_cells = static_cast<std::size_t>(g.dims[0]) *
                                static_cast<std::size_t>(g.dims[1]) *
                                static_cast<std::size_t>(g.dims[2]);
    const int teams = parallel ? omp_get_max_threads() : 1;
    std::vector<std::uint32_t>& cell_of = arrays.cell_of;
    std::vector<std::uint32_t>& count = arrays.count; // per cell: its spheres, then its next slot
    // Every entry of these is written below.
    size_for_overwrite(cell_of, n);
    size_for_overwrite(count, n_cells);
    size_for_overwrite(arrays.start, n_cells + 1);
    size_for_overwrite(arrays.items, n);
    g.start = arrays.start.data();
    g.items = arrays.items.data();
    std::vector<std::uint32_t> in_share(static_cast<std::size_t>(teams), 0);
    // Share t of nt: the cells of its spheres (a contiguous share of them); then, once every
    // sphere's cell is known, the spheres of its cells (a contiguous share of them), counted and
    // placed, each share's cells after those of the lower shares. Each thread thus writes only
    // its own cells' counts and items. (Counts per thread would split each cell's slots, and the
    // items' lines with them, between the threads: when one thread's share of the spheres is the
    // mobile ones and the other's the fixed ones, both have spheres in most cells.)
    const auto cells_share = [&](std::size_t t, std::size_t nt) {
        // A loop of its own, which vectorises (a local copy of the grid: the stores could
        // otherwise alias its dimensions).
        const CellGrid grid = g;
        const Vec3* __restrict xs = x.data();
        std::uint32_t* __restrict cells = cell_of.data();
        for (std::size_t i = n * t / nt; i < n * (t + 1) / nt; ++i)
            cells[i] = static_cast<std::uint32_t>(grid.cell_of(xs[i]));
    };
    // Share t of nt's cells: [first, first + width).
    const auto cells_of_share = [&](std::size_t t, std::size_t nt) {
        const std::size_t first = n_cells * t / nt;
        return std::pair{first, n_cells * (t + 1) / nt - first};
    };
    const auto count_share = [&](std::size_t t, std::size_t nt) {
        const auto [c0, width] = cells_of_share(t, nt);
        std::uint32_t* counts = count.data();
        std::fill_n(counts + c0, width, 0u);
        const std::uint32_t* cells = cell_of.data();
        std::uint32_t mine = 0;
        for (std::size_t i = 0; i < n; ++i)
            if (cells[i] - c0 < width) {
                ++counts[cells[i]];
                ++mine;
            }
        in_share[t] = mine;
    };
    const auto fill_share = [&](std::size_t t, std::size_t nt) {
        const auto [c0, width] = cells_of_share(t, nt);
        std::uint32_t* counts = count.data();
        std::uint32_t at = std::accumulate(in_share.begin(),
                                           in_share.begin() + static_cast<std::ptrdiff_t>(t), 0u);
        for (std::size_t c = c0; c < c0 + width; ++c) {
            g.start[c] = at;
            const std::uint32_t k = counts[c];
            counts[c] = at;
            at += k;
        }
        const std::uint32_t* cells = cell_of.data();
        for (std::size_t i = 0; i < n; ++i)
            if (cells[i] - c0 < width)
                g.items[counts[cells[i]]++] = static_cast<std::uint32_t>(i);
    };
    if (teams > 1) {
#pragma omp parallel num_threads(teams)
        {
            const auto t = static_cast<std::size_t>(omp_get_thread_num());
            const auto nt = static_cast<std::size_t>(omp_get_num_threads());
            cells_share(t, nt);
#pragma omp barrier
            count_share(t, nt);
#pragma omp barrier
            fill_share(t, nt);
        }
    } else {
        cells_share(0, 1);
        count_share(0, 1);
        fill_share(0, 1);
    }
    g.start[n_cells] = static_cast<std::uint32_t>(n);
    return g;
}

// Interleaves the low 21 bits of three cell coordinates (Morton / Z order).
std::uint64_t spread_bits(std::uint64_t v) {
    v &= 0x1fffff;
    v = (v | v << 32) & 0x1f00000000ffffULL;
    v = (v | v << 16) & 0x1f0000ff0000ffULL;
    v = (v | v << 8) & 0x100f00f00f00f00fULL;
    v = (v | v << 4) & 0x10c30c30c30c30c3ULL;
    v = (v | v << 2) & 0x1249249249249249ULL;
    return v;
}

// A stable sort of sphere indices by key (an LSD radix sort, 11 bits a pass, over the low `bits`
// bits, the only ones the keys use): the order std::stable_sort would give, in a few linear
// passes. Into s.order (s.next: its other buffer).
void order_by_key(NeighbourList::Sort& s, int bits) {
    const std::vector<std::uint64_t>& key = s.key;
    const std::size_t n = key.size();
    std::vector<std::uint32_t>& order = s.order;
    std::vector<std::uint32_t>& next = s.next;
    size_for_overwrite(order, n);
    size_for_overwrite(next, n);
    std::iota(order.begin(), order.end(), 0u);
    constexpr int digit_bits = 11;
    constexpr std::size_t digits = std::size_t{1} << digit_bits;
    std::vector<std::uint32_t> start(digits + 1);
    for (int shift = 0; shift < bits; shift += digit_bits) {
        std::fill(start.begin(), start.end(), 0u);
        for (std::size_t i = 0; i < n; ++i)
            ++start[((key[i] >> shift) & (digits - 1)) + 1];
        std::partial_sum(start.begin(), start.end(), start.begin());
        for (const std::uint32_t i : order)
            next[start[(key[i] >> shift) & (digits - 1)]++] = i;
        order.swap(next);
    }
}

// Leaves the order in nl.sort.order: new sphere j was sphere order[j]. The arrays of the sort, and
// those of the springs' renumbering, are kept from reorder to reorder: fresh ones would fault in
// their pages at each reorder, on one thread.
void reorder_spatially(Particles& p, double cell, NeighbourList& nl) {
    const std::size_t n = p.n_owned;
    const CellGrid g = make_grid(p.position, n, cell, nl.grid);
    std::vector<std::uint64_t>& key = nl.sort.key;
    size_for_overwrite(key, n);
    const auto n_signed = static_cast<std::ptrdiff_t>(n);
    parallel_for_static(n_signed, n_signed > parallel_threshold, [&](std::ptrdiff_t s) {
        const auto i = static_cast<std::size_t>(s);
        const Vec3& x = p.position[i];
        key[i] = spread_bits(static_cast<std::uint64_t>(g.coord(x.x, 0))) |
                 spread_bits(static_cast<std::uint64_t>(g.coord(x.y, 1))) << 1 |
                 spread_bits(static_cast<std::uint64_t>(g.coord(x.z, 2))) << 2;
    });
    std::uint64_t morton_bits = 0;
    for (const std::uint64_t k : key)
        morton_bits |= k;
    // Mobile spheres first (the integration loops then stop at the last mobile one), each kind in
    // Morton order: the fixed flag is the bit above the codes' highest.
    const int fixed_bit = 64 - std::countl_zero(morton_bits);
    for (std::size_t i = 0; i < n; ++i)
        key[i] |= static_cast<std::uint64_t>(p.fixed[i] != 0) << fixed_bit;
    order_by_key(nl.sort, fixed_bit + 1);
    p.permute_owned(nl.sort.order, nl.reorder_buffer);
    ++nl.reorders;
}

void wrap_into_box(Particles& p, const Domain& d) {
    for (int a = 0; a < 3; ++a) {
        if (!d.periodic[a])
            continue;
        const double len = d.hi[a] - d.lo[a];
        for (std::size_t i = 0; i < p.n_owned; ++i) {
            double& x = p.position[i][a];
            if (x >= d.lo[a] && x < d.hi[a])
                continue;
            const double shift = -std::floor((x - d.lo[a]) / len) * len;
            x += shift;
            if (x >= d.hi[a]) // rounding at the upper face
                x = d.lo[a];
            p.wrap_offset[i][a] -= shift;
        }
    }
}

void make_ghosts(Particles& p, const Domain& d, double range) {
    p.clear_ghosts();
    if (!d.any_periodic())
        return;
    const Vec3 len = d.length();
    for (int a = 0; a < 3; ++a)
        if (d.periodic[a] && len[a] < 2 * range)
            throw std::invalid_argument(
                "periodic box too small: length " + std::to_string(len[a]) + " along axis " +
                std::to_string(a) + " is below twice the interaction range " +
                std::to_string(range) + " (two largest radii plus the skin)");
    const std::size_t n = p.n_owned;
    for (std::size_t i = 0; i < n; ++i) {
        // Shifts that bring an image of sphere i within range of the box, per axis.
        double options[3][2];
        int count[3];
        for (int a = 0; a < 3; ++a) {
            options[a][0] = 0;
            count[a] = 1;
            if (!d.periodic[a])
                continue;
            const double x = p.position[i][a];
            if (x < d.lo[a] + range)
                options[a][count[a]++] = len[a];
            else if (x >= d.hi[a] - range)
                options[a][count[a]++] = -len[a];
        }
        for (int cx = 0; cx < count[0]; ++cx)
            for (int cy = 0; cy < count[1]; ++cy)
                for (int cz = 0; cz < count[2]; ++cz) {
                    if (cx == 0 && cy == 0 && cz == 0)
                        continue;
                    p.add_ghost(i, {options[0][cx], options[1][cy], options[2][cz]});
                }
    }
}

std::uint64_t pair_key(std::int64_t a, std::int64_t b) {
    return static_cast<std::uint64_t>(a) << 32 | static_cast<std::uint64_t>(b);
}

// Old contacts with a non-zero spring, sorted by key, for lookup by the new list.
std::vector<std::pair<std::uint64_t, Vec3>> saved_history(const std::vector<std::uint64_t>& keys,
                                                          const std::vector<Vec3>& shear) {
    std::vector<std::pair<std::uint64_t, Vec3>> h;
    for (std::size_t k = 0; k < keys.size(); ++k)
        if (shear[k].x != 0 || shear[k].y != 0 || shear[k].z != 0)
            h.emplace_back(keys[k], shear[k]);
    std::sort(h.begin(), h.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
    return h;
}

Vec3 lookup(const std::vector<std::pair<std::uint64_t, Vec3>>& h, std::uint64_t key) {
    auto it = std::lower_bound(h.begin(), h.end(), key,
                               [](const auto& e, std::uint64_t k) { return e.first < k; });
    return it != h.end() && it->first == key ? it->second : Vec3{};
}

// The springs of the last list, found by a pair's owned spheres (a ghost stands for its owner,
// as its global id is its owner's). The spheres keep their local order from build to build,
// except in the build's reorder, after which renumber() follows them. (By global ids, whose order
// is the input's, the lookups would read their runs all over the table, and each core the lines
// that another core wrote.) The list is sorted by its first sphere, so each sphere's pairs
// are one run of it; the old springs are moved aside, not copied, and the storage is kept from
// build to build.
class PairHistory {
public:
    PairHistory(const Particles& p, NeighbourList& nl) : s_(nl.history) {
        const std::size_t n = nl.first.size();
        const auto n_spheres = static_cast<std::ptrdiff_t>(p.n_owned);
        s_.run_begin.resize(p.n_owned);
        s_.run_end.resize(p.n_owned);
        parallel_for_shares(n_spheres, n_spheres > parallel_threshold, 4096, [&](std::ptrdiff_t i) {
            s_.run_begin[static_cast<std::size_t>(i)] = 0; // no run: an empty one
            s_.run_end[static_cast<std::size_t>(i)] = 0;
        });
        size_for_overwrite(s_.other, n);
        const std::ptrdiff_t np = static_cast<std::ptrdiff_t>(n);
        const std::uint32_t* first = nl.first.data();
        // Checked here, thrown after the loop (nothing may leave a parallel region).
        std::atomic<bool> unsorted{false}, stale{false};
        parallel_for_shares(np, np > parallel_threshold, 4096, [&](std::ptrdiff_t k) {
            const std::uint32_t a = first[k], b = nl.second[static_cast<std::size_t>(k)];
            if (a >= p.n_owned || b >= p.size()) {
                stale.store(true, std::memory_order_relaxed);
                return;
            }
            if (k > 0 && a < first[k - 1])
                unsorted.store(true, std::memory_order_relaxed);
            if (k == 0 || a != first[k - 1]) // each run's ends are written once
                s_.run_begin[a] = static_cast<std::uint32_t>(k);
            if (k + 1 == np || first[k + 1] != a)
                s_.run_end[a] = static_cast<std::uint32_t>(k + 1);
            s_.other[static_cast<std::size_t>(k)] = static_cast<std::uint32_t>(p.owner_of(b));
        });
        if (stale.load())
            throw std::logic_error("neighbour list: a pair's sphere is not among the spheres (they "
                                   "changed since the last build)");
        if (unsorted.load())
            throw std::logic_error("neighbour list not sorted by first sphere");
        std::swap(s_.x, nl.shear_x);
        std::swap(s_.y, nl.shear_y);
        std::swap(s_.z, nl.shear_z);
        if (s_.x.size() != n || s_.y.size() != n || s_.z.size() != n)
            throw std::logic_error("neighbour list: springs and pairs differ in number");
    }
    // After the spheres were reordered (new sphere j was sphere sort.order[j]): the last list's
    // spheres by their new numbers.
    void renumber(NeighbourList::Sort& sort) {
        const std::vector<std::uint32_t>& order = sort.order;
        const auto n = static_cast<std::ptrdiff_t>(order.size());
        const bool parallel = n > parallel_threshold;
        std::vector<std::uint32_t>& new_index = sort.new_index;
        std::vector<std::uint32_t>& begin = sort.run_begin;
        std::vector<std::uint32_t>& end = sort.run_end;
        size_for_overwrite(new_index, order.size()); // every entry is written below
        size_for_overwrite(begin, order.size());
        size_for_overwrite(end, order.size());
        parallel_for_static(n, parallel, [&](std::ptrdiff_t j) {
            const std::uint32_t old = order[static_cast<std::size_t>(j)];
            new_index[old] = static_cast<std::uint32_t>(j);
            begin[static_cast<std::size_t>(j)] = s_.run_begin[old];
            end[static_cast<std::size_t>(j)] = s_.run_end[old];
        });
        s_.run_begin.swap(begin);
        s_.run_end.swap(end);
        const auto np = static_cast<std::ptrdiff_t>(s_.other.size());
        parallel_for_static(np, np > parallel_threshold, [&](std::ptrdiff_t k) {
            std::uint32_t& b = s_.other[static_cast<std::size_t>(k)];
            b = new_index[b];
        });
    }

    // The spring of pair (a, b) (owned spheres) in a's frame: the last list's, negated when that
    // list had the pair the other way round (the orientation follows the local order, which a
    // reorder changes).
    Vec3 find(std::uint32_t a, std::uint32_t b) const noexcept {
        Vec3 spring;
        if (find_oriented(a, b, spring))
            return spring;
        if (find_oriented(b, a, spring))
            return -spring;
        return {};
    }

private:
    // a is an owned sphere, and the runs are there for every owned sphere.
    bool find_oriented(std::uint32_t a, std::uint32_t b, Vec3& spring) const noexcept {
        for (std::uint32_t k = s_.run_begin[a]; k < s_.run_end[a]; ++k)
            if (s_.other[k] == b) {
                spring = {s_.x[k], s_.y[k], s_.z[k]};
                return true;
            }
        return false;
    }

    NeighbourList::History& s_;
};

} // namespace

double interaction_range(const Particles& p, double skin) {
    double r_max = 0;
    for (std::size_t i = 0; i < p.n_owned; ++i)
        r_max = std::max(r_max, p.radius[i]);
    return 2 * r_max + skin;
}

bool needs_rebuild(const Particles& p, const NeighbourList& nl) {
    if (nl.position_at_build.size() != p.n_owned)
        return true;
    const std::ptrdiff_t n = static_cast<std::ptrdiff_t>(p.n_owned);
    int moved = 0;
#pragma omp parallel for schedule(static) reduction(| : moved) if (n > parallel_threshold)
    for (std::ptrdiff_t i = 0; i < n; ++i)
        if (!p.fixed[i] && moved_beyond_half_skin(p.position[i], nl.position_at_build[i], nl.skin))
            moved = 1;
    return moved != 0;
}

void update_ghosts(Particles& p, const std::vector<std::uint32_t>& ghosts) {
    for (const std::uint32_t k : ghosts) {
        const std::size_t g = p.n_owned + k;
        const std::size_t o = p.ghost_owner[k];
        p.position[g] = p.position[o] + p.ghost_shift[k];
        p.velocity[g] = p.velocity[o];
        p.angular_velocity[g] = p.angular_velocity[o];
    }
}

void rebuild_neighbours(Particles& p, const Domain& domain, const std::vector<Wall>& walls,
                        const NeighbourSettings& settings, NeighbourList& nl) {
    if (p.size() >= (std::size_t{1} << 31))
        throw std::invalid_argument("too many spheres for one process");

    // Remember the springs (a reorder below renumbers the spheres).
    PairHistory pair_history(p, nl);
    std::vector<std::uint64_t> old_wall_keys(nl.wall_sphere.size());
    for (std::size_t k = 0; k < nl.wall_sphere.size(); ++k)
        old_wall_keys[k] = pair_key(p.id[nl.wall_sphere[k]], nl.wall_index[k]);
    const auto wall_history = saved_history(old_wall_keys, nl.wall_shear);

    const double skin = settings.skin;
    const double range = interaction_range(p, skin);
    p.clear_ghosts();
    wrap_into_box(p, domain);
    if (settings.reorder_every > 0 && nl.builds % settings.reorder_every == 0) {
        reorder_spatially(p, range, nl);
        pair_history.renumber(nl.sort);
    }
    make_ghosts(p, domain, range);

    const std::size_t n_owned = p.n_owned;
    const CellGrid grid = make_grid(p.position, p.size(), range, nl.grid);

    // The candidates in cell order, so that a row of cells is read contiguously: position,
    // radius, and the key of the pair rule below. Each thread copies its own share of the cells
    // first: the cells low in the grid's order hold mostly the spheres low in the Morton order,
    // which that thread then searches, so that most candidates it reads are in its own cache.
    const std::size_t n_all = p.size();
    auto& bin = nl.binned;
    size_for_overwrite(bin.x, n_all);
    size_for_overwrite(bin.y, n_all);
    size_for_overwrite(bin.z, n_all);
    size_for_overwrite(bin.radius, n_all);
    size_for_overwrite(bin.key, n_all);
    const std::ptrdiff_t n_bin = static_cast<std::ptrdiff_t>(n_all);
    parallel_for_shares(n_bin, n_bin > parallel_threshold, 4096, [&](std::ptrdiff_t s) {
        const std::uint32_t j = grid.items[static_cast<std::size_t>(s)];
        const std::size_t o = p.owner_of(j);
        bin.x[s] = p.position[j].x;
        bin.y[s] = p.position[j].y;
        bin.z[s] = p.position[j].z;
        bin.radius[s] = p.radius[j];
        bin.key[s] = p.fixed[o] ? -1 : static_cast<std::int32_t>(o);
    });

    // Only mobile spheres search: a pair of two fixed spheres is never listed. A mobile-fixed
    // pair is listed by its mobile sphere, a mobile-mobile pair by the one later in the local
    // order (key above: a fixed partner's is below every index, a ghost's is its owner's index, so
    // a sphere never pairs with its own image), so `first` is always mobile and owned, and the
    // second sphere of a mobile pair was read just before, by the force loop's pass over the
    // first spheres (by global id, the input order, the partners would lie ahead, anywhere in
    // memory, and a large packing would miss the cache at most pairs). The orientation changes
    // only at a reorder.
    // Appends sphere i's partners to `out`, row by row of its 27 cells (engine/candidate_scan.hpp);
    // returns how many.
    const CandidateRows rows_of{bin.x.data(),      bin.y.data(),   bin.z.data(),
                                bin.radius.data(), bin.key.data(), grid.items};
    const Kernels::Scan scan = active_kernels().scan_candidates;
    auto add_partners = [&](std::size_t i, PairChunk& out) -> std::uint32_t {
        const Vec3 xi = p.position[i];
        const double reach = p.radius[i] + skin;
        const int cx = grid.coord(xi.x, 0), cy = grid.coord(xi.y, 1), cz = grid.coord(xi.z, 2);
        const int x0 = std::max(cx - 1, 0), x1 = std::min(cx + 1, grid.dims[0] - 1);
        const int y0 = std::max(cy - 1, 0), y1 = std::min(cy + 1, grid.dims[1] - 1);
        const int z0 = std::max(cz - 1, 0), z1 = std::min(cz + 1, grid.dims[2] - 1);
        // Cells x0..x1 of a row (y, z) are contiguous in the item array.
        std::uint32_t row_begin[9], row_end[9];
        int rows = 0;
        std::size_t candidates = 0;
        for (int z = z0; z <= z1; ++z)
            for (int y = y0; y <= y1; ++y, ++rows) {
                const std::size_t row =
                    (static_cast<std::size_t>(z) * static_cast<std::size_t>(grid.dims[1]) +
                     static_cast<std::size_t>(y)) *
                    static_cast<std::size_t>(grid.dims[0]);
                row_begin[rows] = grid.start[row + static_cast<std::size_t>(x0)];
                row_end[rows] = grid.start[row + static_cast<std::size_t>(x1) + 1];
                candidates += row_end[rows] - row_begin[rows];
            }
        const std::size_t room = out.used + candidates + candidate_scan_slack;
        if (room > out.second.size())
            out.second.resize(std::max(2 * out.second.size(), room));
        std::size_t used = out.used;
        const auto key_i = static_cast<std::int32_t>(i);
        for (int r = 0; r < rows; ++r)
            used = scan(rows_of, row_begin[r], row_end[r], xi.x, xi.y, xi.z, reach, key_i,
                        out.second.data(), used);
        const auto listed = static_cast<std::uint32_t>(used - out.used);
        out.used = used;
        return listed;
    };
    // One pass, in chunks of consecutive spheres (up to the last mobile one: mobile spheres come
    // first), each thread's share first and then help with the other's (the two cores of a shared
    // machine often run at different speeds), each chunk into its own buffer; the buffers are
    // joined in chunk order, so the list is the same whatever the number of threads.
    std::size_t search_end = 0;
    for (std::size_t i = 0; i < n_owned; ++i)
        if (!p.fixed[i])
            search_end = i + 1;
    const bool parallel = search_end > static_cast<std::size_t>(parallel_threshold);
    const std::size_t chunk = parallel ? search_chunk : std::max<std::size_t>(search_end, 1);
    const std::size_t n_chunks = (search_end + chunk - 1) / chunk;
    if (nl.scratch.size() < n_chunks)
        nl.scratch.resize(n_chunks);
    const auto n_chunks_signed = static_cast<std::ptrdiff_t>(n_chunks);
    parallel_for_shares(n_chunks_signed, parallel, 1, [&](std::ptrdiff_t c) {
        PairChunk& buf = nl.scratch[static_cast<std::size_t>(c)];
        buf.used = 0;
        const std::size_t lo = static_cast<std::size_t>(c) * chunk;
        const std::size_t hi = std::min(search_end, lo + chunk);
        buf.partners.assign(hi - lo, 0);
        for (std::size_t i = lo; i < hi; ++i)
            if (!p.fixed[i])
                buf.partners[i - lo] = add_partners(i, buf);
    });
    std::vector<std::size_t> offset(n_chunks + 1, 0);
    for (std::size_t c = 0; c < n_chunks; ++c)
        offset[c + 1] = offset[c] + nl.scratch[c].used;
    const std::size_t n_pairs = offset[n_chunks];
    size_for_overwrite(nl.first, n_pairs);
    size_for_overwrite(nl.second, n_pairs);
    parallel_for_shares(n_chunks_signed, parallel, 1, [&](std::ptrdiff_t c) {
        const PairChunk& buf = nl.scratch[static_cast<std::size_t>(c)];
        auto at = static_cast<std::ptrdiff_t>(offset[static_cast<std::size_t>(c)]);
        std::copy_n(buf.second.begin(), buf.used, nl.second.begin() + at);
        const auto lo = static_cast<std::uint32_t>(static_cast<std::size_t>(c) * chunk);
        for (std::size_t s = 0; s < buf.partners.size(); ++s) {
            std::fill_n(nl.first.begin() + at, buf.partners[s], lo + static_cast<std::uint32_t>(s));
            at += buf.partners[s];
        }
    });

    for (auto* v : {&nl.shear_x, &nl.shear_y, &nl.shear_z})
        size_for_overwrite(*v, n_pairs); // each pair's spring is set below
    const std::ptrdiff_t np = static_cast<std::ptrdiff_t>(n_pairs);
    parallel_for_shares(np, np > parallel_threshold, 4096, [&](std::ptrdiff_t k) {
        nl.set_spring(
            static_cast<std::size_t>(k),
            pair_history.find(nl.first[k], static_cast<std::uint32_t>(p.owner_of(nl.second[k]))));
    });

    // Sphere-wall pairs of mobile spheres.
    nl.wall_sphere.clear();
    nl.wall_index.clear();
    nl.wall_shear.clear();
    for (std::size_t i = 0; i < n_owned && !walls.empty(); ++i) {
        if (p.fixed[i])
            continue;
        for (std::size_t w = 0; w < walls.size(); ++w) {
            if (wall_gap(walls[w], p.position[i]).distance < p.radius[i] + skin) {
                nl.wall_sphere.push_back(static_cast<std::uint32_t>(i));
                nl.wall_index.push_back(static_cast<std::uint32_t>(w));
                nl.wall_shear.push_back(
                    lookup(wall_history, pair_key(p.id[i], static_cast<std::int64_t>(w))));
            }
        }
    }

    nl.position_at_build.resize(n_owned);
    const auto n_copy = static_cast<std::ptrdiff_t>(n_owned);
    parallel_for_shares(n_copy, n_copy > parallel_threshold, 4096, [&](std::ptrdiff_t i) {
        nl.position_at_build[static_cast<std::size_t>(i)] = p.position[static_cast<std::size_t>(i)];
    });
    nl.skin = skin;
    ++nl.builds;
}

} // namespace dem::engine
