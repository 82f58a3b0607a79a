// One call of the scaling kernel and its steps, one file each:
//   prune.cpp   the pruning's structures: the cloud measured (and validated), copied in a spatial order without the
//               cells that cannot limit, cut into blocks grouped by a grid of cells (docs/design.md §8); the bounds
//               the solve tests them with are inline, prune.hpp;
//   solve.cpp   every segment against the cloud: the pairs, pruned, one by one or batched (batch.cpp), and the
//               sensorless pfl criterion segment by segment (§2, §4); then the result and the limiting pair;
//   kernel.cpp  the entry: scale(), the checks, the impact models' calls (§11).
#pragma once

#include <atomic>
#include <chrono>
#include <cstddef>
#include <cstdint>

#include "buffers.hpp"
#include "cobotsafe/types.hpp"
#include "criterion.hpp"
#include "records.hpp"

namespace cobotsafe::detail {

// [s] The call's clock: Parameters::clock, or the steady clock.
inline double now(const Parameters& params) noexcept {
    if (params.clock != nullptr) return params.clock();
    return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

// The inputs of a call (validated), the workspace's buffers, and what the steps hand on to each other.
struct Kernel {
    const SegmentsView& segments;
    const HumanView& input;
    const Parameters& params;
    KernelBuffers& buffers;
    Result& result;
    double inv_T;  // [1/s]
    // The points the pair loop reads: the input, or its copy in grid order (sort_spatially()), whose position
    // j holds input point index[j]. Indices reported, compared for ties and kept in SegmentBest are the
    // input's; point_delta is by position (scattered back at the end).
    HumanView human = input;
    double* point_delta = buffers.point_delta.data();      // the pair loop's per-point deltas, by position
    double* point_delta_out = buffers.point_delta.data();  // the caller's per-point deltas, by input index
    const double* index = nullptr;  // when sorted: input index of each position
    bool sorted = false;
    // A cloud read in place (scale() on a LabelledCloudView): input then has its count only, and the passes over the
    // cloud read the records; the pair loop always reads a copy (sorted, or in_order: every point in input order).
    const RecordSource* records = nullptr;
    bool in_order = false;
    std::size_t block_count = 0;
    std::size_t cell_count = 0;
    double cloud_lo[3] = {0, 0, 0}, cloud_hi[3] = {0, 0, 0};  // [m] the input cloud's bounding box (measure_cloud)
    double cloud_c_min = 0.0, cloud_c_max = 0.0;              // [sqrt(N*m)] its range of c
    double cloud_h_min = 0.0;                                 // [1/kg] its smallest 1/m_H (0 without)
    // Parameters::time_budget: the clock is read every time_check_period-th check (steady_clock::now() costs
    // tens of nanoseconds; a check comes before every segment, point block or 64 unpruned points).
    bool budgeted = false;
    double deadline = 0.0;  // [s] on the call's clock (Parameters::clock)
    std::atomic<bool> out_of_time{false};  // set by any scan thread, read by all
    static constexpr std::uint32_t time_check_period = 16;

    // checks: the calling thread's count of checks (ScanScratch::checks).
    bool time_is_up(std::uint32_t& checks) noexcept {
        if (!budgeted) return false;
        if (out_of_time.load(std::memory_order_relaxed)) return true;
        if (checks++ % time_check_period != 0) return false;  // the first check reads the clock
        if (now(params) >= deadline) out_of_time.store(true, std::memory_order_relaxed);
        return out_of_time.load(std::memory_order_relaxed);
    }

    double h_of(std::size_t i) const { return human.inv_human_mass ? human.inv_human_mass[i] : 0.0; }

    bool pruning() const {
        // Null arrays are left to check_human(), which reports them.
        return params.prune && params.solver == Solver::exact && rule_of(params.criterion).pairs == PairRule::ratio &&
               human.count > 0 && (records != nullptr || (human.points != nullptr && human.c != nullptr));
    }

    // Input point i's coordinates [m] and c [sqrt(N*m)] (the HumanView's, or the records' and their table's).
    void input_point(std::size_t i, double* xyz) const noexcept {
        if (records != nullptr) return records->passes->point(*records, i, xyz);
        for (int a = 0; a < 3; ++a) xyz[a] = input.points[3 * i + a];
    }
    double input_c(std::size_t i) const noexcept {
        return records != nullptr ? records->c[records->passes->code(*records, i)] : input.c[i];
    }
};

// The pruning (prune.cpp).
// The input cloud's box and its ranges of c and 1/m_H, in one pass that also validates it; false if a point, c or
// 1/m_H is invalid (the caller reports which).
bool measure_cloud(Kernel& kernel) noexcept;
// measure_cloud on the records (Kernel::records), which it validates: the issue of the first bad point, or none.
InputIssue measure_records(Kernel& kernel) noexcept;
// The records copied in input order into the buffers the sort copies to (the cloud the solve reads when it is not
// sorted: no pruning, or a box too wide for doubles).
void copy_in_order(Kernel& kernel) noexcept;
// Whether the box is narrow enough for doubles (no grid otherwise: the cloud is blocked as given).
bool box_is_finite(const Kernel& kernel) noexcept;
// Copies the (validated) cloud in the order of a grid without the cells that cannot limit, and makes the copy the
// cloud the solve reads.
void sort_spatially(Kernel& kernel) noexcept;
// The blocks of the cloud the solve reads, grouped into cells, with their spheres.
void build_blocks(Kernel& kernel) noexcept;

// The solve (solve.cpp): every segment's best pair into KernelBuffers::best (and the per-point deltas) ...
void run_pairs(Kernel& kernel) noexcept;  // the criteria of PairRule::ratio
void run_pfl(Kernel& kernel) noexcept;    // PairRule::segment
// ... and from them the result: delta, the limiting pair, the per-segment and per-point outputs.
void finish(Kernel& kernel) noexcept;

}  // namespace cobotsafe::detail
