// Reusable per-caller memory of the kernel: allocated once, never during scale().
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "cobotsafe/detail/setup.hpp"
#include "cobotsafe/types.hpp"

namespace cobotsafe {

class Workspace {
public:
    // Holds up to max_segments segments and max_points human points; this is the only allocation. Throws
    // std::length_error when max_points exceeds max_workspace_points (the spatial sort counts in 32 bits).
    Workspace(std::size_t max_segments, std::size_t max_points);
    static constexpr std::size_t max_workspace_points = 0xFFFFFFFEu;

    std::size_t max_segments() const noexcept { return max_segments_; }
    std::size_t max_points() const noexcept { return max_points_; }

    // After scale(): delta of each segment (count of the last call), capped at 1.
    const double* segment_delta() const noexcept { return segment_delta_.data(); }
    // After scale() with Parameters::per_point: delta of each human point, capped at 1.
    const double* point_delta() const noexcept { return point_delta_.data(); }
    // After scale() with Solver::paper: number of pairs that needed k iterations, k = 1..k_max;
    // entry k_max + 1 counts pairs that hit the cap without converging. Entry 0 is unused.
    const std::array<std::uint64_t, max_paper_iterations + 2>& paper_iteration_histogram() const noexcept {
        return histogram_;
    }

private:
    friend struct KernelAccess;

    std::size_t max_segments_;
    std::size_t max_points_;
    std::vector<detail::SegmentSetup> setup_;
    std::vector<detail::SegmentBest> best_;
    std::vector<double> segment_delta_;
    std::vector<double> point_delta_;
    std::vector<detail::PointBlock> blocks_;
    std::vector<detail::PointBlock> cells_;        // non-empty grid cells of blocks
    detail::SphereArrays block_spheres_;           // the blocks' spheres, in block order
    detail::SphereArrays cell_spheres_;            // the cells' spheres
    std::vector<std::size_t> block_order_;         // blocks sorted by cell
    std::vector<std::uint32_t> block_cell_;        // cell of each block
    std::vector<std::size_t> cell_start_;          // counting-sort offsets, grid_side^3 + 1
    // An incoherent cloud (points in no spatial order) is copied in grid order before blocking:
    std::vector<double> sorted_points_;            // [m] (max_points x 3)
    std::vector<double> sorted_c_;                 // [sqrt(N*m)]
    std::vector<double> sorted_h_;                 // [1/kg]
    std::vector<double> sorted_point_delta_;       // per-point delta in sorted order
    std::vector<double> point_index_;              // original index of each sorted position
    std::vector<std::uint32_t> point_cell_;        // grid cell of each point
    detail::SphereArrays sort_spheres_;            // the occupied sort cells' spheres (at most sort_side^3)
    std::vector<std::uint32_t> sort_cells_;        // grid index of each occupied sort cell
    std::vector<std::uint8_t> sort_keep_;          // per sort cell: whether its points may limit (are copied)
    std::vector<std::uint32_t> sort_counts_;       // the sort's tally, then write positions, sort_side^3
    detail::SphereArrays brick_spheres_;           // the occupied sort bricks' spheres (4 x 4 x 4 cells each)
    std::vector<std::size_t> brick_begin_, brick_end_;  // each brick's occupied cells in sort_spheres_
    std::vector<std::size_t> brick_left_;          // how many of them are not yet kept
    // The impact model's inputs to the kernel (docs/design.md §11):
    std::vector<double> impact_maa_, impact_mab_, impact_mbb_;  // (max_segments x 9) energy or zero blocks
    std::vector<double> impact_c_;                 // (max_points) the model's c of each point
    std::vector<double> impact_zone_;              // (max_segments) SegmentSetup::zone_scale of the model's blocks
    std::vector<detail::PairBatch> pair_batch_;    // one: the batched exact solve's lanes (about 100 kB)
    std::array<std::uint64_t, max_paper_iterations + 2> histogram_{};
};

}  // namespace cobotsafe
