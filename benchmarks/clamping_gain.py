"""How much faster may the robot go when the cell's geometry decides clamped or free (docs/design.md §16)?

    .venv/bin/python benchmarks/clamping_gain.py [--robots baxter panda] [--seeds 1 2 3] [--duration 20]
                                                 [--cloud-rate 3] [--json PATH]

The reproduction's scenes (`cobotsafe simbag`: the robot's nominal pick-and-place task at full speed, the
simulator's person seen by its depth camera, the labelled cloud), each through the bundled cell's Monitor three
times on the same inputs: every point clamped (the bundled cells, contact.model = "quasi-static"), the geometry's
decision ([geometry] below), every point transient (contact.model = "transient", an upper reference that is not
safe where a part can be pinned). The kernel's δ of the cycle right after each cloud is compared (open loop: the
recording's robot does not slow down, so the three runs see the same scenes).

The cells' geometry (robot base frame): the floor the person stands on (cobotsafe.sim.human.STATIONS) and the
robot's own stand as a box: Baxter's pedestal and torso (0.5 x 0.6 m, from the floor to 0.45 m above the base
frame), the Panda's 0.8 m bench (0.6 x 0.6 m under its base). The simulator's scene has nothing else rigid.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import pickle
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from monitor_latency import machine  # noqa: E402

import cobotsafe as cs  # noqa: E402
from cobotsafe.monitor import Monitor, load_cell, parse_config  # noqa: E402
from cobotsafe.monitor.simbag import record_scene  # noqa: E402
from cobotsafe.sim.human import STATIONS  # noqa: E402

STANDS = {  # [m] the robot's stand: (center, size) in its base frame
    "baxter": ([-0.05, 0.0, -0.25], [0.5, 0.6, 1.4]),
    "panda": ([0.0, 0.0, -0.4], [0.6, 0.6, 0.8]),
}


def geometry(robot: str) -> dict:
    center, size = STANDS[robot]
    return {"plane": [{"name": "floor", "point": [0.0, 0.0, STATIONS[robot]["floor"]], "normal": [0.0, 0.0, 1.0]}],
            "box": [{"name": "stand", "center": center, "size": size}]}


def configs(robot: str):
    base = load_cell(robot)
    geo = dataclasses.replace(base, geometry=parse_config({"geometry": geometry(robot)}).geometry)
    transient = dataclasses.replace(base, contact=dataclasses.replace(base.contact, model="transient"))
    return {"clamped": base, "geometry": geo, "transient": transient}


def run(rec, robot, cfg):
    """Kernel δ and the share of clamped points at each cloud's cycle (every cycle must be ok)."""
    mon = Monitor(robot, cfg, timer=lambda: 0.0)     # compute time 0: the same δ however loaded the machine
    ji, delta, clamped = 0, [], []
    for f in rec.frames:
        while ji < len(rec.joints) and rec.joints[ji].log_ns <= f.log_ns:     # what has arrived by then
            j = rec.joints[ji]
            mon.joint_state(j.stamp_ns * 1e-9, j.q, j.dq, received=j.log_ns * 1e-9)
            ji += 1
        mon.cloud(f.stamp_ns * 1e-9, f.points, f.labels, received=f.log_ns * 1e-9)
        out = mon.step(f.log_ns * 1e-9)
        assert out.ok, out.detail
        delta.append(out.kernel_delta)
        clamped.append(np.nan if out.clamped is None else float(out.clamped.mean()))
    return np.array(delta), np.array(clamped)


def recording(name: str, seed: int, args, robot):
    """The scene, recorded once into --cache (a pickle per robot, seed, duration and rate) when given."""
    path = None if args.cache is None else args.cache / f"{name}-{seed}-{args.duration:g}-{args.cloud_rate:g}.pkl"
    if path is not None and path.is_file():
        return pickle.loads(path.read_bytes())
    rec = record_scene(name, seed=seed, duration=args.duration, cloud_rate=args.cloud_rate, robot=robot)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(pickle.dumps(rec))
    return rec


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--robots", nargs="+", default=["baxter", "panda"], choices=sorted(STANDS))
    parser.add_argument("--seeds", nargs="+", type=int, default=[1, 2, 3])
    parser.add_argument("--duration", type=float, default=20.0, help="recorded time per scene [s]")
    parser.add_argument("--cloud-rate", type=float, default=3.0, help="clouds per second [Hz]")
    parser.add_argument("--json", type=Path, default=HERE / "results" / "clamping_gain.json")
    parser.add_argument("--cache", type=Path, default=None, help="folder for the recorded scenes (reruns skip them)")
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    print(f"machine: {machine()}")
    result = {"machine": machine(), "scenes": {}, "robots": {}}
    for name in args.robots:
        robot = cs.robots.load(name)
        cfgs = configs(name)
        per = {k: [] for k in cfgs}
        shares = []
        for seed in args.seeds:
            rec = recording(name, seed, args, robot)
            deltas = {}
            for key, cfg in cfgs.items():
                deltas[key], share = run(rec, robot, cfg)
                per[key].append(deltas[key])
                if key == "geometry":
                    shares.append(share)
            result["scenes"][f"{name} seed {seed}"] = {k: v.tolist() for k, v in deltas.items()}
        d = {k: np.concatenate(v) for k, v in per.items()}
        limited = d["clamped"] < 1.0
        row = {
            "cycles": int(len(d["clamped"])),
            "limited_cycles": int(limited.sum()),
            "mean_delta": {k: float(v.mean()) for k, v in d.items()},
            "mean_delta_limited": {k: float(v[limited].mean()) for k, v in d.items()},
            "median_ratio_limited": float(np.median(d["geometry"][limited] / d["clamped"][limited])),
            "share_faster": float(np.mean(d["geometry"][limited] > d["clamped"][limited])),
            "share_slower": float(np.mean(d["geometry"] < d["clamped"])),
            "clamped_points": float(np.nanmean(np.concatenate(shares))),
        }
        result["robots"][name] = row
        m, ml = row["mean_delta"], row["mean_delta_limited"]
        print(f"{name}: {row['cycles']} cloud cycles, {row['limited_cycles']} limited (δ < 1 all clamped)")
        print(f"  mean δ: all clamped {m['clamped']:.4f}, geometry {m['geometry']:.4f} "
              f"(x {m['geometry'] / m['clamped']:.3f}), all transient {m['transient']:.4f}")
        print(f"  on the limited cycles: all clamped {ml['clamped']:.4f}, geometry {ml['geometry']:.4f} "
              f"(x {ml['geometry'] / ml['clamped']:.3f}), all transient {ml['transient']:.4f}; median ratio "
              f"{row['median_ratio_limited']:.3f}, faster on {100 * row['share_faster']:.0f} %")
        print(f"  points clamped by the geometry: {100 * row['clamped_points']:.1f} % (mean over cycles)")
    print(f"{time.perf_counter() - t0:.0f} s; load average {os.getloadavg()[0]:.2f}")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(result, indent=1))
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
