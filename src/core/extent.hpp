// One pass over a run of human points: bounding box, range of c, smallest 1/m_H, and whether every
// value is valid (finite, c >= 0, 1/m_H >= 0). The kernel's pruning needs the boxes anyway, so the hot
// path validates the cloud in the same pass (SSE2, the x86-64 baseline, where available).
#pragma once

#include <algorithm>
#include <cstddef>
#include <limits>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

namespace cobotsafe::detail {

struct Extent {
    double lo[3], hi[3];  // [m]
    double c_min, c_max;  // [sqrt(N*m)]
    double h_min;         // [1/kg]
    bool valid;
};

inline Extent point_extent(const double* points, const double* c, const double* h, std::size_t begin,
                           std::size_t end) {
    constexpr double inf = std::numeric_limits<double>::infinity();
    Extent e;
#if defined(__SSE2__)
    const __m128d zero = _mm_setzero_pd();
    __m128d lo_xy = _mm_set1_pd(inf), hi_xy = _mm_set1_pd(-inf);
    __m128d lo_zc = _mm_set1_pd(inf), hi_zc = _mm_set1_pd(-inf);  // lanes: z, c
    __m128d poison = zero;  // stays 0 unless some value is NaN or inf (x*0 is NaN exactly then)
    for (std::size_t i = begin; i < end; ++i) {
        const __m128d xy = _mm_loadu_pd(points + 3 * i);
        const __m128d zc = _mm_loadh_pd(_mm_load_sd(points + 3 * i + 2), c + i);
        lo_xy = _mm_min_pd(lo_xy, xy);
        hi_xy = _mm_max_pd(hi_xy, xy);
        lo_zc = _mm_min_pd(lo_zc, zc);
        hi_zc = _mm_max_pd(hi_zc, zc);
        poison = _mm_add_pd(poison, _mm_add_pd(_mm_mul_pd(xy, zero), _mm_mul_pd(zc, zero)));
    }
    double lxy[2], hxy[2], lzc[2], hzc[2], pz[2];
    _mm_storeu_pd(lxy, lo_xy);
    _mm_storeu_pd(hxy, hi_xy);
    _mm_storeu_pd(lzc, lo_zc);
    _mm_storeu_pd(hzc, hi_zc);
    _mm_storeu_pd(pz, poison);
    e.lo[0] = lxy[0], e.lo[1] = lxy[1], e.lo[2] = lzc[0];
    e.hi[0] = hxy[0], e.hi[1] = hxy[1], e.hi[2] = hzc[0];
    e.c_min = lzc[1], e.c_max = hzc[1];
    double poison_sum = pz[0] + pz[1];
#else
    double poison_sum = 0.0;
    for (int a = 0; a < 3; ++a) e.lo[a] = inf, e.hi[a] = -inf;
    e.c_min = inf, e.c_max = -inf;
    for (std::size_t i = begin; i < end; ++i) {
        for (int a = 0; a < 3; ++a) {
            const double x = points[3 * i + a];
            e.lo[a] = std::min(e.lo[a], x);
            e.hi[a] = std::max(e.hi[a], x);
            poison_sum += x * 0.0;
        }
        e.c_min = std::min(e.c_min, c[i]);
        e.c_max = std::max(e.c_max, c[i]);
        poison_sum += c[i] * 0.0;
    }
#endif
    e.h_min = 0.0;
    if (h != nullptr) {
        e.h_min = inf;
        for (std::size_t i = begin; i < end; ++i) {
            e.h_min = std::min(e.h_min, h[i]);
            poison_sum += h[i] * 0.0;
        }
    }
    e.valid = (poison_sum == 0.0) && e.c_min >= 0.0 && e.h_min >= 0.0;
    return e;
}

}  // namespace cobotsafe::detail
