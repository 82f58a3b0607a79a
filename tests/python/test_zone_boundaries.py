"""The kernel's zones at their exact boundaries (docs/design.md §7, "Zone boundaries"), through the Python API.

Points on the axis, at both endpoints, on the capsule surface and at d_min from it, each also moved by one ulp of
every coordinate inward and outward, are placed by their exact distance (rational arithmetic on the doubles the
kernel is given, independent of it): every point on or inside the capsule must get delta 0 under ssm, and every
point within d_min (inside included, ties included) no more than the pure-PFL value under mixed. A translating
link (every mass block I/m) makes that value exact: c sqrt(1/m + 1/m_H) / |v|. make test runs this file on
every SIMD path the CPU has (COBOTSAFE_SIMD).
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest

import cobotsafe as cs
from paper_model import scale_two_body  # noqa: E402


def exact_distance2(a, b, p) -> Fraction:
    """Squared distance from p to the segment [a, b], exactly, for the doubles given."""
    a, b, p = ([Fraction(float(x)) for x in v] for v in (a, b, p))
    rba = [bi - ai for ai, bi in zip(a, b)]
    r = [pi - ai for ai, pi in zip(a, p)]
    bb = sum(x * x for x in rba)
    t = min(max(sum(x * y for x, y in zip(r, rba)) / bb, Fraction(0)), Fraction(1)) if bb else Fraction(0)
    return sum((ri - t * bi) ** 2 for ri, bi in zip(r, rba))


def nudged(p: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """p moved by one ulp in every coordinate toward the sign of `direction`."""
    return np.nextafter(p, np.where(direction > 0, np.inf, np.where(direction < 0, -np.inf, p)))


def perpendicular(axis: np.ndarray, rng) -> np.ndarray:
    while True:
        d = rng.normal(size=3)
        if np.dot(axis, axis) > 0:
            d = d - np.dot(d, axis) / np.dot(axis, axis) * axis
        if np.linalg.norm(d) > 0.1:
            return d / np.linalg.norm(d)


def boundary_case(seed: int):
    rng = np.random.default_rng(seed)
    scale = (0.3, 3.0, 20.0)[seed % 3]
    a = rng.uniform(-scale, scale, 3)
    r_ba = np.zeros(3) if seed % 7 == 0 else rng.normal(size=3) / np.sqrt(3) * rng.uniform(0.01, 1.0)
    b = a + r_ba
    rho = 0.0 if seed % 2 == 0 else rng.uniform(0.01, 0.11)
    d_min = (0.0, 0.05, rng.uniform(0.0, 0.15))[seed % 3]
    mass = rng.uniform(0.5, 20.0)
    v = rng.normal(size=3)
    v *= rng.uniform(0.3, 2.3) / np.linalg.norm(v)
    block = np.eye(3)[None] / mass
    seg = cs.Segments(a=[a], b=[b], va=[v], vb=[v], maa=block, mab=block, mbb=block, radius=[rho])
    along = r_ba / np.linalg.norm(r_ba) if r_ba.any() else rng.normal(size=3)
    along = along / np.linalg.norm(along)
    base = [(a, -along), (b, along)]
    base += [(a + t * r_ba, perpendicular(r_ba, rng)) for t in (0.25, 0.5, 0.75)]
    for gap in (rho, rho + d_min):
        for t in (0.0, 0.4, 1.0):
            n = perpendicular(r_ba, rng)
            base.append((a + t * r_ba + gap * n, n))
        base += [(b + gap * along, along), (a - gap * along, -along)]
    points = np.array([q for p, out in base for q in (p, nudged(p, out), nudged(p, -out))])
    c = rng.uniform(0.2, 1.2, len(points))
    h = np.where(rng.uniform(size=len(points)) < 0.5, 0.0, rng.uniform(0.0, 0.5, len(points)))
    return seg, (a, b, rho, d_min, mass, v), points, c, h


@pytest.mark.parametrize("prune", [True, False])
def test_undecidable_points_go_to_the_stricter_zone(prune):
    counted = {"contact": 0, "zone": 0, "outside": 0}
    for seed in range(60):
        seg, (a, b, rho, d_min, mass, v), points, c, h = boundary_case(seed)
        d2 = [exact_distance2(a, b, p) for p in points]
        rho_f, zone_f = Fraction(float(rho)), Fraction(float(rho)) + Fraction(float(d_min))
        speed = float(np.linalg.norm(v))
        ssm = scale_two_body(seg, points, c, stop_time=0.5, min_distance=d_min, criterion="ssm", inv_human_mass=h,
                       per_point=True, prune=prune)
        mixed = scale_two_body(seg, points, c, stop_time=0.5, min_distance=d_min, criterion="mixed", inv_human_mass=h,
                         per_point=True, prune=prune)
        for i, dist2 in enumerate(d2):
            where = f"seed {seed} point {i} {points[i].tolist()} (rho {rho}, d_min {d_min})"
            if dist2 <= rho_f * rho_f:
                assert ssm.point_delta[i] == 0.0, f"{where}: on or inside the capsule, ssm"
                counted["contact"] += 1
            elif dist2 > (rho_f * (1 + Fraction(1, 10**12)) + Fraction(1, 10**12)) ** 2:
                assert ssm.point_delta[i] > 0.0, f"{where}: outside the capsule, ssm"
                counted["outside"] += 1
            if dist2 <= zone_f * zone_f:
                pure_pfl = c[i] * np.sqrt(1.0 / mass + h[i]) / speed
                assert mixed.point_delta[i] <= min(1.0, pure_pfl * (1 + 1e-12)), \
                    f"{where}: within d_min, mixed {mixed.point_delta[i]} above pure PFL {pure_pfl}"
                counted["zone"] += 1
    assert counted["contact"] > 300 and counted["zone"] > 600 and counted["outside"] > 200, counted


def test_the_simd_path_is_the_one_asked_for(monkeypatch):
    """The path that runs is COBOTSAFE_SIMD's when the CPU has it (make test runs every one the CPU has)."""
    import os
    asked = os.environ.get("COBOTSAFE_SIMD", "auto")
    available = cs.available_simd_paths()
    if asked in ("", "auto"):
        assert cs.simd_path() == cs.best_simd_path()
    elif asked in available:
        assert cs.simd_path() == asked
    else:
        assert cs.simd_path() in available
        pytest.skip(f"COBOTSAFE_SIMD={asked}: not on this CPU (it has {', '.join(available)})")
