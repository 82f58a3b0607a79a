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

// Second-order bound of min lambda_min(M) over the piece [s0, s1] (docs/design.md §6): with t its centre,
// h its half-width and u = s - t, M = A + u B + u^2 C exactly (A = M(t), B = M'(t), C = Q2). In a basis
// U = [v, w2, w3], v the eigenvector of A's smallest eigenvalue and w2, w3 rotated to diagonalise W^T A W,
// U^T M U = [[p(u), q(u)^T], [q(u), R(u)]]. Where R(u) - sigma I >= diag(G2, G3) > 0, the Schur complement
// gives lambda_min >= sigma as soon as p(u) - sigma >= sum_j q_j(u)^2 / G_j for every u: a quadratic
// condition in u (the quartic q_j^2 bounded by a quadratic on |u| <= h). Unlike the tangent bound it keeps
// the curvature that the eigenvector's turn takes off v^T C v, which can be almost all of it: the tangent
// bound then needs hundreds of pieces where this needs tens. Rounding is covered by margins of 16 ulps of
// the terms' sizes and by the basis' distance from orthonormal. Returns -inf where it cannot say anything
// (a gap too small, no eigenvector, or a bound <= 0).
double reflected_inverse_mass_second_order(const double* Q0, const double* Q1, const double* Q2, double s0,
                                          double s1) noexcept {
    constexpr double eps = 2.220446049250313e-16;
    const double t = 0.5 * (s0 + s1), h = 0.5 * (s1 - s0);
    double A[6], B[6];
    for (int i = 0; i < 6; ++i) {
        A[i] = Q0[i] + t * (Q1[i] + t * Q2[i]);
        B[i] = Q1[i] + 2.0 * t * Q2[i];
    }
    const double* C = Q2;
    // v: the largest cross product of two rows of A - lambda_1 I (any unit v keeps the bound valid).
    const double l1 = lambda_min_estimate(A);
    const double rows[3][3] = {{A[0] - l1, A[3], A[4]}, {A[3], A[1] - l1, A[5]}, {A[4], A[5], A[2] - l1}};
    double v[3] = {0.0, 0.0, 0.0}, best = 0.0;
    for (int i = 0; i < 3; ++i) {
        const double* x = rows[i];
        const double* y = rows[(i + 1) % 3];
        const double cr[3] = {x[1] * y[2] - x[2] * y[1], x[2] * y[0] - x[0] * y[2], x[0] * y[1] - x[1] * y[0]};
        const double n2 = dot3(cr, cr);
        if (n2 > best) best = n2, v[0] = cr[0], v[1] = cr[1], v[2] = cr[2];
    }
    if (!(best > 0.0) || !std::isfinite(best)) return -infinity;
    const double inv_v = 1.0 / std::sqrt(best);
    for (double& x : v) x *= inv_v;
    // w2 = v x e_k (k: v's smallest component), w3 = v x w2.
    const int k = (std::abs(v[0]) <= std::abs(v[1]) && std::abs(v[0]) <= std::abs(v[2])) ? 0
                  : (std::abs(v[1]) <= std::abs(v[2]))                                   ? 1
                                                                                         : 2;
    double e[3] = {0.0, 0.0, 0.0};
    e[k] = 1.0;
    double u2[3] = {v[1] * e[2] - v[2] * e[1], v[2] * e[0] - v[0] * e[2], v[0] * e[1] - v[1] * e[0]};
    const double inv_u2 = 1.0 / norm3(u2);
    for (double& x : u2) x *= inv_u2;
    const double u3[3] = {v[1] * u2[2] - v[2] * u2[1], v[2] * u2[0] - v[0] * u2[2], v[0] * u2[1] - v[1] * u2[0]};
    // One Jacobi rotation in that plane makes W^T A W diagonal (up to rounding): w2, w3 ~ A's other eigenvectors.
    double w2[3], w3[3];
    {
        const double a22 = bilinear(A, u2, u2), a33 = bilinear(A, u3, u3), a23 = bilinear(A, u2, u3);
        double c = 1.0, sn = 0.0;
        if (a23 != 0.0) {
            const double theta = (a33 - a22) / (2.0 * a23);
            const double tn = (theta >= 0.0 ? 1.0 : -1.0) / (std::abs(theta) + std::sqrt(theta * theta + 1.0));
            c = 1.0 / std::sqrt(tn * tn + 1.0);
            sn = tn * c;
        }
        for (int i = 0; i < 3; ++i) {
            w2[i] = c * u2[i] - sn * u3[i];
            w3[i] = sn * u2[i] + c * u3[i];
        }
    }
    // U^T U = I + E: |E| bounds how far the basis is from orthonormal (rounding).
    const double gram = 3.0 * std::max({std::abs(dot3(v, v) - 1.0), std::abs(dot3(w2, w2) - 1.0),
                                        std::abs(dot3(w3, w3) - 1.0), std::abs(dot3(v, w2)), std::abs(dot3(v, w3)),
                                        std::abs(dot3(w2, w3))}) +
                        12.0 * eps;
    const double* w[2] = {w2, w3};
    const double p0 = bilinear(A, v, v), p1 = bilinear(B, v, v), p2 = bilinear(C, v, v);
    double q0[2], q1[2], q2[2];
    for (int j = 0; j < 2; ++j) {
        q0[j] = bilinear(A, w[j], v);
        q1[j] = bilinear(B, w[j], v);
        q2[j] = bilinear(C, w[j], v);
    }
    const double r23 = bilinear(A, w2, w3);
    const double b22 = bilinear(B, w2, w2), b33 = bilinear(B, w3, w3), b23 = bilinear(B, w2, w3);
    const double c22 = bilinear(C, w2, w2), c33 = bilinear(C, w3, w3), c23 = bilinear(C, w2, w3);
    const double r1 = std::sqrt(b22 * b22 + b33 * b33 + 2.0 * b23 * b23) * (1.0 + 8.0 * eps);  // >= |R1|_2
    const double c_low = 0.5 * (c22 + c33) - std::sqrt(0.25 * (c22 - c33) * (c22 - c33) + c23 * c23);
    const double gamma = std::max(0.0, -c_low) * (1.0 + 8.0 * eps) + 8.0 * eps * (std::abs(c22) + std::abs(c33));
    const auto abs_sum = [](const double* S) {
        return std::abs(S[0]) + std::abs(S[1]) + std::abs(S[2]) + 2.0 * (std::abs(S[3]) + std::abs(S[4]) + std::abs(S[5]));
    };
    const double size = abs_sum(A) + h * abs_sum(B) + h * h * abs_sum(C);  // bounds |M| on the piece
    const double rounding = 16.0 * eps * size;  // of one bilinear form of the piece's matrices
    // R(u) - sigma I >= diag(r_jj - sigma) - |r23| - h |R1| - h^2 gamma, and sigma <= p0 below.
    double a0 = p0, a1 = p1, a2 = p2, margin = rounding;
    for (int j = 0; j < 2; ++j) {
        const double rjj = bilinear(A, w[j], w[j]);
        const double G = rjj - p0 - std::abs(r23) - h * r1 - h * h * gamma - 4.0 * rounding;
        if (!(G > 0.0)) return -infinity;
        // q_j(u)^2 <= c0 + c1 u + c2 u^2 for |u| <= h.
        const double c0 = q0[j] * q0[j], c1 = 2.0 * q0[j] * q1[j];
        const double c2 = q1[j] * q1[j] + 2.0 * q0[j] * q2[j] + 2.0 * h * std::abs(q1[j] * q2[j]) + h * h * q2[j] * q2[j];
        a0 -= c0 / G;
        a1 -= c1 / G;
        a2 -= c2 / G;
        const double q_size = std::abs(q0[j]) + h * std::abs(q1[j]) + h * h * std::abs(q2[j]);
        margin += 16.0 * eps * (std::abs(c0) + h * std::abs(c1) + h * h * std::abs(c2)) / G +
                  2.0 * (q_size + rounding) * rounding / G;
    }
    // Smallest value of a0 + a1 u + a2 u^2 on [-h, h]: the ends, and the vertex where it may lie inside.
    double f_min = std::min(a0 - a1 * h + a2 * h * h, a0 + a1 * h + a2 * h * h);
    if (a2 > 0.0 && std::abs(a1) <= 2.0 * a2 * h * (1.0 + 1e-9)) f_min = std::min(f_min, a0 - a1 * a1 / (4.0 * a2));
    margin += 16.0 * eps * (std::abs(a0) + std::abs(a1) * h + std::abs(a2) * h * h + std::abs(f_min));
    const double sigma = std::min(p0, f_min) - margin;
    if (!(sigma > 0.0)) return -infinity;  // the caller clamps at 0 anyway
    return sigma / (1.0 + gram);  // back from the basis U to the unit sphere
}

namespace {

struct RefineOutcome {
    double bound;    // [1/kg] certified lower bound of min lambda_min(M(s)) over [0, 1]
    bool converged;  // within tolerance of the best value seen (not stopped by the budget)
};

// Best-first branch and bound: always split the piece with the smallest certified bound, until that bound is
// within tolerance of the best value seen (exact lambda_min at the ends, estimates at piece centres). The
// answer is the smallest certified bound of all pieces, so it stays a valid bound whenever the search stops.
RefineOutcome branch_and_bound(const double* Q0, const double* Q1, const double* Q2, bool second_order) {
    struct Piece {
        double s0, s1, lower;
    };
    constexpr int capacity = 128;
    constexpr int max_splits = 300;  // bounds the worst-case time (~0.1 ms per segment); the bound stays valid
    constexpr double relative_tolerance = 1e-8;
    constexpr double absolute_tolerance = 4e-15;  // times the matrix scale: the floor of lambda_min_lower_bound
    const auto bound_of = [&](double s0, double s1, double* centre) {
        const double tangent = piece_bound(Q0, Q1, Q2, s0, s1, centre);
        return second_order ? std::max(tangent, reflected_inverse_mass_second_order(Q0, Q1, Q2, s0, s1)) : tangent;
    };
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
        pieces[n++] = {s0, s1, bound_of(s0, s1, &centre)};
        best_seen = std::min(best_seen, centre);
    }
    const double scale = std::abs(Q0[0]) + std::abs(Q0[1]) + std::abs(Q0[2]) + 1e-300;
    bool converged = false;
    for (int split = 0; split < max_splits; ++split) {
        int lowest = 0;
        for (int i = 1; i < n; ++i)
            if (pieces[i].lower < pieces[lowest].lower) lowest = i;
        const double good_enough = best_seen - relative_tolerance * std::abs(best_seen) - absolute_tolerance * scale;
        if (pieces[lowest].lower >= good_enough || best_seen <= 0.0) {
            converged = true;
            break;
        }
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
        pieces[lowest] = {p.s0, mid, bound_of(p.s0, mid, &c0)};
        pieces[n++] = {mid, p.s1, bound_of(mid, p.s1, &c1)};
        best_seen = std::min({best_seen, c0, c1});
    }
    double answer = retired;
    for (int i = 0; i < n; ++i) answer = std::min(answer, pieces[i].lower);
    return {std::max(answer, 0.0), converged};
}

}  // namespace

double reflected_inverse_mass_refined(const double* Q0, const double* Q1, const double* Q2) noexcept {
    // The tangent pieces first; where their budget runs out (the smallest eigenvalue so flat that pieces of
    // width ~1e-6 would be needed, as near a singular arm), a second search with the second-order bound
    // too. Both answers are certified, so the larger is.
    const RefineOutcome first = branch_and_bound(Q0, Q1, Q2, false);
    if (first.converged) return first.bound;
    return std::max(first.bound, branch_and_bound(Q0, Q1, Q2, true).bound);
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
    // Doubling and halving are exact: the forms below are the quad_form of M(s)'s coefficients.
    for (int i = 0; i < 6; ++i) {
        const double off = i < 3 ? 1.0 : 2.0;
        out.k0_form[i] = off * Q0[i];
        out.k1_half_form[i] = off * (0.5 * Q1[i]);
        out.k2_form[i] = off * Q2[i];
    }
    packed_times(Q0, out.rba, out.k0_rba);  // maa r_ba (Q0 is maa's symmetric part)
    packed_times(Q1, out.rba, out.k1_rba);
    packed_times(Q2, out.rba, out.k2_rba);
    const double* maa_rba = out.k0_rba;
    double mabT_rba[3];
    matTvec3(view.mab + 9 * k, out.rba, mabT_rba);
    sub3(mabT_rba, maa_rba, out.h0_rba);
    out.rba_k_rba[0] = dot3(out.rba, out.k0_rba);
    out.rba_k_rba[1] = dot3(out.rba, out.k1_rba);
    out.rba_k_rba[2] = dot3(out.rba, out.k2_rba);
    // Rigidity slack of the mass blocks: M6 z with z = [r_ba; -r_ba] vanishes for a rigid body; its size
    // bounds how far the affine representative x~ may misstate Q (docs/design.md §3.2).
    double mbb_s[6], mab_rba[3], mbb_rba[3], u1[3], u2[3];
    pack_sym(view.mbb + 9 * k, mbb_s);
    matvec3(view.mab + 9 * k, out.rba, mab_rba);
    packed_times(mbb_s, out.rba, mbb_rba);
    sub3(maa_rba, mab_rba, u1);
    sub3(mabT_rba, mbb_rba, u2);
    out.nu = std::sqrt(dot3(u1, u1) + dot3(u2, u2));
    out.eps = std::sqrt(std::sqrt(2.0) * std::sqrt(out.rba2) * out.nu);
    // mu's bound (eight 3x3 eigenvalue bounds) waits until a sphere test needs it (ensure_mass_bound): 0 is a
    // lower bound too, and a segment whose every cell the bound rules out without it never needs it.
    out.mu = 0.0;
    out.sqrt_mu = 0.0;
    out.mu_known = false;
    out.mu_refined = false;
    out.zone_scale = 0.0;
    out.may_limit = true;
}

void ensure_mass_bound(const SegmentsView& view, std::size_t k, SegmentSetup& seg) noexcept {
    if (seg.mu_known) return;
    double Q0[6], Q1[6], Q2[6];
    mass_polynomial(view, k, Q0, Q1, Q2);
    seg.mu = std::max(seg.mu, reflected_inverse_mass_bound(Q0, Q1, Q2));
    seg.sqrt_mu = std::sqrt(seg.mu);
    seg.mu_known = true;
}

void refine_mass_bound(const SegmentsView& view, std::size_t k, SegmentSetup& seg) noexcept {
    if (seg.mu_refined) return;
    ensure_mass_bound(view, k, seg);  // the answer is the larger of the two bounds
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
