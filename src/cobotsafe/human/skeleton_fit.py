"""Fit the capsule radii of a keypoint set to the body model: `python -m cobotsafe.human.skeleton_fit [SET ...]`.

A part's radius is the largest distance from its axis (the segment between its ends, the ends placed by the
set's keypoints on the body model) to any mesh vertex of the (link, region) pairs it covers, over the neutral
pose and the poses of the motion library (cobotsafe.human.motion: every motion, seeds 0-2, every 3rd frame),
rounded up to 5 mm. A capsule is convex and the meshes' triangles are convex hulls of their vertices, so a
capsule holding every vertex of a triangle holds the whole triangle. The result is written into the set's
[fit] table (the bundled files: data/keypoints/<set>.toml). Needs the [human] extra (Pinocchio, Open3D).
"""

from __future__ import annotations

import argparse
import math
import re
from typing import Dict, Iterable, List, Tuple

import numpy as np

from .keypoints import BUNDLED, KeypointSet, bundled_path, read_keypoint_set
from .skeleton import _ends, keypoints_of

FIT_SEEDS = (0, 1, 2)
FIT_STRIDE = 3
ROUND = 0.005    # [m] radii are rounded up to this


def covered_vertices(body, kset: KeypointSet) -> List[Tuple[np.ndarray, np.ndarray]]:
    """Per part: (link index (V,), link-frame position (V, 3) [m]) of the body-model vertices it must enclose."""
    tri = body.triangles.reshape(-1, 3)
    part_of = np.repeat(body.triangle_part, 3)
    labels = body.label(part_of, tri)
    link_of = np.repeat(body.triangle_link, 3)
    out = []
    for part in kset.parts:
        keep = np.zeros(len(tri), dtype=bool)
        for link, region in part.covers:
            if link not in body.links:
                raise ValueError(f"keypoint set {kset.name}: part {part.name!r} covers link {link!r}, which the body "
                                 f"model does not have")
            hit = (link_of == body.links.index(link)) & (labels == body.regions.index(region))
            if not hit.any():
                raise ValueError(f"keypoint set {kset.name}: part {part.name!r} covers ({link}, {region}), which has "
                                 f"no surface on the body model")
            keep |= hit
        verts = np.unique(np.column_stack([link_of[keep], tri[keep]]), axis=0)
        out.append((verts[:, 0].astype(np.int64), verts[:, 1:]))
    return out


def fit_poses(body) -> Iterable:
    """The neutral pose, then the motion library's (every motion, FIT_SEEDS, every FIT_STRIDE-th frame)."""
    from .motion import MOTIONS

    yield body.pose(np.zeros(body.nq), body.standing())
    for name in sorted(MOTIONS):
        for seed in FIT_SEEDS:
            traj = MOTIONS[name](body, start=body.standing(), seed=seed)
            for i in range(0, len(traj.times), FIT_STRIDE):
                yield body.pose(traj.q[i], traj.base[i])


def segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N,) [m] distance of each point to the segment [a, b]."""
    d = b - a
    dd = float(d @ d)
    t = np.zeros(len(points)) if dd == 0.0 else np.clip((points - a) @ d / dd, 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * d), axis=1)


def enclosure_margins(body, kset: KeypointSet, poses, radius=None) -> np.ndarray:
    """(poses, P) [m]: per pose and part, the largest vertex distance to the axis minus the radius (<= 0: the
    capsule encloses its surface). radius: (P,) [m], default the set's fitted radii."""
    verts = covered_vertices(body, kset)
    A, B = _ends(kset)
    r = np.array([p.radius for p in kset.parts]) if radius is None else np.asarray(radius, dtype=np.float64)
    rows = []
    for posed in poses:
        kp = keypoints_of(kset, posed)
        a, b = A @ kp, B @ kp
        rows.append([segment_distance(posed.to_world(link, local), a[p], b[p]).max() - r[p]
                     for p, (link, local) in enumerate(verts)])
    return np.array(rows)


def fit_parts(body, kset: KeypointSet) -> Tuple[Dict[str, float], Dict[str, float]]:
    """(radius [m], length [m]) per part name: the enclosing radius over fit_poses, rounded up; the axis length at
    the neutral pose."""
    far = enclosure_margins(body, kset, fit_poses(body), radius=np.zeros(len(kset.parts))).max(axis=0)
    A, B = _ends(kset)
    kp = keypoints_of(kset, body.pose(np.zeros(body.nq), body.standing()))
    lengths = np.linalg.norm(B @ kp - A @ kp, axis=1)
    radius = {p.name: math.ceil(far[i] / ROUND - 1e-9) * ROUND for i, p in enumerate(kset.parts)}
    return ({k: round(v, 3) for k, v in radius.items()},
            {p.name: round(float(lengths[i]), 4) for i, p in enumerate(kset.parts)})


def fit_table(radius: Dict[str, float], length: Dict[str, float]) -> str:
    lines = ["# Written by python -m cobotsafe.human.skeleton_fit: do not edit by hand.", "[fit]",
             f'poses = "neutral + every motion of cobotsafe.human.motion, seeds {", ".join(map(str, FIT_SEEDS))}, '
             f'every {FIT_STRIDE}rd frame"',
             "radius = { " + ", ".join(f"{k} = {v:.3f}" for k, v in radius.items()) + " }   # [m]",
             "length = { " + ", ".join(f"{k} = {v:.4f}" for k, v in length.items()) + " }   # [m]"]
    return "\n".join(lines) + "\n"


def write_fit(name: str, body=None) -> Tuple[Dict[str, float], Dict[str, float]]:
    """Fit the bundled set `name` and rewrite its [fit] table."""
    from .body import HumanBody

    body = HumanBody.load() if body is None else body
    kset = read_keypoint_set(name, require_fit=False)
    radius, length = fit_parts(body, kset)
    path = bundled_path(name)
    text = re.split(r"\n# Written by python -m cobotsafe.human.skeleton_fit", path.read_text(encoding="utf-8"))[0]
    path.write_text(text.rstrip("\n") + "\n\n" + fit_table(radius, length), encoding="utf-8")
    return radius, length


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m cobotsafe.human.skeleton_fit", description=__doc__.splitlines()[0])
    parser.add_argument("sets", nargs="*", default=list(BUNDLED), help=f"bundled sets (default: {' '.join(BUNDLED)})")
    args = parser.parse_args(argv)
    for name in args.sets:
        radius, _ = write_fit(name)
        print(f"{name}: " + ", ".join(f"{k} {v:.3f} m" for k, v in radius.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
