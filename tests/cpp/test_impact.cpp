// The impact models (docs/design.md §11) against their brute-force reference (impact_reference.hpp), over seeded
// random scenes, every criterion and reaction; their input checks; and the relations between the models that
// the derivation promises (the energy bound never above the two-body bound; a longer reaction never faster).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <random>
#include <string>

#include "cobotsafe/cobotsafe.hpp"
#include "impact_reference.hpp"
#include "support.hpp"

namespace {

using cobotsafe::ContactReaction;
using cobotsafe::Criterion;
using cobotsafe::ImpactModel;
using cobotsafe::Parameters;
using cobotsafe::Status;
using reference::Reaction;
using reference::Scene;

constexpr double kEnergyTol = 1e-6;  // below the reference: the exact solver's (test_kernel.cpp's kRelTol)
// The brake reaction stops its regula falsi within brake_tolerance of the fixed point (relative to an x above it),
// with room for the sampled reference.
constexpr double kBrakeTol = 2.0 * cobotsafe::brake_tolerance;

double slack(double kappa) { return 1e-12 + 16.0 * std::numeric_limits<double>::epsilon() * kappa; }

testing::AssertionResult Matches(double got, double expected, double kappa, double below) {
    char buf[256];
    if (!(got >= 0.0 && got <= 1.0)) {
        std::snprintf(buf, sizeof buf, "%.17g is outside [0, 1] (reference %.17g)", got, expected);
        return testing::AssertionFailure() << buf;
    }
    if (got > expected * (1.0 + slack(kappa))) {
        std::snprintf(buf, sizeof buf, "%.17g is ABOVE the reference %.17g (relative %.3g): unsafe", got, expected,
                      (got - expected) / expected);
        return testing::AssertionFailure() << buf;
    }
    if (got < expected * (1.0 - below)) {
        std::snprintf(buf, sizeof buf, "%.17g is below the reference %.17g by %.3g relative (> %.1g)", got, expected,
                      (expected - got) / expected, below);
        return testing::AssertionFailure() << buf;
    }
    return testing::AssertionSuccess();
}

Parameters impact_parameters(const Scene& sc, Criterion criterion, ContactReaction reaction, double t_r) {
    Parameters p = sc.parameters(criterion);
    p.impact_model = ImpactModel::energy;
    p.contact_reaction = reaction;
    p.contact_reaction_time = t_r;
    return p;
}

struct ImpactConfig {
    Criterion criterion;
    ContactReaction reaction;
    double reaction_time;  // [s]
};

std::string impact_name(const testing::TestParamInfo<ImpactConfig>& info) {
    const ImpactConfig& c = info.param;
    return std::string(support::name(c.criterion)) +
           (c.reaction == ContactReaction::brake ? "_brake_" : "_torqueoff_") +
           std::to_string(static_cast<int>(std::lround(c.reaction_time * 1000))) + "ms";
}

class ImpactScenes : public testing::TestWithParam<ImpactConfig> {};

// delta, every segment's and every point's delta against the reference; pruning changes nothing.
TEST_P(ImpactScenes, AgreeWithReference) {
    const ImpactConfig cfg = GetParam();
    const Reaction reaction = cfg.reaction == ContactReaction::brake ? Reaction::brake : Reaction::torque_off;
    const double below = cfg.reaction == ContactReaction::brake ? kBrakeTol : kEnergyTol;
    const std::size_t cases = support::case_count(300);
    std::size_t strictly_inside = 0;
    const std::uint64_t stream = 900 + 8 * static_cast<std::uint64_t>(cfg.criterion) + 4 * (reaction == Reaction::brake) +
                                 static_cast<std::uint64_t>(std::lround(cfg.reaction_time * 100));
    for (std::size_t n = 0; n < cases; ++n) {
        const std::uint64_t seed = support::case_seed(stream, n);
        std::mt19937_64 rng(seed);
        Scene sc = reference::random_scene(rng, {});
        std::mt19937_64 impact_rng(seed ^ 0x5EED);
        reference::add_impact_inputs(sc, impact_rng);
        if (cfg.reaction == ContactReaction::brake && cfg.reaction_time == 0.0 && sc.braking_time == 0.0)
            sc.braking_time = 0.1;  // t_r = T_b = 0 is an input error, tested below
        SCOPED_TRACE(testing::Message() << "case " << n << " seed 0x" << std::hex << seed << "\n"
                                        << reference::to_text(sc));
        const reference::ImpactSolution ref = reference::solve_impact(sc, cfg.criterion, reaction, cfg.reaction_time);
        Parameters params = impact_parameters(sc, cfg.criterion, cfg.reaction, cfg.reaction_time);
        params.per_point = true;
        const support::Run got = support::run(sc, params);
        ASSERT_EQ(got.status, Status::ok) << cobotsafe::status_name(got.status);
        EXPECT_TRUE(Matches(got.result.delta, ref.delta, ref.kappa, below));
        // Each segment's and point's delta belongs to the returned call; the brake's is that call's, at w(x) for
        // the x it was solved at, so only the whole call's delta has the fixed point's tolerance.
        if (cfg.reaction == ContactReaction::torque_off) {
            for (std::size_t k = 0; k < sc.segment_count(); ++k)
                EXPECT_TRUE(Matches(got.segment_delta[k], ref.segment[k], ref.kappa, below)) << "segment " << k;
            for (std::size_t i = 0; i < sc.point_count(); ++i)
                EXPECT_TRUE(Matches(got.point_delta[i], std::min(1.0, ref.point[i]), ref.kappa, below))
                    << "point " << i;
        }
        if (got.result.limiting.point >= 0) {
            EXPECT_EQ(got.result.limiting.c, sc.c[got.result.limiting.point]) << "the point's own c is reported";
        }
        params.per_point = false;
        params.prune = false;
        const support::Run unpruned = support::run(sc, params);
        ASSERT_EQ(unpruned.status, Status::ok);
        EXPECT_TRUE(Matches(unpruned.result.delta, ref.delta, ref.kappa, below)) << "unpruned";
        if (got.result.delta > 0.0 && got.result.delta < 1.0) ++strictly_inside;
        if (testing::Test::HasFailure() && n > 20) break;
    }
    std::printf("  %zu cases, %zu with 0 < delta < 1\n", cases, strictly_inside);
    EXPECT_GE(strictly_inside, cases / 4);
}

INSTANTIATE_TEST_SUITE_P(
    Impact, ImpactScenes,
    testing::Values(ImpactConfig{Criterion::mixed, ContactReaction::torque_off, 0.0},
                    ImpactConfig{Criterion::mixed, ContactReaction::torque_off, 0.01},
                    ImpactConfig{Criterion::mixed, ContactReaction::torque_off, 0.05},
                    ImpactConfig{Criterion::pfl, ContactReaction::torque_off, 0.0},
                    ImpactConfig{Criterion::pfl, ContactReaction::torque_off, 0.05},
                    ImpactConfig{Criterion::mixed, ContactReaction::brake, 0.0},
                    ImpactConfig{Criterion::mixed, ContactReaction::brake, 0.01},
                    ImpactConfig{Criterion::mixed, ContactReaction::brake, 0.05},
                    ImpactConfig{Criterion::pfl, ContactReaction::brake, 0.01}),
    impact_name);

// The energy bound is never above the two-body bound (Cauchy-Schwarz: q^T B q >= m_R v_n^2 on every pair), a
// longer reaction never allows more, and under ssm the impact model changes nothing.
TEST(ImpactModels, OrderedAsTheDerivationSays) {
    const std::size_t cases = support::case_count(400);
    for (std::size_t n = 0; n < cases; ++n) {
        const std::uint64_t seed = support::case_seed(950, n);
        std::mt19937_64 rng(seed);
        // Beyond d_min only: there the energy bound is below the two-body one pair by pair; in the pure-PFL zone the
        // two-body value c sqrt(mu + h)/vmax takes the heaviest direction and the fastest point apart and may be lower.
        reference::GeneratorOptions beyond;
        beyond.beyond_min_distance = true;
        Scene sc = reference::random_scene(rng, beyond);
        std::mt19937_64 impact_rng(seed ^ 0x5EED);
        reference::add_impact_inputs(sc, impact_rng);
        if (sc.braking_time == 0.0) sc.braking_time = 0.2;
        SCOPED_TRACE(testing::Message() << "case " << n << " seed 0x" << std::hex << seed);
        Parameters two_body = sc.parameters(Criterion::mixed);
        const double paper = support::run(sc, two_body).result.delta;
        double previous_off = 2.0, previous_brake = 2.0;
        for (double t_r : {0.0, 0.01, 0.05, 0.2}) {
            const support::Run off = support::run(sc, impact_parameters(sc, Criterion::mixed, ContactReaction::torque_off, t_r));
            const support::Run brake = support::run(sc, impact_parameters(sc, Criterion::mixed, ContactReaction::brake, t_r));
            ASSERT_EQ(off.status, Status::ok);
            ASSERT_EQ(brake.status, Status::ok);
            if (t_r == 0.0) {
                EXPECT_LE(off.result.delta, paper * (1.0 + 1e-9)) << "energy above two-body";
            }
            EXPECT_LE(off.result.delta, previous_off * (1.0 + 1e-12)) << "t_r " << t_r;
            // The brake's delta is within brake_tolerance of its exact value, so monotone only to that.
            EXPECT_LE(brake.result.delta, previous_brake * (1.0 + 1e-12) + kBrakeTol) << "t_r " << t_r;
            previous_off = off.result.delta;
            previous_brake = brake.result.delta;
        }
        Parameters ssm = sc.parameters(Criterion::ssm);
        const double ssm_two_body = support::run(sc, ssm).result.delta;
        ssm.impact_model = ImpactModel::energy;
        ssm.contact_reaction = ContactReaction::brake;
        EXPECT_EQ(support::run(sc, ssm).result.delta, ssm_two_body);
    }
}

// Missing or inconsistent inputs of the models give their status and delta = 0, and name the quantity.
TEST(ImpactModels, BadInputsStop) {
    std::mt19937_64 rng(support::case_seed(960, 0));
    Scene sc = reference::random_scene(rng, {});
    while (reference::push_speed(sc, 0.0) == 0.0) sc = reference::random_scene(rng, {});
    std::mt19937_64 impact_rng(7);
    reference::add_impact_inputs(sc, impact_rng);
    sc.braking_time = 0.2;
    const auto expect_stop = [&](const Scene& s, const Parameters& p, Status status, const char* quantity) {
        const support::Run got = support::run(s, p);
        EXPECT_EQ(got.status, status) << cobotsafe::status_name(got.status);
        EXPECT_EQ(got.result.delta, 0.0);
        for (double d : got.segment_delta) EXPECT_EQ(d, 0.0);
        try {
            cobotsafe::validate_parameters(p);
            cobotsafe::validate_impact(s.segments_view(), s.human_view(), p);
            ADD_FAILURE() << "no exception";
        } catch (const std::invalid_argument& e) {
            EXPECT_NE(std::string(e.what()).find(quantity), std::string::npos) << e.what();
        }
    };
    const Parameters energy = impact_parameters(sc, Criterion::mixed, ContactReaction::torque_off, 0.0);
    {
        Scene s = sc;
        s.kinetic_energy = std::numeric_limits<double>::quiet_NaN();
        expect_stop(s, energy, Status::error_kinetic_energy, "kinetic_energy");
        s.kinetic_energy = -1.0;
        expect_stop(s, energy, Status::error_kinetic_energy, "kinetic_energy");
        s.kinetic_energy = 0.0;  // a moving robot without energy: Cauchy-Schwarz
        expect_stop(s, energy, Status::error_kinetic_energy, "kinetic_energy");
        s.kinetic_energy = sc.kinetic_energy * 0.5;  // half of what the links alone carry: too low somewhere?
        const support::Run half = support::run(s, energy);
        // Either the check sees it (an endpoint whose direction needs more than half) or delta is at most what the
        // full energy allows divided by sqrt(1/2): never silently above it.
        if (half.status == Status::ok) {
            EXPECT_LE(half.result.delta, support::run(sc, energy).result.delta * std::sqrt(2.0) * (1 + 1e-12));
        }
    }
    {
        Parameters p = energy;
        p.contact_reaction_time = -0.01;
        expect_stop(sc, p, Status::error_reaction_time, "contact_reaction_time");
        p.contact_reaction_time = std::numeric_limits<double>::quiet_NaN();
        expect_stop(sc, p, Status::error_reaction_time, "contact_reaction_time");
        p.contact_reaction_time = 2.0;
        expect_stop(sc, p, Status::error_reaction_time, "contact_reaction_time");
        p.contact_reaction_time = 0.0;
        p.impact_model = static_cast<ImpactModel>(7);
        expect_stop(sc, p, Status::error_unknown_impact_model, "impact_model");
        p.impact_model = ImpactModel::energy;
        p.contact_reaction = static_cast<ContactReaction>(-1);
        expect_stop(sc, p, Status::error_unknown_impact_model, "contact_reaction");
    }
    {
        Scene s = sc;
        s.stiffness.clear();
        expect_stop(s, impact_parameters(s, Criterion::mixed, ContactReaction::torque_off, 0.01), Status::error_stiffness,
                    "stiffness");
        s = sc;
        s.stiffness[s.point_count() - 1] = 0.0;
        expect_stop(s, impact_parameters(s, Criterion::mixed, ContactReaction::brake, 0.0), Status::error_stiffness,
                    "stiffness");
        s.stiffness[s.point_count() - 1] = std::numeric_limits<double>::infinity();
        expect_stop(s, impact_parameters(s, Criterion::pfl, ContactReaction::brake, 0.0), Status::error_stiffness,
                    "stiffness");
    }
    {
        Scene s = sc;
        s.path_acceleration.clear();
        expect_stop(s, impact_parameters(s, Criterion::mixed, ContactReaction::brake, 0.0),
                    Status::error_path_acceleration, "path_acceleration");
        s = sc;
        s.path_acceleration[0] = -1.0;
        expect_stop(s, impact_parameters(s, Criterion::mixed, ContactReaction::torque_off, 0.01),
                    Status::error_path_acceleration, "path_acceleration");
        // t_r = 0 torque-off reads none of the reaction's inputs
        EXPECT_EQ(support::run(s, energy).status, Status::ok);
    }
    {
        Scene s = sc;
        const Parameters brake = impact_parameters(s, Criterion::mixed, ContactReaction::brake, 0.0);
        s.braking_time = std::numeric_limits<double>::quiet_NaN();
        expect_stop(s, brake, Status::error_braking_time, "braking_time");
        s.braking_time = -0.1;
        expect_stop(s, brake, Status::error_braking_time, "braking_time");
        s.braking_time = 0.0;
        expect_stop(s, brake, Status::error_braking_time, "braking_time");
        // With a reaction time, an instant stop is allowed.
        EXPECT_EQ(support::run(s, impact_parameters(s, Criterion::mixed, ContactReaction::brake, 0.01)).status,
                  Status::ok);
    }
    {
        // Without a reaction time the energy model needs no stiffness, and the brake needs no kinetic energy.
        Scene s = sc;
        s.stiffness.clear();
        EXPECT_EQ(support::run(s, energy).status, Status::ok);
        s = sc;
        s.kinetic_energy = std::numeric_limits<double>::quiet_NaN();
        EXPECT_EQ(support::run(s, impact_parameters(s, Criterion::mixed, ContactReaction::brake, 0.0)).status,
                  Status::ok);
    }
}

// The energy model's torque-off path checks the cloud's c and 1/m_H in the pass that computes its c, and the points
// in the kernel's pass that measures the cloud (no check_human pass when all is well). Whatever is wrong, and
// wherever, it must stop exactly as the checks in their documented order say: the segments, the human (points, then
// c, then 1/m_H, check_human), then the model's own inputs (check_impact). Pruned and unpruned, with and without a
// reaction time, on clouds large enough to be blocked.
TEST(ImpactModels, TorqueOffRejectsTheHumanAsTheChecksInOrder) {
    const double nan = std::numeric_limits<double>::quiet_NaN();
    const double inf = std::numeric_limits<double>::infinity();
    std::size_t compared = 0, stopped = 0;
    for (int case_index = 0; case_index < 24; ++case_index) {
        std::mt19937_64 rng(support::case_seed(961, case_index));
        reference::GeneratorOptions opt;
        opt.max_points = 80;
        opt.human_mass = case_index % 3 != 0;
        Scene sc = reference::random_scene(rng, opt);
        while (sc.point_count() == 0) sc = reference::random_scene(rng, opt);
        reference::add_impact_inputs(sc, rng);
        std::uniform_int_distribution<int> fault_kind(0, 10);
        std::uniform_real_distribution<double> u(0.0, 1.0);
        for (int trial = 0; trial < 12; ++trial) {
            Scene s = sc;
            const std::size_t n = s.point_count();
            // one to three faults: points, c, 1/m_H (NaN, inf, negative), stiffness, kinetic energy
            const int faults = 1 + trial % 3;
            for (int f = 0; f < faults; ++f) {
                const std::size_t i = static_cast<std::size_t>(u(rng) * static_cast<double>(n)) % n;
                const double bad[] = {nan, inf, -inf, -0.5};
                const double value = bad[static_cast<int>(u(rng) * 4.0) % 4];
                switch (fault_kind(rng)) {
                    case 0: case 1: case 2: s.points[3 * i + static_cast<std::size_t>(u(rng) * 3.0) % 3] =
                                                  value == -0.5 ? nan : value; break;
                    case 3: case 4: s.c[i] = value; break;
                    case 5: case 6: if (!s.inv_human_mass.empty()) s.inv_human_mass[i] = value; break;
                    case 7: s.stiffness[i] = value; break;
                    case 8: s.kinetic_energy = value == -0.5 ? -1.0 : value; break;
                    case 9: if (!s.radius.empty()) s.radius[0] = value; break;   // a segment's: checked first
                    default: break;  // no fault this time: the call must go through
                }
            }
            for (const double t_r : {0.0, 0.01})
                for (const bool prune : {true, false})
                    for (const Criterion criterion : {Criterion::mixed, Criterion::pfl}) {
                        Parameters p = impact_parameters(s, criterion, ContactReaction::torque_off, t_r);
                        p.prune = prune;
                        cobotsafe::InputIssue expected = cobotsafe::check_segments(s.segments_view());
                        if (expected.status == Status::ok) expected = cobotsafe::check_human(s.human_view());
                        if (expected.status == Status::ok)
                            expected = cobotsafe::check_impact(s.segments_view(), s.human_view(), p);
                        const support::Run got = support::run(s, p);
                        SCOPED_TRACE(testing::Message() << "case " << case_index << " trial " << trial << " t_r "
                                                        << t_r << " prune " << prune);
                        ++compared;
                        if (expected.status == Status::ok) {
                            EXPECT_EQ(got.status, Status::ok) << cobotsafe::describe(got.result.issue);
                            continue;
                        }
                        ++stopped;
                        EXPECT_EQ(got.status, expected.status) << cobotsafe::describe(got.result.issue);
                        EXPECT_EQ(got.result.delta, 0.0);
                        EXPECT_EQ(std::string(got.result.issue.quantity), std::string(expected.quantity));
                        EXPECT_EQ(got.result.issue.index, expected.index);
                        for (double d : got.segment_delta) EXPECT_EQ(d, 0.0);
                    }
        }
    }
    EXPECT_GT(stopped, compared / 2);   // most trials have a fault
    EXPECT_LT(stopped, compared);       // and some none
}

// A hand-checked case: one segment moving at 1 m/s straight at a point 1e-9 m from its surface, 2E = 4 J
// (m_E = 4 kg), chest-like c = F/sqrt(k) = 140/sqrt(25000) for a clamped contact.
TEST(ImpactModels, OneSegmentByHand) {
    Scene sc;
    sc.stop_time = 0.5;
    sc.min_distance = 0.0;
    sc.a = {0, 0, 0};
    sc.b = {0, 0.2, 0};
    sc.va = {1, 0, 0};
    sc.vb = {1, 0, 0};
    // A point mass of 2 kg carrying the segment: M = I/2 at every s.
    sc.maa = {0.5, 0, 0, 0, 0.5, 0, 0, 0, 0.5};
    sc.mab = sc.maa;
    sc.mbb = sc.maa;
    sc.radius = {0.05};
    sc.kinetic_energy = 2.0;  // [J] a 2 kg body and 1 m/s... and 1 J more elsewhere in the robot
    sc.points = {0.05 + 1e-9, 0.1, 0};
    const double F = 140, k = 25000, c = F / std::sqrt(k);
    sc.c = {c};
    sc.stiffness = {k};
    sc.braking_time = 0.1;
    sc.path_acceleration = {0.0};
    const auto delta = [&](ImpactModel model, ContactReaction reaction, double t_r) {
        Parameters p = sc.parameters(Criterion::mixed);
        p.impact_model = model;
        p.contact_reaction = reaction;
        p.contact_reaction_time = t_r;
        const support::Run got = support::run(sc, p);
        EXPECT_EQ(got.status, Status::ok);
        return got.result.delta;
    };
    const double tiny = 1e-9 / 0.5;  // [m/s] d / T_s of the 1 nm gap
    // Two-body: v <= c sqrt(1/m_R) with m_R = 2 kg.
    EXPECT_NEAR(delta(ImpactModel::two_body, ContactReaction::torque_off, 0), c / std::sqrt(2.0) + tiny, 1e-12);
    // Energy: the robot's 2 J at delta = 1 must not exceed F^2/(2k): delta = c / sqrt(2E) = c / 2.
    EXPECT_NEAR(delta(ImpactModel::energy, ContactReaction::torque_off, 0), c / 2.0 + tiny, 1e-12);
    // Torque-off after 10 ms: 2E + V^2 k t_r^2 = 4 + 2.5.
    EXPECT_NEAR(delta(ImpactModel::energy, ContactReaction::torque_off, 0.01), c / std::sqrt(6.5) + tiny, 1e-12);
    // Brake after 10 ms over delta * 0.1 s: v (0.01 + 0.05 v) = F/k (v = delta at 1 m/s, the segment's speed).
    const double Fk = F / k, v = (-0.01 + std::sqrt(0.01 * 0.01 + 4 * 0.05 * Fk)) / (2 * 0.05);
    EXPECT_NEAR(delta(ImpactModel::energy, ContactReaction::brake, 0.01), v, 1e-4 * v);
    EXPECT_LE(delta(ImpactModel::energy, ContactReaction::brake, 0.01), v + 1e-8);
}

}  // namespace
