"""The clamping decision's cost (docs/design.md §16): per cloud and per cycle, at 5,000 and 217,088 points.

    .venv/bin/python benchmarks/bench_clamping.py [--cycles 300] [--cpu 0] [--json PATH]

The bundled Baxter cell (14 segments: the longest capsule of each arm link, as monitor_latency.py) with a
[geometry] section of the F frame's own surroundings: the wall x = -1.2 m, the floor z = -0.95 m and the table
top z = -0.05 m (x in [0.3, 0.9] m, |y| < 0.8 m) as two planes and a 5 cm box. Rows "P 5,000" (the camera's
points of the person) and "F 217,088" (the 512 x 424 frame: every pixel a human point, the wall's, the floor's
and the table's included). Timed, p50 / p99 / worst over the cycles:
  prepare   once per cloud: the distance of every point to the shapes, its reach, its transient c and 1/m_H
  decide    once per cycle: ClampingModel.decide (shapes within reach, pinches between the robot's links)
  step      Monitor.step's compute time (MonitorOutput.compute_time: robot, allowance, decision, kernel, and the
            all-clamped kernel call where it may give the larger δ), with and without [geometry] on the same
            inputs: the difference is what the decision costs the cycle
Each workload runs at its joint velocity and at 0.1 x (a slower robot leaves more points free).
The cycle's compute bound is watchdog.max_compute_time = 10 ms (it also enters the allowance, so it is kept): the
kernel's own budget is off here (an injected timer), every cycle is timed to its end, and the cycles over the
bound, which the monitor stops, are counted.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from monitor_latency import baxter14, machine, stats, workloads  # noqa: E402

from cobotsafe.monitor import Monitor, load_cell  # noqa: E402
from cobotsafe.monitor.config import parse_config  # noqa: E402

F_GEOMETRY = {
    "plane": [{"name": "wall", "point": [-1.2, 0.0, 0.0], "normal": [1.0, 0.0, 0.0]},
              {"name": "floor", "point": [0.0, 0.0, -0.95], "normal": [0.0, 0.0, 1.0]}],
    "box": [{"name": "table", "center": [0.6, 0.0, -0.075], "size": [0.6, 1.6, 0.05]}],
}


def geometry_config(cfg):
    return dataclasses.replace(cfg, geometry=parse_config({"geometry": F_GEOMETRY}).geometry)


def run(cfg, robot, q, dq, points, labels, cycles: int):
    # the real clock through another callable: the kernel's own budget is off, so that a cycle over the bound is timed
    # to its end (the monitor then stops it, reason overrun, and the row counts it)
    mon = Monitor(robot, cfg, timer=lambda: time.perf_counter())
    mon.reserve(len(points))
    t0 = 1000.0
    prepare, decide, compute, outs, shares = [], [], [], [], []
    model = mon._clamping
    for i in range(cycles):
        now = t0 + 0.05 * i
        mon.joint_state(now, q, dq, received=now)
        start = time.perf_counter()
        assert mon.cloud(now, points, labels, received=now)
        prepare.append(time.perf_counter() - start)
        out = mon.step(now + 0.002)
        assert out.ok or out.reason == "overrun", out.detail
        compute.append(out.compute_time)
        # what the rows need, not the outputs (217,088-point masks kept over 300 cycles would be the harness's memory)
        outs.append((out.ok, out.ok and out.clamped is not None and bool(out.clamped.all())))
        if model is not None:    # the decision alone, on the cycle's own inputs
            n = len(points)
            seg = robot.segments(q, dq, validate=False)
            start = time.perf_counter()
            e_h = cfg.safety.human_speed * (0.002 + mon._latency)         # the cycle's: inputs 2 ms old
            horizon = 0.002 + mon._latency + cfg.safety.stop_time
            mask = model.decide(mon._points[:n], mon._slack[:n], mon._reach[:n], e_h, seg.a, seg.b, seg.va, seg.vb,
                                np.asarray(robot.radius), horizon, columns=mon._xyz[:, :n])
            decide.append(time.perf_counter() - start)
            shares.append(mask.mean())
    return prepare, decide, compute, outs, shares


def measure(base, geo, robot, q, dq, points, labels, cycles: int) -> dict:
    _, _, plain, _, _ = run(base, robot, q, dq, points, labels, cycles)
    prepare, decide, with_geo, outs, shares = run(geo, robot, q, dq, points, labels, cycles)
    return {"prepare": stats(prepare), "decide": stats(decide), "step_without": stats(plain),
            "step_with": stats(with_geo), "clamped_share": float(np.mean(shares)),
            "all_clamped_taken": float(np.mean([taken for _, taken in outs])),
            "overruns_without": int(sum(t > base.watchdog.max_compute_time for t in plain)),
            "overruns_with": int(sum(not ok for ok, _ in outs)), "points": len(points)}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cycles", type=int, default=300)
    parser.add_argument("--seed", type=int, default=2020)
    parser.add_argument("--speeds", type=float, nargs="+", default=[1.0, 0.1],
                        help="factors on the workload's joint velocity (a slower robot leaves more points free)")
    parser.add_argument("--cpu", type=int, default=0, help="pin to this CPU (-1: no pinning)")
    parser.add_argument("--json", type=Path, default=HERE / "results" / "bench_clamping.json")
    args = parser.parse_args(argv)
    if args.cpu >= 0:
        os.sched_setaffinity(0, {args.cpu})
    base = load_cell("baxter")
    geo = geometry_config(base)
    robot = baxter14()
    print(f"machine: {machine()}")
    print(f"cell {base.name}, {len(robot)} segments; geometry: {', '.join(s.name for s in geo.geometry.shapes.shapes)}")
    rows = {}
    for name, (q, dq, points, labels) in workloads(args.seed).items():
        if name.startswith("3F"):
            continue
        points = np.ascontiguousarray(points, dtype=np.float64)
        for factor in args.speeds:
            row = measure(base, geo, robot, q, factor * dq, points, labels, args.cycles)
            rows[f"{name}, {factor:g} x q_dot"] = row
            print(f"{name}, {factor:g} x q_dot: {100 * row['clamped_share']:.1f} % of the points clamped by the "
                  f"geometry; the all-clamped result taken in {100 * row['all_clamped_taken']:.0f} % of the cycles; "
                  f"cycles over 10 ms: {row['overruns_without']} without, {row['overruns_with']} with the geometry")
            for key in ("prepare", "decide", "step_without", "step_with"):
                s = row[key]
                print(f"  {key:<13} p50 {s['p50_ms']:7.3f} ms  p99 {s['p99_ms']:7.3f} ms  "
                      f"worst {s['worst_ms']:7.3f} ms")
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({"machine": machine(), "rows": rows}, indent=2))
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
