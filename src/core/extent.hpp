// One pass over a run of human points: bounding box, range of c, smallest 1/m_H, and whether every
// value is valid (finite, c >= 0, 1/m_H >= 0), with SSE2 (the x86-64 baseline) where available. The
// kernel's blocks take their boxes from it; the cloud as a whole is measured and validated by
// cloud_extent (cloud_sort.hpp), which falls back to it.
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

// Adds the extent of another run of points: the values of one pass over both (minima and maxima are exact in any
// order, and validity is every value's).
inline void merge_extent(Extent& into, const Extent& part) {
    for (int a = 0; a < 3; ++a) {
        into.lo[a] = part.lo[a] < into.lo[a] ? part.lo[a] : into.lo[a];
        into.hi[a] = into.hi[a] < part.hi[a] ? part.hi[a] : into.hi[a];
    }
    into.c_min = part.c_min < into.c_min ? part.c_min : into.c_min;
    into.c_max = into.c_max < part.c_max ? part.c_max : into.c_max;
    into.h_min = part.h_min < into.h_min ? part.h_min : into.h_min;
    into.valid = into.valid && part.valid;
}

inline Extent point_extent(const double* points, const double* c, const double* h, std::size_t begin,
                           std::size_t end) {
    constexpr double inf = std::numeric_limits<double>::infinity();
    Extent e;
#if defined(__SSE2__)
    // Two points a step, each with its own accumulators: min, max and the validity flag are loop-carried
    // chains, and one chain per point would leave the loop waiting on their latency. The flag is the
    // bitwise OR of x*0 over every value: +-0 while all are finite, NaN as soon as one is NaN or inf.
    const __m128d zero = _mm_setzero_pd();
    __m128d lo_xy[2], hi_xy[2], lo_zc[2], hi_zc[2], flag[2];  // lanes of zc: z, c
    for (int j = 0; j < 2; ++j) {
        lo_xy[j] = lo_zc[j] = _mm_set1_pd(inf);
        hi_xy[j] = hi_zc[j] = _mm_set1_pd(-inf);
        flag[j] = zero;
    }
    __m128d lo_h = _mm_set1_pd(h != nullptr ? inf : 0.0);
    std::size_t i = begin;
    for (; i + 2 <= end; i += 2) {
        for (int j = 0; j < 2; ++j) {
            const __m128d xy = _mm_loadu_pd(points + 3 * (i + j));
            const __m128d zc = _mm_loadh_pd(_mm_load_sd(points + 3 * (i + j) + 2), c + i + j);
            lo_xy[j] = _mm_min_pd(lo_xy[j], xy);
            hi_xy[j] = _mm_max_pd(hi_xy[j], xy);
            lo_zc[j] = _mm_min_pd(lo_zc[j], zc);
            hi_zc[j] = _mm_max_pd(hi_zc[j], zc);
            flag[j] = _mm_or_pd(flag[j], _mm_or_pd(_mm_mul_pd(xy, zero), _mm_mul_pd(zc, zero)));
        }
        if (h != nullptr) {
            const __m128d hh = _mm_loadu_pd(h + i);
            lo_h = _mm_min_pd(lo_h, hh);
            flag[0] = _mm_or_pd(flag[0], _mm_mul_pd(hh, zero));
        }
    }
    if (i < end) {  // an odd count: the last point
        const __m128d xy = _mm_loadu_pd(points + 3 * i);
        const __m128d zc = _mm_loadh_pd(_mm_load_sd(points + 3 * i + 2), c + i);
        lo_xy[0] = _mm_min_pd(lo_xy[0], xy);
        hi_xy[0] = _mm_max_pd(hi_xy[0], xy);
        lo_zc[0] = _mm_min_pd(lo_zc[0], zc);
        hi_zc[0] = _mm_max_pd(hi_zc[0], zc);
        flag[0] = _mm_or_pd(flag[0], _mm_or_pd(_mm_mul_pd(xy, zero), _mm_mul_pd(zc, zero)));
        if (h != nullptr) {
            const __m128d hh = _mm_load_sd(h + i);  // upper lane 0
            lo_h = _mm_min_pd(lo_h, _mm_move_sd(_mm_set1_pd(inf), hh));
            flag[0] = _mm_or_pd(flag[0], _mm_mul_pd(hh, zero));
        }
    }
    double lxy[2], hxy[2], lzc[2], hzc[2], lh[2], pz[2];
    _mm_storeu_pd(lxy, _mm_min_pd(lo_xy[0], lo_xy[1]));
    _mm_storeu_pd(hxy, _mm_max_pd(hi_xy[0], hi_xy[1]));
    _mm_storeu_pd(lzc, _mm_min_pd(lo_zc[0], lo_zc[1]));
    _mm_storeu_pd(hzc, _mm_max_pd(hi_zc[0], hi_zc[1]));
    _mm_storeu_pd(lh, lo_h);
    _mm_storeu_pd(pz, _mm_or_pd(flag[0], flag[1]));
    e.lo[0] = lxy[0], e.lo[1] = lxy[1], e.lo[2] = lzc[0];
    e.hi[0] = hxy[0], e.hi[1] = hxy[1], e.hi[2] = hzc[0];
    e.c_min = lzc[1], e.c_max = hzc[1];
    e.h_min = std::min(lh[0], lh[1]);
    const double poison_sum = pz[0] + pz[1];  // +-0 + +-0 is +-0; NaN stays NaN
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
    e.h_min = 0.0;
    if (h != nullptr) {
        e.h_min = inf;
        for (std::size_t i = begin; i < end; ++i) {
            e.h_min = std::min(e.h_min, h[i]);
            poison_sum += h[i] * 0.0;
        }
    }
#endif
    e.valid = (poison_sum == 0.0) && e.c_min >= 0.0 && e.h_min >= 0.0;
    return e;
}

}  // namespace cobotsafe::detail
