"""ROS 2 topics over Zenoh, compatible with rmw_zenoh, without a ROS installation.

The only module that imports ``zenoh`` (eclipse-zenoh) and ``zenoh_ros2_sdk``; nothing of either leaks out
of it. What it offers:

- :class:`Router`: a Zenoh router (zenoh-python in router mode) listening on ``tcp/127.0.0.1:<port>``,
  in this process; :class:`RouterProcess`: the same in a child process (``python -m
  cobotsafe.monitor.zenoh_io router --port N``), so a test can kill and restart it.
- :class:`RosNode`: one Zenoh session of this process, connected to a router, with ROS 2
  publishers and subscriptions on rmw_zenoh's key expressions
  ``<domain_id>/<topic>/<pkg>::msg::dds_::<Type>_/<type hash>`` and CDR payloads. The type hash is
  Jazzy's RIHS01 hash of the shipped definition (``distro="jazzy"``) or Humble's constant
  ``TypeHashNotSupported`` (``distro="humble"``; rmw_zenoh on Humble has no type hashes,
  ros2/rmw_zenoh#388).
- Decoded inputs: :meth:`RosNode.subscribe_cloud` (PointCloud2 -> points (N,3) [m], labels (N,)),
  :meth:`RosNode.subscribe_joint_state` (JointState -> names, position [rad], velocity [rad/s]),
  :meth:`RosNode.subscribe` (any shipped type -> a dict of its fields).

The SDK fetches message definitions from GitHub when it is not given them; every definition here
comes from the shipped ``msgs/`` tree, so nothing is fetched at run time. The SDK computes no hash
here either: we pass the hash (computed by the SDK's RIHS01 function over the shipped definitions
and their dependencies, which the SDK would otherwise look up on the network).

Received messages that cannot be used are counted, never dropped silently: ``RosNode.rejected``
maps ``(topic, reason)`` to a count (undecodable CDR, a callback's ValueError, ...).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import os
import re
import socket
import subprocess
import sys
import threading
import time
from collections import Counter
from dataclasses import MISSING, dataclass, fields as dataclass_fields, is_dataclass
from pathlib import Path
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

import zenoh

MSGS_DIR = Path(__file__).resolve().parent / "msgs"
DISTROS = ("jazzy", "humble")
HUMBLE_TYPE_HASH = "TypeHashNotSupported"  # rmw_zenoh on Humble (no type hashes there)
MODES = ("peer", "client")

_PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
               "uint32", "int64", "uint64", "string", "wstring"}
_TOKEN = re.compile(r"^([A-Za-z0-9_/]+?)(?:<=\d+)?(?:\[<?=?\d*\])?$")


# --------------------------------------------------------------------------- message definitions


def message_definitions() -> Dict[str, str]:
    """Every shipped definition: ``"pkg/msg/Type"`` -> its .msg text."""
    found = {f"{p.parts[-3]}/msg/{p.stem}": p.read_text() for p in sorted(MSGS_DIR.glob("*/msg/*.msg"))}
    if not found:
        raise FileNotFoundError(f"no message definitions under {MSGS_DIR} (the package is incomplete)")
    return found


def _direct_dependencies(type_name: str, text: str) -> List[str]:
    """Nested types a definition uses, as full names (``Header`` in sensor_msgs -> std_msgs/msg/Header...)."""
    package = type_name.split("/")[0]
    deps: List[str] = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.split()
        if len(parts) < 2 or "=" in line:  # constants are no dependency
            continue
        m = _TOKEN.match(parts[0])
        base = m.group(1) if m else parts[0]
        if base in _PRIMITIVES:
            continue
        if "/" in base:
            pkg, name = base.split("/")[0], base.split("/")[-1]
        else:
            pkg, name = package, base
        full = f"{pkg}/msg/{name}"
        if full not in deps:
            deps.append(full)
    return deps


def dependency_closure(type_name: str, definitions: Optional[Mapping[str, str]] = None) -> Dict[str, str]:
    """All (transitive) nested definitions of ``type_name``, dependencies first (ValueError if missing)."""
    definitions = message_definitions() if definitions is None else definitions
    ordered: Dict[str, str] = {}

    def visit(name: str, chain: Tuple[str, ...]) -> None:
        if name not in definitions:
            raise ValueError(f"message type {name!r} (needed by {' -> '.join(chain) or 'the caller'}) is not "
                             f"shipped: expected one of {sorted(definitions)}")
        for dep in _direct_dependencies(name, definitions[name]):
            if dep not in ordered:
                visit(dep, chain + (name,))
        ordered.setdefault(name, definitions[name])

    visit(type_name, ())
    ordered.pop(type_name)
    return ordered


def type_hash(type_name: str, distro: str = "jazzy") -> str:
    """The type-hash segment of rmw_zenoh's key expression for ``type_name`` on ``distro``."""
    if distro not in DISTROS:
        raise ValueError(f"distro is {distro!r}: expected one of {DISTROS}")
    if distro == "humble":
        return HUMBLE_TYPE_HASH
    from zenoh_ros2_sdk.utils import compute_type_hash_from_msg

    definitions = message_definitions()
    deps = dependency_closure(type_name, definitions)
    return compute_type_hash_from_msg(type_name, definitions[type_name], deps)


def dds_type_name(type_name: str) -> str:
    """``sensor_msgs/msg/PointCloud2`` -> ``sensor_msgs::msg::dds_::PointCloud2_`` (rmw_zenoh's type segment)."""
    from zenoh_ros2_sdk.utils import ros2_to_dds_type

    return ros2_to_dds_type(type_name)


def key_expression(topic: str, type_name: str, *, domain_id: int = 0, distro: str = "jazzy") -> str:
    """rmw_zenoh's data key expression of a topic: ``<domain>/<topic>/<dds type>/<hash>``."""
    from zenoh_ros2_sdk.keyexpr import topic_keyexpr

    return topic_keyexpr(domain_id, _topic(topic), dds_type_name(type_name), type_hash(type_name, distro))


def _topic(topic: str) -> str:
    if not isinstance(topic, str) or not re.fullmatch(r"/?[A-Za-z_~][A-Za-z0-9_/~]*", topic) or "//" in topic \
            or topic.endswith("/"):
        raise ValueError(f"topic is {topic!r}: expected a ROS 2 topic name such as '/camera/points'")
    return topic if topic.startswith("/") else "/" + topic


# --------------------------------------------------------------------------- endpoints and the router


def parse_endpoint(endpoint: str, where: str = "router") -> Tuple[str, int]:
    """``tcp/127.0.0.1:7447`` -> ("127.0.0.1", 7447); ValueError naming ``where`` otherwise."""
    m = re.fullmatch(r"tcp/([A-Za-z0-9_.\-]+|\[[0-9A-Fa-f:]+\]):(\d{1,5})", str(endpoint))
    if m is None or not 0 < int(m.group(2)) < 65536:
        raise ValueError(f"{where} is {endpoint!r}: expected a Zenoh TCP endpoint 'tcp/<host>:<port>' with "
                         f"1 <= port <= 65535, e.g. 'tcp/127.0.0.1:7447'")
    return m.group(1).strip("[]"), int(m.group(2))


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port free on ``host`` right now (for tests and benchmarks)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


def _router_config(host: str, port: int) -> "zenoh.Config":
    conf = zenoh.Config()
    conf.insert_json5("mode", '"router"')
    conf.insert_json5("listen/endpoints", json.dumps([f"tcp/{host}:{port}"]))
    # A cell's router is found by its address, never by multicast scouting on the plant network.
    conf.insert_json5("scouting/multicast/enabled", "false")
    return conf


class Router:
    """A Zenoh router in this process, listening on ``tcp/<host>:<port>`` until :meth:`close`.

    Bound to 127.0.0.1 by default; ValueError if the port is taken (the message names it).
    """

    def __init__(self, port: int = 7447, host: str = "127.0.0.1"):
        if not isinstance(port, int) or not 0 < port < 65536:
            raise ValueError(f"router port is {port!r}: expected an integer in [1, 65535]")
        self.host, self.port = host, port
        self.endpoint = f"tcp/{host}:{port}"
        try:
            self._session = zenoh.open(_router_config(host, port))
        except Exception as exc:  # zenoh raises ZError (a plain Exception) when it cannot listen
            raise ValueError(f"cannot start a Zenoh router on {self.endpoint}: {exc} (is the port taken?)") from exc

    def close(self) -> None:
        if self._session is not None:
            self._session.close()
            self._session = None

    def __enter__(self) -> "Router":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class RouterProcess:
    """A Zenoh router in a child process (so that it can be killed and restarted, as a real one fails)."""

    READY = "cobotsafe zenoh router listening on "

    def __init__(self, port: Optional[int] = None, host: str = "127.0.0.1", start: bool = True):
        self.host = host
        self.port = free_port(host) if port is None else port
        self.endpoint = f"tcp/{host}:{self.port}"
        self._proc: Optional[subprocess.Popen] = None
        if start:
            self.start()

    def start(self, timeout: float = 20.0) -> None:
        if self.running:
            return
        env = dict(os.environ)
        src = str(Path(__file__).resolve().parents[2])  # .../src, so the child imports this very package
        env["PYTHONPATH"] = src + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
        self._proc = subprocess.Popen(
            [sys.executable, "-m", "cobotsafe.monitor.zenoh_io", "router", "--port", str(self.port),
             "--host", self.host], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
        deadline = time.monotonic() + timeout
        line = ""
        while time.monotonic() < deadline:
            line = self._proc.stdout.readline()
            if line.startswith(self.READY) or self._proc.poll() is not None:
                break
        if not line.startswith(self.READY):
            err = self._proc.stderr.read() if self._proc.poll() is not None else ""
            self.stop()
            raise RuntimeError(f"Zenoh router on {self.endpoint} did not start within {timeout} s: {err.strip()}")

    @property
    def running(self) -> bool:
        return self._proc is not None and self._proc.poll() is None

    def stop(self) -> None:
        """Kill the router (SIGKILL: the way a crashed router disappears) and wait for it."""
        if self._proc is None:
            return
        if self._proc.poll() is None:
            self._proc.kill()
        self._proc.wait(timeout=10)
        for stream in (self._proc.stdout, self._proc.stderr):
            if stream is not None:
                stream.close()
        self._proc = None

    def restart(self) -> None:
        self.stop()
        self.start()

    def __enter__(self) -> "RouterProcess":
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


# --------------------------------------------------------------------------- decoded messages


@dataclass(frozen=True)
class Received:
    """A decoded message: its fields as plain Python (nested messages as dicts, arrays as NumPy)."""

    topic: str
    type_name: str
    fields: Dict[str, Any]
    receive_time: float  # [s] wall clock (time.time()) when the callback ran


def _data_fields(cls) -> List[str]:
    """A message class's data fields: the SDK's classes (rosbags') carry constants as fields with defaults."""
    return [f.name for f in dataclass_fields(cls) if f.default is MISSING and f.default_factory is MISSING]


def _plain(value):
    """A decoded message as plain Python: nested messages -> dicts, lists kept, arrays kept."""
    if is_dataclass(value):
        return {name: _plain(getattr(value, name)) for name in _data_fields(type(value))}
    if isinstance(value, list):
        return [_plain(v) for v in value]
    return value


def stamp_seconds(stamp: Mapping[str, int]) -> float:
    """builtin_interfaces/Time -> seconds [s]."""
    return float(stamp["sec"]) + 1e-9 * float(stamp["nanosec"])


def time_fields(seconds: float) -> Dict[str, int]:
    """Seconds [s] -> builtin_interfaces/Time fields (floor to the nanosecond, nanosec in [0, 1e9))."""
    if not np.isfinite(seconds):
        raise ValueError(f"stamp is {seconds}: expected a finite time [s]")
    ns = int(round(seconds * 1e9))
    sec, nanosec = divmod(ns, 1_000_000_000)
    if not -2**31 <= sec < 2**31:
        raise ValueError(f"stamp is {seconds} s: outside builtin_interfaces/Time's int32 seconds")
    return {"sec": sec, "nanosec": nanosec}


_POINTFIELD_DTYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}


def cloud_arrays(cloud: Mapping[str, Any], *, label_field: str = "label") -> Tuple[np.ndarray, np.ndarray]:
    """PointCloud2 fields (as :class:`Received` gives them) -> points (N,3) float64 [m], labels (N,) int64.

    One ``frombuffer`` with a structured dtype built from the message's PointField list (names,
    offsets, datatypes, point_step, byte order). ValueError naming the field if the layout is not
    one we can read: missing x/y/z/label, a non-float coordinate, a non-integer label, counts != 1,
    or a data length that disagrees with height * row_step.
    """
    height, width = int(cloud["height"]), int(cloud["width"])
    point_step, row_step = int(cloud["point_step"]), int(cloud["row_step"])
    data = np.asarray(cloud["data"], dtype=np.uint8)
    order = ">" if cloud["is_bigendian"] else "<"
    by_name = {f["name"]: f for f in cloud["fields"]}
    for name in ("x", "y", "z", label_field):
        if name not in by_name:
            raise ValueError(f"PointCloud2 field {name!r} is missing: the cloud has {sorted(by_name)}")
    names, formats, offsets = [], [], []
    for name in ("x", "y", "z", label_field):
        f = by_name[name]
        code = _POINTFIELD_DTYPES.get(int(f["datatype"]))
        if code is None or int(f["count"]) != 1:
            raise ValueError(f"PointCloud2 field {name!r} has datatype {f['datatype']} and count {f['count']}: "
                             f"expected a PointField datatype in 1..8 and count 1")
        if name != label_field and code[0] != "f":
            raise ValueError(f"PointCloud2 field {name!r} has datatype {f['datatype']}: expected FLOAT32 (7) or "
                             f"FLOAT64 (8) [m]")
        if name == label_field and code[0] == "f":
            raise ValueError(f"PointCloud2 field {name!r} has datatype {f['datatype']}: expected an integer "
                             f"region code (datatype 1..6)")
        names.append(name)
        formats.append(order + code)
        offsets.append(int(f["offset"]))
    dtype = np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": point_step})
    if point_step < dtype.itemsize or row_step < width * point_step or data.size != height * row_step:
        raise ValueError(f"PointCloud2 layout: {data.size} data bytes, height {height}, width {width}, point_step "
                         f"{point_step}, row_step {row_step}: expected height * row_step bytes with row_step >= "
                         f"width * point_step >= the fields' extent {dtype.itemsize}")
    if row_step == width * point_step:
        rec = np.frombuffer(data, dtype=dtype, count=height * width)
    else:  # padded rows: read each row's width points
        rows = data.reshape(height, row_step)[:, :width * point_step]
        rec = np.frombuffer(np.ascontiguousarray(rows), dtype=dtype, count=height * width)
    points = np.empty((rec.size, 3), dtype=np.float64)
    points[:, 0], points[:, 1], points[:, 2] = rec["x"], rec["y"], rec["z"]
    return points, rec[label_field].astype(np.int64)


def cloud_fields(stamp: float, points: np.ndarray, labels: np.ndarray, *, frame_id: str = "world",
                 label_field: str = "label") -> Dict[str, Any]:
    """points (N,3) [m] and labels (N,) -> PointCloud2 fields: x, y, z FLOAT32 and an INT32 label, 16 bytes a point."""
    points = np.asarray(points)
    labels = np.asarray(labels)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"points have shape {points.shape}: expected (N, 3) [m]")
    if labels.shape != (points.shape[0],):
        raise ValueError(f"labels have shape {labels.shape}: expected ({points.shape[0]},) (one per point)")
    rec = np.empty(points.shape[0], dtype=np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), (label_field, "<i4")]))
    rec["x"], rec["y"], rec["z"] = points[:, 0], points[:, 1], points[:, 2]
    rec[label_field] = labels
    n = int(points.shape[0])
    return {
        "header": {"stamp": time_fields(stamp), "frame_id": frame_id},
        "height": 1, "width": n,
        "fields": [{"name": name, "offset": 4 * i, "datatype": 7 if i < 3 else 5, "count": 1}
                   for i, name in enumerate(("x", "y", "z", label_field))],
        "is_bigendian": False, "point_step": 16, "row_step": 16 * n,
        "data": rec.view(np.uint8), "is_dense": bool(np.isfinite(points).all()),
    }


def joint_state_fields(stamp: float, names: Sequence[str], position, velocity, effort=()) -> Dict[str, Any]:
    """A JointState's fields: names, position [rad|m], velocity [rad/s|m/s], effort [N*m|N]."""
    return {"header": {"stamp": time_fields(stamp), "frame_id": ""}, "name": [str(n) for n in names],
            "position": np.asarray(position, dtype=np.float64), "velocity": np.asarray(velocity, dtype=np.float64),
            "effort": np.asarray(effort, dtype=np.float64)}


# --------------------------------------------------------------------------- the node


class _SdkErrorCounter(logging.Handler):
    """Counts the SDK's 'could not deserialize' errors per topic: the SDK logs them and drops the sample."""

    _PATTERN = re.compile(r"Error deserializing message on topic (\S+?):")

    def __init__(self, node: "RosNode"):
        super().__init__(level=logging.ERROR)
        self._node = node

    def emit(self, record: logging.LogRecord) -> None:
        m = self._PATTERN.search(record.getMessage())
        if m is not None:
            self._node._reject(m.group(1), "undecodable CDR payload")


@dataclass(frozen=True)
class Endpoint:
    """One publisher ('MP') or subscription ('MS') as its rmw_zenoh liveliness token announces it."""

    kind: str          # "MP" publisher, "MS" subscription
    node: str
    topic: str
    dds_type: str
    type_hash: str
    qos: str           # rmw_zenoh's compact QoS: reliability:durability:history,depth:deadline:lifespan:liveliness

    @classmethod
    def from_token(cls, key: str) -> Optional["Endpoint"]:
        # @ros2_lv/<domain>/<zid>/<node id>/<entity id>/<kind>/<enclave>/<ns>/<node>/<topic>/<type>/<hash>/<qos>
        parts = key.split("/")
        if len(parts) < 13 or parts[5] not in ("MP", "MS"):
            return None
        topic = "/" + parts[9].replace("%", "/").lstrip("/")
        return cls(parts[5], parts[8], topic, parts[10], parts[11], "/".join(parts[12:]))

    @property
    def durability(self) -> str:
        fields = self.qos.split(":")
        return "transient_local" if len(fields) > 1 and fields[1] == "1" else "volatile"


class Publisher:
    """A ROS 2 publisher of one shipped type on one topic (see :meth:`RosNode.publisher`)."""

    def __init__(self, node: "RosNode", topic: str, type_name: str, sdk_publisher):
        self._node = node
        self.topic = topic
        self.type_name = type_name
        self._pub = sdk_publisher
        self.key_expression: str = sdk_publisher.keyexpr
        self.published = 0

    def publish(self, **fields: Any) -> None:
        """Publish one message; nested messages are given as dicts (``header={"stamp": {...}, "frame_id": ...}``)."""
        values = self._node._build_fields(self.type_name, fields)
        self._pub.publish(**values)
        self.published += 1

    def close(self) -> None:
        self._pub.close()


class RosNode:
    """One Zenoh session of this process, connected to a router, speaking rmw_zenoh's ROS 2 protocol.

    ``router``: 'tcp/<host>:<port>'; ``mode``: 'peer' (rmw_zenoh's default: peers also link directly,
    so an established peer link survives a router restart) or 'client' (everything goes through the
    router); ``distro``: 'jazzy' (RIHS01 type hashes) or 'humble' (``TypeHashNotSupported``).

    The SDK keeps one session per process, so only one RosNode may be open at a time in a process.
    """

    _open_lock = threading.Lock()
    _open_node: Optional["RosNode"] = None

    def __init__(self, router: str = "tcp/127.0.0.1:7447", *, domain_id: int = 0, distro: str = "jazzy",
                 mode: str = "peer", node_name: str = "cobotsafe_monitor"):
        self.router_ip, self.router_port = parse_endpoint(router)
        self.router = router
        if not isinstance(domain_id, int) or not 0 <= domain_id <= 232:
            raise ValueError(f"domain_id is {domain_id!r}: expected an integer ROS domain id in [0, 232]")
        if distro not in DISTROS:
            raise ValueError(f"distro is {distro!r}: expected one of {DISTROS}")
        if mode not in MODES:
            raise ValueError(f"mode is {mode!r}: expected one of {MODES}")
        self.domain_id, self.distro, self.mode, self.node_name = domain_id, distro, mode, node_name
        self._definitions = message_definitions()
        self._hashes: Dict[str, str] = {}
        self._rejected: Counter = Counter()
        self._lock = threading.Lock()
        self._entities: List[Any] = []
        with RosNode._open_lock:
            if RosNode._open_node is not None:
                raise RuntimeError("a RosNode is already open in this process (the Zenoh ROS 2 SDK keeps one "
                                   "session per process): close it first")
            self._session = self._open_session()
            RosNode._open_node = self
        self._register_types()
        self._error_counter = _SdkErrorCounter(self)
        logging.getLogger("zenoh_ros2_sdk.subscriber").addHandler(self._error_counter)

    # -- session

    def _open_session(self):
        from zenoh_ros2_sdk.session import ZenohSession

        # The SDK configures its session from rmw_zenoh's default session config plus the
        # ZENOH_CONFIG_OVERRIDE variable (the same mechanism as rmw_zenoh): set it for the moment the
        # session opens, then restore the caller's environment.
        previous = os.environ.get("ZENOH_CONFIG_OVERRIDE")
        override = f'mode="{self.mode}"'
        os.environ["ZENOH_CONFIG_OVERRIDE"] = override if not previous else f"{previous};{override}"
        try:
            return ZenohSession.get_instance(self.router_ip, self.router_port)
        except Exception as exc:
            raise ConnectionError(f"cannot open a Zenoh {self.mode} session to router {self.router}: {exc} (is a "
                                  f"router running there? `cobotsafe monitor --start-router` starts one)") from exc
        finally:
            if previous is None:
                os.environ.pop("ZENOH_CONFIG_OVERRIDE", None)
            else:
                os.environ["ZENOH_CONFIG_OVERRIDE"] = previous

    def _register_types(self) -> None:
        # Dependencies first, so that every nested type is in the SDK's type store before its users.
        done: set = set()
        for name in self._definitions:
            for dep, text in list(dependency_closure(name, self._definitions).items()) + [
                    (name, self._definitions[name])]:
                if dep not in done:
                    self._session.register_message_type(text, dep)
                    done.add(dep)

    def type_hash(self, type_name: str) -> str:
        if type_name not in self._hashes:
            self._check_type(type_name)
            self._hashes[type_name] = type_hash(type_name, self.distro)
        return self._hashes[type_name]

    def _check_type(self, type_name: str) -> None:
        if type_name not in self._definitions:
            raise ValueError(f"message type is {type_name!r}: expected one of the shipped types "
                             f"{sorted(self._definitions)}")

    def _qos(self, durability: str, reliability: str, depth: int):
        from zenoh_ros2_sdk.qos import QosDurability, QosProfile, QosReliability

        if durability not in ("volatile", "transient_local"):
            raise ValueError(f"durability is {durability!r}: expected 'volatile' or 'transient_local'")
        if reliability not in ("reliable", "best_effort"):
            raise ValueError(f"reliability is {reliability!r}: expected 'reliable' or 'best_effort'")
        if not isinstance(depth, int) or depth < 1:
            raise ValueError(f"history depth is {depth!r}: expected an integer >= 1")
        return QosProfile(
            reliability=QosReliability.RELIABLE if reliability == "reliable" else QosReliability.BEST_EFFORT,
            durability=QosDurability.TRANSIENT_LOCAL if durability == "transient_local" else QosDurability.VOLATILE,
            history_depth=depth)

    # -- rejected inputs

    def _reject(self, topic: str, reason: str) -> None:
        with self._lock:
            self._rejected[(topic, reason)] += 1

    @property
    def rejected(self) -> Dict[Tuple[str, str], int]:
        """(topic, reason) -> number of received messages that could not be used."""
        with self._lock:
            return dict(self._rejected)

    # -- publishers

    def publisher(self, topic: str, type_name: str, *, durability: str = "volatile",
                  reliability: str = "reliable", depth: int = 1) -> Publisher:
        topic = _topic(topic)
        self._check_type(type_name)
        from zenoh_ros2_sdk import ROS2Publisher

        pub = ROS2Publisher(topic, type_name, msg_definition=self._definitions[type_name], node_name=self.node_name, domain_id=self.domain_id, router_ip=self.router_ip,
                            router_port=self.router_port, type_hash=self.type_hash(type_name),
                            qos=self._qos(durability, reliability, depth))
        wrapped = Publisher(self, topic, type_name, pub)
        self._entities.append(wrapped)
        return wrapped

    def _build_fields(self, type_name: str, values: Mapping[str, Any]) -> Dict[str, Any]:
        """Dict fields -> the SDK's message classes for nested types (ValueError naming a bad field)."""
        cls = self._session.store.types[type_name]
        names = _data_fields(cls)
        unknown = sorted(set(values) - set(names))
        missing = [n for n in names if n not in values]
        if unknown or missing:
            raise ValueError(f"{type_name} fields: unknown {unknown}, missing {missing}; expected exactly {names}")
        out: Dict[str, Any] = {}
        for name in names:
            value = values[name]
            nested = self._nested_type(type_name, name)
            if nested is not None and isinstance(value, Mapping):
                value = self._session.store.types[nested](**self._build_fields(nested, value))
            elif nested is not None and isinstance(value, list):
                value = [self._session.store.types[nested](**self._build_fields(nested, v))
                         if isinstance(v, Mapping) else v for v in value]
            out[name] = value
        return out

    def _nested_type(self, type_name: str, field: str) -> Optional[str]:
        package = type_name.split("/")[0]
        for line in self._definitions[type_name].splitlines():
            parts = line.split("#", 1)[0].split()
            if len(parts) >= 2 and parts[1] == field and "=" not in line.split("#", 1)[0]:
                base = _TOKEN.match(parts[0]).group(1)
                if base in _PRIMITIVES:
                    return None
                pkg, name = (base.split("/")[0], base.split("/")[-1]) if "/" in base else (package, base)
                return f"{pkg}/msg/{name}"
        return None

    # -- subscriptions

    def subscribe(self, topic: str, type_name: str, callback: Callable[[Received], None]) -> None:
        """Call ``callback(Received)`` for every message on ``topic`` (from a Zenoh thread).

        A ValueError raised by the callback counts the message as rejected with the error's text;
        any other exception is counted too (as 'callback error: <type>') and never reaches Zenoh.
        """
        topic = _topic(topic)
        self._check_type(type_name)

        def on_message(msg) -> None:
            try:
                callback(Received(topic, type_name, _plain(msg), time.time()))
            except ValueError as exc:
                self._reject(topic, str(exc))
            except Exception as exc:  # a bug in a callback must not kill the input thread silently
                self._reject(topic, f"callback error: {type(exc).__name__}: {exc}")

        self._subscribe_raw(topic, type_name, on_message)

    def _subscribe_raw(self, topic: str, type_name: str, on_message: Callable[[Any], None]) -> None:
        from zenoh_ros2_sdk import ROS2Subscriber

        sub = ROS2Subscriber(topic, type_name, on_message, msg_definition=self._definitions[type_name],
                             node_name=self.node_name, domain_id=self.domain_id, router_ip=self.router_ip,
                             router_port=self.router_port, type_hash=self.type_hash(type_name))
        self._entities.append(sub)

    def subscribe_cloud(self, topic: str, callback: Callable[..., None], *, label_field: str = "label") -> None:
        """PointCloud2 on ``topic`` -> ``callback(stamp [s], points (N,3) float64 [m], labels (N,) int64, frame_id)``.

        The cloud must have float x, y, z channels and an integer ``label_field`` channel; anything else
        counts as rejected (with the reason) and does not reach the callback.
        """
        def on_cloud(received: Received) -> None:
            f = received.fields
            points, labels = cloud_arrays(f, label_field=label_field)
            callback(stamp_seconds(f["header"]["stamp"]), points, labels, f["header"]["frame_id"])

        self.subscribe(topic, "sensor_msgs/msg/PointCloud2", on_cloud)

    def subscribe_joint_state(self, topic: str, callback: Callable[..., None]) -> None:
        """JointState on ``topic`` -> ``callback(stamp [s], names, position [rad|m], velocity [rad/s|m/s])``."""

        def on_joint_state(received: Received) -> None:
            f = received.fields
            position = np.asarray(f["position"], dtype=np.float64)
            velocity = np.asarray(f["velocity"], dtype=np.float64)
            callback(stamp_seconds(f["header"]["stamp"]), list(f["name"]), position, velocity)

        self.subscribe(topic, "sensor_msgs/msg/JointState", on_joint_state)

    # -- the ROS graph (what `ros2 topic info -v` shows under rmw_zenoh)

    def endpoints(self, topic: Optional[str] = None, timeout: float = 2.0) -> List["Endpoint"]:
        """Publishers and subscriptions the router knows of (rmw_zenoh liveliness tokens), optionally of one topic."""
        wanted = None if topic is None else _topic(topic)
        found: Dict[str, Endpoint] = {}  # by token: a token can be answered both locally and by the router
        for reply in self._session.liveliness.get(f"@ros2_lv/{self.domain_id}/**", timeout=timeout):
            if reply.ok is None:
                continue
            key = str(reply.ok.key_expr)
            ep = Endpoint.from_token(key)
            if ep is not None and (wanted is None or ep.topic == wanted):
                found[key] = ep
        return list(found.values())

    # -- lifetime

    def close(self) -> None:
        logging.getLogger("zenoh_ros2_sdk.subscriber").removeHandler(self._error_counter)
        for entity in reversed(self._entities):
            with contextlib.suppress(Exception):  # best effort: the session goes next anyway
                entity.close()
        self._entities.clear()
        with RosNode._open_lock:
            if self._session is not None:
                self._session.close()
                self._session = None
            if RosNode._open_node is self:
                RosNode._open_node = None

    def __enter__(self) -> "RosNode":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# --------------------------------------------------------------------------- command line (the router)


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m cobotsafe.monitor.zenoh_io",
                                     description="A Zenoh router for the monitor's ROS 2 topics (until killed).")
    sub = parser.add_subparsers(dest="command", required=True)
    r = sub.add_parser("router", help="run a Zenoh router on tcp/<host>:<port>")
    r.add_argument("--port", type=int, default=7447)
    r.add_argument("--host", default="127.0.0.1")
    args = parser.parse_args(argv)
    try:
        router = Router(args.port, args.host)
    except ValueError as exc:
        print(f"cobotsafe: {exc}", file=sys.stderr)
        return 2
    print(f"{RouterProcess.READY}{router.endpoint}", flush=True)
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass
    finally:
        router.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
