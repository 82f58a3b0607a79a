"""Per-call time of robot.segments (cobotsafe.Robot) for Panda and Baxter, with Pinocchio's own update
measured in the same run, and the whole cycle (robot update + kernel) on a 5,000-point human cloud.

    .venv/bin/python benchmarks/bench_robot.py [--calls 20000] [--robots panda baxter]

Each call gets a different random state (drawn once beforehand, inside the joint limits, nominal
velocity up to the velocity limits); times are per call (time.perf_counter_ns around one call),
reported as p50, p99 and worst [us] after a warm-up. The rows run interleaved in --rounds rounds,
so a burst of load from other processes spreads over all rows; "best p50" is the p50 of the
quietest round. Rows:
  segments            robot.segments(q, dq): checks, Pinocchio, blocks, kernel validation
  segments (no check) robot.segments(q, dq, validate=False), as cobotsafe.scale_robot calls it
  segments constant   the ISO/TS 15066 constant-inertia option
  pinocchio baseline  pin.forwardKinematics + pin.computeJointJacobians + pin.crba on the same model
  cycle, 5000 points  cobotsafe.scale_robot(...) on a human cloud in front of the robot (mixed, exact)
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np


def machine() -> str:
    cpu = "unknown CPU"
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return f"{cpu}, {os.cpu_count()} logical CPUs, load average {load:.2f}, {platform.system()} {platform.release()}"


def percentiles(rounds) -> str:
    us = np.concatenate(rounds).astype(np.float64) / 1e3
    p50, p99 = np.percentile(us, [50, 99])
    best = min(np.percentile(r, 50) for r in rounds) / 1e3
    return f"{p50:9.1f} {p99:9.1f} {us.max():9.1f} {best:9.1f}"


def time_calls(fn, states, warmup: int = 200):
    for i in range(min(warmup, len(states))):
        fn(*states[i])
    out = np.empty(len(states), dtype=np.int64)
    clock = time.perf_counter_ns
    for i, st in enumerate(states):
        t0 = clock()
        fn(*st)
        out[i] = clock() - t0
    return out


def human_cloud(rng, n: int, centre) -> np.ndarray:
    """A person-sized cloud (torso, head, arms) of n points around `centre` [m]."""
    pts = rng.normal(size=(n, 3)) * [0.12, 0.18, 0.35] + centre
    hands = rng.uniform(size=(n // 5, 1)) * np.array([-0.4, 0.0, 0.0]) + centre + [0.0, 0.0, 0.1]
    pts[: n // 5] = hands + rng.normal(size=(n // 5, 3)) * 0.04
    return pts


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--calls", type=int, default=20000, help="timed calls per row (default 20000)")
    parser.add_argument("--cycle-calls", type=int, default=2000, help="timed calls of the whole cycle")
    parser.add_argument("--robots", nargs="*", default=["panda", "baxter"])
    parser.add_argument("--rounds", type=int, default=5, help="interleaved rounds (default 5)")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args(argv)

    import pinocchio as pin

    import cobotsafe as cs

    print(f"machine: {machine()}")
    print(f"python {platform.python_version()}, numpy {np.__version__}, pinocchio {pin.__version__}, "
          f"cobotsafe {cs.__version__}")
    print(f"{'robot':<8} {'row':<22} {'p50 [us]':>9} {'p99 [us]':>9} {'worst':>9} {'best p50':>9}")
    for name in args.robots:
        robot = cs.robots.load(name)
        const = cs.robots.load(name, inertia="constant")
        rng = np.random.default_rng(args.seed)
        states = [(robot.random_configuration(rng), robot.random_velocity(rng)) for _ in range(args.calls)]
        model = robot.model.copy()
        data = model.createData()

        def baseline(q, dq):
            pin.forwardKinematics(model, data, q)
            pin.computeJointJacobians(model, data, q)
            pin.crba(model, data, q)

        rows = [
            ("segments", lambda q, dq: robot.segments(q, dq)),
            ("segments (no check)", lambda q, dq: robot.segments(q, dq, validate=False)),
            ("segments constant", lambda q, dq: const.segments(q, dq)),
            ("pinocchio baseline", baseline),
        ]
        # whole cycle: 5,000 points of a person in front of the robot
        a, b = robot.positions(states[0][0])
        centre = np.array([0.9, 0.0, float(np.mean(b[:, 2]))])
        cloud = human_cloud(rng, 5000, centre)
        c = np.full(len(cloud), 0.5)
        rows.append(("cycle, 5000 points", lambda q, dq: cs.scale_robot(robot, q, dq, cloud, c)))
        counts = [args.calls] * 4 + [args.cycle_calls]
        samples = {row: [] for row, _ in rows}
        for r in range(args.rounds):
            for (row, fn), n in zip(rows, counts):
                chunk = n // args.rounds
                samples[row].append(time_calls(fn, states[r * chunk:(r + 1) * chunk]))
        print(f"{name} ({robot.nq} DOF, {len(robot)} segments)")
        for row, _ in rows:
            print(f"{'':<8} {row:<22} {percentiles(samples[row])}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
