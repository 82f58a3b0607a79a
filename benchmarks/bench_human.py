"""Per-call time of the human side (issue 4): the simulated depth camera and the body-model sampling,
with the rest of the pipeline measured in the same run.

    .venv/bin/python benchmarks/bench_human.py [--calls 300] [--rounds 5]

Targets: a 512 x 424 frame with occlusion <= 30 ms (the sensor's 30 Hz); sampling the body model at
5,000 points <= 5 ms. Rows (times per call, p50 / p99 / worst over --calls calls after a warm-up,
run interleaved in --rounds rounds so that a burst of load from other processes spreads over all
rows; "best p50" is the p50 of the quietest round):

  frame, occlusion        camera.capture(posed, capsules=Baxter's 22): the default scene, 512 x 424
  frame + depth image     the same with depth_image=True (every pixel cast at the robot as well)
  frame, no robot         camera.capture(posed)
  sample 5000             body.sample(posed, 5000, rng): fresh random points, labels, posed (a new
                          draw each call)
  re-pose 5000            SurfaceSamples.at(posed) of 5,000 points drawn once (with velocities)
  pose                    body.pose(q, base, dq): Pinocchio forward kinematics, 16 link placements and
                          velocities
  swept 5 cm              swept(frame cloud, T_r = 0.1 s, T_s = 0.5 s, spacing 0.05 m)
  kernel on the frame     cobotsafe.scale_robot on the frame's cloud (mixed, exact)

Open3D's raycaster uses every core it may; run under `taskset -c 0` for a one-core figure.
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_robot import machine  # noqa: E402


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--calls", type=int, default=300, help="timed calls per row (default 300)")
    parser.add_argument("--rounds", type=int, default=5, help="interleaved rounds (default 5)")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args(argv)

    import open3d as o3d
    import pinocchio as pin

    import cobotsafe as cs
    from cobotsafe.human import default_scene, swept

    print(f"machine: {machine()}")
    print(f"python {platform.python_version()}, numpy {np.__version__}, pinocchio {pin.__version__}, "
          f"open3d {o3d.__version__}, cobotsafe {cs.__version__}")
    scene = default_scene("baxter", seed=args.seed)
    body, posed, cam = scene.body, scene.posed, scene.camera
    caps = scene.capsules
    frame = cam.capture(posed, capsules=caps)
    c, h = frame.cloud.coefficients()
    print(f"scene: Baxter ({len(caps)} capsules), person {len(body.triangles)} triangles, camera "
          f"{cam.width} x {cam.height}: {frame.human_pixels} human pixels ({100 * frame.human_fraction:.2f} %), "
          f"{frame.occluded_pixels} hidden by the robot")
    rng = np.random.default_rng(args.seed)
    fixed = body.sample_surface(5000, rng=rng)
    dq = rng.uniform(-0.5, 0.5, body.nq)                 # [rad/s]
    moving = body.pose(posed.q, posed.base, dq)
    rows = [
        ("frame, occlusion", lambda: cam.capture(posed, capsules=caps)),
        ("frame + depth image", lambda: cam.capture(posed, capsules=caps, depth_image=True)),
        ("frame, no robot", lambda: cam.capture(posed)),
        ("sample 5000", lambda: body.sample(posed, 5000, rng=rng)),
        ("re-pose 5000", lambda: fixed.at(moving)),
        ("pose", lambda: body.pose(posed.q, posed.base, dq)),
        ("swept 5 cm", lambda: swept(frame.cloud, reaction_time=0.1, stop_time=0.5, spacing=0.05)),
        ("kernel on the frame", lambda: cs.scale_robot(scene.robot, scene.q, scene.dq, frame.cloud.points, c,
                                                        inv_human_mass=h)),
    ]
    slow = {"frame + depth image": 3, "swept 5 cm": 10}   # fewer calls for the slow rows
    times = {name: [] for name, _ in rows}
    for name, fn in rows:                                # warm-up (scenes, caches)
        for _ in range(3):
            fn()
    for r in range(args.rounds):
        for name, fn in rows:
            n = max(args.calls // args.rounds // slow.get(name, 1), 1)
            out = np.empty(n)
            for i in range(n):
                t0 = time.perf_counter()
                fn()
                out[i] = time.perf_counter() - t0
            times[name].append(out * 1e3)
    print(f"{'row':<22} {'calls':>6} {'p50 [ms]':>9} {'p99 [ms]':>9} {'worst':>9} {'best p50':>9}")
    for name, _ in rows:
        ms = np.concatenate(times[name])
        p50, p99 = np.percentile(ms, [50, 99])
        best = min(np.percentile(t, 50) for t in times[name])
        print(f"{name:<22} {len(ms):6d} {p50:9.2f} {p99:9.2f} {ms.max():9.2f} {best:9.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
