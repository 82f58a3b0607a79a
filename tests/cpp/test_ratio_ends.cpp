// The batched exact solve (src/core/batch.cpp) against minimise_ratio one pair at a time, bit for bit. The batch
// computes the ratio at the end it tests first in a loop the compiler vectorises (end_values), decides the pairs
// whose minimum lies there (end_decision), tests the other end of the rest (second_end) and runs the Newton
// searches of those whose minimum lies inside in vectorised rounds (newton_lane_step); all
// of it must give exactly the value of minimise_ratio, the solver the reference tests check (test_kernel.cpp).
// Reaches into the kernel's internals (src/core/ratio.hpp, segment.hpp), as test_mass_bound.cpp does.
#include <gtest/gtest.h>

#include <cfloat>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <memory>
#include <random>
#include <vector>

#include "batch.hpp"
#include "ratio.hpp"
#include "reference.hpp"
#include "segment.hpp"
#include "support.hpp"

namespace {

using cobotsafe::Criterion;
using cobotsafe::detail::RatioMinimum;
using cobotsafe::detail::RatioProblem;
using cobotsafe::detail::SegmentSetup;
using reference::Scene;

std::uint64_t bits(double x) {
    std::uint64_t u;
    std::memcpy(&u, &x, sizeof u);
    return u;
}

std::size_t cases() { return support::case_count(3000); }

// minimise_ratio of the pair (segment k, point i) as pair() sets it up; c = 0 for ssm.
RatioProblem problem_of(const Scene& sc, const SegmentSetup& seg, std::size_t i, double c) {
    return cobotsafe::detail::make_problem(seg, sc.points.data() + 3 * i, c, sc.h(i), 1.0 / sc.stop_time);
}

// Case n of a test's random scenes, drawn from rng (seeded by the caller): a radius array on even cases, human
// masses on two cases in three.
Scene random_case(std::mt19937_64& rng, std::size_t n, int max_points, bool beyond_min_distance = false) {
    reference::GeneratorOptions opt;
    opt.radius = n % 2 == 0;
    opt.human_mass = n % 3 != 0;
    opt.max_points = max_points;
    opt.beyond_min_distance = beyond_min_distance;
    return reference::random_scene(rng, opt);
}

// The parts the batch is made of, one pair at a time: the same value and s as minimise_ratio_on, bit for bit,
// and minimise_ratio adds nothing where windows_may_gain is false.
TEST(RatioEnds, PartsMatchMinimiseRatioBitForBit) {
    std::size_t at_first = 0, at_second = 0, inside = 0, no_interval = 0, windows_count = 0;
    for (std::size_t n = 0; n < cases(); ++n) {
        const std::uint64_t seed = support::case_seed(900, n);
        std::mt19937_64 rng(seed);
        const Scene sc = random_case(rng, n, 30);
        SCOPED_TRACE(testing::Message() << "case " << n << " seed 0x" << std::hex << seed);
        const cobotsafe::SegmentsView view = sc.segments_view();
        for (std::size_t k = 0; k < sc.segment_count(); ++k) {
            SegmentSetup seg;
            cobotsafe::detail::setup_segment(view, k, seg);
            for (std::size_t i = 0; i < sc.point_count(); ++i)
                for (const double c : {sc.c[i], 0.0}) {
                    const RatioProblem p = problem_of(sc, seg, i, c);
                    const RatioMinimum want = cobotsafe::detail::minimise_ratio_on(p, 0.0, 1.0);
                    const cobotsafe::detail::EndValues e = cobotsafe::detail::end_values(p);
                    const cobotsafe::detail::EndDecision d = cobotsafe::detail::end_decision(p, e);
                    RatioMinimum got{d.delta, d.s};
                    const bool second = d.state == cobotsafe::detail::end_second;
                    if (second) {
                        const cobotsafe::detail::SecondEnd o =
                            cobotsafe::detail::second_end(p, e.lo, e.hi, e.first_lo, e.phi_first);
                        ASSERT_EQ(bits(e.first_lo != 0.0 ? o.phi_lo : o.phi_hi), bits(e.phi_first));
                        if (o.done != 0.0) {
                            ++at_second;
                            got = {cobotsafe::detail::ratio_at({o.A, 0.0, 0.0, o.L}), o.s};
                        } else {
                            ++inside;
                            // newton_minimum starts where second_end says (newton_start), and the batch's rounds
                            // repeat it (KernelBatchesMatchOnePairAtATime)
                            const double start = cobotsafe::detail::newton_start(e.lo, e.hi, o.phi_lo, o.phi_hi).s;
                            ASSERT_EQ(bits(o.s), bits(start));
                            got = cobotsafe::detail::newton_minimum(p, e.lo, e.hi, o.phi_lo, o.phi_hi);
                        }
                    } else {
                        ++(got.delta == cobotsafe::detail::infinity ? no_interval : at_first);
                    }
                    ASSERT_EQ(bits(got.delta), bits(want.delta)) << "segment " << k << " point " << i << " c " << c
                                                                 << ": " << got.delta << " vs " << want.delta;
                    ASSERT_EQ(bits(got.s), bits(want.s)) << "segment " << k << " point " << i << " c " << c;
                    // The windows: end_decision's own test where the minimum is at an end, windows_may_gain's after
                    // Newton; both are minimise_ratio's.
                    const bool windows = second ? cobotsafe::detail::windows_may_gain(p, got)
                                                : d.state == cobotsafe::detail::end_windows;
                    ASSERT_EQ(windows, cobotsafe::detail::windows_may_gain(p, want));
                    if (windows) {
                        ++windows_count;
                        continue;
                    }
                    const RatioMinimum full = cobotsafe::detail::minimise_ratio(p);
                    ASSERT_EQ(bits(full.delta), bits(want.delta)) << "segment " << k << " point " << i;
                    ASSERT_EQ(bits(full.s), bits(want.s)) << "segment " << k << " point " << i;
                }
        }
    }
    // Every branch was taken (the test would pass vacuously otherwise).
    EXPECT_GT(at_first, 1000u);
    EXPECT_GT(at_second, 100u);
    EXPECT_GT(inside, 1000u);
    EXPECT_GT(no_interval, 1000u);
    std::printf("  pairs: %zu with the minimum at the end tested first, %zu at the other, %zu inside, %zu with no "
                "L > 0; %zu for the windows\n",
                at_first, at_second, inside, no_interval, windows_count);
}

// The rigidity slack's bound from the bits of x and y (make_problem): above sqrt(x / y), and within 1.127 of it
// for a normal x (tested in long double), over 2^-1074 .. 2^1023 for both; a NaN or infinity (which
// make_problem's min_of replaces by the segment's slack) only where the ratio is out of range.
TEST(RatioEnds, SqrtRatioBoundHolds) {
    std::mt19937_64 rng(support::case_seed(908, 0));
    std::uniform_real_distribution<double> mantissa(1.0, 2.0);
    std::uniform_int_distribution<int> exponent(-1074, 1023);
    std::size_t checked = 0;
    for (std::size_t n = 0; n < 200 * cases(); ++n) {
        const double x = std::ldexp(mantissa(rng), exponent(rng)), y = std::ldexp(mantissa(rng), exponent(rng));
        if (!(std::isfinite(x) && std::isnormal(y))) continue;
        const double bound = cobotsafe::detail::sqrt_ratio_bound(x, y);
        const long double exact = std::sqrt(static_cast<long double>(x) / static_cast<long double>(y));
        if (!(bound < cobotsafe::detail::infinity)) {  // only where x / y is out of range
            ASSERT_TRUE(exact > 1e300L || exact < 1e-300L) << x << " / " << y << " gave " << bound;
            continue;
        }
        ASSERT_GE(static_cast<long double>(bound), exact) << x << " / " << y;
        if (std::isnormal(x)) {  // a subnormal x gives a looser bound (its bits are no longer a log-linear code)
            ASSERT_LE(static_cast<long double>(bound),
                      std::max(1.127L * exact, static_cast<long double>(DBL_MIN) * 1.127L))
                << x << " / " << y;
        }
        ++checked;
    }
    for (const double x : {0.0, 1e-320, 1.0}) ASSERT_GE(cobotsafe::detail::sqrt_ratio_bound(x, 1.0), std::sqrt(x));
    EXPECT_GT(checked, 100000u);
}

// The whole kernel without pruning (every pair through the batches of 64 and the vectorised clones that the
// CPU selects) against minimise_ratio one pair at a time: every point's delta, bit for bit. All pairs lie
// beyond min_distance, so none is a pure-PFL pair.
TEST(RatioEnds, KernelBatchesMatchOnePairAtATime) {
    std::size_t compared = 0;
    for (std::size_t n = 0; n < cases() / 10 + 1; ++n) {
        const std::uint64_t seed = support::case_seed(901, n);
        std::mt19937_64 rng(seed);
        const Scene sc = random_case(rng, n, 300, true);  // several full batches and a partial one
        SCOPED_TRACE(testing::Message() << "case " << n << " seed 0x" << std::hex << seed);
        const cobotsafe::SegmentsView view = sc.segments_view();
        for (const Criterion criterion : {Criterion::mixed, Criterion::ssm}) {
            cobotsafe::Parameters params = sc.parameters(criterion);
            params.prune = false;
            params.per_point = true;
            const support::Run run = support::run(sc, params);
            ASSERT_EQ(run.status, cobotsafe::Status::ok);
            for (std::size_t i = 0; i < sc.point_count(); ++i) {
                double want = 1.0;
                for (std::size_t k = 0; k < sc.segment_count(); ++k) {
                    SegmentSetup seg;
                    cobotsafe::detail::setup_segment(view, k, seg);
                    const double c = criterion == Criterion::ssm ? 0.0 : sc.c[i];
                    const double value = cobotsafe::detail::minimise_ratio(problem_of(sc, seg, i, c)).delta;
                    if (value < want) want = value;
                }
                ASSERT_EQ(bits(run.point_delta[i]), bits(want))
                    << support::name(criterion) << " point " << i << ": " << run.point_delta[i] << " vs " << want;
                ++compared;
            }
        }
    }
    EXPECT_GT(compared, 10000u);
}

// The first tests and the packing of a range of points (the batches without pruning; AVX-512F where the CPU has
// it) against the portable ones of the same points listed by index: the same states, values and s, bit for bit,
// for pairs in the contact zone, moving away and on the ratio, ranges of every length mod 8 and both criteria. A
// wrong lane in the de-interleaving of x, y and z, a packed entry out of place, or L's majorant taken from its
// value at a alone, changes a state or a value (checked).
// What compare_range_with_listed saw.
struct PackingCounts {
    std::size_t compared = 0, zone = 0, away = 0, solved = 0;
    // The packed pairs by what the one-pair code makes of them (end_decision, then second_end): the minimum at the
    // end tested first, no L > 0, for the windows, at the other end, or inside (the Newton searches).
    std::size_t at_first = 0, no_interval = 0, windows = 0, at_second = 0, inside = 0;
};

// What the one-pair code makes of packed pair j of `listed` (the portable batch of points first + solved[j]).
void count_class(const Scene& sc, const SegmentSetup& seg, Criterion criterion, std::size_t point,
                 PackingCounts& counts) {
    const double c = criterion == Criterion::ssm ? 0.0 : sc.c[point];
    const RatioProblem p = problem_of(sc, seg, point, c);
    const cobotsafe::detail::EndValues e = cobotsafe::detail::end_values(p);
    const cobotsafe::detail::EndDecision d = cobotsafe::detail::end_decision(p, e);
    if (d.state == cobotsafe::detail::end_second) {
        const cobotsafe::detail::SecondEnd o = cobotsafe::detail::second_end(p, e.lo, e.hi, e.first_lo, e.phi_first);
        ++(o.done != 0.0 ? counts.at_second : counts.inside);
    } else if (d.state == cobotsafe::detail::end_windows) {
        ++counts.windows;
    } else {
        ++(d.delta == cobotsafe::detail::infinity ? counts.no_interval : counts.at_first);
    }
}

// The batch of points [first, first + count) of scene sc, every segment and both criteria, as a range (the AVX-512F
// loops where the CPU has them) and listed by index (the portable loops): the same lists, states, values and s.
void compare_range_with_listed(const Scene& sc, std::size_t first, std::size_t count, PackingCounts& counts) {
    using cobotsafe::detail::PairBatch;
    static auto range = std::make_unique<PairBatch>(), listed = std::make_unique<PairBatch>();
    const cobotsafe::SegmentsView view = sc.segments_view();
    const cobotsafe::detail::PairSource source{sc.points.data(), sc.c.data(),
                                               sc.inv_human_mass.empty() ? nullptr : sc.inv_human_mass.data()};
    for (std::size_t k = 0; k < sc.segment_count(); ++k) {
        SegmentSetup seg;
        cobotsafe::detail::setup_segment(view, k, seg);
        cobotsafe::detail::set_zone_limits(seg, sc.min_distance);
        for (const Criterion criterion : {Criterion::mixed, Criterion::ssm}) {
            for (PairBatch* b : {range.get(), listed.get()}) {
                b->n = count;
                b->m = b->n_single = 0;  // what a batch of 0 pairs leaves (exact_pairs returns at once), not the last
                b->range = b == range.get();
                for (std::size_t j = 0; j < count; ++j) b->point[j] = first + j;
                cobotsafe::detail::exact_pairs(seg, 1.0 / sc.stop_time, criterion, source, *b);
            }
            // The contact zone's pairs listed, the ratio's packed, the rest moving away: the same lists.
            ASSERT_EQ(range->n_single, listed->n_single) << "segment " << k;
            counts.zone += range->n_single;
            counts.away += count - range->n_single - range->m;
            for (std::size_t q = 0; q < range->n_single; ++q) ASSERT_EQ(range->singles[q], listed->singles[q]);
            ASSERT_EQ(range->m, listed->m) << "segment " << k;
            for (std::size_t j = 0; j < range->m; ++j) {
                // Every pair whose minimum is not at the end tested first went to the second ends' lanes (a pair
                // left out of their list would keep end_second, and the kernel would give it to the one-pair
                // code: the same value).
                ASSERT_NE(range->end_state[j], double(cobotsafe::detail::end_second)) << "packed pair " << j;
                ASSERT_NE(listed->end_state[j], double(cobotsafe::detail::end_second)) << "packed pair " << j;
                ASSERT_EQ(range->solved[j], listed->solved[j]) << "packed pair " << j << " of segment " << k;
                ASSERT_EQ(bits(range->end_state[j]), bits(listed->end_state[j])) << "packed pair " << j;
                ASSERT_EQ(bits(range->end_delta[j]), bits(listed->end_delta[j])) << "packed pair " << j;
                ASSERT_EQ(bits(range->end_s[j]), bits(listed->end_s[j])) << "packed pair " << j;
                ++counts.solved;
                count_class(sc, seg, criterion, first + listed->solved[j], counts);
            }
            counts.compared += count;
        }
    }
}

// The first tests, the packing and the ends of a range of points (the batches without pruning; AVX-512F where the
// CPU has it) against the portable loops of the same points listed by index, bit for bit, for pairs in the contact
// zone, moving away and on the ratio, ranges of every length mod 8 and both criteria. A wrong lane in the
// de-interleaving of x, y and z, a packed entry out of place, L's majorant taken from its value at a alone, or a
// wrong operand in the ends' loop (batch_avx512.hpp) changes a state or a value (checked).
TEST(RatioEnds, RangePackingMatchesIndexedPacking) {
    PackingCounts counts;
    for (std::size_t n = 0; n < cases() / 10 + 1; ++n) {
        const std::uint64_t seed = support::case_seed(907, n);
        std::mt19937_64 rng(seed);
        const Scene sc = random_case(rng, n, 300);
        SCOPED_TRACE(testing::Message() << "case " << n << " seed 0x" << std::hex << seed);
        const std::size_t N = sc.point_count();
        const std::size_t first = N > 1 ? rng() % (N / 2) : 0;
        compare_range_with_listed(sc, first, std::min(N - first, cobotsafe::detail::pair_batch_size), counts);
        if (HasFatalFailure()) return;
    }
    EXPECT_GT(counts.compared, 10000u);
    EXPECT_GT(counts.zone, 100u);
    EXPECT_GT(counts.away, 100u);
    EXPECT_GT(counts.solved, 1000u);
}

// The same where the reflected inverse mass nearly vanishes at an end: one-joint links (M(s) of rank 1) and points
// beside a, off the axis, nearly normal to J_a (a tilt of 1e-11 to 1e-7 rad toward J_a's side that approaches), with
// no human mass, so that sqrt(Q) at s = 0 is at most about the rigidity slack eps while L > 0: there the contact term
// drops out (S <= eps with c > 0). The ends' AVX-512 loop adds c (S - eps) and c S' only where S > eps, as
// evaluate() does; adding them wherever c > 0 fails this test (checked).
TEST(RatioEnds, RangeEndsMatchWhereTheMassVanishes) {
    std::uniform_real_distribution<double> u(0.0, 1.0);
    PackingCounts counts;
    std::size_t vanishing = 0;
    for (std::size_t n = 0; n < cases() / 30 + 1; ++n) {
        const std::uint64_t seed = support::case_seed(911, n);
        std::mt19937_64 rng(seed);
        SCOPED_TRACE(testing::Message() << "case " << n << " seed 0x" << std::hex << seed);
        Scene sc;
        sc.stop_time = 0.5;
        sc.min_distance = 0.0;
        const reference::Vec3 a = {u(rng), u(rng), u(rng)};
        const reference::Vec3 r_ba = reference::scaled(0.1 + 0.4 * u(rng), reference::random_direction(rng));
        const reference::Link link = reference::random_link(rng, r_ba, 1, 1.0);
        reference::append_segment(sc, link, a, reference::add(a, r_ba), n % 2 == 0 ? 0.0 : 0.02 * u(rng), true);
        const reference::Vec3 va = Scene::vec(sc.va, 0);
        const reference::Vec3 toward = reference::scaled(1.0 / reference::norm(va), va);
        for (int i = 0; i < 64; ++i) {
            // Normal to J_a (and so to va), turned away from b so that a is the closest axis point (s0 = 0).
            reference::Vec3 d = reference::cross(toward, reference::random_direction(rng));
            d = reference::scaled(1.0 / reference::norm(d), d);
            if (reference::dot(d, r_ba) > 0.0) d = reference::scaled(-1.0, d);
            d = reference::add(d, reference::scaled(std::pow(10.0, -11.0 + 4.0 * u(rng)), toward));
            const reference::Vec3 p = reference::add(a, reference::scaled(sc.rho(0) + 0.01 + 0.5 * u(rng), d));
            sc.points.insert(sc.points.end(), p.begin(), p.end());
            sc.c.push_back(0.1 + u(rng));
            sc.inv_human_mass.push_back(0.0);
        }
        compare_range_with_listed(sc, 0, sc.point_count(), counts);
        if (HasFatalFailure()) return;
        SegmentSetup seg;
        cobotsafe::detail::setup_segment(sc.segments_view(), 0, seg);
        for (std::size_t i = 0; i < sc.point_count(); ++i) {
            const RatioProblem p = problem_of(sc, seg, i, sc.c[i]);
            const double S = std::sqrt(std::max(p.Q0 - p.s0 * p.Q1 + p.s0 * p.s0 * p.Q2, 0.0));  // at s = 0
            vanishing += (p.L0 + p.l1 * (0.0 - p.s0) > 0.0) & (S <= p.eps) ? 1 : 0;
        }
    }
    EXPECT_GT(counts.solved, 1000u);
    EXPECT_GT(vanishing, counts.solved / 8) << "the contact term must drop out at s = 0, where L > 0, for many pairs";
}

// Range batches of every size from 0 to 40 pairs and sizes about the multiples of 4, 8 and 64 up to the full 256
// (the AVX2 loops take four pairs a step and the ratio's eight, the AVX-512 ones eight, with a remainder; a batch of
// 0 pairs returns at once), against the portable loops of the same points listed by index, bit for bit, on the
// SIMD path that runs (make test runs it on every one). Every class of pair occurs: the contact zone, moving away,
// and of the packed ones the minimum at the end tested first, the other end and inside (the Newton searches; no
// L > 0 and the windows are rare among packed pairs, whose L's majorant is positive, and only counted); a lane of a remainder read from the wrong place, or a search moved to the wrong lane, changes a state
// or a value.
TEST(RatioEnds, RangeBatchesOfEverySizeMatchIndexedBatches) {
    std::vector<std::size_t> sizes;
    for (std::size_t n = 0; n <= 40; ++n) sizes.push_back(n);
    for (const std::size_t n : {63, 64, 65, 127, 128, 129, 191, 193, 252, 253, 254, 255, 256}) sizes.push_back(n);
    PackingCounts counts;
    std::size_t empty = 0;
    for (std::size_t n = 0; n < cases() / 100 + 3; ++n) {
        const std::uint64_t seed = support::case_seed(913, n);
        std::mt19937_64 rng(seed);
        const Scene sc = random_case(rng, n, 600);
        SCOPED_TRACE(testing::Message() << "case " << n << " seed 0x" << std::hex << seed);
        const std::size_t N = sc.point_count();
        for (const std::size_t size : sizes) {
            if (size > N) continue;
            const std::size_t first = rng() % (N - size + 1);
            SCOPED_TRACE(testing::Message() << size << " pairs from point " << first);
            compare_range_with_listed(sc, first, size, counts);
            if (HasFatalFailure()) return;
            empty += size == 0 ? 1 : 0;
        }
    }
    EXPECT_GT(empty, 0u);
    EXPECT_GT(counts.zone, 100u);
    EXPECT_GT(counts.away, 1000u);
    EXPECT_GT(counts.at_first, 1000u);
    EXPECT_GT(counts.at_second, 100u);
    EXPECT_GT(counts.inside, 1000u);
    std::printf("  range batches: %zu pairs, %zu in the contact zone, %zu moving away; packed: %zu at the end tested "
                "first, %zu with no L > 0, %zu for the windows, %zu at the other end, %zu inside\n",
                counts.compared, counts.zone, counts.away, counts.at_first, counts.no_interval, counts.windows,
                counts.at_second, counts.inside);
}

}  // namespace
