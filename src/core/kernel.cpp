// The kernel's entry (docs/design.md §7-§11): scale() checks the input, runs the call's steps (kernel.hpp: the
// pruning, the solve, the result) and, for the energy model and its contact reactions, the kernel on the model's
// blocks and c.
#include <algorithm>
#include <cmath>
#include <cstddef>

#include "cobotsafe/cloud.hpp"
#include "cobotsafe/scale.hpp"
#include "cobotsafe/workspace.hpp"
#include "buffers.hpp"
#include "criterion.hpp"
#include "impact.hpp"
#include "kernel.hpp"
#include "ratio.hpp"
#include "records.hpp"
#include "segment.hpp"

namespace cobotsafe {

using namespace detail;

struct KernelAccess {
    // More segments or points than the workspace holds (a workspace moved from holds none).
    static InputIssue capacity_issue(const SegmentsView& segments, const HumanView& human,
                                     const Workspace& ws) noexcept {
        if (!ws.buffers_)
            return {Status::error_capacity, "segments", -1, static_cast<double>(segments.count), 0.0};
        if (segments.count > ws.max_segments_)
            return {Status::error_capacity, "segments", -1, static_cast<double>(segments.count),
                    static_cast<double>(ws.max_segments_)};
        if (human.count > ws.max_points_)
            return {Status::error_capacity, "points", -1, static_cast<double>(human.count),
                    static_cast<double>(ws.max_points_)};
        return {};
    }

    // The answer to invalid input: the status and its issue, delta 0 (Result's), and 0 for every segment held.
    static Status refuse(const InputIssue& found, const SegmentsView& segments, Workspace& ws,
                         Result& result) noexcept {
        result.status = found.status;
        result.issue = found;
        for (std::size_t k = 0; k < std::min(segments.count, ws.max_segments_); ++k)
            ws.buffers_->segment_delta[k] = 0.0;
        return found.status;
    }

    // zone_scale: nullptr, or per segment the energy model's SegmentSetup::zone_scale (its blocks are rank 1);
    // trusted: segments and parameters were checked by the caller (the model's blocks are built from checked ones).
    // records: the cloud read in place (human then holds its count only; every input checked by the caller but the
    // points, which the pass that measures them checks).
    static Status run(const SegmentsView& segments, const HumanView& human, const Parameters& params, Workspace& ws,
                      Result& result, const double* zone_scale = nullptr, bool trusted = false,
                      const RecordSource* records = nullptr) noexcept {
        const double start = params.time_budget > 0.0 ? now(params) : 0.0;
        result = Result{};
        result.delta = 0.0;
        InputIssue found = capacity_issue(segments, human, ws);
        if (found.status == Status::ok && !trusted) {
            found = check_parameters(params);
            if (found.status == Status::ok) found = check_segments(segments);
        }
        if (found.status != Status::ok) return refuse(found, segments, ws, result);
        KernelBuffers& buf = *ws.buffers_;
        Kernel kernel{segments, human, params, buf, result, 1.0 / params.stop_time};
        kernel.records = records;
        // With pruning, the cloud is validated in the pass that measures its box; check_human() then only names the
        // problem. Without, it is the check. Records are always measured: that pass is their check.
        if (records != nullptr) {
            if (human.count > 0) found = measure_records(kernel);
        } else if (!kernel.pruning() || !measure_cloud(kernel)) {
            found = check_human(human);
            if (found.status == Status::ok && kernel.pruning())  // cannot happen: same conditions
                found = {Status::error_non_finite, "points", -1, 0.0, 0.0};
        }
        if (found.status != Status::ok) return refuse(found, segments, ws, result);
        if (params.time_budget > 0.0) {
            kernel.budgeted = true;
            kernel.deadline = start + std::min(params.time_budget, 1e6);
        }
        buf.histogram.fill(0);
        for (std::size_t k = 0; k < segments.count; ++k) {
            setup_segment(segments, k, buf.setup[k]);
            set_zone_limits(buf.setup[k], params.min_distance);
            if (zone_scale != nullptr) {
                // v_s v_s^T has smallest eigenvalue 0: mu = 0 is its exact bound; the zone's value is c * zone_scale.
                SegmentSetup& seg = buf.setup[k];
                seg.zone_scale = zone_scale[k];
                seg.mu_known = seg.mu_refined = true;
            }
        }
        // With pruning the cloud is re-ordered in space, without the cells that cannot limit, then blocked
        // (docs/design.md §8). A cloud whose box is too wide for doubles (coordinates near +-1e308: its extent
        // overflows) has no grid to sort by, and is blocked as given.
        if (kernel.pruning()) {
            if (box_is_finite(kernel))
                sort_spatially(kernel);
            else if (records != nullptr)
                copy_in_order(kernel);
            build_blocks(kernel);
        } else if (records != nullptr && human.count > 0) {
            copy_in_order(kernel);
        }
        if (params.per_point)
            for (std::size_t i = 0; i < human.count; ++i) kernel.point_delta[i] = 1.0;
        if (human.count == 0) {
            for (std::size_t k = 0; k < segments.count; ++k) buf.best[k] = {1.0, -1, 0.0, false};
        } else if (rule_of(params.criterion).pairs == PairRule::segment) {
            run_pfl(kernel);
        } else {
            run_pairs(kernel);
        }
        // A scan that finished between two of its clock reads after the budget ran out is as late: the same stop
        // (the caller's latency allowance assumed the budget; and a 1 us budget must stop a call of 145 points).
        if (kernel.budgeted && !kernel.out_of_time)
            kernel.out_of_time = now(params) >= kernel.deadline;
        if (kernel.out_of_time) {
            // An unfinished scan proves nothing: the protective stop, as for invalid input.
            result = Result{};
            result.delta = 0.0;
            result.status = Status::stopped_time_budget;
            for (std::size_t k = 0; k < segments.count; ++k) buf.segment_delta[k] = 0.0;
            if (params.per_point)
                for (std::size_t i = 0; i < human.count; ++i) buf.point_delta[i] = 0.0;
            return result.status;
        }
        finish(kernel);
        result.reordered = kernel.sorted && !kernel.in_order;
        result.status = Status::ok;
        return Status::ok;
    }

    // energy_c into buf.impact_c on the workspace's threads, in parts of at least split_min_points points (as the
    // cloud's passes, docs/design.md §9): each point's c' is its own, so the same values whatever the split.
    // Returns whether every c and 1/m_H is finite and >= 0.
    static bool energy_c_parts(const HumanView& human, double kinetic_energy, double fastest_speed,
                               double reaction_time, KernelBuffers& buf) noexcept {
        const std::size_t parts = std::clamp<std::size_t>(human.count / split_min_points, 1, buf.scratch.size());
        bool valid[Workspace::max_threads];
        auto energy_part = [&](std::size_t t) {
            const PartRange r = part_range(human.count, parts, t, split_align);
            HumanView part;   // the part's rows (null arrays stay null)
            part.count = r.end - r.begin;
            part.c = human.c + r.begin;
            part.inv_human_mass = human.inv_human_mass ? human.inv_human_mass + r.begin : nullptr;
            part.stiffness = human.stiffness ? human.stiffness + r.begin : nullptr;
            valid[t] = energy_c(part, kinetic_energy, fastest_speed, reaction_time, buf.impact_c.data() + r.begin);
        };
        run_parts(buf.pool, parts, energy_part);
        for (std::size_t t = 0; t < parts; ++t)
            if (!valid[t]) return false;
        return true;
    }

    // The impact model (docs/design.md §11): checks its inputs, hands the kernel its blocks and c, and reports the
    // limiting point's own c.
    static Status run_impact(const SegmentsView& segments, const HumanView& human, const Parameters& params,
                             Workspace& ws, Result& result) noexcept {
        result = Result{};
        result.delta = 0.0;
        InputIssue found = capacity_issue(segments, human, ws);
        const bool torque_off = params.contact_reaction == ContactReaction::torque_off;
        if (found.status == Status::ok) found = check_parameters(params);
        if (found.status == Status::ok) found = check_segments(segments);
        if (found.status == Status::ok) {
            // The human is checked here although run() checks its own view again: the model's view drops
            // inv_human_mass (energy) or replaces c, so run() would not see a bad 1/m_H or name the input's c.
            // Torque-off: energy_c checks c and 1/m_H in its pass and run() the points in the one that measures the
            // cloud (a pass over the cloud fewer: 15 % of a 651,264-point call); check_human then only names a
            // problem, in the same order (the human before the model's own inputs).
            const bool null_human = human.count > 0 && (human.points == nullptr || human.c == nullptr);
            if (!torque_off || null_human) {
                found = check_human(human);
                if (found.status == Status::ok) found = check_impact(segments, human, params);
            } else {
                found = check_impact(segments, human, params);
                if (found.status != Status::ok) {
                    const InputIssue in_human = check_human(human);
                    if (in_human.status != Status::ok) found = in_human;
                }
            }
        }
        if (found.status != Status::ok) return refuse(found, segments, ws, result);
        KernelBuffers& buf = *ws.buffers_;
        SegmentsView model_segments = segments;
        model_segments.maa = buf.impact_maa.data();
        model_segments.mab = buf.impact_mab.data();
        model_segments.mbb = buf.impact_mbb.data();
        HumanView model_human = human;
        model_human.c = buf.impact_c.data();
        Status status;
        if (params.contact_reaction == ContactReaction::torque_off) {
            energy_blocks(segments, buf.impact_maa.data(), buf.impact_mab.data(), buf.impact_mbb.data(),
                          buf.impact_zone.data());
            if (!energy_c_parts(human, segments.kinetic_energy, push_speed(segments, params.contact_reaction_time),
                                params.contact_reaction_time, buf))
                return refuse(check_human(human), segments, ws, result);
            model_human.inv_human_mass = nullptr;  // the energy bound holds for any human mass
            status = run(model_segments, model_human, params, ws, result, buf.impact_zone.data(), true);
        } else {
            status = run_brake(segments, human, params, ws, result, model_segments, model_human);
        }
        if (status == Status::ok && result.limiting.point >= 0) result.limiting.c = human.c[result.limiting.point];
        return status;
    }

    // The brake reaction: delta v_n <= d/T_s + w(delta) for every pair, with w(x) = c/(sqrt(k)(t_r + x T_b/2)) the
    // contact speed whose travel until rest is the allowed compression. g(x), the kernel's delta with w(x), is
    // non-increasing in x, and any g(x) <= x is safe (it meets every pair with w(x) <= w(g(x))). The fixed point
    // x* = g(x*) is found by regula falsi (Illinois) on g(x) - x in [g(1), 1]; the best safe g(x) is returned,
    // once it is within brake_tolerance (relative) of an x >= x*, or after brake_evaluations kernel calls
    // (docs/design.md §11).
    // regions, records: a cloud read in place, its tables as a HumanView of one entry a region, and the source whose
    // c (KernelBuffers::region_model_c) each evaluation rewrites.
    static Status run_brake(const SegmentsView& segments, const HumanView& human, const Parameters& params,
                            Workspace& ws, Result& result, SegmentsView& model_segments, HumanView& model_human,
                            const HumanView* regions = nullptr, const RecordSource* records = nullptr) {
        model_human.inv_human_mass = nullptr;
        KernelBuffers& buf = *ws.buffers_;
        Parameters inner = params;
        const double start = params.time_budget > 0.0 ? now(params) : 0.0;
        // g(x) into `out`: the kernel at w(x); the call's budget is shared by every evaluation.
        const auto g = [&](double x, Result& out) {
            if (params.time_budget > 0.0) {
                const double left = params.time_budget - (now(params) - start);
                if (!(left > 0.0)) {
                    out = Result{};
                    out.status = Status::stopped_time_budget;
                    for (std::size_t k = 0; k < segments.count; ++k) buf.segment_delta[k] = 0.0;
                    if (params.per_point)
                        for (std::size_t i = 0; i < human.count; ++i) buf.point_delta[i] = 0.0;
                    return out.status;
                }
                inner.time_budget = left;
            }
            // Blocks v_s v_s^T / u^2, u the segment's fastest point speed over the travel: a pair's term is
            // c' v(s)/u, so that at contact delta * u <= c', whichever way the contact turns during the travel.
            const double travel_time = params.contact_reaction_time + 0.5 * x * segments.braking_time;
            brake_blocks(segments, travel_time, buf.impact_maa.data(), buf.impact_mab.data(), buf.impact_mbb.data(),
                         buf.impact_zone.data());
            if (records != nullptr)
                brake_c(*regions, travel_time, buf.region_model_c.data());
            else
                brake_c(human, travel_time, buf.impact_c.data());
            return run(model_segments, model_human, inner, ws, out, buf.impact_zone.data(), true, records);
        };
        Status status = g(1.0, result);
        if (status != Status::ok || result.delta >= 1.0 || result.delta <= 0.0) return status;
        // f(x) = g(x) - x: f(1) < 0 here; f(g(1)) >= 0 since g(1) <= x*. hi is the smallest x seen with f <= 0,
        // so g(hi) is the largest safe delta seen (g is non-increasing).
        double hi = 1.0, f_hi = result.delta - 1.0;
        double lo = result.delta, f_lo = 0.0;
        double last = 1.0;
        Result trial;
        int side = 0;
        for (int evaluation = 1; evaluation < brake_evaluations; ++evaluation) {
            // Done when the safe delta g(hi) is within brake_tolerance of hi >= x*, hence of x*.
            if (-f_hi <= brake_tolerance * hi) break;
            double x = lo;
            if (evaluation > 1) {
                x = (lo * f_hi - hi * f_lo) / (f_hi - f_lo);
                if (!(x > lo && x < hi)) x = 0.5 * (lo + hi);
            }
            status = g(x, trial);
            last = x;
            if (status != Status::ok) {
                result = trial;
                return status;
            }
            const double f = trial.delta - x;
            if (f <= 0.0) {  // x >= x*: g(x) is safe
                hi = x, f_hi = f;
                result = trial;
                if (side == -1) f_lo *= 0.5;
                side = -1;
            } else {
                lo = x, f_lo = f;
                if (side == 1) f_hi *= 0.5;
                side = 1;
            }
        }
        // The workspace's per-segment and per-point deltas are the last call's: they must be the returned one's.
        if (last != hi) status = g(hi, result);
        return status;
    }

    // A LabelledCloudView's tables and field types (before the points, which the kernel checks as it measures them).
    static InputIssue check_tables(const LabelledCloudView& v, const Parameters& params) noexcept {
        const auto value = [](std::size_t n) { return static_cast<double>(n); };
        if (v.regions > max_cloud_regions)
            return {Status::error_capacity, "regions", -1, value(v.regions), value(max_cloud_regions)};
        if (v.count > 0 && v.xyz == nullptr) return {Status::error_null_pointer, "points", -1, value(v.count), 0.0};
        if (v.count > 0 && v.label == nullptr) return {Status::error_null_pointer, "labels", -1, value(v.count), 0.0};
        if (record_passes(v.xyz_type, v.label_type) == nullptr) {
            const bool xyz_read = record_passes(v.xyz_type, FieldType::uint8) != nullptr;  // then the label's is not
            const FieldType bad = xyz_read ? v.label_type : v.xyz_type;
            return {Status::error_field_type, xyz_read ? "label_type" : "xyz_type", -1,
                    static_cast<double>(static_cast<int>(bad)), 0.0};
        }
        if (v.regions > 0 && v.region_c == nullptr)
            return {Status::error_null_pointer, "region_c", -1, value(v.regions), 0.0};
        for (std::size_t r = 0; r < v.regions; ++r) {
            const double c = v.region_c[r];
            if (!std::isfinite(c)) return {Status::error_non_finite, "region_c", static_cast<long>(r), c, 0.0};
            if (c < 0.0) return {Status::error_negative_c, "region_c", static_cast<long>(r), c, 0.0};
        }
        if (v.region_inv_human_mass != nullptr)
            for (std::size_t r = 0; r < v.regions; ++r) {
                const double h = v.region_inv_human_mass[r];
                if (!std::isfinite(h))
                    return {Status::error_non_finite, "region_inv_human_mass", static_cast<long>(r), h, 0.0};
                if (h < 0.0)
                    return {Status::error_negative_inv_human_mass, "region_inv_human_mass", static_cast<long>(r), h,
                            0.0};
            }
        if (params.impact_model == ImpactModel::energy && has_contact_term(params.criterion) &&
            impact_needs_stiffness(params)) {
            if (v.regions > 0 && v.region_stiffness == nullptr)
                return {Status::error_stiffness, "region_stiffness", -1, value(v.regions), 0.0};
            for (std::size_t r = 0; r < v.regions; ++r) {
                const double k = v.region_stiffness[r];
                if (!(k > 0.0) || !std::isfinite(k))
                    return {Status::error_stiffness, "region_stiffness", static_cast<long>(r), k, 0.0};
            }
        }
        return {};
    }

    // scale() on a LabelledCloudView: the checks, then the kernel (run) on the records with the tables' c and 1/m_H,
    // or, for the energy model, with the model's c of each region (energy_c and brake_c on the tables: a point's c is
    // its region's, so the same values as the HumanView's per-point pass).
    static Status run_cloud(const SegmentsView& segments, const LabelledCloudView& cloud, const Parameters& params,
                            Workspace& ws, Result& result) noexcept {
        result = Result{};
        result.delta = 0.0;
        HumanView human;  // the count only: the kernel reads the records
        human.count = cloud.count;
        InputIssue found = capacity_issue(segments, human, ws);
        if (found.status == Status::ok) found = check_parameters(params);
        if (found.status == Status::ok) found = check_segments(segments);
        if (found.status == Status::ok) found = check_tables(cloud, params);
        if (found.status == Status::ok) found = check_impact(segments, HumanView{}, params);
        if (found.status != Status::ok) return refuse(found, segments, ws, result);
        KernelBuffers& buf = *ws.buffers_;
        RecordSource source;
        source.view = &cloud;
        source.passes = record_passes(cloud.xyz_type, cloud.label_type);
        const bool model = params.impact_model == ImpactModel::energy && has_contact_term(params.criterion);
        Status status;
        if (!model) {
            source.c = cloud.region_c;
            source.h = cloud.region_inv_human_mass;
            status = run(segments, human, params, ws, result, nullptr, true, &source);
        } else {
            HumanView regions;  // the tables as one point a region
            regions.count = cloud.regions;
            regions.c = cloud.region_c;
            regions.inv_human_mass = cloud.region_inv_human_mass;
            regions.stiffness = cloud.region_stiffness;
            SegmentsView model_segments = segments;
            model_segments.maa = buf.impact_maa.data();
            model_segments.mab = buf.impact_mab.data();
            model_segments.mbb = buf.impact_mbb.data();
            source.c = buf.region_model_c.data();
            source.h = nullptr;  // the energy bound holds for any human mass
            if (params.contact_reaction == ContactReaction::torque_off) {
                energy_blocks(segments, buf.impact_maa.data(), buf.impact_mab.data(), buf.impact_mbb.data(),
                              buf.impact_zone.data());
                energy_c(regions, segments.kinetic_energy, push_speed(segments, params.contact_reaction_time),
                         params.contact_reaction_time, buf.region_model_c.data());
                status = run(model_segments, human, params, ws, result, buf.impact_zone.data(), true, &source);
            } else {
                HumanView model_human = human;
                status = run_brake(segments, human, params, ws, result, model_segments, model_human, &regions,
                                   &source);
            }
        }
        if (status == Status::ok && result.limiting.point >= 0)
            result.limiting.c =
                cloud.region_c[source.passes->code(source, static_cast<std::size_t>(result.limiting.point))];
        return status;
    }
};

Status scale(const SegmentsView& segments, const LabelledCloudView& cloud, const Parameters& params,
             Workspace& workspace, Result& result) noexcept {
    return KernelAccess::run_cloud(segments, cloud, params, workspace, result);
}

Status scale(const SegmentsView& segments, const HumanView& human, const Parameters& params, Workspace& workspace,
             Result& result) noexcept {
    // Without a contact term the impact model has nothing to shape.
    if (params.impact_model == ImpactModel::two_body || !detail::has_contact_term(params.criterion))
        return KernelAccess::run(segments, human, params, workspace, result);
    return KernelAccess::run_impact(segments, human, params, workspace, result);
}

}  // namespace cobotsafe
