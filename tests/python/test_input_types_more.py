"""Issue 19, defect 6, continued: the entry points that still converted numbers on their own (float(), int(),
bool(), np.asarray(dtype=float)) follow cobotsafe.checks too.

Real numbers (Python or NumPy, not bool, str, complex or None) where numbers are meant; exact integers (int or
NumPy integer, no float) where integers are meant; bool or np.bool_ where flags are meant; arrays of integers or
floats. Everything else is a ValueError naming the parameter. Where an entry point loads a robot, the body model
or a scene, the load is replaced by a sentinel: the checks come first, so a rejection is cheap and an accepted
value reaches the load (the sentinel's RuntimeError).
"""

from __future__ import annotations

import importlib
import math
from types import SimpleNamespace

import numpy as np
import pytest

import cobotsafe as cs

NOT_REAL = [True, False, np.bool_(True), "0.5", b"1", 0.5 + 0j, np.complex128(0.5), None, [0.5]]
NOT_REAL_OR_NONE = [v for v in NOT_REAL if v is not None]          # where None means "the default"
NUMPY_REAL = [np.float32(0.5), np.float64(0.5), np.int64(1), np.uint8(1)]
NOT_INTEGER = [2.7, 3.0, np.float64(3.0), True, np.bool_(True), "3", None]
NOT_FLAG = ["no", "False", 0, 1, 0.0, None, np.int64(1)]
BAD_ARRAYS = [(lambda v: np.asarray(v).astype(str), "strings"), (lambda v: np.asarray(v) + 0j, "complex numbers"),
              (lambda v: np.asarray(v) != 0, "booleans"), (lambda v: np.asarray(v, dtype=object), "Python objects")]
BAD_ARRAY_IDS = ["str", "complex", "bool", "object"]


def ids(values):
    return [f"{type(v).__name__}({v!r})" for v in values]


class Loaded(RuntimeError):
    """The sentinel a patched loader raises: the checks before it accepted every argument."""


def sentinel(*args, **kwargs):
    raise Loaded("loaded")


# ---------------------------------------------------------------------------------------------
# Monitor.step, received, clock; LiveMonitor.run
# ---------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def panda():
    pytest.importorskip("pinocchio")
    return cs.robots.load("panda")


@pytest.fixture
def monitor(panda):
    from cobotsafe.monitor import Monitor

    return Monitor(panda, "panda")


@pytest.mark.parametrize("now", NOT_REAL, ids=ids(NOT_REAL))
def test_monitor_step_rejects_now(monitor, now):
    with pytest.raises(ValueError, match=r"^now = .*: expected a time \[s\]"):
        monitor.step(now)
    assert monitor.cycles == 0


@pytest.mark.parametrize("now", NUMPY_REAL, ids=ids(NUMPY_REAL))
def test_monitor_step_accepts_numpy_now(monitor, now):
    out = monitor.step(now)
    assert out.stamp == float(now) and type(out.stamp) is float


@pytest.mark.parametrize("value", NOT_FLAG, ids=ids(NOT_FLAG))
@pytest.mark.parametrize("name", ("per_point", "rerun_overrun"))
def test_monitor_step_flags_reject(monitor, name, value):
    if name == "per_point" and value is None:
        pytest.skip("per_point=None is the configuration's default")
    with pytest.raises(ValueError, match=rf"^{name} = .*: expected True or False"):
        monitor.step(1.0, **{name: value})


@pytest.mark.parametrize("name", ("per_point", "rerun_overrun"))
def test_monitor_step_flags_accept_numpy_bools(monitor, name):
    assert monitor.step(1.0, **{name: np.bool_(False)}).stamp == 1.0


@pytest.mark.parametrize("received", NOT_REAL_OR_NONE, ids=ids(NOT_REAL_OR_NONE))
def test_monitor_received_rejects(panda, monitor, received):
    q, dq = 0.5 * (panda.lower + panda.upper), np.zeros(panda.nq)
    with pytest.raises(ValueError, match=r"^received = .*: expected a receipt time \[s\]"):
        monitor.joint_state(1.0, q, dq, received=received)
    with pytest.raises(ValueError, match=r"^received = "):
        monitor.cloud(1.0, np.zeros((1, 3)), np.zeros(1, np.int32), received=received)


@pytest.mark.parametrize("received", NUMPY_REAL, ids=ids(NUMPY_REAL))
def test_monitor_received_accepts_numpy_scalars(panda, monitor, received):
    q, dq = 0.5 * (panda.lower + panda.upper), np.zeros(panda.nq)
    assert monitor.joint_state(0.5, q, dq, received=received)


@pytest.mark.parametrize("reading", ["1.0", True, None, 1 + 0j], ids=ids(["1.0", True, None, 1 + 0j]))
def test_monitor_clock_readings_follow_the_rule(panda, reading):
    from cobotsafe.monitor import Monitor

    mon = Monitor(panda, "panda", clock=lambda: reading)
    q, dq = 0.5 * (panda.lower + panda.upper), np.zeros(panda.nq)
    with pytest.raises(ValueError, match=r"^clock\(\) = .*: expected a time \[s\]"):
        mon.joint_state(0.5, q, dq)
    assert Monitor(panda, "panda", clock=lambda: np.float32(1.0)).joint_state(0.5, q, dq)


@pytest.mark.parametrize("duration", NOT_REAL_OR_NONE, ids=ids(NOT_REAL_OR_NONE))
def test_live_monitor_run_duration_rejects(duration):
    pytest.importorskip("zenoh")
    from cobotsafe.monitor.live import LiveMonitor

    bare = object.__new__(LiveMonitor)      # the check comes before the loop touches anything
    with pytest.raises(ValueError, match=r"^duration = .*: expected a time \[s\]"):
        bare.run(duration)


# ---------------------------------------------------------------------------------------------
# monitor outputs
# ---------------------------------------------------------------------------------------------
def recording_output():
    """An output that records what it would send."""
    from cobotsafe.monitor.outputs import _Published

    class Recording(_Published):
        def __init__(self):
            super().__init__()
            self.values = []

        def _write(self, delta):
            self.values.append(delta)
            return delta

    return Recording()


@pytest.mark.parametrize("out", NOT_REAL, ids=ids(NOT_REAL))
def test_delta_to_publish_rejects(out):
    from cobotsafe.monitor.outputs import delta_to_publish

    with pytest.raises(ValueError, match=r"^delta = .*: expected a number δ in \[0, 1\]"):
        delta_to_publish(out)


@pytest.mark.parametrize("out", NOT_REAL, ids=ids(NOT_REAL))
def test_an_output_publishes_zero_for_a_delta_that_is_not_a_number(out):
    """A bool or a string δ was an AttributeError, which no caller catches: nothing was published."""
    sent = recording_output()
    with pytest.raises(ValueError, match=r"^delta = "):
        sent.publish(out)
    assert sent.values == [0.0] and sent.invalid == 1


@pytest.mark.parametrize("delta", NUMPY_REAL, ids=ids(NUMPY_REAL))
def test_delta_to_publish_accepts_numpy_scalars(delta):
    from cobotsafe.monitor.outputs import delta_to_publish

    got = delta_to_publish(delta)
    assert got == float(delta) and type(got) is float
    assert delta_to_publish(SimpleNamespace(delta=delta, ok=np.bool_(True))) == float(delta)


@pytest.mark.parametrize("ok", NOT_FLAG, ids=ids(NOT_FLAG))
def test_delta_to_publish_rejects_an_ok_that_is_not_a_bool(ok):
    from cobotsafe.monitor.outputs import delta_to_publish

    with pytest.raises(ValueError, match=r"^ok = .*: expected True or False"):
        delta_to_publish(SimpleNamespace(delta=0.5, ok=ok))


@pytest.mark.parametrize("delta", NOT_REAL, ids=ids(NOT_REAL))
def test_override_percent_rejects(delta):
    from cobotsafe.monitor.outputs import override_percent

    with pytest.raises(ValueError, match=r"^delta = .*: expected a number δ in \[0, 1\]"):
        override_percent(delta)


def test_override_percent_accepts_numpy_scalars():
    from cobotsafe.monitor.outputs import override_percent

    assert [override_percent(d) for d in (np.float32(0.5), np.float64(0.29), np.int64(1), np.uint8(0))] == \
        [50, 29, 100, 0]


@pytest.mark.parametrize("fraction", NOT_REAL, ids=ids(NOT_REAL))
def test_ur_speed_slider_rejects(fraction):
    from cobotsafe.monitor.ur_rtde_io import SpeedSlider

    slider = object.__new__(SpeedSlider)       # no controller: the check comes before anything is sent
    slider.host, slider.sent = "test", 0
    slider._io = SimpleNamespace(setSpeedSlider=lambda f: pytest.fail(f"sent {f!r}"))
    with pytest.raises(ValueError, match=r"^fraction = .*: expected a number in \[0, 1\]"):
        slider.set(fraction)
    assert slider.sent == 0


# ---------------------------------------------------------------------------------------------
# replay, simbag
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("rate", NOT_REAL_OR_NONE, ids=ids(NOT_REAL_OR_NONE))
def test_replay_rate_rejects(rate):
    from cobotsafe.monitor.replay import replay

    with pytest.raises(ValueError, match=r"^rate = .*: expected a number >= 0 \[Hz\]"):
        replay("/nonexistent-bag", "panda", rate=rate)


@pytest.mark.parametrize("value", NOT_FLAG, ids=ids(NOT_FLAG))
@pytest.mark.parametrize("name", ("progress", "keep_outputs", "strict"))
def test_replay_flags_reject(name, value):
    from cobotsafe.monitor.replay import replay

    with pytest.raises(ValueError, match=rf"^{name} = .*: expected True or False"):
        replay("/nonexistent-bag", "panda", **{name: value})


@pytest.mark.parametrize("rate", [np.float32(30.0), np.int64(0), np.uint8(30)], ids=ids([np.float32(30.0), np.int64(0),
                                                                                         np.uint8(30)]))
def test_replay_accepts_numpy_rates_and_bools(rate):
    from cobotsafe.monitor.bag import BagError
    from cobotsafe.monitor.replay import replay

    with pytest.raises(BagError, match="does not exist"):       # past every check, at the bag
        replay("/nonexistent-bag", "panda", rate=rate, progress=np.bool_(False), strict=np.bool_(True))


@pytest.fixture
def no_robot_load(monkeypatch):
    monkeypatch.setattr(cs.robots, "load", sentinel)


@pytest.mark.parametrize("value", NOT_REAL, ids=ids(NOT_REAL))
@pytest.mark.parametrize("name", ("duration", "cloud_rate", "joint_rate", "cloud_delay", "joint_delay", "start",
                                  "task_offset"))
def test_record_scene_numbers_reject(no_robot_load, name, value):
    from cobotsafe.monitor.simbag import record_scene

    with pytest.raises(ValueError, match=rf"^{name} = .*: expected a"):
        record_scene("baxter", **{name: value})


@pytest.mark.parametrize("value", NOT_REAL_OR_NONE, ids=ids(NOT_REAL_OR_NONE))
def test_record_scene_peak_speed_rejects(no_robot_load, value):
    from cobotsafe.monitor.simbag import record_scene

    with pytest.raises(ValueError, match=r"^peak_speed = .*: expected a speed > 0 \[m/s\] or None"):
        record_scene("baxter", peak_speed=value)


@pytest.mark.parametrize("seed", NOT_INTEGER, ids=ids(NOT_INTEGER))
def test_record_scene_seed_rejects(no_robot_load, seed):
    from cobotsafe.monitor.simbag import record_scene

    with pytest.raises(ValueError, match=r"^seed = .*: expected an integer"):
        record_scene("baxter", seed=seed)


def test_record_scene_accepts_numpy_scalars(no_robot_load):
    from cobotsafe.monitor.simbag import record_scene

    with pytest.raises(Loaded):
        record_scene("baxter", seed=np.int64(1), duration=np.float32(1.0), cloud_rate=np.int64(10),
                     joint_rate=np.float64(50.0), cloud_delay=np.float32(0.02), joint_delay=np.int64(0),
                     start=np.uint8(100), peak_speed=np.float32(0.25), task_offset=np.float32(0.5))


# ---------------------------------------------------------------------------------------------
# Robot.random_velocity, Robot.segments(validate=)
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("fraction", NOT_REAL, ids=ids(NOT_REAL))
def test_random_velocity_fraction_rejects(panda, fraction):
    with pytest.raises(ValueError, match=r"^fraction = .*: expected a number"):
        panda.random_velocity(1, fraction)


@pytest.mark.parametrize("fraction", NUMPY_REAL, ids=ids(NUMPY_REAL))
def test_random_velocity_fraction_accepts_numpy_scalars(panda, fraction):
    got = panda.random_velocity(1, fraction)
    assert got.dtype == np.float64
    np.testing.assert_array_equal(got, panda.random_velocity(1, float(fraction)))


@pytest.mark.parametrize("validate", NOT_FLAG, ids=ids(NOT_FLAG))
def test_segments_validate_flag_rejects(panda, validate):
    q, dq = 0.5 * (panda.lower + panda.upper), np.zeros(panda.nq)
    with pytest.raises(ValueError, match=r"^validate = .*: expected True or False"):
        panda.segments(q, dq, validate=validate)
    assert len(panda.segments(q, dq, validate=np.bool_(False))) == len(panda)


# ---------------------------------------------------------------------------------------------
# cobotsafe.human: the body, motions, camera, default scene
# ---------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def body():
    pytest.importorskip("pinocchio")
    pytest.importorskip("open3d")
    from cobotsafe.human import HumanBody

    return HumanBody.load()


@pytest.mark.parametrize("value", NOT_REAL, ids=ids(NOT_REAL))
def test_body_configuration_rejects(body, value):
    with pytest.raises(ValueError, match=r"^angles\['left_elbow_Z'\] = .*: expected an angle \[rad\]"):
        body.configuration({"left_elbow_Z": value})


def test_body_configuration_accepts_numpy_scalars(body):
    q = body.configuration({"left_elbow_Z": np.float32(0.5), "right_elbow_Z": np.int64(1)})
    np.testing.assert_array_equal(q, body.configuration({"left_elbow_Z": float(np.float32(0.5)), "right_elbow_Z": 1.0}))


@pytest.mark.parametrize("which", ("q", "dq", "base", "base_twist"))
@pytest.mark.parametrize("bad, holds", BAD_ARRAYS, ids=BAD_ARRAY_IDS)
def test_body_pose_arrays_reject(body, which, bad, holds):
    args = dict(q=np.zeros(body.nq), base=np.eye(4), dq=np.zeros(body.nq), base_twist=np.zeros(6))
    args[which] = bad(args[which])
    with pytest.raises(ValueError, match=rf"^{which} could not be read as an array of floats: it holds {holds}"):
        body.pose(**args)


def test_body_pose_accepts_integer_and_float32_arrays(body):
    want = body.pose(np.zeros(body.nq), np.eye(4), np.zeros(body.nq), np.zeros(6))
    got = body.pose(np.zeros(body.nq, np.int64), np.eye(4, dtype=np.int8), np.zeros(body.nq, np.float32),
                    [0, 0, 0, 0, 0, 0])
    np.testing.assert_array_equal(got.translation, want.translation)
    np.testing.assert_array_equal(got.linear_velocity, want.linear_velocity)


@pytest.mark.parametrize("value", NOT_REAL, ids=ids(NOT_REAL))
@pytest.mark.parametrize("name", ("x", "y", "heading", "floor"))
def test_body_standing_rejects(body, name, value):
    with pytest.raises(ValueError, match=rf"^{name} = .*: expected a"):
        body.standing(**{name: value})


def test_body_standing_accepts_numpy_scalars(body):
    np.testing.assert_array_equal(body.standing(np.float32(1.5), np.int64(0), np.float64(np.pi), np.uint8(0)),
                                  body.standing(1.5, 0.0, np.pi, 0.0))


@pytest.mark.parametrize("density", NOT_REAL_OR_NONE, ids=ids(NOT_REAL_OR_NONE))
def test_body_sample_density_rejects(body, density):
    with pytest.raises(ValueError, match=r"^density = .*: expected a"):
        body.sample_surface(density=density)


@pytest.mark.parametrize("count", [v for v in NOT_INTEGER if v is not None], ids=ids([v for v in NOT_INTEGER
                                                                                      if v is not None]))
def test_body_sample_count_rejects(body, count):
    with pytest.raises(ValueError, match=r"^count = .*: expected an integer"):
        body.sample_surface(count)


def test_body_sample_accepts_numpy_scalars(body):
    assert len(body.sample_surface(density=np.float32(100.0), rng=1)) == math.ceil(float(np.float32(100.0)) * body.area)
    assert len(body.sample_surface(np.uint16(7), rng=1)) == 7


def test_mapping_split_bounds_follow_the_rule():
    import copy
    import tomllib
    from importlib import resources

    from cobotsafe.human.body import read_mapping

    table = tomllib.loads(resources.files("cobotsafe").joinpath("data/human_regions.toml").read_text())
    part = next(i for i, p in enumerate(table["part"]) if "split" in p)
    key = next(k for k in table["part"][part]["split"][0] if k != "region")

    def with_bound(value):
        changed = copy.deepcopy(table)
        changed["part"][part]["split"][0][key] = value
        return changed

    for bad in (True, np.bool_(False), "0.1", 0.1 + 0j, None):
        with pytest.raises(ValueError, match=rf"^mapping: part {part}\.split\[0\]\.{key} = .*: expected a finite "
                                             rf"number \[m\]"):
            read_mapping(with_bound(bad))
    bound = table["part"][part]["split"][0][key]
    _, want = read_mapping(with_bound(float(np.float32(bound))))
    _, got = read_mapping(with_bound(np.float32(bound)))
    assert [(s.lo.tolist(), s.hi.tolist()) for r in got for s in r.splits] == \
        [(s.lo.tolist(), s.hi.tolist()) for r in want for s in r.splits]


@pytest.fixture(scope="module")
def still(body):
    from cobotsafe.human.motion import stand_sway

    return stand_sway(body, duration=1.0, rate=5.0)


@pytest.mark.parametrize("i", NOT_INTEGER, ids=ids(NOT_INTEGER))
def test_trajectory_pose_index_rejects(body, still, i):
    with pytest.raises(ValueError, match=r"^i = .*: expected a sample index"):
        still.pose(body, i)


def test_trajectory_pose_accepts_numpy_integers(body, still):
    np.testing.assert_array_equal(still.pose(body, np.int64(2)).q, still.pose(body, 2).q)


@pytest.mark.parametrize("value", NOT_REAL, ids=ids(NOT_REAL))
@pytest.mark.parametrize("name", ("duration", "rate"))
def test_motion_times_reject(body, name, value):
    from cobotsafe.human.motion import stand_sway

    with pytest.raises(ValueError, match=rf"^{name} = .*: expected a finite number > 0"):
        stand_sway(body, **{name: value})


def test_motions_accept_numpy_scalars(body):
    from cobotsafe.human.motion import reach, stand_sway

    got = stand_sway(body, duration=np.float32(1.0), rate=np.int64(5), seed=2)
    np.testing.assert_array_equal(got.q, stand_sway(body, duration=1.0, rate=5.0, seed=2).q)
    assert len(reach(body, rate=np.float32(5.0))) == len(reach(body, rate=5.0))


@pytest.fixture(scope="module")
def camera():
    pytest.importorskip("open3d")
    from cobotsafe.human import DepthCamera

    return DepthCamera.look_at((-1.0, 0.0, 1.2), (1.0, 0.0, 1.0), width=8, height=6)


def tiny_camera(**kwargs):
    from cobotsafe.human import DepthCamera

    return DepthCamera(np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]), (0.0, 0.0, 1.0),
                       **dict(dict(width=8, height=6), **kwargs))


@pytest.mark.parametrize("value", NOT_REAL_OR_NONE, ids=ids(NOT_REAL_OR_NONE))
@pytest.mark.parametrize("name", ("fx", "fy", "cx", "cy", "min_range", "max_range"))
def test_camera_intrinsics_reject(name, value):
    pytest.importorskip("open3d")
    with pytest.raises(ValueError, match=rf"^camera {name} = .*: expected a"):
        tiny_camera(**{name: value})


def test_camera_intrinsics_accept_numpy_scalars():
    pytest.importorskip("open3d")
    got = tiny_camera(fx=np.float32(300.0), fy=np.int64(300), cx=np.float32(4.0), cy=np.uint8(3),
                      min_range=np.float32(0.5), max_range=np.int64(4))
    want = tiny_camera(fx=300.0, fy=300.0, cx=4.0, cy=3.0, min_range=0.5, max_range=4.0)
    assert (got.fx, got.fy, got.cx, got.cy, got.min_range, got.max_range) == \
        (want.fx, want.fy, want.cx, want.cy, want.min_range, want.max_range)
    assert all(type(v) is float for v in (got.fx, got.fy, got.cx, got.cy, got.min_range, got.max_range))
    np.testing.assert_array_equal(got.directions, want.directions)


@pytest.mark.parametrize("bad, holds", BAD_ARRAYS, ids=BAD_ARRAY_IDS)
def test_camera_pose_arrays_reject(bad, holds):
    pytest.importorskip("open3d")
    from cobotsafe.human import DepthCamera

    R, p = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]), np.array([0.0, 0.0, 1.0])
    for name, args in (("camera rotation", (bad(R), p)), ("camera position", (R, bad(p)))):
        with pytest.raises(ValueError, match=rf"^{name} could not be read as an array of floats: it holds {holds}"):
            DepthCamera(*args, width=8, height=6)
    for name in ("position", "target", "up"):
        args = dict(position=p, target=np.array([1.0, 0.0, 1.0]), up=np.array([0.0, 0.0, 1.0]))
        args[name] = bad(args[name])
        with pytest.raises(ValueError, match=rf"^look_at: {name} could not be read as an array of floats: it holds "
                                             rf"{holds}"):
            DepthCamera.look_at(**args, width=8, height=6)


@pytest.mark.parametrize("bad, holds", BAD_ARRAYS, ids=BAD_ARRAY_IDS)
def test_camera_project_points_reject(camera, bad, holds):
    with pytest.raises(ValueError, match=rf"^points could not be read as an array of floats: it holds {holds}"):
        camera.project(bad(np.ones((2, 3))))


def test_camera_project_accepts_integer_points(camera):
    got = camera.project(np.ones((2, 3), np.int64))
    want = camera.project(np.ones((2, 3)))
    for g, w in zip(got, want):
        np.testing.assert_array_equal(g, w)


@pytest.mark.parametrize("bad, holds", BAD_ARRAYS, ids=BAD_ARRAY_IDS)
@pytest.mark.parametrize("name", ("a", "b", "radius"))
def test_capsules_reject(name, bad, holds):
    pytest.importorskip("open3d")
    from cobotsafe.human import Capsules

    args = dict(a=np.zeros((2, 3)), b=np.ones((2, 3)), radius=np.array([0.1, 0.2]))
    args[name] = bad(args[name])
    with pytest.raises(ValueError, match=rf"^capsules: {name} could not be read as an array of floats: it holds "
                                         rf"{holds}"):
        Capsules(**args)


@pytest.mark.parametrize("radius", [True, np.bool_(True), "0.1", 0.1 + 0j], ids=ids([True, np.bool_(True), "0.1",
                                                                                   0.1 + 0j]))
def test_capsules_scalar_radius_rejects(radius):
    pytest.importorskip("open3d")
    from cobotsafe.human import Capsules

    with pytest.raises(ValueError, match=r"^capsules: radius could not be read as an array of floats"):
        Capsules(np.zeros((2, 3)), np.ones((2, 3)), radius)


def test_capsules_accept_integers_and_numpy_scalars():
    pytest.importorskip("open3d")
    from cobotsafe.human import Capsules

    got = Capsules(np.zeros((2, 3), np.int64), np.ones((2, 3), np.float32), np.float32(0.5))
    np.testing.assert_array_equal(got.radius, [0.5, 0.5])
    assert got.a.dtype == got.b.dtype == got.radius.dtype == np.float64


@pytest.mark.parametrize("bad, holds", BAD_ARRAYS, ids=BAD_ARRAY_IDS)
def test_static_occluder_vertices_reject(bad, holds):
    pytest.importorskip("open3d")
    from cobotsafe.human import StaticOccluders

    v, f = np.eye(3), np.array([[0, 1, 2]])
    with pytest.raises(ValueError, match=rf"^occluder mesh 0: vertices could not be read as an array of floats: it "
                                         rf"holds {holds}"):
        StaticOccluders([(bad(v), f)])
    assert StaticOccluders([(np.eye(3, dtype=np.int64), f)]).count == 1


@pytest.fixture(scope="module")
def posed(body):
    return body.pose(np.zeros(body.nq), body.standing(1.0, 0.0, np.pi))


@pytest.mark.parametrize("value", NOT_REAL, ids=ids(NOT_REAL))
@pytest.mark.parametrize("name", ("noise_std", "noise_quadratic"))
def test_camera_capture_noise_rejects(camera, posed, name, value):
    with pytest.raises(ValueError, match=rf"^{name} = .*: expected a finite number >= 0"):
        camera.capture(posed, **{name: value})


@pytest.mark.parametrize("value", NOT_FLAG, ids=ids(NOT_FLAG))
def test_camera_capture_depth_image_flag_rejects(camera, posed, value):
    with pytest.raises(ValueError, match=r"^depth_image = .*: expected True or False"):
        camera.capture(posed, depth_image=value)


def test_camera_capture_accepts_numpy_scalars(camera, posed):
    got = camera.capture(posed, noise_std=np.float32(0.001), noise_quadratic=np.int64(0), rng=3,
                         depth_image=np.bool_(True))
    want = camera.capture(posed, noise_std=float(np.float32(0.001)), noise_quadratic=0.0, rng=3, depth_image=True)
    np.testing.assert_array_equal(got.cloud.points, want.cloud.points)
    np.testing.assert_array_equal(got.depth, want.depth)


@pytest.fixture
def no_scene_load(monkeypatch):
    """default_scene and the simulator's BodyScene load their robot / body model after their checks."""
    from cobotsafe.human.body import HumanBody

    monkeypatch.setattr(cs.robots, "load", sentinel)
    monkeypatch.setattr(HumanBody, "load", classmethod(sentinel))


@pytest.mark.parametrize("distance", NOT_REAL_OR_NONE, ids=ids(NOT_REAL_OR_NONE))
def test_default_scene_distance_rejects(no_scene_load, distance):
    from cobotsafe.human import default_scene

    with pytest.raises(ValueError, match=r"^distance = .*: expected a distance \[m\]"):
        default_scene("baxter", distance=distance)


@pytest.mark.parametrize("value", NOT_FLAG, ids=ids(NOT_FLAG))
def test_default_scene_human_velocity_flag_rejects(no_scene_load, value):
    from cobotsafe.human import default_scene

    with pytest.raises(ValueError, match=r"^human_velocity = .*: expected True or False"):
        default_scene("baxter", human_velocity=value)


def test_default_scene_accepts_numpy_scalars(no_scene_load):
    from cobotsafe.human import default_scene

    with pytest.raises(Loaded):
        default_scene("baxter", distance=np.float32(1.2), human_velocity=np.bool_(True))


# ---------------------------------------------------------------------------------------------
# cobotsafe.sim: SimParams, the simulator's person, reproduce
# ---------------------------------------------------------------------------------------------
SIM_REAL = ("duration", "sensor_rate", "latency", "stop_time", "ramp_up_time", "min_distance", "command_margin",
            "velocity_fraction", "accel_per_velocity", "dwell", "human_speed", "perception_gap", "allowance_spacing",
            "c_scale", "sample_period", "r_max_distance", "contact_step")
SIM_OPTIONAL = ("human_peak_speed", "human_distance")
SIM_INTEGER = ("processors", "cameras", "max_points", "audit_grid")


@pytest.mark.parametrize("value", NOT_REAL, ids=ids(NOT_REAL))
@pytest.mark.parametrize("name", SIM_REAL + SIM_OPTIONAL)
def test_sim_params_numbers_reject(name, value):
    from cobotsafe.sim.params import SimParams

    if value is None and name in SIM_OPTIONAL:
        pytest.skip(f"{name}=None is meaningful")
    with pytest.raises(ValueError, match=rf"^SimParams\.{name} = .*: expected a"):
        SimParams(**{name: value}).check()


@pytest.mark.parametrize("value", NOT_INTEGER, ids=ids(NOT_INTEGER))
@pytest.mark.parametrize("name", SIM_INTEGER)
def test_sim_params_integers_reject(name, value):
    from cobotsafe.sim.params import SimParams

    with pytest.raises(ValueError, match=rf"^SimParams\.{name} = .*: expected"):
        SimParams(**{name: value}).check()


def test_sim_params_accept_numpy_scalars_as_python_numbers():
    from cobotsafe.sim.params import SimParams

    numbers = dict(duration=np.float32(10.0), latency=np.float64(0.12), min_distance=np.float32(0.05),
                   command_margin=np.float32(0.01), human_peak_speed=np.float32(0.25), human_distance=np.int64(1),
                   c_scale=np.int64(1), processors=np.int64(2), cameras=np.uint8(1), max_points=np.int32(100),
                   audit_grid=np.int64(5), allowance_spacing=np.float32(0.04))
    got = SimParams(**numbers).check()
    want = SimParams(**{k: (int(v) if isinstance(v, np.integer) and k in SIM_INTEGER else float(v))
                        for k, v in numbers.items()}).check()
    assert got == want
    for name in numbers:
        assert type(getattr(got, name)) is (int if name in SIM_INTEGER else float), name


@pytest.mark.parametrize("name, value, message", [
    ("seed", 2.7, r"seed = 2\.7: expected an integer \(int or NumPy integer, not bool or float\)"),
    ("seed", True, r"seed = True: expected an integer \(int or NumPy integer, not bool or float\)"),
    ("duration", "5", r"duration = '5': expected a time > 0 \[s\]"),
    ("duration", True, r"duration = True: expected a time > 0 \[s\]"),
    ("min_distance", "0.05", r"min_distance = '0\.05': expected a distance >= 0 \[m\]"),
    ("min_distance", np.bool_(True), r"min_distance = .*True.*: expected a distance >= 0 \[m\]"),
    ("peak_speed", True, r"peak_speed = True: expected a finite number > 0 \[m/s\] or None"),
    ("peak_speed", "0.25", r"peak_speed = '0\.25': expected a finite number > 0 \[m/s\] or None"),
    ("spacing", "0.04", r"spacing = '0\.04': expected a grid spacing > 0 \[m\] or None"),
    ("spacing", 0.04 + 0j, r"spacing = .*: expected a grid spacing > 0 \[m\] or None"),
    ("cameras", 1.0, r"cameras = 1\.0: expected 1 \(behind the robot\) or 2 \(and one overhead\)"),
    ("cameras", True, r"cameras = True: expected 1 \(behind the robot\) or 2 \(and one overhead\)"),
    ("surface_points", 8000.0, r"surface_points = 8000\.0: expected an integer >= 0"),
])
def test_sim_person_rejects(no_scene_load, name, value, message):
    from cobotsafe.sim.human import make_scene

    args = dict(seed=1, duration=5.0, min_distance=0.05)
    if name == "surface_points":
        from cobotsafe.contact import ContactModel
        from cobotsafe.sim.human import BodyScene

        with pytest.raises(ValueError, match=rf"^{message}$"):
            BodyScene("baxter", 1, 5.0, ContactModel(), 0.05, surface_points=value)
        return
    args[name] = value
    with pytest.raises(ValueError, match=rf"^{message}$"):
        make_scene("baxter", args.pop("seed"), args.pop("duration"), **args)


def test_sim_person_accepts_numpy_scalars(no_scene_load):
    from cobotsafe.sim.human import make_scene

    with pytest.raises(Loaded):
        make_scene("baxter", np.int64(1), np.float32(5.0), c_scale=np.float32(1.0), min_distance=np.float32(0.05),
                   peak_speed=np.float32(0.25), spacing=np.float64(0.04), cameras=np.int64(2))


@pytest.mark.parametrize("name, value, message", [
    ("seed", np.float64(3.0), r"seed = .*3\.0.*: expected an integer >= 0"),
    ("seed", True, r"seed = True: expected an integer >= 0"),
    ("quick", "no", r"quick = 'no': expected True or False"),
    ("quick", 1, r"quick = 1: expected True or False"),
    ("progress", None, r"progress = None: expected True or False"),
    ("processes", 2.0, r"processes = 2\.0: expected an integer >= 1 or None"),
])
def test_reproduce_rejects(monkeypatch, tmp_path, name, value, message):
    module = importlib.import_module("cobotsafe.sim.reproduce")

    monkeypatch.setattr(module, "run_specs", sentinel)
    with pytest.raises(ValueError, match=rf"^{message}$"):
        module.reproduce("baxter", out=tmp_path, **{name: value})


def test_reproduce_accepts_numpy_scalars(monkeypatch, tmp_path):
    module = importlib.import_module("cobotsafe.sim.reproduce")

    monkeypatch.setattr(module, "run_specs", sentinel)
    with pytest.raises(Loaded):
        module.reproduce("baxter", quick=np.bool_(True), seed=np.int64(3), out=tmp_path, processes=np.int64(1),
                         progress=np.bool_(False))


# ---------------------------------------------------------------------------------------------
# cobotsafe.view: frames, the follower, the recorder, the simulator's scene
# ---------------------------------------------------------------------------------------------
def frame_args():
    return dict(q=np.zeros(2), segments_a=np.zeros((1, 3)), segments_b=np.ones((1, 3)), radius=np.array([0.1]),
                points=np.ones((2, 3)), labels=np.array([0, 1]), point_delta=np.array([0.5, 1.0]), delta=0.5,
                t=1.0, nq=2, segments=1)


@pytest.mark.parametrize("bad, holds", BAD_ARRAYS, ids=BAD_ARRAY_IDS)
@pytest.mark.parametrize("name", ("q", "segments_a", "radius", "points", "point_delta"))
def test_view_frame_arrays_reject(name, bad, holds):
    from cobotsafe.view import ViewFrame

    args = frame_args()
    args[name] = bad(args[name])
    with pytest.raises(ValueError, match=rf"^{name} could not be read as an array of floats: it holds {holds}"):
        ViewFrame.build(**args)


def test_view_frame_accepts_integer_and_float32_arrays():
    from cobotsafe.view import ViewFrame

    args = frame_args()
    got = ViewFrame.build(**dict(args, q=np.zeros(2, np.int64), points=np.ones((2, 3), np.float32),
                                 radius=np.float32(0.1), delta=np.float32(0.5), t=np.int64(1)))
    want = ViewFrame.build(**dict(args, radius=float(np.float32(0.1))))
    np.testing.assert_array_equal(got.points, want.points)
    np.testing.assert_array_equal(got.radius, want.radius)
    assert got.points.dtype == np.float64 and got.delta == 0.5 and got.t == 1.0


@pytest.mark.parametrize("value", NOT_REAL_OR_NONE, ids=ids(NOT_REAL_OR_NONE))
@pytest.mark.parametrize("name", ("max_rate", "pace"))
def test_follower_rates_reject(name, value):
    from cobotsafe.view import MonitorFollower

    with pytest.raises(ValueError, match=rf"^{name} = .*: expected a"):
        MonitorFollower(None, None, **{name: value})


def test_follower_accepts_numpy_scalars():
    from cobotsafe.view import MonitorFollower

    follower = MonitorFollower(None, None, max_rate=np.float32(20.0), pace=np.int64(2))
    assert follower.period == 1.0 / 20.0 and follower.pace == 2.0 and type(follower.pace) is float


@pytest.mark.parametrize("value", NOT_REAL_OR_NONE, ids=ids(NOT_REAL_OR_NONE))
def test_recorder_max_rate_rejects(tmp_path, value):
    pytest.importorskip("rerun")
    from cobotsafe.view.recording import RrdRecorder

    path = tmp_path / "x.rrd"
    with pytest.raises(ValueError, match=r"^max_rate = .*: expected a frame rate > 0 \[Hz\]"):
        RrdRecorder(path, SimpleNamespace(), max_rate=value)
    assert not path.exists()          # checked before the file is made


@pytest.mark.parametrize("name, value, message", [
    ("duration", True, r"duration = True: expected a time > 0 \[s\]"),
    ("duration", "60", r"duration = '60': expected a time > 0 \[s\]"),
    ("seed", 1.5, r"seed = 1\.5: expected an integer \(int or NumPy integer, not bool or float\)"),
    ("seed", "1", r"seed = '1': expected an integer \(int or NumPy integer, not bool or float\)"),
    ("closed_loop", "no", r"closed_loop = 'no': expected True or False"),
    ("closed_loop", 0, r"closed_loop = 0: expected True or False"),
])
def test_sim_scene_rejects(no_robot_load, name, value, message):
    pytest.importorskip("open3d")
    from cobotsafe.view.sim_scene import SimScene

    with pytest.raises(ValueError, match=rf"^{message}$"):
        SimScene("baxter", **{name: value})


def test_sim_scene_accepts_numpy_scalars(no_robot_load):
    pytest.importorskip("open3d")
    from cobotsafe.view.sim_scene import SimScene

    with pytest.raises(Loaded):
        SimScene("baxter", seed=np.int64(1), duration=np.float32(5.0), closed_loop=np.bool_(True))
