// The validation's fast PSD path (linalg.hpp: definite_ldlt3, ldlt3_psd_within, schur_psd6), which accepts the
// clearly positive (semi-)definite mass blocks without the pivoted test: on random blocks across the boundary,
// every fast accept is a matrix whose smallest eigenvalue (cyclic Jacobi, an independent computation) is within
// the tolerance, and the pivoted test, which decides everything the fast path does not accept, accepts it too.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "cobotsafe/scale.hpp"
#include "linalg.hpp"
#include "support.hpp"

namespace {

using cobotsafe::psd_tolerance;
namespace detail = cobotsafe::detail;

constexpr double eps = 2.220446049250313e-16;

// A random rotation of R^n (Gram-Schmidt of a Gaussian matrix), row-major n x n.
void random_rotation(std::mt19937_64& rng, int n, double* R) {
    std::normal_distribution<double> g(0.0, 1.0);
    for (int i = 0; i < n * n; ++i) R[i] = g(rng);
    for (int i = 0; i < n; ++i) {
        for (int j = 0; j < i; ++j) {
            double d = 0.0;
            for (int k = 0; k < n; ++k) d += R[i * n + k] * R[j * n + k];
            for (int k = 0; k < n; ++k) R[i * n + k] -= d * R[j * n + k];
        }
        double len = 0.0;
        for (int k = 0; k < n; ++k) len += R[i * n + k] * R[i * n + k];
        for (int k = 0; k < n; ++k) R[i * n + k] /= std::sqrt(len);
    }
}

// M = R^T diag(l) R, exactly symmetric (upper triangle mirrored).
void from_eigen(int n, const double* R, const double* l, double* M) {
    for (int i = 0; i < n; ++i)
        for (int j = i; j < n; ++j) {
            double v = 0.0;
            for (int k = 0; k < n; ++k) v += R[k * n + i] * l[k] * R[k * n + j];
            M[i * n + j] = M[j * n + i] = v;
        }
}

double trace(int n, const double* M) {
    double t = 0.0;
    for (int i = 0; i < n; ++i) t += M[i * n + i];
    return t;
}

// The pivoted test, as check_psd runs it, on a copy.
bool pivoted_accepts(int n, const double* M, double tol) {
    double work[36], worst;
    std::copy(M, M + n * n, work);
    return n == 3 ? detail::psd_within<3>(work, tol, &worst) : detail::psd_within<6>(work, tol, &worst);
}

// Eigenvalues by kind: positive definite over 8 decades of conditioning, rank 2 and 1, and indefinite with the
// smallest eigenvalue -f tol, f log-uniform in [1e-4, 1e4] (so on both sides of the tolerance).
void random_spectrum(std::mt19937_64& rng, int n, int kind, double* l) {
    std::uniform_real_distribution<double> u(0.0, 1.0);
    const double scale = std::pow(10.0, -4.0 + 6.0 * u(rng));
    for (int i = 0; i < n; ++i) l[i] = scale * (0.1 + u(rng));
    switch (kind) {
        case 0: break;
        case 1: l[0] = scale * std::pow(10.0, -8.0 * u(rng)); break;
        case 2: l[0] = 0.0; break;
        case 3: l[0] = l[1] = 0.0; break;
        default: {
            double t = 0.0;
            for (int i = 1; i < n; ++i) t += l[i];
            l[0] = -std::pow(10.0, -4.0 + 8.0 * u(rng)) * psd_tolerance * t;
        }
    }
}

TEST(PsdFast, ThreeByThreeAcceptsOnlyWithinTolerance) {
    std::mt19937_64 rng(support::case_seed(950, 0));
    int definite = 0, semidefinite = 0, accepted_negative = 0, declined = 0;
    const int trials = 40000;
    for (int trial = 0; trial < trials; ++trial) {
        double R[9], l[3], M[9];
        random_rotation(rng, 3, R);
        random_spectrum(rng, 3, trial % 5, l);
        from_eigen(3, R, l, M);
        const double tr = trace(3, M), tol = psd_tolerance * std::max(tr, 0.0);
        const double lambda = detail::jacobi_lambda_min(M, 3);
        detail::Ldlt3 f;
        const bool pd = detail::definite_ldlt3(M, &f);
        const bool fast = detail::ldlt3_psd_within(f, tol);
        SCOPED_TRACE(testing::Message() << "trial " << trial << " lambda_min " << lambda << " tol " << tol);
        if (pd) {
            ++definite;
            ASSERT_TRUE(fast);
            ASSERT_GE(lambda, -64.0 * eps * tr);  // rounding of the factorisation and of Jacobi
        }
        if (fast) {
            semidefinite += pd ? 0 : 1;
            accepted_negative += lambda < 0.0 ? 1 : 0;
            ASSERT_TRUE(pivoted_accepts(3, M, tol));
            ASSERT_GE(lambda, -tol * (1.0 + 1e-6) - 64.0 * eps * tr);
        } else {
            ++declined;
        }
    }
    // Each outcome occurs (the test would pass vacuously otherwise).
    EXPECT_GT(definite, trials / 4);
    EXPECT_GT(semidefinite, 100);
    EXPECT_GT(accepted_negative, 100);
    EXPECT_GT(declined, trials / 10);
    std::printf("  3x3: %d definite, %d more within tolerance (%d with lambda_min < 0), %d to the pivoted test\n",
                definite, semidefinite, accepted_negative, declined);
}

// M6 of a rigid segment: J_b = J_a - [r_ba]x J_w for random J_a, J_w (3 x dof) and a random SPD B^-1, so that
// M6 [r_ba; -r_ba] = 0; then indefinite by -alpha trace(M6) v v^T for a random unit v, alpha log-uniform in
// [1e-14, 1e-4], on four trials in five.
void random_rigid_m6(std::mt19937_64& rng, int trial, double* M6) {
    std::normal_distribution<double> g(0.0, 1.0);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    const int dof = 1 + trial % 7;  // a link near the base has a rank-deficient J_a
    double Ja[3][7], Jw[3][7], Jb[3][7], r[3];
    for (int i = 0; i < 3; ++i) {
        r[i] = 0.3 * g(rng);
        for (int k = 0; k < dof; ++k) Ja[i][k] = g(rng), Jw[i][k] = g(rng);
    }
    if (trial % 3 == 1) {  // a at the base's reach: J_a of rank 2 (its rows normal to a random n), J_b still regular
        double n[3] = {g(rng), g(rng), g(rng)};
        const double len = std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
        for (double& x : n) x /= len;
        for (int k = 0; k < dof; ++k) {
            const double d = n[0] * Ja[0][k] + n[1] * Ja[1][k] + n[2] * Ja[2][k];
            for (int i = 0; i < 3; ++i) Ja[i][k] -= d * n[i];
        }
    }
    for (int k = 0; k < dof; ++k) {  // J_b = J_a - r x J_w (column by column)
        Jb[0][k] = Ja[0][k] - (r[1] * Jw[2][k] - r[2] * Jw[1][k]);
        Jb[1][k] = Ja[1][k] - (r[2] * Jw[0][k] - r[0] * Jw[2][k]);
        Jb[2][k] = Ja[2][k] - (r[0] * Jw[1][k] - r[1] * Jw[0][k]);
    }
    double R[49], l[7], Binv[49];
    random_rotation(rng, dof, R);
    for (int k = 0; k < dof; ++k) l[k] = std::pow(10.0, -3.0 * u(rng));
    from_eigen(dof, R, l, Binv);
    const auto row = [&](int i, int k) { return i < 3 ? Ja[i][k] : Jb[i - 3][k]; };
    for (int i = 0; i < 6; ++i)
        for (int j = i; j < 6; ++j) {
            double v = 0.0;
            for (int p = 0; p < dof; ++p)
                for (int q = 0; q < dof; ++q) v += row(i, p) * Binv[p * dof + q] * row(j, q);
            M6[i * 6 + j] = M6[j * 6 + i] = v;
        }
    if (trial % 5 == 0) return;
    double v[6], len = 0.0;
    for (double& x : v) x = g(rng), len += x * x;
    const double shift = std::pow(10.0, -14.0 + 10.0 * u(rng)) * trace(6, M6);
    for (int i = 0; i < 6; ++i)
        for (int j = 0; j < 6; ++j) M6[i * 6 + j] -= shift * v[i] * v[j] / len;
}

TEST(PsdFast, SchurComplementAcceptsOnlyWithinTolerance) {
    std::mt19937_64 rng(support::case_seed(951, 0));
    int accepted = 0, accepted_swapped = 0, accepted_negative = 0, declined = 0, rigid_accepted = 0;
    int beyond_tol = 0;  // accepted here, rejected by the pivoted test (its remainder rule is stricter)
    const int trials = 40000;
    for (int trial = 0; trial < trials; ++trial) {
        double M6[36];
        random_rigid_m6(rng, trial, M6);
        double maa[9], mab[9], mbb[9];
        for (int i = 0; i < 3; ++i)
            for (int j = 0; j < 3; ++j) {
                maa[3 * i + j] = M6[i * 6 + j];
                mab[3 * i + j] = M6[i * 6 + j + 3];
                mbb[3 * i + j] = M6[(i + 3) * 6 + j + 3];
            }
        const double tr = trace(6, M6), tol = psd_tolerance * std::max(tr, 0.0);
        detail::Ldlt3 fa, fb;
        const bool a_definite = detail::definite_ldlt3(maa, &fa), b_definite = detail::definite_ldlt3(mbb, &fb);
        // validate.cpp's order: about maa where it is definite, else about mbb.
        const bool swapped = !a_definite && b_definite;
        const bool fast = a_definite ? detail::schur_psd6(fa, mab, mbb, tr, tol)
                                     : b_definite && detail::schur_psd6(fb, mab, maa, tr, tol, true);
        if (!fast) {
            ++declined;
            continue;
        }
        const double lambda = detail::jacobi_lambda_min(M6, 6);
        SCOPED_TRACE(testing::Message() << "trial " << trial << " lambda_min " << lambda << " tol " << tol);
        ++accepted;
        accepted_swapped += swapped ? 1 : 0;
        accepted_negative += lambda < 0.0 ? 1 : 0;
        rigid_accepted += trial % 5 == 0 ? 1 : 0;
        ASSERT_GE(lambda, -tol * (1.0 + 1e-6) - 1e-13 * tr);
        beyond_tol += pivoted_accepts(6, M6, tol) ? 0 : 1;
    }
    EXPECT_EQ(beyond_tol, 0);  // nothing the validation rejected before is accepted now (on these draws)
    EXPECT_GT(rigid_accepted, trials / 20);  // most exactly rigid ones with a regular block
    EXPECT_GT(accepted_swapped, 100);
    EXPECT_GT(accepted_negative, 1000);
    EXPECT_GT(declined, trials / 10);
    std::printf("  6x6: %d accepted (%d about mbb, %d with lambda_min < 0, %d exactly rigid; %d that the pivoted test "
                "would have rejected), %d to the pivoted test\n", accepted, accepted_swapped, accepted_negative,
                rigid_accepted, beyond_tol, declined);
}

}  // namespace
