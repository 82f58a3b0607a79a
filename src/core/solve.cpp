// The solve (docs/design.md §2, §4, §8): every segment against the cloud. For the criteria valued pair by pair
// (PairRule::ratio) the cells, blocks and points the pruning's bounds cannot rule out go to the pair code, one pair
// at a time or batched (batch.cpp); the sensorless pfl criterion is valued segment by segment. Then the result:
// delta, the limiting pair, the per-segment and per-point deltas.
#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstddef>

#include "batch.hpp"
#include "kernel.hpp"
#include "linalg.hpp"
#include "paper.hpp"
#include "prune.hpp"
#include "ratio.hpp"
#include "segment.hpp"

namespace cobotsafe::detail {

namespace {

struct PairValue {
    double delta;     // [-] uncapped pair delta; +inf when the pair cannot limit (or was pruned)
    double s;         // [-]
    bool full_speed;  // pure-PFL rule
    bool solved;      // went to a per-pair solver
    int iterations;   // Algorithm 1 iterations (paper solver), 0 otherwise
    bool fallback;    // Algorithm 1's delta failed verification
};

// The pairs of one call under a criterion of PairRule::ratio, segment by segment.
template <Criterion C>
struct PairScan {
    static_assert(rule_of(C).pairs == PairRule::ratio, "the pfl criterion has no pairs (run_pfl)");
    Kernel& kernel;
    ScanScratch& scratch;  // this thread's: sphere outputs, batch, counts (the segments it scans are its own)

    PairValue pair(std::size_t k, std::size_t i, double threshold, bool prune) const {
        const HumanView& human = kernel.human;
        SegmentSetup& seg = kernel.buffers.setup[k];
        const double* pt = human.points + 3 * i;
        double r[3], t;
        sub3(pt, seg.a, r);
        // Cheap tests first: squared distances and the direction of motion need no square root.
        const double D2 = axis_distance2(seg, r, &t);
        const double rho = seg.radius;
        const bool zone = in_contact_zone<C>(D2, seg);
        if constexpr (rule_of(C).zone == ZoneRule::stop)
            if (zone) return {0.0, t, false, false, 0, false};  // on or inside the capsule
        const double h = kernel.h_of(i);
        if constexpr (rule_of(C).zone == ZoneRule::pure_pfl) {
            // Closer than d_min, or on or inside the capsule even when d_min = 0: pure PFL.
            if (zone) {
                // Pure PFL (paper eq. 5): n unknown, so the bound holds for every direction and every s.
                // Reported at the closest axis point (its distance is the pair's), with the full speed vmax.
                if (seg.vmax <= 0.0) return {infinity, t, true, false, 0, false};
                if (seg.zone_scale > 0.0) return {human.c[i] * seg.zone_scale, t, true, false, 0, false};
                refine_mass_bound(kernel.segments, k, seg);
                const double root = (h == 0.0) ? seg.sqrt_mu : std::sqrt(seg.mu + h);
                return {human.c[i] * root / seg.vmax, t, true, false, 0, false};
            }
        }
        const double l_max = l_max_at(seg, r);
        if (l_max <= 0.0) return {infinity, t, false, false, 0, false};  // moving away along the whole segment
        const double c = contact_c<C>(human.c[i]);
        const double d_axis = std::sqrt(D2);
        const double inv_T = kernel.inv_T;
        if (prune) {
            const double root = (h == 0.0) ? seg.sqrt_mu : std::sqrt(seg.mu + h);
            if (ratio_bound_reaches(d_axis, rho, inv_T, c * root, 2.0 * c * seg.eps, seg.vmax, seg.l_slack, l_max,
                                    threshold))
                return {infinity, t, false, false, 0, false};
        }
        const RatioProblem problem = make_problem(seg, pt, c, h, inv_T);
        const Parameters& params = kernel.params;
        if (params.solver == Solver::paper) {
            const PaperOutcome out = paper_delta_search(problem, d_axis, params.paper_max_iterations);
            if (ratio_feasible(problem, out.delta)) return {out.delta, out.s, false, true, out.iterations, false};
            const RatioMinimum exact = minimise_ratio(problem);  // fall back to the verified optimum
            return {exact.delta, exact.s, false, true, out.iterations, true};
        }
        const RatioMinimum m = minimise_ratio(problem);
        return {m.delta, m.s, false, true, 0, false};
    }

    void consider(std::size_t k, std::size_t i, const PairValue& v) {
        const Parameters& params = kernel.params;
        // NaN can only come from overflow of extreme inputs; it must stop the robot, not pass.
        const double value = (v.delta >= 0.0) ? v.delta : 0.0;
        if (v.solved) ++scratch.pairs_solved;
        if (params.solver == Solver::paper && v.solved) {
            ++scratch.histogram[std::min(v.iterations, max_paper_iterations + 1)];
            scratch.paper_iterations = std::max(scratch.paper_iterations, v.iterations);
            if (v.fallback) ++scratch.paper_fallbacks;
        }
        SegmentBest& b = kernel.buffers.best[k];
        // Ties go to the lowest point index, so the limiting pair does not depend on the scan order.
        const int point = static_cast<int>(kernel.sorted ? static_cast<std::size_t>(kernel.index[i]) : i);
        if (value < b.delta || (value == b.delta && b.point >= 0 && point < b.point))
            b = {value, point, v.s, v.full_speed};
        if (params.per_point && value < kernel.point_delta[i]) kernel.point_delta[i] = value;
    }

    double point_threshold(std::size_t k, std::size_t i) const {
        const double best = kernel.buffers.best[k].delta;
        return kernel.params.per_point ? std::max(best, kernel.point_delta[i]) : best;
    }

    void scan_points(std::size_t k, std::size_t begin, std::size_t end, bool prune) {
        if (kernel.params.solver == Solver::exact) {
            PairBatch& batch = scratch.batch[0];
            for (std::size_t i = begin; i < end; i += pair_batch_size) {
                if (kernel.time_is_up(scratch.checks)) return;
                gather_range(batch, i, std::min(end, i + pair_batch_size));
                solve_batch(k, batch, prune);
            }
            return;
        }
        for (std::size_t i = begin; i < end; ++i) {
            if ((i - begin) % 64 == 0 && kernel.time_is_up(scratch.checks)) return;
            consider(k, i, pair(k, i, point_threshold(k, i), prune));
        }
    }

    static void add_to_batch(PairBatch& batch, std::size_t i) {
        batch.point[batch.n++] = i;
        batch.range = false;
    }

    // Points [begin, end) into the batch.
    static void gather_range(PairBatch& batch, std::size_t begin, std::size_t end) {
        batch.n = end - begin;
        batch.point[0] = begin;  // the others are implied (PairBatch::point_of)
        batch.range = true;
    }

    // The batch's pairs in order, as pair() would give them (exact solver).
    void solve_batch(std::size_t k, PairBatch& batch, bool prune) {
        const HumanView& human = kernel.human;
        const bool per_point = kernel.params.per_point;
        const SegmentBest& best = kernel.buffers.best[k];
        exact_pairs(kernel.buffers.setup[k], kernel.inv_T, C, {human.points, human.c, human.inv_human_mass}, batch);
        // The ratio's pairs, in packed order (consider() keeps the lowest value and, of equal ones, the lowest
        // point index, whatever the order). consider() only where the value may change something (NaN included,
        // which it makes 0); the windows' pairs to the one-pair code. Eight pairs a step are tested against the
        // best value at the step's start (wanted_lanes): a pair not wanted then is not later (the best only
        // falls); a wanted one is tested again as the best stands now.
        std::size_t solved_here = 0;  // a local count: a count in memory chains every pair to the last
        for (std::size_t group = 0; group < batch.m; group += 8) {
            const std::size_t lanes = std::min<std::size_t>(8, batch.m - group);
            unsigned want = wanted_lanes(batch, group, best.delta, per_point);
            solved_here += lanes;  // less those that go to consider(), which counts them (no popcount: in the
                                   // baseline build it is a library call)
            for (; want != 0; want &= want - 1) {
                const std::size_t j = group + static_cast<std::size_t>(__builtin_ctz(want));
                const bool solved = batch.end_state[j] == double(end_solved);
                const bool wanted = !solved | per_point | !(batch.end_delta[j] > best.delta);
                if (!wanted) continue;
                --solved_here;
                const std::size_t i = batch.point_of(batch.solved[j]);
                if (solved)
                    consider(k, i, {batch.end_delta[j], batch.end_s[j], false, true, 0, false});
                else
                    consider(k, i, pair(k, i, point_threshold(k, i), prune));
            }
        }
        scratch.pairs_solved += solved_here;
        // The contact zone's pairs (pure PFL, or inside the capsule): the one-pair code. (Those moving away have an
        // infinite value, which consider() would leave.)
        for (std::size_t q = 0; q < batch.n_single; ++q) {
            const std::size_t i = batch.point_of(batch.singles[q]);
            consider(k, i, pair(k, i, point_threshold(k, i), prune));
        }
    }

    // Fewer kept points of a block than this go to pair() one by one: the batch's overhead showed on scene W (with
    // every block's kept points in a batch, W 166 -> 178 us; from 2, 4, 8 kept, or never: 167, 163, 167, 166 us).
    static constexpr int min_batch = 4;

    // gap: distance from the segment's axis to the block's sphere [m] (sphere_filter_loop), which routes its points.
    void scan_block(std::size_t k, const PointBlock& blk, double gap) {
        const SegmentSetup& seg = kernel.buffers.setup[k];
        const SegmentBest& best = kernel.buffers.best[k];
        const double zone = zone_radius_of<C>(seg);
        double keep[block_size];
        // One square root a block instead of one a point (blk.h_min is 0 without 1/m_H).
        const double root = blk.h_min > 0.0 ? std::sqrt(seg.mu + blk.h_min) : seg.sqrt_mu;
        const double threshold = best.delta, best_point = static_cast<double>(best.point);
        const double zone2 = zone2_of<C>(seg);
        const int kept = filter_points<C>(kernel, seg, blk, root, zone2, threshold, best_point, keep);
        if (kept == 0) return;  // the usual case: the block costs no scalar pass
        // The points in the zone go to pair() (their value needs no solve: through the batch they cost scene N with
        // per-point deltas 3.6 -> 4.1 ms); the others, when at least min_batch, are solved together (exact_pairs),
        // without pair()'s own bound at the threshold of the moment: the block filter has just tested nearly the
        // same bound, and a person at the robot keeps most of a block's points. Where the block's sphere lies
        // wholly beyond the zone or in it, its points need no test of their own. The routing only decides which
        // code computes a pair, not its value: both give the same, so it needs no margin for rounding.
        const bool beyond = gap > zone, inside = gap + 2.0 * blk.radius < zone;
        PairBatch& batch = scratch.batch[0];
        batch.n = 0;
        for (std::size_t i = blk.begin; i < blk.end; ++i) {
            if (keep[i - blk.begin] == 0.0) continue;
            bool in_zone = inside;
            if (!beyond && !inside) {
                double r[3], t;
                sub3(kernel.human.points + 3 * i, seg.a, r);
                in_zone = axis_distance2(seg, r, &t) <= zone2;
            }
            if (in_zone)
                consider(k, i, pair(k, i, point_threshold(k, i), true));
            else
                add_to_batch(batch, i);
        }
        if (batch.n >= min_batch) {
            solve_batch(k, batch, true);
            return;
        }
        for (std::size_t j = 0; j < batch.n; ++j) {
            const std::size_t i = batch.point[j];
            consider(k, i, pair(k, i, point_threshold(k, i), true));
        }
    }

    // Scans the segments handed out by `next` (in increasing order: one thread takes them all in turn) until none is
    // left or the time is up. A segment's scan reads only shared, read-only data and writes its own best and
    // SegmentSetup and this thread's scratch: the same whichever thread scans it.
    void run(std::atomic<std::size_t>& next) {
        KernelBuffers& buffers = kernel.buffers;
        const Parameters& params = kernel.params;
        const SphereArrays& cell_spheres = buffers.cell_spheres;
        const SphereArrays& block_spheres = buffers.block_spheres;
        double* cell_pruned = scratch.cell_pruned.data();
        double* cell_distance = scratch.cell_distance.data();
        double* block_pruned = scratch.block_pruned.data();
        double* block_distance = scratch.block_distance.data();
        const PointBlock* cells = buffers.cells.data();
        const PointBlock* blocks = buffers.blocks.data();
        const std::size_t* block_order = buffers.block_order.data();
        const std::size_t cell_count = kernel.cell_count;
        const bool prune = kernel.pruning();  // build_blocks() already ran
        for (std::size_t k = next.fetch_add(1, std::memory_order_relaxed); k < kernel.segments.count;
             k = next.fetch_add(1, std::memory_order_relaxed)) {
            SegmentBest& best = buffers.best[k];
            best = {1.0, -1, 0.0, false};
            if (kernel.time_is_up(scratch.checks)) return;
            if (!prune) {
                scan_points(k, 0, kernel.human.count, false);
                continue;
            }
            // A cell that may limit is scanned block by block, its blocks that may limit point by point.
            // The cell nearest the segment goes first, so its delta prunes the rest early. The spheres are
            // tested in vectorised passes at the threshold of the moment, and again one by one once the
            // threshold has fallen (a lower threshold prunes more).
            const SegmentSetup& seg = buffers.setup[k];
            if (!still_segment_may_limit<C>() && seg.vmax <= 0.0) continue;  // a still segment hurts no one
            if (!seg.may_limit) continue;  // the sort's cell tests ruled out every point (mark_cells_that_may_limit)
            // With per-point deltas the threshold is 1, which no tie can change: no best point to beat.
            const auto threshold = [&] { return params.per_point ? 1.0 : best.delta; };
            const auto best_point = [&] { return params.per_point ? -1.0 : static_cast<double>(best.point); };
            const double cell_threshold = threshold(), cell_best = best_point();
            if (!cells_may_limit<C>(kernel, k, cell_pruned, cell_distance, cell_threshold, cell_best)) continue;
            std::size_t first = 0;
            for (std::size_t g = 1; g < cell_count; ++g)
                if (cell_distance[g] < cell_distance[first]) first = g;
            for (std::size_t step = 0; step < cell_count; ++step) {
                const std::size_t g = (step == 0) ? first : (step <= first ? step - 1 : step);
                if (cell_pruned[g] != 0.0) continue;
                if (threshold() != cell_threshold || best_point() != cell_best) {
                    filter_spheres<C>(kernel, seg, cell_spheres, cell_pruned, cell_distance, g, g + 1, threshold(),
                                      best_point());
                    if (cell_pruned[g] != 0.0) continue;
                }
                const double block_threshold = threshold(), block_best = best_point();
                filter_spheres<C>(kernel, seg, block_spheres, block_pruned, block_distance, cells[g].begin,
                                  cells[g].end, block_threshold, block_best);
                for (std::size_t m = cells[g].begin; m < cells[g].end; ++m) {
                    if (block_pruned[m] != 0.0) continue;
                    if (kernel.time_is_up(scratch.checks)) return;
                    const PointBlock& blk = blocks[block_order[m]];
                    if (threshold() != block_threshold || best_point() != block_best) {
                        filter_spheres<C>(kernel, seg, block_spheres, block_pruned, block_distance, m, m + 1,
                                          threshold(), best_point());
                        if (block_pruned[m] != 0.0) continue;
                    }
                    scan_block(k, blk, block_distance[m]);
                }
            }
        }
    }
};

// The scan on the workspace's threads: each runs a PairScan over the segments handed out one at a time.
template <Criterion C>
struct ScanJob {
    Kernel& kernel;
    std::atomic<std::size_t>& next;
    std::size_t threads;  // the threads that scan (the pool's others return at once)

    static void run(void* context, std::size_t thread) noexcept {
        ScanJob& job = *static_cast<ScanJob*>(context);
        if (thread < job.threads) PairScan<C>{job.kernel, job.kernel.buffers.scratch[thread]}.run(job.next);
    }
};

}  // namespace

void run_pairs(Kernel& kernel) noexcept {
    with_criterion(kernel.params.criterion, [&](auto criterion) {
        constexpr Criterion C = decltype(criterion)::value;
        if constexpr (rule_of(C).pairs == PairRule::ratio) {
            KernelBuffers& buffers = kernel.buffers;
            // Per-point deltas couple the segments (a point's delta so far is its pairs' threshold): one thread. A
            // pruned cloud of fewer than split_min_points points is scanned in tens of microseconds, no more than
            // handing its segments out costs (P: 1.34 x slower on two threads, docs/benchmarks.md).
            const bool worth_splitting = !kernel.pruning() || kernel.input.count >= split_min_points;
            const std::size_t threads = kernel.params.per_point || !worth_splitting
                                            ? 1
                                            : std::clamp<std::size_t>(kernel.segments.count, 1, buffers.scratch.size());
            for (std::size_t t = 0; t < threads; ++t) {
                ScanScratch& s = buffers.scratch[t];
                s.pairs_solved = s.paper_fallbacks = 0;
                s.paper_iterations = 0;
                s.histogram.fill(0);
                s.checks = 0;
            }
            std::atomic<std::size_t> next{0};
            if (threads == 1) {
                PairScan<C>{kernel, buffers.scratch[0]}.run(next);
            } else {
                ScanJob<C> job{kernel, next, threads};
                buffers.pool.run(&ScanJob<C>::run, &job);
            }
            // The counts are sums (and a maximum) over the segments: the same for any split.
            Result& result = kernel.result;
            for (std::size_t t = 0; t < threads; ++t) {
                const ScanScratch& s = buffers.scratch[t];
                result.pairs_solved += s.pairs_solved;
                result.paper_fallbacks += s.paper_fallbacks;
                result.paper_iterations = std::max(result.paper_iterations, s.paper_iterations);
                for (std::size_t i = 0; i < s.histogram.size(); ++i) buffers.histogram[i] += s.histogram[i];
            }
        }
    });
}

void run_pfl(Kernel& kernel) noexcept {
    const HumanView& human = kernel.human;
    SegmentBest* best = kernel.buffers.best.data();
    double* point_delta = kernel.point_delta;
    // Sensorless: the most vulnerable region present (smallest c) and the heaviest human (smallest
    // 1/m_H) bound every contact; docs/design.md §6.
    std::size_t weakest = 0;
    double h_min = infinity;
    for (std::size_t i = 0; i < human.count; ++i) {
        if (human.c[i] < human.c[weakest]) weakest = i;
        h_min = std::min(h_min, kernel.h_of(i));
    }
    const double c_min = human.c[weakest];
    for (std::size_t k = 0; k < kernel.segments.count; ++k) {
        const SegmentPfl unit = pfl_segment(kernel.segments, k, 1.0, h_min);  // delta per unit c
        best[k] = {1.0, -1, 0.0, true};
        if (unit.delta == infinity) continue;  // the segment does not move
        const double value = c_min * unit.delta;
        if (value < 1.0) best[k] = {value, static_cast<int>(weakest), unit.s, true};
        if (kernel.params.per_point)
            for (std::size_t i = 0; i < human.count; ++i)
                point_delta[i] = std::min(point_delta[i], human.c[i] * unit.delta);
    }
}

void finish(Kernel& kernel) noexcept {
    const SegmentsView& segments = kernel.segments;
    const HumanView& input = kernel.input;
    const HumanView& human = kernel.human;
    const SegmentBest* best = kernel.buffers.best.data();
    double* segment_delta = kernel.buffers.segment_delta.data();
    Result& result = kernel.result;
    result.delta = 1.0;
    int winner = -1;
    for (std::size_t k = 0; k < segments.count; ++k) {
        segment_delta[k] = std::min(best[k].delta, 1.0);
        if (best[k].point >= 0 && best[k].delta < result.delta) {
            result.delta = best[k].delta;
            winner = static_cast<int>(k);
        }
    }
    if (kernel.params.per_point) {
        const bool sorted = kernel.sorted;
        // The points left out by the sort (cells that cannot limit) keep 1.
        if (sorted)
            for (std::size_t i = 0; i < input.count; ++i) kernel.point_delta_out[i] = 1.0;
        for (std::size_t i = 0; i < human.count; ++i)
            kernel.point_delta_out[sorted ? static_cast<std::size_t>(kernel.index[i]) : i] =
                std::min(kernel.point_delta[i], 1.0);
    }
    if (winner < 0) return;
    const SegmentSetup& seg = kernel.buffers.setup[winner];
    const SegmentBest& b = best[winner];
    LimitingPair& lp = result.limiting;
    lp.segment = winner;
    lp.point = b.point;
    lp.s = b.s;
    lp.c = kernel.input_c(static_cast<std::size_t>(b.point));
    double rs[3], w[3], vs[3];
    for (int i = 0; i < 3; ++i) {
        rs[i] = seg.a[i] + b.s * seg.rba[i];
        vs[i] = seg.va[i] + b.s * seg.dv[i];
    }
    double p[3];
    kernel.input_point(static_cast<std::size_t>(b.point), p);
    sub3(p, rs, w);
    const double D = norm3(w);
    lp.distance = D - seg.radius;
    // Pure-PFL pairs bound the largest speed of the segment, a per-segment criterion (pfl) the speed at s, the rest
    // the approach.
    if (b.full_speed)
        lp.approach_speed = rule_of(kernel.params.criterion).pairs == PairRule::segment ? norm3(vs) : seg.vmax;
    else
        lp.approach_speed = D > 0.0 ? dot3(vs, w) / D : norm3(vs);
}

}  // namespace cobotsafe::detail
