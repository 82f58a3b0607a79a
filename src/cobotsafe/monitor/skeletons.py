"""The monitor's skeleton input: the cell's [skeleton] section, and keypoints -> tracked people -> kernel points.

    [skeleton]                              # in the cell TOML (docs/monitor.md §2, docs/human.md §11)
    keypoint_set = "coco17"                 # "body25", "mocap23" or a TOML file of that schema
    topic = "/cobotsafe/skeletons"          # geometry_msgs/PoseArray or cobotsafe_msgs/Keypoints (message = ...)
    with_cloud = false                      # true: the labelled cloud is needed too, and both are fused

Monitor.skeleton(stamp, people, ids=..., confidence=...) offers one frame (every person seen at that stamp);
SkeletonInput checks it (cobotsafe.human.track: lost keypoints, bone lengths, jumps -> the frame is rejected and
the skeleton stream poisoned, hence delta = 0 with reason invalid_skeleton), builds each person's capsules and
samples them once (the cycle copies the points). `allowance` is the human allowance e_h of the skeleton's
points: every true surface point of every person is within e_h of a sample at the time delta acts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Optional, Tuple

import numpy as np

from ..checks import flag, integer_in, known_dotted_keys, number_in, one_of, ros_topic, text
from ..human.keypoints import BUNDLED, KeypointSet, read_keypoint_set
from ..human.skeleton import capsule_body, part_coefficients, sample_axis, sample_surface
from ..human.track import SkeletonTracker, TrackFault, TrackLimits

MESSAGES = ("pose_array", "keypoints")
SAMPLINGS = ("surface", "axis")


@dataclass(frozen=True)
class SkeletonConfig:
    keypoint_set: str = "coco17"            # bundled set name or path of a keypoint-set TOML
    topic: str = "/cobotsafe/skeletons"     # input topic
    message: str = "pose_array"             # "pose_array" (geometry_msgs/PoseArray) or "keypoints" (cobotsafe_msgs)
    frame: str = ""                         # expected header.frame_id ("" = not checked)
    with_cloud: bool = False                # also read inputs.cloud_topic and fuse both (both needed each cycle)
    sampling: str = "surface"               # "surface": capsule surfaces; "axis": capsule axes (docs/design.md §17)
    epsilon: float = 0.02                   # [m] surface: covering radius; axis: the samples' spacing
    keypoint_error: float = 0.02            # [m] bound on each keypoint's position error (the producer's accuracy)
    radius_margin: float = 0.0              # [m] added to every capsule radius
    max_age: float = 0.1                    # [s] a skeleton frame older than this at a cycle -> delta = 0
    speed_margin: float = 0.5               # [m/s] added to the measured speed (its change within the allowance)
    bone_tolerance: float = 0.25            # [-] track check, cobotsafe.human.track.TrackLimits
    max_keypoint_speed: float = 6.0         # [m/s] track check: faster between frames is a jump
    velocity_window: float = 0.1            # [s] least-squares velocity window
    min_frames: int = 3                     # [-] frames in the window before the measured speed is used
    scale: float = 0.0                      # [-] person's size vs the body model; 0: measured at track start
    min_confidence: float = 0.3             # [-] keypoints message: lower confidence = missing keypoint
    max_people: int = 8                     # [-] more people in one frame: rejected (sizes the buffers)

    def limits(self) -> TrackLimits:
        return TrackLimits(bone_tolerance=self.bone_tolerance, max_keypoint_speed=self.max_keypoint_speed,
                           velocity_window=self.velocity_window, min_frames=self.min_frames,
                           max_gap=self.max_age, scale=self.scale, min_confidence=self.min_confidence)


def parse_skeleton(raw: Mapping, base: Optional[Path], rate: float = 0.0, inputs=None) -> Optional[SkeletonConfig]:
    """The [skeleton] section (None when absent); ValueError naming the dotted key. rate [Hz]: cycle.rate, whose
    period may not exceed skeleton.max_age (a dropped frame must stop the robot within one period); inputs: the
    cell's InputConfig, whose topics skeleton.topic may not reuse."""
    if "skeleton" not in raw:
        return None
    sec = raw["skeleton"]
    if not isinstance(sec, Mapping):
        raise ValueError(f"skeleton is a {type(sec).__name__}: expected a table [skeleton]")
    known_dotted_keys("skeleton", sec, SkeletonConfig.__dataclass_fields__)
    d = SkeletonConfig()

    def num(key, unit, minimum, strict=False, maximum=None):
        return number_in(f"skeleton.{key}", sec.get(key, getattr(d, key)), unit, minimum=minimum, strict=strict,
                         maximum=maximum)

    kset = text("skeleton.keypoint_set", sec.get("keypoint_set", d.keypoint_set))
    if kset not in BUNDLED:
        p = Path(kset).expanduser()
        kset = str(p if p.is_absolute() or base is None else base / p)
    try:
        read_keypoint_set(kset)
    except ValueError as exc:
        raise ValueError(f"skeleton.keypoint_set = {sec.get('keypoint_set')!r}: {exc}") from None
    cfg = SkeletonConfig(
        keypoint_set=kset, topic=ros_topic("skeleton.topic", sec.get("topic", d.topic)),
        message=one_of("skeleton.message", sec.get("message", d.message), MESSAGES),
        frame=text("skeleton.frame", sec.get("frame", d.frame), empty=True),
        with_cloud=flag("skeleton.with_cloud", sec.get("with_cloud", d.with_cloud), "true or false"),
        sampling=one_of("skeleton.sampling", sec.get("sampling", d.sampling), SAMPLINGS),
        epsilon=num("epsilon", "m", 0.001, maximum=0.2), keypoint_error=num("keypoint_error", "m", 0.0),
        radius_margin=num("radius_margin", "m", 0.0), max_age=num("max_age", "s", 0.0, strict=True),
        speed_margin=num("speed_margin", "m/s", 0.0), bone_tolerance=num("bone_tolerance", "-", 0.0, strict=True),
        max_keypoint_speed=num("max_keypoint_speed", "m/s", 0.0, strict=True),
        velocity_window=num("velocity_window", "s", 0.0, strict=True),
        min_frames=integer_in("skeleton.min_frames", sec.get("min_frames", d.min_frames), minimum=2, maximum=1000),
        scale=num("scale", "-", 0.0), min_confidence=num("min_confidence", "-", 0.0, maximum=1.0),
        max_people=integer_in("skeleton.max_people", sec.get("max_people", d.max_people), minimum=1, maximum=1000))
    if inputs is not None:
        for key in ("joint_state_topic", "nominal_topic", "cloud_topic"):
            if getattr(inputs, key) == cfg.topic:
                raise ValueError(f"skeleton.topic = {cfg.topic!r} is also inputs.{key}: expected a topic of its own")
    if rate > 0 and 1.0 / rate > cfg.max_age:
        raise ValueError(f"skeleton.max_age = {cfg.max_age:g} s is shorter than the cycle period 1 / cycle.rate = "
                         f"{1.0 / rate:g} s: expected max_age >= the period (a dropped frame must stop the robot "
                         f"within one period)")
    return cfg


class SkeletonInput:
    """Checks, tracks and samples skeleton frames for one Monitor (not thread-safe, like the Monitor)."""

    def __init__(self, config: SkeletonConfig, contact, regions: Tuple[str, ...], human_speed: float):
        self.config = config
        self.kset: KeypointSet = read_keypoint_set(config.keypoint_set)
        self.tracker = SkeletonTracker(self.kset, config.limits())
        self._c_part, self._h_part, self._label_part = part_coefficients(self.kset, contact, regions)
        self._human_speed = human_speed     # [m/s] the ISO 13855 default, for people without a valid velocity
        self.points = np.empty((0, 3))      # the current frame's samples [m], c [sqrt(N m)], 1/m_H [1/kg], labels
        self.c = np.empty(0)
        self.h = np.empty(0)
        self.labels = np.empty(0, dtype=np.int32)
        self.cover = 0.0                    # [m] covering radius of the samples
        self.speeds: Tuple[float, ...] = () # [m/s] per person: the speed the allowance uses
        self.people = 0

    @property
    def count(self) -> int:
        return len(self.points)

    def _arrays(self, people, ids, confidence):
        K = len(self.kset)
        try:
            arr = np.asarray(people, dtype=np.float64)
        except (TypeError, ValueError):
            return None, ("shape", f"keypoints of type {type(people).__name__}: expected (P, {K}, 3) numbers [m]")
        if arr.ndim == 2:
            arr = arr[None]
        if arr.ndim != 3 or arr.shape[1:] != (K, 3):
            return None, ("shape", f"keypoints have shape {arr.shape}: expected (P, {K}, 3) or ({K}, 3) [m], the "
                                   f"{self.kset.name} keypoints of P people")
        P = arr.shape[0]
        if P > self.config.max_people:
            return None, ("shape", f"{P} people in one frame: expected at most skeleton.max_people = "
                                   f"{self.config.max_people}")
        given = list(range(P)) if ids is None else ids
        ids_arr = np.asarray(given).reshape(-1)
        ids = [int(i) for i in ids_arr] if ids_arr.dtype.kind in "iu" or ids_arr.size == 0 else None
        if ids is None or len(ids) != P or len(set(ids)) != P:
            return None, ("ids", f"ids = {ids_arr.tolist()[:20]}: expected {P} distinct integers (one per person)")
        if confidence is not None:
            try:
                conf = np.asarray(confidence, dtype=np.float64)
            except (TypeError, ValueError):
                conf = None
            if conf is None or conf.size != P * K:
                return None, ("shape", f"confidence of shape {np.shape(confidence)}: expected ({P}, {K}) values "
                                       f"in [0, 1] (one per keypoint of each person)")
            confidence = conf.reshape(P, K)
        return (arr, ids, confidence), None

    def offer(self, stamp: float, people, ids=None, confidence=None) -> Optional[Tuple[str, str]]:
        """Check and take one frame; (reason, detail) when it is rejected (the previous frame is gone either way:
        the caller poisons the stream)."""
        self._set(np.empty((0, 3)), np.empty(0, dtype=np.int64), 0.0, ())   # the previous frame is gone
        parsed, bad = self._arrays(people, ids, confidence)
        if bad is not None:
            return bad
        arr, ids, conf = parsed
        try:
            frame = self.tracker.update(stamp, arr, ids, conf)
        except TrackFault as exc:
            self.tracker.reset()     # a track that failed a check is not trusted again: it starts afresh
            return exc.reason, str(exc)
        cfg = self.config
        pts, part = [], []
        cover = 0.0
        speeds = []
        for person in frame.people:
            body = capsule_body(self.kset, person.keypoints, scale=person.scale, margin=cfg.radius_margin)
            if cfg.sampling == "surface":
                p, k, eps = sample_surface(body, cfg.epsilon)
            else:
                p, k, eps = sample_axis(body, cfg.epsilon)
            pts.append(p)
            part.append(k)
            cover = max(cover, eps)
            speeds.append(self._human_speed if person.speed is None else person.speed + cfg.speed_margin)
        self._set(np.concatenate(pts) if pts else np.empty((0, 3)),
                  np.concatenate(part) if part else np.empty(0, dtype=np.int64), cover, tuple(speeds))
        return None

    def _set(self, points, part, cover: float, speeds) -> None:
        """The current frame's samples, their coefficients and labels (all at once: never of two frames)."""
        self.points = points
        self.c, self.h, self.labels = self._c_part[part], self._h_part[part], self._label_part[part]
        self.cover, self.speeds, self.people = cover, speeds, len(speeds)

    def allowance(self, time: float, stop_time: float, motion_during_stop: bool) -> float:
        """[m] e_h of the skeleton's points: each person's speed over `time` [s] (age + latency; + T_s with
        human_motion_during_stop), the largest over the people, + the samples' covering radius + the keypoint
        error (a keypoint off by e moves every capsule point by at most e: the ends are means of keypoints)."""
        span = time + (stop_time if motion_during_stop else 0.0)
        move = max(self.speeds) * span if self.speeds else 0.0
        return move + self.cover + self.config.keypoint_error
