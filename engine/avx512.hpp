// The AVX-512 intrinsics, where the build targets a CPU that has them (DEM_AVX512 is then
// defined). The engine's vector paths (pair geometry, candidate scan) test this one macro and
// keep a portable loop with the same results beside them.
#pragma once

#if defined(__AVX512F__) && defined(__AVX512VL__)
// GCC 12 warns that the intrinsics' own "undefined" pass-through registers may be used
// uninitialised (GCC bug 105593, fixed in 13); the state at the header's lines decides.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#include <immintrin.h>
#pragma GCC diagnostic pop
#define DEM_AVX512 1
#endif
