"""Keypoint tracks: each person's velocity by a least-squares filter, and the checks that make a track usable.

    tracker = SkeletonTracker(kset, TrackLimits())
    frame = tracker.update(stamp, people, ids)   # people (P, K, 3) [m]; raises TrackFault(reason, detail)
    frame.people[i].scale, frame.people[i].speed  # [-] size vs the body model, [m/s] fastest keypoint or None

A frame is checked as a whole, in this order (missing keypoints in every person first, then person by person its
jumps and bones), and changes the tracks only when every person in it passes (docs/human.md §11):

- `lost`: a keypoint missing (not finite, or its confidence below TrackLimits.min_confidence);
- `bone_length`: a bone (a part whose ends differ) longer or shorter than scale x the body model's by more than
  bone_tolerance, or a new person whose size (the median bone ratio) is outside scale_range;
- `jump`: a keypoint that moved faster than max_keypoint_speed since the person's previous frame.

Velocity: per keypoint the slope of the least-squares line through its positions over the last velocity_window
seconds (the current frame included), valid once min_frames frames are in the window; a person's speed is the
largest keypoint speed. A gap longer than max_gap between a person's frames restarts the track (size measured
again, no jump check, no velocity until the window fills). A person absent from a frame is dropped.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Deque, Dict, List, Optional, Sequence, Tuple

import numpy as np

from .keypoints import KeypointSet
from .skeleton import _ends

LOST, BONE_LENGTH, JUMP = "lost", "bone_length", "jump"
TRACK_FAULTS = (LOST, BONE_LENGTH, JUMP)


class TrackFault(ValueError):
    """A frame the tracks cannot use; `reason` is one of TRACK_FAULTS."""

    def __init__(self, reason: str, message: str):
        super().__init__(message)
        self.reason = reason


@dataclass(frozen=True)
class TrackLimits:
    bone_tolerance: float = 0.25          # [-] allowed |bone / (scale * model bone) - 1|
    max_keypoint_speed: float = 6.0       # [m/s] faster between two frames: a jump (a swinging foot reaches 3)
    velocity_window: float = 0.1          # [s] the least-squares velocity's window
    min_frames: int = 3                   # [-] frames in the window before the velocity counts
    max_gap: float = 0.1                  # [s] a longer gap between a person's frames restarts the track
    scale: float = 0.0                    # [-] the person's size vs the body model; 0: measured at track start
    scale_range: Tuple[float, float] = (0.75, 1.3)   # [-] plausible measured sizes (the model is 1.75 m tall)
    min_confidence: float = 0.3           # [-] keypoints with a lower confidence are missing


@dataclass(frozen=True)
class PersonFrame:
    id: int
    keypoints: np.ndarray        # (K, 3) [m]
    scale: float                 # [-] size vs the body model (radii scale with it)
    speed: Optional[float]       # [m/s] the fastest keypoint's filtered speed; None until the window fills
    frames: int                  # [-] frames in the velocity window


@dataclass(frozen=True)
class SkeletonFrame:
    stamp: float
    people: Tuple[PersonFrame, ...]


@dataclass
class _Track:
    scale: float
    history: Deque[Tuple[float, np.ndarray]] = field(default_factory=deque)


class SkeletonTracker:
    def __init__(self, kset: KeypointSet, limits: TrackLimits = TrackLimits()):
        self.kset = kset
        self.limits = limits
        A, B = _ends(kset)
        bones = [i for i, p in enumerate(kset.parts) if not p.is_sphere]
        self._A, self._B = A[bones], B[bones]
        self._bone_names = [kset.parts[i].name for i in bones]
        self._model_length = np.array([kset.parts[i].length for i in bones])
        self._tracks: Dict[int, _Track] = {}

    def reset(self) -> None:
        self._tracks.clear()

    def _check_present(self, p: int, pid: int, kp: np.ndarray, conf: Optional[np.ndarray]) -> None:
        names = self.kset.names
        bad = ~np.isfinite(kp).all(axis=1)
        if conf is not None:
            bad |= ~(conf >= self.limits.min_confidence)
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            why = (f"confidence {conf[k]:.3g} < skeleton.min_confidence = {self.limits.min_confidence:g}"
                   if conf is not None and np.isfinite(kp[k]).all() else f"position {kp[k].tolist()}")
            raise TrackFault(LOST, f"person {pid} (entry {p}): keypoint {k} ({names[k]}) is missing: {why}")

    def _scale(self, p: int, pid: int, kp: np.ndarray, track: Optional[_Track]) -> float:
        lim = self.limits
        with np.errstate(over="ignore", invalid="ignore"):    # a huge coordinate: an infinite bone, rejected below
            length = np.linalg.norm(self._B @ kp - self._A @ kp, axis=1)
        if track is not None:
            scale = track.scale
        elif lim.scale > 0:
            scale = lim.scale
        else:
            scale = float(np.median(length / self._model_length))
            lo, hi = lim.scale_range
            if not lo <= scale <= hi:
                raise TrackFault(BONE_LENGTH, f"person {pid} (entry {p}): size {scale:.3f} x the body model "
                                              f"(median bone ratio): expected {lo:g} to {hi:g}")
        ratio = length / (scale * self._model_length)
        off = ~(np.abs(ratio - 1.0) <= lim.bone_tolerance)     # NaN (an overflowed length) is off too
        if off.any():
            b = int(np.flatnonzero(off)[0])
            raise TrackFault(BONE_LENGTH, f"person {pid} (entry {p}): bone {self._bone_names[b]} is "
                                          f"{length[b]:.4f} m, {ratio[b]:.3f} x the expected "
                                          f"{scale * self._model_length[b]:.4f} m (size {scale:.3f}): expected within "
                                          f"skeleton.bone_tolerance = {lim.bone_tolerance:g}")
        return scale

    def update(self, stamp: float, people: np.ndarray, ids: Sequence[int],
               confidence: Optional[np.ndarray] = None) -> SkeletonFrame:
        """Check and take one frame: people (P, K, 3) [m] (checked shapes, any values), ids (P,) distinct ints,
        confidence (P, K) [-] or None. Raises TrackFault; the tracks change only when the frame is taken."""
        lim = self.limits
        new: Dict[int, _Track] = {}
        out: List[PersonFrame] = []
        names = self.kset.names
        for p, pid in enumerate(ids):      # a missing keypoint first, in any person: the most basic fault
            self._check_present(p, pid, people[p], None if confidence is None else confidence[p])
        for p, pid in enumerate(ids):
            kp = people[p]
            track = self._tracks.get(pid)
            if track is not None and not (0.0 < stamp - track.history[-1][0] <= lim.max_gap):
                track = None                       # a gap: the track starts again
            if track is not None:
                t0, k0 = track.history[-1]
                with np.errstate(over="ignore", invalid="ignore"):
                    step = np.linalg.norm(kp - k0, axis=1) / (stamp - t0)
                fast = ~(step <= lim.max_keypoint_speed)
                if fast.any():
                    k = int(np.flatnonzero(fast)[0])
                    raise TrackFault(JUMP, f"person {pid} (entry {p}): keypoint {k} ({names[k]}) moved at "
                                           f"{step[k]:.3f} m/s since {t0:.6f} s: expected at most "
                                           f"skeleton.max_keypoint_speed = {lim.max_keypoint_speed:g} m/s")
            scale = self._scale(p, pid, kp, track)
            hist = deque(track.history) if track is not None else deque()
            hist.append((stamp, kp.copy()))
            while hist and stamp - hist[0][0] > lim.velocity_window:
                hist.popleft()
            speed = None
            if len(hist) >= lim.min_frames:
                t = np.array([h[0] for h in hist])
                x = np.stack([h[1] for h in hist])             # (F, K, 3)
                dt = t - t.mean()
                slope = np.einsum("f,fkj->kj", dt, x - x.mean(axis=0)) / float(dt @ dt)   # (K, 3) [m/s]
                speed = float(np.sqrt((slope * slope).sum(axis=1)).max())
            new[pid] = _Track(scale, hist)
            out.append(PersonFrame(int(pid), kp.copy(), scale, speed, len(hist)))
        self._tracks = new
        return SkeletonFrame(float(stamp), tuple(out))
