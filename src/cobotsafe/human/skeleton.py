"""People as skeletons: keypoints -> capsule body -> the labelled points the kernel takes (docs/human.md §11).

    kset = keypoint_set("coco17")
    body = capsule_body(kset, keypoints, scale=1.0)          # (K, 3) [m] -> CapsuleBody: a, b, radius per part
    pts, part, eps = sample_surface(body, epsilon=0.02)      # every capsule surface point within eps of a sample
    pts, part, eps = sample_axis(body, spacing=0.02)         # axis samples: eps = sqrt(r_max^2 + (spacing/2)^2)
    c, h, label = part_coefficients(kset, ContactModel(), regions)   # per part [sqrt(N m)], [1/kg], region code

The kernel is exact for points and knows no per-point radius, so a capsule body reaches it as points that are
each within eps of every capsule surface point (eps: the covering radius); the caller adds eps to the human
allowance e_h of the certified latency allowance (docs/monitor.md §4, docs/design.md §17), which covers a true
human point up to e_h from the one the kernel sees. The simulator's keypoints of the body model: `keypoints_of`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence, Tuple

import numpy as np

from ..checks import real, real_array
from .keypoints import KeypointSet


@dataclass(frozen=True, eq=False)
class CapsuleBody:
    """One person's capsules (world frame, SI): part p from a[p] to b[p] with radius[p]."""

    kset: KeypointSet
    a: np.ndarray          # (P, 3) [m]
    b: np.ndarray          # (P, 3) [m]
    radius: np.ndarray     # (P,) [m]

    def __len__(self) -> int:
        return len(self.radius)


def _ends(kset: KeypointSet) -> Tuple[np.ndarray, np.ndarray]:
    """(P, K) averaging matrices: a = A @ keypoints, b = B @ keypoints."""
    P, K = len(kset.parts), len(kset.names)
    A, B = np.zeros((P, K)), np.zeros((P, K))
    for p, part in enumerate(kset.parts):
        A[p, list(part.a)] = 1.0 / len(part.a)
        B[p, list(part.b)] = 1.0 / len(part.b)
    return A, B


def check_keypoints(kset: KeypointSet, keypoints, name: str = "keypoints") -> np.ndarray:
    """(K, 3) float64 [m]: the shape of the set, finite coordinates (ValueError naming the keypoint otherwise)."""
    kp = real_array(name, keypoints)
    if kp.shape != (len(kset), 3):
        raise ValueError(f"{name} has shape {kp.shape}: expected ({len(kset)}, 3) [m], the {kset.name} keypoints")
    bad = np.flatnonzero(~np.isfinite(kp).all(axis=1))
    if bad.size:
        i = int(bad[0])
        raise ValueError(f"{name}[{i}] ({kset.names[i]}) = {kp[i].tolist()}: expected finite coordinates [m]")
    return np.array(kp, dtype=np.float64)


def capsule_body(kset: KeypointSet, keypoints, scale: float = 1.0, margin: float = 0.0) -> CapsuleBody:
    """The capsules of one person: ends from the keypoints (K, 3) [m], radius = scale * fitted radius + margin [m].
    scale [-]: the person's size relative to the body model (cobotsafe.human.track measures it from the bone
    lengths); margin [m]: added to every radius."""
    kp = check_keypoints(kset, keypoints)
    scale = real("scale", scale, "a size ratio > 0 [-]")
    margin = real("margin", margin, "a radius margin >= 0 [m]")
    if not (math.isfinite(scale) and scale > 0):
        raise ValueError(f"scale = {scale!r}: expected a finite size ratio > 0 [-]")
    if not (math.isfinite(margin) and margin >= 0):
        raise ValueError(f"margin = {margin!r}: expected a finite radius margin >= 0 [m]")
    A, B = _ends(kset)
    radius = np.array([p.radius for p in kset.parts]) * scale + margin
    return CapsuleBody(kset, A @ kp, B @ kp, radius)


def _frame(axis: np.ndarray) -> np.ndarray:
    """(3, 3): rows the unit `axis` and two unit vectors perpendicular to it and to each other (plain arithmetic:
    np.cross's axis handling costs more than the products for one vector)."""
    x, y, z = axis.tolist()
    hx, hy, hz = (1.0, 0.0, 0.0) if abs(x) < 0.9 else (0.0, 1.0, 0.0)
    e1 = np.array([y * hz - z * hy, z * hx - x * hz, x * hy - y * hx])
    e1 /= math.sqrt(float(e1 @ e1))
    a, b, c = e1.tolist()
    return np.array([[x, y, z], [a, b, c], [y * c - z * b, z * a - x * c, x * b - y * a]])


def _capsule_surface(a: np.ndarray, b: np.ndarray, r: float, eps: float) -> np.ndarray:
    """Points on the surface of one capsule such that every surface point is within eps of one of them.

    The surface is one of revolution, parametrised by the meridian arc length u in [0, U], U = pi r + L (half
    circle, cylinder, half circle). Rings sit at n >= U/eps + 1 evenly spaced u (the poles included), so any u
    is within eps/2 of a ring along the meridian; a ring of radius rho carries m >= 2 pi rho / eps evenly spaced
    points, so any point of the ring is within an arc of eps/2 of one. The path meridian + ring is at most eps
    long, hence the Euclidean distance too (docs/design.md §17)."""
    d = b - a
    L = float(np.linalg.norm(d))
    axis = d / L if L > 1e-12 else np.array([0.0, 0.0, 1.0])
    frame = _frame(axis)
    U = math.pi * r + L
    n = int(math.ceil(U / eps)) + 1
    u = np.linspace(0.0, U, n)
    q = math.pi * r / 2.0
    lo, hi = u < q, u > q + L
    rho = np.full(n, r)
    along = u - q                                     # position along the axis from a [m]
    phi = u[lo] / r if r > 0 else np.zeros(lo.sum())  # polar angle from the pole beyond a
    rho[lo], along[lo] = r * np.sin(phi), -r * np.cos(phi)
    phi = (U - u[hi]) / r if r > 0 else np.zeros(hi.sum())
    rho[hi], along[hi] = r * np.sin(phi), L + r * np.cos(phi)
    m = np.maximum(1, np.ceil(2.0 * math.pi * rho / eps).astype(np.int64))
    ring = np.repeat(np.arange(n), m)
    start = np.concatenate(([0], np.cumsum(m)[:-1]))
    k = np.arange(int(m.sum())) - start[ring]
    theta = 2.0 * math.pi * k / m[ring]
    rr = rho[ring]
    local = np.column_stack([along[ring], rr * np.cos(theta), rr * np.sin(theta)])   # (axis, e1, e2) coordinates
    return local @ frame + a


def _positive(name: str, value, unit: str) -> float:
    v = real(name, value, f"a number > 0 [{unit}]")
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"{name} = {value!r}: expected a finite number > 0 [{unit}]")
    return v


def sample_surface(body: CapsuleBody, epsilon: float) -> Tuple[np.ndarray, np.ndarray, float]:
    """(points (N, 3) [m], part index (N,), covering radius [m]): every point of every capsule surface is within
    the covering radius (<= epsilon) of a sample of the same part."""
    eps = _positive("epsilon", epsilon, "m")
    pts = [_capsule_surface(body.a[p], body.b[p], float(body.radius[p]), eps) for p in range(len(body))]
    part = np.repeat(np.arange(len(body)), [len(x) for x in pts])
    return np.concatenate(pts), part, eps


def sample_axis(body: CapsuleBody, spacing: float) -> Tuple[np.ndarray, np.ndarray, float]:
    """(points on every capsule's axis, both ends included, at most `spacing` [m] apart; part index; covering
    radius sqrt(r_max^2 + (spacing/2)^2) [m], r_max the largest radius: one inflation serves every point)."""
    h = _positive("spacing", spacing, "m")
    pts = []
    for p in range(len(body)):
        L = float(np.linalg.norm(body.b[p] - body.a[p]))
        n = int(math.ceil(L / h)) + 1 if L > 0 else 1
        t = np.linspace(0.0, 1.0, n)[:, None]
        pts.append(body.a[p] + t * (body.b[p] - body.a[p]))
    part = np.repeat(np.arange(len(body)), [len(x) for x in pts])
    return np.concatenate(pts), part, math.hypot(float(body.radius.max()), h / 2.0)


def part_coefficients(kset: KeypointSet, contact, regions: Sequence[str]) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per part: c [sqrt(N m)] and 1/m_H [1/kg], the smallest of the regions of the surface it encloses (each on
    its own: the smaller of both bounds every enclosed point's PFL speed), and the code into `regions` of the
    region with the smallest c (the part's label). ValueError when a part's region is not in `regions`."""
    regions = tuple(regions)
    P = len(kset.parts)
    c, h, label = np.empty(P), np.empty(P), np.empty(P, dtype=np.int32)
    for p, part in enumerate(kset.parts):
        names = part.regions
        missing = [n for n in names if n not in regions]
        if missing:
            raise ValueError(f"keypoint set {kset.name}: part {part.name!r} encloses region {missing[0]!r}, which "
                             f"the region list does not have (inputs.regions: {', '.join(regions)})")
        cs_, hs = contact.coefficients(names)
        c[p], h[p] = float(np.min(cs_)), float(np.min(hs))
        label[p] = regions.index(names[int(np.argmin(cs_))])
    return c, h, label


def keypoints_of(kset: KeypointSet, posed) -> np.ndarray:
    """(K, 3) [m] the keypoints of the posed body model (cobotsafe.human.PosedBody): where the simulator's
    perception would see them, exactly."""
    body = posed.body
    try:
        link = np.array([body.links.index(name) for name in kset.links])
    except ValueError:
        missing = next(n for n in kset.links if n not in body.links)
        raise ValueError(f"keypoint set {kset.name}: link {missing!r} is not a link of the body model "
                         f"({', '.join(body.links)})") from None
    return posed.to_world(link, kset.at)


def keypoint_velocities(kset: KeypointSet, posed) -> np.ndarray:
    """(K, 3) [m/s] the keypoints' velocities (the pose must carry velocities)."""
    body = posed.body
    link = np.array([body.links.index(name) for name in kset.links])
    return posed.point_velocity(link, posed.to_world(link, kset.at))
