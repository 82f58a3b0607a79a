"""ROS 2 messages <-> NumPy (rosbags typestores) and rosbag2 bags in both storages, damaged bags included."""

from __future__ import annotations


import numpy as np
import pytest

import cobotsafe as cs
from cobotsafe.monitor import Monitor, load_config
from cobotsafe.monitor.bag import BagError, BagReader, BagWriter
from cobotsafe.monitor.ros_msgs import (JOINT_STATE, POINT_CLOUD2, SPEED_SCALING_FACTOR, JointStateMapper,
                                        MessageError, MessageFeeder, cloud_arrays, cloud_msg, joint_state_msg,
                                        speed_scaling_msg, stamp_seconds, typestore)


@pytest.fixture(scope="module")
def store():
    return typestore("jazzy")


def roundtrip(store, msg, msgtype):
    return store.deserialize_cdr(store.serialize_cdr(msg, msgtype), msgtype)


@pytest.mark.parametrize("label_dtype", [np.uint8, np.uint16, np.int32, np.float32, np.uint32, np.float64])
def test_pointcloud2_roundtrip_is_one_view(store, rng, label_dtype):
    pts = rng.uniform(-2, 2, (1000, 3))
    lab = rng.integers(0, 12, 1000)
    msg = roundtrip(store, cloud_msg(store, 1_500_000_000, pts, lab, label_dtype=label_dtype), POINT_CLOUD2)
    points, labels = cloud_arrays(msg, "label")
    assert points.shape == (1000, 3) and points.dtype == np.float32
    np.testing.assert_array_equal(points, pts.astype(np.float32))
    np.testing.assert_array_equal(labels, lab)
    assert np.shares_memory(points, msg.data) and np.shares_memory(labels, msg.data)   # no copy
    assert stamp_seconds(msg.header) == 1.5


def _message(store, arr, fields, *, width, height=1, row_step=None, bigendian=False, pad=0):
    PF = store.types["sensor_msgs/msg/PointField"]
    step = arr.dtype.itemsize
    rows = arr.view(np.uint8).reshape(height, width * step)
    if pad:
        rows = np.concatenate([rows, np.zeros((height, pad), np.uint8)], axis=1)
    data = np.ascontiguousarray(rows).reshape(-1)
    return store.types[POINT_CLOUD2](
        header=store.types["std_msgs/msg/Header"](stamp=store.types["builtin_interfaces/msg/Time"](sec=3, nanosec=0),
                                                  frame_id="base"),
        height=height, width=width, fields=[PF(name=n, offset=o, datatype=d, count=c) for n, o, d, c in fields],
        is_bigendian=bigendian, point_step=step, row_step=width * step + pad if row_step is None else row_step,
        data=data, is_dense=True)


def test_pointcloud2_layouts_from_the_fields(store, rng):
    n = 60
    pts = rng.uniform(-1, 1, (n, 3))
    lab = rng.integers(0, 12, n)
    # label first, then z, x, y as float64, big-endian, 4 padding bytes, two padded rows
    dt = np.dtype({"names": ["label", "z", "x", "y"], "formats": [">u2", ">f8", ">f8", ">f8"],
                   "offsets": [0, 4, 12, 20], "itemsize": 32})
    arr = np.zeros(n, dt)
    arr["x"], arr["y"], arr["z"], arr["label"] = pts[:, 0], pts[:, 1], pts[:, 2], lab
    fields = [("label", 0, 4, 1), ("z", 4, 8, 1), ("x", 12, 8, 1), ("y", 20, 8, 1)]
    msg = roundtrip(store, _message(store, arr, fields, width=n // 2, height=2, bigendian=True, pad=8), POINT_CLOUD2)
    points, labels = cloud_arrays(msg, "label")
    np.testing.assert_array_equal(points, pts)
    np.testing.assert_array_equal(labels, lab)
    # the monitor converts whatever layout into its float64 buffer
    robot = cs.robots.load("panda")
    mon = Monitor(robot, load_config({"robot": {"profile": "panda"}}))
    assert mon.cloud(3.0, points, labels)
    np.testing.assert_array_equal(mon.latest_cloud()[1], pts)


@pytest.mark.parametrize("fields, data_size, message", [
    ([("x", 0, 7, 1), ("y", 4, 7, 1), ("z", 8, 7, 1)], None, "no field 'label'"),
    ([("x", 0, 7, 1), ("y", 4, 7, 1), ("z", 8, 7, 2), ("label", 12, 4, 1)], None, "field 'z' has count 2"),
    ([("x", 0, 7, 1), ("y", 4, 7, 1), ("z", 8, 9, 1), ("label", 12, 4, 1)], None, "field 'z' has datatype 9"),
    ([("x", 0, 5, 1), ("y", 4, 7, 1), ("z", 8, 7, 1), ("label", 12, 4, 1)], None, "field 'x' has datatype 5"),
    ([("x", 0, 7, 1), ("y", 4, 7, 1), ("z", 8, 7, 1), ("label", 15, 4, 1)], None, "does not fit in point_step = 16"),
    ([("x", 0, 7, 1), ("y", 4, 7, 1), ("z", 8, 7, 1), ("label", 12, 4, 1)], 100, "data has 100 bytes"),
])
def test_pointcloud2_errors_name_the_problem(store, fields, data_size, message):
    arr = np.zeros(10, np.dtype({"names": ["x"], "formats": ["<f4"], "offsets": [0], "itemsize": 16}))
    msg = _message(store, arr, fields, width=10)
    if data_size is not None:
        msg.data = np.zeros(data_size, np.uint8)
    with pytest.raises(MessageError, match=message):
        cloud_arrays(msg, "label")


def test_joint_state_mapping_by_name(store):
    names = ("a", "b", "c")
    mapper = JointStateMapper(names, ignore=("gripper",))
    msg = joint_state_msg(store, 0, ["c", "gripper", "a", "b"], [3.0, 9.0, 1.0, 2.0], [30.0, 90.0, 10.0, 20.0])
    np.testing.assert_array_equal(mapper.positions(msg), [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(mapper.velocities(msg), [10.0, 20.0, 30.0])
    with pytest.raises(MessageError, match="no joint 'b' of the robot") as err:
        mapper.positions(joint_state_msg(store, 0, ["a", "c"], [1.0, 3.0]))
    assert err.value.reason == "missing_joint"
    with pytest.raises(MessageError, match="names 'head_pan', which is neither a robot joint") as err:
        mapper.positions(joint_state_msg(store, 0, ["a", "b", "c", "head_pan"], [1, 2, 3, 4]))
    assert err.value.reason == "unknown_joint"
    with pytest.raises(MessageError, match="names joint 'a' twice"):
        mapper.positions(joint_state_msg(store, 0, ["a", "b", "c", "a"], [1, 2, 3, 4]))
    with pytest.raises(MessageError, match="velocity has 0 entries") as err:
        mapper.velocities(joint_state_msg(store, 0, ["a", "b", "c"], [1, 2, 3]))
    assert err.value.reason == "no_velocity"
    with pytest.raises(ValueError, match="ignore_joints lists 'b'"):
        JointStateMapper(names, ignore=("b",))


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
@pytest.mark.parametrize("distro", ["jazzy", "humble"])
def test_bag_roundtrip_both_storages(tmp_path, rng, storage, distro):
    path = tmp_path / "bag"
    clouds = [rng.uniform(-1, 1, (20_000, 3)) for _ in range(3)]
    with BagWriter(path, storage=storage, distro=distro) as w:
        store = w.store
        w.add_topic("/joint_states", JOINT_STATE)
        w.add_topic("/cloud", POINT_CLOUD2)
        w.add_topic("/delta", SPEED_SCALING_FACTOR)
        for i in range(10):
            t = 1_000_000_000 + i * 10_000_000
            w.write("/joint_states", t, joint_state_msg(store, t, ["j"], [i * 0.1], [1.0]))
            if i % 4 == 0:
                w.write("/cloud", t + 1, cloud_msg(store, t, clouds[i // 4], np.full(20_000, i // 4)))
            w.write("/delta", t + 2, speed_scaling_msg(store, i / 10))
    with BagReader(path, distro=distro) as r:
        assert r.topics == {"/joint_states": JOINT_STATE, "/cloud": POINT_CLOUD2, "/delta": SPEED_SCALING_FACTOR}
        assert r.counts() == {"/joint_states": 10, "/cloud": 3, "/delta": 10} and r.message_count == 23
        msgs = list(r.messages())
        times = [m.time_ns for m in msgs]
        assert times == sorted(times) and len(msgs) == 23
        got = [cloud_arrays(m.msg, "label") for m in msgs if m.topic == "/cloud"]
        for (points, labels), cloud, k in zip(got, clouds, range(3)):
            np.testing.assert_array_equal(points, cloud.astype(np.float32))
            assert (labels == k).all()
        factors = [m.msg.factor for m in msgs if m.topic == "/delta"]
        assert factors == [i / 10 for i in range(10)]
        only = list(r.messages(topics=["/joint_states"]))
        assert [m.msg.position[0] for m in only] == pytest.approx([i * 0.1 for i in range(10)])


def _write_simple(path, storage, n=200):
    with BagWriter(path, storage=storage) as w:
        w.add_topic("/joint_states", JOINT_STATE)
        for i in range(n):
            w.write("/joint_states", 1_000_000_000 + i * 1_000_000,
                    joint_state_msg(w.store, i * 1_000_000, ["a", "b"], [0.0, float(i)], [0.0, 0.0]))


def _cut(path, fraction):
    data = next(p for p in path.iterdir() if p.suffix in (".db3", ".mcap"))
    size = data.stat().st_size
    with open(data, "r+b") as f:
        f.truncate(int(size * fraction))


def test_truncated_sqlite3_bag_reads_to_the_damage_and_reports_the_loss(tmp_path):
    path = tmp_path / "bag"
    _write_simple(path, "sqlite3")
    _cut(path, 0.95)     # the last pages of messages (a cut deeper into the file already breaks the schema)
    seen = []
    with BagReader(path) as r:
        with pytest.raises(BagError) as err:
            for m in r.messages():
                seen.append(m.msg.position[1])
    assert 0 < err.value.read == len(seen) < 200 and err.value.expected == 200
    assert err.value.lost == 200 - len(seen) and f"after {len(seen)} of 200 messages" in str(err.value)
    assert seen == [float(i) for i in range(len(seen))]      # nothing skipped before the damage


@pytest.mark.parametrize("storage, fraction", [("mcap", 0.9), ("mcap", 0.3), ("sqlite3", 0.3)])
def test_badly_truncated_bag_is_a_clear_error(tmp_path, storage, fraction):
    path = tmp_path / "bag"
    _write_simple(path, storage)
    _cut(path, fraction)
    with pytest.raises(BagError, match="cannot be opened .*nothing was read"):
        BagReader(path).__enter__()


def test_missing_bag_and_existing_output(tmp_path):
    with pytest.raises(BagError, match="does not exist"):
        BagReader(tmp_path / "none").__enter__()
    (tmp_path / "here").mkdir()
    with pytest.raises(ValueError, match="exists already"):
        BagWriter(tmp_path / "here")


# ---------------------------------------------------------------------------------------------
# MessageFeeder: topics -> Monitor
# ---------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def panda():
    return cs.robots.load("panda")


def _feeder(panda, **inputs):
    cfg = load_config({"robot": {"profile": "panda"}, "inputs": dict({"cloud_frame": "panda_link0"}, **inputs),
                       "watchdog": {"ramp_time": 0.0}})
    mon = Monitor(panda, cfg)
    return mon, MessageFeeder(mon)


def test_feeder_pairs_measured_and_nominal_by_the_older_stamp(store, panda):
    mon, feed = _feeder(panda)
    names = list(panda.joint_names)
    q = (panda.lower + panda.upper) / 2
    js = lambda t, v: joint_state_msg(store, int(t * 1e9), names, q, v)   # noqa: E731
    assert feed.handle("/joint_states", js(1.00, np.zeros(7)), 1.001) is None          # half a pair
    assert feed.handle("/cobotsafe/nominal_joint_states", js(0.99, np.ones(7)), 1.002) == "joint_state"
    assert mon.watchdog.joint.stamp == pytest.approx(0.99)                              # the older stamp
    assert feed.handle("/joint_states", js(1.01, np.zeros(7)), 1.011) is None          # nominal still at 0.99
    assert feed.handle("/cobotsafe/nominal_joint_states", js(1.01, np.ones(7)), 1.012) == "joint_state"
    np.testing.assert_array_equal(mon._dq, np.ones(7))
    # out of order on one topic: rejected, counted, that half dropped until a newer message
    assert feed.handle("/joint_states", js(1.0, np.zeros(7)), 1.02) is None
    assert mon.rejected == {"joint_state.out_of_order": 1}
    assert feed.handle("/cobotsafe/nominal_joint_states", js(1.02, np.ones(7)), 1.021) is None
    assert feed.handle("/joint_states", js(1.02, np.zeros(7)), 1.022) == "joint_state"
    # a message missing a joint
    bad = joint_state_msg(store, int(1.03e9), names[:6], q[:6], np.zeros(6))
    assert feed.handle("/joint_states", bad, 1.031) is None
    assert mon.rejected["joint_state.missing_joint"] == 1
    assert feed.handle("/some/other", bad, 1.04) is None


def test_feeder_rejects_clouds_in_the_wrong_frame(store, panda, rng):
    mon, feed = _feeder(panda)
    msg = cloud_msg(store, 1_000_000_000, rng.uniform(-1, 1, (10, 3)), np.zeros(10), frame_id="map")
    assert feed.handle("/cobotsafe/human_cloud", msg, 1.0) is None
    assert mon.rejected == {"cloud.frame": 1}
    msg = cloud_msg(store, 1_000_000_000, rng.uniform(-1, 1, (10, 3)), np.zeros(10), frame_id="panda_link0")
    assert feed.handle("/cobotsafe/human_cloud", msg, 1.0) == "cloud"
    nolabel = cloud_msg(store, 1_100_000_000, rng.uniform(-1, 1, (10, 3)), np.zeros(10), frame_id="panda_link0",
                        label_field="region")
    assert feed.handle("/cobotsafe/human_cloud", nolabel, 1.1) is None
    assert mon.rejected["cloud.fields"] == 1


def test_feeder_single_topic_nominal_source(store, panda):
    mon, feed = _feeder(panda, nominal_source="joint_states")
    q = (panda.lower + panda.upper) / 2
    msg = joint_state_msg(store, 2_000_000_000, list(panda.joint_names), q, np.full(7, 0.1))
    assert feed.handle("/joint_states", msg, 2.0) == "joint_state"
    np.testing.assert_array_equal(mon._dq, np.full(7, 0.1))
    assert "/cobotsafe/nominal_joint_states" not in feed.topics

