"""Independent references for the human-side tests: nothing here goes through cobotsafe.human.

- The ISO/TS 15066:2016 Annex A numbers typed in from the standard, in the standard's own units
  (N, N/cm^2, N/mm, kg), for comparing with the data file.
- The posed body mesh built afresh: the URDF's visual meshes read with a small binary-STL reader,
  placed by Pinocchio's updateGeometryPlacements, the body frame written from the URDF's axis
  convention (x forward, y up, z right).
- Region labels of points from the mapping TOML read directly (tomllib), with the split rule
  evaluated from its text.
- An analytic ray-capsule test, a PCD writer and an LZF compressor (liblzf's format), to check the
  camera and the readers.
"""

from __future__ import annotations

import math
import struct
import tomllib
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Dict, List, Tuple

import numpy as np
import pinocchio as pin

from cobotsafe import robots

# ISO/TS 15066:2016 Table A.2 (quasi-static force [N], pressure per sub-area [N/cm^2]) and Table A.3
# (spring constant [N/mm], effective mass [kg]). Transient multipliers: 2 except the head (not applicable).
ISO_TS_15066 = {
    "skull_forehead": (130, {"middle_of_forehead": 130, "temple": 110}, 150, 4.4, False),
    "face": (65, {"masticatory_muscle": 110}, 75, 4.4, False),
    "neck": (150, {"neck_muscle": 140, "seventh_neck_muscle": 210}, 50, 1.2, True),
    "back_shoulders": (210, {"shoulder_joint": 160, "fifth_lumbar_vertebra": 210}, 35, 40, True),
    "chest": (140, {"sternum": 120, "pectoral_muscle": 170}, 25, 40, True),
    "abdomen": (110, {"abdominal_muscle": 140}, 10, 40, True),
    "pelvis": (180, {"pelvic_bone": 210}, 25, 40, True),
    "upper_arm": (150, {"deltoid_muscle": 190, "humerus": 220}, 30, 3, True),
    "lower_arm": (160, {"radial_bone": 190, "forearm_muscle": 180, "arm_nerve": 180}, 40, 2, True),
    "hand": (140, {"forefinger_pad_dominant": 300, "forefinger_pad_non_dominant": 270,
                   "forefinger_end_joint_dominant": 280, "forefinger_end_joint_non_dominant": 220,
                   "thenar_eminence": 200, "palm_dominant": 260, "palm_non_dominant": 260,
                   "back_of_hand_dominant": 200, "back_of_hand_non_dominant": 190}, 75, 0.6, True),
    "thigh": (220, {"thigh_muscle": 250, "kneecap": 220}, 50, 75, True),
    "lower_leg": (130, {"middle_of_shin": 220, "calf_muscle": 210}, 60, 75, True),
}

# The URDF root frame's axes (x forward, y up, z to the right) in the body frame (x forward, y left, z up).
URDF_AXES_IN_BODY = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def human_urdf() -> Path:
    return robots.data_dir() / "human_description" / "robots" / "human.urdf"


def mapping_table() -> dict:
    from importlib import resources

    return tomllib.loads(resources.files("cobotsafe").joinpath("data/human_regions.toml").read_text())


def urdf_visuals() -> List[Tuple[str, str]]:
    """(link, mesh stem) of every <visual> mesh in the URDF XML."""
    out = []
    for link in ET.parse(human_urdf()).getroot().iter("link"):
        for vis in link.iter("visual"):
            mesh = vis.find("geometry/mesh")
            out.append((link.get("name"), Path(mesh.get("filename")).stem))
    return out


def read_stl_triangles(path) -> np.ndarray:
    """(T, 3, 3) triangles of a binary STL file [file units]."""
    raw = Path(path).read_bytes()
    (count,) = struct.unpack_from("<I", raw, 80)
    rec = np.frombuffer(raw, dtype=np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")]),
                        count=count, offset=84)
    return rec["v"].astype(np.float64)


class IndependentBody:
    """The URDF's visual meshes posed in the world with a fresh Pinocchio model."""

    def __init__(self):
        urdf = human_urdf()
        self.model = pin.buildModelFromUrdf(str(urdf))
        self.geom = pin.buildGeomFromUrdf(self.model, str(urdf), pin.GeometryType.VISUAL,
                                          package_dirs=[str(robots.data_share_dir())])
        self.data, self.gdata = self.model.createData(), self.geom.createData()
        self.meshes = []   # (link name, mesh stem, triangles in the geometry frame [m])
        for g in self.geom.geometryObjects:
            tri = read_stl_triangles(g.meshPath) * np.asarray(g.meshScale)
            self.meshes.append((self.model.frames[g.parentFrame].name, Path(g.meshPath).stem, tri))

    def joint_order(self) -> List[str]:
        return list(self.model.names[1:])

    def posed(self, q: np.ndarray, base: np.ndarray):
        """[(link, mesh, world triangles (T, 3, 3))], and {link: world placement 4x4 of the link frame}."""
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        pin.updateGeometryPlacements(self.model, self.data, self.geom, self.gdata)
        to_world = base.copy()
        to_world[:3, :3] = base[:3, :3] @ URDF_AXES_IN_BODY
        out = []
        for i, (link, mesh, tri) in enumerate(self.meshes):
            M = to_world @ self.gdata.oMg[i].homogeneous
            out.append((link, mesh, tri @ M[:3, :3].T + M[:3, 3]))
        frames = {}
        for f in self.model.frames:
            if f.type == pin.FrameType.BODY:
                frames[f.name] = to_world @ self.data.oMf[self.model.getFrameId(f.name)].homogeneous
        return out, frames


def expected_region(table: dict, link: str, mesh: str, local: np.ndarray) -> np.ndarray:
    """Region name per point (N,) from the mapping TOML, for points at link-frame positions `local`."""
    for part in table["part"]:
        if link in part["links"] and part["mesh"] == mesh:
            names = np.full(len(local), part["region"], dtype=object)
            for split in reversed(part.get("split", [])):
                ok = np.ones(len(local), dtype=bool)
                for axis, c in enumerate("xyz"):
                    if f"{c}_min" in split:
                        ok &= local[:, axis] >= split[f"{c}_min"]
                    if f"{c}_max" in split:
                        ok &= local[:, axis] <= split[f"{c}_max"]
                names[ok] = split["region"]
            return names
    raise KeyError((link, mesh))


def segments_distance(p1: np.ndarray, q1: np.ndarray, p2: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """Distance between segments [p1_i, q1_i] (N of them) and one segment [p2, q2] (closest points
    with clamping, Ericson, Real-Time Collision Detection 5.1.9)."""
    d1, d2 = q1 - p1, q2 - p2
    r = p1 - p2
    a = np.einsum("ij,ij->i", d1, d1)
    e = float(d2 @ d2)
    f = r @ d2
    c = np.einsum("ij,ij->i", d1, r)
    if e <= 1e-300:
        s = np.clip(-c / a, 0.0, 1.0)
        t = np.zeros_like(s)
    else:
        b = d1 @ d2
        denom = a * e - b * b
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.where(denom > 1e-300, np.clip((b * f - c * e) / denom, 0.0, 1.0), 0.0)
        t = (b * s + f) / e
        low, high = t < 0.0, t > 1.0
        s = np.where(low, np.clip(-c / a, 0.0, 1.0), np.where(high, np.clip((b - c) / a, 0.0, 1.0), s))
        t = np.clip(t, 0.0, 1.0)
    return np.linalg.norm(p1 + d1 * s[:, None] - (p2 + d2 * t[:, None]), axis=1)


def pinhole_rays(width, height, fx, fy, cx, cy, rotation) -> np.ndarray:
    """World ray directions (H*W, 3) with unit z in the camera frame, through pixel centres."""
    rows = []
    for v in range(height):
        x = (np.arange(width) + 0.5 - cx) / fx
        y = np.full(width, (v + 0.5 - cy) / fy)
        rows.append(np.stack([x, y, np.ones(width)], axis=1))
    return np.concatenate(rows) @ np.asarray(rotation).T


# ---------------------------------------------------------------------------------------------
# PCD writing (with LZF compression) for the reader tests
# ---------------------------------------------------------------------------------------------
def lzf_compress(data: bytes) -> bytes:
    """A greedy LZF compressor (liblzf's format): back references to earlier 3+ byte matches within
    8 KiB, literal runs of up to 32 bytes otherwise."""
    out = bytearray()
    lit = bytearray()
    i, n = 0, len(data)

    def flush():
        while lit:
            chunk = lit[:32]
            out.append(len(chunk) - 1)
            out.extend(chunk)
            del lit[:32]

    table: Dict[bytes, int] = {}
    while i < n:
        key = data[i:i + 3]
        ref = table.get(key) if len(key) == 3 else None
        if len(key) == 3:
            table[key] = i
        if ref is not None and i - ref - 1 < 8192:
            length = 3
            while i + length < n and length < 264 and data[ref + length] == data[i + length]:
                length += 1
            flush()
            off = i - ref - 1
            ln = length - 2
            if ln < 7:
                out.append((ln << 5) | (off >> 8))
            else:
                out.append((7 << 5) | (off >> 8))
                out.append(ln - 7)
            out.append(off & 0xFF)
            i += length
        else:
            lit.append(data[i])
            i += 1
            if len(lit) == 32:
                flush()
    flush()
    return bytes(out)


def write_pcd(path, points: np.ndarray, labels: np.ndarray, mode: str, regions=None, extra_rgb: bool = True):
    """A PCL-style PCD v0.7 file with fields x y z (F 4 or 8) [rgb F 4] label (U 4)."""
    n = len(points)
    fields = [("x", "F", 8), ("y", "F", 8), ("z", "F", 8)]
    if extra_rgb:
        fields.append(("rgb", "F", 4))
    fields.append(("label", "U", 4))
    head = ["# .PCD v0.7 - Point Cloud Data file format"]
    if regions is not None:
        head.append("# cobotsafe_regions " + " ".join(regions))
    head += ["VERSION 0.7", "FIELDS " + " ".join(f[0] for f in fields), "SIZE " + " ".join(str(f[2]) for f in fields),
             "TYPE " + " ".join(f[1] for f in fields), "COUNT " + " ".join("1" for _ in fields), f"WIDTH {n}",
             "HEIGHT 1", "VIEWPOINT 0 0 0 1 0 0 0", f"POINTS {n}", f"DATA {mode}"]
    cols = {"x": points[:, 0], "y": points[:, 1], "z": points[:, 2], "rgb": np.full(n, 0.5), "label": labels}
    header = ("\n".join(head) + "\n").encode("ascii")
    if mode == "ascii":
        lines = []
        for i in range(n):
            vals = []
            for name, t, _ in fields:
                vals.append(repr(float(cols[name][i])) if t == "F" else str(int(cols[name][i])))
            lines.append(" ".join(vals))
        body = ("\n".join(lines) + "\n").encode("ascii")
    else:
        dt = {("F", 8): "<f8", ("F", 4): "<f4", ("U", 4): "<u4"}
        if mode == "binary":
            rec = np.empty(n, dtype=[(name, dt[(t, s)]) for name, t, s in fields])
            for name, _, _ in fields:
                rec[name] = cols[name]
            body = rec.tobytes()
        else:
            raw = b"".join(np.asarray(cols[name], dtype=dt[(t, s)]).tobytes() for name, t, s in fields)
            comp = lzf_compress(raw)
            body = struct.pack("<II", len(comp), len(raw)) + comp
    Path(path).write_bytes(header + body)


def segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    s = np.clip(((p - a) @ ab) / max(float(ab @ ab), 1e-300), 0.0, 1.0)
    return np.linalg.norm(p - (a + s[:, None] * ab), axis=1)


def rot_about(axis, angle) -> np.ndarray:
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def point_triangle_distance(p: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """Exact (float64) distance from points p (M, 3) to triangles tri (M, 3, 3), pairwise: the distance to
    the plane where the projection falls inside the triangle, else the nearest edge."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    n = np.cross(b - a, c - a)
    nn = np.einsum("ij,ij->i", n, n)

    def seg(p, u, v):
        uv = v - u
        L2 = np.einsum("ij,ij->i", uv, uv)
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.where(L2 > 0, np.clip(np.einsum("ij,ij->i", p - u, uv) / L2, 0.0, 1.0), 0.0)
        return np.linalg.norm(p - (u + s[:, None] * uv), axis=1)

    edges = np.minimum(np.minimum(seg(p, a, b), seg(p, b, c)), seg(p, c, a))
    with np.errstate(divide="ignore", invalid="ignore"):
        h = np.einsum("ij,ij->i", p - a, n) / nn
    q = p - h[:, None] * n
    inside = nn > 0
    for u, v in ((a, b), (b, c), (c, a)):
        inside &= np.einsum("ij,ij->i", np.cross(v - u, q - u), n) >= 0
    plane = np.abs(h) * np.sqrt(nn)
    return np.where(inside, plane, edges)


def distance_to_mesh(points: np.ndarray, tri: np.ndarray, k: int = 48) -> np.ndarray:
    """Exact distance from each point to the triangle soup `tri` (T, 3, 3): over the k triangles with the
    nearest centroids, then over every triangle for any point not found on one of them (< 1e-12 m)."""
    from scipy.spatial import cKDTree

    cent = tri.mean(axis=1)
    k = min(k, len(tri))
    _, idx = cKDTree(cent).query(points, k=k)
    idx = idx.reshape(len(points), k)
    d = point_triangle_distance(np.repeat(points, k, axis=0), tri[idx.ravel()]).reshape(len(points), k).min(axis=1)
    for i in np.flatnonzero(d > 1e-12):
        d[i] = point_triangle_distance(np.broadcast_to(points[i], (len(tri), 3)), tri).min()
    return d
