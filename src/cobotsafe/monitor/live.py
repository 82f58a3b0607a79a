"""The live monitor: ROS 2 topics over Zenoh in, δ out to the robot every cycle.

    cobotsafe monitor --config cell.toml [--router tcp/127.0.0.1:7447] [--start-router] [--duration S]
    live = LiveMonitor(cfg); live.run(duration=10.0); live.close()

Data flow (one thread does all the work; Zenoh's threads only queue what arrives):

    Zenoh callbacks --(message, receipt time)--> mailbox --> loop thread:
        MessageFeeder (cobotsafe.monitor.ros_msgs: decode, map joints by name, pair q with q̇ₙ, reject; with a
        [skeleton] section the SkeletonFeeder of cobotsafe.monitor.skeleton_io also takes the skeleton topic)
        -> Monitor.step(now) -> every configured output (SpeedScalingFactor, Float64, Int16 override, UR slider;
           with an output folder the CSV and the δ bag too: the output registry, cobotsafe.monitor.outputs)

The loop cycles at ``cycle.rate`` (the watchdog's cycles: a cloud that stops arriving gives δ = 0 within
max_cloud_age + one period even when nothing arrives) and, with ``cycle.step_on_cloud``, right after each
cloud message (or skeleton frame: a [skeleton] cell without skeleton.with_cloud does not subscribe to the
cloud topic at all). ``now`` is the wall clock (time.time()), the time base of ROS stamps: the sensors' clocks
must agree with this host's to within watchdog.clock_tolerance (a future stamp is rejected).

A cloud whose kernel call overran watchdog.max_compute_time (δ = 0) is not run again by the periodic cycles
that follow: they stop with 'overrun' without calling the kernel, until a new cloud arrives. The kernel
cannot be interrupted, and re-running it on the same cloud (which overruns again: its cost is mostly the
cloud's) kept this one thread busy while the newer cloud that could lift the stop waited (docs/monitor-io.md).

Clouds that arrive faster than the loop can take them are superseded by the newest one (counted, and
reported); joint states are all fed in arrival order (the pairing of q and q̇ₙ needs each). Messages
the adapter could not decode (counted by the Zenoh node) are passed to the Monitor as rejected inputs,
so they poison their stream exactly as a bad message does in a bag replay.

Scheduling (``[cycle]``): ``realtime_priority`` 1-99 puts the loop thread under SCHED_FIFO (Linux), so that no
ordinary process or thread delays a cycle that has work; ``gil_switch_interval`` is Python's thread switch
interval while the loop runs (sys.setswitchinterval, restored afterwards): the longest a Zenoh callback thread
may keep the interpreter while the loop thread waits for it.

On stop (duration, Ctrl-C, ``stop()``) every output gets δ = 0 once more: a monitor that is not running
protects nobody, and the joint_trajectory_controller keeps the last factor it received.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import threading
import time
from collections import Counter, deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Deque, Dict, List, Optional, Tuple

import numpy as np

from ..checks import real
from .config import CellConfig, resolve_config
from .monitor import CSV_FIELDS, Monitor, MonitorOutput
from .outputs import OutputContext, build_outputs, close_all, outputs_from_config, parse_output, publish_all
from .ros_msgs import MessageFeeder
from .skeleton_io import MESSAGE_TYPES, make_feeder

POINT_CLOUD2 = "sensor_msgs/msg/PointCloud2"
JOINT_STATE = "sensor_msgs/msg/JointState"
MAX_QUEUED_JOINT_STATES = 10_000   # [-] a loop that far behind is stalled: older ones are dropped and counted
STATUS_PERIOD = 0.5                # [s] between status lines


@dataclass
class LiveStats:
    """What a live run did (SI units)."""

    cycles: int = 0
    messages: Counter = field(default_factory=Counter)        # topic -> messages received
    superseded_clouds: int = 0                                 # clouds replaced by a newer one before feeding
    dropped_joint_states: int = 0                              # joint states beyond MAX_QUEUED_JOINT_STATES
    late_cycles: int = 0                                       # periodic cycles that started more than a period late
    output_errors: Counter = field(default_factory=Counter)    # "output: error" -> count
    forwarded_rejections: Counter = field(default_factory=Counter)   # (topic, reason) from the Zenoh node
    cycle_times: List[float] = field(default_factory=list)     # [s] feed + step + publish, per cycle
    last: Optional[MonitorOutput] = None

    def percentiles(self) -> Tuple[float, float, float]:
        """[s] p50, p99, worst of the cycle time."""
        if not self.cycle_times:
            return (math.nan,) * 3
        t = np.asarray(self.cycle_times)
        return float(np.percentile(t, 50)), float(np.percentile(t, 99)), float(t.max())


def _ms(seconds: float) -> str:
    return "-" if not math.isfinite(seconds) else f"{seconds * 1e3:.1f}"


class LiveMonitor:
    """A Monitor fed from ROS 2 topics over Zenoh, publishing δ on the configured outputs every cycle.

    ``config``: CellConfig, mapping, TOML path or bundled cell name. ``router``: Zenoh endpoint
    (default ros.router of the config). ``mode``: 'peer' (rmw_zenoh's) or 'client' (all traffic through
    the router). ``on_output(out)`` is called in the loop thread after each cycle's outputs were published.
    ``on_message(topic, msg, receive_time)`` is called in Zenoh's thread for every input message as it
    arrives (diagnostics, recording; it must be quick). ``node``, ``outputs``, ``monitor``: given ones
    are used instead of those the config describes. ``out_dir``: the folder the config's file outputs (csv,
    bag) write into, as a replay's --out does (None: they are not written). ``csv_path``: one more CSV output,
    at that path.
    """

    def __init__(self, config, *, router: Optional[str] = None, mode: str = "peer", node=None, outputs=None,
                 monitor: Optional[Monitor] = None, on_output: Optional[Callable[[MonitorOutput], None]] = None,
                 on_message: Optional[Callable[[str, object, float], None]] = None, clock: Callable[[], float] = time.time,
                 csv_path: Optional[Path] = None, out_dir: Optional[Path] = None):
        cfg: CellConfig = resolve_config(config)
        if not cfg.cycle.rate > 0:
            raise ValueError(f"cycle.rate = {cfg.cycle.rate:g}: the live monitor needs a rate > 0 [Hz] (its watchdog "
                             f"must cycle when no cloud arrives)")
        self.config = cfg
        self.clock = clock
        self.on_output = on_output
        self.on_message = on_message
        self.stats = LiveStats()
        self.monitor = monitor if monitor is not None else Monitor.from_config(cfg, clock=clock)
        self.feeder = make_feeder(self.monitor, cfg)     # + the [skeleton] topic when the cell has one
        self._own_node = node is None
        if node is None:
            from .zenoh_io import RosNode  # optional extra [monitor] (zenoh): the cobotsafe CLI imports this module

            node = RosNode(router or cfg.ros.router, domain_id=cfg.ros.domain_id, distro=cfg.ros.distro, mode=mode,
                           shared_memory=cfg.ros.shared_memory)
        self.node = node
        built: List = []       # the outputs this monitor built (and closes again if a later one fails)
        try:
            if outputs is None:
                built += outputs_from_config(cfg.outputs, node, folder=out_dir, distro=cfg.ros.distro,
                                             columns=CSV_FIELDS)
            if csv_path is not None:
                csv_path = Path(csv_path)
                built += build_outputs([parse_output("--csv", {"type": "csv", "name": csv_path.name})],
                                       OutputContext(folder=csv_path.parent, columns=CSV_FIELDS))
        except Exception:
            close_all(built)
            if self._own_node:
                node.close()
            raise
        self.outputs = (list(outputs) if outputs is not None else []) + built
        self._lock = threading.Lock()
        self._wake = threading.Condition(self._lock)
        self._cloud: Optional[Tuple[object, float]] = None           # newest cloud message and its receipt time
        self._skeleton: Optional[Tuple[object, float]] = None        # newest skeleton frame and its receipt time
        self._joints: Deque[Tuple[str, object, float]] = deque()     # (topic, message, receipt time)
        self._stop = threading.Event()
        self._node_rejected: Dict[Tuple[str, str], int] = {}
        inp = cfg.inputs
        self._input_kind = {inp.joint_state_topic: "joint_state"}
        sk = cfg.skeleton
        if sk is None or sk.with_cloud:       # a [skeleton] cell without with_cloud does not read the cloud
            self._input_kind[inp.cloud_topic] = "cloud"
            node.subscribe_messages(inp.cloud_topic, POINT_CLOUD2, self._on_cloud)
        if sk is not None:
            self._input_kind[sk.topic] = "skeleton"
            node.subscribe_messages(sk.topic, MESSAGE_TYPES[sk.message], self._on_skeleton)
        node.subscribe_messages(inp.joint_state_topic, JOINT_STATE, self._on_joint(inp.joint_state_topic))
        if inp.nominal_source == "topic":
            self._input_kind[inp.nominal_topic] = "joint_state"
            node.subscribe_messages(inp.nominal_topic, JOINT_STATE, self._on_joint(inp.nominal_topic))

    # -- Zenoh threads: queue only ----------------------------------------------------------------

    def _on_cloud(self, msg, received: float) -> None:
        if self.on_message is not None:
            self.on_message(self.config.inputs.cloud_topic, msg, received)
        with self._wake:
            self.stats.messages[self.config.inputs.cloud_topic] += 1
            if self._cloud is not None:
                self.stats.superseded_clouds += 1
            self._cloud = (msg, received)
            self._wake.notify()

    def _on_skeleton(self, msg, received: float) -> None:
        topic = self.config.skeleton.topic
        if self.on_message is not None:
            self.on_message(topic, msg, received)
        with self._wake:
            self.stats.messages[topic] += 1
            self._skeleton = (msg, received)     # the newest frame wins, as for clouds
            self._wake.notify()

    def _on_joint(self, topic: str):
        def on_joint(msg, received: float) -> None:
            if self.on_message is not None:
                self.on_message(topic, msg, received)
            with self._wake:
                self.stats.messages[topic] += 1
                if len(self._joints) >= MAX_QUEUED_JOINT_STATES:
                    self._joints.popleft()
                    self.stats.dropped_joint_states += 1
                self._joints.append((topic, msg, received))
        return on_joint

    # -- the loop ---------------------------------------------------------------------------------

    def stop(self) -> None:
        """Ask a running loop to stop (thread-safe); it publishes δ = 0 and returns."""
        self._stop.set()
        with self._wake:
            self._wake.notify()

    def run(self, duration: Optional[float] = None, *, status: Optional[Callable[[str], None]] = None) -> LiveStats:
        """Cycle until ``duration`` [s] elapsed, :meth:`stop` or KeyboardInterrupt; δ = 0 is published on exit."""
        if duration is not None:
            duration = real("duration", duration, "a time [s] (int or float, not bool) or None")
        cfg = self.config
        period = 1.0 / cfg.cycle.rate
        start = self.clock()
        end = math.inf if duration is None else start + duration
        next_tick = start + period
        next_status = start
        # the monitor's buffers and kernel Workspace at the expected size: no allocation when the first cloud comes
        self.monitor.reserve(cfg.inputs.expected_points)
        switch_before = sys.getswitchinterval()
        scheduling_before = _set_realtime(cfg.cycle.realtime_priority)
        sys.setswitchinterval(cfg.cycle.gil_switch_interval)
        try:
            while not self._stop.is_set():
                with self._wake:
                    while not self._stop.is_set():
                        if cfg.cycle.step_on_cloud and (self._cloud is not None or self._skeleton is not None):
                            break
                        timeout = min(next_tick, end) - self.clock()
                        if timeout <= 0:
                            break
                        self._wake.wait(timeout)
                    cloud, self._cloud = self._cloud, None
                    skeleton, self._skeleton = self._skeleton, None
                    joints, self._joints = self._joints, deque()
                if self._stop.is_set() or self.clock() >= end:
                    break
                t0 = time.perf_counter()
                self._forward_node_rejections()
                for topic, msg, received in joints:
                    self.feeder.handle(topic, msg, received)
                if cloud is not None:
                    self.feeder.handle(cfg.inputs.cloud_topic, cloud[0], cloud[1])
                if skeleton is not None:
                    self.feeder.handle(cfg.skeleton.topic, skeleton[0], skeleton[1])
                now = self.clock()
                # A cloud whose kernel call overran is not run again by the periodic cycles (they stop with
                # 'overrun'): re-running it held this thread for the whole call while a newer cloud waited.
                out = self.monitor.step(now, rerun_overrun=False)
                self._publish(out)
                self.stats.cycle_times.append(time.perf_counter() - t0)
                self.stats.cycles += 1
                self.stats.last = out
                if now >= next_tick:
                    next_tick += period
                    if next_tick <= now:      # more than a period late: count it, resume the grid from now
                        self.stats.late_cycles += 1
                        next_tick = now + period
                if self.on_output is not None:
                    self.on_output(out)
                if status is not None and now >= next_status:
                    status(self.status_line())
                    next_status = now + STATUS_PERIOD
        finally:
            self._publish(0.0)   # stopped: nobody is protected any more
            sys.setswitchinterval(switch_before)
            _restore_scheduling(scheduling_before)
        return self.stats

    def _publish(self, out) -> None:
        for o, result in zip(self.outputs, publish_all(self.outputs, out)):
            if isinstance(result, Exception):
                self.stats.output_errors[f"{o.name}: {type(result).__name__}: {result}"] += 1

    def _forward_node_rejections(self) -> None:
        """Messages the Zenoh node could not decode on an input topic: rejected inputs of the Monitor."""
        current = self.node.rejected
        if current == self._node_rejected:
            return
        for (topic, reason), count in current.items():
            new = count - self._node_rejected.get((topic, reason), 0)
            kind = self._input_kind.get(topic)
            if new <= 0 or kind is None:
                continue
            detail = self.node.last_error.get((topic, reason), reason)
            for _ in range(new):
                self.monitor.reject(kind, reason, f"{topic}: {detail}")
            self.stats.forwarded_rejections[(topic, reason)] += new
        self._node_rejected = dict(current)

    # -- reporting --------------------------------------------------------------------------------

    def status_line(self) -> str:
        out = self.stats.last
        if out is None:
            return "waiting for the first cycle"
        p50, p99, worst = self.stats.percentiles()
        rejected = sum(self.monitor.rejected.values())
        state = "ok" if out.ok else out.reason
        sk = self.config.skeleton
        human = "skeleton" if sk is not None and not sk.with_cloud else "cloud"   # cloud_age: the frame's age then
        return (f"δ {out.delta:.3f} {state} | joint {_ms(out.joint_age)} ms, {human} {_ms(out.cloud_age)} ms old | "
                f"cycle {_ms(self.stats.cycle_times[-1])} ms (p99 {_ms(p99)}) compute {_ms(out.compute_time)} ms | "
                f"{self.stats.cycles} cycles | rejected {rejected} | superseded clouds {self.stats.superseded_clouds}")

    def summary(self) -> str:
        s = self.stats
        p50, p99, worst = s.percentiles()
        lines = [f"live monitor: {s.cycles} cycles, cycle time p50 {_ms(p50)} ms, p99 {_ms(p99)} ms, worst {_ms(worst)} ms"]
        lines.append("  messages: " + (", ".join(f"{t} {n}" for t, n in sorted(s.messages.items())) or "none"))
        if getattr(self.node, "shared_memory", False):   # an SHM setup that silently fell back shows here
            shm = getattr(self.node, "shm_received", {})
            lines.append("  in shared memory: " + ", ".join(f"{t} {shm.get(t, 0)} of {n}"
                                                             for t, n in sorted(self.node.received.items())))
        lines.append("  rejected: " + (", ".join(f"{k} {v}" for k, v in sorted(self.monitor.rejected.items())) or "none"))
        lines.append("  stopped cycles (delta = 0): " +
                     (", ".join(f"{k} {v}" for k, v in sorted(self.monitor.stops.items())) or "none"))
        lines.append(f"  superseded clouds {s.superseded_clouds}, dropped joint states {s.dropped_joint_states}, "
                     f"late cycles {s.late_cycles}")
        lines.append("  outputs: " + (", ".join(f"{o.name} ({o.count} sent)" for o in self.outputs) or "none"))
        for err, n in sorted(s.output_errors.items()):
            lines.append(f"  output error x{n}: {err}")
        return "\n".join(lines)

    def close(self) -> None:
        for o, exc in close_all(self.outputs):   # closing goes on for the others
            self.stats.output_errors[f"{o.name}: close: {type(exc).__name__}: {exc}"] += 1
        if self._own_node:
            self.node.close()

    def __enter__(self) -> "LiveMonitor":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# -------------------------------------------------------------------------------------------------
# Command line
# -------------------------------------------------------------------------------------------------

def _set_realtime(priority: int):
    """SCHED_FIFO at `priority` for the calling thread (0: leave it); returns what to restore."""
    if priority <= 0:
        return None
    if not hasattr(os, "sched_setscheduler"):
        raise ValueError(f"cycle.realtime_priority = {priority}: this system has no SCHED_FIFO (Linux only); "
                         f"expected 0")
    before = (os.sched_getscheduler(0), os.sched_getparam(0))
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except PermissionError as exc:
        raise ValueError(f"cycle.realtime_priority = {priority}: SCHED_FIFO refused ({exc.strerror}): expected "
                         f"root, CAP_SYS_NICE or an rtprio limit of at least {priority} (ulimit -r), or 0") from None
    return before


def _restore_scheduling(before) -> None:
    if before is not None:
        os.sched_setscheduler(0, before[0], before[1])


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", required=True, help="cell configuration TOML (or a bundled cell: baxter, panda)")
    parser.add_argument("--router", default=None, help="Zenoh router endpoint, e.g. tcp/127.0.0.1:7447 "
                                                       "(default: ros.router of the config)")
    parser.add_argument("--start-router", action="store_true",
                        help="start a Zenoh router in this process, listening on ros.router_listen (default: the "
                             "router endpoint's port on 127.0.0.1)")
    parser.add_argument("--router-listen", action="append", default=None, metavar="ENDPOINT",
                        help="with --start-router: an endpoint the router listens on instead of ros.router_listen "
                             "(repeatable), e.g. tcp/[::]:7447 for every interface, as rmw_zenohd")
    parser.add_argument("--mode", choices=("peer", "client"), default="peer",
                        help="Zenoh session mode: peer (rmw_zenoh's default) or client (all through the router)")
    parser.add_argument("--duration", type=float, default=None, help="stop after this many seconds (default: Ctrl-C)")
    parser.add_argument("--csv", default=None, help="write every cycle's MonitorOutput row to this new CSV file")
    parser.add_argument("--out", default=None, metavar="DIR",
                        help="write the cell's file outputs (csv, bag; their defaults when it lists none) into this "
                             "folder, as `cobotsafe replay --out` does (default: none written)")
    parser.add_argument("--no-status", action="store_true", help="no status line")
    parser.add_argument("--view", action="store_true",
                        help="show the monitor live in the 3-D web view (also when the config's view.enabled is true)")
    parser.add_argument("--view-port", type=int, default=None, help="the view's port (default view.port; 0: free)")
    parser.add_argument("--rrd", default=None, metavar="FILE.rrd",
                        help="also write a recording for the Rerun viewer (δ, distance, stops; capsules, cloud and "
                             "limiting pair at up to 30 frames/s): a new .rrd file")


def _status_printer():
    tty = sys.stderr.isatty()

    def show(line: str) -> None:
        if tty:
            sys.stderr.write("\r\x1b[2K" + line)
        else:
            sys.stderr.write(line + "\n")
        sys.stderr.flush()
    return show


def router_listen(cfg: CellConfig, endpoint: str, listen: Optional[List[str]] = None) -> Tuple[str, ...]:
    """The endpoints a router started by ``--start-router`` listens on: ``listen`` (--router-listen), else
    ros.router_listen, else the port of ``endpoint`` (the one the monitor connects to) on 127.0.0.1. ValueError
    when none of them has that port on the endpoint's host or on every interface: the monitor would not reach
    the router it started."""
    from .zenoh_io import listen_endpoints, parse_endpoint  # optional extra [monitor] (zenoh)

    host, port = parse_endpoint(endpoint, "--router")
    if listen:
        where, chosen = "--router-listen", listen_endpoints(listen, "--router-listen")
    elif cfg.ros.router_listen:
        where, chosen = "ros.router_listen", listen_endpoints(cfg.ros.router_listen, "ros.router_listen")
    else:
        if host not in ("127.0.0.1", "localhost"):
            raise ValueError(f"--start-router with --router {endpoint}: expected a 127.0.0.1 endpoint, or the "
                             f"endpoints to listen on in ros.router_listen / --router-listen (by default the "
                             f"monitor starts its router on the loopback interface only)")
        return (f"tcp/127.0.0.1:{port}",)
    reachable = {(host, port), ("0.0.0.0", port), ("::", port)}
    if host == "localhost":
        reachable.add(("127.0.0.1", port))
    if not any(parse_endpoint(ep) in reachable for ep in chosen):
        raise ValueError(f"{where} = {list(chosen)}: none of them is {endpoint} (the monitor's router endpoint) or "
                         f"port {port} on every interface: expected one the monitor can connect to")
    return chosen


def run_from_args(args) -> int:
    from .zenoh_io import Router, parse_endpoint  # optional extra [monitor] (zenoh)

    try:
        cfg = resolve_config(args.config)
        endpoint = args.router or cfg.ros.router
        parse_endpoint(endpoint, "--router")
        if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
            raise ValueError(f"--duration = {args.duration}: expected a number of seconds > 0")
        router = None
        if args.router_listen and not args.start_router:
            raise ValueError("--router-listen without --start-router: expected both (it sets where the started "
                             "router listens)")
        if args.start_router:
            listen = router_listen(cfg, endpoint, args.router_listen)
            router = Router(listen=listen, shared_memory=cfg.ros.shared_memory)
            print(f"cobotsafe monitor: Zenoh router listening on {', '.join(router.listen)}"
                  f"{' (shared memory)' if cfg.ros.shared_memory else ''}", file=sys.stderr)
    except ValueError as exc:
        print(f"cobotsafe monitor: {exc}", file=sys.stderr)
        return 2
    live = view = recorder = None
    try:
        monitor = on_output = None
        if args.view or cfg.view.enabled or args.rrd:
            monitor = Monitor.from_config(cfg, clock=time.time)
            callbacks = []
            if args.rrd:
                from ..view.recording import RrdRecorder  # optional extra [view] (rerun-sdk)

                recorder = RrdRecorder(args.rrd, monitor)
                callbacks.append(recorder)
                print(f"cobotsafe monitor: recording to {recorder.path}", file=sys.stderr)
            if args.view or cfg.view.enabled:
                from ..view import WebView  # optional extra [view] (viser)

                view = WebView.for_monitor(monitor, **({} if args.view_port is None else {"port": args.view_port}))
                callbacks.append(view.follow(monitor))
                print(f"cobotsafe monitor: view at {view.url}", file=sys.stderr)
            on_output = lambda out: [cb(out) for cb in callbacks]  # noqa: E731
        live = LiveMonitor(cfg, router=endpoint, mode=args.mode, csv_path=args.csv, out_dir=args.out,
                           monitor=monitor, on_output=on_output)
        outs = ", ".join(o.name for o in live.outputs) or "none"
        print(f"cobotsafe monitor: {cfg.name} ({cfg.robot.profile}), {cfg.cycle.rate:g} Hz, inputs "
              f"{cfg.inputs.cloud_topic} and {cfg.inputs.joint_state_topic}; outputs: {outs}", file=sys.stderr)
        try:
            live.run(args.duration, status=None if args.no_status else _status_printer())
        except KeyboardInterrupt:
            pass   # run() published δ = 0 on its way out
        if not args.no_status and sys.stderr.isatty():
            sys.stderr.write("\n")
        print(live.summary())
        return 0
    except (ValueError, ConnectionError) as exc:
        print(f"cobotsafe monitor: {exc}", file=sys.stderr)
        return 2
    finally:
        if live is not None:
            live.close()
        if view is not None:
            view.close()
        if recorder is not None:
            recorder.close()
        if router is not None:
            router.close()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="cobotsafe monitor", description=__doc__.split("\n\n")[0])
    add_arguments(parser)
    return run_from_args(parser.parse_args(argv))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
