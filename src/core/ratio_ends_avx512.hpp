// ratio_ends (batch.cpp) eight pairs a step with AVX-512F intrinsics: make_problem, end_values and end_decision
// of ratio.hpp, the same operations in the same order (no contraction), so every lane is bit for bit the portable
// loop's. Included by batch.cpp only, inside its AVX-512 section (x86-64 GCC or Clang).
//
// Why intrinsics: GCC 12 vectorises the portable loop, but it writes every max_of, min_of and std::clamp, and
// every select, as a compare and a blend, and the loop is bound by the two vector ports of an AVX-512 core
// (about 320 of its 360 instructions a step go there). Here a max_of or min_of is one vmaxpd or vminpd (their
// NaN and signed-zero rules are those of the selects, below), a select that keeps a value or adds to it is one
// masked operation, and the two loops of the portable code are one (W without pruning: docs/benchmarks.md).
#pragma once

#include <immintrin.h>

#include <cstdint>
#include <cstring>
#include <limits>

#include "ratio.hpp"

namespace cobotsafe::detail::avx512 {

#define COBOTSAFE_AVX512_INLINE __attribute__((target("avx512f"), always_inline)) inline

using V = __m512d;
using Mask = __mmask8;

// Every lane: the zero-masked forms with a full mask are the plain instructions (the plain intrinsics pass GCC 12 an
// undefined operand that -Wmaybe-uninitialized reports).
constexpr Mask all = 0xFF;

COBOTSAFE_AVX512_INLINE V broadcast(double x) { return _mm512_set1_pd(x); }
COBOTSAFE_AVX512_INLINE V add(V a, V b) { return _mm512_add_pd(a, b); }
COBOTSAFE_AVX512_INLINE V sub(V a, V b) { return _mm512_sub_pd(a, b); }
COBOTSAFE_AVX512_INLINE V mul(V a, V b) { return _mm512_mul_pd(a, b); }
COBOTSAFE_AVX512_INLINE V div(V a, V b) { return _mm512_div_pd(a, b); }
// a0 b0 + a1 b1 + a2 b2, left to right (linalg.hpp's dot3).
COBOTSAFE_AVX512_INLINE V dot(V a0, V a1, V a2, V b0, V b1, V b2) {
    return add(add(mul(a0, b0), mul(a1, b1)), mul(a2, b2));
}
// max_of(a, b) = (a < b) ? b : a, and std::max(a, b) too. vmaxpd(x, y) gives (x > y) ? x : y, y where either is
// a NaN or both are zeros: with x = b, y = a that is the same select.
COBOTSAFE_AVX512_INLINE V max_of(V a, V b) { return _mm512_maskz_max_pd(all, b, a); }
// min_of(a, b) = (b < a) ? b : a, and std::min(a, b) too: vminpd(b, a) = (b < a) ? b : a, a where unordered or
// both zeros.
COBOTSAFE_AVX512_INLINE V min_of(V a, V b) { return _mm512_maskz_min_pd(all, b, a); }
COBOTSAFE_AVX512_INLINE V sqrt(V x) { return _mm512_maskz_sqrt_pd(all, x); }
// c ? a : b
COBOTSAFE_AVX512_INLINE V select(Mask c, V a, V b) { return _mm512_mask_blend_pd(c, b, a); }
COBOTSAFE_AVX512_INLINE Mask less(V a, V b) { return _mm512_cmp_pd_mask(a, b, _CMP_LT_OQ); }
COBOTSAFE_AVX512_INLINE Mask less_equal(V a, V b) { return _mm512_cmp_pd_mask(a, b, _CMP_LE_OQ); }
COBOTSAFE_AVX512_INLINE Mask equal(V a, V b) { return _mm512_cmp_pd_mask(a, b, _CMP_EQ_OQ); }
COBOTSAFE_AVX512_INLINE V load(const double* p) { return _mm512_loadu_pd(p); }
COBOTSAFE_AVX512_INLINE void store(double* p, V x) { _mm512_storeu_pd(p, x); }

// The segment's numbers that make_problem and evaluate read, and the constants, broadcast once a batch.
struct RatioConstants {
    V zero, one, two, half, inf;
    V ax, ay, az, bx, by, bz, dvx, dvy, dvz, vax, vay, vaz;
    V d2, inv_rba2, l1_const, residual, residual_part, rho, inv_T;
    V k0[6], k1[6], k2[6], k0r[3], k1r[3], k2r[3], h0r[3], rkr[3];
    V nu2, seg_eps, d2_13;  // nu^2 [m^2/kg^2], the segment's slack, 13 |r_ba|^2 (make_problem's, the same product)
    bool capsule;  // rho > 0
    bool slack;    // nu > 0: make_problem's slack (with c > 0 per pair)
};

COBOTSAFE_AVX512_INLINE RatioConstants ratio_constants(const SegmentSetup& seg, double inv_T) {
    RatioConstants k;
    k.zero = _mm512_setzero_pd(), k.one = broadcast(1.0), k.two = broadcast(2.0), k.half = broadcast(0.5);
    k.inf = broadcast(infinity);
    k.ax = broadcast(seg.a[0]), k.ay = broadcast(seg.a[1]), k.az = broadcast(seg.a[2]);
    k.bx = broadcast(seg.rba[0]), k.by = broadcast(seg.rba[1]), k.bz = broadcast(seg.rba[2]);
    k.dvx = broadcast(seg.dv[0]), k.dvy = broadcast(seg.dv[1]), k.dvz = broadcast(seg.dv[2]);
    k.vax = broadcast(seg.va[0]), k.vay = broadcast(seg.va[1]), k.vaz = broadcast(seg.va[2]);
    k.d2 = broadcast(seg.rba2), k.inv_rba2 = broadcast(seg.inv_rba2), k.l1_const = broadcast(seg.l1_const);
    const double residual = dot3(seg.dv, seg.rba);  // make_problem's, per segment
    k.residual = broadcast(residual), k.residual_part = broadcast(std::max(0.0, -residual));
    k.rho = broadcast(seg.radius), k.inv_T = broadcast(inv_T);
    for (int i = 0; i < 6; ++i)
        k.k0[i] = broadcast(seg.k0_form[i]), k.k1[i] = broadcast(seg.k1_half_form[i]), k.k2[i] = broadcast(seg.k2_form[i]);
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
COBOTSAFE_AVX512_INLINE V form6(const V* k, const V* mono) {
    V f = add(mul(k[0], mono[0]), mul(k[1], mono[1]));
    for (int i = 2; i < 6; ++i) f = add(f, mul(k[i], mono[i]));
    return f;
}

// sqrt_ratio_bound on the bits of eight lanes (the same integer operations: the sum of the two constants is
// exact, and so is every step for the operands make_problem gives).
COBOTSAFE_AVX512_INLINE V sqrt_ratio_bound(V x, V y) {
    constexpr std::int64_t slack = 193880000000000 + 2;  // ratio.hpp's
    const __m512i bits = _mm512_add_epi64(
        _mm512_sub_epi64(_mm512_maskz_srai_epi64(all, _mm512_castpd_si512(x), 1),
                         _mm512_maskz_srai_epi64(all, _mm512_castpd_si512(y), 1)),
        _mm512_set1_epi64((std::int64_t{1023} << 52) + slack));
    return max_of(_mm512_castsi512_pd(bits), broadcast(std::numeric_limits<double>::min()));
}

// ratio_ends for the eight packed pairs from j: the problem's fields, the ends (lo, hi, first_lo, phi_first) and
// end_decision's delta, s and state into the batch. (root and value, which only the portable loop's second pass
// reads, are not stored.)
template <bool Ssm>
COBOTSAFE_AVX512_INLINE void problem_group(const RatioConstants& k, PairBatch& b, std::size_t j) {
    // make_problem
    const V rx = sub(load(b.px + j), k.ax), ry = sub(load(b.py + j), k.ay), rz = sub(load(b.pz + j), k.az);
    const V c = Ssm ? k.zero : load(b.pc + j), h = load(b.ph + j);
    const V s_line = mul(dot(rx, ry, rz, k.bx, k.by, k.bz), k.inv_rba2);
    const V px = sub(rx, mul(s_line, k.bx)), py = sub(ry, mul(s_line, k.by)), pz = sub(rz, mul(s_line, k.bz));
    const V m2 = dot(px, py, pz, px, py, pz);
    const V l1 = add(dot(k.dvx, k.dvy, k.dvz, rx, ry, rz), k.l1_const);
    // std::clamp(s_line, 0, 1) = (s_line < 0) ? 0 : ((1 < s_line) ? 1 : s_line): where s_line < 0 the inner
    // select is s_line itself, so the outer one is max_of(inner, 0) (a NaN stays, as in the selects).
    const V s0 = max_of(min_of(s_line, k.one), k.zero);
    const V wx = sub(rx, mul(s0, k.bx)), wy = sub(ry, mul(s0, k.by)), wz = sub(rz, mul(s0, k.bz));
    const V vx = add(k.vax, mul(s0, k.dvx)), vy = add(k.vay, mul(s0, k.dvy)), vz = add(k.vaz, mul(s0, k.dvz));
    const V L0 = add(add(dot(vx, vy, vz, wx, wy, wz), mul(mul(s0, s0), k.residual)), mul(s0, k.residual_part));
    const V mono[6] = {mul(wx, wx), mul(wy, wy), mul(wz, wz), mul(wx, wy), mul(wx, wz), mul(wy, wz)};
    const V f0 = form6(k.k0, mono), f1 = form6(k.k1, mono), f2 = form6(k.k2, mono);
    const V g2 = dot(k.k2r[0], k.k2r[1], k.k2r[2], wx, wy, wz);
    const V m_rba_w0 = add(dot(k.k0r[0], k.k0r[1], k.k0r[2], wx, wy, wz),
                           mul(s0, add(dot(k.k1r[0], k.k1r[1], k.k1r[2], wx, wy, wz), mul(s0, g2))));
    const V rba_m_rba = add(k.rkr[0], mul(s0, add(k.rkr[1], mul(s0, k.rkr[2]))));
    const V w0w0 = dot(wx, wy, wz, wx, wy, wz), w0rba = dot(wx, wy, wz, k.bx, k.by, k.bz);
    const V Q0 = add(add(f0, mul(s0, add(mul(k.two, f1), mul(s0, f2)))), mul(h, w0w0));
    const V Q1 = sub(mul(k.two, sub(add(f1, mul(s0, f2)), m_rba_w0)), mul(mul(k.two, h), w0rba));
    const V Q2 = add(add(sub(f2, mul(k.two, add(dot(k.h0r[0], k.h0r[1], k.h0r[2], wx, wy, wz), mul(s0, g2)))),
                         rba_m_rba),
                     mul(h, k.d2));
    V eps = k.zero;
    const Mask contact_term = _mm512_cmp_pd_mask(c, k.zero, _CMP_GT_OQ);
    if (!Ssm && k.slack && contact_term != 0) {
        const V eta2 = mul(k.nu2, add(mul(broadcast(16.0), w0w0), k.d2_13));
        const V t = sub(k.one, s0);
        const V q_lo = add(sub(Q0, mul(s0, Q1)), mul(mul(s0, s0), Q2));
        const V q_hi = add(Q0, mul(t, add(Q1, mul(t, Q2))));
        const V q_ends = min_of(q_lo, q_hi);
        const V minus_Q1 = sub(k.zero, Q1);  // -Q1 up to the sign of a zero, which no compare sees
        const Mask vertex = static_cast<Mask>(
            _mm512_cmp_pd_mask(Q2, k.zero, _CMP_GT_OQ) &
            _mm512_cmp_pd_mask(minus_Q1, mul(mul(broadcast(-2.0), s0), Q2), _CMP_GT_OQ) &
            less(minus_Q1, mul(mul(k.two, t), Q2)));
        const V num = select(vertex, sub(mul(mul(broadcast(4.0), Q0), Q2), mul(Q1, Q1)), q_ends);
        const V den = select(vertex, mul(broadcast(4.0), Q2), k.one);
        const Mask tight = static_cast<Mask>(_mm512_cmp_pd_mask(num, k.zero, _CMP_GT_OQ) &
                                             _mm512_cmp_pd_mask(mul(num, num), mul(eta2, mul(den, den)), _CMP_GT_OQ));
        const V pair_eps = _mm512_mask_min_pd(k.seg_eps, tight, sqrt_ratio_bound(mul(eta2, den), num), k.seg_eps);
        eps = _mm512_maskz_mov_pd(contact_term, pair_eps);
    }
    store(b.s_line + j, s_line), store(b.m2 + j, m2), store(b.s0 + j, s0), store(b.L0 + j, L0), store(b.l1 + j, l1);
    store(b.Q0 + j, Q0), store(b.Q1 + j, Q1), store(b.Q2 + j, Q2), store(b.eps + j, eps);
}

template <bool Ssm>
COBOTSAFE_AVX512_INLINE void ends_group(const RatioConstants& k, PairBatch& b, std::size_t j) {
    const V s_line = load(b.s_line + j), m2 = load(b.m2 + j), s0 = load(b.s0 + j), L0 = load(b.L0 + j);
    const V l1 = load(b.l1 + j), Q0 = load(b.Q0 + j), Q1 = load(b.Q1 + j), Q2 = load(b.Q2 + j), eps = load(b.eps + j);
    const V c = Ssm ? k.zero : load(b.pc + j);
    const Mask contact_term = _mm512_cmp_pd_mask(c, k.zero, _CMP_GT_OQ);
    // end_values: the part of [0, 1] where L > 0 (positive_interval's lo and hi; max_of(0, root) is never
    // negative or NaN, and min_of(1, root) never above 1 or NaN, so end_values' outer max_of and min_of keep them).
    const V root = sub(s0, div(L0, l1));
    const Mask rising = _mm512_cmp_pd_mask(l1, k.zero, _CMP_GT_OQ), falling = less(l1, k.zero);
    const V lo = _mm512_maskz_max_pd(rising, root, k.zero);          // max_of(0, root) = vmaxpd(root, 0)
    const V hi = _mm512_mask_min_pd(k.one, falling, root, k.one);    // min_of(1, root) = vminpd(root, 1)
    // lower_end_first
    const V e_lo = sub(lo, s_line), e_hi = sub(hi, s_line);
    const V D2_lo = add(m2, mul(mul(k.d2, e_lo), e_lo)), D2_hi = add(m2, mul(mul(k.d2, e_hi), e_hi));
    const V L_lo = add(L0, mul(l1, sub(lo, s0))), L_hi = add(L0, mul(l1, sub(hi, s0)));
    const Mask lo_first = less_equal(mul(D2_lo, L_hi), mul(D2_hi, L_lo));
    const V s = select(lo_first, lo, hi);
    // evaluate(s): A, A' and L (A'' is not read at the first end)
    const V e = sub(s, s_line);
    const V de = mul(k.d2, e);
    const V D2 = add(m2, mul(de, e));
    V G = D2, G1 = mul(k.two, de);
    if (k.capsule) {  // (rho > 0) & (D > 0)
        const V D = sqrt(D2);
        const V D1 = mul(de, div(k.one, D));
        const Mask capsule = _mm512_cmp_pd_mask(D, k.zero, _CMP_GT_OQ);
        G = _mm512_mask_sub_pd(G, capsule, D2, mul(k.rho, D));
        G1 = _mm512_mask_sub_pd(G1, capsule, G1, mul(k.rho, D1));
    }
    V A = mul(G, k.inv_T), A1 = mul(G1, k.inv_T);
    const V L = add(L0, mul(l1, sub(s, s0)));
    if (!Ssm) {  // contact = (c > 0) & (S > eps); c = 0 for ssm
        const V u = sub(s, s0);
        const V Q = max_of(add(Q0, mul(u, add(Q1, mul(u, Q2)))), k.zero);
        const V S = sqrt(Q);
        const V S1 = mul(add(mul(k.half, Q1), mul(Q2, u)), div(k.one, S));
        const Mask contact = static_cast<Mask>(contact_term & _mm512_cmp_pd_mask(S, eps, _CMP_GT_OQ));
        A = _mm512_mask_add_pd(A, contact, A, mul(c, sub(S, eps)));
        A1 = _mm512_mask_add_pd(A1, contact, A1, mul(c, S1));
    }
    const V phi = sub(mul(A1, L), mul(A, l1));
    // ratio_at: L > 0 ? max_of(A, 0) / L : (A > 0 ? inf : 0)
    const Mask A_positive = _mm512_cmp_pd_mask(A, k.zero, _CMP_GT_OQ);
    const V value = _mm512_mask_div_pd(_mm512_maskz_mov_pd(A_positive, k.inf),
                                       _mm512_cmp_pd_mask(L, k.zero, _CMP_GT_OQ), max_of(A, k.zero), L);
    // end_decision
    const Mask flat = equal(l1, k.zero), nonempty = less(lo, hi);
    const Mask open = static_cast<Mask>((flat & _mm512_cmp_pd_mask(L0, k.zero, _CMP_GT_OQ)) |
                                        (~flat & rising & less(root, k.one) & nonempty) |
                                        (~flat & ~rising & _mm512_cmp_pd_mask(root, k.zero, _CMP_GT_OQ) & nonempty));
    // (lo_first ? phi : -phi) >= 0: phi >= 0 at lo, -phi >= 0 (phi <= 0, for zeros of either sign too) at hi
    const Mask at_first = static_cast<Mask>((lo_first & _mm512_cmp_pd_mask(phi, k.zero, _CMP_GE_OQ)) |
                                            (~lo_first & less_equal(phi, k.zero)));
    // windows: L0 + l1 (s_end - s0) is L above, the same operations
    const Mask windows = static_cast<Mask>(
        _mm512_cmp_pd_mask(eps, k.zero, _CMP_GT_OQ) & contact_term &
        _mm512_cmp_pd_mask(value, k.zero, _CMP_GT_OQ) & less(value, k.inf) &
        _mm512_cmp_pd_mask(mul(c, eps), mul(mul(broadcast(1e-7), value), L), _CMP_GT_OQ));
    const Mask ok = static_cast<Mask>(open & nonempty);
    const V state = _mm512_mask_mov_pd(_mm512_maskz_mov_pd(static_cast<Mask>(ok & at_first & windows),
                                                           broadcast(double(end_windows))),
                                       static_cast<Mask>(ok & ~at_first), broadcast(double(end_second)));
    store(b.lo + j, lo), store(b.hi + j, hi), store(b.first_lo + j, _mm512_maskz_mov_pd(lo_first, k.one));
    store(b.phi_first + j, phi);
    store(b.end_delta + j, _mm512_mask_mov_pd(k.inf, ok, value));
    store(b.end_s + j, _mm512_maskz_mov_pd(ok, s));
    store(b.end_state + j, state);
}

#undef COBOTSAFE_AVX512_INLINE

}  // namespace cobotsafe::detail::avx512
