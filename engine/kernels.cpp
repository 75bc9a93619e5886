// Each vector path's kernels. This file is compiled for the baseline target; the AVX2 and AVX-512
// kernels are functions of their own target that inline (flatten) everything they call, so that
// the inline functions and templates they use run with the path's instructions inside them, and
// nothing compiled for a wider target is left out of line for another path to link by mistake.
#include "engine/kernels.hpp"

namespace dem::engine {

namespace {

template <bool hertzian>
double step_portable(const ContactParams& cp, double dt, const PairLoop<double>& L,
                     std::ptrdiff_t k0, std::ptrdiff_t k1, BlockResults& out) noexcept {
    return pair_block<hertzian, true>(cp, dt, L, k0, k1, out);
}
template <bool hertzian>
double eval_portable(const ContactParams& cp, double dt, const PairLoop<const double>& L,
                     std::ptrdiff_t k0, std::ptrdiff_t k1, BlockResults& out) noexcept {
    return pair_block<hertzian, false>(cp, dt, L, k0, k1, out);
}
std::size_t scan_portable(const CandidateRows& c, std::uint32_t begin, std::uint32_t end, double px,
                          double py, double pz, double reach, std::int32_t key, std::uint32_t* out,
                          std::size_t used) noexcept {
    return scan_candidates_portable(c, begin, end, px, py, pz, reach, key, out, used);
}

#ifdef DEM_AVX512
#define DEM_KERNEL(features) __attribute__((target(features), flatten))

template <bool hertzian>
DEM_KERNEL(DEM_AVX2_FEATURES)
double step_avx2(const ContactParams& cp, double dt, const PairLoop<double>& L, std::ptrdiff_t k0,
                 std::ptrdiff_t k1, BlockResults& out) noexcept {
    return pair_block<hertzian, true, GeometryPath::avx2>(cp, dt, L, k0, k1, out);
}
template <bool hertzian>
DEM_KERNEL(DEM_AVX2_FEATURES)
double eval_avx2(const ContactParams& cp, double dt, const PairLoop<const double>& L,
                 std::ptrdiff_t k0, std::ptrdiff_t k1, BlockResults& out) noexcept {
    return pair_block<hertzian, false, GeometryPath::avx2>(cp, dt, L, k0, k1, out);
}
DEM_KERNEL(DEM_AVX2_FEATURES)
std::size_t scan_avx2(const CandidateRows& c, std::uint32_t begin, std::uint32_t end, double px,
                      double py, double pz, double reach, std::int32_t key, std::uint32_t* out,
                      std::size_t used) noexcept {
    return scan_candidates_avx2(c, begin, end, px, py, pz, reach, key, out, used);
}

template <bool hertzian>
DEM_KERNEL(DEM_AVX512_FEATURES)
double step_avx512(const ContactParams& cp, double dt, const PairLoop<double>& L, std::ptrdiff_t k0,
                   std::ptrdiff_t k1, BlockResults& out) noexcept {
    return pair_block<hertzian, true, GeometryPath::avx512>(cp, dt, L, k0, k1, out);
}
template <bool hertzian>
DEM_KERNEL(DEM_AVX512_FEATURES)
double eval_avx512(const ContactParams& cp, double dt, const PairLoop<const double>& L,
                   std::ptrdiff_t k0, std::ptrdiff_t k1, BlockResults& out) noexcept {
    return pair_block<hertzian, false, GeometryPath::avx512>(cp, dt, L, k0, k1, out);
}
DEM_KERNEL(DEM_AVX512_FEATURES)
std::size_t scan_avx512(const CandidateRows& c, std::uint32_t begin, std::uint32_t end, double px,
                        double py, double pz, double reach, std::int32_t key, std::uint32_t* out,
                        std::size_t used) noexcept {
    return scan_candidates_avx512(c, begin, end, px, py, pz, reach, key, out, used);
}
#endif

const Kernels portable_kernels{{&step_portable<false>, &step_portable<true>},
                               {&eval_portable<false>, &eval_portable<true>},
                               &scan_portable};
#ifdef DEM_AVX512
const Kernels avx2_kernels{
    {&step_avx2<false>, &step_avx2<true>}, {&eval_avx2<false>, &eval_avx2<true>}, &scan_avx2};
const Kernels avx512_kernels{{&step_avx512<false>, &step_avx512<true>},
                             {&eval_avx512<false>, &eval_avx512<true>},
                             &scan_avx512};
#endif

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
