// The inner loop of the neighbour search: one row of candidate spheres (contiguous in the cell
// order of the build) tested against a searching sphere, the partners' indices appended in row
// order.
//
// Three implementations with the same tests in the same order (the same list): a portable loop
// without a branch per candidate (the accept test holds for about one candidate in eight, which
// no predictor guesses), for the AVX2 path one that tests four candidates at once and packs the
// partners with a table of byte shuffles, and for the AVX-512 path one that tests eight at once
// and packs them with a compress. engine/kernels.hpp picks one for the vector path in use. The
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
namespace detail {

// For each 4-bit mask of partners, the byte shuffle that packs those lanes' 32-bit items to the
// front in order (0x80: a zero byte).
struct LeftPack4 {
    alignas(16) std::uint8_t shuffle[16][16];
    constexpr LeftPack4() : shuffle{} {
        for (int m = 0; m < 16; ++m) {
            int to = 0;
            for (int lane = 0; lane < 4; ++lane)
                if ((m >> lane) & 1) {
                    for (int b = 0; b < 4; ++b)
                        shuffle[m][4 * to + b] = static_cast<std::uint8_t>(4 * lane + b);
                    ++to;
                }
            for (int b = 4 * to; b < 16; ++b)
                shuffle[m][b] = 0x80;
        }
    }
};
inline constexpr LeftPack4 left_pack4{};

} // namespace detail

// Four candidates a pass with AVX2, the portable loop's arithmetic in its order, the partners
// packed by a byte shuffle from a table (AVX2 has no compress) and stored as one 16-byte vector;
// a row's last candidates (fewer than four) by the portable loop.
DEM_AVX2_TARGET inline std::size_t scan_candidates_avx2(const CandidateRows& c, std::uint32_t begin,
                                                        std::uint32_t end, double px, double py,
                                                        double pz, double reach, std::int32_t key,
                                                        std::uint32_t* out,
                                                        std::size_t used) noexcept {
    const __m256d vx = _mm256_set1_pd(px), vy = _mm256_set1_pd(py), vz = _mm256_set1_pd(pz);
    const __m256d vreach = _mm256_set1_pd(reach);
    const __m128i vkey = _mm_set1_epi32(key);
    std::uint32_t s = begin;
    for (; s + 4 <= end; s += 4) {
        const __m256d dx = _mm256_sub_pd(vx, _mm256_loadu_pd(c.x + s));
        const __m256d dy = _mm256_sub_pd(vy, _mm256_loadu_pd(c.y + s));
        const __m256d dz = _mm256_sub_pd(vz, _mm256_loadu_pd(c.z + s));
        const __m256d cut = _mm256_add_pd(vreach, _mm256_loadu_pd(c.radius + s));
        const __m256d r2 = _mm256_add_pd(
            _mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy)), _mm256_mul_pd(dz, dz));
        const int close =
            _mm256_movemask_pd(_mm256_cmp_pd(r2, _mm256_mul_pd(cut, cut), _CMP_LT_OQ));
        const __m128i keys = _mm_loadu_si128(reinterpret_cast<const __m128i*>(c.key + s));
        const int below = _mm_movemask_ps(_mm_castsi128_ps(_mm_cmplt_epi32(keys, vkey)));
        const int partners = close & below;
        const __m128i items = _mm_loadu_si128(reinterpret_cast<const __m128i*>(c.item + s));
        const __m128i order =
            _mm_load_si128(reinterpret_cast<const __m128i*>(detail::left_pack4.shuffle[partners]));
        _mm_storeu_si128(reinterpret_cast<__m128i*>(out + used), _mm_shuffle_epi8(items, order));
        used += static_cast<std::size_t>(__builtin_popcount(static_cast<unsigned>(partners)));
    }
    return scan_candidates_portable(c, s, end, px, py, pz, reach, key, out, used);
}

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
