// Packing fraction of a region with exact sphere-volume accounting at its boundary.
#pragma once

#include "engine/analysis/region.hpp"

#include <cstddef>
#include <vector>

namespace dem::engine::analysis {

struct PackingFraction {
    double fraction = 0;      // sphere_volume / region_volume (0 for an empty region)
    double sphere_volume = 0; // sum over spheres of |sphere ∩ region|
    double region_volume = 0;
    std::size_t n_inside = 0; // spheres wholly inside
    std::size_t n_cut = 0;    // spheres cut by the region's boundary
};

// Volume of the part of a sphere (centre x, radius r) inside the region: whole spheres exactly,
// cut ones by slicing along the region's axis (a cylinder's axis; z for a box) with the exact
// area of each slice (circle-circle lens, or circle-rectangle), integrated by Gauss-Legendre
// quadrature on the pieces between the kinks of the slice area, each piece mapped so that the
// integrand is smooth at its ends (docs/analysis.md): relative error below 1e-9.
double sphere_volume_in(const Vec3& x, double r, const Region& region);

// Over all spheres of the packing (overlaps between spheres are counted twice, as the sum of
// sphere volumes; the overlaps of a relaxed packing are ~1e-5 of the volume).
PackingFraction packing_fraction(const PackingView& packing, const Region& region);

} // namespace dem::engine::analysis
