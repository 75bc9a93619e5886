// Internal helper of engine/analysis: a cell list over sphere centres that visits, for a point,
// every centre within a cutoff, periodic images included (each image once, with its shift).
#pragma once

#include "engine/boundaries.hpp"
#include "engine/vec3.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <vector>

namespace dem::engine::analysis::detail {

// Centres binned into cells of side >= cutoff / sub (sub cells per cutoff). Along a periodic
// axis the grid spans the period [lo, hi) and wraps; along the others it spans the centres'
// bounding box. A neighbour query walks the offsets -sub..sub along each axis; along a periodic
// axis each offset names a distinct unwrapped cell, so every image of a centre within the cutoff
// is visited exactly once, with its own shift (also when the period is shorter than the cutoff).
class CellGrid {
public:
    CellGrid(const std::vector<Vec3>& position, const Domain& domain, double cutoff, int sub = 2)
        : sub_(std::max(1, sub)) {
        const std::size_t n = position.size();
        wrapped_.resize(n);
        Vec3 lo{std::numeric_limits<double>::max(), std::numeric_limits<double>::max(),
                std::numeric_limits<double>::max()};
        Vec3 hi = -lo;
        for (std::size_t i = 0; i < n; ++i) {
            Vec3 x = position[i];
            for (int a = 0; a < 3; ++a) {
                if (domain.periodic[a]) {
                    const double len = domain.hi[a] - domain.lo[a];
                    x[a] -= len * std::floor((x[a] - domain.lo[a]) / len);
                    if (x[a] >= domain.hi[a]) // rounding at the upper edge
                        x[a] = domain.lo[a];
                }
                lo[a] = std::min(lo[a], x[a]);
                hi[a] = std::max(hi[a], x[a]);
            }
            wrapped_[i] = x;
        }
        const double side = cutoff / sub_;
        for (int a = 0; a < 3; ++a) {
            periodic_[a] = domain.periodic[a];
            if (periodic_[a]) {
                lo_[a] = domain.lo[a];
                length_[a] = domain.hi[a] - domain.lo[a];
            } else {
                lo_[a] = n > 0 ? lo[a] : 0.0;
                length_[a] = n > 0 ? hi[a] - lo[a] : 0.0;
            }
            // Cells no smaller than `side`.
            const double cells = side > 0 ? std::floor(length_[a] / side) : 1.0;
            nc_[a] = static_cast<int>(std::clamp(cells, 1.0, 4096.0));
        }
        // Keep the grid's memory bounded (a sparse packing in a huge box): coarser cells are
        // still correct, only slower.
        const std::size_t max_cells = std::max<std::size_t>(4 * n, 1 << 16);
        while (static_cast<std::size_t>(nc_[0]) * static_cast<std::size_t>(nc_[1]) *
                   static_cast<std::size_t>(nc_[2]) >
               max_cells) {
            const int a = nc_[0] >= nc_[1] && nc_[0] >= nc_[2] ? 0 : (nc_[1] >= nc_[2] ? 1 : 2);
            nc_[a] = std::max(1, nc_[a] / 2);
        }
        for (int a = 0; a < 3; ++a)
            inv_side_[a] = length_[a] > 0 ? nc_[a] / length_[a] : 0.0;
        const std::size_t ncell =
            static_cast<std::size_t>(nc_[0]) * static_cast<std::size_t>(nc_[1]) * nc_[2];
        start_.assign(ncell + 1, 0);
        std::vector<std::size_t> cell_of(n);
        for (std::size_t i = 0; i < n; ++i) {
            cell_of[i] = flat(coords(wrapped_[i]));
            ++start_[cell_of[i] + 1];
        }
        for (std::size_t c = 0; c < ncell; ++c)
            start_[c + 1] += start_[c];
        items_.resize(n);
        std::vector<std::uint32_t> fill(start_.begin(), start_.end() - 1);
        for (std::size_t i = 0; i < n; ++i)
            items_[fill[cell_of[i]]++] = static_cast<std::uint32_t>(i);
    }

    // The wrapped centre of sphere i (inside the period along periodic axes).
    const Vec3& wrapped(std::size_t i) const noexcept { return wrapped_[i]; }

    // Calls f(j, x_j) for every sphere j and periodic image whose cell is near sphere i's cell;
    // x_j is the image position (wrapped centre plus shift). The caller tests the distance. The
    // identity (j == i, no shift) is visited too; images of i itself are visited with their
    // shift, so a caller that wants to skip i must compare positions, not only indices.
    template <class F>
    void for_each_near(std::size_t i, F&& f) const {
        std::array<int, 3> c = coords(wrapped_[i]);
        std::array<int, 3> lo{}, hi{};
        for (int a = 0; a < 3; ++a) {
            if (periodic_[a]) {
                lo[a] = c[a] - sub_;
                hi[a] = c[a] + sub_;
            } else {
                lo[a] = std::max(0, c[a] - sub_);
                hi[a] = std::min(nc_[a] - 1, c[a] + sub_);
            }
        }
        for (int cz = lo[2]; cz <= hi[2]; ++cz) {
            int wz = 0;
            double sz = 0;
            wrap(2, cz, wz, sz);
            for (int cy = lo[1]; cy <= hi[1]; ++cy) {
                int wy = 0;
                double sy = 0;
                wrap(1, cy, wy, sy);
                for (int cx = lo[0]; cx <= hi[0]; ++cx) {
                    int wx = 0;
                    double sx = 0;
                    wrap(0, cx, wx, sx);
                    const Vec3 shift{sx, sy, sz};
                    const std::size_t cell = flat({wx, wy, wz});
                    for (std::uint32_t k = start_[cell]; k < start_[cell + 1]; ++k) {
                        const std::uint32_t j = items_[k];
                        f(static_cast<std::size_t>(j), wrapped_[j] + shift);
                    }
                }
            }
        }
    }

private:
    std::array<int, 3> coords(const Vec3& x) const noexcept {
        std::array<int, 3> c{};
        for (int a = 0; a < 3; ++a) {
            const int k = static_cast<int>(std::floor((x[a] - lo_[a]) * inv_side_[a]));
            c[a] = std::clamp(k, 0, nc_[a] - 1);
        }
        return c;
    }
    std::size_t flat(const std::array<int, 3>& c) const noexcept {
        return (static_cast<std::size_t>(c[2]) * nc_[1] + c[1]) * nc_[0] + c[0];
    }
    // Cell index along axis a (possibly outside the grid on a periodic axis) to the stored cell
    // and the image shift.
    void wrap(int a, int c, int& w, double& shift) const noexcept {
        if (!periodic_[a]) {
            w = c;
            shift = 0;
            return;
        }
        const int n = nc_[a];
        const int k = c >= 0 ? c / n : -((-c + n - 1) / n); // floor(c / n)
        w = c - k * n;
        shift = k * length_[a];
    }

    int sub_;
    std::array<bool, 3> periodic_{};
    std::array<double, 3> lo_{}, length_{}, inv_side_{};
    std::array<int, 3> nc_{1, 1, 1};
    std::vector<Vec3> wrapped_;
    std::vector<std::uint32_t> start_, items_;
};

} // namespace dem::engine::analysis::detail
