"""`cobotsafe reproduce`: the paper's validation in simulation, written to DIR/summary.json, report.md, *.png.

    from cobotsafe.sim.reproduce import reproduce
    summary = reproduce("baxter", quick=True, seed=2020, out="demo-out")

The four runs (pfl, ssm, mixed, mixed_constant_mass) share the scenario and the seed; they run in
worker processes (two at a time on this 2-core machine), each one deterministic, so the result does
not depend on how they are scheduled.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import sys
import time
from pathlib import Path
from typing import Dict, Optional, Sequence

from ..checks import flag, integer
from .params import CRITERIA, HUMANS, SimParams

QUICK_DURATION = 12.0    # [s] simulated per criterion with --quick (<= 60 s wall on 2 cores)
FULL_DURATION = 200.0    # [s] simulated per criterion otherwise (<= 10 min wall on 2 cores)
ROBOTS = ("baxter", "panda")
THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def _worker(args):
    robot, criterion, seed, params, queue = args
    from .simulate import simulate

    def progress(dt):
        if queue is not None:
            queue.put(dt)

    return simulate(robot, criterion, seed, params, progress=progress)


def run_all(robot: str, seed: int, params: SimParams, *, processes: Optional[int] = None, progress: bool = True,
            criteria: Sequence[str] = CRITERIA) -> Dict[str, object]:
    """{criterion: Run} for every criterion, each in a worker process, with a tqdm bar over simulated time."""
    processes = processes or min(len(criteria), max(1, os.cpu_count() or 1))
    ctx = mp.get_context("spawn")       # fresh interpreters: no Pinocchio/Open3D state crosses a fork
    total = params.duration * len(criteria)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=round(total, 1), unit="sim s", desc=f"reproduce {robot}", file=sys.stderr,
                   bar_format="{l_bar}{bar}| {n:.0f}/{total:.0f} sim s [{elapsed}<{remaining}]")
    # Every run goes to a fresh worker process with one BLAS/OpenMP thread (the children inherit this), also
    # when processes = 1: the workers already use the cores, extra Open3D/OpenBLAS threads only contend
    # (the full run took 8 min with them, 2.5 min without), and one fixed thread configuration keeps the
    # last bits of every product, hence the closed-loop histories, the same however the runs are spread.
    saved = {var: os.environ.get(var) for var in THREAD_VARIABLES}
    for var in THREAD_VARIABLES:
        os.environ.setdefault(var, "1")
    try:
        result = _pool_map(ctx, processes, [(robot, c, seed, params) for c in criteria], bar)
    finally:
        for var, value in saved.items():
            if value is None:
                os.environ.pop(var, None)
            else:
                os.environ[var] = value
    if bar:
        bar.n = bar.total
        bar.close()
    return dict(zip(criteria, result))


def _pool_map(ctx, processes: int, jobs, bar):
    with ctx.Manager() as manager:
        queue = manager.Queue()
        with ctx.Pool(processes) as pool:
            pending = pool.map_async(_worker, [job + (queue,) for job in jobs])
            while not pending.ready():
                pending.wait(0.2)
                while not queue.empty():
                    dt = queue.get()
                    if bar:
                        bar.update(min(dt, bar.total - bar.n))
            return pending.get()


def reproduce(robot: str = "baxter", quick: bool = False, seed: int = 2020, out="reproduce-out", *,
              human: str = "slow", params: Optional[SimParams] = None, processes: Optional[int] = None,
              progress: bool = True) -> Dict:
    """Run the four criteria on one scenario, write out/summary.json, out/report.md and the figures.

    human: "slow" (the default: the person slowed to 0.25 m/s, the controller's allowance covering it, the
    premise of the guarantee) or "fast" (the scripts at their own speed, no allowance: beyond the premise),
    params.HUMANS. Returns the summary dict (the schema of summary.json). params overrides the defaults (its
    duration wins over quick, its human fields over human).
    """
    from .figures import write_figures
    from .report import summary_of, write_report

    if robot not in ROBOTS:
        raise ValueError(f"robot = {robot!r}: expected one of {', '.join(ROBOTS)}")
    if integer("seed", seed, "an integer >= 0") < 0:     # cobotsafe.checks: int or NumPy integer, no bool
        raise ValueError(f"seed = {seed!r}: expected an integer >= 0")
    seed = int(seed)
    quick, progress = flag("quick", quick), flag("progress", progress)
    if processes is not None and integer("processes", processes, "an integer >= 1 or None") < 1:
        raise ValueError(f"processes = {processes!r}: expected an integer >= 1 or None")
    processes = None if processes is None else int(processes)
    if human not in HUMANS:
        raise ValueError(f"human = {human!r}: expected one of {', '.join(HUMANS)}")
    if params is None:
        params = SimParams(duration=QUICK_DURATION if quick else FULL_DURATION, **HUMANS[human])
    params = params.check()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    wall0 = time.perf_counter()
    runs = run_all(robot, seed, params, processes=processes, progress=progress)
    summary = summary_of(runs, robot, seed, params)
    (out / "summary.json").write_text(json.dumps(summary, indent=2, allow_nan=True) + "\n")
    figures = write_figures(runs, params, out)
    write_report(runs, summary, figures, params, out, wall_time=time.perf_counter() - wall0, quick=quick)
    return summary


def main(argv=None) -> int:
    """cobotsafe reproduce [--robot baxter|panda] [--human slow|fast] [--quick] [--seed N] --out DIR"""
    parser = argparse.ArgumentParser(prog="cobotsafe reproduce",
                                     description="Reproduce the validation of Lucci et al. 2020 in simulation.")
    add_arguments(parser)
    args = parser.parse_args(argv)
    return run_from_args(args)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The subcommand's options (for cli.py's subparser)."""
    parser.add_argument("--robot", default="baxter", choices=ROBOTS, help="robot model (default baxter)")
    parser.add_argument("--quick", action="store_true",
                        help=f"{QUICK_DURATION:.0f} s of simulated time per criterion instead of {FULL_DURATION:.0f} s")
    parser.add_argument("--human", default="slow", choices=tuple(HUMANS),
                        help="slow (default): the person moves at most 0.25 m/s and the controller allows for it, "
                             "the premise of the guarantee; fast: the scripts at their own speed (hands up to "
                             "~1.4 m/s) with no allowance, beyond the premise (the audits count what happens)")
    parser.add_argument("--seed", type=int, default=2020, help="scenario seed (default 2020)")
    parser.add_argument("--out", required=True, help="output folder for summary.json, report.md and the figures")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run_from_args(args) -> int:
    try:
        summary = reproduce(args.robot, quick=args.quick, seed=args.seed, out=args.out,
                            human=getattr(args, "human", "slow"), progress=not args.no_progress)
    except ValueError as exc:
        print(f"cobotsafe reproduce: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out)
    crit = summary["criteria"]
    print(f"report: {out / 'report.md'}  (summary.json, figures beside it)")
    for name in CRITERIA:
        c = crit[name]
        print(f"  {name:<20} r mean {c['r']['mean']:.3f} 1/s (n = {c['r']['n']}), ee velocity mean "
              f"{c['ee_velocity']['mean']:.3f} m/s, {c['throughput_cycles_per_min']:.2f} cycles/min, "
              f"violations {c['violations']}, impacts over limit {c['impacts_over_limit']}, "
              f"forces over limit in MuJoCo {c['forces_over_limit']}")
    t = summary["tests"]
    print(f"  Mann-Whitney (left-tailed): r PFL<SSM p = {t['r_pfl_lt_ssm_p']:.3g}, r SSM<Mixed p = "
          f"{t['r_ssm_lt_mixed_p']:.3g}, v PFL<SSM p = {t['v_pfl_lt_ssm_p']:.3g}, v SSM<Mixed p = "
          f"{t['v_ssm_lt_mixed_p']:.3g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
