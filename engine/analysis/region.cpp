#include "engine/analysis/region.hpp"

#include "engine/observables.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <stdexcept>
#include <string>

namespace dem::engine::analysis {

void check_view(const PackingView& packing, const char* what) {
    const std::size_t n = packing.position.size();
    if (packing.radius.size() != n || (!packing.fixed.empty() && packing.fixed.size() != n))
        throw std::invalid_argument(std::string(what) + ": " + std::to_string(n) +
                                    " positions but " + std::to_string(packing.radius.size()) +
                                    " radii and " + std::to_string(packing.fixed.size()) +
                                    " fixed flags");
}

double region_volume(const Region& region) {
    if (const auto* c = std::get_if<CylinderRegion>(&region)) {
        if (!(c->radius > 0) || !(c->hi > c->lo))
            return 0;
        return std::numbers::pi * c->radius * c->radius * (c->hi - c->lo);
    }
    const auto& b = std::get<BoxRegion>(region);
    double v = 1;
    for (int a = 0; a < 3; ++a) {
        if (!(b.hi[a] > b.lo[a]))
            return 0;
        v *= b.hi[a] - b.lo[a];
    }
    return v;
}

std::vector<std::uint8_t> region_mask(const std::vector<Vec3>& position, const Region& region) {
    std::vector<std::uint8_t> mask(position.size(), 0);
    if (const auto* c = std::get_if<CylinderRegion>(&region)) {
        const double r2 = c->radius * c->radius;
        for (std::size_t i = 0; i < position.size(); ++i) {
            Vec3 rho = position[i] - c->center;
            rho[c->axis] = 0;
            const double h = position[i][c->axis];
            mask[i] = c->radius > 0 && norm2(rho) < r2 && h >= c->lo && h < c->hi ? 1 : 0;
        }
        return mask;
    }
    const auto& b = std::get<BoxRegion>(region);
    for (std::size_t i = 0; i < position.size(); ++i) {
        bool in = true;
        for (int a = 0; a < 3; ++a)
            if (b.periodic[a])
                in = in && b.hi[a] > b.lo[a];
            else
                in = in && position[i][a] >= b.lo[a] && position[i][a] < b.hi[a];
        mask[i] = in ? 1 : 0;
    }
    return mask;
}

Region interior_region(const PackingView& packing, const Container& container, double margin,
                       const Vec3& gravity) {
    check_view(packing, "interior_region");
    const std::vector<Vec3>& x = packing.position;
    if (const auto* cyl = std::get_if<CylinderContainer>(&container)) {
        CylinderRegion r;
        r.axis = cyl->axis;
        r.center = cyl->center;
        r.center[cyl->axis] = 0;
        r.radius = cyl->radius - margin;
        double top = -std::numeric_limits<double>::infinity();
        for (const Vec3& p : x)
            top = std::max(top, p[cyl->axis]);
        if (cyl->top)
            top = std::min(top, *cyl->top);
        r.lo = cyl->bottom + margin;
        r.hi = x.empty() ? r.lo : top - margin;
        return r;
    }
    const auto& box = std::get<BoxContainer>(container);
    BoxRegion r;
    r.periodic = box.periodic;
    r.lo = box.lo;
    r.hi = box.hi;
    const bool has_gravity = norm(gravity) > 0;
    const Vec3 up = up_direction(gravity);
    for (int a = 0; a < 3; ++a) {
        if (box.periodic[a])
            continue;
        double lo = box.lo[a], hi = box.hi[a];
        if (has_gravity && !x.empty() && std::abs(up[a]) > 0.5) {
            // The free surface: the highest centre along -gravity, when inside the box.
            if (up[a] > 0) {
                double top = -std::numeric_limits<double>::infinity();
                for (const Vec3& p : x)
                    top = std::max(top, p[a]);
                hi = std::min(hi, top);
            } else {
                double top = std::numeric_limits<double>::infinity();
                for (const Vec3& p : x)
                    top = std::min(top, p[a]);
                lo = std::max(lo, top);
            }
        }
        r.lo[a] = lo + margin;
        r.hi[a] = hi - margin;
    }
    return r;
}

Interior interior(const PackingView& packing, const Region& region) {
    check_view(packing, "interior");
    Interior in;
    in.region = region;
    in.volume = region_volume(region);
    in.mask = region_mask(packing.position, region);
    if (in.volume == 0)
        std::fill(in.mask.begin(), in.mask.end(), std::uint8_t{0});
    in.count = static_cast<std::size_t>(std::count(in.mask.begin(), in.mask.end(), 1));
    return in;
}

Interior interior(const PackingView& packing, const Container& container, double margin,
                  const Vec3& gravity) {
    return interior(packing, interior_region(packing, container, margin, gravity));
}

std::vector<std::uint8_t> interior_mask(const PackingView& packing, const Container& container,
                                        double margin, const Vec3& gravity) {
    return interior(packing, container, margin, gravity).mask;
}

} // namespace dem::engine::analysis
