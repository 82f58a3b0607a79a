"""The online safety monitor: latest joint state + latest labelled cloud -> delta, every cycle.

    mon = Monitor(robot, cfg)                   # or Monitor.from_config(cfg)
    mon.joint_state(stamp, q, dq_nominal)       # [s], [rad], [rad/s] (nominal qdot_n of the executed trajectory)
    mon.cloud(stamp, points, labels)            # [s], (N, 3) [m] robot base frame, (N,) codes into cfg.regions
    out = mon.step(now)                         # MonitorOutput: delta, ok, reason, limiting pair, ages, timing

Inputs are checked when they arrive (shape, finite values, joint limits, label codes, stamps increasing and
not in the future); a rejected input is counted in `mon.rejected` and makes its stream unusable until a newer
valid input arrives (cobotsafe.monitor.watchdog). A cycle computes delta only from usable inputs no older than
the watchdog's limits, with every capsule radius inflated by the latency allowance (docs/monitor.md §4), and
emits delta = 0 with the reason otherwise, and when the compute time exceeds its bound.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable, Dict, Optional

import numpy as np

from ..checks import flag, real, real_array
from ..clamping import ClampingModel
from ..contact import ContactModel
from ..kernel import CloudIssue, Human, LimitingPair, Result, Workspace, parameters
from ..stopping.curve import select_curve, speed_ratio
from . import watchdog as wd
from .config import CellConfig, resolve_config
from .skeletons import SkeletonInput


def _views_immutable_bytes(array) -> bool:
    """Whether `array` views a bytes object (through views and memoryviews), whose contents cannot change: a decoded
    message's buffer, which the monitor may then read in place until the next cloud."""
    obj = array
    for _ in range(64):
        if isinstance(obj, bytes):
            return True
        if isinstance(obj, memoryview):
            return obj.readonly and isinstance(obj.obj, bytes)
        obj = getattr(obj, "base", None)
        if obj is None:
            return False
    return False


@dataclass(frozen=True)
class MonitorOutput:
    """One cycle's result (SI units). When nothing limits, or the cycle stopped before computing, the limiting
    pair's segment and point are -1, segment_name is "", surface_distance nan and region None."""

    stamp: float                 # [s] the cycle's time (`now`)
    delta: float                 # [-] emitted scaling in [0, 1]: min(kernel_delta, ramp_limit), 0 when not ok
    ok: bool                     # delta was computed from fresh valid inputs within the compute bound
    reason: str                  # "" when ok, else one of cobotsafe.monitor.watchdog.REASONS
    detail: str                  # human-readable reason ("" when ok)
    kernel_delta: float          # [-] kernel delta for the current inputs with the allowance (nan if not computed)
    ramp_limit: float            # [-] the recovery ramp's cap at this cycle (1 when not ramping)
    # the kernel's limiting pair (cobotsafe.LimitingPair; segment and point -1 when nothing limits or the cycle
    # stopped); its distance is to the INFLATED capsule, what the kernel used
    limiting: LimitingPair
    segment_name: str            # "" when none
    surface_distance: float      # [m] distance to the capsule itself: distance + allowance[segment] (nan: none)
    region: Optional[str]        # body region of the limiting point
    joint_age: float             # [s] now - joint state stamp (nan if none)
    cloud_age: float             # [s] now - cloud stamp (nan if none)
    compute_time: float          # [s] measured compute time of this cycle
    joint_stamp: float           # [s] stamp of the joint state used (nan if none)
    cloud_stamp: float           # [s] stamp of the cloud used (nan if none; [skeleton] without a cloud: the frame's)
    points: int                  # [-] human points in the cloud used
    human_allowance: float       # [m] e_h: how far a human point may have moved (nan if not computed)
    allowance: Optional[np.ndarray] = None    # (L,) [m] radius inflation per segment (None if not computed)
    q: Optional[np.ndarray] = None            # (nq,) [rad] joint positions used
    point_delta: Optional[np.ndarray] = None  # (N,) [-] per-point kernel delta, when requested
    clamped: Optional[np.ndarray] = None      # (N,) bool: the point took the quasi-static limits ([geometry] only)

    def row(self) -> Dict[str, object]:
        """The scalar fields, for CSV and logs: the limiting pair's flat (segment, point; s, distance,
        approach_speed and c nan when nothing limits)."""
        lim = self.limiting
        pair = {"segment": lim.segment, "point": lim.point}
        for name in ("s", "distance", "approach_speed", "c"):
            pair[name] = getattr(lim, name) if lim.segment >= 0 else _NAN
        return {k: pair[k] if k in pair else getattr(self, k) for k in CSV_FIELDS}


CSV_FIELDS = ("stamp", "delta", "ok", "reason", "kernel_delta", "ramp_limit", "segment", "segment_name", "point",
              "s", "distance", "surface_distance", "approach_speed", "c", "region", "joint_age", "cloud_age",
              "compute_time", "joint_stamp", "cloud_stamp", "points", "human_allowance")

_NAN = float("nan")


def allowance_radii(radius, va, vb, maa, mbb, *, human_allowance: float, robot_time: float, criterion: str,
                    mode: str, stop_time: float, c_max: float, h_max: float, out=None) -> np.ndarray:
    """(L,) [m] the radius inflation E_k of docs/monitor.md §4.

    e_k = human_allowance + v_k * robot_time, v_k = max(|va_k|, |vb_k|) [m/s] (bounds every point of segment
    k under delta <= 1). mode "distance": E_k = e_k (covers the change of distance only). mode "certified":
    E_k = max(2 e_k, e_k + (sqrt(rho_k^2 + 4 e_k (a_k + b_k)) - rho_k) / 2) with a_k = T_s v_k and, for
    "mixed", b_k = T_s c_max sqrt(lambda_k + h_max), lambda_k = max(tr maa_k, tr mbb_k) >= the largest
    eigenvalue of M(s) on the segment; it also covers the change of the approach direction and of the
    reflected mass along it. criterion "pfl" does not use distance: E = 0.
    """
    L = len(radius)
    out = np.empty(L) if out is None else out
    if criterion == "pfl":
        out[:] = 0.0
        return out
    speed = np.maximum(np.sqrt(np.einsum("ij,ij->i", va, va)), np.sqrt(np.einsum("ij,ij->i", vb, vb)))  # v_k
    e = speed * robot_time
    e += human_allowance
    if mode == "distance":
        out[:] = e
        return out
    ab = stop_time * speed                                         # a_k [m]
    if criterion == "mixed":
        lam = np.maximum(np.trace(maa, axis1=1, axis2=2), np.trace(mbb, axis1=1, axis2=2))
        ab += stop_time * c_max * np.sqrt(lam + h_max)             # + b_k [m]
    np.multiply(e, 4.0 * ab, out=out)
    out += radius * radius
    np.sqrt(out, out=out)
    out -= radius
    out *= 0.5
    out += e
    np.maximum(out, 2.0 * e, out=out)
    return out


class Monitor:
    """The safety monitor of one cell. Not thread-safe: feed and step it from one thread.

    clock: optional callable -> [s] on the stamps' time base, used to reject inputs stamped in the future
    when they arrive (they are also checked against each cycle's `now`). timer: callable -> [s], the
    compute-time source that decides overruns (default time.perf_counter); compute_hook: called inside the
    timed section. Tests inject both: a timer that reads 0 makes δ independent of the machine's load, one
    that a hook advances makes a controlled overrun. The kernel's own time budget reads the real clock (it
    cannot read a Python callable), so it is armed only with the default timer.
    """

    def __init__(self, robot, config, *, clock: Optional[Callable[[], float]] = None,
                 timer: Callable[[], float] = time.perf_counter, compute_hook: Optional[Callable[[], None]] = None):
        cfg: CellConfig = resolve_config(config)
        self.config = cfg
        self.robot = robot
        self._clock = clock
        self._timer = timer
        # an injected timer alone decides overruns: the kernel's budget on the real clock would stop a call that
        # the injected timer says was on time (a loaded machine's cycle, then δ = 0 in a test comparing values)
        self._kernel_budget = timer is time.perf_counter
        self._hook = compute_hook
        skel = cfg.skeleton
        self._use_cloud = skel is None or skel.with_cloud      # [skeleton] alone: no cloud input
        self.watchdog = wd.Watchdog(cfg.watchdog, cloud=self._use_cloud,
                                    skeleton_age=None if skel is None else skel.max_age)
        safety = cfg.safety
        self._criterion, self._solver = safety.criterion, safety.solver
        self._stop_time, self._min_distance = safety.stop_time, safety.min_distance
        self._mode = safety.allowance
        # [s] time over which the allowance must hold beyond the inputs' ages: compute bound + actuation delay
        self._latency = cfg.watchdog.max_compute_time + safety.actuation_delay + cfg.watchdog.clock_tolerance
        self._human_speed = safety.human_speed
        self._human_extra = safety.human_speed * safety.stop_time if safety.human_motion_during_stop else 0.0
        # T_s from the measured curve of the robot's payload class, evaluated each cycle at the nominal speed ratio,
        # which bounds the actual one under delta <= 1 (docs/design.md §15); None: the constant stop_time
        self._motion_during_stop = safety.human_motion_during_stop
        self._stop_curve = (select_curve(safety.stop_time_curve, robot.payload_mass) if safety.stop_time_curve
                            else None)
        self._velocity_limit = np.asarray(robot.velocity_limit, dtype=np.float64)
        # per label code: c [sqrt(N*m)] and 1/m_H [1/kg] (np.take tables)
        model = cfg.contact_model()
        self._c_table, self._h_table = model.coefficients(cfg.regions)
        self._regions = cfg.regions
        # people as skeletons (docs/human.md §11): checked, tracked and sampled when they arrive
        self.skeletons = (None if skel is None else
                          SkeletonInput(skel, model, cfg.regions, safety.human_speed))
        self._quasi_static = not self._h_table.any()   # all 1/m_H = 0: the kernel's default, no per-point array
        self._c_max = float(self._c_table.max())
        self._h_max = float(self._h_table.max())
        self._c_max_clamped, self._h_max_clamped = self._c_max, self._h_max
        # [geometry]: each cycle decides per point clamped (the tables above) or free (the transient ones), §16 of
        # docs/design.md; the allowance then bounds the larger transient c and 1/m_H
        self._clamping = self._clamping_model(cfg, robot)
        if self._clamping is not None:
            free = ContactModel("transient", scale=cfg.contact.c_scale, table=cfg.contact.regions)
            self._c_free_table, self._h_free_table = free.coefficients(cfg.regions)
            # a free point's c at most the largest quasi-static one: the certified allowance, which grows with c_max,
            # then stays the all-clamped cell's (the hand's transient c is below it; the torso's would double it)
            np.minimum(self._c_free_table, self._c_max, out=self._c_free_table)
            self._quasi_static = False
            self._h_max = max(self._h_max, float(self._h_free_table.max()))
        # the PFL term (docs/design.md §11). The certified allowance's bound on the PFL speed, c_max sqrt(lambda +
        # h_max), also bounds the energy model's c' v (Cauchy-Schwarz: v^2 <= lambda q^T B q), so it holds for both.
        self._impact_model = safety.impact_model
        if safety.impact_model == "energy" and getattr(robot, "inertia", "exact") != "exact":
            raise ValueError(f"safety.impact_model = 'energy' with robot.inertia = {robot.inertia!r}: the M/2 option "
                             f"is an ablation of the two-body bound; expected safety.impact_model = 'two_body'")
        self._reaction_time = safety.contact_reaction_time if safety.impact_model == "energy" else 0.0
        self._k_table = np.array([model.region(name).k for name in cfg.regions], dtype=np.float64)  # [N/m]
        # the kernel's parameters, once; each cycle sets its per-point flag and time budget
        self._params = parameters(stop_time=safety.stop_time, min_distance=safety.min_distance,
                                  criterion=safety.criterion, solver=safety.solver, impact_model=safety.impact_model,
                                  contact_reaction_time=self._reaction_time)
        self._lower = np.asarray(robot.lower, dtype=np.float64)
        self._upper = np.asarray(robot.upper, dtype=np.float64)
        self._nq = robot.nq
        self._radius = np.asarray(robot.radius, dtype=np.float64)
        self._inflated = np.empty(len(self._radius))
        self._extra = np.empty(len(self._radius))
        # inputs (the latest accepted of each stream)
        self._q = self._dq = None
        self._new_q = self._new_dq = None
        self._capacity = 0
        self._workspace = Workspace(len(self._radius), 0, cfg.cycle.threads)   # the kernel's memory, grown with the cloud buffers
        self._points = np.empty((0, 3))
        self._labels = np.empty(0, dtype=np.int32)
        self._slack = self._reach = self._c_free = self._h_free = self._c_used = self._h_used = np.empty(0)
        self._xyz = np.empty((3, 0))
        self._clamped = np.empty(0, dtype=bool)
        self._clamping_ready = -1      # the cloud size the per-cloud clamping buffers hold (-1: none)
        self._cloud_c_max = 0.0
        self._free_before = np.empty(0, dtype=np.intp)   # the points the last cycle on this cloud gave transient c
        self._skeleton_rows = None     # (the skeleton frame's samples, their first row) in the buffers, or None
        self._c = np.empty(0)
        self._h = np.empty(0)
        self._k = np.empty(0)
        self._n = 0
        # A cloud that views an immutable message (bytes: what the bag reader and the Zenoh subscriber hand over) is
        # read by the kernel in place, (points, labels), when nothing else needs the points converted (no [geometry],
        # no [skeleton]): checked when it arrives, no copy (docs/design.md §18). None: the buffers above hold it.
        self._read_in_place = self._clamping is None and self.skeletons is None
        self._view = None
        self._last_now = -math.inf
        self.cycles = 0
        self._clouds_loaded = 0        # accepted clouds so far (identifies the cloud a cycle uses)
        self._overran_cloud = -1       # the accepted cloud whose latest kernel call overran (-1: none)

    def _larger_all_clamped(self, seg, res, clamped, n, reacting, e_h, joint_age, stop_time, t0, first):
        """The geometry's result, or the all-clamped one (every point quasi-static, with its own allowance) when its δ
        is larger: both are safe, so the larger is, and the transient c and 1/m_H of the free points enlarge the
        certified allowance (b_k of docs/monitor.md §4), which can cost more than they gain. Run only where the
        all-clamped allowance is smaller for some segment (else the geometry's δ is the larger: the kernel's δ falls
        with the radius and rises with c and 1/m_H) and where the time left holds 2 x the first call (`first` [s])
        and 1 ms more; marks every point clamped when the all-clamped result is taken."""
        extra = np.empty_like(self._extra)
        allowance_radii(self._radius, seg.va, seg.vb, seg.maa, seg.mbb, human_allowance=e_h,
                        robot_time=max(joint_age, 0.0) + self._latency, criterion=self._criterion, mode=self._mode,
                        stop_time=stop_time, c_max=self._c_max_clamped, h_max=self._h_max_clamped, out=extra)
        if not (extra < self._extra).any():
            return res
        budget = self.config.watchdog.max_compute_time - (self._timer() - t0)
        if budget < 2.0 * first + 1e-3:
            return res
        self._params.time_budget = budget if self._kernel_budget else 0.0
        geometry_radius = seg.radius
        seg.radius = self._radius + extra
        other = Result()
        self._workspace.scale(seg, Human(self._points[:n], self._c[:n], self._h[:n], self._k[:n] if reacting else None),
                              self._params, other)
        if other.timed_out or not other.delta > res.delta:
            seg.radius = geometry_radius
            return res
        self._extra[:] = extra
        clamped[:] = True
        return other

    @staticmethod
    def _clamping_model(cfg: CellConfig, robot) -> Optional[ClampingModel]:
        geo = cfg.geometry
        if geo is None:
            return None
        names = tuple(robot.segment_names)
        pinch = []
        for i, name in enumerate(geo.pinch_segments):
            if name not in names:
                raise ValueError(f"geometry.pinch_segments[{i}] = {name!r}: expected a segment of the robot "
                                 f"({', '.join(names)})")
            pinch.append(names.index(name))
        return ClampingModel(geo.shapes, cfg.regions, robot.segment_joints, thickness=geo.thickness,
                             margin=geo.margin, pinch_segments=pinch)

    @classmethod
    def from_config(cls, config, **kwargs) -> "Monitor":
        cfg = resolve_config(config)
        return cls(cfg.load_robot(), cfg, **kwargs)

    # -- bookkeeping ---------------------------------------------------------------------------
    @property
    def rejected(self) -> Dict[str, int]:
        """"<stream>.<reason>" -> number of inputs rejected (e.g. "cloud.non_finite", "joint_state.out_of_order")."""
        return dict(self.watchdog.rejected)

    @property
    def stops(self) -> Dict[str, int]:
        """reason -> number of cycles that emitted delta = 0 for it."""
        return dict(self.watchdog.stops)

    def reject(self, kind: str, reason: str, detail: str) -> None:
        """Count an input an adapter could not even decode (kind "joint_state" or "cloud"); poisons the stream."""
        stream = {"joint_state": self.watchdog.joint, "cloud": self.watchdog.cloud,
                  "skeleton": self.watchdog.skeleton}.get(kind)
        if stream is None:
            raise ValueError(f"kind = {kind!r}: expected 'joint_state', 'cloud' or 'skeleton'")
        self.watchdog.reject(stream, reason, detail)

    def latest_cloud(self):
        """(stamp [s], points (N, 3) [m], labels (N,)) copies of the usable human points, or None: the cloud's,
        then with [skeleton] the skeleton's samples, as the kernel indexes them; the stamp is the outputs'
        cloud_stamp (the cloud's; a [skeleton] cell without a cloud: the skeleton frame's)."""
        dog = self.watchdog
        points, labels = [], []
        if self._use_cloud:
            if not dog.cloud.valid:
                return None
            if self._view is not None:
                points.append(np.asarray(self._view[0], dtype=np.float64))
                labels.append(np.asarray(self._view[1]).astype(np.int32))
            else:
                points.append(self._points[: self._n])
                labels.append(self._labels[: self._n])
        if self.skeletons is not None:
            if not dog.skeleton.valid:
                return None
            points.append(self.skeletons.points)
            labels.append(self.skeletons.labels)
        return self._human_stamp(), np.concatenate(points), np.concatenate(labels).astype(np.int32)

    def _human_stamp(self) -> float:
        """[s] the stamp the outputs carry as cloud_stamp: the cloud's, or a [skeleton] cell's frame without one."""
        st = self.watchdog.cloud if self._use_cloud else self.watchdog.skeleton
        return _NAN if st.stamp is None else st.stamp

    # -- inputs --------------------------------------------------------------------------------
    def _received(self, received: Optional[float]) -> Optional[float]:
        if received is not None:
            return real("received", received, "a receipt time [s] (int or float, not bool) or None")
        return None if self._clock is None else real("clock()", self._clock(), "a time [s] (int or float, not bool)")

    def joint_state(self, stamp: float, q, dq_nominal, *, received: Optional[float] = None) -> bool:
        """Offer a joint state: stamp [s] (sensor time), q [rad|m] measured, dq_nominal [rad/s|m/s] the nominal
        velocity of the trajectory being executed. Returns True when accepted; a rejected one is counted."""
        dog, stream = self.watchdog, self.watchdog.joint
        bad = dog.check_stamp(stream, stamp, self._received(received))
        if bad is None:
            bad = self._check_joints(q, dq_nominal)
        if bad is not None:
            dog.reject(stream, *bad)
            return False
        self._q, self._dq = self._new_q, self._new_dq
        stream.accept(float(stamp))
        return True

    def _check_joints(self, q, dq):
        names = self.robot.joint_names
        try:  # numbers only (cobotsafe.checks): strings, booleans, complex values are rejected, not converted
            q = real_array("q", q).copy()    # copies: the caller may reuse its buffers
            dq = real_array("dq_nominal", dq).copy()
        except ValueError as exc:
            return "shape", f"joint state rejected: {exc}"
        for label, arr in (("q", q), ("dq_nominal", dq)):
            if arr.shape != (self._nq,):
                return "shape", f"{label} has shape {arr.shape}: expected ({self._nq},), one per joint"
            finite = np.isfinite(arr)
            if not finite.all():
                i = int(np.flatnonzero(~finite)[0])
                return "non_finite", f"{label}[{i}] ({names[i]}) = {arr[i]}: expected a finite value"
        outside = (q < self._lower) | (q > self._upper)
        if outside.any():
            i = int(np.flatnonzero(outside)[0])
            return "limits", (f"q[{i}] ({names[i]}) = {q[i]:.6g} is outside the joint limits "
                              f"[{self._lower[i]:.6g}, {self._upper[i]:.6g}]")
        self._new_q, self._new_dq = q, dq
        return None

    def cloud(self, stamp: float, points, labels, *, received: Optional[float] = None) -> bool:
        """Offer a labelled cloud: stamp [s] (capture time), points (N, 3) [m] in the robot base frame (any float
        dtype, strided views welcome: converted once into the monitor's buffer; views of a message's bytes, as the bag
        reader and the Zenoh subscriber give, are checked here and read in place by the kernel when the cell has no
        [geometry] and no [skeleton]), labels (N,) integer codes into cfg.regions (integral floats accepted). Returns True when accepted; a rejected one is counted."""
        dog, stream = self.watchdog, self.watchdog.cloud
        bad = dog.check_stamp(stream, stamp, self._received(received))
        if bad is None:
            bad = self._load_cloud(points, labels)
        if bad is not None:
            dog.reject(stream, *bad)
            return False
        stream.accept(float(stamp))
        self._clouds_loaded += 1
        return True

    def skeleton(self, stamp: float, keypoints, *, ids=None, confidence=None,
                 received: Optional[float] = None) -> bool:
        """Offer a skeleton frame (the cell's [skeleton] section): stamp [s] (capture time), keypoints (P, K, 3) [m]
        in the robot base frame, every person seen at that stamp in the set's keypoint order ((K, 3): one person),
        ids (P,) distinct track ids (default 0..P-1: the producer keeps each person's place), confidence (P, K) [-]
        or None. Returns True when accepted; a rejected frame (lost keypoints, bone lengths, jumps:
        cobotsafe.human.track) is counted as "skeleton.<reason>" and stops the cycles (invalid_skeleton)."""
        if self.skeletons is None:
            raise ValueError("Monitor.skeleton: the cell has no [skeleton] section: expected one naming the "
                             "keypoint set (docs/monitor.md §2)")
        dog, stream = self.watchdog, self.watchdog.skeleton
        bad = dog.check_stamp(stream, stamp, self._received(received))
        if bad is None:
            bad = self.skeletons.offer(float(stamp), keypoints, ids, confidence)
        if bad is not None:
            dog.reject(stream, *bad)
            return False
        stream.accept(float(stamp))
        self._clouds_loaded += 1     # a new human input: an earlier overrun says nothing about it
        return True

    def _grow(self, total: int) -> None:
        """Room for `total` points, keeping the loaded cloud (the skeleton's points go after it)."""
        if total <= self._capacity:
            return
        n = self._n
        kept = (self._points[:n].copy(), self._labels[:n].copy(), self._c[:n].copy(), self._h[:n].copy())
        self._reserve(total)
        self._points[:n], self._labels[:n], self._c[:n], self._h[:n] = kept

    def reserve(self, points: int) -> None:
        """Prepare for clouds of up to `points` points: the monitor's buffers and its kernel Workspace, so that the
        first cloud of that size allocates nothing in the cycle (~90 bytes a point otherwise: 8 ms for 217,088
        points on the VM of docs/benchmarks.md, where the cycle's compute bound is 10 ms)."""
        if isinstance(points, bool) or not isinstance(points, (int, np.integer)) or points < 0:
            raise ValueError(f"points = {points!r}: expected a number of points >= 0")
        self._reserve(int(points))

    def _reserve(self, n: int) -> None:
        if n <= self._capacity:
            return
        cap = max(n, int(self._capacity * 1.5), 1024)
        self._points = np.empty((cap, 3))
        self._labels = np.empty(cap, dtype=np.int32)
        self._c = np.empty(cap)
        self._h = np.empty(cap)
        self._k = np.empty(cap)
        if self._clamping is not None:   # per cloud: coordinate columns, slack to the cell, reach, transient c and
            self._xyz = np.empty((3, cap))                                # 1/m_H; per cycle: the decision and the
            self._slack, self._reach = np.empty(cap), np.empty(cap)       # c, 1/m_H it gives
            self._c_free, self._h_free = np.empty(cap), np.empty(cap)
            self._c_used, self._h_used = np.empty(cap), np.empty(cap)
            self._clamped = np.empty(cap, dtype=bool)
            self._clamping_ready = -1
        self._workspace = Workspace(len(self._radius), cap, self.config.cycle.threads)
        self._capacity = cap
        self._skeleton_rows = None

    def _load_cloud(self, points, labels):
        pts = points if isinstance(points, np.ndarray) else np.asarray(points)
        lab = labels if isinstance(labels, np.ndarray) else np.asarray(labels)
        if pts.ndim != 2 or pts.shape[1] != 3 or pts.dtype.kind not in "fiu":
            return "shape", f"points have shape {pts.shape} and dtype {pts.dtype}: expected (N, 3) numbers [m]"
        n = pts.shape[0]
        if lab.shape != (n,) or lab.dtype.kind not in "fiu":
            return "shape", f"labels have shape {lab.shape} and dtype {lab.dtype}: expected ({n},) region codes"
        self._n = 0  # the buffers are overwritten now: the previous cloud is gone (never reused)
        self._skeleton_rows = None
        self._view = None
        self._reserve(n)
        if n == 0:
            return None
        if self._read_in_place and _views_immutable_bytes(pts) and _views_immutable_bytes(lab):
            try:
                issue, i = self._workspace.check_cloud(pts, lab, len(self._regions))
            except TypeError:    # a dtype or byte order the kernel does not read in place: converted below
                issue = None
            if issue is not None:
                if issue == CloudIssue.none:
                    self._view = (pts, lab)
                    self._n = n
                    return None
                return self._cloud_issue(issue, i, pts, lab)
        bad = self._load_cloud_fused(pts, lab, n)
        if bad is False:
            # A dtype, byte order or alignment the C++ loader does not take (64-bit, byte-swapped or misaligned fields,
            # float16, ...): the same loader, hence the same checks and messages, on an aligned native float64 copy.
            # float64 holds every label up to 2^53 exactly, and any larger one is out of range either way.
            bad = self._load_cloud_fused(np.array(pts, dtype=np.float64), np.array(lab, dtype=np.float64), n)
            if bad is False:   # cannot happen (its own dtypes); a rejection, never a cloud left half loaded
                bad = "shape", f"points of dtype {pts.dtype} and labels of dtype {lab.dtype}: the loader refused them"
        if bad is None and self._clamping is not None:
            self._prepare_clamping(n)
        return bad

    def _prepare_clamping(self, n: int) -> None:
        """Once per accepted cloud: each point's coordinates as columns, its reach, its distance to the cell's shapes
        less the reach, its transient c and 1/m_H."""
        labels = self._labels[:n]
        self._clamping_ready = n
        self._cloud_c_max = float(self._c[:n].max()) if n else 0.0     # [sqrt(N m)] the quasi-static c's largest
        self._c_used[:n], self._h_used[:n] = self._c[:n], 0.0            # every point clamped until a cycle decides
        self._free_before = np.empty(0, dtype=np.intp)
        self._xyz[:, :n] = self._points[:n].T
        self._clamping.reach(labels, out=self._reach[:n])
        self._clamping.slack(None, labels, out=self._slack[:n], columns=self._xyz[:, :n])
        np.take(self._c_free_table, labels, out=self._c_free[:n], mode="clip")
        np.take(self._h_free_table, labels, out=self._h_free[:n], mode="clip")

    def _load_cloud_fused(self, pts, lab, n):
        """The one-pass C++ conversion and check (cobotsafe/cloud.hpp) on the message's strided views: None when
        loaded, a (reason, detail) rejection, or False when the dtypes are not ones it takes."""
        h_table = None if self._quasi_static else self._h_table
        h_out = None if self._quasi_static else self._h
        try:
            # on the kernel's threads (cycle.threads)
            issue, i = self._workspace.load_cloud(pts, lab, self._c_table, h_table, self._points, self._c, h_out,
                                                  self._labels)
        except TypeError:
            return False
        if issue == CloudIssue.none:
            self._n = n
            return None
        return self._cloud_issue(issue, i, pts, lab)

    def _cloud_issue(self, issue, i, pts, lab):
        """The (reason, detail) rejection of a cloud whose point i has the loader's `issue`."""
        if issue == CloudIssue.non_finite:
            return "non_finite", f"point {i} = {np.asarray(pts[i], float).tolist()}: expected finite coordinates [m]"
        if issue == CloudIssue.label_not_integral:
            return "label", f"point {i} has label {lab[i]!r}: expected an integer region code"
        return "label", (f"point {i} has label {lab[i]!r}: expected a code in 0..{len(self._regions) - 1} "
                         f"(inputs.regions: {', '.join(self._regions)})")

    # -- cycles --------------------------------------------------------------------------------
    def _stop(self, now: float, reason: str, detail: str, *, compute: float, joint_age: float = _NAN,
              cloud_age: float = _NAN, kernel_delta: float = _NAN) -> MonitorOutput:
        self.watchdog.stopped(reason)
        dog = self.watchdog
        return MonitorOutput(
            stamp=now, delta=0.0, ok=False, reason=reason, detail=detail, kernel_delta=kernel_delta, ramp_limit=0.0,
            limiting=LimitingPair(), segment_name="", surface_distance=_NAN, region=None, joint_age=joint_age, cloud_age=cloud_age, compute_time=compute,
            joint_stamp=_NAN if dog.joint.stamp is None else dog.joint.stamp,
            cloud_stamp=self._human_stamp(),
            points=self._n if dog.cloud.valid else 0, human_allowance=_NAN)

    def step(self, now: float, *, per_point: Optional[bool] = None, rerun_overrun: bool = True) -> MonitorOutput:
        """One cycle at time `now` [s] (the stamps' time base). per_point: also return the per-point delta
        (default: cfg.view.enabled and cfg.view.per_point). rerun_overrun=False: a cycle on the same cloud as
        a cycle whose kernel call overran stops with 'overrun' at once, without calling the kernel again (the
        live monitor: see cobotsafe.monitor.live)."""
        now = real("now", now, "a time [s] (int or float, not bool)")    # cobotsafe.checks: no bool, str, None
        rerun_overrun = flag("rerun_overrun", rerun_overrun)
        if per_point is not None:
            per_point = flag("per_point", per_point)
        timer = self._timer
        t0 = timer()
        self.cycles += 1
        if not now >= self._last_now:    # also catches NaN
            return self._stop(now, wd.CLOCK_BACKWARDS, f"cycle time {now!r} s is before the previous "
                                                       f"{self._last_now!r} s", compute=timer() - t0)
        self._last_now = now
        reason, detail, joint_age, cloud_age = self.watchdog.check(now)
        if reason:
            return self._stop(now, reason, detail, compute=timer() - t0, joint_age=joint_age, cloud_age=cloud_age)
        if not rerun_overrun and self._overran_cloud == self._clouds_loaded:
            # The cost of a call is mostly the cloud's: a cloud that overran once overruns again, so its δ would be
            # 0 anyway, and the call would hold the one cycle thread while a newer cloud waits (docs/monitor-io.md).
            return self._stop(now, wd.OVERRUN, f"the kernel overran on this cloud (stamp "
                                               f"{self.watchdog.cloud.stamp!r} s) before: not run again until a new "
                                               f"cloud arrives", compute=timer() - t0, joint_age=joint_age,
                              cloud_age=cloud_age)
        if per_point is None:
            per_point = self.config.view.enabled and self.config.view.per_point
        tol = self.config.watchdog.clock_tolerance
        robot = self.robot
        n = self._n if self._use_cloud else 0
        skel = self.skeletons
        if skel is not None:    # the skeleton's points after the cloud's (fused: one kernel call for both)
            m = skel.count
            # copied once per frame and cloud (a frame's samples are new arrays; a cloud or a regrowth rewrites rows)
            if self._skeleton_rows is None or self._skeleton_rows[0] is not skel.points or self._skeleton_rows[1] != n:
                self._grow(n + m)
                self._points[n:n + m], self._c[n:n + m] = skel.points, skel.c
                self._h[n:n + m], self._labels[n:n + m] = skel.h, skel.labels
                self._skeleton_rows = (skel.points, n)
            n += m
        try:
            reacting = self._reaction_time > 0.0
            seg = robot.segments(self._q, self._dq, validate=False, path_acceleration=reacting)
            if reacting and self._view is None:  # each point's k from its label (the loaders fill c, 1/m_H, labels)
                np.take(self._k_table, self._labels[:n], out=self._k[:n], mode="clip")
            stop_time, human_extra = self._stop_time, self._human_extra
            if self._stop_curve is not None:   # one T_s for the kernel, the allowance and the human's motion
                stop_time = self._stop_curve.at(speed_ratio(self._dq, self._velocity_limit))
                human_extra = self._human_speed * stop_time if self._motion_during_stop else 0.0
                self._params.stop_time = stop_time
            # every age is increased by the clock tolerance (a stamp may be that much late on our clock)
            e_h = (self._human_speed * (max(cloud_age, 0.0) + self._latency) + human_extra) if self._use_cloud else 0.0
            if skel is not None:    # one inflation serves every point: the larger of the two allowances
                e_h = max(e_h, skel.allowance(max(now - self.watchdog.skeleton.stamp, 0.0) + self._latency,
                                              stop_time, self._motion_during_stop))
            c, h, clamped = self._c[:n], None if self._quasi_static else self._h[:n], None
            c_max, h_max = self._c_max, self._h_max
            if self._clamping is not None:
                # the cloud's points (a skeleton's, after them, keep their own c and 1/m_H)
                nc = self._n if self._use_cloud else 0
                if self._clamping_ready != nc:    # the buffers were regrown since the cloud came
                    self._prepare_clamping(nc)
                # Λ: the robot may move for the joint state's age and the latency, then for the stop (docs/design.md §16)
                horizon = max(joint_age, 0.0) + self._latency + stop_time
                clamped = self._clamping.decide(self._points[:nc], self._slack[:nc], self._reach[:nc], e_h, seg.a,
                                                seg.b, seg.va, seg.vb, self._radius, horizon, out=self._clamped[:nc],
                                                columns=self._xyz[:, :nc])
                # the kernel's c and 1/m_H: the loader's quasi-static ones (set once per cloud), the previous cycle's
                # free points put back, the skeleton's own, this cycle's free points' transient ones
                c, h = self._c_used[:n], self._h_used[:n]
                prev = self._free_before
                c[prev], h[prev] = self._c[prev], 0.0
                c[nc:n], h[nc:n] = self._c[nc:n], self._h[nc:n]
                free = np.flatnonzero(~clamped)
                c[free] = self._c_free[free]
                h[free] = self._h_free[free]
                self._free_before = free
                # the allowance bounds this cycle's c and 1/m_H (docs/monitor.md §4): the cloud's quasi-static ones
                # (their maximum once per cloud), the skeleton's and the free points'; the energy model's PFL speed
                # c' v <= c sqrt(lambda) needs no 1/m_H (the comment at _impact_model)
                c_max, h_max = self._cloud_c_max, 0.0
                for part in (slice(nc, n), free):
                    if len(c[part]):
                        c_max = max(c_max, float(c[part].max()))
                        h_max = max(h_max, float(h[part].max()))
                if self._impact_model == "energy":
                    h_max = 0.0
            allowance_radii(self._radius, seg.va, seg.vb, seg.maa, seg.mbb, human_allowance=e_h,
                            robot_time=max(joint_age, 0.0) + self._latency, criterion=self._criterion,
                            mode=self._mode, stop_time=stop_time, c_max=c_max, h_max=h_max, out=self._extra)
            np.add(self._radius, self._extra, out=self._inflated)
            seg.radius = self._inflated          # the kernel validates the segments (radius >= 0, finite) in C++
            if self._hook is not None:
                self._hook()
            # the kernel stops itself when the cycle's compute bound is spent, so the protective stop of an
            # overrunning cycle goes out on time rather than after the slow call (it would be δ = 0 anyway)
            budget = self.config.watchdog.max_compute_time - (timer() - t0)
            res = None
            if budget > 0:
                params = self._params
                params.per_point = per_point
                params.time_budget = budget if self._kernel_budget else 0.0   # 0: no budget
                res = Result()   # a new one each cycle: the outputs keep its arrays
                t1 = timer()
                if self._view is not None:   # the same c, 1/m_H and k, from the tables (bit for bit the same result)
                    self._workspace.scale_cloud(seg, self._view[0], self._view[1], self._c_table,
                                                None if self._quasi_static else self._h_table,
                                                self._k_table if reacting else None, params, res)
                else:
                    self._workspace.scale(seg, Human(self._points[:n], c, h, self._k[:n] if reacting else None),
                                          params, res)
                if clamped is not None and res.delta < 1.0 and not res.timed_out and not clamped.all():
                    res = self._larger_all_clamped(seg, res, clamped, n, reacting, e_h, joint_age, stop_time, t0,
                                                   timer() - t1)
        except ValueError as exc:
            return self._stop(now, wd.KERNEL_ERROR, str(exc), compute=timer() - t0, joint_age=joint_age,
                              cloud_age=cloud_age)
        compute = timer() - t0
        if res is None or res.timed_out:
            self._overran_cloud = self._clouds_loaded
            return self._stop(now, wd.OVERRUN, f"compute time {compute:.6f} s: the kernel stopped at its budget of "
                                               f"watchdog.max_compute_time = {self.config.watchdog.max_compute_time:g} s",
                              compute=compute, joint_age=joint_age, cloud_age=cloud_age)
        if compute > self.config.watchdog.max_compute_time:
            self._overran_cloud = self._clouds_loaded
            return self._stop(now, wd.OVERRUN, f"compute time {compute:.6f} s > watchdog.max_compute_time = "
                                               f"{self.config.watchdog.max_compute_time:g} s", compute=compute,
                              joint_age=joint_age, cloud_age=cloud_age, kernel_delta=res.delta)
        self._overran_cloud = -1
        cap = self.watchdog.ramp(now)
        lim = res.limiting
        k = lim.segment
        allowance = self._extra.copy()
        labels = self._labels if self._view is None else self._view[1]
        region = self._regions[int(labels[lim.point])] if lim.point >= 0 else None
        return MonitorOutput(
            stamp=now, delta=min(res.delta, cap), ok=True, reason="", detail="", kernel_delta=res.delta,
            ramp_limit=cap, limiting=lim, segment_name=robot.segment_names[k] if k >= 0 else "",
            surface_distance=lim.distance + allowance[k] if k >= 0 else _NAN, region=region,
            joint_age=joint_age, cloud_age=cloud_age, compute_time=compute, joint_stamp=self.watchdog.joint.stamp,
            cloud_stamp=self._human_stamp(), points=n, human_allowance=e_h, allowance=allowance, q=self._q,
            point_delta=res.point_delta, clamped=None if clamped is None else clamped.copy())
