"""Joint states and the stop trigger read from a ROS 2 bag: the stopping tool's input.

    joints, trigger = read_bag(path, robot.joint_names, joint_topic="/joint_states", trigger_topic="/cobotsafe/delta")

joints: the measured sensor_msgs/JointState samples in the robot's joint order, at their header stamps [s] (the
sensor's sampling times, which the kinematics belong to), with the message's velocity or, where the driver leaves
it empty, backward differences of the positions. trigger: the value [-] of a speed scaling topic
(control_msgs/SpeedScalingFactor or std_msgs/Float64: 0 = stop) or, for a JointState topic (a commanded
trajectory), its speed ratio max_j |qdot_j| / velocity_limit_j (0 = commanded to rest), at the bag's log times [s]
(a Float64 has no stamp). Anything the tool cannot use raises ValueError naming the bag, the topic and what was
expected.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Sequence, Tuple

import numpy as np

from ..monitor.bag import BagReader
from ..monitor.ros_msgs import FLOAT64, JOINT_STATE, SPEED_SCALING_FACTOR, JointStateMapper, MessageError, stamp_seconds
from .curve import speed_ratio

TRIGGER_TYPES = (SPEED_SCALING_FACTOR, FLOAT64, JOINT_STATE)


@dataclass(frozen=True)
class JointSeries:
    t: np.ndarray                 # (n,) [s] sample times, strictly increasing
    q: np.ndarray                 # (n, nq) [rad|m] positions, the robot's joint order
    dq: np.ndarray                # (n, nq) [rad/s|m/s] velocities
    velocity_source: str          # "message" (JointState.velocity) or "differences" (of q)

    def __len__(self) -> int:
        return len(self.t)


@dataclass(frozen=True)
class TriggerSeries:
    topic: str
    msgtype: str
    t: np.ndarray                 # (m,) [s] log times
    value: np.ndarray             # (m,) [-] speed scaling, or a commanded speed ratio; 0 = stop


def joint_series(t, q, dq=None) -> JointSeries:
    """A JointSeries from arrays, checked: at least 3 samples, stamps strictly increasing, finite values. dq None:
    backward differences of q."""
    t = np.asarray(t, dtype=np.float64)
    q = np.asarray(q, dtype=np.float64)
    if t.ndim != 1 or len(t) < 3:
        raise ValueError(f"joint states: {t.size} samples: expected at least 3 to measure a stop")
    if q.shape[0] != len(t) or q.ndim != 2:
        raise ValueError(f"joint positions have shape {q.shape}: expected ({len(t)}, nq), one row per sample")
    back = np.flatnonzero(~(np.diff(t) > 0))
    if back.size:
        i = int(back[0]) + 1
        raise ValueError(f"joint state {i} is stamped {float(t[i])!r} s, not after the previous {float(t[i - 1])!r} s: expected "
                         f"strictly increasing stamps")
    source = "message"
    if dq is None:   # backward differences: causal (a restart after the release does not reach back into the stop)
        dq = np.empty_like(q)      # and late by half a sample, so a stop is never found early
        dq[1:] = np.diff(q, axis=0) / np.diff(t)[:, None]
        dq[0] = dq[1]
        source = "differences"
    dq = np.asarray(dq, dtype=np.float64)
    if dq.shape != q.shape:
        raise ValueError(f"joint velocities have shape {dq.shape}: expected {q.shape}, as the positions")
    for name, arr in (("position", q), ("velocity", dq)):
        bad = np.argwhere(~np.isfinite(arr))
        if bad.size:
            i, j = (int(x) for x in bad[0])
            raise ValueError(f"joint state {i}: {name}[{j}] = {float(arr[i, j])!r}: expected a finite value")
    return JointSeries(t=t, q=q, dq=dq, velocity_source=source)


def _available(reader: BagReader) -> str:
    return ", ".join(f"{t} ({', '.join(ty)})" for t, ty in sorted(reader.topic_types().items())) or "none"


def read_bag(path, joint_names: Sequence[str], *, joint_topic: str, trigger_topic: str,
             ignore_joints: Iterable[str] = (), velocity_limit=None,
             distro: str = "jazzy") -> Tuple[JointSeries, TriggerSeries]:
    """The measured joint states and the trigger of one bag. velocity_limit (nq,) [rad/s|m/s] is needed for a
    JointState trigger (its speed ratio)."""
    path = Path(path)
    mapper = JointStateMapper(joint_names, ignore_joints)
    trigger_mapper = JointStateMapper(joint_names, ignore_joints)
    with BagReader(path, distro=distro) as reader:
        types = reader.topic_types()
        if JOINT_STATE not in types.get(joint_topic, ()):
            raise ValueError(f"bag {path} has no {JOINT_STATE} topic {joint_topic!r} (inputs.joint_state_topic): "
                             f"expected the measured joint states; its topics: {_available(reader)}")
        trigger_types = [ty for ty in types.get(trigger_topic, ()) if ty in TRIGGER_TYPES]
        if not trigger_types:
            raise ValueError(f"bag {path} has no stop trigger topic {trigger_topic!r} of type "
                             f"{', '.join(TRIGGER_TYPES)}: expected the speed scaling output (0 = stop) or the "
                             f"commanded joint states; its topics: {_available(reader)}")
        if JOINT_STATE in trigger_types and velocity_limit is None:
            raise ValueError("a JointState stop trigger needs the robot's velocity limits (its speed ratio)")
        t, q, dq, tt, tv = [], [], [], [], []
        empty_velocity = False
        for k, m in enumerate(reader.messages([joint_topic, trigger_topic])):
            try:
                if m.topic == joint_topic and m.msgtype == JOINT_STATE:
                    t.append(stamp_seconds(m.msg.header))
                    q.append(mapper.positions(m.msg))
                    if len(m.msg.velocity) == 0:
                        empty_velocity = True
                    elif not empty_velocity:
                        dq.append(mapper.velocities(m.msg))
                if m.topic == trigger_topic:
                    tt.append(m.time_ns * 1e-9)
                    if m.msgtype == SPEED_SCALING_FACTOR:
                        tv.append(float(m.msg.factor))
                    elif m.msgtype == FLOAT64:
                        tv.append(float(m.msg.data))
                    elif m.msgtype == JOINT_STATE:
                        tv.append(speed_ratio(trigger_mapper.velocities(m.msg), velocity_limit))
                    else:
                        tt.pop()
            except MessageError as exc:
                raise ValueError(f"bag {path}: message {k} on {m.topic!r} at {m.time_ns} ns: {exc} (the cell's robot "
                                 f"has joints {', '.join(joint_names)})") from None
    if not t:
        raise ValueError(f"bag {path}: topic {joint_topic!r} holds no joint states: expected the measured joint "
                         f"states around the stops")
    if not tt:
        raise ValueError(f"bag {path}: trigger topic {trigger_topic!r} holds no messages: expected the speed "
                         f"scaling (0 = stop) around the stops")
    try:
        joints = joint_series(t, q, None if empty_velocity else dq)
    except ValueError as exc:
        raise ValueError(f"bag {path}, topic {joint_topic!r}: {exc}") from None
    trigger = TriggerSeries(topic=trigger_topic, msgtype=trigger_types[0], t=np.asarray(tt),
                            value=np.asarray(tv, dtype=np.float64))
    bad = np.flatnonzero(~np.isfinite(trigger.value))
    if bad.size:
        i = int(bad[0])
        raise ValueError(f"bag {path}: trigger {trigger_topic!r} message {i} has value {trigger.value[i]!r}: "
                         f"expected a finite number")
    return joints, trigger
