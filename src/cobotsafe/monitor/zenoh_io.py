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
- Decoded inputs: :meth:`RosNode.subscribe_cloud` (PointCloud2 -> points (N,3) [m], labels (N,), through
  cobotsafe.monitor.ros_msgs), :meth:`RosNode.subscribe_joint_state` (JointState -> names, position [rad],
  velocity [rad/s]), :meth:`RosNode.subscribe` (any shipped type -> a dict of its fields),
  :meth:`RosNode.subscribe_messages` (the decoded message object, as ros_msgs reads bag messages).
- QoS as rmw_zenoh maps it (congestion control BLOCK only for reliable keep_all; transient_local
  publishers are zenoh-ext AdvancedPublishers with a cache), with two SDK 0.1.8 defects worked around
  here (its congestion-control lookup, its late-joiner discovery of namespaced topics): docs/monitor-io.md §2.
- One ROS node a RosNode: one node liveliness token, every publisher and subscription an entity of it
  (the SDK alone declares a node per entity). Every sample carries rmw_zenoh's 33-byte attachment
  (sequence number, source time, publisher gid), which rmw_zenoh's subscriptions require.
- Zenoh shared memory (``shared_memory=True``; off by default, as in rmw_zenoh's shipped configs): the
  session, and a router started here, announce SHM support; payloads of at least SHM_MIN_BYTES are written
  into a buffer of this node's SHM pool and published from it (same bytes on the wire), so that a
  subscriber on this host maps them instead of receiving them through the router's TCP links.
- ``domain_id=None`` is ROS_DOMAIN_ID (else 0), as rcl and rmw_zenoh resolve it.

The SDK fetches message definitions from GitHub when it is not given them; every definition here
comes from the shipped ``msgs/`` tree, so nothing is fetched at run time. The SDK computes no hash
here either: we pass the hash (computed by the SDK's RIHS01 function over the shipped definitions
and their dependencies, which the SDK would otherwise look up on the network).

Received messages that cannot be used are counted, never dropped silently: ``RosNode.rejected``
maps ``(topic, reason)`` to a count ('undecodable' CDR, a layout the decoder refuses, a callback's
ValueError, ...) and ``RosNode.last_error`` keeps the latest message of each.
"""

from __future__ import annotations

import argparse
import contextlib
import json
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
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

import zenoh

from . import ros_msgs

MSGS_DIR = Path(__file__).resolve().parent / "msgs"
DISTROS = ("jazzy", "humble")
HUMBLE_TYPE_HASH = "TypeHashNotSupported"  # rmw_zenoh on Humble (no type hashes there)
MODES = ("peer", "client")
RECONNECT_INIT_PERIOD = 0.25  # [s] first retry after a lost router link
RECONNECT_MAX_PERIOD = 1.0    # [s] retries back off to at most this period
HEARTBEAT_PERIOD = 1.0  # [s] sample-miss heartbeat of reliable transient_local publishers (sporadic)
MAX_DOMAIN_ID = 232     # [-] the largest ROS domain id (ROS 2's DDS port mapping; rmw_zenoh keeps the range)
SHM_POOL_SIZE = 48 * 1024 * 1024  # [B] a node's shared-memory pool (rmw_zenoh's transport_optimization pool_size)
SHM_MIN_BYTES = 512     # [B] smaller payloads are sent as plain bytes (rmw_zenoh's message_size_threshold)
CDR_ENCODING = "application/cdr"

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
    from zenoh_ros2_sdk.utils import compute_type_hash_from_msg  # optional extra [monitor]

    definitions = message_definitions()
    deps = dependency_closure(type_name, definitions)
    return compute_type_hash_from_msg(type_name, definitions[type_name], deps)


def dds_type_name(type_name: str) -> str:
    """``sensor_msgs/msg/PointCloud2`` -> ``sensor_msgs::msg::dds_::PointCloud2_`` (rmw_zenoh's type segment)."""
    from zenoh_ros2_sdk.utils import ros2_to_dds_type  # optional extra [monitor]

    return ros2_to_dds_type(type_name)


def key_expression(topic: str, type_name: str, *, domain_id: int = 0, distro: str = "jazzy") -> str:
    """rmw_zenoh's data key expression of a topic: ``<domain>/<topic>/<dds type>/<hash>``."""
    from zenoh_ros2_sdk.keyexpr import topic_keyexpr  # optional extra [monitor]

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


def ros_domain_id(domain_id: Optional[int] = None) -> int:
    """The ROS domain: ``domain_id`` when given (a cell's ros.domain_id), else ROS_DOMAIN_ID, else 0 (as rcl
    resolves it for rmw_zenoh, whose key expressions and liveliness tokens start with it)."""
    given = domain_id
    where = "domain_id"
    if domain_id is None:
        given = os.environ.get("ROS_DOMAIN_ID", "").strip()
        if not given:
            return 0
        where = "ROS_DOMAIN_ID"
        domain_id = int(given) if re.fullmatch(r"\d+", given) else None
    if isinstance(domain_id, bool) or not isinstance(domain_id, int) or not 0 <= domain_id <= MAX_DOMAIN_ID:
        raise ValueError(f"{where} is {given!r}: expected an integer ROS domain id in [0, {MAX_DOMAIN_ID}]")
    return domain_id


def _shm_json(enabled: bool) -> str:
    if not isinstance(enabled, bool):
        raise ValueError(f"shared_memory is {enabled!r}: expected true or false")
    return "true" if enabled else "false"


def _router_config(listen: Sequence[str], shared_memory: bool) -> "zenoh.Config":
    conf = zenoh.Config()
    conf.insert_json5("mode", '"router"')
    conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
    # A cell's router is found by its address, never by multicast scouting on the plant network.
    conf.insert_json5("scouting/multicast/enabled", "false")
    # Shared memory reaches a subscriber only when the router in between supports it too (else the
    # publisher's session copies the buffer onto the TCP link).
    conf.insert_json5("transport/shared_memory/enabled", _shm_json(shared_memory))
    return conf


def listen_endpoints(endpoints: Sequence[str], where: str = "listen") -> Tuple[str, ...]:
    """Checked 'tcp/<host>:<port>' endpoints a router listens on (ValueError naming the index otherwise)."""
    if isinstance(endpoints, str) or not len(endpoints):
        raise ValueError(f"{where} is {endpoints!r}: expected a non-empty list of Zenoh TCP endpoints such as "
                         f"['tcp/127.0.0.1:7447'] or ['tcp/[::]:7447'] (all interfaces, as rmw_zenohd)")
    for i, ep in enumerate(endpoints):
        parse_endpoint(ep, f"{where}[{i}]")
    return tuple(endpoints)


class Router:
    """A Zenoh router in this process, listening on ``tcp/<host>:<port>`` until :meth:`close`.

    Bound to 127.0.0.1 by default; ``listen``: the endpoints to listen on instead (e.g. ``['tcp/[::]:7447']``,
    all interfaces, as rmw_zenohd); ``endpoint`` is the first. ``shared_memory``: announce Zenoh SHM support
    (needed between SHM-enabled sessions that link through this router). ValueError if a port is taken (the
    message names it).
    """

    def __init__(self, port: int = 7447, host: str = "127.0.0.1", *, listen: Optional[Sequence[str]] = None,
                 shared_memory: bool = False):
        if listen is None:
            if not isinstance(port, int) or not 0 < port < 65536:
                raise ValueError(f"router port is {port!r}: expected an integer in [1, 65535]")
            listen = (f"tcp/{host}:{port}",)
        self.listen = listen_endpoints(listen)
        self.host, self.port = parse_endpoint(self.listen[0])
        self.endpoint = self.listen[0]
        self.shared_memory = shared_memory
        try:
            self._session = zenoh.open(_router_config(self.listen, shared_memory))
        except Exception as exc:  # zenoh raises ZError (a plain Exception) when it cannot listen
            raise ValueError(f"cannot start a Zenoh router on {', '.join(self.listen)}: {exc} (is the port "
                             f"taken?)") from exc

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

    def __init__(self, port: Optional[int] = None, host: str = "127.0.0.1", start: bool = True, *,
                 shared_memory: bool = False):
        self.host = host
        self.port = free_port(host) if port is None else port
        self.endpoint = f"tcp/{host}:{self.port}"
        self.shared_memory = shared_memory
        _shm_json(shared_memory)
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
             "--host", self.host] + (["--shared-memory"] if self.shared_memory else []),
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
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


# --------------------------------------------------------------------------- the node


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


def decode_payload(store, payload, type_name: str):
    """A sample's CDR payload (zenoh.ZBytes) -> the decoded message (rosbags' class of ``type_name``).

    zenoh-python 1.10's ZBytes offers no buffer protocol, so ``to_bytes()`` (one copy, out of shared memory
    too) is the only way to its bytes; rosbags then decodes from a memoryview of them, so that array fields
    (a PointCloud2's data) are views into those bytes instead of a second copy (rosbags slices its input,
    which copies a bytes object but not a memoryview). Raises ValueError on a payload that is no valid CDR of
    the type.
    """
    from rosbags.serde import SerdeError  # the SDK's dependency

    raw = payload.to_bytes()
    if not raw:
        raise ValueError(f"empty payload: expected a CDR {type_name}")
    try:
        return store.deserialize_cdr(memoryview(raw), type_name)
    except SerdeError as exc:   # not a ValueError
        raise ValueError(str(exc)) from exc


def _sdk_subscriber_class():
    """The SDK's subscriber with its late-joiner discovery fixed for namespaced topics, and its decoding ours.

    For a transient_local subscription the SDK looks for the topic's publishers through their liveliness
    tokens, then queries their caches. zenoh-ros2-sdk 0.1.8 writes the topic into that liveliness pattern
    with only its first '/' mangled ('%jtc/speed_scaling_input' instead of rmw_zenoh's
    '%jtc%speed_scaling_input'), so it finds no publisher of a namespaced topic; this subclass builds the
    pattern with every '/' mangled, as the tokens are written. Samples (live ones and cache replies) are
    decoded by :func:`decode_payload` (no copy of array fields); one that does not decode is passed to
    ``on_undecodable(text)`` (the node counts it) instead of the SDK's log line. ``on_sample(in_shm)`` is told
    of every sample, and whether it arrived in shared memory.
    """
    global _FixedSubscriber
    if _FixedSubscriber is None:
        from zenoh_ros2_sdk import ROS2Subscriber  # optional extra [monitor]
        from zenoh_ros2_sdk.utils import mangle_name  # optional extra [monitor]

        class FixedSubscriber(ROS2Subscriber):
            def __init__(self, *args, on_undecodable: Callable[[str], None], on_sample: Callable[[bool], None],
                         **kwargs):
                # set before the SDK declares the subscriber: samples may come at once
                self.on_undecodable, self.on_sample = on_undecodable, on_sample
                super().__init__(*args, **kwargs)

            def _process_sample(self, sample):
                self.on_sample(sample.payload.as_shm() is not None)
                try:
                    msg = decode_payload(self.session_mgr.store, sample.payload, self.msg_type)
                except ValueError as exc:
                    self.on_undecodable(f"{type(exc).__name__}: {exc}")
                    return
                self.callback(msg)

            def _discover_publishers(self):
                pattern = (f"@ros2_lv/{self.domain_id}/*/*/*/MP/*/*/*/{mangle_name(self.topic)}/"
                           f"{self.dds_type_name}/{self.type_hash}/*")
                found = set()
                for reply in self.session_mgr.liveliness.get(pattern, timeout=2.0):
                    if reply.ok is not None:
                        found.add(str(reply.ok.key_expr).split("/")[2])  # the publisher's Zenoh id
                return list(found)

        _FixedSubscriber = FixedSubscriber
    return _FixedSubscriber


_FixedSubscriber = None


class Publisher:
    """A ROS 2 publisher of one shipped type on one topic (see :meth:`RosNode.publisher`).

    Every publish goes through :meth:`publish_cdr`: one put with rmw_zenoh's attachment, from a shared-memory
    buffer when the node has shared memory and the payload is large enough. ``published``: samples sent;
    ``shm_published``: of those, sent from shared memory; ``shm_fallbacks``: large ones sent as bytes because
    the node's pool was full (the subscribers still hold its buffers).
    """

    def __init__(self, node: "RosNode", topic: str, type_name: str, sdk_publisher):
        self._node = node
        self.topic = topic
        self.type_name = type_name
        self._pub = sdk_publisher
        self.key_expression: str = sdk_publisher.keyexpr
        self.gid: bytes = sdk_publisher.publisher_gid
        self.published = 0
        self.shm_published = 0
        self.shm_fallbacks = 0

    def publish(self, **fields: Any) -> None:
        """Publish one message; nested messages are given as dicts (``header={"stamp": {...}, "frame_id": ...}``)."""
        values = self._node._build_fields(self.type_name, fields)
        raw = self._node._session.store.serialize_cdr(self._pub.msg_class(**values), self.type_name)
        # rosbags returns a memoryview of a bytearray: hand over the bytearray itself (no copy to bytes)
        self.publish_cdr(raw.obj if isinstance(raw.obj, bytearray) and raw.nbytes == len(raw.obj) else bytes(raw))

    def publish_cdr(self, *parts: Union[bytes, bytearray, memoryview]) -> None:
        """Publish one message given as its CDR payload (encapsulation header included), in consecutive parts:
        they are written one after the other into the node's shared-memory buffer (or joined), so that a large
        array (a PointCloud2's data as bytes, see ros_msgs.cloud_cdr_parts) is copied once, into the sample."""
        size = sum(len(part) for part in parts)
        payload = None
        if self._node.shared_memory and size >= SHM_MIN_BYTES:
            buffer = self._node._shm_buffer(size)
            if buffer is None:
                self.shm_fallbacks += 1
            else:
                at = 0
                for part in parts:
                    # zenoh-python 1.10's ZShmMut takes bytes or bytearray only (no buffer protocol): another
                    # bytes-like part (a memoryview) is copied to bytes first
                    buffer[at:at + len(part)] = part if isinstance(part, (bytes, bytearray)) else bytes(part)
                    at += len(part)
                payload = zenoh.ZBytes(buffer)
                self.shm_published += 1
        if payload is None:   # ZBytes takes bytes or bytearray: anything else is joined into bytes
            one = len(parts) == 1 and isinstance(parts[0], (bytes, bytearray))
            payload = parts[0] if one else b"".join(parts)
        pub = self._pub
        # rmw_zenoh's attachment (sequence number, source timestamp [ns], gid): its subscriptions drop a sample
        # without one, so no path publishes without it
        attachment = pub._create_attachment(pub.sequence_number, time.time_ns())
        pub.pub.put(payload, encoding=zenoh.Encoding(CDR_ENCODING), attachment=attachment)
        pub.sequence_number += 1
        self.published += 1

    @property
    def congestion_control(self) -> str:
        """'block' or 'drop': what a congested link does with this publisher's samples."""
        return "block" if self._pub.pub.congestion_control == zenoh.CongestionControl.BLOCK else "drop"

    def publish_message(self, message: Any) -> None:
        """Publish a message object of this type (e.g. one built by cobotsafe.monitor.ros_msgs)."""
        self.publish(**_plain(message))

    def close(self) -> None:
        self._pub.close()


class RosNode:
    """One Zenoh session of this process, connected to a router, speaking rmw_zenoh's ROS 2 protocol.

    ``router``: 'tcp/<host>:<port>'; ``mode``: 'peer' (rmw_zenoh's default: peers also link directly,
    so an established peer link survives a router restart) or 'client' (everything goes through the
    router); ``distro``: 'jazzy' (RIHS01 type hashes) or 'humble' (``TypeHashNotSupported``);
    ``domain_id``: the ROS domain (None: ROS_DOMAIN_ID, else 0); ``node_name``: the one ROS node this
    session is in the graph; ``shared_memory``: Zenoh SHM (module docstring; rmw_zenoh's default is off).

    The SDK keeps one session per process, so only one RosNode may be open at a time in a process.
    """

    _open_lock = threading.Lock()
    _open_node: Optional["RosNode"] = None

    def __init__(self, router: str = "tcp/127.0.0.1:7447", *, domain_id: Optional[int] = None,
                 distro: str = "jazzy", mode: str = "peer", node_name: str = "cobotsafe_monitor",
                 shared_memory: bool = False):
        self.router_ip, self.router_port = parse_endpoint(router)
        self.router = router
        domain_id = ros_domain_id(domain_id)
        _shm_json(shared_memory)
        if not isinstance(node_name, str) or not re.fullmatch(r"[A-Za-z][A-Za-z0-9_]*", node_name):
            raise ValueError(f"node_name is {node_name!r}: expected a ROS node name (a letter, then letters, "
                             f"digits or '_')")
        if distro not in DISTROS:
            raise ValueError(f"distro is {distro!r}: expected one of {DISTROS}")
        if mode not in MODES:
            raise ValueError(f"mode is {mode!r}: expected one of {MODES}")
        self.domain_id, self.distro, self.mode, self.node_name = domain_id, distro, mode, node_name
        self.shared_memory = shared_memory
        self._shm_provider = None
        self._definitions = message_definitions()
        self._hashes: Dict[str, str] = {}
        self._rejected: Counter = Counter()
        self._received: Counter = Counter()
        self._shm_received: Counter = Counter()
        self.last_error: Dict[Tuple[str, str], str] = {}
        self._lock = threading.Lock()
        self._entities: List[Any] = []
        with RosNode._open_lock:
            if RosNode._open_node is not None:
                raise RuntimeError("a RosNode is already open in this process (the Zenoh ROS 2 SDK keeps one "
                                   "session per process): close it first")
            self._session = self._open_session()
            RosNode._open_node = self
        self._register_types()
        self._declare_node()

    # -- session

    def _open_session(self):
        from zenoh_ros2_sdk.session import ZenohSession  # optional extra [monitor]

        # The SDK configures its session from rmw_zenoh's default session config plus the
        # ZENOH_CONFIG_OVERRIDE variable (the same mechanism as rmw_zenoh): set it for the moment the
        # session opens, then restore the caller's environment.
        previous = os.environ.get("ZENOH_CONFIG_OVERRIDE")
        # Reconnect to a lost router within RECONNECT_MAX_PERIOD (rmw_zenoh's default backs off to 4 s).
        override = (f'mode="{self.mode}";connect/retry={{period_init_ms:{int(RECONNECT_INIT_PERIOD * 1000)},'
                    f'period_max_ms:{int(RECONNECT_MAX_PERIOD * 1000)},period_increase_factor:2}};'
                    f'transport/shared_memory/enabled={_shm_json(self.shared_memory)}')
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

    def _declare_node(self) -> None:
        """This session's one ROS node: its id taken from the entity counter (rmw_zenoh numbers a context's nodes
        and entities from one counter), every entity the SDK creates put in it, one NN liveliness token."""
        from zenoh_ros2_sdk.entity import NodeEntity  # optional extra [monitor]
        from zenoh_ros2_sdk.keyexpr import node_liveliness_keyexpr  # optional extra [monitor]

        session = self._session
        self.node_id = session.get_next_entity_id()
        session.get_next_node_id = lambda: self.node_id   # the SDK asks for a node per entity: always this one
        node = NodeEntity(domain_id=self.domain_id, session_id=session.session_id, node_id=self.node_id,
                          node_name=self.node_name)
        self.node_token_key = node_liveliness_keyexpr(node)
        self._node_token = session.liveliness.declare_token(self.node_token_key)

    def _adopt(self, entity):
        """An SDK entity joins this node: its own node token (one per entity in the SDK) is withdrawn."""
        entity.node_token.undeclare()
        entity.node_token = None
        self._entities.append(entity)
        return entity

    def _shm_buffer(self, size: int):
        """A buffer of ``size`` bytes [B] from this node's SHM pool (created on first use), or None when the pool
        is full even after reclaiming the buffers that subscribers have released."""
        from zenoh import shm  # the wheel's shared-memory module (the [monitor] extra's eclipse-zenoh has it)

        if self._shm_provider is None:
            self._shm_provider = shm.ShmProvider.default_backend(SHM_POOL_SIZE)
        try:
            return self._shm_provider.alloc(size, shm.GarbageCollect())
        except Exception:  # ZError 'out of memory': every chunk is still held by a subscriber
            return None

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

    def _qos(self, durability: str, reliability: str, history: str, depth: int):
        # optional extra [monitor]
        from zenoh_ros2_sdk.qos import QosDurability, QosHistoryKind, QosProfile, QosReliability

        if durability not in ("volatile", "transient_local"):
            raise ValueError(f"durability is {durability!r}: expected 'volatile' or 'transient_local'")
        if reliability not in ("reliable", "best_effort"):
            raise ValueError(f"reliability is {reliability!r}: expected 'reliable' or 'best_effort'")
        if history not in ("keep_last", "keep_all"):
            raise ValueError(f"history is {history!r}: expected 'keep_last' or 'keep_all'")
        if not isinstance(depth, int) or depth < 1:
            raise ValueError(f"history depth is {depth!r}: expected an integer >= 1")
        return QosProfile(
            reliability=QosReliability.RELIABLE if reliability == "reliable" else QosReliability.BEST_EFFORT,
            durability=QosDurability.TRANSIENT_LOCAL if durability == "transient_local" else QosDurability.VOLATILE,
            history_kind=QosHistoryKind.KEEP_ALL if history == "keep_all" else QosHistoryKind.KEEP_LAST,
            history_depth=depth)

    # -- rejected inputs

    def _reject(self, topic: str, reason: str, detail: str = "") -> None:
        with self._lock:
            self._rejected[(topic, reason)] += 1
            self.last_error[(topic, reason)] = detail or reason

    def _count(self, topic: str, in_shm: bool) -> None:
        with self._lock:
            self._received[topic] += 1
            if in_shm:
                self._shm_received[topic] += 1

    @property
    def received(self) -> Dict[str, int]:
        """topic -> samples received (decodable or not)."""
        with self._lock:
            return dict(self._received)

    @property
    def shm_received(self) -> Dict[str, int]:
        """topic -> samples that arrived in shared memory (0 with SHM on: the router or the publisher has it off)."""
        with self._lock:
            return dict(self._shm_received)

    @property
    def rejected(self) -> Dict[Tuple[str, str], int]:
        """(topic, reason) -> number of received messages that could not be used."""
        with self._lock:
            return dict(self._rejected)

    # -- publishers

    def publisher(self, topic: str, type_name: str, *, durability: str = "volatile",
                  reliability: str = "reliable", history: str = "keep_last", depth: int = 1) -> Publisher:
        """A publisher of a shipped type on ``topic``; QoS as rmw_zenoh maps it.

        Zenoh congestion control as rmw_zenoh sets it: BLOCK for reliable keep_all publishers (no sample
        is dropped; a slow link slows the publisher down), DROP otherwise (a congested link drops the
        oldest samples, like a keep_last queue). Samples are sent at once (express, no batching).
        """
        topic = _topic(topic)
        self._check_type(type_name)
        from zenoh_ros2_sdk import ROS2Publisher  # optional extra [monitor]

        pub = ROS2Publisher(topic, type_name, msg_definition=self._definitions[type_name], node_name=self.node_name,
                            domain_id=self.domain_id, router_ip=self.router_ip, router_port=self.router_port,
                            type_hash=self.type_hash(type_name),
                            qos=self._qos(durability, reliability, history, depth))
        # zenoh-ros2-sdk 0.1.8 looks for zenoh.qos.CongestionControl, which zenoh-python 1.x does not have,
        # so every SDK publisher gets zenoh's default (DROP) whatever its QoS: declare the data publisher
        # again on the same key expression with rmw_zenoh's mapping (the liveliness tokens stay the SDK's).
        # As rmw_zenoh does, a transient_local publisher is a zenoh-ext AdvancedPublisher with a cache of
        # `depth` samples and publisher detection (late transient_local subscriptions query the cache),
        # plus sample-miss heartbeats when it is reliable.
        block = reliability == "reliable" and history == "keep_all"
        options = dict(
            congestion_control=zenoh.CongestionControl.BLOCK if block else zenoh.CongestionControl.DROP,
            reliability=zenoh.Reliability.RELIABLE if reliability == "reliable" else zenoh.Reliability.BEST_EFFORT,
            express=True)
        pub.pub.undeclare()
        if durability == "transient_local":
            from zenoh import ext as zenoh_ext  # optional extra [monitor]

            if reliability == "reliable":
                options["sample_miss_detection"] = zenoh_ext.MissDetectionConfig(
                    sporadic_heartbeat=HEARTBEAT_PERIOD)
            pub.pub = zenoh_ext.declare_advanced_publisher(
                self._session.session, pub.keyexpr, cache=zenoh_ext.CacheConfig(depth), publisher_detection=True,
                **options)
        else:
            pub.pub = self._session.session.declare_publisher(pub.keyexpr, **options)
        pub._put_extra_kwargs = {}
        wrapped = Publisher(self, topic, type_name, pub)
        self._adopt(pub)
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

    def subscribe(self, topic: str, type_name: str, callback: Callable[[Received], None], *,
                  durability: str = "volatile") -> None:
        """Call ``callback(Received)`` for every message on ``topic`` (from a Zenoh thread).

        A ValueError raised by the callback counts the message as rejected (reason: the error's
        ``reason`` attribute if it has one, else its text); any other exception is counted too (as
        'callback error') and never reaches Zenoh. :attr:`last_error` keeps the latest text per key.
        """
        self._subscribe_message(topic, type_name,
                                lambda msg: callback(Received(topic, type_name, _plain(msg), time.time())),
                                durability=durability)

    def _subscribe_message(self, topic: str, type_name: str, on_message: Callable[[Any], None], *,
                           durability: str = "volatile") -> None:
        topic = _topic(topic)
        self._check_type(type_name)
        def guarded(msg) -> None:
            try:
                on_message(msg)
            except ValueError as exc:
                self._reject(topic, getattr(exc, "reason", None) or str(exc), str(exc))
            except Exception as exc:  # a bug in a callback must not kill the input thread silently
                self._reject(topic, "callback error", f"{type(exc).__name__}: {exc}")

        # transient_local: the SDK queries the publishers' caches for their history when it subscribes
        sub = _sdk_subscriber_class()(topic, type_name, guarded, msg_definition=self._definitions[type_name],
                                      node_name=self.node_name, domain_id=self.domain_id, router_ip=self.router_ip,
                                      router_port=self.router_port, type_hash=self.type_hash(type_name),
                                      qos=self._qos(durability, "reliable", "keep_last", 10),
                                      on_undecodable=lambda text: self._reject(topic, "undecodable", text),
                                      on_sample=lambda in_shm: self._count(topic, in_shm))
        self._adopt(sub)

    def subscribe_messages(self, topic: str, type_name: str, callback: Callable[[Any, float], None]) -> None:
        """``callback(message, receive_time [s])`` for every message: the decoded message object, its ROS fields
        as attributes (``msg.header.stamp.sec``, ``msg.data``), which is how cobotsafe.monitor.ros_msgs reads
        messages from bags too. Errors raised by the callback are counted as for :meth:`subscribe`."""
        self._subscribe_message(topic, type_name, lambda msg: callback(msg, time.time()))

    def subscribe_cloud(self, topic: str, callback: Callable[..., None], *, label_field: str = "label") -> None:
        """PointCloud2 on ``topic`` -> ``callback(stamp [s], points (N,3) [m], labels (N,), frame_id, receive_time [s])``.

        points and labels are views into the received message (cobotsafe.monitor.ros_msgs.cloud_arrays:
        one frombuffer with the dtype the message's fields describe). A cloud without float x, y, z or
        the label field is counted as rejected (reason 'fields', 'size') and does not reach the callback.
        """
        def on_cloud(msg) -> None:
            received = time.time()
            points, labels = ros_msgs.cloud_arrays(msg, label_field)
            callback(ros_msgs.stamp_seconds(msg.header), points, labels, msg.header.frame_id, received)

        self._subscribe_message(topic, "sensor_msgs/msg/PointCloud2", on_cloud)

    def subscribe_joint_state(self, topic: str, callback: Callable[..., None]) -> None:
        """JointState on ``topic`` -> ``callback(stamp [s], names, position [rad|m], velocity [rad/s|m/s], receive_time [s])``."""
        def on_joint_state(msg) -> None:
            received = time.time()
            callback(ros_msgs.stamp_seconds(msg.header), tuple(msg.name), np.asarray(msg.position, dtype=np.float64),
                     np.asarray(msg.velocity, dtype=np.float64), received)

        self._subscribe_message(topic, "sensor_msgs/msg/JointState", on_joint_state)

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
        for entity in reversed(self._entities):
            with contextlib.suppress(Exception):  # best effort: the session goes next anyway
                entity.close()
        self._entities.clear()
        if getattr(self, "_node_token", None) is not None:
            with contextlib.suppress(Exception):
                self._node_token.undeclare()
            self._node_token = None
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
    r.add_argument("--shared-memory", action="store_true", help="announce Zenoh shared-memory support")
    args = parser.parse_args(argv)
    try:
        router = Router(args.port, args.host, shared_memory=args.shared_memory)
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
