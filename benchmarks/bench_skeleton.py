"""Skeleton -> kernel input: delta and cost of the surface and axis samplings against the dense references
(docs/human.md §11, docs/design.md §17).

    python benchmarks/bench_skeleton.py [--scenes 60] [--seed 1]

Per option, over seeded scenes (tests/python/skeleton_reference.scene: Baxter at random configurations and
nominal velocities, the body model in held-out poses of the motion library 0.45-1.1 m ahead): the points the
kernel gets, the time to build and sample the capsules of one person and the kernel's time on them (p50 / worst
[ms]), and delta against the dense labelled cloud of the body model itself (40,000 points/m^2, the cloud path's
best case): the largest excess delta_option - delta_cloud (the discretisation bound: <= 0 means never higher),
and the mean ratio delta_option / delta_cloud over the scenes where the cloud's delta is < 1.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "python"))

import skeleton_reference as R  # noqa: E402
from cobotsafe.contact import ContactModel  # noqa: E402
from cobotsafe.human.keypoints import keypoint_set  # noqa: E402
from cobotsafe.human.skeleton import (capsule_body, keypoints_of, part_coefficients, sample_axis,  # noqa: E402
                                      sample_surface)
from cobotsafe.regions import region_names  # noqa: E402

OPTIONS = [("capsules", 0.0), ("surface", 0.005), ("surface", 0.01), ("surface", 0.02), ("surface", 0.03), ("axis", 0.02)]


def timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, (time.perf_counter() - t0) * 1e3


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=60)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--set", default="coco17", choices=("coco17", "body25", "mocap23"))
    args = parser.parse_args(argv)
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}, load average at start {os.getloadavg()[0]:.2f}")
    rng = np.random.default_rng(args.seed)
    model = ContactModel()
    kset = keypoint_set(args.set)
    cp, hp, _ = part_coefficients(kset, model, region_names())
    rows = {opt: [] for opt in OPTIONS}
    cloud_deltas, cloud_points, cloud_ms = [], [], []
    for i in range(args.scenes):
        q, dq, posed = R.scene(rng)
        kp = keypoints_of(kset, posed)
        (mp, mc, mh), _ = timed(lambda: R.mesh_cloud(posed, model, seed=i))
        d_cloud, ms = timed(lambda: R.kernel_delta(q, dq, mp, mc, mh, 0.0))
        cloud_deltas.append(d_cloud)
        cloud_points.append(len(mp))
        cloud_ms.append(ms)
        for kind, eps in OPTIONS:
            if kind == "capsules":    # the capsule body itself: dense uniform points, no allowance (the reference)
                body = capsule_body(kset, kp)
                dense_rng = np.random.default_rng(args.seed + 1000 + i)     # the scenes stay those of the other rows
                (pts, part), t_sample = timed(lambda: R.capsule_surface_dense(body.a, body.b, body.radius, 40000,
                                                                              dense_rng))
                cover = 0.0
            else:
                sampler = sample_surface if kind == "surface" else sample_axis
                (pts, part, cover), t_sample = timed(lambda: sampler(capsule_body(kset, kp), eps))
            d, t_kernel = timed(lambda: R.kernel_delta(q, dq, pts, cp[part], hp[part], cover))
            rows[(kind, eps)].append((d, len(pts), t_sample, t_kernel))
    cloud = np.array(cloud_deltas)
    limited = cloud < 1.0
    print(f"{args.scenes} scenes ({args.set}), {limited.sum()} with the cloud's delta < 1; dense body-model cloud: "
          f"{np.mean(cloud_points):.0f} points, kernel p50 {np.median(cloud_ms):.2f} ms, mean delta {cloud.mean():.3f}")
    print("| option | points | sample p50 / worst [ms] | kernel p50 / worst [ms] | mean delta | max excess over "
          "the cloud | mean delta / cloud's (cloud < 1) |")
    print("|---|---|---|---|---|---|---|")
    for (kind, eps), r in rows.items():
        a = np.array(r)
        d = a[:, 0]
        ratio = (d[limited] / cloud[limited]).mean() if limited.any() else float("nan")
        label = {"surface": f"surface, epsilon {eps * 1000:.0f} mm", "axis": f"axis, spacing {eps * 1000:.0f} mm",
                 "capsules": "capsule body, dense (40,000 /m^2), no allowance"}[kind]
        print(f"| {label} | {a[:, 1].mean():.0f} | {np.median(a[:, 2]):.2f} / {a[:, 2].max():.2f} | "
              f"{np.median(a[:, 3]):.2f} / {a[:, 3].max():.2f} | {d.mean():.3f} | {np.max(d - cloud):+.4f} | "
              f"{ratio:.3f} |")
    monitor_costs(kset, rng)
    return 0


def monitor_costs(kset, rng, frames: int = 90) -> None:
    """Monitor.skeleton (check, track, sample) and Monitor.step on its points, 1 and 3 people, the defaults."""
    import math
    import tomllib

    from cobotsafe.monitor import Monitor, load_config
    from cobotsafe.monitor.config import cell_path

    raw = tomllib.loads(cell_path("baxter").read_text())
    raw["outputs"], raw["skeleton"] = [], {"keypoint_set": kset.name}
    b = R.body()
    print("| Monitor (baxter cell, [skeleton] defaults) | points | skeleton() p50 / worst [ms] | step() p50 / worst [ms] |")
    print("|---|---|---|---|")
    for people in (1, 3):
        mon = Monitor(R.robot(), load_config(raw))
        q, dq, _ = R.scene(rng)
        base = [keypoints_of(kset, b.pose(np.zeros(b.nq), b.standing(0.8, y, math.pi, floor=-0.95)))
                for y in (0.0, 0.6, -0.6)[:people]]
        t_in, t_step = [], []
        for k in range(frames):
            t = 1.0 + k / 30
            mon.joint_state(t, q, dq)
            kp = np.stack([x + [0.3 * (t - 1.0), 0.0, 0.0] for x in base])
            _, ms = timed(lambda: mon.skeleton(t, kp))
            t_in.append(ms)
            out, ms = timed(lambda: mon.step(t + 0.001))
            t_step.append(ms)
        print(f"| {people} {'person' if people == 1 else 'people'} | {out.points} | {np.median(t_in):.2f} / "
              f"{max(t_in):.2f} | {np.median(t_step):.2f} / {max(t_step):.2f} |")


if __name__ == "__main__":
    raise SystemExit(main())
