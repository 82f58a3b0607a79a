"""cobotsafe stopping: stop events, their measurement and the fitted T_s envelope, against recordings whose
stopping behaviour is known (docs/stopping.md §4): synthetic stops (a delay, then a constant deceleration per
joint: times and distances in closed form) and the simulator's path-rate braking; the link points against an
independent dense sampling of the exact motion, and the envelope against random monotone truths."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

import cobotsafe as cs
from cobotsafe.cli import main as cobotsafe_main
from cobotsafe.monitor import Monitor, load_config
from cobotsafe.monitor.config import cell_path
from cobotsafe.stopping.cli import analyse
from cobotsafe.stopping.curve import StopTimeCurve
from cobotsafe.stopping.events import find_events
from cobotsafe.stopping.fit import envelope, fit_curves
from cobotsafe.stopping.measure import measure_event
from cobotsafe.stopping.series import TriggerSeries, joint_series, read_bag
from cobotsafe.stopping.sources import simulator_stops, synthetic_stops, write_stop_bag

pytest.importorskip("rosbags")

REST = 1e-3          # [rad/s] rest speed of the exact recordings (the tolerances below are stated for it)
CELL = {"robot": {"profile": "panda"},
        "outputs": [{"type": "float64", "topic": "/cobotsafe/delta"}, {"type": "csv"}]}


@pytest.fixture(scope="module")
def panda():
    return cs.robots.load("panda")


def measured(robot, rec, *, rest=REST, velocity=True):
    dq = rec.dq if velocity else None
    joints = joint_series(rec.t, rec.q, dq)
    trigger = TriggerSeries("/cobotsafe/delta", "std_msgs/msg/Float64", rec.trigger_t, rec.trigger_value)
    events, skipped = find_events(joints, trigger, robot.velocity_limit, rest_speed=rest, min_speed_ratio=0.05)
    return joints, [measure_event(robot, joints, e, rest_speed=rest, rest_point_speed=rest,
                                  min_point_speed=0.05) for e in events], skipped


def dense_points(robot, rec, t0, t1, step=2e-4):
    """Link-point path lengths over [t0, t1] and speeds at t0 from the exact motion, by dense positions and central
    differences (no Jacobian, no sampling of the tool)."""
    ts = np.arange(t0, t1 + step, step)
    P = []
    for t in ts:
        a, b = robot.positions(rec.state(t)[0])
        P.append(np.stack([a, b], axis=1).reshape(-1, 3))
    P = np.array(P)
    h = 1e-6
    pa = np.stack(robot.positions(rec.state(t0 + h)[0]), axis=1).reshape(-1, 3)
    pb = np.stack(robot.positions(rec.state(t0 - h)[0]), axis=1).reshape(-1, 3)
    return np.linalg.norm(np.diff(P, axis=0), axis=-1).sum(axis=0), np.linalg.norm(pa - pb, axis=1) / (2 * h)


def dense_point_stop_times(robot, rec, t0, t1, rest, step=2e-4):
    """(2L,) [s] after t0: the last time each link point moves faster than `rest` [m/s] in the exact motion
    (speeds by differences of dense positions), 0 for a point that never does."""
    ts = np.arange(t0, t1 + 2 * step, step)
    P = np.array([np.stack(robot.positions(rec.state(t)[0]), axis=1).reshape(-1, 3) for t in ts])
    speed = np.linalg.norm(np.diff(P, axis=0), axis=-1) / step          # at the midpoints
    mid = 0.5 * (ts[1:] + ts[:-1])
    moving = speed > rest
    last = np.where(moving.any(axis=0), len(mid) - 1 - np.argmax(moving[::-1], axis=0), -1)
    return np.where(last >= 0, mid[np.maximum(last, 0)] - t0, 0.0)


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("rate", [100.0, 250.0])
def test_synthetic_stops_are_recovered_within_one_sample(panda, seed, rate):
    """Tolerance (docs/stopping.md §4): a joint's stop time within [-REST/a_j, one sample period], its distance
    within REST^2/(2 a_j) + 1e-9 rad, the speed ratio at the trigger exact to 1e-9."""
    rec = synthetic_stops(panda, seed=100 * seed + int(rate), stops=5, rate=rate)
    _, ms, skipped = measured(panda, rec)
    assert not skipped and len(ms) == len(rec.stops) == 5
    period = 1.0 / rate
    for m, k in zip(ms, rec.stops):
        assert m.trigger_time == pytest.approx(k.trigger_time, abs=1e-9)
        assert m.speed_ratio == pytest.approx(k.speed_ratio, abs=1e-9)
        a = panda.velocity_limit / 0.5           # the smallest deceleration synthetic_stops draws [rad/s^2]
        err = m.joint_stop_time - k.joint_stop_time
        slow = m.joint_speed <= REST                 # a joint slower than the rest speed is at rest from the start
        assert (err[~slow] >= -REST / a.min() - 1e-9).all() and (err <= period + 1e-9).all(), (seed, err)
        assert (m.joint_stop_time[slow] <= period + 1e-9).all()
        assert -REST / a.min() - 1e-9 <= m.stop_time - k.stop_time <= period + 1e-9
        assert np.abs(m.joint_distance - k.joint_distance).max() <= REST ** 2 / a.min() + 1e-9
        assert np.allclose(m.joint_speed, np.abs(rec.state(k.trigger_time)[1]), atol=1e-9)


@pytest.mark.parametrize("seed", range(3))
def test_synthetic_link_points_against_dense_sampling(panda, seed):
    rec = synthetic_stops(panda, seed=seed, stops=3, rate=100.0)
    _, ms, _ = measured(panda, rec)
    for m, k in zip(ms, rec.stops):
        dist, speed = dense_points(panda, rec, k.trigger_time, k.trigger_time + k.stop_time)
        # the tool's path (8 linear joint steps per 100 Hz sample) vs a 5 kHz polyline of the exact motion: the
        # joint path between samples is not straight where a joint starts braking or stops (docs/stopping.md §4)
        assert np.allclose(m.point_distance, dist, rtol=1e-3, atol=1e-7), (seed, (m.point_distance - dist) / dist)
        assert np.allclose(m.point_speed, speed, rtol=1e-5, atol=1e-6)
        # a point's stop time: the first sample after its last one faster than the rest speed, one period at most late
        true_stop = dense_point_stop_times(panda, rec, k.trigger_time, k.trigger_time + k.stop_time, REST)
        err = m.point_stop_time - true_stop
        assert (err >= -4e-4).all() and (err <= 0.01 + 4e-4).all(), (seed, err)
        assert (m.point_stop_time <= m.stop_time + 1e-12).all()
        # every point of a segment travels at most S_k and starts at most at v_k: the S/v time bounds each endpoint's
        ends = m.point_distance.reshape(-1, 2).max(axis=1)
        assert (m.segment_distance >= ends - 1e-12).all()
        moving = m.segment_speed >= 0.05
        assert m.equivalent_time >= (dist.reshape(-1, 2).max(axis=1)[moving] / m.segment_speed[moving]).max() * (1 - 1e-3)


def test_velocities_from_position_differences(panda):
    """A driver that leaves JointState.velocity empty: backward differences, a stop found up to one sample late."""
    rec = synthetic_stops(panda, seed=7, stops=4, rate=200.0)
    joints, ms, _ = measured(panda, rec, rest=0.02, velocity=False)
    assert joints.velocity_source == "differences" and len(ms) == 4
    for m, k in zip(ms, rec.stops):
        early = 0.02 / (panda.velocity_limit / 0.5).min()
        assert -early - 1e-9 <= m.stop_time - k.stop_time <= 2 / 200.0 + 1e-9


def test_simulator_braking_is_recovered(panda):
    """The simulator's plant: stop = latency + sigma x T_s, up to one sample (and REST_SIM x T_s / 0.05 rad/s
    before, the path moving at >= 0.05 rad/s at the end of an exact stop); never later than that."""
    pytest.importorskip("toppra")      # the simulator's task (extra [sim])
    rest = 1e-4
    rec = simulator_stops(panda, seed=3, stops=5, rate=100.0)
    _, ms, skipped = measured(panda, rec, rest=rest)
    assert not skipped and len(ms) == 5
    for m, k in zip(ms, rec.stops):
        assert m.speed_ratio == pytest.approx(k.speed_ratio, abs=1e-3)   # linear between samples of a curved path
        assert m.stop_time <= k.stop_time + 0.01 + 1e-9
        if k.exact:
            assert m.stop_time >= k.stop_time - rest * 0.5 / 0.05 - 1e-9, (m.stop_time, k.stop_time)
        dist, speed = dense_points(panda, rec, k.trigger_time, k.trigger_time + k.stop_time + 0.01, step=1e-3)
        # q(t0) interpolated linearly on a curved path: 5e-5 m; the rest as the synthetic stops
        assert np.allclose(m.point_distance, dist, rtol=1e-3, atol=5e-5), (m.point_distance - dist)
        assert m.fit_time >= m.stop_time
    assert sum(k.exact for k in rec.stops) >= 3


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_bag_round_trip_gives_the_same_measurements(panda, tmp_path, storage):
    rec = synthetic_stops(panda, seed=11, stops=3)
    path = write_stop_bag(rec, tmp_path / "bag", storage=storage)
    joints, trigger = read_bag(path, panda.joint_names, joint_topic="/joint_states", trigger_topic="/cobotsafe/delta")
    assert np.allclose(joints.t, rec.t, atol=1e-9) and np.array_equal(joints.q, rec.q)
    _, ms, _ = measured(panda, rec)
    res = analyse([path], CELL, rest_speed=REST, rest_point_speed=REST, robot=panda)
    assert [m.stop_time for m in res.measurements] == pytest.approx([m.stop_time for m in ms], abs=1e-9)


def test_envelope_bounds_random_monotone_truths(ci_cases, base_seed):
    """Any non-decreasing true T(r): the curve is >= T at every r up to its top, not only at the samples (the
    step to the next breakpoint, docs/design.md §15); non-decreasing; at least margin_time above every sample."""
    rng = np.random.default_rng(base_seed + 24)
    for case in range(ci_cases):
        knots = np.sort(rng.uniform(0, 1.2, 6))
        values = np.cumsum(rng.exponential(0.1, 6)) + (rng.uniform(0, 0.5) if rng.random() < 0.5 else 0.0)
        jumps = rng.random() < 0.5
        def truth(r):
            return np.interp(r, knots, values) if not jumps else values[np.minimum(np.searchsorted(knots, r), 5)]
        n = int(rng.integers(1, 40))
        r = rng.uniform(0.02, 1.2, n)
        T = truth(r) * rng.uniform(0.7, 1.0, n) if rng.random() < 0.3 else truth(r)  # stops at or below the truth
        bins = int(rng.integers(1, 15))
        margin_time = float(rng.choice([0.0, 0.01]))
        points, vals = envelope(r, T, bins=bins, margin=0.0, margin_time=margin_time)
        curve = StopTimeCurve(0.0, tuple(points), tuple(vals))
        assert (np.diff(vals) >= 0).all() and curve.top == pytest.approx(r.max())
        dense = np.linspace(0.0, r.max(), 997)
        at = np.array([curve.at(x) for x in dense])
        # where the samples are the truth, the curve bounds the truth everywhere; else the samples
        if np.array_equal(T, truth(r)):
            assert (at >= truth(dense) - 1e-12).all(), (case, dense[at < truth(dense) - 1e-12][:3])
        assert all(curve.at(x) >= t + margin_time - 1e-12 for x, t in zip(r, T)), case


def test_fit_per_payload_class_margin_and_overestimate(panda):
    light = synthetic_stops(panda, seed=1, stops=6)
    heavy = synthetic_stops(panda, seed=2, stops=6, full_stop_time=(0.4, 0.8))
    _, ms_light, _ = measured(panda, light)
    _, ms_heavy, _ = measured(panda, heavy)
    for m in ms_heavy:
        object.__setattr__(m, "payload", 3.0)
    fits = fit_curves(ms_light + ms_heavy, bins=4, margin=0.1, margin_time=0.01)
    assert [f.curve.payload for f in fits] == [0.0, 3.0] and [f.events for f in fits] == [6, 6]
    for f in fits:
        assert len(f.curve.speed_ratio) <= 4
        assert (f.over >= 0.01 - 1e-12).all() and (f.over_ratio >= 1.1 - 1e-12).all()
        assert f.curve.stop_time == tuple(np.maximum.accumulate(f.curve.stop_time))
    # the heavier class is never below the lighter one where both are defined
    low, high = fits[0].curve, fits[1].curve
    for r in np.linspace(0, min(low.top, high.top), 50):
        assert high.at(r) >= low.at(r)


def test_command_line_end_to_end(panda, tmp_path, capsys):
    """stopbag -> stopping: the report's files, the cell TOML with the curve (loads, and runs a Monitor), the curve
    bounding every event."""
    assert cobotsafe_main(["stopbag", "--source", "synthetic", "--robot", "panda", "--stops", "6", "--seed", "4",
                           "--out", str(tmp_path / "bag")]) == 0
    cell = tmp_path / "cell.toml"
    cell.write_text(cell_path("panda").read_text(encoding="utf-8"), encoding="utf-8")
    out = tmp_path / "report"
    assert cobotsafe_main(["stopping", "--bag", str(tmp_path / "bag"), "--config", str(cell), "--out", str(out),
                           "--trigger-topic", "/cobotsafe/delta", "--payload", "0.5"]) == 0
    text = capsys.readouterr().out
    assert "6 stop events measured" in text
    for name in ("events.csv", "joints.csv", "points.csv", "curve.csv", "summary.json", "report.md",
                 "stop_time_curve.toml", "cell.toml", "stop_time_vs_speed.png", "stops.png", "distances.png"):
        assert (out / name).stat().st_size > 0, name
    cfg = load_config(out / "cell.toml")
    (curve,) = cfg.safety.stop_time_curve
    assert curve.payload == 0.5 and cfg.safety.stop_time == curve.max_stop_time
    snippet = tomllib.loads((out / "stop_time_curve.toml").read_text())["safety"]["stop_time_curve"][0]
    assert snippet["stop_time"] == pytest.approx(list(curve.stop_time), rel=1e-5)
    rows = np.genfromtxt(out / "events.csv", delimiter=",", names=True, dtype=None, encoding="utf-8")
    assert (rows["envelope_s"] >= rows["fit_time_s"] * 1.1 + 0.01 - 1e-5).all()
    joints = np.genfromtxt(out / "joints.csv", delimiter=",", names=True, dtype=None, encoding="utf-8")
    assert len(joints) == 6 * panda.nq
    Monitor.from_config(cfg)   # the robot's payload (0 kg) falls in the 0.5 kg class
    assert "| event |" in (out / "report.md").read_text()


# ------------------------------------------------------------------------------------------------------------------
# bad input: clear errors naming what was expected
# ------------------------------------------------------------------------------------------------------------------
def test_bag_without_joint_states(panda, tmp_path):
    from cobotsafe.monitor.bag import BagWriter
    from cobotsafe.monitor.ros_msgs import FLOAT64, float64_msg
    with BagWriter(tmp_path / "bag") as w:
        w.add_topic("/cobotsafe/delta", FLOAT64)
        w.write("/cobotsafe/delta", 10**9, float64_msg(w.store, 0.0))
    with pytest.raises(ValueError, match=r"no sensor_msgs/msg/JointState topic '/joint_states'.*measured joint states"):
        analyse([tmp_path / "bag"], CELL, robot=panda)


def test_no_stop_event(panda, tmp_path):
    rec = synthetic_stops(panda, seed=1, stops=2)
    rec.trigger_value[:] = 1.0
    write_stop_bag(rec, tmp_path / "bag")
    with pytest.raises(ValueError, match=r"no stop event found .*drop to 0 while the robot moves"):
        analyse([tmp_path / "bag"], CELL, robot=panda)


def test_trigger_missing_and_released_too_early(panda, tmp_path):
    rec = synthetic_stops(panda, seed=1, stops=2)
    write_stop_bag(rec, tmp_path / "bag")
    with pytest.raises(ValueError, match=r"no stop trigger topic '/other'"):
        analyse([tmp_path / "bag"], CELL, trigger_topic="/other", robot=panda)
    # released 50 ms after each drop: the robot is still moving, nothing to measure, each trigger says why
    rec2 = synthetic_stops(panda, seed=1, stops=2)
    for k in rec2.stops:
        after = (rec2.trigger_t > k.trigger_time + 0.05) & (rec2.trigger_t < k.trigger_time + 0.5)
        rec2.trigger_value[after] = 1.0
    write_stop_bag(rec2, tmp_path / "bag2")
    with pytest.raises(ValueError, match=r"not at rest .* before released"):
        analyse([tmp_path / "bag2"], CELL, robot=panda)


def test_config_mismatch_names_the_joint(panda, tmp_path):
    rec = synthetic_stops(panda, seed=1, stops=1)
    write_stop_bag(rec, tmp_path / "bag")
    with pytest.raises(ValueError, match=r"JointState has no joint 'ur_shoulder_pan_joint'|has no joint"):
        analyse([tmp_path / "bag"], {"robot": {"profile": "ur5"}, "outputs": CELL["outputs"]})


def test_bad_arguments(panda, tmp_path):
    rec = synthetic_stops(panda, seed=1, stops=1)
    write_stop_bag(rec, tmp_path / "bag")
    with pytest.raises(ValueError, match=r"2 payloads for 1 bags"):
        analyse([tmp_path / "bag"], CELL, payloads=[1.0, 2.0], robot=panda)
    with pytest.raises(ValueError, match=r"payload\[0\] = -1.0: expected a number >= 0 \[kg\]"):
        analyse([tmp_path / "bag"], CELL, payloads=[-1.0], robot=panda)
    with pytest.raises(ValueError, match=r"rest_speed = 0: expected a number > 0 \[rad/s\]"):
        analyse([tmp_path / "bag"], CELL, rest_speed=0, robot=panda)
    with pytest.raises(ValueError, match=r"no \[\[outputs\]\] of type float64 or speed_scaling"):
        analyse([tmp_path / "bag"], {"robot": {"profile": "panda"}, "outputs": [{"type": "csv"}]}, robot=panda)
    with pytest.raises(ValueError, match=r"at least 3"):
        joint_series([0.0, 1.0], np.zeros((2, 7)))
    with pytest.raises(ValueError, match=r"joint state 2 is stamped 1.0 s, not after the previous 1.0 s"):
        joint_series([0.0, 1.0, 1.0], np.zeros((3, 7)))


def test_command_line_errors_name_the_input(tmp_path, capsys):
    assert cobotsafe_main(["stopping", "--bag", str(tmp_path / "missing"), "--config", "panda",
                           "--out", str(tmp_path / "o")]) == 2
    assert f"bag {tmp_path / 'missing'} does not exist" in capsys.readouterr().err
    assert cobotsafe_main(["stopping", "--bag", str(tmp_path / "missing"), "--config", str(tmp_path / "no.toml"),
                           "--out", str(tmp_path / "o")]) == 2
    assert "no.toml does not exist" in capsys.readouterr().err


@pytest.mark.parametrize("kind", ["speed_scaling", "command"])
def test_other_triggers_give_the_same_events(panda, tmp_path, kind):
    """A control_msgs/SpeedScalingFactor drop, and a commanded trajectory (JointState) whose velocity goes to 0:
    the same stops as the Float64 trigger."""
    from cobotsafe.monitor.bag import BagWriter
    from cobotsafe.monitor.ros_msgs import JOINT_STATE, SPEED_SCALING_FACTOR, joint_state_msg, speed_scaling_msg
    rec = synthetic_stops(panda, seed=5, stops=3)
    msgtype = SPEED_SCALING_FACTOR if kind == "speed_scaling" else JOINT_STATE
    with BagWriter(tmp_path / "bag") as w:
        w.add_topic("/joint_states", JOINT_STATE)
        w.add_topic("/trigger", msgtype)
        events = sorted([(int(round(t * 1e9)), 0, i) for i, t in enumerate(rec.t)] +
                        [(int(round(t * 1e9)), 1, i) for i, t in enumerate(rec.trigger_t)])
        for t_ns, which, i in events:
            if which == 0:
                w.write("/joint_states", t_ns, joint_state_msg(w.store, t_ns, rec.joint_names, rec.q[i], rec.dq[i]))
            elif kind == "speed_scaling":
                w.write("/trigger", t_ns, speed_scaling_msg(w.store, rec.trigger_value[i]))
            else:   # the commanded velocity: the motion's while the trigger is 1, zero from the drop on
                t = rec.trigger_t[i]
                command = rec.state(t)[1] * (rec.trigger_value[i] > 0)
                w.write("/trigger", t_ns, joint_state_msg(w.store, t_ns, rec.joint_names, rec.state(t)[0], command))
    res = analyse([tmp_path / "bag"], CELL, trigger_topic="/trigger", rest_speed=REST, rest_point_speed=REST,
                  robot=panda)
    _, ms, _ = measured(panda, rec)
    assert len(res.measurements) == 3
    assert [m.trigger_time for m in res.measurements] == pytest.approx([m.trigger_time for m in ms], abs=1e-9)
    assert [m.stop_time for m in res.measurements] == pytest.approx([m.stop_time for m in ms], abs=1e-9)
