// Dispatch of the kernel's hottest loops to a SIMD path (src/core/kernel.cpp, src/core/batch.cpp,
// src/core/cloud_sort.cpp; the choice itself: include/cobotsafe/simd.hpp, src/core/simd.cpp).
#pragma once

#include "cobotsafe/simd.hpp"

// Each hot loop is written once, as an always-inline body, and run through with_simd(), which inlines it into one
// of three wrappers compiled for the portable baseline (two doubles a lane), AVX2 (four) or AVX-512 (eight): the
// default flags stay portable, and the path is picked at run time by simd_path(), which COBOTSAFE_SIMD can force
// to any path the CPU has, so that the tests run every one (an ELF ifunc of target_clones, used before, picked by
// the CPU alone). The AVX-512 wrapper is GCC's x86-64-v4 (F, BW, CD, DQ, VL): its wider mask and integer
// instructions made the batched solve 1.7 % faster than AVX-512F alone (W without pruning 711 -> 699 us, A/B);
// Clang keeps "avx512f". The library is compiled with -ffp-contract=off: no multiply-add is ever contracted, every
// operation rounds as in the baseline, and the results are bit-identical whichever path runs. Define
// COBOTSAFE_NO_CLONES to build the portable path alone.
#if defined(__GNUC__) || defined(__clang__)
#define COBOTSAFE_HOT_BODY inline __attribute__((always_inline))
#define COBOTSAFE_HOT_LAMBDA __attribute__((always_inline))
#else
#define COBOTSAFE_HOT_BODY inline
#define COBOTSAFE_HOT_LAMBDA
#endif

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__)) && !defined(COBOTSAFE_NO_CLONES)
#define COBOTSAFE_SIMD_PATHS 1
#if defined(__clang__)
#define COBOTSAFE_TARGET_AVX512 __attribute__((target("avx512f"), noinline))
#else
#define COBOTSAFE_TARGET_AVX512 __attribute__((target("arch=x86-64-v4"), noinline))
#endif
#define COBOTSAFE_TARGET_AVX2 __attribute__((target("avx2"), noinline))
#else
#define COBOTSAFE_SIMD_PATHS 0
#endif

namespace cobotsafe::detail {

#if COBOTSAFE_SIMD_PATHS
// One wrapper a path; the body, a lambda marked COBOTSAFE_HOT_LAMBDA that calls a COBOTSAFE_HOT_BODY function, is
// inlined into each and compiled for its instruction set.
template <class Body>
COBOTSAFE_TARGET_AVX512 auto run_avx512(const Body& body) {
    return body();
}
template <class Body>
COBOTSAFE_TARGET_AVX2 auto run_avx2(const Body& body) {
    return body();
}
template <class Body>
__attribute__((noinline)) auto run_portable(const Body& body) {
    return body();
}

template <class Body>
COBOTSAFE_HOT_BODY auto with_simd(const Body& body) {
    switch (simd_path()) {
        case SimdPath::avx512: return run_avx512(body);
        case SimdPath::avx2: return run_avx2(body);
        case SimdPath::portable: break;
    }
    return run_portable(body);
}
#else
template <class Body>
COBOTSAFE_HOT_BODY auto with_simd(const Body& body) {
    return body();
}
#endif

}  // namespace cobotsafe::detail

// The loops written with AVX-512F intrinsics (batch.cpp, batch_avx512.hpp, cloud_sort.cpp) beside portable
// ones, taken on the avx512 path: GCC or Clang on x86-64.
#if defined(__x86_64__) && defined(__GNUC__) && !defined(COBOTSAFE_NO_CLONES)
#define COBOTSAFE_AVX512_INTRINSICS 1
namespace cobotsafe::detail {
inline bool on_avx512_path() {
    static const bool has = simd_path() == SimdPath::avx512;
    return has;
}
}  // namespace cobotsafe::detail
#else
#define COBOTSAFE_AVX512_INTRINSICS 0
#endif
