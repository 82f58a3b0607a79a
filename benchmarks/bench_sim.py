"""Speed of the closed-loop simulator (issue 21, part 4): real-time factor of one criterion's closed loop
in a warm worker.

    OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/bench_sim.py \
        [--duration 12] [--seeds 3] [--out benchmarks/results/sim_speed.json]

One process: a warm-up run per robot (imports, the body model, the nominal trajectory and whatever the
simulator caches per process get loaded), then timed runs of `simulate(robot, criterion, seed, params)` for
Baxter and Panda, criteria mixed and pfl, --seeds seeds other than the warm-up's, default SimParams but the
duration. Per run: wall time, split into set-up (up to the safety function's construction: robot models,
nominal trajectory, the scene) and the loop (the rest); the real-time factor is simulated seconds / wall
seconds (whole call; the loop alone beside it). Target: >= 10x real time per core.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_robot import machine  # noqa: E402

ROBOTS = ("baxter", "panda")
CRITERIA = ("mixed", "pfl")
WARMUP_SEED = 1


def cpu_model() -> str:
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            return line.split(":", 1)[1].strip()
    return "unknown CPU"


def timed_run(robot: str, criterion: str, seed: int, params) -> dict:
    """One simulate() call: wall [s], set-up [s] (until the safety function is built), loop [s]."""
    from cobotsafe.sim.scaling import SafetyFunction
    from cobotsafe.sim.simulate import simulate

    marks = {}

    def factory(*args, **kwargs):
        sf = SafetyFunction(*args, **kwargs)
        marks["setup_end"] = time.perf_counter()
        return sf

    t0 = time.perf_counter()
    run = simulate(robot, criterion, seed, params, safety_factory=factory)
    t1 = time.perf_counter()
    wall = t1 - t0
    setup = marks["setup_end"] - t0
    return dict(robot=robot, criterion=criterion, seed=seed, simulated_s=params.duration, wall_s=wall,
                setup_s=setup, loop_s=wall - setup, realtime_factor=params.duration / wall,
                loop_realtime_factor=params.duration / (wall - setup), contacts=len(run.contacts),
                frames=int(len(run.decision_t)), samples=int(len(run.t)))


def summary(rows) -> dict:
    rtf = np.array([r["realtime_factor"] for r in rows])
    loop = np.array([r["loop_realtime_factor"] for r in rows])
    return dict(runs=len(rows), realtime_factor_p50=float(np.median(rtf)), realtime_factor_worst=float(rtf.min()),
                loop_realtime_factor_p50=float(np.median(loop)), loop_realtime_factor_worst=float(loop.min()),
                setup_s_p50=float(np.median([r["setup_s"] for r in rows])),
                loop_s_p50=float(np.median([r["loop_s"] for r in rows])),
                wall_s_p50=float(np.median([r["wall_s"] for r in rows])))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=12.0, help="simulated seconds per run (default 12)")
    parser.add_argument("--seeds", type=int, default=3, help="timed seeds per robot and criterion (default 3)")
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "results" / "sim_speed.json")
    parser.add_argument("--label", default="", help="a note stored in the JSON (e.g. baseline)")
    args = parser.parse_args(argv)
    if not args.duration > 0 or args.seeds < 1:
        raise ValueError("expected --duration > 0 [s] and --seeds >= 1")

    import cobotsafe as cs
    from cobotsafe.sim.params import SimParams

    params = SimParams(duration=args.duration)
    print(f"machine: {machine()}")
    warm = {}
    for robot in ROBOTS:
        w = timed_run(robot, CRITERIA[0], WARMUP_SEED, params)
        warm[robot] = w
        print(f"warm-up {robot}: {w['wall_s']:.2f} s (set-up {w['setup_s']:.2f} s)", flush=True)
    rows = []
    print(f"{'robot':7s} {'criterion':9s} {'seed':>5s} {'wall s':>7s} {'set-up':>7s} {'loop':>7s} {'x real':>7s}")
    for robot in ROBOTS:
        for seed in range(2020, 2020 + args.seeds):
            for criterion in CRITERIA:
                r = timed_run(robot, criterion, seed, params)
                rows.append(r)
                print(f"{robot:7s} {criterion:9s} {seed:5d} {r['wall_s']:7.2f} {r['setup_s']:7.2f} {r['loop_s']:7.2f} "
                      f"{r['realtime_factor']:7.2f}", flush=True)
    groups = {f"{robot}/{criterion}": summary([r for r in rows if r["robot"] == robot and r["criterion"] == criterion])
              for robot in ROBOTS for criterion in CRITERIA}
    out = dict(label=args.label, date=time.strftime("%Y-%m-%d %H:%M"), machine=machine(), cpu=cpu_model(),
               cores=os.cpu_count(), load_average=os.getloadavg()[0], python=platform.python_version(),
               numpy=np.__version__, cobotsafe=cs.__version__,
               threads={k: os.environ.get(k) for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS")},
               params=dict(duration=args.duration, rest="SimParams defaults"), warmup=warm,
               overall=summary(rows), groups=groups, runs=rows)
    for name, g in [("overall", out["overall"])] + list(groups.items()):
        print(f"{name:14s} x real p50 {g['realtime_factor_p50']:6.2f} worst {g['realtime_factor_worst']:6.2f}; "
              f"loop alone p50 {g['loop_realtime_factor_p50']:6.2f}; set-up p50 {g['setup_s_p50']:.2f} s, "
              f"loop p50 {g['loop_s_p50']:.2f} s")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
