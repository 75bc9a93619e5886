// The pair loop's kernel: one block of pairs through the contact law (engine/contact_law.hpp),
// from the spheres' data to the block's forces and torques. Called by the force computation
// (engine/force_loop.cpp) for each block of its ranges.
#pragma once

#include "engine/contact_law.hpp"
#include "engine/pair_geometry.hpp"

#include <algorithm>
#include <cstddef>
#include <type_traits>

namespace dem::engine {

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
// read: an evaluation of the current state that changes nothing. geometry: whose loads compute the
// geometry (the hand-written AVX2 or AVX-512 ones need a function of that target to call them).
enum class GeometryPath { portable, avx2, avx512 };
template <bool hertzian, bool advance_springs, GeometryPath geometry = GeometryPath::portable>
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
#ifdef DEM_AVX512
    if constexpr (geometry == GeometryPath::avx512)
        pair_geometry_avx512<hertzian>(L.in, k0, len, geo);
    else if constexpr (geometry == GeometryPath::avx2)
        pair_geometry_avx2<hertzian>(L.in, k0, len, geo);
    else
#endif
        pair_geometry_portable<hertzian>(L.in, k0, 0, len, geo);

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
            // The geometry wrote entries [0, len); the analyzer loses that count through len % 8.
            const bool touching =
                gtouch[q] != 0; // NOLINT(clang-analyzer-core.UndefinedBinaryOperatorResult)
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

} // namespace dem::engine
