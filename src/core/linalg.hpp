// Small fixed-size linear algebra for the kernel: 3-vectors, packed symmetric 3x3 matrices,
// eigenvalue bounds and a tolerant positive semi-definiteness test. Allocation-free.
#pragma once

#include <algorithm>
#include <cmath>

namespace cobotsafe::detail {

inline double dot3(const double* x, const double* y) { return x[0] * y[0] + x[1] * y[1] + x[2] * y[2]; }
inline double norm3(const double* x) { return std::sqrt(dot3(x, x)); }
inline void sub3(const double* x, const double* y, double* out) {
    out[0] = x[0] - y[0];
    out[1] = x[1] - y[1];
    out[2] = x[2] - y[2];
}

// Row-major 3x3 times vector.
inline void matvec3(const double* m, const double* x, double* out) {
    out[0] = m[0] * x[0] + m[1] * x[1] + m[2] * x[2];
    out[1] = m[3] * x[0] + m[4] * x[1] + m[5] * x[2];
    out[2] = m[6] * x[0] + m[7] * x[1] + m[8] * x[2];
}
// Row-major 3x3 transposed times vector.
inline void matTvec3(const double* m, const double* x, double* out) {
    out[0] = m[0] * x[0] + m[3] * x[1] + m[6] * x[2];
    out[1] = m[1] * x[0] + m[4] * x[1] + m[7] * x[2];
    out[2] = m[2] * x[0] + m[5] * x[1] + m[8] * x[2];
}

// Packed symmetric 3x3: {xx, yy, zz, xy, xz, yz}.
using Sym3 = double[6];

// Symmetric part of a row-major 3x3, packed.
inline void pack_sym(const double* m, double* out) {
    out[0] = m[0];
    out[1] = m[4];
    out[2] = m[8];
    out[3] = 0.5 * (m[1] + m[3]);
    out[4] = 0.5 * (m[2] + m[6]);
    out[5] = 0.5 * (m[5] + m[7]);
}

// x^T S x for packed symmetric S.
inline double quad_form(const double* s, const double* x) {
    return s[0] * x[0] * x[0] + s[1] * x[1] * x[1] + s[2] * x[2] * x[2] +
           2.0 * (s[3] * x[0] * x[1] + s[4] * x[0] * x[2] + s[5] * x[1] * x[2]);
}

// Whether packed symmetric S - shift*I is positive semi-definite (LDL^T with exact zero handling).
inline bool psd_after_shift(const double* s, double shift) {
    const double a00 = s[0] - shift, a11 = s[1] - shift, a22 = s[2] - shift;
    const double a01 = s[3], a02 = s[4], a12 = s[5];
    if (a00 < 0.0) return false;
    if (a00 == 0.0) {  // then the first row must vanish, and the 2x2 block must be PSD
        if (a01 != 0.0 || a02 != 0.0) return false;
        return a11 >= 0.0 && a22 >= 0.0 && a11 * a22 - a12 * a12 >= 0.0;
    }
    const double b11 = a11 - a01 * a01 / a00;
    const double b12 = a12 - a01 * a02 / a00;
    const double b22 = a22 - a02 * a02 / a00;
    return b11 >= 0.0 && b22 >= 0.0 && b11 * b22 - b12 * b12 >= 0.0;
}

// S = q I + D with D deviatoric (trace 0): q = tr/3, p^2 = |D|_F^2 / 6, and p1 the squared off-diagonal; every
// eigenvalue of S lies in [q - 2p, q + 2p].
struct Deviatoric {
    double p1, q, d0, d1, d2, p;
};

inline Deviatoric deviatoric(const double* s) {
    Deviatoric v;
    v.p1 = s[3] * s[3] + s[4] * s[4] + s[5] * s[5];
    v.q = (s[0] + s[1] + s[2]) / 3.0;
    v.d0 = s[0] - v.q, v.d1 = s[1] - v.q, v.d2 = s[2] - v.q;
    v.p = std::sqrt((v.d0 * v.d0 + v.d1 * v.d1 + v.d2 * v.d2 + 2.0 * v.p1) / 6.0);
    return v;
}

// Smallest eigenvalue of packed symmetric S by the trigonometric closed form (may be off by rounding).
inline double lambda_min_estimate(const double* s) {
    const Deviatoric v = deviatoric(s);
    if (v.p1 == 0.0) return std::min({s[0], s[1], s[2]});
    const double p = v.p;
    if (p == 0.0) return v.q;
    const double b00 = v.d0 / p, b11 = v.d1 / p, b22 = v.d2 / p, b01 = s[3] / p, b02 = s[4] / p, b12 = s[5] / p;
    const double det = b00 * (b11 * b22 - b12 * b12) - b01 * (b01 * b22 - b12 * b02) + b02 * (b01 * b12 - b11 * b02);
    const double r = std::clamp(0.5 * det, -1.0, 1.0);
    const double phi = std::acos(r) / 3.0;
    return v.q + 2.0 * p * std::cos(phi + 2.0943951023931954923);  // 2*pi/3
}

// Smallest eigenvalue of packed symmetric S from below, without trigonometry where it can: Newton on the
// characteristic polynomial f(x) = det(S - x I) from x = q - 2p, below every eigenvalue. f is convex left of its
// inflection point q = tr/3 >= lambda_min, and positive left of lambda_min, so the iterates rise monotonically
// to it. Next to a double smallest eigenvalue Newton is only linear: after 12 steps the closed form is used.
inline double lambda_min_from_below(const double* s) {
    const Deviatoric v = deviatoric(s);
    if (v.p1 == 0.0) return std::min({s[0], s[1], s[2]});
    const double p = v.p, d0 = v.d0, d1 = v.d1, d2 = v.d2;
    // f(q + y) = -y^3 + 3 p^2 y + det(S - q I) in y = x - q (the deviatoric form), f' = -3 y^2 + 3 p^2.
    const double det = d0 * (d1 * d2 - s[5] * s[5]) - s[3] * (s[3] * d2 - s[5] * s[4]) + s[4] * (s[3] * s[5] - d1 * s[4]);
    double y = -2.0 * p;
    for (int it = 0; it < 12; ++it) {
        const double f = (3.0 * p * p - y * y) * y + det;
        const double df = 3.0 * (p * p - y * y);  // < 0 left of -p: the smallest root lies in [-2p, -p]
        if (!(f > 0.0) || !(df < 0.0)) return v.q + y;  // at the root to rounding
        const double step = -f / df;
        y += step;
        if (step <= 1e-12 * p) return v.q + y;
    }
    return lambda_min_estimate(s);
}

// A lower bound of the smallest eigenvalue (certified up to the rounding of the LDL^T test): the
// estimate, lowered until S - bound*I passes the PSD test, so error in the estimate (up to
// ~sqrt(eps) for nearly repeated eigenvalues) can only make the bound smaller.
inline double lambda_min_lower_bound(const double* s) {
    const double scale = std::abs(s[0]) + std::abs(s[1]) + std::abs(s[2]) + 1e-300;
    double margin = 8.0 * 2.220446049250313e-16 * scale;  // a few ulps of the matrix scale to start
    const double estimate = lambda_min_from_below(s);
    for (int attempt = 0; attempt < 60; ++attempt) {
        const double bound = estimate - margin;
        if (psd_after_shift(s, bound)) return bound;
        margin *= 4.0;
    }
    // The shift reached many times the matrix scale: a Gershgorin bound is always valid.
    return std::min({s[0] - std::abs(s[3]) - std::abs(s[4]), s[1] - std::abs(s[3]) - std::abs(s[5]),
                     s[2] - std::abs(s[4]) - std::abs(s[5])});
}

// Tolerant PSD test of a symmetric n x n matrix (row-major, modified in place): Cholesky with diagonal
// pivoting; a pivot below -tol fails, a remainder whose entries are all within tol passes. Returns the most
// negative pivot seen (>= -tol when PSD within tolerance). The pivot's row and column are swapped into place in
// the trailing block (the part still read), so the loops have fixed bounds the compiler unrolls for n = 3 and 6:
// the same operations on the same values as through a permutation of indices, which ran at half the speed.
template <int n>
inline bool psd_within(double* m, double tol, double* worst_pivot) {
    *worst_pivot = 0.0;
    for (int k = 0; k < n; ++k) {
        int best = k;
        for (int j = k + 1; j < n; ++j)
            if (m[j * n + j] > m[best * n + best]) best = j;
        if (best != k) {
            for (int j = k; j < n; ++j) std::swap(m[k * n + j], m[best * n + j]);
            for (int i = k; i < n; ++i) std::swap(m[i * n + k], m[i * n + best]);
        }
        const double pivot = m[k * n + k];
        if (pivot <= tol) {
            // Remaining block: every diagonal is <= tol. It is PSD within tolerance only if it is small.
            for (int i = k; i < n; ++i)
                for (int j = k; j < n; ++j) {
                    const double v = m[i * n + j];
                    if (i == j) *worst_pivot = std::min(*worst_pivot, v);
                    if (std::abs(v) > tol) {
                        if (i != j) *worst_pivot = std::min(*worst_pivot, -std::abs(v));
                        return false;
                    }
                }
            return true;
        }
        for (int i = k + 1; i < n; ++i) {
            const double f = m[i * n + k] / pivot;
            for (int j = k + 1; j < n; ++j) m[i * n + j] -= f * m[k * n + j];
        }
    }
    return true;
}

// The validation's fast path (validate.cpp): matrices that are clearly positive definite are accepted without
// psd_within's pivot searches, swaps and tolerance tests, and everything else goes to psd_within as before.
//
// LDL^T of a symmetric 3x3 (row-major, symmetrised) without pivoting. Where every pivot comes out positive the
// computed factors are exact for M + E with |E_ij| <= gamma_4 sqrt(m_ii m_jj) (the backward error of Cholesky,
// whose rows of L D^(1/2) have norms sqrt(m_ii)), so lambda_min(M) >= -4 gamma_4 trace(M) ~ -2e-15 trace(M): PSD
// within any tolerance the validation uses. False where it cannot tell so.
struct Ldlt3 {
    double l10, l20, l21;  // unit lower triangle
    double d0, d1, d2;     // pivots
};

inline bool definite_ldlt3(const double* m, Ldlt3* f) {
    *f = {0.0, 0.0, 0.0, m[0], -1.0, -1.0};  // pivots not reached stay negative
    if (!(f->d0 > 0.0)) return false;
    f->l10 = m[3] / f->d0;
    f->l20 = m[6] / f->d0;
    f->d1 = m[4] - f->l10 * m[3];
    if (!(f->d1 > 0.0)) return false;
    const double e21 = m[7] - f->l20 * m[3];  // m21 - l20 d0 l10
    f->l21 = e21 / f->d1;
    f->d2 = m[8] - f->l20 * m[6] - f->l21 * e21;
    return f->d2 > 0.0;
}

// Whether those factors show the matrix PSD within tol: two positive pivots and a last one above -tol/2. For
// unit lower L, x^T L D L^T x >= d2 x2^2 where d2 < 0, so lambda_min(M + E) >= min(d2, 0), and E (as above, the
// first two rows of L D^(1/2) bounded by the diagonal) is far below tol/2. The rank-2 blocks of a link next to the
// base come out so.
inline bool ldlt3_psd_within(const Ldlt3& f, double tol) {
    return f.d0 > 0.0 && f.d1 > 0.0 && f.d2 > -0.5 * tol;
}

// Whether the 6x6 M6 = [[maa, mab], [mab^T, mbb]] (blocks row-major, maa and mbb symmetrised) is PSD within tol,
// given maa's definite factors: M6 = P^T diag(maa, S) P with P = [[I, maa^-1 mab], [0, I]] and the Schur
// complement S = mbb - mab^T maa^-1 mab, so x^T M6 x >= x2^T S x2 >= lambda_min(S) |x|^2: S PSD within tol makes M6
// so (psd_within on S, its rank-deficient part for a rigid segment). Only where maa is well conditioned for the
// elimination (|l_ij| <= 16, pivots within 1e6 of each other, mab^T maa^-1 mab no larger than 16 trace(M6)),
// which keeps the rounding of S near 1e-12 trace(M6), far below tol = 1e-9 trace(M6). False where it cannot
// tell; psd_within on M6 then decides. With `swapped`, the same about mbb: f is mbb's, mbb is maa and the
// off-diagonal block is read as mab^T (M6 with its two halves swapped, which has the same eigenvalues).
inline bool schur_psd6(const Ldlt3& f, const double* mab, const double* mbb, double trace6, double tol,
                       bool swapped = false) {
    const double d_max = std::max({f.d0, f.d1, f.d2}), d_min = std::min({f.d0, f.d1, f.d2});
    if (!(d_min >= 1e-6 * d_max) || !(std::max({std::abs(f.l10), std::abs(f.l20), std::abs(f.l21)}) <= 16.0))
        return false;
    // Y = L^-1 mab, one column of mab at a time; then mab^T maa^-1 mab = Y^T D^-1 Y.
    double y[3][3];  // y[i][j]: row i of Y, column j
    const auto off = [mab, swapped](int i, int j) { return swapped ? mab[3 * j + i] : mab[3 * i + j]; };
    for (int j = 0; j < 3; ++j) {
        y[0][j] = off(0, j);
        y[1][j] = off(1, j) - f.l10 * y[0][j];
        y[2][j] = off(2, j) - f.l20 * y[0][j] - f.l21 * y[1][j];
    }
    const double inv_d[3] = {1.0 / f.d0, 1.0 / f.d1, 1.0 / f.d2};
    double s[9];
    double removed = 0.0;  // trace of Y^T D^-1 Y
    for (int i = 0; i < 3; ++i)
        for (int j = i; j < 3; ++j) {
            const double v = y[0][i] * inv_d[0] * y[0][j] + y[1][i] * inv_d[1] * y[1][j] + y[2][i] * inv_d[2] * y[2][j];
            if (i == j) removed += v;
            s[3 * i + j] = s[3 * j + i] = mbb[3 * i + j] - v;
        }
    if (!(removed <= 16.0 * trace6)) return false;
    // psd_within lets a remainder of up to 3 x 3 entries within its tolerance through, whose smallest eigenvalue
    // can be -3 times it: with tol / 3, lambda_min(S), and so lambda_min(M6), is at least -tol.
    double worst;
    return psd_within<3>(s, tol / 3.0, &worst);
}

// Eigenvalues of a symmetric n x n matrix (n <= 6, row-major copy) by cyclic Jacobi; for messages only.
inline double jacobi_lambda_min(const double* in, int n) {
    double a[36];
    for (int i = 0; i < n * n; ++i) a[i] = in[i];
    for (int sweep = 0; sweep < 100; ++sweep) {
        double off = 0.0;
        for (int p = 0; p < n; ++p)
            for (int q = p + 1; q < n; ++q) off += a[p * n + q] * a[p * n + q];
        if (off < 1e-300) break;
        for (int p = 0; p < n; ++p)
            for (int q = p + 1; q < n; ++q) {
                const double apq = a[p * n + q];
                if (apq == 0.0) continue;
                const double theta = (a[q * n + q] - a[p * n + p]) / (2.0 * apq);
                const double t = (theta >= 0 ? 1.0 : -1.0) / (std::abs(theta) + std::sqrt(theta * theta + 1.0));
                const double c = 1.0 / std::sqrt(t * t + 1.0), s = t * c;
                for (int k = 0; k < n; ++k) {  // columns p, q
                    const double akp = a[k * n + p], akq = a[k * n + q];
                    a[k * n + p] = c * akp - s * akq;
                    a[k * n + q] = s * akp + c * akq;
                }
                for (int k = 0; k < n; ++k) {  // rows p, q
                    const double apk = a[p * n + k], aqk = a[q * n + k];
                    a[p * n + k] = c * apk - s * aqk;
                    a[q * n + k] = s * apk + c * aqk;
                }
            }
    }
    double lo = a[0];
    for (int i = 1; i < n; ++i) lo = std::min(lo, a[i * n + i]);
    return lo;
}

}  // namespace cobotsafe::detail
