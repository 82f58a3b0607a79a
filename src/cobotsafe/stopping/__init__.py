"""Stopping time and distance from a robot's recorded joint states (issue 24 §3, docs/stopping.md).

    cobotsafe stopping --bag B --config cell.toml --out DIR      # events -> measurements -> fit -> report

Modules, one job each: curve (the T_s(speed ratio) model the monitor evaluates; NumPy only), series (joint
states and the stop trigger read from a bag), events (stop events in the series), measure (per event, joint
and link point: stopping time, distance, initial speed), fit (the conservative envelope), report (tables,
plots, the cell TOML values), sources (bags with known stopping behaviour: synthetic and the simulator's
braking), cli. Only curve is imported here: the cell configuration needs it without the rest.
"""

from .curve import StopTimeCurve, parse_curves, select_curve, speed_ratio

__all__ = ["StopTimeCurve", "parse_curves", "select_curve", "speed_ratio"]
