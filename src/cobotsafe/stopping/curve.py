"""The stop-time model the monitor uses: T_s as a step function of the speed ratio, one curve per payload class.

    curve = StopTimeCurve(payload=2.0, speed_ratio=(0.3, 0.6, 1.0), stop_time=(0.21, 0.33, 0.47))
    curve.at(speed_ratio(dq_nominal, robot.velocity_limit))    # [s]; ValueError above 1.0 (not measured)

The speed ratio is r = max_j |qdot_j| / velocity_limit_j [-]: scaling the velocity by delta scales r by delta, so
under delta <= 1 the robot's actual r never exceeds the nominal one. T_s(r) is the value at the first breakpoint
>= r: with a true stop time that does not decrease with speed, the value measured at the next faster speed bounds
every speed below it (docs/design.md §15). Above the top breakpoint nothing was measured and no value is given.
This module has no dependency beyond NumPy: the cell configuration and the monitor import it.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass
from typing import Mapping, Sequence, Tuple

import numpy as np

from ..checks import known_dotted_keys, number_in

CURVE_KEYS = ("payload", "speed_ratio", "stop_time")


@dataclass(frozen=True)
class StopTimeCurve:
    payload: float                    # [kg] the payload class: the curve holds for a robot payload up to this
    speed_ratio: Tuple[float, ...]    # [-] breakpoints r_1 < ... < r_n, r = max_j |qdot_j| / velocity_limit_j
    stop_time: Tuple[float, ...]      # [s] T_s at each breakpoint (non-decreasing: an upper envelope)

    @property
    def top(self) -> float:
        """[-] the largest speed ratio the curve covers."""
        return self.speed_ratio[-1]

    @property
    def max_stop_time(self) -> float:
        """[s] the curve's largest T_s (its value at the top)."""
        return self.stop_time[-1]

    def at(self, ratio: float) -> float:
        """[s] T_s for a speed ratio r [-] in [0, top]: the value at the first breakpoint >= r. ValueError above
        the top (the stopping behaviour there was not measured) and for a ratio that is not a number >= 0."""
        r = float(ratio)
        if not r >= 0.0:
            raise ValueError(f"speed ratio = {ratio!r}: expected a number >= 0 [-]")
        i = bisect.bisect_left(self.speed_ratio, r)     # the first breakpoint >= r
        if i == len(self.speed_ratio):
            raise ValueError(f"speed ratio max_j |qdot_j| / velocity_limit_j = {r:.6g} is above the stop-time "
                             f"curve's top {self.top:.6g} (payload class {self.payload:g} kg): the stopping "
                             f"behaviour at this speed was not measured")
        return self.stop_time[i]


def speed_ratio(dq, velocity_limit) -> float:
    """[-] max_j |dq_j| / velocity_limit_j (0 for no joint)."""
    return float(np.max(np.abs(dq) / velocity_limit, initial=0.0))


def _numbers(key: str, value, unit: str, *, minimum: float, strict: bool) -> Tuple[float, ...]:
    if not isinstance(value, (list, tuple)) or not value:
        raise ValueError(f"{key} = {value!r}: expected a non-empty array of numbers [{unit}]")
    return tuple(number_in(f"{key}[{i}]", v, unit, minimum=minimum, strict=strict) for i, v in enumerate(value))


def parse_curve(key: str, raw) -> StopTimeCurve:
    """One curve from a TOML table {payload, speed_ratio, stop_time}; ValueError naming key[index] otherwise."""
    if not isinstance(raw, Mapping):
        raise ValueError(f"{key} is a {type(raw).__name__}: expected a table with {', '.join(CURVE_KEYS)}")
    known_dotted_keys(key, raw, CURVE_KEYS)
    for name in CURVE_KEYS:
        if name not in raw:
            raise ValueError(f"{key}.{name} is missing: expected {', '.join(CURVE_KEYS)}")
    payload = number_in(f"{key}.payload", raw["payload"], "kg", minimum=0)
    ratio = _numbers(f"{key}.speed_ratio", raw["speed_ratio"], "-", minimum=0, strict=False)
    times = _numbers(f"{key}.stop_time", raw["stop_time"], "s", minimum=0, strict=True)
    if len(ratio) != len(times):
        raise ValueError(f"{key}: speed_ratio has {len(ratio)} entries and stop_time {len(times)}: expected one "
                         f"stop time per speed ratio")
    for i in range(1, len(ratio)):
        if not ratio[i] > ratio[i - 1]:
            raise ValueError(f"{key}.speed_ratio[{i}] = {ratio[i]!r}: expected it above speed_ratio[{i - 1}] = "
                             f"{ratio[i - 1]!r} (breakpoints strictly increasing)")
        if not times[i] >= times[i - 1]:
            raise ValueError(f"{key}.stop_time[{i}] = {times[i]!r} s: expected at least stop_time[{i - 1}] = "
                             f"{times[i - 1]!r} s (an envelope that does not decrease with speed)")
    return StopTimeCurve(payload=payload, speed_ratio=ratio, stop_time=times)


def parse_curves(key: str, raw) -> Tuple[StopTimeCurve, ...]:
    """The curves of an array of tables (one per payload class, payloads distinct), sorted by payload."""
    if not isinstance(raw, (list, tuple)) or not raw:
        raise ValueError(f"{key} = {raw!r}: expected a non-empty array of tables [[{key}]]")
    curves = [parse_curve(f"{key}[{i}]", entry) for i, entry in enumerate(raw)]
    seen = {}
    for i, c in enumerate(curves):
        if c.payload in seen:
            raise ValueError(f"{key}[{i}].payload = {c.payload:g} kg: payload class already given by "
                             f"{key}[{seen[c.payload]}]: expected one curve per payload")
        seen[c.payload] = i
    return tuple(sorted(curves, key=lambda c: c.payload))


def select_curve(curves: Sequence[StopTimeCurve], payload: float) -> StopTimeCurve:
    """The curve of the lightest payload class >= payload [kg]: a heavier payload brakes no faster (docs/design.md
    §15). ValueError when every class is lighter."""
    for c in sorted(curves, key=lambda c: c.payload):
        if c.payload >= payload:
            return c
    classes = ", ".join(f"{c.payload:g}" for c in curves)
    raise ValueError(f"the robot's payload {payload:g} kg is above every stop-time curve's payload class "
                     f"({classes} kg): expected a curve measured with at least this payload")
