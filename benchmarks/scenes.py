"""Benchmark scenes for the kernel (issue 2's workloads), written as binary files for bench_kernel.

- P: the paper's cycle. Baxter (two 7-DOF arms, 14 segments; the offline analog of the paper's YuMi)
  moving at its nominal velocity, and 5,000 labelled points of a person standing in front of it,
  one hand reaching into the shared workspace, as a depth camera facing the person sees them.
- F: a full 512 x 424 depth frame (217,088 points: the person, a table, the floor and the wall
  behind), every pixel passed to the kernel as a human point (the worst case of an unsegmented frame).
- W: every pair close: points hugging both arms at 6-20 cm from the capsule surfaces, so that the
  bounds rarely prune.

The person is a set of body-part capsules with the ISO/TS 15066 quasi-static c of their region; the
camera sees the half of each capsule facing it. Points are emitted in pixel order, as a depth
image would deliver them. This is benchmark input only; the human model of the project is issue 4's.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import cobotsafe as cs

# ISO/TS 15066 Annex A, quasi-static: F_max [N], k [N/m]; c = F/sqrt(k) [sqrt(N*m)].
REGION_LIMITS = {
    "skull": (130.0, 150e3),
    "face": (65.0, 75e3),
    "neck": (150.0, 50e3),
    "chest": (140.0, 25e3),
    "abdomen": (110.0, 10e3),
    "pelvis": (180.0, 25e3),
    "upper_arm": (150.0, 30e3),
    "lower_arm": (160.0, 40e3),
    "hand": (140.0, 75e3),
    "thigh": (220.0, 50e3),
    "lower_leg": (130.0, 60e3),
}

CAMERA = dict(width=512, height=424, fx=365.0, fy=365.0)  # Kinect-v2-like intrinsics [px]


def region_c(name: str) -> float:
    force, k = REGION_LIMITS[name]
    return force / np.sqrt(k)


def person_capsules(x0: float = 1.05, reach: float = 0.55):
    """Body parts of a person facing the robot (-x), standing at x0 [m], right hand reaching to x0 - reach.

    Returns a list of (p0, p1, radius, region) in the robot base frame (z up, arms at z ~ 0.3 m).
    """
    floor = -0.95
    hip = floor + 0.95
    sh = hip + 0.55
    parts = [
        ((x0, 0.0, sh + 0.22), (x0, 0.0, sh + 0.30), 0.10, "skull"),
        ((x0 - 0.03, 0.0, sh + 0.14), (x0 - 0.03, 0.0, sh + 0.18), 0.08, "face"),
        ((x0, 0.0, sh + 0.02), (x0, 0.0, sh + 0.10), 0.06, "neck"),
        ((x0, -0.10, sh - 0.12), (x0, 0.10, sh - 0.12), 0.13, "chest"),
        ((x0, -0.08, hip + 0.22), (x0, 0.08, hip + 0.22), 0.13, "abdomen"),
        ((x0, -0.10, hip), (x0, 0.10, hip), 0.13, "pelvis"),
        ((x0, 0.10, hip - 0.05), (x0, 0.10, hip - 0.45), 0.08, "thigh"),
        ((x0, -0.10, hip - 0.05), (x0, -0.10, hip - 0.45), 0.08, "thigh"),
        ((x0, 0.10, hip - 0.50), (x0, 0.10, floor + 0.08), 0.06, "lower_leg"),
        ((x0, -0.10, hip - 0.50), (x0, -0.10, floor + 0.08), 0.06, "lower_leg"),
        # left arm hanging
        ((x0, 0.22, sh - 0.02), (x0, 0.24, sh - 0.30), 0.05, "upper_arm"),
        ((x0, 0.24, sh - 0.32), (x0 - 0.05, 0.24, sh - 0.56), 0.04, "lower_arm"),
        ((x0 - 0.06, 0.24, sh - 0.60), (x0 - 0.07, 0.24, sh - 0.68), 0.04, "hand"),
        # right arm reaching toward the robot
        ((x0, -0.22, sh - 0.02), (x0 - 0.25, -0.25, sh - 0.15), 0.05, "upper_arm"),
        ((x0 - 0.27, -0.25, sh - 0.16), (x0 - reach + 0.08, -0.24, sh - 0.22), 0.04, "lower_arm"),
        ((x0 - reach + 0.06, -0.24, sh - 0.22), (x0 - reach, -0.23, sh - 0.23), 0.04, "hand"),
    ]
    return [(np.array(p0), np.array(p1), r, reg) for p0, p1, r, reg in parts]


def sample_capsule_surface(p0, p1, radius, n, rng):
    """n points uniformly on the cylinder part and caps of a capsule, with outward normals."""
    axis = p1 - p0
    length = np.linalg.norm(axis)
    u = axis / length if length > 0 else np.array([0.0, 0.0, 1.0])
    helper = np.array([1.0, 0.0, 0.0]) if abs(u[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(u, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(u, e1)
    side_area = 2 * np.pi * radius * length
    cap_area = 4 * np.pi * radius**2
    on_side = rng.random(n) < side_area / (side_area + cap_area)
    t = rng.random(n)
    phi = rng.random(n) * 2 * np.pi
    normal = np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2
    sphere = rng.normal(size=(n, 3))
    sphere /= np.linalg.norm(sphere, axis=1, keepdims=True)
    centre = np.where((sphere @ u > 0)[:, None], p1, p0)
    side_pts = p0 + t[:, None] * axis + radius * normal
    cap_pts = centre + radius * sphere
    pts = np.where(on_side[:, None], side_pts, cap_pts)
    nrm = np.where(on_side[:, None], normal, sphere)
    return pts, nrm


def camera_pose(position, target):
    """Rotation (rows: camera x right, y down, z forward) and position of a camera looking at target."""
    z = np.asarray(target, float) - position
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.stack([x, y, z]), np.asarray(position, float)


def project(points, rot, pos):
    cam = (points - pos) @ rot.T
    u = CAMERA["fx"] * cam[:, 0] / cam[:, 2] + CAMERA["width"] / 2
    v = CAMERA["fy"] * cam[:, 1] / cam[:, 2] + CAMERA["height"] / 2
    return u, v, cam[:, 2]


def visible_person(rng, n_target, camera_position=(2.6, -0.3, 0.9)):
    """Labelled person points a depth camera at camera_position sees, in pixel order (z-buffered)."""
    rot, pos = camera_pose(np.array(camera_position), (1.0, 0.0, 0.1))
    pts, nrm, cvals = [], [], []
    for p0, p1, r, region in person_capsules():
        p, nr = sample_capsule_surface(p0, p1, r, 40000, rng)
        pts.append(p)
        nrm.append(nr)
        cvals.append(np.full(len(p), region_c(region)))
    pts, nrm, cvals = np.concatenate(pts), np.concatenate(nrm), np.concatenate(cvals)
    facing = np.einsum("ij,ij->i", nrm, pos - pts) > 0
    pts, cvals = pts[facing], cvals[facing]
    u, v, depth = project(pts, rot, pos)
    pix = np.floor(v).astype(int) * CAMERA["width"] + np.floor(u).astype(int)
    order = np.lexsort((depth, pix))  # nearest surface per pixel first
    pix, pts, cvals = pix[order], pts[order], cvals[order]
    first = np.r_[True, pix[1:] != pix[:-1]]
    pts, cvals, pix = pts[first], cvals[first], pix[first]
    keep = np.sort(rng.choice(len(pts), size=min(n_target, len(pts)), replace=False))
    return pts[keep], cvals[keep], pix[keep]


def full_frame(rng):
    """A 512 x 424 frame: the person z-buffered over a wall, a floor and a table, back-projected."""
    W, H = CAMERA["width"], CAMERA["height"]
    camera_position = np.array([2.6, -0.3, 0.9])
    rot, pos = camera_pose(camera_position, (1.0, 0.0, 0.1))
    uu, vv = np.meshgrid(np.arange(W) + 0.5, np.arange(H) + 0.5)
    rays_cam = np.stack([(uu - W / 2) / CAMERA["fx"], (vv - H / 2) / CAMERA["fy"], np.ones_like(uu)], -1).reshape(-1, 3)
    rays = rays_cam @ rot  # world directions
    depth = np.full(len(rays), np.inf)
    # Planes: wall x = -1.2, floor z = -0.95, and a table top z = -0.05 for x in [0.3, 0.9], |y| < 0.8.
    for normal_axis, offset, bounds in ((0, -1.2, None), (2, -0.95, None), (2, -0.05, ((0.3, 0.9), (-0.8, 0.8)))):
        t = (offset - pos[normal_axis]) / rays[:, normal_axis]
        hit = pos + t[:, None] * rays
        ok = t > 0
        if bounds is not None:
            ok &= (hit[:, 0] > bounds[0][0]) & (hit[:, 0] < bounds[0][1]) & (np.abs(hit[:, 1]) < bounds[1][1])
        depth = np.where(ok & (t < depth), t, depth)
    depth = np.where(np.isfinite(depth), depth, 8.0)
    points = pos + depth[:, None] * rays
    c = np.full(len(points), min(region_c(r) for r in REGION_LIMITS))
    person, person_c, pix = visible_person(rng, 10**9, tuple(camera_position))
    cam_depth = (person - pos) @ rot.T
    closer = cam_depth[:, 2] < (points[pix] - pos) @ rot.T[:, 2]
    points[pix[closer]] = person[closer]
    c[pix[closer]] = person_c[closer]
    return points, c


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
    return pts[order], np.full(n, region_c("upper_arm"))


def build(out_dir: Path, seed: int = 2020):
    """Write P, F and W scenes to out_dir; returns their paths and the Python-side inputs."""
    out_dir.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    robot, q, dq = baxter_state(rng)
    seg = robot.segments(q, dq)
    person, person_c, _ = visible_person(rng, 5000)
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
