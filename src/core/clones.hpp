// Runtime dispatch of the kernel's hottest loops (src/core/kernel.cpp, src/core/batch.cpp).
#pragma once

// Runtime dispatch of the hottest loops: beside the portable baseline build (two doubles a lane), an AVX2
// clone (four) and an AVX-512F clone (eight) that the loader picks on CPUs that have them (GCC/Clang
// target_clones, an ELF ifunc), so the default flags stay portable. The library is compiled with
// -ffp-contract=off: no multiply-add is ever contracted, every operation rounds as in the baseline, and the
// results are bit-identical whichever clone runs. Define COBOTSAFE_NO_CLONES to build one.
#if defined(__x86_64__) && defined(__ELF__) && (defined(__GNUC__) || defined(__clang__)) && \
    !defined(COBOTSAFE_NO_CLONES)
#define COBOTSAFE_HOT_CLONES __attribute__((target_clones("avx512f", "avx2", "default")))
#else
#define COBOTSAFE_HOT_CLONES
#endif
