"""Closed-loop simulation of the paper's validation (Lucci et al. 2020 §IV): path-consistent scaling of
a nominal pick-and-place task near a scripted person seen by a simulated depth camera, under PFL, SSM,
Mixed and Mixed with the constant-mass model; metrics, Table I, Mann-Whitney tests, independent safety
and impact audits, figures and a report (docs/simulation.md).

    from cobotsafe.sim import reproduce
    summary = reproduce("baxter", quick=True, seed=2020, out="demo-out")

Modules, in the order the data flows: params (every number), trajectory (the nominal task, toppra),
human (the person: cobotsafe.human), scaling (path rate, latency, the safety function), simulate (the
loop), metrics, audit (independent re-evaluation), figures, report, reproduce (the command).
"""

from .params import CRITERIA, SimParams

__all__ = ["CRITERIA", "SimParams", "main", "reproduce"]


def __getattr__(name):
    # reproduce and main load on first use: `python -m cobotsafe.sim.reproduce` and the worker processes
    # then import the module once, as their main module
    if name in ("main", "reproduce"):
        from . import reproduce as _module

        return getattr(_module, name)
    raise AttributeError(f"module 'cobotsafe.sim' has no attribute {name!r}")
