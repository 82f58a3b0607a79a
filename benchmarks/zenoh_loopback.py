"""Zenoh loopback: PointCloud2 latency between two processes, and message in -> δ out through the live monitor.

    .venv/bin/python benchmarks/zenoh_loopback.py [--messages 300] [--big-messages 100] [--quick]
                                                  [--shared-memory both|on|off]
                                                  [--json benchmarks/results/zenoh_loopback.json]

The script starts a Zenoh router (a child process on a free 127.0.0.1 port); every session is a
client of it, so every sample crosses two TCP hops (publisher -> router -> subscriber), as with
rmw_zenoh's router on the same host. `--shared-memory` (default both: every row twice, off then on, each
with its own router): with it on, the router and every session enable Zenoh's shared memory
(transport/shared_memory/enabled, ros.shared_memory of the cell) and the clouds are published from a buffer
of the publisher's SHM pool, so only a reference to it crosses the TCP links; off is rmw_zenoh's default.
Every cloud is published the same way in both modes: its CDR built once (ros_msgs.cloud_cdr_parts: head, data,
tail), the stamp written into the head per frame, the three parts written one after the other into the sample
(RosNode's Publisher.publish_cdr): into the SHM buffer, or joined into one bytes object.

1. transport: a publisher process sends N PointCloud2 of 5,000 and of 217,088 points (x, y, z float32
   + uint16 label, 16 bytes a point: 80 kB and 3.5 MB) at 30 Hz, keep_all (congestion control BLOCK:
   none may be lost), stamped just before the publish call; this process subscribes. Latency = receipt
   (our callback, after CDR decoding and the frombuffer view) - stamp: serialization, two hops,
   deserialization.
2. live path: a robot-driver process sends the measured and nominal joint states at 100 Hz; a camera
   process sends clouds at 30 Hz (5,000 points) or 10 Hz (217,088: the simulated person's points grown by
   copies in random order, and a depth frame in pixel order, monitor_latency.py's F), the person near the
   robot (δ < 1) for 3 frames (2 at 10 Hz), then the
   same cloud 10 m away (δ = 1) for 3 frames, and so on, and records every SpeedScalingFactor it
   receives; this process runs the LiveMonitor (Baxter cell: mixed, exact, 100 Hz + a cycle on each
   cloud, watchdog.max_compute_time 10 ms: a slower cycle is an overrun and emits δ = 0, which
   also counts as the reaction to a near frame; the recovery ramp is off).
   Latency = receipt of the first factor that reflects a change (0 < factor < 1 after the first near
   frame, = 1 after the first far one) - that frame's stamp: transport in, the monitor's cycle (feed,
   latency allowance, kernel), the output's publish, transport out.

`--pin-monitor CPU` gives the live monitor one core to itself: this process (its Zenoh threads included) runs
on CPU, the router and the publisher processes on the other cores (the issue's "on one core"; on the 2-core
VM of docs/benchmarks.md, without it, all of them share both cores).

Figures: p50 / p99 / worst [ms]. Same-host clocks (time.time()) on both sides. Set
ZENOH_LOOPBACK_DEBUG=1 to print every change of the live path with the factors that followed it.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import multiprocessing
import os
import platform
import struct
import sys
import threading
import time
import tomllib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DEBUG = bool(os.environ.get("ZENOH_LOOPBACK_DEBUG"))
SIZES = (5_000, 217_088)
SHM_MODES = {"both": (False, True), "off": (False,), "on": (True,)}
CLOUD_TOPIC = "/cobotsafe/human_cloud"
CONTROLLER = "joint_trajectory_controller"


def _stats(ms) -> dict:
    ms = np.asarray(ms, dtype=np.float64)
    if ms.size == 0:
        return {"n": 0, "p50_ms": None, "p99_ms": None, "worst_ms": None}
    return {"n": int(ms.size), "p50_ms": round(float(np.percentile(ms, 50)), 3),
            "p99_ms": round(float(np.percentile(ms, 99)), 3), "worst_ms": round(float(ms.max()), 3)}


# ---------------------------------------------------------------------------------------------- 1. transport

class CloudFrames:
    """A camera's clouds, ready to publish: the CDR (ros_msgs.cloud_cdr_parts) of each kind built once, the stamp
    written into a copy of its head per frame (the stamp's sec and nanosec are the CDR's first 8 bytes after the
    4-byte encapsulation), so that a frame costs the copy of its data into the sample and little else."""

    def __init__(self, store, kinds: dict):
        from cobotsafe.monitor import ros_msgs as rm

        self._parts = {}
        for kind, (pts, labels) in kinds.items():
            head, data, tail = rm.cloud_cdr_parts(store, rm.cloud_msg(store, 0, pts, labels))
            self._parts[kind] = (head, bytes(data), tail)   # ZShmMut takes bytes, not a view
        # the stamp's place in the head, checked against rosbags once
        kind = next(iter(kinds))
        probe = rm.cloud_cdr_parts(store, rm.cloud_msg(store, 1_234_567_890_123_456_789, *kinds[kind]))[0]
        if probe != self._stamped(kind, 1_234_567_890_123_456_789):
            raise RuntimeError("the PointCloud2 head's stamp is not at bytes 4-12: CloudFrames needs updating")

    def _stamped(self, kind, ns: int) -> bytearray:
        head = bytearray(self._parts[kind][0])
        struct.pack_into("<iI", head, 4, ns // 1_000_000_000, ns % 1_000_000_000)
        return head

    def publish(self, pub, kind) -> int:
        """Publish a frame of `kind` stamped now; returns the stamp [ns]."""
        ns = time.time_ns()
        _, data, tail = self._parts[kind]
        pub.publish_cdr(self._stamped(kind, ns), data, tail)
        return ns


def _transport_publisher(endpoint, points, count, rate, shm, ready, go, done, counts):
    from cobotsafe.monitor import ros_msgs as rm
    from cobotsafe.monitor import zenoh_io as z

    store = rm.typestore("jazzy")
    labels = np.arange(points, dtype=np.int64) % 12
    pts = np.random.default_rng(points).normal(size=(points, 3))
    frames = CloudFrames(store, {"cloud": (pts, labels)})
    with z.RosNode(endpoint, mode="client", node_name="camera", shared_memory=shm) as node:
        pub = node.publisher("/bench/cloud", "sensor_msgs/msg/PointCloud2", history="keep_all")
        ready.set()
        go.wait(60)
        start = time.perf_counter()
        for i in range(count):
            frames.publish(pub, "cloud")
            delay = start + (i + 1) / rate - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
        counts.put({"published": pub.published, "shm_published": pub.shm_published,
                    "shm_fallbacks": pub.shm_fallbacks})
        done.wait(60)


def transport(endpoint: str, points: int, count: int, rate: float, shm: bool = False) -> dict:
    from cobotsafe.monitor import zenoh_io as z

    ctx = multiprocessing.get_context("spawn")
    got = []
    load = os.getloadavg()
    with z.RosNode(endpoint, mode="client", node_name="bench_sink", shared_memory=shm) as node:
        node.subscribe_cloud("/bench/cloud", lambda stamp, p, lab, frame, received: got.append(received - stamp))
        ready, go, done, counts = ctx.Event(), ctx.Event(), ctx.Event(), ctx.Queue()
        proc = ctx.Process(target=_transport_publisher, args=(endpoint, points, count, rate, shm, ready, go, done,
                                                              counts))
        proc.start()
        try:
            if not ready.wait(60):
                raise RuntimeError("publisher process did not start")
            time.sleep(0.5)
            go.set()
            deadline = time.monotonic() + count / rate + 30
            while len(got) < count and time.monotonic() < deadline:
                time.sleep(0.05)
            sent = counts.get(timeout=30)
        finally:
            done.set()
            proc.join(60)
        rejected = node.rejected
    lat = np.array(got) * 1e3
    row = {"points": points, "shared_memory": shm, "bytes": 16 * points, "sent": count, "received": len(got),
           "rate_hz": rate, "publisher": sent, "load_average": load,
           "rejected": {f"{t} {r}": n for (t, r), n in rejected.items()}}
    row.update(_stats(lat[5:]))  # the first few carry connection warm-up
    return row


# ---------------------------------------------------------------------------------------------- 2. live path

CYCLE = {}   # extra [cycle] keys of the live runs (--realtime-priority, --gil-switch-interval)
RESERVE = [True]   # inputs.expected_points = the run's cloud size (--no-reserve: 0)


def _cell(endpoint: str, max_cloud_age: float = 0.1, expected_points: int = 0, shm: bool = False):
    from cobotsafe.monitor import cell_path, load_config

    raw = tomllib.loads(cell_path("baxter").read_text())
    raw["outputs"] = [{"type": "speed_scaling", "controller": CONTROLLER}]
    raw["ros"]["router"] = endpoint
    raw["ros"]["shared_memory"] = shm
    raw["watchdog"].update(ramp_time=0.0, max_cloud_age=max_cloud_age)
    raw["cycle"].update(rate=100.0, step_on_cloud=True, **CYCLE)
    raw["inputs"]["expected_points"] = expected_points
    return load_config(raw)


def near_cloud(points: int, seed: int = 1):
    """The simulated camera's cloud of the person near Baxter, grown to `points` points (copies with 2 mm
    jitter), with a Baxter state whose monitored δ is in (0, 1): (q, dq, points (N,3), labels (N,))."""
    import cobotsafe as cs
    from cobotsafe.sim.human import make_scene

    from cobotsafe.monitor import allowance_radii

    robot = cs.robots.load("baxter")
    cfg = _cell("tcp/127.0.0.1:7447")
    sf, wd = cfg.safety, cfg.watchdog
    latency = wd.max_compute_time + sf.actuation_delay + wd.clock_tolerance
    c_table, _ = cfg.contact_model().coefficients(cfg.regions)
    code = {r: i for i, r in enumerate(cfg.regions)}
    scene = make_scene("baxter", 3, 3.0)
    rng = np.random.default_rng(seed)
    for _ in range(300):
        q = robot.lower + rng.random(robot.nq) * (robot.upper - robot.lower)
        dq = robot.velocity_limit * rng.uniform(-0.4, 0.4, robot.nq)
        seg = robot.segments(q, dq)
        cloud = scene.visible(2.0, (seg.a, seg.b, robot.radius))
        labels = np.array([code[r] for r in cloud.regions], dtype=np.int64)
        # the monitored δ: radii inflated by the latency allowance of typical ages (cloud 30 ms, joints 5 ms)
        seg.radius = robot.radius + allowance_radii(
            robot.radius, seg.va, seg.vb, seg.maa, seg.mbb, human_allowance=sf.human_speed * (0.03 + latency),
            robot_time=0.005 + latency, criterion=sf.criterion, mode=sf.allowance, stop_time=sf.stop_time,
            c_max=float(c_table.max()), h_max=0.0)
        res = cs.scale(seg, cloud.points, c_table[labels], stop_time=sf.stop_time, min_distance=sf.min_distance)
        raw = cs.scale_robot(robot, q, dq, cloud.points, c_table[labels], stop_time=sf.stop_time,
                             min_distance=sf.min_distance)
        if 0.2 < res.delta < 0.9 and raw.delta < 0.9:   # limited with and without the allowance
            idx = rng.integers(0, len(labels), points)
            idx[: len(labels)] = np.arange(min(points, len(labels)))
            pts = cloud.points[idx] + rng.normal(scale=0.002, size=(points, 3))
            return robot, q, dq, pts, labels[idx]
    raise RuntimeError("no Baxter state with a monitored 0.2 < delta < 0.9 near the simulated person")


def frame_cloud():
    """A depth camera's 512 x 424 frame in pixel order (benchmarks/monitor_latency.py's F: the capsule person over
    a table, the floor and the wall, every pixel a human point) with Baxter's state of that workload:
    (robot, q, dq, points (217088, 3), labels)."""
    import cobotsafe as cs
    from monitor_latency import workloads

    q, dq, points, labels = workloads(2020)["F 217,088"]
    return cs.robots.load("baxter"), q, dq, points, labels


def _robot_driver(endpoint, names, q, dq, shm, ready, go, stop):
    """Child process: the robot driver, measured and nominal JointState at 100 Hz until `stop`."""
    from cobotsafe.monitor import ros_msgs as rm
    from cobotsafe.monitor import zenoh_io as z

    store = rm.typestore("jazzy")
    with z.RosNode(endpoint, mode="client", node_name="robot_driver", shared_memory=shm) as node:
        joints = node.publisher("/joint_states", "sensor_msgs/msg/JointState")
        nominal = node.publisher("/cobotsafe/nominal_joint_states", "sensor_msgs/msg/JointState")
        ready.set()
        go.wait(60)
        next_joint = time.monotonic()
        while not stop.is_set():
            t = time.time_ns()
            joints.publish_message(rm.joint_state_msg(store, t, names, q, dq))
            nominal.publish_message(rm.joint_state_msg(store, t, names, q, dq))
            next_joint += 0.01
            time.sleep(max(0.0, next_joint - time.monotonic()))


def _camera(endpoint, pts, labels, clouds, cloud_rate, hold, shm, ready, go, results):
    """Child process: the camera (PointCloud2 at cloud_rate, near / far person every `hold` clouds) and a
    subscriber of the controller's SpeedScalingFactor, in the same process so both use one clock."""
    from cobotsafe.monitor import ros_msgs as rm
    from cobotsafe.monitor import zenoh_io as z

    store = rm.typestore("jazzy")
    frames = CloudFrames(store, {"near": (pts, labels), "far": (pts + np.array([10.0, 0.0, 0.0]), labels)})
    factors = []
    with z.RosNode(endpoint, mode="client", node_name="camera", shared_memory=shm) as node:
        node.subscribe(f"/{CONTROLLER}/speed_scaling_input", "control_msgs/msg/SpeedScalingFactor",
                       lambda m: factors.append((m.receive_time, m.fields["factor"])))
        cloud = node.publisher(CLOUD_TOPIC, "sensor_msgs/msg/PointCloud2")
        ready.set()
        go.wait(60)
        time.sleep(0.5)                 # joint states flow first
        sends = []
        start = time.perf_counter()
        for i in range(clouds):
            kind = "near" if (i // hold) % 2 == 0 else "far"
            sends.append((frames.publish(cloud, kind), kind, i % hold == 0))
            time.sleep(max(0.0, start + (i + 1) / cloud_rate - time.perf_counter()))
        time.sleep(0.5)
        results.put((sends, list(factors), {"published": cloud.published, "shm_published": cloud.shm_published,
                                            "shm_fallbacks": cloud.shm_fallbacks}))


def _pinned(cpus, target, *args):
    """Runs target(*args) on `cpus` (a child process pins itself before it opens a session)."""
    if cpus:
        os.sched_setaffinity(0, cpus)
    target(*args)


def live_path(endpoint: str, points: int, clouds: int, cloud_rate: float = 30.0, hold: int = 3,
              max_cloud_age: float = 0.1, monitor_cpu: int = None, cloud: str = "shuffled", shm: bool = False) -> dict:
    """cloud: "shuffled" (near_cloud: the camera's person grown to `points` by copies in random order, which the
    kernel re-orders) or "frame" (frame_cloud: a 217,088-point depth frame in pixel order)."""
    from cobotsafe.monitor.live import LiveMonitor

    robot, q, dq, pts, labels = near_cloud(points) if cloud == "shuffled" else frame_cloud()
    points = len(pts)
    cfg = _cell(endpoint, max_cloud_age, points if RESERVE[0] else 0, shm)
    load = os.getloadavg()
    ctx = multiprocessing.get_context("spawn")
    outs, done_at, receipts = [], [], {}
    before = os.sched_getaffinity(0)
    others = (before - {monitor_cpu}) or before if monitor_cpu is not None else None
    if monitor_cpu is not None:
        os.sched_setaffinity(0, {monitor_cpu})  # threads started from here on (Zenoh's) inherit it

    def on_output(out):
        outs.append(out)
        done_at.append(time.time())   # the cycle's outputs were published

    def on_message(topic, msg, received):   # Zenoh thread: when each cloud reached the monitor
        if topic == CLOUD_TOPIC:
            receipts[int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)] = received

    live = LiveMonitor(cfg, mode="client", on_output=on_output, on_message=on_message)
    results = ctx.Queue()
    ready_d, ready_c, go, stop = ctx.Event(), ctx.Event(), ctx.Event(), ctx.Event()
    driver = ctx.Process(target=_pinned, args=(others, _robot_driver, endpoint, robot.joint_names, q, dq, shm, ready_d,
                                               go, stop))
    camera = ctx.Process(target=_pinned, args=(others, _camera, endpoint, pts, labels, clouds, cloud_rate, hold, shm,
                                               ready_c, go, results))
    driver.start()
    camera.start()
    try:
        if not (ready_d.wait(60) and ready_c.wait(60)):
            raise RuntimeError("publisher processes did not start")
        th = threading.Thread(target=live.run, args=(clouds / cloud_rate + 3.0,), daemon=True)
        th.start()
        time.sleep(0.3)
        go.set()
        sends, factors, camera_counts = results.get(timeout=clouds / cloud_rate + 60)
        live.stop()
        th.join(30)
    finally:
        stop.set()
        driver.join(30)
        camera.join(30)
        live.close()
        os.sched_setaffinity(0, before)
    ftimes = np.array([t for t, _ in factors])
    fvals = np.array([f for _, f in factors])
    cloud_stamps = np.array([o.cloud_stamp for o in outs])
    done = np.array(done_at)
    split = {kind: {"total": [], "in": [], "monitor": [], "out": []} for kind in ("near", "far")}
    for t_ns, kind, transition in sends:
        if not transition:
            continue
        t_send = t_ns * 1e-9
        # A far frame is reflected by the first factor = 1 after it (nothing else gives exactly 1); a near frame
        # by the first factor < 1 after it (a watchdog stop would also give 0: none occurs mid-stream here).
        match = (ftimes > t_send) & ((fvals < 1.0) if kind == "near" else (fvals == 1.0))
        hits = np.flatnonzero(match)
        if not hits.size:
            continue
        rec = split[kind]
        rec["total"].append((ftimes[hits[0]] - t_send) * 1e3)
        if DEBUG:
            used_ = np.flatnonzero(np.abs(cloud_stamps - t_send) < 1e-6)
            print(kind, "send", 0.0, "recv", (receipts.get(t_ns, np.nan) - t_send) * 1e3,
                  "first cycle done", (done[used_[0]] - t_send) * 1e3 if used_.size else None,
                  "delta", outs[used_[0]].delta if used_.size else None,
                  "factors after:", [(round((ft - t_send) * 1e3, 2), round(fv, 4)) for ft, fv in
                                     zip(ftimes[ftimes > t_send][:6], fvals[ftimes > t_send][:6])])
        received = receipts.get(t_ns)
        used = np.flatnonzero(np.abs(cloud_stamps - t_send) < 1e-6)
        if received is not None and used.size:
            rec["in"].append((received - t_send) * 1e3)            # camera -> the monitor's mailbox
            rec["monitor"].append((done[used[0]] - received) * 1e3)  # mailbox -> outputs published
            rec["out"].append((ftimes[hits[0]] - done[used[0]]) * 1e3)  # published -> the factor's receipt
    ok = [o for o in outs if o.ok]
    # compute time of the cycles that ran the kernel: ok ones, and overruns (stopped because the kernel took longer
    # than watchdog.max_compute_time); near = limited (δ < 1) or overrun, far = δ = 1
    # (a periodic cycle on a cloud that overran stops without a kernel call: kernel_delta NaN, not counted)
    ran = [o for o in outs if o.ok or (o.reason == "overrun" and np.isfinite(o.kernel_delta))]
    compute = {kind: np.array([o.compute_time for o in ran if (not o.ok or o.delta < 1.0) == (kind == "near")]) * 1e3
               for kind in ("near", "far")}
    near_delta = [o.delta for o in ok if o.delta < 1.0]
    row = {"points": points, "cloud": cloud, "shared_memory": shm, "load_average": load, "camera": camera_counts,
           "clouds_sent": len(sends), "cloud_rate_hz": cloud_rate,
           "changes": sum(1 for s_ in sends if s_[2]), "cycles": len(outs), "ok_cycles": len(ok),
           "stops": live.monitor.stops, "rejected": live.monitor.rejected,
           "superseded_clouds": live.stats.superseded_clouds,
           "near_delta_range": [round(min(near_delta), 6), round(max(near_delta), 6)] if near_delta else None,
           "cycle_ms": _stats(np.array(live.stats.cycle_times) * 1e3)}
    for kind in ("near", "far"):
        rec = split[kind]
        row[kind] = {"in_to_out_ms": _stats(rec["total"][1:]), "camera_to_monitor_ms": _stats(rec["in"][1:]),
                     "monitor_receipt_to_published_ms": _stats(rec["monitor"][1:]),
                     "published_to_received_ms": _stats(rec["out"][1:]), "compute_ms": _stats(compute[kind])}
    return row


# ---------------------------------------------------------------------------------------------- main

def machine() -> str:
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from bench_robot import machine as m

    return m()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--messages", type=int, default=300, help="5,000-point clouds in the transport test")
    parser.add_argument("--big-messages", type=int, default=100, help="217,088-point clouds in the transport test")
    parser.add_argument("--live-clouds", type=int, default=300,
                        help="clouds through the live monitor (5,000 points; a third of it for 217,088)")
    parser.add_argument("--quick", action="store_true", help="a tenth of the messages (both SHM modes by default)")
    parser.add_argument("--pin-monitor", type=int, default=None, metavar="CPU",
                        help="run the live monitor on CPU alone, the router and the publishers on the other cores")
    parser.add_argument("--realtime-priority", type=int, default=0, metavar="P",
                        help="the cell's cycle.realtime_priority: SCHED_FIFO at P for the monitor's loop thread")
    parser.add_argument("--gil-switch-interval", type=float, default=None, metavar="S",
                        help="the cell's cycle.gil_switch_interval [s] (default: the cell's, Python's 0.005)")
    parser.add_argument("--threads", type=int, default=1, metavar="T",
                        help="the cell's cycle.threads: the monitor's kernel (and cloud conversion) on T threads")
    parser.add_argument("--no-reserve", action="store_true",
                        help="inputs.expected_points = 0: the monitor allocates for the first cloud in its first cycle")
    parser.add_argument("--shared-memory", choices=tuple(SHM_MODES), default="both",
                        help="Zenoh shared memory: both (every row without, then with it), on, off (rmw_zenoh's "
                             "default)")
    parser.add_argument("--json", type=Path, default=ROOT / "benchmarks" / "results" / "zenoh_loopback.json")
    args = parser.parse_args(argv)
    if args.no_reserve:
        RESERVE[0] = False
    if args.realtime_priority:
        CYCLE["realtime_priority"] = args.realtime_priority
    if args.gil_switch_interval is not None:
        CYCLE["gil_switch_interval"] = args.gil_switch_interval
    if args.threads != 1:
        CYCLE["threads"] = args.threads
    scale = 0.1 if args.quick else 1.0
    import cobotsafe as cs
    import zenoh_ros2_sdk
    from cobotsafe.monitor import zenoh_io as z

    record = {"load_average_before": os.getloadavg(), "machine": machine(), "python": platform.python_version(), "cobotsafe": cs.__version__,
              "eclipse_zenoh": importlib.metadata.version("eclipse-zenoh"), "zenoh_ros2_sdk": zenoh_ros2_sdk.__version__,
              "mode": "client sessions through one router on 127.0.0.1", "transport": [], "live": []}
    print(f"machine: {record['machine']}")
    record["monitor_cpu"] = args.pin_monitor
    record["cycle"] = dict(CYCLE)
    record["expected_points"] = "the run's cloud size" if RESERVE[0] else 0
    everything = os.sched_getaffinity(0)
    if args.pin_monitor is not None:  # the router (started now) and the transport test keep off the monitor's core
        os.sched_setaffinity(0, (everything - {args.pin_monitor}) or everything)
    for shm in SHM_MODES[args.shared_memory]:
        mode = "shm" if shm else "tcp"
        with z.RouterProcess(shared_memory=shm) as router:
            for points, n in zip(SIZES, (args.messages, args.big_messages)):
                n = max(int(n * scale), 20)
                row = transport(router.endpoint, points, n, 30.0, shm)
                record["transport"].append(row)
                print(f"[{mode}] transport {points:>7} points ({row['bytes'] / 1e6:.2f} MB) x {row['sent']} at 30 Hz: "
                      f"{row['received']}/{row['sent']} received ({row['publisher']['shm_published']} from shared "
                      f"memory), latency p50 {row['p50_ms']} ms, p99 {row['p99_ms']} ms, worst {row['worst_ms']} ms "
                      f"(load {row['load_average'][0]:.2f})", flush=True)
            # 217,088 near points take the kernel tens of ms on a slow machine (see the compute figures): 10 Hz
            # frames, held for 2 frames, and a 250 ms max_cloud_age keep that run from superseding frames and
            # stopping between them.
            for points, rate, hold, age, cloud in ((SIZES[0], 30.0, 3, 0.1, "shuffled"),
                                                   (SIZES[1], 10.0, 2, 0.25, "shuffled"),
                                                   (SIZES[1], 10.0, 2, 0.25, "frame")):
                n = max(int(args.live_clouds * scale * rate / 30.0), 20)
                row = live_path(router.endpoint, points, n, rate, hold, age, args.pin_monitor, cloud, shm)
                record["live"].append(row)
                for kind in ("far", "near"):
                    r = row[kind]
                    what = "pixel-order frame" if cloud == "frame" else "points"
                    print(f"[{mode}] live path {points:>7} {what}, {kind} frames: message in -> δ out p50 "
                          f"{r['in_to_out_ms']['p50_ms']} ms, p99 {r['in_to_out_ms']['p99_ms']} ms, worst "
                          f"{r['in_to_out_ms']['worst_ms']} ms ({r['in_to_out_ms']['n']} changes; p50 camera -> "
                          f"monitor {r['camera_to_monitor_ms']['p50_ms']} ms, monitor receipt -> published "
                          f"{r['monitor_receipt_to_published_ms']['p50_ms']} ms (p99 "
                          f"{r['monitor_receipt_to_published_ms']['p99_ms']}), published -> received "
                          f"{r['published_to_received_ms']['p50_ms']} ms); compute p50 {r['compute_ms']['p50_ms']} "
                          f"ms, p99 {r['compute_ms']['p99_ms']} ms", flush=True)
                print(f"  near δ {row['near_delta_range']}, stops {row['stops']}, superseded "
                      f"{row['superseded_clouds']}, camera {row['camera']}, load {row['load_average'][0]:.2f}",
                      flush=True)
    record["load_average_after"] = os.getloadavg()
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(record, indent=2) + "\n")
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
