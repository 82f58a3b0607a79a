// The batched solve's loops (batch.cpp) with AVX2 intrinsics, for a range batch on the avx2 path: the first tests
// and the packing (pack_range), the list and gather of the searches four pairs a step, and make_problem, end_values
// and end_decision (ratio_ends), second_end (second_ends) and newton_lane_step (newton_round) eight lanes a step as
// two vectors, with one evaluate() for the three. batch_avx512.hpp's operations in the same order (no FMA, no contraction), so every lane
// is bit for bit the portable loops'. Included by batch.cpp only, inside its intrinsics section (x86-64 GCC or
// Clang).
//
// Why intrinsics: GCC 12 compiles the portable loops for AVX2 as well, but not the packing (each pair written to
// the next free entry: a scalar loop, a fifth of W's time without pruning), nor the list and gather of the searches;
// and in the ends it keeps every select of ratio.hpp as a compare and a blend over all the lanes, with 123 moves
// for 4 pairs (docs/benchmarks.md, roofline). AVX2 has no mask registers: a mask here is a vector of all-ones or
// all-zeros lanes (a compare's), a masked operation of AVX-512 is the operation and a blendv (or an and, for a
// zero-masked one), and a compress store is a permutation from a table of the 16 lane patterns (Compress) stored
// whole: the lanes past the packed ones are slack that the next group overwrites (every array has
// pair_batch_size entries and a group writes at most its own four past the count).
#pragma once

#include <immintrin.h>

#include <array>
#include <cstdint>
#include <limits>

#include "batch.hpp"
#include "ratio.hpp"

namespace cobotsafe::detail::avx2 {

#define COBOTSAFE_AVX2_INLINE __attribute__((target("avx2"), always_inline)) inline
// GCC schedules these loops before register allocation too, minding the 16 registers (-fschedule-insns
// -fsched-pressure, off by default on x86-64): it interleaves the independent chains of a step better, and the
// options change no operation (contraction stays off, and AVX2 without FMA has none to contract). W without pruning
// 3.8 % faster on the avx2 path (paired A/B, docs/benchmarks.md).
#if defined(__clang__)
#define COBOTSAFE_AVX2_FUNCTION __attribute__((target("avx2")))
#else
#define COBOTSAFE_AVX2_FUNCTION __attribute__((target("avx2"), optimize("schedule-insns", "sched-pressure")))
#endif

using V = __m256d;
using Mask = __m256d;  // lanes of all ones (true) or all zeros (false), as a compare gives them

COBOTSAFE_AVX2_INLINE V broadcast(double x) { return _mm256_set1_pd(x); }
COBOTSAFE_AVX2_INLINE V add(V a, V b) { return _mm256_add_pd(a, b); }
COBOTSAFE_AVX2_INLINE V sub(V a, V b) { return _mm256_sub_pd(a, b); }
COBOTSAFE_AVX2_INLINE V mul(V a, V b) { return _mm256_mul_pd(a, b); }
COBOTSAFE_AVX2_INLINE V div(V a, V b) { return _mm256_div_pd(a, b); }
COBOTSAFE_AVX2_INLINE V sqrt(V x) { return _mm256_sqrt_pd(x); }
// a0 b0 + a1 b1 + a2 b2, left to right (linalg.hpp's dot3).
COBOTSAFE_AVX2_INLINE V dot(V a0, V a1, V a2, V b0, V b1, V b2) {
    return add(add(mul(a0, b0), mul(a1, b1)), mul(a2, b2));
}
// max_of(a, b) = (a < b) ? b : a: vmaxpd(b, a) = (b > a) ? b : a, a where either is a NaN or both are zeros (the
// same rule as AVX-512's vmaxpd, batch_avx512.hpp).
COBOTSAFE_AVX2_INLINE V max_of(V a, V b) { return _mm256_max_pd(b, a); }
// min_of(a, b) = (b < a) ? b : a = vminpd(b, a).
COBOTSAFE_AVX2_INLINE V min_of(V a, V b) { return _mm256_min_pd(b, a); }
// |x|: the sign bit cleared, as AVX-512's vpandq in _mm512_abs_pd.
COBOTSAFE_AVX2_INLINE V abs(V x) { return _mm256_andnot_pd(broadcast(-0.0), x); }

// c ? a : b, lane by lane
COBOTSAFE_AVX2_INLINE V select(Mask c, V a, V b) { return _mm256_blendv_pd(b, a, c); }
// c ? x : +0.0 (AVX-512's zero-masked move)
COBOTSAFE_AVX2_INLINE V zero_unless(Mask c, V x) { return _mm256_and_pd(c, x); }
COBOTSAFE_AVX2_INLINE Mask both(Mask a, Mask b) { return _mm256_and_pd(a, b); }
COBOTSAFE_AVX2_INLINE Mask either(Mask a, Mask b) { return _mm256_or_pd(a, b); }
COBOTSAFE_AVX2_INLINE Mask but_not(Mask a, Mask b) { return _mm256_andnot_pd(b, a); }  // a & ~b
COBOTSAFE_AVX2_INLINE bool any(Mask m) { return _mm256_movemask_pd(m) != 0; }
COBOTSAFE_AVX2_INLINE Mask greater(V a, V b) { return _mm256_cmp_pd(a, b, _CMP_GT_OQ); }
COBOTSAFE_AVX2_INLINE Mask greater_equal(V a, V b) { return _mm256_cmp_pd(a, b, _CMP_GE_OQ); }
COBOTSAFE_AVX2_INLINE Mask less(V a, V b) { return _mm256_cmp_pd(a, b, _CMP_LT_OQ); }
COBOTSAFE_AVX2_INLINE Mask less_equal(V a, V b) { return _mm256_cmp_pd(a, b, _CMP_LE_OQ); }
COBOTSAFE_AVX2_INLINE Mask equal(V a, V b) { return _mm256_cmp_pd(a, b, _CMP_EQ_OQ); }
COBOTSAFE_AVX2_INLINE V load(const double* p) { return _mm256_loadu_pd(p); }
COBOTSAFE_AVX2_INLINE void store(double* p, V x) { _mm256_storeu_pd(p, x); }

// The 32-bit lane indices of vpermd that move the 64-bit lanes set in a 4-bit pattern to the front, in order (the
// compress store AVX2 lacks); the lanes after them repeat lane 0, slack.
struct Compress {
    alignas(32) std::array<std::array<std::int32_t, 8>, 16> index{};
    constexpr Compress() {
        for (unsigned pattern = 0; pattern < 16; ++pattern) {
            unsigned to = 0;
            for (unsigned lane = 0; lane < 4; ++lane) {
                if ((pattern >> lane & 1u) == 0) continue;
                index[pattern][2 * to] = static_cast<std::int32_t>(2 * lane);
                index[pattern][2 * to + 1] = static_cast<std::int32_t>(2 * lane + 1);
                ++to;
            }
        }
    }
};
inline constexpr Compress compress_table{};

COBOTSAFE_AVX2_INLINE __m256i compress_index(unsigned pattern) {
    return _mm256_load_si256(reinterpret_cast<const __m256i*>(compress_table.index[pattern].data()));
}
COBOTSAFE_AVX2_INLINE V compress(V x, __m256i index) {
    return _mm256_castsi256_pd(_mm256_permutevar8x32_epi32(_mm256_castpd_si256(x), index));
}
COBOTSAFE_AVX2_INLINE __m256i compress(__m256i x, __m256i index) { return _mm256_permutevar8x32_epi32(x, index); }
// The lane bits of the first `count` lanes of four.
COBOTSAFE_AVX2_INLINE unsigned first_lanes(std::size_t count) { return count >= 4 ? 0xFu : (1u << count) - 1u; }
// Lanes j .. j + 3 as 64-bit integers (packed pair or batch entry numbers).
COBOTSAFE_AVX2_INLINE __m256i lane_numbers(std::size_t j) {
    return _mm256_add_epi64(_mm256_set1_epi64x(static_cast<long long>(j)), _mm256_setr_epi64x(0, 1, 2, 3));
}

// ---- The first tests and the packing (batch.cpp's classify_pairs and pack_pairs, for a range of points) ----

// The segment's numbers that the first tests read, broadcast once a batch.
struct PackConstants {
    V zone2, zero;              // in_contact_zone's squared radius (zone2_of) [m^2]; 0
    V ax, ay, az, bx, by, bz;   // [m] a, r_ba
    V vx, vy, vz, dx, dy, dz;   // [m/s] va, vb - va
    V inv_rba2, l1_const;       // [1/m^2], [m^2/s]
};

// x, y, z of the four points whose 12 coordinates v0, v1, v2 hold in order (x0 y0 z0 x1 | y1 z1 x2 y2 |
// z2 x3 y3 z3): two blends and a permute a coordinate.
COBOTSAFE_AVX2_INLINE void deinterleave_xyz(V v0, V v1, V v2, V& x, V& y, V& z) {
    // x0 x1 x2 x3 = v0[0] v0[3] v1[2] v2[1]: blended into x0 x3 x2 x1, permuted.
    x = _mm256_permute4x64_pd(_mm256_blend_pd(_mm256_blend_pd(v0, v1, 0b0100), v2, 0b0010), 0b01101100);
    // y0 y1 y2 y3 = v0[1] v1[0] v1[3] v2[2]: blended into y1 y0 y3 y2, swapped in each half.
    y = _mm256_permute_pd(_mm256_blend_pd(_mm256_blend_pd(v1, v0, 0b0010), v2, 0b0100), 0b0101);
    // z0 z1 z2 z3 = v0[2] v1[1] v2[0] v2[3]: blended into z2 z1 z0 z3, permuted.
    z = _mm256_permute4x64_pd(_mm256_blend_pd(_mm256_blend_pd(v2, v1, 0b0010), v0, 0b0100), 0b11000110);
}

// The four pairs from pair i of points pts (the range's), c cs and 1/m_H hs (null: 0), of which the `valid` lane
// bits are pairs of the batch: classify_pairs' tests and pack_pairs' packing, the packed entries compressed into
// place. As batch.cpp's AVX-512 pack_group, it leaves r = point - a in px, py, pz and make_problem's s_line, l1 and
// |w0|^2 (proj, dvr + l1_const and D2, the same operations) in s_line, l1 and D2, for problem_group.
template <Criterion C>
COBOTSAFE_AVX2_INLINE void pack_group(const PackConstants& k, const double* pts, const double* cs, const double* hs,
                                      std::size_t i, unsigned valid, PairBatch& b, std::size_t& m,
                                      std::size_t& singles) {
    V x, y, z;
    deinterleave_xyz(load(pts), load(pts + 4), load(pts + 8), x, y, z);
    const V c = load(cs), h = hs ? load(hs) : k.zero;
    // axis_distance2 and l_max_at, r = point - a.
    const V rx = sub(x, k.ax), ry = sub(y, k.ay), rz = sub(z, k.az);
    const V proj = mul(dot(rx, ry, rz, k.bx, k.by, k.bz), k.inv_rba2);
    // std::clamp(proj, 0, 1) as max_of(min_of(proj, 1), 0), NaN kept (batch_avx512.hpp's problem_group says why)
    const V t = max_of(min_of(proj, broadcast(1.0)), k.zero);
    const V wx = sub(rx, mul(t, k.bx)), wy = sub(ry, mul(t, k.by)), wz = sub(rz, mul(t, k.bz));
    const V D2 = dot(wx, wy, wz, wx, wy, wz);
    const V l0 = dot(k.vx, k.vy, k.vz, rx, ry, rz);
    const V dvr = dot(k.dx, k.dy, k.dz, rx, ry, rz);
    const V l1 = add(add(l0, dvr), k.l1_const);
    const V l_max = select(less(l0, l1), l1, l0);  // std::max(l0, l1)
    const unsigned special = static_cast<unsigned>(_mm256_movemask_pd(less_equal(D2, k.zone2)));
    const unsigned away = static_cast<unsigned>(_mm256_movemask_pd(less_equal(l_max, k.zero)));
    const __m256i index = lane_numbers(i);
    const unsigned zone = special & valid;
    if (zone != 0) {  // rare where a person keeps d_min from the robot (W: never)
        _mm256_storeu_si256(reinterpret_cast<__m256i*>(b.singles + singles), compress(index, compress_index(zone)));
        singles += static_cast<std::size_t>(__builtin_popcount(zone));
    }
    const unsigned keep = ~(special | away) & valid;
    const __m256i to_front = compress_index(keep);
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(b.solved + m), compress(index, to_front));
    store(b.px + m, compress(rx, to_front)), store(b.py + m, compress(ry, to_front));
    store(b.pz + m, compress(rz, to_front)), store(b.s_line + m, compress(proj, to_front));
    store(b.l1 + m, compress(add(dvr, k.l1_const), to_front)), store(b.D2 + m, compress(D2, to_front));
    store(b.pc + m, compress(c, to_front)), store(b.ph + m, compress(h, to_front));
    m += static_cast<std::size_t>(__builtin_popcount(keep));
}

// classify_pairs and pack_pairs for a range of points, four pairs a step: the same operations in the same order and
// the same tests (in_contact_zone's D2 <= zone2, l_max <= 0). The last n mod 4 pairs from a zeroed copy, so that no
// load reads past the cloud. Returns the number packed.
template <Criterion C>
COBOTSAFE_AVX2_FUNCTION std::size_t pack_range(const SegmentSetup& seg, const PairSource& cloud, PairBatch& b) {
    const std::size_t n = b.n, first = b.point[0];
    const double* pts = cloud.points + 3 * first;
    const double* cs = cloud.c + first;
    const double* hs = cloud.h ? cloud.h + first : nullptr;
    PackConstants k;
    k.zone2 = broadcast(zone2_of<C>(seg)), k.zero = _mm256_setzero_pd();
    k.ax = broadcast(seg.a[0]), k.ay = broadcast(seg.a[1]), k.az = broadcast(seg.a[2]);
    k.bx = broadcast(seg.rba[0]), k.by = broadcast(seg.rba[1]), k.bz = broadcast(seg.rba[2]);
    k.vx = broadcast(seg.va[0]), k.vy = broadcast(seg.va[1]), k.vz = broadcast(seg.va[2]);
    k.dx = broadcast(seg.dv[0]), k.dy = broadcast(seg.dv[1]), k.dz = broadcast(seg.dv[2]);
    k.inv_rba2 = broadcast(seg.inv_rba2), k.l1_const = broadcast(seg.l1_const);
    std::size_t m = 0, singles = 0, i = 0;
    for (; i + 4 <= n; i += 4) pack_group<C>(k, pts + 3 * i, cs + i, hs ? hs + i : nullptr, i, 0xFu, b, m, singles);
    if (i < n) {
        alignas(32) double tail_pts[12] = {}, tail_c[4] = {}, tail_h[4] = {};
        for (std::size_t q = 0; q < n - i; ++q) {
            for (int d = 0; d < 3; ++d) tail_pts[3 * q + d] = pts[3 * (i + q) + d];
            tail_c[q] = cs[i + q], tail_h[q] = hs ? hs[i + q] : 0.0;
        }
        pack_group<C>(k, tail_pts, tail_c, tail_h, i, first_lanes(n - i), b, m, singles);
    }
    b.n_single = singles;
    return m;
}

// solve()'s list of the packed pairs whose minimum is not at the end tested first (end_state == end_second), in
// order, four a step. Returns their count.
COBOTSAFE_AVX2_FUNCTION inline std::size_t list_second(PairBatch& b) {
    const V second = broadcast(double(end_second));
    std::size_t left = 0;
    for (std::size_t j = 0; j < b.m; j += 4) {
        const unsigned hit =
            static_cast<unsigned>(_mm256_movemask_pd(equal(load(b.end_state + j), second))) & first_lanes(b.m - j);
        _mm256_storeu_si256(reinterpret_cast<__m256i*>(b.searched + left),
                            compress(lane_numbers(j), compress_index(hit)));
        left += static_cast<std::size_t>(__builtin_popcount(hit));
    }
    return left;
}

// gather_searches four searches a step with gathers (masked: the lanes past `left` read nothing and get zeros).
COBOTSAFE_AVX2_INLINE void gather_lanes(const double* from, double* to, __m256i j, Mask valid) {
    store(to, _mm256_mask_i64gather_pd(_mm256_setzero_pd(), from, j, valid, 8));
}

template <Criterion C>
COBOTSAFE_AVX2_FUNCTION void gather_searches(PairBatch& b, std::size_t left) {
    for (std::size_t q = 0; q < left; q += 4) {
        const std::size_t lanes = left - q < 4 ? left - q : 4;
        const Mask valid = _mm256_castsi256_pd(
            _mm256_cmpgt_epi64(_mm256_set1_epi64x(static_cast<long long>(lanes)), _mm256_setr_epi64x(0, 1, 2, 3)));
        const __m256i j = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(b.searched + q));
        gather_lanes(b.s_line, b.n_s_line + q, j, valid), gather_lanes(b.m2, b.n_m2 + q, j, valid);
        gather_lanes(b.s0, b.n_s0 + q, j, valid), gather_lanes(b.L0, b.n_L0 + q, j, valid);
        gather_lanes(b.l1, b.n_l1 + q, j, valid), gather_lanes(b.Q0, b.n_Q0 + q, j, valid);
        gather_lanes(b.Q1, b.n_Q1 + q, j, valid), gather_lanes(b.Q2, b.n_Q2 + q, j, valid);
        gather_lanes(b.eps, b.n_eps + q, j, valid);
        if constexpr (rule_of(C).contact_term)
            gather_lanes(b.pc, b.n_c + q, j, valid);
        else
            store(b.n_c + q, _mm256_setzero_pd());
        gather_lanes(b.lo, b.n_lo + q, j, valid), gather_lanes(b.hi, b.n_hi + q, j, valid);
        gather_lanes(b.first_lo, b.n_first_lo + q, j, valid);
        gather_lanes(b.phi_first, b.n_phi_lo + q, j, valid);  // until second_ends puts phi at both ends
    }
}

// wanted_lanes (batch.hpp) for eight packed pairs from j, as two compares of four.
COBOTSAFE_AVX2_FUNCTION inline unsigned wanted_lanes(const PairBatch& b, std::size_t j, double threshold) {
    const V solved = broadcast(double(end_solved)), limit = broadcast(threshold);
    unsigned want = 0;
    for (std::size_t h = 0; h < 8; h += 4) {
        const Mask unsolved = _mm256_cmp_pd(load(b.end_state + j + h), solved, _CMP_NEQ_UQ);
        const Mask low = _mm256_cmp_pd(load(b.end_delta + j + h), limit, _CMP_NGT_UQ);
        want |= static_cast<unsigned>(_mm256_movemask_pd(either(unsolved, low))) << h;
    }
    const std::size_t lanes = b.m - j < 8 ? b.m - j : 8;
    return want & ((1u << lanes) - 1u);
}

// ---- The ratio's loops (batch_avx512.hpp's, lane for lane) ----
//
// Written once for a type W of lanes: V (four pairs) or Two (eight, as two vectors). The loops run Two (Step): the
// make_problem + ends step is a chain of dependent square roots and divisions (docs/benchmarks.md, roofline) about
// as long as the out-of-order window; two groups, each operation done for both, give the core two independent chains
// in the same instructions (5 % faster than one group a step, though the two spill more of the 16 registers). Every count of lanes here is a multiple of 8
// (batch.cpp's whole_vectors), and the uniform branches (no lane with c > 0) are taken for the eight lanes at once,
// as on AVX-512.

// Eight lanes as two vectors; a V converts to Two (the same value in both), so that the constants serve both.
struct Two {
    V a, b;
    Two() = default;
    COBOTSAFE_AVX2_INLINE Two(V x) : a(x), b(x) {}  // NOLINT: the implicit broadcast is the point
    COBOTSAFE_AVX2_INLINE Two(V x, V y) : a(x), b(y) {}
};

#define COBOTSAFE_AVX2_TWO_UNARY(name) \
    COBOTSAFE_AVX2_INLINE Two name(Two x) { return {name(x.a), name(x.b)}; }
#define COBOTSAFE_AVX2_TWO_BINARY(name) \
    COBOTSAFE_AVX2_INLINE Two name(Two x, Two y) { return {name(x.a, y.a), name(x.b, y.b)}; }

// vmaxpd(a, b) and vminpd(a, b) as written (the operand order of batch_avx512.hpp's raw intrinsics).
COBOTSAFE_AVX2_INLINE V vmax(V a, V b) { return _mm256_max_pd(a, b); }
COBOTSAFE_AVX2_INLINE V vmin(V a, V b) { return _mm256_min_pd(a, b); }
COBOTSAFE_AVX2_INLINE Mask not_equal(V a, V b) { return _mm256_cmp_pd(a, b, _CMP_NEQ_UQ); }  // NaN: true
COBOTSAFE_AVX2_INLINE Mask not_greater(V a, V b) { return _mm256_cmp_pd(a, b, _CMP_NGT_UQ); }  // NaN: true

COBOTSAFE_AVX2_TWO_BINARY(add)
COBOTSAFE_AVX2_TWO_BINARY(sub)
COBOTSAFE_AVX2_TWO_BINARY(mul)
COBOTSAFE_AVX2_TWO_BINARY(div)
COBOTSAFE_AVX2_TWO_UNARY(sqrt)
COBOTSAFE_AVX2_TWO_UNARY(abs)
COBOTSAFE_AVX2_TWO_BINARY(max_of)
COBOTSAFE_AVX2_TWO_BINARY(min_of)
COBOTSAFE_AVX2_TWO_BINARY(vmax)
COBOTSAFE_AVX2_TWO_BINARY(vmin)
COBOTSAFE_AVX2_TWO_BINARY(zero_unless)
COBOTSAFE_AVX2_TWO_BINARY(both)
COBOTSAFE_AVX2_TWO_BINARY(either)
COBOTSAFE_AVX2_TWO_BINARY(but_not)
COBOTSAFE_AVX2_TWO_BINARY(greater)
COBOTSAFE_AVX2_TWO_BINARY(greater_equal)
COBOTSAFE_AVX2_TWO_BINARY(less)
COBOTSAFE_AVX2_TWO_BINARY(less_equal)
COBOTSAFE_AVX2_TWO_BINARY(equal)
COBOTSAFE_AVX2_TWO_BINARY(not_equal)
COBOTSAFE_AVX2_TWO_BINARY(not_greater)
COBOTSAFE_AVX2_INLINE Two dot(Two a0, Two a1, Two a2, Two b0, Two b1, Two b2) {
    return add(add(mul(a0, b0), mul(a1, b1)), mul(a2, b2));
}
COBOTSAFE_AVX2_INLINE Two select(Two c, Two x, Two y) { return {select(c.a, x.a, y.a), select(c.b, x.b, y.b)}; }
COBOTSAFE_AVX2_INLINE bool any(Two m) { return any(_mm256_or_pd(m.a, m.b)); }
COBOTSAFE_AVX2_INLINE void store(double* p, Two x) { store(p, x.a), store(p + 4, x.b); }

// W's lanes from p on.
template <class W>
COBOTSAFE_AVX2_INLINE W load_lanes(const double* p) {
    if constexpr (sizeof(W) == sizeof(V))
        return load(p);
    else
        return Two{load(p), load(p + 4)};
}

// The segment's numbers that make_problem and evaluate read, and the constants, broadcast once a batch.
struct RatioConstants {
    V zero, one, two, half, inf;
    V bx, by, bz, dvx, dvy, dvz, vax, vay, vaz;  // r_ba [m], vb - va, va [m/s]
    V d2, residual, residual_part, rho, inv_T;
    V k0[6], k1[6], k2[6], k0r[3], k1r[3], k2r[3], h0r[3], rkr[3];
    V two_d2;               // 2 |r_ba|^2 [m^2] (evaluate's 2 d2, the same product)
    V nu2, seg_eps, d2_13;  // nu^2 [m^2/kg^2], the segment's slack, 13 |r_ba|^2 (make_problem's, the same product)
    bool capsule;           // rho > 0
    bool slack;             // nu > 0: make_problem's slack (with c > 0 per pair)
};

COBOTSAFE_AVX2_INLINE RatioConstants ratio_constants(const SegmentSetup& seg, double inv_T) {
    RatioConstants k;
    k.zero = _mm256_setzero_pd(), k.one = broadcast(1.0), k.two = broadcast(2.0), k.half = broadcast(0.5);
    k.inf = broadcast(infinity);
    k.bx = broadcast(seg.rba[0]), k.by = broadcast(seg.rba[1]), k.bz = broadcast(seg.rba[2]);
    k.dvx = broadcast(seg.dv[0]), k.dvy = broadcast(seg.dv[1]), k.dvz = broadcast(seg.dv[2]);
    k.vax = broadcast(seg.va[0]), k.vay = broadcast(seg.va[1]), k.vaz = broadcast(seg.va[2]);
    k.d2 = broadcast(seg.rba2), k.two_d2 = broadcast(2.0 * seg.rba2);
    const double residual = dot3(seg.dv, seg.rba);  // make_problem's, per segment
    k.residual = broadcast(residual), k.residual_part = broadcast(std::max(0.0, -residual));
    k.rho = broadcast(seg.radius), k.inv_T = broadcast(inv_T);
    for (int i = 0; i < 6; ++i)
        k.k0[i] = broadcast(seg.k0_form[i]), k.k1[i] = broadcast(seg.k1_half_form[i]),
        k.k2[i] = broadcast(seg.k2_form[i]);
    for (int i = 0; i < 3; ++i) {
        k.k0r[i] = broadcast(seg.k0_rba[i]), k.k1r[i] = broadcast(seg.k1_rba[i]), k.k2r[i] = broadcast(seg.k2_rba[i]);
        k.h0r[i] = broadcast(seg.h0_rba[i]), k.rkr[i] = broadcast(seg.rba_k_rba[i]);
    }
    k.nu2 = broadcast(seg.nu * seg.nu), k.seg_eps = broadcast(seg.eps), k.d2_13 = broadcast(13.0 * seg.rba2);
    k.capsule = seg.radius > 0.0;
    k.slack = seg.nu > 0.0;
    return k;
}

// form6: k0 m0 + ... + k5 m5, left to right.
template <class W>
COBOTSAFE_AVX2_INLINE W form6(const V* k, const W* mono) {
    W f = add(mul(k[0], mono[0]), mul(k[1], mono[1]));
    for (int i = 2; i < 6; ++i) f = add(f, mul(k[i], mono[i]));
    return f;
}

// B >> 1 for 64-bit integers, arithmetic (AVX2 has vpsraq only from AVX-512): the logical shift with the sign bit
// put back, which a shift by one leaves in both of the top two bits.
COBOTSAFE_AVX2_INLINE __m256i halve_bits(__m256i x) {
    return _mm256_or_si256(_mm256_srli_epi64(x, 1),
                           _mm256_and_si256(x, _mm256_set1_epi64x(std::numeric_limits<std::int64_t>::min())));
}

// sqrt_ratio_bound on the bits of four lanes (ratio.hpp's integer operations).
COBOTSAFE_AVX2_INLINE V sqrt_ratio_bound(V x, V y) {
    const __m256i bits =
        _mm256_add_epi64(_mm256_sub_epi64(halve_bits(_mm256_castpd_si256(x)), halve_bits(_mm256_castpd_si256(y))),
                         _mm256_set1_epi64x((std::int64_t{1023} << 52) + sqrt_ratio_slack_bits));
    return max_of(_mm256_castsi256_pd(bits), broadcast(std::numeric_limits<double>::min()));
}
COBOTSAFE_AVX2_TWO_BINARY(sqrt_ratio_bound)

#undef COBOTSAFE_AVX2_TWO_UNARY
#undef COBOTSAFE_AVX2_TWO_BINARY

// make_problem for the packed pairs from j (batch_avx512.hpp's problem_group): from pack_group's r, s_line, l1 and
// |w0|^2, the fields that evaluate(), end_decision() and the searches read, into the batch.
template <Criterion C, class W>
COBOTSAFE_AVX2_INLINE void problem_group(const RatioConstants& k, PairBatch& b, std::size_t j) {
    const W rx = load_lanes<W>(b.px + j), ry = load_lanes<W>(b.py + j), rz = load_lanes<W>(b.pz + j);
    const W c = rule_of(C).contact_term ? load_lanes<W>(b.pc + j) : W(k.zero), h = load_lanes<W>(b.ph + j);
    const W s_line = load_lanes<W>(b.s_line + j);
    const W px = sub(rx, mul(s_line, k.bx)), py = sub(ry, mul(s_line, k.by)), pz = sub(rz, mul(s_line, k.bz));
    const W m2 = dot(px, py, pz, px, py, pz);
    const W s0 = max_of(min_of(s_line, k.one), k.zero);  // std::clamp(s_line, 0, 1)
    const W wx = sub(rx, mul(s0, k.bx)), wy = sub(ry, mul(s0, k.by)), wz = sub(rz, mul(s0, k.bz));
    const W vx = add(k.vax, mul(s0, k.dvx)), vy = add(k.vay, mul(s0, k.dvy)), vz = add(k.vaz, mul(s0, k.dvz));
    const W L0 = add(add(dot(vx, vy, vz, wx, wy, wz), mul(mul(s0, s0), k.residual)), mul(s0, k.residual_part));
    const W mono[6] = {mul(wx, wx), mul(wy, wy), mul(wz, wz), mul(wx, wy), mul(wx, wz), mul(wy, wz)};
    const W f0 = form6(k.k0, mono), f1 = form6(k.k1, mono), f2 = form6(k.k2, mono);
    const W g2 = dot(k.k2r[0], k.k2r[1], k.k2r[2], wx, wy, wz);
    const W m_rba_w0 = add(dot(k.k0r[0], k.k0r[1], k.k0r[2], wx, wy, wz),
                           mul(s0, add(dot(k.k1r[0], k.k1r[1], k.k1r[2], wx, wy, wz), mul(s0, g2))));
    const W rba_m_rba = add(k.rkr[0], mul(s0, add(k.rkr[1], mul(s0, k.rkr[2]))));
    const W w0w0 = load_lanes<W>(b.D2 + j), w0rba = dot(wx, wy, wz, k.bx, k.by, k.bz);
    const W Q0 = add(add(f0, mul(s0, add(mul(k.two, f1), mul(s0, f2)))), mul(h, w0w0));
    const W Q1 = sub(mul(k.two, sub(add(f1, mul(s0, f2)), m_rba_w0)), mul(mul(k.two, h), w0rba));
    const W Q2 = add(add(sub(f2, mul(k.two, add(dot(k.h0r[0], k.h0r[1], k.h0r[2], wx, wy, wz), mul(s0, g2)))),
                         rba_m_rba),
                     mul(h, k.d2));
    W eps = k.zero;
    const W contact_term = greater(c, k.zero);
    if (rule_of(C).contact_term && k.slack && any(contact_term)) {
        const W eta2 = mul(k.nu2, add(mul(broadcast(16.0), w0w0), k.d2_13));
        const W t = sub(k.one, s0);
        const W q_lo = add(sub(Q0, mul(s0, Q1)), mul(mul(s0, s0), Q2));
        const W q_hi = add(Q0, mul(t, add(Q1, mul(t, Q2))));
        const W q_ends = min_of(q_lo, q_hi);
        const W minus_Q1 = sub(k.zero, Q1);  // -Q1 up to the sign of a zero, which no compare sees
        const W vertex = both(both(greater(Q2, k.zero), greater(minus_Q1, mul(mul(broadcast(-2.0), s0), Q2))),
                              less(minus_Q1, mul(mul(k.two, t), Q2)));
        const W num = select(vertex, sub(mul(mul(broadcast(4.0), Q0), Q2), mul(Q1, Q1)), q_ends);
        const W den = select(vertex, mul(broadcast(4.0), Q2), k.one);
        const W tight = both(greater(num, k.zero), greater(mul(num, num), mul(eta2, mul(den, den))));
        // vmin(bound, slack), as batch_avx512.hpp's masked vminpd: a NaN bound gives the slack
        const W pair_eps = select(tight, vmin(sqrt_ratio_bound(mul(eta2, den), num), k.seg_eps), k.seg_eps);
        eps = zero_unless(contact_term, pair_eps);
    }
    store(b.m2 + j, m2), store(b.s0 + j, s0), store(b.L0 + j, L0);
    store(b.Q0 + j, Q0), store(b.Q1 + j, Q1), store(b.Q2 + j, Q2), store(b.eps + j, eps);
}

// A search's or an end's problem, as far as evaluate() reads it (RatioProblem's fields), in W's lanes.
template <class W>
struct LaneProblem {
    W s_line, m2, s0, L0, l1, Q0, Q1, Q2, eps, c;
    W contact_term;  // c > 0
};

template <class W>
struct LanePoint {
    W A, A1, A2, L;  // RatioPoint's
};

// evaluate() in W's lanes, A'' only With_A2: the selects of the capsule and of the contact term as blends of the
// values with and without the term, the contact term skipped where no lane has c > 0.
template <bool With_A2, class W>
COBOTSAFE_AVX2_INLINE LanePoint<W> evaluate(const RatioConstants& k, const LaneProblem<W>& p, W s) {
    const W e = sub(s, p.s_line);
    const W de = mul(k.d2, e);
    const W D2 = add(p.m2, mul(de, e));
    W G = D2, G1 = mul(k.two, de), G2 = k.two_d2;
    if (k.capsule) {  // capsule = (rho > 0) & (D > 0)
        const W D = sqrt(D2);
        const W inv_D = div(k.one, D);
        const W D1 = mul(de, inv_D);
        const W capsule = greater(D, k.zero);
        G = select(capsule, sub(D2, mul(k.rho, D)), G);
        G1 = select(capsule, sub(G1, mul(k.rho, D1)), G1);
        if (With_A2) {
            const W Dss = mul(sub(k.d2, mul(D1, D1)), inv_D);
            G2 = select(capsule, sub(G2, mul(k.rho, Dss)), G2);
        }
    }
    LanePoint<W> v;
    v.A = mul(G, k.inv_T), v.A1 = mul(G1, k.inv_T), v.A2 = With_A2 ? mul(G2, k.inv_T) : W(k.zero);
    const W u = sub(s, p.s0);
    if (any(p.contact_term)) {  // contact = (c > 0) & (S > eps)
        const W Q = max_of(add(p.Q0, mul(u, add(p.Q1, mul(u, p.Q2)))), k.zero);
        const W S = sqrt(Q);
        const W inv_S = div(k.one, S);
        const W S1 = mul(add(mul(k.half, p.Q1), mul(p.Q2, u)), inv_S);
        const W contact = both(p.contact_term, greater(S, p.eps));
        v.A = select(contact, add(v.A, mul(p.c, sub(S, p.eps))), v.A);
        v.A1 = select(contact, add(v.A1, mul(p.c, S1)), v.A1);
        if (With_A2) {
            const W S2 = max_of(mul(sub(p.Q2, mul(S1, S1)), inv_S), k.zero);
            v.A2 = select(contact, add(v.A2, mul(p.c, S2)), v.A2);
        }
    }
    v.L = add(p.L0, mul(p.l1, u));
    return v;
}

// end_values and end_decision for the packed pairs from j (batch_avx512.hpp's ends_group), from problem_group's
// fields.
template <Criterion C, class W>
COBOTSAFE_AVX2_INLINE void ends_group(const RatioConstants& k, PairBatch& b, std::size_t j) {
    const W s_line = load_lanes<W>(b.s_line + j), m2 = load_lanes<W>(b.m2 + j), s0 = load_lanes<W>(b.s0 + j);
    const W L0 = load_lanes<W>(b.L0 + j), l1 = load_lanes<W>(b.l1 + j), Q0 = load_lanes<W>(b.Q0 + j);
    const W Q1 = load_lanes<W>(b.Q1 + j), Q2 = load_lanes<W>(b.Q2 + j), eps = load_lanes<W>(b.eps + j);
    const W c = rule_of(C).contact_term ? load_lanes<W>(b.pc + j) : W(k.zero);
    const W contact_term = greater(c, k.zero);
    // end_values: the part of [0, 1] where L > 0 (positive_interval's lo and hi, as in batch_avx512.hpp)
    const W root = sub(s0, div(L0, l1));
    const W rising = greater(l1, k.zero), falling = less(l1, k.zero);
    const W lo = zero_unless(rising, vmax(root, k.zero));      // max_of(0, root) = vmaxpd(root, 0)
    const W hi = select(falling, vmin(root, k.one), k.one);    // min_of(1, root) = vminpd(root, 1)
    // lower_end_first
    const W e_lo = sub(lo, s_line), e_hi = sub(hi, s_line);
    const W D2_lo = add(m2, mul(mul(k.d2, e_lo), e_lo)), D2_hi = add(m2, mul(mul(k.d2, e_hi), e_hi));
    const W L_lo = add(L0, mul(l1, sub(lo, s0))), L_hi = add(L0, mul(l1, sub(hi, s0)));
    const W lo_first = less_equal(mul(D2_lo, L_hi), mul(D2_hi, L_lo));
    const W s = select(lo_first, lo, hi);
    const LaneProblem<W> p{s_line, m2, s0, L0, l1, Q0, Q1, Q2, eps, c, contact_term};
    const LanePoint<W> v = evaluate<false>(k, p, s);  // A'' is not read at the first end
    const W A = v.A, A1 = v.A1, L = v.L;
    const W phi = sub(mul(A1, L), mul(A, l1));
    // ratio_at: L > 0 ? max_of(A, 0) / L : (A > 0 ? inf : 0)
    const W value = select(greater(L, k.zero), div(max_of(A, k.zero), L), zero_unless(greater(A, k.zero), k.inf));
    // end_decision
    const W flat = equal(l1, k.zero), nonempty = less(lo, hi);
    const W open = either(either(both(flat, greater(L0, k.zero)),
                                 but_not(both(rising, both(less(root, k.one), nonempty)), flat)),
                          but_not(but_not(both(greater(root, k.zero), nonempty), rising), flat));
    // (lo_first ? phi : -phi) >= 0: phi >= 0 at lo, -phi >= 0 (phi <= 0, for zeros of either sign too) at hi
    const W at_first = either(both(lo_first, greater_equal(phi, k.zero)), but_not(less_equal(phi, k.zero), lo_first));
    // windows: L0 + l1 (s_end - s0) is L above, the same operations
    const W windows =
        both(both(both(greater(eps, k.zero), contact_term), both(greater(value, k.zero), less(value, k.inf))),
             greater(mul(c, eps), mul(mul(broadcast(1e-7), value), L)));
    const W ok = both(open, nonempty);
    const W state = select(but_not(ok, at_first), broadcast(double(end_second)),
                           zero_unless(both(both(ok, at_first), windows), broadcast(double(end_windows))));
    store(b.lo + j, lo), store(b.hi + j, hi), store(b.first_lo + j, zero_unless(lo_first, k.one));
    store(b.phi_first + j, phi);
    store(b.end_delta + j, select(ok, value, k.inf));
    store(b.end_s + j, zero_unless(ok, s));
    store(b.end_state + j, state);
}

// The problem of the searches from q (batch.cpp's search_problem).
template <class W>
COBOTSAFE_AVX2_INLINE LaneProblem<W> search_problem(const RatioConstants& k, const PairBatch& b, std::size_t q) {
    LaneProblem<W> p;
    p.s_line = load_lanes<W>(b.n_s_line + q), p.m2 = load_lanes<W>(b.n_m2 + q), p.s0 = load_lanes<W>(b.n_s0 + q);
    p.L0 = load_lanes<W>(b.n_L0 + q), p.l1 = load_lanes<W>(b.n_l1 + q), p.Q0 = load_lanes<W>(b.n_Q0 + q);
    p.Q1 = load_lanes<W>(b.n_Q1 + q), p.Q2 = load_lanes<W>(b.n_Q2 + q), p.eps = load_lanes<W>(b.n_eps + q);
    p.c = load_lanes<W>(b.n_c + q);
    p.contact_term = greater(p.c, k.zero);
    return p;
}

// batch.cpp's second_ends (second_end, then the lanes' start) for the searches from q.
template <class W>
COBOTSAFE_AVX2_INLINE void second_end_group(const RatioConstants& k, PairBatch& b, std::size_t q) {
    const LaneProblem<W> p = search_problem<W>(k, b, q);
    const W lo = load_lanes<W>(b.n_lo + q), hi = load_lanes<W>(b.n_hi + q), phi_first = load_lanes<W>(b.n_phi_lo + q);
    const W lo_first = not_equal(load_lanes<W>(b.n_first_lo + q), k.zero);
    const W other = select(lo_first, hi, lo);
    const LanePoint<W> v = evaluate<false>(k, p, other);
    const W phi = sub(mul(v.A1, v.L), mul(v.A, p.l1));
    // (lo_first ? -phi : phi) >= 0: phi <= 0 at hi, or >= 0 at lo (zeros of either sign too)
    const W at_other = either(both(lo_first, less_equal(phi, k.zero)), but_not(greater_equal(phi, k.zero), lo_first));
    const W phi_lo = select(lo_first, phi_first, phi), phi_hi = select(lo_first, phi, phi_first);
    // newton_start
    const W regula = add(lo, mul(sub(hi, lo), div(phi_lo, sub(phi_lo, phi_hi))));
    const W inside = both(greater(regula, lo), less(regula, hi));
    const W s = select(at_other, other, select(inside, regula, mul(k.half, add(lo, hi))));
    const W done = zero_unless(at_other, k.one);
    store(b.n_phi_lo + q, phi_lo), store(b.n_phi_hi + q, phi_hi);
    store(b.n_done + q, done), store(b.n_A + q, v.A), store(b.n_L + q, v.L), store(b.n_s + q, s);
    store(b.n_step + q, sub(hi, lo));
    store(b.n_lo + q, select(at_other, s, lo)), store(b.n_hi + q, select(at_other, s, hi));
    store(b.n_final + q, done);
}

// newton_lane_step for the searches from q (batch.cpp's newton_round).
template <class W>
COBOTSAFE_AVX2_INLINE void newton_group(const RatioConstants& k, PairBatch& b, std::size_t q) {
    const LaneProblem<W> p = search_problem<W>(k, b, q);
    const W s = load_lanes<W>(b.n_s + q), last_step = load_lanes<W>(b.n_step + q);
    const LanePoint<W> v = evaluate<true>(k, p, s);
    const W f = sub(mul(v.A1, v.L), mul(v.A, p.l1));
    const W df = mul(v.A2, v.L);
    // newton_step_converged, and newton_minimum's order of tests
    const W rhs = mul(mul(mul(broadcast(2e-16), max_of(abs(v.A), broadcast(1e-300))), df), df);
    const W df_positive = greater(df, k.zero);
    const W converged = both(both(df_positive, greater(v.A2, k.zero)),
                             both(greater(rhs, k.zero), less_equal(mul(mul(f, f), v.A2), rhs)));
    const W stop = either(either(greater(load_lanes<W>(b.n_final + q), k.zero), equal(f, k.zero)), converged);
    const W below = less(f, k.zero);
    const W lo = select(below, s, load_lanes<W>(b.n_lo + q)), hi = select(below, load_lanes<W>(b.n_hi + q), s);
    const W mid = mul(k.half, add(lo, hi));
    const W newton = select(df_positive, sub(s, div(f, df)), mid);  // df > 0 ? s - f / df : mid
    // (newton > lo) & (newton < hi) & !(|newton - s| > last_step / 2), a NaN step not greater
    const W inside = both(both(greater(newton, lo), less(newton, hi)),
                          not_greater(abs(sub(newton, s)), mul(k.half, last_step)));
    const W next = select(inside, newton, mid);
    store(b.n_A + q, v.A), store(b.n_L + q, v.L);
    store(b.n_done + q, zero_unless(stop, k.one));
    store(b.n_final + q, zero_unless(less_equal(sub(hi, lo), broadcast(1e-15)), k.one));
    store(b.n_lo + q, lo), store(b.n_hi + q, hi);
    store(b.n_step + q, abs(sub(next, s)));
    store(b.n_s + q, select(stop, s, next));
}

// The lanes a step of the loops below: eight (four a step, W = V, was 5 % slower on W without pruning; sixteen, as
// four vectors, 8 % slower: docs/benchmarks.md).
using Step = Two;
constexpr std::size_t step_lanes = sizeof(Step) / sizeof(double);

// ratio_ends a step at a time: the whole vectors of `m` lanes (a multiple of 8, batch.cpp's whole_vectors).
template <Criterion C>
COBOTSAFE_AVX2_FUNCTION void ratio_ends(const SegmentSetup& seg, double inv_T, PairBatch& b, std::size_t m) {
    const RatioConstants k = ratio_constants(seg, inv_T);
    for (std::size_t j = 0; j < m; j += step_lanes) problem_group<C, Step>(k, b, j), ends_group<C, Step>(k, b, j);
}

// second_ends and newton_round a step at a time, over whole vectors `left` (a multiple of 8).
COBOTSAFE_AVX2_FUNCTION inline void second_ends(const SegmentSetup& seg, double inv_T, PairBatch& b,
                                                std::size_t left) {
    const RatioConstants k = ratio_constants(seg, inv_T);
    for (std::size_t q = 0; q < left; q += step_lanes) second_end_group<Step>(k, b, q);
}

COBOTSAFE_AVX2_FUNCTION inline void newton_round(const SegmentSetup& seg, double inv_T, PairBatch& b,
                                                 std::size_t left) {
    const RatioConstants k = ratio_constants(seg, inv_T);
    for (std::size_t q = 0; q < left; q += step_lanes) newton_group<Step>(k, b, q);
}

#undef COBOTSAFE_AVX2_FUNCTION
#undef COBOTSAFE_AVX2_INLINE

}  // namespace cobotsafe::detail::avx2
