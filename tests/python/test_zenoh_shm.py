"""Zenoh shared memory (RosNode(shared_memory=True), ros.shared_memory): the same bytes, the same decisions.

- ros_msgs.cloud_cdr_parts (head, data, tail), which a publisher writes into its SHM buffer, concatenates to
  rosbags' own CDR of the message, byte for byte, over seeded random clouds of every layout;
- clouds published by another process through a router, with SHM on and off: each payload received is rosbags'
  CDR of the message that was sent (what any ROS 2 subscriber decodes), the large ones arrived in shared memory
  when it is on (and never when it is off), the decoded arrays equal the sent ones exactly, and the Monitor's
  decision on each received cloud equals its decision on the message that was never transported.
"""

from __future__ import annotations

import multiprocessing
import time
import tomllib

import numpy as np
import pytest

pytest.importorskip("zenoh")
pytest.importorskip("zenoh_ros2_sdk")

from cobotsafe.monitor import Monitor, cell_path, load_config  # noqa: E402
from cobotsafe.monitor import ros_msgs as rm  # noqa: E402
from cobotsafe.monitor import zenoh_io as z  # noqa: E402

STORE = rm.typestore("jazzy")
TOPIC = "/cobotsafe/human_cloud"
# point counts of the published clouds: 3 points make a payload under SHM_MIN_BYTES (sent as bytes), the others
# are sent from shared memory when it is on; 217,088 is a depth camera's frame (3.5 MB)
SIZES = (3, 40, 5000, 217_088, 1200, 3)


def _random_cloud(rng, t_ns: int):
    """A PointCloud2 of any layout cloud_arrays reads: random point count, height, row padding, label type and
    place, frame id, is_dense; x, y, z float32 or float64."""
    height = int(rng.integers(1, 4))
    width = int(rng.integers(0, 50))
    xyz = np.dtype("<f4") if rng.random() < 0.7 else np.dtype("<f8")
    label = np.dtype(rng.choice(["<u1", "<u2", "<i4", "<f4", "<f8"]))
    size = xyz.itemsize
    label_at = 3 * size + int(rng.integers(0, 3)) * 4
    step = label_at + label.itemsize + int(rng.integers(0, 3)) * 4
    row_step = width * step + int(rng.integers(0, 3)) * 4
    data = rng.integers(0, 256, row_step * height, dtype=np.uint8)
    code = {np.dtype("<u1"): 2, np.dtype("<u2"): 4, np.dtype("<i4"): 5, np.dtype("<f4"): 7, np.dtype("<f8"): 8}
    pf = STORE.types[rm.POINT_FIELD]
    fields = [pf(name=n, offset=i * size, datatype=7 if size == 4 else 8, count=1) for i, n in enumerate("xyz")]
    fields.append(pf(name="label", offset=label_at, datatype=code[label], count=1))
    frame = "".join(rng.choice(list("abcxyz_/"), int(rng.integers(0, 12))))
    return STORE.types[rm.POINT_CLOUD2](
        header=rm.header_msg(STORE, t_ns, frame), height=height, width=width, fields=fields, is_bigendian=False,
        point_step=step, row_step=row_step, data=data, is_dense=bool(rng.random() < 0.5))


def test_cdr_parts_are_rosbags_cdr_byte_for_byte():
    rng = np.random.default_rng(2024)
    for case in range(400):
        msg = _random_cloud(rng, int(rng.integers(0, 2**31 * 10**9)))
        head, data, tail = rm.cloud_cdr_parts(STORE, msg)
        assert head + bytes(data) + tail == bytes(STORE.serialize_cdr(msg, rm.POINT_CLOUD2)), case
        assert bytes(data) == msg.data.tobytes()
        # and rosbags reads the parts back as the message
        back = STORE.deserialize_cdr(head + bytes(data) + tail, rm.POINT_CLOUD2)
        assert (back.header, back.height, back.width, back.fields, back.point_step, back.row_step, back.is_dense) \
            == (msg.header, msg.height, msg.width, msg.fields, msg.point_step, msg.row_step, msg.is_dense)
        np.testing.assert_array_equal(back.data, msg.data)


def _clouds(seed: int):
    """The clouds the publisher sends: (stamp [ns], points (N,3), labels (N,)), seeded, one per SIZES."""
    rng = np.random.default_rng(seed)
    base = 1_700_000_000_000_000_000
    out = []
    for i, n in enumerate(SIZES):
        points = rng.uniform([-0.5, -1.0, -0.2], [1.5, 1.0, 1.8], size=(n, 3))
        out.append((base + i * 33_000_000, points, rng.integers(0, 12, n)))
    return out


def _publish_clouds(endpoint, shm, seed, ready, go, counts):
    """Child process: publish _clouds(seed), alternately as message objects (publish_message) and as prebuilt CDR
    parts (publish_cdr, the camera's way)."""
    from cobotsafe.monitor import ros_msgs as rm_
    from cobotsafe.monitor import zenoh_io as zc

    store = rm_.typestore("jazzy")
    with zc.RosNode(endpoint, mode="client", node_name="camera", shared_memory=shm) as node:
        pub = node.publisher(TOPIC, "sensor_msgs/msg/PointCloud2", history="keep_all")
        ready.set()
        go.wait(30)
        # the subscription's liveliness token has reached this session (it travels with its declaration): a
        # loaded machine may take longer than any fixed sleep
        deadline = time.monotonic() + 30
        while not any(e.kind == "MS" for e in node.endpoints(TOPIC, timeout=0.5)) and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(0.2)
        for i, (t_ns, points, labels) in enumerate(_clouds(seed)):
            msg = rm_.cloud_msg(store, t_ns, points, labels)
            if i % 2:
                head, data, tail = rm_.cloud_cdr_parts(store, msg)
                pub.publish_cdr(head, bytes(data), tail)
            else:
                pub.publish_message(msg)
            time.sleep(0.05)
        counts.put((pub.published, pub.shm_published, pub.shm_fallbacks))
        time.sleep(0.5)


def _receive(shm: bool, seed: int, monkeypatch):
    """Run the publisher process through a router with SHM `shm`; returns [(payload bytes, in SHM, message)] in
    arrival order and the publisher's counts."""
    got = []
    decode = z.decode_payload

    def recording(store, payload, type_name):
        msg = decode(store, payload, type_name)
        got.append((payload.to_bytes(), payload.as_shm() is not None, msg))
        return msg

    monkeypatch.setattr(z, "decode_payload", recording)
    ctx = multiprocessing.get_context("spawn")
    with z.RouterProcess(shared_memory=shm) as router, \
            z.RosNode(router.endpoint, mode="client", shared_memory=shm) as node:
        node.subscribe_messages(TOPIC, "sensor_msgs/msg/PointCloud2", lambda msg, received: None)
        ready, go, counts = ctx.Event(), ctx.Event(), ctx.Queue()
        proc = ctx.Process(target=_publish_clouds, args=(router.endpoint, shm, seed, ready, go, counts))
        proc.start()
        try:
            assert ready.wait(30), "publisher process did not start"
            go.set()
            published = counts.get(timeout=60)
            deadline = time.monotonic() + 10
            while len(got) < len(SIZES) and time.monotonic() < deadline:
                time.sleep(0.02)
        finally:
            proc.join(30)
        assert proc.exitcode == 0
        assert node.rejected == {}
    return got, published


def _decision(cfg, robot, q, dq, cloud_msg, t: float):
    """The Monitor's output for one cloud and a joint state at time t [s] (a fresh Monitor, injected clock and
    timer: nothing depends on this machine's speed)."""
    mon = Monitor.from_config(cfg, clock=lambda: t, timer=lambda: 0.0)
    feeder = rm.MessageFeeder(mon, cfg)
    js = rm.joint_state_msg(STORE, rm.stamp_ns(cloud_msg.header), robot.joint_names, q, dq)
    feeder.handle(cfg.inputs.joint_state_topic, js, t)
    feeder.handle(cfg.inputs.nominal_topic, js, t)
    feeder.handle(cfg.inputs.cloud_topic, cloud_msg, t)
    out = mon.step(t)
    return out.ok, out.reason, out.delta, out.kernel_delta


def test_shared_memory_carries_the_same_bytes_and_decisions(monkeypatch):
    import cobotsafe as cs

    seed = 7
    sent = _clouds(seed)
    expected = [bytes(STORE.serialize_cdr(rm.cloud_msg(STORE, t, p, lab), rm.POINT_CLOUD2)) for t, p, lab in sent]
    large = [len(b) >= z.SHM_MIN_BYTES for b in expected]
    assert 0 < sum(large) < len(sent)   # both kinds are exercised
    raw = tomllib.loads(cell_path("baxter").read_text())
    raw["watchdog"]["ramp_time"] = 0.0   # δ itself from the first cycle (no recovery ramp from 0)
    cfg = load_config(raw)
    robot = cs.robots.load("baxter")
    rng = np.random.default_rng(seed)
    q = robot.lower + rng.random(robot.nq) * (robot.upper - robot.lower)
    dq = robot.velocity_limit * rng.uniform(-0.4, 0.4, robot.nq)
    # the decisions on the messages as sent, never transported: the reference
    reference = [_decision(cfg, robot, q, dq, rm.cloud_msg(STORE, t, p, lab), t * 1e-9 + 0.01) for t, p, lab in sent]
    assert any(ok and 0.0 < d < 1.0 for ok, _, d, _ in reference), reference   # some clouds limit the robot
    for shm in (False, True):
        got, (published, shm_published, fallbacks) = _receive(shm, seed, monkeypatch)
        assert len(got) == len(sent), f"shared_memory={shm}: {len(got)} of {len(sent)} clouds received"
        assert published == len(sent) and fallbacks == 0
        assert shm_published == (sum(large) if shm else 0)
        for i, ((t, points, labels), (payload, in_shm, msg)) in enumerate(zip(sent, got)):
            assert payload == expected[i], f"shared_memory={shm}, cloud {i}: the payload is not rosbags' CDR"
            # arrived in shared memory exactly when it is on and the payload is large enough
            assert in_shm == (shm and large[i]), (shm, i, len(payload))
            pts, lab = rm.cloud_arrays(msg)
            np.testing.assert_array_equal(pts, points.astype(np.float32))
            np.testing.assert_array_equal(lab, labels.astype(np.uint16))
            assert rm.stamp_ns(msg.header) == t
            assert _decision(cfg, robot, q, dq, msg, t * 1e-9 + 0.01) == reference[i], (shm, i)
