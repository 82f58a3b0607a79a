"""A Run as table rows: one per run, one per recorded sample, one per contact (the campaign's Parquet files).

Every column is a plain number, string or list of numbers, SI units in the names' docs below, so the tables read
back into pandas / pyarrow / polars without cobotsafe. `run_row` has the run's spec (robot, criterion, seed, setup
and every SimParams field as `p_<field>`), its outcome, and the audits; `sample_rows` the 120 ms samples of
docs/simulation.md §5; `contact_rows` every contact onset with its impact checks.
"""

from __future__ import annotations

import math
import platform
from dataclasses import asdict
from typing import Dict, List

import numpy as np

from .metrics import r_values, throughput
from .worker import RunSpec

# Columns that describe where and how fast a run executed, not what it computed: the only ones allowed to differ
# between two executions of the same spec (a local run and a cluster run, say).
EXECUTION_COLUMNS = ("wall_time_s", "host")


def _spec_columns(spec: RunSpec) -> Dict:
    return dict(run_id=spec.run_id, robot=spec.robot, criterion=spec.criterion, seed=spec.seed,
                setup=spec.params.setup)


def run_row(run, spec: RunSpec) -> Dict:
    """One row: the spec, the outcome (throughput, r sample size), the audits and the execution."""
    p = spec.params
    r, _ = r_values(run.ee_velocity, run.ee_distance, p.r_max_distance)
    unexplained = int((run.violation & ~run.stale_ok).sum())
    ratios = [c.force_ratio for c in run.contacts if c.force_ratio == c.force_ratio]
    row = _spec_columns(spec)
    row.update({f"p_{k}": (math.nan if v is None else v) for k, v in asdict(p).items()})
    row.update(
        certified=bool(p.certified),
        human=run.human,
        duration_s=float(p.duration),                        # [s] simulated
        cycle_duration_s=float(run.cycle_duration),          # [s] nominal cycle at full speed
        tau_end_s=float(run.tau_end),                        # [s] nominal time reached
        throughput_cycles_per_min=float(throughput(run.tau_end, run.cycle_duration, p.duration).cycles_per_min),
        samples=int(len(run.t)),
        r_n=int(len(r)),
        r_sum=float(r.sum()),                                # [1/s] (the pooled mean is sum r_sum / sum r_n)
        violations=int(run.violations),
        unexplained_violations=unexplained,
        explained_violations=int(run.violations) - unexplained,
        exact_inertia_violations=int(run.exact_violation.sum()) if run.exact_violation is not None else 0,
        contacts=int(len(run.contacts)),
        impacts_over_limit=int(run.impacts_over_limit),
        forces_over_limit=int(run.forces_over_limit),
        max_force_ratio=float(max(ratios)) if ratios else math.nan,   # [-] MuJoCo peak force / limit
        frames=int(len(run.decision_t)),
        perception_gap_p99_m=float(np.percentile(run.perception_gap, 99)) if len(run.perception_gap) else math.nan,
        perception_gap_max_m=float(run.perception_gap.max()) if len(run.perception_gap) else math.nan,
        wall_time_s=float(run.wall_time),
        host=platform.node(),
    )
    return row


def sample_rows(run, spec: RunSpec) -> Dict[str, List]:
    """Column lists, one entry per recorded sample (every 120 ms): time [s], path position tau [s] and rate sigma,
    command, min distance capsules -> visible cloud [m], the dense audit's delta, the violation flags, and per tool
    frame the approach velocity [m/s] and distance [m] (lists, tool frames in run.tool_frames order)."""
    n = len(run.t)
    base = _spec_columns(spec)
    cols = {k: [v] * n for k, v in base.items()}
    cols.update(
        index=list(range(n)), t_s=run.t.tolist(), tau_s=run.tau.tolist(), sigma=run.sigma.tolist(),
        command=run.command.tolist(), min_distance_m=run.min_distance.tolist(),
        audit_delta=run.audit_delta.tolist(), violation=run.violation.tolist(), explained=run.stale_ok.tolist(),
        exact_inertia_violation=(run.exact_violation.tolist() if run.exact_violation is not None else [False] * n),
        ee_velocity_mps=run.ee_velocity.tolist(), ee_distance_m=run.ee_distance.tolist(),
    )
    return cols


CONTACT_FIELDS = ("t", "segment", "segment_name", "region", "approach_speed", "relative_speed", "limit",
                  "reflected_mass", "over_limit", "seen_gap", "peak_force", "force_limit")


def contact_rows(run, spec: RunSpec) -> Dict[str, List]:
    """Column lists, one entry per contact onset (cobotsafe.sim.simulate.ContactEvent, SI units)."""
    base = _spec_columns(spec)
    cols = {k: [v] * len(run.contacts) for k, v in base.items()}
    for name in CONTACT_FIELDS:
        cols[name] = [getattr(c, name) for c in run.contacts]
    cols["force_ratio"] = [c.force_ratio for c in run.contacts]
    return cols
