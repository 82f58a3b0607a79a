"""Monitor.step on a [skeleton] cell when cycles outnumber frames (100 Hz cycles, 30 Hz frames): the cycle right after
a frame and the two that reuse it, 1 and 3 people (coco17, the Baxter cell).

    .venv/bin/python benchmarks/skeleton_cycles.py
"""
import math, sys, time, tomllib
import numpy as np
from pathlib import Path
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "python"))
import cobotsafe
import skeleton_reference as R
from cobotsafe.human.keypoints import keypoint_set
from cobotsafe.human.skeleton import keypoints_of
from cobotsafe.monitor import Monitor, load_config
from cobotsafe.monitor.config import cell_path
kset = keypoint_set("coco17")
raw = tomllib.loads(cell_path("baxter").read_text())
raw["outputs"], raw["skeleton"] = [], {"keypoint_set": "coco17"}
b = R.body(); rng = np.random.default_rng(3)
for people in (1, 3):
    mon = Monitor(R.robot(), load_config(raw), timer=lambda: 0.0)
    q, dq, _ = R.scene(rng)
    base = [keypoints_of(kset, b.pose(np.zeros(b.nq), b.standing(0.8, y, math.pi, floor=-0.95))) for y in (0.0, 0.6, -0.6)[:people]]
    first, again = [], []
    for k in range(90):
        t = 1.0 + k / 30
        mon.joint_state(t, q, dq)
        mon.skeleton(t, np.stack([x + [0.3 * (t - 1.0), 0.0, 0.0] for x in base]))
        for c in range(3):     # 100 Hz cycles on a 30 Hz frame
            t0 = time.perf_counter(); out = mon.step(t + 0.001 + c * 0.01); dt = time.perf_counter() - t0
            (first if c == 0 else again).append(dt * 1e3)
    print(f"people {people} points {out.points}: step after a frame p50 {np.median(first):.3f} ms, "
          f"later cycles p50 {np.median(again):.3f} p99 {np.percentile(again, 99):.3f} ms")
