// The spatial sort's key pass (src/core/cloud_sort.cpp: the AVX-512F or AVX2 loop on those paths, the portable one
// for the last points and elsewhere) against the grid's own key of each point's cell, SortGrid::key, with the cell
// taken from its definition: floor((p - lo) / cell), the last cell for a point on the box's upper face.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <limits>
#include <random>
#include <vector>

#include "cloud_sort.hpp"
#include "cobotsafe/simd.hpp"
#include "extent.hpp"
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

// packed_float_keys (a PointCloud2's float32 records, read in place): the keys sort_keys gives the points' float64
// values, bit for bit, for strides of 12, 16 and 28 bytes and every length mod 4; false, writing nothing, on the
// portable path.
TEST(SortKeys, PackedFloatRecordsGiveTheirDoublesKeys) {
    std::uniform_real_distribution<double> u(0.0, 1.0);
    std::size_t compared = 0;
    bool ran = false;
    for (std::size_t n = 0; n < support::case_count(600) / 3 + 1; ++n) {
        std::mt19937_64 rng(support::case_seed(914, n));
        double lo[3], hi[3];
        for (int a = 0; a < 3; ++a) lo[a] = -2.0 + 4.0 * u(rng), hi[a] = lo[a] + 4.0 * u(rng);
        const SortGrid grid(lo, hi, 0.01 + 0.5 * u(rng), 32);
        const std::size_t N = static_cast<std::size_t>(u(rng) * 200);
        const std::size_t stride = std::size_t{12} + 4 * (n % 3) * (n % 3);  // 12, 16, 28
        std::vector<unsigned char> records(stride * N + 16);   // the 16 bytes from the last x: inside
        std::vector<double> points(3 * N);
        for (std::size_t i = 0; i < N; ++i)
            for (int a = 0; a < 3; ++a) {
                const double pick = u(rng);
                const float x = static_cast<float>(pick < 0.1 ? lo[a] : pick < 0.2 ? hi[a] : lo[a] + (hi[a] - lo[a]) * u(rng));
                std::memcpy(records.data() + stride * i + 4 * a, &x, 4);
                points[3 * i + a] = x;
            }
        std::vector<std::uint32_t> want(N + 1, 0xDEADBEEFu), got(N + 1, 0xDEADBEEFu);
        cobotsafe::detail::sort_keys(grid, points.data(), N, want.data());
        ran = cobotsafe::detail::packed_float_keys(grid, records.data(), static_cast<std::ptrdiff_t>(stride), N,
                                                   got.data());
        if (!ran) {
            EXPECT_EQ(got, std::vector<std::uint32_t>(N + 1, 0xDEADBEEFu));
            continue;
        }
        ASSERT_EQ(got, want) << "case " << n << " stride " << stride << " points " << N;
        compared += N;
    }
    if (ran) {
        EXPECT_GT(compared, 10000u);
    }
    std::printf("[          ] %zu packed float keys compared on %s\n", compared,
                cobotsafe::simd_path_name(cobotsafe::simd_path()));
}

}  // namespace

namespace {

// The cloud's box, c range, smallest 1/m_H and validity from their definitions, one value at a time.
cobotsafe::detail::Extent extent_by_definition(const std::vector<double>& p, const std::vector<double>& c,
                                               const std::vector<double>* h) {
    cobotsafe::detail::Extent e;
    const double inf = std::numeric_limits<double>::infinity();
    for (int a = 0; a < 3; ++a) e.lo[a] = inf, e.hi[a] = -inf;
    e.c_min = inf, e.c_max = -inf, e.h_min = h ? inf : 0.0;
    bool finite = true;
    for (std::size_t i = 0; i < c.size(); ++i) {
        for (int a = 0; a < 3; ++a) {
            e.lo[a] = std::min(e.lo[a], p[3 * i + a]);
            e.hi[a] = std::max(e.hi[a], p[3 * i + a]);
            finite = finite && std::isfinite(p[3 * i + a]);
        }
        e.c_min = std::min(e.c_min, c[i]);
        e.c_max = std::max(e.c_max, c[i]);
        finite = finite && std::isfinite(c[i]);
        if (h) {
            e.h_min = std::min(e.h_min, (*h)[i]);
            finite = finite && std::isfinite((*h)[i]);
        }
    }
    e.valid = finite && e.c_min >= 0.0 && e.h_min >= 0.0;
    return e;
}

}  // namespace

// cloud_extent, the pass that measures and validates the whole cloud (one width of vectors per SIMD path, each with
// its own tail), against the definition: every length up to a few steps of every width, with and without 1/m_H, and a
// NaN, an inf or a negative c or 1/m_H at each position of the shorter clouds.
TEST(CloudExtent, MatchesItsDefinitionOnEveryPath) {
    std::uniform_real_distribution<double> u(-3.0, 3.0);
    std::size_t compared = 0, invalid = 0;
    for (std::size_t n = 0; n <= 70; ++n)
        for (const bool with_h : {false, true}) {
            std::mt19937_64 rng(support::case_seed(917, 2 * n + with_h));
            std::vector<double> p(3 * n), c(n), h(n);
            for (double& x : p) x = u(rng);
            for (std::size_t i = 0; i < n; ++i) c[i] = std::abs(u(rng)), h[i] = std::abs(u(rng)) / 10.0;
            const auto check = [&](const char* what) {
                SCOPED_TRACE(testing::Message() << "n " << n << " h " << with_h << " " << what);
                const double* h_data = with_h ? h.data() : nullptr;  // an empty vector's may be null: no 1/m_H
                const auto want = extent_by_definition(p, c, h_data ? &h : nullptr);
                const auto got = cobotsafe::detail::cloud_extent(p.data(), c.data(), h_data, n);
                ASSERT_EQ(got.valid, want.valid);
                ++compared;
                if (!want.valid) {
                    ++invalid;
                    return;  // the box of an invalid cloud is not used (the checks name the value instead)
                }
                for (int a = 0; a < 3; ++a) {
                    EXPECT_EQ(got.lo[a], want.lo[a]);
                    EXPECT_EQ(got.hi[a], want.hi[a]);
                }
                EXPECT_EQ(got.c_min, want.c_min);
                EXPECT_EQ(got.c_max, want.c_max);
                EXPECT_EQ(got.h_min, want.h_min);
            };
            check("valid");
            if (n > 40) continue;
            const double bad[] = {std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity(),
                                  -std::numeric_limits<double>::infinity()};
            // `slot` set to `value` for one check, then restored.
            const auto check_with = [&](double& slot, double value, const char* what) {
                const double keep = slot;
                slot = value;
                check(what);
                slot = keep;
            };
            for (std::size_t i = 0; i < n; ++i) {
                for (const double b : bad)
                    for (int a = 0; a < 3; ++a) check_with(p[3 * i + a], b, "bad coordinate");
                check_with(c[i], -0.5, "negative c");
                check_with(c[i], bad[0], "NaN c");
                if (with_h) {
                    check_with(h[i], -0.01, "negative 1/m_H");
                    check_with(h[i], bad[1], "inf 1/m_H");
                }
            }
        }
    EXPECT_GT(compared, 5000u);
    EXPECT_GT(invalid, 4000u);
    std::printf("[          ] %zu clouds compared (%zu invalid) on the %s path\n", compared, invalid,
                cobotsafe::simd_path_name(cobotsafe::simd_path()));
}
