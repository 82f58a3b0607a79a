"""cobotsafe stopping: stop events in recorded joint states -> stopping times and distances -> the T_s curve.

    cobotsafe stopping --bag B [--bag B2 ...] --config cell.toml --out DIR [--payload KG ...] [--trigger-topic T]

    result = analyse(["stops_bag"], "cell.toml", out="report")     # the same from Python: StoppingResult

The joint states are the cell's inputs.joint_state_topic (names mapped by the cell's robot, inputs.ignore_joints
honoured); the trigger is --trigger-topic, by default the cell's first [[outputs]] topic of type float64 or
speed_scaling (the monitor's delta: its drop to 0 is the stop). --payload [kg]: the payload during each bag (one
value for all, or one per bag; default the cell robot's payload). The report and the cell TOML values go to --out
(docs/stopping.md).
"""

from __future__ import annotations

import argparse
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import List, Optional, Sequence

import numpy as np

from ..checks import number_in
from .events import Skipped, find_events
from .fit import CurveFit, fit_curves
from .measure import EventMeasurement, measure_event
from .series import read_bag


@dataclass
class StoppingResult:
    measurements: List[EventMeasurement]
    fits: List[CurveFit]
    skipped: List[Skipped]
    series: dict                    # source -> JointSeries
    written: List[Path]


def default_trigger_topic(cfg) -> str:
    for oc in cfg.outputs:
        if oc.type in ("float64", "speed_scaling"):
            return oc.topic
    raise ValueError(f"the cell {cfg.name!r} has no [[outputs]] of type float64 or speed_scaling: expected "
                     f"--trigger-topic naming the topic whose drop to 0 is the stop")


def analyse(bags: Sequence, config, *, payloads: Optional[Sequence[float]] = None, trigger_topic: Optional[str] = None,
            rest_speed: float = 0.01, rest_point_speed: float = 0.005, min_speed_ratio: float = 0.05,
            min_point_speed: float = 0.05, hold: int = 3, margin: float = 0.1, margin_time: Optional[float] = None,
            bins: int = 10, out=None, robot=None) -> StoppingResult:
    """Measure every stop in `bags` with the cell `config` (a file, a bundled cell name, a mapping or a
    CellConfig), fit the curves, and write the report to `out` (None: no files). margin_time [s] (default: the
    longest joint sample period of the bags) is added to every breakpoint, margin [-] multiplies it."""
    from ..monitor.config import parse_config, resolve_config

    cfg = resolve_config(config)
    robot = cfg.load_robot() if robot is None else robot
    bags = [Path(b) for b in bags]
    if not bags:
        raise ValueError("no bag given: expected at least one recorded bag (--bag)")
    rest_speed = number_in("rest_speed", rest_speed, "rad/s", minimum=0, strict=True)
    rest_point_speed = number_in("rest_point_speed", rest_point_speed, "m/s", minimum=0, strict=True)
    min_speed_ratio = number_in("min_speed_ratio", min_speed_ratio, "-", minimum=0, strict=True)
    min_point_speed = number_in("min_point_speed", min_point_speed, "m/s", minimum=0, strict=True)
    if payloads is None or len(payloads) == 0:
        payloads = [robot.payload_mass] * len(bags)
    elif len(payloads) == 1:
        payloads = list(payloads) * len(bags)
    if len(payloads) != len(bags):
        raise ValueError(f"{len(payloads)} payloads for {len(bags)} bags: expected one payload [kg] for all or one "
                         f"per bag")
    payloads = [number_in(f"payload[{i}]", p, "kg", minimum=0) for i, p in enumerate(payloads)]
    topic = default_trigger_topic(cfg) if trigger_topic is None else trigger_topic
    measurements, skipped, series, periods = [], [], {}, []
    for bag, payload in zip(bags, payloads):
        joints, trigger = read_bag(bag, robot.joint_names, joint_topic=cfg.inputs.joint_state_topic,
                                   trigger_topic=topic, ignore_joints=cfg.inputs.ignore_joints,
                                   velocity_limit=robot.velocity_limit, distro=cfg.ros.distro)
        series[str(bag)] = joints
        periods.append(float(np.max(np.diff(joints.t))))
        events, skip = find_events(joints, trigger, robot.velocity_limit, rest_speed=rest_speed,
                                   min_speed_ratio=min_speed_ratio, hold=hold)
        skipped += [Skipped(s.trigger_time, f"{bag}: {s.reason}") for s in skip]
        measurements += [measure_event(robot, joints, e, rest_speed=rest_speed, rest_point_speed=rest_point_speed,
                                       min_point_speed=min_point_speed, source=str(bag), payload=payload)
                         for e in events]
    if not measurements:
        why = "; ".join(s.reason for s in skipped[:3]) or f"the trigger {topic!r} never drops to 0"
        raise ValueError(f"no stop event found in {', '.join(map(str, bags))}: expected the trigger {topic!r} to drop "
                         f"to 0 while the robot moves at a speed ratio >= {min_speed_ratio:g}, and the robot to come "
                         f"to rest before it rises again ({why})")
    margin_time = max(periods) if margin_time is None else margin_time
    fits = fit_curves(measurements, bins=bins, margin=margin, margin_time=margin_time)
    written: List[Path] = []
    if out is not None:
        from .report import write_report

        config_text = None if cfg.source is None else Path(cfg.source).read_text(encoding="utf-8")
        base = None if cfg.source is None else Path(cfg.source).resolve().parent

        def check_cell(text: str) -> None:   # relative paths as in the original file's folder
            parse_config(tomllib.loads(text), base=base, source=str(Path(out) / "cell.toml"))

        meta = {"bags": ", ".join(map(str, bags)), "payloads [kg]": ", ".join(f"{p:g}" for p in payloads),
                "trigger topic": topic, "joint topic": cfg.inputs.joint_state_topic,
                "velocities": ", ".join(sorted({s.velocity_source for s in series.values()})),
                "rest speed [rad/s]": rest_speed, "rest point speed [m/s]": rest_point_speed,
                "min speed ratio": min_speed_ratio, "min point speed [m/s]": min_point_speed,
                "margin": margin, "margin time [s]": margin_time, "bins": bins}
        written = write_report(out, measurements, fits, skipped, robot=robot, series=series, margin=margin,
                               margin_time=margin_time, config_text=config_text, check_cell=check_cell, meta=meta)
    return StoppingResult(measurements=measurements, fits=fits, skipped=skipped, series=series, written=written)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--bag", action="append", required=True, help="a recorded rosbag2 folder (repeatable)")
    parser.add_argument("--config", required=True, help="the cell TOML (or a bundled cell name)")
    parser.add_argument("--out", required=True, help="report folder")
    parser.add_argument("--payload", type=float, action="append", help="[kg] payload during each bag (or one for all)")
    parser.add_argument("--trigger-topic", help="the stop trigger (default: the cell's delta output topic)")
    parser.add_argument("--rest-speed", type=float, default=0.01, help="[rad/s] a joint at or below this is at rest")
    parser.add_argument("--rest-point-speed", type=float, default=0.005, help="[m/s] the same for a link point")
    parser.add_argument("--min-speed-ratio", type=float, default=0.05, help="[-] slower at the trigger: not measured")
    parser.add_argument("--min-point-speed", type=float, default=0.05,
                        help="[m/s] segments slower at the trigger do not enter the S/v time")
    parser.add_argument("--margin", type=float, default=0.1, help="[-] relative margin on the envelope")
    parser.add_argument("--margin-time", type=float, help="[s] added margin (default: the longest sample period)")
    parser.add_argument("--bins", type=int, default=10, help="speed bins per payload class (breakpoints at most)")


def run_from_args(args) -> int:
    res = analyse(args.bag, args.config, payloads=args.payload, trigger_topic=args.trigger_topic,
                  rest_speed=args.rest_speed, rest_point_speed=args.rest_point_speed,
                  min_speed_ratio=args.min_speed_ratio, min_point_speed=args.min_point_speed, margin=args.margin,
                  margin_time=args.margin_time, bins=args.bins, out=args.out)
    print(f"{len(res.measurements)} stop events measured, {len(res.skipped)} triggers skipped; report in {args.out}")
    for f in res.fits:
        c = f.curve
        print(f"  payload {c.payload:g} kg: T_s from {c.stop_time[0]:.4f} s to {c.max_stop_time:.4f} s up to speed "
              f"ratio {c.top:.3f}; over-estimate median {np.median(f.over):.4f} s, max {f.over.max():.4f} s")
    print(f"  cell TOML values: {Path(args.out) / 'stop_time_curve.toml'}")
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="cobotsafe stopping", description=__doc__.split("\n\n")[0])
    add_arguments(parser)
    return run_from_args(parser.parse_args(argv))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
