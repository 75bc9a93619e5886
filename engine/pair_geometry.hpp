// The first half of the pair loop: for a block of pairs, the overlap, the unit normal and the
// relative velocity at the contact point, from the two spheres' positions, velocities, spins and
// radii. Written to block arrays (in L1) that the contact law then reads contiguously.
//
// Two implementations with the same operations in the same order (the same bits): a portable
// loop that the compiler vectorises with gathers (for each vector path, engine/kernels.cpp), and
// for the AVX-512 path one that loads each sphere's three coordinates at once (a masked load)
// and transposes eight pairs' loads in registers. The gathers (20 per 8 pairs) are the largest cost
// of the portable loop; the loads and shuffles that replace them are cheaper.
#pragma once

#include "engine/avx512.hpp"
#include "engine/vec3.hpp"

#include <cmath>
#include <cstddef>
#include <cstdint>

namespace dem::engine {

constexpr std::ptrdiff_t pair_block_size = 512;

// What the geometry reads: per sphere 3 doubles of position, velocity and spin, a radius; per
// pair the two local indices and (hertzian damping only) the effective mass.
struct PairGeometryInputs {
    const double* x;
    const double* v;
    const double* w;
    const double* rad;
    const double* m_eff;
    const std::uint32_t* first;
    const std::uint32_t* second;
};

// Per pair of the block: unit normal n (from second to first), overlap xi (0 when apart), 1 for a
// pair in contact, effective mass (0 without hertzian damping), and the relative velocity
// v_i - v_j - (R_i w_i + R_j w_j) x n.
struct alignas(64) PairGeometry {
    double nx[pair_block_size], ny[pair_block_size], nz[pair_block_size];
    double xi[pair_block_size], touch[pair_block_size], m_eff[pair_block_size];
    double vx[pair_block_size], vy[pair_block_size], vz[pair_block_size];
};

// Pairs [k0 + q0, k0 + len) into entries [q0, len) of g.
template <bool hertzian>
inline void pair_geometry_portable(const PairGeometryInputs& in, std::ptrdiff_t k0,
                                   std::ptrdiff_t q0, std::ptrdiff_t len,
                                   PairGeometry& g) noexcept {
    const double* __restrict x = in.x;
    const double* __restrict v = in.v;
    const double* __restrict w = in.w;
    const double* __restrict rad = in.rad;
    const double* __restrict m_eff = in.m_eff;
    const std::uint32_t* __restrict first = in.first;
    const std::uint32_t* __restrict second = in.second;
    double* __restrict gnx = g.nx;
    double* __restrict gny = g.ny;
    double* __restrict gnz = g.nz;
    double* __restrict gxi = g.xi;
    double* __restrict gtouch = g.touch;
    double* __restrict gm = g.m_eff;
    double* __restrict gvx = g.vx;
    double* __restrict gvy = g.vy;
    double* __restrict gvz = g.vz;
#pragma GCC ivdep
    for (std::ptrdiff_t q = q0; q < len; ++q) {
        const std::ptrdiff_t k = k0 + q;
        const int a = static_cast<int>(first[k]), b = static_cast<int>(second[k]);
        const int i = 3 * a, j = 3 * b;
        const Vec3 d{x[i] - x[j], x[i + 1] - x[j + 1], x[i + 2] - x[j + 2]};
        const double r2 = norm2(d);
        const double ri = rad[a], rj = rad[b];
        const double sum_r = ri + rj;
        const bool touching = r2 < sum_r * sum_r;
        const double r = std::sqrt(r2);
        const Vec3 n = (1.0 / r) * d;
        gxi[q] = touching ? sum_r - r : 0.0;
        gtouch[q] = touching ? 1.0 : 0.0;
        if constexpr (hertzian)
            gm[q] = m_eff[k];
        else
            gm[q] = 0;
        const Vec3 wi{w[i], w[i + 1], w[i + 2]}, wj{w[j], w[j + 1], w[j + 2]};
        const Vec3 v_rel = Vec3{v[i] - v[j], v[i + 1] - v[j + 1], v[i + 2] - v[j + 2]} -
                           cross(ri * wi + rj * wj, n);
        gnx[q] = n.x;
        gny[q] = n.y;
        gnz[q] = n.z;
        gvx[q] = v_rel.x;
        gvy[q] = v_rel.y;
        gvz[q] = v_rel.z;
    }
}

#ifdef DEM_AVX512
namespace detail {

// Eight rows {a, b, c, 0, ...} (one sphere's vector each, in the low lanes) into three
// registers of eight lanes.
DEM_AVX512_TARGET inline void transpose_rows(const __m512d* r, __m512d& a, __m512d& b,
                                             __m512d& c) noexcept {
    constexpr int low_halves = 0x44; // lanes 0-3 of the first operand, then lanes 0-3 of the second
    const __m512d t0 = _mm512_shuffle_f64x2(r[0], r[4], low_halves); // a0 b0 c0 . a4 b4 c4 .
    const __m512d t1 = _mm512_shuffle_f64x2(r[1], r[5], low_halves);
    const __m512d t2 = _mm512_shuffle_f64x2(r[2], r[6], low_halves);
    const __m512d t3 = _mm512_shuffle_f64x2(r[3], r[7], low_halves);
    const __m512d u0 = _mm512_unpacklo_pd(t0, t1); // a0 a1 c0 c1 a4 a5 c4 c5
    const __m512d u1 = _mm512_unpackhi_pd(t0, t1); // b0 b1 .  .  b4 b5 .  .
    const __m512d u2 = _mm512_unpacklo_pd(t2, t3); // a2 a3 c2 c3 a6 a7 c6 c7
    const __m512d u3 = _mm512_unpackhi_pd(t2, t3); // b2 b3 .  .  b6 b7 .  .
    const __m512i lo = _mm512_setr_epi64(0, 1, 8, 9, 4, 5, 12, 13);
    const __m512i hi = _mm512_setr_epi64(2, 3, 10, 11, 6, 7, 14, 15);
    a = _mm512_permutex2var_pd(u0, lo, u2);
    b = _mm512_permutex2var_pd(u1, lo, u3);
    c = _mm512_permutex2var_pd(u0, hi, u2);
}

// The three coordinates of eight spheres from a 3-per-sphere array (masked loads: nothing past
// the sphere's three doubles is read).
DEM_AVX512_TARGET inline void load_vec3s(const double* base, const int* index, __m512d& a,
                                         __m512d& b, __m512d& c) noexcept {
    __m512d rows[8];
    for (int l = 0; l < 8; ++l)
        rows[l] = _mm512_maskz_loadu_pd(0x7, base + 3 * static_cast<std::ptrdiff_t>(index[l]));
    transpose_rows(rows, a, b, c);
}

// Four rows {a, b, c, 0} (one sphere's vector each) into three registers of four lanes.
DEM_AVX2_TARGET inline void transpose_rows4(const __m256d* r, __m256d& a, __m256d& b,
                                            __m256d& c) noexcept {
    const __m256d t0 = _mm256_unpacklo_pd(r[0], r[1]); // a0 a1 c0 c1
    const __m256d t1 = _mm256_unpackhi_pd(r[0], r[1]); // b0 b1 .  .
    const __m256d t2 = _mm256_unpacklo_pd(r[2], r[3]); // a2 a3 c2 c3
    const __m256d t3 = _mm256_unpackhi_pd(r[2], r[3]); // b2 b3 .  .
    a = _mm256_permute2f128_pd(t0, t2, 0x20);
    b = _mm256_permute2f128_pd(t1, t3, 0x20);
    c = _mm256_permute2f128_pd(t0, t2, 0x31);
}

// The three coordinates of four spheres (masked loads: nothing past a sphere's three doubles).
DEM_AVX2_TARGET inline void load_vec3s4(const double* base, const int* index, __m256d& a,
                                        __m256d& b, __m256d& c) noexcept {
    const __m256i three = _mm256_setr_epi64x(-1, -1, -1, 0);
    __m256d rows[4];
    for (int l = 0; l < 4; ++l)
        rows[l] = _mm256_maskload_pd(base + 3 * static_cast<std::ptrdiff_t>(index[l]), three);
    transpose_rows4(rows, a, b, c);
}

} // namespace detail

// Pairs [k0, k0 + 4 * (len / 4)) with AVX2, four a pass, the rest with the portable loop: the
// portable loop's operations in its order, as the AVX-512 version below.
template <bool hertzian>
DEM_AVX2_TARGET inline void pair_geometry_avx2(const PairGeometryInputs& in, std::ptrdiff_t k0,
                                               std::ptrdiff_t len, PairGeometry& g) noexcept {
    const std::ptrdiff_t vector_end = len - len % 4;
    const __m256d one = _mm256_set1_pd(1.0);
    for (std::ptrdiff_t q = 0; q < vector_end; q += 4) {
        const std::ptrdiff_t k = k0 + q;
        int ia[4], ib[4];
        for (int l = 0; l < 4; ++l) {
            ia[l] = static_cast<int>(in.first[k + l]);
            ib[l] = static_cast<int>(in.second[k + l]);
        }
        __m256d xa, ya, za, xb, yb, zb;
        detail::load_vec3s4(in.x, ia, xa, ya, za);
        detail::load_vec3s4(in.x, ib, xb, yb, zb);
        const __m256d dx = _mm256_sub_pd(xa, xb), dy = _mm256_sub_pd(ya, yb),
                      dz = _mm256_sub_pd(za, zb);
        const __m256d r2 = _mm256_add_pd(
            _mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy)), _mm256_mul_pd(dz, dz));
        const __m256d ri =
            _mm256_setr_pd(in.rad[ia[0]], in.rad[ia[1]], in.rad[ia[2]], in.rad[ia[3]]);
        const __m256d rj =
            _mm256_setr_pd(in.rad[ib[0]], in.rad[ib[1]], in.rad[ib[2]], in.rad[ib[3]]);
        const __m256d sum_r = _mm256_add_pd(ri, rj);
        const __m256d touching = _mm256_cmp_pd(r2, _mm256_mul_pd(sum_r, sum_r), _CMP_LT_OQ);
        const __m256d r = _mm256_sqrt_pd(r2);
        const __m256d inv_r = _mm256_div_pd(one, r);
        const __m256d nx = _mm256_mul_pd(inv_r, dx), ny = _mm256_mul_pd(inv_r, dy),
                      nz = _mm256_mul_pd(inv_r, dz);
        _mm256_store_pd(g.xi + q, _mm256_and_pd(touching, _mm256_sub_pd(sum_r, r)));
        _mm256_store_pd(g.touch + q, _mm256_and_pd(touching, one));
        if constexpr (hertzian)
            _mm256_store_pd(g.m_eff + q, _mm256_loadu_pd(in.m_eff + k));
        else
            _mm256_store_pd(g.m_eff + q, _mm256_setzero_pd());
        __m256d wxa, wya, wza, wxb, wyb, wzb;
        detail::load_vec3s4(in.w, ia, wxa, wya, wza);
        detail::load_vec3s4(in.w, ib, wxb, wyb, wzb);
        const __m256d sx = _mm256_add_pd(_mm256_mul_pd(ri, wxa), _mm256_mul_pd(rj, wxb));
        const __m256d sy = _mm256_add_pd(_mm256_mul_pd(ri, wya), _mm256_mul_pd(rj, wyb));
        const __m256d sz = _mm256_add_pd(_mm256_mul_pd(ri, wza), _mm256_mul_pd(rj, wzb));
        const __m256d cx = _mm256_sub_pd(_mm256_mul_pd(sy, nz), _mm256_mul_pd(sz, ny));
        const __m256d cy = _mm256_sub_pd(_mm256_mul_pd(sz, nx), _mm256_mul_pd(sx, nz));
        const __m256d cz = _mm256_sub_pd(_mm256_mul_pd(sx, ny), _mm256_mul_pd(sy, nx));
        __m256d vxa, vya, vza, vxb, vyb, vzb;
        detail::load_vec3s4(in.v, ia, vxa, vya, vza);
        detail::load_vec3s4(in.v, ib, vxb, vyb, vzb);
        _mm256_store_pd(g.nx + q, nx);
        _mm256_store_pd(g.ny + q, ny);
        _mm256_store_pd(g.nz + q, nz);
        _mm256_store_pd(g.vx + q, _mm256_sub_pd(_mm256_sub_pd(vxa, vxb), cx));
        _mm256_store_pd(g.vy + q, _mm256_sub_pd(_mm256_sub_pd(vya, vyb), cy));
        _mm256_store_pd(g.vz + q, _mm256_sub_pd(_mm256_sub_pd(vza, vzb), cz));
    }
    pair_geometry_portable<hertzian>(in, k0, vector_end, len, g);
}

// Pairs [k0, k0 + 8 * (len / 8)) with AVX-512, the rest with the portable loop. Each operation is
// the portable loop's, in its order (no fused multiply-add: the build has -ffp-contract=off and
// the intrinsics are separate multiplies and adds).
template <bool hertzian>
DEM_AVX512_TARGET inline void pair_geometry_avx512(const PairGeometryInputs& in, std::ptrdiff_t k0,
                                                   std::ptrdiff_t len, PairGeometry& g) noexcept {
    const std::ptrdiff_t vector_end = len - len % 8;
    const __m512d one = _mm512_set1_pd(1.0), zero = _mm512_setzero_pd();
    for (std::ptrdiff_t q = 0; q < vector_end; q += 8) {
        const std::ptrdiff_t k = k0 + q;
        // The pairs' indices twice from memory (L1): as eight ints for the rows' loads and as a
        // vector for the radii's gathers, not stored as a vector and read back as ints: the
        // narrow reads of a wide store stall.
        int ia[8], ib[8];
        for (int l = 0; l < 8; ++l) {
            ia[l] = static_cast<int>(in.first[k + l]);
            ib[l] = static_cast<int>(in.second[k + l]);
        }
        const __m256i va = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(in.first + k));
        const __m256i vb = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(in.second + k));
        __m512d xa, ya, za, xb, yb, zb;
        detail::load_vec3s(in.x, ia, xa, ya, za);
        detail::load_vec3s(in.x, ib, xb, yb, zb);
        const __m512d dx = _mm512_sub_pd(xa, xb), dy = _mm512_sub_pd(ya, yb),
                      dz = _mm512_sub_pd(za, zb);
        const __m512d r2 = _mm512_add_pd(
            _mm512_add_pd(_mm512_mul_pd(dx, dx), _mm512_mul_pd(dy, dy)), _mm512_mul_pd(dz, dz));
        const __m512d ri = _mm512_i32gather_pd(va, in.rad, 8);
        const __m512d rj = _mm512_i32gather_pd(vb, in.rad, 8);
        const __m512d sum_r = _mm512_add_pd(ri, rj);
        const __mmask8 touching = _mm512_cmp_pd_mask(r2, _mm512_mul_pd(sum_r, sum_r), _CMP_LT_OQ);
        const __m512d r = _mm512_sqrt_pd(r2);
        const __m512d inv_r = _mm512_div_pd(one, r);
        const __m512d nx = _mm512_mul_pd(inv_r, dx), ny = _mm512_mul_pd(inv_r, dy),
                      nz = _mm512_mul_pd(inv_r, dz);
        _mm512_store_pd(g.xi + q, _mm512_mask_sub_pd(zero, touching, sum_r, r));
        _mm512_store_pd(g.touch + q, _mm512_mask_mov_pd(zero, touching, one));
        if constexpr (hertzian)
            _mm512_store_pd(g.m_eff + q, _mm512_loadu_pd(in.m_eff + k));
        else
            _mm512_store_pd(g.m_eff + q, zero);
        // s = R_i w_i + R_j w_j, then v_rel = (v_i - v_j) - s x n.
        __m512d wxa, wya, wza, wxb, wyb, wzb;
        detail::load_vec3s(in.w, ia, wxa, wya, wza);
        detail::load_vec3s(in.w, ib, wxb, wyb, wzb);
        const __m512d sx = _mm512_add_pd(_mm512_mul_pd(ri, wxa), _mm512_mul_pd(rj, wxb));
        const __m512d sy = _mm512_add_pd(_mm512_mul_pd(ri, wya), _mm512_mul_pd(rj, wyb));
        const __m512d sz = _mm512_add_pd(_mm512_mul_pd(ri, wza), _mm512_mul_pd(rj, wzb));
        const __m512d cx = _mm512_sub_pd(_mm512_mul_pd(sy, nz), _mm512_mul_pd(sz, ny));
        const __m512d cy = _mm512_sub_pd(_mm512_mul_pd(sz, nx), _mm512_mul_pd(sx, nz));
        const __m512d cz = _mm512_sub_pd(_mm512_mul_pd(sx, ny), _mm512_mul_pd(sy, nx));
        __m512d vxa, vya, vza, vxb, vyb, vzb;
        detail::load_vec3s(in.v, ia, vxa, vya, vza);
        detail::load_vec3s(in.v, ib, vxb, vyb, vzb);
        _mm512_store_pd(g.nx + q, nx);
        _mm512_store_pd(g.ny + q, ny);
        _mm512_store_pd(g.nz + q, nz);
        _mm512_store_pd(g.vx + q, _mm512_sub_pd(_mm512_sub_pd(vxa, vxb), cx));
        _mm512_store_pd(g.vy + q, _mm512_sub_pd(_mm512_sub_pd(vya, vyb), cy));
        _mm512_store_pd(g.vz + q, _mm512_sub_pd(_mm512_sub_pd(vza, vzb), cz));
    }
    pair_geometry_portable<hertzian>(in, k0, vector_end, len, g);
}
#endif

} // namespace dem::engine
