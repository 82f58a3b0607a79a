"""Clamped or free (docs/design.md §16): the cell's shapes against dense references, the decision's cases, and the
decision against a brute-force reference and a simulation of the pushes it claims to exclude, on seeded scenes."""

from __future__ import annotations

import numpy as np
import pytest

from cobotsafe.cell_geometry import Box, CellGeometry, Plane, rotation
from cobotsafe.clamping import MARGIN, THICKNESS, ClampingModel

REGIONS = tuple(THICKNESS)
HAND = REGIONS.index("hand")
LOWER_ARM = REGIONS.index("lower_arm")


def box(center, size, rpy=(0.0, 0.0, 0.0), name="box"):
    return Box(name, np.array(center, float), np.array(size, float), rotation(np.array(rpy, float)))


def plane(point, normal, name="plane"):
    n = np.array(normal, float)
    return Plane(name, np.array(point, float), n / np.linalg.norm(n))


def model(*shapes, bodies=(0,), pinch=()):
    return ClampingModel(CellGeometry(tuple(shapes)), REGIONS, np.array(bodies), pinch_segments=pinch)


def decide(m, points, labels, e, a, b, va, vb, radius, horizon):
    points = np.asarray(points, float)
    labels = np.asarray(labels)
    return m.decide(points, m.slack(points, labels), m.reach(labels), e, np.asarray(a, float), np.asarray(b, float),
                    np.asarray(va, float), np.asarray(vb, float), np.asarray(radius, float), horizon)


# ---------------------------------------------------------------------------------------------
# shapes: closed forms against dense sampling of their surfaces
# ---------------------------------------------------------------------------------------------
def box_surface_samples(b: Box, per_edge: int) -> np.ndarray:
    """Points on the six faces of b on a per_edge x per_edge grid each (base frame)."""
    u = np.linspace(-0.5, 0.5, per_edge)
    out = []
    for axis in range(3):
        i, j = [k for k in range(3) if k != axis]
        for side in (-0.5, 0.5):
            g = np.zeros((per_edge * per_edge, 3))
            g[:, i], g[:, j] = np.repeat(u, per_edge), np.tile(u, per_edge)
            g[:, axis] = side
            out.append(g * b.size)
    return np.concatenate(out) @ b.rotation.T + b.center


def test_box_signed_distance_matches_dense_sampling(rng=np.random.default_rng(24)):
    for _ in range(20):
        b = box(rng.uniform(-1, 1, 3), rng.uniform(0.05, 0.8, 3), rng.uniform(-np.pi, np.pi, 3))
        surface = box_surface_samples(b, 50)
        spacing = float(b.size.max()) / 49
        p = b.center + rng.uniform(-1, 1, (150, 3)) * (b.size.max() + 0.3)
        d = b.distance(p)
        sampled = np.min(np.linalg.norm(p[:, None, :] - surface[None], axis=2), axis=1)
        local = (p - b.center) @ b.rotation
        inside = np.all(np.abs(local) <= b.size / 2, axis=1)
        assert np.array_equal(d < 0, inside)                          # the sign: inside the solid
        np.testing.assert_allclose(np.abs(d), sampled, atol=spacing)   # the magnitude: to the sampled surface
        assert np.all(np.abs(d) <= sampled + 1e-12)                    # never beyond a point of the surface


def test_plane_signed_distance_matches_dense_sampling(rng=np.random.default_rng(25)):
    pl = plane(rng.uniform(-1, 1, 3), rng.normal(size=3))
    e1 = np.cross(pl.normal, [1.0, 0.0, 0.0] if abs(pl.normal[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(pl.normal, e1)
    u = np.linspace(-3, 3, 151)
    patch = pl.point + u[:, None, None] * e1 + u[None, :, None] * e2
    p = pl.point + rng.uniform(-1, 1, (200, 3))
    sampled = np.min(np.linalg.norm(p[:, None, :] - patch.reshape(-1, 3)[None], axis=2), axis=1)
    d = pl.distance(p)
    np.testing.assert_allclose(np.abs(d), sampled, atol=0.03)   # patch spacing 0.04 m
    side = (p - pl.point) @ pl.normal
    assert np.array_equal(d < 0, side < 0)


def test_mesh_distance_equals_the_closed_form_box(tmp_path, rng=np.random.default_rng(26)):
    """A box as an STL mesh read and queried by Open3D against the closed form: two independent computations."""
    o3d = pytest.importorskip("open3d")
    size, center, rpy = np.array([0.6, 0.4, 0.1]), np.array([0.5, -0.2, 0.3]), np.array([0.1, -0.2, 0.7])
    cube = o3d.geometry.TriangleMesh.create_box(*size).translate(-size / 2)     # centred on the origin
    cube.compute_triangle_normals()
    assert o3d.io.write_triangle_mesh(str(tmp_path / "box.stl"), cube)
    geo = CellGeometry.parse({"mesh": [{"name": "m", "file": "box.stl", "position": center.tolist(),
                                         "rpy": rpy.tolist()}]}, base=tmp_path)
    mesh = geo.shapes[0]
    assert mesh.kind == "mesh" and mesh.watertight
    p = center + rng.uniform(-0.8, 0.8, (2000, 3))
    np.testing.assert_allclose(mesh.distance(p), box(center, size, rpy).distance(p), atol=2e-6)


def test_an_open_mesh_is_a_surface(tmp_path):
    o3d = pytest.importorskip("open3d")
    sheet = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]),
                                      o3d.utility.Vector3iVector([[0, 1, 2], [0, 2, 3]]))
    sheet.compute_triangle_normals()
    assert o3d.io.write_triangle_mesh(str(tmp_path / "sheet.stl"), sheet)
    mesh = CellGeometry.parse({"mesh": [{"file": str(tmp_path / "sheet.stl")}]}).shapes[0]
    assert not mesh.watertight
    np.testing.assert_allclose(mesh.distance(np.array([[0.5, 0.5, 0.2], [0.5, 0.5, -0.3]])), [0.2, 0.3], atol=1e-6)


# ---------------------------------------------------------------------------------------------
# the decision's cases (a tool capsule descending at 0.5 m/s; a hand's reach: 0.10 m thickness + 0.05 m margin)
# ---------------------------------------------------------------------------------------------
TOOL = dict(a=[[0.0, 0.0, 0.40]], b=[[0.0, 0.0, 0.20]], va=[[0.0, 0.0, -0.5]], vb=[[0.0, 0.0, -0.5]], radius=[0.04])
HORIZON = 0.4      # [s]
E = 0.05           # [m] human allowance


def hand_points(z0: float) -> np.ndarray:
    """A 10 x 10 cm hand's top surface at height z0 + 0.03 (a hand 3 cm thick resting at z0)."""
    g = np.linspace(-0.05, 0.05, 11)
    xy = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    return np.column_stack([xy, np.full(len(xy), z0 + 0.03)])


def test_a_hand_on_a_table_under_a_descending_tool_is_clamped():
    table = box([0.0, 0.0, -0.025], [1.2, 0.8, 0.05], name="table")      # top face at z = 0
    p = hand_points(0.0)
    assert decide(model(table), p, np.full(len(p), HAND), E, **TOOL, horizon=HORIZON).all()


def test_the_same_hand_in_free_air_is_free():
    table = box([0.0, 0.0, -0.025], [1.2, 0.8, 0.05], name="table")
    p = hand_points(0.0)
    lifted = p.copy()
    # lifted above the reach: thickness + margin + allowance + how far the tool may carry it (0.5 m/s x 0.4 s)
    lifted[:, 2] += THICKNESS["hand"] + MARGIN + E + 0.5 * HORIZON + 0.01
    labels = np.full(len(p), HAND)
    assert not decide(model(table), lifted, labels, E, **TOOL, horizon=HORIZON).any()
    assert not decide(model(), p, labels, E, **TOOL, horizon=HORIZON).any()      # no shapes at all


def test_a_wall_behind_an_arm_is_clamped():
    wall = plane([0.6, 0.0, 0.0], [-1.0, 0.0, 0.0], name="wall")         # rigid beyond x = 0.6
    arm = np.column_stack([np.full(20, 0.6 - 0.10), np.linspace(-0.2, 0.2, 20), np.zeros(20)])   # 10 cm in front
    seg = dict(a=[[0.0, -0.2, 0.0]], b=[[0.0, 0.2, 0.0]], va=[[0.4, 0.0, 0.0]], vb=[[0.4, 0.0, 0.0]], radius=[0.05])
    labels = np.full(len(arm), LOWER_ARM)
    assert decide(model(wall), arm, labels, E, **seg, horizon=HORIZON).all()
    # the same arm with the wall 1.5 m further: free
    far = plane([2.1, 0.0, 0.0], [-1.0, 0.0, 0.0], name="wall")
    assert not decide(model(far), arm, labels, E, **seg, horizon=HORIZON).any()


def test_a_surface_just_beyond_reach_is_free_and_a_tie_clamps():
    labels = np.array([HAND])
    carry = 0.5 * HORIZON       # the tool's speed x the horizon
    reach = THICKNESS["hand"] + MARGIN + E + carry
    for gap, clamped in ((reach + 1e-6, False), (reach, True), (reach - 1e-6, True)):
        p = np.array([[0.0, 0.0, 0.10]])
        floor = plane([0.0, 0.0, 0.10 - gap], [0.0, 0.0, 1.0])
        got = decide(model(floor), p, labels, E, **TOOL, horizon=HORIZON)
        assert got[0] == clamped, (gap, reach)
    # no segment can reach the point: nothing carries it, the reach alone decides
    p = np.array([[3.0, 0.0, 0.10]])
    floor = plane([0.0, 0.0, 0.10 - (THICKNESS["hand"] + MARGIN + E) - 1e-6], [0.0, 0.0, 1.0])
    assert not decide(model(floor), p, labels, E, **TOOL, horizon=HORIZON)[0]


def test_unsure_is_clamped():
    m = model(box([0.0, 0.0, 0.0], [0.2, 0.2, 0.2]))
    p = np.array([[0.0, 0.0, 0.05], [2.0, 2.0, 2.0]])                  # inside the box; far away
    d = m.surface_distance(p)
    assert d[0] < 0 and d[1] > 1
    lab = np.array([HAND, HAND])
    r = m.reach(lab)
    args = [np.asarray(TOOL[k], float) for k in ("a", "b", "va", "vb", "radius")]
    assert list(m.decide(p, d - r, r, E, *args, HORIZON)) == [True, False]
    d[1] = np.nan                                                       # a distance that cannot be computed
    assert list(m.decide(p, d - r, r, E, *args, HORIZON)) == [True, True]
    d[1] = 5.0
    r_nan = r.copy()
    r_nan[1] = np.nan                                                   # a reach that cannot be computed
    assert m.decide(p, d - r_nan, r_nan, E, *args, HORIZON)[1]
    assert m.decide(p, d - r, r, np.nan, *args, HORIZON).all()          # NaN allowance
    assert m.decide(p, d - r, r, E, *args, np.nan).all()                # NaN horizon
    assert m.decide(p, d - r, r, E, *args, -0.1).all()                  # a negative horizon or allowance
    assert m.decide(p, d - r, r, -0.01, *args, HORIZON).all()
    bad = [x.copy() for x in args]
    bad[2][0, 1] = np.nan                                               # a NaN velocity
    assert m.decide(p, d - r, r, E, *bad, HORIZON).all()


def test_a_point_between_two_links_is_clamped_and_one_link_alone_is_not():
    # two parallel links 0.3 m apart along x, a hand point midway; link 1 closes on link 0 at 0.3 m/s
    a = [[0.0, -0.3, 0.0], [0.3, -0.3, 0.0]]
    b = [[0.0, 0.3, 0.0], [0.3, 0.3, 0.0]]
    still, closing = [[0.0, 0.0, 0.0]] * 2, [[0.0, 0.0, 0.0], [-0.3, 0.0, 0.0]]
    p = np.array([[0.15, 0.0, 0.0]])
    lab = np.array([HAND])
    radius = [0.03, 0.03]
    assert decide(model(bodies=(0, 1)), p, lab, 0.0, a, b, closing, closing, radius, 0.5)[0]
    # one rigid body (two capsules of one link): nothing closes on the point
    assert not decide(model(bodies=(0, 0)), p, lab, 0.0, a, b, closing, closing, radius, 0.5)[0]
    # two still bodies: nothing touches the point
    assert not decide(model(bodies=(0, 1)), p, lab, 0.0, a, b, still, still, radius, 0.5)[0]
    # a point on link 0, link 1's surface 0.25 m away, beyond the hand's reach (0.10 + 0.05 m): free; a gripper's
    # jaws pinch on their own
    touched = np.array([[0.02, 0.0, 0.0]])
    assert not decide(model(bodies=(0, 1)), touched, lab, 0.0, a, b, still, still, radius, 0.5)[0]
    assert decide(model(bodies=(0, 1), pinch=(0,)), touched, lab, 0.0, a, b, still, still, radius, 0.5)[0]
    # ... and with link 1 within the reach of it (0.15 m from the point's surface): clamped
    near = [[0.0, -0.3, 0.0], [0.2, -0.3, 0.0]], [[0.0, 0.3, 0.0], [0.2, 0.3, 0.0]]
    assert decide(model(bodies=(0, 1)), touched, lab, 0.0, *near, still, still, radius, 0.5)[0]


# ---------------------------------------------------------------------------------------------
# random scenes: the decision against a brute-force reference, and against simulated pushes
# ---------------------------------------------------------------------------------------------
def random_scene(rng, n=300, hugging=0.0):
    """A random cell: up to two boxes and a floor, 1-4 segments on up to three bodies, n labelled points (a share
    `hugging` of them 0-15 cm from a capsule's surface, most of the rest near the segments)."""
    shapes = [box(rng.uniform(-0.6, 0.6, 3), rng.uniform(0.05, 0.6, 3), rng.uniform(-np.pi, np.pi, 3), name=f"b{i}")
              for i in range(rng.integers(0, 3))]
    if rng.random() < 0.6:
        shapes.append(plane([0.0, 0.0, rng.uniform(-0.8, -0.3)], rng.normal([0, 0, 1], 0.2), name="floor"))
    L = int(rng.integers(1, 5))
    a = rng.uniform(-0.5, 0.5, (L, 3))
    b = a + rng.normal(size=(L, 3)) * 0.2
    va, vb = rng.normal(size=(L, 3)) * 0.4, rng.normal(size=(L, 3)) * 0.4
    if rng.random() < 0.3:
        vb = va.copy()                               # translating links
    radius = rng.uniform(0.02, 0.08, L)
    bodies = rng.integers(0, 3, L)
    pinch = tuple(k for k in range(L) if rng.random() < 0.1)
    near = a[rng.integers(0, L, n)] + rng.normal(size=(n, 3)) * 0.25
    points = np.where(rng.random((n, 1)) < 0.7, near, rng.uniform(-1.2, 1.2, (n, 3)))
    k = rng.integers(0, L, n)
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    hug = a[k] + rng.random((n, 1)) * (b - a)[k] + u * (radius[k] + rng.uniform(0.0, 0.15, n))[:, None]
    points = np.where(rng.random((n, 1)) < hugging, hug, points)
    labels = rng.integers(0, len(REGIONS), n)
    return ClampingModel(CellGeometry(tuple(shapes)), REGIONS, bodies, pinch_segments=pinch), points, labels, \
        (a, b, va, vb, radius), float(rng.uniform(0.0, 0.1)), float(rng.uniform(0.05, 0.6))


def reference_decision(m, points, labels, seg, e, horizon, tol):
    """The rule of docs/design.md §16 evaluated point by point from dense samples: each shape's distance from its
    sampled surface (and the inside from the box coordinates), each segment's distance from 2001 samples of its
    axis, the speeds and relative speeds from 21 samples of each segment's velocity field (pairs: a 21 x 21 grid).
    Returns (clamped, unsure): unsure where an inequality is within tol of its bound (the sampling cannot tell)."""
    a, b, va, vb, radius = seg
    L = len(radius)
    s = np.linspace(0.0, 1.0, 2001)
    axis = a[:, None, :] + s[None, :, None] * (b - a)[:, None, :]                     # (L, S, 3)
    grid = np.linspace(0.0, 1.0, 21)
    vel = va[:, None, :] + grid[None, :, None] * (vb - va)[:, None, :]                # (L, G, 3)
    rel = np.array([[np.linalg.norm(vel[j][:, None] - vel[k][None], axis=2).max() for k in range(L)]
                    for j in range(L)])
    speed = np.linalg.norm(vel, axis=2).max(axis=1)
    samples = []
    for shape in m.geometry.shapes:
        samples.append(box_surface_samples(shape, 100) if shape.kind == "box" else None)   # spacing <= 6 mm
    clamped = np.zeros(len(points), bool)
    unsure = np.zeros(len(points), bool)
    for i, (p, lab) in enumerate(zip(points, labels)):
        reach = m.thickness[REGIONS[lab]] + m.margin
        d_shape = np.inf
        for shape, surf in zip(m.geometry.shapes, samples):
            if surf is None:
                d = float((p - shape.point) @ shape.normal)
            else:
                local = (p - shape.center) @ shape.rotation
                d = float(np.min(np.linalg.norm(surf - p, axis=1)))
                d = -d if np.all(np.abs(local) <= shape.size / 2) else d
            d_shape = min(d_shape, d)
        dist = np.linalg.norm(axis - p, axis=2).min(axis=1)                          # (L,)
        checks = [(d_shape - e, reach)]                                               # clamped when lhs <= rhs
        touch = dist - radius - e - speed * horizon                                   # <= 0: k can touch p
        unsure[i] |= bool(np.any(np.abs(touch) <= tol))
        if np.any(touch <= 0):
            checks.append((d_shape - e - speed.max() * horizon, reach))
            reaches = dist - radius - e - (speed + speed.max()) * horizon                # <= 0: k can reach p
            unsure[i] |= bool(np.any(np.abs(reaches) <= tol))
            for j in range(L):
                other = m.segment_bodies != m.segment_bodies[j]
                if other.any() and np.any(reaches[other] <= 0):
                    checks.append((dist[j] - radius[j] - e - rel[j, other].max() * horizon, reach))
            for g in m.pinch_segments:
                checks.append((dist[g] - radius[g] - e - (speed[g] + speed.max()) * horizon, 0.0))
        clamped[i] = any(lhs <= rhs for lhs, rhs in checks)
        unsure[i] |= any(abs(lhs - rhs) <= tol for lhs, rhs in checks)
    return clamped, unsure


def test_the_decision_equals_a_brute_force_reference_on_random_scenes():
    compared = unsure_total = 0
    for seed in range(8):
        rng = np.random.default_rng(2400 + seed)
        m, points, labels, seg, e, horizon = random_scene(rng, n=250, hugging=0.3)
        got = m.decide(points, m.slack(points, labels), m.reach(labels), e, *seg, horizon)
        want, unsure = reference_decision(m, points, labels, seg, e, horizon, tol=0.006)
        sure = ~unsure
        bad = np.flatnonzero(sure & (got != want))
        assert bad.size == 0, (seed, bad[:5], got[bad[:5]], want[bad[:5]])
        compared += int(sure.sum())
        unsure_total += int(unsure.sum())
        assert 0 < want[sure].mean() < 1 or len(m.geometry) == 0     # both outcomes occur
    assert compared > 10 * unsure_total, (compared, unsure_total)


def simulate_pins(m, points, labels, seg, e, horizon, rng, trials=6, steps=60):
    """(N,) bool: a simulated history pinned the point. The segments move at their endpoint velocities (the axis
    points' first-order motion, the fastest the bounds allow); the person moves up to e in a random direction; a
    point a capsule touches is carried at the velocity of the capsule's closest axis point. Pinned: while touched
    by a segment, a cell shape or another body's capsule lies within the point's reach."""
    a, b, va, vb, radius = seg
    L = len(radius)
    reach = m.reach(labels)
    pinned = np.zeros(len(points), bool)
    dt = horizon / steps
    for _ in range(trials):
        drift = rng.normal(size=points.shape)
        drift *= (e / horizon) / np.linalg.norm(drift, axis=1, keepdims=True)
        p = points.copy()
        for step in range(steps + 1):
            t = step * dt
            at, bt = a + va * t, b + vb * t
            ab = bt - at
            r = p[:, None, :] - at[None]
            s = np.clip(np.einsum("nli,li->nl", r, ab) / np.einsum("li,li->l", ab, ab), 0, 1)
            dist = np.linalg.norm(r - s[..., None] * ab[None], axis=2)                  # (N, L)
            touching = dist <= radius[None]
            d_shape = m.surface_distance(p)
            for k in range(L):
                idx = np.flatnonzero(touching[:, k])
                if idx.size == 0:
                    continue
                if k in m.pinch_segments:
                    pinned[idx] = True
                    continue
                hit = d_shape[idx] <= reach[idx]
                others = m.segment_bodies != m.segment_bodies[k]
                if others.any():
                    hit |= np.any(dist[idx][:, others] - radius[others][None] <= reach[idx, None], axis=1)
                pinned[idx[hit]] = True
            # carried by the touching segment of the fastest push (else the person's own drift)
            move = drift * dt
            for k in range(L):
                idx = np.flatnonzero(touching[:, k])
                v = va[k][None] + s[idx, k][:, None] * (vb[k] - va[k])[None]
                move[idx] = np.where((np.linalg.norm(v, axis=1) > np.linalg.norm(move[idx], axis=1) / dt)[:, None],
                                     v * dt, move[idx])
            p = p + move
    return pinned


def test_no_simulated_push_pins_a_free_point():
    pins = 0
    for seed in range(10):
        rng = np.random.default_rng(2500 + seed)
        m, points, labels, seg, e, horizon = random_scene(rng, n=300, hugging=0.8)
        got = m.decide(points, m.slack(points, labels), m.reach(labels), e, *seg, horizon)
        pinned = simulate_pins(m, points, labels, seg, e, horizon, rng)
        assert not np.any(pinned & ~got), (seed, np.flatnonzero(pinned & ~got)[:5])
        pins += int(pinned.sum())
    assert pins > 50        # the simulation does pin points: the check has teeth


def test_the_columns_the_monitor_keeps_give_the_same_decision():
    rng = np.random.default_rng(2600)
    m, points, labels, seg, e, horizon = random_scene(rng, n=500, hugging=0.5)
    slack = m.slack(points, labels)
    columns = np.ascontiguousarray(points.T)
    np.testing.assert_array_equal(slack, m.slack(None, labels, columns=columns))
    want = m.decide(points, slack, m.reach(labels), e, *seg, horizon)
    got = m.decide(points, slack, m.reach(labels), e, *seg, horizon, columns=columns)
    np.testing.assert_array_equal(got, want)
    assert 0 < want.mean() < 1


def test_a_model_with_bad_parameters_is_refused():
    geo = CellGeometry(())
    with pytest.raises(ValueError, match=r"thickness\['hand'\] = -0.1: expected a depth > 0"):
        ClampingModel(geo, REGIONS, np.array([0]), thickness={**THICKNESS, "hand": -0.1})
    with pytest.raises(ValueError, match="region 'paw' has no thickness"):
        ClampingModel(geo, REGIONS + ("paw",), np.array([0]))
    with pytest.raises(ValueError, match="margin = nan: expected a length >= 0"):
        ClampingModel(geo, REGIONS, np.array([0]), margin=float("nan"))
    with pytest.raises(ValueError, match=r"pinch_segments\[0\] = 3: expected a segment index in 0..1"):
        ClampingModel(geo, REGIONS, np.array([0, 1]), pinch_segments=(3,))
    with pytest.raises(ValueError, match="segment_bodies has shape"):
        ClampingModel(geo, REGIONS, np.array([0.5]))
