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

from cobotsafe.monitor import ros_msgs  # noqa: E402
from cobotsafe.monitor import zenoh_io as z  # noqa: E402

STORE = ros_msgs.typestore("jazzy")


def _cloud(t, points, labels, **kw):
    return ros_msgs.cloud_msg(STORE, ros_msgs.seconds_to_ns(t), points, labels, **kw)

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
        good = _cloud(1.0, np.ones((5, 3)), np.arange(5))
        pub.publish_message(good)
        no_label = z._plain(good)
        no_label["fields"] = no_label["fields"][:3]
        pub.publish(**no_label)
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
        assert rejected == {("/cloud", "undecodable"): 1, ("/cloud", "fields"): 1}
        assert "no field 'label'" in node.last_error[("/cloud", "fields")]


def test_congestion_control_follows_rmw_zenoh():
    with z.Router(z.free_port()) as router, z.RosNode(router.endpoint, mode="client") as node:
        assert node.publisher("/a", "std_msgs/msg/Float64").congestion_control == "drop"
        assert node.publisher("/b", "std_msgs/msg/Float64", history="keep_all").congestion_control == "block"
        assert node.publisher("/c", "std_msgs/msg/Float64", history="keep_all",
                              reliability="best_effort").congestion_control == "drop"
        assert node.publisher("/d", "std_msgs/msg/Float64", durability="transient_local").congestion_control == "drop"
        with pytest.raises(ValueError, match="history is 'all'"):
            node.publisher("/e", "std_msgs/msg/Float64", history="all")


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
    from cobotsafe.monitor import ros_msgs as rm
    from cobotsafe.monitor import zenoh_io as zc

    store = rm.typestore("jazzy")
    rng = np.random.default_rng(0)
    pts, lab = rng.normal(size=(points, 3)), rng.integers(0, 10, points)
    with zc.RosNode(endpoint, mode="client", node_name="camera") as node:
        # keep_all: congestion control BLOCK, as rmw_zenoh maps it, so that no sample is dropped
        pub = node.publisher("/cloud", "sensor_msgs/msg/PointCloud2", history="keep_all")
        ready.set()
        go.wait(30)
        start = time.perf_counter()
        for i in range(count):
            lab[0] = i  # the sequence number rides in the first label
            pub.publish_message(rm.cloud_msg(store, time.time_ns(), pts, lab))
            delay = start + (i + 1) / rate - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
        time.sleep(0.5)


def test_loopback_between_processes_counts_every_message(capsys):
    count, rate, points = 200, 100.0, 5000
    ctx = multiprocessing.get_context("spawn")
    with z.RouterProcess() as router, z.RosNode(router.endpoint, mode="client") as node:
        got = []
        node.subscribe_cloud("/cloud", lambda stamp, p, lab, frame, received: got.append(
            (received - stamp, int(lab[0]), p.shape)))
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
        assert sorted(seq for _, seq, _ in got) == list(range(count)), f"lost or duplicated; rejected {node.last_error}"
        assert all(shape == (points, 3) for _, _, shape in got)
        assert node.rejected == {}
        lat = np.array([lat for lat, _, _ in got]) * 1e3
        with capsys.disabled():
            print(f"\nzenoh loopback, {count} PointCloud2 of {points} points at {rate:g} Hz through a router: "
                  f"{len(got)}/{count} received, latency p50 {np.percentile(lat, 50):.2f} ms, "
                  f"p99 {np.percentile(lat, 99):.2f} ms, worst {lat.max():.2f} ms")
        assert np.median(lat) < 1000.0  # a sanity bound only: timing targets live in benchmarks/
