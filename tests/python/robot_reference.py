"""Independent references for the robot tests: nothing here goes through cobotsafe.Robot.

- `Independent`: the profile's URDF loaded afresh with Pinocchio (its locked joints reduced away), each
  segment endpoint added as a Pinocchio frame by SE3 composition of the profile's frame and offset;
  endpoint Jacobians come from Pinocchio's getFrameJacobian (LOCAL_WORLD_ALIGNED), B from crba and
  B^-1 from numpy.linalg.inv.
- URDF facts read with ElementTree straight from the XML (link masses, joint tree, limits).
- A binary/ASCII STL reader (for checking the collision vertices Pinocchio/coal loaded).
- `brute_force_delta`: the combined SSM + PFL criterion of docs/design.md §1-2 evaluated from its
  definition on a dense grid over s, point by point, with the Independent model's kinematics.
"""

from __future__ import annotations

import struct
import tomllib
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, List, Sequence, Tuple

import numpy as np
import pinocchio as pin

from cobotsafe import robots


@dataclass
class Independent:
    name: str
    profile: dict
    urdf: Path
    model: object
    data: object
    fa: List[int]           # frame id of endpoint a, per segment
    fb: List[int]
    radius: np.ndarray

    @classmethod
    def load(cls, name: str, payloads: Sequence[dict] = ()) -> "Independent":
        with robots.profile_path(name).open("rb") as fh:
            profile = tomllib.load(fh)
        urdf = robots.urdf_path(profile)
        full = pin.buildModelFromUrdf(str(urdf))
        q0 = pin.neutral(full)
        ids = []
        for jname, value in profile.get("locked", {}).items():
            jid = full.getJointId(jname)
            q0[full.joints[jid].idx_q] = value
            ids.append(jid)
        model = pin.buildReducedModel(full, ids, q0)
        for p in payloads:
            fid = model.getFrameId(p["frame"])
            I = np.asarray(p["inertia"], dtype=float)
            inertia = pin.Inertia(p["mass"], np.asarray(p["com"], dtype=float), I)
            frame = model.frames[fid]
            model.appendBodyToJoint(frame.parentJoint, inertia, frame.placement)
        fa, fb, radius = [], [], []
        for k, seg in enumerate(profile["segment"]):
            fid = model.getFrameId(seg["frame"])
            frame = model.frames[fid]
            for tag, out in (("a", fa), ("b", fb)):
                placement = frame.placement * pin.SE3(np.eye(3), np.asarray(seg[tag], dtype=float))
                out.append(model.addFrame(pin.Frame(f"ref/{k}/{tag}", frame.parentJoint, fid, placement,
                                                    pin.FrameType.OP_FRAME)))
            radius.append(seg["radius"])
        return cls(name=name, profile=profile, urdf=urdf, model=model, data=model.createData(), fa=fa, fb=fb,
                   radius=np.array(radius))

    def kinematics(self, q: np.ndarray):
        """Endpoints a, b (L,3), Jacobians Ja, Jb (L,3,nv), B (nv,nv) at q."""
        m, d = self.model, self.data
        pin.computeJointJacobians(m, d, q)
        pin.updateFramePlacements(m, d)
        a = np.array([d.oMf[f].translation for f in self.fa])
        b = np.array([d.oMf[f].translation for f in self.fb])
        Ja = np.array([pin.getFrameJacobian(m, d, f, pin.LOCAL_WORLD_ALIGNED)[:3] for f in self.fa])
        Jb = np.array([pin.getFrameJacobian(m, d, f, pin.LOCAL_WORLD_ALIGNED)[:3] for f in self.fb])
        M = pin.crba(m, d, q)
        B = np.triu(M) + np.triu(M, 1).T
        return a, b, Ja, Jb, B

    def point_jacobian(self, q: np.ndarray, k: int, s: float) -> Tuple[np.ndarray, np.ndarray]:
        """Position and Jacobian (3, nv) of axis point s of segment k, through a new Pinocchio frame."""
        seg = self.profile["segment"][k]
        m = self.model.copy()
        fid = m.getFrameId(seg["frame"])
        frame = m.frames[fid]
        local = (1.0 - s) * np.asarray(seg["a"], dtype=float) + s * np.asarray(seg["b"], dtype=float)
        new = m.addFrame(pin.Frame("ref/point", frame.parentJoint, fid, frame.placement * pin.SE3(np.eye(3), local),
                                   pin.FrameType.OP_FRAME))
        d = m.createData()
        pin.computeJointJacobians(m, d, q)
        pin.updateFramePlacements(m, d)
        return d.oMf[new].translation.copy(), pin.getFrameJacobian(m, d, new, pin.LOCAL_WORLD_ALIGNED)[:3]


# ---------------------------------------------------------------------------------------------
# URDF facts from the XML
# ---------------------------------------------------------------------------------------------
def urdf_tree(urdf: Path):
    root = ET.parse(urdf).getroot()
    masses = {}
    for link in root.findall("link"):
        m = link.find("inertial/mass")
        masses[link.get("name")] = float(m.get("value")) if m is not None else 0.0
    joints = {}
    for j in root.findall("joint"):
        limit = j.find("limit")
        joints[j.get("name")] = {
            "type": j.get("type"), "parent": j.find("parent").get("link"), "child": j.find("child").get("link"),
            "lower": float(limit.get("lower", "nan")) if limit is not None else None,
            "upper": float(limit.get("upper", "nan")) if limit is not None else None,
            "velocity": float(limit.get("velocity", "nan")) if limit is not None else None,
        }
    return masses, joints


def subtree_mass(urdf: Path, joint_name: str) -> float:
    """Mass [kg] of every link at or below the child link of `joint_name`, from the XML."""
    masses, joints = urdf_tree(urdf)
    children: Dict[str, List[str]] = {}
    for j in joints.values():
        children.setdefault(j["parent"], []).append(j["child"])
    stack, total = [joints[joint_name]["child"]], 0.0
    while stack:
        link = stack.pop()
        total += masses.get(link, 0.0)
        stack.extend(children.get(link, []))
    return total


# ---------------------------------------------------------------------------------------------
# STL
# ---------------------------------------------------------------------------------------------
def read_stl_vertices(path: Path) -> np.ndarray:
    """Unique vertices (n, 3) of an STL file (binary or ASCII)."""
    raw = Path(path).read_bytes()
    if raw[:5] == b"solid" and b"facet" in raw[:400]:
        verts = [list(map(float, line.split()[1:4])) for line in raw.decode(errors="replace").splitlines()
                 if line.strip().startswith("vertex")]
        pts = np.array(verts)
    else:
        (count,) = struct.unpack_from("<I", raw, 80)
        rec = np.frombuffer(raw, dtype=np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")]),
                            count=count, offset=84)
        pts = rec["v"].reshape(-1, 3).astype(np.float64)
    return np.unique(pts, axis=0)


# ---------------------------------------------------------------------------------------------
# Brute force criterion (docs/design.md §1-2) on the Independent model
# ---------------------------------------------------------------------------------------------
def brute_force_delta(ind: Independent, q, dq, points, c, *, stop_time=0.5, min_distance=0.05,
                      criterion="mixed", inv_human_mass=0.0, grid=2001, constant_mass=None, segments=None,
                      model="two_body", reaction_time=0.0, stiffness=None, braking_time=None):
    """(delta, segment, point) from the definition, sampled at `grid` values of s per segment.

    Sampling can only miss the true minimum from above, so a correct kernel is at or below this,
    and close to it for a fine grid. constant_mass: (L,) [kg] replaces J_s B^-1 J_s^T by I/m_R
    (the ISO/TS 15066 rough model); segments: only these segment indices.
    model (docs/design.md §11): "two_body" (paper eq. 2); "energy" (torque-off after reaction_time: each
    pair's PFL speed is c v(s) / sqrt(dq^T B dq + V^2 min(k t_r^2, 4 m_H)), V the fastest axis point; in the zone
    delta <= c / sqrt(...)); "brake" (after reaction_time the drive stops in delta * braking_time: per s,
    delta <= d/(T v) + c / (sqrt(k) vmax (t_r + delta T_b / 2)), solved as a quadratic; vmax the segment's).
    stiffness: (N,) or scalar [N/m].
    """
    a, b, Ja, Jb, B = ind.kinematics(np.asarray(q, dtype=float))
    dq = np.asarray(dq, dtype=float)
    if model != "two_body":
        A = path_acceleration_fd(ind, q, dq)
        return _impact_brute_force(a, b, Ja, Jb, B, ind.radius, dq, points, c, stop_time, min_distance,
                                   criterion, inv_human_mass, grid, segments, model, reaction_time, stiffness,
                                   braking_time, A)
    Binv = np.linalg.inv(B)
    points = np.asarray(points, dtype=float)
    c = np.broadcast_to(np.asarray(c, dtype=float), (len(points),))
    h = np.broadcast_to(np.asarray(inv_human_mass, dtype=float), (len(points),))
    s = np.linspace(0.0, 1.0, grid)
    best = (np.inf, -1, -1)
    for k in range(len(a)) if segments is None else segments:
        Js = (1.0 - s)[:, None, None] * Ja[k] + s[:, None, None] * Jb[k]      # (S, 3, nv)
        r = a[k] + s[:, None] * (b[k] - a[k])                                     # (S, 3)
        v = Js @ dq                                                               # (S, 3)
        if constant_mass is None:
            M = Js @ Binv @ Js.transpose(0, 2, 1)                                 # (S, 3, 3)
        else:
            M = np.broadcast_to(np.eye(3) / constant_mass[k], (grid, 3, 3))
        vmax = np.max(np.linalg.norm(v, axis=1))
        # a body moved by fewer than 3 joints has rank-deficient M(s): lambda_min is 0 up to rounding
        mu = max(float(np.min(np.linalg.eigvalsh(M)[:, 0])), 0.0)
        for i0 in range(0, len(points), 64):
            p = points[i0:i0 + 64]
            w = p[:, None, :] - r[None]                                           # (n, S, 3)
            D = np.linalg.norm(w, axis=2)
            n = w / D[..., None]
            vn = np.einsum("nsj,sj->ns", n, v)
            mR = np.einsum("nsi,sij,nsj->ns", n, M, n)
            dist = D - ind.radius[k]
            cc, hh = c[i0:i0 + 64, None], h[i0:i0 + 64, None]
            with np.errstate(divide="ignore", invalid="ignore"):
                if criterion == "ssm":
                    ratio = np.where(vn > 0, dist / stop_time / vn, np.inf)
                    pair = ratio.min(axis=1)
                    pair = np.where(dist.min(axis=1) <= 0.0, 0.0, pair)
                else:
                    ratio = np.where(vn > 0, (dist / stop_time + cc * np.sqrt(np.maximum(mR, 0.0) + hh)) / vn, np.inf)
                    pair = ratio.min(axis=1)
                    pfl = (cc[:, 0] * np.sqrt(mu + hh[:, 0]) / vmax) if vmax > 0 else np.full(len(p), np.inf)
                    pair = np.where(dist.min(axis=1) < min_distance, pfl, pair)
            assert not np.isnan(pair).any()
            j = int(np.argmin(pair))
            if pair[j] < best[0]:
                best = (float(pair[j]), k, i0 + j)
    if best[0] >= 1.0:
        return 1.0, -1, -1
    return best


def path_acceleration_fd(ind: Independent, q, dq, eps: float = 1e-6) -> np.ndarray:
    """(L,) [m/s^2] max(|d va/dl|, |d vb/dl|) along the path q + l dq, by central differences of the endpoint
    velocities J(q) dq (no acceleration routine)."""
    q, dq = np.asarray(q, dtype=float), np.asarray(dq, dtype=float)
    _, _, Ja1, Jb1, _ = ind.kinematics(q + eps * dq)
    _, _, Ja0, Jb0, _ = ind.kinematics(q - eps * dq)
    da = np.linalg.norm((Ja1 - Ja0) @ dq, axis=1) / (2 * eps)
    db = np.linalg.norm((Jb1 - Jb0) @ dq, axis=1) / (2 * eps)
    return np.maximum(da, db)


def _impact_brute_force(a, b, Ja, Jb, B, radius, dq, points, c, stop_time, min_distance, criterion,
                        inv_human_mass, grid, segments, model, t_r, stiffness, braking_time, A):
    points = np.asarray(points, dtype=float)
    N = len(points)
    c = np.broadcast_to(np.asarray(c, dtype=float), (N,))
    h = np.broadcast_to(np.asarray(inv_human_mass, dtype=float), (N,))
    k_spring = np.broadcast_to(np.asarray(1.0 if stiffness is None else stiffness, dtype=float), (N,))
    s = np.linspace(0.0, 1.0, grid)
    vmax_all = np.maximum(np.linalg.norm(Ja @ dq, axis=1), np.linalg.norm(Jb @ dq, axis=1))
    V = float(np.max(vmax_all + (0.5 * A * t_r if t_r > 0 else 0.0)))
    push = k_spring * t_r ** 2
    with np.errstate(divide="ignore"):
        push = np.where(h > 0, np.minimum(push, 4.0 / np.where(h > 0, h, 1.0)), push)
    W = float(dq @ B @ dq) + V * V * push
    c_energy = c / np.sqrt(W)                         # (N,)
    C = c / np.sqrt(k_spring)                         # (N,) [m] F/k
    best = (np.inf, -1, -1)
    for k in range(len(a)) if segments is None else segments:
        Js = (1.0 - s)[:, None, None] * Ja[k] + s[:, None, None] * Jb[k]
        r = a[k] + s[:, None] * (b[k] - a[k])
        v = Js @ dq
        vmax = float(np.max(np.linalg.norm(v, axis=1)))
        if vmax == 0.0:
            continue

        def brake(e, CC):
            """largest x with (x - e) tau (vmax + A tau / 2) <= CC, tau = t_r + x T_b / 2 (bisection, elementwise)"""
            e, CC = np.broadcast_arrays(np.asarray(e, dtype=float), np.asarray(CC, dtype=float))

            def lhs(x):
                tau = t_r + x * braking_time / 2.0
                return (x - e) * tau * (vmax + A[k] * tau / 2.0)

            lo, hi = e.copy(), e + 1.0
            while np.any(lhs(hi) <= CC):
                hi = np.where(lhs(hi) <= CC, e + 2.0 * (hi - e), hi)
            for _ in range(56):   # the bracket starts at most 1 wide: 2^-56 relative
                mid = 0.5 * (lo + hi)
                ok = lhs(mid) <= CC
                lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
            return lo

        if criterion == "pfl":
            cc = c_energy if model == "energy" else brake(0.0, C)
            pair = np.full(N, float(np.min(cc)))
        else:
            w = points[:, None, :] - r[None]
            D = np.linalg.norm(w, axis=2)
            vn = np.einsum("nsj,sj->ns", w / D[..., None], v)
            dist = D - radius[k]
            with np.errstate(divide="ignore", invalid="ignore"):
                e = np.where(vn > 0, dist / stop_time / vn, np.inf)          # (N, S) the SSM ratio
                if model == "energy":
                    pair = e.min(axis=1) + c_energy
                    zone = c_energy
                else:
                    pair = np.where(np.isfinite(e), brake(np.where(np.isfinite(e), e, 0.0), C[:, None]),
                                    np.inf).min(axis=1)
                    zone = brake(0.0, C)
            pair = np.where(dist.min(axis=1) < min_distance, zone, pair)
        j = int(np.argmin(pair))
        if pair[j] < best[0]:
            best = (float(pair[j]), k, j)
    if best[0] >= 1.0:
        return 1.0, -1, -1
    return best
