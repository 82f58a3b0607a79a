"""cobotsafe command line.

  cobotsafe reproduce [--robot baxter|panda] [--quick] [--seed N] --out DIR   the paper's validation
  cobotsafe demo [--robot NAME] [--points N] [--seed S]   delta of a sample scene, and the limiting pair
  cobotsafe robots                                        the bundled robot profiles
  cobotsafe robot NAME                                    segments, radii, mass, DOF and limits of one
  cobotsafe iterations [--runs N] [--seed S]              Algorithm 1's iteration histogram vs the paper
  cobotsafe monitor --config CELL.toml                    the online monitor: live ROS 2 topics over Zenoh -> delta out
  cobotsafe replay BAG --config CELL.toml [--out DIR]     the monitor on a ROS 2 bag: delta series as CSV and bag
  cobotsafe simbag --out BAG                              the simulator's scene written as a ROS 2 bag
  cobotsafe view                                          3-D web view of the simulator's scene (127.0.0.1)
  cobotsafe audit-impacts --robot R --cases N --out DIR   the impact audit in MuJoCo (docs/validation.md)
  cobotsafe campaign --setup paper|certified --robot R --seeds N --duration S --out DIR [--address A] [--workers W]
  cobotsafe stopping --bag B --config CELL.toml --out DIR stop events in a bag -> stopping times, distances, T_s curve
  cobotsafe stopbag --source synthetic|simulator --out BAG   a bag of stops with known stopping behaviour
"""

from __future__ import annotations

import argparse
import importlib
import sys

import numpy as np

import cobotsafe as cs

from . import samples
from .paper_iterations import histogram_report
from .robots import describe_robot, list_robots
from .sim.reproduce import add_arguments as reproduce_arguments
from .sim.reproduce import run_from_args

# Subcommands that live in their own modules: (name, module, help). Each module has add_arguments(parser) and
# run_from_args(args); importing them is deferred to the command that runs.
# The optional extra (pyproject.toml) that brings each third-party module a command imports where it uses it, for
# the message when it is missing.
EXTRA_OF_MODULE = {"pinocchio": "robots", "example_robot_data": "robots", "scipy": "robots", "open3d": "human",
                   "toppra": "sim", "tqdm": "sim", "matplotlib": "sim", "zenoh": "monitor", "zenoh_ros2_sdk": "monitor",
                   "rosbags": "monitor", "rtde_control": "monitor", "rtde_receive": "monitor", "viser": "view",
                   "yourdfpy": "view", "rerun": "view", "mujoco": "physics", "ray": "campaign", "pyarrow": "campaign",
                   "pandas": "campaign"}

_MODULE_COMMANDS = (
    ("monitor", "cobotsafe.monitor.live", "the online safety monitor on live ROS 2 topics (Zenoh, rmw_zenoh)"),
    ("replay", "cobotsafe.monitor.replay", "the monitor on a ROS 2 bag (sqlite3 or MCAP): delta as CSV and bag"),
    ("simbag", "cobotsafe.monitor.simbag", "write the simulator's scene (robot task and person) as a ROS 2 bag"),
    ("view", "cobotsafe.view.cli", "3-D web view (viser) of the simulator's scene, bound to 127.0.0.1"),
    ("campaign", "cobotsafe.sim.campaign", "validation campaigns on Ray: many seeds and scenarios, Parquet, pooled report"),
    ("audit-impacts", "cobotsafe.audit_cli", "the impact audit in MuJoCo: peak contact force / limit (docs/validation.md)"),
    ("stopping", "cobotsafe.stopping.cli", "stopping time and distance from a bag's stops: report and the T_s curve"),
    ("stopbag", "cobotsafe.stopping.sources", "write a bag of stops with known stopping behaviour (synthetic, simulator)"),
)


def _demo(args) -> int:
    rng = np.random.default_rng(args.seed)
    robot = cs.robots.load(args.robot)
    q, dq = samples.robot_state(robot, rng)
    points, c, labels, _ = samples.visible_person(rng, args.points)
    print(f"cobotsafe {cs.__version__}: sample scene, {robot.name} ({len(robot)} segments, {robot.nq} DOF) and a "
          f"person of {len(points)} labelled points in front of it; T_s = {args.stop_time} s, "
          f"d_min = {args.min_distance} m, quasi-static contact")
    print(f"{'criterion':<10} {'delta':>7}  limiting pair")
    for criterion in cs.CRITERIA:
        res = cs.scale_robot(robot, q, dq, points, c, stop_time=args.stop_time, min_distance=args.min_distance,
                             criterion=criterion)
        if not res.limited:
            print(f"{criterion:<10} {res.delta:7.4f}  nothing limits")
            continue
        lim = res.limiting
        print(f"{criterion:<10} {res.delta:7.4f}  segment {lim.segment} ({robot.segment_names[lim.segment]}) at "
              f"s = {lim.s:.3f}, point {lim.point} ({labels[lim.point]}, c = {lim.c:.3f} sqrt(N*m)): "
              f"distance {lim.distance * 1000:.1f} mm, nominal approach speed {lim.approach_speed:.3f} m/s")
    return 0


def _iterations(args) -> int:
    print(histogram_report(runs=args.runs, seed=args.seed, max_iterations=args.max_iterations))
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="cobotsafe", description="Safe speed scaling near people (SSM + PFL).")
    parser.add_argument("--version", action="store_true", help="print the version")
    sub = parser.add_subparsers(dest="command")
    demo = sub.add_parser("demo", help="delta for a sample scene, with the limiting pair")
    demo.add_argument("--robot", default="baxter")
    demo.add_argument("--points", type=int, default=5000)
    demo.add_argument("--seed", type=int, default=2020)
    demo.add_argument("--stop-time", type=float, default=0.5, help="T_s [s]")
    demo.add_argument("--min-distance", type=float, default=0.05, help="d_min [m]")
    sub.add_parser("robots", help="list the bundled robot profiles")
    one = sub.add_parser("robot", help="describe one bundled robot profile")
    one.add_argument("name")

    rp = sub.add_parser("reproduce", help="the paper's validation in simulation: summary.json, report.md, figures")
    reproduce_arguments(rp)
    it = sub.add_parser("iterations", help="Algorithm 1 iteration histogram against the paper's 62/36/<2 %%")
    it.add_argument("--runs", type=int, default=100_000, help="random limited pairs")
    it.add_argument("--seed", type=int, default=1)
    it.add_argument("--max-iterations", type=int, default=64)

    for name, module, text in _MODULE_COMMANDS:
        importlib.import_module(module).add_arguments(sub.add_parser(name, help=text))
    args = parser.parse_args(argv)
    if args.version:
        print(cs.__version__)
        return 0
    try:
        if args.command == "demo":
            return _demo(args)
        if args.command == "robots":
            print(list_robots())
            return 0
        if args.command == "robot":
            print(describe_robot(args.name))
            return 0
        if args.command == "iterations":
            return _iterations(args)
        if args.command == "reproduce":
            return run_from_args(args)
        for name, module, _ in _MODULE_COMMANDS:
            if args.command == name:
                return importlib.import_module(module).run_from_args(args)
    except ValueError as exc:
        print(f"cobotsafe: {exc}", file=sys.stderr)
        return 2
    except ImportError as exc:
        module = (getattr(exc, "name", None) or "").split(".")[0]
        if module in EXTRA_OF_MODULE:
            extra = EXTRA_OF_MODULE[module]
            print(f"cobotsafe {args.command}: the Python module {module} is missing; it comes with the optional extra "
                  f"[{extra}]: pip install 'cobotsafe[{extra}]'", file=sys.stderr)
            return 2
        if "pip install 'cobotsafe[" in str(exc):   # the package's own message, which names the extra
            print(f"cobotsafe {args.command}: {exc}", file=sys.stderr)
            return 2
        raise
    parser.print_help()
    return 0


if __name__ == "__main__":
    sys.exit(main())
