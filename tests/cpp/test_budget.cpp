// Parameters::time_budget: a call that runs out of it stops with Status::stopped_time_budget and delta = 0
// (a protective stop, never a partial minimum); a budget the call does not need changes nothing; a bad
// budget is an input error.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <limits>
#include <random>

#include "cobotsafe/cobotsafe.hpp"
#include "reference.hpp"
#include "support.hpp"

namespace {

using cobotsafe::Criterion;
using cobotsafe::Parameters;
using cobotsafe::Status;

// Many points, every pair solved (no pruning): slow enough that a microsecond budget always runs out.
reference::Scene heavy_scene(std::uint64_t seed) {
    std::mt19937_64 rng(support::case_seed(950, seed));
    reference::GeneratorOptions opt;
    opt.max_segments = 8;
    opt.max_points = 4000;
    return reference::random_scene(rng, opt);
}

TEST(TimeBudget, RunningOutGivesAProtectiveStop) {
    for (std::uint64_t n = 0; n < 4; ++n) {
        const reference::Scene sc = heavy_scene(n);
        for (const Criterion criterion : {Criterion::mixed, Criterion::ssm}) {
            Parameters params = sc.parameters(criterion);
            params.prune = false;
            params.per_point = true;
            params.time_budget = 1e-6;  // [s]
            const support::Run r = support::run(sc, params);
            EXPECT_EQ(r.status, Status::stopped_time_budget) << support::name(criterion);
            EXPECT_EQ(r.result.status, Status::stopped_time_budget);
            EXPECT_EQ(r.result.delta, 0.0);
            EXPECT_EQ(r.result.limiting.segment, -1);
            for (double d : r.segment_delta) EXPECT_EQ(d, 0.0);
            for (double d : r.point_delta) EXPECT_EQ(d, 0.0);
        }
    }
}

// Only the calls are timed (the workspace is built before): its setup is not the call's to budget. A scene
// of thousands of points, so that the call's fixed costs (validation, setup) are small beside the budget.
TEST(TimeBudget, StopsSoonAfterTheBudget) {
    std::uint64_t seed = 7;
    while (heavy_scene(seed).point_count() < 3000 || heavy_scene(seed).segment_count() < 6) ++seed;
    const reference::Scene sc = heavy_scene(seed);
    Parameters params = sc.parameters(Criterion::mixed);
    params.prune = false;
    cobotsafe::Workspace ws(sc.segment_count(), sc.point_count());
    cobotsafe::Result result;
    ASSERT_EQ(cobotsafe::scale(sc.segments_view(), sc.human_view(), params, ws, result), Status::ok);  // warm
    const auto t0 = std::chrono::steady_clock::now();
    ASSERT_EQ(cobotsafe::scale(sc.segments_view(), sc.human_view(), params, ws, result), Status::ok);
    const double unbounded = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    params.time_budget = unbounded / 10.0;
    const auto t1 = std::chrono::steady_clock::now();
    const Status cut = cobotsafe::scale(sc.segments_view(), sc.human_view(), params, ws, result);
    const double took = std::chrono::duration<double>(std::chrono::steady_clock::now() - t1).count();
    ASSERT_EQ(cut, Status::stopped_time_budget);
    EXPECT_LT(took, 0.6 * unbounded) << "budget " << params.time_budget << " s, unbounded " << unbounded << " s";
}

TEST(TimeBudget, AnAmpleBudgetChangesNothing) {
    for (std::uint64_t n = 0; n < 20; ++n) {
        std::mt19937_64 rng(support::case_seed(951, n));
        const reference::Scene sc = reference::random_scene(rng, {});
        for (const Criterion criterion : {Criterion::mixed, Criterion::ssm, Criterion::pfl}) {
            Parameters params = sc.parameters(criterion);
            params.per_point = true;
            const support::Run none = support::run(sc, params);
            params.time_budget = 10.0;  // [s]
            const support::Run ample = support::run(sc, params);
            ASSERT_EQ(none.status, Status::ok);
            ASSERT_EQ(ample.status, Status::ok);
            EXPECT_EQ(none.result.delta, ample.result.delta);
            EXPECT_EQ(none.result.limiting.segment, ample.result.limiting.segment);
            EXPECT_EQ(none.result.limiting.point, ample.result.limiting.point);
            EXPECT_EQ(none.segment_delta, ample.segment_delta);
            EXPECT_EQ(none.point_delta, ample.point_delta);
        }
    }
}

TEST(TimeBudget, ABadBudgetIsAnInputError) {
    std::mt19937_64 rng(support::case_seed(952, 0));
    const reference::Scene sc = reference::random_scene(rng, {});
    for (const double bad : {-1e-3, std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity()}) {
        Parameters params = sc.parameters(Criterion::mixed);
        params.time_budget = bad;
        const support::Run r = support::run(sc, params);
        EXPECT_EQ(r.status, Status::error_time_budget) << bad;
        EXPECT_EQ(r.result.delta, 0.0);
        EXPECT_THROW(cobotsafe::validate_parameters(params), std::invalid_argument);
    }
}

}  // namespace
