// The spatial sort's grid, key pass and tally (cloud_sort.hpp).
#include "cloud_sort.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

#include "clones.hpp"

#if COBOTSAFE_SIMD_PATHS
#include <immintrin.h>
#endif
#if COBOTSAFE_AVX512_INTRINSICS
#include "avx512_points.hpp"
#endif

namespace cobotsafe::detail {

SortGrid::SortGrid(const double* box_lo, const double* box_hi, double min_cell, int max_side) {
    for (int a = 0; a < 3; ++a) {
        const double extent = box_hi[a] - box_lo[a];
        const double wanted = std::ceil(extent / min_cell);
        lo[a] = box_lo[a];
        dims[a] = static_cast<int>(std::clamp(wanted, 1.0, static_cast<double>(max_side)));
        inv_cell[a] = extent > 0.0 ? static_cast<double>(dims[a]) / extent : 0.0;
        cell_size[a] = inv_cell[a] > 0.0 ? 1.0 / inv_cell[a] : 0.0;
        bricks[a] = (dims[a] + brick - 1) / brick;
    }
}

namespace {

// The grid's numbers as values (loads through a reference that the stores could alias keep a loop scalar).
struct KeyConstants {
    double lo[3], inv_cell[3];
    int last[3];     // dims - 1
    int bricks_x;    // bricks along x
    int bricks_xy;   // bricks in a layer of constant z
};

COBOTSAFE_HOT_BODY void keys_body(const KeyConstants k, const double* __restrict points, std::size_t n,
                                   std::uint32_t* __restrict key) {
    constexpr int bits = SortGrid::brick_bits, mask = SortGrid::brick - 1;
    // (p - lo) * inv_cell lies in [0, dims] for a point of a finite box (the caller's); compared before the
    // conversion, so that no value of it could index outside the grid.
    const double below[3] = {static_cast<double>(k.last[0]), static_cast<double>(k.last[1]),
                             static_cast<double>(k.last[2])};
    for (std::size_t i = 0; i < n; ++i) {
        const double tx = (points[3 * i] - k.lo[0]) * k.inv_cell[0];
        const double ty = (points[3 * i + 1] - k.lo[1]) * k.inv_cell[1];
        const double tz = (points[3 * i + 2] - k.lo[2]) * k.inv_cell[2];
        const int ix = tx < below[0] ? static_cast<int>(tx) : k.last[0];
        const int iy = ty < below[1] ? static_cast<int>(ty) : k.last[1];
        const int iz = tz < below[2] ? static_cast<int>(tz) : k.last[2];
        // Two products side by side rather than one after the other: a 32-bit vector product takes ten cycles.
        const int b = (iz >> bits) * k.bricks_xy + (iy >> bits) * k.bricks_x + (ix >> bits);
        const int local = ((iz & mask) << (2 * bits)) | ((iy & mask) << bits) | (ix & mask);
        key[i] = static_cast<std::uint32_t>((b << (3 * bits)) | local);
    }
}

COBOTSAFE_SIMD_FUNCTION((), (), void, keys,
                        (const KeyConstants k, const double* __restrict points, std::size_t n,
                         std::uint32_t* __restrict key),
                        (k, points, n, key), )

#if COBOTSAFE_AVX512_INTRINSICS
// keys eight points a step: the coordinates de-interleaved with permutes (GCC vectorises the portable loop's
// stride-3 loads with many more), the select before the conversion as vminpd ((t < below) ? t : below, whose
// conversion is last itself: below is an integer), the cell arithmetic in 32-bit lanes. The same keys (a test
// compares them with SortGrid::key). Worth its code: it takes P from 23.6 to 22.2 us (docs/benchmarks-history.md).
__attribute__((target("avx512f"))) void keys_avx512(const KeyConstants k, const double* __restrict points,
                                                    std::size_t n, std::uint32_t* __restrict key) {
    constexpr int bits = SortGrid::brick_bits;
    constexpr __mmask8 all = 0xFF;  // the zero-masked forms: the plain ones pass GCC 12 an undefined operand
    const __m512d lo_x = _mm512_set1_pd(k.lo[0]), lo_y = _mm512_set1_pd(k.lo[1]), lo_z = _mm512_set1_pd(k.lo[2]);
    const __m512d inv_x = _mm512_set1_pd(k.inv_cell[0]), inv_y = _mm512_set1_pd(k.inv_cell[1]);
    const __m512d inv_z = _mm512_set1_pd(k.inv_cell[2]);
    const __m512d below_x = _mm512_set1_pd(static_cast<double>(k.last[0]));
    const __m512d below_y = _mm512_set1_pd(static_cast<double>(k.last[1]));
    const __m512d below_z = _mm512_set1_pd(static_cast<double>(k.last[2]));
    const avx512::XyzPermutes xyz = avx512::xyz_permutes();
    const __m256i mask = _mm256_set1_epi32(SortGrid::brick - 1);
    const __m256i bricks_x = _mm256_set1_epi32(k.bricks_x), bricks_xy = _mm256_set1_epi32(k.bricks_xy);
    std::size_t i = 0;
    for (; i + 8 <= n; i += 8) {
        const double* p = points + 3 * i;
        const __m512d v0 = _mm512_loadu_pd(p), v1 = _mm512_loadu_pd(p + 8), v2 = _mm512_loadu_pd(p + 16);
        __m512d x, y, z;
        avx512::deinterleave_xyz(xyz, v0, v1, v2, x, y, z);
        const __m512d tx = _mm512_mul_pd(_mm512_sub_pd(x, lo_x), inv_x);
        const __m512d ty = _mm512_mul_pd(_mm512_sub_pd(y, lo_y), inv_y);
        const __m512d tz = _mm512_mul_pd(_mm512_sub_pd(z, lo_z), inv_z);
        const __m256i ix = _mm512_maskz_cvttpd_epi32(all, _mm512_maskz_min_pd(all, tx, below_x));
        const __m256i iy = _mm512_maskz_cvttpd_epi32(all, _mm512_maskz_min_pd(all, ty, below_y));
        const __m256i iz = _mm512_maskz_cvttpd_epi32(all, _mm512_maskz_min_pd(all, tz, below_z));
        const __m256i b = _mm256_add_epi32(_mm256_add_epi32(_mm256_mullo_epi32(_mm256_srai_epi32(iz, bits), bricks_xy),
                                                            _mm256_mullo_epi32(_mm256_srai_epi32(iy, bits), bricks_x)),
                                           _mm256_srai_epi32(ix, bits));
        const __m256i local = _mm256_or_si256(
            _mm256_or_si256(_mm256_slli_epi32(_mm256_and_si256(iz, mask), 2 * bits),
                            _mm256_slli_epi32(_mm256_and_si256(iy, mask), bits)),
            _mm256_and_si256(ix, mask));
        _mm256_storeu_si256(reinterpret_cast<__m256i*>(key + i),
                            _mm256_or_si256(_mm256_slli_epi32(b, 3 * bits), local));
    }
    if (i < n) keys(k, points + 3 * i, n - i, key + i);
}
#endif

#if COBOTSAFE_SIMD_PATHS
// The key arithmetic of the AVX2 path, four points a step: the grid's numbers broadcast once, then the cell of each
// point from its x, y and z, as keys_body computes it (the select before the conversion as vminpd, the cell
// arithmetic in 32-bit lanes): the same keys, operation for operation.
struct KeyVectors {
    __m256d lo_x, lo_y, lo_z, inv_x, inv_y, inv_z, below_x, below_y, below_z;
    __m128i mask, bricks_x, bricks_xy;
};

__attribute__((target("avx2"), always_inline)) inline KeyVectors key_vectors(const KeyConstants& k) {
    return {_mm256_set1_pd(k.lo[0]),
            _mm256_set1_pd(k.lo[1]),
            _mm256_set1_pd(k.lo[2]),
            _mm256_set1_pd(k.inv_cell[0]),
            _mm256_set1_pd(k.inv_cell[1]),
            _mm256_set1_pd(k.inv_cell[2]),
            _mm256_set1_pd(static_cast<double>(k.last[0])),
            _mm256_set1_pd(static_cast<double>(k.last[1])),
            _mm256_set1_pd(static_cast<double>(k.last[2])),
            _mm_set1_epi32(SortGrid::brick - 1),
            _mm_set1_epi32(k.bricks_x),
            _mm_set1_epi32(k.bricks_xy)};
}

__attribute__((target("avx2"), always_inline)) inline __m128i keys4(const KeyVectors& v, __m256d x, __m256d y,
                                                                      __m256d z) {
    constexpr int bits = SortGrid::brick_bits;
    const __m256d tx = _mm256_mul_pd(_mm256_sub_pd(x, v.lo_x), v.inv_x);
    const __m256d ty = _mm256_mul_pd(_mm256_sub_pd(y, v.lo_y), v.inv_y);
    const __m256d tz = _mm256_mul_pd(_mm256_sub_pd(z, v.lo_z), v.inv_z);
    const __m128i ix = _mm256_cvttpd_epi32(_mm256_min_pd(tx, v.below_x));
    const __m128i iy = _mm256_cvttpd_epi32(_mm256_min_pd(ty, v.below_y));
    const __m128i iz = _mm256_cvttpd_epi32(_mm256_min_pd(tz, v.below_z));
    const __m128i b = _mm_add_epi32(_mm_add_epi32(_mm_mullo_epi32(_mm_srai_epi32(iz, bits), v.bricks_xy),
                                                  _mm_mullo_epi32(_mm_srai_epi32(iy, bits), v.bricks_x)),
                                    _mm_srai_epi32(ix, bits));
    const __m128i local = _mm_or_si128(_mm_or_si128(_mm_slli_epi32(_mm_and_si128(iz, v.mask), 2 * bits),
                                                    _mm_slli_epi32(_mm_and_si128(iy, v.mask), bits)),
                                       _mm_and_si128(ix, v.mask));
    return _mm_or_si128(_mm_slli_epi32(b, 3 * bits), local);
}

// keys four points a step on the AVX2 path, as keys_avx512 eight: the coordinates de-interleaved from six 16-byte
// loads (points 0 and 2, then 1 and 3, side by side in the two halves) and three in-lane shuffles, which GCC's
// vectorisation of the portable loop's stride-3 loads does with many more.
__attribute__((target("avx2"))) void keys_avx2(const KeyConstants k, const double* __restrict points, std::size_t n,
                                               std::uint32_t* __restrict key) {
    const KeyVectors v = key_vectors(k);
    std::size_t i = 0;
    for (; i + 4 <= n; i += 4) {
        const double* p = points + 3 * i;
        // r0 = (x0 y0 | x2 y2), r1 = (z0 x1 | z2 x3), r2 = (y1 z1 | y3 z3)
        const __m256d r0 = _mm256_insertf128_pd(_mm256_castpd128_pd256(_mm_loadu_pd(p)), _mm_loadu_pd(p + 6), 1);
        const __m256d r1 = _mm256_insertf128_pd(_mm256_castpd128_pd256(_mm_loadu_pd(p + 2)), _mm_loadu_pd(p + 8), 1);
        const __m256d r2 = _mm256_insertf128_pd(_mm256_castpd128_pd256(_mm_loadu_pd(p + 4)), _mm_loadu_pd(p + 10), 1);
        const __m256d x = _mm256_shuffle_pd(r0, r1, 0b1010);
        const __m256d y = _mm256_shuffle_pd(r0, r2, 0b0101);
        const __m256d z = _mm256_shuffle_pd(r1, r2, 0b1010);
        _mm_storeu_si128(reinterpret_cast<__m128i*>(key + i), keys4(v, x, y, z));
    }
    if (i < n) keys(k, points + 3 * i, n - i, key + i);
}

// The keys of float32 points whose x, y, z lie side by side, `stride` bytes apart (a PointCloud2's records), four a
// step: each point's 16 bytes from x in one load (the caller keeps them inside the buffer), the four transposed, x, y
// and z widened to doubles (exactly: every float is a double), then keys4. The keys of the doubles, bit for bit.
__attribute__((target("avx2"))) void packed_float_keys_avx2(const KeyConstants k, const unsigned char* x,
                                                            std::ptrdiff_t stride, std::size_t n,
                                                            std::uint32_t* __restrict key) {
    const KeyVectors v = key_vectors(k);
    std::size_t i = 0;
    for (; i + 4 <= n; i += 4, x += 4 * stride) {
        __m128 p0 = _mm_loadu_ps(reinterpret_cast<const float*>(x));
        __m128 p1 = _mm_loadu_ps(reinterpret_cast<const float*>(x + stride));
        __m128 p2 = _mm_loadu_ps(reinterpret_cast<const float*>(x + 2 * stride));
        __m128 p3 = _mm_loadu_ps(reinterpret_cast<const float*>(x + 3 * stride));
        _MM_TRANSPOSE4_PS(p0, p1, p2, p3);  // p0 = the four x, p1 the y, p2 the z
        _mm_storeu_si128(reinterpret_cast<__m128i*>(key + i),
                         keys4(v, _mm256_cvtps_pd(p0), _mm256_cvtps_pd(p1), _mm256_cvtps_pd(p2)));
    }
    double rest[12];
    for (std::size_t j = 0; i + j < n; ++j, x += stride)
        for (int a = 0; a < 3; ++a) {
            float value;
            std::memcpy(&value, x + 4 * a, sizeof value);
            rest[3 * j + a] = static_cast<double>(value);
        }
    if (i < n) keys(k, rest, n - i, key + i);
}
#endif

}  // namespace

namespace {
KeyConstants key_constants(const SortGrid& grid) {
    KeyConstants k{};
    for (int a = 0; a < 3; ++a) {
        k.lo[a] = grid.lo[a];
        k.inv_cell[a] = grid.inv_cell[a];
        k.last[a] = grid.dims[a] - 1;
    }
    k.bricks_x = grid.bricks[0], k.bricks_xy = grid.bricks[0] * grid.bricks[1];
    return k;
}
}  // namespace

void sort_keys(const SortGrid& grid, const double* points, std::size_t n, std::uint32_t* key) noexcept {
    const KeyConstants k = key_constants(grid);
#if COBOTSAFE_AVX512_INTRINSICS
    if (on_avx512_path()) return keys_avx512(k, points, n, key);
#endif
#if COBOTSAFE_SIMD_PATHS
    if (loaded_simd_path == SimdPath::avx2) return keys_avx2(k, points, n, key);
#endif
    keys(k, points, n, key);
}

bool packed_float_keys(const SortGrid& grid, const unsigned char* x, std::ptrdiff_t stride, std::size_t n,
                       std::uint32_t* key) noexcept {
#if COBOTSAFE_SIMD_PATHS
    // AVX2 instructions: the AVX-512 path's machines run them too
    if (loaded_simd_path == SimdPath::avx2 || loaded_simd_path == SimdPath::avx512) {
        packed_float_keys_avx2(key_constants(grid), x, stride, n, key);
        return true;
    }
#endif
    (void)grid, (void)x, (void)stride, (void)n, (void)key;
    return false;
}

#if defined(__GNUC__) && !defined(__clang__)

namespace {

// W doubles as one vector of the path's width (two an SSE2 register, four an AVX2 one, eight an AVX-512 one).
// (Spelled out per width: GCC drops vector_size on an alias template's dependent size.)
template <int W>
struct VectorOf;
template <>
struct VectorOf<2> {
    typedef double type __attribute__((vector_size(16)));
};
template <>
struct VectorOf<4> {
    typedef double type __attribute__((vector_size(32)));
};
template <>
struct VectorOf<8> {
    typedef double type __attribute__((vector_size(64)));
};
template <int W>
using Lanes = typename VectorOf<W>::type;

// By reference: a function returning a vector would change the ABI between the paths.
template <int W>
__attribute__((always_inline)) inline void load(Lanes<W>& v, const double* p) {
    std::memcpy(&v, p, sizeof v);
}

// The three coordinates of W points are 3W doubles: lane i of vector k (k = 0, 1, 2, and on) holds coordinate
// (Wk + i) mod 3, the same for every run of W points, so lane-wise minima, maxima and the validity sum (x * 0 over
// every value: +-0 while all are finite, NaN at a NaN or inf) need no shuffle until the end. Runs vectors of W points
// a step, each vector with accumulators of its own: a min, max or sum carried from step to step waits on its
// latency (with one run a step and c's and 1/m_H's sums in one chain, the AVX-512 pass ran at a third of this
// speed). The accumulators, 14 vectors a run, must stay in registers: 2 runs of 8 on AVX-512 (32 registers), 1 run
// of 4 on AVX2 and 1 of 2 on SSE2 (16 registers; 2 runs of 8 there spilled, and the pass was three quarters of P's
// time). The result does not depend on the order: minima, maxima, and a sum that is 0 or NaN.
template <int W, int Runs>
COBOTSAFE_HOT_BODY Extent extent_lanes_body(const double* __restrict points, const double* __restrict c,
                                            const double* __restrict h, std::size_t n) {
    using V = Lanes<W>;
    constexpr double inf = std::numeric_limits<double>::infinity();
    const V zero = V{} * 0.0, plus = zero + inf, minus = zero - inf;
    V lo[3 * Runs], hi[3 * Runs], poison[3 * Runs];
    V c_lo[Runs], c_hi[Runs], c_poison[Runs], h_lo[Runs], h_poison[Runs];
    for (int k = 0; k < 3 * Runs; ++k) lo[k] = plus, hi[k] = minus, poison[k] = zero;
    for (int k = 0; k < Runs; ++k) c_lo[k] = h_lo[k] = plus, c_hi[k] = minus, c_poison[k] = h_poison[k] = zero;
    const std::size_t steps = n / (W * Runs);
    for (std::size_t r = 0; r < steps; ++r) {
        for (int k = 0; k < 3 * Runs; ++k) {
            V v;
            load<W>(v, points + 3 * W * Runs * r + W * k);
            lo[k] = v < lo[k] ? v : lo[k];
            hi[k] = hi[k] < v ? v : hi[k];
            poison[k] += v * zero;
        }
        for (int k = 0; k < Runs; ++k) {
            V w;
            load<W>(w, c + W * Runs * r + W * k);
            c_lo[k] = w < c_lo[k] ? w : c_lo[k];
            c_hi[k] = c_hi[k] < w ? w : c_hi[k];
            c_poison[k] += w * zero;
        }
        if (h != nullptr)
            for (int k = 0; k < Runs; ++k) {
                V u;
                load<W>(u, h + W * Runs * r + W * k);
                h_lo[k] = u < h_lo[k] ? u : h_lo[k];
                h_poison[k] += u * zero;
            }
    }
    Extent e;
    double sum = 0.0;
    for (int a = 0; a < 3; ++a) e.lo[a] = inf, e.hi[a] = -inf;
    for (int k = 0; k < 3 * Runs; ++k)  // lane i of vector k holds coordinate (Wk + i) mod 3
        for (int i = 0; i < W; ++i) {
            const int a = (W * k + i) % 3;
            e.lo[a] = lo[k][i] < e.lo[a] ? lo[k][i] : e.lo[a];
            e.hi[a] = e.hi[a] < hi[k][i] ? hi[k][i] : e.hi[a];
            sum += poison[k][i];
        }
    e.c_min = inf, e.c_max = -inf, e.h_min = h != nullptr ? inf : 0.0;
    for (int k = 0; k < Runs; ++k)
        for (int i = 0; i < W; ++i) {
            e.c_min = c_lo[k][i] < e.c_min ? c_lo[k][i] : e.c_min;
            e.c_max = e.c_max < c_hi[k][i] ? c_hi[k][i] : e.c_max;
            if (h != nullptr) e.h_min = h_lo[k][i] < e.h_min ? h_lo[k][i] : e.h_min;
            sum += c_poison[k][i] + h_poison[k][i];
        }
    const std::size_t done = steps * Runs * W;  // points done
    if (done < n) {  // the last points, fewer than a step's
        const Extent tail = point_extent(points, c, h, done, n);
        for (int a = 0; a < 3; ++a) {
            e.lo[a] = tail.lo[a] < e.lo[a] ? tail.lo[a] : e.lo[a];
            e.hi[a] = e.hi[a] < tail.hi[a] ? tail.hi[a] : e.hi[a];
        }
        e.c_min = tail.c_min < e.c_min ? tail.c_min : e.c_min;
        e.c_max = e.c_max < tail.c_max ? tail.c_max : e.c_max;
        e.h_min = tail.h_min < e.h_min ? tail.h_min : e.h_min;
        if (!tail.valid) sum += std::numeric_limits<double>::quiet_NaN();
    }
    e.valid = (sum == 0.0) && e.c_min >= 0.0 && e.h_min >= 0.0;
    return e;
}

// One wrapper a path, each with the width that keeps its accumulators in registers (COBOTSAFE_SIMD_FUNCTION
// inlines one body into all three).
#if COBOTSAFE_SIMD_PATHS
COBOTSAFE_TARGET_AVX512 Extent extent_on_avx512(const double* __restrict points, const double* __restrict c,
                                                const double* __restrict h, std::size_t n) {
    return extent_lanes_body<8, 2>(points, c, h, n);
}
COBOTSAFE_TARGET_AVX2 Extent extent_on_avx2(const double* __restrict points, const double* __restrict c,
                                            const double* __restrict h, std::size_t n) {
    return extent_lanes_body<4, 1>(points, c, h, n);
}
#endif
__attribute__((noinline)) Extent extent_on_portable(const double* __restrict points, const double* __restrict c,
                                                    const double* __restrict h, std::size_t n) {
    return extent_lanes_body<2, 1>(points, c, h, n);
}

Extent extent_lanes(const double* points, const double* c, const double* h, std::size_t n) {
#if COBOTSAFE_SIMD_PATHS
    switch (loaded_simd_path) {
        case SimdPath::avx512: return extent_on_avx512(points, c, h, n);
        case SimdPath::avx2: return extent_on_avx2(points, c, h, n);
        case SimdPath::portable: break;
    }
#endif
    return extent_on_portable(points, c, h, n);
}

}  // namespace

Extent cloud_extent(const double* points, const double* c, const double* h, std::size_t n) noexcept {
    return extent_lanes(points, c, h, n);
}

#else

Extent cloud_extent(const double* points, const double* c, const double* h, std::size_t n) noexcept {
    return point_extent(points, c, h, 0, n);
}

#endif

void count_keys(const std::uint32_t* key, std::size_t n, std::size_t total, std::uint32_t* counts) noexcept {
    std::memset(counts, 0, sizeof(std::uint32_t) * total);
    // The cloud in eight contiguous runs, counted a point of each in turn: a run of points in one cell (a
    // row of a depth frame) is a chain of increments of one counter, each waiting on the last one's store, and
    // the runs' chains overlap. Two runs rarely meet in one cell at the same time (then they only wait).
    constexpr std::size_t streams = 8;
    const std::size_t q = n / streams;
    for (std::size_t i = 0; i < q; ++i)
        for (std::size_t st = 0; st < streams; ++st) ++counts[key[st * q + i]];
    for (std::size_t i = streams * q; i < n; ++i) ++counts[key[i]];
}

}  // namespace cobotsafe::detail
