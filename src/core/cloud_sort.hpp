// The spatial sort of the human cloud before blocking (docs/design.md §8): the grid it sorts by, the cell of
// every point in one vectorised pass, the tally in interleaved runs, and the cloud's extent.
#pragma once

#include <cstddef>
#include <cstdint>

#include "extent.hpp"

namespace cobotsafe::detail {

// point_extent (extent.hpp) of points [0, n), the same values (min and max are exact in any order) in a pass
// the compiler vectorises: the sort's box and the validation of a pruned call's cloud.
Extent cloud_extent(const double* points, const double* c, const double* h, std::size_t n) noexcept;

// A regular grid over the cloud's box, at most sort_side cells an axis and none smaller than min_cell, whose
// cells are numbered brick by brick: bricks of 4 x 4 x 4 cells, x fastest, and the cells inside a brick x
// fastest. Consecutive cells then stay close in space, and so do the 16 consecutive points of a block of the
// sorted cloud wherever the cloud is sparse: numbered x fastest over the whole grid, a block of scene W's
// 5,000 points hugging the robot ran along a row of cells (W 154 vs 179 us sorted outside the kernel, F 814 vs
// 941 us; a Morton order gave 143 and 792, with a decoding that costs more).
struct SortGrid {
    static constexpr int brick_bits = 2;  // 4 cells a brick side
    static constexpr int brick = 1 << brick_bits;
    double lo[3], inv_cell[3];  // [m], [1/m]
    double cell_size[3];        // [m] (0 on an axis where the box is flat)
    int dims[3];                // cells an axis
    int bricks[3];              // bricks an axis

    SortGrid(const double* box_lo, const double* box_hi, double min_cell, int max_side);

    // Number of keys: every cell of every brick (cells past dims, in the last bricks, hold no point).
    std::size_t size() const {
        return static_cast<std::size_t>(bricks[0]) * bricks[1] * bricks[2] << (3 * brick_bits);
    }

    // The key of cell (ix, iy, iz).
    std::uint32_t key(int ix, int iy, int iz) const {
        const int b = ((iz >> brick_bits) * bricks[1] + (iy >> brick_bits)) * bricks[0] + (ix >> brick_bits);
        const int local = ((iz & (brick - 1)) << (2 * brick_bits)) | ((iy & (brick - 1)) << brick_bits) |
                          (ix & (brick - 1));
        return static_cast<std::uint32_t>((b << (3 * brick_bits)) | local);
    }
};

// key[i] = the key of the cell of point i < n (x, y, z rows). In int: (p - lo) * inv_cell lies in [0, dims]
// (at most sort_side) for a point of the box, and the conversion of a double to a 32-bit int is one
// instruction (to an unsigned 64-bit one, several: this pass took 0.75 ms on 217,088 points).
void sort_keys(const SortGrid& grid, const double* points, std::size_t n, std::uint32_t* key) noexcept;

// sort_keys on float32 points whose x, y, z lie side by side, `stride` > 0 bytes apart from x (a PointCloud2's
// records): the keys of their float64 values, bit for bit, on the AVX2 (and AVX-512) path; the 16 bytes from each
// point's x must lie in the buffer. false (nothing written) on the portable path: the caller converts the points.
bool packed_float_keys(const SortGrid& grid, const unsigned char* x, std::ptrdiff_t stride, std::size_t n,
                       std::uint32_t* key) noexcept;

// counts[g] = the number of points whose key is g < total (counts is zeroed first).
void count_keys(const std::uint32_t* key, std::size_t n, std::size_t total, std::uint32_t* counts) noexcept;

}  // namespace cobotsafe::detail
