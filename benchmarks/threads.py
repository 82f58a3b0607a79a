"""The Workspace's threads (issue 23): one thread against T threads on the same scenes, in interleaved rounds.

    .venv/bin/python benchmarks/threads.py [--threads 2] [--rounds 7] [--bench build/cpp/cobotsafe_bench]
                                           [--baseline OTHER_BENCH] [--json benchmarks/results/threads.json]

Each round runs cobotsafe_bench on every row with 1 thread and with T threads, back to back (not pinned: T threads
need T CPUs), so that a burst of load from other processes falls on both. Rows: F mixed (217,088 points: the cloud's
passes split over the threads), W mixed without pruning (5,000 points hugging the robot, every pair solved: the pair
scan split), P mixed (5,000 points: too few to split the cloud's passes; the scan is split). --baseline adds the one
thread runs of another build of cobotsafe_bench (e.g. the kernel before a change) to every round.

Printed per row: p50 / p99 / worst [us] of each run (the median of the rounds' p50, and the worst p99 and worst), the
ratio T threads / 1 thread of each round's p50, their median and range, and for the unpruned W the rate per thread
(pairs/s with T threads / T, against one thread's). Targets (issue 23): F with 2 threads <= 0.55 x one thread's
time; W's rate per thread within 10 % of one thread's.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))

import scenes  # noqa: E402

ROWS = (("F", "mixed", True, 100), ("W", "mixed", False, 100), ("P", "mixed", True, 1000))


def run(bench: Path, scene: Path, reps: int, criterion: str, prune: bool, threads: int) -> dict:
    cmd = [str(bench), str(scene), str(reps), criterion, "1" if prune else "0", "0", str(threads)]
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--bench", type=Path, default=ROOT / "build" / "cpp" / "cobotsafe_bench")
    ap.add_argument("--baseline", type=Path, help="another cobotsafe_bench, timed with one thread in every round")
    ap.add_argument("--scenes", type=Path, default=ROOT / "build" / "bench-scenes")
    ap.add_argument("--json", type=Path, default=HERE / "results" / "threads.json")
    args = ap.parse_args(argv)
    if args.threads < 2:
        ap.error(f"--threads = {args.threads}: expected at least 2 (compared with one thread)")
    paths, _ = scenes.build(args.scenes)
    runs = {"1": args.bench, str(args.threads): args.bench}
    if args.baseline:
        runs["baseline 1"] = args.baseline
    record = {"date": time.strftime("%Y-%m-%d %H:%M"), "cpus": os.cpu_count(), "threads": args.threads,
              "load_before": os.getloadavg(), "rows": {}}
    results = {row: {name: [] for name in runs} for row in ROWS}
    for _ in range(args.rounds):
        for row in ROWS:
            scene, criterion, prune, reps = row
            for name, bench in runs.items():
                threads = int(name.split()[-1])
                results[row][name].append(run(bench, paths[scene], reps, criterion, prune, threads))
    record["load_after"] = os.getloadavg()
    first = results[ROWS[0]]["1"][0]
    print(f"machine: {first['cpu']}, {os.cpu_count()} CPUs, load average {record['load_before'][0]:.2f} before, "
          f"{record['load_after'][0]:.2f} after; compiler {first['compiler']}, flags{first['flags']}")
    print(f"{args.rounds} interleaved rounds; p50 = median of the rounds' p50, p99 and worst = the largest of the rounds'\n")
    print(f"| row | run | p50 [us] | p99 [us] | worst [us] | {args.threads} threads / 1 (p50, per round) |")
    print("|---|---|---|---|---|---|")
    for row, by_run in results.items():
        scene, criterion, prune, _ = row
        label = f"{scene} {criterion}" + ("" if prune else ", no pruning")
        deltas = {r["delta"] for rs in by_run.values() for r in rs}
        solved = {r["pairs_solved"] for rs in by_run.values() for r in rs}
        if len(deltas) != 1 or len(solved) != 1:
            raise SystemExit(f"{label}: delta or pairs solved differ between the runs: {deltas}, {solved}")
        ratios = [m["p50_us"] / o["p50_us"] for m, o in zip(by_run[str(args.threads)], by_run["1"])]
        entry = {"ratio_median": statistics.median(ratios), "ratio_min": min(ratios), "ratio_max": max(ratios),
                 "ratios": ratios, "delta": deltas.pop(), "pairs_solved": solved.pop(), "runs": {}}
        for name, rs in by_run.items():
            p50 = statistics.median(r["p50_us"] for r in rs)
            p99 = max(r["p99_us"] for r in rs)
            worst = max(r["worst_us"] for r in rs)
            entry["runs"][name] = {"p50_us": p50, "p99_us": p99, "worst_us": worst,
                                   "pairs_per_s_p50": statistics.median(r["pairs_per_s_p50"] for r in rs),
                                   "p50_per_round": [r["p50_us"] for r in rs]}
            ratio = (f"{entry['ratio_median']:.2f} ({entry['ratio_min']:.2f}-{entry['ratio_max']:.2f})"
                     if name == str(args.threads) else "")
            print(f"| {label} | {name} thread{'s' if name != '1' else ''} | {p50:.1f} | {p99:.1f} | {worst:.1f} | "
                  f"{ratio} |")
        if not prune:
            one = entry["runs"]["1"]["pairs_per_s_p50"]
            per_thread = entry["runs"][str(args.threads)]["pairs_per_s_p50"] / args.threads
            entry["rate_per_thread_vs_one"] = per_thread / one
            print(f"|  | rate per thread | {per_thread:.3g} pairs/s | | | {per_thread / one:.2f} x one thread's "
                  f"{one:.3g} |")
        record["rows"][label] = entry
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(record, indent=2))
    print(f"\nwrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
