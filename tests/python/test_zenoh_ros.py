"""What a ROS 2 cell meets on the wire, tested without ROS 2 (issue 24 §4): rmw_zenoh's attachment on every
published sample, one node identity per session, the ROS domain in key expressions and liveliness tokens
(ROS_DOMAIN_ID honoured, the cell's ros.domain_id over it), namespaced speed-scaling topics, and the endpoints
a started router listens on.

The attachment is read back by a raw Zenoh session (no SDK), and its layout written out here from rmw_zenoh's
attachment_helpers (a u64 sequence number, a u64 source timestamp [ns], the 16-byte gid with its length first).
"""

from __future__ import annotations

import struct
import threading
import time
import tomllib

import numpy as np
import pytest

zenoh = pytest.importorskip("zenoh")
pytest.importorskip("zenoh_ros2_sdk")

from cobotsafe.monitor import cell_path, load_config  # noqa: E402
from cobotsafe.monitor import live as lv  # noqa: E402
from cobotsafe.monitor import outputs as o  # noqa: E402
from cobotsafe.monitor import ros_msgs as rm  # noqa: E402
from cobotsafe.monitor import zenoh_io as z  # noqa: E402

STORE = rm.typestore("jazzy")


def _raw_session(endpoint: str):
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", f'["{endpoint}"]')
    return zenoh.open(conf)


def _attachment(raw: bytes):
    """rmw_zenoh's attachment: (sequence number, source timestamp [ns], gid); ValueError if it is not one."""
    if len(raw) != 33 or raw[16] != 16:
        raise ValueError(f"attachment of {len(raw)} bytes (gid length byte {raw[16] if len(raw) > 16 else None}): "
                         f"expected 33 with 16 at byte 16")
    seq, stamp = struct.unpack_from("<QQ", raw, 0)
    return seq, stamp, raw[17:]


@pytest.mark.parametrize("shm", [False, True])
def test_every_published_sample_carries_rmw_zenohs_attachment(shm):
    """Every publish path (fields, a message object, CDR parts; volatile and transient_local; the registered
    ROS outputs; large payloads from shared memory) sends the attachment, its sequence numbering each
    publisher's samples from 0 without a gap."""
    with z.Router(z.free_port(), shared_memory=shm) as router, _raw_session(router.endpoint) as raw, \
            z.RosNode(router.endpoint, mode="client", shared_memory=shm) as node:
        samples = []
        lock = threading.Lock()

        def keep(sample):
            att = sample.attachment
            with lock:
                samples.append((str(sample.key_expr), None if att is None else att.to_bytes()))

        sub = raw.declare_subscriber("**", keep)
        pubs = {
            "fields": node.publisher("/delta", "std_msgs/msg/Float64"),
            "latched": node.publisher("/latched", "std_msgs/msg/Float64", durability="transient_local"),
            "cloud": node.publisher("/cloud", "sensor_msgs/msg/PointCloud2", history="keep_all"),
        }
        outs = o.outputs_from_config(load_config({"outputs": [
            {"type": "speed_scaling", "controller": "jtc", "namespace": "/robot1"},
            {"type": "float64", "topic": "/cobotsafe/delta"}, {"type": "override"}]}).outputs, node)
        # the raw subscription must have reached the router before the counted samples: probe until one arrives
        probe = node.publisher("/probe", "std_msgs/msg/Float64")
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:
            probe.publish(data=1.0)
            time.sleep(0.05)
            with lock:
                if any(k == probe.key_expression for k, _ in samples):
                    break
        assert any(k == probe.key_expression for k, _ in samples), "the raw subscription never got a sample"
        time.sleep(0.2)
        t0 = time.time_ns()
        rng = np.random.default_rng(3)
        for i in range(5):
            pubs["fields"].publish(data=float(i))
            pubs["latched"].publish_message(rm.float64_msg(STORE, 0.5 * i))
            cloud = rm.cloud_msg(STORE, time.time_ns(), rng.normal(size=(2000 if i % 2 else 2, 3)),
                                 rng.integers(0, 12, 2000 if i % 2 else 2))
            if i % 2:
                head, data, tail = rm.cloud_cdr_parts(STORE, cloud)
                pubs["cloud"].publish_cdr(head, bytes(data), tail)
            else:
                pubs["cloud"].publish_message(cloud)
            o.publish_all(outs, 0.1 * i)
            time.sleep(0.01)   # paced: a DROP publisher's queue never fills, whatever the machine's load
        t1 = time.time_ns()
        deadline = time.monotonic() + 10
        wanted = 3 * 5 + len(outs) * 5
        while time.monotonic() < deadline:
            with lock:
                data_samples = [s for s in samples if not s[0].startswith("@") and not s[0].endswith("/probe")]
            if len(data_samples) >= wanted:
                break
            time.sleep(0.02)
        time.sleep(0.2)   # nothing more may come
        sub.undeclare()
        o.close_all(outs)
        publishers = list(pubs.values()) + [out._pub for out in outs] + [probe]
        by_key = {p.key_expression: p for p in publishers}
        with lock:
            data_samples = [s for s in samples if s[0] in by_key]
            others = [s for s in samples if s[0] not in by_key and not s[0].startswith("@")
                      and "/@adv/" not in s[0]]
        assert others == []
        seqs = {}
        for key, att in data_samples:
            assert att is not None, f"a sample on {key} without rmw_zenoh's attachment"
            seq, stamp, gid = _attachment(att)
            assert gid == by_key[key].gid
            if key != probe.key_expression:
                assert t0 <= stamp <= t1 + 10**9
            seqs.setdefault(key, []).append(seq)
        # Every publisher's samples arrive numbered by its sequence, in order. The keep_all cloud publisher (BLOCK)
        # loses none: 0..4. The others are DROP publishers as rmw_zenoh maps their QoS, which Zenoh may thin out
        # on a loaded machine; the sequence number of each sample that arrives counts the puts before it, all
        # through the one put that writes the attachment.
        assert seqs[pubs["cloud"].key_expression] == [0, 1, 2, 3, 4]
        for p in publishers:
            got = seqs.get(p.key_expression, [])
            assert got, f"no sample of {p.topic} arrived"
            assert got == sorted(set(got)) and got[-1] < p.published, (p.topic, got, p.published)
        assert sum(p.published for p in publishers if p is not probe) == wanted
        assert len({p.gid for p in publishers}) == len(publishers)   # one gid a publisher
        assert pubs["cloud"].shm_published == (2 if shm else 0)      # the 2000-point clouds
        assert "0/robot1/jtc/speed_scaling_input/" in outs[0]._pub.key_expression


def _tokens(node):
    found = set()
    for reply in node._session.liveliness.get(f"@ros2_lv/{node.domain_id}/**", timeout=2.0):
        if reply.ok is not None:
            found.add(str(reply.ok.key_expr))
    return [t.split("/") for t in found]


def test_one_node_identity_per_session():
    with z.Router(z.free_port()) as router, \
            z.RosNode(router.endpoint, mode="client", node_name="cobotsafe_monitor") as node:
        node.publisher("/a", "std_msgs/msg/Float64")
        node.publisher("/jtc/speed_scaling_input", "control_msgs/msg/SpeedScalingFactor", durability="transient_local")
        node.subscribe("/joint_states", "sensor_msgs/msg/JointState", lambda m: None)
        node.subscribe_cloud("/cloud", lambda *a: None)
        zid = node._session.session_id
        ours = [t for t in _tokens(node) if t[2] == zid]
        nodes = [t for t in ours if t[5] == "NN"]
        entities = [t for t in ours if t[5] in ("MP", "MS")]
        # @ros2_lv/<domain>/<zid>/<node id>/<entity id>/<kind>/<enclave>/<namespace>/<node name>/...
        assert len(nodes) == 1, nodes
        assert nodes[0][3] == nodes[0][4] == str(node.node_id) and nodes[0][8] == "cobotsafe_monitor"
        assert len(entities) == 4
        assert all(t[3] == str(node.node_id) and t[8] == "cobotsafe_monitor" for t in entities), entities
        ids = [t[4] for t in entities]
        assert len(set(ids)) == 4 and str(node.node_id) not in ids   # one id space, as rmw_zenoh numbers them
        assert sorted(t[5] for t in entities) == ["MP", "MP", "MS", "MS"]
        assert {e.node for e in node.endpoints()} == {"cobotsafe_monitor"}
    with pytest.raises(ValueError, match="node_name is 'two words'"):
        z.RosNode("tcp/127.0.0.1:7447", node_name="two words")


def test_domain_id_from_ros_domain_id_and_the_cell(monkeypatch):
    monkeypatch.delenv("ROS_DOMAIN_ID", raising=False)
    assert z.ros_domain_id() == 0 and z.ros_domain_id(5) == 5
    monkeypatch.setenv("ROS_DOMAIN_ID", "7")
    assert z.ros_domain_id() == 7 and z.ros_domain_id(3) == 3   # the cell's ros.domain_id overrides it
    assert z.ros_domain_id(0) == 0
    for bad in ("x", "233", "-1", "1.5"):
        monkeypatch.setenv("ROS_DOMAIN_ID", bad)
        with pytest.raises(ValueError, match=f"ROS_DOMAIN_ID is {bad!r}"):
            z.ros_domain_id()
    for bad in (233, -1, True, 1.0):
        with pytest.raises(ValueError, match="domain_id is"):
            z.ros_domain_id(bad)
    assert load_config({}).ros.domain_id is None
    assert load_config({"ros": {"domain_id": 0}}).ros.domain_id == 0
    with pytest.raises(ValueError, match="ros.domain_id = 233"):
        load_config({"ros": {"domain_id": 233}})
    for cell in ("baxter", "panda"):   # the bundled cells leave it to ROS_DOMAIN_ID
        assert load_config(cell_path(cell)).ros.domain_id is None


def _cell(router: str, **ros):
    raw = tomllib.loads(cell_path("baxter").read_text())
    raw["outputs"] = [{"type": "speed_scaling", "controller": "joint_trajectory_controller", "namespace": "/robot1"},
                      {"type": "speed_scaling", "topic": "/cell/safety/factor"}]
    raw["ros"].update(router=router, **ros)
    return load_config(raw)


@pytest.mark.parametrize("env, configured, domain", [(None, None, 0), ("7", None, 7), ("7", 3, 3)])
def test_live_monitor_domain_and_namespaced_outputs(monkeypatch, env, configured, domain):
    """The live monitor's key expressions and tokens carry the domain ROS_DOMAIN_ID or the cell gives; its
    speed scaling goes to a namespaced controller's topic and to a full topic name; a subscriber in that
    domain receives it, one in another domain does not."""
    if env is None:
        monkeypatch.delenv("ROS_DOMAIN_ID", raising=False)
    else:
        monkeypatch.setenv("ROS_DOMAIN_ID", env)
    with z.Router(z.free_port()) as router:
        cfg = _cell(router.endpoint, **({} if configured is None else {"domain_id": configured}))
        live = lv.LiveMonitor(cfg, mode="client")
        try:
            assert live.node.domain_id == domain
            topics = [out.topic for out in live.outputs]
            assert topics == ["/robot1/joint_trajectory_controller/speed_scaling_input", "/cell/safety/factor"]
            assert [out._pub.key_expression.split("/control_msgs::")[0] for out in live.outputs] == [
                f"{domain}/robot1/joint_trajectory_controller/speed_scaling_input", f"{domain}/cell/safety/factor"]
            assert live.node.node_token_key.startswith(f"@ros2_lv/{domain}/")
            assert {e.topic for e in live.node.endpoints() if e.kind == "MP"} == set(topics)
            got = {d: [] for d in (domain, domain + 1)}
            with _raw_session(router.endpoint) as raw:
                subs = [raw.declare_subscriber(f"{d}/robot1/joint_trajectory_controller/speed_scaling_input/**",
                                               lambda s, d=d: got[d].append(s.payload.to_bytes())) for d in got]
                time.sleep(0.3)
                live.run(0.3)
                time.sleep(0.3)
                for s in subs:
                    s.undeclare()
            assert got[domain] and not got[domain + 1]
            factor = STORE.deserialize_cdr(got[domain][-1], rm.SPEED_SCALING_FACTOR).factor
            assert factor == 0.0   # no inputs: the monitor stops the robot
        finally:
            live.close()


def test_router_listen_endpoints(tmp_path, capsys):
    p1, p2 = z.free_port(), z.free_port()
    with z.Router(listen=[f"tcp/127.0.0.1:{p1}", f"tcp/127.0.0.1:{p2}"]) as router:
        assert router.endpoint == f"tcp/127.0.0.1:{p1}" and router.listen[1] == f"tcp/127.0.0.1:{p2}"
        for port in (p1, p2):   # a client reaches it on either
            with z.RosNode(f"tcp/127.0.0.1:{port}", mode="client") as node:
                node.publisher("/x", "std_msgs/msg/Float64")
                assert [e.topic for e in node.endpoints("/x")] == ["/x"]
    for bad, match in (([], "listen is"), ("tcp/127.0.0.1:1", "listen is"), (["udp/1.2.3.4:5"], r"listen\[0\]"),
                       ([f"tcp/127.0.0.1:{p1}", "tcp/x:0"], r"listen\[1\]")):
        with pytest.raises(ValueError, match=match):
            z.Router(listen=bad)
    cfg = load_config({"ros": {"router": f"tcp/127.0.0.1:{p1}"}})
    assert lv.router_listen(cfg, cfg.ros.router) == (f"tcp/127.0.0.1:{p1}",)   # the default: loopback only
    assert lv.router_listen(cfg, cfg.ros.router, [f"tcp/0.0.0.0:{p1}"]) == (f"tcp/0.0.0.0:{p1}",)
    assert lv.router_listen(cfg, cfg.ros.router, [f"tcp/[::]:{p1}"]) == (f"tcp/[::]:{p1}",)
    with pytest.raises(ValueError, match="none of them is"):
        lv.router_listen(cfg, cfg.ros.router, [f"tcp/0.0.0.0:{p2}"])
    remote = load_config({"ros": {"router": "tcp/10.0.0.5:7447"}})
    with pytest.raises(ValueError, match="expected a 127.0.0.1 endpoint"):
        lv.router_listen(remote, remote.ros.router)
    listed = load_config({"ros": {"router": "tcp/10.0.0.5:7447", "router_listen": ["tcp/0.0.0.0:7447"]}})
    assert lv.router_listen(listed, listed.ros.router) == ("tcp/0.0.0.0:7447",)
    # the command line: a router on every interface, the monitor connecting through loopback
    toml = tmp_path / "cell.toml"
    toml.write_text(f'[ros]\nrouter = "tcp/127.0.0.1:{p2}"\n[[outputs]]\ntype = "float64"\n')
    rc = lv.main(["--config", str(toml), "--start-router", "--router-listen", f"tcp/0.0.0.0:{p2}",
                  "--duration", "0.3", "--no-status"])
    err = capsys.readouterr().err
    assert rc == 0, err
    assert f"Zenoh router listening on tcp/0.0.0.0:{p2}" in err
    assert lv.main(["--config", str(toml), "--router-listen", f"tcp/0.0.0.0:{p2}"]) == 2
    assert "--router-listen without --start-router" in capsys.readouterr().err


def test_command_line_with_shared_memory(tmp_path, capsys):
    """`cobotsafe monitor --start-router` with ros.shared_memory = true: the router and the monitor's session
    enable it; the summary says how many samples came through it (none here: no inputs are published)."""
    port = z.free_port()
    toml = tmp_path / "cell.toml"
    toml.write_text(f'[ros]\nrouter = "tcp/127.0.0.1:{port}"\nshared_memory = true\n[[outputs]]\ntype = "float64"\n')
    assert load_config(toml).ros.shared_memory is True
    rc = lv.main(["--config", str(toml), "--start-router", "--duration", "0.3", "--no-status"])
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    assert f"Zenoh router listening on tcp/127.0.0.1:{port} (shared memory)" in captured.err
    assert "in shared memory:" in captured.out
    toml.write_text('[ros]\nshared_memory = "yes"\n')
    assert lv.main(["--config", str(toml), "--duration", "0.3"]) == 2
    assert "ros.shared_memory = 'yes'" in capsys.readouterr().err
