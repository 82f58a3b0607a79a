// The spatial sort's grid, key pass and tally (cloud_sort.hpp).
#include "cloud_sort.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>

#include "clones.hpp"

namespace cobotsafe::detail {

SortGrid::SortGrid(const double* box_lo, const double* box_hi, double min_cell, int max_side) {
    for (int a = 0; a < 3; ++a) {
        const double extent = box_hi[a] - box_lo[a];
        const double wanted = std::ceil(extent / min_cell);
        lo[a] = box_lo[a];
        dims[a] = static_cast<int>(std::clamp(wanted, 1.0, static_cast<double>(max_side)));
        inv_cell[a] = extent > 0.0 ? static_cast<double>(dims[a]) / extent : 0.0;
        cell_size[a] = inv_cell[a] > 0.0 ? 1.0 / inv_cell[a] : 0.0;
        bricks[a] = (dims[a] + brick - 1) / brick;
    }
}

namespace {

// The grid's numbers as values (loads through a reference that the stores could alias keep a loop scalar).
struct KeyConstants {
    double lo[3], inv_cell[3];
    int last[3];     // dims - 1
    int bricks[2];   // bricks along x and y
};

COBOTSAFE_HOT_CLONES void keys(const KeyConstants k, const double* __restrict points, std::size_t n,
                               std::uint32_t* __restrict key) {
    constexpr int bits = SortGrid::brick_bits, mask = SortGrid::brick - 1;
    for (std::size_t i = 0; i < n; ++i) {
        const int ix = std::min(k.last[0], static_cast<int>((points[3 * i] - k.lo[0]) * k.inv_cell[0]));
        const int iy = std::min(k.last[1], static_cast<int>((points[3 * i + 1] - k.lo[1]) * k.inv_cell[1]));
        const int iz = std::min(k.last[2], static_cast<int>((points[3 * i + 2] - k.lo[2]) * k.inv_cell[2]));
        const int b = ((iz >> bits) * k.bricks[1] + (iy >> bits)) * k.bricks[0] + (ix >> bits);
        const int local = ((iz & mask) << (2 * bits)) | ((iy & mask) << bits) | (ix & mask);
        key[i] = static_cast<std::uint32_t>((b << (3 * bits)) | local);
    }
}

}  // namespace

void sort_keys(const SortGrid& grid, const double* points, std::size_t n, std::uint32_t* key) noexcept {
    KeyConstants k{};
    for (int a = 0; a < 3; ++a) {
        k.lo[a] = grid.lo[a];
        k.inv_cell[a] = grid.inv_cell[a];
        k.last[a] = grid.dims[a] - 1;
    }
    k.bricks[0] = grid.bricks[0], k.bricks[1] = grid.bricks[1];
    keys(k, points, n, key);
}

void count_keys(const std::uint32_t* key, std::size_t n, std::size_t total, std::uint32_t* counts) noexcept {
    std::memset(counts, 0, sizeof(std::uint32_t) * total * sort_streams);
    static_assert(sort_streams == 4, "the loop below counts four streams");
    std::uint32_t* c0 = counts;
    std::uint32_t* c1 = counts + total;
    std::uint32_t* c2 = counts + 2 * total;
    std::uint32_t* c3 = counts + 3 * total;
    const std::uint32_t* k0 = key;
    const std::uint32_t* k1 = key + stream_begin(n, 1);
    const std::uint32_t* k2 = key + stream_begin(n, 2);
    const std::uint32_t* k3 = key + stream_begin(n, 3);
    const std::size_t q = n / sort_streams;  // the last stream holds the remainder too
    for (std::size_t i = 0; i < q; ++i) {
        ++c0[k0[i]];
        ++c1[k1[i]];
        ++c2[k2[i]];
        ++c3[k3[i]];
    }
    for (std::size_t i = q; i < n - stream_begin(n, 3); ++i) ++c3[k3[i]];
}

}  // namespace cobotsafe::detail
