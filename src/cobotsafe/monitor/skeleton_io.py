"""Skeleton messages <-> NumPy, and the feeder that offers them to a Monitor (docs/monitor-io.md §5).

    people, ids, conf = pose_array_people(msg, kset)      # geometry_msgs/PoseArray: P x K poses, one per keypoint
    people, ids, conf = keypoints_people(msg, kset)       # cobotsafe_msgs/Keypoints: positions, ids, confidence
    feeder = make_feeder(monitor, cfg)                    # MessageFeeder + the [skeleton] topic

geometry_msgs/PoseArray: `poses` holds the K keypoints of the first person in the set's order, then those of
the next person (P = len(poses) / K; 0 poses: nobody seen); each pose's `position` is the keypoint [m] in the
robot base frame, `orientation` is ignored; person ids are their places in the array (the producer keeps each
person's place while they are tracked). cobotsafe_msgs/Keypoints (shipped in msgs/cobotsafe_msgs/msg/): the
set's name, per person an id, P x K x 3 positions [m] and P x K confidences in [0, 1] (empty: all valid). A
message that does not fit its set is rejected ("skeleton.<reason>") and poisons the skeleton stream.
"""

from __future__ import annotations

from importlib import resources
from typing import Optional, Tuple

import numpy as np

from ..human.keypoints import KeypointSet
from .ros_msgs import MessageError, MessageFeeder, header_msg, stamp_seconds

POSE_ARRAY = "geometry_msgs/msg/PoseArray"
KEYPOINTS = "cobotsafe_msgs/msg/Keypoints"
MESSAGE_TYPES = {"pose_array": POSE_ARRAY, "keypoints": KEYPOINTS}


def keypoints_msg_text() -> str:
    return resources.files("cobotsafe.monitor").joinpath(f"msgs/{KEYPOINTS}.msg").read_text(encoding="utf-8")


def register_types(store) -> None:
    """Add cobotsafe_msgs/Keypoints to a rosbags typestore (idempotent); PoseArray is a standard type."""
    if KEYPOINTS not in store.types:
        from rosbags.typesys import get_types_from_msg  # optional extra [monitor]

        store.register(get_types_from_msg(keypoints_msg_text(), KEYPOINTS))


def _people(flat: np.ndarray, kset: KeypointSet, what: str) -> np.ndarray:
    K = len(kset)
    if flat.size % (3 * K):
        raise MessageError("size", f"{what} holds {flat.size // 3} keypoints: expected a multiple of {K} (the "
                                   f"{kset.name} keypoints of each person)")
    return flat.reshape(-1, K, 3)


def pose_array_people(msg, kset: KeypointSet) -> Tuple[np.ndarray, None, None]:
    """(people (P, K, 3) [m], ids None (their places), confidence None) of a geometry_msgs/PoseArray."""
    flat = np.array([(p.position.x, p.position.y, p.position.z) for p in msg.poses], dtype=np.float64).reshape(-1)
    return _people(flat, kset, f"PoseArray with {len(msg.poses)} poses"), None, None


def keypoints_people(msg, kset: KeypointSet) -> Tuple[np.ndarray, np.ndarray, Optional[np.ndarray]]:
    """(people (P, K, 3) [m], ids (P,), confidence (P, K) or None) of a cobotsafe_msgs/Keypoints."""
    if msg.keypoint_set != kset.name:
        raise MessageError("keypoint_set", f"Keypoints message of set {msg.keypoint_set!r}: expected "
                                           f"skeleton.keypoint_set's {kset.name!r}")
    people = _people(np.asarray(msg.positions, dtype=np.float64), kset, "Keypoints.positions")
    P, K = people.shape[0], len(kset)
    ids = np.asarray(msg.ids)
    if ids.shape != (P,):
        raise MessageError("size", f"Keypoints.ids has {ids.size} entries: expected {P}, one per person")
    conf = np.asarray(msg.confidence, dtype=np.float64)
    if conf.size == 0:
        return people, ids.astype(np.int64), None
    if conf.size != P * K:
        raise MessageError("size", f"Keypoints.confidence has {conf.size} entries: expected {P * K} (people x "
                                   f"keypoints) or none")
    return people, ids.astype(np.int64), conf.reshape(P, K)


def pose_array_msg(store, t_ns: int, people, *, frame_id: str = ""):
    """A geometry_msgs/PoseArray of people (P, K, 3) [m] (identity orientations)."""
    T = store.types
    poses = [T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=float(z)),
                                          orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0))
             for x, y, z in np.asarray(people, dtype=np.float64).reshape(-1, 3)]
    return T[POSE_ARRAY](header=header_msg(store, t_ns, frame_id), poses=poses)


def keypoints_msg(store, t_ns: int, kset_name: str, people, ids=None, confidence=None, *, frame_id: str = ""):
    """A cobotsafe_msgs/Keypoints (register_types first)."""
    people = np.asarray(people, dtype=np.float64)
    P = people.shape[0] if people.ndim == 3 else 1
    ids = np.arange(P, dtype=np.uint32) if ids is None else np.asarray(ids, dtype=np.uint32)
    conf = np.zeros(0, dtype=np.float32) if confidence is None else np.asarray(confidence, dtype=np.float32).reshape(-1)
    return store.types[KEYPOINTS](header=header_msg(store, t_ns, frame_id), keypoint_set=kset_name, ids=ids,
                                  positions=people.reshape(-1), confidence=conf)


class SkeletonFeeder(MessageFeeder):
    """MessageFeeder with the [skeleton] topic; without skeleton.with_cloud the cloud topic is not read.
    frame_topics: the topics after whose messages the replay cycles (cycle.step_on_cloud)."""

    def __init__(self, monitor, config=None):
        super().__init__(monitor, config)
        cfg = monitor.config if config is None else config
        self.skeleton = cfg.skeleton
        self.kset = monitor.skeletons.kset
        if not self.skeleton.with_cloud:
            del self.types[cfg.inputs.cloud_topic]
        self.types[self.skeleton.topic] = ("skeleton.topic", MESSAGE_TYPES[self.skeleton.message])
        self.topics = set(self.types)
        self.frame_topics = ({cfg.inputs.cloud_topic} if self.skeleton.with_cloud else set()) | {self.skeleton.topic}

    def handle(self, topic: str, msg, now: float) -> Optional[str]:
        if topic == self.skeleton.topic:
            return "skeleton" if self.skeleton_msg(msg, now) else None
        if topic not in self.topics:
            return None
        return super().handle(topic, msg, now)

    def skeleton_msg(self, msg, now: float) -> bool:
        mon, sk = self.monitor, self.skeleton
        try:
            if sk.frame and msg.header.frame_id != sk.frame:
                raise MessageError("frame", f"skeleton frame_id {msg.header.frame_id!r}: expected skeleton.frame = "
                                            f"{sk.frame!r}")
            decode = pose_array_people if sk.message == "pose_array" else keypoints_people
            people, ids, conf = decode(msg, self.kset)
            stamp = stamp_seconds(msg.header)
        except MessageError as exc:
            mon.reject("skeleton", exc.reason, str(exc))
            return False
        return mon.skeleton(stamp, people, ids=ids, confidence=conf, received=now)


def make_feeder(monitor, config=None) -> MessageFeeder:
    """The feeder of a cell: SkeletonFeeder when it has a [skeleton] section, else MessageFeeder."""
    cfg = monitor.config if config is None else config
    return SkeletonFeeder(monitor, cfg) if cfg.skeleton is not None else MessageFeeder(monitor, cfg)
