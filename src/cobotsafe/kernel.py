"""Python face of the C++ scaling kernel: input arrays with checked shapes, and the result record.

Values are checked once, in C++ (one source of truth for every message); this module checks the
shapes NumPy must hand over and converts names such as ``criterion="mixed"``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from . import _core
from .checks import flag, integer, real, real_array

CRITERIA = ("mixed", "ssm", "pfl")
SOLVERS = ("exact", "paper")
# The PFL term (docs/design.md §11): "energy" (default) holds in the multibody audit (docs/validation.md);
# "two_body" is the paper's eq. (2), which a coasting arm can exceed.
IMPACT_MODELS = ("energy", "two_body")
CONTACT_REACTIONS = ("torque_off", "brake")


def _owned(arr: np.ndarray) -> np.ndarray:
    """A read-only copy of `arr`: the caller's array may change later, the segments' may not."""
    arr = arr.copy()
    arr.flags.writeable = False
    return arr


# shape of each segment array; None is L, the segment count
_SHAPES = {"a": (None, 3), "b": (None, 3), "va": (None, 3), "vb": (None, 3), "maa": (None, 3, 3),
           "mab": (None, 3, 3), "mbb": (None, 3, 3), "radius": (None,)}


def _optional_scalar(name: str, value, unit: str) -> Optional[float]:
    """None, or `value` as a float (its range is checked in C++ where a model needs it)."""
    if value is None:
        return None
    return real(name, value, f"a number of {unit} (int or float, not bool) or None")


def _segment_array(name: str) -> property:
    slot = "_" + name

    def get(self) -> np.ndarray:
        return getattr(self, slot)

    def set_(self, value) -> None:
        # The kernel reads L rows of every array: a new array must have the shape of the old one (issue 19).
        setattr(self, slot, self._checked(name, value, len(self)))

    return property(get, set_, doc=f"({', '.join('L' if s is None else str(s) for s in _SHAPES[name])}) read-only "
                                   f"array; assigning a new one checks its shape (the kernel checks the values)")


class Segments:
    """Kinematics of L capsule segments at one instant, SI units, world frame.

    Segment k is a capsule whose axis runs from ``a[k]`` to ``b[k]`` (both fixed on one rigid body;
    ``a == b`` is a sphere) with radius ``radius[k]`` [m].

    a, b : (L, 3) [m]          axis endpoints
    va, vb : (L, 3) [m/s]      J_a qdot_n and J_b qdot_n, endpoint velocities under the nominal joint velocity
    maa, mab, mbb : (L, 3, 3) [1/kg]  J_a B^-1 J_a^T, J_a B^-1 J_b^T, J_b B^-1 J_b^T
    radius : (L,) [m], optional (default 0)
    kinetic_energy : [J] qdot_n^T B qdot_n / 2 of the whole robot, optional (None: not given); the default
        impact model ("energy") needs it; :meth:`Robot.segments` fills it
    braking_time : [s] time the drive takes to bring qdot_n to rest along its path, optional; the brake
        contact reaction needs it
    path_acceleration : (L,) [m/s^2] per segment, max over its axis points of |Jdot qdot_n| (how fast their speed
        changes along the path at qdot_n), optional; a contact reaction (t_r > 0, or brake) needs it

    Raises ValueError on wrong shapes or dtypes, NaN/inf, negative radius, mass blocks that are not symmetric
    positive semi-definite (maa, mbb and the 6x6 [[maa, mab], [mab^T, mbb]]) or that break rigidity.

    The arrays are read-only copies owned by the object. Assigning a new array to an attribute
    (``seg.radius = r``) checks its dtype and shape (L rows, L fixed at construction) and stores a copy;
    its values are checked by the kernel at every :func:`scale` call, as all the others are.
    """

    __slots__ = tuple("_" + name for name in _SHAPES) + ("_kinetic_energy", "_braking_time", "_path_acceleration")

    a = _segment_array("a")
    b = _segment_array("b")
    va = _segment_array("va")
    vb = _segment_array("vb")
    maa = _segment_array("maa")
    mab = _segment_array("mab")
    mbb = _segment_array("mbb")
    radius = _segment_array("radius")

    def __init__(self, a, b, va, vb, maa, mab, mbb, radius=None, *, kinetic_energy=None, braking_time=None,
                 path_acceleration=None):
        self._a = _owned(real_array("a", a, _SHAPES["a"]))
        count = self._a.shape[0]
        for name, value in (("b", b), ("va", va), ("vb", vb), ("maa", maa), ("mab", mab), ("mbb", mbb),
                            ("radius", radius)):
            setattr(self, "_" + name, self._checked(name, value, count))
        self.kinetic_energy = kinetic_energy
        self.braking_time = braking_time
        self.path_acceleration = path_acceleration
        _core.validate_segments(*self._arrays())

    @property
    def path_acceleration(self) -> Optional[np.ndarray]:
        """(L,) [m/s^2] read-only, or None (not given: a contact reaction then refuses)."""
        return self._path_acceleration

    @path_acceleration.setter
    def path_acceleration(self, value) -> None:
        self._path_acceleration = None if value is None else _owned(
            real_array("path_acceleration", value, (None,), len(self)))

    @property
    def kinetic_energy(self) -> Optional[float]:
        """[J] qdot_n^T B qdot_n / 2 of the robot, or None (not given: the energy model then refuses)."""
        return self._kinetic_energy

    @kinetic_energy.setter
    def kinetic_energy(self, value) -> None:
        self._kinetic_energy = _optional_scalar("kinetic_energy", value, "joules")

    @property
    def braking_time(self) -> Optional[float]:
        """[s] time to bring qdot_n to rest along the path, or None (not given: the brake reaction refuses)."""
        return self._braking_time

    @braking_time.setter
    def braking_time(self, value) -> None:
        self._braking_time = _optional_scalar("braking_time", value, "seconds")

    @staticmethod
    def _checked(name: str, value, count: int) -> np.ndarray:
        """A read-only float64 copy of segment array `name`, with `count` rows (radius: None is 0, a number is
        every segment's)."""
        if name == "radius":
            if value is None:
                value = np.zeros(count)
            elif np.ndim(value) == 0:
                value = np.full(count, real("radius", value))
        return _owned(real_array(name, value, _SHAPES[name], count))

    @classmethod
    def _trusted(cls, a, b, va, vb, maa, mab, mbb, radius, kinetic_energy=None, braking_time=None,
                 path_acceleration=None) -> "Segments":
        """Segments of arrays already float64, C-contiguous and of the right shapes, which the caller (Robot's
        per-call path) hands over and never writes again: made read-only here, not copied nor checked."""
        seg = object.__new__(cls)
        for slot, arr in zip(cls.__slots__, (a, b, va, vb, maa, mab, mbb, radius)):
            arr.flags.writeable = False
            setattr(seg, slot, arr)
        seg._kinetic_energy = kinetic_energy
        seg._braking_time = braking_time
        if path_acceleration is not None:
            path_acceleration.flags.writeable = False
        seg._path_acceleration = path_acceleration
        return seg

    def _arrays(self):
        return (self._a, self._b, self._va, self._vb, self._maa, self._mab, self._mbb, self._radius)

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
    impact_model: str = "energy"        # the PFL term's model (docs/design.md §11)
    contact_reaction_time: float = 0.0  # [s] t_r the energy model assumed
    contact_reaction: str = "torque_off"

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
        return np.full(count, real(name, value))
    return real_array(name, value, (None,), count, length="N")


def _choice(name: str, value, allowed: tuple) -> str:
    if not isinstance(value, str) or value not in allowed:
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
    impact_model: str = "energy",
    contact_reaction_time: float = 0.0,
    contact_reaction: str = "torque_off",
    stiffness=None,
) -> ScaleResult:
    """Largest delta in [0, 1] such that delta * qdot_n is safe for every segment and human point.

    points : (N, 3) [m] labelled human cloud; c : (N,) or scalar [sqrt(N*m)], F_max/sqrt(k) per point;
    inv_human_mass : None (clamped, 0), scalar or (N,) [1/kg]; stop_time T_s [s]; min_distance [m]:
    closer pairs follow pure PFL under "mixed". criterion: "mixed", "ssm" or "pfl"; solver: "exact"
    (global optimum) or "paper" (Algorithm 1, verified). time_budget [s]: when the call has run this long
    it stops with delta = 0 and status "stopped_time_budget" (None: no budget). See docs/design.md.

    impact_model: "energy" (default; needs ``segments.kinetic_energy``): the robot's whole kinetic energy may
    end up in the contact, the bound that holds in the multibody audit (docs/validation.md); "two_body": the
    paper's eq. (2) with the reflected mass at the contact, which a coasting arm can exceed.
    contact_reaction_time [s] (energy model): the drive keeps the velocity this long after a contact's onset,
    then does contact_reaction: "torque_off" (the robot coasts) or "brake" (stops along its path in
    ``segments.braking_time`` at full speed). stiffness : (N,) or scalar [N/m], k of each point's region;
    needed for a reaction time > 0 and for "brake". docs/design.md §11.
    """
    if not isinstance(segments, Segments):
        raise ValueError(f"segments is a {type(segments).__name__}: expected cobotsafe.Segments")
    pts = real_array("points", points, (None, 3), length="N")
    count = pts.shape[0]
    c_arr = _per_point("c", c, count, allow_none=False)
    h_arr = _per_point("inv_human_mass", inv_human_mass, count, allow_none=True)
    k_arr = _per_point("stiffness", stiffness, count, allow_none=True)
    params = _core.Parameters()
    # types here (cobotsafe.checks), values (ranges, finiteness) in C++
    params.stop_time = real("stop_time", stop_time, "a number of seconds (int or float, not bool)")
    params.min_distance = real("min_distance", min_distance, "a number of metres (int or float, not bool)")
    iterations = integer("paper_max_iterations", paper_max_iterations)
    if not 1 <= iterations <= _core.max_paper_iterations:  # C++ has the same check, but not beyond C's int range
        raise ValueError(f"paper_max_iterations = {iterations}: expected an integer in "
                         f"[1, {_core.max_paper_iterations}]")
    params.paper_max_iterations = iterations
    params.criterion = getattr(_core.Criterion, _choice("criterion", criterion, CRITERIA))
    params.solver = getattr(_core.Solver, _choice("solver", solver, SOLVERS))
    params.prune = flag("prune", prune)
    params.impact_model = getattr(_core.ImpactModel, _choice("impact_model", impact_model, IMPACT_MODELS))
    params.contact_reaction = getattr(_core.ContactReaction,
                                      _choice("contact_reaction", contact_reaction, CONTACT_REACTIONS))
    params.contact_reaction_time = real("contact_reaction_time", contact_reaction_time,
                                        "a number of seconds (int or float, not bool)")
    params.per_point = flag("per_point", per_point)
    if time_budget is not None:
        expected = "a number of seconds > 0 (int or float, not bool) or None (no budget)"
        budget = real("time_budget", time_budget, expected)
        if not (np.isfinite(budget) and budget > 0):
            raise ValueError(f"time_budget = {time_budget!r}: expected {expected}")
        params.time_budget = budget
    nan = float("nan")
    energy = segments.kinetic_energy
    braking = segments.braking_time
    result, segment_delta, point_delta, histogram = _core.scale(
        *segments._arrays(), pts, c_arr, h_arr, k_arr, nan if energy is None else energy,
        nan if braking is None else braking, segments.path_acceleration, params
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
        impact_model=impact_model,
        contact_reaction_time=params.contact_reaction_time,
        contact_reaction=contact_reaction,
    )
