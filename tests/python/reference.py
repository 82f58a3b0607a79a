"""Brute-force NumPy reference of the scaling kernel, written from docs/design.md §1-§2 only.

Nothing here follows the kernel's algorithm (no ratio A/L, no polynomials, no convexity): every
criterion is evaluated from its definition on a dense grid over s (GRID points), then refined by
golden section inside the two grid cells around the best grid point, as the shared test vectors
were made (../shared/testvectors/README.md). Every value returned is the criterion evaluated at
some s, so it can only be at or above the true minimum: a correct kernel is never above it.

The pure-PFL zone needs mu = min over s of lambda_min(M(s)); here it is sampled the same way with
numpy.linalg.eigvalsh (the kernel reports a certified lower bound of it, so again kernel <= here).

Also a seeded generator of physically consistent random cases: rigid segments built from a random
SPD joint-space inertia B and Jacobians with J_b = J_a - [r_ba]x J_omega.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import List, Optional, Sequence

import numpy as np

GRID = 2001              # [-] samples over s in [0, 1]
GOLDEN_ITERATIONS = 56   # [-] shrinks the two-cell bracket (1e-3) below 1e-14
_GOLDEN = (np.sqrt(5.0) - 1.0) / 2.0
CHUNK_PAIRS = 1024       # [-] pairs evaluated at once (memory ~ CHUNK_PAIRS * GRID * 3 doubles per temporary)

# Zones of a pair, as reported in RefResult.pair_zone.
RATIO, PFL_ZONE, INSIDE, SENSORLESS, AWAY = 0, 1, 2, 3, 4
ZONE_NAMES = ("ratio", "pure-PFL zone", "inside (ssm)", "sensorless pfl", "never approaches")


# ---------------------------------------------------------------------------------------------
# A case: the exact inputs of cs.scale, as plain arrays
# ---------------------------------------------------------------------------------------------
@dataclass
class Case:
    a: np.ndarray        # (L,3) [m]
    b: np.ndarray        # (L,3) [m]
    va: np.ndarray       # (L,3) [m/s]
    vb: np.ndarray       # (L,3) [m/s]
    maa: np.ndarray      # (L,3,3) [1/kg]
    mab: np.ndarray      # (L,3,3) [1/kg]
    mbb: np.ndarray      # (L,3,3) [1/kg]
    radius: np.ndarray   # (L,) [m]
    points: np.ndarray   # (N,3) [m]
    c: np.ndarray        # (N,) [sqrt(N*m)]
    inv_human_mass: Optional[np.ndarray] = None  # (N,) [1/kg] or None (clamped: 0)
    stop_time: float = 0.5       # [s]
    min_distance: float = 0.05   # [m]
    criterion: str = "mixed"
    seed: Optional[int] = None   # how the case was drawn, for reproductions
    index: Optional[int] = None

    @property
    def n_segments(self) -> int:
        return self.a.shape[0]

    @property
    def n_points(self) -> int:
        return self.points.shape[0]

    def segment_arrays(self) -> dict:
        return dict(a=self.a, b=self.b, va=self.va, vb=self.vb, maa=self.maa, mab=self.mab, mbb=self.mbb,
                    radius=self.radius)

    def scale_kwargs(self) -> dict:
        return dict(points=self.points, c=self.c, stop_time=self.stop_time, min_distance=self.min_distance,
                    criterion=self.criterion, inv_human_mass=self.inv_human_mass)

    def h(self) -> np.ndarray:
        return np.zeros(self.n_points) if self.inv_human_mass is None else np.asarray(self.inv_human_mass, float)

    def with_(self, **changes) -> "Case":
        return replace(self, **changes)

    def describe(self) -> str:
        """A paste-able reproduction (lists of Python floats print exactly)."""
        arrays = ", ".join(f"{k}=np.array({v.tolist()!r})" for k, v in self.segment_arrays().items())
        h = None if self.inv_human_mass is None else np.asarray(self.inv_human_mass).tolist()
        return (f"# seed={self.seed} index={self.index}\n"
                f"seg = cs.Segments({arrays})\n"
                f"res = cs.scale(seg, np.array({self.points.tolist()!r}), np.array({self.c.tolist()!r}), "
                f"stop_time={self.stop_time!r}, min_distance={self.min_distance!r}, "
                f"criterion={self.criterion!r}, inv_human_mass={h!r}, impact_model='two_body')")


@dataclass
class RefResult:
    delta: float
    segment: int
    point: int
    s: float
    segment_delta: np.ndarray   # (L,) capped at 1
    point_delta: np.ndarray     # (N,) capped at 1
    pair_delta: np.ndarray      # (L,N) uncapped, +inf where the pair cannot limit
    pair_s: np.ndarray          # (L,N) where the pair's minimum is
    pair_zone: np.ndarray       # (L,N) RATIO, PFL_ZONE, INSIDE, SENSORLESS or AWAY
    runner_up: float = np.inf   # smallest pair delta of any other (segment, point), uncapped

    @property
    def unambiguous(self) -> bool:
        """The limiting pair stands out by more than 1e-6 relative (so indices can be compared)."""
        return self.segment >= 0 and self.runner_up > self.delta * (1.0 + 1e-6) + 1e-12


# ---------------------------------------------------------------------------------------------
# Definitions (docs/design.md §1)
# ---------------------------------------------------------------------------------------------
def _quad(X: np.ndarray, x: np.ndarray) -> np.ndarray:
    """x^T X x over the last axis; X (P,3,3), x (P,S,3) -> (P,S)."""
    return np.einsum("psi,psi->ps", np.matmul(x, X), x)


def reflected_inverse_mass(maa, mab, mbb, s, x):
    """x^T M(s) x with M(s) = (1-s)^2 maa + s(1-s)(mab + mab^T) + s^2 mbb; x^T (mab + mab^T) x = 2 x^T mab x."""
    return (1.0 - s) ** 2 * _quad(maa, x) + 2.0 * s * (1.0 - s) * _quad(mab, x) + s ** 2 * _quad(mbb, x)


def mass_matrix(maa, mab, mbb, s):
    """M(s) for one segment at the samples s (S,) -> (S,3,3)."""
    s = np.asarray(s, float)[:, None, None]
    return (1.0 - s) ** 2 * maa + s * (1.0 - s) * (mab + mab.T) + s ** 2 * mbb


def closest_parameter(a, b, p):
    """argmin over s in [0,1] of |p - r_s| (0 for a sphere), by projection onto the axis. a, b (...,3)."""
    rba = b - a
    len2 = np.einsum("...i,...i->...", rba, rba)
    t = np.einsum("...i,...i->...", p - a, rba) / np.where(len2 > 0.0, len2, 1.0)
    return np.clip(np.where(len2 > 0.0, t, 0.0), 0.0, 1.0)


def surface_distance(a, b, radius, p):
    """d_pair = min over s of |p - r_s| - radius. a, b (...,3)."""
    closest = a + closest_parameter(a, b, p)[..., None] * (b - a)
    return np.linalg.norm(p - closest, axis=-1) - radius


# ---------------------------------------------------------------------------------------------
# Dense sampling + golden section, vectorised over independent problems
# ---------------------------------------------------------------------------------------------
def minimise_sampled(f, count: int, grid: int = GRID):
    """min over s in [0,1] of f for `count` independent functions.

    f(s) takes s of shape (count, S) and returns (count, S). The grid is refined by golden section
    inside [s_{i-1}, s_{i+1}] around the best grid point i. Returns (value, s), each (count,).
    """
    s_grid = np.linspace(0.0, 1.0, grid)
    values = f(np.broadcast_to(s_grid, (count, grid)))
    rows = np.arange(count)
    i = np.argmin(values, axis=1)
    best_v = values[rows, i]
    best_s = s_grid[i]
    lo = s_grid[np.maximum(i - 1, 0)]
    hi = s_grid[np.minimum(i + 1, grid - 1)]
    x1 = hi - _GOLDEN * (hi - lo)
    x2 = lo + _GOLDEN * (hi - lo)
    f1 = f(x1[:, None])[:, 0]
    f2 = f(x2[:, None])[:, 0]
    for _ in range(GOLDEN_ITERATIONS):
        left = f1 < f2  # the minimum lies in [lo, x2]
        hi = np.where(left, x2, hi)
        lo = np.where(left, lo, x1)
        new = np.where(left, hi - _GOLDEN * (hi - lo), lo + _GOLDEN * (hi - lo))
        fn = f(new[:, None])[:, 0]
        x2, f2, x1, f1 = (np.where(left, x1, new), np.where(left, f1, fn),
                          np.where(left, new, x2), np.where(left, fn, f2))
    for s_c, v_c in ((x1, f1), (x2, f2)):
        better = v_c < best_v
        best_v = np.where(better, v_c, best_v)
        best_s = np.where(better, s_c, best_s)
    return best_v, best_s


class _Pairs:
    """Segment-point pairs flattened into arrays of shape (P,1,3), (P,3,3) and (P,1)."""

    def __init__(self, a, b, va, vb, maa, mab, mbb, radius, p, c, h, stop_time):
        self.a, self.b, self.va, self.vb, self.p = (x[:, None, :] for x in (a, b, va, vb, p))
        self.maa, self.mab, self.mbb = maa, mab, mbb
        self.radius, self.c, self.h, self.T = (np.asarray(x, float)[:, None] for x in (radius, c, h, stop_time))

    def take(self, idx):
        out = object.__new__(_Pairs)
        for k, v in vars(self).items():
            setattr(out, k, v[idx])
        return out

    def ratio(self, s):
        """[d(s)/T_s + c sqrt(n^T M(s) n + h)] / v(s) where v(s) > 0, +inf elsewhere (design §2)."""
        t = s[..., None]
        w = self.p - (self.a + t * (self.b - self.a))
        D = np.linalg.norm(w, axis=-1)
        n = w / np.where(D > 0.0, D, 1.0)[..., None]
        v = np.einsum("psi,psi->ps", self.va + t * (self.vb - self.va), n)
        m_r = np.maximum(reflected_inverse_mass(self.maa, self.mab, self.mbb, s, n), 0.0)
        allowed = (D - self.radius) / self.T + self.c * np.sqrt(m_r + self.h)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(v > 0.0, allowed / np.where(v > 0.0, v, 1.0), np.inf)

    def sensorless(self, s):
        """c sqrt(v_s^T M(s) v_s / |v_s|^2 + h) / |v_s| where |v_s| > 0, +inf elsewhere (design §2, pfl)."""
        vs = self.va + s[..., None] * (self.vb - self.va)
        speed = np.linalg.norm(vs, axis=-1)
        u = vs / np.where(speed > 0.0, speed, 1.0)[..., None]
        m_r = np.maximum(reflected_inverse_mass(self.maa, self.mab, self.mbb, s, u), 0.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(speed > 0.0, self.c * np.sqrt(m_r + self.h) / np.where(speed > 0.0, speed, 1.0), np.inf)


def _chunked_minimum(pairs: _Pairs, method: str, count: int, grid: int):
    value = np.full(count, np.inf)
    where = np.zeros(count)
    for start in range(0, count, CHUNK_PAIRS):
        idx = np.arange(start, min(count, start + CHUNK_PAIRS))
        sub = pairs.take(idx)
        value[idx], where[idx] = minimise_sampled(getattr(sub, method), len(idx), grid)
    return value, where


def min_lambda(maa, mab, mbb, grid: int = GRID):
    """mu = min over s of lambda_min(M(s)) for each segment (L,) [1/kg], and the s where it is."""
    out_v = np.empty(len(maa))
    out_s = np.empty(len(maa))
    step = max(1, CHUNK_PAIRS // 4)
    for start in range(0, len(maa), step):
        blocks = tuple(x[start:start + step] for x in (maa, mab, mbb))
        out_v[start:start + step], out_s[start:start + step] = minimise_sampled(
            lambda s: _lambda_min(s, *blocks), len(blocks[0]), grid)
    return out_v, out_s


def _lambda_min(s, maa, mab, mbb):
    """lambda_min(M(s)) for s (L,S) and blocks (L,3,3) -> (L,S)."""
    t = s[..., None, None]
    M = ((1.0 - t) ** 2 * maa[:, None] + t * (1.0 - t) * (mab + np.swapaxes(mab, -1, -2))[:, None]
         + t ** 2 * mbb[:, None])
    return np.linalg.eigvalsh(M)[..., 0]


# ---------------------------------------------------------------------------------------------
# The reference kernel
# ---------------------------------------------------------------------------------------------
def reference_many(cases: Sequence[Case], grid: int = GRID) -> List[RefResult]:
    """reference_scale for many cases at once (their pairs are evaluated together, in chunks)."""
    ratio_rows, sensorless_rows = [], []   # (case, k, i) per pair sent to each minimiser
    zone_of, value_of, s_of = [], [], []
    for ci, case in enumerate(cases):
        L, N = case.n_segments, case.n_points
        zone = np.full((L, N), AWAY)
        value = np.full((L, N), np.inf)
        where = np.zeros((L, N))
        h = case.h()
        if N and case.criterion == "pfl":
            zone[:] = SENSORLESS
            sensorless_rows.extend((ci, k, -1) for k in range(L))
        elif N:
            d_pair = surface_distance(case.a[:, None], case.b[:, None], case.radius[:, None], case.points[None])
            for k in range(L):
                for i in range(N):
                    if case.criterion == "ssm" and d_pair[k, i] <= 0.0:
                        zone[k, i], value[k, i] = INSIDE, 0.0  # separation already lost
                        where[k, i] = 0.0
                    elif case.criterion == "mixed" and d_pair[k, i] < case.min_distance:
                        zone[k, i] = PFL_ZONE  # value below, once mu is known; s: the closest axis point
                        where[k, i] = closest_parameter(case.a[k], case.b[k], case.points[i])
                    else:
                        zone[k, i] = RATIO
                        ratio_rows.append((ci, k, i))
        zone_of.append(zone)
        value_of.append(value)
        s_of.append(where)

    # Ratio pairs (mixed beyond min_distance, ssm outside the capsule).
    if ratio_rows:
        rows = np.array(ratio_rows)
        pairs = _gather(cases, rows, use_c=True)
        v, s = _chunked_minimum(pairs, "ratio", len(rows), grid)
        for (ci, k, i), vv, ss in zip(ratio_rows, v, s):
            value_of[ci][k, i] = vv
            s_of[ci][k, i] = ss

    # Pure-PFL zone of mixed: c sqrt(mu + h) / max(|va|, |vb|).
    zone_segments = sorted({(ci, k) for ci, z in enumerate(zone_of) for k in np.nonzero((z == PFL_ZONE).any(1))[0]})
    if zone_segments:
        maa = np.array([cases[ci].maa[k] for ci, k in zone_segments])
        mab = np.array([cases[ci].mab[k] for ci, k in zone_segments])
        mbb = np.array([cases[ci].mbb[k] for ci, k in zone_segments])
        mu, _ = min_lambda(maa, mab, mbb, grid)
        for (ci, k), m in zip(zone_segments, mu):
            case = cases[ci]
            vmax = max(np.linalg.norm(case.va[k]), np.linalg.norm(case.vb[k]))
            if vmax <= 0.0:
                continue  # a segment at rest never limits
            h = case.h()
            for i in np.nonzero(zone_of[ci][k] == PFL_ZONE)[0]:
                value_of[ci][k, i] = case.c[i] * np.sqrt(max(m, 0.0) + h[i]) / vmax

    # Sensorless pfl: per segment, with unit c and the smallest 1/m_H of the cloud.
    if sensorless_rows:
        rows = np.array(sensorless_rows)
        pairs = _gather(cases, rows, use_c=False)
        v, s = _chunked_minimum(pairs, "sensorless", len(rows), grid)
        for (ci, k, _), vv, ss in zip(sensorless_rows, v, s):
            case = cases[ci]
            value_of[ci][k, :] = case.c * vv  # per point i: c_i * min_s (...)
            s_of[ci][k, :] = ss

    return [_finish(case, value_of[ci], s_of[ci], zone_of[ci]) for ci, case in enumerate(cases)]


def _gather(cases, rows, use_c: bool) -> _Pairs:
    """Pair arrays for rows (case, k, i); i = -1 (sensorless) means unit c and the cloud's smallest 1/m_H."""
    def seg(name):
        return np.array([getattr(cases[ci], name)[k] for ci, k, _ in rows])

    p = np.array([cases[ci].points[i] if i >= 0 else np.zeros(3) for ci, _, i in rows])
    if use_c:
        c = np.array([0.0 if cases[ci].criterion == "ssm" else cases[ci].c[i] for ci, _, i in rows])
        h = np.array([cases[ci].h()[i] for ci, _, i in rows])
    else:
        c = np.ones(len(rows))
        h = np.array([cases[ci].h().min() for ci, _, _ in rows])
    T = np.array([cases[ci].stop_time for ci, _, _ in rows])
    return _Pairs(seg("a"), seg("b"), seg("va"), seg("vb"), seg("maa"), seg("mab"), seg("mbb"), seg("radius"),
                  p, c, h, T)


def _finish(case: Case, value, where, zone) -> RefResult:
    L, N = value.shape
    if case.criterion == "pfl" and N:
        weakest = int(np.argmin(case.c))  # the limiting point is the most vulnerable region present
        per_segment = value[:, weakest]
        k = int(np.argmin(per_segment)) if L else -1
        best = per_segment[k] if L else np.inf
        # Only another segment can tie: every point with c_min gives the same value (the first is reported).
        runner = np.delete(per_segment, k).min(initial=np.inf) if L else np.inf
        seg_delta = np.minimum(per_segment, 1.0)
        point_delta = np.minimum(value.min(axis=0, initial=np.inf), 1.0)
        i = weakest
    else:
        flat = value.ravel()
        j = int(np.argmin(flat)) if flat.size else 0
        best = flat[j] if flat.size else np.inf
        runner = np.delete(flat, j).min(initial=np.inf) if flat.size else np.inf
        k, i = (j // N, j % N) if flat.size else (-1, -1)
        seg_delta = np.minimum(value.min(axis=1, initial=np.inf), 1.0)
        point_delta = np.minimum(value.min(axis=0, initial=np.inf), 1.0)
    if not best < 1.0:
        return RefResult(1.0, -1, -1, 0.0, seg_delta, point_delta, value, where, zone, runner)
    return RefResult(float(best), k, i, float(where[k, i]), seg_delta, point_delta, value, where, zone, runner)


def reference_scale(a, b, va, vb, maa, mab, mbb, radius, points, c, stop_time=0.5, min_distance=0.05,
                    criterion="mixed", inv_human_mass=None, grid: int = GRID) -> RefResult:
    """The largest safe delta by brute force, from the definitions of docs/design.md §1-§2."""
    f = lambda x: np.asarray(x, dtype=float)  # noqa: E731
    L = f(a).reshape(-1, 3).shape[0]
    pts = f(points).reshape(-1, 3)
    N = pts.shape[0]
    h = None if inv_human_mass is None else np.broadcast_to(f(inv_human_mass), (N,)).copy()
    case = Case(f(a).reshape(L, 3), f(b).reshape(L, 3), f(va).reshape(L, 3), f(vb).reshape(L, 3),
                f(maa).reshape(L, 3, 3), f(mab).reshape(L, 3, 3), f(mbb).reshape(L, 3, 3),
                np.broadcast_to(f(radius), (L,)).copy(), pts, np.broadcast_to(f(c), (N,)).copy(), h,
                float(stop_time), float(min_distance), criterion)
    return reference_many([case], grid)[0]


def pair_value_at(case: Case, k: int, i: int, s: float) -> float:
    """The criterion's bound on delta for pair (k, i) at axis position s (no minimisation).

    ratio pairs: [d/T + c sqrt(n^T M n + h)] / v; pfl: c_i sqrt(u^T M u + h_min)/|v_s|.
    """
    rows = np.array([(0, k, i if case.criterion != "pfl" else -1)])
    pairs = _gather([case], rows, use_c=case.criterion != "pfl")
    s_arr = np.array([[float(s)]])
    if case.criterion == "pfl":
        return float(case.c[i] * pairs.sensorless(s_arr)[0, 0])
    return float(pairs.ratio(s_arr)[0, 0])


# ---------------------------------------------------------------------------------------------
# Random physically consistent cases
# ---------------------------------------------------------------------------------------------
def _log_uniform(rng, lo, hi, size=None):
    return np.exp(rng.uniform(np.log(lo), np.log(hi), size))


def _skew(r):
    return np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])


def _unit(rng, size=None):
    v = rng.normal(size=(3,) if size is None else (size, 3))
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


@dataclass
class Segment:
    a: np.ndarray
    b: np.ndarray
    va: np.ndarray
    vb: np.ndarray
    maa: np.ndarray
    mab: np.ndarray
    mbb: np.ndarray
    radius: float
    omega: np.ndarray = field(default_factory=lambda: np.zeros(3))  # [rad/s] angular velocity of the body


def random_segment(rng, radius: Optional[float] = None, length: Optional[float] = None,
                   sphere_probability: float = 0.15, centre=None, speed: Optional[float] = None) -> Segment:
    """A rigid link segment with physically consistent velocities and inverse-mass blocks.

    radius / length: fixed values, or None for random ones (length 0, a sphere, with
    sphere_probability). speed: max(|va|, |vb|) [m/s] (random 0.1..3 when None; 0: at rest).
    """
    nv = int(rng.integers(3, 9))
    # Joint-space inertia: random orthogonal basis, eigenvalues over two decades.
    Q, _ = np.linalg.qr(rng.normal(size=(nv, nv)))
    B = (Q * _log_uniform(rng, 0.1, 10.0, nv)) @ Q.T
    B = 0.5 * (B + B.T)
    if length is None:
        length = 0.0 if rng.uniform() < sphere_probability else rng.uniform(0.05, 0.5)
    centre = rng.uniform(-0.3, 0.3, 3) if centre is None else np.asarray(centre, float)
    rba = length * _unit(rng)
    a = centre - 0.5 * rba
    b = a + rba if length > 0.0 else a.copy()
    rba = b - a  # exactly the difference the kernel will see
    J_a = rng.normal(size=(3, nv))
    J_w = rng.normal(size=(3, nv)) * rng.uniform(0.2, 3.0)
    J_b = J_a - _skew(rba) @ J_w  # both endpoints on one rigid body (ERRATA §8)
    Binv = np.linalg.inv(B)
    Binv = 0.5 * (Binv + Binv.T)
    maa, mab, mbb = J_a @ Binv @ J_a.T, J_a @ Binv @ J_b.T, J_b @ Binv @ J_b.T
    # Scale the inertia so that the reflected masses are of a robot link: 1..30 kg.
    scale = (np.trace(maa) / 3.0) / _log_uniform(rng, 1.0 / 30.0, 1.0)
    maa, mab, mbb = maa / scale, mab / scale, mbb / scale
    maa, mbb = 0.5 * (maa + maa.T), 0.5 * (mbb + mbb.T)
    qdot = rng.normal(size=nv)
    va, vb, omega = J_a @ qdot, J_b @ qdot, J_w @ qdot
    vmax = max(np.linalg.norm(va), np.linalg.norm(vb))
    target = _log_uniform(rng, 0.1, 3.0) if speed is None else float(speed)
    k = target / vmax if vmax > 0 else 0.0
    va, vb, omega = va * k, vb * k, omega * k
    if radius is None:
        radius = 0.0 if rng.uniform() < 0.4 else rng.uniform(0.02, 0.12)
    return Segment(a, b, va, vb, maa, mab, mbb, float(radius), omega)


def random_point_near(rng, seg: Segment, distance: float) -> np.ndarray:
    """A point about `distance` from the capsule surface (negative: inside), off a random axis point."""
    s0 = rng.uniform()
    return seg.a + s0 * (seg.b - seg.a) + (seg.radius + distance) * _unit(rng)


def random_case(rng, criterion: str = "mixed", radius: Optional[bool] = None, human_mass: Optional[bool] = None,
                n_segments=(1, 3), n_points=(1, 6), beyond_min_distance: bool = False,
                toward_probability: float = 0.5, seed=None, index=None) -> Case:
    """A random scene: 1-3 rigid segments and 1-6 human points at 0.02..1.5 m (some closer).

    radius / human_mass: True, False, or None for random. beyond_min_distance: every pair at least
    1e-3 m beyond min_distance. toward_probability: chance that a segment's motion is turned toward
    one of the points (so that delta is often below 1).
    """
    L = int(rng.integers(n_segments[0], n_segments[1] + 1))
    N = int(rng.integers(n_points[0], n_points[1] + 1))
    with_radius = rng.uniform() < 0.6 if radius is None else radius
    segs = [random_segment(rng, radius=None if with_radius else 0.0) for _ in range(L)]
    if with_radius:  # at least one capsule has a radius
        if all(s.radius == 0.0 for s in segs):
            segs[0].radius = rng.uniform(0.02, 0.12)
    min_distance = float(rng.choice([0.05, 0.05, 0.05, 0.0, 0.1]))
    stop_time = float(_log_uniform(rng, 0.1, 1.0))

    points = []
    for _ in range(N):
        seg = segs[int(rng.integers(L))]
        u = rng.uniform()
        if beyond_min_distance or u < 0.75:
            d = _log_uniform(rng, 0.02, 1.5)
        elif u < 0.92:
            d = rng.uniform(0.0, 0.1)  # close: the pure-PFL zone for mixed, tight for ssm
        else:
            d = -rng.uniform(0.0, max(seg.radius, 0.01))  # inside the capsule or on the axis side
        points.append(random_point_near(rng, seg, d))
    points = np.array(points)

    # Turn some segments' motion toward a point: rescale it so that the axis velocity points at it.
    for seg in segs:
        if rng.uniform() < toward_probability:
            target = points[int(rng.integers(N))]
            mid = 0.5 * (seg.a + seg.b)
            direction = target - mid
            nd = np.linalg.norm(direction)
            vmid = 0.5 * (seg.va + seg.vb)
            if nd > 0 and np.linalg.norm(vmid) > 0:
                # Add a translation toward the point (a rigid motion stays rigid) and keep the speed.
                add = direction / nd * np.linalg.norm(vmid) * rng.uniform(0.5, 2.0)
                seg.va, seg.vb = seg.va + add, seg.vb + add
                speed = _log_uniform(rng, 0.1, 3.0)
                k = speed / max(np.linalg.norm(seg.va), np.linalg.norm(seg.vb))
                seg.va, seg.vb, seg.omega = seg.va * k, seg.vb * k, seg.omega * k

    case = Case(
        a=np.array([s.a for s in segs]), b=np.array([s.b for s in segs]),
        va=np.array([s.va for s in segs]), vb=np.array([s.vb for s in segs]),
        maa=np.array([s.maa for s in segs]), mab=np.array([s.mab for s in segs]),
        mbb=np.array([s.mbb for s in segs]), radius=np.array([s.radius for s in segs]),
        points=points, c=np.zeros(N), inv_human_mass=None, stop_time=stop_time, min_distance=min_distance,
        criterion=criterion, seed=seed, index=index)

    # Points closer than min_distance + 1e-3 are pushed out when every pair must lie beyond it;
    # pairs within 1e-7 of a zone boundary are nudged so that rounding cannot pick the zone.
    d_pair = surface_distance(case.a[:, None], case.b[:, None], case.radius[:, None], case.points[None])
    for i in range(N):
        for _ in range(50):
            if beyond_min_distance:
                bad = d_pair[:, i].min() < min_distance + 1e-3
            else:
                bad = (np.abs(d_pair[:, i] - min_distance) < 1e-7).any() or (np.abs(d_pair[:, i]) < 1e-7).any()
            if not bad:
                break
            k = int(np.argmin(d_pair[:, i]))
            case.points[i] = random_point_near(rng, segs[k], min_distance + _log_uniform(rng, 0.002, 1.0))
            d_pair[:, i] = surface_distance(case.a, case.b, case.radius, case.points[i])

    # c per body region, sometimes the same for every point.
    if rng.uniform() < 0.3:
        case.c = np.full(N, _log_uniform(rng, 0.05, 2.0))
    else:
        case.c = _log_uniform(rng, 0.05, 2.0, N)
    with_mass = rng.uniform() < 0.5 if human_mass is None else human_mass
    if with_mass:
        h = 1.0 / _log_uniform(rng, 1.0, 75.0, N)  # 1/m_H of body regions, 1..75 kg
        if rng.uniform() < 0.2:
            h[rng.uniform(size=N) < 0.5] = 0.0     # some regions clamped
        case.inv_human_mass = h
    return case


def random_cases(seed: int, count: int, **kwargs) -> List[Case]:
    """`count` cases drawn from one seed; case j can be redrawn alone with random_case_at(seed, j)."""
    return [random_case_at(seed, j, **kwargs) for j in range(count)]


def random_case_at(seed: int, index: int, **kwargs) -> Case:
    rng = np.random.default_rng([seed, index])
    return random_case(rng, seed=seed, index=index, **kwargs)
