// The intrinsics of the engine's hand-written AVX2 and AVX-512 paths (pair geometry, candidate
// scan), compiled into every x86-64 build as functions of their own target (DEM_AVX2_TARGET,
// DEM_AVX512_TARGET) and run only where the CPU has them (engine/isa.hpp). Elsewhere DEM_AVX512
// is not defined.
#pragma once

#if defined(__x86_64__)
// GCC 12 warns that the intrinsics' own "undefined" pass-through registers may be used
// uninitialised (GCC bug 105593, fixed in 13); the state at the header's lines decides.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#include <immintrin.h>
#pragma GCC diagnostic pop
#define DEM_AVX512 1
// x86-64-v3 (AVX2, FMA, BMI) and x86-64-v4 (AVX-512 F, VL, BW, DQ, CD) as feature lists, not as
// "arch=": a function of another arch cannot inline the engine's ordinary inline functions.
#define DEM_AVX2_FEATURES "avx2,fma,bmi,bmi2,lzcnt,movbe,popcnt,f16c"
#define DEM_AVX512_FEATURES DEM_AVX2_FEATURES ",avx512f,avx512vl,avx512bw,avx512dq,avx512cd"
#define DEM_AVX2_TARGET __attribute__((target(DEM_AVX2_FEATURES)))
#define DEM_AVX512_TARGET __attribute__((target(DEM_AVX512_FEATURES)))
#endif
