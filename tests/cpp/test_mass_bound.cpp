// The certified bounds of the reflected inverse mass min_s lambda_min(M(s)) (docs/design.md §6) against
// dense sampling with Jacobi eigenvalues (reference.hpp). The one test file that reaches into the kernel's
// internals (src/core/segment.hpp): these bounds are numerical building blocks whose hard cases (a flat
// smallest eigenvalue, one random case in thousands) the whole-kernel comparisons reach too rarely.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "linalg.hpp"
#include "reference.hpp"
#include "segment.hpp"

namespace {

using reference::Mat3;
using reference::Scene;

constexpr double eps = 2.220446049250313e-16;

// Q0, Q1, Q2 (packed) of segment k of a scene.
struct MassPolynomial {
    double Q0[6], Q1[6], Q2[6];
};

MassPolynomial mass_polynomial_of(const Scene& sc, std::size_t k) {
    const cobotsafe::SegmentsView view = sc.segments_view();
    MassPolynomial m;
    cobotsafe::detail::mass_polynomial(view, k, m.Q0, m.Q1, m.Q2);
    return m;
}

double matrix_scale(const Mat3& m) { return std::abs(m[0]) + std::abs(m[4]) + std::abs(m[8]); }

// Smallest sampled lambda_min(M(s)) over [s0, s1] (at or above the true minimum, up to Jacobi's rounding).
double sampled_min(const Scene& sc, std::size_t k, double s0, double s1, int grid) {
    double best = reference::inf;
    for (int j = 0; j < grid; ++j) {
        const double s = (j == grid - 1) ? s1 : s0 + (s1 - s0) * j / (grid - 1);
        best = std::min(best, reference::lambda_min_jacobi(reference::inverse_mass(sc, k, s)));
    }
    return best;
}

// A scene of one link driven by nv joints (1-3 joints give rank-deficient, often singular, M(s)).
Scene random_link_scene(std::mt19937_64& rng, int nv) {
    std::uniform_real_distribution<double> u(-0.5, 0.5);
    const reference::Vec3 a = {u(rng), u(rng), u(rng)}, b = {u(rng), u(rng), u(rng)};
    const reference::Link link = reference::random_link(rng, reference::sub(b, a), nv, 1.0);
    Scene sc;
    reference::append_segment(sc, link, a, b, 0.0, false);
    return sc;
}

TEST(MassBound, SecondOrderPieceBoundNeverAboveTheSampledMinimum) {
    std::mt19937_64 rng(20261216);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    int informative = 0, trials = 3000;
    for (int trial = 0; trial < trials; ++trial) {
        const Scene sc = random_link_scene(rng, 1 + static_cast<int>(u(rng) * 7));
        const MassPolynomial m = mass_polynomial_of(sc, 0);
        const double width = std::exp(std::log(1e-5) + u(rng) * (std::log(0.5) - std::log(1e-5)));
        const double s0 = u(rng) * (1.0 - width), s1 = s0 + width;
        const double bound = cobotsafe::detail::reflected_inverse_mass_second_order(m.Q0, m.Q1, m.Q2, s0, s1);
        if (bound == -reference::inf) continue;
        ++informative;
        const double sampled = sampled_min(sc, 0, s0, s1, 201);
        const double slack = 8.0 * eps * matrix_scale(reference::inverse_mass(sc, 0, s0));  // Jacobi's rounding
        ASSERT_LE(bound, sampled + slack) << "trial " << trial << " piece [" << s0 << ", " << s1 << "]";
    }
    // The test must exercise the bound: most narrow pieces of a regular M(s) give one.
    EXPECT_GT(informative, trials / 4);
}

// The link of a random case (seed 2163235149, index 534 of tests/python) whose lambda_min(M(s)) is flat to
// 5e-5 (s - s*)^2 about s* = 0.664 while v^T Q2 v = 0.11 along its eigenvector: the tangent pieces alone
// spent their 300 splits and stopped 1.7e-3 below the minimum.
TEST(MassBound, RefinedBoundIsTightOnAFlatMinimum) {
    Scene sc;
    sc.a = {0.2550572379559247, -0.2731974815966541, -0.1092700014486992};
    sc.b = {-0.020426281368744803, -0.30860439202223267, -0.3837323841794693};
    sc.va = {1.1697515215601386, 0.5102296354820776, 1.0913069946792402};
    sc.vb = {1.4830803487562338, 0.07647537250266363, 0.8327687244076715};
    sc.maa = {0.2519351340358008,  -0.44256637772868324, 0.5257261864771899, -0.44256637772868324, 1.1801507628393435,
              -1.1395439525362514, 0.5257261864771899,   -1.1395439525362514, 1.2130835814078267};
    sc.mab = {0.157022695697198,    -0.44773499275008133, 0.6216585214235013, -0.16296013778217058, 1.1185815793494909,
              -1.4122477587777869, 0.2673177419853672,   -1.1122045830829068, 1.468926529384326};
    sc.mbb = {0.12977040733755424, -0.18567965507545217, 0.2976023446984265, -0.18567965507545217, 1.0698621844556087,
              -1.3689498708280365, 0.2976023446984265,   -1.3689498708280365, 1.7886027294883442};
    const MassPolynomial m = mass_polynomial_of(sc, 0);
    const double refined = cobotsafe::detail::reflected_inverse_mass_refined(m.Q0, m.Q1, m.Q2);
    const reference::Minimum sampled = reference::sampled_minimum(
        [&](double s) { return reference::lambda_min_jacobi(reference::inverse_mass(sc, 0, s)); }, 20001);
    EXPECT_NEAR(sampled.s, 0.6643, 1e-3);
    EXPECT_LE(refined, sampled.value * (1.0 + 1e-12));
    EXPECT_GE(refined, sampled.value * (1.0 - 1e-7)) << "refined " << refined << ", sampled " << sampled.value;
}

TEST(MassBound, RefinedBoundIsTightOnRandomLinks) {
    std::mt19937_64 rng(7);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    for (int trial = 0; trial < 400; ++trial) {
        const Scene sc = random_link_scene(rng, 4 + static_cast<int>(u(rng) * 4));  // regular M(s)
        const MassPolynomial m = mass_polynomial_of(sc, 0);
        const double refined = cobotsafe::detail::reflected_inverse_mass_refined(m.Q0, m.Q1, m.Q2);
        const reference::Minimum sampled = reference::sampled_minimum(
            [&](double s) { return reference::lambda_min_jacobi(reference::inverse_mass(sc, 0, s)); });
        const double scale = matrix_scale(reference::inverse_mass(sc, 0, sampled.s));
        ASSERT_LE(refined, sampled.value + 8.0 * eps * scale) << "trial " << trial;
        ASSERT_GE(refined, sampled.value * (1.0 - 1e-7) - 8e-15 * scale) << "trial " << trial;
    }
}

// The 3 x 3 eigenvalue bound under the tangent pieces: Newton on the characteristic polynomial from below
// (linalg.hpp) against cyclic Jacobi, on random PSD matrices spread over eight decades of scale, nearly singular
// ones, and ones with a double or triple smallest eigenvalue (where Newton is only linear and hands over to
// the closed form). The estimate is within 1e-12 of the matrix scale for distinct eigenvalues (the closed form
// itself is off by up to ~1e-13) and no worse than twice the closed form's error elsewhere, and the certified bound is never above Jacobi's value beyond
// rounding.
TEST(MassBound, SmallestEigenvalueFromBelow) {
    std::mt19937_64 rng(11);
    std::normal_distribution<double> n(0.0, 1.0);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    for (int trial = 0; trial < 20000; ++trial) {
        // S = R diag(l) R^T with R a random rotation (Gram-Schmidt) and l chosen by kind.
        double R[3][3];
        for (auto& row : R)
            for (double& x : row) x = n(rng);
        for (int i = 0; i < 3; ++i) {
            for (int j = 0; j < i; ++j) {
                const double d = R[i][0] * R[j][0] + R[i][1] * R[j][1] + R[i][2] * R[j][2];
                for (int k = 0; k < 3; ++k) R[i][k] -= d * R[j][k];
            }
            const double len = std::sqrt(R[i][0] * R[i][0] + R[i][1] * R[i][1] + R[i][2] * R[i][2]);
            for (int k = 0; k < 3; ++k) R[i][k] /= len;
        }
        const double scale = std::pow(10.0, -4.0 + 8.0 * u(rng));
        double l[3] = {u(rng), u(rng), u(rng)};
        switch (trial % 4) {
            case 1: l[0] = 1e-9 * u(rng); break;          // nearly singular
            case 2: l[1] = l[0]; break;                   // a double eigenvalue (maybe the smallest)
            case 3: l[1] = l[2] = l[0] * (1.0 + 1e-9 * u(rng)); break;  // nearly triple
            default: break;
        }
        Mat3 M{};
        for (int i = 0; i < 3; ++i)
            for (int j = 0; j < 3; ++j)
                for (int k = 0; k < 3; ++k) M[3 * i + j] += scale * l[k] * R[k][i] * R[k][j];
        const double packed[6] = {M[0], M[4], M[8], 0.5 * (M[1] + M[3]), 0.5 * (M[2] + M[6]), 0.5 * (M[5] + M[7])};
        const double jacobi = reference::lambda_min_jacobi(M);
        const double size = matrix_scale(M);
        // Next to a repeated eigenvalue f = det(S - x I) is flat, so its rounding moves any root of it by
        // ~sqrt(eps): there the trigonometric closed form is off as much, and the estimate may be as far.
        const double closed = cobotsafe::detail::lambda_min_estimate(packed);
        const double allowed = 1e-13 * size + 2.0 * std::abs(closed - jacobi);
        const double estimate = cobotsafe::detail::lambda_min_from_below(packed);
        ASSERT_NEAR(estimate, jacobi, allowed) << "trial " << trial << " closed form " << closed;
        if (trial % 4 == 0) {  // distinct eigenvalues of one scale
            ASSERT_NEAR(estimate, jacobi, 1e-12 * size) << "trial " << trial << " closed form " << closed;
        }
        const double bound = cobotsafe::detail::lambda_min_lower_bound(packed);
        ASSERT_LE(bound, jacobi + 8.0 * eps * size) << "trial " << trial;
        ASSERT_GE(bound, jacobi - allowed - 1e-12 * size) << "trial " << trial;
    }
}

}  // namespace
