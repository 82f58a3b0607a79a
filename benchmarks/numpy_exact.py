"""Vectorised NumPy implementation of the kernel's exact solve: the baseline of the speed comparison.

The same mathematics as the C++ kernel (docs/design.md §2-§4, §6; src/core/ratio.hpp, segment.cpp,
kernel.cpp) written with array operations over every segment x point pair at once: the per-segment
setup (the Q(s) coefficient matrices, the rigidity slacks, the certified reflected-mass bound mu and its
branch-and-bound refinement for pure-PFL pairs), the pure-PFL zone below min_distance, and per pair the
exact minimum of A(s)/L(s): the endpoint tests of phi = A'L - A L' on the whole grid of pairs and, where
phi changes sign inside S+, safeguarded Newton with bisection fallback (phi' = A''L) on all those pairs at
once, with the kernel's cap (100) and certified fallback. No pruning: every pair is evaluated, as the
issue's "vectorised NumPy implementation of the same exact solve" asks. Points go in chunks (bounded
memory); the pairs needing Newton are pooled across chunks so the iteration tail is paid per batch.
Rounding-level quantities (the rigidity residuals, lambda_min of the tangent matrices) are computed in
the kernel's order of operations, so results agree with cs.scale to ~1e-13 on well-conditioned cases.

    delta, segment, point = numpy_scale(a, b, va, vb, maa, mab, mbb, radius, points, c)

`python benchmarks/numpy_exact.py` times it on a synthetic two-arm scene (14 segments x 5,000 and
x 217,088 points) beside cs.scale when the package is importable.
"""

from __future__ import annotations

import os
import time
from types import SimpleNamespace

import numpy as np

__all__ = ["numpy_scale", "numpy_pair_deltas", "segment_setup"]

_PIECES = 8  # tangent pieces of the mu bound, as in src/core/segment.cpp
_NEWTON_CAP = 100  # iteration cap of monotone_root (ratio.hpp)
_TOL = 1e-15  # step / bracket width at which the sign change is accepted


# --------------------------------------------------------------------------------------------
# Per-segment setup (segment.cpp: setup_segment, mass_polynomial, reflected_inverse_mass_bound)


def _sym(m):
    return 0.5 * (m + np.swapaxes(m, -1, -2))


# Rounding-level quantities (the rigidity residuals) are computed term by term in the kernel's order.
def _dot3(x, y):
    return x[..., 0] * y[..., 0] + x[..., 1] * y[..., 1] + x[..., 2] * y[..., 2]


def _mv(m, x):
    return np.stack([_dot3(m[..., i, :], x) for i in range(3)], axis=-1)


def _psd_after_shift(T, shift):
    """Whether T - shift*I is PSD for stacked symmetric 3x3 T (exact LDL^T test of linalg.hpp)."""
    a00 = T[..., 0, 0] - shift
    a11 = T[..., 1, 1] - shift
    a22 = T[..., 2, 2] - shift
    a01, a02, a12 = T[..., 0, 1], T[..., 0, 2], T[..., 1, 2]
    zero = a00 == 0.0
    safe = np.where(zero, 1.0, a00)
    b11 = a11 - a01 * a01 / safe
    b12 = a12 - a01 * a02 / safe
    b22 = a22 - a02 * a02 / safe
    regular = (b11 >= 0.0) & (b22 >= 0.0) & (b11 * b22 - b12 * b12 >= 0.0)
    degenerate = (a01 == 0.0) & (a02 == 0.0) & (a11 >= 0.0) & (a22 >= 0.0) & (a11 * a22 - a12 * a12 >= 0.0)
    return (a00 >= 0.0) & np.where(zero, degenerate, regular)


def _lambda_min_estimate(T):
    """Smallest eigenvalue of stacked symmetric 3x3 T by the trigonometric closed form of linalg.hpp
    (lambda_min_estimate), so that the certified bounds below match the kernel's to the last ulps where
    lambda_min is tiny against the matrix scale (numpy.linalg.eigvalsh would do as well, up to those ulps)."""
    s0, s1, s2 = T[..., 0, 0], T[..., 1, 1], T[..., 2, 2]
    s3, s4, s5 = T[..., 0, 1], T[..., 0, 2], T[..., 1, 2]
    p1 = s3 * s3 + s4 * s4 + s5 * s5
    q = (s0 + s1 + s2) / 3.0
    d0, d1, d2 = s0 - q, s1 - q, s2 - q
    p = np.sqrt((d0 * d0 + d1 * d1 + d2 * d2 + 2.0 * p1) / 6.0)
    ps = np.where(p == 0.0, 1.0, p)
    b00, b11, b22, b01, b02, b12 = d0 / ps, d1 / ps, d2 / ps, s3 / ps, s4 / ps, s5 / ps
    det = b00 * (b11 * b22 - b12 * b12) - b01 * (b01 * b22 - b12 * b02) + b02 * (b01 * b12 - b11 * b02)
    phi = np.arccos(np.clip(0.5 * det, -1.0, 1.0)) / 3.0
    value = q + 2.0 * p * np.cos(phi + 2.0943951023931954923)
    value = np.where(p == 0.0, q, value)
    return np.where(p1 == 0.0, np.minimum(np.minimum(s0, s1), s2), value)


def _lambda_min_lower_bound(T, estimate=None):
    """Certified lower bound of lambda_min of stacked symmetric 3x3 T: the estimate, lowered until T - bound*I
    passes the exact PSD test (as lambda_min_lower_bound in linalg.hpp), Gershgorin as the last resort."""
    if estimate is None:
        estimate = _lambda_min_estimate(T)
    scale = np.abs(T[..., 0, 0]) + np.abs(T[..., 1, 1]) + np.abs(T[..., 2, 2]) + 1e-300
    margin = 8.0 * 2.220446049250313e-16 * scale  # a few ulps of the matrix scale to start
    bound = np.full(estimate.shape, np.nan)
    pending = np.ones(estimate.shape, dtype=bool)
    for _ in range(60):
        trial = estimate - margin
        ok = pending & _psd_after_shift(T, trial)
        bound[ok] = trial[ok]
        pending &= ~ok
        if not pending.any():
            return bound
        margin = np.where(pending, 4.0 * margin, margin)
    a = np.abs(T)
    gersh = np.minimum.reduce([T[..., 0, 0] - a[..., 0, 1] - a[..., 0, 2], T[..., 1, 1] - a[..., 0, 1] - a[..., 1, 2],
                               T[..., 2, 2] - a[..., 0, 2] - a[..., 1, 2]])
    return np.where(pending, gersh, bound)


def _tangent_bound(Q0, Q1, Q2, s0, s1):
    """Certified lower bound of lambda_min(M) on the pieces [s0, s1] of segments Q* (stacked, (m,3,3) and (m,)),
    and the estimate of lambda_min(M(centre)) (segment.cpp: piece_bound)."""
    cen = 0.5 * (s0 + s1)
    cc = cen[:, None, None]
    Mc = Q0 + cc * (Q1 + cc * Q2)
    dM = Q1 + 2.0 * cc * Q2
    T = np.stack([Mc + (s0 - cen)[:, None, None] * dM, Mc + (s1 - cen)[:, None, None] * dM, Mc])
    estimate = _lambda_min_estimate(T)
    return _lambda_min_lower_bound(T[:2], estimate[:2]).min(axis=0), estimate[2]


def _refined_mu(Q0, Q1, Q2, mu):
    """mu raised to the branch-and-bound bound within 1e-10 relative (segment.cpp: reflected_inverse_mass_refined),
    for all the given segments at once: one pass per depth over every piece still open."""
    L = Q0.shape[0]
    seg = np.repeat(np.arange(L), _PIECES)
    s0 = np.tile(np.arange(_PIECES) / _PIECES, L)
    s1 = np.tile((np.arange(_PIECES) + 1) / _PIECES, L)
    lower, centre = _tangent_bound(Q0[seg], Q1[seg], Q2[seg], s0, s1)
    best_seen = np.full(L, np.inf)
    np.minimum.at(best_seen, seg, centre)
    answer = np.full(L, np.inf)
    scale = np.abs(Q0[:, 0, 0]) + np.abs(Q0[:, 1, 1]) + np.abs(Q0[:, 2, 2]) + 1e-300
    for _ in range(60):
        if seg.size == 0:
            break
        good_enough = best_seen - 1e-10 * np.abs(best_seen) - 4e-15 * scale
        split = (lower < good_enough[seg]) & (best_seen[seg] > 0.0)
        # At most 32 splits per segment and depth (the C++ piece buffer holds 64), first in order.
        order = np.cumsum(split) - 1
        first = np.searchsorted(seg, np.arange(L))
        rank = order - np.where(first > 0, np.cumsum(split)[np.maximum(first - 1, 0)], 0)[seg]
        split &= rank < 32
        np.minimum.at(answer, seg[~split], lower[~split])
        seg, s0, s1 = seg[split], s0[split], s1[split]
        mid = 0.5 * (s0 + s1)
        seg = np.repeat(seg, 2)
        s0, s1 = np.stack([s0, mid], axis=1).ravel(), np.stack([mid, s1], axis=1).ravel()
        if seg.size == 0:
            break
        lower, centre = _tangent_bound(Q0[seg], Q1[seg], Q2[seg], s0, s1)
        np.minimum.at(best_seen, seg, centre)
    np.minimum.at(answer, seg, lower if seg.size else np.empty(0))
    return np.maximum(mu, np.maximum(answer, 0.0))


def segment_setup(a, b, va, vb, maa, mab, mbb, radius):
    """Point-independent quantities of every segment (arrays with leading axis L)."""
    a, b, va, vb = (np.asarray(x, dtype=np.float64) for x in (a, b, va, vb))
    maa, mab, mbb = (np.asarray(x, dtype=np.float64) for x in (maa, mab, mbb))
    L = a.shape[0]
    rho = np.zeros(L) if radius is None else np.broadcast_to(np.asarray(radius, dtype=np.float64), (L,)).copy()
    rba = b - a
    dv = vb - va
    rba2 = _dot3(rba, rba)
    inv_rba2 = np.where(rba2 > 0.0, 1.0 / np.where(rba2 > 0.0, rba2, 1.0), 0.0)  # a sphere: t = 0
    residual = _dot3(dv, rba)  # rigid: 0
    l1_const = -_dot3(va, rba) + np.maximum(0.0, -residual)
    vmax = np.maximum(np.sqrt(_dot3(va, va)), np.sqrt(_dot3(vb, vb)))
    # M(s) = Q0 + s Q1 + s^2 Q2 (only the symmetric part of mab enters n^T M n).
    Q0 = _sym(maa)
    mab_s = _sym(mab)
    Q1 = 2.0 * (mab_s - Q0)
    Q2 = Q0 + _sym(mbb) - 2.0 * mab_s
    maa_rba = _mv(Q0, rba)
    mabT_rba = _mv(np.swapaxes(mab, 1, 2), rba)
    # q_j = r^T P_j r + g_j.r + k_j with P_j = Q_j (design.md §3.2).
    g1 = -2.0 * maa_rba
    g2 = 2.0 * (maa_rba - mabT_rba)
    x0, x1, x2 = rba[:, 0], rba[:, 1], rba[:, 2]
    k2 = (Q0[:, 0, 0] * x0 * x0 + Q0[:, 1, 1] * x1 * x1 + Q0[:, 2, 2] * x2 * x2
          + 2.0 * (Q0[:, 0, 1] * x0 * x1 + Q0[:, 0, 2] * x0 * x2 + Q0[:, 1, 2] * x1 * x2))
    # Rigidity residual of the mass blocks: |M6 z|, z = [r_ba; -r_ba]. It is rounding noise for real data and
    # sets the slack eps, so it is computed in the kernel's order of operations.
    u1 = maa_rba - _mv(mab, rba)
    u2 = mabT_rba - _mv(_sym(mbb), rba)
    nu = np.sqrt(_dot3(u1, u1) + _dot3(u2, u2))
    eps = np.sqrt(np.sqrt(2.0) * np.sqrt(rba2) * nu)
    # mu: tangents at the centres of 8 pieces, lambda_min at both ends of each (design.md §6); the kernel
    # uses it for pruning only and refines it for the value of pure-PFL pairs (done lazily below).
    seg = np.repeat(np.arange(L), _PIECES)
    s0 = np.tile(np.arange(_PIECES) / _PIECES, L)
    mu = np.maximum(_tangent_bound(Q0[seg], Q1[seg], Q2[seg], s0, s0 + 1.0 / _PIECES)[0].reshape(L, _PIECES)
                    .min(axis=1), 0.0)
    # One (9 x 7) matrix per segment maps the features [r0^2, r1^2, r2^2, 2r0r1, 2r0r2, 2r1r2, r0, r1, r2]
    # to [q0, q1, q2, d0 = |r|^2, r.rba, r.va, r.dv].
    W = np.zeros((L, 9, 7))
    for j, (Q, g) in enumerate(((Q0, None), (Q1, g1), (Q2, g2))):
        W[:, 0, j], W[:, 1, j], W[:, 2, j] = Q[:, 0, 0], Q[:, 1, 1], Q[:, 2, 2]
        W[:, 3, j], W[:, 4, j], W[:, 5, j] = Q[:, 0, 1], Q[:, 0, 2], Q[:, 1, 2]
        if g is not None:
            W[:, 6:9, j] = g
    W[:, 0:3, 3] = 1.0
    W[:, 6:9, 4] = rba
    W[:, 6:9, 5] = va
    W[:, 6:9, 6] = dv
    Wt = np.ascontiguousarray(np.swapaxes(W, 1, 2))  # (L, 7, 9)
    return SimpleNamespace(L=L, a=a, rba=rba, rba2=rba2, inv_rba2=inv_rba2, va=va, dv=dv, l1_const=l1_const,
                           radius=rho, vmax=vmax,
                           k2=k2, nu=nu, eps=eps, mu=mu, mu_refined=np.zeros(L, dtype=bool), Wt=Wt, Q0=Q0, Q1=Q1,
                           Q2=Q2)


def _refine(S, which):
    """Refine mu of the segments flagged in `which` (once per segment, as refine_mass_bound)."""
    todo = np.flatnonzero(which & ~S.mu_refined)
    if todo.size:
        S.mu[todo] = _refined_mu(S.Q0[todo], S.Q1[todo], S.Q2[todo], S.mu[todo])
        S.mu_refined[todo] = True


# --------------------------------------------------------------------------------------------
# The ratio A(s)/L(s) of a pair (ratio.hpp: evaluate, minimise_ratio)

_FIELDS = ("d0", "d1", "d2", "l0", "l1", "q0", "q1", "q2", "rho", "c", "eps")  # RatioProblem
_STATE = ("lo", "hi", "s", "last", "idx")  # safeguarded Newton, per pair
_ROW = {name: k for k, name in enumerate(_FIELDS + _STATE)}


def _rows(P):
    """The rows of a (16, m) pair array by name."""
    return SimpleNamespace(**{name: P[k] for name, k in _ROW.items()})


class _Ratio:
    """A(s), A'(s), A''(s) and L(s) of pairs whose coefficients are the broadcastable fields of p."""

    def __init__(self, inv_T, with_c, with_rho):
        self.inv_T, self.with_c, self.with_rho = inv_T, with_c, with_rho

    def __call__(self, p, s, second=True):
        G = np.maximum(p.d0 + s * (p.d1 + s * p.d2), 0.0)  # D^2
        G1 = p.d1 + 2.0 * p.d2 * s
        G2 = 2.0 * p.d2 if second else None
        if self.with_rho:  # D(D - rho) = D^2 - rho D, where D > 0
            D = np.sqrt(G)
            pos = D > 0.0
            rho = np.where(pos, p.rho, 0.0)
            Ds = np.where(pos, D, 1.0)
            D1 = G1 / (2.0 * Ds)
            G = G - rho * D
            if second:
                G2 = G2 - rho * ((p.d2 - D1 * D1) / Ds)
            G1 = G1 - rho * D1
        A, A1 = G * self.inv_T, G1 * self.inv_T
        A2 = G2 * self.inv_T if second else None
        if self.with_c:  # + c (sqrt(Q) - eps), where c > 0 and sqrt(Q) > eps
            S = np.sqrt(np.maximum(p.q0 + s * (p.q1 + s * p.q2), 0.0))
            use = (p.c > 0.0) & (S > p.eps)
            c = np.where(use, p.c, 0.0)
            Ss = np.where(use, S, 1.0)
            S1 = (p.q1 + 2.0 * p.q2 * s) / (2.0 * Ss)
            A = A + c * (S - p.eps)
            A1 = A1 + c * S1
            if second:
                A2 = A2 + c * np.maximum((p.q2 - S1 * S1) / Ss, 0.0)
        return A, A1, A2, p.l0 + p.l1 * s


def _ratio_at(A, L):
    return np.where(L > 0.0, np.maximum(A, 0.0) / np.where(L > 0.0, L, 1.0), np.where(A > 0.0, np.inf, 0.0))


def _endpoint_stage(p, ev, shape):
    """Steps 1-2 of the exact solver (design.md §4) on the whole grid of pairs (fields of p broadcastable
    to `shape`): the values of the pairs whose minimum over S+ = {L > 0} is at an end of S+ (+inf where S+
    is empty), and the (16, m) array of the others, whose phi changes sign inside S+ (row idx: their flat
    index in the grid; their value in the first array is +inf until solved)."""
    # S+ = [lo, hi] (positive_interval)
    flat = p.l1 == 0.0
    up = p.l1 > 0.0
    root = -p.l0 / np.where(flat, 1.0, p.l1)
    lo = np.where(up, np.maximum(0.0, root), 0.0)
    hi = np.where(flat | up, 1.0, np.minimum(1.0, root))
    ok = np.where(flat, p.l0 > 0.0, np.where(up, root < 1.0, root > 0.0)) & (lo < hi)
    # The minimum is at an end of S+ when phi = A'L - A L' does not change sign inside.
    A, A1, _, L = ev(p, lo, second=False)
    at_lo = ok & (A1 * L - A * p.l1 >= 0.0)
    out = np.where(at_lo, _ratio_at(A, L), np.inf)
    A, A1, _, L = ev(p, hi, second=False)
    phi_hi = A1 * L - A * p.l1
    at_hi = ok & ~at_lo & (phi_hi <= 0.0)
    out = np.where(at_hi, _ratio_at(A, L), out)
    inner = ok & ~at_lo & ~at_hi
    P = np.empty((len(_ROW), int(np.count_nonzero(inner))))
    if P.shape[1]:
        for name in _FIELDS:
            P[_ROW[name]] = np.broadcast_to(getattr(p, name), shape)[inner]
        P[_ROW["lo"]], P[_ROW["hi"]], P[_ROW["idx"]] = lo[inner], hi[inner], np.flatnonzero(inner)
    return out, P


def _newton_stage(P, ev):
    """Step 3 (design.md §4): the sign change of phi for every pair (column) of P at once, by safeguarded
    Newton (monotone_root; phi' = A''L) with the kernel's cap and fallback. Returns the values, in P's order."""
    out = np.full(P.shape[1], np.inf)
    P = P.copy()
    q = _rows(P)
    q.idx[:] = np.arange(P.shape[1])  # position in out
    q.s[:] = 0.5 * (q.lo + q.hi)
    q.last[:] = q.hi - q.lo
    for _ in range(_NEWTON_CAP):
        if P.shape[1] == 0:
            return out
        s = q.s
        A, A1, A2, L = ev(q, s)
        f = A1 * L - A * q.l1
        df = A2 * L
        neg = f < 0.0
        lo = np.where(neg, s, q.lo)
        hi = np.where(neg, q.hi, s)
        mid = 0.5 * (lo + hi)
        slope = df > 0.0
        nxt = np.where(slope, s - f / np.where(slope, df, 1.0), mid)
        bad = ~((nxt > lo) & (nxt < hi)) | (np.abs(nxt - s) > 0.5 * q.last)
        nxt = np.where(bad, mid, nxt)
        last = np.abs(nxt - s)
        exact = f == 0.0
        q.s[:] = np.where(exact, s, nxt)
        q.lo[:], q.hi[:], q.last[:] = lo, hi, last
        done = exact | (last <= _TOL) | (hi - lo <= _TOL)
        if done.any():
            d = _rows(P[:, done])
            A, _, _, L = ev(d, d.s, second=False)
            out[d.idx.astype(np.intp)] = _ratio_at(A, L)
            P = P[:, ~done]
            q = _rows(P)
    if P.shape[1]:  # cap reached: the certified lower bound over the final bracket, never the iterate
        Aa, A1a, _, La = ev(q, q.lo, second=False)
        Ab, A1b, _, Lb = ev(q, q.hi, second=False)
        a_min = np.minimum(Aa, Ab) - np.maximum(np.abs(A1a), np.abs(A1b)) * (q.hi - q.lo)
        l_max = np.maximum(La, Lb)
        out[q.idx.astype(np.intp)] = np.where(l_max > 0.0, np.maximum(a_min, 0.0) / np.where(l_max > 0.0, l_max, 1.0),
                                              np.inf)
    return out


# --------------------------------------------------------------------------------------------
# Pairs of one chunk of points (kernel.cpp: Kernel::pair without pruning; ratio.hpp: make_problem)


def _chunk_deltas(S, pts, c, h, ssm, ev, min_distance):
    """Uncapped pair deltas for the points `pts` (n,3) with c, h (n,): the (L, n) grid of values, and the
    pairs still to be solved by _newton_stage (row idx: flat index into the grid, whose entry is +inf)."""
    L, n = S.L, pts.shape[0]
    r = np.ascontiguousarray(pts.T)[None, :, :] - S.a[:, :, None]  # (L, 3, n)
    X = np.empty((L, 9, n))
    np.multiply(r, r, out=X[:, 0:3])
    np.multiply(r[:, 0], r[:, 1], out=X[:, 3])
    np.multiply(r[:, 0], r[:, 2], out=X[:, 4])
    np.multiply(r[:, 1], r[:, 2], out=X[:, 5])
    X[:, 3:6] *= 2.0
    X[:, 6:9] = r
    F = np.matmul(S.Wt, X)  # (L, 7, n): q0, q1, q2 (without h), d0 = |r|^2, r.rba, r.va, r.dv
    # Distance to the capsule surface (closest axis point), as axis_distance in kernel.cpp.
    t = np.clip(F[:, 4] * S.inv_rba2[:, None], 0.0, 1.0)
    w = r - t[:, None, :] * S.rba[:, :, None]
    w *= w
    d = np.sqrt(w.sum(axis=1)) - S.radius[:, None]
    # make_problem, on the whole (L, n) grid; per-segment fields stay (L, 1), per-point ones (1, n).
    hp = h[None, :]
    p = SimpleNamespace(d0=F[:, 3], d1=-2.0 * F[:, 4], d2=S.rba2[:, None], l0=F[:, 5], l1=F[:, 6] + S.l1_const[:, None],
                        rho=S.radius[:, None], c=(np.zeros((1, n)) if ssm else c[None, :]), eps=np.zeros((1, 1)))
    p.q0 = F[:, 0] + hp * p.d0
    p.q1 = F[:, 1] + hp * p.d1
    p.q2 = F[:, 2] + (S.k2[:, None] + hp * p.d2)
    if (S.nu > 0.0).any():  # rigidity slack of sqrt(Q): zero for exactly rigid mass blocks
        nu = S.nu[:, None]
        eta = nu * (2.0 * np.sqrt(p.d0 + p.d2) + np.sqrt(2.0 * p.d2))
        q_min = np.minimum(p.q0, p.q0 + p.q1 + p.q2)
        sv = -p.q1 / (2.0 * np.where(p.q2 > 0.0, p.q2, 1.0))
        inner = (p.q2 > 0.0) & (sv > 0.0) & (sv < 1.0)
        q_min = np.where(inner, np.minimum(q_min, p.q0 + sv * (p.q1 + sv * p.q2)), q_min)
        seg_eps = S.eps[:, None]
        e = np.where(q_min > eta, np.minimum(seg_eps, eta / np.sqrt(np.where(q_min > 0.0, q_min, 1.0))), seg_eps)
        p.eps = np.where(nu > 0.0, e, 0.0)
    # Pairs moving away along the whole segment (max(L(0), L(1)) <= 0) give +inf; so do those in the pure-PFL
    # zone or inside the capsule until their own values are written below.
    moving = np.maximum(p.l0, p.l0 + p.l1) > 0.0
    skip = ~moving | (d <= 0.0 if ssm else d < min_distance)
    out, inner = _endpoint_stage(p, ev, (L, n))
    out[skip] = np.inf
    if inner.shape[1]:
        inner = inner[:, ~skip.reshape(-1)[inner[_ROW["idx"]].astype(np.intp)]]
    if ssm:
        out[d <= 0.0] = 0.0  # on or inside the capsule: separation already lost
    else:
        zone = d < min_distance
        if zone.any():
            # Pure PFL (eq. 5): c sqrt(mu + h)/max|v_s| for every direction and s; a still segment never limits.
            _refine(S, zone.any(axis=1) & (S.vmax > 0.0))
            zk, zi = np.nonzero(zone)
            hz, vmax = h[zi], S.vmax[zk]
            root = np.where(hz == 0.0, np.sqrt(S.mu[zk]), np.sqrt(S.mu[zk] + hz))
            out[zk, zi] = np.where(vmax > 0.0, c[zi] * root / np.where(vmax > 0.0, vmax, 1.0), np.inf)
    return out, inner


# --------------------------------------------------------------------------------------------
# Sensorless PFL (segment.cpp: pfl_segment) -- per segment, independent of the points


def _quad(Q, x, y):
    return np.einsum("li,lij,lj->l", x, Q, y)


def _pfl_unit(S, h):
    """min over s of sqrt(v_s^T M(s) v_s/|v_s|^2 + h)/|v_s| per segment (+inf for a still segment)."""
    va, dv, Q0, Q1, Q2 = S.va, S.dv, S.Q0, S.Q1, S.Q2
    w = np.stack([np.einsum("li,li->l", va, va), 2.0 * np.einsum("li,li->l", va, dv),
                  np.einsum("li,li->l", dv, dv)], axis=1)
    n = np.stack([_quad(Q0, va, va), 2.0 * _quad(Q0, dv, va) + _quad(Q1, va, va),
                  _quad(Q0, dv, dv) + 2.0 * _quad(Q1, dv, va) + _quad(Q2, va, va),
                  _quad(Q1, dv, dv) + 2.0 * _quad(Q2, dv, va), _quad(Q2, dv, dv)], axis=1)
    n[:, :3] += h * w
    # Stationary points of N/V^2: roots of E = N'V - 2 N V' (degree 5). Every root's real part (clipped to
    # [0,1]) is a candidate with the endpoints: a candidate can only be >= the true minimum, and the
    # stationary points are among them.
    dn = n[:, 1:] * np.arange(1, 5)
    dw = w[:, 1:] * np.arange(1, 3)
    e = np.zeros((S.L, 6))
    for i in range(4):
        for j in range(3):
            e[:, i + j] += dn[:, i] * w[:, j]
    for i in range(5):
        for j in range(2):
            e[:, i + j] -= 2.0 * n[:, i] * dw[:, j]
    cands = []
    for k in range(S.L):  # per segment (14), not per pair
        coef = np.trim_zeros(e[k], "b")
        x = np.empty(0)
        if coef.size > 1:
            x = np.clip(np.polynomial.polynomial.polyroots(coef).real, 0.0, 1.0)
            de = np.polynomial.polynomial.polyder(coef)
            for _ in range(3):  # polish
                dd = np.polynomial.polynomial.polyval(x, de)
                ok = dd != 0.0
                step = np.where(ok, np.polynomial.polynomial.polyval(x, coef) / np.where(ok, dd, 1.0), 0.0)
                x = np.clip(x - step, 0.0, 1.0)
        row = np.full(7, 0.0)
        row[1] = 1.0
        row[2:2 + x.size] = x
        row[2 + x.size:] = x[0] if x.size else 0.0
        cands.append(row)
    s = np.array(cands)  # (L, 7)
    v = va[:, None, :] + s[..., None] * dv[:, None, :]
    v2 = np.einsum("lck,lck->lc", v, v)
    M = Q0[:, None] + s[..., None, None] * (Q1[:, None] + s[..., None, None] * Q2[:, None])
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_mass = np.maximum(np.einsum("lci,lcij,lcj->lc", v, M, v) / v2, 0.0)
        value = np.where(v2 > 0.0, np.sqrt(inv_mass + h) / np.sqrt(v2), np.inf)
    return value.min(axis=1)


# --------------------------------------------------------------------------------------------
# Public entry points


def _per_point(x, n, default=None):
    if x is None:
        return np.full(n, default) if default is not None else None
    x = np.asarray(x, dtype=np.float64)
    return np.full(n, float(x)) if x.ndim == 0 else x


def _solver(S, c, ssm, stop_time):
    return _Ratio(1.0 / stop_time, with_c=(not ssm) and bool((c > 0.0).any()), with_rho=bool((S.radius > 0.0).any()))


def numpy_pair_deltas(a, b, va, vb, maa, mab, mbb, radius, points, c, inv_human_mass=None, stop_time=0.5,
                      min_distance=0.05, criterion="mixed"):
    """The uncapped (L, N) matrix of pair deltas under mixed or ssm (+inf: the pair never limits)."""
    if criterion not in ("mixed", "ssm"):
        raise ValueError(f"criterion = {criterion!r}: expected 'mixed' or 'ssm' for pair deltas")
    S = segment_setup(a, b, va, vb, maa, mab, mbb, radius)
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    n = pts.shape[0]
    c = _per_point(c, n)
    ssm = criterion == "ssm"
    ev = _solver(S, c, ssm, stop_time)
    with np.errstate(all="ignore"):
        out, inner = _chunk_deltas(S, pts, c, _per_point(inv_human_mass, n, 0.0), ssm, ev, min_distance)
        out.reshape(-1)[inner[_ROW["idx"]].astype(np.intp)] = _newton_stage(inner, ev)
    return out


class _Best:
    """Running minimum per segment with the kernel's tie rule: strictly below the segment's best (which starts
    at 1 with no point) replaces it, and among equal values the lowest point index wins, as in an unpruned
    scan of the points in order."""

    def __init__(self, L):
        self.value = np.ones(L)
        self.point = np.full(L, -1)

    def add(self, seg, point, value):
        value = np.where(value >= 0.0, value, 0.0)  # NaN (overflow) must stop, not pass
        if value.size == 0:
            return
        order = np.lexsort((point, value, seg))  # by segment, then value, then point
        first = order[np.r_[True, seg[order][1:] != seg[order][:-1]]]
        k, v, i = seg[first], value[first], point[first]
        held = self.point[k]
        better = (v < self.value[k]) | ((v == self.value[k]) & (held >= 0) & (i < held))
        self.value[k[better]] = v[better]
        self.point[k[better]] = i[better]


def numpy_scale(a, b, va, vb, maa, mab, mbb, radius, points, c, inv_human_mass=None, stop_time=0.5,
                min_distance=0.05, criterion="mixed", chunk_pairs=1 << 15, batch_pairs=1 << 18):
    """Largest safe delta in [0,1] and the limiting (segment, point); (1.0, -1, -1) when nothing limits.

    Same arguments and meaning as cs.scale (docs/design.md §2), on raw arrays: a, b, va, vb (L,3);
    maa, mab, mbb (L,3,3); radius (L,), scalar or None; points (N,3); c (N,) or scalar;
    inv_human_mass None, scalar or (N,). Inputs are assumed valid (cs.Segments validates). Points are
    processed in chunks of about `chunk_pairs` pairs; the pairs that need Newton iterations are collected
    over chunks and solved in batches of about `batch_pairs`, so the iteration count's long tail is paid
    once per batch rather than once per chunk.
    """
    if criterion not in ("mixed", "ssm", "pfl"):
        raise ValueError(f"criterion = {criterion!r}: expected one of 'mixed', 'ssm', 'pfl'")
    S = segment_setup(a, b, va, vb, maa, mab, mbb, radius)
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    N = pts.shape[0]
    if N == 0 or S.L == 0:
        return 1.0, -1, -1
    c = _per_point(c, N)
    h = _per_point(inv_human_mass, N, 0.0)
    best = _Best(S.L)
    if criterion == "pfl":
        weakest = int(np.argmin(c))
        unit = _pfl_unit(S, float(h.min()))
        moving = np.isfinite(unit)  # a still segment never limits
        k = np.flatnonzero(moving)
        best.add(k, np.full(k.size, weakest), c[weakest] * unit[k])
    else:
        ssm = criterion == "ssm"
        ev = _solver(S, c, ssm, stop_time)
        step = max(1, chunk_pairs // S.L)
        pending, held = [], 0

        def solve(batch):
            P = np.concatenate(batch, axis=1)
            code = P[_ROW["idx"]].astype(np.int64)  # segment * N + point
            best.add(code // N, code % N, _newton_stage(P, ev))

        with np.errstate(all="ignore"):  # masked-out lanes may divide by zero; they are discarded
            for begin in range(0, N, step):
                end = min(N, begin + step)
                vals, inner = _chunk_deltas(S, pts[begin:end], c[begin:end], h[begin:end], ssm, ev, min_distance)
                j = np.argmin(vals, axis=1)
                best.add(np.arange(S.L), begin + j, vals[np.arange(S.L), j])
                if inner.shape[1]:
                    k, i = np.divmod(inner[_ROW["idx"]].astype(np.int64), end - begin)
                    inner[_ROW["idx"]] = k * N + begin + i
                    pending.append(inner)
                    held += inner.shape[1]
                if held >= batch_pairs:
                    solve(pending)
                    pending, held = [], 0
            if pending:
                solve(pending)
    limited = best.point >= 0
    if not limited.any():
        return 1.0, -1, -1
    k = int(np.argmin(np.where(limited, best.value, np.inf)))
    return float(best.value[k]), k, int(best.point[k])


# --------------------------------------------------------------------------------------------
# Timing on a synthetic two-arm scene


def synthetic_scene(num_points=5000, seed=0):
    """Two 7-joint serial arms (14 capsules; geometric Jacobians of revolute joints, so rigid by
    construction; SPD joint-space inertia; about 1 m/s at the tool) reaching toward a standing person
    whose surface is sampled 0.3-0.9 m in front of them. Returns (segment arrays dict, points, c)."""
    rng = np.random.default_rng(seed)
    dof = 7
    lengths = np.array([0.33, 0.10, 0.32, 0.10, 0.38, 0.09, 0.11])  # Panda-like
    segs = {k: [] for k in ("a", "b", "va", "vb", "maa", "mab", "mbb", "radius")}
    for y0 in (-0.4, 0.4):
        R = rng.normal(size=(dof, dof))
        Binv = np.linalg.inv(0.1 * R @ R.T + np.diag(np.linspace(3.0, 0.3, dof)))  # [kg m^2]
        qdot = rng.uniform(-0.6, 0.6, dof) * np.array([1, 1, 1, 1, 1.5, 2, 2])  # [rad/s]
        joints, axes = [np.array([0.0, y0, 0.5])], []
        direction = np.array([0.6, -0.2 * np.sign(y0), 0.8])
        for j in range(dof):
            z = rng.normal(size=3)
            axes.append(z / np.linalg.norm(z))
            direction = direction + rng.normal(scale=0.4, size=3) + np.array([0.1, 0.0, 0.2])
            direction /= np.linalg.norm(direction)
            joints.append(joints[-1] + lengths[j] * direction)
        for j in range(dof):  # link j spans joints j .. j+1 and moves with joints 0..j

            def jac(x, j=j):
                Jv = np.zeros((3, dof))
                for i in range(j + 1):
                    Jv[:, i] = np.cross(axes[i], x - joints[i])
                return Jv

            Ja, Jb = jac(joints[j]), jac(joints[j + 1])
            for key, val in zip(segs, (joints[j], joints[j + 1], Ja @ qdot, Jb @ qdot, Ja @ Binv @ Ja.T,
                                       Ja @ Binv @ Jb.T, Jb @ Binv @ Jb.T, 0.07 - 0.005 * j)):
                segs[key].append(val)
    segs = {k: np.array(v) for k, v in segs.items()}
    # Torso, head and two forearms as noisy ellipsoid surfaces, with per-region c = F_max/sqrt(k).
    parts = [((1.5, 0.0, 1.1), (0.12, 0.2, 0.3), 0.45), ((1.5, 0.0, 1.6), (0.1, 0.1, 0.12), 0.10),
             ((1.35, -0.3, 1.0), (0.25, 0.05, 0.05), 0.25), ((1.35, 0.3, 1.0), (0.25, 0.05, 0.05), 0.20)]
    counts = rng.multinomial(num_points, [0.55, 0.1, 0.175, 0.175])
    pts, cs_ = [], []
    for (centre, axes_, cval), m in zip(parts, counts):
        u = rng.normal(size=(m, 3))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        pts.append(np.array(centre) + u * np.array(axes_) + rng.normal(scale=0.003, size=(m, 3)))
        cs_.append(np.full(m, cval))
    return segs, np.concatenate(pts), np.concatenate(cs_)


def _time(fn, repeats):
    """Median wall and CPU time [s] of fn() over `repeats` calls, and its last result."""
    wall, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        cpu.append(time.process_time() - c0)
        wall.append(time.perf_counter() - t0)
    return float(np.median(wall)), float(np.median(cpu)), out


def main():
    try:
        import cobotsafe as cs
    except ImportError:  # the baseline alone
        cs = None
    print(f"numpy {np.__version__}; median of repeated calls, wall (CPU) [ms]; load average {os.getloadavg()[0]:.2f}")
    for n, repeats in ((5000, 15), (217_088, 3)):
        segs, pts, c = synthetic_scene(n)
        wall, cpu, res = _time(lambda: numpy_scale(**segs, points=pts, c=c), repeats)
        line = f"14 x {n:>7} points: numpy_scale {1e3 * wall:8.2f} ({1e3 * cpu:8.2f})  delta {res[0]:.12f} {res[1:]}"
        if cs is not None:
            seg = cs.Segments(**segs)
            k_wall, _, r = _time(lambda: cs.scale(seg, pts, c), 50)
            u_wall, _, _ = _time(lambda: cs.scale(seg, pts, c, prune=False), 5)
            line += (f" | cs.scale {1e3 * k_wall:.3f}, unpruned {1e3 * u_wall:.3f}  delta {r.delta:.12f}"
                     f" ({r.segment}, {r.point})  numpy/cs.scale {wall / k_wall:.0f}x")
        print(line)


if __name__ == "__main__":
    main()
