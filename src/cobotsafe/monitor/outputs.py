"""The monitor's δ out: ROS 2 topics over Zenoh, Universal Robots' speed slider, the CSV and the δ bag, and the
output registry that builds them.

Every output takes a MonitorOutput (or a bare δ) per cycle and publishes it:

=================  ==========================================  ==========================================
output             topic / target                              value
=================  ==========================================  ==========================================
speed_scaling      ``<ns>/<controller>/speed_scaling_input``   control_msgs/msg/SpeedScalingFactor
                   or a full ``topic`` (ros2_controllers'      ``factor = δ``; reliable, transient_local,
                   joint_trajectory_controller reads it)       depth 1
float64            a configured topic (``/cobotsafe/delta``)   std_msgs/msg/Float64 ``data = δ``
override           a configured topic                          std_msgs/msg/Int16 ``data = floor(100 δ)``
                   (``/cobotsafe/speed_override``; CNR's
                   controllers: ``/speed_ovr``)
ur_rtde            the controller's RTDE port 30004            ``setSpeedSlider(δ)``
csv                ``<output folder>/<name>``                  a row a cycle: CSV_FIELDS, until, cycles
bag                ``<output folder>/<name>`` (rosbag2)        δ a cycle on a topic, SpeedScalingFactor
                                                               or Float64
=================  ==========================================  ==========================================

OUTPUT_TYPES (the registry, at the end of this module) maps each [[outputs]] type to its keys (default, check,
what is expected, unit), what it derives from them and its constructor: the cell parser (config.py), the live
loop and the replay build every output through it, the same way (docs/monitor-io.md §1 tables it).

The joint_trajectory_controller's subscription is transient_local: a controller that starts late
asks the publishers for their last sample. The speed-scaling (and Float64) publishers are
transient_local with a history of one sample (a zenoh-ext AdvancedPublisher cache, as rmw_zenoh
declares them), and every output is republished every cycle anyway: the controller keeps the last
factor it received, so a fresh one must arrive every cycle, and a lost sample (keep_last publishers
drop under congestion, as rmw_zenoh's do) is replaced one cycle later.

The 0-100 override is ``floor(100 δ)`` (with a 1e-9 percent-point floating-point allowance), never rounded up: the override a controller applies is then
never above the monitor's δ (δ = 0.999 gives 99, not 100). CNR's ssm_safety assigns ``100 * ovr``
to an ``int16``, which truncates: the same for δ >= 0.

What is published: δ of an output that is ok; 0 for an output that is not ok (whatever its delta
field says). A δ that is not a finite number in [0, 1] is a bug upstream: the output publishes 0
(protective stop) and then raises ValueError naming the value; nothing is clamped.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Dict, Iterable, List, Mapping, Optional, Protocol, Sequence, Tuple, Union

import numpy as np

from ..checks import flag, integer_in, known_dotted_keys, one_of, plain_file_name, real, ros_topic, text
from .bag import BagWriter
from .ros_msgs import MSGTYPES, delta_msg, seconds_to_ns
from .ur_rtde_io import SpeedSlider

SPEED_SCALING_TYPE = "control_msgs/msg/SpeedScalingFactor"
FLOAT64_TYPE = "std_msgs/msg/Float64"
OVERRIDE_TYPE = "std_msgs/msg/Int16"  # CNR's ssm_safety / scaled_fjt_controller speed override
# [[outputs]] type = "override" without a topic: ours, beside /cobotsafe/delta. CNR's scaled_fjt_controller
# listens on /speed_ovr (and /safe_ovr): a CNR cell names that topic (docs/monitor-io.md §1).
DEFAULT_OVERRIDE_TOPIC = "/cobotsafe/speed_override"
OVERRIDE_ALLOWANCE = 1e-9  # [percent points] floating-point allowance of floor(100 δ)
_DELTA = "a number δ in [0, 1] (int or float, not bool)"
_MISSING = object()


def delta_to_publish(out) -> float:
    """The δ an output publishes for ``out`` (a MonitorOutput or a float): 0 when not ok.

    Raises ValueError for a δ that is not a finite number in [0, 1] (a bool, a string, None: cobotsafe.checks)
    and for an ``ok`` that is not a bool; callers publish 0 first.
    """
    if hasattr(out, "delta") and hasattr(out, "ok"):    # a MonitorOutput
        delta, ok = real("delta", out.delta, _DELTA), flag("ok", out.ok)
    else:
        delta, ok = real("delta", out, f"{_DELTA} or a MonitorOutput (0 was published instead)"), True
    if not math.isfinite(delta) or not 0.0 <= delta <= 1.0:
        raise ValueError(f"delta is {delta}: expected a finite value in [0, 1] (0 was published instead)")
    return delta if ok else 0.0


def override_percent(delta: float) -> int:
    """The 0-100 integer override of δ: floor(100 δ) (never above δ). δ must be in [0, 1]."""
    delta = real("delta", delta, _DELTA)
    if not math.isfinite(delta) or not 0.0 <= delta <= 1.0:
        raise ValueError(f"delta is {delta}: expected a finite value in [0, 1]")
    # 100 * δ in binary floating point can land just below the integer that 100 δ is in decimal
    # (100 * 0.29 = 28.999999999999996): a 1e-9 allowance keeps floor(100 * 0.29) = 29. The
    # override is thus at most 1e-9 percent points above 100 δ, far below anything a controller resolves.
    return int(math.floor(100.0 * delta + OVERRIDE_ALLOWANCE))


class Output(Protocol):
    """What every registered output is: built by its OutputType from an OutputConfig, published every cycle."""

    name: str                       # for the summary and error counts: the type and the destination
    path: Optional[Path]            # the file or folder it writes (None: it writes no file)

    def publish(self, out, until: Optional[float] = None, cycles: int = 1) -> float: ...

    def close(self) -> None: ...


class _Published:
    """Shared bookkeeping: what was sent last, how often, how many invalid δ were replaced by 0.

    ``publish(out, until, cycles)``: ``out`` (a MonitorOutput, or a bare δ) stands for ``cycles`` cycles from
    ``out.stamp`` to ``until`` (a replay's fault span; None: one cycle). An output to a robot sends δ once (the
    controller holds the last value); a file output records the span (see CsvOutput, BagOutput).
    """

    name = "output"
    path: Optional[Path] = None

    def __init__(self) -> None:
        self.last: Optional[float] = None  # the last value sent, in the output's own unit
        self.count = 0
        self.invalid = 0

    def publish(self, out, until: Optional[float] = None, cycles: int = 1) -> float:
        try:
            delta = delta_to_publish(out)
        except ValueError:
            self.invalid += 1
            self._send(0.0, out, until, cycles)
            raise
        return self._send(delta, out, until, cycles)

    def _send(self, delta: float, out, until: Optional[float], cycles: int) -> float:
        value = self._record(delta, out, until, cycles)
        if value is None:            # nothing was written (a file output given a bare δ)
            return delta
        self.last = value
        self.count += 1
        return value

    def _record(self, delta: float, out, until: Optional[float], cycles: int) -> Optional[float]:
        return self._write(delta)

    def _write(self, delta: float) -> float:
        raise NotImplementedError

    def close(self) -> None:
        pass


class SpeedScalingOutput(_Published):
    """control_msgs/msg/SpeedScalingFactor on /<controller>/speed_scaling_input, or on ``topic`` (a namespaced
    controller's, a remapped one) when given (``factor = δ``)."""

    def __init__(self, node, controller: str = "scaled_joint_trajectory_controller", topic: Optional[str] = None):
        super().__init__()
        if not controller or "/" in controller:
            raise ValueError(f"controller is {controller!r}: expected a controller name without '/'")
        self.topic = topic or f"/{controller}/speed_scaling_input"
        self.name = f"speed_scaling {self.topic}"
        # reliable + transient_local, depth 1: what the joint_trajectory_controller's subscription asks for.
        self._pub = node.publisher(self.topic, SPEED_SCALING_TYPE, durability="transient_local",
                                   reliability="reliable", depth=1)

    def _write(self, delta: float) -> float:
        self._pub.publish(factor=delta)
        return delta


class Float64Output(_Published):
    """std_msgs/msg/Float64 ``data = δ`` on a topic (for controllers that take a plain number)."""

    def __init__(self, node, topic: str = "/cobotsafe/delta"):
        super().__init__()
        self.topic = topic
        self.name = f"float64 {topic}"
        self._pub = node.publisher(topic, FLOAT64_TYPE, durability="transient_local", reliability="reliable",
                                   depth=1)

    def _write(self, delta: float) -> float:
        self._pub.publish(data=delta)
        return delta


class OverrideOutput(_Published):
    """std_msgs/msg/Int16 ``data = floor(100 δ)`` (CNR's 0-100 speed override) on a topic."""

    def __init__(self, node, topic: str = DEFAULT_OVERRIDE_TOPIC):
        super().__init__()
        self.topic = topic
        self.name = f"override {topic}"
        self._pub = node.publisher(topic, OVERRIDE_TYPE, durability="volatile", reliability="reliable", depth=1)

    def _write(self, delta: float) -> float:
        percent = override_percent(delta)
        self._pub.publish(data=percent)
        return float(percent)


class URSpeedSliderOutput(_Published):
    """Universal Robots' speed slider via ur_rtde (``setSpeedSlider(δ)``); connects on construction."""

    def __init__(self, host: str = "127.0.0.1", slider=None):
        super().__init__()
        if slider is None:
            slider = SpeedSlider(host)
        self._slider = slider
        self.name = f"ur_rtde {host}:30004"

    def _write(self, delta: float) -> float:
        self._slider.set(delta)
        return delta

    def close(self) -> None:
        self._slider.close()


SPAN_FIELDS = ("until", "cycles")  # the CSV's columns after the MonitorOutput's (a row's last cycle, its count)


def _cell(value) -> object:
    """A MonitorOutput field as a CSV cell: a bool as 0/1, None as empty, numbers at full precision."""
    if isinstance(value, (bool, np.bool_)):
        return int(value)
    return "" if value is None else value


class _FileOutput(_Published):
    """An output into a new file or folder: it records cycles (MonitorOutputs) only. The bare δ = 0 that the
    live loop sends on its way out is for the robot, not a cycle: it has no stamp, and is not written."""

    def __init__(self, path) -> None:
        super().__init__()
        self.path = Path(path)
        if self.path.exists():
            raise ValueError(f"output {self.path} exists already: expected a new path (another output folder, "
                             f"or remove it)")
        self.path.parent.mkdir(parents=True, exist_ok=True)

    def _record(self, delta: float, out, until: Optional[float], cycles: int) -> Optional[float]:
        if not hasattr(out, "row"):
            return None
        self._cycle(delta, out, until, cycles)
        return delta

    def _cycle(self, delta: float, out, until: Optional[float], cycles: int) -> None:
        raise NotImplementedError


class CsvOutput(_FileOutput):
    """One CSV row a cycle: the MonitorOutput's ``columns`` (its row() keys, CSV_FIELDS), then `until` and
    `cycles` (a fault span is one row from its first cycle, out.stamp, to its last, until). The delta column is
    the δ published. The columns are given, not imported: monitor.py imports config.py, which imports this
    module, and the header is written before the first cycle (a run without cycles still has it)."""

    def __init__(self, path, columns: Sequence[str]):
        columns = tuple(columns)
        if "delta" not in columns or "stamp" not in columns:
            raise ValueError(f"columns = {columns!r}: expected the MonitorOutput's CSV_FIELDS (stamp, delta, ...)")
        super().__init__(path)
        self.name = f"csv {self.path}"
        self._fields = columns
        self._file = self.path.open("w", newline="")
        self._csv = csv.writer(self._file)
        self._csv.writerow(columns + SPAN_FIELDS)

    def _cycle(self, delta: float, out, until: Optional[float], cycles: int) -> None:
        row = out.row()
        row["delta"] = delta
        self._csv.writerow([_cell(row[k]) for k in self._fields] + [out.stamp if until is None else until, cycles])

    def close(self) -> None:
        if not self._file.closed:
            self._file.close()


class BagOutput(_FileOutput):
    """A new rosbag2 folder with δ on one topic, one message a cycle at the cycle's time (a fault span: at its
    first and its last cycle), as control_msgs/SpeedScalingFactor or std_msgs/Float64."""

    def __init__(self, path, *, topic: str = "/cobotsafe/speed_scaling", msgtype: str = "speed_scaling",
                 storage: str = "mcap", distro: str = "jazzy"):
        super().__init__(path)
        self.topic, self.msgtype = topic, one_of("msgtype", msgtype, tuple(MSGTYPES))
        self.name = f"bag {self.path} {topic}"
        self._bag = BagWriter(self.path, storage=storage, distro=distro)
        self._bag.__enter__()
        self._open = True
        self._bag.add_topic(topic, MSGTYPES[msgtype])

    def _cycle(self, delta: float, out, until: Optional[float], cycles: int) -> None:
        msg = delta_msg(self._bag.store, self.msgtype, delta)
        self._bag.write(self.topic, seconds_to_ns(out.stamp), msg)
        if until is not None:
            self._bag.write(self.topic, seconds_to_ns(until), msg)

    def close(self) -> None:
        if self._open:
            self._open = False
            self._bag.__exit__(None, None, None)


# ---------------------------------------------------------------------------------------------
# The output registry: [[outputs]] type -> its keys (type, unit, default, check), what it derives from them,
# how it is built. config.py parses every [[outputs]] entry with it; live and replay build their outputs with
# it. A new output type is one `register(OutputType(...))` (and its Output class) in this module, plus a row
# in docs/monitor-io.md's tables, which tests/python/test_outputs.py compares with the registry.
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class OutputKey:
    """One key of an [[outputs]] entry."""

    name: str
    default: Any
    check: Callable[[str, Any], Any]   # (dotted key, value) -> the value; ValueError naming both and what it expected
    expects: str                       # what the value is, for the docs ("a ROS topic", "'mcap' or 'sqlite3'")
    unit: str = "-"


def topic_key(name: str, default: str) -> OutputKey:
    return OutputKey(name, default, ros_topic, "a ROS topic")


def choice_key(name: str, default: str, choices: Sequence[str]) -> OutputKey:
    return OutputKey(name, default, lambda key, value: one_of(key, value, choices),
                     " or ".join(f'`"{c}"`' for c in choices))


def file_key(name: str, default: str) -> OutputKey:
    return OutputKey(name, default, plain_file_name, "a file name (in the output folder)")


@dataclass(frozen=True)
class OutputConfig:
    """One [[outputs]] entry, checked: its type and its settings (every key of the type, defaults filled in,
    and what the type derives from them, such as speed_scaling's topic). Settings read as attributes
    (``oc.topic``); ``key`` is the entry's dotted key for messages ("outputs[2]")."""

    type: str
    settings: Mapping[str, Any] = field(default_factory=dict)
    key: str = field(default="outputs", compare=False)

    def __getattr__(self, name: str):
        if name.startswith("__"):
            raise AttributeError(name)
        settings = object.__getattribute__(self, "settings")
        try:
            return settings[name]
        except KeyError:
            raise AttributeError(f"an output of type {self.type!r} has no setting {name!r} (it has "
                                 f"{', '.join(settings) or 'none'})") from None

    @property
    def destination(self) -> str:
        """What two outputs may not share (a topic, a file name, host:port)."""
        return OUTPUT_TYPES[self.type].destination(self.settings)

    def describe(self) -> str:
        return f"{self.type} {self.destination}"


@dataclass(frozen=True)
class OutputContext:
    """What a run offers its outputs. ``node``: the RosNode ROS outputs publish on. ``folder``: where file
    outputs write (None: they are not built). ``distro``: message definitions (bag outputs). ``offline``: a
    replay, which sends nothing to a robot (ROS and robot outputs are not built). ``columns``: the scalar
    fields of the MonitorOutputs the run publishes (cobotsafe.monitor.CSV_FIELDS), for outputs that write rows."""

    node: Any = None
    folder: Optional[Path] = None
    distro: str = "jazzy"
    offline: bool = False
    columns: Tuple[str, ...] = ()


MEDIA = ("ros", "robot", "file")


@dataclass(frozen=True)
class OutputType:
    """A registered output type. ``medium``: "ros" (publishes on the RosNode), "robot" (talks to the controller
    itself) or "file" (writes into the output folder). ``in_every_folder``: an output folder gets this output
    with its defaults when the cell lists none of its type (the replay's CSV and δ bag). ``target``,
    ``message``, ``value``: its row of docs/monitor-io.md's outputs table."""

    name: str
    medium: str
    keys: Tuple[OutputKey, ...]
    build: Callable[[OutputConfig, OutputContext], Output]
    destination: Callable[[Mapping[str, Any]], str]
    target: str
    message: str
    value: str
    derive: Optional[Callable[[Mapping[str, Any]], Mapping[str, Any]]] = None
    in_every_folder: bool = False

    def parse(self, key: str, entry: Mapping) -> OutputConfig:
        """The checked OutputConfig of one [[outputs]] entry (``key``: its dotted key, "outputs[2]")."""
        known_dotted_keys(key, entry, ("type",) + tuple(k.name for k in self.keys))
        settings: Dict[str, Any] = {k.name: k.check(f"{key}.{k.name}", entry.get(k.name, k.default))
                                    for k in self.keys}
        if self.derive is not None:
            settings.update(self.derive(settings))
        return OutputConfig(type=self.name, settings=settings, key=key)


OUTPUT_TYPES: Dict[str, OutputType] = {}


def register(output_type: OutputType) -> OutputType:
    """Add an output type to the registry (its name must be new)."""
    if not isinstance(output_type, OutputType):
        raise ValueError(f"output_type is a {type(output_type).__name__}: expected an OutputType")
    text("output_type.name", output_type.name)
    one_of(f"output type {output_type.name!r}: medium", output_type.medium, MEDIA)
    if output_type.name in OUTPUT_TYPES:
        raise ValueError(f"output type {output_type.name!r} is registered already")
    OUTPUT_TYPES[output_type.name] = output_type
    return output_type


def parse_output(key: str, entry) -> OutputConfig:
    """One [[outputs]] entry (a table with a registered `type`) as an OutputConfig; ValueError naming the key."""
    if not isinstance(entry, Mapping):
        raise ValueError(f"{key} is a {type(entry).__name__}: expected a table [[outputs]]")
    kind = one_of(f"{key}.type", entry.get("type", _MISSING), tuple(OUTPUT_TYPES))
    return OUTPUT_TYPES[kind].parse(key, entry)


def check_destinations(configs: Sequence[OutputConfig]) -> None:
    """ValueError when two outputs write to one destination."""
    seen: Dict[str, OutputConfig] = {}
    for oc in configs:
        if oc.destination in seen:
            raise ValueError(f"{oc.key} writes to {oc.destination!r}, as {seen[oc.destination].key} does: "
                             f"expected one output per destination")
        seen[oc.destination] = oc


def select_outputs(configs: Iterable[OutputConfig],
                   context: OutputContext) -> Tuple[List[OutputConfig], List[OutputConfig]]:
    """(the outputs a run with ``context`` builds, those it leaves out). File outputs need a folder; a replay
    (offline) builds no ROS or robot output. An output folder also gets every `in_every_folder` type the cell
    lists none of, with its defaults."""
    configs = list(configs)
    used, unused = [], []
    for oc in configs:
        medium = OUTPUT_TYPES[oc.type].medium
        wanted = context.folder is not None if medium == "file" else not context.offline
        (used if wanted else unused).append(oc)
    if context.folder is not None:
        listed = {oc.type for oc in configs}
        used += [parse_output(f"outputs (default {t.name})", {"type": t.name}) for t in OUTPUT_TYPES.values()
                 if t.in_every_folder and t.name not in listed]
        check_destinations(used)
    return used, unused


def build_outputs(configs: Sequence[OutputConfig], context: OutputContext) -> List[Output]:
    """The outputs of ``configs`` (see select_outputs), in order. Every file output's path is checked before
    any is created, and what was built is closed again when a later one fails."""
    configs = list(configs)
    for oc in configs:
        medium = OUTPUT_TYPES[oc.type].medium
        if medium == "ros" and context.node is None:
            raise ValueError(f"{oc.key}.type = {oc.type!r} needs a Zenoh node (ros.router) to publish on")
        if medium == "file":
            if context.folder is None:
                raise ValueError(f"{oc.key}.type = {oc.type!r} writes a file: it needs an output folder")
            path = Path(context.folder) / oc.destination
            if path.exists():
                raise ValueError(f"output {path} exists already: expected a new path (another output folder, "
                                 f"or remove it)")
    built: List[Output] = []
    try:
        for oc in configs:
            built.append(OUTPUT_TYPES[oc.type].build(oc, context))
    except BaseException:
        close_all(built)
        raise
    return built


def outputs_from_config(output_configs: Iterable[OutputConfig], node=None, *, folder=None, distro: str = "jazzy",
                        offline: bool = False, columns: Sequence[str] = ()) -> List[Output]:
    """The outputs a run builds from a cell's ``[[outputs]]`` (select_outputs, then build_outputs).

    ``node``: the RosNode the ROS outputs publish on (needed when a ROS output is built); ``folder``: where file
    outputs write (None: not built); ``offline``: a replay (no ROS or robot output); ``columns``: CSV_FIELDS
    (needed when a csv output is built). See OutputContext.
    """
    context = OutputContext(node=node, folder=None if folder is None else Path(folder), distro=distro,
                            offline=offline, columns=tuple(columns))
    return build_outputs(select_outputs(output_configs, context)[0], context)


def close_all(outputs: Iterable[Output]) -> List[Tuple[Output, Exception]]:
    """Close every output (one's failure does not keep the others open); returns the failures."""
    failed = []
    for o in outputs:
        try:
            o.close()
        except Exception as exc:
            failed.append((o, exc))
    return failed


def _ur_rtde(oc: OutputConfig, context: OutputContext) -> Output:
    if oc.port != 30004:
        raise ValueError(f"{oc.key}.port = {oc.port}: ur_rtde always connects to port 30004")
    return URSpeedSliderOutput(oc.host)


def _controller(key: str, value) -> str:
    controller = text(key, value)
    if "/" in controller or any(ch.isspace() for ch in controller):
        raise ValueError(f"{key} = {controller!r}: expected a controller name without '/' or spaces")
    return controller


def _empty_or_topic(key: str, value) -> str:
    """'' (not set) or an absolute ROS name ('/robot1', '/robot1/jtc/speed_scaling_input')."""
    return value if value == "" else ros_topic(key, value)


def _speed_scaling_topic(settings: Mapping[str, Any]) -> str:
    # a controller's ~/speed_scaling_input lives in its controller manager's namespace
    return settings["topic"] or f"{settings['namespace']}/{settings['controller']}/speed_scaling_input"


register(OutputType(
    "speed_scaling", "ros",
    (OutputKey("controller", "scaled_joint_trajectory_controller", _controller, "a controller name (no '/')"),
     OutputKey("namespace", "", _empty_or_topic,
               "the controller manager's namespace, e.g. `\"/robot1\"` (`\"\"`: none)"),
     OutputKey("topic", "", _empty_or_topic,
               "a full topic name instead of `<namespace>/<controller>/speed_scaling_input` (`\"\"`: that one)")),
    build=lambda oc, ctx: SpeedScalingOutput(ctx.node, oc.controller, oc.topic),
    destination=lambda s: s["topic"],
    derive=lambda s: {"topic": _speed_scaling_topic(s)},
    target="`<namespace>/<controller>/speed_scaling_input`, or `topic`",
    message="`control_msgs/msg/SpeedScalingFactor`", value="`factor = δ`"))
register(OutputType(
    "float64", "ros", (topic_key("topic", "/cobotsafe/delta"),),
    build=lambda oc, ctx: Float64Output(ctx.node, oc.topic), destination=lambda s: s["topic"],
    target="`topic`", message="`std_msgs/msg/Float64`", value="`data = δ`"))
register(OutputType(
    "override", "ros", (topic_key("topic", DEFAULT_OVERRIDE_TOPIC),),
    build=lambda oc, ctx: OverrideOutput(ctx.node, oc.topic), destination=lambda s: s["topic"],
    target="`topic` (CNR's controllers: `/speed_ovr`)", message="`std_msgs/msg/Int16`",
    value="`data = floor(100 δ)`"))
register(OutputType(
    "ur_rtde", "robot",
    (OutputKey("host", "127.0.0.1", text, "a host name or address"),
     OutputKey("port", 30004, lambda key, value: integer_in(key, value, minimum=1, maximum=65535),
               "an integer in [1, 65535]; ur_rtde connects to 30004 only")),
    build=_ur_rtde, destination=lambda s: f"{s['host']}:{s['port']}",
    target="the controller at `host`, port 30004", message="RTDE `speed_slider_fraction`", value="`δ`"))
register(OutputType(
    "csv", "file", (file_key("name", "delta.csv"),),
    build=lambda oc, ctx: CsvOutput(Path(ctx.folder) / oc.name, ctx.columns), destination=lambda s: s["name"],
    target="`<folder>/<name>`", message="CSV: `CSV_FIELDS`, `until`, `cycles`",
    value="a row a cycle (a fault span: one row)", in_every_folder=True))
register(OutputType(
    "bag", "file",
    (file_key("name", "delta_bag"), choice_key("storage", "mcap", ("mcap", "sqlite3")),
     choice_key("msgtype", "speed_scaling", ("speed_scaling", "float64")),
     topic_key("topic", "/cobotsafe/speed_scaling")),
    build=lambda oc, ctx: BagOutput(Path(ctx.folder) / oc.name, topic=oc.topic, msgtype=oc.msgtype,
                                    storage=oc.storage, distro=ctx.distro),
    destination=lambda s: s["name"],
    target="`<folder>/<name>`, a rosbag2 folder; `topic` in it",
    message="`control_msgs/msg/SpeedScalingFactor` (`msgtype = \"speed_scaling\"`) or `std_msgs/msg/Float64`",
    value="δ at each cycle's time (a fault span: at its first and last cycle)", in_every_folder=True))


def publish_all(outputs: Sequence[Output], out, until: Optional[float] = None,
                cycles: int = 1) -> List[Union[float, ValueError, OSError]]:
    """Publish ``out`` on every output; one output's error does not keep the others from publishing.

    Returns each output's value, or the exception it raised (the caller counts and reports them). One cycle
    is ``publish(out)``, so that an output given to LiveMonitor needs no more; a span passes until and cycles.
    """
    results: List[Union[float, ValueError, OSError]] = []
    for o in outputs:
        try:
            results.append(o.publish(out) if until is None else o.publish(out, until, cycles))
        except (ValueError, ConnectionError, OSError) as exc:
            results.append(exc)
    return results
