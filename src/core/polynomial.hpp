// Real polynomial roots on an interval, without allocation.
// Coefficients are in ascending order: p(s) = c[0] + c[1] s + ... + c[deg] s^deg.
#pragma once

#include <algorithm>
#include <cmath>

namespace cobotsafe::detail {

constexpr int max_poly_degree = 5;

inline double poly_eval(const double* c, int deg, double s) {
    double v = c[deg];
    for (int i = deg - 1; i >= 0; --i) v = v * s + c[i];
    return v;
}

// Root of p in [lo, hi] where p(lo) and p(hi) have opposite signs (or one is zero), to full precision,
// by bisection: about 60 halvings, which cannot fail to converge.
inline double bisect_root(const double* c, int deg, double lo, double hi, double plo) {
    for (int it = 0; it < 200; ++it) {
        const double mid = 0.5 * (lo + hi);
        if (mid <= lo || mid >= hi) break;
        const double pm = poly_eval(c, deg, mid);
        if (pm == 0.0) return mid;
        if ((pm < 0.0) == (plo < 0.0)) {
            lo = mid;
            plo = pm;
        } else {
            hi = mid;
        }
    }
    return 0.5 * (lo + hi);
}

// All real roots of p in [lo, hi] where p changes sign or vanishes, sorted ascending.
// The roots of p' split [lo, hi] into intervals where p is monotone; each holds at most one root.
// Returns the number written to roots (at most deg).
inline int roots_in_interval(const double* c, int deg, double lo, double hi, double* roots) {
    while (deg > 0 && c[deg] == 0.0) --deg;
    if (deg <= 0) return 0;
    if (deg == 1) {
        const double r = -c[0] / c[1];
        if (r >= lo && r <= hi) {
            roots[0] = r;
            return 1;
        }
        return 0;
    }
    double deriv[max_poly_degree];
    for (int i = 1; i <= deg; ++i) deriv[i - 1] = i * c[i];
    double critical[max_poly_degree + 1] = {};
    const int nc = roots_in_interval(deriv, deg - 1, lo, hi, critical);
    double knots[max_poly_degree + 2];
    int nk = 0;
    knots[nk++] = lo;
    for (int i = 0; i < nc; ++i)
        if (critical[i] > knots[nk - 1] && critical[i] < hi) knots[nk++] = critical[i];
    knots[nk++] = hi;
    int n = 0;
    double prev = poly_eval(c, deg, knots[0]);
    if (prev == 0.0) roots[n++] = knots[0];
    for (int i = 1; i < nk; ++i) {
        const double cur = poly_eval(c, deg, knots[i]);
        if (cur == 0.0) {
            if (n == 0 || roots[n - 1] != knots[i]) roots[n++] = knots[i];
        } else if (prev != 0.0 && (cur < 0.0) != (prev < 0.0)) {
            roots[n++] = bisect_root(c, deg, knots[i - 1], knots[i], prev);
        }
        prev = cur;
        if (n >= deg) break;
    }
    return n;
}

// Real roots of the cubic c3 s^3 + c2 s^2 + c1 s + c0 by Cardano's formula (trigonometric form
// when there are three real roots), each polished by two Newton steps. Falls back to the quadratic
// or linear formula when the leading coefficients vanish. Returns the number of roots written.
inline int cubic_roots_cardano(double c0, double c1, double c2, double c3, double* roots) {
    const double scale = std::max({std::abs(c0), std::abs(c1), std::abs(c2), std::abs(c3)});
    if (scale == 0.0) return 0;
    int n = 0;
    if (std::abs(c3) <= 1e-14 * scale) {
        if (std::abs(c2) <= 1e-14 * scale) {
            if (c1 == 0.0) return 0;
            roots[0] = -c0 / c1;
            return 1;
        }
        const double disc = c1 * c1 - 4.0 * c2 * c0;
        if (disc < 0.0) return 0;
        // Numerically stable quadratic formula.
        const double q = -0.5 * (c1 + std::copysign(std::sqrt(disc), c1));
        if (q != 0.0) roots[n++] = c0 / q;
        roots[n++] = q / c2;
        return n;
    }
    const double a = c2 / c3, b = c1 / c3, c = c0 / c3;
    // Depressed cubic t^3 + p t + q with s = t - a/3.
    const double p = b - a * a / 3.0;
    const double q = 2.0 * a * a * a / 27.0 - a * b / 3.0 + c;
    const double disc = q * q / 4.0 + p * p * p / 27.0;
    const double shift = -a / 3.0;
    if (disc > 0.0) {
        const double sq = std::sqrt(disc);
        roots[n++] = std::cbrt(-q / 2.0 + sq) + std::cbrt(-q / 2.0 - sq) + shift;
    } else if (p == 0.0) {
        roots[n++] = shift;
    } else {
        const double m = 2.0 * std::sqrt(-p / 3.0);
        const double arg = std::clamp(3.0 * q / (p * m), -1.0, 1.0);
        const double theta = std::acos(arg) / 3.0;
        for (int k = 0; k < 3; ++k) roots[n++] = m * std::cos(theta - 2.0943951023931954923 * k) + shift;
    }
    const double coef[4] = {c0, c1, c2, c3};
    const double dcoef[3] = {c1, 2.0 * c2, 3.0 * c3};
    for (int i = 0; i < n; ++i)
        for (int it = 0; it < 2; ++it) {
            const double d = poly_eval(dcoef, 2, roots[i]);
            if (d == 0.0) break;
            roots[i] -= poly_eval(coef, 3, roots[i]) / d;
        }
    return n;
}

}  // namespace cobotsafe::detail
