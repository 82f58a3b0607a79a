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

// A clock that advances by one microsecond at every read (Parameters::clock): when the call stops is set by its
// checks, not by how busy the machine is (a wall-clock version of this test failed under load).
constexpr double clock_step = 1e-6;  // [s]
long clock_reads = 0;
double stepping_clock() { return clock_step * static_cast<double>(++clock_reads); }

// The call reads the clock at its start and then at every time_check_period-th check, and stops at the first read
// at or past its budget: with a budget of 3.5 steps, the fourth read after the start, and no scan beyond it.
TEST(TimeBudget, StopsAtTheFirstClockReadPastTheBudget) {
    std::uint64_t seed = 7;
    while (heavy_scene(seed).point_count() < 3000 || heavy_scene(seed).segment_count() < 6) ++seed;
    const reference::Scene sc = heavy_scene(seed);
    for (const Criterion criterion : {Criterion::mixed, Criterion::ssm}) {
        Parameters params = sc.parameters(criterion);
        params.prune = false;
        params.clock = stepping_clock;
        params.time_budget = 1e6;  // ample: the number of reads of a whole scan
        clock_reads = 0;
        const support::Run whole = support::run(sc, params);
        ASSERT_EQ(whole.status, Status::ok) << support::name(criterion);
        const long reads_whole = clock_reads;
        ASSERT_GT(reads_whole, 6) << "the scene must take more clock reads than the budget below";
        params.time_budget = 3.5 * clock_step;
        clock_reads = 0;
        const support::Run cut = support::run(sc, params);
        EXPECT_EQ(cut.status, Status::stopped_time_budget) << support::name(criterion);
        EXPECT_EQ(cut.result.delta, 0.0);
        EXPECT_EQ(clock_reads, 1 + 4) << support::name(criterion) << ": the start, then 4 reads to pass 3.5 steps";
        // The same budget on the steady clock with a call that finishes inside it changes nothing.
        params.clock = nullptr;
        params.time_budget = 1e6;
        const support::Run steady = support::run(sc, params);
        EXPECT_EQ(steady.status, Status::ok);
        EXPECT_EQ(steady.result.delta, whole.result.delta);
    }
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
