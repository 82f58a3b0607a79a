"""Benchmark scenes for the kernel (issue 2's workloads), written as binary files for bench_kernel.

- P: the paper's cycle. Baxter (two 7-DOF arms, 14 segments; the offline analog of the paper's YuMi)
  moving at its nominal velocity, and 5,000 labelled points of a person standing in front of it,
  one hand reaching into the shared workspace, as a depth camera facing the person sees them.
- F: a full 512 x 424 depth frame (217,088 points: the person, a table, the floor and the wall
  behind), every pixel passed to the kernel as a human point (the worst case of an unsegmented frame).
- W: every pair close: points hugging both arms at 6-20 cm from the capsule surfaces, so that the
  bounds rarely prune.

The person comes from cobotsafe.samples (body-part capsules labelled with ISO/TS 15066 regions, the
camera-facing half, one point per pixel in pixel order).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import cobotsafe as cs
from cobotsafe.samples import full_frame, visible_person

def baxter_state(rng):
    """A Baxter configuration with both arms forward in the shared workspace, and a nominal velocity."""
    robot = cs.robots.load("baxter")
    q = np.array(robot.random_configuration(rng))
    # Both arms reaching forward and down over the table, elbows bent (left, then right arm).
    arm = np.array([0.0, -0.55, 0.0, 1.2, 0.0, 0.9, 0.0])
    q[:7] = arm * np.array([1, 1, 1, 1, 1, 1, 1]) + [0.35, 0, 0, 0, 0, 0, 0]
    q[7:14] = arm + [-0.35, 0, 0, 0, 0, 0, 0]
    dq = rng.uniform(-1.0, 1.0, size=robot.nq) * 0.6 * np.asarray(robot.velocity_limit)
    return robot, q, dq


def write_scene(path: Path, seg: cs.Segments, points, c, inv_human_mass=None, stop_time=0.5, min_distance=0.05):
    points = np.ascontiguousarray(points, dtype=np.float64)
    n = len(points)
    h = np.zeros(n) if inv_human_mass is None else np.asarray(inv_human_mass, dtype=np.float64)
    with open(path, "wb") as f:
        f.write(b"CSSCENE1")
        np.array([len(seg), n], dtype="<u8").tofile(f)
        np.array([stop_time, min_distance], dtype="<f8").tofile(f)
        for arr in (seg.a, seg.b, seg.va, seg.vb, seg.maa, seg.mab, seg.mbb, seg.radius, points, c, h):
            np.ascontiguousarray(arr, dtype="<f8").tofile(f)


def hugging_cloud(seg: cs.Segments, n, rng):
    """n points at 6-20 cm from the capsule surfaces (beyond d_min), spread over every segment."""
    k = rng.integers(0, len(seg), size=n)
    s = rng.random(n)
    axis_pt = seg.a[k] + s[:, None] * (seg.b[k] - seg.a[k])
    direction = rng.normal(size=(n, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    dist = seg.radius[k] + rng.uniform(0.06, 0.20, size=n)
    pts = axis_pt + dist[:, None] * direction
    order = np.lexsort((s, k))  # spatially coherent order, as a sensor would deliver
    return pts[order], np.full(n, cs.body_regions()["upper_arm"].c())


def build(out_dir: Path, seed: int = 2020):
    """Write P, F and W scenes to out_dir; returns their paths and the Python-side inputs."""
    out_dir.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    robot, q, dq = baxter_state(rng)
    seg = robot.segments(q, dq)
    person, person_c, _, _ = visible_person(rng, 5000)
    frame, frame_c = full_frame(rng)
    close, close_c = hugging_cloud(seg, 5000, rng)
    scenes = {"P": (person, person_c), "F": (frame, frame_c), "W": (close, close_c)}
    paths = {}
    for name, (pts, c) in scenes.items():
        paths[name] = out_dir / f"scene_{name}.bin"
        write_scene(paths[name], seg, pts, c)
    return paths, seg, scenes


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", type=Path, default=Path("build/bench-scenes"))
    ap.add_argument("--seed", type=int, default=2020)
    args = ap.parse_args()
    paths, seg, scenes = build(args.out, args.seed)
    for name, p in paths.items():
        print(name, p, len(scenes[name][0]), "points")


if __name__ == "__main__":
    main()
