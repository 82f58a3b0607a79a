"""Message in -> delta out: the online monitor's cycle on a serialised ROS 2 PointCloud2, with the kernel
alone measured in the same run.

    .venv/bin/python benchmarks/monitor_latency.py [--calls 500] [--rounds 5] [--cpu 0] [--threads 1] [--json PATH]

Path timed per call (the bundled Baxter cell, its certified allowance, 14 segments: the longest capsule of
each of the 14 arm links, as workloads P and F of docs/benchmarks.md):
  CDR bytes of a sensor_msgs/PointCloud2 (rosbags) -> deserialize_cdr -> cloud_arrays (one frombuffer)
  -> Monitor.cloud (the message's records checked; the kernel reads them in place, docs/design.md §18; with
  --convert-copy the C++ loader: float32 -> float64, label -> c, checked, in one pass) -> Monitor.step (robot kinematics,
  allowance, kernel) -> control_msgs/SpeedScalingFactor serialised (the delta out)
Rows: "F 217,088" (512 x 424 frame: every pixel a human point, benchmarks/scenes.py's F), "P 5,000" (the
paper's workload: 5,000 points of the human model seen by the simulated camera) and "3F 651,264" (three cameras'
full frames fused into one cloud), each with its baseline
"kernel alone" (cs.scale on the same inflated segments and points, float64 arrays ready) and the monitor's
overhead = path - kernel. --threads T runs the monitor's kernel (cycle.threads) and the kernel alone on T threads
(pinned to CPUs cpu .. cpu + T - 1). Targets: p99 <= 5 ms for F and <= 1 ms for P on one core (issue 6), <= 10 ms for the
three fused frames (issue 23). Interleaved
rounds spread bursts of load from other processes over all rows.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import cobotsafe as cs  # noqa: E402
from cobotsafe.monitor import Monitor, load_cell  # noqa: E402
from cobotsafe.monitor.ros_msgs import (POINT_CLOUD2, SPEED_SCALING_FACTOR, cloud_arrays, cloud_msg,  # noqa: E402
                                        speed_scaling_msg, stamp_seconds, typestore)


def machine() -> str:
    cpu = "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} logical CPUs, load average {os.getloadavg()[0]:.2f}, {platform.system()} " \
           f"{platform.release()}"


def baxter14():
    """Baxter with the longest capsule of each arm link (14 segments), from the bundled profile."""
    from scenes import one_segment_per_link

    full = cs.robots.load("baxter")
    profile = cs.robots.read("baxter")
    keep = one_segment_per_link(full)
    profile["segment"] = [profile["segment"][i] for i in keep]
    return cs.Robot.from_urdf(cs.robots.urdf_path(profile), profile)


def labels_from_c(c: np.ndarray, regions) -> np.ndarray:
    """Region codes of points given by their c (each standard region has its own c)."""
    table = np.array([cs.body_regions()[r].c() for r in regions])
    codes = np.abs(c[:, None] - table[None]).argmin(axis=1)
    assert np.allclose(table[codes], c)
    return codes.astype(np.uint16)


def workloads(seed: int):
    """{name: (q, dq, points, labels)}: F (217,088-point frame) and P (5,000 camera points), Baxter's state."""
    from cobotsafe.samples import full_frame

    rng = np.random.default_rng(seed)
    scene = cs.human.default_scene("baxter", seed=seed)
    q, dq = scene.q, scene.dq
    cloud = scene.capture().cloud
    keep = np.sort(rng.choice(len(cloud), size=min(5000, len(cloud)), replace=False))
    regions = cs.region_names()
    p_labels = np.array([regions.index(cloud.regions[k]) for k in cloud.labels[keep]], dtype=np.uint16)
    frame, frame_c = full_frame(rng)
    # three cameras fused (issue 23): three full frames in one cloud, 651,264 points (full_frame has one viewpoint:
    # the load of three cameras, not their geometry)
    frames = [full_frame(rng) for _ in range(2)]
    fused = np.concatenate([frame] + [f for f, _ in frames])
    fused_c = np.concatenate([frame_c] + [c for _, c in frames])
    return {"F 217,088": (q, dq, frame, labels_from_c(frame_c, regions)),
            "P 5,000": (q, dq, cloud.points[keep], p_labels),
            "3F 651,264": (q, dq, fused, labels_from_c(fused_c, regions))}


# The path's stages, timed in every call: CDR -> message, message -> NumPy views, Monitor.cloud (the C++ conversion
# and checks), Monitor.step (all of it) and its timed section (robot update, allowance, kernel: MonitorOutput's
# compute_time), the reply's serialisation.
STAGES = ("decode", "views", "Monitor.cloud", "Monitor.step", "compute (in step)", "reply")


def stats(seconds) -> dict:
    ms = np.asarray(seconds) * 1e3
    return {"p50_ms": float(np.percentile(ms, 50)), "p99_ms": float(np.percentile(ms, 99)), "worst_ms": float(ms.max()),
            "calls": int(len(ms))}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--calls", type=int, default=500, help="timed calls per row and round... in all (default 500)")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--seed", type=int, default=2020)
    parser.add_argument("--cpu", type=int, default=0, help="pin to this CPU (-1: no pinning)")
    parser.add_argument("--threads", type=int, default=1,
                        help="the kernel's threads (the cell's cycle.threads; pinned to CPUs cpu .. cpu + threads - 1)")
    parser.add_argument("--json", type=Path, default=HERE / "results" / "monitor_latency.json")
    parser.add_argument("--convert-copy", action="store_true",
                        help="a writable message buffer: the monitor converts the cloud into its buffers instead of "
                             "reading the message in place (the path before docs/design.md §18)")
    parser.add_argument("--mix-workloads", action="store_true",
                        help="alternate the workloads' rounds (each round starts with the other's data in cache)")
    args = parser.parse_args(argv)
    if args.threads < 1:
        parser.error(f"--threads = {args.threads}: expected at least 1")
    if args.cpu >= 0:
        os.sched_setaffinity(0, set(range(args.cpu, args.cpu + args.threads)))
    cfg = load_cell("baxter")
    cfg = dataclasses.replace(cfg, cycle=dataclasses.replace(cfg.cycle, threads=args.threads))
    robot = baxter14()
    store = typestore(cfg.ros.distro)
    print(f"machine: {machine()}")
    print(f"python {platform.python_version()}, numpy {np.__version__}, cobotsafe {cs.__version__}; "
          f"pinned to CPUs {args.cpu}-{args.cpu + args.threads - 1}" if args.cpu >= 0 else "not pinned")
    print(f"kernel threads: {args.threads}")
    print(f"cell {cfg.name}: {cfg.safety.criterion}, allowance {cfg.safety.allowance}, v_h {cfg.safety.human_speed} m/s, "
          f"robot {len(robot)} segments")
    rows = {}
    for name, (q, dq, points, labels) in workloads(args.seed).items():
        t_stamp = 1_000_000_000_000
        # the CDR bytes as the Zenoh subscriber hands them over (zenoh_io.decode_payload: a memoryview of a bytes
        # object, so that deserialize_cdr makes msg.data a view; from a `bytes` object itself it copies the 3.5 MB
        # payload first, ~0.3 ms more). The message is immutable, so the monitor reads it in place; --convert-copy
        # keeps serialize_cdr's bytearray (writable views), which the monitor converts into its buffers, as it did
        # every message before docs/design.md §18.
        raw = store.serialize_cdr(cloud_msg(store, t_stamp, points, labels, frame_id="base"), POINT_CLOUD2)
        if not args.convert_copy:
            raw = memoryview(bytes(raw))
        mon = Monitor(robot, cfg)
        now = t_stamp * 1e-9 + 0.02          # the cloud is 20 ms old when the cycle runs
        mon.joint_state(now - 0.005, q, dq)
        count = [0]
        stages = {name: [] for name in STAGES}   # each stage's time in every call of the path [s]

        def path(raw=raw, mon=mon, now=now, stages=stages):
            clock = time.perf_counter
            t0 = clock()
            msg = store.deserialize_cdr(raw, POINT_CLOUD2)
            t1 = clock()
            pts, lab = cloud_arrays(msg, cfg.inputs.label_field)
            count[0] += 1
            t2 = clock()
            # a fresh stamp each call (the monitor rejects repeated stamps as out of order)
            mon.cloud(stamp_seconds(msg.header) + count[0] * 1e-6, pts, lab)
            t3 = clock()
            out = mon.step(now + count[0] * 1e-6)
            t4 = clock()
            reply = store.serialize_cdr(speed_scaling_msg(store, out.delta), SPEED_SCALING_FACTOR)
            t5 = clock()
            for name, a, b in zip(STAGES, (t0, t1, t2, t3, t3, t4), (t1, t2, t3, t4, t4, t5)):
                stages[name].append(b - a)
            stages["compute (in step)"][-1] = out.compute_time   # the step's timed section: robot, allowance, kernel
            return reply, out

        _, out = path()
        assert out.ok, out.detail
        seg = robot.segments(q, dq)
        seg.radius = np.asarray(robot.radius) + out.allowance
        pts64 = np.ascontiguousarray(np.asarray(points, dtype=np.float32), dtype=np.float64)
        c = cfg.contact_model().coefficients(cfg.regions)[0][labels]
        params = cs.Parameters(stop_time=cfg.safety.stop_time, min_distance=cfg.safety.min_distance,
                               criterion=cfg.safety.criterion)
        workspace = cs.Workspace(len(robot), len(points), args.threads)
        human = cs.Human(pts64, c)
        kernel_res = cs.Result()
        workspace.scale(seg, human, params, kernel_res)
        assert kernel_res.delta == out.kernel_delta, (kernel_res.delta, out.kernel_delta)

        def kernel(seg=seg, human=human, params=params, workspace=workspace, res=kernel_res):
            return workspace.scale(seg, human, params, res)

        rows[name] = {"path": (path, []), "kernel alone": (kernel, []), "stages": stages, "delta": out.delta,
                      "kernel_delta": out.kernel_delta, "points": len(points), "bytes": len(raw)}
    per_round = max(1, args.calls // args.rounds)

    def timed_rounds(group):
        for fn_name in ("path", "kernel alone"):
            for r in group:
                for _ in range(5):
                    r[fn_name][0]()
        for r in group:
            for times in r["stages"].values():
                times.clear()
        for _ in range(args.rounds):
            for r in group:
                for fn_name in ("path", "kernel alone"):
                    fn, times = r[fn_name]
                    for _ in range(per_round):
                        t0 = time.perf_counter()
                        fn()
                        times.append(time.perf_counter() - t0)

    # A monitor serves one camera: by default each workload is timed on its own (its rounds interleave the path
    # and the kernel alone). --mix-workloads alternates the workloads too, so that every round of one starts
    # with the caches full of the other's data, so that the oldest figures of docs/benchmarks-history.md, taken
    # that way, can be reproduced.
    if args.mix_workloads:
        timed_rounds(list(rows.values()))
    else:
        for r in rows.values():
            timed_rounds([r])
    result = {"machine": machine(), "python": platform.python_version(), "numpy": np.__version__,
              "cobotsafe": cs.__version__, "cpu": args.cpu, "threads": args.threads, "cell": cfg.name, "segments": len(robot),
              "allowance": cfg.safety.allowance, "date": time.strftime("%Y-%m-%d %H:%M"),
              "mix_workloads": args.mix_workloads, "convert_copy": args.convert_copy, "rows": {}}
    print(f"\n| workload | row | p50 [ms] | p99 [ms] | worst [ms] | target p99 |")
    print("|---|---|---|---|---|---|")
    for name, r in rows.items():
        target = {"F": 5.0, "P": 1.0, "3": 10.0}[name[0]]   # issue 6's targets; three cameras: issue 23's
        s_path, s_kernel = stats(r["path"][1]), stats(r["kernel alone"][1])
        overhead = {k: s_path[k] - s_kernel[k] for k in ("p50_ms", "p99_ms")}
        result["rows"][name] = {"path": s_path, "kernel_alone": s_kernel, "overhead_ms": overhead,
                                "target_p99_ms": target, "met": s_path["p99_ms"] <= target, "points": r["points"],
                                "message_bytes": r["bytes"], "delta": r["delta"], "kernel_delta": r["kernel_delta"]}
        print(f"| {name} | message -> delta | {s_path['p50_ms']:.3f} | {s_path['p99_ms']:.3f} | "
              f"{s_path['worst_ms']:.3f} | {target} ({'met' if s_path['p99_ms'] <= target else 'MISSED'}) |")
        print(f"| {name} | kernel alone | {s_kernel['p50_ms']:.3f} | {s_kernel['p99_ms']:.3f} | "
              f"{s_kernel['worst_ms']:.3f} | |")
        print(f"| {name} | overhead (p50) | {overhead['p50_ms']:.3f} | {overhead['p99_ms']:.3f} | | |")
        result["rows"][name]["stages"] = {stage: stats(times) for stage, times in r["stages"].items()}
    # Where the path's time goes (the C++ calls: Monitor.cloud's conversion, the kernel inside Monitor.step; the
    # rest is Python: CDR decoding, the views, the step's bookkeeping, the reply's serialisation).
    print(f"\n| workload | " + " | ".join(f"{stage} p50 [ms]" for stage in STAGES) + " |")
    print("|---" * (len(STAGES) + 1) + "|")
    for name, row in result["rows"].items():
        print(f"| {name} | " + " | ".join(f"{row['stages'][stage]['p50_ms']:.3f}" for stage in STAGES) + " |")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(result, indent=2))
    print(f"\nwrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
