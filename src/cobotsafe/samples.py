"""A sample scene for demos and benchmarks: a person in front of the robot, as a depth camera sees it.

The person is a set of body-part capsules, each labelled with its ISO/TS 15066 body region; a camera
facing the person sees the half of each capsule that faces it, one point per pixel (z-buffered), in
pixel order as a depth image delivers them. `full_frame` adds a wall, a floor and a table behind and
below. This is a sample input only: the project's human model (posed body meshes, raycast depth
camera, motions) is a separate module.
"""

from __future__ import annotations

import numpy as np

from .regions import body_regions

CAMERA = dict(width=512, height=424, fx=365.0, fy=365.0)  # Kinect-v2-like intrinsics [px]


def person_capsules(x0: float = 1.0, reach: float = 0.5):
    """Body parts of a person facing the robot (-x), standing at x0 [m], right hand reaching to x0 - reach.

    Returns a list of (p0, p1, radius, region) in the robot base frame (z up, arms at z ~ 0.3 m).
    """
    floor = -0.95
    hip = floor + 0.95
    sh = hip + 0.55
    parts = [
        ((x0, 0.0, sh + 0.22), (x0, 0.0, sh + 0.30), 0.10, "skull_forehead"),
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
    regions = body_regions()
    pts, nrm, cvals, labels = [], [], [], []
    for p0, p1, r, region in person_capsules():
        p, nr = sample_capsule_surface(p0, p1, r, 40000, rng)
        pts.append(p)
        nrm.append(nr)
        cvals.append(np.full(len(p), regions[region].c()))
        labels.append(np.full(len(p), region))
    pts, nrm = np.concatenate(pts), np.concatenate(nrm)
    cvals, labels = np.concatenate(cvals), np.concatenate(labels)
    facing = np.einsum("ij,ij->i", nrm, pos - pts) > 0
    pts, cvals, labels = pts[facing], cvals[facing], labels[facing]
    u, v, depth = project(pts, rot, pos)
    inside = (u >= 0) & (u < CAMERA["width"]) & (v >= 0) & (v < CAMERA["height"]) & (depth > 0)
    pts, cvals, labels, u, v, depth = pts[inside], cvals[inside], labels[inside], u[inside], v[inside], depth[inside]
    pix = np.floor(v).astype(int) * CAMERA["width"] + np.floor(u).astype(int)
    order = np.lexsort((depth, pix))  # nearest surface per pixel first
    pix, pts, cvals, labels = pix[order], pts[order], cvals[order], labels[order]
    first = np.r_[True, pix[1:] != pix[:-1]]
    pts, cvals, labels, pix = pts[first], cvals[first], labels[first], pix[first]
    keep = np.sort(rng.choice(len(pts), size=min(n_target, len(pts)), replace=False))
    return pts[keep], cvals[keep], labels[keep], pix[keep]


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
    c = np.full(len(points), min(r.c() for r in body_regions().values()))
    person, person_c, _, pix = visible_person(rng, 10**9, tuple(camera_position))
    cam_depth = (person - pos) @ rot.T
    closer = cam_depth[:, 2] < (points[pix] - pos) @ rot.T[:, 2]
    points[pix[closer]] = person[closer]
    c[pix[closer]] = person_c[closer]
    return points, c


# Joint values of a "both arms forward over the table" pose for the dual-arm sample [rad].
_BAXTER_ARM_FORWARD = {"s0": -0.6, "s1": -0.4, "e0": 0.0, "e1": 1.0, "w0": 0.0, "w1": 0.6, "w2": 0.0}


def robot_state(robot, rng):
    """A configuration in the shared workspace and a nominal joint velocity (60 % of the limits, seeded).

    Baxter gets both arms forward toward the person (mirrored for the right arm); other robots a seeded
    random configuration inside their limits.
    """
    if robot.name == "baxter":
        q = np.zeros(robot.nq)
        for j, name in enumerate(robot.joint_names):
            side, _, joint = name.partition("_")
            value = _BAXTER_ARM_FORWARD.get(joint, 0.0)
            mirrored = side == "right" and joint in ("s0", "e0", "w0", "w2")
            q[j] = -value if mirrored else value
    else:
        q = robot.random_configuration(rng)
    dq = rng.uniform(-1.0, 1.0, size=robot.nq) * 0.6 * np.asarray(robot.velocity_limit)
    return q, dq
