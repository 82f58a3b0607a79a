// Workspace threads (Workspace(max_segments, max_points, threads)): the pair scan split by segments over the
// workspace's threads gives, bit for bit, one thread's delta, limiting pair, counts, per-segment deltas and iteration
// histogram, on every criterion, solver, impact model and pruning setting, on random scenes and on clouds large
// enough that every thread gets segments with pairs to solve (a pruned cloud of fewer than 16,384 points scans on one
// thread: those compare the unpruned calls' split). Run on every SIMD path by `make test`.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <random>
#include <stdexcept>
#include <vector>

#include "cobotsafe/cobotsafe.hpp"
#include "outcome.hpp"
#include "reference.hpp"
#include "support.hpp"

namespace {

using cobotsafe::Criterion;
using cobotsafe::Parameters;
using cobotsafe::Result;
using cobotsafe::Solver;
using cobotsafe::Status;
using reference::Scene;
using namespace outcome;

TEST(Threads, EveryThreadCountGivesOneThreadsResult) {
    std::size_t compared = 0, limited = 0, solved = 0;
    const std::size_t cases = support::case_count(60);
    for (std::size_t n = 0; n < cases; ++n) {
        std::mt19937_64 rng(support::case_seed(931, n));
        const bool crowded = n % 2 == 1;
        Scene sc = crowded ? crowded_scene(rng, 3 + static_cast<int>(n % 9), 300 + static_cast<int>(n % 7) * 400)
                           : reference::random_scene(rng, {});
        give_energy(sc);
        std::vector<cobotsafe::Workspace> workspaces;
        for (std::size_t t = 1; t <= 4; ++t) workspaces.emplace_back(sc.segment_count(), sc.point_count(), t);
        for (const Criterion criterion : {Criterion::mixed, Criterion::ssm, Criterion::pfl})
            for (const Solver solver : {Solver::exact, Solver::paper})
                for (const bool prune : {true, false})
                    for (const auto model : {cobotsafe::ImpactModel::two_body, cobotsafe::ImpactModel::energy})
                        for (const bool per_point : {false, true}) {
                            if (solver == Solver::paper && !prune) continue;
                            Parameters params = sc.parameters(criterion);
                            params.solver = solver;
                            params.prune = prune;
                            params.impact_model = model;
                            params.per_point = per_point;
                            const Outcome one = run(sc, params, workspaces[0]);
                            limited += one.result.delta < 1.0;
                            solved += one.result.pairs_solved;
                            for (std::size_t t = 2; t <= 4; ++t) {
                                SCOPED_TRACE(testing::Message()
                                             << "case " << n << " " << support::name(criterion) << " solver "
                                             << int(solver) << " prune " << prune << " model " << int(model)
                                             << " per_point " << per_point << " threads " << t);
                                ExpectSame(one, run(sc, params, workspaces[t - 1]));
                                ++compared;
                            }
                        }
        if (support::failures_so_far() > 0) break;
    }
    EXPECT_GT(limited, compared / 10);  // the comparisons are not of deltas at 1
    EXPECT_GT(solved, 10000u);
    std::printf("[          ] %zu comparisons with 2-4 threads, %zu pairs solved on %s\n", compared, solved,
                cobotsafe::simd_path_name(cobotsafe::simd_path()));
}

// Clouds large enough that the cloud's passes (measuring, sorting, blocking) are split over the threads too
// (split_min_points = 16,384 a thread), and a pruned call's scan with them (a smaller pruned cloud scans on one
// thread): sizes that are and are not multiples of the parts' alignment, spread
// clouds (many sort cells) and dense ones, with and without 1/m_H, and an invalid value in a later part (the same
// refusal, naming the same point).
TEST(Threads, CloudPassesSplitOverThreadsGiveOneThreadsResult) {
    std::size_t compared = 0, limited = 0, reordered = 0;
    const std::size_t cases = support::case_count(8);
    for (std::size_t n = 0; n < cases; ++n) {
        std::mt19937_64 rng(support::case_seed(933, n));
        const int points = 16384 * (2 + static_cast<int>(n % 3)) + static_cast<int>(n % 4) * 17 - (n % 2 == 0 ? 1 : 0);
        Scene sc = crowded_scene(rng, 4 + static_cast<int>(n % 5), points);
        give_energy(sc);
        if (n % 3 == 1) {  // spread: a room-sized cloud, many sort cells, most of them ruled out
            std::uniform_real_distribution<double> u(-3.0, 3.0);
            for (std::size_t i = 0; i < sc.points.size(); i += 7) sc.points[i] += u(rng);
        }
        if (n % 4 == 2) sc.inv_human_mass.clear();  // no human mass: 1/m_H = 0 for all
        std::vector<cobotsafe::Workspace> workspaces;
        for (std::size_t t = 1; t <= 4; ++t) workspaces.emplace_back(sc.segment_count(), sc.point_count(), t);
        for (const Criterion criterion : {Criterion::mixed, Criterion::ssm, Criterion::pfl})
            for (const Solver solver : {Solver::exact, Solver::paper})
                for (const auto model : {cobotsafe::ImpactModel::two_body, cobotsafe::ImpactModel::energy})
                    for (const bool per_point : {false, true}) {
                        if (per_point && (solver == Solver::paper || model == cobotsafe::ImpactModel::energy)) continue;
                        Parameters params = sc.parameters(criterion);
                        params.solver = solver;
                        params.impact_model = model;
                        params.per_point = per_point;
                        const Outcome one = run(sc, params, workspaces[0]);
                        ASSERT_EQ(one.status, Status::ok);
                        limited += one.result.delta < 1.0;
                        reordered += one.result.reordered;
                        for (std::size_t t = 2; t <= 4; ++t) {
                            SCOPED_TRACE(testing::Message()
                                         << "case " << n << " " << support::name(criterion) << " solver " << int(solver)
                                         << " model " << int(model) << " points " << points << " per_point "
                                         << per_point << " threads " << t);
                            ExpectSame(one, run(sc, params, workspaces[t - 1]));
                            ++compared;
                        }
                    }
        // A non-finite coordinate, then a negative c, in the last part: refused alike, naming the same point (on the
        // energy model too, whose c' pass checks c split over the threads).
        for (const int bad : {0, 1}) {
            Scene broken = sc;
            const std::size_t i = broken.point_count() - 1 - static_cast<std::size_t>(n) * 5;
            if (bad == 0) broken.points[3 * i + 1] = std::nan("");
            else broken.c[i] = -0.5;
            for (const auto model : {cobotsafe::ImpactModel::two_body, cobotsafe::ImpactModel::energy}) {
                Parameters params = broken.parameters(Criterion::mixed);
                params.impact_model = model;
                const Outcome one = run(broken, params, workspaces[0]);
                EXPECT_NE(one.status, Status::ok);
                EXPECT_EQ(one.result.issue.index, static_cast<long>(i));
                for (std::size_t t = 2; t <= 4; ++t) {
                    const Outcome many = run(broken, params, workspaces[t - 1]);
                    EXPECT_EQ(many.status, one.status);
                    EXPECT_EQ(many.result.issue.index, one.result.issue.index);
                    EXPECT_STREQ(many.result.issue.quantity, one.result.issue.quantity);
                    EXPECT_EQ(many.result.delta, 0.0);
                }
            }
        }
        if (support::failures_so_far() > 0) break;
    }
    EXPECT_GT(limited, compared / 6);
    EXPECT_GT(reordered, compared / 3 / 3);  // the sort ran (in over a third of the calls): its split was compared
    std::printf("[          ] %zu comparisons of split cloud passes with 2-4 threads on %s\n", compared,
                cobotsafe::simd_path_name(cobotsafe::simd_path()));
}

TEST(Threads, AWorkspaceReusedAcrossScenesAndTheBudgetStillStops) {
    std::mt19937_64 rng(support::case_seed(932, 0));
    cobotsafe::Workspace one(16, 4000, 1), two(16, 4000, 2);
    for (int n = 0; n < 6; ++n) {
        Scene sc = crowded_scene(rng, 4 + 2 * n, 600 * (n + 1));
        give_energy(sc);
        const Parameters params = sc.parameters(Criterion::mixed);
        const Outcome single = run(sc, params, one);
        ASSERT_EQ(single.status, Status::ok);
        ExpectSame(single, run(sc, params, two));
    }
    // A budget already spent: the protective stop, with any thread count (the clock is injected).
    Scene sc = crowded_scene(rng, 8, 3000);
    give_energy(sc);
    Parameters params = sc.parameters(Criterion::mixed);
    params.time_budget = 1e-3;
    static double t = 0.0;
    params.clock = [] { return t += 1.0; };  // every read a second later
    const Outcome stopped = run(sc, params, two);
    EXPECT_EQ(stopped.status, Status::stopped_time_budget);
    EXPECT_EQ(stopped.result.delta, 0.0);
    EXPECT_THROW(cobotsafe::Workspace(1, 1, 0), std::invalid_argument);
    EXPECT_THROW(cobotsafe::Workspace(1, 1, cobotsafe::Workspace::max_threads + 1), std::invalid_argument);
    EXPECT_EQ(two.threads(), 2u);
    cobotsafe::Workspace moved(std::move(two));
    EXPECT_EQ(moved.threads(), 2u);
    EXPECT_EQ(run(sc, sc.parameters(Criterion::ssm), moved).status, Status::ok);
}

}  // namespace
