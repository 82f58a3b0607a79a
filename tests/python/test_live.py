"""The live monitor end to end: Zenoh topics in (another process), the Monitor, SpeedScalingFactor out.

- real data: the simulator's depth-camera cloud of a person and a Baxter joint state, published from a
  second process through a test-started router; the factor a subscriber receives equals the δ of the
  kernel computed directly on the same inputs (float32 cloud, the monitor's reported latency allowance)
  to 1e-12;
- a router restart during a run: δ = 0 within one watchdog period after the clouds stop, recovery once
  the router is back and fresh data flows, the loop never stops cycling;
- the command line (`cobotsafe monitor` through main()).
"""

from __future__ import annotations

import multiprocessing
import threading
import time
import tomllib

import numpy as np
import pytest

pytest.importorskip("zenoh")
pytest.importorskip("zenoh_ros2_sdk")

import cobotsafe as cs  # noqa: E402
from cobotsafe.monitor import Monitor, allowance_radii, cell_path, load_config  # noqa: E402
from cobotsafe.monitor import live as lv  # noqa: E402
from cobotsafe.monitor import zenoh_io as z  # noqa: E402

CONTROLLER = "joint_trajectory_controller"
FACTOR_TOPIC = f"/{CONTROLLER}/speed_scaling_input"


def _cell(router: str, **sections):
    """The bundled Baxter cell with its outputs replaced by the three ROS outputs and `sections` merged in."""
    raw = tomllib.loads(cell_path("baxter").read_text())
    raw["outputs"] = [{"type": "speed_scaling", "controller": CONTROLLER}, {"type": "float64", "topic": "/delta"},
                      {"type": "override", "topic": "/speed_ovr"}]
    raw["ros"]["router"] = router
    for name, values in sections.items():
        raw.setdefault(name, {}).update(values)
    return load_config(raw)


def _publish_cell_inputs(endpoint, names, q, dq, points, labels, cloud_rate, joint_rate, ready, stop, shm=False):
    """Child process: the camera (PointCloud2 at cloud_rate) and the robot driver (measured and nominal
    JointState at joint_rate), stamped with the send time, until `stop` is set; `shm`: Zenoh shared memory."""
    from cobotsafe.monitor import ros_msgs as rm
    from cobotsafe.monitor import zenoh_io as zc

    store = rm.typestore("jazzy")
    with zc.RosNode(endpoint, mode="client", node_name="cell_inputs", shared_memory=shm) as node:
        cloud = node.publisher("/cobotsafe/human_cloud", "sensor_msgs/msg/PointCloud2")
        joints = node.publisher("/joint_states", "sensor_msgs/msg/JointState")
        nominal = node.publisher("/cobotsafe/nominal_joint_states", "sensor_msgs/msg/JointState")
        ready.set()
        start = time.monotonic()
        next_cloud = next_joint = start
        while not stop.is_set():
            now = time.monotonic()
            if now >= next_joint:
                t = time.time_ns()
                joints.publish_message(rm.joint_state_msg(store, t, names, q, dq))
                nominal.publish_message(rm.joint_state_msg(store, t, names, q, dq))
                next_joint += 1.0 / joint_rate
            if now >= next_cloud:
                cloud.publish_message(rm.cloud_msg(store, time.time_ns(), points, labels))
                next_cloud += 1.0 / cloud_rate
            time.sleep(max(0.0, min(next_joint, next_cloud) - time.monotonic()))


@pytest.fixture(scope="module")
def baxter_scene():
    """A Baxter configuration and the simulated camera's cloud of the person whose monitored δ (with the
    latency allowance of typical ages: cloud 30 ms, joint state 5 ms) is in (0.2, 0.9), and whose δ
    without any allowance is below 0.9 too."""
    from cobotsafe.sim.human import make_scene

    robot = cs.robots.load("baxter")
    cfg = _cell("tcp/127.0.0.1:7447")
    sf, wd = cfg.safety, cfg.watchdog
    latency = wd.max_compute_time + sf.actuation_delay + wd.clock_tolerance
    c_table, _ = cfg.contact_model().coefficients(cfg.regions)
    code = {r: i for i, r in enumerate(cfg.regions)}
    scene = make_scene("baxter", 3, 3.0)
    rng = np.random.default_rng(1)
    for _ in range(300):
        q = robot.lower + rng.random(robot.nq) * (robot.upper - robot.lower)
        dq = robot.velocity_limit * rng.uniform(-0.4, 0.4, robot.nq)
        seg = robot.segments(q, dq)
        cloud = scene.visible(2.0, (seg.a, seg.b, robot.radius))
        labels = np.array([code[r] for r in cloud.regions], dtype=np.int64)
        points = cloud.points.astype(np.float32).astype(np.float64)  # what PointCloud2 carries
        seg.radius = robot.radius + allowance_radii(
            robot.radius, seg.va, seg.vb, seg.maa, seg.mbb, human_allowance=sf.human_speed * (0.03 + latency),
            robot_time=0.005 + latency, criterion=sf.criterion, mode=sf.allowance, stop_time=sf.stop_time,
            c_max=float(c_table.max()), h_max=0.0)
        res = cs.scale(seg, points, c_table[labels], stop_time=sf.stop_time, min_distance=sf.min_distance)
        raw = cs.scale_robot(robot, q, dq, points, c_table[labels], stop_time=sf.stop_time,
                             min_distance=sf.min_distance)
        if 0.2 < res.delta < 0.9 and raw.delta < 0.9:   # limited with and without the allowance
            return robot, q, dq, points, labels, c_table
    pytest.fail("no Baxter configuration with a monitored 0.2 < delta < 0.9 near the simulated person")


def _run_live(live, duration):
    done = {}

    def target():
        try:
            done["stats"] = live.run(duration)
        except BaseException as exc:  # reported by the test
            done["error"] = exc

    th = threading.Thread(target=target, name="live-monitor")
    th.start()
    return th, done


@pytest.mark.parametrize("criterion, shm", [("mixed", False), ("pfl", False), ("mixed", True)])
def test_live_factor_equals_the_kernel_on_the_same_inputs(baxter_scene, criterion, shm, capsys):
    """With Zenoh shared memory on (router, camera, monitor: ros.shared_memory) as off, every factor is the
    kernel's δ on the same inputs: SHM changes how the cloud travels, not the decision."""
    robot, q, dq, points, labels, c_table = baxter_scene
    ctx = multiprocessing.get_context("spawn")
    with z.RouterProcess(shared_memory=shm) as router:
        cfg = _cell(router.endpoint, safety={"criterion": criterion}, watchdog={"ramp_time": 0.0},
                    ros={"shared_memory": shm})
        assert cfg.ros.shared_memory is shm
        outs = []
        # compute time 0 (an injected timer): the cell's 10 ms bound is not what is tested here, and a loaded
        # machine would overrun cycles (δ = 0) until too few are left to compare
        mon = Monitor.from_config(cfg, clock=time.time, timer=lambda: 0.0)

        def on_output(out):
            # a loaded machine runs fewer cycles a second: run until 40 have had fresh data, not for a set time
            outs.append(out)
            if out.ok and sum(o.ok for o in outs) == 40:
                live.stop()

        live = lv.LiveMonitor(cfg, mode="client", monitor=mon, on_output=on_output)
        try:
            factors = []
            live.node.subscribe(FACTOR_TOPIC, "control_msgs/msg/SpeedScalingFactor",
                                lambda m: factors.append(m.fields["factor"]))
            ready, stop = ctx.Event(), ctx.Event()
            proc = ctx.Process(target=_publish_cell_inputs, args=(
                router.endpoint, robot.joint_names, q, dq, points, labels, 30.0, 100.0, ready, stop, shm))
            proc.start()
            try:
                assert ready.wait(30), "publisher process did not start"
                assert live.node.shared_memory is shm
                th, done = _run_live(live, 60.0)
                th.join(90)
            finally:
                stop.set()
                proc.join(30)
            assert "error" not in done, done.get("error")
            deadline = time.monotonic() + 10.0          # the last factors (and the final 0) still on their way
            while len(factors) < len(outs) + 1 and time.monotonic() < deadline:
                time.sleep(0.01)
        finally:
            live.close()
    ok = [o for o in outs if o.ok]
    assert len(ok) >= 40, f"only {len(ok)} ok cycles of {len(outs)}: {live.summary()}"
    assert live.monitor.rejected == {}
    # the clouds came through shared memory exactly when it is on (the joint states are under SHM_MIN_BYTES)
    clouds = live.node.received[cfg.inputs.cloud_topic]
    assert clouds > 0 and live.node.shm_received.get(cfg.inputs.cloud_topic, 0) == (clouds if shm else 0)
    assert live.node.shm_received.get(cfg.inputs.joint_state_topic, 0) == 0
    # Every cycle's δ was published, in order, and the run ended with δ = 0.
    published = [o.delta for o in outs] + [0.0]
    assert factors[-1] == 0.0
    assert factors == published
    # The δ of the kernel, computed here on the same inputs: the robot's segments at (q, q̇ₙ) with the radius
    # inflated by the latency allowance of the cycle's ages, the float32 cloud, c of each label.
    sf = cfg.safety
    wd = cfg.watchdog
    latency = wd.max_compute_time + sf.actuation_delay + wd.clock_tolerance
    checked = 0
    for out in ok[-20:]:
        seg = robot.segments(q, dq)
        e_h = sf.human_speed * (max(out.cloud_age, 0.0) + latency)
        allowance = allowance_radii(robot.radius, seg.va, seg.vb, seg.maa, seg.mbb, human_allowance=e_h,
                                    robot_time=max(out.joint_age, 0.0) + latency, criterion=sf.criterion,
                                    mode=sf.allowance, stop_time=sf.stop_time, c_max=float(c_table.max()), h_max=0.0)
        np.testing.assert_allclose(allowance, out.allowance, rtol=0, atol=1e-15)
        seg.radius = robot.radius + allowance
        direct = cs.scale(seg, points, c_table[labels], stop_time=sf.stop_time, min_distance=sf.min_distance,
                          criterion=sf.criterion)
        assert abs(out.delta - direct.delta) <= 1e-12
        assert out.delta in factors
        checked += 1
    assert checked == 20
    bare = cs.scale_robot(robot, q, dq, points, c_table[labels], stop_time=sf.stop_time,
                          min_distance=sf.min_distance, criterion=sf.criterion)
    if criterion == "pfl":   # PFL does not use distance: no allowance, scale_robot itself
        assert all(abs(o.delta - bare.delta) <= 1e-12 for o in ok[-20:])
    else:                    # the allowance only lowers δ
        assert all(o.delta <= bare.delta for o in ok)
    with capsys.disabled():
        d = np.array([o.delta for o in ok])
        print(f"\nlive {criterion}{' (shared memory)' if shm else ''}: {len(outs)} cycles, {len(ok)} ok, δ {d.min():.4f}..{d.max():.4f} "
              f"(scale_robot without allowance {bare.delta:.4f}), {len(factors)} factors received")


def test_router_restart_stops_then_recovers(baxter_scene, capsys):
    robot, q, dq, points, labels, _ = baxter_scene
    ctx = multiprocessing.get_context("spawn")
    max_cloud_age, rate = 0.1, 100.0
    # The loop thread's cadence is the scheduler's on a loaded machine (tens of ms late now and then): the
    # bounds on time below allow that. What they catch, a loop waiting on the missing router, holds it for the
    # whole 1 s outage.
    hole = 0.3
    with z.RouterProcess() as router:
        # joint states may be older than clouds here, so that the cloud's watchdog is the one that trips
        cfg = _cell(router.endpoint, cycle={"rate": rate},
                    watchdog={"max_cloud_age": max_cloud_age, "max_joint_age": 0.25, "ramp_time": 0.2})
        outs = []
        # compute time 0 (an injected timer): overruns (δ = 0) are not what is tested here
        mon = Monitor.from_config(cfg, clock=time.time, timer=lambda: 0.0)
        live = lv.LiveMonitor(cfg, mode="client", monitor=mon, on_output=outs.append)
        try:
            ready, stop = ctx.Event(), ctx.Event()
            proc = ctx.Process(target=_publish_cell_inputs, args=(
                router.endpoint, robot.joint_names, q, dq, points, labels, 30.0, 100.0, ready, stop))
            proc.start()
            try:
                assert ready.wait(30), "publisher process did not start"
                th, done = _run_live(live, 60.0)       # stopped below, once δ > 0 again after the restart
                time.sleep(1.5)
                killed = time.time()
                router.stop()           # SIGKILL: the router disappears as a crashed one does
                time.sleep(1.0)
                router.start()
                restarted = time.time()
                # Reconnecting takes what the machine gives it (seconds under load): wait for the recovery.
                seen, deadline = 0, time.monotonic() + 45.0
                while time.monotonic() < deadline and th.is_alive():
                    new, seen = outs[seen:], len(outs)
                    if any(o.ok and o.delta > 0 and o.cloud_stamp > restarted for o in new):
                        break
                    time.sleep(0.05)
                time.sleep(0.2)
                live.stop()
                th.join(30)
            finally:
                stop.set()
                proc.join(30)
        finally:
            live.close()
    assert "error" not in done, done.get("error")
    assert not th.is_alive()
    stamps = np.array([o.stamp for o in outs])
    # Before the outage: ok cycles with δ > 0.
    before = [o for o in outs if o.stamp < killed]
    assert any(o.ok and o.delta > 0 for o in before)
    # The last cloud that arrived before the outage, and the first after it.
    last_cloud = max(o.cloud_stamp for o in outs if o.stamp < killed + 0.5 and np.isfinite(o.cloud_stamp)
                     and o.cloud_stamp < killed + 0.05)
    first_new = min(o.cloud_stamp for o in outs if np.isfinite(o.cloud_stamp) and o.cloud_stamp > killed + 0.05)
    assert first_new - last_cloud > 0.9   # the router was down for 1 s: no cloud can have come through
    gap = [o for o in outs if last_cloud < o.stamp < first_new]
    # Never a δ > 0 from a cloud older than max_cloud_age; δ = 0 from one watchdog period on.
    for o in outs:
        if o.ok:
            assert o.stamp - o.cloud_stamp <= max_cloud_age
    late = [o for o in gap if o.stamp > last_cloud + max_cloud_age]
    assert late and all(o.delta == 0.0 and not o.ok for o in late)
    assert {o.reason for o in late} <= {"stale_cloud", "stale_joint_state"}
    assert late[0].reason == "stale_cloud"
    first_stop = min(o.stamp for o in gap if not o.ok)
    assert first_stop <= last_cloud + max_cloud_age + 1.0 / rate + hole
    # The loop kept cycling through the outage (the watchdog's cycles): no hole in them.
    in_gap = stamps[(stamps > last_cloud) & (stamps < first_new)]
    assert np.diff(in_gap).max() < hole
    # Recovery: fresh clouds after the restart give ok cycles with δ > 0 again.
    after = [o for o in outs if o.stamp > first_new]
    assert any(o.ok and o.delta > 0 for o in after)
    recovered = min(o.stamp for o in after if o.ok and o.delta > 0)
    with capsys.disabled():
        print(f"\nrouter restart: last cloud before the outage at +0 ms, first δ = 0 at "
              f"+{(first_stop - last_cloud) * 1e3:.0f} ms (max_cloud_age {max_cloud_age * 1e3:.0f} ms, period "
              f"{1e3 / rate:.0f} ms); no cloud for {1e3 * (first_new - last_cloud):.0f} ms (router killed, restarted "
              f"{1e3 * (restarted - killed):.0f} ms later), δ > 0 again {(recovered - first_new) * 1e3:.0f} ms after "
              f"the first new cloud; {len(outs)} cycles, rejected {live.monitor.rejected}, stops {live.monitor.stops}")


def _cell_file(tmp_path, port: int):
    """The bundled Baxter cell as a TOML file whose router is tcp/127.0.0.1:port."""
    toml = tmp_path / "cell.toml"
    toml.write_text(cell_path("baxter").read_text().replace('router = "tcp/127.0.0.1:7447"',
                                                            f'router = "tcp/127.0.0.1:{port}"'))
    return toml


def test_command_line_runs_starts_a_router_and_writes_csv(tmp_path, capsys):
    """--csv FILE and --out DIR (the cell's csv and bag outputs, built by the registry as the replay builds them)."""
    from cobotsafe.monitor.bag import BagReader
    from cobotsafe.monitor.replay import read_csv

    port = z.free_port()
    toml = _cell_file(tmp_path, port)
    csv_path = tmp_path / "delta.csv"
    rc = lv.main(["--config", str(toml), "--start-router", "--duration", "0.6", "--no-status", "--csv", str(csv_path),
                  "--out", str(tmp_path / "out")])
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    assert "live monitor:" in captured.out and "float64 /cobotsafe/delta" in captured.out
    assert f"router listening on tcp/127.0.0.1:{port}" in captured.err
    rows = csv_path.read_text().splitlines()
    assert rows[0].split(",")[:4] == ["stamp", "delta", "ok", "reason"]
    # a row a cycle: about 60 cycles at 100 Hz, fewer when a loaded machine runs the loop late (not checked)
    cycles = int(captured.out.split("live monitor: ")[1].split()[0])
    assert len(rows) - 1 == cycles > 0, (len(rows), captured.out)
    assert all(r.split(",")[1] == "0.0" and r.split(",")[3] == "no_joint_state" for r in rows[1:])
    cols = read_csv(tmp_path / "out" / "delta.csv")
    assert list(cols["stamp"]) == list(read_csv(csv_path)["stamp"]) and list(cols["until"]) == list(cols["stamp"])
    assert set(cols["cycles"]) == {1.0}
    with BagReader(tmp_path / "out" / "delta_bag") as r:     # the Baxter cell's bag output: Float64
        assert [(m.time_ns, m.msg.data) for m in r.messages()] == [(round(t * 1e9), 0.0) for t in cols["stamp"]]


def test_command_line_with_the_view(tmp_path, capsys):
    """`cobotsafe monitor --view` opens the web view on 127.0.0.1 beside the live loop and closes it at the end."""
    pytest.importorskip("viser")
    port = z.free_port()
    toml = _cell_file(tmp_path, port)
    rc = lv.main(["--config", str(toml), "--start-router", "--duration", "0.4", "--no-status", "--view",
                  "--view-port", "0"])
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    assert "view at http://127.0.0.1:" in captured.err and "live monitor:" in captured.out


def test_command_line_writes_a_recording(tmp_path, capsys):
    """`cobotsafe monitor --rrd FILE` records every cycle's δ (here: stops, no joint state arrives) beside the CSV."""
    pytest.importorskip("rerun")
    from rerun.chunk import RrdReader

    port = z.free_port()
    toml = _cell_file(tmp_path, port)
    csv_path, rrd = tmp_path / "delta.csv", tmp_path / "live.rrd"
    rc = lv.main(["--config", str(toml), "--start-router", "--duration", "0.4", "--no-status", "--csv", str(csv_path),
                  "--rrd", str(rrd)])
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    assert f"recording to {rrd}" in captured.err
    rows = csv_path.read_text().splitlines()[1:]
    deltas = [v for ch in RrdReader(rrd).stream() if ch.entity_path == "/delta"
              for v in ch.to_record_batch().column("Scalars:scalars").to_pylist()]
    cycles = int(captured.out.split("live monitor: ")[1].split()[0])   # fewer on a loaded machine: not checked
    assert len(deltas) == len(rows) == cycles > 0 and all(d == [0.0] for d in deltas)
    status = [v for ch in RrdReader(rrd).stream() if ch.entity_path == "/status"
              for v in ch.to_record_batch().column("TextLog:text").to_pylist()]
    assert len(status) == 1 and status[0][0].startswith("no_joint_state")


def test_scheduling_of_the_loop_thread_is_set_and_restored():
    """cycle.realtime_priority puts the loop thread under SCHED_FIFO and cycle.gil_switch_interval sets Python's
    switch interval, both while run() runs (seen from on_output, in the loop thread), and both are restored after
    it; without the privilege the refusal names the key."""
    import os
    import sys

    port = z.free_port()
    seen = []

    def on_output(out):
        seen.append((os.sched_getscheduler(0), os.sched_getparam(0).sched_priority, sys.getswitchinterval()))

    cfg = _cell(f"tcp/127.0.0.1:{port}", cycle={"realtime_priority": 20, "gil_switch_interval": 0.0005},
                inputs={"expected_points": 30_000})
    switch_before = sys.getswitchinterval()
    with z.Router(port):
        live = lv.LiveMonitor(cfg, mode="client", outputs=[], on_output=on_output)
        try:
            if os.geteuid() != 0:
                with pytest.raises(ValueError, match=r"cycle\.realtime_priority = 20: SCHED_FIFO refused"):
                    live.run(0.2)
                return
            result = {}
            th = threading.Thread(target=lambda: result.update(sched=(live.run(0.2), os.sched_getscheduler(0))[1]))
            th.start()
            th.join(10)
        finally:
            live.close()
    assert seen and all(s == (os.SCHED_FIFO, 20, 0.0005) for s in seen), seen[:3]
    assert live.monitor._capacity >= 30_000     # inputs.expected_points: the buffers were prepared before the cycles
    assert result["sched"] == os.SCHED_OTHER                 # the thread's own policy again after run()
    assert sys.getswitchinterval() == switch_before


def test_command_line_errors_name_the_problem(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[watchdog]\nmax_cloud_age = -1\n")
    assert lv.main(["--config", str(bad), "--duration", "1"]) == 2
    assert "watchdog.max_cloud_age = -1" in capsys.readouterr().err
    assert lv.main(["--config", "baxter", "--router", "tcp/10.0.0.1:7447", "--start-router"]) == 2
    assert "expected a 127.0.0.1 endpoint" in capsys.readouterr().err
    assert lv.main(["--config", "baxter", "--router", "7447"]) == 2
    assert "--router is '7447'" in capsys.readouterr().err
    with pytest.raises(ValueError, match="cycle.rate = 0"):
        lv.LiveMonitor({"cycle": {"rate": 0.0, "step_on_cloud": True}}, node=object(), outputs=[])
