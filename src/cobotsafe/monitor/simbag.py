"""Simulator scenes as ROS 2 bags: the robot on its nominal task and the person seen by the depth camera.

    rec = record_scene("baxter", seed=1, duration=5.0)        # SimRecording (in memory)
    write_bag(rec, "scene_bag", storage="mcap")               # or "sqlite3"
    cobotsafe simbag --robot baxter --duration 5 --out scene_bag [--storage sqlite3]

The robot runs its nominal pick-and-place cycle at full speed (cobotsafe.sim.trajectory.build_task, path rate
1: the recording is open loop, the monitor's delta is evaluated, not applied). The person is the simulator's
(cobotsafe.sim.human.make_scene, slowed to peak_speed [m/s] for every body point), seen at cloud_rate by the
depth camera with the robot's capsules occluding, each point labelled with its body region (code = index into
`regions`, default the standard table order of the bundled cells).

Topics (the bundled cells' input mapping): /joint_states (sensor_msgs/JointState: q, and qdot = qdot_n since
the path rate is 1) and /cobotsafe/nominal_joint_states (q_n, qdot_n) at joint_rate; /cobotsafe/human_cloud
(sensor_msgs/PointCloud2: x, y, z FLOAT32 and label UINT16) at cloud_rate; with keypoint_set, also
/cobotsafe/skeletons at cloud_rate (geometry_msgs/PoseArray or cobotsafe_msgs/Keypoints: the keypoints of the
same person's body model, exactly, cobotsafe.human.skeleton.keypoints_of). Header stamps are the sample times;
the log (receipt) time adds joint_delay / cloud_delay. Times start at `start` [s] (ROS time must be >= 0).
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import List, Optional, Sequence, Tuple

import numpy as np

import cobotsafe as cs

from ..checks import integer, real
from ..regions import region_names
from ..sim.human import make_scene
from ..sim.params import SimParams
from ..sim.trajectory import build_task
from .bag import BagWriter
from .ros_msgs import JOINT_STATE, POINT_CLOUD2, cloud_msg, joint_state_msg, seconds_to_ns
from .skeleton_io import MESSAGE_TYPES, keypoints_msg, pose_array_msg, register_types


BASE_FRAMES = {"baxter": "base", "panda": "panda_link0"}   # the robot base frame the clouds are given in


@dataclass(frozen=True)
class SimFrame:
    stamp_ns: int            # [ns] capture time (header stamp)
    log_ns: int              # [ns] receipt time (bag log time)
    points: np.ndarray       # (N, 3) float32 [m] robot base frame (as written to the bag)
    labels: np.ndarray       # (N,) uint16 region codes into SimRecording.regions


@dataclass(frozen=True)
class SimJoint:
    stamp_ns: int            # [ns] sample time (header stamp)
    log_ns: int              # [ns] receipt time
    q: np.ndarray            # (nq,) [rad] joint positions (measured = nominal: path rate 1)
    dq: np.ndarray           # (nq,) [rad/s] nominal joint velocity qdot_n


@dataclass(frozen=True)
class SimSkeleton:
    stamp_ns: int            # [ns] capture time (the cloud's)
    log_ns: int              # [ns] receipt time
    keypoints: np.ndarray    # (1, K, 3) float64 [m] robot base frame: the person's keypoints


@dataclass
class SimRecording:
    robot: str
    joint_names: Tuple[str, ...]
    regions: Tuple[str, ...]
    scene: str                                     # description of the person
    max_point_speed: float                         # [m/s] bound on the person's point speed
    joints: List[SimJoint] = field(default_factory=list)
    frames: List[SimFrame] = field(default_factory=list)
    frame_id: str = "base"
    topics: Tuple[str, str, str] = ("/joint_states", "/cobotsafe/nominal_joint_states", "/cobotsafe/human_cloud")
    skeletons: List[SimSkeleton] = field(default_factory=list)
    keypoint_set: str = ""                         # "" = no skeleton topic
    skeleton_topic: str = "/cobotsafe/skeletons"
    skeleton_message: str = "pose_array"           # or "keypoints" (cobotsafe_msgs/Keypoints)


def record_scene(robot_name: str = "baxter", *, seed: int = 1, duration: float = 5.0, cloud_rate: float = 30.0,
                 joint_rate: float = 100.0, cloud_delay: float = 0.02, joint_delay: float = 0.002,
                 start: float = 100.0, peak_speed: Optional[float] = 0.25, regions: Optional[Sequence[str]] = None,
                 task_offset: float = 0.0, frame_id: Optional[str] = None, robot=None, scene=None,
                 keypoint_set: Optional[str] = None, skeleton_message: str = "pose_array") -> SimRecording:
    """Sample the simulator's scene: joint states at joint_rate [Hz], camera clouds at cloud_rate [Hz] over
    `duration` [s]. task_offset [s]: where in the nominal cycle the recording starts. keypoint_set: also the
    person's keypoints of that set with every cloud (skeleton_message "pose_array" or "keypoints")."""
    # cobotsafe.checks: real numbers (Python or NumPy, not bool or str), an integer seed (the simulator's person)
    seed = integer("seed", seed)
    for name, v in (("duration", duration), ("cloud_rate", cloud_rate), ("joint_rate", joint_rate)):
        v = real(name, v, "a number > 0")
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"{name} = {v!r}: expected a number > 0")
    duration, cloud_rate, joint_rate = float(duration), float(cloud_rate), float(joint_rate)
    for name, v in (("start", start), ("cloud_delay", cloud_delay), ("joint_delay", joint_delay)):
        if not real(name, v, "a time >= 0 [s]") >= 0:
            raise ValueError(f"{name} = {v!r}: expected a time >= 0 [s]")
    start, cloud_delay, joint_delay = float(start), float(cloud_delay), float(joint_delay)
    task_offset = real("task_offset", task_offset, "a time [s] (int or float, not bool)")
    if peak_speed is not None:
        peak_speed = real("peak_speed", peak_speed, "a speed > 0 [m/s] or None")
    robot = cs.robots.load(robot_name) if robot is None else robot
    frame_id = BASE_FRAMES.get(robot_name, "base") if frame_id is None else frame_id
    params = SimParams()
    traj = build_task(robot, params)
    person = make_scene(robot_name, seed, duration + 1.0, peak_speed=peak_speed, cameras=1) if scene is None else scene
    regions = tuple(region_names() if regions is None else regions)
    code = {r: i for i, r in enumerate(regions)}
    rec = SimRecording(robot=robot_name, joint_names=tuple(robot.joint_names), regions=regions, scene=person.name,
                       max_point_speed=float(person.max_point_speed), frame_id=frame_id)
    kset = None
    if keypoint_set is not None:
        from ..human.keypoints import keypoint_set as _kset
        from ..human.skeleton import keypoints_of

        if skeleton_message not in MESSAGE_TYPES:
            raise ValueError(f"skeleton_message = {skeleton_message!r}: expected one of {', '.join(MESSAGE_TYPES)}")
        kset = _kset(keypoint_set)
        rec.keypoint_set, rec.skeleton_message = kset.name, skeleton_message
    radius = np.asarray(robot.radius, dtype=float)
    for k in range(int(np.floor(duration * joint_rate + 1e-9)) + 1):
        t = k / joint_rate
        q, dq, _ = traj.state(task_offset + t)
        stamp = seconds_to_ns(start + t)
        rec.joints.append(SimJoint(stamp, stamp + seconds_to_ns(joint_delay), q, dq))
    for k in range(int(np.floor(duration * cloud_rate + 1e-9)) + 1):
        t = k / cloud_rate
        a, b = robot.positions(traj.q(task_offset + t))
        cloud = person.visible(t, (a, b, radius))
        names = np.asarray(cloud.regions)
        missing = sorted(set(names.tolist()) - set(code))
        if missing:
            raise ValueError(f"the scene labels points {missing[0]!r}, which `regions` does not list")
        labels = np.array([code[n] for n in names.tolist()], dtype=np.uint16)
        stamp = seconds_to_ns(start + t)
        rec.frames.append(SimFrame(stamp, stamp + seconds_to_ns(cloud_delay),
                                   np.asarray(cloud.points, dtype=np.float32), labels))
        if kset is not None:
            rec.skeletons.append(SimSkeleton(stamp, stamp + seconds_to_ns(cloud_delay),
                                             keypoints_of(kset, person.pose(t))[None]))
    return rec


def write_bag(rec: SimRecording, path, *, storage: str = "mcap", distro: str = "jazzy",
              topics: Optional[Tuple[str, str, str]] = None) -> Path:
    """Write the recording as a rosbag2 folder (messages in log-time order). topics: (joint states, nominal joint
    states, cloud), default rec.topics."""
    joint_topic, nominal_topic, cloud_topic = rec.topics if topics is None else topics
    path = Path(path)
    events = [(j.log_ns, 0, i) for i, j in enumerate(rec.joints)] + [(f.log_ns, 1, i) for i, f in enumerate(rec.frames)]
    events += [(k.log_ns, 2, i) for i, k in enumerate(rec.skeletons)]
    events.sort()
    with BagWriter(path, storage=storage, distro=distro) as w:
        store = w.store
        w.add_topic(joint_topic, JOINT_STATE)
        w.add_topic(nominal_topic, JOINT_STATE)
        w.add_topic(cloud_topic, POINT_CLOUD2)
        if rec.skeletons:
            register_types(store)
            w.add_topic(rec.skeleton_topic, MESSAGE_TYPES[rec.skeleton_message])
        for log_ns, kind, i in events:
            if kind == 0:
                j = rec.joints[i]
                w.write(joint_topic, log_ns, joint_state_msg(store, j.stamp_ns, rec.joint_names, j.q, j.dq))
                w.write(nominal_topic, log_ns, joint_state_msg(store, j.stamp_ns, rec.joint_names, j.q, j.dq))
            elif kind == 2:
                k = rec.skeletons[i]
                msg = (pose_array_msg(store, k.stamp_ns, k.keypoints, frame_id=rec.frame_id)
                       if rec.skeleton_message == "pose_array" else
                       keypoints_msg(store, k.stamp_ns, rec.keypoint_set, k.keypoints, frame_id=rec.frame_id))
                w.write(rec.skeleton_topic, log_ns, msg)
            else:
                f = rec.frames[i]
                w.write(cloud_topic, log_ns, cloud_msg(store, f.stamp_ns, f.points, f.labels, frame_id=rec.frame_id))
    return path


# ---------------------------------------------------------------------------------------------
# Command line
# ---------------------------------------------------------------------------------------------
def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--robot", default="baxter", choices=("baxter", "panda"))
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--duration", type=float, default=5.0, help="recorded time [s]")
    parser.add_argument("--storage", default="mcap", choices=("mcap", "sqlite3"))
    parser.add_argument("--distro", default="jazzy", choices=("jazzy", "humble"))
    parser.add_argument("--peak-speed", type=float, default=0.25, help="the person's point speed bound [m/s]")
    parser.add_argument("--keypoints", default=None, choices=("coco17", "body25", "mocap23"),
                        help="also the person's keypoints of this set on /cobotsafe/skeletons")
    parser.add_argument("--skeleton-message", default="pose_array", choices=("pose_array", "keypoints"),
                        help="geometry_msgs/PoseArray or cobotsafe_msgs/Keypoints")
    parser.add_argument("--out", required=True, help="new rosbag2 folder")


def run_from_args(args) -> int:
    try:
        rec = record_scene(args.robot, seed=args.seed, duration=args.duration, peak_speed=args.peak_speed,
                           keypoint_set=args.keypoints, skeleton_message=args.skeleton_message)
        path = write_bag(rec, args.out, storage=args.storage, distro=args.distro)
    except ValueError as exc:
        print(f"cobotsafe simbag: {exc}", file=sys.stderr)
        return 1
    points = sum(len(f.points) for f in rec.frames)
    print(f"wrote {path}: {len(rec.joints)} joint states x 2 topics, {len(rec.frames)} clouds "
          f"({points / max(1, len(rec.frames)):.0f} points per frame on average), {args.storage}; person: {rec.scene}"
          + (f"; {len(rec.skeletons)} skeletons ({rec.keypoint_set}, {rec.skeleton_message}) on {rec.skeleton_topic}"
             if rec.skeletons else ""))
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="cobotsafe simbag", description=__doc__.split("\n\n")[0])
    add_arguments(parser)
    return run_from_args(parser.parse_args(argv))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
