"""The monitor's δ out to the robot: ROS 2 topics over Zenoh and Universal Robots' speed slider.

Every output takes a MonitorOutput (or a bare δ) per cycle and publishes it:

=================  ==========================================  ==========================================
output             topic / target                              value
=================  ==========================================  ==========================================
speed_scaling      ``/<controller>/speed_scaling_input``       control_msgs/msg/SpeedScalingFactor
                   (ros2_controllers' joint_trajectory_        ``factor = δ``; reliable, transient_local,
                   controller subscribes to it)                depth 1
float64            a configured topic (``/cobotsafe/delta``)   std_msgs/msg/Float64 ``data = δ``
override           a configured topic (CNR: ``/speed_ovr``)    std_msgs/msg/Int16 ``data = floor(100 δ)``
ur_rtde            the controller's RTDE port 30004            ``setSpeedSlider(δ)``
=================  ==========================================  ==========================================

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

import math
from typing import Iterable, List, Optional, Protocol, Sequence, Union

from ..checks import flag, real

SPEED_SCALING_TYPE = "control_msgs/msg/SpeedScalingFactor"
FLOAT64_TYPE = "std_msgs/msg/Float64"
OVERRIDE_TYPE = "std_msgs/msg/Int16"  # CNR's ssm_safety / scaled_fjt_controller speed override
LIVE_OUTPUTS = ("speed_scaling", "float64", "override", "ur_rtde")
OVERRIDE_ALLOWANCE = 1e-9  # [percent points] floating-point allowance of floor(100 δ)
_DELTA = "a number δ in [0, 1] (int or float, not bool)"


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
    name: str

    def publish(self, out) -> float: ...

    def close(self) -> None: ...


class _Published:
    """Shared bookkeeping: what was sent last, how often, how many invalid δ were replaced by 0."""

    name = "output"

    def __init__(self) -> None:
        self.last: Optional[float] = None  # the last value sent, in the output's own unit
        self.count = 0
        self.invalid = 0

    def publish(self, out) -> float:
        try:
            delta = delta_to_publish(out)
        except ValueError:
            self.invalid += 1
            self._send(0.0)
            raise
        return self._send(delta)

    def _send(self, delta: float) -> float:
        value = self._write(delta)
        self.last = value
        self.count += 1
        return value

    def _write(self, delta: float) -> float:
        raise NotImplementedError

    def close(self) -> None:
        pass


class SpeedScalingOutput(_Published):
    """control_msgs/msg/SpeedScalingFactor on /<controller>/speed_scaling_input (``factor = δ``)."""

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

    def __init__(self, node, topic: str = "/speed_ovr"):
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
            from .ur_rtde_io import SpeedSlider

            slider = SpeedSlider(host)
        self._slider = slider
        self.name = f"ur_rtde {host}:30004"

    def _write(self, delta: float) -> float:
        self._slider.set(delta)
        return delta

    def close(self) -> None:
        self._slider.close()


def outputs_from_config(output_configs: Iterable, node=None) -> List[_Published]:
    """The live outputs of a cell's ``[[outputs]]`` (csv and bag entries are the replay's; skipped here).

    ``node``: the RosNode the ROS outputs publish on (needed when any ROS output is configured).
    """
    made: List[_Published] = []
    for i, oc in enumerate(output_configs):
        if oc.type not in LIVE_OUTPUTS:
            continue
        if oc.type in ("speed_scaling", "float64", "override") and node is None:
            raise ValueError(f"outputs[{i}].type = {oc.type!r} needs a Zenoh node (ros.router) to publish on")
        if oc.type == "speed_scaling":
            made.append(SpeedScalingOutput(node, oc.controller, oc.topic or None))
        elif oc.type == "float64":
            made.append(Float64Output(node, oc.topic))
        elif oc.type == "override":
            made.append(OverrideOutput(node, oc.topic))
        else:
            if oc.port not in (0, 30004):
                raise ValueError(f"outputs[{i}].port = {oc.port}: ur_rtde always connects to port 30004")
            made.append(URSpeedSliderOutput(oc.host or "127.0.0.1"))
    return made


def publish_all(outputs: Sequence[_Published], out) -> List[Union[float, ValueError]]:
    """Publish ``out`` on every output; one output's error does not keep the others from publishing.

    Returns each output's value, or the exception it raised (the caller counts and reports them).
    """
    results: List[Union[float, ValueError]] = []
    for o in outputs:
        try:
            results.append(o.publish(out))
        except (ValueError, ConnectionError, OSError) as exc:
            results.append(exc)
    return results
