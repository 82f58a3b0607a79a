"""Python face of the C++ scaling kernel, with the C++ names and shapes (include/cobotsafe/types.hpp).

The types are the C++ ones, bound in cobotsafe._core: :class:`Parameters`, :class:`Result` (with its
:class:`LimitingPair` and :class:`Status`), :class:`Workspace`, and the enums :class:`Criterion`, :class:`Solver`,
:class:`ImpactModel`, :class:`ContactReaction`, :class:`CloudIssue`. This module adds the inputs' Python
face, :class:`Segments` (SegmentsView) and :class:`Human` (HumanView), which check dtypes and shapes, and
:func:`scale`, the one-shot convenience. The hot loop uses a :class:`Workspace` it sizes once::

    ws = cs.Workspace(max_segments, max_points)
    result = cs.Result()
    status = ws.scale(segments, human, params, result)   # fills result in place

Values (ranges, finiteness, rigidity) are checked once, in C++, by the call itself; its finding
(``Result.issue``) is the ValueError's message. The defaults are C++'s: :data:`DEFAULTS`.
"""

from __future__ import annotations

import functools
import threading
from typing import Optional

import numpy as np

from . import _core
from .checks import flag, integer, real, real_array

Criterion = _core.Criterion
Solver = _core.Solver
ImpactModel = _core.ImpactModel
ContactReaction = _core.ContactReaction
Status = _core.Status
CloudIssue = _core.CloudIssue
Parameters = _core.Parameters
LimitingPair = _core.LimitingPair
Result = _core.Result
InputIssue = _core.InputIssue

# The names, in the binding's (C++) order: the one list of each.
CRITERIA = tuple(member.name for member in Criterion)
SOLVERS = tuple(member.name for member in Solver)
# The PFL term (docs/design.md §11): "energy" (default) holds in the multibody audit (docs/validation.md);
# "two_body" is the paper's eq. (2), which a coasting arm can exceed.
IMPACT_MODELS = tuple(member.name for member in ImpactModel)
CONTACT_REACTIONS = tuple(member.name for member in ContactReaction)


class _Defaults:
    """The C++ Parameters' defaults, read-only: ``cs.DEFAULTS.stop_time`` [s], ``cs.DEFAULTS.min_distance`` [m], ..."""

    __slots__ = ()

    def __getattr__(self, name: str):
        return getattr(Parameters(), name)

    def __setattr__(self, name: str, value) -> None:
        raise AttributeError(f"cobotsafe.DEFAULTS is read-only (it reads C++'s Parameters): set {name} on a "
                             f"cobotsafe.Parameters() instead")

    def __repr__(self) -> str:
        return f"DEFAULTS: {Parameters()!r}"


DEFAULTS = _Defaults()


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
        self._view = None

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

    __slots__ = tuple("_" + name for name in _SHAPES) + ("_kinetic_energy", "_braking_time", "_path_acceleration",
                                                         "_view")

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
        _core.validate_segments(self._arrays())

    @property
    def path_acceleration(self) -> Optional[np.ndarray]:
        """(L,) [m/s^2] read-only, or None (not given: a contact reaction then refuses)."""
        return self._path_acceleration

    @path_acceleration.setter
    def path_acceleration(self, value) -> None:
        self._path_acceleration = None if value is None else _owned(
            real_array("path_acceleration", value, (None,), len(self)))
        self._view = None

    @property
    def kinetic_energy(self) -> Optional[float]:
        """[J] qdot_n^T B qdot_n / 2 of the robot, or None (not given: the energy model then refuses)."""
        return self._kinetic_energy

    @kinetic_energy.setter
    def kinetic_energy(self, value) -> None:
        self._kinetic_energy = _optional_scalar("kinetic_energy", value, "joules")
        self._view = None

    @property
    def braking_time(self) -> Optional[float]:
        """[s] time to bring qdot_n to rest along the path, or None (not given: the brake reaction refuses)."""
        return self._braking_time

    @braking_time.setter
    def braking_time(self, value) -> None:
        self._braking_time = _optional_scalar("braking_time", value, "seconds")
        self._view = None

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
        seg._view = None
        return seg

    def _arrays(self) -> "_core.SegmentArrays":
        """The arrays as the kernel reads them (SegmentsView), shapes checked by the binding; kept until an
        attribute is assigned."""
        if self._view is None:
            nan = float("nan")
            self._view = _core.segment_arrays(
                self._a, self._b, self._va, self._vb, self._maa, self._mab, self._mbb, self._radius,
                nan if self._kinetic_energy is None else self._kinetic_energy,
                nan if self._braking_time is None else self._braking_time, self._path_acceleration)
        return self._view

    def __len__(self) -> int:
        return self.a.shape[0]

    def __repr__(self) -> str:
        return f"Segments(count={len(self)}, max radius={self.radius.max(initial=0.0):.3f} m)"


def _per_point(name: str, value, count: int, allow_none: bool) -> Optional[np.ndarray]:
    if value is None:
        if allow_none:
            return None
        raise ValueError(f"{name} is missing: expected a value per point")
    if np.ndim(value) == 0:
        return np.full(count, real(name, value))
    return real_array(name, value, (None,), count, length="N")


class Human:
    """The labelled human points at one instant (HumanView), SI units, world frame.

    points : (N, 3) [m]; c : (N,) or scalar [sqrt(N*m)], F_max/sqrt(k) of each point's body region;
    inv_human_mass : None (0: clamped, quasi-static), scalar or (N,) [1/kg]; stiffness : None, scalar or (N,)
    [N/m], k of each point's region (the energy model with a reaction time, and the brake reaction, need it).

    Arrays already float64 and C-contiguous are used as given, not copied (a depth frame is large): the kernel
    reads their values at each call and checks them there. Raises ValueError on a wrong dtype or shape.
    """

    __slots__ = ("points", "c", "inv_human_mass", "stiffness")

    def __init__(self, points, c, inv_human_mass=None, stiffness=None):
        self.points = real_array("points", points, (None, 3), length="N")
        count = self.points.shape[0]
        self.c = _per_point("c", c, count, allow_none=False)
        self.inv_human_mass = _per_point("inv_human_mass", inv_human_mass, count, allow_none=True)
        self.stiffness = _per_point("stiffness", stiffness, count, allow_none=True)

    def __len__(self) -> int:
        return self.points.shape[0]

    def __repr__(self) -> str:
        return f"Human(count={len(self)})"


def _size(name: str, value) -> int:
    n = integer(name, value)
    if n < 0:
        raise ValueError(f"{name} = {n}: expected a count >= 0")
    return n


_NO_HUMAN = object()   # scale_cloud takes arrays, not a Human


def _check_call_types(segments, params, result, human=_NO_HUMAN) -> None:
    """The types of a Workspace call's segments, human (scale), parameters and result, in that order (ValueError
    naming the first that is wrong)."""
    if not isinstance(segments, Segments):
        raise ValueError(f"segments is a {type(segments).__name__}: expected cobotsafe.Segments")
    if human is not _NO_HUMAN and not isinstance(human, Human):
        raise ValueError(f"human is a {type(human).__name__}: expected cobotsafe.Human")
    if not isinstance(params, Parameters):
        raise ValueError(f"params is a {type(params).__name__}: expected cobotsafe.Parameters")
    if not isinstance(result, Result):
        raise ValueError(f"result is a {type(result).__name__}: expected cobotsafe.Result")


class Workspace:
    """The kernel's memory (cobotsafe::Workspace) for up to max_segments segments and max_points points,
    allocated once here: the caller's, for the hot loop (one caller at a time; a monitor owns one).

    threads (1 to cobotsafe._core.max_threads): the pair scan of each call is split by segments over this many
    threads, the caller and threads - 1 workers started here; the result, limiting pair and every count are bit
    for bit those of one thread (docs/design.md §9). Calls with per-point deltas scan on one thread.
    """

    __slots__ = ("_workspace",)

    def __init__(self, max_segments: int, max_points: int, threads: int = 1):
        max_segments = _size("max_segments", max_segments)
        max_points = _size("max_points", max_points)
        if max_points > _core.max_workspace_points:
            raise ValueError(f"max_points = {max_points}: expected at most {_core.max_workspace_points}")
        threads = integer("threads", threads)
        if not 1 <= threads <= _core.max_threads:
            raise ValueError(f"threads = {threads}: expected 1 to {_core.max_threads}")
        self._workspace = _core.Workspace(max_segments, max_points, threads)

    @property
    def max_segments(self) -> int:
        return self._workspace.max_segments

    @property
    def max_points(self) -> int:
        return self._workspace.max_points

    @property
    def threads(self) -> int:
        return self._workspace.threads

    def scale(self, segments: "Segments", human: Human, params: Parameters, result: Result) -> Status:
        """cobotsafe::scale: fills `result` (a :class:`Result`, reused from call to call) and returns its status,
        ``Status.ok`` or ``Status.stopped_time_budget`` (delta = 0). Invalid values, and more segments or points
        than the workspace holds, raise ValueError naming the quantity, index and value."""
        _check_call_types(segments, params, result, human)
        return self._workspace.scale(segments._arrays(), human.points, human.c, human.inv_human_mass,
                                     human.stiffness, params, result)

    def scale_cloud(self, segments: "Segments", xyz, labels, table_c, table_inv_mass, table_stiffness,
                    params: Parameters, result: Result) -> Status:
        """cobotsafe::scale on a LabelledCloudView (cobotsafe/cloud.hpp): a sensor's cloud read in place, e.g. NumPy
        views of a PointCloud2's buffer (xyz (N, 3) float32/float64 and labels (N,) integer or float region codes, any
        strides), with each point's c [sqrt(N m)], 1/m_H [1/kg] (None: 0) and k [N/m] (None where not needed) its
        region's entry of the tables (float64, one per code). The same result, bit for bit, as scale() on the Human
        that load_cloud makes of it, without the conversion's copy (docs/design.md §18); a bad point or table entry
        raises ValueError naming it. A dtype or byte order it does not read is a TypeError (the caller converts)."""
        _check_call_types(segments, params, result)
        return _core.scale_cloud(self._workspace, segments._arrays(), xyz, labels, table_c, table_inv_mass,
                                 table_stiffness, params, result)

    def check_cloud(self, xyz, labels, regions: int):
        """load_cloud's checks alone (cobotsafe::check_labelled_cloud), nothing written, on this workspace's threads:
        (CloudIssue, index of the first offending point). A dtype it does not read is a TypeError."""
        return _core.check_cloud(xyz, labels, regions, self._workspace)

    def load_cloud(self, xyz, labels, table_c, table_inv_mass, points_out, c_out, inv_mass_out, codes_out):
        """cobotsafe::load_labelled_cloud (cobotsafe/cloud.hpp) split over this workspace's threads: a sensor's
        cloud (xyz (N, 3) float32/float64 and labels (N,) integer or float codes, any strides, e.g. views of a
        PointCloud2's buffer) converted into the float64 outputs and checked in one pass. Returns (CloudIssue,
        index of the first offending point); a dtype the loader does not take is a TypeError (the caller converts).
        Not while a scale() call runs on this workspace."""
        return _core.load_cloud(xyz, labels, table_c, table_inv_mass, points_out, c_out, inv_mass_out, codes_out,
                                self._workspace)

    def __repr__(self) -> str:
        return f"Workspace(max_segments={self.max_segments}, max_points={self.max_points}, threads={self.threads})"


def _enum(name: str, value, kind):
    """A member of enum `kind` from itself or its name."""
    if isinstance(value, kind):
        return value
    if isinstance(value, str) and value in kind.__members__:
        return kind[value]
    raise ValueError(f"{name} = {value!r}: expected one of {', '.join(repr(m) for m in kind.__members__)}")


def parameters(*, stop_time=DEFAULTS.stop_time, min_distance=DEFAULTS.min_distance, criterion="mixed",
               solver="exact", paper_max_iterations=DEFAULTS.paper_max_iterations, prune=DEFAULTS.prune,
               per_point=DEFAULTS.per_point, time_budget=None, impact_model="energy",
               contact_reaction_time=DEFAULTS.contact_reaction_time, contact_reaction="torque_off") -> Parameters:
    """A :class:`Parameters` from Python values, their types checked here (names for the enums, None for no
    time budget), their ranges by the kernel at each call."""
    params = Parameters()
    params.stop_time = real("stop_time", stop_time, "a number of seconds (int or float, not bool)")
    params.min_distance = real("min_distance", min_distance, "a number of metres (int or float, not bool)")
    iterations = integer("paper_max_iterations", paper_max_iterations)
    if not 1 <= iterations <= _core.max_paper_iterations:  # C++ has the same check, but not beyond C's int range
        raise ValueError(f"paper_max_iterations = {iterations}: expected an integer in "
                         f"[1, {_core.max_paper_iterations}]")
    params.paper_max_iterations = iterations
    params.criterion = _enum("criterion", criterion, Criterion)
    params.solver = _enum("solver", solver, Solver)
    params.prune = flag("prune", prune)
    params.per_point = flag("per_point", per_point)
    params.impact_model = _enum("impact_model", impact_model, ImpactModel)
    params.contact_reaction = _enum("contact_reaction", contact_reaction, ContactReaction)
    params.contact_reaction_time = real("contact_reaction_time", contact_reaction_time,
                                        "a number of seconds (int or float, not bool)")
    if time_budget is not None:  # as in C++, 0 is no budget; a negative or non-finite one the kernel rejects
        params.time_budget = real("time_budget", time_budget,
                                  "a number of seconds >= 0 (int or float, not bool; 0: no budget) or None")
    return params


_PARAMETER_NAMES = ("stop_time", "min_distance", "criterion", "solver", "paper_max_iterations", "prune", "per_point",
                    "time_budget", "impact_model", "contact_reaction_time", "contact_reaction")


@functools.lru_cache(maxsize=64)
def _checked_parameters(key: tuple) -> Parameters:
    return parameters(**dict(zip(_PARAMETER_NAMES, (value for _, value in key))))


def _parameters_of(*values) -> Parameters:
    """parameters() of the one-shot scale()'s arguments, checked once for each distinct set: a loop of calls with
    the same keywords pays the checks once. Keyed by type and value, so that 1 and True (equal and of equal hash)
    stay apart; the Parameters is scale()'s own and never handed out, so it is not changed after the check."""
    try:
        return _checked_parameters(tuple((type(v), v) for v in values))
    except TypeError:   # an unhashable value (a list, ...): checked (and rejected) without the cache
        return parameters(**dict(zip(_PARAMETER_NAMES, values)))


# The one-shot scale() keeps one workspace per thread (the kernel runs without the GIL: two Python threads may be
# in it at once), grown when a call needs more: allocation at set-up, not in the kernel.
_local = threading.local()


def _workspace_for(segments: int, points: int) -> Workspace:
    ws = getattr(_local, "workspace", None)
    if ws is None or ws.max_segments < segments or ws.max_points < points:
        ws = Workspace(max(segments, ws.max_segments if ws else 0), max(points, ws.max_points if ws else 0))
        _local.workspace = ws
    return ws


def scale(
    segments: Segments,
    points,
    c,
    stop_time: float = DEFAULTS.stop_time,
    min_distance: float = DEFAULTS.min_distance,
    criterion: str = "mixed",
    solver: str = "exact",
    inv_human_mass=None,
    *,
    per_point: bool = False,
    paper_max_iterations: int = DEFAULTS.paper_max_iterations,
    prune: bool = True,
    time_budget: Optional[float] = None,
    impact_model: str = "energy",
    contact_reaction_time: float = 0.0,
    contact_reaction: str = "torque_off",
    stiffness=None,
) -> Result:
    """Largest delta in [0, 1] such that delta * qdot_n is safe for every segment and human point: the
    one-shot form of :meth:`Workspace.scale` (a workspace per thread, sized on demand).

    points : (N, 3) [m] labelled human cloud; c : (N,) or scalar [sqrt(N*m)], F_max/sqrt(k) per point;
    inv_human_mass : None (clamped, 0), scalar or (N,) [1/kg]; stop_time T_s [s]; min_distance [m]:
    closer pairs follow pure PFL under "mixed". criterion: "mixed", "ssm" or "pfl" (or a :class:`Criterion`);
    solver: "exact" (global optimum) or "paper" (Algorithm 1, verified). time_budget [s]: when the call has run
    this long it stops with delta = 0 and status ``Status.stopped_time_budget`` (None or 0: no budget). See
    docs/design.md.

    impact_model: "energy" (default; needs ``segments.kinetic_energy``): the robot's whole kinetic energy may
    end up in the contact, the bound that holds in the multibody audit (docs/validation.md); "two_body": the
    paper's eq. (2) with the reflected mass at the contact, which a coasting arm can exceed.
    contact_reaction_time [s] (energy model): the drive keeps the velocity this long after a contact's onset,
    then does contact_reaction: "torque_off" (the robot coasts) or "brake" (stops along its path in
    ``segments.braking_time`` at full speed). stiffness : (N,) or scalar [N/m], k of each point's region;
    needed for a reaction time > 0 and for "brake". docs/design.md §11.

    Returns a :class:`Result`: ``delta``, ``limiting`` (the pair that sets it; segment and point -1 when nothing
    limits), ``status``, the counts, and ``segment_delta`` (L,), ``point_delta`` (N,) with per_point, and
    ``paper_iteration_histogram``.
    """
    if not isinstance(segments, Segments):
        raise ValueError(f"segments is a {type(segments).__name__}: expected cobotsafe.Segments")
    human = Human(points, c, inv_human_mass, stiffness)
    params = _parameters_of(stop_time, min_distance, criterion, solver, paper_max_iterations, prune, per_point,
                            time_budget, impact_model, contact_reaction_time, contact_reaction)
    result = Result()
    _workspace_for(len(segments), len(human)).scale(segments, human, params, result)
    return result
