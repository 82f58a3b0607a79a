"""The skeleton input live over Zenoh: a second process publishes two people as geometry_msgs/PoseArray (or
cobotsafe_msgs/Keypoints) and Baxter's joint states through a test-started router; the live monitor of the
bundled baxter_skeleton cell cycles on them and publishes δ. Checked: every frame accepted, the cloud topic not
read, every cycle's δ published in order, and each δ equal to the kernel on the monitor's samples with the
allowance recomputed from the documented formula (docs/monitor.md §4: e_h of the skeleton's points).
"""

from __future__ import annotations

import math
import multiprocessing
import threading
import time
import tomllib

import numpy as np
import pytest

pytest.importorskip("zenoh")
pytest.importorskip("zenoh_ros2_sdk")
pytest.importorskip("pinocchio")

import cobotsafe as cs  # noqa: E402
from cobotsafe.monitor import Monitor, allowance_radii, cell_path, load_config  # noqa: E402
from cobotsafe.monitor import live as lv  # noqa: E402
from cobotsafe.monitor import zenoh_io as z  # noqa: E402

import skeleton_reference as R  # noqa: E402

TYPES = {"pose_array": "geometry_msgs/msg/PoseArray", "keypoints": "cobotsafe_msgs/msg/Keypoints"}


def _publish(endpoint, message, names, q, dq, people, ready, stop):
    """Child process: the skeleton producer (30 Hz) and the robot driver (100 Hz), stamped with the send time."""
    from cobotsafe.monitor import ros_msgs as rm
    from cobotsafe.monitor import zenoh_io as zc
    from cobotsafe.monitor.skeleton_io import keypoints_msg, pose_array_msg, register_types

    store = rm.typestore("jazzy")
    register_types(store)
    with zc.RosNode(endpoint, mode="client", node_name="skeleton_inputs") as node:
        skeleton = node.publisher("/cobotsafe/skeletons", TYPES[message])
        joints = node.publisher("/joint_states", "sensor_msgs/msg/JointState")
        nominal = node.publisher("/cobotsafe/nominal_joint_states", "sensor_msgs/msg/JointState")
        ready.set()
        next_joint = next_frame = time.monotonic()
        while not stop.is_set():
            now = time.monotonic()
            if now >= next_joint:
                t = time.time_ns()
                joints.publish_message(rm.joint_state_msg(store, t, names, q, dq))
                nominal.publish_message(rm.joint_state_msg(store, t, names, q, dq))
                next_joint += 0.01
            if now >= next_frame:
                t = time.time_ns()
                msg = (pose_array_msg(store, t, people, frame_id="base") if message == "pose_array" else
                       keypoints_msg(store, t, "coco17", people, ids=[11, 12], frame_id="base"))
                skeleton.publish_message(msg)
                next_frame += 1.0 / 30
            time.sleep(max(0.0, min(next_joint, next_frame) - time.monotonic()))


@pytest.mark.parametrize("message", ["pose_array", "keypoints"])
def test_live_skeletons_give_the_kernels_delta(message, capsys):
    from cobotsafe.human.keypoints import keypoint_set
    from cobotsafe.human.skeleton import keypoints_of

    b = R.body()
    kset = keypoint_set("coco17")
    people = np.stack([keypoints_of(kset, b.pose(np.zeros(b.nq), b.standing(0.8, y, math.pi, floor=-0.95)))
                       for y in (0.3, -0.45)])
    q, dq, _ = R.scene(np.random.default_rng(5))
    ctx = multiprocessing.get_context("spawn")
    with z.RouterProcess() as router:
        raw = tomllib.loads(cell_path("baxter_skeleton").read_text())
        raw["outputs"] = [{"type": "float64", "topic": "/delta"}]
        raw["ros"]["router"] = router.endpoint
        raw["watchdog"]["ramp_time"] = 0.0
        raw["skeleton"]["message"] = message
        cfg = load_config(raw)
        # compute time 0 (an injected timer): a loaded machine would overrun cycles; the decision is what is tested
        mon = Monitor.from_config(cfg, clock=time.time, timer=lambda: 0.0)
        outs = []

        def on_output(out):
            outs.append(out)
            if sum(o.ok for o in outs) >= 30:
                live.stop()

        live = lv.LiveMonitor(cfg, mode="client", monitor=mon, on_output=on_output)
        try:
            factors = []
            live.node.subscribe("/delta", "std_msgs/msg/Float64", lambda m: factors.append(m.fields["data"]))
            ready, stop = ctx.Event(), ctx.Event()
            proc = ctx.Process(target=_publish, args=(router.endpoint, message, R.robot().joint_names, q, dq,
                                                      people, ready, stop))
            proc.start()
            try:
                assert ready.wait(30), "publisher process did not start"
                done = {}
                th = threading.Thread(target=lambda: done.setdefault("stats", live.run(60.0)))
                th.start()
                th.join(90)
            finally:
                stop.set()
                proc.join(30)
            deadline = time.monotonic() + 10.0
            while len(factors) < len(outs) + 1 and time.monotonic() < deadline:
                time.sleep(0.01)
        finally:
            live.close()
    ok = [o for o in outs if o.ok]
    assert len(ok) >= 30, live.summary()
    assert mon.rejected == {} and mon.skeletons.people == 2
    stats = done["stats"]
    assert stats.messages["/cobotsafe/skeletons"] > 0 and "/cobotsafe/human_cloud" not in stats.messages
    assert factors == [o.delta for o in outs] + [0.0]
    sf, wd, sk = cfg.safety, cfg.watchdog, cfg.skeleton
    latency = wd.max_compute_time + sf.actuation_delay + wd.clock_tolerance
    c_table, _ = cfg.contact_model().coefficients(cfg.regions)
    for out in ok[-10:]:
        # still people: the measured speed is ~0, + speed_margin; the frame's age is at most skeleton.max_age
        low = sk.speed_margin * latency + sk.epsilon + sk.keypoint_error
        assert low - 1e-9 <= out.human_allowance <= low + (sk.speed_margin + 0.01) * sk.max_age + 0.01
        seg = R.robot().segments(q, dq)
        allowance = allowance_radii(seg.radius, seg.va, seg.vb, seg.maa, seg.mbb, human_allowance=out.human_allowance,
                                    robot_time=max(out.joint_age, 0.0) + latency, criterion=sf.criterion,
                                    mode=sf.allowance, stop_time=sf.stop_time, c_max=float(c_table.max()), h_max=0.0)
        np.testing.assert_allclose(allowance, out.allowance, rtol=0, atol=1e-15)
        seg.radius = seg.radius + allowance
        direct = cs.scale(seg, mon.skeletons.points, mon.skeletons.c, stop_time=sf.stop_time,
                          min_distance=sf.min_distance, criterion=sf.criterion)
        assert abs(out.delta - direct.delta) <= 1e-12 and out.points == mon.skeletons.count
    with capsys.disabled():
        d = np.array([o.delta for o in ok])
        print(f"\nlive skeletons ({message}): {len(outs)} cycles, {len(ok)} ok, δ {d.min():.4f}..{d.max():.4f}, "
              f"{stats.messages['/cobotsafe/skeletons']} frames, {len(factors)} factors received")
