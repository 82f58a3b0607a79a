"""The web view without a browser: the viser scene graph (server-side handles) after each update.

Checked against independent computations: Pinocchio's link poses for the URDF meshes, the kernel's
limiting pair rebuilt from the segment endpoints, the palette by name, the colormap by matplotlib.
The browser test (what the page shows) is tests/python/test_view_browser.py.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np
import pytest

import cobotsafe as cs

pytest.importorskip("viser")
pytest.importorskip("yourdfpy")
pin = pytest.importorskip("pinocchio")

from scipy.spatial.transform import Rotation  # noqa: E402

from cobotsafe.view import REGION_COLORS, REGION_HEX, ViewFrame, WebView, delta_colors  # noqa: E402
from cobotsafe.view import palette  # noqa: E402
from cobotsafe.view.cli import main as view_main, play  # noqa: E402
from cobotsafe.view.sim_scene import SimScene, min_surface_distance, region_codes  # noqa: E402
from cobotsafe.view.urdf import RobotMeshes  # noqa: E402

REGIONS = cs.region_names()


@pytest.fixture(scope="module")
def baxter():
    return cs.robots.load("baxter")


@pytest.fixture(scope="module")
def view(baxter):
    v = WebView(baxter, port=0, meshes="collision")
    yield v
    v.close()


def _pose(handle) -> np.ndarray:
    T = np.eye(4)
    w, x, y, z = np.asarray(handle.wxyz, dtype=float)
    T[:3, :3] = Rotation.from_quat([x, y, z, w]).as_matrix()
    T[:3, 3] = np.asarray(handle.position, dtype=float)
    return T


def _world_pose(server, name: str) -> np.ndarray:
    """Compose the poses of every node on the path /a/b/c (viser's kinematic tree)."""
    parts = name.strip("/").split("/")
    T = np.eye(4)
    for i in range(1, len(parts) + 1):
        handle = server.scene.get_handle_by_name("/" + "/".join(parts[:i]))
        if handle is not None:
            T = T @ _pose(handle)
    return T


def _pin_pose(robot, q, frame: str) -> np.ndarray:
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, np.asarray(q))
    return np.array(data.oMf[robot.model.getFrameId(frame)].homogeneous)


def _scene_near(robot, q, rng, n=600, region="hand"):
    """A cloud around the left hand, offset 0.12 m so it is near but outside the capsules."""
    a, b = robot.positions(q)
    k = robot.segment_names.index("left_hand")
    centre = 0.5 * (a[k] + b[k]) + np.array([0.12, 0.0, 0.0])
    points = centre + rng.normal(0.0, 0.03, (n, 3))
    labels = np.full(n, REGIONS.index(region))
    return points, labels


# ---------------------------------------------------------------------------------------------
# palette
# ---------------------------------------------------------------------------------------------
def test_palette_covers_the_regions_with_distinct_colours():
    assert tuple(REGION_COLORS) == REGIONS
    colours = palette.region_colors(REGIONS)
    assert len({tuple(c) for c in colours.tolist()}) == len(REGIONS)
    for name, c in zip(REGIONS, colours):
        assert "#%02X%02X%02X" % tuple(int(x) for x in c) == REGION_HEX[name]
    with pytest.raises(ValueError, match=r"regions\[1\] = 'elbow'.*no colour"):
        palette.region_colors(("hand", "elbow"))
    assert palette.region_colors(("elbow",), {"elbow": (1, 2, 3)}).tolist() == [[1, 2, 3]]


def test_delta_colormap_is_matplotlibs_rdylgn():
    from matplotlib import colormaps

    d = np.linspace(0.0, 1.0, 11)
    expected = np.round(colormaps["RdYlGn"](np.rint(d * 255) / 255)[:, :3] * 255)
    assert np.abs(delta_colors(d).astype(int) - expected).max() <= 1
    red, green = palette.delta_color(0.0), palette.delta_color(1.0)
    assert red[0] > 150 and red[1] < 30 and green[1] > 90 and green[0] < 10


# ---------------------------------------------------------------------------------------------
# robot meshes: the reduced q of the Robot places every URDF joint
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name,links", [("baxter", ["left_hand_link", "right_lower_forearm", "l_gripper_l_finger",
                                                     "r_gripper_r_finger", "head"]),
                                        ("panda", ["panda_link7", "panda_hand", "panda_leftfinger",
                                                   "panda_rightfinger"])])
def test_urdf_joint_map_matches_pinocchio(name, links, rng):
    robot = cs.robots.load(name)
    meshes = RobotMeshes(robot, kind="visual")
    assert meshes.mesh_count > 0 and meshes.face_count > 1000
    for _ in range(3):
        q = robot.random_configuration(rng)
        for link in links:
            np.testing.assert_allclose(meshes.link_pose(link, q), _pin_pose(robot, q, link), atol=1e-9,
                                       err_msg=f"{name} link {link}")


def test_urdf_missing_mesh_is_named(tmp_path):
    urdf = tmp_path / "arm.urdf"
    urdf.write_text("""<robot name="arm">
  <link name="base"/>
  <link name="arm"><inertial><mass value="2"/><origin xyz="0 0 0.2"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><geometry><mesh filename="package://nowhere_description/meshes/arm.stl"/></geometry></visual></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" velocity="1" effort="10"/></joint>
</robot>""")
    robot = cs.Robot.from_urdf(urdf, {"name": "arm", "segment": [{"frame": "arm", "a": [0, 0, 0], "b": [0, 0, 0.4],
                                                                   "radius": 0.05}]})
    with pytest.raises(ValueError, match=r"1 visual mesh\(es\) of arm.urdf.*nowhere_description/meshes/arm.stl "
                                         r"\(link arm\)"):
        RobotMeshes(robot)
    # without meshes the view still draws the capsules and the cloud
    with WebView(robot, port=0, meshes=None) as v:
        v.update(q=[0.3], points=np.zeros((0, 3)), labels=[], delta=1.0, t=0.0)
        assert v.server.scene.get_handle_by_name("/capsules/0") is not None


# ---------------------------------------------------------------------------------------------
# the scene graph after an update
# ---------------------------------------------------------------------------------------------
def test_update_scene_graph(view, baxter, rng):
    q = baxter.random_configuration(rng)
    a, b = baxter.positions(q)
    points, labels = _scene_near(baxter, q, rng)
    labels[::3] = REGIONS.index("face")       # two regions
    dq = 0.8 * baxter.velocity_limit
    c, inv_mass = cs.ContactModel().arrays(labels, REGIONS)
    res = cs.scale_robot(baxter, q, dq, points, c, inv_human_mass=inv_mass, per_point=True)
    assert res.limited and res.delta < 1.0
    lim = dict(segment=res.limiting.segment, point=res.limiting.point, s=res.limiting.s, distance=res.limiting.distance)
    view.colouring = "region"
    view.update(q=q, segments_a=a, segments_b=b, radius=baxter.radius, points=points, labels=labels,
                point_delta=res.point_delta, delta=res.delta, limiting=lim, t=1.0)
    scene = view.server.scene
    nodes = view.node_names()
    L = len(baxter)
    kinds = {}
    for kind in nodes.values():
        kinds[kind] = kinds.get(kind, 0) + 1
    # robot: one mesh per URDF collision geometry, plus L capsules; one cloud; the limiting pair's 4 nodes
    assert kinds["MeshHandle"] == view.meshes.mesh_count + L
    assert sum(1 for n in nodes if n.startswith("/capsules/")) == L
    assert kinds["PointCloudHandle"] == 1 and kinds["LineSegmentsHandle"] == 1 and kinds["IcosphereHandle"] == 2
    assert kinds["LabelHandle"] == 1

    # the URDF meshes follow q: a link's pose through viser's tree equals Pinocchio's
    for link in ("left_hand_link", "right_wrist", "l_gripper_l_finger"):
        name = next(n for n in nodes if n.endswith("/" + link))
        np.testing.assert_allclose(_world_pose(view.server, name), _pin_pose(baxter, q, link), atol=1e-6,
                                   err_msg=link)

    # capsules: centred between a and b, +z of the mesh along a -> b, half-extent |ab|/2 + r along it
    for k in range(L):
        h = scene.get_handle_by_name(f"/capsules/{k}")
        T = _pose(h)
        np.testing.assert_allclose(T[:3, 3], 0.5 * (a[k] + b[k]), atol=1e-9)
        axis = b[k] - a[k]
        if np.linalg.norm(axis) > 1e-9:
            np.testing.assert_allclose(T[:3, 2], axis / np.linalg.norm(axis), atol=1e-9)
        half = np.abs(np.asarray(h.vertices, dtype=float)).max(axis=0)
        np.testing.assert_allclose(half, [baxter.radius[k], baxter.radius[k],
                                          0.5 * np.linalg.norm(axis) + baxter.radius[k]], atol=2e-6)
        want = palette.LIMITING_COLOR if k == res.limiting.segment else palette.CAPSULE_COLOR
        assert tuple(h.color) == want and h.opacity == pytest.approx(0.35)

    # the cloud: the points, coloured per region from the palette
    cloud = scene.get_handle_by_name("/cloud")
    np.testing.assert_allclose(cloud.points, points.astype(np.float32))
    expected = np.array([REGION_COLORS[REGIONS[i]] for i in labels], dtype=np.uint8)
    np.testing.assert_array_equal(cloud.colors, expected)

    # the limiting pair: the kernel's axis point (rebuilt from a, b and s) and its human point
    k, i, s = res.limiting.segment, res.limiting.point, res.limiting.s
    p = a[k] + s * (b[k] - a[k])
    h_pt = points[i]
    assert abs(np.linalg.norm(h_pt - p) - baxter.radius[k] - res.limiting.distance) < 1e-9   # the kernel's own distance
    line = scene.get_handle_by_name("/limiting/line")
    np.testing.assert_allclose(line.points, np.array([[p, h_pt]], dtype=np.float32), atol=1e-6)
    np.testing.assert_allclose(scene.get_handle_by_name("/limiting/robot_point").position, p, atol=1e-6)
    np.testing.assert_allclose(scene.get_handle_by_name("/limiting/human_point").position, h_pt, atol=1e-6)
    assert scene.get_handle_by_name("/limiting").visible
    assert scene.get_handle_by_name("/limiting/label").text == f"{res.limiting.distance:.3f} m"

    # the gauge: number, coloured bar, status text
    assert view._delta_number.value == pytest.approx(round(res.delta, 3))
    assert view._delta_bar.value == pytest.approx(100 * res.delta)
    assert tuple(view._delta_bar.color) == palette.delta_color(res.delta)
    assert f"δ = {res.delta:.3f}" in view._status.content
    assert baxter.segment_names[k] in view._status.content

    # colour by per-point delta, then back
    view.colouring = "delta"
    np.testing.assert_array_equal(cloud.colors, delta_colors(res.point_delta))
    assert "gradient" in view._legend.content
    view.colouring = "region"
    np.testing.assert_array_equal(cloud.colors, expected)

    # nothing limits: the pair is hidden, the capsule back to amber
    view.update(q=q, points=points + 5.0, labels=labels, delta=1.0, limiting=None, t=2.0)
    assert not scene.get_handle_by_name("/limiting").visible
    assert tuple(scene.get_handle_by_name(f"/capsules/{k}").color) == palette.CAPSULE_COLOR
    assert "nothing limits" in view._status.content
    # by delta without a per-point delta: grey, and the page says so
    view.colouring = "delta"
    assert (np.asarray(cloud.colors) == palette.NO_DELTA_COLOR).all()
    assert "no per-point δ" in view._cloud_info.content
    view.colouring = "region"


def test_series_and_restart(view, baxter):
    q = 0.5 * (baxter.lower + baxter.upper)
    pts = np.array([[1.5, 0.0, 0.0]])
    resets = view.series_resets
    for t, d in ((10.0, 1.0), (10.1, 0.5), (10.2, 0.25)):
        view.update(q=q, points=pts, labels=[0], delta=d, t=t, distance=0.3 + t / 100)
    t, d, dist = view.series()
    assert t[-3:].tolist() == [10.0, 10.1, 10.2] and d[-3:].tolist() == [1.0, 0.5, 0.25]
    np.testing.assert_allclose(dist[-3:], [0.4, 0.401, 0.402])
    data = view._plot.data
    assert [x.tolist()[-1] for x in data] == [10.2, 0.25, pytest.approx(0.402)]
    # history: samples older than 30 s before the newest are dropped
    view.update(q=q, points=pts, labels=[0], delta=1.0, t=45.0)
    assert view.series()[0].tolist() == [45.0]
    # time going back (a replay restarted) starts the series again
    view.update(q=q, points=pts, labels=[0], delta=1.0, t=0.5)
    assert view.series()[0].tolist() == [0.5] and view.series_resets == resets + 1
    # no limiting pair and no distance given: the distance is a gap (NaN), not a made-up number
    assert math.isnan(view.series()[2][-1])


def test_many_points_are_strided_and_counted(baxter):
    with WebView(baxter, port=0, meshes=None, max_points=1000) as v:
        q = 0.5 * (baxter.lower + baxter.upper)
        pts = np.random.default_rng(1).uniform(1.0, 2.0, (4321, 3))
        v.update(q=q, points=pts, labels=np.zeros(4321, dtype=int), delta=1.0, t=0.0)
        cloud = v.server.scene.get_handle_by_name("/cloud")
        assert len(cloud.points) == 1000
        np.testing.assert_allclose(cloud.points[[0, -1]], pts[[0, -1]].astype(np.float32))
        assert "4321 points, 1000 shown" in v._cloud_info.content


# ---------------------------------------------------------------------------------------------
# bad input: ValueError naming the quantity; nothing drawn
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("change,message", [
    (dict(q=np.zeros(3)), r"q has shape \(3,\): expected \(14,\)"),
    (dict(points="P"), r"points could not be read as an array of floats: it holds strings"),
    (dict(points=[[0, 0, 0], [0, 0, np.nan]], labels=[0, 0]), r"points\[\[1, 2\]\] = nan: expected finite"),
    (dict(labels=[0, 12]), r"labels\[1\] = 12: expected a region code in \[0, 11\]"),
    (dict(labels=[0.0, 1.0]), r"labels has dtype float64: expected integer"),
    (dict(labels=[0]), r"labels has shape \(1,\): expected \(2,\)"),
    (dict(point_delta=[0.5, 1.5]), r"point_delta\[1\] = 1.5: expected a value in \[0, 1\]"),
    (dict(delta=1.5), r"delta = 1.5: expected a value in \[0, 1\]"),
    (dict(delta=float("nan")), r"delta = nan: expected a finite number"),
    (dict(t=float("inf")), r"t = inf: expected a finite number \[s\]"),
    (dict(radius=-0.1), r"radius\[0\] = -0.1 m: expected a radius >= 0"),
    (dict(segments_a=np.zeros((3, 3)), segments_b=np.zeros((3, 3))),
     r"segments_a has shape \(3, 3\): expected \(22, 3\)"),
    (dict(limiting=dict(segment=22, point=0, s=0.5, distance=0.1)),
     r"limiting\['segment'\] = 22: expected a capsule segment index in \[0, 21\]"),
    (dict(limiting=dict(segment=0, point=2, s=0.5, distance=0.1)),
     r"limiting\['point'\] = 2: expected a human point index in \[0, 1\]"),
    (dict(limiting=dict(segment=0, point=0, s=1.2, distance=0.1)),
     r"limiting\['s'\] = 1.2: expected a value in \[0, 1\]"),
    (dict(limiting=dict(segment=0, point=0)), r"limiting has no s, distance"),
    (dict(regions=("hand", "elbow")), r"regions\[1\] = 'elbow' has no colour"),
])
def test_bad_input_is_named(view, baxter, change, message):
    q = 0.5 * (baxter.lower + baxter.upper)
    good = dict(q=q, points=[[1.0, 0.0, 0.0], [1.1, 0.0, 0.0]], labels=[0, 1], delta=0.5, t=0.0)
    before, frames = view.frame, view.frames
    with pytest.raises(ValueError, match=message):
        view.update(**{**good, **change})
    assert view.frame is before and view.frames == frames


def test_constructor_checks(baxter):
    with pytest.raises(ValueError, match="colouring = 'rainbow'"):
        WebView(baxter, port=0, meshes=None, colouring="rainbow")
    with pytest.raises(ValueError, match="port = 70000"):
        WebView(baxter, port=70000, meshes=None)
    with pytest.raises(ValueError, match="meshes = 'shiny'"):
        WebView(baxter, port=0, meshes="shiny")
    with WebView(baxter, port=0, meshes=None) as v:
        assert v.url.startswith("http://127.0.0.1:") and v.port > 0    # localhost by default


# ---------------------------------------------------------------------------------------------
# live from the monitor: a real Monitor's outputs
# ---------------------------------------------------------------------------------------------
def test_show_output_from_the_monitor(baxter, rng):
    monitor = pytest.importorskip("cobotsafe.monitor")
    cfg = monitor.load_cell("baxter")
    mon = monitor.Monitor(baxter, cfg, timer=lambda: 0.0)      # compute time 0: no overrun on a loaded machine
    q = baxter.random_configuration(rng)
    points, labels = _scene_near(baxter, q, rng, n=200)
    points += np.array([0.25, 0.0, 0.0])     # outside the latency allowance's inflation
    assert mon.joint_state(0.0, q, 0.3 * baxter.velocity_limit)
    assert mon.cloud(0.0, points, labels)
    out = mon.step(0.005, per_point=True)
    assert out.ok and out.limiting.segment >= 0, out.detail
    with WebView.for_monitor(mon, port=0, meshes=None) as view:
        assert view.regions == tuple(cfg.regions)
        frame = view.show_output(out, points=points, labels=labels)        # q: the one the monitor used
        assert frame.delta == out.delta and frame.t == 0.005
        assert frame.limiting.point == out.limiting.point and frame.limiting.distance == out.surface_distance
        np.testing.assert_array_equal(frame.point_delta, out.point_delta)
        a, b = baxter.positions(q)
        p = a[out.limiting.segment] + out.limiting.s * (b[out.limiting.segment] - a[out.limiting.segment])
        line = view.server.scene.get_handle_by_name("/limiting/line").points[0]
        np.testing.assert_allclose(line, [p, points[out.limiting.point]], atol=1e-6)
        # the distance drawn is to the capsule itself, as the line shows it
        assert np.linalg.norm(points[out.limiting.point] - p) - baxter.radius[out.limiting.segment] == pytest.approx(
            out.surface_distance, abs=1e-9)
        # a stale cloud: the monitor stops the robot; the view shows delta 0, the reason, no pair
        assert mon.joint_state(0.5, q, 0.3 * baxter.velocity_limit)
        stop = mon.step(0.5)
        assert not stop.ok and stop.delta == 0.0
        frame = view.show_output(stop, q=q, points=points, labels=labels)
        assert frame.delta == 0.0 and frame.limiting is None and frame.status == stop.detail
        assert "protective stop" in view._status.content and view._delta_bar.value == 0.0
        assert not view.server.scene.get_handle_by_name("/limiting").visible
        t, d, _ = view.series()
        assert t.tolist() == [0.005, 0.5] and d.tolist() == [out.delta, 0.0]
        with pytest.raises(ValueError, match="points and labels are missing"):
            view.show_output(stop, q=q)


# ---------------------------------------------------------------------------------------------
# the simulator's scene and `cobotsafe view`
# ---------------------------------------------------------------------------------------------
def test_region_codes():
    names = np.array(["hand", "face", "hand", "lower_leg"], dtype=object)
    assert region_codes(names).tolist() == [9, 1, 9, 11]
    with pytest.raises(ValueError, match="region name 'elbow'"):
        region_codes(np.array(["elbow"]))


def test_sim_scene_frames():
    from cobotsafe.sim.params import SimParams

    # the person at the robot's base station (1.45 m), not stepped back: the hand comes near within 6 s
    scene = SimScene("baxter", seed=1, duration=6.0, params=SimParams(duration=6.0, human_distance=1.45))
    radius = np.asarray(scene.robot.radius)
    deltas = []
    for t in (0.0, 5.25, 5.3, 6.0):
        f = scene.frame(t)
        res = f.pop("result")
        f.pop("sigma")
        q, dq, _ = scene.trajectory.state(t)
        np.testing.assert_allclose(f["q"], q)
        a, b = scene.robot.positions(q)
        np.testing.assert_allclose(f["segments_a"], a)
        # the labels name the regions the camera gave
        seen = scene.human.visible(t, (a, b, radius))
        assert [REGIONS[i] for i in f["labels"]] == list(seen.regions)
        # the plotted distance is the minimum over every point and capsule: no sampled axis point of a random
        # subset of points comes closer, and the closest pair found is within the axis sampling of it
        dist = min_surface_distance(f["points"], a, b, radius)
        sub = f["points"][np.random.default_rng(0).choice(len(f["points"]), 300, replace=False)]
        sp = np.linspace(0.0, 1.0, 201)
        brute = min(float((np.linalg.norm(sub[:, None] - (a[k] + sp[:, None] * (b[k] - a[k]))[None], axis=2)
                           - radius[k]).min()) for k in range(len(a)))
        assert dist <= brute + 1e-12
        assert f["delta"] == res.delta and len(f["point_delta"]) == len(f["points"])
        if f["limiting"] is not None:
            lim = f["limiting"]
            assert lim == res.limiting   # the kernel's own pair, as in the monitor and the sim
            assert f["point_delta"][lim.point] == pytest.approx(res.delta)
            k = lim.segment
            p = a[k] + lim.s * (b[k] - a[k])
            assert np.linalg.norm(f["points"][lim.point] - p) - radius[k] == pytest.approx(lim.distance, abs=1e-9)
            assert dist <= lim.distance + 1e-12
        deltas.append(f["delta"])
    assert deltas[0] == 1.0 and min(deltas) < 0.5   # the person's hand comes near the right hand at 5.3 s (seed 1)
    with pytest.raises(ValueError, match="before the last frame"):
        scene.frame(1.0)


def test_play_skips_late_frames_and_counts_them():
    class Scene:
        def __init__(self):
            self.asked = []

        def frame(self, t):
            self.asked.append(t)
            return dict(q=None, points=np.zeros((0, 3)), delta=1.0, result=None, sigma=1.0)

    class View:
        frames = 0

        def update(self, **kw):
            self.frames += 1

    now = [0.0]

    def clock():
        now[0] += 0.05        # every call costs 50 ms of wall time: frames (10 ms apart) fall behind
        return now[0]

    scene = Scene()
    stats = play(scene, View(), fps=100.0, rate=1.0, duration=1.0, status=False, clock=clock, sleep=lambda s: None)
    assert stats["frames"] == len(scene.asked) and scene.asked[-1] == 1.0
    assert stats["frames"] + stats["skipped"] == 101      # every frame due is drawn or counted as skipped
    assert stats["skipped"] > 50


def test_view_command(capsys):
    assert view_main(["--duration", "0.4", "--fps", "5", "--port", "0", "--meshes", "none", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "cobotsafe view: http://127.0.0.1:" in out
    # 0.4 s at 5 fps: 3 frames due, each drawn or, on a machine too busy to keep the wall-clock pace, skipped as late
    # (the verdict must not depend on the load: play()'s own test paces an injected clock)
    found = re.search(r"(\d+) frames drawn over .*?; (\d+) frames skipped \(late\)", out)
    assert found, out
    drawn, skipped = int(found.group(1)), int(found.group(2))
    assert drawn >= 1 and drawn + skipped == 3, out
    assert view_main(["--seed", "-1", "--port", "0"]) == 2
    assert "--seed -1" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        view_main(["--robot", "ur5"])


# ---------------------------------------------------------------------------------------------
# following a monitor: a replay of a simulator bag, cycle by cycle
# ---------------------------------------------------------------------------------------------
def test_follow_a_replay(tmp_path):
    monitor = pytest.importorskip("cobotsafe.monitor")
    from cobotsafe.monitor.replay import replay
    from cobotsafe.monitor.simbag import record_scene, write_bag
    from cobotsafe.view import watch

    rec = record_scene("panda", seed=1, duration=1.0, cloud_rate=10.0, joint_rate=50.0)
    bag = tmp_path / "scene"
    write_bag(rec, bag, storage="mcap")
    cfg = monitor.load_cell("panda")
    mon = monitor.Monitor.from_config(cfg)
    with WebView.for_monitor(mon, port=0, meshes=None) as view:
        follower = view.follow(mon, max_rate=5.0)
        drawn_stamps = []
        seen = []

        def on_output(out):
            if follower(out):
                drawn_stamps.append(out.stamp)
                seen.append((out, mon.latest_cloud()))

        result = replay(bag, cfg, monitor=watch(mon, on_output), rate=50.0)
        assert result.cycles == follower.drawn + sum(follower.skipped.values())
        assert follower.drawn >= 5 and follower.skipped["rate"] > 0
        # drawn frames are >= 1/max_rate apart, except when ok changed
        oks = {o.stamp: o.ok for o, _ in seen}
        for t0, t1 in zip(drawn_stamps, drawn_stamps[1:]):
            assert t1 - t0 >= 0.2 - 1e-9 or oks[t0] != oks[t1]
        # the frame on screen is the last drawn output with the cloud it was computed from
        out, cloud = seen[-1]
        frame = view.frame
        assert frame.t == out.stamp and frame.delta == out.delta
        if cloud is not None:
            np.testing.assert_array_equal(frame.points, cloud[1])
            np.testing.assert_array_equal(frame.labels, cloud[2])
        np.testing.assert_allclose(frame.q, out.q if out.q is not None else frame.q)
        assert view.series()[0].tolist() == drawn_stamps[-len(view.series()[0]):]


def test_follow_paces_and_checks(baxter, rng):
    import dataclasses

    monitor = pytest.importorskip("cobotsafe.monitor")
    from cobotsafe.view import MonitorFollower

    mon = monitor.Monitor(baxter, monitor.load_cell("baxter"), timer=lambda: 0.0)     # no overrun by load
    waits = []
    now = [100.0]
    with WebView.for_monitor(mon, port=0, meshes=None) as view:
        f = MonitorFollower(view, mon, max_rate=10.0, pace=2.0, clock=lambda: now[0], sleep=waits.append)
        first = mon.step(0.0)                               # no data yet: a stop without q
        assert not first.ok and first.q is None
        assert not f(first) and f.skipped["no_joint_state"] == 1
        q = baxter.random_configuration(rng)
        points, labels = _scene_near(baxter, q, rng, n=100)
        points += np.array([0.25, 0.0, 0.0])
        assert mon.joint_state(0.99, q, 0.3 * baxter.velocity_limit) and mon.cloud(0.95, points, labels)
        out = mon.step(1.0)
        assert out.ok and out.limiting.segment >= 0
        assert f(out) and view.frame.t == 1.0 and len(view.frame.points) == len(points)
        assert not f(dataclasses.replace(out, stamp=1.05)) and f.skipped["rate"] == 1     # within 1/max_rate
        stop = mon.step(1.06)                               # stale inputs: a stop, drawn at once
        assert not stop.ok
        assert f(stop) and view.frame.delta == 0.0 and view.frame.status == stop.detail
        np.testing.assert_array_equal(view.frame.q, q)      # the last q the monitor used
        # a pair that indexes another cloud than the monitor's latest is not drawn
        assert not f(dataclasses.replace(out, stamp=1.5, cloud_stamp=0.5)) and f.skipped["cloud_changed"] == 1
        # pacing: stamps 0 -> 1.5 s at 2x real time are 0.75 s of wall time after the first output
        assert waits[-1] == pytest.approx(0.75)
    with pytest.raises(ValueError, match="max_rate = 0"):
        MonitorFollower(None, None, max_rate=0)
    with pytest.raises(ValueError, match="pace = -1"):
        MonitorFollower(None, None, pace=-1)
