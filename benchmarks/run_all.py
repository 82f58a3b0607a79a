"""Kernel benchmarks of issue 2, all in one run: writes the scenes, times the C++ kernel (bench_kernel),
the Python call, and the vectorised NumPy baseline of the same exact solve, and prints Markdown tables
for docs/benchmarks.md (and a JSON record with --json).

    python benchmarks/run_all.py [--bench build/cpp/cobotsafe_bench] [--quick] [--json out.json]

Targets (issue 2): P p50 <= 0.2 ms on one core and >= 400x NumPy; F p50 <= 5 ms; >= 1e8 pair
evaluations per second per core when every pair is close.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import cobotsafe as cs  # noqa: E402
import numpy_exact  # noqa: E402
import scenes  # noqa: E402


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def percentiles(seconds):
    us = np.asarray(seconds) * 1e6
    return {"p50_us": float(np.percentile(us, 50)), "p99_us": float(np.percentile(us, 99)), "worst_us": float(us.max())}


def time_calls(fn, reps, warmup=5):
    for _ in range(warmup):
        fn()
    out = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def run_cpp(bench: Path, scene: Path, reps: int, criterion: str = "mixed", prune: bool = True,
            per_point: bool = False):
    # One core: pin the process so the numbers are single-core figures.
    cmd = ["taskset", "-c", "0", str(bench), str(scene), str(reps), criterion, "1" if prune else "0",
           "1" if per_point else "0"]
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bench", type=Path, default=Path("build/cpp/cobotsafe_bench"))
    ap.add_argument("--scenes", type=Path, default=Path("build/bench-scenes"))
    ap.add_argument("--quick", action="store_true", help="fewer repetitions")
    ap.add_argument("--json", type=Path, help="also write the raw figures here")
    ap.add_argument("--ratio-rounds", type=int, default=5,
                    help="rounds of the kernel and the NumPy baseline timed side by side (default 5)")
    args = ap.parse_args()
    reps = 200 if args.quick else 2000
    paths, inputs = scenes.build(args.scenes)
    record = {"cpu": cpu_model(), "python": platform.python_version(), "cobotsafe": cs.__version__,
              "load_average": os.getloadavg(), "results": []}

    def add(name, **fields):
        fields["name"] = name
        record["results"].append(fields)
        return fields

    # C++ kernel, one core.
    # Rows: scene, criterion, pruning, per-point deltas (as the monitor's web view asks for), repetitions.
    for scene, crit, prune, per_point, n in [
            ("P", "mixed", True, False, reps), ("P", "ssm", True, False, reps), ("P", "pfl", True, False, reps),
            ("P22", "mixed", True, False, reps), ("F", "mixed", True, False, max(reps // 10, 50)),
            ("F", "ssm", True, False, max(reps // 10, 50)), ("W", "mixed", True, False, reps),
            ("W", "mixed", False, False, max(reps // 10, 50)), ("P", "mixed", False, False, max(reps // 10, 50)),
            ("N", "mixed", True, False, max(reps // 20, 30)), ("N", "ssm", True, False, max(reps // 20, 30)),
            ("F", "mixed", True, True, max(reps // 10, 50)), ("N", "mixed", True, True, max(reps // 20, 30))]:
        r = run_cpp(args.bench, paths[scene], n, crit, prune, per_point)
        label = ("" if prune else " (no pruning)") + (" (per-point deltas)" if per_point else "")
        add(f"C++ {scene} {crit}{label}", scene=scene, criterion=crit, prune=prune, per_point=per_point,
            segments=r["segments"], points=r["points"], p50_us=r["p50_us"], p99_us=r["p99_us"],
            worst_us=r["worst_us"], pairs_per_s=r["pairs_per_s_p50"], delta=r["delta"],
            pairs_solved=r["pairs_solved"], reordered=bool(r.get("reordered", 0)), compiler=r["compiler"],
            flags=r["flags"])

    # Python call and the NumPy baseline of the same solve, measured in this run on the same scene, on the C++
    # benchmark's CPU (unpinned, the Python call took 55-60 us on this VM where it takes 35 us on CPU 0).
    before = os.sched_getaffinity(0)
    os.sched_setaffinity(0, {0})
    seg, pts, c = inputs["P"]
    # the two-body model, as the C++ benchmark's scene files (no kinetic energy) and the NumPy baseline
    res = cs.scale(seg, pts, c, impact_model="two_body")
    py = percentiles(time_calls(lambda: cs.scale(seg, pts, c, impact_model="two_body"), reps))
    add("Python cs.scale P mixed", scene="P", **py, delta=res.delta)
    arrays = dict(a=seg.a, b=seg.b, va=seg.va, vb=seg.vb, maa=seg.maa, mab=seg.mab, mbb=seg.mbb, radius=seg.radius)
    delta_np, _, _ = numpy_exact.numpy_scale(**arrays, points=pts, c=c)
    base = percentiles(time_calls(lambda: numpy_exact.numpy_scale(**arrays, points=pts, c=c), 10 if args.quick else 30,
                                  warmup=2))
    add("NumPy baseline P mixed", scene="P", **base, delta=float(delta_np))
    # The whole cycle of the robot issue: Baxter's profile (22 segments) updated from (q, dq) by
    # Pinocchio, then the kernel, on the P cloud.
    robot = cs.robots.load("baxter")
    q, dq = scenes.robot_state(robot, np.random.default_rng(2020))
    seg22, pts22, c22 = inputs["P22"]
    res = cs.scale_robot(robot, q, dq, pts22, c22)
    cycle = percentiles(time_calls(lambda: cs.scale_robot(robot, q, dq, pts22, c22), reps))
    add("Python cycle: baxter.segments + cs.scale, P", scene="P22", **cycle, delta=res.delta)
    update = percentiles(time_calls(lambda: robot.segments(q, dq, validate=False), reps))
    add("Python baxter.segments (no check)", scene="P22", **update, delta=float("nan"))
    cpp_p = next(r for r in record["results"] if r["name"] == "C++ P mixed")
    record["speedup_vs_numpy"] = {"cpp": base["p50_us"] / cpp_p["p50_us"], "python": base["p50_us"] / py["p50_us"]}
    # The same ratio with the two timed side by side: the rows above are measured a minute or more apart, and on a
    # shared machine the load changes between them (the kernel's P and the baseline then move by up to 1.5x, not
    # together). Each round times the C++ kernel on P, then the baseline, both on CPU 0.
    rounds = []
    try:
        for _ in range(args.ratio_rounds):
            kernel = run_cpp(args.bench, paths["P"], 200 if args.quick else 1000)["p50_us"]
            numpy_p50 = percentiles(time_calls(lambda: numpy_exact.numpy_scale(**arrays, points=pts, c=c),
                                               5 if args.quick else 10, warmup=1))["p50_us"]
            rounds.append({"kernel_p50_us": kernel, "numpy_p50_us": numpy_p50, "ratio": numpy_p50 / kernel})
    finally:
        os.sched_setaffinity(0, before)
    ratios = sorted(r["ratio"] for r in rounds)
    record["speedup_vs_numpy_interleaved"] = {"rounds": rounds, "median": float(np.median(ratios)),
                                              "min": ratios[0], "max": ratios[-1]}

    if args.json:
        args.json.write_text(json.dumps(record, indent=2))
    print(f"Machine: {record['cpu']}, Python {record['python']}, load average {record['load_average']}")
    print(f"Compiler: {cpp_p['compiler']}; kernel flags: {cpp_p['flags']}\n")
    print("| run | segments x points | p50 [us] | p99 [us] | worst [us] | pairs/s (p50) | delta | pairs solved |")
    print("|---|---|---|---|---|---|---|---|")
    for r in record["results"]:
        shape = f"{r.get('segments', len(inputs[r['scene']][0]))} x {r.get('points', len(inputs[r['scene']][1]))}"
        pps = f"{r['pairs_per_s']:.3g}" if "pairs_per_s" in r else ""
        delta = "" if r["delta"] != r["delta"] else f"{r['delta']:.4f}"
        print(f"| {r['name']} | {shape} | {r['p50_us']:.1f} | {r['p99_us']:.1f} | {r['worst_us']:.1f} | {pps} | "
              f"{delta} | {r.get('pairs_solved', '')} |")
    s = record["speedup_vs_numpy"]
    print(f"\nP mixed, NumPy baseline p50 / kernel p50: C++ call {s['cpp']:.0f}x, Python call {s['python']:.0f}x")
    inter = record["speedup_vs_numpy_interleaved"]
    print(f"The same, the two timed side by side on CPU 0 in {len(inter['rounds'])} rounds: median "
          f"{inter['median']:.0f}x (min {inter['min']:.0f}x, max {inter['max']:.0f}x); per round (kernel us, "
          "NumPy us): " + ", ".join(f"{r['kernel_p50_us']:.1f} / {r['numpy_p50_us']:.0f}" for r in inter["rounds"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
