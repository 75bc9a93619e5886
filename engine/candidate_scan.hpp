// The inner loop of the neighbour search: one row of candidate spheres (contiguous in the cell
// order of the build) tested against a searching sphere, the partners' indices appended in row
// order.
//
// Two implementations with the same tests in the same order (the same list): a portable loop
// without a branch per candidate (the accept test holds for about one candidate in eight, which
// no predictor guesses), and for the AVX-512 path one that tests eight candidates at once and
// packs the partners with a compress. engine/kernels.hpp picks one for the vector path in use. The
// search is the largest part of a rebuild: a mobile sphere tests dozens of candidates in its 27
// cells.
#pragma once

#include "engine/avx512.hpp"

#include <cstddef>
#include <cstdint>

namespace dem::engine {

// The candidates in cell order: centre, radius, the key of the pair rule (a candidate pairs
// with a searching sphere of larger key only), and its local index.
struct CandidateRows {
    const double* x;
    const double* y;
    const double* z;
    const double* radius;
    const std::int32_t* key;
    const std::uint32_t* item;
};

// How far past the partners appended the scan may write: the vector path stores whole vectors
// of indices (the entries past the partners are garbage, overwritten by the next append).
constexpr std::size_t candidate_scan_slack = 8;

// Candidates [begin, end) that pair with the sphere at (px, py, pz) of key `key`: key[s] < key and
// the centres closer than reach + radius[s] (reach: the sphere's radius plus the skin). Their
// items go to out[used...]; returns the new used. out needs room for end - begin +
// candidate_scan_slack entries from used.
inline std::size_t scan_candidates_portable(const CandidateRows& c, std::uint32_t begin,
                                            std::uint32_t end, double px, double py, double pz,
                                            double reach, std::int32_t key, std::uint32_t* out,
                                            std::size_t used) noexcept {
    const double* __restrict bx = c.x;
    const double* __restrict by = c.y;
    const double* __restrict bz = c.z;
    const double* __restrict br = c.radius;
    const std::int32_t* __restrict bk = c.key;
    const std::uint32_t* __restrict items = c.item;
    std::uint32_t* __restrict o = out;
    for (std::uint32_t s = begin; s < end; ++s) {
        const double dx = px - bx[s], dy = py - by[s], dz = pz - bz[s];
        const double cut = reach + br[s];
        const bool partner = (bk[s] < key) & (dx * dx + dy * dy + dz * dz < cut * cut);
        o[used] = items[s]; // written always, kept only for a partner
        used += partner;
    }
    return used;
}

#ifdef DEM_AVX512
// Eight candidates a pass (masked loads for a row's tail), the portable loop's arithmetic in its
// order (no fused multiply-add), partners packed in order by a register compress and stored as
// one vector (the compress into memory is microcoded and slow on AMD cores).
DEM_AVX512_TARGET inline std::size_t
scan_candidates_avx512(const CandidateRows& c, std::uint32_t begin, std::uint32_t end, double px,
                       double py, double pz, double reach, std::int32_t key, std::uint32_t* out,
                       std::size_t used) noexcept {
    const __m512d vx = _mm512_set1_pd(px), vy = _mm512_set1_pd(py), vz = _mm512_set1_pd(pz);
    const __m512d vreach = _mm512_set1_pd(reach);
    const __m256i vkey = _mm256_set1_epi32(key);
    for (std::uint32_t s = begin; s < end; s += 8) {
        const std::uint32_t left = end - s;
        const __mmask8 lanes = left >= 8 ? __mmask8{0xff} : static_cast<__mmask8>((1u << left) - 1);
        const __m512d dx = _mm512_sub_pd(vx, _mm512_maskz_loadu_pd(lanes, c.x + s));
        const __m512d dy = _mm512_sub_pd(vy, _mm512_maskz_loadu_pd(lanes, c.y + s));
        const __m512d dz = _mm512_sub_pd(vz, _mm512_maskz_loadu_pd(lanes, c.z + s));
        const __m512d cut = _mm512_add_pd(vreach, _mm512_maskz_loadu_pd(lanes, c.radius + s));
        const __m512d r2 = _mm512_add_pd(
            _mm512_add_pd(_mm512_mul_pd(dx, dx), _mm512_mul_pd(dy, dy)), _mm512_mul_pd(dz, dz));
        const __mmask8 close =
            _mm512_mask_cmp_pd_mask(lanes, r2, _mm512_mul_pd(cut, cut), _CMP_LT_OQ);
        const __mmask8 below =
            _mm256_mask_cmplt_epi32_mask(lanes, _mm256_maskz_loadu_epi32(lanes, c.key + s), vkey);
        const __mmask8 partners = close & below;
        const __m256i items = _mm256_maskz_loadu_epi32(lanes, c.item + s);
        _mm256_storeu_si256(reinterpret_cast<__m256i*>(out + used),
                            _mm256_maskz_compress_epi32(partners, items));
        used += static_cast<std::size_t>(__builtin_popcount(partners));
    }
    return used;
}
#endif

} // namespace dem::engine
