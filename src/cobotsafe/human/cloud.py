"""A labelled human point cloud: positions [m], body-region labels, optional velocities [m/s].

Labels are integer codes into `regions` (a tuple of region names, by default the 12 of the
ISO/TS 15066 table in its order), so clouds are compact and file formats can store them as an
integer field. Every constructor checks the arrays and names the first bad point.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional, Sequence, Tuple

import numpy as np

from ..checks import real_array
from ..contact import ContactModel
from ..regions import region_names


def check_regions(regions: Sequence[str], source: str = "cloud", known: Optional[Sequence[str]] = None) -> Tuple[str, ...]:
    """The region-name tuple of a cloud: unique non-empty strings, each in `known` (default: the standard 12)."""
    names = tuple(regions)
    known = region_names() if known is None else tuple(known)
    if not names:
        raise ValueError(f"{source}: the region list is empty: expected names such as {', '.join(known[:3])}")
    for i, n in enumerate(names):
        if not isinstance(n, str) or not n:
            raise ValueError(f"{source}: region name {i} is {n!r}: expected a non-empty string")
        if n not in known:
            raise ValueError(f"{source}: unknown region name {n!r} (region code {i}): expected one of {', '.join(known)}")
    dup = [n for n in names if names.count(n) > 1]
    if dup:
        raise ValueError(f"{source}: region name {dup[0]!r} appears twice in the region list")
    return names


def _first(mask: np.ndarray) -> int:
    return int(np.flatnonzero(mask)[0])


@dataclass(frozen=True, eq=False)
class LabelledCloud:
    """N labelled human points (SI units, world frame).

    points : (N, 3) [m] float64
    labels : (N,) int32, region code: point i belongs to region regions[labels[i]]
    regions : tuple of region names (default: cobotsafe.regions.region_names(), the 12 standard ones)
    velocities : (N, 3) [m/s] or None
    index : (N,) int64 or None: where each point came from (camera: flat pixel v*width + u; file: row)
    """

    points: np.ndarray
    labels: np.ndarray
    regions: Tuple[str, ...] = ()
    velocities: Optional[np.ndarray] = None
    index: Optional[np.ndarray] = None

    def __post_init__(self):
        validate(self, "cloud")

    def __len__(self) -> int:
        return int(self.points.shape[0])

    def __repr__(self) -> str:
        present = sorted({self.regions[i] for i in np.unique(self.labels)}) if len(self) else []
        return f"LabelledCloud({len(self)} points, regions present: {', '.join(present) or 'none'})"

    @property
    def names(self) -> np.ndarray:
        """(N,) region name of each point."""
        return np.asarray(self.regions, dtype=object)[self.labels]

    def subset(self, which) -> "LabelledCloud":
        """The points selected by a boolean mask or an index array, in that order."""
        pick = lambda a: None if a is None else a[which]  # noqa: E731
        return LabelledCloud(self.points[which], self.labels[which], self.regions, pick(self.velocities),
                             pick(self.index))

    def coefficients(self, contact: Optional[ContactModel] = None) -> Tuple[np.ndarray, np.ndarray]:
        """Per-point (c (N,) [sqrt(N*m)], inv_human_mass (N,) [1/kg]) under a contact model (default quasi-static)."""
        return (ContactModel() if contact is None else contact).arrays(self.labels, self.regions)


def validate(cloud: LabelledCloud, source: str, known: Optional[Sequence[str]] = None,
             row: Optional[Callable[[int], str]] = None) -> None:
    """Normalise and check a cloud's arrays in place (dtype, shape, finite values, labels in the region table).

    row(i) names point i in messages (default "point i"; file readers add the line). Raises ValueError
    naming `source`, the first bad point and its value.
    """
    row = row or (lambda i: f"point {i}")
    set_ = lambda k, v: object.__setattr__(cloud, k, v)  # noqa: E731
    regions = check_regions(cloud.regions or region_names(), source, known)
    set_("regions", regions)
    try:  # numbers only (cobotsafe.checks): strings, booleans, complex values are rejected, not converted
        pts = real_array("points", cloud.points).copy()
    except ValueError as exc:
        raise ValueError(f"{source}: {exc}") from None
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"{source}: points have shape {pts.shape}: expected (N, 3) [m]")
    n = pts.shape[0]
    bad = ~np.isfinite(pts).all(axis=1)
    if bad.any():
        i = _first(bad)
        raise ValueError(f"{source}: {row(i)} has non-finite coordinates {pts[i].tolist()} [m]: expected finite numbers")
    lab = np.asarray(cloud.labels)
    if lab.shape != (n,):
        raise ValueError(f"{source}: labels have shape {lab.shape}: expected ({n},), one per point")
    if lab.dtype.kind == "f":
        frac = ~np.isfinite(lab) | (lab != np.round(lab))
        if frac.any():
            i = _first(frac)
            raise ValueError(f"{source}: {row(i)} has label {lab[i]!r}: expected an integer region code")
    elif lab.dtype.kind not in "iu":
        raise ValueError(f"{source}: labels have dtype {lab.dtype}: expected integer region codes")
    out = (lab < 0) | (lab >= len(regions))
    if out.any():
        i = _first(out)
        raise ValueError(f"{source}: {row(i)} has label {lab[i]:g}, outside the region table "
                         f"(0..{len(regions) - 1}: {', '.join(regions)})")
    set_("points", pts)
    set_("labels", lab.astype(np.int32))
    if cloud.velocities is not None:
        try:
            vel = real_array("velocities", cloud.velocities).copy()
        except ValueError as exc:
            raise ValueError(f"{source}: {exc}") from None
        if vel.shape != (n, 3):
            raise ValueError(f"{source}: velocities have shape {vel.shape}: expected ({n}, 3) [m/s]")
        bad = ~np.isfinite(vel).all(axis=1)
        if bad.any():
            i = _first(bad)
            raise ValueError(f"{source}: {row(i)} has non-finite velocity {vel[i].tolist()} [m/s]")
        set_("velocities", vel)
    if cloud.index is not None:
        idx = np.asarray(cloud.index)
        if idx.shape != (n,) or idx.dtype.kind not in "iu":
            raise ValueError(f"{source}: index has shape {idx.shape} and dtype {idx.dtype}: expected ({n},) integers")
        set_("index", idx.astype(np.int64))


def concatenate(clouds: Sequence[LabelledCloud]) -> LabelledCloud:
    """One cloud from several with the same region list (velocities kept only if every cloud has them)."""
    if not clouds:
        raise ValueError("concatenate: expected at least one cloud")
    regions = clouds[0].regions
    for j, c in enumerate(clouds):
        if c.regions != regions:
            raise ValueError(f"concatenate: cloud {j} has region list {c.regions}: expected {regions}")
    vel = None
    if all(c.velocities is not None for c in clouds):
        vel = np.concatenate([c.velocities for c in clouds])
    return LabelledCloud(np.concatenate([c.points for c in clouds]), np.concatenate([c.labels for c in clouds]),
                         regions, vel)


def checked_cloud(points, labels, regions: Sequence[str] = (), velocities=None, index=None, *, source: str,
                  known: Optional[Sequence[str]] = None, row: Optional[Callable[[int], str]] = None) -> LabelledCloud:
    """A LabelledCloud whose checks name `source` (a file) and rows as row(i) (e.g. with the line)."""
    cloud = object.__new__(LabelledCloud)
    for key, value in (("points", points), ("labels", labels), ("regions", tuple(regions)),
                       ("velocities", velocities), ("index", index)):
        object.__setattr__(cloud, key, value)
    validate(cloud, source, known, row)
    return cloud
