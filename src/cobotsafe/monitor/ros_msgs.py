"""ROS 2 messages <-> NumPy, through rosbags' typestores (the one module that knows rosbags' message types).

    store = typestore("jazzy")                          # or "humble"; control_msgs/SpeedScalingFactor registered
    points, labels = cloud_arrays(msg, "label")         # sensor_msgs/PointCloud2: zero-copy views, one frombuffer
    mapper = JointStateMapper(robot.joint_names, ignore=cfg.inputs.ignore_joints)
    q = mapper.positions(msg); dq = mapper.velocities(msg)   # in the robot's joint order

PointCloud2: x, y, z (FLOAT32 or FLOAT64, count 1) and the label field (INT8/UINT8/INT16/UINT16/INT32/UINT32/
FLOAT32/FLOAT64) are read from the message's own `fields` (offsets, datatypes), `point_step`, `row_step` and
`is_bigendian`: one structured dtype, one np.frombuffer over `data`, no copy (the monitor converts to float64
once, into its own buffer). A field missing or malformed raises MessageError naming it.

JointState: names are mapped to the robot's joint order by name (not by position). A robot joint missing from
the message raises MessageError naming it; a name that is neither a robot joint nor listed in `ignore`
(inputs.ignore_joints) raises too, so that a renamed or misconfigured joint is never passed over unnoticed.
"""

from __future__ import annotations

from functools import lru_cache
from importlib import resources
from typing import Iterable, Optional, Sequence, Tuple

import numpy as np

POINT_CLOUD2 = "sensor_msgs/msg/PointCloud2"
POINT_FIELD = "sensor_msgs/msg/PointField"
JOINT_STATE = "sensor_msgs/msg/JointState"
FLOAT64 = "std_msgs/msg/Float64"
INT64 = "std_msgs/msg/Int64"
SPEED_SCALING_FACTOR = "control_msgs/msg/SpeedScalingFactor"
# control_msgs/msg/SpeedScalingFactor.msg (ros2_control's control_msgs, Jazzy and Humble backports): the
# joint_trajectory_controller's speed scaling input. Registered from its .msg text (rosbags ships no control_msgs).
SPEED_SCALING_FACTOR_MSG = "float64 factor\n"

# sensor_msgs/PointField datatypes -> NumPy kinds
_DATATYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}
_DATATYPE_CODE = {np.dtype(v).newbyteorder("<"): k for k, v in _DATATYPES.items()}


class MessageError(ValueError):
    """A message the monitor cannot use; `reason` is a short token for the rejection counts."""

    def __init__(self, reason: str, message: str):
        super().__init__(message)
        self.reason = reason


def _shipped_msg(msgtype: str, fallback: str) -> str:
    """The .msg text shipped in cobotsafe/monitor/msgs/<pkg>/msg/<Name>.msg (the live adapters' copy), else
    `fallback` (the same fields: the type hash depends on the fields only, not on comments)."""
    path = resources.files("cobotsafe.monitor").joinpath(f"msgs/{msgtype}.msg")
    try:
        return path.read_text(encoding="utf-8")
    except (FileNotFoundError, OSError):
        return fallback


@lru_cache(maxsize=None)
def typestore(distro: str = "jazzy"):
    """rosbags' typestore for the ROS 2 distribution ("jazzy" or "humble"), control_msgs/SpeedScalingFactor added."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore  # optional extra [monitor]

    stores = {"jazzy": Stores.ROS2_JAZZY, "humble": Stores.ROS2_HUMBLE}
    if distro not in stores:
        raise ValueError(f"distro = {distro!r}: expected one of {', '.join(map(repr, stores))}")
    store = get_typestore(stores[distro])
    store.register(get_types_from_msg(_shipped_msg(SPEED_SCALING_FACTOR, SPEED_SCALING_FACTOR_MSG), SPEED_SCALING_FACTOR))
    return store


# ---------------------------------------------------------------------------------------------
# Time
# ---------------------------------------------------------------------------------------------
def stamp_seconds(header) -> float:
    """[s] header.stamp as seconds (MessageError "stamp" for a nanosec outside 0 .. 999999999)."""
    return stamp_ns(header) * 1e-9   # as ns * 1e-9, like the bag's log times


def stamp_ns(header) -> int:
    """[ns] header.stamp; builtin_interfaces/Time keeps nanosec in [0, 1e9): one past it is a malformed stamp,
    not extra seconds."""
    st = header.stamp
    ns = int(st.nanosec)
    if not 0 <= ns < 1_000_000_000:
        raise MessageError("stamp", f"header.stamp.nanosec = {ns}: expected 0 .. 999999999 (builtin_interfaces/Time)")
    return int(st.sec) * 1_000_000_000 + ns


def time_msg(store, t_ns: int):
    """builtin_interfaces/Time for t_ns [ns] >= 0."""
    if t_ns < 0:
        raise ValueError(f"time = {t_ns} ns: expected >= 0 (ROS time starts at the epoch)")
    return store.types["builtin_interfaces/msg/Time"](sec=int(t_ns // 1_000_000_000), nanosec=int(t_ns % 1_000_000_000))


def header_msg(store, t_ns: int, frame_id: str):
    return store.types["std_msgs/msg/Header"](stamp=time_msg(store, t_ns), frame_id=frame_id)


def seconds_to_ns(t: float) -> int:
    return int(round(t * 1e9))


# ---------------------------------------------------------------------------------------------
# PointCloud2
# ---------------------------------------------------------------------------------------------
def cloud_dtype(fields, point_step: int, is_bigendian: bool, label_field: str) -> np.dtype:
    """The structured dtype of one point: x, y, z and the label field at their offsets, itemsize point_step."""
    fields = list(fields)
    by_name = {}
    for i, f in enumerate(fields):
        by_name.setdefault(f.name, []).append(i)
    endian = ">" if is_bigendian else "<"
    names, formats, offsets, sizes = [], [], [], []
    for name in ("x", "y", "z", label_field):
        where = by_name.get(name)
        if where is None:
            raise MessageError("fields", f"PointCloud2 has no field {name!r}: it has "
                                         f"{', '.join(repr(x.name) for x in fields) or 'no fields'}")
        if len(where) > 1:   # which one the sensor meant is unknowable (PCL's readers take the first)
            raise MessageError("fields", f"PointCloud2 has {len(where)} fields named {name!r} (fields "
                                         f"{', '.join(map(str, where[:-1]))} and {where[-1]}): expected one")
        f = fields[where[0]]
        if f.datatype not in _DATATYPES:
            raise MessageError("fields", f"PointCloud2 field {name!r} has datatype {f.datatype}: expected 1..8 "
                                         f"(sensor_msgs/PointField)")
        if f.count != 1:
            raise MessageError("fields", f"PointCloud2 field {name!r} has count {f.count}: expected 1")
        kind = _DATATYPES[f.datatype]
        if name != label_field and kind not in ("f4", "f8"):
            raise MessageError("fields", f"PointCloud2 field {name!r} has datatype {f.datatype} ({kind}): expected "
                                         f"FLOAT32 (7) or FLOAT64 (8)")
        size = np.dtype(kind).itemsize
        if f.offset < 0 or f.offset + size > point_step:
            raise MessageError("fields", f"PointCloud2 field {name!r} at offset {f.offset} ({size} bytes) does not fit "
                                         f"in point_step = {point_step}")
        names.append(name)
        formats.append(endian + kind)
        offsets.append(f.offset)
        sizes.append(size)
    if len(set(names)) != 4:
        raise MessageError("fields", f"label field {label_field!r} is one of x, y, z")
    spans = sorted(zip(offsets, sizes, names))
    for (a, na, an), (b, nb, bn) in zip(spans, spans[1:]):
        if b < a + na:       # e.g. the label read from z's bytes
            raise MessageError("fields", f"PointCloud2 fields {an!r} (bytes {a}..{a + na - 1}) and {bn!r} (bytes "
                                         f"{b}..{b + nb - 1}) overlap: expected disjoint fields")
    return np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": point_step})


def cloud_arrays(msg, label_field: str = "label") -> Tuple[np.ndarray, np.ndarray]:
    """(points (N, 3) [m], labels (N,)) of a sensor_msgs/PointCloud2, as views into msg.data where the layout
    allows (x, y, z equally spaced: one strided view), N = width x height. Raises MessageError on a layout
    that does not match the data."""
    width, height, step, row_step = int(msg.width), int(msg.height), int(msg.point_step), int(msg.row_step)
    n = width * height
    data = msg.data
    if step <= 0 and n > 0:
        raise MessageError("size", f"PointCloud2 point_step = {step}: expected > 0")
    if row_step < width * step:
        raise MessageError("size", f"PointCloud2 row_step = {row_step} < width x point_step = {width * step}")
    if len(data) != row_step * height:
        raise MessageError("size", f"PointCloud2 data has {len(data)} bytes: expected row_step x height = "
                                   f"{row_step} x {height} = {row_step * height}")
    dt = cloud_dtype(msg.fields, step, bool(msg.is_bigendian), label_field)
    if row_step != width * step:   # padded rows: drop the padding (one copy; organised clouds rarely pad)
        raw = np.frombuffer(data, dtype=np.uint8).reshape(height, row_step)[:, : width * step]
        data = np.ascontiguousarray(raw).reshape(-1)
    arr = np.frombuffer(data, dtype=dt, count=n)
    x = arr["x"]
    fx, fy, fz = dt.fields["x"], dt.fields["y"], dt.fields["z"]
    size = fx[0].itemsize
    if fx[0] == fy[0] == fz[0] and fy[1] == fx[1] + size and fz[1] == fx[1] + 2 * size:
        points = np.lib.stride_tricks.as_strided(x, shape=(n, 3), strides=(step, size), writeable=False)
    else:
        points = np.stack([arr["x"], arr["y"], arr["z"]], axis=1)
    return points, arr[label_field]


def cloud_msg(store, t_ns: int, points, labels, *, frame_id: str = "base", label_dtype=np.uint16,
              label_field: str = "label"):
    """A dense sensor_msgs/PointCloud2 (height 1): x, y, z FLOAT32 and the label field, 16-byte points."""
    pts = np.asarray(points, dtype=np.float64)
    lab = np.asarray(labels)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points have shape {pts.shape}: expected (N, 3)")
    if lab.shape != (len(pts),):
        raise ValueError(f"labels have shape {lab.shape}: expected ({len(pts)},)")
    label_dtype = np.dtype(label_dtype).newbyteorder("<")
    if label_dtype not in _DATATYPE_CODE:
        raise ValueError(f"label_dtype = {label_dtype}: expected one of {', '.join(str(d) for d in _DATATYPE_CODE)}")
    step = 12 + label_dtype.itemsize
    step += (-step) % 4 if label_dtype.itemsize < 8 else (-step) % 8
    dt = np.dtype({"names": ["x", "y", "z", label_field], "formats": ["<f4", "<f4", "<f4", label_dtype],
                   "offsets": [0, 4, 8, 12], "itemsize": step})
    arr = np.zeros(len(pts), dtype=dt)
    arr["x"], arr["y"], arr["z"] = pts[:, 0], pts[:, 1], pts[:, 2]
    arr[label_field] = lab
    PF = store.types[POINT_FIELD]
    fields = [PF(name="x", offset=0, datatype=7, count=1), PF(name="y", offset=4, datatype=7, count=1),
              PF(name="z", offset=8, datatype=7, count=1),
              PF(name=label_field, offset=12, datatype=_DATATYPE_CODE[label_dtype], count=1)]
    return store.types[POINT_CLOUD2](
        header=header_msg(store, t_ns, frame_id), height=1, width=len(pts), fields=fields, is_bigendian=False,
        point_step=step, row_step=step * len(pts), data=arr.view(np.uint8), is_dense=True)


def cloud_cdr_parts(store, msg) -> Tuple[bytes, memoryview, bytes]:
    """A sensor_msgs/PointCloud2 as little-endian CDR in three parts, (head, data, tail), whose concatenation is
    ``store.serialize_cdr(msg, POINT_CLOUD2)`` byte for byte: the head (encapsulation, header, fields, steps and
    the data's length), the data itself (a view of msg.data, not a copy) and the tail (is_dense).

    A publisher writes them one after the other into its buffer (RosNode's Publisher.publish_cdr: a shared-memory
    buffer), so that the cloud's bytes are copied once, into the sample, instead of into a serialized message
    first. Only the head depends on the stamp: a camera re-serializes that much per frame.
    """
    data = np.ascontiguousarray(msg.data).view(np.uint8).reshape(-1)
    empty = store.types[POINT_CLOUD2](header=msg.header, height=msg.height, width=msg.width, fields=msg.fields,
                                      is_bigendian=msg.is_bigendian, point_step=msg.point_step,
                                      row_step=msg.row_step, data=np.zeros(0, np.uint8), is_dense=msg.is_dense)
    raw = bytes(store.serialize_cdr(empty, POINT_CLOUD2))
    # ... row_step (uint32), the data's length (uint32, 0 here), no data, is_dense (bool): the data's bytes go
    # right after its length (uint8 needs no alignment) and is_dense right after them
    if raw[:4] != b"\x00\x01\x00\x00" or raw[-5:-1] != b"\x00\x00\x00\x00":
        raise ValueError(f"PointCloud2 CDR of an empty cloud ends {raw[-5:]!r}: expected little-endian CDR with the "
                         f"data's length 0 before is_dense")
    return raw[:-5] + len(data).to_bytes(4, "little"), memoryview(data), raw[-1:]


# ---------------------------------------------------------------------------------------------
# JointState
# ---------------------------------------------------------------------------------------------
class JointStateMapper:
    """Maps sensor_msgs/JointState arrays to the robot's joint order, by name (the permutation is cached per
    name list, which drivers keep fixed)."""

    def __init__(self, joint_names: Sequence[str], ignore: Iterable[str] = ()):
        self.joint_names = tuple(joint_names)
        self.ignore = frozenset(ignore)
        overlap = sorted(self.ignore & set(self.joint_names))
        if overlap:
            raise ValueError(f"inputs.ignore_joints lists {overlap[0]!r}, a joint of the robot model: expected only "
                             f"names that are not robot joints")
        self._names: Optional[tuple] = None
        self._index: Optional[np.ndarray] = None

    def _permutation(self, names) -> np.ndarray:
        names = tuple(names)
        if names == self._names:
            return self._index
        where = {}
        for i, n in enumerate(names):
            if n in where:
                raise MessageError("names", f"JointState names joint {n!r} twice (entries {where[n]} and {i})")
            where[n] = i
        missing = [n for n in self.joint_names if n not in where]
        if missing:
            raise MessageError("missing_joint", f"JointState has no joint {missing[0]!r} of the robot (it names "
                                                f"{', '.join(names) or 'no joints'})")
        unknown = [n for n in names if n not in self.joint_names and n not in self.ignore]
        if unknown:
            raise MessageError("unknown_joint", f"JointState names {unknown[0]!r}, which is neither a robot joint "
                                                f"({', '.join(self.joint_names)}) nor in inputs.ignore_joints")
        self._names = names
        self._index = np.array([where[n] for n in self.joint_names], dtype=np.intp)
        return self._index

    def _values(self, msg, attr: str) -> np.ndarray:
        index = self._permutation(msg.name)
        values = np.asarray(getattr(msg, attr), dtype=np.float64)
        if values.shape != (len(msg.name),):
            raise MessageError(f"no_{attr}" if values.size == 0 else "size",
                               f"JointState.{attr} has {values.size} entries: expected {len(msg.name)}, one per name")
        return values[index]

    def positions(self, msg) -> np.ndarray:
        """(nq,) [rad|m] msg.position in the robot's joint order."""
        return self._values(msg, "position")

    def velocities(self, msg) -> np.ndarray:
        """(nq,) [rad/s|m/s] msg.velocity in the robot's joint order."""
        return self._values(msg, "velocity")


def joint_state_msg(store, t_ns: int, names: Sequence[str], position, velocity=(), effort=(), *, frame_id: str = ""):
    return store.types[JOINT_STATE](
        header=header_msg(store, t_ns, frame_id), name=list(names), position=np.asarray(position, dtype=np.float64),
        velocity=np.asarray(velocity, dtype=np.float64), effort=np.asarray(effort, dtype=np.float64))


# ---------------------------------------------------------------------------------------------
# Outputs
# ---------------------------------------------------------------------------------------------
def float64_msg(store, value: float):
    return store.types[FLOAT64](data=float(value))


def speed_scaling_msg(store, value: float):
    return store.types[SPEED_SCALING_FACTOR](factor=float(value))


def delta_msg(store, msgtype: str, value: float):
    """The delta as "speed_scaling" (control_msgs/SpeedScalingFactor) or "float64" (std_msgs/Float64)."""
    if msgtype == "speed_scaling":
        return speed_scaling_msg(store, value)
    if msgtype == "float64":
        return float64_msg(store, value)
    raise ValueError(f"msgtype = {msgtype!r}: expected 'speed_scaling' or 'float64'")


MSGTYPES = {"speed_scaling": SPEED_SCALING_FACTOR, "float64": FLOAT64}


# ---------------------------------------------------------------------------------------------
# Messages -> Monitor (used by the replay and the live monitor alike)
# ---------------------------------------------------------------------------------------------
class MessageFeeder:
    """Decodes JointState / PointCloud2 messages and offers them to a Monitor, counting what it rejects.

    Joint state (docs/monitor.md §5): q is the position of the measured joint state (inputs.joint_state_topic),
    qdot_n the velocity of the nominal one (inputs.nominal_topic; nominal_source = "joint_states": the velocity
    of the measured message itself). With two topics the monitor gets the latest of each, stamped with the OLDER
    of the two stamps (its age is the age of its oldest part), each time that stamp advances. A message that
    cannot be decoded is counted as rejected ("<stream>.<reason>") and poisons its stream, and its half of the
    pair is dropped, so the next joint state waits for a new valid message of that topic.
    """

    def __init__(self, monitor, config=None):
        cfg = monitor.config if config is None else config
        self.monitor = monitor
        self.inputs = cfg.inputs
        self.mapper = JointStateMapper(monitor.robot.joint_names, cfg.inputs.ignore_joints)
        self._q = self._dq = None            # (stamp [s], values) of the latest valid half
        self._fed: Optional[float] = None    # [s] stamp of the last joint state offered
        self._last_position: Optional[float] = None   # [s] stamp of the last measured message (valid or not)
        self._last_nominal: Optional[float] = None    # [s] stamp of the last nominal message
        # topic -> (config key, message type) of every input topic: a bag is checked against it before replay
        self.types = {cfg.inputs.joint_state_topic: ("inputs.joint_state_topic", JOINT_STATE),
                      cfg.inputs.cloud_topic: ("inputs.cloud_topic", POINT_CLOUD2)}
        if cfg.inputs.nominal_source == "topic":
            self.types[cfg.inputs.nominal_topic] = ("inputs.nominal_topic", JOINT_STATE)
        self.topics = set(self.types)
        self.frame_topics = {cfg.inputs.cloud_topic}   # the topics after whose messages a replay cycles (step_on_cloud)

    def handle(self, topic: str, msg, now: float) -> Optional[str]:
        """Offer one message received at `now` [s]; returns "cloud" / "joint_state" when an input was accepted
        into the monitor, None otherwise (not an input topic, a half of a pair, or rejected)."""
        inp = self.inputs
        if topic == inp.cloud_topic:
            return "cloud" if self.cloud(msg, now) else None
        if topic == inp.joint_state_topic:
            if inp.nominal_source == "joint_states":
                return "joint_state" if self._single(msg, now) else None
            return "joint_state" if self._half(msg, now, nominal=False) else None
        if topic == inp.nominal_topic and inp.nominal_source == "topic":
            return "joint_state" if self._half(msg, now, nominal=True) else None
        return None

    def cloud(self, msg, now: float) -> bool:
        mon = self.monitor
        try:
            if self.inputs.cloud_frame and msg.header.frame_id != self.inputs.cloud_frame:
                raise MessageError("frame", f"PointCloud2 frame_id {msg.header.frame_id!r}: expected "
                                            f"inputs.cloud_frame = {self.inputs.cloud_frame!r}")
            points, labels = cloud_arrays(msg, self.inputs.label_field)
            stamp = stamp_seconds(msg.header)
        except MessageError as exc:
            mon.reject("cloud", exc.reason, str(exc))
            return False
        return mon.cloud(stamp, points, labels, received=now)

    def _single(self, msg, now: float) -> bool:
        mon = self.monitor
        try:
            q, dq = self.mapper.positions(msg), self.mapper.velocities(msg)
            stamp = stamp_seconds(msg.header)
        except MessageError as exc:
            mon.reject("joint_state", exc.reason, str(exc))
            return False
        return mon.joint_state(stamp, q, dq, received=now)

    def _half(self, msg, now: float, *, nominal: bool) -> bool:
        mon = self.monitor
        try:
            values = self.mapper.velocities(msg) if nominal else self.mapper.positions(msg)
            stamp = stamp_seconds(msg.header)
        except MessageError as exc:
            if nominal:
                self._dq = None
            else:
                self._q = None
            mon.reject("joint_state", ("nominal_" if nominal else "") + exc.reason, str(exc))
            return False
        half = (stamp, values)
        last = self._last_nominal if nominal else self._last_position
        if last is not None and not half[0] > last:
            # older than (or as old as) the previous message of the same topic: out of order
            if nominal:
                self._dq = None
            else:
                self._q = None
            topic = self.inputs.nominal_topic if nominal else self.inputs.joint_state_topic
            mon.reject("joint_state", "out_of_order", f"{topic} stamp {half[0]:.9f} s is not after the previous "
                                                      f"one ({last:.9f} s)")
            return False
        if nominal:
            self._dq, self._last_nominal = half, half[0]
        else:
            self._q, self._last_position = half, half[0]
        if self._q is None or self._dq is None:
            return False
        stamp = min(self._q[0], self._dq[0])
        if self._fed is not None and stamp <= self._fed:
            return False               # the older half has not advanced yet: nothing new to offer
        self._fed = stamp
        return mon.joint_state(stamp, self._q[1], self._dq[1], received=now)
