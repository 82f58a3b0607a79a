// The kernel's memory: everything a call writes, sized once by the Workspace that owns it
// (include/cobotsafe/workspace.hpp) and reused by every call, so that scale() allocates nothing.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "cobotsafe/types.hpp"
#include "extent.hpp"
#include "pool.hpp"
#include "setup.hpp"

namespace cobotsafe::detail {

// What one thread writes: in the pair scan (solve.cpp), the sphere tests' outputs for the cells and blocks (the
// spheres themselves are shared and read-only during the scan), its batch, and its counts, summed after the scan;
// in the cloud's passes (prune.cpp), its part's tally and extent.
struct ScanScratch {
    ScanScratch(std::size_t cells, std::size_t blocks, std::size_t sort_keys);
    std::vector<double> cell_pruned, cell_distance;    // as SphereArrays::pruned and ::distance, for the cells
    std::vector<double> block_pruned, block_distance;  // and for the blocks
    // The batched exact solve's lanes (about 100 kB), value-initialised, so that the lanes past a batch's last pair
    // hold numbers (batch.cpp, whole_vectors).
    std::vector<PairBatch> batch;
    std::size_t pairs_solved = 0, paper_fallbacks = 0;
    int paper_iterations = 0;
    std::array<std::uint64_t, max_paper_iterations + 2> histogram{};
    std::uint32_t checks = 0;  // time-budget checks made (the clock is read at every time_check_period-th)
    // The cloud's passes split over the threads: the tally of this thread's part of the cloud by sort cell, then
    // the first position of each cell that this part writes (sort_side^3; empty with one thread), and the extent of
    // its part (of the points, or of the blocks' centres).
    std::vector<std::uint32_t> sort_counts;
    Extent extent{};
};

struct KernelBuffers {
    // Room for max_segments segments and max_points points (max_points within Workspace::max_workspace_points),
    // and the scratch and worker threads of `threads` threads (>= 1).
    KernelBuffers(std::size_t max_segments, std::size_t max_points, std::size_t threads);

    std::vector<SegmentSetup> setup;
    std::vector<SegmentBest> best;
    // The outputs the Workspace hands out (Workspace::segment_delta, point_delta, paper_iteration_histogram).
    std::vector<double> segment_delta;
    std::vector<double> point_delta;
    std::array<std::uint64_t, max_paper_iterations + 2> histogram{};
    // The pruning (docs/design.md §8): blocks of points, grid cells of blocks, and their spheres.
    std::vector<PointBlock> blocks;
    std::vector<PointBlock> cells;        // non-empty grid cells of blocks
    SphereArrays block_spheres;           // the blocks' spheres, in block order
    SphereArrays cell_spheres;            // the cells' spheres
    std::vector<std::size_t> block_order;   // blocks sorted by cell
    std::vector<std::uint32_t> block_cell;  // cell of each block
    std::vector<std::size_t> cell_start;    // counting-sort offsets, grid_side^3 + 1
    // The spatial sort: the cloud copied in grid order before blocking.
    std::vector<double> sorted_points;       // [m] (max_points x 3)
    std::vector<double> sorted_c;            // [sqrt(N*m)]
    std::vector<double> sorted_h;            // [1/kg]
    std::vector<double> sorted_point_delta;  // per-point delta in sorted order
    std::vector<double> point_index;         // original index of each sorted position
    std::vector<std::uint32_t> point_cell;   // grid cell of each point
    SphereArrays sort_spheres;               // the occupied sort cells' spheres (at most sort_side^3)
    std::vector<std::uint32_t> sort_cells;   // grid index of each occupied sort cell
    std::vector<std::uint8_t> sort_keep;     // per sort cell: whether its points may limit (are copied)
    std::vector<std::uint32_t> sort_counts;  // the sort's tally, then write positions, sort_side^3
    SphereArrays brick_spheres;              // the occupied sort bricks' spheres (4 x 4 x 4 cells each)
    std::vector<std::size_t> brick_begin, brick_end;  // each brick's occupied cells in sort_spheres
    std::vector<std::size_t> brick_left;              // how many of them are not yet kept
    // The impact model's inputs to the kernel (docs/design.md §11):
    std::vector<double> impact_maa, impact_mab, impact_mbb;  // (max_segments x 9) energy or brake blocks
    std::vector<double> impact_c;                            // (max_points) the model's c of each point
    std::vector<double> impact_zone;                         // (max_segments) SegmentSetup::zone_scale
    std::vector<double> region_model_c;  // (max_cloud_regions) the model's c of each region of a LabelledCloudView
    // The pair scan's threads: one scratch each, and the workers (the caller is thread 0).
    std::vector<ScanScratch> scratch;
    ThreadPool pool;
};

}  // namespace cobotsafe::detail
