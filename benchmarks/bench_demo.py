"""Wall time of `cobotsafe reproduce --quick` (what `make demo` runs) from a warm venv: each repeat a fresh process,
as a user starts it; the target of issue 21 is <= 30 s on 2 cores.

    .venv/bin/python benchmarks/bench_demo.py [--repeats 3] [--out benchmarks/results/demo_wall.json]

Records every repeat's wall time and CPU time (user + system of the process and its workers), p50 and worst, the
machine (CPU model, cores, load average before and after) and the quick run's composition (setups x criteria x
simulated seconds).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_robot import machine  # noqa: E402


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", default=str(Path(__file__).parent / "results" / "demo_wall.json"))
    args = parser.parse_args(argv)
    from cobotsafe.sim.params import CRITERIA
    from cobotsafe.sim.reproduce import QUICK_DURATION, SETUP_ORDER

    exe = Path(sys.executable).with_name("cobotsafe")
    load_before = os.getloadavg()
    walls, cpus = [], []
    for _ in range(args.repeats):
        out = Path(tempfile.mkdtemp(prefix="bench-demo-"))
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        subprocess.run([str(exe), "reproduce", "--quick", "--out", str(out), "--no-progress"], check=True,
                       stdout=subprocess.DEVNULL)
        walls.append(time.perf_counter() - t0)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpus.append((after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime))
        shutil.rmtree(out, ignore_errors=True)
    ordered = sorted(walls)
    result = dict(
        date=time.strftime("%Y-%m-%d %H:%M"), machine=machine(), cores=os.cpu_count(),
        load_average_before=load_before[0], load_average_after=os.getloadavg()[0], python=platform.python_version(),
        composition=dict(setups=list(SETUP_ORDER), criteria=list(CRITERIA), simulated_s_per_run=QUICK_DURATION),
        wall_s=walls, cpu_s=cpus, wall_p50_s=ordered[len(ordered) // 2], wall_worst_s=ordered[-1],
        target_s=30.0)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
