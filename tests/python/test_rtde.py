"""Universal Robots output: ur_rtde's RTDEIOInterface against our local RTDE endpoint on 127.0.0.1:30004.

ur_rtde's port is fixed at 30004, so the client tests need that port free; they skip with the
reason when something else listens there. The protocol tests talk to an endpoint on a free port.
"""

from __future__ import annotations

import socket
import struct
import time

import numpy as np
import pytest

pytest.importorskip("rtde_io")

from cobotsafe.monitor import rtde_endpoint as rt  # noqa: E402
from cobotsafe.monitor.ur_rtde_io import SpeedSlider  # noqa: E402


def _port_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


@pytest.fixture
def endpoint():
    if not _port_free(rt.RTDE_PORT):
        pytest.skip(f"127.0.0.1:{rt.RTDE_PORT} is taken (ur_rtde only connects to that port)")
    with rt.RTDEEndpointProcess() as ep:
        yield ep


def test_ur_rtde_client_sets_the_slider_on_our_endpoint(endpoint):
    with SpeedSlider("127.0.0.1") as slider:
        slider.set(0.37)
        slider.set(1.0)
        slider.set(0.0)
        got = endpoint.wait_for_slider(3)
    assert [c.fraction for c in got] == [0.37, 1.0, 0.0]
    log = endpoint.log()
    assert log["errors"] == []
    assert log["packages"][0] == "REQUEST_PROTOCOL_VERSION"
    # ur_rtde sets up its input recipes; the speed-slider one carries the mask and the fraction.
    slider_inputs = [values for _, _, values in log["inputs"] if "speed_slider_fraction" in values]
    assert slider_inputs and all(v["speed_slider_mask"] == 1 for v in slider_inputs)
    assert log["packages"][-1] == "CONTROL_PACKAGE_PAUSE"  # ur_rtde pauses before it disconnects


def test_speed_slider_rejects_values_outside_0_1_and_sends_nothing(endpoint):
    with SpeedSlider("127.0.0.1") as slider:
        for bad in (float("nan"), -0.1, 1.01):
            with pytest.raises(ValueError, match="speed slider fraction is"):
                slider.set(bad)
        slider.set(0.5)
        got = endpoint.wait_for_slider(1)
    assert [c.fraction for c in got] == [0.5]


def test_watchdog_stop_reaches_the_slider_as_zero(endpoint):
    """A monitor whose joint state went stale gives δ = 0 (not ok); the UR output sends 0 to the slider."""
    from cobotsafe.monitor import Monitor, load_config
    from cobotsafe.monitor.outputs import URSpeedSliderOutput

    cfg = load_config({"robot": {"profile": "panda"}, "cycle": {"rate": 100.0},
                       "watchdog": {"max_joint_age": 0.05, "max_cloud_age": 0.1, "ramp_time": 0.0}})
    robot = cfg.load_robot()
    mon = Monitor(robot, cfg, timer=lambda: 0.0)    # compute time 0: the fresh cycle is ok however busy the machine
    q = 0.5 * (robot.lower + robot.upper)
    mon.joint_state(10.0, q, 0.2 * robot.velocity_limit)
    mon.cloud(10.0, np.array([[2.0, 2.0, 2.0]]), np.array([0]))
    fresh = mon.step(10.01)
    stale = mon.step(10.5)  # 0.5 s after the last joint state: older than max_joint_age
    assert fresh.ok and fresh.delta > 0
    assert not stale.ok and stale.delta == 0.0 and stale.reason
    out = URSpeedSliderOutput("127.0.0.1")
    try:
        assert out.publish(fresh) == fresh.delta
        assert out.publish(stale) == 0.0
    finally:
        out.close()
    got = endpoint.wait_for_slider(2)
    assert [c.fraction for c in got] == [fresh.delta, 0.0]


def test_no_controller_is_a_connection_error():
    if not _port_free(rt.RTDE_PORT):
        pytest.skip(f"127.0.0.1:{rt.RTDE_PORT} is taken, so 'nothing listens there' cannot be tested")
    with pytest.raises(ConnectionError, match="127.0.0.1:30004"):
        SpeedSlider("127.0.0.1")


# ------------------------------------------------------------------ the protocol subset, byte by byte

class _Client:
    """A raw RTDE client: what the controller answers, byte by byte."""

    def __init__(self, port):
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=5)

    def send(self, kind, payload=b""):
        self.sock.sendall(struct.pack(">HB", 3 + len(payload), kind) + payload)

    def recv(self):
        head = self._exact(3)
        size, kind = struct.unpack(">HB", head)
        return kind, self._exact(size - 3)

    def _exact(self, n):
        buf = b""
        while len(buf) < n:
            chunk = self.sock.recv(n - len(buf))
            assert chunk, "endpoint closed the connection"
            buf += chunk
        return buf

    def close(self):
        self.sock.close()


def test_endpoint_speaks_the_rtde_subset():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with rt.RTDEEndpoint("127.0.0.1", port, controller_version=(5, 12, 3, 1234)) as ep:
        c = _Client(port)
        try:
            c.send(rt.REQUEST_PROTOCOL_VERSION, struct.pack(">H", 3))
            assert c.recv() == (rt.REQUEST_PROTOCOL_VERSION, b"\x00")  # version 3 refused
            c.send(rt.REQUEST_PROTOCOL_VERSION, struct.pack(">H", 2))
            assert c.recv() == (rt.REQUEST_PROTOCOL_VERSION, b"\x01")
            c.send(rt.GET_URCONTROL_VERSION)
            assert c.recv() == (rt.GET_URCONTROL_VERSION, struct.pack(">IIII", 5, 12, 3, 1234))
            c.send(rt.TEXT_MESSAGE, b"\x05hello\x04test\x02")  # no reply to a text message

            c.send(rt.CONTROL_PACKAGE_SETUP_OUTPUTS, struct.pack(">d", 50.0) + b"timestamp,no_such_variable")
            assert c.recv() == (rt.CONTROL_PACKAGE_SETUP_OUTPUTS, b"\x00DOUBLE,NOT_FOUND")
            c.send(rt.CONTROL_PACKAGE_SETUP_OUTPUTS, struct.pack(">d", 50.0) + b"timestamp,speed_scaling,actual_q")
            kind, body = c.recv()
            out_id = body[0]
            assert kind == rt.CONTROL_PACKAGE_SETUP_OUTPUTS and out_id >= 1
            assert body[1:] == b"DOUBLE,DOUBLE,VECTOR6D"
            c.send(rt.CONTROL_PACKAGE_SETUP_INPUTS, b"input_int_register_23,speed_slider_mask,speed_slider_fraction")
            kind, body = c.recv()
            in_id = body[0]
            assert kind == rt.CONTROL_PACKAGE_SETUP_INPUTS and in_id not in (0, out_id)
            assert body[1:] == b"INT32,UINT32,DOUBLE"

            c.send(rt.CONTROL_PACKAGE_START)
            assert c.recv() == (rt.CONTROL_PACKAGE_START, b"\x01")
            c.send(rt.DATA_PACKAGE, struct.pack(">BiId", in_id, 22, 1, 0.25))
            c.send(rt.DATA_PACKAGE, struct.pack(">BiId", in_id, 22, 0, 0.9))   # mask 0: slider untouched
            c.send(rt.DATA_PACKAGE, struct.pack(">Bi", in_id, 22))             # too short: an error, recorded
            stamps, scaling = [], []
            while len(stamps) < 10:
                kind, body = c.recv()
                assert kind == rt.DATA_PACKAGE and body[0] == out_id and len(body) == 1 + 8 + 8 + 48
                t, s = struct.unpack(">dd", body[1:17])
                stamps.append(t)
                scaling.append(s)
            assert all(b > a for a, b in zip(stamps, stamps[1:]))
            assert 0.5 / 50 < (stamps[-1] - stamps[0]) / 9 < 5.0 / 50  # about 50 Hz
            assert scaling[-1] == 0.25
            c.send(rt.CONTROL_PACKAGE_PAUSE)
            while True:  # data packages may still be in flight before the pause answer
                kind, body = c.recv()
                if kind == rt.CONTROL_PACKAGE_PAUSE:
                    assert body == b"\x01"
                    break
        finally:
            c.close()
        time.sleep(0.1)
        assert [cmd.fraction for cmd in ep.speed_slider] == [0.25]
        assert ep.log.text_messages == [(2, "test", "hello")]
        assert len(ep.log.errors) == 1 and "expected 16" in ep.log.errors[0]
        assert ep.log.packages[:3] == ["REQUEST_PROTOCOL_VERSION", "REQUEST_PROTOCOL_VERSION", "GET_URCONTROL_VERSION"]
