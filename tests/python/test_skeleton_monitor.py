"""Skeletons in the monitor (docs/monitor.md, docs/human.md §11): the track filter and its checks, the [skeleton]
section, Monitor.skeleton (several people, fused with a cloud), the stop reasons, and bags end to end (PoseArray
and cobotsafe_msgs/Keypoints from the simulator's body model, replayed).

Every monitor here has timer = 0 (no overrun whatever the machine's load). The delta of an accepted frame is
checked against an independent recomputation: the allowance computed here from the documented formula
(e_h = speed x (age + latency) + covering radius + keypoint error), the capsules sampled, the kernel called.
"""

from __future__ import annotations

import math
import re
import tomllib

import numpy as np
import pytest

pytest.importorskip("pinocchio")
pytest.importorskip("open3d")

import cobotsafe as cs  # noqa: E402
from cobotsafe.contact import ContactModel  # noqa: E402
from cobotsafe.human.keypoints import keypoint_set  # noqa: E402
from cobotsafe.human.skeleton import capsule_body, keypoints_of, part_coefficients, sample_surface  # noqa: E402
from cobotsafe.human.track import SkeletonTracker, TrackFault, TrackLimits  # noqa: E402
from cobotsafe.monitor import Monitor, load_config  # noqa: E402
from cobotsafe.monitor.config import cell_path  # noqa: E402
from cobotsafe.monitor.monitor import allowance_radii  # noqa: E402
from cobotsafe.regions import region_names  # noqa: E402

import skeleton_reference as R  # noqa: E402

KSET = keypoint_set("coco17")


def neutral_keypoints(x=0.9, y=0.0, heading=math.pi, scale=1.0):
    b = R.body()
    kp = keypoints_of(KSET, b.pose(np.zeros(b.nq), b.standing(x, y, heading, floor=-0.95)))
    centre = kp.mean(axis=0)
    return centre + scale * (kp - centre)


# -- the track ------------------------------------------------------------------------------------
def test_velocity_is_the_least_squares_slope_and_waits_for_the_window():
    rng = np.random.default_rng(1)
    tr = SkeletonTracker(KSET, TrackLimits(velocity_window=0.1, min_frames=3))
    v = np.array([0.8, -0.3, 0.1])                      # [m/s]
    kp0 = neutral_keypoints()
    speeds = []
    for k in range(8):
        t = 10.0 + k / 30
        frame = tr.update(t, (kp0 + v * (t - 10.0) + rng.normal(0, 1e-4, kp0.shape))[None], [7])
        speeds.append(frame.people[0].speed)
    assert speeds[0] is None and speeds[1] is None and speeds[2] is not None
    assert frame.people[0].frames == 4                   # 0.1 s at 30 Hz: this frame and the three before
    assert speeds[-1] == pytest.approx(np.linalg.norm(v), abs=0.02)
    assert frame.people[0].scale == pytest.approx(1.0, abs=1e-3)     # noise 0.1 mm; lengths stored to 0.1 mm


def test_the_person_size_is_measured_from_the_bones():
    tr = SkeletonTracker(KSET)
    frame = tr.update(1.0, neutral_keypoints(scale=1.12)[None], [0])
    assert frame.people[0].scale == pytest.approx(1.12, rel=1e-6)
    body = capsule_body(KSET, frame.people[0].keypoints, scale=frame.people[0].scale)
    np.testing.assert_allclose(body.radius, 1.12 * np.array([p.radius for p in KSET.parts]))
    with pytest.raises(TrackFault, match=r"size 0.500 x the body model .*expected 0.75 to 1.3") as err:
        SkeletonTracker(KSET).update(1.0, neutral_keypoints(scale=0.5)[None], [0])
    assert err.value.reason == "bone_length"


@pytest.mark.parametrize("fault, reason, message", [
    ("nan", "lost", r"person 3 \(entry 0\): keypoint 9 \(left_wrist\) is missing: position \[nan"),
    ("confidence", "lost", r"keypoint 4 \(right_ear\) is missing: confidence 0.1 < skeleton.min_confidence = 0.3"),
    ("stretch", "bone_length", r"bone left_forearm is .* expected within skeleton.bone_tolerance = 0.25"),
    ("jump", "jump", r"keypoint 10 \(right_wrist\) moved at 1[0-9].\d+ m/s .*max_keypoint_speed = 6 m/s"),
])
def test_a_bad_frame_is_rejected_with_its_reason_and_leaves_the_tracks(fault, reason, message):
    tr = SkeletonTracker(KSET)
    kp = neutral_keypoints()
    tr.update(1.0, kp[None], [3])
    bad = kp.copy()
    conf = None
    if fault == "nan":
        bad[9] = np.nan
    elif fault == "confidence":
        conf = np.ones((1, 17))
        conf[0, 4] = 0.1
    elif fault == "stretch":
        bad[9] = bad[7] + 1.5 * (bad[9] - bad[7])
    else:
        bad[10] += [0.4, 0.0, 0.0]
    with pytest.raises(TrackFault, match=message) as err:
        tr.update(1.0 + 1 / 30, bad[None], [3], conf)
    assert err.value.reason == reason
    # the track still holds the good frame: the next good one is checked against it (no jump: it is still)
    frame = tr.update(1.0 + 2 / 30, kp[None], [3])
    assert frame.people[0].frames == 2


def test_a_gap_restarts_the_track():
    tr = SkeletonTracker(KSET, TrackLimits(max_gap=0.1))
    kp = neutral_keypoints()
    tr.update(1.0, kp[None], [0])
    far = kp + [0.5, 0, 0]                 # 2.5 m/s over the 0.2 s gap is no jump anyway; 0.5 m in 0.2 s
    frame = tr.update(1.2, far[None], [0])
    assert frame.people[0].frames == 1     # restarted: no velocity yet


# -- the monitor ----------------------------------------------------------------------------------
def cell(**skeleton):
    raw = tomllib.loads(cell_path("baxter").read_text())
    raw["outputs"] = []
    raw["skeleton"] = {"keypoint_set": "coco17", **skeleton}
    return raw


def monitor(**skeleton):
    cfg = load_config(cell(**skeleton))
    return Monitor(R.robot(), cfg, timer=lambda: 0.0)


@pytest.mark.parametrize("key, value, message", [
    ("sampling", "grid", "skeleton.sampling = 'grid': expected one of 'surface', 'axis'"),
    ("keypoint_set", "coco18", "skeleton.keypoint_set = 'coco18': keypoint set 'coco18': neither a bundled set"),
    ("max_age", 0.005, "skeleton.max_age = 0.005 s is shorter than the cycle period 1 / cycle.rate = 0.01 s"),
    ("epsilon", 0.0, "skeleton.epsilon = 0.0: expected a number >= 0.001"),
    ("colour", 1, "skeleton.colour"),
    ("min_frames", 1, "skeleton.min_frames = 1: expected an integer in [2, 1000]"),
    ("topic", "/cobotsafe/human_cloud", "skeleton.topic = '/cobotsafe/human_cloud' is also inputs.cloud_topic: "
                                        "expected a topic of its own"),
])
def test_bad_skeleton_sections_name_the_key(key, value, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        load_config(cell(**{key: value}))


def expected_delta(q, dq, people, speeds, age, cfg, eps=0.02, keypoint_error=0.02):
    """The monitor's delta recomputed: capsules, samples, e_h by the documented formula, allowance, kernel."""
    model = ContactModel(cfg.contact.model)
    cp, hp, _ = part_coefficients(KSET, model, region_names())
    pts, ks = [], []
    for kp in people:
        p, k, _ = sample_surface(capsule_body(KSET, kp), eps)
        pts.append(p)
        ks.append(k)
    pts, ks = np.concatenate(pts), np.concatenate(ks)
    wd, safety = cfg.watchdog, cfg.safety
    latency = wd.max_compute_time + safety.actuation_delay + wd.clock_tolerance
    e_h = max(speeds) * (age + latency) + eps + keypoint_error
    seg = R.robot().segments(q, dq)
    c_table, h_table = model.coefficients(cfg.regions)
    extra = allowance_radii(seg.radius, seg.va, seg.vb, seg.maa, seg.mbb, human_allowance=e_h,
                            robot_time=latency, criterion=safety.criterion, mode=safety.allowance,
                            stop_time=safety.stop_time, c_max=float(c_table.max()), h_max=float(h_table.max()))
    seg.radius = seg.radius + extra
    res = cs.scale(seg, pts, cp[ks], stop_time=safety.stop_time, min_distance=safety.min_distance,
                   criterion=safety.criterion)
    return res.delta, e_h


def test_a_skeleton_gives_the_recomputed_delta_iso_speed_first_then_the_measured_one():
    mon = monitor()
    cfg = mon.config
    rng = np.random.default_rng(5)
    q, dq, _ = R.scene(rng)
    kp = neutral_keypoints(x=0.75)
    v = np.array([-0.5, 0.0, 0.0])
    assert mon.step(0.5).reason == "no_joint_state"
    outs = []
    for k in range(6):
        t = 1.0 + k / 30
        mon.joint_state(t, q, dq)
        assert mon.skeleton(t, kp + v * (t - 1.0))
        outs.append((t, mon.step(t + 0.004)))
    # first two frames: no velocity yet -> ISO 13855's 1.6 m/s; then the measured 0.5 m/s + 0.5 margin
    for k, (t, out) in enumerate(outs):
        assert out.ok, out.detail
        speed = 1.6 if k < 2 else 0.5 + 0.5        # ISO 13855, then the measured speed + skeleton.speed_margin
        want, e_h = expected_delta(q, dq, [kp + v * (t - 1.0)], [speed], 0.004, cfg)
        assert out.kernel_delta == pytest.approx(want, abs=1e-9) and out.human_allowance == pytest.approx(e_h, abs=1e-9)
    assert outs[-1][1].points == mon.skeletons.count and outs[-1][1].region in region_names()


@pytest.mark.parametrize("fault, reason", [("nan", "lost"), ("jump", "jump"), ("stretch", "bone_length")])
def test_a_lost_or_implausible_track_stops_the_robot_with_its_reason(fault, reason):
    mon = monitor()
    q, dq, _ = R.scene(np.random.default_rng(2))
    kp = neutral_keypoints()
    mon.joint_state(1.0, q, dq)
    assert mon.skeleton(1.0, kp)
    assert mon.step(1.001).ok
    bad = kp.copy()
    if fault == "nan":
        bad[0] = np.nan
    elif fault == "jump":
        bad += [0.5, 0.0, 0.0]
    else:
        bad[16] = bad[14] + 1.35 * (bad[16] - bad[14])      # the right shank 35 % longer (the ankle at 4.6 m/s)
    assert not mon.skeleton(1.0 + 1 / 30, bad)
    out = mon.step(1.0 + 1 / 30 + 0.001)
    assert (out.ok, out.delta, out.reason) == (False, 0.0, "invalid_skeleton")
    assert reason in out.detail or {"lost": "missing", "jump": "moved at", "bone_length": "bone"}[reason] in out.detail
    assert mon.rejected == {f"skeleton.{reason}": 1}
    # a good frame afterwards: the track restarts, delta comes back through the ramp
    assert mon.skeleton(1.0 + 2 / 30, kp)
    mon.joint_state(1.0 + 2 / 30, q, dq)
    back = mon.step(1.0 + 2 / 30 + 0.001)
    assert back.ok and back.ramp_limit == 0.0


def test_no_skeleton_and_a_stale_one_stop_and_a_skeleton_cell_needs_no_cloud():
    mon = monitor(max_age=0.1)
    q, dq, _ = R.scene(np.random.default_rng(3))
    mon.joint_state(1.0, q, dq)
    assert mon.step(1.0).reason == "no_skeleton"
    mon.skeleton(1.0, neutral_keypoints())
    assert mon.step(1.01).ok                     # no cloud was ever given
    mon.joint_state(1.12, q, dq)
    out = mon.step(1.12)
    assert out.reason == "stale_skeleton" and "0.12" in out.detail
    with pytest.raises(ValueError, match="the cell has no \\[skeleton\\] section"):
        raw = cell()
        del raw["skeleton"]
        Monitor(R.robot(), load_config(raw), timer=lambda: 0.0).skeleton(1.0, neutral_keypoints())


def test_several_people_and_a_fused_cloud():
    rng = np.random.default_rng(8)
    q, dq, _ = R.scene(rng)
    a, b = neutral_keypoints(x=0.8, y=0.35), neutral_keypoints(x=0.7, y=-0.4, heading=math.pi - 0.4)
    t = 2.0

    def run(mon, people, ids=None, cloud=None):
        mon.joint_state(t, q, dq)
        if people is not None:
            assert mon.skeleton(t, people, ids=ids)
        if cloud is not None:
            assert mon.cloud(t, *cloud)
        return mon.step(t + 0.002)

    both = run(monitor(), np.stack([a, b]), ids=[4, 9])
    one_a, one_b = run(monitor(), a), run(monitor(), b)
    assert both.ok and both.kernel_delta == min(one_a.kernel_delta, one_b.kernel_delta)
    assert both.kernel_delta == expected_delta(q, dq, [a, b], [1.6], 0.002, monitor().config)[0]
    with pytest.raises(AssertionError):
        run(monitor(), np.stack([a, b]), ids=[4, 4])      # ids must be distinct
    # fused: the cell needs both streams; the kernel sees both; delta <= either alone
    posed = R.body().pose(np.zeros(R.body().nq), R.body().standing(1.0, 0.6, math.pi, floor=-0.95))
    cl = R.body().sample(posed, 3000, rng=1)
    fused = monitor(with_cloud=True)
    fused.joint_state(t, q, dq)
    fused.skeleton(t, a)
    assert fused.step(t + 0.002).reason == "no_cloud"
    out = run(monitor(with_cloud=True), a, cloud=(cl.points, cl.labels))
    raw = cell()
    del raw["skeleton"]
    cloud_only = Monitor(R.robot(), load_config(raw), timer=lambda: 0.0)
    alone = run(cloud_only, None, cloud=(cl.points, cl.labels))
    assert out.ok and out.points == 3000 + len(sample_surface(capsule_body(KSET, a), 0.02)[0])
    assert out.kernel_delta <= min(alone.kernel_delta, one_a.kernel_delta)


# -- bags end to end ------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def recording():
    from cobotsafe.monitor.simbag import record_scene

    return record_scene("baxter", seed=1, duration=1.0, keypoint_set="coco17")


@pytest.mark.parametrize("message", ["pose_array", "keypoints"])
def test_a_bag_of_skeletons_replays_as_the_monitor_fed_directly(recording, message, tmp_path):
    from dataclasses import replace as dc_replace

    from cobotsafe.monitor.replay import replay
    from cobotsafe.monitor.simbag import write_bag

    rec = dc_replace(recording, skeleton_message=message)
    write_bag(rec, tmp_path / "bag")
    raw = cell(message=message)
    raw["cycle"] = {"rate": 0.0, "step_on_cloud": True}
    mon = Monitor(R.robot(), load_config(raw), timer=lambda: 0.0)
    res = replay(tmp_path / "bag", raw, monitor=mon)
    assert res.accepted["skeleton"] == len(rec.skeletons) and "cloud" not in res.accepted and not res.rejected
    # the same frames offered directly to a fresh monitor, cycling where the replay cycled (after each frame)
    direct = Monitor(R.robot(), load_config(raw), timer=lambda: 0.0)
    joints = iter(rec.joints)
    j = next(joints)
    want = []
    for k in rec.skeletons:
        while j is not None and j.log_ns <= k.log_ns:
            direct.joint_state(j.stamp_ns * 1e-9, j.q, j.dq, received=j.log_ns * 1e-9)
            j = next(joints, None)
        direct.skeleton(k.stamp_ns * 1e-9, k.keypoints, received=k.log_ns * 1e-9)
        want.append(direct.step(k.log_ns * 1e-9).delta)
    got = res.delta[res.cloud_cycles]
    np.testing.assert_array_equal(got, np.array(want))
    assert (got > 0).any()


def test_shipped_skeleton_definitions_hash_as_ros_jazzy():
    """The shipped geometry_msgs definitions (the live PoseArray subscription) have the fields and the RIHS01
    hashes of rosbags' built-in Jazzy store; cobotsafe_msgs/Keypoints hashes the same by both implementations."""
    from rosbags import typesys

    from cobotsafe.monitor import zenoh_io as z

    ours = typesys.get_typestore(typesys.Stores.EMPTY)
    types = {}
    for name, text in z.message_definitions().items():
        types.update(typesys.get_types_from_msg(text, name))
    ours.register(types)
    jazzy = typesys.get_typestore(typesys.Stores.ROS2_JAZZY)
    for name in ("geometry_msgs/msg/Point", "geometry_msgs/msg/Quaternion", "geometry_msgs/msg/Pose",
                 "geometry_msgs/msg/PoseArray"):
        assert ours.fielddefs[name] == jazzy.fielddefs[name], name
        assert z.type_hash(name) == jazzy.hash_rihs01(name), name
    assert z.type_hash("cobotsafe_msgs/msg/Keypoints") == ours.hash_rihs01("cobotsafe_msgs/msg/Keypoints")


def test_the_commands_record_and_replay_a_skeleton_bag(tmp_path, capsys):
    """cobotsafe simbag --keypoints, then cobotsafe replay with the bundled baxter_skeleton cell: every skeleton
    frame is accepted and cycled on; the CSV has a row per cycle with the skeleton's points."""
    from cobotsafe.monitor.replay import main as replay_main
    from cobotsafe.monitor.replay import read_csv
    from cobotsafe.monitor.simbag import main as simbag_main

    bag = tmp_path / "skel"
    assert simbag_main(["--duration", "0.5", "--keypoints", "coco17", "--out", str(bag)]) == 0
    assert replay_main([str(bag), "--config", "baxter_skeleton", "--out", str(tmp_path / "r"), "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert "16 skeletons (coco17, pose_array) on /cobotsafe/skeletons" in text
    assert "accepted: joint_state 51, skeleton 16" in text and "rejected: none" in text
    assert "not read (topics the config does not map): /cobotsafe/human_cloud 16" in text   # with_cloud = false
    rows = read_csv(tmp_path / "r" / "delta.csv")
    assert len(rows["stamp"]) > 16
    assert (rows["points"] > 10000).sum() >= 10         # cycles on the skeleton's samples (13,400 a person)


def test_nobody_seen_is_an_empty_frame_and_bad_arrays_are_rejected():
    mon = monitor()
    q, dq, _ = R.scene(np.random.default_rng(4))
    mon.joint_state(1.0, q, dq)
    assert mon.skeleton(1.0, np.zeros((0, 17, 3)))          # a PoseArray of 0 poses: nobody in view
    out = mon.step(1.001)
    assert out.ok and out.points == 0 and out.kernel_delta == 1.0
    assert not mon.skeleton(1.01, np.zeros((2, 16, 3)))
    assert not mon.skeleton(1.02, np.zeros((9, 17, 3)))     # more than skeleton.max_people = 8
    assert not mon.skeleton(1.03, np.zeros((1, 17, 3)), ids=[0.5])
    assert not mon.skeleton(1.035, np.zeros((1, 17, 3)), confidence=np.ones(16))
    assert not mon.skeleton(1.036, np.zeros((1, 17, 3)), confidence="high")
    assert mon.rejected == {"skeleton.shape": 4, "skeleton.ids": 1}
    assert mon.watchdog.skeleton.detail.startswith("confidence of shape (): expected (1, 17) values")
    assert mon.step(1.04).reason == "invalid_skeleton"


def test_the_skeleton_monitor_never_above_the_cloud_monitor_on_the_simulators_scene():
    """End to end, monitor against monitor on the same scene: the simulator's person as its keypoints (a cell
    with [skeleton], the ISO speed throughout: min_frames never reached, keypoint_error 0 for exact keypoints)
    against the same person as the simulator's dense labelled surface cloud (the Baxter cell), the same joint
    states and ages: the skeleton's delta is never higher (docs/design.md §17: 0 excess measured)."""
    from cobotsafe.sim.human import make_scene
    from cobotsafe.sim.params import SimParams
    from cobotsafe.sim.trajectory import build_task

    traj = build_task(R.robot(), SimParams())
    person = make_scene("baxter", 2, 6.0)
    skel = monitor(keypoint_error=0.0, min_frames=1000, max_age=0.2)
    raw = cell()
    del raw["skeleton"]
    cloud = Monitor(R.robot(), load_config(raw), timer=lambda: 0.0)
    code = {r: i for i, r in enumerate(region_names())}
    compared = limited = 0
    for t in np.arange(0.0, 6.0, 0.1):
        q, dq, _ = traj.state(float(t))
        stamp = 10.0 + t
        skel.joint_state(stamp, q, dq)
        cloud.joint_state(stamp, q, dq)
        assert skel.skeleton(stamp, keypoints_of(KSET, person.pose(float(t))))
        surface = person.surface(float(t))
        assert cloud.cloud(stamp, surface.points, np.array([code[r] for r in surface.regions]))
        a, b = skel.step(stamp + 0.01), cloud.step(stamp + 0.01)
        assert a.ok and b.ok
        assert a.kernel_delta <= b.kernel_delta, (t, a.kernel_delta, b.kernel_delta)
        compared += 1
        limited += b.kernel_delta < 1.0
    assert compared == 60 and limited >= 10


def test_a_keypoint_set_file_beside_the_cell(tmp_path):
    """skeleton.keypoint_set as a path is taken from the cell file's folder; its radii are the capsules'."""
    from importlib import resources

    text = resources.files("cobotsafe").joinpath("data/keypoints/coco17.toml").read_text()
    (tmp_path / "sets").mkdir()
    (tmp_path / "sets" / "wide.toml").write_text(text.replace("trunk = 0.180", "trunk = 0.250"))
    raw = cell(keypoint_set="sets/wide.toml")
    lines = [f"[{name}]\n" + "".join(f"{k} = {v!r}\n".replace("'", '"') for k, v in sec.items())
             for name, sec in raw.items() if isinstance(sec, dict)]
    (tmp_path / "cell.toml").write_text("\n".join(lines).replace("True", "true").replace("False", "false"))
    cfg = load_config(tmp_path / "cell.toml")
    assert cfg.skeleton.keypoint_set == str(tmp_path / "sets" / "wide.toml")
    mon = Monitor(R.robot(), cfg, timer=lambda: 0.0)
    trunk = [p.name for p in mon.skeletons.kset.parts].index("trunk")
    assert mon.skeletons.kset.parts[trunk].radius == 0.25
    (tmp_path / "sets" / "wide.toml").write_text(text.replace("trunk = 0.180, ", ""))
    with pytest.raises(ValueError, match=r"skeleton.keypoint_set = 'sets/wide.toml': .*wide.toml: fit.radius: trunk"):
        load_config(tmp_path / "cell.toml")


def test_latest_cloud_is_what_the_kernel_indexed_for_the_view():
    """The view draws Monitor.latest_cloud() for an output of the same cloud_stamp: with skeletons it holds the
    skeleton's samples (after the cloud's when fused), so the limiting point indexes into it."""
    q, dq, _ = R.scene(np.random.default_rng(6))
    mon = monitor()
    mon.joint_state(3.0, q, dq)
    mon.skeleton(3.0, neutral_keypoints(x=0.7))
    out = mon.step(3.002)
    stamp, points, labels = mon.latest_cloud()
    assert stamp == out.cloud_stamp == 3.0 and len(points) == out.points == mon.skeletons.count
    assert out.limiting.point >= 0 and out.region == region_names()[labels[out.limiting.point]]
    np.testing.assert_array_equal(points, mon.skeletons.points)
    fused = monitor(with_cloud=True)
    posed = R.body().pose(np.zeros(R.body().nq), R.body().standing(1.0, 0.6, math.pi, floor=-0.95))
    cl = R.body().sample(posed, 500, rng=2)
    fused.joint_state(3.0, q, dq)
    fused.cloud(2.99, cl.points, cl.labels)
    fused.skeleton(3.0, neutral_keypoints(x=0.7))
    out = fused.step(3.002)
    stamp, points, labels = fused.latest_cloud()
    assert stamp == out.cloud_stamp == 2.99 and len(points) == out.points == 500 + fused.skeletons.count
    np.testing.assert_array_equal(points[:500], cl.points)
    np.testing.assert_array_equal(labels[500:], fused.skeletons.labels)
    assert out.region == region_names()[labels[out.limiting.point]]


@pytest.mark.parametrize("motion", ["reach", "walk_in_out"])
def test_the_measured_speed_allowance_holds_on_the_motion_library(motion):
    """The monitor on a moving person, the measured speed in its allowance once the window fills: its delta
    is never above the kernel's on the body model's dense cloud one frame (33 ms > the 31 ms latency) later."""
    from cobotsafe.human.motion import MOTIONS

    b = R.body()
    traj = MOTIONS[motion](b, start=b.standing(), seed=5)          # 30 Hz frames
    q, dq, _ = R.scene(np.random.default_rng(9))
    place = b.standing(0.75, 0.0, math.pi, floor=-0.95)
    mon = monitor()
    model = ContactModel()
    measured = compared = limited = 0
    for i in range(len(traj.times) - 1):
        t = 100.0 + traj.times[i]
        mon.joint_state(t, q, dq)
        assert mon.skeleton(t, keypoints_of(KSET, b.pose(traj.q[i], place @ traj.base[i])))
        out = mon.step(t)
        assert out.ok
        measured += mon.skeletons.speeds[0] != 1.6
        if i % 6:
            continue
        later = b.pose(traj.q[i + 1], place @ traj.base[i + 1])
        mp, mc, mh = R.mesh_cloud(later, model, density=20000, seed=i)
        reference = R.kernel_delta(q, dq, mp, mc, mh, 0.0)
        assert out.kernel_delta <= reference, i
        compared += 1
        limited += reference < 1.0
    assert compared >= 10 and limited >= compared // 2 and measured >= len(traj.times) - 4
