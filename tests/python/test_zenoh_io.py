"""The Zenoh adapter: shipped definitions and hashes, PointCloud2 <-> NumPy, a router, loopback between processes.

The loopback runs a test-started router (a child process on a free 127.0.0.1 port), a publisher in
another process and the subscription here; it counts every message (none may be lost at 100 Hz)
and prints the latency it measured.
"""

from __future__ import annotations

import multiprocessing
import time

import numpy as np
import pytest

pytest.importorskip("zenoh")
pytest.importorskip("zenoh_ros2_sdk")
rosbags_typesys = pytest.importorskip("rosbags.typesys")

from cobotsafe.monitor import zenoh_io as z  # noqa: E402

# RIHS01 hashes seen in key expressions of real rmw_zenoh (Jazzy) systems, e.g.
# "0/velodyne_points/sensor_msgs::msg::dds_::PointCloud2_/RIHS01_9198cabf..." and
# "0/joint_states/sensor_msgs::msg::dds_::JointState_/RIHS01_a13ee3a3..." (public robot code).
OBSERVED = {
    "sensor_msgs/msg/PointCloud2": "RIHS01_9198cabf7da3796ae6fe19c4cb3bdd3525492988c70522628af5daa124bae2b5",
    "sensor_msgs/msg/JointState": "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e",
}
SHIPPED = ("builtin_interfaces/msg/Time", "std_msgs/msg/Header", "std_msgs/msg/Float64", "std_msgs/msg/Int16",
           "sensor_msgs/msg/PointField", "sensor_msgs/msg/PointCloud2", "sensor_msgs/msg/JointState",
           "control_msgs/msg/SpeedScalingFactor")


# ------------------------------------------------------------------ definitions and hashes

def test_every_needed_type_is_shipped():
    assert set(SHIPPED) <= set(z.message_definitions())


def test_shipped_fields_equal_rosbags_jazzy_definitions():
    """Field names and types of every shipped definition equal rosbags' built-in Jazzy store."""
    ours = rosbags_typesys.get_typestore(rosbags_typesys.Stores.EMPTY)
    types = {}
    for name, text in z.message_definitions().items():
        types.update(rosbags_typesys.get_types_from_msg(text, name))
    ours.register(types)
    jazzy = rosbags_typesys.get_typestore(rosbags_typesys.Stores.ROS2_JAZZY)
    compared = 0
    for name in SHIPPED:
        if name not in jazzy.fielddefs:
            continue
        assert ours.fielddefs[name] == jazzy.fielddefs[name], name
        compared += 1
    assert compared == len(SHIPPED) - 1  # all but control_msgs, which rosbags does not ship


def test_jazzy_hashes_match_observed_and_an_independent_implementation():
    jazzy = rosbags_typesys.get_typestore(rosbags_typesys.Stores.ROS2_JAZZY)
    for name, expected in OBSERVED.items():
        assert z.type_hash(name) == expected
    # rosbags computes RIHS01 on its own (a second implementation): same hash for every type,
    # SpeedScalingFactor included (from our shipped definition).
    ours = rosbags_typesys.get_typestore(rosbags_typesys.Stores.EMPTY)
    types = {}
    for name, text in z.message_definitions().items():
        types.update(rosbags_typesys.get_types_from_msg(text, name))
    ours.register(types)
    for name in SHIPPED:
        assert z.type_hash(name) == ours.hash_rihs01(name), name
        if name in jazzy.types:
            assert z.type_hash(name) == jazzy.hash_rihs01(name), name
    assert z.type_hash("control_msgs/msg/SpeedScalingFactor") != z.type_hash("std_msgs/msg/Float64")


def test_humble_hash_and_key_expressions():
    assert z.type_hash("sensor_msgs/msg/PointCloud2", "humble") == "TypeHashNotSupported"
    assert z.key_expression("/scaled_joint_trajectory_controller/speed_scaling_input",
                            "control_msgs/msg/SpeedScalingFactor", domain_id=3, distro="humble") == (
        "3/scaled_joint_trajectory_controller/speed_scaling_input/control_msgs::msg::dds_::SpeedScalingFactor_/"
        "TypeHashNotSupported")
    assert z.key_expression("joint_states", "sensor_msgs/msg/JointState") == (
        "0/joint_states/sensor_msgs::msg::dds_::JointState_/" + OBSERVED["sensor_msgs/msg/JointState"])
    with pytest.raises(ValueError, match="distro is 'iron'"):
        z.type_hash("std_msgs/msg/Float64", "iron")


def test_dependency_closure_orders_dependencies_first():
    deps = list(z.dependency_closure("sensor_msgs/msg/PointCloud2"))
    assert set(deps) == {"builtin_interfaces/msg/Time", "std_msgs/msg/Header", "sensor_msgs/msg/PointField"}
    assert deps.index("builtin_interfaces/msg/Time") < deps.index("std_msgs/msg/Header")
    with pytest.raises(ValueError, match="geometry_msgs/msg/Point.*not shipped"):
        z.dependency_closure("x/msg/Y", {"x/msg/Y": "geometry_msgs/Point p\n"})


def test_bad_names_raise():
    with pytest.raises(ValueError, match="router is 'localhost:7447'"):
        z.parse_endpoint("localhost:7447")
    with pytest.raises(ValueError, match="port <= 65535"):
        z.parse_endpoint("tcp/127.0.0.1:70000")
    assert z.parse_endpoint("tcp/127.0.0.1:7447") == ("127.0.0.1", 7447)
    with pytest.raises(ValueError, match="topic is 'a b'"):
        z.key_expression("a b", "std_msgs/msg/Float64")
    with pytest.raises(ValueError, match="stamp is nan"):
        z.time_fields(float("nan"))


# ------------------------------------------------------------------ PointCloud2 <-> NumPy

def test_cloud_round_trip_and_time():
    rng = np.random.default_rng(3)
    points = rng.normal(size=(1000, 3))
    labels = rng.integers(0, 29, size=1000)
    fields = z.cloud_fields(1234.5678901234, points, labels, frame_id="base")
    p, lab = z.cloud_arrays(fields)
    np.testing.assert_array_equal(p, points.astype(np.float32).astype(np.float64))
    np.testing.assert_array_equal(lab, labels)
    assert abs(z.stamp_seconds(fields["header"]["stamp"]) - 1234.5678901234) < 1e-9
    assert z.time_fields(-0.25) == {"sec": -1, "nanosec": 750_000_000}


def test_cloud_arrays_reads_padded_rows_big_endian_and_uint8_labels():
    # 2 rows of 3 points, 4 padding bytes per row, big-endian float64 xyz and a uint8 label at offset 24.
    dtype = np.dtype({"names": ["x", "y", "z", "label"], "formats": [">f8", ">f8", ">f8", "u1"],
                      "offsets": [0, 8, 16, 24], "itemsize": 32})
    rec = np.zeros(6, dtype=dtype)
    rec["x"], rec["y"], rec["z"], rec["label"] = np.arange(6), 10 + np.arange(6), -np.arange(6), [1, 2, 3, 4, 5, 6]
    rows = rec.view(np.uint8).reshape(2, 96)
    data = np.concatenate([rows, np.full((2, 4), 255, np.uint8)], axis=1).ravel()
    cloud = {"height": 2, "width": 3, "point_step": 32, "row_step": 100, "is_bigendian": True, "data": data,
             "fields": [{"name": n, "offset": o, "datatype": d, "count": 1}
                        for n, o, d in (("x", 0, 8), ("y", 8, 8), ("z", 16, 8), ("label", 24, 2))]}
    p, lab = z.cloud_arrays(cloud)
    np.testing.assert_array_equal(p[:, 0], np.arange(6))
    np.testing.assert_array_equal(p[:, 2], -np.arange(6))
    np.testing.assert_array_equal(lab, [1, 2, 3, 4, 5, 6])


def test_cloud_arrays_rejects_layouts_it_cannot_read():
    good = z.cloud_fields(0.0, np.zeros((4, 3)), np.zeros(4, int))
    no_label = dict(good, fields=[f for f in good["fields"] if f["name"] != "label"])
    with pytest.raises(ValueError, match="field 'label' is missing"):
        z.cloud_arrays(no_label)
    int_x = dict(good, fields=[dict(f, datatype=5) if f["name"] == "x" else f for f in good["fields"]])
    with pytest.raises(ValueError, match="field 'x' has datatype 5"):
        z.cloud_arrays(int_x)
    short = dict(good, data=good["data"][:-1])
    with pytest.raises(ValueError, match="63 data bytes"):
        z.cloud_arrays(short)


# ------------------------------------------------------------------ router and nodes

def test_router_on_a_taken_port_raises():
    port = z.free_port()
    with z.Router(port):
        with pytest.raises(ValueError, match=f"tcp/127.0.0.1:{port}"):
            z.Router(port)


def test_one_node_per_process_and_humble_does_not_meet_jazzy():
    with z.Router(z.free_port()) as router:
        with z.RosNode(router.endpoint, mode="client") as node:
            with pytest.raises(RuntimeError, match="already open"):
                z.RosNode(router.endpoint)
            got = []
            node.subscribe("/delta", "std_msgs/msg/Float64", lambda m: got.append(m.fields["data"]))
            pub = node.publisher("/delta", "std_msgs/msg/Float64")
            assert pub.key_expression.endswith(z.type_hash("std_msgs/msg/Float64"))
            time.sleep(0.3)
            pub.publish(data=0.5)
            deadline = time.monotonic() + 3
            while not got and time.monotonic() < deadline:
                time.sleep(0.01)
            assert got == [0.5]
        # A Humble node: its key expressions carry TypeHashNotSupported, so a Jazzy subscription
        # (with the RIHS01 hash) never sees them, while a Humble one does.
        with z.RosNode(router.endpoint, mode="client", distro="humble") as node:
            humble = []
            node.subscribe("/delta", "std_msgs/msg/Float64", lambda m: humble.append(m.fields["data"]))
            pub = node.publisher("/delta", "std_msgs/msg/Float64")
            assert pub.key_expression.endswith("/TypeHashNotSupported")
            time.sleep(0.3)
            pub.publish(data=0.25)
            deadline = time.monotonic() + 3
            while not humble and time.monotonic() < deadline:
                time.sleep(0.01)
            assert humble == [0.25] and got == [0.5]


def test_unusable_messages_are_counted_not_dropped_silently():
    zenoh = pytest.importorskip("zenoh")
    with z.Router(z.free_port()) as router, z.RosNode(router.endpoint, mode="client") as node:
        clouds = []
        node.subscribe_cloud("/cloud", lambda *a: clouds.append(a))
        pub = node.publisher("/cloud", "sensor_msgs/msg/PointCloud2")
        time.sleep(0.3)
        good = z.cloud_fields(1.0, np.ones((5, 3)), np.arange(5))
        pub.publish(**good)
        pub.publish(**dict(good, fields=good["fields"][:3]))  # no label channel
        # Bytes that are not a PointCloud2 on the cloud's key expression (a broken publisher).
        conf = zenoh.Config()
        conf.insert_json5("mode", '"client"')
        conf.insert_json5("connect/endpoints", f'["{router.endpoint}"]')
        with zenoh.open(conf) as raw:
            raw.put(z.key_expression("/cloud", "sensor_msgs/msg/PointCloud2"), b"\x00\x01\x00\x00\x07")
            deadline = time.monotonic() + 3
            while sum(node.rejected.values()) < 2 and time.monotonic() < deadline:
                time.sleep(0.01)
        assert len(clouds) == 1 and clouds[0][0] == 1.0 and clouds[0][1].shape == (5, 3)
        rejected = node.rejected
        assert rejected[("/cloud", "undecodable CDR payload")] == 1
        assert rejected[("/cloud", "PointCloud2 field 'label' is missing: the cloud has ['x', 'y', 'z']")] == 1


def test_graph_shows_transient_local_publisher():
    with z.Router(z.free_port()) as router, z.RosNode(router.endpoint, mode="client", node_name="cell") as node:
        node.publisher("/jtc/speed_scaling_input", "control_msgs/msg/SpeedScalingFactor",
                       durability="transient_local")
        node.subscribe("/joint_states", "sensor_msgs/msg/JointState", lambda m: None)
        eps = node.endpoints()
        pub = [e for e in eps if e.topic == "/jtc/speed_scaling_input"]
        sub = [e for e in eps if e.topic == "/joint_states"]
        assert len(pub) == 1 and pub[0].kind == "MP" and pub[0].durability == "transient_local"
        assert pub[0].dds_type == "control_msgs::msg::dds_::SpeedScalingFactor_" and pub[0].node == "cell"
        assert pub[0].type_hash == z.type_hash("control_msgs/msg/SpeedScalingFactor")
        assert len(sub) == 1 and sub[0].kind == "MS" and sub[0].durability == "volatile"


# ------------------------------------------------------------------ loopback between two processes

def _publish_stream(endpoint: str, count: int, rate: float, points: int, ready, go) -> None:
    """Child process: publish `count` clouds of `points` points at `rate` Hz, stamped with the send time."""
    from cobotsafe.monitor import zenoh_io as zc

    rng = np.random.default_rng(0)
    pts, lab = rng.normal(size=(points, 3)), rng.integers(0, 10, points)
    with zc.RosNode(endpoint, mode="client", node_name="camera") as node:
        pub = node.publisher("/cloud", "sensor_msgs/msg/PointCloud2")
        ready.set()
        go.wait(30)
        start = time.perf_counter()
        for i in range(count):
            lab[0] = i  # the sequence number rides in the first label
            pub.publish(**zc.cloud_fields(time.time(), pts, lab))
            delay = start + (i + 1) / rate - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
        time.sleep(0.5)


def test_loopback_between_processes_counts_every_message(capsys):
    count, rate, points = 200, 100.0, 5000
    ctx = multiprocessing.get_context("spawn")
    with z.RouterProcess() as router, z.RosNode(router.endpoint, mode="client") as node:
        got = []
        node.subscribe_cloud("/cloud", lambda stamp, p, lab, frame: got.append((time.time() - stamp, int(lab[0]),
                                                                                 p.shape)))
        ready, go = ctx.Event(), ctx.Event()
        proc = ctx.Process(target=_publish_stream, args=(router.endpoint, count, rate, points, ready, go))
        proc.start()
        try:
            assert ready.wait(30), "publisher process did not start"
            time.sleep(0.3)  # the publisher's session learns of our subscription through the router
            go.set()
            deadline = time.monotonic() + 30
            while len(got) < count and time.monotonic() < deadline:
                time.sleep(0.02)
        finally:
            proc.join(30)
        assert proc.exitcode == 0
        assert sorted(seq for _, seq, _ in got) == list(range(count)), "messages lost or duplicated"
        assert all(shape == (points, 3) for _, _, shape in got)
        assert node.rejected == {}
        lat = np.array([lat for lat, _, _ in got]) * 1e3
        with capsys.disabled():
            print(f"\nzenoh loopback, {count} PointCloud2 of {points} points at {rate:g} Hz through a router: "
                  f"{len(got)}/{count} received, latency p50 {np.percentile(lat, 50):.2f} ms, "
                  f"p99 {np.percentile(lat, 99):.2f} ms, worst {lat.max():.2f} ms")
        assert np.median(lat) < 1000.0  # a sanity bound only: timing targets live in benchmarks/
