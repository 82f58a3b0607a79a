// load_labelled_cloud: a PointCloud2-like record buffer (float32 x, y, z and a label at byte offsets, any
// point_step) converts to the kernel's arrays exactly as a plain per-field loop written here does, and the
// first non-finite coordinate or bad label is reported with its index.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <random>
#include <vector>

#include "cobotsafe/cloud.hpp"

namespace {

using cobotsafe::CloudIssue;

struct Records {
    std::vector<unsigned char> bytes;
    std::size_t step;
};

// n records of `step` bytes: x, y, z float32 at offset 0, 4, 8 and a Label at label_offset.
template <class Label>
Records make_records(std::size_t n, std::size_t step, std::size_t label_offset, std::mt19937& rng,
                     std::size_t regions, std::vector<float>& xyz, std::vector<Label>& labels) {
    Records r{std::vector<unsigned char>(n * step + 1), step};
    std::uniform_real_distribution<float> coord(-3.0f, 3.0f);
    std::uniform_int_distribution<int> code(0, static_cast<int>(regions) - 1);
    xyz.resize(3 * n);
    labels.resize(n);
    for (std::size_t i = 0; i < n; ++i) {
        for (int k = 0; k < 3; ++k) xyz[3 * i + k] = coord(rng);
        labels[i] = static_cast<Label>(code(rng));
        // +1: the buffer starts at an odd address, so every read is unaligned
        std::memcpy(r.bytes.data() + 1 + i * step, &xyz[3 * i], 12);
        std::memcpy(r.bytes.data() + 1 + i * step + label_offset, &labels[i], sizeof(Label));
    }
    return r;
}

template <class Label>
void check_round_trip(std::size_t step, std::size_t label_offset) {
    std::mt19937 rng(static_cast<unsigned>(step * 31 + label_offset));
    const std::size_t n = 1000, regions = 12;
    std::vector<float> xyz;
    std::vector<Label> labels;
    Records r = make_records<Label>(n, step, label_offset, rng, regions, xyz, labels);
    std::vector<double> table_c(regions), table_h(regions);
    for (std::size_t k = 0; k < regions; ++k) {
        table_c[k] = 0.1 + 0.05 * k;
        table_h[k] = 1.0 / (1.0 + k);
    }
    std::vector<double> points(3 * n), c(n), h(n);
    std::vector<std::int32_t> codes(n);
    cobotsafe::Strided<float> coords{r.bytes.data() + 1, static_cast<std::ptrdiff_t>(step), 4};
    cobotsafe::Strided<Label> lab{r.bytes.data() + 1 + label_offset, static_cast<std::ptrdiff_t>(step), 0};
    auto check = cobotsafe::load_labelled_cloud(n, coords, lab, table_c.data(), table_h.data(), regions, points.data(),
                                                c.data(), h.data(), codes.data());
    ASSERT_EQ(check.issue, CloudIssue::none);
    for (std::size_t i = 0; i < n; ++i) {
        for (int k = 0; k < 3; ++k) EXPECT_EQ(points[3 * i + k], static_cast<double>(xyz[3 * i + k]));
        const auto code = static_cast<std::size_t>(labels[i]);
        EXPECT_EQ(codes[i], static_cast<std::int32_t>(code));
        EXPECT_EQ(c[i], table_c[code]);
        EXPECT_EQ(h[i], table_h[code]);
    }
}

TEST(Cloud, ConvertsRecordsOfAnyLayout) {
    check_round_trip<std::uint8_t>(13, 12);      // packed, odd point_step
    check_round_trip<std::uint16_t>(16, 12);     // the usual x, y, z, label
    check_round_trip<std::int32_t>(32, 20);      // padding, label after an rgb field
    check_round_trip<float>(16, 12);             // a float label field
}

TEST(Cloud, ReportsTheFirstBadPoint) {
    std::mt19937 rng(3);
    const std::size_t n = 200, regions = 12;
    std::vector<float> xyz;
    std::vector<std::int16_t> labels;
    const double table_c[12] = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12};
    std::vector<double> points(3 * n), c(n);
    auto run = [&](Records& r) {
        cobotsafe::Strided<float> coords{r.bytes.data() + 1, 16, 4};
        cobotsafe::Strided<std::int16_t> lab{r.bytes.data() + 1 + 12, 16, 0};
        return cobotsafe::load_labelled_cloud(n, coords, lab, table_c, nullptr, regions, points.data(), c.data(),
                                              nullptr);
    };
    const float bad_values[] = {std::numeric_limits<float>::quiet_NaN(), std::numeric_limits<float>::infinity(),
                                -std::numeric_limits<float>::infinity()};
    for (float bad : bad_values) {
        for (int k = 0; k < 3; ++k) {
            Records r = make_records<std::int16_t>(n, 16, 12, rng, regions, xyz, labels);
            std::memcpy(r.bytes.data() + 1 + 57 * 16 + 4 * k, &bad, 4);
            std::memcpy(r.bytes.data() + 1 + 90 * 16 + 4 * k, &bad, 4);
            auto check = run(r);
            EXPECT_EQ(check.issue, CloudIssue::non_finite);
            EXPECT_EQ(check.index, 57u);
        }
    }
    for (std::int16_t bad : {std::int16_t(-1), std::int16_t(12), std::int16_t(30000)}) {
        Records r = make_records<std::int16_t>(n, 16, 12, rng, regions, xyz, labels);
        std::memcpy(r.bytes.data() + 1 + 123 * 16 + 12, &bad, 2);
        auto check = run(r);
        EXPECT_EQ(check.issue, CloudIssue::label_out_of_range);
        EXPECT_EQ(check.index, 123u);
    }
}

TEST(Cloud, FloatLabelsMustBeIntegralCodes) {
    const float xyz[3] = {0.1f, 0.2f, 0.3f};
    const double table_c[3] = {1, 2, 3};
    double points[3], c[1];
    const float labels[] = {2.0f, 2.5f, -1.0f, 3.0f, std::numeric_limits<float>::quiet_NaN()};
    const CloudIssue want[] = {CloudIssue::none, CloudIssue::label_not_integral, CloudIssue::label_out_of_range,
                               CloudIssue::label_out_of_range, CloudIssue::label_not_integral};
    for (int j = 0; j < 5; ++j) {
        cobotsafe::Strided<float> coords{reinterpret_cast<const unsigned char*>(xyz), 12, 4};
        cobotsafe::Strided<float> lab{reinterpret_cast<const unsigned char*>(&labels[j]), 4, 0};
        auto check = cobotsafe::load_labelled_cloud(1, coords, lab, table_c, nullptr, 3, points, c, nullptr);
        EXPECT_EQ(check.issue, want[j]) << labels[j];
        if (want[j] == CloudIssue::none) {
            EXPECT_EQ(c[0], 3.0);
        }
    }
}

}  // namespace

namespace {

// The workspace overload (split over its threads, from split_cloud_points points a part): the same outputs as one
// pass, bit for bit, and the same first offending point wherever the bad points lie (one part, several, a part's
// first or last point), for 1 to 4 threads.
TEST(Cloud, SplitOverAWorkspacesThreadsAsOnePass) {
    std::mt19937 rng(11);
    const std::size_t regions = 12;
    std::vector<double> table_c(regions), table_h(regions);
    for (std::size_t k = 0; k < regions; ++k) table_c[k] = 0.1 + 0.05 * k, table_h[k] = 1.0 / (1.0 + k);
    std::size_t compared = 0;
    for (const std::size_t n : {std::size_t{100}, cobotsafe::split_cloud_points * 2 - 1, cobotsafe::split_cloud_points * 3 + 17,
                                std::size_t{70001}}) {
        std::vector<float> xyz;
        std::vector<std::uint16_t> labels;
        const Records clean = make_records<std::uint16_t>(n, 16, 12, rng, regions, xyz, labels);
        const auto load = [&](const Records& r, cobotsafe::Workspace* ws, std::vector<double>& points,
                              std::vector<double>& c, std::vector<double>& h, std::vector<std::int32_t>& codes) {
            points.assign(3 * n, -1.0), c.assign(n, -1.0), h.assign(n, -1.0), codes.assign(n, -1);
            cobotsafe::Strided<float> coords{r.bytes.data() + 1, 16, 4};
            cobotsafe::Strided<std::uint16_t> lab{r.bytes.data() + 1 + 12, 16, 0};
            return ws ? cobotsafe::load_labelled_cloud(*ws, n, coords, lab, table_c.data(), table_h.data(), regions,
                                                       points.data(), c.data(), h.data(), codes.data())
                      : cobotsafe::load_labelled_cloud(n, coords, lab, table_c.data(), table_h.data(), regions,
                                                       points.data(), c.data(), h.data(), codes.data());
        };
        std::vector<double> p1, c1, h1, pt, ct, ht;
        std::vector<std::int32_t> k1, kt;
        const auto one = load(clean, nullptr, p1, c1, h1, k1);
        ASSERT_EQ(one.issue, CloudIssue::none);
        for (std::size_t threads = 1; threads <= 4; ++threads) {
            cobotsafe::Workspace ws(1, 1, threads);
            const auto many = load(clean, &ws, pt, ct, ht, kt);
            ASSERT_EQ(many.issue, CloudIssue::none) << n << " points, " << threads << " threads";
            EXPECT_EQ(std::memcmp(p1.data(), pt.data(), p1.size() * sizeof(double)), 0);
            EXPECT_EQ(std::memcmp(c1.data(), ct.data(), c1.size() * sizeof(double)), 0);
            EXPECT_EQ(std::memcmp(h1.data(), ht.data(), h1.size() * sizeof(double)), 0);
            EXPECT_EQ(k1, kt);
            ++compared;
            // Bad points: the first of a later part, the last point, and in two parts at once.
            for (const std::size_t first : {n - 1, n / 2, n / 4 + 1, std::size_t{0}}) {
                Records bad = clean;
                const float nan = std::numeric_limits<float>::quiet_NaN();
                const std::uint16_t out_of_range = 40;
                std::memcpy(bad.bytes.data() + 1 + first * 16 + 4, &nan, 4);
                if (first + 3 * n / 4 < n) std::memcpy(bad.bytes.data() + 1 + (first + 3 * n / 4) * 16 + 12, &out_of_range, 2);
                const auto serial = load(bad, nullptr, p1, c1, h1, k1);
                const auto split = load(bad, &ws, pt, ct, ht, kt);
                EXPECT_EQ(serial.issue, CloudIssue::non_finite);
                EXPECT_EQ(serial.index, first);
                EXPECT_EQ(split.issue, serial.issue) << n << " points, " << threads << " threads, bad " << first;
                EXPECT_EQ(split.index, serial.index) << n << " points, " << threads << " threads, bad " << first;
            }
            load(clean, nullptr, p1, c1, h1, k1);  // the reference outputs again
        }
    }
    EXPECT_EQ(compared, 16u);
}

}  // namespace
