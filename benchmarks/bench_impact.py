"""Per-call time of the impact models (docs/design.md §11) against the paper's two-body model, measured in the same
run on the same states: cobotsafe.scale_robot on a 5,000-point human cloud in front of the robot.

    .venv/bin/python benchmarks/bench_impact.py [--calls 2000] [--rounds 4] [--robots panda baxter]

Rows (each call a different random state, drawn once; interleaved in --rounds rounds so that load from other
processes spreads over all rows; p50, p99, worst and the best round's p50 [us]):
  two_body            impact_model="two_body" (the paper's bound; the baseline)
  energy              the default: torque-off from the onset (kinetic energy from Pinocchio's CRBA)
  energy, t_r 20 ms   torque-off after 20 ms (the path acceleration and each point's k too)
  brake, t_r 20 ms    brake after 20 ms (4-8 kernel calls of regula falsi)
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from bench_robot import machine, percentiles, time_calls  # noqa: E402

import cobotsafe as cs  # noqa: E402


def human_in_front(robot, rng, n=5000):
    """A box of points 0.3-0.7 m in front of the robot's reach, hand and chest regions alternating."""
    pts = rng.uniform([0.3, -0.4, 0.0], [0.7, 0.4, 0.9], size=(n, 3))
    regions = cs.body_regions()
    c = np.where(np.arange(n) % 2 == 0, regions["hand"].c(), regions["chest"].c())
    k = np.where(np.arange(n) % 2 == 0, regions["hand"].k, regions["chest"].k)
    return pts, c, k


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--calls", type=int, default=2000)
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--robots", nargs="+", default=["panda", "baxter"])
    args = ap.parse_args()
    print(f"# {machine()}; cobotsafe SIMD path {cs.simd_path()}")
    print(f"{'robot':8} {'row':20} {'p50':>9} {'p99':>9} {'worst':>9} {'best p50':>9}   [us]  delta median")
    for name in args.robots:
        robot = cs.robots.load(name)
        rng = np.random.default_rng(7)
        points, c, k = human_in_front(robot, rng)
        states = [(robot.random_configuration(rng), robot.random_velocity(rng, 0.7)) for _ in range(args.calls)]
        rows = {
            "two_body": dict(impact_model="two_body"),
            "energy": dict(),
            "energy, t_r 20 ms": dict(contact_reaction_time=0.02, stiffness=k),
            "brake, t_r 20 ms": dict(contact_reaction="brake", contact_reaction_time=0.02, stiffness=k),
        }
        times = {r: [] for r in rows}
        deltas = {r: [] for r in rows}
        per_round = max(1, args.calls // args.rounds)
        for start in range(0, args.calls, per_round):
            chunk = states[start:start + per_round]
            for row, kw in rows.items():
                def call(q, dq, kw=kw):
                    return cs.scale_robot(robot, q, dq, points, c, **kw)
                times[row].append(time_calls(call, chunk, warmup=min(20, len(chunk))))
        for row, kw in rows.items():
            for q, dq in states[:200]:
                deltas[row].append(cs.scale_robot(robot, q, dq, points, c, **kw).delta)
            print(f"{name:8} {row:20} {percentiles(times[row])}   {np.median(deltas[row]):.4f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
