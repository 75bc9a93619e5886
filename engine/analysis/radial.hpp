// n_t(r) and g(r) (paper Figs. 3 and 4) around the reference spheres of an interior region.
#pragma once

#include "engine/analysis/region.hpp"

#include <cstddef>
#include <vector>

namespace dem::engine::analysis {

struct RadialResult {
    // n_t(r): mean number of sphere centres (any sphere of the packing, reference or not) at a
    // distance 0 < |r_ij| <= r from a reference centre, at r[k] = (k + 1) r_max / bins.
    std::vector<double> r, n_t;
    // g(r) on the bin centres r_centre[k] = (k + 1/2) r_max / bins:
    //   g_k = (counts in (r_k - dr, r_k]) / (n_reference * density * 4/3 pi (r_k^3 - (r_k - dr)^3))
    // so that a Poisson set gives g = 1 and n_t(r_k) - n_t(r_j) = sum_{j < m <= k} g_m 4/3 pi
    // (r_m^3 - r_(m-1)^3) density, the exact discrete form of n_t(r1) - n_t(r0) =
    // int g 4 pi r^2 density dr (paper eq. 3, whose g is our density * g).
    std::vector<double> r_centre, g;
    std::size_t n_reference = 0; // reference spheres (interior.count)
    double density = 0;          // interior.count / interior.volume
};

// n_t and g on `bins` bins over (0, r_max]. Periodic axes come from the container's domain
// (engine::make_domain); every periodic image within r is counted (for r below half the period
// that is the minimum image). With no reference sphere, everything is 0. Throws
// std::invalid_argument for r_max <= 0 or bins < 1.
RadialResult radial_distribution(const PackingView& packing, const Container& container,
                                 const Interior& interior, double r_max, int bins);

// Mean number of centres within each distance of `radii` (any order, each >= 0) from a reference
// centre: n_t at exactly those distances (counts 0 < |r_ij| <= r). 0 with no reference sphere.
std::vector<double> neighbour_counts(const PackingView& packing, const Container& container,
                                     const Interior& interior, const std::vector<double>& radii);

// The jump of n_t across r = d, n_t(d + eps) - n_t(d - eps), for each eps: the paper reads the
// contact number off it (Fig. 3).
struct NeighbourJump {
    double d = 1;
    std::vector<double> eps, jump;
};
NeighbourJump neighbour_jump(const PackingView& packing, const Container& container,
                             const Interior& interior, double d = 1.0,
                             const std::vector<double>& eps = {0.001, 0.005, 0.01, 0.02});

} // namespace dem::engine::analysis
