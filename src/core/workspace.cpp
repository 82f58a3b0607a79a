// The Workspace and the kernel buffers it owns: the only allocation of the kernel.
#include "cobotsafe/workspace.hpp"

#include <algorithm>
#include <stdexcept>
#include <string>

#include "buffers.hpp"
#include "cobotsafe/cloud.hpp"

namespace cobotsafe {

namespace detail {

ScanScratch::ScanScratch(std::size_t cells, std::size_t blocks, std::size_t sort_keys)
    : cell_pruned(cells + SphereArrays::lanes),
      cell_distance(cells + SphereArrays::lanes),
      block_pruned(blocks + SphereArrays::lanes),
      block_distance(blocks + SphereArrays::lanes),
      batch(1),
      sort_counts(sort_keys) {}

KernelBuffers::KernelBuffers(std::size_t max_segments, std::size_t max_points, std::size_t threads)
    : setup(max_segments),
      best(max_segments),
      segment_delta(max_segments),
      point_delta(max_points),
      blocks((max_points + block_size - 1) / block_size),
      cells(std::min(blocks.size(), grid_side * grid_side * grid_side)),
      block_spheres(blocks.size()),
      cell_spheres(cells.size()),
      block_order(blocks.size()),
      block_cell(blocks.size()),
      cell_start(grid_side * grid_side * grid_side + 1),
      sorted_points(3 * max_points),
      sorted_c(max_points),
      sorted_h(max_points),
      sorted_point_delta(max_points),
      point_index(max_points),
      point_cell(max_points),
      sort_spheres(std::min(max_points, sort_side * sort_side * sort_side)),
      sort_cells(sort_spheres.x.size()),
      sort_keep(sort_side * sort_side * sort_side),
      sort_counts(sort_side * sort_side * sort_side),
      brick_spheres(std::min(max_points, sort_side * sort_side * sort_side / 64)),
      brick_begin(brick_spheres.x.size()),
      brick_end(brick_spheres.x.size()),
      brick_left(brick_spheres.x.size()),
      impact_maa(9 * max_segments),
      impact_mab(9 * max_segments),
      impact_mbb(9 * max_segments),
      impact_c(max_points),
      impact_zone(max_segments),
      region_model_c(max_cloud_regions),
      pool(threads) {
    scratch.reserve(threads);
    const std::size_t split_keys = threads > 1 ? sort_counts.size() : 0;  // the cloud's passes, split (prune.cpp)
    for (std::size_t t = 0; t < threads; ++t) scratch.emplace_back(cells.size(), blocks.size(), split_keys);
}

}  // namespace detail

namespace {
std::size_t checked_points(std::size_t max_points) {
    if (max_points > Workspace::max_workspace_points)
        throw std::length_error("cobotsafe::Workspace: max_points = " + std::to_string(max_points) +
                                ": expected at most " + std::to_string(Workspace::max_workspace_points));
    return max_points;
}
std::size_t checked_threads(std::size_t threads) {
    if (threads < 1 || threads > Workspace::max_threads)
        throw std::invalid_argument("cobotsafe::Workspace: threads = " + std::to_string(threads) +
                                    ": expected 1 to " + std::to_string(Workspace::max_threads));
    return threads;
}
}  // namespace

Workspace::Workspace(std::size_t max_segments, std::size_t max_points, std::size_t threads)
    : max_segments_(max_segments),
      max_points_(checked_points(max_points)),
      buffers_(std::make_unique<detail::KernelBuffers>(max_segments, max_points, checked_threads(threads))) {}

std::size_t Workspace::threads() const noexcept { return buffers_ ? buffers_->scratch.size() : 0; }

Workspace::~Workspace() = default;

void Workspace::run_parts(std::size_t parts, void (*part)(void*, std::size_t), void* context) noexcept {
    parts = std::clamp<std::size_t>(parts, 1, threads());
    if (parts == 1 || !buffers_) {
        part(context, 0);
        return;
    }
    struct Job {
        void (*part)(void*, std::size_t);
        void* context;
        std::size_t parts;
        static void run(void* job, std::size_t t) noexcept {
            const Job& j = *static_cast<const Job*>(job);
            if (t < j.parts) j.part(j.context, t);
        }
    } job{part, context, parts};
    buffers_->pool.run(&Job::run, &job);
}

Workspace::Workspace(Workspace&& other) noexcept
    : max_segments_(other.max_segments_), max_points_(other.max_points_), buffers_(std::move(other.buffers_)) {
    other.max_segments_ = other.max_points_ = 0;
}

Workspace& Workspace::operator=(Workspace&& other) noexcept {
    if (this == &other) return *this;
    max_segments_ = other.max_segments_;
    max_points_ = other.max_points_;
    buffers_ = std::move(other.buffers_);
    other.max_segments_ = other.max_points_ = 0;
    return *this;
}

// A moved-from workspace holds no buffers: no outputs, and an empty histogram.
const double* Workspace::segment_delta() const noexcept {
    return buffers_ ? buffers_->segment_delta.data() : nullptr;
}

const double* Workspace::point_delta() const noexcept { return buffers_ ? buffers_->point_delta.data() : nullptr; }

const std::array<std::uint64_t, max_paper_iterations + 2>& Workspace::paper_iteration_histogram() const noexcept {
    static const std::array<std::uint64_t, max_paper_iterations + 2> none{};
    return buffers_ ? buffers_->histogram : none;
}

}  // namespace cobotsafe
