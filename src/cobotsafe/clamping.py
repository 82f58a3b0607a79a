"""Clamped or free: which human points may take ISO/TS 15066's transient limits (docs/design.md §16).

    model = ClampingModel(geometry, regions, segment_bodies=robot.segment_joints)
    reach = model.reach(labels)                             # once per cloud: (N,) [m] the part's thickness + margin
    slack = model.slack(points, labels)                     # (N,) [m] distance to the nearest rigid shape - reach
    clamped = model.decide(points, slack, reach, human_allowance, a, b, va, vb, radius, horizon)   # each cycle

A point is **free** (transient c, 1/m_H) only when nothing rigid can be within its reach (the part's thickness and
a margin) while the robot touches it before being at rest: no cell shape, in any direction, where the person may
be or where a push may carry the point; no second rigid body of the robot closing on the body that pushes it; no
pinching segment. Everything else, and anything that cannot be decided (a NaN), is **clamped** (quasi-static c,
1/m_H = 0). The decision is per point: a point clamped for one segment is clamped for all (the kernel takes one c
per point). Vectorised over the cloud with NumPy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping, Optional, Sequence

import numpy as np

from .cell_geometry import CellGeometry

# [m] the depth of each body region through which a rigid surface behind it can press it against the robot: an
# upper (95th-percentile adult) value of the part's largest cross-section dimension, rounded up (hand: its breadth
# at the metacarpals, a hand standing on its edge or a fist; arm and leg parts: their diameter; torso regions: the
# chest, abdomen and buttock depths; head: glabella to back of the head). A cell's risk assessment may set its own
# ([geometry.thickness]).
THICKNESS = {
    "skull_forehead": 0.21, "face": 0.21, "neck": 0.14, "back_shoulders": 0.30, "chest": 0.30, "abdomen": 0.35,
    "pelvis": 0.30, "upper_arm": 0.12, "lower_arm": 0.09, "hand": 0.10, "thigh": 0.20, "lower_leg": 0.14,
}
MARGIN = 0.05   # [m] added to every thickness: the capsule fit, the cloud's depth noise, soft tissue


@dataclass(frozen=True)
class ClampingModel:
    """The clamping decision of one cell (SI units).

    geometry       : the cell's rigid shapes (cobotsafe.cell_geometry.CellGeometry), robot base frame
    regions        : label code i -> region name
    segment_bodies : (L,) the rigid body of each robot segment (Robot.segment_joints): two segments of one body
                     cannot pinch a point between them
    thickness      : region -> [m] part depth (default THICKNESS); margin [m] added to each
    pinch_segments : indices of segments that pinch on their own (a gripper's jaws): a point within their reach is
                     clamped
    """

    geometry: CellGeometry
    regions: Sequence[str]
    segment_bodies: np.ndarray
    thickness: Mapping[str, float] = field(default_factory=lambda: dict(THICKNESS))
    margin: float = MARGIN
    pinch_segments: Sequence[int] = ()

    def __post_init__(self):
        missing = [r for r in self.regions if r not in self.thickness]
        if missing:
            raise ValueError(f"region {missing[0]!r} has no thickness: expected one of {', '.join(self.thickness)} "
                             f"or a [geometry.thickness] entry for it [m]")
        for name in self.regions:
            t = self.thickness[name]
            if not (isinstance(t, (int, float)) and math.isfinite(t) and t > 0):
                raise ValueError(f"thickness[{name!r}] = {t!r}: expected a depth > 0 [m]")
        if not (isinstance(self.margin, (int, float)) and math.isfinite(self.margin) and self.margin >= 0):
            raise ValueError(f"margin = {self.margin!r}: expected a length >= 0 [m]")
        bodies = np.asarray(self.segment_bodies)
        if bodies.ndim != 1 or bodies.dtype.kind not in "iu":
            raise ValueError(f"segment_bodies has shape {bodies.shape} and dtype {bodies.dtype}: expected (L,) integers")
        for i, k in enumerate(self.pinch_segments):
            if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 0 <= k < len(bodies):
                raise ValueError(f"pinch_segments[{i}] = {k!r}: expected a segment index in 0..{len(bodies) - 1}")
        object.__setattr__(self, "regions", tuple(self.regions))
        object.__setattr__(self, "segment_bodies", np.asarray(self.segment_bodies, dtype=np.int64))
        object.__setattr__(self, "pinch_segments", tuple(int(k) for k in self.pinch_segments))
        # [m] per label code: the reach behind a point of that region
        object.__setattr__(self, "_reach_table", np.array([self.thickness[r] + self.margin for r in self.regions]))

    def reach(self, labels: np.ndarray, out: Optional[np.ndarray] = None) -> np.ndarray:
        """(N,) [m] thickness + margin of each point's region (labels: codes into `regions`, already checked)."""
        return np.take(self._reach_table, labels, out=out, mode="clip")

    def surface_distance(self, points: np.ndarray) -> np.ndarray:
        """(N,) [m] signed distance of each point to the nearest cell shape (+inf without shapes)."""
        return self.geometry.distance(points)

    def slack(self, points: Optional[np.ndarray], labels: np.ndarray, out: Optional[np.ndarray] = None,
              columns: Optional[np.ndarray] = None) -> np.ndarray:
        """(N,) [m] once per cloud: the distance to the nearest cell shape minus the point's reach (NaN stays NaN).
        points (N, 3) [m], or their coordinate columns (3, N) as `columns` (points then None)."""
        d = self.surface_distance(points) if columns is None else self.geometry.column_distance(columns)
        return np.subtract(d, self.reach(labels), out=out)

    def decide(self, points: np.ndarray, slack: np.ndarray, reach: np.ndarray, human_allowance: float,
               a: np.ndarray, b: np.ndarray, va: np.ndarray, vb: np.ndarray, radius: np.ndarray, horizon: float,
               out: Optional[np.ndarray] = None, columns: Optional[np.ndarray] = None) -> np.ndarray:
        """(N,) bool: True where the point is clamped (docs/design.md §16).

        points (N, 3) [m] (or their coordinate columns (3, N), `columns`, when the caller keeps them); slack and reach
        (N,) [m] from :meth:`slack` and :meth:`reach`; human_allowance e [m]: how far a human point may be from where
        the cloud shows it; horizon Λ [s]: how long the robot may still move before it is at rest (the inputs' ages,
        the latency and the stop time); a, b, va, vb (L, 3) [m], [m/s] and radius (L,) [m]: the robot's segments now
        (axis velocities, radii not inflated). Every test is written as "not (free)", so that a NaN clamps; a tie
        clamps.
        """
        e, lam = float(human_allowance), float(horizon)
        free = slack > e              # (S): no cell shape within reach of where the person may be
        clamped = np.logical_not(free, out=None if out is None else out)
        if len(radius) == 0:
            return clamped
        speed = np.maximum(np.linalg.norm(va, axis=1), np.linalg.norm(vb, axis=1))   # [m/s] bounds every axis point
        if not (np.isfinite(e) and e >= 0 and np.isfinite(lam) and lam >= 0 and np.isfinite(speed).all()
                and np.isfinite(a).all() and np.isfinite(b).all() and np.isfinite(radius).all()):
            clamped[:] = True         # the motions cannot be bounded: every point may be pinned
            return clamped
        fastest = float(speed.max())                # [m/s] the farthest any push can carry a point: fastest * Λ
        touch = radius + e + speed * lam            # (L,) [m] segment k can touch p only if |p - axis_k| <= touch_k
        lo = np.minimum(a, b).min(axis=0) - touch.max()
        hi = np.maximum(a, b).max(axis=0) + touch.max()
        rows = np.flatnonzero(free)
        xyz = np.ascontiguousarray(points[rows].T) if columns is None else columns[:, rows]
        near = np.ones(len(rows), dtype=bool)       # inside the box around all that the robot can touch
        for i in range(3):
            near &= xyz[i] >= lo[i]
            near &= xyz[i] <= hi[i]
        rows, xyz = rows[near], xyz[:, near]
        if rows.size == 0:
            return clamped
        rq, sq = reach[rows], slack[rows]
        dist = _axis_distances(xyz, a, b)           # (L, F) [m] to each segment's axis
        touched = np.any(~(dist > touch[:, None]), axis=0)
        # (C) pushed (by one segment, or handed from one to the next) onto a cell shape
        pinned = ~(sq - e - fastest * lam > 0.0)
        # the other tests only where they can change the outcome: touched and not yet pinned
        rest = np.flatnonzero(touched & ~pinned)
        if rest.size == 0:
            clamped[rows[touched & pinned]] = True
            return clamped
        dist, rq = dist[:, rest], rq[rest]
        more = np.zeros(len(rest), dtype=bool)
        # (P) against another rigid body j of the robot: p riding on a segment k of another body approaches j at most
        # at u_jk, the fastest any point of j moves relative to any point of k (the norm of an affine function of
        # (s_j, s_k) is largest at a vertex: the four endpoint pairs); riding on j's own body it keeps its distance.
        # And a segment of another body must reach p, which a push may carry toward it (by at most fastest * Λ).
        ends = np.stack([va, vb], axis=1)            # (L, 2, 3)
        rel = np.linalg.norm(ends[:, None, :, None, :] - ends[None, :, None, :, :], axis=-1).max(axis=(2, 3))
        bodies = self.segment_bodies
        other = bodies[:, None] != bodies[None, :]                                # (L, L): j and k on two bodies
        closing = np.where(other, rel, -np.inf).max(axis=1)                       # (L,) U_j [m/s], -inf: one body
        reaches = ~(dist > (radius + e + (speed + fastest) * lam)[:, None])       # (L, F)
        order = np.argsort(bodies, kind="stable")
        starts = np.flatnonzero(np.r_[True, np.diff(bodies[order]) != 0])
        by_body = np.logical_or.reduceat(reaches[order], starts, axis=0)          # (B, F): some segment of body b
        body_of = np.searchsorted(bodies[order][starts], bodies)                  # (L,) row of by_body
        by_other = by_body.sum(axis=0)[None, :] > by_body[body_of]                # (L, F): another body reaches p
        anvil = radius + e + closing * lam                                        # (L,) [m], -inf: no other body
        more |= np.any(~(dist > anvil[:, None] + rq[None, :]) & by_other, axis=0)
        # (G) into a segment that pinches on its own (a gripper's jaws), moving toward a point pushed toward it
        for g in self.pinch_segments:
            more |= ~(dist[g] > radius[g] + e + (speed[g] + fastest) * lam)
        pinned[rest[more]] = True
        clamped[rows[touched & pinned]] = True
        return clamped


def _axis_distances(xyz: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(L, F) [m] distance from each point (columns xyz (3, F)) to each segment a_k-b_k (a zero-length one: to a_k).
    Column arithmetic, one segment at a time: measured 3-6 x faster here than one pass over (L, F) blocks or einsum
    over (L, 3, F)."""
    out = np.empty((len(a), xyz.shape[1]))
    x, y, z = xyz
    for k in range(len(a)):
        ab = b[k] - a[k]
        length2 = float(ab @ ab)
        rx, ry, rz = x - a[k, 0], y - a[k, 1], z - a[k, 2]
        if length2 > 0.0:
            t = rx * (ab[0] / length2)
            t += ry * (ab[1] / length2)
            t += rz * (ab[2] / length2)
            np.clip(t, 0.0, 1.0, out=t)
            rx -= t * ab[0]
            ry -= t * ab[1]
            rz -= t * ab[2]
        rx *= rx
        ry *= ry
        rz *= rz
        rx += ry
        rx += rz
        np.sqrt(rx, out=out[k])
    return out
