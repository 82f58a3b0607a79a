// What a kernel call gives, compared bit for bit (the thread-count and cloud-view tests), and the crowded scenes
// they run on.
#pragma once

#include <gtest/gtest.h>

#include <cstring>
#include <random>
#include <vector>

#include "cobotsafe/cobotsafe.hpp"
#include "reference.hpp"

namespace outcome {

using cobotsafe::Parameters;
using cobotsafe::Result;
using cobotsafe::Status;
using reference::Scene;

struct Outcome {
    Status status;
    Result result;
    std::vector<double> segment_delta, point_delta;
    std::vector<std::uint64_t> histogram;
};

inline Outcome run(const Scene& sc, const Parameters& params, cobotsafe::Workspace& ws) {
    Outcome o;
    o.status = cobotsafe::scale(sc.segments_view(), sc.human_view(), params, ws, o.result);
    o.segment_delta.assign(ws.segment_delta(), ws.segment_delta() + sc.segment_count());
    if (params.per_point) o.point_delta.assign(ws.point_delta(), ws.point_delta() + sc.point_count());
    o.histogram.assign(ws.paper_iteration_histogram().begin(), ws.paper_iteration_histogram().end());
    return o;
}

// Every output equal, doubles by their bits (== would call -0 and +0 equal).
inline void ExpectSame(const Outcome& one, const Outcome& many) {
    const auto same = [](double x, double y) { return std::memcmp(&x, &y, sizeof x) == 0; };
    EXPECT_EQ(one.status, many.status);
    EXPECT_TRUE(same(one.result.delta, many.result.delta)) << one.result.delta << " vs " << many.result.delta;
    EXPECT_EQ(one.result.limiting.segment, many.result.limiting.segment);
    EXPECT_EQ(one.result.limiting.point, many.result.limiting.point);
    EXPECT_TRUE(same(one.result.limiting.s, many.result.limiting.s));
    EXPECT_TRUE(same(one.result.limiting.distance, many.result.limiting.distance));
    EXPECT_TRUE(same(one.result.limiting.approach_speed, many.result.limiting.approach_speed));
    EXPECT_TRUE(same(one.result.limiting.c, many.result.limiting.c));
    EXPECT_EQ(one.result.pairs_solved, many.result.pairs_solved);
    EXPECT_EQ(one.result.paper_fallbacks, many.result.paper_fallbacks);
    EXPECT_EQ(one.result.paper_iterations, many.result.paper_iterations);
    EXPECT_EQ(one.result.reordered, many.result.reordered);
    ASSERT_EQ(one.segment_delta.size(), many.segment_delta.size());
    for (std::size_t k = 0; k < one.segment_delta.size(); ++k)
        EXPECT_TRUE(same(one.segment_delta[k], many.segment_delta[k])) << "segment " << k;
    ASSERT_EQ(one.point_delta.size(), many.point_delta.size());
    for (std::size_t i = 0; i < one.point_delta.size(); ++i)
        EXPECT_TRUE(same(one.point_delta[i], many.point_delta[i])) << "point " << i;
    EXPECT_EQ(one.histogram, many.histogram);
}

// A scene of many segments and points near them (so that every thread has pairs to solve, and the pruning keeps
// many): random_scene's links, and points 0-0.4 m from the capsules.
inline Scene crowded_scene(std::mt19937_64& rng, int segments, int points) {
    reference::GeneratorOptions opt;
    opt.max_segments = 1;
    opt.max_points = 1;
    Scene sc = reference::random_scene(rng, opt);
    if (sc.radius.empty()) sc.radius.assign(1, 0.0);
    while (static_cast<int>(sc.segment_count()) < segments) {
        const Scene more = reference::random_scene(rng, opt);
        sc.a.insert(sc.a.end(), more.a.begin(), more.a.begin() + 3);
        sc.b.insert(sc.b.end(), more.b.begin(), more.b.begin() + 3);
        sc.va.insert(sc.va.end(), more.va.begin(), more.va.begin() + 3);
        sc.vb.insert(sc.vb.end(), more.vb.begin(), more.vb.begin() + 3);
        sc.maa.insert(sc.maa.end(), more.maa.begin(), more.maa.begin() + 9);
        sc.mab.insert(sc.mab.end(), more.mab.begin(), more.mab.begin() + 9);
        sc.mbb.insert(sc.mbb.end(), more.mbb.begin(), more.mbb.begin() + 9);
        sc.radius.push_back(more.radius.empty() ? 0.0 : more.radius[0]);
    }
    std::uniform_real_distribution<double> u(0.0, 1.0);
    sc.points.clear(), sc.c.clear(), sc.inv_human_mass.clear();
    for (int i = 0; i < points; ++i) {
        const std::size_t k = static_cast<std::size_t>(u(rng) * segments) % sc.segment_count();
        const reference::Vec3 r = reference::axis_point(sc, k, u(rng));
        for (int a = 0; a < 3; ++a) sc.points.push_back(r[a] + 0.4 * (u(rng) - 0.5) + (a == 2 ? 0.05 : 0.0));
        sc.c.push_back(0.1 + 1.1 * u(rng));
        sc.inv_human_mass.push_back(u(rng) < 0.3 ? 0.0 : 0.02 + 0.5 * u(rng));
    }
    return sc;
}

// Kinetic energy at least what the segments imply (the energy model's Cauchy-Schwarz check): ample.
inline void give_energy(Scene& sc) { sc.kinetic_energy = 1e4; }

}  // namespace outcome
