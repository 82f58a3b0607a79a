"""Scenes and references for the skeleton tests and benchmark (docs/human.md §11, docs/design.md §17).

- `scene(rng)`: Baxter at a random configuration and nominal velocity, the body model in a pose of the motion
  library (seeds other than the fit's) placed 0.45-1.1 m ahead of the robot, facing it.
- `kernel_delta`: the kernel's delta for points with the certified allowance of a human displacement e [m]
  (docs/monitor.md §4), nothing else inflated: the skeleton's samples take e = their covering radius, the
  references e = 0.
- `capsule_surface_dense`: the capsules' surfaces sampled independently of cobotsafe.human.skeleton (uniform
  random points, area-weighted), the dense reference of the true capsule body.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

import cobotsafe as cs
from cobotsafe.contact import ContactModel
from cobotsafe.monitor.monitor import allowance_radii

HELD_OUT_SEEDS = (5, 6, 7, 8)     # motion seeds the radii were not fitted on (skeleton_fit.FIT_SEEDS: 0, 1, 2)
STOP_TIME, MIN_DISTANCE = 0.5, 0.05


@lru_cache(maxsize=1)
def robot():
    return cs.robots.load("baxter")


@lru_cache(maxsize=1)
def body():
    from cobotsafe.human import HumanBody

    return HumanBody.load()


@lru_cache(maxsize=None)
def _trajectory(name: str, seed: int):
    from cobotsafe.human.motion import MOTIONS

    b = body()
    return MOTIONS[name](b, start=b.standing(), seed=seed)


def scene(rng: np.random.Generator):
    """(q [rad], dq [rad/s], posed body): Baxter's base frame, the floor 0.95 m below it."""
    from cobotsafe.human.motion import MOTIONS

    r, b = robot(), body()
    lo, hi = np.asarray(r.lower), np.asarray(r.upper)
    mid, half = (lo + hi) / 2, (hi - lo) / 2
    q = mid + 0.7 * half * rng.uniform(-1, 1, r.nq)
    dq = np.asarray(r.velocity_limit) * rng.uniform(-0.8, 0.8, r.nq)
    traj = _trajectory(sorted(MOTIONS)[rng.integers(len(MOTIONS))], int(rng.choice(HELD_OUT_SEEDS)))
    i = int(rng.integers(len(traj.times)))
    place = b.standing(rng.uniform(0.45, 1.1), rng.uniform(-0.4, 0.4), math.pi + rng.uniform(-0.6, 0.6), floor=-0.95)
    return q, dq, b.pose(traj.q[i], place @ traj.base[i])


def kernel_delta(q, dq, points, c, h, displacement: float, criterion: str = "mixed") -> float:
    """[-] the kernel's delta with every robot radius inflated by the certified allowance of a human point
    displacement `displacement` [m] (robot_time 0: the robot as given)."""
    seg = robot().segments(q, dq)
    extra = allowance_radii(seg.radius, seg.va, seg.vb, seg.maa, seg.mbb, human_allowance=displacement,
                            robot_time=0.0, criterion=criterion, mode="certified", stop_time=STOP_TIME,
                            c_max=float(np.max(c)), h_max=float(np.max(h)))
    seg.radius = seg.radius + extra
    res = cs.scale(seg, points, c, stop_time=STOP_TIME, min_distance=MIN_DISTANCE, criterion=criterion,
                   inv_human_mass=h if np.any(h) else None)
    return float(res.delta)


def capsule_surface_dense(a, b, radius, density: float, rng) -> tuple:
    """(points, part index): uniform random points on every capsule surface, `density` [1/m^2]."""
    pts, part = [], []
    for p in range(len(radius)):
        r, d = float(radius[p]), b[p] - a[p]
        L = float(np.linalg.norm(d))
        axis = d / L if L > 0 else np.array([0.0, 0.0, 1.0])
        n_cyl = int(density * 2 * math.pi * r * L)
        n_sph = int(density * 4 * math.pi * r * r)
        # sphere points: normalised Gaussians; those on the half towards -axis go to end a, the others to end b
        s = rng.normal(size=(n_sph, 3))
        s /= np.linalg.norm(s, axis=1, keepdims=True)
        at_a = s @ axis < 0
        sph = np.where(at_a[:, None], a[p] + r * s, b[p] + r * s)
        helper = np.array([1.0, 0, 0]) if abs(axis[0]) < 0.9 else np.array([0, 1.0, 0])
        e1 = np.cross(axis, helper)
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(axis, e1)
        t, th = rng.uniform(0, L, n_cyl), rng.uniform(0, 2 * math.pi, n_cyl)
        cyl = a[p] + np.outer(t, axis) + r * (np.outer(np.cos(th), e1) + np.outer(np.sin(th), e2))
        pts += [sph, cyl]
        part += [np.full(n_sph + n_cyl, p)]
    return np.concatenate(pts), np.concatenate(part)


def mesh_cloud(posed, contact: ContactModel, density: float = 40000.0, seed: int = 0):
    """(points, c, 1/m_H) of the body model's own surface (the dense labelled cloud of the same body)."""
    cloud = body().sample(posed, density=density, rng=seed)
    c, h = contact.arrays(cloud.labels, cloud.regions)
    return cloud.points, c, h
