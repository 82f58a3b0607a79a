"""Recordings with known stopping behaviour, to test the stopping tool (and to try it without a robot).

    rec = synthetic_stops(robot, seed=1)          # constant velocity, then a delay and a constant deceleration per joint
    rec = simulator_stops(robot, seed=1)          # the simulator's path-rate braking (cobotsafe.sim.scaling)
    write_stop_bag(rec, "stops_bag")              # /joint_states + /cobotsafe/delta (std_msgs/Float64)
    cobotsafe stopbag --source synthetic|simulator --robot panda --out BAG

synthetic_stops: each stop cruises at a constant joint velocity v (speed ratio drawn in speed_ratio), the trigger
drops to 0 at t0 (between two joint samples), each joint keeps v for the delay t_d and then decelerates at its own
constant a_j to rest: joint j stops at t_d + |v_j| / a_j after t0, having travelled |v_j| t_d + v_j^2 / (2 a_j).
Every joint moves toward its farther limit and is slowed where the stop would leave the limits.

simulator_stops: the robot runs the simulator's nominal task at path rate sigma = 1; a stop command emitted at t0
acts after params.latency, and sigma then falls at 1 / params.stop_time (PathRatePlant), so the robot stops by
t0 + latency + sigma x stop_time (exactly then, when the path is still moving at that point).

Both record `state(t)` -> (q, dq), the exact motion, for tests that check the tool against it.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, List, Optional, Tuple

import numpy as np

from ..checks import integer, number_in
from ..monitor.bag import BagWriter
from ..monitor.ros_msgs import FLOAT64, JOINT_STATE, float64_msg, joint_state_msg, seconds_to_ns

TRIGGER_TOPIC = "/cobotsafe/delta"
JOINT_TOPIC = "/joint_states"


@dataclass(frozen=True)
class KnownStop:
    trigger_time: float              # [s] t0
    speed_ratio: float               # [-] at t0
    stop_time: float                 # [s] t0 -> every joint at rest (simulator: an upper bound, see exact)
    joint_stop_time: np.ndarray      # (nq,) [s] (synthetic; the simulator's joints all share stop_time)
    joint_distance: np.ndarray       # (nq,) [rad|m] (synthetic; nan for the simulator)
    exact: bool = True               # the robot moves until stop_time (simulator: the path has not come to rest)


@dataclass
class StopRecording:
    robot: str
    joint_names: Tuple[str, ...]
    description: str
    t: np.ndarray                    # (n,) [s] joint sample times
    q: np.ndarray                    # (n, nq) [rad|m]
    dq: np.ndarray                   # (n, nq) [rad/s|m/s]
    trigger_t: np.ndarray            # (m,) [s] trigger message times
    trigger_value: np.ndarray        # (m,) [-] speed scaling (0 = stop)
    stops: List[KnownStop] = field(default_factory=list)
    state: Optional[Callable[[float], Tuple[np.ndarray, np.ndarray]]] = field(default=None, repr=False)


def _trigger_grid(start: float, end: float, rate: float, changes: List[Tuple[float, float]]):
    """Messages at `rate` [Hz] carrying the latest value of `changes` [(time, value)], plus one at each change."""
    times = np.arange(start, end, 1.0 / rate)
    change_t = np.array([c[0] for c in changes])
    change_v = np.array([c[1] for c in changes])
    t = np.union1d(times, change_t)
    idx = np.searchsorted(change_t, t, side="right") - 1
    value = np.where(idx >= 0, change_v[np.maximum(idx, 0)], 1.0)
    return t, value


def _check_rate(name: str, value) -> float:
    return number_in(name, value, "Hz", minimum=0, strict=True)


def synthetic_stops(robot, *, seed: int = 1, stops: int = 6, rate: float = 100.0, trigger_rate: float = 100.0,
                    speed_ratio: Tuple[float, float] = (0.1, 1.0), delay: Tuple[float, float] = (0.02, 0.12),
                    full_stop_time: Tuple[float, float] = (0.15, 0.5), cruise: float = 0.3, hold: float = 0.4,
                    start: float = 10.0) -> StopRecording:
    """Stops with constant deceleration per joint after a delay. full_stop_time [s]: the range of the time each
    joint needs to stop from its velocity limit (a_j = velocity_limit_j / that); delay [s]: the range of t_d."""
    rng = np.random.default_rng(integer("seed", seed))
    stops = integer("stops", stops)
    rate, trigger_rate = _check_rate("rate", rate), _check_rate("trigger_rate", trigger_rate)
    vlim, lower, upper = (np.asarray(x, dtype=float) for x in (robot.velocity_limit, robot.lower, robot.upper))
    q = 0.5 * (lower + upper)
    pieces = []   # (s, t0, release, q_s, v, t_d, a)
    s = start
    for _ in range(stops):
        r = rng.uniform(*speed_ratio)
        u = rng.uniform(-1.0, 1.0, robot.nq)
        u /= np.max(np.abs(u))
        v = r * vlim * np.abs(u)
        a = vlim / rng.uniform(*full_stop_time, robot.nq)
        t_d = rng.uniform(*delay)
        room_up, room_down = upper - q, q - lower
        sign = np.where(room_up >= room_down, 1.0, -1.0)
        room = 0.95 * np.maximum(room_up, room_down)
        travel = v * (cruise + t_d) + v * v / (2 * a)
        v = np.where(travel > room, v * room / np.maximum(travel, 1e-300), v) * sign
        t0 = s + cruise
        release = t0 + t_d + float(np.max(np.abs(v) / a)) + hold
        pieces.append((s, t0, release, q.copy(), v, t_d, a))
        q = q + v * (cruise + t_d) + np.sign(v) * v * v / (2 * a)
        s = release

    def state(t: float):
        i = max(0, min(len(pieces) - 1, int(np.searchsorted([p[0] for p in pieces], t, side="right")) - 1))
        s, t0, _, q_s, v, t_d, a = pieces[i]
        t = max(t, s)
        brake = t0 + t_d
        if t <= brake:
            return q_s + v * (t - s), v.copy()
        tau = np.minimum(t - brake, np.abs(v) / a)
        return q_s + v * (brake - s) + v * tau - np.sign(v) * a * tau * tau / 2, v - np.sign(v) * a * tau

    t = np.arange(start, s, 1.0 / rate)
    states = [state(x) for x in t]
    known = []
    for (_, t0, _, _, v, t_d, a) in pieces:
        joint_time = np.where(v != 0, t_d + np.abs(v) / a, 0.0)
        known.append(KnownStop(trigger_time=t0, speed_ratio=float(np.max(np.abs(v) / vlim)),
                               stop_time=float(joint_time.max()), joint_stop_time=joint_time,
                               joint_distance=np.abs(v) * t_d + v * v / (2 * a)))
    changes = [c for p in pieces for c in ((p[1], 0.0), (p[2], 1.0))]
    tt, tv = _trigger_grid(start, s, trigger_rate, changes)
    return StopRecording(robot=robot.name, joint_names=tuple(robot.joint_names),
                         description=f"synthetic: {stops} stops, constant deceleration per joint after a delay "
                                     f"(seed {seed})",
                         t=t, q=np.array([x[0] for x in states]), dq=np.array([x[1] for x in states]),
                         trigger_t=tt, trigger_value=tv, stops=known, state=state)


def simulator_stops(robot, *, seed: int = 1, stops: int = 5, rate: float = 100.0, params=None,
                    hold: float = 0.4, start: float = 10.0) -> StopRecording:
    """Stops of the simulator's nominal task braked by its path-rate plant (params: cobotsafe.sim.SimParams)."""
    from ..sim.params import SimParams               # optional extra [sim] (toppra)
    from ..sim.scaling import PathRatePlant
    from ..sim.trajectory import build_task

    rng = np.random.default_rng(integer("seed", seed))
    stops = integer("stops", stops)
    rate = _check_rate("rate", rate)
    params = SimParams() if params is None else params
    traj = build_task(robot, params)
    latency, stop_time = params.latency, params.stop_time
    vlim = np.asarray(robot.velocity_limit, dtype=float)
    tau0 = rng.uniform(0.0, traj.duration)
    changes: List[Tuple[float, float]] = []   # (emitted [s], delta): grows as the stops are placed

    def state(x: float):
        plant = plant_at(x)
        qn, dqn, _ = traj.state(plant.tau)
        return qn, plant.sigma * dqn

    def plant_at(x: float) -> PathRatePlant:
        """The plant from the start, every command acting a latency after it is emitted, advanced to x [s]."""
        plant = PathRatePlant(stop_time, params.ramp_up_time, sigma=1.0, command=1.0, t=start, tau=tau0)
        for when, value in changes:
            plant.schedule(when + latency, value)
        plant.advance_to(x)
        return plant

    # command schedule (emitted times), each command acting a latency later; a stop is commanded where the robot
    # moves at a speed ratio >= 0.2 (the first of 200 tries after the last release; a task that never does fails)
    t = start
    for k in range(stops):
        for _ in range(200):
            t0 = t + rng.uniform(0.3, 1.6)
            _, dq0 = state(t0)
            if np.max(np.abs(dq0) / vlim) >= 0.2:
                break
        else:
            raise ValueError(f"stop {k}: the simulated robot does not move at a speed ratio >= 0.2 after {t:.3f} s")
        release = t0 + latency + stop_time + hold
        changes += [(t0, 0.0), (release, 1.0)]
        t = release
    end = t + 0.2

    times = np.arange(start, end - 1e-9, 1.0 / rate)
    states = [state(x) for x in times]
    known = []
    for t0, value in changes:
        if value != 0.0:
            continue
        apply = t0 + latency
        sig = plant_at(apply).sigma
        done = apply + sig * stop_time
        _, dq0 = state(t0)
        exact = bool(np.max(np.abs(traj.state(plant_at(done).tau)[1])) > 1e-3)   # the path still moves at the end
        total = latency + sig * stop_time
        known.append(KnownStop(trigger_time=t0, speed_ratio=float(np.max(np.abs(dq0) / vlim)), stop_time=total,
                               joint_stop_time=np.full(robot.nq, total), joint_distance=np.full(robot.nq, np.nan),
                               exact=exact))
    tt, tv = _trigger_grid(start, end, rate, changes)
    return StopRecording(robot=robot.name, joint_names=tuple(robot.joint_names),
                         description=f"simulator: {stops} stops of the nominal task, latency {latency:g} s, path rate "
                                     f"falling at 1/{stop_time:g} s (seed {seed})",
                         t=times, q=np.array([x[0] for x in states]), dq=np.array([x[1] for x in states]),
                         trigger_t=tt, trigger_value=tv, stops=known, state=state)


def write_stop_bag(rec: StopRecording, path, *, storage: str = "mcap", distro: str = "jazzy",
                   joint_topic: str = JOINT_TOPIC, trigger_topic: str = TRIGGER_TOPIC,
                   velocity: bool = True) -> Path:
    """The recording as a rosbag2 folder: JointState (stamp = log time = sample time; velocity left empty when
    velocity=False, as some drivers do) and the trigger as std_msgs/Float64."""
    path = Path(path)
    events = sorted([(seconds_to_ns(x), 0, i) for i, x in enumerate(rec.t)] +
                    [(seconds_to_ns(x), 1, i) for i, x in enumerate(rec.trigger_t)])
    with BagWriter(path, storage=storage, distro=distro) as w:
        w.add_topic(joint_topic, JOINT_STATE)
        w.add_topic(trigger_topic, FLOAT64)
        for t_ns, kind, i in events:
            if kind == 0:
                w.write(joint_topic, t_ns, joint_state_msg(w.store, t_ns, rec.joint_names, rec.q[i],
                                                           rec.dq[i] if velocity else ()))
            else:
                w.write(trigger_topic, t_ns, float64_msg(w.store, rec.trigger_value[i]))
    return path


# ---------------------------------------------------------------------------------------------
# Command line: cobotsafe stopbag
# ---------------------------------------------------------------------------------------------
def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--source", choices=("synthetic", "simulator"), default="synthetic")
    parser.add_argument("--robot", default="panda", help="bundled robot profile (simulator: baxter or panda)")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--stops", type=int, default=6)
    parser.add_argument("--rate", type=float, default=100.0, help="joint state rate [Hz]")
    parser.add_argument("--storage", default="mcap", choices=("mcap", "sqlite3"))
    parser.add_argument("--out", required=True, help="new rosbag2 folder")


def run_from_args(args) -> int:
    from .. import robots   # optional extra [robots] (Pinocchio)

    robot = robots.load(args.robot)
    make = synthetic_stops if args.source == "synthetic" else simulator_stops
    rec = make(robot, seed=args.seed, stops=args.stops, rate=args.rate)
    path = write_stop_bag(rec, args.out, storage=args.storage)
    print(f"wrote {path}: {len(rec.t)} joint states on {JOINT_TOPIC}, {len(rec.trigger_t)} stop-trigger messages on "
          f"{TRIGGER_TOPIC}; {rec.description}")
    for k, s in enumerate(rec.stops):
        print(f"  stop {k}: t0 = {s.trigger_time:.4f} s, speed ratio {s.speed_ratio:.3f}, stop time "
              f"{s.stop_time:.4f} s{'' if s.exact else ' (upper bound: the path comes to rest first)'}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    parser = argparse.ArgumentParser(prog="cobotsafe stopbag")
    add_arguments(parser)
    sys.exit(run_from_args(parser.parse_args()))
