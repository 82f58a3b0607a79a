"""The conservative stop-time envelope: T_s(speed ratio) per payload class from the measured events.

    fits = fit_curves(measurements, bins=10, margin=0.1, margin_time=0.01)   # [CurveFit], lightest payload first

Per payload class, the event samples (r_i, T_i) (r the speed ratio at the trigger, T the event's T_s sample,
EventMeasurement.fit_time) are grouped in `bins` equal bins of r over [0, max r]. Each non-empty bin gives one
breakpoint at its fastest event's r, with the value (1 + margin) x max{T_i : r_i <= breakpoint} + margin_time:
the running maximum makes it non-decreasing in r, and the curve's step rule (the value at the first breakpoint
>= r, cobotsafe.stopping.curve) then bounds every event, and every speed up to the top when the true stop time
does not decrease with speed (docs/design.md §15). A heavier class is raised where needed so that it is never
below a lighter one (a heavier payload brakes no faster). CurveFit reports how much the curve over-estimates
the events it was fitted to.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, List, Sequence

import numpy as np

from ..checks import integer_in, number_in
from .curve import StopTimeCurve
from .measure import EventMeasurement


@dataclass(frozen=True)
class CurveFit:
    curve: StopTimeCurve
    events: int                    # [-] events of this payload class
    raised: int                    # [-] breakpoints raised to a lighter class's value
    over: np.ndarray               # (events,) [s] curve.at(r_i) - T_i, >= margin_time
    over_ratio: np.ndarray         # (events,) [-] curve.at(r_i) / T_i
    samples: np.ndarray            # (events, 2) (r_i [-], T_i [s]) in the class's order


def envelope(ratio: np.ndarray, times: np.ndarray, *, bins: int, margin: float, margin_time: float):
    """(breakpoints [-], values [s]) of one class (see the module's docstring)."""
    top = float(ratio.max())
    edges = np.linspace(0.0, top, bins + 1)
    which = np.clip(np.searchsorted(edges, ratio, side="left") - 1, 0, bins - 1)   # bin i: (edge_i, edge_i+1]
    points = sorted({float(ratio[which == i].max()) for i in np.unique(which)})
    values = [float(times[ratio <= r].max()) * (1.0 + margin) + margin_time for r in points]
    return np.array(points), np.maximum.accumulate(values)


def fit_curves(measurements: Sequence[EventMeasurement], *, bins: int = 10, margin: float = 0.1,
               margin_time: float = 0.01) -> List[CurveFit]:
    bins = integer_in("bins", bins, minimum=1, maximum=1000)
    margin = number_in("margin", margin, "-", minimum=0)
    margin_time = number_in("margin_time", margin_time, "s", minimum=0)
    if not measurements:
        raise ValueError("no stop event was measured: expected at least one to fit the stop-time curve")
    classes: Dict[float, List[EventMeasurement]] = {}
    for m in measurements:
        classes.setdefault(m.payload, []).append(m)
    fits: List[CurveFit] = []
    for payload in sorted(classes):
        ms = classes[payload]
        samples = np.array([(m.speed_ratio, m.fit_time) for m in ms])
        points, values = envelope(samples[:, 0], samples[:, 1], bins=bins, margin=margin, margin_time=margin_time)
        raised = 0
        for lighter in fits:   # never below a lighter class where that one is defined
            low = lighter.curve
            for i, r in enumerate(points):
                floor = low.at(min(r, low.top))
                if floor > values[i]:
                    values[i], raised = floor, raised + 1
            values = np.maximum.accumulate(values)
        curve = StopTimeCurve(payload=float(payload), speed_ratio=tuple(float(x) for x in points),
                              stop_time=tuple(float(x) for x in values))
        bound = np.array([curve.at(r) for r in samples[:, 0]])
        fits.append(CurveFit(curve=curve, events=len(ms), raised=raised, over=bound - samples[:, 1],
                             over_ratio=bound / samples[:, 1], samples=samples))
    return fits
