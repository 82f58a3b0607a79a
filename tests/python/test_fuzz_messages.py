"""Fuzzing the message decoders (issue 19; docs/fuzzing.md): sensor_msgs/PointCloud2 and sensor_msgs/JointState,
from valid messages mutated field by field and as CDR bytes, through cloud_arrays / JointStateMapper and the
MessageFeeder into a Monitor.

Oracle. cloud_arrays and the mapper either decode exactly what an independent decoder written here from the
message definitions reads (struct.unpack_from at each point's offsets; a dict lookup by joint name), or raise
MessageError (a ValueError) where that decoder finds the message malformed; nothing else. The MessageFeeder
never raises: a message is accepted exactly when it decodes and its content is usable (finite, labels in the
region table, joints inside their limits), and the monitor then holds the decoded values. CDR bytes that
rosbags cannot deserialise are the bag reader's to report (test_fuzz_bags.py); those it does deserialise go
through the same oracle.
"""

from __future__ import annotations

import struct

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st

import cobotsafe as cs
from cobotsafe.monitor import Monitor, load_config
from cobotsafe.monitor.ros_msgs import (JOINT_STATE, POINT_CLOUD2, JointStateMapper, MessageError, MessageFeeder,
                                        cloud_arrays, cloud_msg, joint_state_msg, stamp_seconds, typestore)
from fuzzing import EXTREME_U32, budget, mutated, no_hang, outcome

STORE = typestore("jazzy")
LABEL = "label"
REGIONS = 12
IGNORED = ("panda_finger_joint1", "panda_finger_joint2")
CLOUD_TOPIC, JOINT_TOPIC = "/cobotsafe/human_cloud", "/joint_states"
T_STAMP = 100.0   # [s] stamp of the fuzzed messages; offered at this receipt time

PANDA = cs.robots.load("panda")
LIMITS = dict(zip(PANDA.joint_names, zip(PANDA.lower, PANDA.upper)))

# sensor_msgs/PointField datatypes: size and struct code
SIZE = {1: 1, 2: 1, 3: 2, 4: 2, 5: 4, 6: 4, 7: 4, 8: 8}
CODE = {1: "b", 2: "B", 3: "h", 4: "H", 5: "i", 6: "I", 7: "f", 8: "d"}


@pytest.fixture(scope="module")
def panda():
    return PANDA


@pytest.fixture(scope="module")
def cell():
    return load_config({"robot": {"profile": "panda"},
                        "inputs": {"nominal_source": "joint_states", "ignore_joints": list(IGNORED)}})


def fresh_feeder(panda, cell):
    mon = Monitor(panda, cell)
    return mon, MessageFeeder(mon, cell)


def header(sec: int = int(T_STAMP), nanosec: int = 0, frame_id: str = "panda_link0"):
    stamp = STORE.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)
    return STORE.types["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id)


def wire(msg, msgtype):
    """The message as a subscriber or a bag reader gets it: through CDR and back."""
    return STORE.deserialize_cdr(STORE.serialize_cdr(msg, msgtype), msgtype)


# ---------------------------------------------------------------------------------------------
# PointCloud2: the independent decoder
# ---------------------------------------------------------------------------------------------
def reference_cloud(msg, label_field=LABEL):
    """(points (N, 3) float64, labels (N,) float64) read point by point with struct, or None where the message
    is malformed: x, y, z, label each named by exactly one field, count 1, x/y/z FLOAT32|FLOAT64, the label any
    of the 8 datatypes, each inside point_step and none overlapping another; row_step >= width x point_step;
    len(data) = row_step x height."""
    chosen = {}
    for name in ("x", "y", "z", label_field):
        matches = [f for f in msg.fields if f.name == name]
        if len(matches) != 1:
            return None
        f = matches[0]
        if f.datatype not in SIZE or f.count != 1 or (name != label_field and f.datatype not in (7, 8)):
            return None
        if f.offset + SIZE[f.datatype] > msg.point_step:
            return None
        chosen[name] = f
    spans = sorted((f.offset, f.offset + SIZE[f.datatype]) for f in chosen.values())
    if any(nxt[0] < cur[1] for cur, nxt in zip(spans, spans[1:])):
        return None
    width, height, step, row = int(msg.width), int(msg.height), int(msg.point_step), int(msg.row_step)
    data = bytes(np.asarray(msg.data, dtype=np.uint8))
    if row < width * step or len(data) != row * height:
        return None
    end = ">" if msg.is_bigendian else "<"
    pts, labs = [], []
    for r in range(height if width else 0):   # (no points: not 2**32 empty rows)
        for c in range(width):
            base = r * row + c * step
            vals = [struct.unpack_from(end + CODE[chosen[k].datatype], data, base + chosen[k].offset)[0]
                    for k in ("x", "y", "z", label_field)]
            pts.append(vals[:3])
            labs.append(vals[3])
    return np.array(pts, dtype=np.float64).reshape(-1, 3), np.array(labs, dtype=np.float64)


def usable_cloud(ref) -> bool:
    """What the monitor accepts of a decoded cloud: finite points, integral labels in the region table."""
    pts, labs = ref
    return bool(np.isfinite(pts).all() and np.isfinite(labs).all() and (labs == np.round(labs)).all()
                and ((labs >= 0) & (labs < REGIONS)).all())


def stamp_usable(header, cell) -> bool:
    """builtin_interfaces/Time with nanosec in [0, 1e9), not after the receipt time beyond the clock tolerance."""
    sec, nanosec = int(header.stamp.sec), int(header.stamp.nanosec)
    return 0 <= nanosec < 10**9 and sec + nanosec * 1e-9 <= T_STAMP + cell.watchdog.clock_tolerance


def check_cloud(msg, panda, cell):
    """The oracle for one PointCloud2 (after CDR): cloud_arrays against the reference, then the feeder."""
    ref = reference_cloud(msg)
    try:
        points, labels = cloud_arrays(msg, LABEL)
    except MessageError as exc:
        outcome(f"MessageError {exc.reason}")
        assert ref is None, f"cloud_arrays rejected a well-formed cloud: {exc}"
        assert exc.reason in ("fields", "size") and str(exc).startswith("PointCloud2")
        got = None
    else:
        assert ref is not None, "cloud_arrays decoded a malformed cloud without an error"
        outcome("decoded" + (" (usable)" if usable_cloud(ref) else " (not usable)"))
        assert points.shape == (len(ref[0]), 3) and labels.shape == (len(ref[0]),)
        np.testing.assert_array_equal(np.asarray(points, dtype=np.float64), ref[0])
        np.testing.assert_array_equal(np.asarray(labels, dtype=np.float64), ref[1])
        got = ref
    mon, feeder = fresh_feeder(panda, cell)
    kind = feeder.handle(CLOUD_TOPIC, msg, T_STAMP)           # never raises
    if got is not None and usable_cloud(got) and stamp_usable(msg.header, cell):
        assert kind == "cloud", f"a usable cloud was rejected: {mon.rejected}"
        _, pts, labs = mon.latest_cloud()
        np.testing.assert_array_equal(pts, got[0])
        np.testing.assert_array_equal(labs, got[1])
    else:
        assert kind is None and mon.latest_cloud() is None
        assert sum(v for k, v in mon.rejected.items() if k.startswith("cloud.")) == 1


# ---------------------------------------------------------------------------------------------
# PointCloud2: valid clouds of any layout, then corrupted field by field
# ---------------------------------------------------------------------------------------------
def coordinate(width):
    return st.one_of(st.floats(-3, 3, width=width),
                     st.sampled_from([float("nan"), float("inf"), float("-inf"), 0.0, -0.0]),
                     st.floats(width=width))


def label_value(datatype):
    lo, hi = {1: (-128, 127), 2: (0, 255), 3: (-2**15, 2**15 - 1), 4: (0, 2**16 - 1), 5: (-2**31, 2**31 - 1),
              6: (0, 2**32 - 1)}.get(datatype, (None, None))
    if lo is None:   # float labels: integral codes, fractions, NaN, inf
        return st.one_of(st.integers(0, REGIONS - 1).map(float), st.floats(width=32 if datatype == 7 else 64))
    return st.one_of(st.integers(max(lo, 0), min(hi, REGIONS - 1)), st.integers(lo, hi))


FIELD_NAMES = ("x", "y", "z", LABEL, "X", "", "labels", "intensity", "x ")


@st.composite
def corrupted_clouds(draw):
    width, height = draw(st.integers(0, 5)), draw(st.integers(0, 3))
    kinds = {k: draw(st.sampled_from([7, 8])) for k in "xyz"}
    kinds[LABEL] = draw(st.integers(1, 8))
    order = draw(st.permutations(["x", "y", "z", LABEL] + (["intensity"] if draw(st.booleans()) else [])))
    kinds.setdefault("intensity", 7)
    fields, offset = [], 0
    for name in order:
        offset += draw(st.integers(0, 3))
        fields.append([name, offset, kinds[name], 1])
        offset += SIZE[kinds[name]]
    step = offset + draw(st.integers(0, 4))
    row_step = width * step + draw(st.integers(0, 3))
    big = draw(st.booleans())
    end = ">" if big else "<"
    data = bytearray(draw(st.binary(min_size=row_step * height, max_size=row_step * height)))  # junk padding
    for r in range(height):
        for c in range(width):
            base = r * row_step + c * step
            for name, off, dt, _ in fields:
                value = draw(coordinate(32 if dt == 7 else 64)) if name in "xyz" and name else \
                    draw(label_value(dt)) if name == LABEL else 0.0
                struct.pack_into(end + CODE[dt], data, base + off, value)
    meta = {"width": width, "height": height, "point_step": step, "row_step": row_step}
    for _ in range(draw(st.integers(0, 3))):
        op = draw(st.sampled_from(("meta", "meta", "drop", "dup", "rename", "datatype", "count", "offset", "data",
                                   "endian")))
        if op == "meta":
            key = draw(st.sampled_from(sorted(meta)))
            v = meta[key]
            meta[key] = draw(st.sampled_from(sorted({x for x in (0, 1, 2, v - 1, v + 1, 2 * v, *EXTREME_U32)
                                                     if 0 <= x < 2**32})))
        elif op == "drop" and fields:
            del fields[draw(st.integers(0, len(fields) - 1))]
        elif op == "dup" and fields:
            f = list(draw(st.sampled_from(fields)))
            f[1] = draw(st.integers(0, max(step, 1)))
            fields.insert(draw(st.integers(0, len(fields))), f)
        elif op == "rename" and fields:
            draw(st.sampled_from(fields))[0] = draw(st.sampled_from(FIELD_NAMES))
        elif op == "datatype" and fields:
            draw(st.sampled_from(fields))[2] = draw(st.sampled_from([0, 9, 255, *range(1, 9)]))
        elif op == "count" and fields:
            draw(st.sampled_from(fields))[3] = draw(st.sampled_from([0, 2, 3, 2**32 - 1]))
        elif op == "offset" and fields:
            draw(st.sampled_from(fields))[1] = draw(st.sampled_from(sorted(
                {x for x in (0, 1, step - 1, step, step + 1, 2**31, 2**32 - 1) if 0 <= x < 2**32})))
        elif op == "data":
            k = draw(st.integers(1, 9))
            data = data[:-k] if draw(st.booleans()) else data + bytes(k)
        elif op == "endian":
            big = not big
    PF = STORE.types["sensor_msgs/msg/PointField"]
    msg = STORE.types[POINT_CLOUD2](
        header=header(), height=meta["height"], width=meta["width"],
        fields=[PF(name=n, offset=o, datatype=d, count=c) for n, o, d, c in fields], is_bigendian=big,
        point_step=meta["point_step"], row_step=meta["row_step"], data=np.frombuffer(bytes(data), np.uint8),
        is_dense=False)
    return wire(msg, POINT_CLOUD2)


def _cloud(fields, step, values, *, width=None, height=1, row_step=None, big=False):
    """A PointCloud2 with `fields` [(name, offset, datatype)] and per-point `values` {name: value}."""
    width = len(values) if width is None else width
    row_step = width * step if row_step is None else row_step
    data = bytearray(row_step * height)
    end = ">" if big else "<"
    for i, vals in enumerate(values):
        for name, off, dt in fields:
            if name in vals:
                struct.pack_into(end + CODE[dt], data, (i // width) * row_step + (i % width) * step + off, vals[name])
    PF = STORE.types["sensor_msgs/msg/PointField"]
    return wire(STORE.types[POINT_CLOUD2](
        header=header(), height=height, width=width, fields=[PF(name=n, offset=o, datatype=d, count=1)
                                                              for n, o, d in fields],
        is_bigendian=big, point_step=step, row_step=row_step, data=np.frombuffer(bytes(data), np.uint8),
        is_dense=True), POINT_CLOUD2)


XYZL = [("x", 0, 7), ("y", 4, 7), ("z", 8, 7), (LABEL, 12, 2)]
P1 = [{"x": 1.0, "y": 2.0, "z": 3.0, LABEL: 4}]

# What the fuzzer found (docs/fuzzing.md), pinned: both were decoded silently before the fix.
# A second field named 'x' (PCL's own readers take the first; which one the sensor meant is unknowable).
DUPLICATE_X = _cloud(XYZL + [("x", 16, 7)], 20, [{"x": 1.0, "y": 2.0, "z": 3.0, LABEL: 4}])
# The label field overlapping z: the label read from z's bytes.
OVERLAPPING_LABEL = _cloud([("x", 0, 7), ("y", 4, 7), ("z", 8, 7), (LABEL, 10, 2)], 12, P1)


@pytest.mark.filterwarnings("ignore:invalid value encountered in cast:RuntimeWarning")   # signalling NaNs
@example(DUPLICATE_X)
@example(OVERLAPPING_LABEL)
@example(_cloud(XYZL, 16, P1 * 6, width=3, height=2, row_step=52, big=True))     # padded rows, big-endian
@example(_cloud(XYZL, 16, [], width=0, height=2**32 - 1, row_step=0))             # no points, huge height
@given(corrupted_clouds())
@budget(500)
def test_fuzz_pointcloud2_fields(panda, cell, msg):
    with no_hang():
        check_cloud(msg, panda, cell)


def test_pointcloud2_ambiguous_or_overlapping_fields_are_rejected():
    with pytest.raises(MessageError, match=r"PointCloud2 has 2 fields named 'x' \(fields 0 and 4\): expected one"):
        cloud_arrays(DUPLICATE_X, LABEL)
    with pytest.raises(MessageError, match=r"PointCloud2 fields 'z' \(bytes 8..11\) and 'label' \(bytes 10..10\) "
                                           r"overlap: expected disjoint fields"):
        cloud_arrays(OVERLAPPING_LABEL, LABEL)
    # overlapping fields the monitor does not read are no concern (PCL's rgb / rgba share their bytes)
    shared = _cloud(XYZL + [("rgb", 16, 7), ("rgba", 16, 6)], 20, P1)
    np.testing.assert_array_equal(cloud_arrays(shared, LABEL)[0], [[1.0, 2.0, 3.0]])


# ---------------------------------------------------------------------------------------------
# PointCloud2: CDR bytes
# ---------------------------------------------------------------------------------------------
def _cloud_seeds():
    rng = np.random.default_rng(19)
    seeds = []
    for n, dtype in ((3, np.uint16), (1, np.uint8), (4, np.float32), (0, np.int32)):
        msg = cloud_msg(STORE, int(T_STAMP * 1e9), rng.uniform(-1, 1, (n, 3)), rng.integers(0, REGIONS, n),
                        frame_id="panda_link0", label_dtype=dtype)
        seeds.append(bytes(STORE.serialize_cdr(msg, POINT_CLOUD2)))
    big = _cloud([(LABEL, 0, 4), ("z", 4, 8), ("x", 12, 8), ("y", 20, 8)], 32, P1 * 4, width=2, height=2,
                 row_step=72, big=True)
    seeds.append(bytes(STORE.serialize_cdr(big, POINT_CLOUD2)))
    return seeds


CLOUD_SEEDS = _cloud_seeds()


def deserialised(raw, msgtype):
    """rosbags' message from CDR bytes, or None where rosbags cannot read them (any exception: BagReader
    wraps them all in BagError, the live adapter counts them)."""
    try:
        with no_hang(10):
            return STORE.deserialize_cdr(raw, msgtype)
    except Exception as exc:   # noqa: BLE001 - rosbags' errors, whatever their type
        outcome(f"rosbags: {type(exc).__name__}")
        return None


# rosbags refuses CDR whose length does not match its content: the in-place mutations reach the decoders
IN_PLACE = ("flip", "byte", "u32", "u32", "u64", "f64", "zero", "truncate", "insert")


@given(mutated(CLOUD_SEEDS, ops=IN_PLACE))
@budget(500)
def test_fuzz_pointcloud2_cdr_bytes(panda, cell, raw):
    msg = deserialised(raw, POINT_CLOUD2)
    if msg is not None:
        with no_hang():
            check_cloud(msg, panda, cell)


# ---------------------------------------------------------------------------------------------
# JointState
# ---------------------------------------------------------------------------------------------
def reference_joints(msg, joint_names, attr):
    """The robot's joints' values of msg.<attr>, by name, or None where the mapper must refuse it."""
    names = list(msg.name)
    if len(set(names)) != len(names) or any(j not in names for j in joint_names):
        return None
    if any(n not in joint_names and n not in IGNORED for n in names):
        return None
    values = list(np.asarray(getattr(msg, attr), dtype=np.float64))
    if len(values) != len(names):
        return None
    by_name = dict(zip(names, values))
    return np.array([by_name[j] for j in joint_names], dtype=np.float64)


def check_joint_state(msg, panda, cell):
    mapper = JointStateMapper(panda.joint_names, ignore=IGNORED)
    got = {}
    for attr, call in (("position", mapper.positions), ("velocity", mapper.velocities)):
        ref = reference_joints(msg, panda.joint_names, attr)
        try:
            values = call(msg)
        except MessageError as exc:
            outcome(f"{attr}: MessageError {exc.reason}")
            assert ref is None, f"the mapper rejected a well-formed JointState: {exc}"
            assert str(exc).startswith("JointState")
            got[attr] = None
        else:
            assert ref is not None, f"the mapper decoded a malformed JointState ({attr})"
            np.testing.assert_array_equal(values, ref)
            got[attr] = ref
    q, dq = got["position"], got["velocity"]
    usable = (q is not None and dq is not None and np.isfinite(q).all() and np.isfinite(dq).all()
              and ((q >= panda.lower) & (q <= panda.upper)).all())
    usable = usable and stamp_usable(msg.header, cell)
    outcome("joint state usable" if usable else "joint state not usable")
    mon, feeder = fresh_feeder(panda, cell)
    kind = feeder.handle(JOINT_TOPIC, msg, T_STAMP)       # never raises
    assert (kind == "joint_state") == usable, mon.rejected
    if not usable:
        assert sum(v for k, v in mon.rejected.items() if k.startswith("joint_state.")) == 1


def joint_value(name, anything: bool):
    """Inside the joint's limits (at them too), or (anything) also NaN, inf, just outside, any float."""
    lo, hi = LIMITS.get(name, (-1.0, 1.0))
    inside = st.one_of(st.floats(lo, hi), st.sampled_from([lo, hi]))
    if not anything:
        return inside
    return st.one_of(inside, st.floats(), st.sampled_from([float("nan"), float("inf"), np.nextafter(hi, np.inf)]))


@st.composite
def corrupted_joint_states(draw, joint_names):
    names = list(joint_names) + [n for n in IGNORED if draw(st.booleans())]
    names = draw(st.permutations(names))
    for _ in range(draw(st.sampled_from([0] * 5 + [1, 2, 3]))):   # each aspect intact more often than not
        op = draw(st.sampled_from(("drop", "dup", "rename", "add")))
        if op == "drop" and names:
            del names[draw(st.integers(0, len(names) - 1))]
        elif op == "dup" and names:
            names.insert(draw(st.integers(0, len(names))), draw(st.sampled_from(names)))
        elif op == "rename" and names:
            names[draw(st.integers(0, len(names) - 1))] = draw(st.sampled_from(
                ["", "panda_joint1 ", "PANDA_JOINT1", "panda_joint8", "é", "panda_joint1\x00"]))
        else:
            names.insert(draw(st.integers(0, len(names))), draw(st.text(max_size=12)))

    def array():
        n = len(names) + draw(st.sampled_from([0] * 8 + [-1, 1, -len(names)]))
        by_name = names[:n] + [""] * max(0, n - len(names))
        anything = draw(st.sampled_from([False] * 3 + [True]))
        return np.array([draw(joint_value(k, anything)) for k in by_name], dtype=np.float64)

    sec = draw(st.sampled_from([int(T_STAMP)] * 4 + [int(T_STAMP) - 1, 0, -1, 2**31 - 1, -2**31]))
    nanosec = draw(st.sampled_from([0] * 4 + [999_999_999, 1_000_000_000, 2**32 - 1]))
    msg = STORE.types[JOINT_STATE](header=header(sec, nanosec), name=names, position=array(), velocity=array(),
                                   effort=array())
    return wire(msg, JOINT_STATE)


PANDA_JOINTS = PANDA.joint_names


@example(wire(joint_state_msg(STORE, int(99.5e9), list(PANDA_JOINTS), np.zeros(7), np.zeros(7)), JOINT_STATE))
# nanosec past 1e9 (builtin_interfaces/Time: [0, 1e9)): read as 100.0 s, and accepted, before the fix
@example(wire(STORE.types[JOINT_STATE](header=header(99, 1_000_000_000), name=list(PANDA_JOINTS),
                                       position=np.zeros(7), velocity=np.zeros(7), effort=np.zeros(0)), JOINT_STATE))
@given(corrupted_joint_states(PANDA_JOINTS))
@budget(500)
def test_fuzz_joint_state_fields(panda, cell, msg):
    with no_hang():
        check_joint_state(msg, panda, cell)


def _joint_seeds():
    names = ["panda_joint1", "panda_joint2", "panda_joint3", "panda_joint4", "panda_joint5", "panda_joint6",
             "panda_joint7"]
    q = [0.1, -0.2, 0.3, -1.0, 0.0, 1.0, 0.5]
    return [bytes(STORE.serialize_cdr(joint_state_msg(STORE, int(99e9), names, q, np.zeros(7)), JOINT_STATE)),
            bytes(STORE.serialize_cdr(joint_state_msg(STORE, int(99e9), names[::-1] + list(IGNORED),
                                                      q[::-1] + [0.04, 0.04], np.ones(9), np.ones(9)),
                                      JOINT_STATE))]


@given(mutated(_joint_seeds(), ops=IN_PLACE))
@budget(500)
def test_fuzz_joint_state_cdr_bytes(panda, cell, raw):
    msg = deserialised(raw, JOINT_STATE)
    if msg is not None:
        with no_hang():
            check_joint_state(msg, panda, cell)


def test_stamps_outside_builtin_interfaces_time_are_rejected(panda, cell):
    msg = wire(STORE.types[JOINT_STATE](header=header(99, 1_000_000_000), name=list(panda.joint_names),
                                        position=np.zeros(7), velocity=np.zeros(7), effort=np.zeros(0)), JOINT_STATE)
    with pytest.raises(MessageError, match=r"header.stamp.nanosec = 1000000000: expected 0 \.\. 999999999"):
        stamp_seconds(msg.header)
    mon, feeder = fresh_feeder(panda, cell)
    assert feeder.handle(JOINT_TOPIC, msg, T_STAMP) is None and mon.rejected == {"joint_state.stamp": 1}
    cloud = _cloud(XYZL, 16, P1)
    cloud.header.stamp.nanosec = 2**32 - 1
    mon, feeder = fresh_feeder(panda, cell)
    assert feeder.handle(CLOUD_TOPIC, cloud, T_STAMP) is None and mon.rejected == {"cloud.stamp": 1}
    # two topics (nominal_source = "topic"): the bad half is dropped, the pair waits for a new valid one
    paired = load_config({"robot": {"profile": "panda"}, "inputs": {"ignore_joints": list(IGNORED)}})
    mon = Monitor(panda, paired)
    feeder = MessageFeeder(mon, paired)
    good = wire(joint_state_msg(STORE, int(99.5e9), list(panda.joint_names), np.zeros(7) + [0, 0, 0, -1, 0, 1, 0],
                                np.zeros(7)), JOINT_STATE)
    assert feeder.handle(paired.inputs.nominal_topic, msg, T_STAMP) is None
    assert feeder.handle(JOINT_TOPIC, good, T_STAMP) is None and mon.rejected == {"joint_state.nominal_stamp": 1}
    assert feeder.handle(paired.inputs.nominal_topic, good, T_STAMP) == "joint_state"
