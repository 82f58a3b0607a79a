// The batched exact solve (docs/design.md §4, batches): pair() of the exact solver for up to pair_batch_size
// pairs of one segment at once, in loops the compiler vectorises.
#include "batch.hpp"

#include <cstddef>

#include "clones.hpp"
#include "criterion.hpp"
#include "linalg.hpp"
#include "ratio.hpp"

// A range batch (every batch without pruning) has AVX-512F and AVX2 versions of the loops beside the portable ones
// (Avx512Loops and Avx2Loops, below): the first tests and the packing, which GCC does not vectorise (each pair
// written to the next free entry), the ends, the list and gather of the searches, the second ends and the Newton
// rounds. They do the same operations in the same order, so the three give the same batch to the bit.
#if COBOTSAFE_AVX512_INTRINSICS
#include <immintrin.h>

#include "avx512_points.hpp"
#include "batch_avx2.hpp"
#include "batch_avx512.hpp"
#endif

// Rounds of the vectorised Newton searches before newton_minimum finishes the rest (a test build sets it low, so
// that the tests reach that path).
#ifndef COBOTSAFE_NEWTON_ROUNDS
#define COBOTSAFE_NEWTON_ROUNDS 40
#endif

namespace cobotsafe::detail {

namespace {

// A count of lanes rounded up to whole vectors of eight doubles (the widest clone's), within pair_batch_size (a
// multiple of 8): the loops over the packed pairs and the Newton searches run over the lanes after the last one
// too, whose entries are left over from earlier pairs (the workspace's batch starts zeroed) and whose results
// nothing reads. Without this each loop ended in a scalar remainder: a quarter of the Newton rounds' time on W.
constexpr std::size_t whole_vectors(std::size_t n) {
    static_assert(pair_batch_size % 8 == 0, "the rounded counts must stay within the batch");
    return (n + 7) / 8 * 8;
}

// The problem of packed pair j, as far as evaluate(), end_decision() and windows_may_gain() read it.
COBOTSAFE_ALWAYS_INLINE RatioProblem packed_problem(const PairBatch& b, std::size_t j, const SegmentSetup& seg,
                                                    double inv_T, double c) {
    RatioProblem p{};
    p.d2 = seg.rba2, p.rho = seg.radius, p.inv_T = inv_T;
    p.s_line = b.s_line[j], p.m2 = b.m2[j], p.s0 = b.s0[j], p.L0 = b.L0[j], p.l1 = b.l1[j];
    p.Q0 = b.Q0[j], p.Q1 = b.Q1[j], p.Q2 = b.Q2[j], p.eps = b.eps[j], p.c = c;
    return p;
}

// The problem of search q (packed_problem's fields, from the searches' lanes).
COBOTSAFE_ALWAYS_INLINE RatioProblem search_problem(const PairBatch& b, std::size_t q, const SegmentSetup& seg,
                                                    double inv_T) {
    RatioProblem p{};
    p.d2 = seg.rba2, p.rho = seg.radius, p.inv_T = inv_T;
    p.s_line = b.n_s_line[q], p.m2 = b.n_m2[q], p.s0 = b.n_s0[q], p.L0 = b.n_L0[q], p.l1 = b.n_l1[q];
    p.Q0 = b.n_Q0[q], p.Q1 = b.n_Q1[q], p.Q2 = b.n_Q2[q], p.eps = b.n_eps[q], p.c = b.n_c[q];
    return p;
}

// Search q's entries of the Newton lanes from entry `from` (q <= from): the problem and the search.
inline void move_search(PairBatch& b, std::size_t q, std::size_t from) {
    b.searched[q] = b.searched[from];
    b.n_s_line[q] = b.n_s_line[from], b.n_m2[q] = b.n_m2[from], b.n_s0[q] = b.n_s0[from];
    b.n_L0[q] = b.n_L0[from], b.n_l1[q] = b.n_l1[from], b.n_Q0[q] = b.n_Q0[from], b.n_Q1[q] = b.n_Q1[from];
    b.n_Q2[q] = b.n_Q2[from], b.n_eps[q] = b.n_eps[from], b.n_c[q] = b.n_c[from];
    b.n_lo[q] = b.n_lo[from], b.n_hi[q] = b.n_hi[from], b.n_s[q] = b.n_s[from], b.n_step[q] = b.n_step[from];
    b.n_phi_lo[q] = b.n_phi_lo[from], b.n_phi_hi[q] = b.n_phi_hi[from], b.n_final[q] = b.n_final[from];
    b.n_done[q] = b.n_done[from];  // read again before the next round where max_rounds ends the searches
}

// The listed pairs' problems and ends (packed_problem's fields) into the searches' lanes (AVX-512F: with gathers,
// gather_searches_avx512).
template <Criterion C>
void gather_searches(PairBatch& b, std::size_t left) {
    for (std::size_t q = 0; q < left; ++q) {
        const std::size_t j = b.searched[q];
        b.n_s_line[q] = b.s_line[j], b.n_m2[q] = b.m2[j], b.n_s0[q] = b.s0[j], b.n_L0[q] = b.L0[j];
        b.n_l1[q] = b.l1[j], b.n_Q0[q] = b.Q0[j], b.n_Q1[q] = b.Q1[j], b.n_Q2[q] = b.Q2[j], b.n_eps[q] = b.eps[j];
        b.n_c[q] = contact_c<C>(b.pc[j]);
        b.n_lo[q] = b.lo[j], b.n_hi[q] = b.hi[j], b.n_first_lo[q] = b.first_lo[j];
        b.n_phi_lo[q] = b.phi_first[j];  // until second_ends puts phi at both ends
    }
}

// second_end for the listed pairs, as one loop the compiler vectorises: the other end's test, and the Newton
// searches' start where the minimum is not there either.
COBOTSAFE_HOT_BODY void second_ends_body(const SegmentSetup& segment, double inv_T, PairBatch& b, std::size_t left) {
    const SegmentSetup seg = segment;
    for (std::size_t q = 0; q < left; ++q) {
        const RatioProblem p = search_problem(b, q, seg, inv_T);
        const double lo = b.n_lo[q], hi = b.n_hi[q];
        const SecondEnd e = second_end(p, lo, hi, b.n_first_lo[q], b.n_phi_lo[q]);  // phi at the first end, so far
        b.n_phi_lo[q] = e.phi_lo, b.n_phi_hi[q] = e.phi_hi;
        b.n_done[q] = e.done, b.n_A[q] = e.A, b.n_L[q] = e.L, b.n_s[q] = e.s;
        b.n_step[q] = hi - lo;  // newton_start's last step
        // A search done here becomes one that newton_lane_step leaves as it is (bracket [s, s], final), should it
        // stay in the lanes for a round or two (solve()'s retire): it evaluates at s again, the same A and L.
        const bool done = e.done != 0.0;
        b.n_lo[q] = done ? e.s : lo, b.n_hi[q] = done ? e.s : hi;
        b.n_final[q] = e.done;
    }
}

COBOTSAFE_SIMD_FUNCTION((), (), void, second_ends,
                        (const SegmentSetup& segment, double inv_T, PairBatch& b, std::size_t left),
                        (segment, inv_T, b, left), )

// What a finished search gives its packed pair (solve()'s finish, the same operations), for every search lane, as
// one loop the compiler vectorises: the value from A and L, and end_windows where windows_may_gain, else
// end_solved (only the finished searches' are read).
COBOTSAFE_HOT_BODY void search_results_body(PairBatch& b, std::size_t left) {
    for (std::size_t q = 0; q < left; ++q) {
        RatioProblem p{};
        p.s0 = b.n_s0[q], p.L0 = b.n_L0[q], p.l1 = b.n_l1[q], p.eps = b.n_eps[q], p.c = b.n_c[q];
        const double value = ratio_at({b.n_A[q], 0.0, 0.0, b.n_L[q]});
        b.n_value[q] = value;
        b.n_state[q] = windows_may_gain(p, {value, b.n_s[q]}) ? double(end_windows) : double(end_solved);
    }
}

COBOTSAFE_SIMD_FUNCTION((), (), void, search_results, (PairBatch& b, std::size_t left), (b, left), )

// How many of the first n searches are done, as one loop the compiler vectorises (the scalar loop, reading the
// flags right after newton_round's vector stores, took a fifth of the searches' time on W without pruning).
COBOTSAFE_HOT_BODY std::size_t searches_done_body(const PairBatch& b, std::size_t n) {
    std::size_t done = 0;
    for (std::size_t q = 0; q < n; ++q) done += b.n_done[q] != 0.0 ? 1 : 0;
    return done;
}

COBOTSAFE_SIMD_FUNCTION((), (), std::size_t, searches_done, (const PairBatch& b, std::size_t n), (b, n), )

// One newton_lane_step of every search left, as one loop the compiler vectorises.
COBOTSAFE_HOT_BODY void newton_round_body(const SegmentSetup& segment, double inv_T, PairBatch& b,
                                          std::size_t left) {
    const SegmentSetup seg = segment;
    for (std::size_t q = 0; q < left; ++q) {
        const RatioProblem p = search_problem(b, q, seg, inv_T);
        NewtonLane n{b.n_lo[q], b.n_hi[q], b.n_s[q], b.n_step[q], b.n_final[q], 0.0, 0.0, 0.0};
        newton_lane_step(p, n);
        b.n_lo[q] = n.lo, b.n_hi[q] = n.hi, b.n_s[q] = n.s, b.n_step[q] = n.last_step;
        b.n_final[q] = n.final, b.n_done[q] = n.done, b.n_A[q] = n.A, b.n_L[q] = n.L;
    }
}

COBOTSAFE_SIMD_FUNCTION((), (), void, newton_round,
                        (const SegmentSetup& segment, double inv_T, PairBatch& b, std::size_t left),
                        (segment, inv_T, b, left), )

// pair()'s first tests for every pair of the batch; a range of points is read in place, with no index.
template <bool Range>
COBOTSAFE_HOT_BODY void classify_pairs_body(const SegmentSetup& segment, const double* __restrict points,
                                            PairBatch& b) {
    const SegmentSetup seg = segment;  // a local copy, which the stores cannot alias
    const std::size_t n = b.n;
    const double* pts = Range ? points + 3 * b.point[0] : points;
    for (std::size_t i = 0; i < n; ++i) {
        const std::size_t at = Range ? 3 * i : 3 * b.point[i];
        const double r[3] = {pts[at] - seg.a[0], pts[at + 1] - seg.a[1], pts[at + 2] - seg.a[2]};
        double t;  // the closest axis point, which nothing after the first tests reads
        b.D2[i] = axis_distance2(seg, r, &t);
        b.l_max[i] = l_max_at(seg, r);
    }
}

COBOTSAFE_SIMD_FUNCTION((template <bool Range>), (<Range>), void, classify_pairs,
                        (const SegmentSetup& segment, const double* __restrict points, PairBatch& b),
                        (segment, points, b), )

// make_problem and end_values (the same inline functions, no contraction) for the packed pairs, as one loop the
// compiler vectorises. One pair at a time this took 89 ns a solved pair on scene W, most of it the latency of
// square roots and divisions.
template <Criterion C>
COBOTSAFE_HOT_BODY void ratio_ends_body(const SegmentSetup& segment, double inv_T, PairBatch& b) {
    const SegmentSetup seg = segment;
    const std::size_t m = whole_vectors(b.m);
    for (std::size_t j = 0; j < m; ++j) {
        const double pt[3] = {b.px[j], b.py[j], b.pz[j]};
        const RatioProblem p = make_problem(seg, pt, contact_c<C>(b.pc[j]), b.ph[j], inv_T);
        b.s_line[j] = p.s_line, b.m2[j] = p.m2, b.s0[j] = p.s0, b.L0[j] = p.L0, b.l1[j] = p.l1;
        b.Q0[j] = p.Q0, b.Q1[j] = p.Q1, b.Q2[j] = p.Q2, b.eps[j] = p.eps;
        const EndValues e = end_values(p);
        b.root[j] = e.root, b.lo[j] = e.lo, b.hi[j] = e.hi, b.first_lo[j] = e.first_lo, b.phi_first[j] = e.phi_first;
        b.value[j] = e.value;
    }
    // In a loop of its own: in the one above, it keeps GCC 12 from vectorising the mixed criterion's.
    for (std::size_t j = 0; j < m; ++j) {
        RatioProblem p{};
        p.L0 = b.L0[j], p.l1 = b.l1[j], p.s0 = b.s0[j], p.eps = b.eps[j], p.c = contact_c<C>(b.pc[j]);
        const EndDecision d =
            end_decision(p, {b.root[j], b.lo[j], b.hi[j], b.first_lo[j], b.phi_first[j], b.value[j]});
        b.end_delta[j] = d.delta, b.end_s[j] = d.s, b.end_state[j] = d.state;
    }
}

COBOTSAFE_SIMD_FUNCTION((template <Criterion C>), (<C>), void, ratio_ends,
                        (const SegmentSetup& segment, double inv_T, PairBatch& b), (segment, inv_T, b), )

// pair()'s order: pure PFL or inside the capsule (listed in b.singles), then moving away (neither listed nor
// packed), then the ratio, whose pairs are packed with their points, without a branch (each written to the next
// free entry, which only a ratio pair keeps). Returns the number packed.
template <Criterion C>
std::size_t pack_pairs(const SegmentSetup& seg, const PairSource& cloud, PairBatch& b) {
    std::size_t m = 0, singles = 0;
    for (std::size_t i = 0; i < b.n; ++i) {
        const double D2 = b.D2[i];
        const bool special = in_contact_zone<C>(D2, seg);
        const bool away = b.l_max[i] <= 0.0;
        b.singles[singles] = i;
        singles += special ? 1 : 0;
        const std::size_t point = b.point_of(i);
        b.solved[m] = i;
        const double* xyz = cloud.points + 3 * point;
        b.px[m] = xyz[0], b.py[m] = xyz[1], b.pz[m] = xyz[2];
        b.pc[m] = cloud.c[point], b.ph[m] = cloud.h ? cloud.h[point] : 0.0;
        m += (special | away) ? 0 : 1;
    }
    b.n_single = singles;
    return m;
}

#if COBOTSAFE_AVX512_INTRINSICS
// What the groups of classify_and_pack_range_avx512 share: the segment's numbers and the lane patterns.
struct PackConstants {
    __m512d inside2, zone2, zero, one;   // SegmentSetup's contact2, zone2 [m^2]; 0, 1
    __m512d ax, ay, az, bx, by, bz;      // [m] a, r_ba
    __m512d vx, vy, vz, dx, dy, dz;      // [m/s] va, vb - va
    __m512d inv_rba2, l1_const;          // [1/m^2], [m^2/s]
    avx512::XyzPermutes xyz;
    __m512i lane;
};

__attribute__((target("avx512f"))) inline __mmask8 first_lanes(std::size_t count) {
    return static_cast<__mmask8>(count >= 8 ? 0xFFu : (1u << count) - 1u);
}

// One group of eight pairs from pair i on (Full), or the last n - i < 8 (masked loads): classify_pairs' tests
// and pack_pairs' packing, the packed entries compressed into place.
template <Criterion C, bool Full>
__attribute__((target("avx512f"), always_inline)) inline void pack_group(const PackConstants& k, const double* pts,
                                                                          const double* cs, const double* hs,
                                                                          std::size_t n, std::size_t i, PairBatch& b,
                                                                          std::size_t& m, std::size_t& singles) {
    const std::size_t left = n - i;
    const __mmask8 valid = Full ? static_cast<__mmask8>(0xFF) : first_lanes(left);
    const double* p = pts + 3 * i;
    __m512d v0, v1, v2, c, h;
    if constexpr (Full) {
        v0 = _mm512_loadu_pd(p), v1 = _mm512_loadu_pd(p + 8), v2 = _mm512_loadu_pd(p + 16);
        c = _mm512_loadu_pd(cs + i);
        h = hs ? _mm512_loadu_pd(hs + i) : k.zero;
    } else {
        const std::size_t doubles = 3 * left;
        v0 = _mm512_maskz_loadu_pd(first_lanes(doubles), p);
        v1 = _mm512_maskz_loadu_pd(first_lanes(doubles > 8 ? doubles - 8 : 0), p + 8);
        v2 = _mm512_maskz_loadu_pd(first_lanes(doubles > 16 ? doubles - 16 : 0), p + 16);
        c = _mm512_maskz_loadu_pd(valid, cs + i);
        h = hs ? _mm512_maskz_loadu_pd(valid, hs + i) : k.zero;
    }
    __m512d x, y, z;
    avx512::deinterleave_xyz(k.xyz, v0, v1, v2, x, y, z);
    // axis_distance2 and l_max_at, r = point - a.
    const __m512d rx = _mm512_sub_pd(x, k.ax), ry = _mm512_sub_pd(y, k.ay), rz = _mm512_sub_pd(z, k.az);
    const __m512d proj = _mm512_mul_pd(
        _mm512_add_pd(_mm512_add_pd(_mm512_mul_pd(rx, k.bx), _mm512_mul_pd(ry, k.by)), _mm512_mul_pd(rz, k.bz)),
        k.inv_rba2);
    // std::clamp(proj, 0, 1) = (proj < 0) ? 0 : ((1 < proj) ? 1 : proj), NaN kept, as in batch_avx512.hpp:
    // max_of(min_of(proj, 1), 0)
    const __m512d t = avx512::max_of(avx512::min_of(proj, k.one), k.zero);
    const __m512d wx = _mm512_sub_pd(rx, _mm512_mul_pd(t, k.bx));
    const __m512d wy = _mm512_sub_pd(ry, _mm512_mul_pd(t, k.by));
    const __m512d wz = _mm512_sub_pd(rz, _mm512_mul_pd(t, k.bz));
    const __m512d D2 =
        _mm512_add_pd(_mm512_add_pd(_mm512_mul_pd(wx, wx), _mm512_mul_pd(wy, wy)), _mm512_mul_pd(wz, wz));
    const __m512d l0 =
        _mm512_add_pd(_mm512_add_pd(_mm512_mul_pd(k.vx, rx), _mm512_mul_pd(k.vy, ry)), _mm512_mul_pd(k.vz, rz));
    const __m512d dvr =
        _mm512_add_pd(_mm512_add_pd(_mm512_mul_pd(k.dx, rx), _mm512_mul_pd(k.dy, ry)), _mm512_mul_pd(k.dz, rz));
    const __m512d l1 = _mm512_add_pd(_mm512_add_pd(l0, dvr), k.l1_const);
    const __m512d l_max = _mm512_mask_blend_pd(_mm512_cmp_pd_mask(l0, l1, _CMP_LT_OQ), l0, l1);  // std::max
    const __m512d zone2 = rule_of(C).zone == ZoneRule::stop ? k.inside2 : k.zone2;  // in_contact_zone's (zone2_of)
    const __mmask8 special = _mm512_cmp_pd_mask(D2, zone2, _CMP_LE_OQ);
    const __mmask8 away = _mm512_cmp_pd_mask(l_max, k.zero, _CMP_LE_OQ);
    const __m512i index = _mm512_add_epi64(_mm512_set1_epi64(static_cast<long long>(i)), k.lane);
    const __mmask8 zone = static_cast<__mmask8>(special & valid);
    if (zone != 0) {  // rare where a person keeps d_min from the robot (W: never)
        const int zone_count = __builtin_popcount(zone);
        _mm512_mask_storeu_epi64(b.singles + singles, static_cast<__mmask8>((1u << zone_count) - 1u),
                                 _mm512_maskz_compress_epi64(zone, index));
        singles += static_cast<std::size_t>(zone_count);
    }
    const __mmask8 keep = static_cast<__mmask8>(~(special | away) & valid);
    const int count = __builtin_popcount(keep);
    const __mmask8 head = static_cast<__mmask8>((1u << count) - 1u);
    _mm512_mask_storeu_epi64(b.solved + m, head, _mm512_maskz_compress_epi64(keep, index));
    // For the ends' loop (problem_group): r = point - a in px, py, pz, and make_problem's s_line, l1 and |w0|^2,
    // which are proj, dvr + l1_const and D2 here (the same operations), in s_line, l1 and D2.
    _mm512_mask_storeu_pd(b.px + m, head, _mm512_maskz_compress_pd(keep, rx));
    _mm512_mask_storeu_pd(b.py + m, head, _mm512_maskz_compress_pd(keep, ry));
    _mm512_mask_storeu_pd(b.pz + m, head, _mm512_maskz_compress_pd(keep, rz));
    _mm512_mask_storeu_pd(b.s_line + m, head, _mm512_maskz_compress_pd(keep, proj));
    _mm512_mask_storeu_pd(b.l1 + m, head, _mm512_maskz_compress_pd(keep, _mm512_add_pd(dvr, k.l1_const)));
    _mm512_mask_storeu_pd(b.D2 + m, head, _mm512_maskz_compress_pd(keep, D2));
    _mm512_mask_storeu_pd(b.pc + m, head, _mm512_maskz_compress_pd(keep, c));
    _mm512_mask_storeu_pd(b.ph + m, head, _mm512_maskz_compress_pd(keep, h));
    m += static_cast<std::size_t>(count);
}

// classify_pairs and pack_pairs for a range of points, eight pairs a step: the same operations in the same
// order (axis_distance2's clamp as vminpd and vmaxpd, l_max_at's max as a compare and a blend, no contraction)
// and the same tests
// (in_contact_zone's comparisons of the same products, l_max <= 0). Returns the number packed.
template <Criterion C>
__attribute__((target("avx512f"))) std::size_t classify_and_pack_range_avx512(const SegmentSetup& seg,
                                                                              const PairSource& cloud, PairBatch& b) {
    const std::size_t n = b.n, first = b.point[0];
    const double* pts = cloud.points + 3 * first;
    const double* cs = cloud.c + first;
    const double* hs = cloud.h ? cloud.h + first : nullptr;
    PackConstants k;
    k.inside2 = _mm512_set1_pd(seg.contact2);
    k.zone2 = _mm512_set1_pd(seg.zone2);
    k.zero = _mm512_setzero_pd(), k.one = _mm512_set1_pd(1.0);
    k.ax = _mm512_set1_pd(seg.a[0]), k.ay = _mm512_set1_pd(seg.a[1]), k.az = _mm512_set1_pd(seg.a[2]);
    k.bx = _mm512_set1_pd(seg.rba[0]), k.by = _mm512_set1_pd(seg.rba[1]), k.bz = _mm512_set1_pd(seg.rba[2]);
    k.vx = _mm512_set1_pd(seg.va[0]), k.vy = _mm512_set1_pd(seg.va[1]), k.vz = _mm512_set1_pd(seg.va[2]);
    k.dx = _mm512_set1_pd(seg.dv[0]), k.dy = _mm512_set1_pd(seg.dv[1]), k.dz = _mm512_set1_pd(seg.dv[2]);
    k.inv_rba2 = _mm512_set1_pd(seg.inv_rba2), k.l1_const = _mm512_set1_pd(seg.l1_const);
    k.xyz = avx512::xyz_permutes();
    k.lane = _mm512_setr_epi64(0, 1, 2, 3, 4, 5, 6, 7);
    std::size_t m = 0, singles = 0, i = 0;
    for (; i + 8 <= n; i += 8) pack_group<C, true>(k, pts, cs, hs, n, i, b, m, singles);
    if (i < n) pack_group<C, false>(k, pts, cs, hs, n, i, b, m, singles);
    b.n_single = singles;
    return m;
}

// solve()'s list of the packed pairs whose minimum is not at the end tested first (end_state == end_second), in
// order, eight pairs a step with compresses (the portable loop, a store and a dependent count a pair, took a third
// of solve()'s time on W without pruning). Returns their count.
__attribute__((target("avx512f"))) std::size_t list_second_avx512(PairBatch& b) {
    const __m512d inside = _mm512_set1_pd(double(end_second));
    const __m512i lane = _mm512_setr_epi64(0, 1, 2, 3, 4, 5, 6, 7);
    std::size_t left = 0;
    for (std::size_t j = 0; j < b.m; j += 8) {
        const __mmask8 valid = first_lanes(b.m - j);
        const __m512d state = _mm512_maskz_loadu_pd(valid, b.end_state + j);
        const __mmask8 hit = _mm512_mask_cmp_pd_mask(valid, state, inside, _CMP_EQ_OQ);
        const int count = __builtin_popcount(hit);
        const __m512i index = _mm512_add_epi64(_mm512_set1_epi64(static_cast<long long>(j)), lane);
        _mm512_mask_storeu_epi64(b.searched + left, static_cast<__mmask8>((1u << count) - 1u),
                                 _mm512_maskz_compress_epi64(hit, index));
        left += static_cast<std::size_t>(count);
    }
    return left;
}

// gather_searches eight searches a step with gathers (GCC does not emit them for a portable loop): W without
// pruning spent 5 % of its time in the scalar copy.
__attribute__((target("avx512f"), always_inline)) inline void gather_lanes(const double* from, double* to,
                                                                            __m512i j, __mmask8 valid) {
    _mm512_mask_storeu_pd(to, valid, _mm512_mask_i64gather_pd(_mm512_setzero_pd(), valid, j, from, 8));
}

template <Criterion C>
__attribute__((target("avx512f"))) void gather_searches_avx512(PairBatch& b, std::size_t left) {
    for (std::size_t q = 0; q < left; q += 8) {
        const __mmask8 valid = first_lanes(left - q);
        const __m512i j = _mm512_maskz_loadu_epi64(valid, b.searched + q);
        gather_lanes(b.s_line, b.n_s_line + q, j, valid), gather_lanes(b.m2, b.n_m2 + q, j, valid);
        gather_lanes(b.s0, b.n_s0 + q, j, valid), gather_lanes(b.L0, b.n_L0 + q, j, valid);
        gather_lanes(b.l1, b.n_l1 + q, j, valid), gather_lanes(b.Q0, b.n_Q0 + q, j, valid);
        gather_lanes(b.Q1, b.n_Q1 + q, j, valid), gather_lanes(b.Q2, b.n_Q2 + q, j, valid);
        gather_lanes(b.eps, b.n_eps + q, j, valid);
        if constexpr (rule_of(C).contact_term)
            gather_lanes(b.pc, b.n_c + q, j, valid);
        else
            _mm512_mask_storeu_pd(b.n_c + q, valid, _mm512_setzero_pd());
        gather_lanes(b.lo, b.n_lo + q, j, valid), gather_lanes(b.hi, b.n_hi + q, j, valid);
        gather_lanes(b.first_lo, b.n_first_lo + q, j, valid);
        gather_lanes(b.phi_first, b.n_phi_lo + q, j, valid);  // until second_ends puts phi at both ends
    }
}

// wanted_lanes (below) for eight packed pairs with masked compares.
__attribute__((target("avx512f"))) unsigned wanted_lanes_avx512(const PairBatch& b, std::size_t j, double threshold) {
    const __mmask8 valid = first_lanes(b.m - j);
    const __m512d state = _mm512_maskz_loadu_pd(valid, b.end_state + j);
    const __m512d delta = _mm512_maskz_loadu_pd(valid, b.end_delta + j);
    const __mmask8 unsolved = _mm512_mask_cmp_pd_mask(valid, state, _mm512_set1_pd(double(end_solved)), _CMP_NEQ_UQ);
    const __mmask8 low = _mm512_mask_cmp_pd_mask(valid, delta, _mm512_set1_pd(threshold), _CMP_NGT_UQ);
    return static_cast<unsigned>(unsolved | low);
}

// ratio_ends eight pairs a step (batch_avx512.hpp): the whole vectors of whole_vectors(b.m).
template <Criterion C>
__attribute__((target("avx512f"))) void ratio_ends_avx512(const SegmentSetup& seg, double inv_T, PairBatch& b) {
    const avx512::RatioConstants k = avx512::ratio_constants(seg, inv_T);
    const std::size_t m = whole_vectors(b.m);
    for (std::size_t j = 0; j < m; j += 8) avx512::problem_group<C>(k, b, j), avx512::ends_group<C>(k, b, j);
}

// second_ends and newton_round eight searches a step (batch_avx512.hpp), over the same whole vectors.
__attribute__((target("avx512f"))) void second_ends_avx512(const SegmentSetup& seg, double inv_T, PairBatch& b,
                                                           std::size_t left) {
    const avx512::RatioConstants k = avx512::ratio_constants(seg, inv_T);
    for (std::size_t q = 0; q < left; q += 8) avx512::second_end_group(k, b, q);
}

__attribute__((target("avx512f"))) void newton_round_avx512(const SegmentSetup& seg, double inv_T, PairBatch& b,
                                                            std::size_t left) {
    const avx512::RatioConstants k = avx512::ratio_constants(seg, inv_T);  // some 60 broadcasts: a few ns a round
    for (std::size_t q = 0; q < left; q += 8) avx512::newton_group(k, b, q);
}

#endif

// The loops of a batch's solve, for solve_with: the portable ones (vectorised by the compiler, in clones) ...
struct PortableLoops {
    template <Criterion C>
    static std::size_t pack(const SegmentSetup& seg, const PairSource& cloud, PairBatch& b) {
        if (b.range)
            classify_pairs<true>(seg, cloud.points, b);
        else
            classify_pairs<false>(seg, cloud.points, b);
        return pack_pairs<C>(seg, cloud, b);
    }
    template <Criterion C>
    static void ends(const SegmentSetup& seg, double inv_T, PairBatch& b) { ratio_ends<C>(seg, inv_T, b); }
    static std::size_t list_second(PairBatch& b) {
        std::size_t left = 0;
        for (std::size_t j = 0; j < b.m; ++j) {
            b.searched[left] = j;
            left += b.end_state[j] == end_second ? 1 : 0;
        }
        return left;
    }
    template <Criterion C>
    static void gather(PairBatch& b, std::size_t left) { gather_searches<C>(b, left); }
    static void second_ends(const SegmentSetup& seg, double inv_T, PairBatch& b, std::size_t left) {
        detail::second_ends(seg, inv_T, b, left);
    }
    static void newton_round(const SegmentSetup& seg, double inv_T, PairBatch& b, std::size_t left) {
        detail::newton_round(seg, inv_T, b, left);
    }
};

#if COBOTSAFE_AVX512_INTRINSICS
// ... and the AVX-512F ones, for a range batch on a CPU that has them (the indexed batches keep the portable
// loops, which the tests compare them with on the same points).
struct Avx512Loops {
    template <Criterion C>
    static std::size_t pack(const SegmentSetup& seg, const PairSource& cloud, PairBatch& b) {
        return classify_and_pack_range_avx512<C>(seg, cloud, b);
    }
    template <Criterion C>
    static void ends(const SegmentSetup& seg, double inv_T, PairBatch& b) { ratio_ends_avx512<C>(seg, inv_T, b); }
    static std::size_t list_second(PairBatch& b) { return list_second_avx512(b); }
    template <Criterion C>
    static void gather(PairBatch& b, std::size_t left) { gather_searches_avx512<C>(b, left); }
    static void second_ends(const SegmentSetup& seg, double inv_T, PairBatch& b, std::size_t left) {
        second_ends_avx512(seg, inv_T, b, left);
    }
    static void newton_round(const SegmentSetup& seg, double inv_T, PairBatch& b, std::size_t left) {
        newton_round_avx512(seg, inv_T, b, left);
    }
};
// ... and the AVX2 ones (batch_avx2.hpp), for a range batch on the avx2 path.
struct Avx2Loops {
    template <Criterion C>
    static std::size_t pack(const SegmentSetup& seg, const PairSource& cloud, PairBatch& b) {
        return avx2::pack_range<C>(seg, cloud, b);
    }
    template <Criterion C>
    static void ends(const SegmentSetup& seg, double inv_T, PairBatch& b) {
        avx2::ratio_ends<C>(seg, inv_T, b, whole_vectors(b.m));
    }
    static std::size_t list_second(PairBatch& b) { return avx2::list_second(b); }
    template <Criterion C>
    static void gather(PairBatch& b, std::size_t left) { avx2::gather_searches<C>(b, left); }
    static void second_ends(const SegmentSetup& seg, double inv_T, PairBatch& b, std::size_t left) {
        avx2::second_ends(seg, inv_T, b, left);
    }
    static void newton_round(const SegmentSetup& seg, double inv_T, PairBatch& b, std::size_t left) {
        avx2::newton_round(seg, inv_T, b, left);
    }
};

inline bool on_avx2_path() { return loaded_simd_path == SimdPath::avx2; }
#endif

template <Criterion C, class Loops>
void solve_with(const SegmentSetup& seg, double inv_T, const PairSource& cloud, PairBatch& b) {
    b.m = Loops::template pack<C>(seg, cloud, b);
    Loops::template ends<C>(seg, inv_T, b);
    // The pairs whose minimum is not at the end tested first to the lanes of the second ends and of the Newton
    // searches (the others' results stay where end_decision put them, in packed order).
    std::size_t left = Loops::list_second(b);
    if (left == 0) return;
    Loops::template gather<C>(b, left);
    // The finished searches' results to their packed pairs, the others moved up; returns how many are left. Only
    // once a quarter of them are finished: until then they stay, and newton_lane_step leaves them as they are
    // (stopped at the same s, with the same A and L), so that each move of the searches left retires many.
    const auto take_result = [&b](std::size_t q) {  // of a finished search, after search_results
        const std::size_t j = b.searched[q];
        b.end_delta[j] = b.n_value[q], b.end_s[j] = b.n_s[q], b.end_state[j] = b.n_state[q];
    };
    const auto retire = [&](std::size_t count) {
        if (4 * searches_done(b, count) < count) return count;
        search_results(b, whole_vectors(count));
        std::size_t kept = 0;
        for (std::size_t q = 0; q < count; ++q) {
            if (b.n_done[q] != 0.0) {
                take_result(q);
                continue;
            }
            if (kept != q) move_search(b, kept, q);
            ++kept;
        }
        return kept;
    };
    Loops::second_ends(seg, inv_T, b, whole_vectors(left));
    left = retire(left);
    // Rounds of one step of every search, the finished ones dropped, until none is left; a search still going
    // after max_rounds (none on scene W takes 20) is finished by newton_minimum, which gives the same iterates (the
    // finished ones not yet retired keep their results).
    constexpr int max_rounds = COBOTSAFE_NEWTON_ROUNDS;
    for (int round = 0; left > 0; ++round) {
        if (round == max_rounds) {
            search_results(b, whole_vectors(left));
            for (std::size_t q = 0; q < left; ++q) {
                if (b.n_done[q] != 0.0) {
                    take_result(q);
                    continue;
                }
                const std::size_t j = b.searched[q];
                const RatioProblem p = packed_problem(b, j, seg, inv_T, contact_c<C>(b.pc[j]));
                const RatioMinimum m = newton_minimum(p, b.lo[j], b.hi[j], b.n_phi_lo[q], b.n_phi_hi[q]);
                b.end_delta[j] = m.delta, b.end_s[j] = m.s;
                b.end_state[j] = windows_may_gain(p, m) ? double(end_windows) : double(end_solved);
            }
            break;
        }
        Loops::newton_round(seg, inv_T, b, whole_vectors(left));
        left = retire(left);
    }
}

template <Criterion C>
void solve(const SegmentSetup& seg, double inv_T, const PairSource& cloud, PairBatch& b) {
    if (b.n == 0) return;
#if COBOTSAFE_AVX512_INTRINSICS
    if (b.range && on_avx512_path()) return solve_with<C, Avx512Loops>(seg, inv_T, cloud, b);
    if (b.range && on_avx2_path()) return solve_with<C, Avx2Loops>(seg, inv_T, cloud, b);
#endif
    solve_with<C, PortableLoops>(seg, inv_T, cloud, b);
}

}  // namespace

unsigned wanted_lanes(const PairBatch& b, std::size_t j, double threshold, bool per_point) noexcept {
    const std::size_t lanes = b.m - j < 8 ? b.m - j : 8;
    if (per_point) return (1u << lanes) - 1u;
#if COBOTSAFE_AVX512_INTRINSICS
    if (on_avx512_path()) return wanted_lanes_avx512(b, j, threshold);
    if (on_avx2_path()) return avx2::wanted_lanes(b, j, threshold);
#endif
    unsigned want = 0;
    for (std::size_t q = 0; q < lanes; ++q) {
        const bool solved = b.end_state[j + q] == double(end_solved);
        want |= (!solved | !(b.end_delta[j + q] > threshold)) ? 1u << q : 0u;
    }
    return want;
}

void exact_pairs(const SegmentSetup& seg, double inv_T, Criterion criterion, const PairSource& cloud,
                 PairBatch& batch) noexcept {
    with_criterion(criterion, [&](auto tag) {
        constexpr Criterion C = decltype(tag)::value;
        if constexpr (rule_of(C).pairs == PairRule::ratio) solve<C>(seg, inv_T, cloud, batch);
    });
}

}  // namespace cobotsafe::detail
