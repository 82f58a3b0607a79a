// Runtime dispatch of the kernel's hottest loops (src/core/kernel.cpp, src/core/batch.cpp).
#pragma once

// Runtime dispatch of the hottest loops: beside the portable baseline build (two doubles a lane), an AVX2
// clone (four) and an AVX-512 clone (eight) that the loader picks on CPUs that have them (GCC/Clang
// target_clones, an ELF ifunc), so the default flags stay portable. The AVX-512 clone is GCC's x86-64-v4 (F, BW,
// CD, DQ, VL: every AVX-512 CPU but the Xeon Phi, which takes the AVX2 clone): its wider mask and integer
// instructions made the batched solve 1.7 % faster than AVX-512F alone (W without pruning 711 -> 699 us, A/B);
// Clang keeps "avx512f". The library is compiled with -ffp-contract=off: no multiply-add is ever contracted,
// every operation rounds as in the baseline, and the results are bit-identical whichever clone runs. Define
// COBOTSAFE_NO_CLONES to build one.
#if defined(__x86_64__) && defined(__ELF__) && (defined(__GNUC__) || defined(__clang__)) && \
    !defined(COBOTSAFE_NO_CLONES)
#if defined(__clang__)
#define COBOTSAFE_HOT_CLONES __attribute__((target_clones("avx512f", "avx2", "default")))
#else
#define COBOTSAFE_HOT_CLONES __attribute__((target_clones("arch=x86-64-v4", "avx2", "default")))
#endif
#else
#define COBOTSAFE_HOT_CLONES
#endif

// The loops written with AVX-512F intrinsics (batch.cpp, batch_avx512.hpp, cloud_sort.cpp) beside portable
// ones, picked at run time by cpu_has_avx512f() (a CPU test made once): GCC or Clang on x86-64.
#if defined(__x86_64__) && defined(__GNUC__) && !defined(COBOTSAFE_NO_CLONES)
#define COBOTSAFE_AVX512_INTRINSICS 1
namespace cobotsafe::detail {
inline bool cpu_has_avx512f() {
    static const bool has = __builtin_cpu_supports("avx512f");
    return has;
}
}  // namespace cobotsafe::detail
#else
#define COBOTSAFE_AVX512_INTRINSICS 0
#endif
