// Eight points' x, y and z from their 24 interleaved doubles, for the AVX-512F loops that read a cloud in place
// (batch.cpp's packing, cloud_sort.cpp's key pass): two permutes a coordinate, first from the first two vectors,
// then the rest from the third. Included only where COBOTSAFE_AVX512_INTRINSICS is set (clones.hpp).
#pragma once

#include <immintrin.h>

namespace cobotsafe::detail::avx512 {

// The permutes' index vectors, made once a loop.
struct XyzPermutes {
    __m512i x01, x2, y01, y2, z01, z2;
};

__attribute__((target("avx512f"), always_inline)) inline XyzPermutes xyz_permutes() {
    XyzPermutes k;
    k.x01 = _mm512_setr_epi64(0, 3, 6, 9, 12, 15, 0, 0), k.x2 = _mm512_setr_epi64(0, 1, 2, 3, 4, 5, 10, 13);
    k.y01 = _mm512_setr_epi64(1, 4, 7, 10, 13, 0, 0, 0), k.y2 = _mm512_setr_epi64(0, 1, 2, 3, 4, 8, 11, 14);
    k.z01 = _mm512_setr_epi64(2, 5, 8, 11, 14, 0, 0, 0), k.z2 = _mm512_setr_epi64(0, 1, 2, 3, 4, 9, 12, 15);
    return k;
}

// x, y, z of the eight points whose coordinates v0, v1, v2 hold in order.
__attribute__((target("avx512f"), always_inline)) inline void deinterleave_xyz(const XyzPermutes& k, __m512d v0,
                                                                                __m512d v1, __m512d v2, __m512d& x,
                                                                                __m512d& y, __m512d& z) {
    x = _mm512_permutex2var_pd(_mm512_permutex2var_pd(v0, k.x01, v1), k.x2, v2);
    y = _mm512_permutex2var_pd(_mm512_permutex2var_pd(v0, k.y01, v1), k.y2, v2);
    z = _mm512_permutex2var_pd(_mm512_permutex2var_pd(v0, k.z01, v1), k.z2, v2);
}

}  // namespace cobotsafe::detail::avx512
