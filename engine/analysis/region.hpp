// Analysis of a sphere packing (docs/analysis.md): the plain-data input view, the analysis
// regions and the interior region that keeps walls and the free top surface from biasing counts.
//
// All functions of engine/analysis are pure: plain data in, plain data out, no I/O, no globals.
// Lengths are in whatever unit the positions use (reduced units: d = 1).
#pragma once

#include "engine/setup.hpp"
#include "engine/vec3.hpp"

#include <array>
#include <cstddef>
#include <cstdint>
#include <variant>
#include <vector>

namespace dem::engine::analysis {

// A packing: centres, radii and the fixed flags (1: fixed). `fixed` may be empty (all mobile).
// The view only refers to the caller's vectors; they must outlive it.
struct PackingView {
    const std::vector<Vec3>& position;
    const std::vector<double>& radius;
    const std::vector<std::uint8_t>& fixed;

    std::size_t size() const noexcept { return position.size(); }
    bool is_fixed(std::size_t i) const noexcept { return !fixed.empty() && fixed[i] != 0; }
};

// Throws std::invalid_argument unless radius has one entry per position and fixed is empty or
// has one too (`what` names the caller in the message). Every analysis checks its view so.
void check_view(const PackingView& packing, const char* what);

// Cylinder along `axis` through `center` (its axis coordinate is ignored): points with distance
// from the axis < radius and lo <= axis coordinate < hi.
struct CylinderRegion {
    int axis = 2;
    Vec3 center;
    double radius = 0;
    double lo = 0, hi = 0;
};

// Axis-aligned box lo <= x < hi. Along a periodic axis the region is the whole period: every
// point is inside and the sphere volume is not clipped there (the images fill the period).
struct BoxRegion {
    Vec3 lo, hi;
    std::array<bool, 3> periodic{false, false, false};
};

using Region = std::variant<CylinderRegion, BoxRegion>;

// The reference spheres of an analysis: the region, its volume, and which centres lie in it.
struct Interior {
    Region region;
    double volume = 0;              // of the region (0 when it is empty)
    std::vector<std::uint8_t> mask; // 1: centre inside the region
    std::size_t count = 0;          // spheres with mask 1
};

// Volume of a region; 0 when it is empty (hi <= lo, radius <= 0).
double region_volume(const Region& region);

// 1 for each centre inside the region (periodic box axes: always inside).
std::vector<std::uint8_t> region_mask(const std::vector<Vec3>& position, const Region& region);

// The interior region of a container: the container shrunk by `margin` from the side wall, the
// bottom and the free top surface, whose height is the highest sphere centre (top = max centre
// height - margin; a lid, when lower than that surface, is used instead).
//  - Cylinder: radius R - margin, lo = bottom + margin, hi = min(top lid, highest centre) -
//    margin along the cylinder axis (the open top is taken to be at +axis).
//  - Box: margin from the faces of the non-periodic axes; on the gravity axis the face gravity
//    points away from is replaced by the highest centre (when that lies inside the box).
//    Periodic axes keep the whole period, so a fully periodic box is its own interior.
// `gravity` only matters for boxes (no free surface when it is zero).
Region interior_region(const PackingView& packing, const Container& container, double margin,
                       const Vec3& gravity = Vec3{0, 0, -1});

// interior_region plus the mask, the count and the volume.
Interior interior(const PackingView& packing, const Container& container, double margin,
                  const Vec3& gravity = Vec3{0, 0, -1});
// The same for a region given explicitly.
Interior interior(const PackingView& packing, const Region& region);

// Just the mask of interior_region.
std::vector<std::uint8_t> interior_mask(const PackingView& packing, const Container& container,
                                        double margin, const Vec3& gravity = Vec3{0, 0, -1});

} // namespace dem::engine::analysis
