"""Python face of the C++ scaling kernel: input arrays with checked shapes, and the result record.

Values are checked once, in C++ (one source of truth for every message); this module checks the
shapes NumPy must hand over and converts names such as ``criterion="mixed"``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from . import _core

CRITERIA = ("mixed", "ssm", "pfl")
SOLVERS = ("exact", "paper")


def _array(name: str, value, shape: tuple, count: Optional[int] = None, length: str = "L") -> np.ndarray:
    """`value` as a C-contiguous float64 array of `shape` (None: any length, named `length` in messages,
    that must equal `count` when given). No copy is made when the input already is C-contiguous float64.
    """
    try:
        arr = np.ascontiguousarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} could not be read as an array of floats: {exc}") from None
    if arr.size == 0 and shape[0] is None and all(s is not None for s in shape[1:]):
        arr = arr.reshape((0,) + tuple(shape[1:]))  # an empty list is an empty cloud (or no segments)
    expected = tuple(length if s is None else s for s in shape)
    if arr.ndim != len(shape) or any(s is not None and arr.shape[i] != s for i, s in enumerate(shape)):
        raise ValueError(f"{name} has shape {arr.shape}: expected {expected}".replace("'", ""))
    if count is not None and arr.shape[0] != count:
        raise ValueError(f"{name} has {arr.shape[0]} rows: expected {count} (one per entry of the first array)")
    return arr


class Segments:
    """Kinematics of L capsule segments at one instant, SI units, world frame.

    Segment k is a capsule whose axis runs from ``a[k]`` to ``b[k]`` (both fixed on one rigid body;
    ``a == b`` is a sphere) with radius ``radius[k]`` [m].

    a, b : (L, 3) [m]          axis endpoints
    va, vb : (L, 3) [m/s]      J_a qdot_n and J_b qdot_n, endpoint velocities under the nominal joint velocity
    maa, mab, mbb : (L, 3, 3) [1/kg]  J_a B^-1 J_a^T, J_a B^-1 J_b^T, J_b B^-1 J_b^T
    radius : (L,) [m], optional (default 0)

    Raises ValueError on wrong shapes, NaN/inf, negative radius, mass blocks that are not symmetric
    positive semi-definite (maa, mbb and the 6x6 [[maa, mab], [mab^T, mbb]]) or that break rigidity.
    """

    __slots__ = ("a", "b", "va", "vb", "maa", "mab", "mbb", "radius")

    def __init__(self, a, b, va, vb, maa, mab, mbb, radius=None):
        self.a = _array("a", a, (None, 3))
        count = self.a.shape[0]
        self.b = _array("b", b, (None, 3), count)
        self.va = _array("va", va, (None, 3), count)
        self.vb = _array("vb", vb, (None, 3), count)
        self.maa = _array("maa", maa, (None, 3, 3), count)
        self.mab = _array("mab", mab, (None, 3, 3), count)
        self.mbb = _array("mbb", mbb, (None, 3, 3), count)
        if radius is None:
            radius = np.zeros(count)
        elif np.ndim(radius) == 0:
            radius = np.full(count, float(radius))
        self.radius = _array("radius", radius, (None,), count)
        _core.validate_segments(*self._arrays())

    def _arrays(self):
        return (self.a, self.b, self.va, self.vb, self.maa, self.mab, self.mbb, self.radius)

    def __len__(self) -> int:
        return self.a.shape[0]

    def __repr__(self) -> str:
        return f"Segments(count={len(self)}, max radius={self.radius.max(initial=0.0):.3f} m)"


@dataclass(frozen=True)
class ScaleResult:
    """Output of :func:`scale`. Indices are -1 and delta is 1 when nothing limits."""

    delta: float            # [-] largest safe scaling of the nominal joint velocity, in [0, 1]
    segment: int            # [-] limiting segment
    point: int              # [-] limiting human point
    s: float                # [-] position of the limiting axis point, 0 at a, 1 at b
    distance: float         # [m] distance from the point to the capsule surface at s
    approach_speed: float   # [m/s] nominal approach speed there; pfl: |v_s|; pure-PFL pairs: max |v_s|
    c: float                # [sqrt(N*m)] c of the limiting point
    segment_delta: np.ndarray             # (L,) [-] delta of each segment
    point_delta: Optional[np.ndarray]     # (N,) [-] delta of each point, when per_point=True
    iterations: int         # [-] most Algorithm 1 iterations of any pair (solver="paper"), else 0
    iteration_histogram: np.ndarray       # [k] pairs needing k iterations; entry k_max+1: cap reached
    pairs_solved: int       # [-] pairs handed to the per-pair solver (the rest were pruned by bounds)
    paper_fallbacks: int    # [-] pairs whose Algorithm 1 delta failed verification and was replaced
    criterion: str
    solver: str
    status: str = "ok"      # "ok", or "stopped_time_budget": the call ran out of time_budget, delta = 0
    reordered: bool = False  # the cloud was copied in grid order first (every pruned call; the same result)

    @property
    def limited(self) -> bool:
        return self.segment >= 0

    @property
    def timed_out(self) -> bool:
        """The call stopped at its time budget: delta = 0 proves nothing about the scene, it is a stop."""
        return self.status == "stopped_time_budget"


def _per_point(name: str, value, count: int, allow_none: bool) -> Optional[np.ndarray]:
    if value is None:
        if allow_none:
            return None
        raise ValueError(f"{name} is missing: expected a value per point")
    if np.ndim(value) == 0:
        return np.full(count, float(value))
    return _array(name, value, (None,), count, length="N")


def _choice(name: str, value, allowed: tuple) -> str:
    if value not in allowed:
        raise ValueError(f"{name} = {value!r}: expected one of {', '.join(repr(a) for a in allowed)}")
    return value


def scale(
    segments: Segments,
    points,
    c,
    stop_time: float = 0.5,
    min_distance: float = 0.05,
    criterion: str = "mixed",
    solver: str = "exact",
    inv_human_mass=None,
    *,
    per_point: bool = False,
    paper_max_iterations: int = 10,
    prune: bool = True,
    time_budget: Optional[float] = None,
) -> ScaleResult:
    """Largest delta in [0, 1] such that delta * qdot_n is safe for every segment and human point.

    points : (N, 3) [m] labelled human cloud; c : (N,) or scalar [sqrt(N*m)], F_max/sqrt(k) per point;
    inv_human_mass : None (clamped, 0), scalar or (N,) [1/kg]; stop_time T_s [s]; min_distance [m]:
    closer pairs follow pure PFL under "mixed". criterion: "mixed", "ssm" or "pfl"; solver: "exact"
    (global optimum) or "paper" (Algorithm 1, verified). time_budget [s]: when the call has run this long
    it stops with delta = 0 and status "stopped_time_budget" (None: no budget). See docs/design.md.
    """
    if not isinstance(segments, Segments):
        raise ValueError(f"segments is a {type(segments).__name__}: expected cobotsafe.Segments")
    pts = _array("points", points, (None, 3), length="N")
    count = pts.shape[0]
    c_arr = _per_point("c", c, count, allow_none=False)
    h_arr = _per_point("inv_human_mass", inv_human_mass, count, allow_none=True)
    params = _core.Parameters()
    try:
        params.stop_time = float(stop_time)
        params.min_distance = float(min_distance)
        params.paper_max_iterations = int(paper_max_iterations)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"stop_time, min_distance and paper_max_iterations must be numbers: {exc}") from None
    params.criterion = getattr(_core.Criterion, _choice("criterion", criterion, CRITERIA))
    params.solver = getattr(_core.Solver, _choice("solver", solver, SOLVERS))
    params.prune = bool(prune)
    params.per_point = bool(per_point)
    if time_budget is not None:
        budget = float(time_budget) if isinstance(time_budget, (int, float)) and not isinstance(time_budget, bool) \
            else float("nan")
        if not (np.isfinite(budget) and budget > 0):
            raise ValueError(f"time_budget = {time_budget!r}: expected a number of seconds > 0 or None (no budget)")
        params.time_budget = budget
    result, segment_delta, point_delta, histogram = _core.scale(
        *segments._arrays(), pts, c_arr, h_arr, params
    )
    lp = result.limiting
    return ScaleResult(
        delta=result.delta,
        segment=lp.segment,
        point=lp.point,
        s=lp.s,
        distance=lp.distance,
        approach_speed=lp.approach_speed,
        c=lp.c,
        segment_delta=segment_delta,
        point_delta=point_delta,
        iterations=result.paper_iterations,
        iteration_histogram=histogram[: params.paper_max_iterations + 2],
        pairs_solved=result.pairs_solved,
        paper_fallbacks=result.paper_fallbacks,
        criterion=criterion,
        solver=solver,
        status=result.status,
        reordered=result.reordered,
    )
