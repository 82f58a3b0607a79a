"""Scripted human motions with seeded variation, as joint trajectories of the body model.

    traj = reach(body, start=body.standing(1.2, 0.0, np.pi), seed=3)   # a Trajectory at 30 Hz
    posed = traj.pose(body, i)                  # PosedBody with link velocities
    cloud = samples.at(posed)                   # per-point positions [m] and velocities [m/s]

Four scripts (docs/human.md §7): `reach` (one arm into the shared workspace and back), `lean_in`
(the trunk bends toward the workspace, arms forward, and back), `walk_in_out` (walk toward the
workspace, stop, step back out), `stand_sway` (standing with postural sway). Each joint and the base
follow smooth closed-form profiles (minimum-jerk transitions, sinusoids), so velocities are exact
derivatives, not finite differences. `seed` draws the amplitudes and timings from the ranges given
in each docstring (None: the middle of every range). The feet are not constrained: the walk swings
the legs kinematically while the base glides, it is not a gait model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Dict, Optional, Tuple

import numpy as np

from ..checks import integer, real
from .body import HumanBody, PosedBody, _placement

REST_ELBOW = 0.2   # [rad] the elbows' slight flexion of the rest posture every script starts from


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A sampled motion (SI units): times (T,) [s]; q, dq (T, 36) [rad, rad/s] in body.joint_names order;
    base (T, 4, 4) [m] the body frame in the world; base_twist (T, 6) [m/s, rad/s] (base origin
    velocity and angular velocity, world axes)."""

    name: str
    times: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    base: np.ndarray
    base_twist: np.ndarray
    parameters: Dict[str, float]

    def __len__(self) -> int:
        return int(self.times.shape[0])

    def pose(self, body: HumanBody, i: int) -> PosedBody:
        """The body at sample i, with velocities."""
        i = integer("i", i, f"a sample index (an integer in [0, {len(self) - 1}])")   # no float, no bool
        if not -len(self) <= i < len(self):
            raise ValueError(f"sample {i}: expected an index in [0, {len(self) - 1}]")
        return body.pose(self.q[i], self.base[i], self.dq[i], self.base_twist[i])


# ---------------------------------------------------------------------------------------------
# Profiles: each returns (value, derivative) over the time array t
# ---------------------------------------------------------------------------------------------
def min_jerk(t: np.ndarray, t0: float, t1: float, order: int = 1):
    """The minimum-jerk step from 0 (t <= t0) to 1 (t >= t1) and its derivatives up to `order` [1/s^k]."""
    T = t1 - t0
    tau = np.clip((t - t0) / T, 0.0, 1.0)
    out = [tau ** 3 * (10 - 15 * tau + 6 * tau ** 2)]
    inside = (t > t0) & (t < t1)
    out.append(np.where(inside, 30 * tau ** 2 * (1 - tau) ** 2 / T, 0.0))
    if order >= 2:
        out.append(np.where(inside, (60 * tau - 180 * tau ** 2 + 120 * tau ** 3) / T ** 2, 0.0))
    return tuple(out)


def _there_and_back(d: "_Draw", rate: float, start: Tuple[float, float], go: Tuple[str, float, float],
                    hold: Tuple[float, float], back: Tuple[str, float, float]):
    """Times t (T,) and a profile going 0 -> 1 (minimum jerk), holding, and returning 1 -> 0, with its
    derivative [1/s]; the start delay, the durations of the phases [s] drawn from the ranges given,
    then 0.3 s at rest."""
    t0 = d("start [s]", *start)
    t1 = t0 + d(go[0], *go[1:])
    t2 = t1 + d("hold [s]", *hold)
    t3 = t2 + d(back[0], *back[1:])
    t = _times(t3 + 0.3, rate)
    s1, d1 = min_jerk(t, t0, t1)
    s2, d2 = min_jerk(t, t2, t3)
    return t, s1 - s2, d1 - d2


def _sine(t, amplitude, frequency, phase):
    w = 2 * math.pi * frequency
    return amplitude * np.sin(w * t + phase), amplitude * w * np.cos(w * t + phase)


class _Draw:
    """Seeded draws from ranges (None: the middle of each range), recorded for Trajectory.parameters."""

    def __init__(self, seed):
        self.rng = None if seed is None else np.random.default_rng(seed)
        self.values: Dict[str, float] = {}

    def __call__(self, name: str, lo: float, hi: float) -> float:
        v = (lo + hi) / 2 if self.rng is None else float(self.rng.uniform(lo, hi))
        self.values[name] = v
        return v

    def choice(self, name: str, options):
        v = options[0] if self.rng is None else options[int(self.rng.integers(len(options)))]
        self.values[name] = options.index(v)
        return v


def _times(duration: float, rate: float) -> np.ndarray:
    for name, v in (("duration", duration), ("rate", rate)):
        if not (math.isfinite(real(name, v, "a finite number > 0 [s, Hz]")) and v > 0):   # cobotsafe.checks
            raise ValueError(f"{name} = {v!r}: expected a finite number > 0 [s, Hz]")
    duration, rate = float(duration), float(rate)
    return np.arange(int(math.floor(duration * rate + 1e-9)) + 1) / rate


def _assemble(name: str, body: HumanBody, t: np.ndarray, joints: Dict[str, Tuple[np.ndarray, np.ndarray]],
              start, base_offset: Optional[Callable] = None, parameters=None) -> Trajectory:
    """q = rest + the joint profiles; base = start composed with a planar offset (dx, dy, dyaw) in the
    start's axes (its derivatives give the twist)."""
    T = len(t)
    q = np.tile(body.configuration({"left_elbow_Z": REST_ELBOW, "right_elbow_Z": REST_ELBOW}), (T, 1))
    dq = np.zeros((T, body.nq))
    for joint, (value, rate) in joints.items():
        j = body.joint_names.index(joint)
        q[:, j] += value
        dq[:, j] += rate
    start = body.standing() if start is None else _placement("start", start)
    base = np.tile(start, (T, 1, 1))
    twist = np.zeros((T, 6))
    if base_offset is not None:
        (dx, vx), (dy, vy), (yaw, wz) = base_offset(t)
        R0, p0 = start[:3, :3], start[:3, 3]
        c, s = np.cos(yaw), np.sin(yaw)
        Rz = np.zeros((T, 3, 3))
        Rz[:, 0, 0], Rz[:, 0, 1], Rz[:, 1, 0], Rz[:, 1, 1], Rz[:, 2, 2] = c, -s, s, c, 1.0
        base[:, :3, :3] = R0 @ Rz
        base[:, :3, 3] = p0 + np.stack([dx, dy, np.zeros(T)], axis=1) @ R0.T
        twist[:, :3] = np.stack([vx, vy, np.zeros(T)], axis=1) @ R0.T
        twist[:, 3:] = np.outer(wz, R0[:, 2])
    out = np.flatnonzero(((q < body.lower - 1e-9) | (q > body.upper + 1e-9)).any(axis=0))
    if out.size:
        j = int(out[0])
        raise ValueError(f"{name}: joint {body.joint_names[j]} reaches [{q[:, j].min():.3g}, {q[:, j].max():.3g}] rad, "
                         f"outside its limits [{body.lower[j]:.3g}, {body.upper[j]:.3g}] rad")
    return Trajectory(name, t, q, dq, base, twist, dict(parameters or {}))


# ---------------------------------------------------------------------------------------------
# The scripts
# ---------------------------------------------------------------------------------------------
def reach(body: HumanBody, *, start=None, side: Optional[str] = None, seed=None, rate: float = 30.0) -> Trajectory:
    """One arm reaches forward into the shared workspace, holds, and comes back.

    Ranges: shoulder flexion 1.15-1.45 rad, shoulder abduction -0.15-0.2 rad, elbow 0.1-0.4 rad at the
    target, trunk lean 0.05-0.2 rad, head 0-0.2 rad; start 0.2-0.6 s, reach 1.3-1.7 s, hold 0.4-1.0 s,
    return 1.3-1.7 s, then 0.3 s at rest. side: "right", "left" or None (drawn).
    """
    d = _Draw(seed)
    side = side or d.choice("side (0 right, 1 left)", ["right", "left"])
    if side not in ("right", "left"):
        raise ValueError(f"side = {side!r}: expected 'right', 'left' or None")
    t, s, ds = _there_and_back(d, rate, (0.2, 0.6), ("reach [s]", 1.3, 1.7), (0.4, 1.0), ("return [s]", 1.3, 1.7))
    amp = {f"{side}_shoulder_Z": d("shoulder flexion [rad]", 1.15, 1.45),
           f"{side}_shoulder_X": d("shoulder abduction [rad]", -0.15, 0.2),
           f"{side}_elbow_Z": d("elbow at the target [rad]", 0.1, 0.4) - REST_ELBOW,
           "middle_lumbar_Z": d("trunk lean [rad]", 0.05, 0.2),
           "middle_cervical_Z": d("head [rad]", 0.0, 0.2)}
    joints = {j: (a * s, a * ds) for j, a in amp.items()}
    return _assemble("reach", body, t, joints, start, parameters=d.values)


def lean_in(body: HumanBody, *, start=None, seed=None, rate: float = 30.0) -> Trajectory:
    """The trunk bends toward the workspace with both arms forward, holds, and straightens.

    Ranges: lumbar flexion 0.25-0.45 rad, thoracic 0.1-0.25 rad (the head counter-rotates by half the
    sum to keep the gaze on the task), shoulders 0.3-0.6 rad, elbows 0.4-0.8 rad; start 0.2-0.5 s,
    lean 1.2-1.8 s, hold 0.8-1.5 s, back 1.2-1.8 s, then 0.3 s at rest.
    """
    d = _Draw(seed)
    t, s, ds = _there_and_back(d, rate, (0.2, 0.5), ("lean [s]", 1.2, 1.8), (0.8, 1.5), ("back [s]", 1.2, 1.8))
    lumbar, thoracic = d("lumbar flexion [rad]", 0.25, 0.45), d("thoracic flexion [rad]", 0.1, 0.25)
    shoulders, elbows = d("shoulders [rad]", 0.3, 0.6), d("elbows [rad]", 0.4, 0.8)
    amp = {"middle_lumbar_Z": lumbar, "middle_thoracic_Z": thoracic, "middle_cervical_Z": -0.5 * (lumbar + thoracic),
           "left_shoulder_Z": shoulders, "right_shoulder_Z": shoulders,
           "left_elbow_Z": elbows - REST_ELBOW, "right_elbow_Z": elbows - REST_ELBOW}
    joints = {j: (a * s, a * ds) for j, a in amp.items()}
    return _assemble("lean_in", body, t, joints, start, parameters=d.values)


def walk_in_out(body: HumanBody, *, start=None, seed=None, rate: float = 30.0) -> Trajectory:
    """Walk forward (the start placement's x axis) toward the workspace, stop, and step back out.

    Ranges: distance 0.6-1.0 m, walk 1.8-2.4 s each way (peak speed 1.875 x distance / time, at most
    1.04 m/s), stop 0.5-1.0 s; legs swing with the distance walked (stride 1.2 m per gait cycle, hip
    0.3-0.4 rad, knee 0.5-0.7 rad, arms 0.15-0.3 rad counter-swing), scaled by the walking speed.
    """
    d = _Draw(seed)
    dist = d("distance [m]", 0.6, 1.0)
    t1 = d("walk in [s]", 1.8, 2.4)
    t2 = t1 + d("stop [s]", 0.5, 1.0)
    t3 = t2 + d("walk out [s]", 1.8, 2.4)
    hip, knee, arm = d("hip swing [rad]", 0.3, 0.4), d("knee swing [rad]", 0.5, 0.7), d("arm swing [rad]", 0.15, 0.3)
    stride = 1.2
    t = _times(t3 + 0.2, rate)
    s1, v1, a1 = min_jerk(t, 0.0, t1, order=2)
    s2, v2, a2 = min_jerk(t, t2, t3, order=2)
    x, v, acc = dist * (s1 - s2), dist * (v1 - v2), dist * (a1 - a2)
    v_peak = 1.875 * dist / min(t1, t3 - t2)
    env, denv = np.abs(v) / v_peak, np.sign(v) * acc / v_peak    # swing amplitude follows the speed
    phi, dphi = 2 * math.pi * x / stride, 2 * math.pi * v / stride

    def swing(amplitude, phase, kind):
        if kind == "sin":
            g, dg = np.sin(phi + phase), np.cos(phi + phase)
        else:  # knee flexion: (1 - cos) / 2 >= 0
            g, dg = 0.5 * (1 - np.cos(phi + phase)), 0.5 * np.sin(phi + phase)
        return amplitude * env * g, amplitude * (denv * g + env * dg * dphi)

    joints = {"left_hip_Z": swing(hip, 0.0, "sin"), "right_hip_Z": swing(hip, math.pi, "sin"),
              "left_knee_Z": swing(knee, 0.0, "knee"), "right_knee_Z": swing(knee, math.pi, "knee"),
              "left_shoulder_Z": swing(arm, math.pi, "sin"), "right_shoulder_Z": swing(arm, 0.0, "sin")}
    zero = np.zeros_like(t)
    params = dict(d.values, **{"stride [m]": stride, "peak speed [m/s]": v_peak})
    return _assemble("walk_in_out", body, t, joints, start, lambda _: ((x, v), (zero, zero), (zero, zero)), params)


def stand_sway(body: HumanBody, *, start=None, duration: float = 4.0, seed=None, rate: float = 30.0) -> Trajectory:
    """Standing with postural sway: the base drifts 5-20 mm (0.15-0.4 Hz) forward and sideways and turns
    by up to 0.03 rad; trunk 0.01-0.03 rad, head 0.02-0.06 rad, shoulders 0.03-0.08 rad, elbows
    0.05-0.1 rad, each at its own drawn frequency (0.15-0.5 Hz) and phase."""
    d = _Draw(seed)
    t = _times(duration, rate)

    def sine(name, lo, hi, f_lo=0.15, f_hi=0.5):
        return _sine(t, d(f"{name} amplitude", lo, hi), d(f"{name} frequency [Hz]", f_lo, f_hi),
                     d(f"{name} phase [rad]", 0.0, 2 * math.pi))

    joints = {"middle_lumbar_Z": sine("lumbar", 0.01, 0.03), "middle_lumbar_X": sine("lumbar side", 0.01, 0.03),
              "middle_cervical_Z": sine("head", 0.02, 0.06), "middle_cervical_Y": sine("head turn", 0.02, 0.06),
              "left_shoulder_Z": sine("left shoulder", 0.03, 0.08), "right_shoulder_Z": sine("right shoulder", 0.03, 0.08),
              "left_elbow_Z": sine("left elbow", 0.05, 0.1), "right_elbow_Z": sine("right elbow", 0.05, 0.1)}
    sway_x = sine("sway forward [m]", 0.005, 0.02, 0.15, 0.4)
    sway_y = sine("sway sideways [m]", 0.005, 0.02, 0.15, 0.4)
    yaw = sine("turn [rad]", 0.005, 0.03, 0.15, 0.4)
    return _assemble("stand_sway", body, t, joints, start, lambda _: (sway_x, sway_y, yaw), d.values)


MOTIONS = {"reach": reach, "lean_in": lean_in, "walk_in_out": walk_in_out, "stand_sway": stand_sway}
