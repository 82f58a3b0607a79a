"""Keypoint sets: which keypoints a skeleton message carries, and the capsule parts of the body built on them.

    kset = keypoint_set("coco17")           # or "body25", "mocap23", or a path to a TOML file of that schema
    kset.names                              # keypoint names in the message's order
    kset.parts                              # capsule parts: ends (means of keypoints), radius [m], regions

The bundled sets live in data/keypoints/<name>.toml (the schema is described at the top of each file and in
docs/human.md §11). A file names every keypoint once, pins it to a point of the body model (where the simulator
emits it), and lists the body's parts as capsules between keypoints, each enclosing the body-model surface of
some (link, region) pairs; the [fit] table gives each part's radius and length at the body model's size.
Needs no Pinocchio or Open3D (the monitor reads it); the fit does (cobotsafe.human.skeleton_fit).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Dict, Tuple, Union

import numpy as np

from ..regions import region_names

_TOP = {"name", "description", "keypoint", "part", "fit"}
_KEYPOINT_KEYS = {"name", "link", "at"}
_PART_KEYS = {"name", "a", "b", "covers"}
_FIT_KEYS = {"poses", "radius", "length"}


@dataclass(frozen=True)
class Part:
    """One capsule of the body: from the mean of keypoints `a` to the mean of keypoints `b` (a = b: a sphere)."""

    name: str
    a: Tuple[int, ...]                     # keypoint indices whose mean is the first end
    b: Tuple[int, ...]                     # keypoint indices whose mean is the second end
    covers: Tuple[Tuple[str, str], ...]    # (body-model link, region) pairs whose surface the capsule encloses
    radius: float                          # [m] at the body model's size (scaled by the person's size)
    length: float                          # [m] |b - a| of the body model at the neutral pose (0: a sphere)

    @property
    def regions(self) -> Tuple[str, ...]:
        """The regions of the surface it encloses (its points take the smallest c and 1/m_H of these)."""
        return tuple(dict.fromkeys(r for _, r in self.covers))

    @property
    def is_sphere(self) -> bool:
        return self.a == self.b


@dataclass(frozen=True)
class KeypointSet:
    name: str
    description: str
    names: Tuple[str, ...]                 # keypoint names, the message's order
    links: Tuple[str, ...]                 # (K,) the body-model link each keypoint is pinned to
    at: np.ndarray                         # (K, 3) [m] its position in that link's frame
    parts: Tuple[Part, ...]
    fit_poses: str                         # what the radii were fitted over (the [fit] table's `poses`)
    source: str                            # the file

    def __len__(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        return self.names.index(name)

    def bones(self) -> Tuple[Part, ...]:
        """The parts whose ends differ: their length is checked against the person's size (track validity)."""
        return tuple(p for p in self.parts if not p.is_sphere)


def _fail(where: str, message: str):
    raise ValueError(f"{where}: {message}")


def _entry(where: str, entry, keys) -> None:
    """An array-of-tables entry: a table with no key outside `keys`."""
    if not isinstance(entry, dict):
        _fail(where, f"is a {type(entry).__name__}: expected a table")
    extra = sorted(set(entry) - keys)
    if extra:
        _fail(where, f"unknown key(s) {', '.join(extra)}: expected {', '.join(sorted(keys))}")


def parse_keypoint_set(table, source: str, *, require_fit: bool = True) -> KeypointSet:
    """A KeypointSet from a parsed TOML table; ValueError naming the file, the entry, the key and the value."""
    if not isinstance(table, dict):
        _fail(source, f"is a {type(table).__name__}: expected a table")
    unknown = sorted(set(table) - _TOP)
    if unknown:
        _fail(source, f"unknown key(s) {', '.join(unknown)}: expected {', '.join(sorted(_TOP))}")
    name = table.get("name")
    if not isinstance(name, str) or not name:
        _fail(source, f"name = {name!r}: expected the set's name")
    kps = table.get("keypoint")
    if not isinstance(kps, list) or not kps:
        _fail(source, "no [[keypoint]] entries")
    names, links, at = [], [], []
    for i, kp in enumerate(kps):
        where = f"{source}: keypoint {i}"
        _entry(where, kp, _KEYPOINT_KEYS)
        n, link, pos = kp.get("name"), kp.get("link"), kp.get("at")
        if not isinstance(n, str) or not n:
            _fail(where, f"name = {n!r}: expected a keypoint name")
        if n in names:
            _fail(where, f"name = {n!r} is listed twice (first as keypoint {names.index(n)})")
        if not isinstance(link, str) or not link:
            _fail(where, f"link = {link!r}: expected a body-model link name")
        if (not isinstance(pos, list) or len(pos) != 3
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in pos)):
            _fail(where, f"at = {pos!r}: expected 3 finite numbers [m] in the link's frame")
        names.append(n)
        links.append(link)
        at.append([float(v) for v in pos])
    fit = table.get("fit", {})
    _entry(f"{source}: fit", fit, _FIT_KEYS)
    radii, lengths = fit.get("radius", {}), fit.get("length", {})
    known_regions = set(region_names())
    parts, seen = [], set()
    raw_parts = table.get("part")
    if not isinstance(raw_parts, list) or not raw_parts:
        _fail(source, "no [[part]] entries")
    for j, p in enumerate(raw_parts):
        where = f"{source}: part {j}"
        _entry(where, p, _PART_KEYS)
        pname = p.get("name")
        if not isinstance(pname, str) or not pname or pname in seen:
            _fail(where, f"name = {pname!r}: expected a part name used once")
        seen.add(pname)
        ends = []
        for key in ("a", "b"):
            v = p.get(key)
            if not isinstance(v, list) or not v or not all(isinstance(x, str) for x in v):
                _fail(where, f"{key} = {v!r}: expected a list of keypoint names (the end is their mean)")
            missing = [x for x in v if x not in names]
            if missing:
                _fail(where, f"{key} names keypoint {missing[0]!r}, which the set does not have")
            ends.append(tuple(names.index(x) for x in v))
        covers = p.get("covers")
        if (not isinstance(covers, list) or not covers
                or not all(isinstance(c, list) and len(c) == 2 and all(isinstance(x, str) for x in c) for c in covers)):
            _fail(where, f"covers = {covers!r}: expected a list of [link, region] pairs")
        for link, region in covers:
            if region not in known_regions:
                _fail(where, f"covers region {region!r}: expected one of {', '.join(sorted(known_regions))}")
        radius, length = radii.get(pname), lengths.get(pname)
        if require_fit:
            for key, v, lo in (("radius", radius, "> 0"), ("length", length, ">= 0")):
                ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and (
                    v > 0 if key == "radius" else v >= 0)
                if not ok:
                    _fail(f"{source}: fit.{key}", f"{pname} = {v!r}: expected a finite number {lo} [m] "
                                                  f"(python -m cobotsafe.human.skeleton_fit writes it)")
        parts.append(Part(pname, ends[0], ends[1], tuple((c[0], c[1]) for c in covers),
                          float(radius) if radius is not None else math.nan,
                          float(length) if length is not None else math.nan))
    for key, table_ in (("radius", radii), ("length", lengths)):
        stray = sorted(set(table_) - seen)
        if stray:
            _fail(f"{source}: fit.{key}", f"names part {stray[0]!r}, which the set does not have")
    pairs = [(c, p.name) for p in parts for c in p.covers]
    firsts: Dict[Tuple[str, str], str] = {}
    for c, pname in pairs:
        if c in firsts:
            _fail(source, f"(link, region) {list(c)} is covered by parts {firsts[c]!r} and {pname!r}: expected one")
        firsts[c] = pname
    return KeypointSet(name, str(table.get("description", "")), tuple(names), tuple(links),
                       np.array(at, dtype=np.float64), tuple(parts), str(fit.get("poses", "")), source)


BUNDLED = ("coco17", "body25", "mocap23")


def read_keypoint_set(source: Union[str, Path], *, require_fit: bool = True) -> KeypointSet:
    """A bundled set by name (BUNDLED) or a TOML file of the same schema."""
    if isinstance(source, str) and source in BUNDLED:
        text = resources.files("cobotsafe").joinpath(f"data/keypoints/{source}.toml").read_text(encoding="utf-8")
        return parse_keypoint_set(tomllib.loads(text), f"{source}.toml", require_fit=require_fit)
    path = Path(source)
    if not path.is_file():
        raise ValueError(f"keypoint set {str(source)!r}: neither a bundled set ({', '.join(BUNDLED)}) nor a file")
    try:
        table = tomllib.loads(path.read_text(encoding="utf-8"))
    except ValueError as exc:
        raise ValueError(f"{path}: not valid TOML: {exc}") from None
    return parse_keypoint_set(table, str(path), require_fit=require_fit)


@lru_cache(maxsize=None)
def keypoint_set(source: str) -> KeypointSet:
    """read_keypoint_set, cached (sets are immutable)."""
    return read_keypoint_set(source)


def bundled_path(name: str) -> Path:
    """The bundled file of a set (for the fit, which rewrites its [fit] table)."""
    if name not in BUNDLED:
        raise ValueError(f"keypoint set {name!r}: expected one of {', '.join(BUNDLED)}")
    return Path(str(resources.files("cobotsafe").joinpath(f"data/keypoints/{name}.toml")))
