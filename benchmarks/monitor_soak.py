"""Soak: 10 minutes of 30 Hz 512 x 424 frames (217,088 points) through the monitor, fast-forwarded.

    .venv/bin/python benchmarks/monitor_soak.py [--minutes 10] [--variants 4] [--cpu 0] [--json PATH]

Every frame goes through the full message -> delta path: a sensor_msgs/JointState pair (measured and nominal,
serialised and deserialised) and a sensor_msgs/PointCloud2 of 217,088 points (CDR bytes with the frame's own
stamp) -> MessageFeeder (deserialize, frombuffer, joint mapping) -> Monitor.cloud -> Monitor.step ->
control_msgs/SpeedScalingFactor serialised. The clouds reuse --variants full depth frames (benchmarks/scenes.py's
F: a person over table, floor and wall, every pixel a human point; each variant a new seeded person), the robot
(Baxter, bundled cell, 14 arm-link segments) moves along a slow sinusoid around the scene's state. Recorded:
resident memory (VmRSS of /proc/self/status) after the warm-up and at the end (target: within 5 %), p50 / p99 /
worst cycle time, the stops and rejections (expected: none).
"""

from __future__ import annotations

import argparse
import json
import os
import struct
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import cobotsafe as cs  # noqa: E402
from cobotsafe.monitor import Monitor, load_cell  # noqa: E402
from cobotsafe.monitor.ros_msgs import (JOINT_STATE, POINT_CLOUD2, SPEED_SCALING_FACTOR, MessageFeeder,  # noqa: E402
                                        cloud_msg, joint_state_msg, speed_scaling_msg, typestore)
from monitor_latency import baxter14, labels_from_c, machine  # noqa: E402

RATE = 30.0   # [Hz] camera frames


def rss_kib() -> int:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise RuntimeError("no VmRSS in /proc/self/status")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--minutes", type=float, default=10.0, help="simulated minutes at 30 Hz (default 10)")
    parser.add_argument("--variants", type=int, default=4, help="distinct frames reused (default 4)")
    parser.add_argument("--warmup", type=int, default=300, help="frames before the first memory reading")
    parser.add_argument("--seed", type=int, default=2020)
    parser.add_argument("--cpu", type=int, default=0, help="pin to this CPU (-1: no pinning)")
    parser.add_argument("--immutable", action="store_true",
                        help="hand each frame over as a bytes object (a copy made before the timed section), as the "
                             "Zenoh subscriber does: the monitor then reads the cloud in place (docs/design.md §18); "
                             "by default the frames are the patched bytearrays, which the monitor converts")
    parser.add_argument("--json", type=Path, default=HERE / "results" / "monitor_soak.json")
    args = parser.parse_args(argv)
    if args.cpu >= 0:
        os.sched_setaffinity(0, {args.cpu})
    from cobotsafe.samples import full_frame

    cfg = load_cell("baxter")
    store = typestore(cfg.ros.distro)
    robot = baxter14()
    scene = cs.human.default_scene("baxter", seed=args.seed)
    q0, dq0 = scene.q, scene.dq
    rng = np.random.default_rng(args.seed)
    clouds = []
    for _ in range(args.variants):
        points, c = full_frame(rng)
        raw = store.serialize_cdr(cloud_msg(store, 0, points, labels_from_c(c, cfg.regions), frame_id="base"),
                                  POINT_CLOUD2)
        clouds.append(bytearray(raw))          # the stamp is patched in place per frame (CDR header offset 4)
    frames = int(round(args.minutes * 60 * RATE))
    mon = Monitor(robot, cfg)
    feeder = MessageFeeder(mon, cfg)
    names = list(robot.joint_names)
    inp = cfg.inputs
    print(f"machine: {machine()}")
    print(f"{frames} frames of {len(points)} points ({len(clouds[0]) / 1e6:.1f} MB each), {args.variants} variants, "
          f"robot {len(robot)} segments, {'CPU %d' % args.cpu if args.cpu >= 0 else 'not pinned'}")
    start = 1000.0                              # [s] ROS time of the first frame
    cycle = np.empty(frames)
    deltas = np.empty(frames)
    rss = []
    rss_warm = None
    t_wall = time.perf_counter()
    for i in range(frames):
        t = start + i / RATE
        t_ns = int(round(t * 1e9))
        phase = 2 * np.pi * 0.1 * (t - start)
        q = np.clip(q0 + 0.05 * np.sin(phase), robot.lower, robot.upper)
        js = store.serialize_cdr(joint_state_msg(store, t_ns - 3_000_000, names, q, dq0), JOINT_STATE)
        buf = clouds[i % len(clouds)]
        struct.pack_into("<iI", buf, 4, t_ns // 1_000_000_000, t_ns % 1_000_000_000)
        if args.immutable:
            buf = bytes(buf)    # what zenoh_io.decode_payload's to_bytes() hands over
        t0 = time.perf_counter()
        msg = store.deserialize_cdr(js, JOINT_STATE)
        feeder.handle(inp.joint_state_topic, msg, t)
        feeder.handle(inp.nominal_topic, msg, t)
        cloud = store.deserialize_cdr(memoryview(buf), POINT_CLOUD2)
        feeder.handle(inp.cloud_topic, cloud, t + 0.02)
        out = mon.step(t + 0.02)
        store.serialize_cdr(speed_scaling_msg(store, out.delta), SPEED_SCALING_FACTOR)
        cycle[i] = time.perf_counter() - t0
        deltas[i] = out.delta
        if i + 1 == args.warmup:
            rss_warm = rss_kib()
        if (i + 1) % 1000 == 0 or i + 1 == frames:
            rss.append((i + 1, rss_kib()))
            print(f"\r  frame {i + 1}/{frames}: RSS {rss[-1][1] / 1024:.1f} MiB, cycle p50 "
                  f"{np.percentile(cycle[: i + 1], 50) * 1e3:.2f} ms", end="", flush=True)
    wall = time.perf_counter() - t_wall
    print()
    rss_end = rss_kib()
    ms = cycle * 1e3
    growth = (rss_end - rss_warm) / rss_warm
    result = {
        "machine": machine(), "date": time.strftime("%Y-%m-%d %H:%M"), "frames": frames, "points": len(points),
        "variants": args.variants, "segments": len(robot), "cpu": args.cpu, "wall_s": wall,
        "immutable": args.immutable, "read_in_place": mon._view is not None,
        "cycle_ms": {"p50": float(np.percentile(ms, 50)), "p99": float(np.percentile(ms, 99)), "worst": float(ms.max()),
                     "mean": float(ms.mean())},
        "rss_kib": {"after_warmup": rss_warm, "end": rss_end, "growth_fraction": growth, "samples": rss},
        "rss_within_5_percent": abs(growth) <= 0.05,
        "delta": {"min": float(deltas.min()), "mean": float(deltas.mean()), "max": float(deltas.max())},
        "stops": mon.stops, "rejected": mon.rejected, "cycles": mon.cycles,
    }
    print(f"cycle time [ms]: p50 {result['cycle_ms']['p50']:.3f}, p99 {result['cycle_ms']['p99']:.3f}, "
          f"worst {result['cycle_ms']['worst']:.3f}; wall {wall:.1f} s")
    print(f"RSS after {args.warmup} frames {rss_warm / 1024:.1f} MiB, at the end {rss_end / 1024:.1f} MiB: "
          f"{100 * growth:+.2f} % ({'within' if abs(growth) <= 0.05 else 'OUTSIDE'} 5 %)")
    print(f"stops {mon.stops or 'none'}, rejected {mon.rejected or 'none'}")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(result, indent=2))
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
