// Each vector path's kernels. This file is compiled for the baseline target; the AVX2 and AVX-512
// kernels are functions of their own target that inline (flatten) everything they call, so that
// the inline functions and templates they use run with the path's instructions inside them, and
// nothing compiled for a wider target is left out of line for another path to link by mistake.
#include "engine/kernels.hpp"

namespace dem::engine {

namespace {

// One path's kernels and their table: `attributes` their target (none: the build's), `geometry`
// whose loads compute the pairs' geometry, `scan` its candidate scan. (An attribute list cannot be
// parenthesised.)
// NOLINTBEGIN(bugprone-macro-parentheses)
#define DEM_PATH_KERNELS(path, attributes, geometry, scan)                                         \
    template <bool hertzian>                                                                       \
    attributes double step_##path(const ContactParams& cp, double dt, const PairLoop<double>& L,   \
                                  std::ptrdiff_t k0, std::ptrdiff_t k1,                            \
                                  BlockResults& out) noexcept {                                    \
        return pair_block<hertzian, true, geometry>(cp, dt, L, k0, k1, out);                       \
    }                                                                                              \
    template <bool hertzian>                                                                       \
    attributes double eval_##path(const ContactParams& cp, double dt,                              \
                                  const PairLoop<const double>& L, std::ptrdiff_t k0,              \
                                  std::ptrdiff_t k1, BlockResults& out) noexcept {                 \
        return pair_block<hertzian, false, geometry>(cp, dt, L, k0, k1, out);                      \
    }                                                                                              \
    attributes std::size_t scan_##path(const CandidateRows& c, std::uint32_t begin,                \
                                       std::uint32_t end, double px, double py, double pz,         \
                                       double reach, std::int32_t key, std::uint32_t* out,         \
                                       std::size_t used) noexcept {                                \
        return scan(c, begin, end, px, py, pz, reach, key, out, used);                             \
    }                                                                                              \
    const Kernels path##_kernels{{&step_##path<false>, &step_##path<true>},                        \
                                 {&eval_##path<false>, &eval_##path<true>},                        \
                                 &scan_##path};
// NOLINTEND(bugprone-macro-parentheses)

DEM_PATH_KERNELS(portable, , GeometryPath::portable, scan_candidates_portable)
#ifdef DEM_AVX512
DEM_PATH_KERNELS(avx2, __attribute__((target(DEM_AVX2_FEATURES), flatten)), GeometryPath::avx2,
                 scan_candidates_avx2)
DEM_PATH_KERNELS(avx512, __attribute__((target(DEM_AVX512_FEATURES), flatten)),
                 GeometryPath::avx512, scan_candidates_avx512)
#endif
#undef DEM_PATH_KERNELS

} // namespace

const Kernels& kernels_for(Isa isa) {
#ifdef DEM_AVX512
    if (isa == Isa::avx512)
        return avx512_kernels;
    if (isa == Isa::avx2)
        return avx2_kernels;
#endif
    (void)isa;
    return portable_kernels;
}

const Kernels& active_kernels() {
    return kernels_for(active_isa());
}

} // namespace dem::engine
