"""The monitor with a measured stop-time curve (docs/design.md §15): the configuration's checks, the constant T_s
unchanged bit for bit, one T_s per cycle for the kernel, the allowance and the human's motion during the stop
(each cycle equal to a constant-T_s monitor at curve(r)), the speed beyond the curve, the payload classes, and
the monotonicity in T_s the proof rests on."""

from __future__ import annotations

import numpy as np
import pytest

import cobotsafe as cs
from cobotsafe.monitor import Monitor, allowance_radii, load_config
from cobotsafe.stopping.curve import StopTimeCurve, select_curve, speed_ratio

CURVE = [{"payload": 0.0, "speed_ratio": [0.2, 0.45, 0.7, 1.0], "stop_time": [0.15, 0.3, 0.42, 0.6]}]


@pytest.fixture(scope="module")
def panda():
    return cs.robots.load("panda")


def config(*, curve=None, stop_time=0.5, motion_during_stop=True, criterion="mixed", allowance="certified"):
    safety = {"criterion": criterion, "allowance": allowance, "human_motion_during_stop": motion_during_stop}
    if curve is None:
        safety["stop_time"] = stop_time
    else:
        safety["stop_time_curve"] = curve
    return load_config({"robot": {"profile": "panda"}, "safety": safety,
                        "watchdog": {"max_compute_time": 0.05, "ramp_time": 0.0}})


def cloud(robot, q, rng, n=200):
    a, b = robot.positions(q)
    k = rng.integers(len(a) // 2, len(a), n)
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1)[:, None]
    s = rng.uniform(0, 1, n)[:, None]
    points = a[k] + s * (b[k] - a[k]) + rng.uniform(0.3, 1.0, n)[:, None] * u
    return points, rng.integers(0, len(cs.region_names()), n)


def run(robot, cfg, q, dq, points, labels):
    mon = Monitor(robot, cfg, timer=lambda: 0.0)      # δ independent of this machine's load
    assert mon.joint_state(10.0, q, dq) and mon.cloud(10.0, points, labels)
    return mon.step(10.01)


def same(a, b):
    return (a.delta == b.delta and a.kernel_delta == b.kernel_delta and a.human_allowance == b.human_allowance
            and np.array_equal(a.allowance, b.allowance) and a.limiting.segment == b.limiting.segment
            and a.limiting.point == b.limiting.point)


@pytest.mark.parametrize("motion", [False, True])
@pytest.mark.parametrize("criterion", ["mixed", "ssm"])
def test_each_cycle_uses_the_curve_at_the_nominal_speed_ratio(panda, motion, criterion):
    """A cycle with the curve equals, bit for bit, a cycle with the constant T_s = curve.at(r(qdot_n)): the kernel,
    the certified allowance and the human's motion during the stop all take the same T_s."""
    rng = np.random.default_rng(24)
    with_curve = config(curve=CURVE, motion_during_stop=motion, criterion=criterion)
    curve = with_curve.safety.stop_time_curve[0]
    seen = set()
    for case in range(24):
        q = panda.random_configuration(rng)
        dq = panda.random_velocity(rng, 1.0)
        dq *= rng.uniform(0.05, 1.0) / speed_ratio(dq, panda.velocity_limit)
        t_s = curve.at(speed_ratio(dq, panda.velocity_limit))
        seen.add(t_s)
        points, labels = cloud(panda, q, rng)
        out = run(panda, with_curve, q, dq, points, labels)
        ref = run(panda, config(stop_time=t_s, motion_during_stop=motion, criterion=criterion), q, dq, points, labels)
        assert out.ok and same(out, ref), case
    assert len(seen) == 4          # every breakpoint was used


def test_constant_curve_is_the_constant_stop_time_bit_for_bit(panda):
    rng = np.random.default_rng(7)
    flat = [{"payload": 0.0, "speed_ratio": [10.0], "stop_time": [0.5]}]
    for case in range(12):
        q = panda.random_configuration(rng)
        dq = panda.random_velocity(rng, rng.uniform(0.1, 1.0))
        points, labels = cloud(panda, q, rng)
        assert same(run(panda, config(curve=flat), q, dq, points, labels),
                    run(panda, config(stop_time=0.5), q, dq, points, labels)), case


def test_default_is_the_constant_stop_time(panda):
    cfg = load_config({"robot": {"profile": "panda"}})
    assert cfg.safety.stop_time_curve == () and cfg.safety.stop_time == cs.DEFAULTS.stop_time
    assert Monitor(panda, cfg)._stop_curve is None


def test_speed_above_the_curve_stops_the_cycle(panda):
    rng = np.random.default_rng(3)
    q = panda.random_configuration(rng)
    dq = 0.9 * panda.velocity_limit
    points, labels = cloud(panda, q, rng)
    short = [{"payload": 0.0, "speed_ratio": [0.5], "stop_time": [0.3]}]
    out = run(panda, config(curve=short), q, dq, points, labels)
    assert not out.ok and out.delta == 0.0 and out.reason == "kernel_error"
    assert "speed ratio" in out.detail and "above the stop-time curve's top 0.5" in out.detail


def test_payload_classes(panda):
    curves = (StopTimeCurve(1.0, (1.0,), (0.3,)), StopTimeCurve(3.0, (1.0,), (0.5,)))
    assert select_curve(curves, 0.0).payload == 1.0
    assert select_curve(curves, 1.0).payload == 1.0
    assert select_curve(curves, 1.5).payload == 3.0
    with pytest.raises(ValueError, match=r"payload 4 kg is above every stop-time curve's payload class \(1, 3 kg\)"):
        select_curve(curves, 4.0)
    heavy = cs.robots.load("panda", payload=cs.Payload(mass=2.0))
    cfg = config(curve=[{"payload": 1.0, "speed_ratio": [1.0], "stop_time": [0.4]}])
    with pytest.raises(ValueError, match=r"payload 2 kg is above every stop-time curve's payload class"):
        Monitor(heavy, cfg)
    cfg = config(curve=[{"payload": 1.0, "speed_ratio": [1.0], "stop_time": [0.4]},
                        {"payload": 2.5, "speed_ratio": [1.0], "stop_time": [0.7]}])
    assert Monitor(heavy, cfg)._stop_curve.payload == 2.5 and cfg.safety.stop_time == 0.7


@pytest.mark.parametrize("entry, message", [
    ({"stop_time": 0.4, "stop_time_curve": CURVE}, r"safety.stop_time and safety.stop_time_curve are both given"),
    ({"stop_time_curve": []}, r"safety.stop_time_curve = \[\]: expected a non-empty array of tables"),
    ({"stop_time_curve": [1]}, r"safety.stop_time_curve\[0\] is a int: expected a table"),
    ({"stop_time_curve": [{"payload": 0, "speed_ratio": [0.5]}]}, r"stop_time_curve\[0\].stop_time is missing"),
    ({"stop_time_curve": [{"payload": 0, "speed_ratio": [0.5], "stop_time": [0.2], "x": 1}]},
     r"stop_time_curve\[0\].x: unknown key"),
    ({"stop_time_curve": [{"payload": -1, "speed_ratio": [0.5], "stop_time": [0.2]}]},
     r"stop_time_curve\[0\].payload = -1: expected a number >= 0 \[kg\]"),
    ({"stop_time_curve": [{"payload": 0, "speed_ratio": [0.5, 0.5], "stop_time": [0.2, 0.3]}]},
     r"speed_ratio\[1\] = 0.5: expected it above speed_ratio\[0\] = 0.5"),
    ({"stop_time_curve": [{"payload": 0, "speed_ratio": [0.5, 0.6], "stop_time": [0.3, 0.2]}]},
     r"stop_time\[1\] = 0.2 s: expected at least stop_time\[0\] = 0.3 s"),
    ({"stop_time_curve": [{"payload": 0, "speed_ratio": [0.5], "stop_time": [0.0]}]},
     r"stop_time\[0\] = 0.0: expected a number > 0 \[s\]"),
    ({"stop_time_curve": [{"payload": 0, "speed_ratio": [0.5], "stop_time": [float("nan")]}]},
     r"stop_time\[0\] = nan: expected a number > 0 \[s\]"),
    ({"stop_time_curve": [{"payload": 0, "speed_ratio": [0.5], "stop_time": [0.2, 0.3]}]},
     r"speed_ratio has 1 entries and stop_time 2"),
    ({"stop_time_curve": [{"payload": 0, "speed_ratio": "0.5", "stop_time": [0.2]}]},
     r"speed_ratio = '0.5': expected a non-empty array of numbers \[-\]"),
    ({"stop_time_curve": [{"payload": 0, "speed_ratio": [True], "stop_time": [0.2]}]}, r"speed_ratio\[0\] = True"),
    ({"stop_time_curve": CURVE + CURVE}, r"stop_time_curve\[1\].payload = 0 kg: payload class already given"),
])
def test_configuration_errors_name_the_key(entry, message):
    with pytest.raises(ValueError, match=message):
        load_config({"safety": entry})


def test_the_kernel_and_the_allowance_are_monotone_in_the_stop_time(panda, ci_cases):
    """The proof's step (docs/design.md §15): a longer T_s never raises delta and never shrinks the allowance, so
    T_s at the nominal speed ratio (>= the stop time at the actual speed) is on the safe side."""
    rng = np.random.default_rng(1524)
    c = cs.body_regions()["chest"].c()
    for case in range(max(20, ci_cases // 8)):
        q = panda.random_configuration(rng)
        dq = panda.random_velocity(rng, 1.0)
        points, _ = cloud(panda, q, rng, n=50)
        t1 = rng.uniform(0.05, 1.0)
        t2 = t1 * rng.uniform(1.0, 3.0)
        for criterion in ("mixed", "ssm"):
            d1 = cs.scale_robot(panda, q, dq, points, c, stop_time=t1, criterion=criterion).delta
            d2 = cs.scale_robot(panda, q, dq, points, c, stop_time=t2, criterion=criterion).delta
            assert d2 <= d1, (case, criterion, t1, t2, d1, d2)
        seg = panda.segments(q, dq)
        kw = dict(human_allowance=rng.uniform(0, 0.1), robot_time=0.03, criterion="mixed", mode="certified",
                  c_max=2.0, h_max=0.1)
        e1 = allowance_radii(np.asarray(panda.radius), seg.va, seg.vb, seg.maa, seg.mbb, stop_time=t1, **kw)
        e2 = allowance_radii(np.asarray(panda.radius), seg.va, seg.vb, seg.maa, seg.mbb, stop_time=t2, **kw)
        assert (e2 >= e1).all(), case
