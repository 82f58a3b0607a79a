// The kernel's SIMD path: what the CPU has, and what COBOTSAFE_SIMD asks for (include/cobotsafe/simd.hpp).
#include "cobotsafe/simd.hpp"

#include <cstdlib>
#include <cstring>
#include <initializer_list>

namespace cobotsafe {
namespace {

struct Choice {
    SimdPath path;
    SimdRequest request;
};

Choice choose() noexcept {
    const SimdPath best = best_simd_path();
    const char* asked = std::getenv("COBOTSAFE_SIMD");
    if (asked == nullptr || asked[0] == '\0' || std::strcmp(asked, "auto") == 0) return {best, SimdRequest::automatic};
    for (const SimdPath p : {SimdPath::portable, SimdPath::avx2, SimdPath::avx512}) {
        if (std::strcmp(asked, simd_path_name(p)) != 0) continue;
        if (static_cast<int>(p) <= static_cast<int>(best)) return {p, SimdRequest::granted};
        return {best, SimdRequest::unsupported};
    }
    return {SimdPath::portable, SimdRequest::unknown};  // the path every CPU runs
}

const Choice& choice() noexcept {
    static const Choice c = choose();
    return c;
}

}  // namespace

SimdPath best_simd_path() noexcept {
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__)) && !defined(COBOTSAFE_NO_CLONES)
    // GCC's x86-64-v4 level, which the AVX-512 loops are compiled for (src/core/clones.hpp).
    static const bool v4 = __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw") &&
                           __builtin_cpu_supports("avx512cd") && __builtin_cpu_supports("avx512dq") &&
                           __builtin_cpu_supports("avx512vl");
    static const bool avx2 = __builtin_cpu_supports("avx2");
    if (v4) return SimdPath::avx512;
    if (avx2) return SimdPath::avx2;
#endif
    return SimdPath::portable;
}

SimdPath simd_path() noexcept { return choice().path; }

SimdRequest simd_request() noexcept { return choice().request; }

namespace detail {
extern const SimdPath loaded_simd_path = simd_path();
}  // namespace detail

const char* simd_path_name(SimdPath path) noexcept {
    switch (path) {
        case SimdPath::avx2: return "avx2";
        case SimdPath::avx512: return "avx512";
        case SimdPath::portable: break;
    }
    return "portable";
}

}  // namespace cobotsafe
