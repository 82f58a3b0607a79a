// Which vector instruction set the kernel's hot loops run with (docs/design.md §9, "SIMD paths").
#pragma once

namespace cobotsafe {

// portable: the baseline x86-64 build (SSE2, two doubles a lane), or the plain build off x86-64; avx2: four;
// avx512: eight (AVX-512 F, BW, CD, DQ and VL, GCC's x86-64-v4), with the loops written in AVX-512F intrinsics.
// Every path gives the same results bit for bit (the library is compiled without contracted multiply-adds).
enum class SimdPath { portable = 0, avx2 = 1, avx512 = 2 };

// The best path this CPU has.
SimdPath best_simd_path() noexcept;

// The path the kernel uses, chosen once, at the first call: the best this CPU has, or the one named by the
// environment variable COBOTSAFE_SIMD ("portable", "avx2", "avx512"; "" or "auto": the best) when the CPU has
// it. A path the CPU lacks, or a name not in that list, gives the best path the CPU has that is not above the
// one asked for (portable for an unknown name); simd_request() tells which of these happened.
SimdPath simd_path() noexcept;

enum class SimdRequest {
    automatic,    // COBOTSAFE_SIMD unset, empty or "auto"
    granted,      // the path named runs
    unsupported,  // the CPU lacks the path named: a lower one runs
    unknown,      // not a name above: portable runs
};
SimdRequest simd_request() noexcept;

// "portable", "avx2", "avx512".
const char* simd_path_name(SimdPath path) noexcept;

}  // namespace cobotsafe
