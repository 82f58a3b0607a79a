"""[geometry] in the cell configuration and the Monitor (docs/design.md §16, docs/monitor.md §2): the checks, the
default unchanged, and the monitor end to end on a simulated bag (clamped <= geometry <= transient, safe by
dense sampling), the 3-D view drawing the shapes."""

from __future__ import annotations

import dataclasses
import tomllib

import numpy as np
import pytest

from cobotsafe.kernel import Human, Result, Workspace, parameters
from cobotsafe.monitor import Monitor, cell_path, parse_config
from cobotsafe.monitor.replay import replay
from cobotsafe.monitor.simbag import record_scene, write_bag

FLOOR = -0.95      # [m] Baxter's base frame is 0.95 m above the floor (cobotsafe.sim.human.STATIONS)
GEOMETRY = {"plane": [{"name": "floor", "point": [0.0, 0.0, FLOOR], "normal": [0.0, 0.0, 1.0]},
                      {"name": "wall", "point": [2.0, 0.0, 0.0], "normal": [-1.0, 0.0, 0.0]}],
            "box": [{"name": "bench", "center": [0.0, 1.1, -0.2], "size": [0.6, 0.4, 0.05]}]}   # beside the robot


def raw_cell(**sections):
    raw = tomllib.loads(cell_path("baxter").read_text())     # v_h = 1.6 m/s: the person limits the robot often
    for key, value in sections.items():
        raw[key] = value if key not in raw or not isinstance(value, dict) else {**raw[key], **value}
    return raw


def steady(cfg):
    return Monitor.from_config(cfg, timer=lambda: 0.0)    # compute time 0: no overrun on a loaded machine


# ---------------------------------------------------------------------------------------------
# configuration
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("geometry, message", [
    ({"box": [{"center": [0, 0], "size": [1, 1, 1]}]}, r"geometry.box\[0\].center = \[0, 0\]: expected 3 numbers \[m\]"),
    ({"box": [{"center": [0, 0, 0], "size": [1, 0, 1]}]}, r"geometry.box\[0\].size\[1\] = 0: expected a length > 0"),
    ({"box": [{"center": [0, 0, 0]}]}, r"geometry.box\[0\].size: missing"),
    ({"box": [{"center": [0, 0, "x"], "size": [1, 1, 1]}]}, r"geometry.box\[0\].center\[2\] = 'x'"),
    ({"box": [{"center": [0, 0, 0], "size": [1, 1, 1], "rpy": [0, float("nan"), 0]}]},
     r"geometry.box\[0\].rpy\[1\] = nan"),
    ({"plane": [{}, {"point": [0, 0, 0], "normal": [0, 0, 0]}]}, r"geometry.plane\[0\].point: missing"),
    ({"plane": [{"point": [0, 0, 0], "normal": [0, 0, 1]}, {"point": [0, 0, 0], "normal": [0, 0, 0]}]},
     r"geometry.plane\[1\].normal = \[0, 0, 0\]: expected a non-zero direction"),
    ({"plane": [{"point": [0, 0, 0], "normal": [0, 0, 1], "offset": 1}]}, r"geometry.plane\[0\].offset: unknown key"),
    ({"plane": {"point": [0, 0, 0]}}, r"geometry.plane is a dict: expected an array of tables"),
    ({"plane": [{"name": "a", "point": [0, 0, 0], "normal": [0, 0, 1]}],
      "box": [{"name": "a", "center": [0, 0, 0], "size": [1, 1, 1]}]}, r"shape name 'a' appears more than once"),
    ({"mesh": [{"file": "no_such.stl"}]}, r"geometry.mesh\[0\].file = 'no_such.stl': no such file"),
    ({"mesh": [{"scale": 2}]}, r"geometry.mesh\[0\].file: missing"),
    ({"thickness": {"hand": -0.1}}, r"geometry.thickness.hand = -0.1: expected a number > 0"),
    ({"thickness": {"paw": 0.1}}, r"geometry.thickness.paw: unknown region"),
    ({"margin": -1}, r"geometry.margin = -1: expected a number >= 0"),
    ({"pinch_segments": ["a", "a"]}, r"geometry.pinch_segments: 'a' appears more than once"),
    ({"sphere": []}, r"geometry.sphere: unknown key"),
])
def test_bad_geometry_is_refused_naming_the_key_index_and_value(geometry, message):
    with pytest.raises(ValueError, match=message):
        parse_config(raw_cell(geometry=geometry))


def test_geometry_needs_the_quasi_static_model_and_known_pinch_segments():
    with pytest.raises(ValueError, match="geometry is given with contact.model = 'transient'"):
        parse_config(raw_cell(geometry=GEOMETRY, contact={"model": "transient"}))
    cfg = parse_config(raw_cell(geometry={**GEOMETRY, "pinch_segments": ["left_fingers", "claw"]}))
    with pytest.raises(ValueError, match=r"geometry.pinch_segments\[1\] = 'claw': expected a segment of the robot"):
        Monitor.from_config(cfg)


def test_the_geometry_section_as_read():
    cfg = parse_config(raw_cell(geometry={**GEOMETRY, "margin": 0.02, "thickness": {"hand": 0.04}}))
    geo = cfg.geometry
    assert [s.name for s in geo.shapes.shapes] == ["floor", "wall", "bench"]
    assert geo.margin == 0.02 and geo.thickness["hand"] == 0.04 and geo.thickness["chest"] == 0.30
    assert parse_config(raw_cell()).geometry is None


# ---------------------------------------------------------------------------------------------
# the default: no [geometry], today's monitor
# ---------------------------------------------------------------------------------------------
def test_without_geometry_the_cycle_is_the_kernel_on_the_quasi_static_cloud_bit_for_bit(rng=np.random.default_rng(7)):
    cfg = parse_config(raw_cell())
    mon = steady(cfg)
    robot = mon.robot
    model = cfg.contact_model()
    c_table, _ = model.coefficients(cfg.regions)
    for trial in range(5):
        q = robot.random_configuration(rng)
        dq = rng.uniform(-0.5, 0.5, robot.nq) * robot.velocity_limit
        points = rng.normal([0.8, 0.0, 0.2], 0.3, (300, 3))
        labels = rng.integers(0, len(cfg.regions), 300)
        t = 10.0 + trial
        assert mon.joint_state(t, q, dq) and mon.cloud(t, points, labels)
        out = mon.step(t + 0.004)
        assert out.ok and out.clamped is None
        seg = robot.segments(q, dq)
        seg.radius = np.asarray(robot.radius) + out.allowance
        res = Result()
        params = parameters(stop_time=cfg.safety.stop_time, min_distance=cfg.safety.min_distance,
                            criterion=cfg.safety.criterion, impact_model=cfg.safety.impact_model)
        Workspace(len(robot), 300).scale(seg, Human(points, c_table[labels]), params, res)
        assert res.delta == out.kernel_delta
        assert (res.limiting.segment, res.limiting.point) == (out.limiting.segment, out.limiting.point)


# ---------------------------------------------------------------------------------------------
# end to end: a simulated scene as a bag, replayed with and without the geometry
# ---------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def recording():
    # Baxter's task and the person working in front of it, from 1.7 s on reaching into the shared workspace
    return record_scene("baxter", seed=1, duration=6.0, cloud_rate=5.0)


@pytest.fixture(scope="module")
def bag(recording, tmp_path_factory):
    return write_bag(recording, tmp_path_factory.mktemp("clampbag") / "scene", storage="mcap")


def replayed(bag, raw):
    """The replay's outputs and the kernel δ of the cycles right after each cloud (fresh inputs)."""
    cfg = parse_config(raw)
    res = replay(bag, cfg, None, monitor=steady(cfg))
    at = res.cloud_cycles
    assert res.ok[at].all()
    return res, np.array([res.outputs[i].kernel_delta for i in at])


@pytest.mark.parametrize("allowance", ["distance", "certified"])
def test_the_geometry_delta_lies_between_all_clamped_and_all_transient_on_a_bag(bag, allowance):
    _, clamped = replayed(bag, raw_cell(safety={"allowance": allowance}))
    geo_res, geo = replayed(bag, raw_cell(safety={"allowance": allowance}, geometry=GEOMETRY))
    _, transient = replayed(bag, raw_cell(safety={"allowance": allowance}, contact={"model": "transient"}))
    assert (clamped < 1).sum() >= 2                                   # the person limits the robot
    assert np.all(geo >= clamped)                                     # never slower than all clamped
    if allowance == "distance":      # one inflation for all three: the kernel's δ grows with c and 1/m_H
        assert np.all(geo <= transient)
    else:                            # the bundled cells' allowance: the geometry frees limiting points
        assert (geo > clamped).sum() >= 3
    outs = [geo_res.outputs[i] for i in geo_res.cloud_cycles]
    assert all(o.clamped is not None and len(o.clamped) == o.points for o in outs)
    assert 0.0 < np.mean([o.clamped.mean() for o in outs]) < 1.0


def test_the_geometry_delta_is_safe_by_dense_sampling(recording, bag):
    """Cycles checked against the criterion from its definition (cobotsafe.sim.audit.dense_delta, independent of
    the kernel) with each point's c and 1/m_H as the monitor's decision gave them, on the inflated capsules."""
    from cobotsafe.sim import audit

    raw = raw_cell(geometry=GEOMETRY)
    cfg = parse_config(raw)
    res, _ = replayed(bag, raw)
    robot = Monitor.from_config(cfg).robot
    qs = cfg.contact_model().coefficients(cfg.regions)
    tr = dataclasses.replace(cfg.contact, model="transient").contact_model().coefficients(cfg.regions)
    frames = {f.stamp_ns: f for f in recording.frames}
    joints = {j.stamp_ns: j for j in recording.joints}
    picked = [i for i in res.cloud_cycles if res.outputs[i].kernel_delta < 1 and not res.outputs[i].clamped.all()][:4]
    assert len(picked) >= 2
    for i in picked:
        o = res.outputs[i]
        frame, joint = frames[round(o.cloud_stamp * 1e9)], joints[round(o.joint_stamp * 1e9)]
        lab = frame.labels
        c = np.where(o.clamped, qs[0][lab], np.minimum(tr[0][lab], qs[0].max()))   # a free point's c, capped
        h = np.where(o.clamped, 0.0, tr[1][lab])
        st = audit.robot_state(robot, joint.q, joint.dq, impact_model="energy").with_radius(
            np.asarray(robot.radius) + o.allowance)
        dense = audit.dense_delta(st, frame.points.astype(np.float64), c, h, "mixed", cfg.safety.stop_time,
                                  cfg.safety.min_distance)
        assert not audit.is_violation(o.kernel_delta, dense.delta), (i, o.kernel_delta, dense.delta)


def test_the_view_draws_the_cells_shapes():
    pytest.importorskip("viser")
    from cobotsafe.view import WebView

    mon = steady(parse_config(raw_cell(geometry=GEOMETRY)))
    with WebView.for_monitor(mon, port=0, meshes=None) as view:
        assert len(view.geometry_handles) == 3
        for name in ("floor", "wall", "bench"):
            assert view.server.scene.get_handle_by_name(f"/cell/{name}") is not None
        bench = view.server.scene.get_handle_by_name("/cell/bench")
        np.testing.assert_allclose(bench.position, [0.0, 1.1, -0.2])


def test_a_cell_file_with_a_mesh_next_to_it(tmp_path, rng=np.random.default_rng(11)):
    """A cell TOML naming a mesh by a path relative to it, loaded by the monitor: the points on the mesh's fixture are
    clamped, the same points lifted 1.5 m free (the robot still)."""
    o3d = pytest.importorskip("open3d")
    from cobotsafe.monitor import load_config

    box = o3d.geometry.TriangleMesh.create_box(0.4, 0.4, 0.1).translate((-0.2, -0.2, -0.1))   # top face at z = 0
    box.compute_triangle_normals()
    (tmp_path / "meshes").mkdir()
    assert o3d.io.write_triangle_mesh(str(tmp_path / "meshes" / "fixture.stl"), box)
    text = cell_path("baxter").read_text() + (
        '\n[geometry]\nmargin = 0.05\n[[geometry.mesh]]\nname = "fixture"\nfile = "meshes/fixture.stl"\n'
        'position = [1.0, 0.0, -0.3]\n')
    (tmp_path / "cell.toml").write_text(text)
    cfg = load_config(tmp_path / "cell.toml")
    assert cfg.geometry.shapes.shapes[0].watertight
    mon = Monitor.from_config(cfg, timer=lambda: 0.0)
    robot = mon.robot
    q = np.clip(np.zeros(robot.nq), robot.lower, robot.upper)
    on = np.column_stack([1.0 + rng.uniform(-0.15, 0.15, 50), rng.uniform(-0.15, 0.15, 50), np.full(50, -0.28)])
    hand = cfg.regions.index("hand")
    for t, points, expect in ((1.0, on, True), (2.0, on + [0.0, 0.0, 1.5], False)):
        assert mon.joint_state(t, q, np.zeros(robot.nq)) and mon.cloud(t, points, np.full(50, hand))
        out = mon.step(t + 0.004)
        assert out.ok and out.clamped is not None
        assert bool(out.clamped.all()) is expect and bool(out.clamped.any()) is expect


def test_a_skeletons_points_keep_the_quasi_static_limits_beside_a_decided_cloud():
    """A cell fusing a labelled cloud and a skeleton, with [geometry]: the decision covers the cloud's points; the
    skeleton's sampled points, after them, keep the coefficients their input gave them (quasi-static)."""
    pytest.importorskip("open3d")
    import math

    from cobotsafe.human.keypoints import keypoint_set
    from cobotsafe.human.skeleton import keypoints_of
    from cobotsafe.monitor import load_config

    import skeleton_reference as R

    raw = raw_cell(geometry=GEOMETRY, skeleton={"keypoint_set": "coco17", "with_cloud": True})
    raw["outputs"] = []
    mon = Monitor(R.robot(), load_config(raw), timer=lambda: 0.0)
    body = R.body()
    kp = keypoints_of(keypoint_set("coco17"), body.pose(np.zeros(body.nq), body.standing(0.8, 0.35, math.pi,
                                                                                         floor=FLOOR)))
    cloud = body.sample(body.pose(np.zeros(body.nq), body.standing(1.0, -0.4, math.pi, floor=FLOOR)), 2000, rng=2)
    q, dq, _ = R.scene(np.random.default_rng(5))
    assert mon.joint_state(2.0, q, dq) and mon.skeleton(2.0, kp) and mon.cloud(2.0, cloud.points, cloud.labels)
    out = mon.step(2.002)
    assert out.ok and out.points > 2000 and len(out.clamped) == 2000
    low = cloud.points[:, 2] < FLOOR + 0.2          # the feet and shins (reach 0.19 m + e): by the floor
    assert low.sum() > 50 and out.clamped[low].all() and not out.clamped.all()
    m = out.points - 2000
    np.testing.assert_array_equal(mon._c_used[2000:out.points], mon.skeletons.c[:m])
    assert not mon._h_used[2000:out.points].any()


def test_the_bundled_geometry_cell_replays_a_simulated_bag(bag):
    """`cobotsafe replay BAG --config baxter_geometry`: the bundled cell is the Baxter cell plus the simulator's floor
    and Baxter's stand; on the simulated bag its δ is never below the all-clamped Baxter cell's and above it where
    the person limits the robot."""
    from cobotsafe.sim.human import STATIONS

    raw = tomllib.loads(cell_path("baxter_geometry").read_text())
    base = raw_cell()
    assert {k: v for k, v in raw.items() if k not in ("name", "description", "geometry")} == \
        {k: v for k, v in base.items() if k not in ("name", "description")}
    assert raw["geometry"]["plane"][0]["point"][2] == STATIONS["baxter"]["floor"]
    _, clamped = replayed(bag, base)
    geo_res, geo = replayed(bag, raw)
    assert (clamped < 1).sum() >= 2                                   # the person limits the robot
    assert np.all(geo >= clamped)
    assert (geo > clamped).sum() >= 2
    outs = [geo_res.outputs[i] for i in geo_res.cloud_cycles]
    assert 0.0 < np.mean([o.clamped.mean() for o in outs]) < 1.0      # some points free, some clamped
