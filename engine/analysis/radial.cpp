#include "engine/analysis/radial.hpp"

#include "engine/analysis/cell_grid.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <numbers>
#include <numeric>
#include <stdexcept>

namespace dem::engine::analysis {

namespace {

// Adds, for every reference sphere i and every centre j (periodic images included) at a distance
// 0 < d <= cutoff, one count to counts[bin(d)]; bin returns an index in [0, nbins). Integer counts
// are summed per thread and merged, so the result does not depend on the thread count.
template <class Bin>
std::vector<std::int64_t> pair_histogram(const PackingView& packing, const Container& container,
                                         const std::vector<std::uint8_t>& mask, double cutoff,
                                         std::size_t nbins, Bin bin) {
    check_view(packing, "radial analysis");
    std::vector<std::int64_t> counts(nbins, 0);
    const std::size_t n = packing.size();
    if (n == 0 || nbins == 0 || !(cutoff > 0))
        return counts;
    const detail::CellGrid grid(packing.position, make_domain(container), cutoff, 2);
    const double cut2 = cutoff * cutoff;
    std::vector<std::uint32_t> refs;
    for (std::size_t i = 0; i < n && i < mask.size(); ++i)
        if (mask[i])
            refs.push_back(static_cast<std::uint32_t>(i));
    const auto nref = static_cast<std::int64_t>(refs.size());
#pragma omp parallel
    {
        std::vector<std::int64_t> local(nbins, 0);
#pragma omp for schedule(dynamic, 64)
        for (std::int64_t k = 0; k < nref; ++k) {
            const std::size_t i = refs[static_cast<std::size_t>(k)];
            const Vec3 xi = grid.wrapped(i);
            grid.for_each_near(i, [&](std::size_t, const Vec3& xj) {
                const double d2 = norm2(xj - xi);
                if (d2 > 0 && d2 <= cut2)
                    ++local[bin(std::sqrt(d2))];
            });
        }
#pragma omp critical
        for (std::size_t b = 0; b < nbins; ++b)
            counts[b] += local[b];
    }
    return counts;
}

} // namespace

RadialResult radial_distribution(const PackingView& packing, const Container& container,
                                 const Interior& interior, double r_max, int bins) {
    if (!(r_max > 0) || !std::isfinite(r_max))
        throw std::invalid_argument("radial_distribution: r_max must be > 0");
    if (bins < 1)
        throw std::invalid_argument("radial_distribution: bins must be >= 1");
    const auto nb = static_cast<std::size_t>(bins);
    const double dr = r_max / bins;
    const double inv_dr = bins / r_max;
    const auto counts = pair_histogram(packing, container, interior.mask, r_max, nb, [&](double d) {
        // d in ((k) dr, (k + 1) dr] -> k
        const double k = std::ceil(d * inv_dr) - 1;
        return static_cast<std::size_t>(std::clamp(k, 0.0, static_cast<double>(nb - 1)));
    });

    RadialResult out;
    out.n_reference = interior.count;
    out.density = interior.volume > 0 ? static_cast<double>(interior.count) / interior.volume : 0;
    out.r.resize(nb);
    out.n_t.resize(nb);
    out.r_centre.resize(nb);
    out.g.resize(nb);
    const double nref = static_cast<double>(interior.count);
    std::int64_t cumulative = 0;
    for (std::size_t k = 0; k < nb; ++k) {
        const double r1 = static_cast<double>(k + 1) * dr;
        const double r0 = static_cast<double>(k) * dr;
        out.r[k] = r1;
        out.r_centre[k] = 0.5 * (r0 + r1);
        cumulative += counts[k];
        if (interior.count == 0 || out.density == 0)
            continue;
        out.n_t[k] = static_cast<double>(cumulative) / nref;
        const double shell = 4.0 / 3.0 * std::numbers::pi * (r1 * r1 * r1 - r0 * r0 * r0);
        out.g[k] = static_cast<double>(counts[k]) / (nref * out.density * shell);
    }
    return out;
}

std::vector<double> neighbour_counts(const PackingView& packing, const Container& container,
                                     const Interior& interior, const std::vector<double>& radii) {
    std::vector<double> out(radii.size(), 0.0);
    if (radii.empty() || interior.count == 0)
        return out;
    for (double r : radii)
        if (!(r >= 0) || !std::isfinite(r))
            throw std::invalid_argument("neighbour_counts: distances must be finite and >= 0");
    std::vector<std::size_t> order(radii.size());
    std::iota(order.begin(), order.end(), std::size_t{0});
    std::sort(order.begin(), order.end(),
              [&](std::size_t a, std::size_t b) { return radii[a] < radii[b]; });
    std::vector<double> sorted(radii.size());
    for (std::size_t k = 0; k < order.size(); ++k)
        sorted[k] = radii[order[k]];
    const double cutoff = sorted.back();
    // counts[k]: distances in (sorted[k-1], sorted[k]].
    const auto counts =
        pair_histogram(packing, container, interior.mask, cutoff, sorted.size(), [&](double d) {
            return static_cast<std::size_t>(std::lower_bound(sorted.begin(), sorted.end(), d) -
                                            sorted.begin());
        });
    std::int64_t cumulative = 0;
    for (std::size_t k = 0; k < sorted.size(); ++k) {
        cumulative += counts[k];
        out[order[k]] = static_cast<double>(cumulative) / static_cast<double>(interior.count);
    }
    return out;
}

NeighbourJump neighbour_jump(const PackingView& packing, const Container& container,
                             const Interior& interior, double d, const std::vector<double>& eps) {
    NeighbourJump out;
    out.d = d;
    out.eps = eps;
    std::vector<double> radii;
    for (double e : eps) {
        radii.push_back(std::max(0.0, d - e));
        radii.push_back(d + e);
    }
    const auto n = neighbour_counts(packing, container, interior, radii);
    for (std::size_t k = 0; k < eps.size(); ++k)
        out.jump.push_back(n[2 * k + 1] - n[2 * k]);
    return out;
}

} // namespace dem::engine::analysis
