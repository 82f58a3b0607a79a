// Reusable per-caller memory of the kernel: allocated once, never during scale().
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>

#include "cobotsafe/types.hpp"

namespace cobotsafe {

namespace detail {
struct KernelBuffers;  // the kernel's own layout (src/core/buffers.hpp)
}  // namespace detail

class Workspace {
public:
    // Holds up to max_segments segments and max_points human points; this is the only allocation. Throws
    // std::length_error when max_points exceeds max_workspace_points (the spatial sort counts in 32 bits).
    // threads (1 to max_threads): the calls' pair scan is split by segments over this many threads, the caller and
    // threads - 1 workers started here (and joined by the destructor); the result, the limiting pair and every count
    // are bit for bit the same for any count (docs/design.md §9). Throws std::invalid_argument outside that range.
    Workspace(std::size_t max_segments, std::size_t max_points, std::size_t threads = 1);
    static constexpr std::size_t max_workspace_points = 0xFFFFFFFEu;
    static constexpr std::size_t max_threads = 64;
    ~Workspace();
    // Moves the buffers; the workspace moved from holds none (capacity 0: scale() with it returns
    // Status::error_capacity, and its outputs are null).
    Workspace(Workspace&& other) noexcept;
    Workspace& operator=(Workspace&& other) noexcept;

    std::size_t max_segments() const noexcept { return max_segments_; }
    std::size_t max_points() const noexcept { return max_points_; }
    std::size_t threads() const noexcept;

    // After scale(): delta of each segment (count of the last call), capped at 1.
    const double* segment_delta() const noexcept;
    // After scale() with Parameters::per_point: delta of each human point, capped at 1.
    const double* point_delta() const noexcept;
    // After scale() with Solver::paper: number of pairs that needed k iterations, k = 1..k_max;
    // entry k_max + 1 counts pairs that hit the cap without converging. Entry 0 is unused.
    const std::array<std::uint64_t, max_paper_iterations + 2>& paper_iteration_histogram() const noexcept;

    // Runs part(context, t) for t = 0 .. parts - 1 on the workspace's threads (t = 0 on the caller; parts clamped to
    // 1 .. threads()) and returns once all have returned: the caller's own passes over a cloud between calls (the
    // workspace overload of load_labelled_cloud, cobotsafe/cloud.hpp) on the threads that the calls use. part must
    // not throw; not to be called from inside a part, nor while a scale() call runs on this workspace.
    void run_parts(std::size_t parts, void (*part)(void* context, std::size_t t), void* context) noexcept;

private:
    friend struct KernelAccess;

    std::size_t max_segments_;
    std::size_t max_points_;
    std::unique_ptr<detail::KernelBuffers> buffers_;
};

}  // namespace cobotsafe
