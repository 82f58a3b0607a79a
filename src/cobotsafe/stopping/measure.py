"""One stop event measured: per joint and per link point, the stopping time, the stopping distance and the
initial speed; and the event's T_s sample, the smallest stop time the kernel's SSM term may assume for it.

    m = measure_event(robot, joints, event, rest_speed=0.01, rest_point_speed=0.005, min_point_speed=0.05)

Link points are the segment endpoints (Robot.positions: a_k, b_k), named "<segment>.a" and "<segment>.b". Times
run from the trigger t0 to the first sample from which the joint stays at rest to the window's end (a link point:
after its last sample faster than rest_point_speed before the robot's rest), so a stop is never shorter than the
time to its last moving sample (it is up to one sample period longer). Distances are
path lengths from the state at t0 (interpolated between samples) through every sample to the event's rest: the
travel, overshoot and return included, never less than the straight distance; a link point's on the positions of
q interpolated linearly between samples (`substeps` a sample).

The T_s sample (docs/stopping.md §2): the kernel's SSM term d / T_s assumes a point moving at v covers at most
v T_s before rest, and the human allowance during the stop needs T_s >= the stop's duration. Per segment k, the
travel of every point of the capsule's axis is at most S_k = sum over samples of max(|da_k|, |db_k|) (a point of
the axis is an affine combination of the endpoints), and the monitor's bound on its speed is v_k = max(|va_k|,
|vb_k|) at t0. So T_s must be at least max(stop_time, max_k S_k / v_k) over the segments moving at v_k >=
min_point_speed at t0 (a slower segment's ratio is not resolved by the data, and its travel is below
min_point_speed x T_s).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Tuple

import numpy as np

from .curve import speed_ratio
from .events import StopEvent, interpolate
from .series import JointSeries


@dataclass(frozen=True)
class EventMeasurement:
    source: str                    # the bag (or recording) it came from
    payload: float                 # [kg] the robot's payload during the recording
    trigger_time: float            # [s] t0
    speed_ratio: float             # [-] max_j |qdot_j(t0)| / velocity_limit_j
    stop_time: float               # [s] t0 -> every joint at rest
    equivalent_time: float         # [s] max_k S_k / v_k over the segments moving at >= min_point_speed (nan: none)
    joint_speed: np.ndarray        # (nq,) [rad/s|m/s] |qdot_j(t0)|
    joint_stop_time: np.ndarray    # (nq,) [s]
    joint_distance: np.ndarray     # (nq,) [rad|m] path length
    point_speed: np.ndarray        # (2L,) [m/s] |p'(t0)|, points a_0, b_0, a_1, ...
    point_stop_time: np.ndarray    # (2L,) [s]
    point_distance: np.ndarray     # (2L,) [m] path length
    segment_speed: np.ndarray      # (L,) [m/s] v_k = max(|va_k|, |vb_k|) at t0
    segment_distance: np.ndarray   # (L,) [m] S_k

    @property
    def fit_time(self) -> float:
        """[s] the event's T_s sample: max(stop_time, equivalent_time)."""
        return self.stop_time if not np.isfinite(self.equivalent_time) else max(self.stop_time, self.equivalent_time)


def point_names(segment_names) -> Tuple[str, ...]:
    return tuple(f"{name}.{end}" for name in segment_names for end in ("a", "b"))


def _rest_times(t: np.ndarray, t0: float, moving: np.ndarray, first: int) -> np.ndarray:
    """Per column of moving (samples first.., columns): t of the first sample after its last moving one, - t0."""
    n = moving.shape[0]
    if n == 0:
        return np.full(moving.shape[1], t[first] - t0)
    last_moving = np.where(moving.any(axis=0), n - 1 - np.argmax(moving[::-1], axis=0), -1)
    return t[np.minimum(first + last_moving + 1, len(t) - 1)] - t0   # moving to the end: the last sample


def _path_length(x: np.ndarray) -> np.ndarray:
    """(..., ) sum of |x_{i+1} - x_i| along axis 0 (x: (n, ...) or (n, ..., 3) with the last axis a vector)."""
    d = np.diff(x, axis=0)
    return (np.abs(d) if x.ndim == 2 else np.linalg.norm(d, axis=-1)).sum(axis=0)


def measure_event(robot, joints: JointSeries, event: StopEvent, *, rest_speed: float, rest_point_speed: float,
                  min_point_speed: float, source: str = "", payload: float = 0.0,
                  substeps: int = 8) -> EventMeasurement:
    t0 = event.trigger_time
    q0, dq0 = interpolate(joints, t0)
    window = slice(event.first, event.last + 1)
    joint_stop = _rest_times(joints.t, t0, np.abs(joints.dq[window]) > rest_speed, event.first)
    path_q = np.vstack([q0[None], joints.q[event.first:event.rest + 1]])
    # link points: speed at every sample before the robot's rest (from there on every joint is at rest, and so is
    # every point, whatever a slow creep within rest_speed makes of a distal point's speed), positions to the rest
    speeds = np.zeros((event.rest - event.first, 2 * len(robot.segment_names)))
    for i, (q, dq) in enumerate(zip(joints.q[event.first:event.rest], joints.dq[event.first:event.rest])):
        seg = robot.segments(q, dq, validate=False)
        speeds[i] = np.column_stack([np.linalg.norm(seg.va, axis=1), np.linalg.norm(seg.vb, axis=1)]).ravel()
    point_stop = _rest_times(joints.t, t0, speeds > rest_point_speed, event.first)
    seg0 = robot.segments(q0, dq0, validate=False)
    va0, vb0 = np.linalg.norm(seg0.va, axis=1), np.linalg.norm(seg0.vb, axis=1)
    # positions on q interpolated linearly between samples, `substeps` a sample: the chords of a point's curved path
    # through the samples alone fall short of its arc by up to ~1e-3 (relative, 100 Hz), short by ~1e-5 with 8
    w = np.arange(substeps)[:, None] / substeps
    dense = np.vstack([(path_q[:-1, None] + w[None] * np.diff(path_q, axis=0)[:, None]).reshape(-1, path_q.shape[1]),
                       path_q[-1:]])
    ends = [robot.positions(q) for q in dense]
    A = np.array([a for a, _ in ends])                 # (n, L, 3)
    B = np.array([b for _, b in ends])
    step_a = np.linalg.norm(np.diff(A, axis=0), axis=-1)  # (n-1, L)
    step_b = np.linalg.norm(np.diff(B, axis=0), axis=-1)
    segment_distance = np.maximum(step_a, step_b).sum(axis=0)
    segment_speed = np.maximum(va0, vb0)
    resolved = segment_speed >= min_point_speed
    equivalent = float(np.max(segment_distance[resolved] / segment_speed[resolved])) if resolved.any() else np.nan
    point_distance = np.column_stack([step_a.sum(axis=0), step_b.sum(axis=0)]).ravel()
    return EventMeasurement(
        source=source, payload=float(payload), trigger_time=t0,
        speed_ratio=speed_ratio(dq0, robot.velocity_limit), stop_time=float(joints.t[event.rest] - t0),
        equivalent_time=equivalent, joint_speed=np.abs(dq0), joint_stop_time=joint_stop,
        joint_distance=_path_length(path_q), point_speed=np.column_stack([va0, vb0]).ravel(),
        point_stop_time=point_stop, point_distance=point_distance, segment_speed=segment_speed,
        segment_distance=segment_distance)
