// The spatial sort's key pass (src/core/cloud_sort.cpp: the AVX-512F loop where the CPU has it, the portable one
// for the last points and elsewhere) against the grid's own key of each point's cell, SortGrid::key, with the cell
// taken from its definition: floor((p - lo) / cell), the last cell for a point on the box's upper face.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

#include "cloud_sort.hpp"
#include "support.hpp"

namespace {

using cobotsafe::detail::SortGrid;

// The cell of coordinate p on axis a: (p - lo) * inv_cell is the grid's scaling (SortGrid), in [0, dims].
int cell_of(const SortGrid& grid, int a, double p) {
    const double t = (p - grid.lo[a]) * grid.inv_cell[a];
    return std::min(static_cast<int>(std::floor(t)), grid.dims[a] - 1);
}

TEST(SortKeys, MatchTheGridsKeyOfEveryPoint) {
    std::uniform_real_distribution<double> u(0.0, 1.0);
    std::size_t compared = 0, on_faces = 0;
    for (std::size_t n = 0; n < support::case_count(3000) / 3 + 1; ++n) {
        const std::uint64_t seed = support::case_seed(913, n);
        std::mt19937_64 rng(seed);
        SCOPED_TRACE(testing::Message() << "case " << n << " seed 0x" << std::hex << seed);
        double lo[3], hi[3];
        for (int a = 0; a < 3; ++a) {
            lo[a] = -2.0 + 4.0 * u(rng);
            hi[a] = u(rng) < 0.1 ? lo[a] : lo[a] + 4.0 * u(rng);  // sometimes flat on an axis
        }
        const SortGrid grid(lo, hi, 0.01 + 0.5 * u(rng), 32);
        const std::size_t N = static_cast<std::size_t>(u(rng) * 200);  // every length mod 8
        std::vector<double> points(3 * N);
        for (std::size_t i = 0; i < N; ++i)
            for (int a = 0; a < 3; ++a) {
                const double pick = u(rng);
                double& p = points[3 * i + a];
                if (pick < 0.1)
                    p = lo[a], ++on_faces;
                else if (pick < 0.2)
                    p = hi[a], ++on_faces;
                else if (pick < 0.3)  // on a cell boundary inside the box
                    p = std::min(hi[a], lo[a] + grid.cell_size[a] * static_cast<int>(u(rng) * grid.dims[a]));
                else
                    p = lo[a] + (hi[a] - lo[a]) * u(rng);
            }
        std::vector<std::uint32_t> key(N + 1, 0xDEADBEEFu);  // one past the end: must stay untouched
        cobotsafe::detail::sort_keys(grid, points.data(), N, key.data());
        for (std::size_t i = 0; i < N; ++i) {
            const double* p = points.data() + 3 * i;
            const std::uint32_t want = grid.key(cell_of(grid, 0, p[0]), cell_of(grid, 1, p[1]), cell_of(grid, 2, p[2]));
            ASSERT_EQ(key[i], want) << "point " << i << " of " << N << " at " << p[0] << ", " << p[1] << ", " << p[2];
            ASSERT_LT(key[i], grid.size()) << "point " << i;
            ++compared;
        }
        ASSERT_EQ(key[N], 0xDEADBEEFu) << "the key pass wrote past its last point";
    }
    EXPECT_GT(compared, 50000u);
    EXPECT_GT(on_faces, 10000u);
}

}  // namespace
