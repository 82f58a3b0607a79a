"""The monitor's fail-safe watchdog: which inputs may be used at a cycle, and the recovery ramp.

State machine (docs/monitor.md §3), per input stream (joint state, cloud):

    NO_DATA --valid input--> VALID --rejected input--> POISONED --valid input with a newer stamp--> VALID
                               |  age > max age at a cycle: that cycle stops (the data stays, but is never
                               |  used while too old; only a newer valid input makes the stream usable again)

A cycle may compute delta only when both streams are VALID and neither is older than its max age at the
cycle's time (nor stamped in the future beyond the clock tolerance); otherwise it emits delta = 0 with the
reason. After any stop, delta may rise again only through the ramp: from 0 at the first good cycle to 1 after
ramp_time (0: at once); the emitted delta is min(kernel delta, ramp), so it never exceeds the kernel's.
"""

from __future__ import annotations

import math
from collections import Counter
from typing import Optional, Tuple

from ..checks import real
from .config import WatchdogConfig

# Reasons of a stopped cycle (MonitorOutput.reason)
NO_JOINT_STATE = "no_joint_state"
NO_CLOUD = "no_cloud"
STALE_JOINT_STATE = "stale_joint_state"
STALE_CLOUD = "stale_cloud"
INVALID_JOINT_STATE = "invalid_joint_state"
INVALID_CLOUD = "invalid_cloud"
OVERRUN = "overrun"
KERNEL_ERROR = "kernel_error"
CLOCK_BACKWARDS = "clock_backwards"
# the skeleton input ([skeleton]): no frame yet, its frame too old, a frame rejected (lost keypoints, bone lengths
# off, jumps: cobotsafe.human.track)
NO_SKELETON = "no_skeleton"
STALE_SKELETON = "stale_skeleton"
INVALID_SKELETON = "invalid_skeleton"
REASONS = (NO_JOINT_STATE, NO_CLOUD, STALE_JOINT_STATE, STALE_CLOUD, INVALID_JOINT_STATE, INVALID_CLOUD,
           OVERRUN, KERNEL_ERROR, CLOCK_BACKWARDS, NO_SKELETON, STALE_SKELETON, INVALID_SKELETON)


class Stream:
    """One input stream: the stamp of its last accepted input and whether that input may be used."""

    def __init__(self, kind: str):
        self.kind = kind                 # "joint_state", "cloud" or "skeleton"
        self.stamp: Optional[float] = None   # [s] stamp of the last accepted input (None: none yet)
        self.valid = False
        self.fault = "no_" + kind        # "" when valid
        self.detail = ""

    def accept(self, stamp: float) -> None:
        self.stamp = stamp
        self.valid = True
        self.fault = ""
        self.detail = ""

    def poison(self, detail: str) -> None:
        """A rejected input: the stream's data may not be used until a newer valid input arrives."""
        self.valid = False
        self.fault = "invalid_" + self.kind
        self.detail = detail


class Watchdog:
    """Decides per cycle whether the inputs may be used; counts rejections and stops; runs the ramp."""

    def __init__(self, limits: WatchdogConfig, *, cloud: bool = True, skeleton_age: Optional[float] = None):
        """cloud: whether cycles need the cloud; skeleton_age [s]: the skeleton frame's max age when cycles need
        one (None: no skeleton input)."""
        self.limits = limits
        self.joint = Stream("joint_state")
        self.cloud = Stream("cloud")
        self.skeleton = Stream("skeleton")
        self._checked = [(self.joint, limits.max_joint_age, STALE_JOINT_STATE)]
        if cloud:
            self._checked.append((self.cloud, limits.max_cloud_age, STALE_CLOUD))
        if skeleton_age is not None:
            self._checked.append((self.skeleton, skeleton_age, STALE_SKELETON))
        self.rejected: Counter = Counter()   # "<stream>.<reason>" -> inputs rejected
        self.stops: Counter = Counter()      # reason -> cycles that emitted delta = 0 for it
        self._recovered_at: Optional[float] = None   # [s] first good cycle after the last stop

    # -- inputs ------------------------------------------------------------------------------
    def check_stamp(self, stream: Stream, stamp, received: Optional[float]) -> Optional[Tuple[str, str]]:
        """(reason, detail) when the stamp must be rejected, else None."""
        try:  # a real number, Python's or NumPy's, as everywhere (cobotsafe.checks)
            number = real(f"{stream.kind} stamp", stamp, "a finite time [s]")
        except ValueError as exc:
            return "stamp", str(exc)
        if not math.isfinite(number):
            return "stamp", f"{stream.kind} stamp = {stamp!r}: expected a finite time [s]"
        if stream.stamp is not None and stamp <= stream.stamp:
            return "out_of_order", (f"{stream.kind} stamp {stamp:.9f} s is not after the last accepted one "
                                    f"({stream.stamp:.9f} s)")
        if received is not None and stamp > received + self.limits.clock_tolerance:
            return "future", (f"{stream.kind} stamp {stamp:.9f} s is {stamp - received:.6f} s ahead of its receipt "
                              f"time {received:.9f} s: expected at most watchdog.clock_tolerance = "
                              f"{self.limits.clock_tolerance:g} s")
        return None

    def reject(self, stream: Stream, reason: str, detail: str) -> None:
        self.rejected[f"{stream.kind}.{reason}"] += 1
        stream.poison(detail)

    # -- cycles ------------------------------------------------------------------------------
    def check(self, now: float) -> Tuple[str, str, float, float]:
        """(reason, detail, joint age [s], cloud age [s]) at cycle time `now`; reason "" when every stream the cycles
        need may be used (the cloud's age is nan without a cloud input; the skeleton's is now - skeleton.stamp)."""
        joint_age = cloud_age = float("nan")
        for stream, max_age, stale in self._checked:
            if not stream.valid:
                return stream.fault, stream.detail, joint_age, cloud_age
            age = now - stream.stamp
            if age < -self.limits.clock_tolerance:
                # stamped in the future of this cycle: the clocks disagree beyond the tolerance
                self.reject(stream, "future", f"{stream.kind} stamp {stream.stamp:.9f} s is {-age:.6f} s ahead of "
                                              f"the cycle time {now:.9f} s: expected at most "
                                              f"watchdog.clock_tolerance = {self.limits.clock_tolerance:g} s")
                return stream.fault, stream.detail, joint_age, cloud_age
            if stream is self.joint:
                joint_age = age
            elif stream is self.cloud:
                cloud_age = age
            if age > max_age:
                return stale, f"{stream.kind} is {age:.6f} s old: more than {max_age:g} s", joint_age, cloud_age
        return "", "", joint_age, cloud_age

    def stopped(self, reason: str) -> None:
        self.stops[reason] += 1
        self._recovered_at = None

    def ramp(self, now: float) -> float:
        """[-] the cap on delta at a good cycle: 0 -> 1 over ramp_time after the last stop."""
        if self._recovered_at is None:
            self._recovered_at = now
        if self.limits.ramp_time == 0.0:
            return 1.0
        return min(1.0, max(0.0, (now - self._recovered_at) / self.limits.ramp_time))
