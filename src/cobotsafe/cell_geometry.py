"""The cell's static rigid geometry (tables, walls, fixtures) in the robot base frame (docs/design.md §16).

    geo = CellGeometry.parse({"plane": [{"name": "floor", "point": [0, 0, -0.95], "normal": [0, 0, 1]}],
                              "box": [{"name": "table", "center": [0.6, 0, -0.1], "size": [0.6, 1.6, 0.1]}]})
    d = geo.distance(points)                 # (N,) [m] signed distance to the nearest shape (< 0 inside one)

Each shape answers, for every point, its signed distance d [m] to the shape (< 0 inside the rigid solid). Planes
(a rigid half-space behind the plane) and boxes are exact closed forms, vectorised over the cloud; a mesh is
queried through Open3D's RaycastingScene (Embree): its unsigned distance, negative inside for a closed (watertight)
mesh. The clamping decision (cobotsafe.clamping) asks only whether a shape lies within a point's reach.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Optional, Tuple

import numpy as np

from .checks import known_dotted_keys, number_in, text

SHAPE_KINDS = ("plane", "box", "mesh")   # the [[geometry.<kind>]] arrays of a cell configuration


def _vector(key: str, value, *, unit: str) -> np.ndarray:
    """A 3-vector of finite numbers [unit] (ValueError naming the key and the value)."""
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        raise ValueError(f"{key} = {value!r}: expected 3 numbers [{unit}]")
    return np.array([number_in(f"{key}[{i}]", v, unit) for i, v in enumerate(value)], dtype=np.float64)


def rotation(rpy: np.ndarray) -> np.ndarray:
    """(3, 3) rotation of roll-pitch-yaw [rad] about the fixed x, y, z axes (URDF's convention)."""
    from scipy.spatial.transform import Rotation
    return Rotation.from_euler("xyz", rpy).as_matrix()


@dataclass(frozen=True)
class Plane:
    """The rigid half-space behind a plane: `point` [m] on it, `normal` [-] toward the free side."""

    name: str
    point: np.ndarray       # (3,) [m]
    normal: np.ndarray      # (3,) unit [-], toward the free side
    kind: str = "plane"

    def distance(self, points: np.ndarray) -> np.ndarray:
        """(N,) [m] signed distance of each of the points (N, 3) [m]: < 0 behind the plane."""
        return self.column_distance(_columns(points))

    def column_distance(self, xyz: np.ndarray) -> np.ndarray:
        n = self.normal
        d = xyz[0] * n[0]
        d += xyz[1] * n[1]
        d += xyz[2] * n[2]
        d -= float(self.point @ n)
        return d


@dataclass(frozen=True)
class Box:
    """A rigid box: `center` [m], full edge lengths `size` [m] along its axes, `rotation` (3, 3) box -> base."""

    name: str
    center: np.ndarray      # (3,) [m]
    size: np.ndarray        # (3,) [m] full edge lengths (> 0)
    rotation: np.ndarray    # (3, 3) [-] columns: the box's axes in the base frame
    kind: str = "box"

    def distance(self, points: np.ndarray) -> np.ndarray:
        """(N,) [m] signed distance of each of the points (N, 3) [m]: < 0 inside (minus the depth below the nearest
        face)."""
        return self.column_distance(_columns(points))

    def column_distance(self, xyz: np.ndarray) -> np.ndarray:
        rel = [xyz[i] - self.center[i] for i in range(3)]
        outside2 = np.zeros(xyz.shape[1])
        inside = np.full(xyz.shape[1], -np.inf)
        for k in range(3):      # box axis k: |coordinate| - half edge, > 0 outside that pair of faces
            r = self.rotation[:, k]
            q = rel[0] * r[0]
            q += rel[1] * r[1]
            q += rel[2] * r[2]
            np.abs(q, out=q)
            q -= 0.5 * self.size[k]
            np.maximum(inside, q, out=inside)
            np.maximum(q, 0.0, out=q)
            q *= q
            outside2 += q
        outside = np.sqrt(outside2)
        return np.where(outside > 0.0, outside, inside)


@dataclass(frozen=True)
class Mesh:
    """A rigid triangle mesh read from `file` (any format Open3D reads: STL, OBJ, PLY, ...), scaled by `scale` [-],
    rotated by `rpy` [rad] and placed at `position` [m]. Distances through Open3D's RaycastingScene; a watertight
    mesh is a solid (points inside have d < 0), an open one a surface."""

    name: str
    file: str
    position: np.ndarray
    rpy: np.ndarray
    scale: float
    vertices: np.ndarray = field(repr=False)   # (V, 3) [m] base frame
    triangles: np.ndarray = field(repr=False)  # (T, 3) vertex indices
    watertight: bool = False
    kind: str = "mesh"

    def __post_init__(self):
        import open3d as o3d
        scene = o3d.t.geometry.RaycastingScene()
        scene.add_triangles(o3d.core.Tensor(self.vertices.astype(np.float32)),
                            o3d.core.Tensor(self.triangles.astype(np.uint32)))
        object.__setattr__(self, "_scene", scene)

    def distance(self, points: np.ndarray) -> np.ndarray:
        """(N,) [m] distance of each of the points (N, 3) [m] to the mesh, negative inside a watertight one."""
        return self.column_distance(_columns(points))

    def column_distance(self, xyz: np.ndarray) -> np.ndarray:
        import open3d as o3d
        query = o3d.core.Tensor(np.ascontiguousarray(xyz.T, dtype=np.float32))
        d = self._scene.compute_distance(query).numpy().astype(np.float64)
        # float32 queries: the distance is exact to ~1e-7 relative; the margin of the reach covers far more
        if self.watertight:
            inside = self._scene.compute_occupancy(query).numpy() > 0.5
            d = np.where(inside, -d, d)
        return d


def _name(key: str, entry: Mapping, kind: str, index: int) -> str:
    """The shape's name: given, or its kind and index ("plane0")."""
    return text(f"{key}.name", entry.get("name", f"{kind}{index}"))


def _plane(key: str, entry: Mapping, index: int, base: Optional[Path]) -> Plane:
    known_dotted_keys(key, entry, ("name", "point", "normal"))
    for required in ("point", "normal"):
        if required not in entry:
            raise ValueError(f"{key}.{required}: missing: expected 3 numbers")
    normal = _vector(f"{key}.normal", entry["normal"], unit="-")
    length = float(np.linalg.norm(normal))
    if not length > 1e-9:
        raise ValueError(f"{key}.normal = {entry['normal']!r}: expected a non-zero direction (toward the free side)")
    return Plane(_name(key, entry, "plane", index), _vector(f"{key}.point", entry["point"], unit="m"), normal / length)


def _box(key: str, entry: Mapping, index: int, base: Optional[Path]) -> Box:
    known_dotted_keys(key, entry, ("name", "center", "size", "rpy"))
    for required in ("center", "size"):
        if required not in entry:
            raise ValueError(f"{key}.{required}: missing: expected 3 numbers [m]")
    size = _vector(f"{key}.size", entry["size"], unit="m")
    for i, s in enumerate(size):
        if not s > 0:
            raise ValueError(f"{key}.size[{i}] = {entry['size'][i]!r}: expected a length > 0 [m]")
    rpy = _vector(f"{key}.rpy", entry.get("rpy", [0.0, 0.0, 0.0]), unit="rad")
    return Box(_name(key, entry, "box", index), _vector(f"{key}.center", entry["center"], unit="m"), size, rotation(rpy))


def _mesh(key: str, entry: Mapping, index: int, base: Optional[Path]) -> Mesh:
    known_dotted_keys(key, entry, ("name", "file", "position", "rpy", "scale"))
    if "file" not in entry:
        raise ValueError(f"{key}.file: missing: expected a mesh file (STL, OBJ, PLY)")
    raw = text(f"{key}.file", entry["file"])
    path = Path(raw).expanduser()
    if not path.is_absolute() and base is not None:
        path = base / path
    if not path.is_file():
        raise ValueError(f"{key}.file = {raw!r}: no such file ({path})")
    try:
        import open3d as o3d
    except ImportError:  # pragma: no cover - the geometry extra
        raise ValueError(f"{key}: meshes need Open3D (pip install 'cobotsafe[geometry]')") from None
    mesh = o3d.io.read_triangle_mesh(str(path))
    mesh.remove_duplicated_vertices()     # an STL repeats each triangle's vertices: merged, a closed mesh is watertight
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    triangles = np.asarray(mesh.triangles, dtype=np.int64)
    if len(triangles) == 0 or not np.isfinite(vertices).all():
        raise ValueError(f"{key}.file = {raw!r}: no triangles with finite vertices could be read from {path}")
    scale = number_in(f"{key}.scale", entry.get("scale", 1.0), "-", minimum=0, strict=True)
    position = _vector(f"{key}.position", entry.get("position", [0.0, 0.0, 0.0]), unit="m")
    rpy = _vector(f"{key}.rpy", entry.get("rpy", [0.0, 0.0, 0.0]), unit="rad")
    world = (scale * vertices) @ rotation(rpy).T + position
    return Mesh(_name(key, entry, "mesh", index), str(path), position, rpy, scale, world, triangles,
                watertight=bool(mesh.is_watertight()))


_BUILDERS = {"plane": _plane, "box": _box, "mesh": _mesh}   # one entry per SHAPE_KINDS: where a kind is added


@dataclass(frozen=True)
class CellGeometry:
    """The cell's rigid shapes (robot base frame)."""

    shapes: Tuple[object, ...] = ()

    def __len__(self) -> int:
        return len(self.shapes)

    @classmethod
    def parse(cls, section: Mapping, *, key: str = "geometry", base: Optional[Path] = None) -> "CellGeometry":
        """Shapes from the [[geometry.plane]], [[geometry.box]], [[geometry.mesh]] arrays of `section` (other keys
        are the caller's). ValueError naming the dotted key with its index and the value."""
        shapes = []
        for kind in SHAPE_KINDS:
            build = _BUILDERS[kind]
            entries = section.get(kind, [])
            if not isinstance(entries, list):
                raise ValueError(f"{key}.{kind} is a {type(entries).__name__}: expected an array of tables "
                                 f"[[{key}.{kind}]]")
            for i, entry in enumerate(entries):
                where = f"{key}.{kind}[{i}]"
                if not isinstance(entry, Mapping):
                    raise ValueError(f"{where} is a {type(entry).__name__}: expected a table")
                shapes.append(build(where, entry, i, base))
        names = [s.name for s in shapes]
        for i, n in enumerate(names):
            if names.index(n) != i:
                raise ValueError(f"{key}: shape name {n!r} appears more than once: expected unique names")
        return cls(tuple(shapes))

    def distance(self, points: np.ndarray) -> np.ndarray:
        """(N,) [m] signed distance of each point to the nearest shape (+inf without shapes; NaN stays NaN)."""
        return self.column_distance(_columns(points))

    def column_distance(self, xyz: np.ndarray) -> np.ndarray:
        """The same from the points' coordinate columns xyz (3, N) [m]."""
        d = np.full(xyz.shape[1], np.inf)
        for shape in self.shapes:
            np.minimum(d, shape.column_distance(xyz), out=d)    # NaN propagates: the decision clamps it
        return d


def _columns(points: np.ndarray) -> np.ndarray:
    """(3, N) float64 coordinates: the shapes work on contiguous columns (a (N, 3) @ (3, 3) product through BLAS
    costs ~40 x more on a loaded machine, docs/benchmarks.md)."""
    return np.ascontiguousarray(np.asarray(points, dtype=np.float64).T)
