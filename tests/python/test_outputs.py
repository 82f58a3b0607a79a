"""The monitor's outputs, decoded by a subscriber: SpeedScalingFactor, Float64, the 0-100 Int16 override."""

from __future__ import annotations

import math
import time
from types import SimpleNamespace

import pytest

pytest.importorskip("zenoh")
pytest.importorskip("zenoh_ros2_sdk")

from cobotsafe.monitor import outputs as o  # noqa: E402
from cobotsafe.monitor import zenoh_io as z  # noqa: E402


def _result(delta, ok=True, reason=""):
    """A MonitorOutput's fields the outputs read (delta, ok)."""
    try:
        from cobotsafe.monitor import MonitorOutput
    except ImportError:
        return SimpleNamespace(delta=delta, ok=ok, reason=reason)
    fields = {f: None for f in MonitorOutput.__dataclass_fields__}
    fields.update(delta=delta, ok=ok, reason=reason)
    try:
        return MonitorOutput(**fields)
    except TypeError:
        return SimpleNamespace(delta=delta, ok=ok, reason=reason)


def test_delta_to_publish_and_override_percent():
    assert o.delta_to_publish(0.37) == 0.37
    assert o.delta_to_publish(_result(0.8)) == 0.8
    assert o.delta_to_publish(_result(0.8, ok=False, reason="cloud too old")) == 0.0
    for bad in (math.nan, -0.01, 1.5, math.inf):
        with pytest.raises(ValueError, match="delta is"):
            o.delta_to_publish(bad)
    # floor, never rounded up: the override never exceeds 100 δ (beyond a 1e-9 point allowance)
    assert [o.override_percent(d) for d in (0.0, 0.004, 0.29, 0.57, 0.999, 1.0)] == [0, 0, 29, 57, 99, 100]
    for k in range(101):
        d = k / 100
        assert o.override_percent(d) == k
        assert o.override_percent(d) <= 100 * d + o.OVERRIDE_ALLOWANCE
        assert o.override_percent(max(d - 1e-6, 0.0)) == max(k - 1, 0)


class _Recorder:
    def __init__(self):
        self.values = []

    def __call__(self, received):
        self.values.append(received.fields)

    def wait(self, n, timeout=3.0):
        deadline = time.monotonic() + timeout
        while len(self.values) < n and time.monotonic() < deadline:
            time.sleep(0.005)
        return self.values


def test_outputs_publish_delta_and_subscribers_decode_it():
    with z.Router(z.free_port()) as router, z.RosNode(router.endpoint, mode="client") as node:
        scaling, f64, ovr = _Recorder(), _Recorder(), _Recorder()
        node.subscribe("/scaled_joint_trajectory_controller/speed_scaling_input", o.SPEED_SCALING_TYPE, scaling)
        node.subscribe("/cobotsafe/delta", o.FLOAT64_TYPE, f64)
        node.subscribe("/speed_ovr", o.OVERRIDE_TYPE, ovr)
        outs = [o.SpeedScalingOutput(node, "scaled_joint_trajectory_controller"), o.Float64Output(node),
                o.OverrideOutput(node, "/speed_ovr")]
        time.sleep(0.3)
        sent = [0.0, 0.37, 1.0, 0.29, _result(0.9, ok=False, reason="joint state too old"), _result(0.123456789)]
        expect = [0.0, 0.37, 1.0, 0.29, 0.0, 0.123456789]
        for value, d in zip(sent, expect):
            assert o.publish_all(outs, value) == [d, d, float(o.override_percent(d))]
        assert [m["factor"] for m in scaling.wait(len(sent))] == expect
        assert [m["data"] for m in f64.wait(len(sent))] == expect
        assert [m["data"] for m in ovr.wait(len(sent))] == [0, 37, 100, 29, 0, 12]
        assert all(out.count == len(sent) and out.invalid == 0 for out in outs)

        # An invalid δ: every output sends 0 (protective stop), then reports the ValueError.
        results = o.publish_all(outs, math.nan)
        assert all(isinstance(r, ValueError) and "delta is nan" in str(r) for r in results)
        assert scaling.wait(len(sent) + 1)[-1] == {"factor": 0.0}
        assert f64.wait(len(sent) + 1)[-1] == {"data": 0.0}
        assert ovr.wait(len(sent) + 1)[-1] == {"data": 0}
        assert all(out.invalid == 1 and out.last == 0.0 for out in outs)


def test_speed_scaling_output_is_transient_local_on_the_controller_topic():
    with z.Router(z.free_port()) as router, z.RosNode(router.endpoint, mode="client") as node:
        out = o.SpeedScalingOutput(node, "arm_controller")
        assert out.topic == "/arm_controller/speed_scaling_input"
        ep = node.endpoints("/arm_controller/speed_scaling_input")
        assert len(ep) == 1 and ep[0].durability == "transient_local"
        assert ep[0].dds_type == "control_msgs::msg::dds_::SpeedScalingFactor_"
        with pytest.raises(ValueError, match="controller is 'a/b'"):
            o.SpeedScalingOutput(node, "a/b")
        # A controller that subscribes late (transient_local) gets the last factor from the publisher's cache.
        out.publish(0.61)
        out.publish(0.37)
        time.sleep(0.2)
        late = _Recorder()
        node.subscribe("/arm_controller/speed_scaling_input", o.SPEED_SCALING_TYPE, late, durability="transient_local")
        assert late.wait(1) == [{"factor": 0.37}]
        out.publish(0.5)
        assert late.wait(2) == [{"factor": 0.37}, {"factor": 0.5}]


def test_outputs_from_config_builds_the_live_outputs():
    cfg = pytest.importorskip("cobotsafe.monitor.config")
    cell = cfg.load_config({"outputs": [{"type": "speed_scaling", "controller": "jtc"},
                                        {"type": "float64", "topic": "/d"}, {"type": "override", "topic": "/speed_ovr"},
                                        {"type": "csv"}]})
    with z.Router(z.free_port()) as router, z.RosNode(router.endpoint, mode="client") as node:
        outs = o.outputs_from_config(cell.outputs, node)
        assert [x.name for x in outs] == ["speed_scaling /jtc/speed_scaling_input", "float64 /d",
                                          "override /speed_ovr"]
    with pytest.raises(ValueError, match=r"outputs\[0\].type = 'float64' needs a Zenoh node"):
        o.outputs_from_config(cfg.load_config({"outputs": [{"type": "float64"}]}).outputs, None)
