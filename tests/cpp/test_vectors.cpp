// The shared brute-force test vectors (tests/data/kernel.json, a copy of ../shared/testvectors): computed
// outside the project, so they check the kernel and this suite's own reference against a third party.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "cobotsafe/cobotsafe.hpp"
#include "reference.hpp"
#include "support.hpp"

#ifndef COBOTSAFE_TESTVECTORS
#error "COBOTSAFE_TESTVECTORS must name tests/data/kernel.json"
#endif

namespace {

using cobotsafe::Criterion;
using cobotsafe::Solver;
using cobotsafe::Status;
using nlohmann::json;

struct Vector {
    std::size_t index;
    Criterion criterion;
    reference::Scene scene;
    double delta;
    int segment, point;
    double s;
};

// Appends the numbers of a nested JSON array (any depth), in row-major order.
void flatten(const json& j, std::vector<double>& out) {
    if (j.is_array())
        for (const json& x : j) flatten(x, out);
    else
        out.push_back(j.get<double>());
}

std::vector<Vector> load() {
    std::ifstream in(COBOTSAFE_TESTVECTORS);
    if (!in) throw std::runtime_error(std::string("cannot open ") + COBOTSAFE_TESTVECTORS);
    const json doc = json::parse(in);
    std::vector<Vector> out;
    for (const json& c : doc.at("cases")) {
        Vector v;
        v.index = out.size();
        const std::string crit = c.at("criterion").get<std::string>();
        v.criterion = crit == "mixed" ? Criterion::mixed : crit == "ssm" ? Criterion::ssm : Criterion::pfl;
        if (crit != "mixed" && crit != "ssm" && crit != "pfl") throw std::runtime_error("unknown criterion " + crit);
        reference::Scene& sc = v.scene;
        sc.stop_time = c.at("stop_time").get<double>();
        sc.min_distance = c.at("min_distance").get<double>();
        const json& seg = c.at("segments");
        flatten(seg.at("a"), sc.a);
        flatten(seg.at("b"), sc.b);
        flatten(seg.at("va"), sc.va);
        flatten(seg.at("vb"), sc.vb);
        flatten(seg.at("maa"), sc.maa);
        flatten(seg.at("mab"), sc.mab);
        flatten(seg.at("mbb"), sc.mbb);
        if (seg.contains("radius") && !seg.at("radius").is_null()) flatten(seg.at("radius"), sc.radius);
        flatten(c.at("points"), sc.points);
        flatten(c.at("c"), sc.c);
        if (c.contains("inv_human_mass") && !c.at("inv_human_mass").is_null())
            flatten(c.at("inv_human_mass"), sc.inv_human_mass);
        const json& e = c.at("expected");
        v.delta = e.at("delta").get<double>();
        v.segment = e.at("segment").get<int>();
        v.point = e.at("point").get<int>();
        v.s = e.at("s").is_null() ? 0.0 : e.at("s").get<double>();
        out.push_back(std::move(v));
    }
    return out;
}

const std::vector<Vector>& vectors() {
    static const std::vector<Vector> all = load();
    return all;
}

// The file is the one documented: 240 cases, every pair beyond min_distance.
TEST(TestVectors, FileIsComplete) {
    ASSERT_EQ(vectors().size(), 240u);
    for (const Vector& v : vectors()) {
        ASSERT_EQ(v.scene.a.size() % 3, 0u);
        ASSERT_EQ(v.scene.maa.size(), 3 * v.scene.a.size());
        ASSERT_EQ(v.scene.points.size(), 3 * v.scene.c.size());
    }
}

// The exact solver reproduces delta to 1e-9 relative and names the same limiting pair; at the s it
// reports, the ratio of the definition equals delta.
TEST(TestVectors, ExactSolver) {
    for (const Vector& v : vectors()) {
        SCOPED_TRACE(testing::Message() << "vector " << v.index << " (" << support::name(v.criterion) << ")");
        const support::Run got = support::run(v.scene, v.scene.parameters(v.criterion));
        ASSERT_EQ(got.status, Status::ok);
        EXPECT_NEAR(got.result.delta, v.delta, 1e-9 * v.delta);
        EXPECT_EQ(got.result.limiting.segment, v.segment);
        EXPECT_EQ(got.result.limiting.point, v.point);
        if (v.segment >= 0 && got.result.limiting.segment == v.segment && got.result.limiting.point == v.point) {
            const double c = v.criterion == Criterion::ssm ? 0.0 : v.scene.c[v.point];
            const double at_s = reference::mixed_ratio(v.scene, v.segment, v.point, got.result.limiting.s, c);
            EXPECT_NEAR(at_s, v.delta, 1e-9 * v.delta) << "s = " << got.result.limiting.s << ", vectors' s = " << v.s;
        }
    }
}

// Algorithm 1 (verified) is never above the brute-force delta, for every k_max tried.
TEST(TestVectors, PaperSolverNeverAbove) {
    for (const Vector& v : vectors())
        for (const int k_max : {1, 3, 10, 64}) {
            SCOPED_TRACE(testing::Message() << "vector " << v.index << " k_max " << k_max);
            cobotsafe::Parameters params = v.scene.parameters(v.criterion);
            params.solver = Solver::paper;
            params.paper_max_iterations = k_max;
            const support::Run got = support::run(v.scene, params);
            ASSERT_EQ(got.status, Status::ok);
            EXPECT_GE(got.result.delta, 0.0);
            EXPECT_LE(got.result.delta, v.delta * (1.0 + 1e-12));
        }
}

// This suite's reference agrees with the independently computed vectors, so it can be trusted on the
// random cases of test_kernel.cpp.
TEST(TestVectors, ReferenceAgrees) {
    for (const Vector& v : vectors()) {
        SCOPED_TRACE(testing::Message() << "vector " << v.index);
        const reference::Solution ref = reference::solve(v.scene, v.criterion);
        EXPECT_NEAR(ref.delta, v.delta, 1e-9 * v.delta);
    }
}

}  // namespace
