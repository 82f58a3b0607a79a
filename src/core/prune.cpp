// The pruning's structures (docs/design.md §8): the cloud's box, measured in the pass that validates it; the
// cloud copied in the order of a grid, without the cells that no segment can be limited by; the blocks of 16
// points and the grid of cells that groups them, each with its bounding sphere. The bounds that test them are
// inline, prune.hpp.
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>

#include "buffers.hpp"
#include "cloud_sort.hpp"
#include "extent.hpp"
#include "kernel.hpp"
#include "linalg.hpp"
#include "pool.hpp"
#include "prune.hpp"
#include "ratio.hpp"

namespace cobotsafe::detail {

namespace {

// How many threads the cloud's passes over n items run on: each gets at least split_min_points (docs/design.md §9).
std::size_t cloud_parts(const KernelBuffers& buffers, std::size_t n) noexcept {
    return std::clamp<std::size_t>(n / split_min_points, 1, buffers.scratch.size());
}

// A regular grid over a box, the keys of the counting sort that groups blocks into cells: at most max_side
// cells an axis, none smaller than min_cell, cells numbered x fastest (the cloud's own sort: SortGrid).
struct CellGrid {
    double lo[3], inv_cell[3];  // [m], [1/m]
    std::size_t dims[3];

    CellGrid(const double* box_lo, const double* box_hi, double min_cell, std::size_t max_side) {
        for (int a = 0; a < 3; ++a) {
            const double extent = box_hi[a] - box_lo[a];
            const double wanted = std::ceil(extent / min_cell);
            lo[a] = box_lo[a];
            dims[a] = static_cast<std::size_t>(std::clamp(wanted, 1.0, static_cast<double>(max_side)));
            inv_cell[a] = extent > 0.0 ? static_cast<double>(dims[a]) / extent : 0.0;
        }
    }

    std::size_t size() const { return dims[0] * dims[1] * dims[2]; }

    // In int: (p - lo) * inv_cell lies in [0, dims] (at most 16) for a point of the box, and the conversion of
    // a double to a 32-bit int is one instruction (to an unsigned 64-bit one, several).
    std::uint32_t cell(const double* p) const {
        int idx[3];
        for (int a = 0; a < 3; ++a)
            idx[a] = std::min(static_cast<int>(dims[a]) - 1, static_cast<int>((p[a] - lo[a]) * inv_cell[a]));
        return static_cast<std::uint32_t>((idx[2] * static_cast<int>(dims[1]) + idx[1]) * static_cast<int>(dims[0]) + idx[0]);
    }
};

void finish_sphere(PointBlock& b) {
    double half[3];
    for (int a = 0; a < 3; ++a) {
        b.center[a] = 0.5 * (b.lo[a] + b.hi[a]);
        half[a] = 0.5 * (b.hi[a] - b.lo[a]);
    }
    // Rounded up so that rounding cannot leave a point outside the sphere.
    b.radius = norm3(half) * (1.0 + 1e-12) + 1e-12;
}

void start_box(PointBlock& b, std::size_t begin, std::size_t end) {
    b.begin = begin;
    b.end = end;
    for (int a = 0; a < 3; ++a) {
        b.lo[a] = infinity;
        b.hi[a] = -infinity;
    }
    b.c_min = infinity;
    b.c_max = 0.0;
    b.h_min = infinity;
    b.first = infinity;
}

// its scan (threshold 1, no best point yet): a cell's points lie in its box (widened for the rounding of
// sort_keys), with c and 1/m_H in the cloud's ranges (measure_cloud). A cell ruled out has every pair at 1
// or above, so its points can change no delta below 1 (nor a per-point delta, capped at 1).
// Two levels: a segment tests the bricks of 4 x 4 x 4 cells first (SortGrid), then the cells of the bricks
// it cannot rule out; a brick whose cells are all kept is not tested again. With one level, scene W (5,000
// points hugging the robot, 1,820 cells) spent a quarter of its time in these tests.
// Kept out of sort_spatially: inlined there (both instances), it made the copy loop after it take 2 instructions more
// a point (callgrind, scene P).
template <Criterion C>
__attribute__((noinline)) void mark_cells_that_may_limit(Kernel& kernel, const SortGrid& grid,
                                                         const std::uint32_t* count) {
    KernelBuffers& buffers = kernel.buffers;
    SegmentSetup* setup = buffers.setup.data();
    std::uint32_t* sort_cells = buffers.sort_cells.data();
    std::uint8_t* sort_keep = buffers.sort_keep.data();
    std::size_t* brick_begin = buffers.brick_begin.data();
    std::size_t* brick_end = buffers.brick_end.data();
    std::size_t* brick_left = buffers.brick_left.data();
    const double* cloud_lo = kernel.cloud_lo;
    const double* cloud_hi = kernel.cloud_hi;
    double half[3], brick_half[3], scale = 0.0;
    constexpr int brick = SortGrid::brick;
    for (int a = 0; a < 3; ++a) scale = std::max({scale, std::abs(cloud_lo[a]), std::abs(cloud_hi[a])});
    for (int a = 0; a < 3; ++a) {
        half[a] = 0.5 * grid.cell_size[a] * (1.0 + 1e-9) + 1e-9 * scale;
        brick_half[a] = 0.5 * brick * grid.cell_size[a] * (1.0 + 1e-9) + 1e-9 * scale;
    }
    SphereArrays& cell = buffers.sort_spheres;
    SphereArrays& bk = buffers.brick_spheres;
    // The occupied cells in key order, so brick by brick: brick j holds cells [brick_begin[j], brick_begin[j + 1]).
    std::size_t cells_total = 0, bricks_total = 0;
    std::uint32_t g = 0;
    for (int bz = 0; bz < grid.bricks[2]; ++bz)
        for (int by = 0; by < grid.bricks[1]; ++by)
            for (int bx = 0; bx < grid.bricks[0]; ++bx) {
                const std::size_t first = cells_total;
                for (int lz = 0; lz < brick; ++lz)
                    for (int ly = 0; ly < brick; ++ly)
                        for (int lx = 0; lx < brick; ++lx, ++g) {
                            sort_keep[g] = 0;
                            if (count[g] == 0) continue;
                            const int idx[3] = {bx * brick + lx, by * brick + ly, bz * brick + lz};
                            cell.x[cells_total] = grid.lo[0] + (idx[0] + 0.5) * grid.cell_size[0];
                            cell.y[cells_total] = grid.lo[1] + (idx[1] + 0.5) * grid.cell_size[1];
                            cell.z[cells_total] = grid.lo[2] + (idx[2] + 0.5) * grid.cell_size[2];
                            sort_cells[cells_total++] = g;
                        }
                if (cells_total == first) continue;
                bk.x[bricks_total] = grid.lo[0] + (bx + 0.5) * brick * grid.cell_size[0];
                bk.y[bricks_total] = grid.lo[1] + (by + 0.5) * brick * grid.cell_size[1];
                bk.z[bricks_total] = grid.lo[2] + (bz + 0.5) * brick * grid.cell_size[2];
                brick_begin[bricks_total] = first;
                brick_end[bricks_total] = cells_total;
                brick_left[bricks_total++] = cells_total - first;
            }
    // What all cells, and all bricks, share: their size, and the cloud's ranges of c and 1/m_H.
    const auto fill = [&kernel](SphereArrays& sp, std::size_t n, const double* h) {
        std::fill_n(sp.radius.begin(), n, norm3(h) * (1.0 + 1e-12));
        std::fill_n(sp.hx.begin(), n, h[0]);
        std::fill_n(sp.hy.begin(), n, h[1]);
        std::fill_n(sp.hz.begin(), n, h[2]);
        std::fill_n(sp.c_min.begin(), n, kernel.cloud_c_min);
        std::fill_n(sp.c_max.begin(), n, kernel.cloud_c_max);
        std::fill_n(sp.h_min.begin(), n, kernel.cloud_h_min);
        std::fill_n(sp.first.begin(), n, 0.0);
    };
    fill(cell, cells_total, half);
    fill(bk, bricks_total, brick_half);
    std::size_t left = bricks_total;  // bricks with a cell not yet kept, moved to the front
    // A segment none of whose cells may limit is marked so (SegmentSetup::may_limit), and run_pairs() skips
    // it: the cells' tests are conservative for every point of the cloud. Only while no brick is retired
    // are all cells tested for a segment; after, a segment stays marked as it may, as do those left
    // untested once every cell is kept.
    for (std::size_t k = 0; k < kernel.segments.count && left > 0; ++k) {
        if (!still_segment_may_limit<C>() && setup[k].vmax <= 0.0) continue;  // as in run_pairs()
        setup[k].may_limit = left < bricks_total;
        // mu = 0 is a lower bound: mu's cheap bound is computed only if a cell may limit without it (one is
        // enough to know), and then the bricks are tested again with it.
        filter_spheres<C>(kernel, setup[k], bk, 0, left, 1.0, -1.0);
        if (rule_of(C).contact_term && !setup[k].mu_known) {
            bool any = false;
            for (std::size_t m = 0; m < left && !any; ++m) {
                if (bk.pruned[m] != 0.0) continue;
                filter_spheres<C>(kernel, setup[k], cell, brick_begin[m], brick_end[m], 1.0, -1.0);
                for (std::size_t c = brick_begin[m]; c < brick_end[m] && !any; ++c) any = cell.pruned[c] == 0.0;
            }
            if (!any) continue;  // not even with mu = 0
            ensure_mass_bound(kernel.segments, k, setup[k]);
            filter_spheres<C>(kernel, setup[k], bk, 0, left, 1.0, -1.0);
        }
        for (std::size_t m = 0; m < left; ++m) {
            if (bk.pruned[m] != 0.0) continue;
            filter_spheres<C>(kernel, setup[k], cell, brick_begin[m], brick_end[m], 1.0, -1.0);
            for (std::size_t c = brick_begin[m]; c < brick_end[m]; ++c) {
                if (cell.pruned[c] != 0.0) continue;
                setup[k].may_limit = true;
                if (!sort_keep[sort_cells[c]]) {
                    sort_keep[sort_cells[c]] = 1;
                    --brick_left[m];
                }
            }
        }
        std::size_t still = 0;
        for (std::size_t m = 0; m < left; ++m) {
            if (brick_left[m] == 0) continue;  // every cell kept: no more tests
            bk.x[still] = bk.x[m], bk.y[still] = bk.y[m], bk.z[still] = bk.z[m];
            brick_begin[still] = brick_begin[m], brick_end[still] = brick_end[m], brick_left[still] = brick_left[m];
            ++still;
        }
        left = still;
    }
}

// Blocks [j0, j1) of the cloud the pair loop reads: each block's box, c and 1/m_H ranges, first input index and
// sphere; lo and hi widened to the box of their centres.
void measure_block_range(Kernel& kernel, std::size_t j0, std::size_t j1, double* lo, double* hi) noexcept {
    const HumanView& human = kernel.human;
    const bool sorted = kernel.sorted;
    const double* index = kernel.index;
    PointBlock* blocks = kernel.buffers.blocks.data();
    const std::size_t N = human.count;
    for (std::size_t j = j0; j < j1; ++j) {
        PointBlock& blk = blocks[j];
        blk.begin = j * block_size;
        blk.end = std::min(N, (j + 1) * block_size);
        const Extent e = point_extent(human.points, human.c, human.inv_human_mass, blk.begin, blk.end);
        for (int a = 0; a < 3; ++a) {
            blk.lo[a] = e.lo[a];
            blk.hi[a] = e.hi[a];
        }
        blk.c_min = e.c_min;
        blk.c_max = e.c_max;
        blk.h_min = e.h_min;
        blk.first = sorted ? infinity : static_cast<double>(blk.begin);
        if (sorted)
            for (std::size_t i = blk.begin; i < blk.end; ++i) blk.first = std::min(blk.first, index[i]);
        finish_sphere(blk);
        for (int a = 0; a < 3; ++a) {
            lo[a] = std::min(lo[a], blk.center[a]);
            hi[a] = std::max(hi[a], blk.center[a]);
        }
    }
}

// Where sort_spatially copies the cloud to.
struct SortDestination {
    double* points;  // [m] (x, y, z rows)
    double* c;       // [sqrt(N*m)]
    double* h;       // [1/kg]
    double* index;   // each copied point's index in the input
};

// Copies input points [begin, end) whose cell is kept to position[cell], position[cell] + 1, ... (in order).
inline void copy_kept(const HumanView& input, std::size_t begin, std::size_t end, const std::uint32_t* cell_of,
                      const std::uint8_t* keep, std::uint32_t* position, const SortDestination& to) noexcept {
    const double* in_h = input.inv_human_mass;
    for (std::size_t i = begin; i < end; ++i) {
        const std::uint32_t g = cell_of[i];
        if (!keep[g]) continue;
        const std::uint32_t j = position[g]++;
        for (int a = 0; a < 3; ++a) to.points[3 * j + a] = input.points[3 * i + a];
        to.c[j] = input.c[i];
        if (in_h) to.h[j] = in_h[i];
        to.index[j] = static_cast<double>(i);
    }
}

// copy_kept from a cloud read in place: the kept points converted, c and 1/m_H from the source's tables.
inline void copy_kept(const RecordSource& records, std::size_t begin, std::size_t end, const std::uint32_t* cell_of,
                      const std::uint8_t* keep, std::uint32_t* position, const SortDestination& to) noexcept {
    const RecordPasses& passes = *records.passes;
    for (std::size_t i = begin; i < end; ++i) {
        const std::uint32_t g = cell_of[i];
        if (!keep[g]) continue;
        const std::uint32_t j = position[g]++;
        passes.point(records, i, to.points + 3 * j);
        const std::size_t code = passes.code(records, i);
        to.c[j] = records.c[code];
        if (records.h) to.h[j] = records.h[code];
        to.index[j] = static_cast<double>(i);
    }
}

// The sort keys of input points [begin, end) into key + begin.
void input_keys(const Kernel& kernel, const SortGrid& grid, std::size_t begin, std::size_t end,
                std::uint32_t* key) noexcept {
    if (kernel.records != nullptr)
        return kernel.records->passes->keys(*kernel.records, grid, begin, end, key + begin);
    sort_keys(grid, kernel.input.points + 3 * begin, end - begin, key + begin);
}

// Makes the copy at `to` of `count` points the cloud the solve reads.
void read_copy(Kernel& kernel, const SortDestination& to, std::size_t count, bool with_h) noexcept {
    HumanView& human = kernel.human;
    human.count = count;
    human.points = to.points;
    human.c = to.c;
    human.inv_human_mass = with_h ? to.h : nullptr;
    kernel.index = to.index;
    kernel.sorted = true;
    kernel.point_delta = kernel.buffers.sorted_point_delta.data();
}

SortDestination sort_destination(KernelBuffers& buffers) noexcept {
    return {buffers.sorted_points.data(), buffers.sorted_c.data(), buffers.sorted_h.data(), buffers.point_index.data()};
}

}  // namespace

// Blocks of block_size (16) consecutive points, each with a bounding sphere, grouped by a coarse grid of their
// centres (counting sort, so the order of the input does not matter) into cells with spheres too. The cloud
// is valid (measure_cloud).
void build_blocks(Kernel& kernel) noexcept {
    KernelBuffers& buffers = kernel.buffers;
    const HumanView& human = kernel.human;
    PointBlock* blocks = buffers.blocks.data();
    PointBlock* cells = buffers.cells.data();
    std::size_t* block_order = buffers.block_order.data();
    std::uint32_t* block_cell = buffers.block_cell.data();
    std::size_t* cell_start = buffers.cell_start.data();
    std::size_t& block_count = kernel.block_count;
    std::size_t& cell_count = kernel.cell_count;
    const std::size_t N = human.count;
    block_count = (N + block_size - 1) / block_size;
    // Each block's box and sphere, and the box of the blocks' centres (in parts on the threads: each block is its
    // own, and the centres' box is exact in any order).
    const std::size_t parts = cloud_parts(buffers, N);
    auto measure_blocks = [&](std::size_t t) {
        const PartRange r = part_range(block_count, parts, t, 1);
        Extent& centres = buffers.scratch[t].extent;
        centres = {{infinity, infinity, infinity}, {-infinity, -infinity, -infinity}, 0.0, 0.0, 0.0, true};
        measure_block_range(kernel, r.begin, r.end, centres.lo, centres.hi);
    };
    run_parts(buffers.pool, parts, measure_blocks);
    Extent centres = buffers.scratch[0].extent;
    for (std::size_t t = 1; t < parts; ++t) merge_extent(centres, buffers.scratch[t].extent);
    const double* lo = centres.lo;
    const double* hi = centres.hi;
    const CellGrid grid(lo, hi, grid_min_cell, grid_side);
    const std::size_t total = grid.size();
    for (std::size_t c = 0; c <= total; ++c) cell_start[c] = 0;
    for (std::size_t j = 0; j < block_count; ++j) {
        block_cell[j] = grid.cell(blocks[j].center);
        ++cell_start[block_cell[j] + 1];
    }
    for (std::size_t c = 0; c < total; ++c) cell_start[c + 1] += cell_start[c];
    cell_count = 0;
    for (std::size_t c = 0; c < total; ++c)
        if (cell_start[c + 1] > cell_start[c]) {
            start_box(cells[cell_count], cell_start[c], cell_start[c + 1]);
            ++cell_count;
        }
    // Place blocks (cell_start[c] becomes the write position of cell c).
    for (std::size_t j = 0; j < block_count; ++j) block_order[cell_start[block_cell[j]]++] = j;
    for (std::size_t g = 0; g < cell_count; ++g) {
        PointBlock& cell = cells[g];
        for (std::size_t m = cell.begin; m < cell.end; ++m) {
            const PointBlock& blk = blocks[block_order[m]];
            for (int a = 0; a < 3; ++a) {
                cell.lo[a] = std::min(cell.lo[a], blk.lo[a]);
                cell.hi[a] = std::max(cell.hi[a], blk.hi[a]);
            }
            cell.c_min = std::min(cell.c_min, blk.c_min);
            cell.c_max = std::max(cell.c_max, blk.c_max);
            cell.h_min = std::min(cell.h_min, blk.h_min);
            cell.first = std::min(cell.first, blk.first);
        }
        finish_sphere(cell);
        buffers.cell_spheres.set(g, cell);
    }
    for (std::size_t m = 0; m < block_count; ++m) buffers.block_spheres.set(m, blocks[block_order[m]]);
}

bool box_is_finite(const Kernel& kernel) noexcept {
    for (int a = 0; a < 3; ++a)
        if (!std::isfinite(kernel.cloud_hi[a] - kernel.cloud_lo[a])) return false;
    return true;
}

bool measure_cloud(Kernel& kernel) noexcept {
    const HumanView& input = kernel.input;
    KernelBuffers& buffers = kernel.buffers;
    const std::size_t parts = cloud_parts(buffers, input.count);
    auto measure_part = [&](std::size_t t) {
        const PartRange r = part_range(input.count, parts, t, split_align);
        const double* h = input.inv_human_mass;
        buffers.scratch[t].extent =
            cloud_extent(input.points + 3 * r.begin, input.c + r.begin, h ? h + r.begin : nullptr, r.end - r.begin);
    };
    run_parts(buffers.pool, parts, measure_part);
    Extent e = buffers.scratch[0].extent;
    for (std::size_t t = 1; t < parts; ++t) merge_extent(e, buffers.scratch[t].extent);
    for (int a = 0; a < 3; ++a) kernel.cloud_lo[a] = e.lo[a], kernel.cloud_hi[a] = e.hi[a];
    kernel.cloud_c_min = e.c_min, kernel.cloud_c_max = e.c_max, kernel.cloud_h_min = e.h_min;
    return e.valid;
}

InputIssue measure_records(Kernel& kernel) noexcept {
    const RecordSource& records = *kernel.records;
    KernelBuffers& buffers = kernel.buffers;
    const std::size_t count = kernel.input.count;
    const std::size_t parts = cloud_parts(buffers, count);
    CloudCheck checks[Workspace::max_threads];
    auto measure_part = [&](std::size_t t) {
        const PartRange r = part_range(count, parts, t, split_align);
        buffers.scratch[t].extent = records.passes->measure(records, r.begin, r.end, checks[t]);
    };
    run_parts(buffers.pool, parts, measure_part);
    for (std::size_t t = 0; t < parts; ++t) {  // the earliest part with a bad point holds the cloud's first
        const CloudCheck& check = checks[t];
        if (check.issue == CloudIssue::none) continue;
        const long index = static_cast<long>(check.index);
        if (check.issue == CloudIssue::non_finite) {
            double xyz[3];
            records.passes->point(records, check.index, xyz);
            const double bad = std::isfinite(xyz[0]) ? (std::isfinite(xyz[1]) ? xyz[2] : xyz[1]) : xyz[0];
            return {Status::error_non_finite, "points", index, bad, 0.0};
        }
        return {Status::error_label, "labels", index, records.passes->label(records, check.index),
                static_cast<double>(records.view->regions)};
    }
    Extent e = buffers.scratch[0].extent;
    for (std::size_t t = 1; t < parts; ++t) merge_extent(e, buffers.scratch[t].extent);
    for (int a = 0; a < 3; ++a) kernel.cloud_lo[a] = e.lo[a], kernel.cloud_hi[a] = e.hi[a];
    kernel.cloud_c_min = e.c_min, kernel.cloud_c_max = e.c_max, kernel.cloud_h_min = e.h_min;
    return {};
}

void copy_in_order(Kernel& kernel) noexcept {
    const RecordSource& records = *kernel.records;
    KernelBuffers& buffers = kernel.buffers;
    const SortDestination to = sort_destination(buffers);
    const std::size_t count = kernel.input.count;
    const std::size_t parts = cloud_parts(buffers, count);
    auto copy_part = [&](std::size_t t) {
        const PartRange r = part_range(count, parts, t, split_align);
        records.passes->convert(records, r.begin, r.end, to.points + 3 * r.begin, to.c + r.begin, to.h + r.begin);
        for (std::size_t i = r.begin; i < r.end; ++i) to.index[i] = static_cast<double>(i);
    };
    run_parts(buffers.pool, parts, copy_part);
    read_copy(kernel, to, count, records.h != nullptr);
    kernel.in_order = true;
}

// Copies the (validated) cloud in the order of a grid of cells of at least sort_min_cell (SortGrid; counting
// sort: stable, O(N), no allocation), leaving out the cells that cannot limit (mark_cells_that_may_limit),
// and makes the copy the cloud the pair loop reads. A cell's points keep their input order.
// On several threads (a large cloud, docs/design.md §9) each takes a contiguous part of the cloud: its keys and its
// tally, then, once the tallies are summed, the copy of its points, whose positions in a cell follow those of the
// parts before it: the order, hence the copy, of one thread.
void sort_spatially(Kernel& kernel) noexcept {
    KernelBuffers& buffers = kernel.buffers;
    const HumanView& input = kernel.input;
    const SortDestination to = sort_destination(buffers);
    std::uint32_t* cell_of = buffers.point_cell.data();
    std::uint32_t* counts = buffers.sort_counts.data();
    const std::uint8_t* sort_keep = buffers.sort_keep.data();
    const std::size_t N = input.count;
    const SortGrid grid(kernel.cloud_lo, kernel.cloud_hi, sort_min_cell, static_cast<int>(sort_side));
    const std::size_t total = grid.size();
    const std::size_t parts = cloud_parts(buffers, N);
    if (parts == 1) {
        input_keys(kernel, grid, 0, N, cell_of);
        count_keys(cell_of, N, total, counts);
    } else {
        auto tally_part = [&](std::size_t t) {
            const PartRange r = part_range(N, parts, t, split_align);
            input_keys(kernel, grid, r.begin, r.end, cell_of);
            count_keys(cell_of + r.begin, r.end - r.begin, total, buffers.scratch[t].sort_counts.data());
        };
        run_parts(buffers.pool, parts, tally_part);
        // counts[g]: cell g's points in all parts; each part's tally becomes its offset in the cell (the points of
        // the parts before it).
        for (std::size_t g = 0; g < total; ++g) {
            std::uint32_t before = 0;
            for (std::size_t t = 0; t < parts; ++t) {
                std::uint32_t& part_count = buffers.scratch[t].sort_counts[g];
                const std::uint32_t n = part_count;
                part_count = before;
                before += n;
            }
            counts[g] = before;
        }
    }
    with_criterion(kernel.params.criterion, [&](auto criterion) {
        constexpr Criterion C = decltype(criterion)::value;
        if constexpr (rule_of(C).pairs == PairRule::ratio) mark_cells_that_may_limit<C>(kernel, grid, counts);
    });
    // counts[g] becomes the write position of cell g, with the cells left out counted as empty.
    std::uint32_t kept = 0;
    for (std::size_t g = 0; g < total; ++g) {
        const std::uint32_t n = sort_keep[g] ? counts[g] : 0;
        counts[g] = kept;
        kept += n;
    }
    const auto copy = [&](std::size_t begin, std::size_t end, std::uint32_t* position) {
        if (kernel.records != nullptr)
            copy_kept(*kernel.records, begin, end, cell_of, sort_keep, position, to);
        else
            copy_kept(input, begin, end, cell_of, sort_keep, position, to);
    };
    if (parts == 1) {
        copy(0, N, counts);
    } else {
        auto copy_part = [&](std::size_t t) {
            const PartRange r = part_range(N, parts, t, split_align);
            std::uint32_t* position = buffers.scratch[t].sort_counts.data();
            for (std::size_t g = 0; g < total; ++g) position[g] += counts[g];
            copy(r.begin, r.end, position);
        };
        run_parts(buffers.pool, parts, copy_part);
    }
    read_copy(kernel, to, kept, kernel.records != nullptr ? kernel.records->h != nullptr : input.inv_human_mass != nullptr);
}

}  // namespace cobotsafe::detail
