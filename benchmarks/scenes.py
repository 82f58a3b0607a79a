"""Benchmark scenes for the kernel (issue 2's workloads), written as binary files for bench_kernel.

- P: the paper's cycle. Baxter (two 7-DOF arms, 14 segments; the offline analog of the paper's YuMi)
  moving at its nominal velocity, and 5,000 labelled points of a person standing in front of it,
  one hand reaching into the shared workspace, as the simulated depth camera sees them
  (cobotsafe.human.default_scene, the robot occluding).
- F: a full 512 x 424 depth frame (217,088 points: the person, a table, the floor and the wall
  behind), every pixel passed to the kernel as a human point (the worst case of an unsegmented frame).
- W: every pair close: points hugging both arms at 6-20 cm from the capsule surfaces, so that the
  bounds rarely prune.

F's person comes from cobotsafe.samples (body-part capsules labelled with ISO/TS 15066 regions, the
camera-facing half, one point per pixel in pixel order) over analytic wall, floor and table planes.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import cobotsafe as cs
from cobotsafe.samples import full_frame, robot_state, visible_person

def one_segment_per_link(robot) -> np.ndarray:
    """Indices of the longest profile segment on each moving body: 14 for Baxter's two 7-link arms."""
    a, b = robot.positions(np.clip(np.zeros(robot.nq), robot.lower, robot.upper))
    length = np.linalg.norm(b - a, axis=1)
    chosen = {}
    for index, joint in enumerate(robot.segment_joints):
        if joint not in chosen or length[index] > length[chosen[joint]]:
            chosen[joint] = index
    return np.array(sorted(chosen.values()))


def subset(seg: cs.Segments, rows) -> cs.Segments:
    return cs.Segments(a=seg.a[rows], b=seg.b[rows], va=seg.va[rows], vb=seg.vb[rows], maa=seg.maa[rows],
                       mab=seg.mab[rows], mbb=seg.mbb[rows], radius=seg.radius[rows],
                       kinetic_energy=seg.kinetic_energy)  # the whole robot's: the energy model's input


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


def surface_distance(seg: cs.Segments, points):
    """(N,) distance from each point to the nearest capsule surface [m]."""
    rba = seg.b - seg.a
    r = points[:, None, :] - seg.a[None]
    t = np.clip((r * rba[None]).sum(-1) / np.maximum((rba * rba).sum(-1), 1e-300)[None], 0.0, 1.0)
    d = np.linalg.norm(r - t[..., None] * rba[None], axis=-1) - seg.radius[None]
    return d.min(axis=1)


def hugging_cloud(seg: cs.Segments, n, rng, min_distance=0.05):
    """n points 6-20 cm from the capsule surfaces of every segment, all beyond d_min of every capsule
    (so the mixed solver, not the pure-PFL rule, decides), in a spatially coherent order."""
    pts, keys = [], []
    while sum(len(p) for p in pts) < n:
        k = rng.integers(0, len(seg), size=n)
        s = rng.random(n)
        direction = rng.normal(size=(n, 3))
        direction /= np.linalg.norm(direction, axis=1, keepdims=True)
        dist = seg.radius[k] + rng.uniform(0.06, 0.20, size=n)
        p = seg.a[k] + s[:, None] * (seg.b[k] - seg.a[k]) + dist[:, None] * direction
        ok = surface_distance(seg, p) > min_distance + 0.005
        pts.append(p[ok])
        keys.append(k[ok] + s[ok])
    pts, keys = np.concatenate(pts)[:n], np.concatenate(keys)[:n]
    return pts[np.argsort(keys)], np.full(n, cs.body_regions()["upper_arm"].c())


def near_frame():
    """N: the online monitor's near frame (benchmarks/zenoh_loopback.py): the simulated person at Baxter, grown
    to a depth frame's 217,088 points in random order (copies with 2 mm jitter), against the 22 capsules of
    the bundled cell inflated by its certified latency allowance (cloud 20 ms, joints 5 ms old). The order is
    incoherent; the kernel re-orders it first, as it does every pruned cloud."""
    import zenoh_loopback
    from cobotsafe.monitor.monitor import Monitor

    robot, q, dq, points, labels = zenoh_loopback.near_cloud(217_088)
    cfg = zenoh_loopback._cell("tcp/127.0.0.1:7447")
    mon = Monitor(robot, cfg)
    mon.joint_state(999.995, q, dq)
    mon.cloud(999.98, points, labels)
    mon.step(1000.0)  # computes the allowance (kept in mon._extra) before its kernel call
    seg = robot.segments(q, dq)
    seg.radius = np.asarray(robot.radius) + mon._extra
    return seg, mon._points[: mon._n].copy(), mon._c[: mon._n].copy()


def build(out_dir: Path, seed: int = 2020):
    """Write the scenes to out_dir; returns their paths and inputs {name: (segments, points, c)}.

    P, F, W use the 14 arm-link segments of Baxter (the paper's two 7-link arms); P22 is P with the full
    22-segment Baxter profile (links covered by several capsules); N the monitor's near frame (near_frame).
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    # P: the project's human model (posed human_description meshes) seen by the simulated depth camera,
    # the robot's capsules occluding it; 5,000 of the visible points, kept in pixel order.
    scene = cs.human.default_scene("baxter", seed=seed)
    robot, q, dq = scene.robot, scene.q, scene.dq
    full = robot.segments(q, dq)
    seg14 = subset(full, one_segment_per_link(robot))
    cloud = scene.capture().cloud
    keep = np.sort(rng.choice(len(cloud), size=min(5000, len(cloud)), replace=False))
    person = cloud.points[keep]
    person_c = cloud.coefficients()[0][keep]
    frame, frame_c = full_frame(rng)
    close, close_c = hugging_cloud(seg14, 5000, rng)
    near_seg, near_pts, near_c = near_frame()
    scenes = {"P": (seg14, person, person_c), "P22": (full, person, person_c), "F": (seg14, frame, frame_c),
              "W": (seg14, close, close_c), "N": (near_seg, near_pts, near_c)}
    paths = {}
    for name, (seg, pts, c) in scenes.items():
        paths[name] = out_dir / f"scene_{name}.bin"
        write_scene(paths[name], seg, pts, c)
    return paths, scenes


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", type=Path, default=Path("build/bench-scenes"))
    ap.add_argument("--seed", type=int, default=2020)
    args = ap.parse_args()
    paths, scenes = build(args.out, args.seed)
    for name, p in paths.items():
        print(name, p, len(scenes[name][0]), "segments", len(scenes[name][1]), "points")


if __name__ == "__main__":
    main()
