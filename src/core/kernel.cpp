// The scaling kernel: validation, per-segment setup, bound-pruned pair loop, limiting pair.
#include <algorithm>
#include <cmath>

#include "cobotsafe/scale.hpp"
#include "linalg.hpp"
#include "paper.hpp"
#include "ratio.hpp"
#include "segment.hpp"

namespace cobotsafe {

Workspace::Workspace(std::size_t max_segments, std::size_t max_points)
    : max_segments_(max_segments),
      max_points_(max_points),
      setup_(max_segments),
      best_(max_segments),
      segment_delta_(max_segments),
      point_delta_(max_points),
      blocks_((max_points + detail::block_size - 1) / detail::block_size),
      block_bound_(blocks_.size()) {}

namespace {

using namespace detail;

struct PairValue {
    double delta;     // [-] uncapped pair delta; +inf when the pair cannot limit (or was pruned)
    double s;         // [-]
    bool full_speed;  // pure-PFL rule
    bool solved;      // went to a per-pair solver
    int iterations;   // Algorithm 1 iterations (paper solver), 0 otherwise
    bool fallback;    // Algorithm 1's delta failed verification
};

double axis_parameter(const SegmentSetup& seg, const double* r) {
    if (seg.rba2 <= 0.0) return 0.0;
    return std::clamp(dot3(r, seg.rba) / seg.rba2, 0.0, 1.0);
}

// Distance from point r (relative to a) to the axis, and the closest axis parameter.
double axis_distance(const SegmentSetup& seg, const double* r, double* t) {
    *t = axis_parameter(seg, r);
    double w[3];
    for (int i = 0; i < 3; ++i) w[i] = r[i] - *t * seg.rba[i];
    return norm3(w);
}

// Lower bound of the mixed/ssm ratio for points at axis distance >= D (docs/design.md §8):
// A >= D((D - rho)/T + c sqrt(mu + h)) - 2 c eps and L <= min(D vmax + slack, l_max).
double ratio_lower_bound(double D, double rho, double inv_T, double cs, double c_eps2, double vmax, double slack,
                         double l_max) {
    const double denom = std::min(D * vmax + slack, l_max);
    if (!(denom > 0.0)) return denom <= 0.0 && l_max <= 0.0 ? infinity : 0.0;
    return std::max(D * ((D - rho) * inv_T + cs) - c_eps2, 0.0) / denom;
}

struct Kernel {
    const SegmentsView& segments;
    const HumanView& human;
    const Parameters& params;
    SegmentSetup* setup;
    SegmentBest* best;
    double* segment_delta;
    double* point_delta;
    PointBlock* blocks;
    double* block_bound;
    std::uint64_t* histogram;
    Result& result;
    double inv_T;
    std::size_t block_count = 0;

    double h_of(std::size_t i) const { return human.inv_human_mass ? human.inv_human_mass[i] : 0.0; }

    PairValue pair(std::size_t k, std::size_t i, double threshold, bool prune) const {
        SegmentSetup& seg = setup[k];
        const bool ssm = params.criterion == Criterion::ssm;
        const double* pt = human.points + 3 * i;
        const double c = ssm ? 0.0 : human.c[i];
        const double h = h_of(i);
        double r[3], t;
        sub3(pt, seg.a, r);
        const double d_axis = axis_distance(seg, r, &t);
        const double d = d_axis - seg.radius;
        if (ssm && d <= 0.0) return {0.0, t, false, false, 0, false};  // on or inside the capsule
        if (!ssm && d < params.min_distance) {
            // Pure PFL (paper eq. 5): n unknown, so the bound holds for every direction and every s.
            const double s = seg.vmax_s;
            if (seg.vmax <= 0.0) return {infinity, s, true, false, 0, false};
            refine_mass_bound(segments, k, seg);
            const double root = (h == 0.0) ? seg.sqrt_mu : std::sqrt(seg.mu + h);
            return {human.c[i] * root / seg.vmax, s, true, false, 0, false};
        }
        const double l0 = dot3(seg.va, r);
        const double l_max = std::max(l0, l0 + dot3(seg.dv, r) + seg.l1_const);
        if (l_max <= 0.0) return {infinity, t, false, false, 0, false};  // moving away along the whole segment
        if (prune) {
            const double root = (h == 0.0) ? seg.sqrt_mu : std::sqrt(seg.mu + h);
            const double bound = ratio_lower_bound(d_axis, seg.radius, inv_T, c * root, 2.0 * c * seg.eps, seg.vmax,
                                                   seg.l_slack, l_max);
            if (bound >= threshold) return {infinity, t, false, false, 0, false};
        }
        const RatioProblem problem = make_problem(seg, pt, c, h, inv_T);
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
        // NaN can only come from overflow of extreme inputs; it must stop the robot, not pass.
        const double value = (v.delta >= 0.0) ? v.delta : 0.0;
        if (v.solved) ++result.pairs_solved;
        if (params.solver == Solver::paper && v.solved) {
            ++histogram[std::min(v.iterations, max_paper_iterations + 1)];
            result.paper_iterations = std::max(result.paper_iterations, v.iterations);
            if (v.fallback) ++result.paper_fallbacks;
        }
        SegmentBest& b = best[k];
        if (value < b.delta) b = {value, static_cast<int>(i), v.s, v.full_speed};
        if (params.per_point && value < point_delta[i]) point_delta[i] = value;
    }

    void scan_points(std::size_t k, std::size_t begin, std::size_t end, bool prune) {
        for (std::size_t i = begin; i < end; ++i) {
            const double threshold = params.per_point ? std::max(best[k].delta, point_delta[i]) : best[k].delta;
            consider(k, i, pair(k, i, threshold, prune));
        }
    }

    void build_blocks() {
        const std::size_t N = human.count;
        block_count = (N + block_size - 1) / block_size;
        for (std::size_t j = 0; j < block_count; ++j) {
            PointBlock& blk = blocks[j];
            blk.begin = j * block_size;
            blk.end = std::min(N, blk.begin + block_size);
            double lo[3] = {infinity, infinity, infinity}, hi[3] = {-infinity, -infinity, -infinity};
            blk.c_min = infinity;
            blk.c_max = 0.0;
            blk.h_min = infinity;
            for (std::size_t i = blk.begin; i < blk.end; ++i) {
                const double* p = human.points + 3 * i;
                for (int a = 0; a < 3; ++a) {
                    lo[a] = std::min(lo[a], p[a]);
                    hi[a] = std::max(hi[a], p[a]);
                }
                blk.c_min = std::min(blk.c_min, human.c[i]);
                blk.c_max = std::max(blk.c_max, human.c[i]);
                blk.h_min = std::min(blk.h_min, h_of(i));
            }
            double half[3];
            for (int a = 0; a < 3; ++a) {
                blk.center[a] = 0.5 * (lo[a] + hi[a]);
                half[a] = 0.5 * (hi[a] - lo[a]);
            }
            // Rounded up so that rounding cannot leave a point outside the sphere.
            blk.radius = norm3(half) * (1.0 + 1e-12) + 1e-12;
        }
    }

    double block_lower_bound(const SegmentSetup& seg, const PointBlock& blk) const {
        const bool ssm = params.criterion == Criterion::ssm;
        double r[3], t;
        sub3(blk.center, seg.a, r);
        const double D = std::max(0.0, axis_distance(seg, r, &t) - blk.radius);
        const double rho = seg.radius;
        if (ssm) {
            if (D - rho <= 0.0) return 0.0;
            return ratio_lower_bound(D, rho, inv_T, 0.0, 0.0, seg.vmax, seg.l_slack, infinity);
        }
        if (seg.vmax <= 0.0) return infinity;
        const double cs = blk.c_min * std::sqrt(seg.mu + blk.h_min);
        const double c_eps2 = 2.0 * blk.c_max * seg.eps;
        if (D - rho < params.min_distance) {
            const double D_mixed = std::max(D, rho + params.min_distance);
            return std::min(cs / seg.vmax,
                            ratio_lower_bound(D_mixed, rho, inv_T, cs, c_eps2, seg.vmax, seg.l_slack, infinity));
        }
        return ratio_lower_bound(D, rho, inv_T, cs, c_eps2, seg.vmax, seg.l_slack, infinity);
    }

    void run_pairs() {
        const bool prune = params.prune && params.solver == Solver::exact;
        if (prune) build_blocks();
        for (std::size_t k = 0; k < segments.count; ++k) {
            best[k] = {1.0, -1, 0.0, false};
            if (!prune || block_count == 0) {
                scan_points(k, 0, human.count, false);
                continue;
            }
            std::size_t first = 0;
            for (std::size_t j = 0; j < block_count; ++j) {
                block_bound[j] = block_lower_bound(setup[k], blocks[j]);
                if (block_bound[j] < block_bound[first]) first = j;
            }
            // The most promising block first, so the segment's running delta prunes the rest early.
            const double skip_above = params.per_point ? 1.0 : 0.0;
            for (std::size_t step = 0; step < block_count; ++step) {
                const std::size_t j = (step == 0) ? first : (step <= first ? step - 1 : step);
                const double threshold = std::max(best[k].delta, skip_above);
                if (block_bound[j] >= threshold) continue;
                scan_points(k, blocks[j].begin, blocks[j].end, true);
            }
        }
    }

    void run_pfl() {
        // Sensorless: the most vulnerable region present (smallest c) and the heaviest human (smallest
        // 1/m_H) bound every contact; docs/design.md §6.
        std::size_t weakest = 0;
        double h_min = infinity;
        for (std::size_t i = 0; i < human.count; ++i) {
            if (human.c[i] < human.c[weakest]) weakest = i;
            h_min = std::min(h_min, h_of(i));
        }
        const double c_min = human.c[weakest];
        for (std::size_t k = 0; k < segments.count; ++k) {
            const SegmentPfl unit = pfl_segment(segments, k, 1.0, h_min);  // delta per unit c
            best[k] = {1.0, -1, 0.0, true};
            if (unit.delta == infinity) continue;  // the segment does not move
            const double value = c_min * unit.delta;
            if (value < 1.0) best[k] = {value, static_cast<int>(weakest), unit.s, true};
            if (params.per_point)
                for (std::size_t i = 0; i < human.count; ++i)
                    point_delta[i] = std::min(point_delta[i], human.c[i] * unit.delta);
        }
    }

    void finish() {
        result.delta = 1.0;
        int winner = -1;
        for (std::size_t k = 0; k < segments.count; ++k) {
            segment_delta[k] = std::min(best[k].delta, 1.0);
            if (best[k].point >= 0 && best[k].delta < result.delta) {
                result.delta = best[k].delta;
                winner = static_cast<int>(k);
            }
        }
        if (params.per_point)
            for (std::size_t i = 0; i < human.count; ++i) point_delta[i] = std::min(point_delta[i], 1.0);
        if (winner < 0) return;
        const SegmentSetup& seg = setup[winner];
        const SegmentBest& b = best[winner];
        LimitingPair& lp = result.limiting;
        lp.segment = winner;
        lp.point = b.point;
        lp.s = b.s;
        lp.c = human.c[b.point];
        double rs[3], w[3], vs[3];
        for (int i = 0; i < 3; ++i) {
            rs[i] = seg.a[i] + b.s * seg.rba[i];
            vs[i] = seg.va[i] + b.s * seg.dv[i];
        }
        sub3(human.points + 3 * b.point, rs, w);
        const double D = norm3(w);
        lp.distance = D - seg.radius;
        lp.approach_speed = (b.full_speed || D == 0.0) ? norm3(vs) : dot3(vs, w) / D;
    }
};

}  // namespace

struct KernelAccess {
    static Status run(const SegmentsView& segments, const HumanView& human, const Parameters& params, Workspace& ws,
                      Result& result) noexcept {
        result = Result{};
        result.delta = 0.0;
        InputIssue found;
        if (segments.count > ws.max_segments_) {
            found = {Status::error_capacity, "segments", -1, static_cast<double>(segments.count),
                     static_cast<double>(ws.max_segments_)};
        } else if (human.count > ws.max_points_) {
            found = {Status::error_capacity, "points", -1, static_cast<double>(human.count),
                     static_cast<double>(ws.max_points_)};
        } else {
            found = check_parameters(params);
            if (found.status == Status::ok) found = check_segments(segments);
            if (found.status == Status::ok) found = check_human(human);
        }
        if (found.status != Status::ok) {
            result.status = found.status;
            for (std::size_t k = 0; k < std::min(segments.count, ws.max_segments_); ++k) ws.segment_delta_[k] = 0.0;
            return found.status;
        }
        ws.histogram_.fill(0);
        Kernel kernel{segments,
                      human,
                      params,
                      ws.setup_.data(),
                      ws.best_.data(),
                      ws.segment_delta_.data(),
                      ws.point_delta_.data(),
                      ws.blocks_.data(),
                      ws.block_bound_.data(),
                      ws.histogram_.data(),
                      result,
                      1.0 / params.stop_time};
        if (params.per_point)
            for (std::size_t i = 0; i < human.count; ++i) ws.point_delta_[i] = 1.0;
        for (std::size_t k = 0; k < segments.count; ++k) setup_segment(segments, k, ws.setup_[k]);
        if (human.count == 0) {
            for (std::size_t k = 0; k < segments.count; ++k) ws.best_[k] = {1.0, -1, 0.0, false};
        } else if (params.criterion == Criterion::pfl) {
            kernel.run_pfl();
        } else {
            kernel.run_pairs();
        }
        kernel.finish();
        result.status = Status::ok;
        return Status::ok;
    }
};

Status scale(const SegmentsView& segments, const HumanView& human, const Parameters& params, Workspace& workspace,
             Result& result) noexcept {
    return KernelAccess::run(segments, human, params, workspace, result);
}

}  // namespace cobotsafe
