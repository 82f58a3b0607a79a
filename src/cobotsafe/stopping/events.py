"""Stop events in a joint series: where the trigger drops to 0 while the robot moves, and where it comes to rest.

    events, skipped = find_events(joints, trigger, velocity_limit, rest_speed=0.01, min_speed_ratio=0.05)

A trigger sample <= 0 that follows one > 0 (or opens the trigger series) starts an event at its time t0 [s].
The event's window runs to the first of: the trigger rising above 0 again (release), the next trigger, the end
of the joint series. The robot is at rest from the first sample after which every joint speed stays <= rest_speed
[rad/s|m/s] to the window's end, and must stay there for at least `hold` samples: a robot released or recorded
no longer than that before it rests gives no event, and a robot slower than min_speed_ratio at t0 gives none
either (nothing to measure). Every trigger that gives no event is listed in `skipped` with the reason.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import List, Tuple

import numpy as np

from .curve import speed_ratio
from .series import JointSeries, TriggerSeries


@dataclass(frozen=True)
class StopEvent:
    trigger_time: float      # [s] t0: the trigger's drop to 0
    window_end: float        # [s] release, next trigger or end of the recording
    first: int               # [-] index of the first joint sample after t0
    rest: int                # [-] index of the first sample from which every joint stays at rest
    last: int                # [-] index of the last sample in the window


@dataclass(frozen=True)
class Skipped:
    trigger_time: float      # [s]
    reason: str


def interpolate(joints: JointSeries, t: float) -> Tuple[np.ndarray, np.ndarray]:
    """(q, dq) at time t [s], linear between the samples around it (t within the series)."""
    i = int(np.searchsorted(joints.t, t, side="right")) - 1
    i = min(max(i, 0), len(joints) - 2)
    w = (t - joints.t[i]) / (joints.t[i + 1] - joints.t[i])
    return (joints.q[i] + w * (joints.q[i + 1] - joints.q[i]), joints.dq[i] + w * (joints.dq[i + 1] - joints.dq[i]))


def trigger_times(trigger: TriggerSeries) -> List[Tuple[float, float]]:
    """[(t0, release)]: each drop of the trigger to <= 0 and the time it rises above 0 again (inf: never)."""
    out = []
    stopped = False
    for t, v in zip(trigger.t, trigger.value):
        if v <= 0.0 and not stopped:
            out.append([float(t), np.inf])
            stopped = True
        elif v > 0.0 and stopped:
            out[-1][1] = float(t)
            stopped = False
    return [tuple(x) for x in out]


def find_events(joints: JointSeries, trigger: TriggerSeries, velocity_limit, *, rest_speed: float,
                min_speed_ratio: float, hold: int = 3) -> Tuple[List[StopEvent], List[Skipped]]:
    events, skipped = [], []
    drops = trigger_times(trigger)
    t = joints.t
    moving = np.abs(joints.dq) > rest_speed            # (n, nq)
    any_moving = moving.any(axis=1)
    for k, (t0, release) in enumerate(drops):
        end = min(release, drops[k + 1][0] if k + 1 < len(drops) else np.inf, float(t[-1]))
        if not t[0] <= t0 < t[-1]:
            skipped.append(Skipped(t0, f"the trigger at {t0:.6f} s is outside the joint states "
                                       f"[{t[0]:.6f}, {t[-1]:.6f}] s"))
            continue
        ratio = speed_ratio(interpolate(joints, t0)[1], velocity_limit)
        if ratio < min_speed_ratio:
            skipped.append(Skipped(t0, f"the robot moves at speed ratio {ratio:.4f} < min_speed_ratio = "
                                       f"{min_speed_ratio:g} at the trigger: nothing to measure"))
            continue
        first = int(np.searchsorted(t, t0, side="right"))
        last = int(np.searchsorted(t, end, side="right")) - 1
        if last < first:
            skipped.append(Skipped(t0, f"no joint state between the trigger at {t0:.6f} s and {end:.6f} s"))
            continue
        still_moving = np.flatnonzero(any_moving[first:last + 1])
        rest = first if still_moving.size == 0 else first + int(still_moving[-1]) + 1
        if last - rest + 1 < hold:
            why = "released" if end == release else ("triggered again" if end < t[-1] else "the recording ends")
            skipped.append(Skipped(t0, f"not at rest (every joint speed <= rest_speed = {rest_speed:g}) for {hold} "
                                       f"samples before {why} at {end:.6f} s"))
            continue
        events.append(StopEvent(trigger_time=t0, window_end=end, first=first, rest=rest, last=last))
    return events, skipped
