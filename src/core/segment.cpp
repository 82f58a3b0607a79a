#include "segment.hpp"

#include <algorithm>
#include <cmath>

#include "linalg.hpp"
#include "polynomial.hpp"
#include "ratio.hpp"

namespace cobotsafe::detail {
namespace {

constexpr int mass_bound_pieces = 4;  // tangent pieces of the lambda_min bound; error <= lambda_max(Q2)/(4*4^2)

void axpy6(double a, const double* x, const double* y, double* out) {
    for (int i = 0; i < 6; ++i) out[i] = a * x[i] + y[i];
}

// x^T S y for packed symmetric S.
double bilinear(const double* S, const double* x, const double* y) {
    return S[0] * x[0] * y[0] + S[1] * x[1] * y[1] + S[2] * x[2] * y[2] + S[3] * (x[0] * y[1] + x[1] * y[0]) +
           S[4] * (x[0] * y[2] + x[2] * y[0]) + S[5] * (x[1] * y[2] + x[2] * y[1]);
}

void packed_times(const double* S, const double* x, double* out) {
    out[0] = S[0] * x[0] + S[3] * x[1] + S[4] * x[2];
    out[1] = S[3] * x[0] + S[1] * x[1] + S[5] * x[2];
    out[2] = S[4] * x[0] + S[5] * x[1] + S[2] * x[2];
}

}  // namespace

void mass_polynomial(const SegmentsView& view, std::size_t k, double* Q0, double* Q1, double* Q2) noexcept {
    double maa[6], mbb[6], mab[6];
    pack_sym(view.maa + 9 * k, maa);
    pack_sym(view.mbb + 9 * k, mbb);
    pack_sym(view.mab + 9 * k, mab);  // only its symmetric part enters n^T M(s) n
    for (int i = 0; i < 6; ++i) {
        Q0[i] = maa[i];
        Q1[i] = 2.0 * (mab[i] - maa[i]);
        Q2[i] = maa[i] + mbb[i] - 2.0 * mab[i];
    }
}

namespace {

// Bound from the tangent at t: M(s) - [M(t) + (s - t) M'(t)] = (s - t)^2 Q2 is PSD, so the tangent is a
// matrix lower bound on [s0, s1]; lambda_min of an affine matrix function is concave, so on the piece
// it is smallest at an end.
double tangent_bound(const double* Q0, const double* Q1, const double* Q2, double s0, double s1, double t,
                     double* value_at_t) {
    double Mt[6], dM[6];
    for (int i = 0; i < 6; ++i) {
        Mt[i] = Q0[i] + t * (Q1[i] + t * Q2[i]);
        dM[i] = Q1[i] + 2.0 * t * Q2[i];
    }
    double T0[6], T1[6];
    axpy6(s0 - t, dM, Mt, T0);
    axpy6(s1 - t, dM, Mt, T1);
    if (value_at_t) *value_at_t = lambda_min_estimate(Mt);
    return std::min(lambda_min_lower_bound(T0), lambda_min_lower_bound(T1));
}

// Certified bound of min lambda_min(M) over [s0, s1] from the tangent at the centre; a piece that
// touches an end of the segment also uses the tangent there (exact at the end, where the minimum
// often sits). Also returns an estimate of lambda_min(M(centre)), an upper bound up to rounding.
double piece_bound(const double* Q0, const double* Q1, const double* Q2, double s0, double s1, double* centre_value,
                   bool end_tangents = true) {
    double bound = tangent_bound(Q0, Q1, Q2, s0, s1, 0.5 * (s0 + s1), centre_value);
    if (!end_tangents) return bound;
    if (s0 == 0.0) bound = std::max(bound, tangent_bound(Q0, Q1, Q2, s0, s1, 0.0, nullptr));
    if (s1 == 1.0) bound = std::max(bound, tangent_bound(Q0, Q1, Q2, s0, s1, 1.0, nullptr));
    return bound;
}

}  // namespace

double reflected_inverse_mass_bound(const double* Q0, const double* Q1, const double* Q2) noexcept {
    // Per call and segment: keep it cheap (no end tangents, and no estimate at the centres, which only the
    // refinement uses).
    double bound = infinity;
    for (int piece = 0; piece < mass_bound_pieces; ++piece)
        bound = std::min(bound, piece_bound(Q0, Q1, Q2, static_cast<double>(piece) / mass_bound_pieces,
                                            static_cast<double>(piece + 1) / mass_bound_pieces, nullptr,
                                            /*end_tangents=*/false));
    return std::max(bound, 0.0);
}

double reflected_inverse_mass_refined(const double* Q0, const double* Q1, const double* Q2) noexcept {
    // Best-first branch and bound: always split the piece with the smallest certified bound, until that
    // bound is within tolerance of the best value seen (exact lambda_min at the ends, estimates at piece
    // centres). The answer is the smallest certified bound of all pieces, so it stays a valid bound
    // whenever the search stops.
    struct Piece {
        double s0, s1, lower;
    };
    constexpr int capacity = 128;
    constexpr int max_splits = 300;  // bounds the worst-case time (~0.1 ms per segment); the bound stays valid
    constexpr double relative_tolerance = 1e-8;
    constexpr double absolute_tolerance = 4e-15;  // times the matrix scale: the floor of lambda_min_lower_bound
    Piece pieces[capacity];
    int n = 0;
    double retired = infinity;  // smallest bound of pieces dropped for room (never below the answer's use)
    double centre;
    double M1[6];
    for (int i = 0; i < 6; ++i) M1[i] = Q0[i] + Q1[i] + Q2[i];
    double best_seen = std::min(lambda_min_estimate(Q0), lambda_min_estimate(M1));
    for (int piece = 0; piece < mass_bound_pieces; ++piece) {
        const double s0 = static_cast<double>(piece) / mass_bound_pieces;
        const double s1 = static_cast<double>(piece + 1) / mass_bound_pieces;
        pieces[n++] = {s0, s1, piece_bound(Q0, Q1, Q2, s0, s1, &centre)};
        best_seen = std::min(best_seen, centre);
    }
    const double scale = std::abs(Q0[0]) + std::abs(Q0[1]) + std::abs(Q0[2]) + 1e-300;
    for (int split = 0; split < max_splits; ++split) {
        int lowest = 0;
        for (int i = 1; i < n; ++i)
            if (pieces[i].lower < pieces[lowest].lower) lowest = i;
        const double good_enough = best_seen - relative_tolerance * std::abs(best_seen) - absolute_tolerance * scale;
        if (pieces[lowest].lower >= good_enough || best_seen <= 0.0) break;
        if (n == capacity) {  // make room: drop the piece least likely to matter
            int highest = 0;
            for (int i = 1; i < n; ++i)
                if (pieces[i].lower > pieces[highest].lower) highest = i;
            retired = std::min(retired, pieces[highest].lower);
            pieces[highest] = pieces[--n];
            if (lowest == n) lowest = highest;
        }
        const Piece p = pieces[lowest];
        const double mid = 0.5 * (p.s0 + p.s1);
        double c0, c1;
        pieces[lowest] = {p.s0, mid, piece_bound(Q0, Q1, Q2, p.s0, mid, &c0)};
        pieces[n++] = {mid, p.s1, piece_bound(Q0, Q1, Q2, mid, p.s1, &c1)};
        best_seen = std::min({best_seen, c0, c1});
    }
    double answer = retired;
    for (int i = 0; i < n; ++i) answer = std::min(answer, pieces[i].lower);
    return std::max(answer, 0.0);
}

void setup_segment(const SegmentsView& view, std::size_t k, SegmentSetup& out) noexcept {
    const double* a = view.a + 3 * k;
    const double* b = view.b + 3 * k;
    const double* va = view.va + 3 * k;
    const double* vb = view.vb + 3 * k;
    for (int i = 0; i < 3; ++i) {
        out.a[i] = a[i];
        out.rba[i] = b[i] - a[i];
        out.va[i] = va[i];
        out.dv[i] = vb[i] - va[i];
    }
    out.rba2 = dot3(out.rba, out.rba);
    out.inv_rba2 = out.rba2 > 0.0 ? 1.0 / out.rba2 : 0.0;
    // L(s) = v_s.(r_oa - s r_ba) has the s^2 term -dv.r_ba, zero for a rigid body; bound it from above
    // by an affine function so a rounding-level residual can only lower delta.
    const double rigid_residual = dot3(out.dv, out.rba);
    out.l1_const = -dot3(va, out.rba) + std::max(0.0, -rigid_residual);
    out.l_slack = std::abs(rigid_residual);
    out.radius = view.radius ? view.radius[k] : 0.0;
    out.vmax = std::max(norm3(va), norm3(vb));

    double Q0[6], Q1[6], Q2[6];
    mass_polynomial(view, k, Q0, Q1, Q2);
    double maa_rba[3], mabT_rba[3];
    packed_times(Q0, out.rba, maa_rba);
    matTvec3(view.mab + 9 * k, out.rba, mabT_rba);
    for (int i = 0; i < 6; ++i) out.maa_s[i] = Q0[i];
    pack_sym(view.mbb + 9 * k, out.mbb_s);
    for (int i = 0; i < 9; ++i) out.mab[i] = view.mab[9 * k + i];
    // Rigidity slack of the mass blocks: M6 z with z = [r_ba; -r_ba] vanishes for a rigid body; its size
    // bounds how far the affine representative x~ may misstate Q (docs/design.md §3.2).
    double mab_rba[3], mbb_rba[3], u1[3], u2[3];
    matvec3(view.mab + 9 * k, out.rba, mab_rba);
    packed_times(out.mbb_s, out.rba, mbb_rba);
    sub3(maa_rba, mab_rba, u1);
    sub3(mabT_rba, mbb_rba, u2);
    out.nu = std::sqrt(dot3(u1, u1) + dot3(u2, u2));
    out.eps = std::sqrt(std::sqrt(2.0) * std::sqrt(out.rba2) * out.nu);
    out.mu = reflected_inverse_mass_bound(Q0, Q1, Q2);
    out.sqrt_mu = std::sqrt(out.mu);
    out.mu_refined = false;
}

void refine_mass_bound(const SegmentsView& view, std::size_t k, SegmentSetup& seg) noexcept {
    if (seg.mu_refined) return;
    double Q0[6], Q1[6], Q2[6];
    mass_polynomial(view, k, Q0, Q1, Q2);
    // Both are certified lower bounds, so the larger is too.
    seg.mu = std::max(seg.mu, reflected_inverse_mass_refined(Q0, Q1, Q2));
    seg.sqrt_mu = std::sqrt(seg.mu);
    seg.mu_refined = true;
}

SegmentPfl pfl_segment(const SegmentsView& view, std::size_t k, double c, double h) noexcept {
    const double* va = view.va + 3 * k;
    double dv[3];
    sub3(view.vb + 3 * k, va, dv);
    double Q0[6], Q1[6], Q2[6];
    mass_polynomial(view, k, Q0, Q1, Q2);
    // N(s) = v_s^T M(s) v_s + h |v_s|^2 (quartic), V(s) = |v_s|^2 (quadratic); minimise N / V^2.
    const double w[3] = {dot3(va, va), 2.0 * dot3(va, dv), dot3(dv, dv)};
    double n[5] = {bilinear(Q0, va, va), 2.0 * bilinear(Q0, dv, va) + bilinear(Q1, va, va),
                   bilinear(Q0, dv, dv) + 2.0 * bilinear(Q1, dv, va) + bilinear(Q2, va, va),
                   bilinear(Q1, dv, dv) + 2.0 * bilinear(Q2, dv, va), bilinear(Q2, dv, dv)};
    for (int i = 0; i < 3; ++i) n[i] += h * w[i];
    // d/ds (N/V^2) has the numerator E = N'V - 2 N V' (degree 5).
    const double dn[4] = {n[1], 2.0 * n[2], 3.0 * n[3], 4.0 * n[4]};
    const double dw[2] = {w[1], 2.0 * w[2]};
    double e[6] = {0, 0, 0, 0, 0, 0};
    for (int i = 0; i < 4; ++i)
        for (int j = 0; j < 3; ++j) e[i + j] += dn[i] * w[j];
    for (int i = 0; i < 5; ++i)
        for (int j = 0; j < 2; ++j) e[i + j] -= 2.0 * n[i] * dw[j];
    double cand[7];
    int nc = roots_in_interval(e, 5, 0.0, 1.0, cand + 2);
    cand[0] = 0.0;
    cand[1] = 1.0;
    nc += 2;
    SegmentPfl best{infinity, 0.0};
    for (int i = 0; i < nc; ++i) {
        const double s = cand[i];
        double v[3];
        for (int j = 0; j < 3; ++j) v[j] = va[j] + s * dv[j];
        const double v2 = dot3(v, v);
        if (v2 == 0.0) continue;  // a point at rest cannot hit anyone (NaN goes on, to give 0)
        double M[6];
        for (int j = 0; j < 6; ++j) M[j] = Q0[j] + s * (Q1[j] + s * Q2[j]);
        const double inv_mass = std::max(quad_form(M, v) / v2, 0.0);  // n^T M n along the motion
        double value = c * std::sqrt(inv_mass + h) / std::sqrt(v2);
        if (!(value >= 0.0)) value = 0.0;  // NaN from overflow of extreme inputs stops the robot
        if (value < best.delta) best = {value, s};
    }
    return best;
}

}  // namespace cobotsafe::detail
