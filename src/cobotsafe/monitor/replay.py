"""Offline replay: a ROS 2 bag through the Monitor, the delta series out as CSV and as a bag topic.

    cobotsafe replay BAG --config cell.toml [--out DIR] [--rate HZ] [--no-progress]
    result = replay(bag, config, out)          # ReplayResult; result.summary() is what the command prints

Exit status of the command: 0 replayed; 1 a config error, a bag that cannot be opened or an existing output;
2 a bag damaged mid-way (the outputs cover what was read); 3 a topic the config reads carries messages of
another type (TopicTypeError, checked when the bag is opened: nothing is replayed or written).

Messages are read in log-time order; each is offered to the Monitor at its log time (its receipt time, the
monitor's clock). The monitor cycles after each cloud message (cycle.step_on_cloud) and at cycle.rate between
messages (the watchdog's cycles: a dropped cloud stops the robot within one period even when nothing arrives).
Outputs in DIR: the cell's file outputs, built by the output registry (cobotsafe.monitor.outputs) as the live
monitor builds them: the CSV (outputs type "csv", default delta.csv; columns cobotsafe.monitor.CSV_FIELDS, until,
cycles) and a rosbag2 folder (outputs type "bag", default delta_bag, MCAP, control_msgs/SpeedScalingFactor on
/cobotsafe/speed_scaling) with one message per cycle at the cycle's time; a cell that lists neither still gets
both, with their defaults. Its ROS and robot outputs (speed_scaling, float64, override, ur_rtde) are listed, not
used: a replay drives no robot.

A long silence in the bag (a dropout, or one message whose log time is corrupted far into the future) would be
millions of identical stopped cycles: once the joint state is unusable (invalid, or older than max_joint_age)
every cycle until the next message stops for the same reason. At least SPAN_MIN_CYCLES of them are run as the
first and the last cycle only and written as one fault span: one CSV row (stamp = its first cycle, until = its
last, cycles = how many it stands for; delta 0 and the reason of its first cycle) and two bag messages (delta 0
at its first and its last cycle). Time and memory then grow with the messages, not with the span of the stamps.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Optional, Tuple

import numpy as np

from ..checks import flag, real
from .bag import BagError, BagReader
from .config import resolve_config
from .monitor import CSV_FIELDS, Monitor, MonitorOutput
from .outputs import SPAN_FIELDS, OutputContext, build_outputs, close_all, select_outputs
from .ros_msgs import MessageFeeder
from .skeleton_io import make_feeder

# Fewer settled stopped cycles than this between two messages are written one by one (short dropouts keep their
# per-cycle rows, as the view and the recording draw them); this many or more become one fault span.
SPAN_MIN_CYCLES = 100
REPLAY_CSV_FIELDS = CSV_FIELDS + SPAN_FIELDS     # the csv output's columns


@dataclass(frozen=True)
class FaultSpan:
    """Consecutive stopped cycles between two messages, written as one row (see the module docstring)."""

    start: float        # [s] the first cycle's time
    end: float          # [s] the last cycle's time
    cycles: int         # [-] cycles it stands for (start, start + 1/rate, ..., end)
    reason: str         # cobotsafe.monitor.watchdog reason, the same for every one of its cycles
    detail: str         # the first cycle's detail


@dataclass
class ReplayResult:
    bag: str
    out: Optional[str]
    messages: Dict[str, int]                 # topic -> messages offered to the monitor
    unused_topics: Dict[str, int]            # topic -> messages in the bag on topics the config does not read
    accepted: Dict[str, int]                 # "cloud" / "joint_state" -> inputs the monitor accepted
    rejected: Dict[str, int]                 # "<stream>.<reason>" -> inputs rejected
    stops: Dict[str, int]                    # reason -> cycles with delta = 0 for it
    frames: int                              # [-] cloud messages read
    cycles: int                              # [-] monitor cycles, those in fault spans included (= counts.sum())
    delta: np.ndarray                        # (rows,) [-] emitted delta per row: one cycle, or a fault span
    stamps: np.ndarray                       # (rows,) [s] cycle times (a span's first cycle)
    ok: np.ndarray                           # (rows,) bool
    reasons: List[str]                       # (rows,) reason per row ("" when ok)
    compute_time: np.ndarray                 # (rows,) [s]
    cloud_cycles: np.ndarray                 # (frames accepted,) indices of the rows of the cycles right after a cloud
    outputs: List[MonitorOutput] = field(default_factory=list, repr=False)  # every row (keep_outputs=True)
    damage: Optional[str] = None             # why the bag could not be read to its end (None: read entirely)
    lost: Optional[int] = None               # [-] messages the metadata lists that could not be read
    unused_outputs: List[str] = field(default_factory=list)   # ROS and robot outputs of the config, not used
    files: List[Tuple[str, str]] = field(default_factory=list)  # (output type, path) of every file written
    until: np.ndarray = field(default_factory=lambda: np.empty(0))              # (rows,) [s] a row's last cycle
    counts: np.ndarray = field(default_factory=lambda: np.empty(0, dtype=np.int64))  # (rows,) cycles per row
    spans: List[FaultSpan] = field(default_factory=list)                        # the fault spans, in time order

    def file(self, output_type: str) -> Optional[str]:
        """The path written by the first output of that type (None: none)."""
        return next((path for kind, path in self.files if kind == output_type), None)

    @property
    def csv_path(self) -> Optional[str]:
        return self.file("csv")

    @property
    def bag_path(self) -> Optional[str]:
        return self.file("bag")

    def summary(self) -> str:
        d = self.delta
        lines = [f"replay of {self.bag}: {self.frames} cloud frames, {self.cycles} monitor cycles"
                 + (f" ({len(d)} rows)" if self.spans else "")]
        lines.append("  messages: " + (", ".join(f"{t} {n}" for t, n in sorted(self.messages.items())) or "none"))
        if self.unused_topics:
            lines.append("  not read (topics the config does not map): " +
                         ", ".join(f"{t} {n}" for t, n in sorted(self.unused_topics.items())))
        lines.append("  accepted: " + (", ".join(f"{k} {v}" for k, v in sorted(self.accepted.items())) or "none"))
        lines.append("  rejected: " + (", ".join(f"{k} {v}" for k, v in sorted(self.rejected.items())) or "none"))
        lines.append("  stopped cycles (delta = 0): " +
                     (", ".join(f"{k} {v}" for k, v in sorted(self.stops.items())) or "none"))
        for sp in self.spans:
            lines.append(f"  fault span: {sp.reason} from {sp.start:.6f} s to {sp.end:.6f} s ({sp.cycles} cycles, "
                         f"delta = 0): {sp.detail}")
        if len(d):
            ok = self.ok
            w = self.counts if len(self.counts) == len(d) else np.ones(len(d), dtype=np.int64)  # cycles per row
            total = float(w.sum())
            order = np.argsort(d, kind="stable")
            median = d[order][np.searchsorted(np.cumsum(w[order]), 0.5 * total)]
            lines.append(f"  delta: min {d.min():.4f}, mean {float(w @ d) / total:.4f}, median {median:.4f}, "
                         f"max {d.max():.4f}; {100.0 * w[d == 0].sum() / total:.1f} % of cycles at 0, "
                         f"{100.0 * w[ok].sum() / total:.1f} % ok")
            ct = self.compute_time[ok] * 1e3 if ok.any() else self.compute_time * 1e3
            lines.append(f"  compute time [ms]: p50 {np.percentile(ct, 50):.3f}, p99 {np.percentile(ct, 99):.3f}, "
                         f"worst {ct.max():.3f}")
        if self.unused_outputs:
            lines.append("  live outputs not used by replay: " + ", ".join(self.unused_outputs))
        for _, path in self.files:
            lines.append(f"  wrote {path}")
        if self.damage:
            lines.append(f"  BAG DAMAGED: {self.damage}")
        return "\n".join(lines)


class TopicTypeError(ValueError):
    """A topic the config reads carries messages of another type in the bag (checked before anything is
    replayed; the command exits with status 3)."""

    def __init__(self, message: str, *, topic: str, found: str, expected: str):
        super().__init__(message)
        self.topic = topic          # the topic
        self.found = found          # the (first) wrong message type recorded on it
        self.expected = expected    # the type the config's input needs


def check_topic_types(reader: BagReader, feeder: MessageFeeder) -> None:
    """Raise TopicTypeError when a topic of the config carries a message type its input cannot decode."""
    for topic, types in sorted(reader.topic_types().items()):
        if topic not in feeder.types:
            continue
        key, expected = feeder.types[topic]
        wrong = [t for t in types if t != expected]
        if wrong:
            raise TopicTypeError(
                f"bag {reader.path}: topic {topic} ({key}) has messages of type {', '.join(wrong)}: expected "
                f"{expected}; nothing was replayed", topic=topic, found=wrong[0], expected=expected)


class BagDamaged(BagError):
    """The bag could not be read to its end; `result` holds what was replayed (its outputs were written)."""

    def __init__(self, message: str, result: ReplayResult):
        super().__init__(message, read=0, expected=None)
        self.result = result


def _settled(mon, now: float) -> bool:
    """True when every cycle from `now` on stops for one and the same reason until an input arrives: the joint
    state is unusable (invalid, none yet, or older than max_joint_age). Watchdog.check tests the joint stream
    first and returns its fault (or stale_joint_state) whatever the cloud is; without inputs the stream does not
    change and its age only grows. (Keep in step with Watchdog.check; test_replay checks a span against every
    one of its cycles.)"""
    joint = mon.watchdog.joint
    return not joint.valid or now - joint.stamp > mon.config.watchdog.max_joint_age


def _span_ticks(first: float, period: float, now: float) -> int:
    """How many of the cycles first, first + period, ... are at or before `now`."""
    k = math.floor((now - first) / period)
    while k >= 0 and first + k * period > now:     # floor of a rounded quotient: make it exact
        k -= 1
    while first + (k + 1) * period <= now:
        k += 1
    return k + 1


def replay(bag, config, out=None, *, rate: Optional[float] = None, progress: bool = False, monitor: Optional[Monitor] = None,
           keep_outputs: bool = True, strict: bool = True) -> ReplayResult:
    """Replay `bag` (a rosbag2 folder) through the Monitor of `config` (a CellConfig, mapping, TOML path or
    bundled cell name); write the CSV and the delta bag into `out` (None: write nothing). rate [Hz] overrides
    cycle.rate (0: cycle on clouds only). A bag that cannot be read to its end raises BagDamaged after the
    outputs of what was read are written (strict=False: returns the result with `damage` set instead). A topic
    of the config that carries messages of another type raises TopicTypeError before anything is replayed."""
    if rate is not None:
        rate = real("rate", rate, "a number >= 0 [Hz] (int or float, not bool) or None")
    progress, keep_outputs = flag("progress", progress), flag("keep_outputs", keep_outputs)
    strict = flag("strict", strict)
    cfg = resolve_config(config)
    mon = monitor if monitor is not None else Monitor.from_config(cfg)
    feeder = make_feeder(mon, cfg)     # + the [skeleton] topic when the cell has one
    rate = cfg.cycle.rate if rate is None else rate
    if not (math.isfinite(rate) and rate >= 0):
        raise ValueError(f"rate = {rate!r}: expected a number >= 0 [Hz]")
    if rate == 0 and not cfg.cycle.step_on_cloud:
        raise ValueError("rate = 0 with cycle.step_on_cloud = false: the monitor would never cycle")
    period = 1.0 / rate if rate > 0 else math.inf
    out_dir = None if out is None else Path(out)
    context = OutputContext(folder=out_dir, distro=cfg.ros.distro, offline=True, columns=CSV_FIELDS)
    chosen, unused_outputs = select_outputs(cfg.outputs, context)
    messages: Counter = Counter()
    accepted: Counter = Counter()
    outputs: List[MonitorOutput] = []
    stamps, deltas, oks, reasons, computes, cloud_cycles = [], [], [], [], [], []
    untils: List[float] = []
    row_counts: List[int] = []          # cycles each row stands for
    spans: List[FaultSpan] = []
    frames = 0
    damage = lost = None
    sinks: List = []

    def emit(o: MonitorOutput, until: Optional[float] = None, n: int = 1) -> None:
        for sink in sinks:
            sink.publish(o, until, n)

    def record(o: MonitorOutput, until: float, n: int) -> None:
        stamps.append(o.stamp)
        deltas.append(o.delta)
        oks.append(o.ok)
        reasons.append(o.reason)
        computes.append(o.compute_time)
        untils.append(until)
        row_counts.append(n)
        if keep_outputs:
            outputs.append(o)

    def cycle(now: float) -> None:
        o = mon.step(now)
        emit(o)
        record(o, o.stamp, 1)

    def span(first: float, n: int) -> None:
        """n >= 2 settled cycles from `first` on: the first and the last are run, the others counted."""
        last = first + (n - 1) * period
        o, end = mon.step(first), mon.step(last)
        if o.ok or end.ok or o.reason != end.reason:   # _settled promised one stop reason throughout
            raise RuntimeError(f"replay: the fault span from {first!r} s to {last!r} s is not one stop "
                               f"({o.reason!r} ... {end.reason!r}): _settled disagrees with the watchdog")
        mon.watchdog.stops[o.reason] += n - 2          # the cycles in between, not run: the same stop
        emit(o, last, n)
        record(o, last, n)
        spans.append(FaultSpan(start=first, end=last, cycles=n, reason=o.reason, detail=o.detail))

    with BagReader(bag, distro=cfg.ros.distro) as reader:
        check_topic_types(reader, feeder)      # before any output is written or any cycle run
        counts = reader.counts()
        unused = {t: n for t, n in counts.items() if t not in feeder.topics}
        sinks = build_outputs(chosen, context)
        bar = None
        try:
            if progress:
                from tqdm import tqdm  # optional extra [monitor]: the cobotsafe CLI imports this module

                total = sum(n for t, n in counts.items() if t in feeder.topics)
                bar = tqdm(total=total, unit="msg", desc="replay", file=sys.stderr, mininterval=0.5)
            next_tick = None
            last_delta = float("nan")
            try:
                for m in reader.messages(topics=feeder.topics):
                    now = m.time_ns * 1e-9
                    if next_tick is None:
                        next_tick = now + period
                    while next_tick <= now:          # the watchdog's cycles between messages
                        if _settled(mon, next_tick):
                            n = _span_ticks(next_tick, period, now)
                            if n >= SPAN_MIN_CYCLES:
                                span(next_tick, n)
                                next_tick += n * period
                                break
                        cycle(next_tick)
                        next_tick += period
                    messages[m.topic] += 1
                    kind = feeder.handle(m.topic, m.msg, now)
                    if kind is not None:
                        accepted[kind] += 1
                    if m.topic in feeder.frame_topics:     # a cloud or a skeleton frame
                        frames += 1
                        if cfg.cycle.step_on_cloud:
                            cycle(now)
                            if kind in ("cloud", "skeleton"):
                                cloud_cycles.append(len(stamps) - 1)
                    if bar is not None:
                        bar.update(1)
                        if deltas and deltas[-1] != last_delta:
                            last_delta = deltas[-1]
                            bar.set_postfix_str(f"frames {frames} delta {last_delta:.3f} "
                                                f"rejected {sum(mon.watchdog.rejected.values())}", refresh=False)
            except BagError as exc:
                damage, lost = str(exc), exc.lost
        finally:
            if bar is not None:
                bar.close()
            close_failed = close_all(sinks)
    if close_failed:            # a file that could not be completed (disk full): not a replay's result
        raise close_failed[0][1]
    result = ReplayResult(
        bag=str(bag), out=None if out_dir is None else str(out_dir),
        messages=dict(messages), unused_topics=unused, accepted=dict(accepted), rejected=mon.rejected,
        stops=mon.stops, frames=frames, cycles=int(sum(row_counts)), delta=np.array(deltas), stamps=np.array(stamps),
        ok=np.array(oks, dtype=bool), reasons=reasons, compute_time=np.array(computes),
        cloud_cycles=np.array(cloud_cycles, dtype=int), outputs=outputs, damage=damage, lost=lost,
        unused_outputs=[oc.describe() for oc in unused_outputs],
        files=[(oc.type, str(sink.path)) for oc, sink in zip(chosen, sinks) if sink.path is not None], until=np.array(untils), counts=np.array(row_counts, dtype=np.int64), spans=spans)
    if damage is not None and strict:
        raise BagDamaged(damage, result)
    return result


def read_csv(path) -> Dict[str, np.ndarray]:
    """The replay CSV as columns (numbers as float, ok as bool, text columns as str arrays)."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    out: Dict[str, np.ndarray] = {}
    for j, name in enumerate(header):
        col = [r[j] for r in body]
        if name in ("reason", "segment_name", "region"):
            out[name] = np.array(col, dtype=object)
        elif name == "ok":
            out[name] = np.array([c == "1" for c in col], dtype=bool)
        else:
            out[name] = np.array([float(c) if c != "" else math.nan for c in col])
    return out


# ---------------------------------------------------------------------------------------------
# Command line
# ---------------------------------------------------------------------------------------------
def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bag", help="rosbag2 folder (sqlite3 or MCAP)")
    parser.add_argument("--config", required=True, help="cell configuration TOML (or a bundled cell: baxter, panda)")
    parser.add_argument("--out", default=None, help="output folder for delta.csv and the delta bag "
                                                    "(default: <bag>_replay beside the bag)")
    parser.add_argument("--rate", type=float, default=None, help="monitor cycles per second between messages "
                                                                 "(default: cycle.rate of the config; 0: on clouds only)")
    parser.add_argument("--no-progress", action="store_true", help="no progress line")
    parser.add_argument("--view", action="store_true",
                        help="show the replay in the 3-D web view (also when the config's view.enabled is true)")
    parser.add_argument("--view-port", type=int, default=None, help="the view's port (default view.port; 0: free)")
    parser.add_argument("--rrd", default=None, metavar="FILE.rrd",
                        help="also write a recording for the Rerun viewer (δ, distance, stops; capsules, cloud and "
                             "limiting pair at up to 30 frames/s): a new .rrd file")
    parser.add_argument("--pace", type=float, default=None,
                        help="with the view: seconds of bag time per wall second (1: real time; default: as fast "
                             "as it goes)")


def run_from_args(args) -> int:
    bag = Path(args.bag)
    out = Path(args.out) if args.out else bag.parent / f"{bag.name}_replay"
    view = follower = recorder = None
    try:
        cfg = resolve_config(args.config)
        monitor = None
        if args.view or cfg.view.enabled or args.rrd:
            from ..view import watch  # optional extra [view]

            mon = Monitor.from_config(cfg)
            callbacks = []
            if args.rrd:
                from ..view.recording import RrdRecorder  # optional extra [view] (rerun-sdk)

                recorder = RrdRecorder(args.rrd, mon)
                callbacks.append(recorder)
            if args.view or cfg.view.enabled:
                from ..view import WebView  # optional extra [view] (viser)

                view = WebView.for_monitor(mon, **({} if args.view_port is None else {"port": args.view_port}))
                follower = view.follow(mon, pace=args.pace)
                callbacks.append(follower)
                print(f"cobotsafe replay: view at {view.url}", file=sys.stderr)
            monitor = watch(mon, lambda out: [cb(out) for cb in callbacks])
        result = replay(bag, cfg, out, rate=args.rate, progress=not args.no_progress, strict=False, monitor=monitor)
    except ValueError as exc:    # config, bag that cannot be opened, a topic of the wrong type, existing outputs
        print(f"cobotsafe replay: {exc}", file=sys.stderr)
        if recorder is not None and recorder.outputs == 0:
            recorder.close()
            recorder.path.unlink(missing_ok=True)   # nothing was replayed: leave no empty recording behind
        return 3 if isinstance(exc, TopicTypeError) else 1
    finally:
        if view is not None:
            view.close()
        if recorder is not None:
            recorder.close()
    print(result.summary())
    if follower is not None:
        skipped = ", ".join(f"{k} {v}" for k, v in sorted(follower.skipped.items())) or "none"
        print(f"  view: {follower.drawn} outputs drawn, skipped: {skipped}")
    if recorder is not None:
        skipped = ", ".join(f"{k} {v}" for k, v in sorted(recorder.skipped.items())) or "none"
        print(f"  recording {recorder.path}: {recorder.outputs} outputs, {recorder.frames} 3-D frames, "
              f"skipped: {skipped}")
    if result.damage is not None:
        print(f"cobotsafe replay: the bag could not be read to its end ({result.lost} messages lost); "
              f"the outputs cover what was read", file=sys.stderr)
        return 2
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="cobotsafe replay", description=__doc__.split("\n\n")[0])
    add_arguments(parser)
    return run_from_args(parser.parse_args(argv))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
