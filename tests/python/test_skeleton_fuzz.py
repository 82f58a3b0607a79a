"""Fuzzing the skeleton messages (docs/fuzzing.md's habits): geometry_msgs/PoseArray and cobotsafe_msgs/Keypoints
built with random people counts, keypoint values (NaN, inf, huge, scaled, jittered), ids and confidences, through
the SkeletonFeeder into a fresh Monitor.

Oracle, written here from docs/monitor-io.md §1 and docs/human.md §11: the feeder never raises; a message whose
shape does not fit the set (poses not a multiple of K, ids or confidences of the wrong length, another set's name,
more than max_people people, repeated ids) is rejected as size / keypoint_set / shape / ids; one with a missing
keypoint (not finite, confidence < 0.3) as lost; otherwise it is accepted exactly when the person's size (median
bone ratio to the body model, bones from the set's parts) is in [0.75, 1.3] and every bone within 25 % of size x
the model's, and then the monitor's points are finite, one person's samples each, and a cycle gives a delta in
[0, 1].
"""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

pytest.importorskip("pinocchio")

from cobotsafe.human.keypoints import keypoint_set  # noqa: E402
from cobotsafe.human.skeleton import capsule_body, keypoints_of, sample_surface  # noqa: E402
from cobotsafe.monitor import Monitor, load_config  # noqa: E402
from cobotsafe.monitor.config import cell_path  # noqa: E402
from cobotsafe.monitor.ros_msgs import header_msg, typestore  # noqa: E402
from cobotsafe.monitor.skeleton_io import SkeletonFeeder, keypoints_msg, pose_array_msg, register_types  # noqa: E402
from fuzzing import budget, no_hang  # noqa: E402

import skeleton_reference as R  # noqa: E402

KSET = keypoint_set("coco17")
K = len(KSET)
STORE = typestore("jazzy")
register_types(STORE)
SPECIAL = [math.nan, math.inf, -math.inf, 1e300, -1e300, 0.0]


def _neutral():
    b = R.body()
    return keypoints_of(KSET, b.pose(np.zeros(b.nq), b.standing(0.9, 0.0, math.pi, floor=-0.95)))


NEUTRAL = _neutral()


def _cell(message):
    raw = tomllib.loads(cell_path("baxter_skeleton").read_text())
    raw["outputs"] = []
    raw["skeleton"]["message"] = message
    return load_config(raw)


CELLS = {m: _cell(m) for m in ("pose_array", "keypoints")}


@st.composite
def people(draw):
    P = draw(st.integers(0, 3))
    out = []
    for p in range(P):
        kp = NEUTRAL + [0.0, 0.7 * p, 0.0]
        scale = draw(st.sampled_from([1.0, 1.0, 0.6, 0.8, 1.2, 1.4]))
        kp = kp.mean(axis=0) + scale * (kp - kp.mean(axis=0))
        jitter = draw(st.sampled_from([0.0, 0.0, 0.01, 0.2]))
        if jitter:
            kp = kp + np.random.default_rng(draw(st.integers(0, 1000))).normal(0, jitter, kp.shape)
        for _ in range(draw(st.integers(0, 2))):
            kp[draw(st.integers(0, K - 1)), draw(st.integers(0, 2))] = draw(st.sampled_from(SPECIAL))
        out.append(kp)
    return np.array(out).reshape(P, K, 3)


@st.composite
def messages(draw):
    kind = draw(st.sampled_from(["pose_array", "keypoints"]))
    pp = draw(people())
    P = len(pp)
    extra = draw(st.sampled_from([0, 0, 0, 1, K - 1]))           # stray poses: not a multiple of K
    flat = np.concatenate([pp.reshape(-1, 3), np.zeros((extra, 3))])
    t_ns = int(50e9)
    if kind == "pose_array":
        return kind, pose_array_msg(STORE, t_ns, flat, frame_id="base"), dict(P=P, extra=extra, ids=None, conf=None,
                                                                             name="coco17", flat=flat)
    ids = draw(st.sampled_from(["ok", "short", "repeat"]))
    ids = {"ok": list(range(P)), "short": list(range(max(0, P - 1))), "repeat": [3] * P}[ids]
    conf = draw(st.sampled_from(["none", "ok", "low", "short"]))
    conf = {"none": None, "ok": np.ones(P * K), "short": np.ones(max(0, P * K - 1)),
            "low": np.where(np.arange(P * K) == 5, 0.1, 1.0)}[conf]
    name = draw(st.sampled_from(["coco17", "coco17", "body25"]))
    msg = STORE.types["cobotsafe_msgs/msg/Keypoints"](
        header=header_msg(STORE, t_ns, "base"), keypoint_set=name, ids=np.asarray(ids, dtype=np.uint32),
        positions=flat.reshape(-1), confidence=np.zeros(0, np.float32) if conf is None else conf.astype(np.float32))
    return kind, msg, dict(P=P, extra=extra, ids=ids, conf=conf, name=name, flat=flat)


def _bones_ok(kp):
    A = [np.mean(kp[list(p.a)], axis=0) for p in KSET.bones()]
    B = [np.mean(kp[list(p.b)], axis=0) for p in KSET.bones()]
    with np.errstate(all="ignore"):
        length = np.array([np.linalg.norm(b - a) for a, b in zip(A, B)])
        ratio = length / np.array([p.length for p in KSET.bones()])
        scale = float(np.median(ratio))
        return 0.75 <= scale <= 1.3 and bool(np.all(np.abs(ratio / scale - 1.0) <= 0.25))


@given(messages())
@budget(150)
def test_fuzz_skeleton_messages(case):
    kind, msg, info = case
    mon = Monitor(R.robot(), CELLS[kind], timer=lambda: 0.0)
    feeder = SkeletonFeeder(mon)
    with no_hang():
        got = feeder.handle(mon.config.skeleton.topic, msg, 50.0)
    P, extra = info["P"], info["extra"]
    rejected = mon.rejected
    shape_bad = (extra % K != 0 if kind == "pose_array" else
                 (info["name"] != "coco17" or extra % K != 0 or len(info["ids"]) != P
                  or (info["conf"] is not None and len(info["conf"]) != P * K)))
    if shape_bad:
        assert got is None and set(rejected) <= {"skeleton.size", "skeleton.keypoint_set"} and rejected
        return
    people_ = info["flat"].reshape(-1, K, 3)
    if kind == "keypoints" and len(set(info["ids"])) != P:
        assert got is None and rejected == {"skeleton.ids": 1}
        return
    lost = [(~np.isfinite(p).all(axis=1)).any() for p in people_]
    if kind == "keypoints" and info["conf"] is not None:
        lost = [lo or (info["conf"][i * K:(i + 1) * K] < 0.3).any() for i, lo in enumerate(lost)]
    if any(lost):
        assert got is None and rejected == {"skeleton.lost": 1}
        return
    if all(_bones_ok(p) for p in people_):
        assert got == "skeleton" and not rejected, rejected
        sk = mon.skeletons
        assert np.isfinite(sk.points).all() and sk.people == P
        sizes = [len(sample_surface(capsule_body(KSET, p, scale=s), 0.02)[0]) for p, s in zip(people_, _scales(people_))]
        assert sk.count == sum(sizes)
        mon.joint_state(50.0, np.zeros(R.robot().nq), np.zeros(R.robot().nq))
        out = mon.step(50.001)
        assert out.ok and 0.0 <= out.delta <= 1.0
    else:
        assert got is None and rejected == {"skeleton.bone_length": 1}, rejected


def _scales(people_):
    out = []
    for kp in people_:
        A = [np.mean(kp[list(p.a)], axis=0) for p in KSET.bones()]
        B = [np.mean(kp[list(p.b)], axis=0) for p in KSET.bones()]
        length = np.array([np.linalg.norm(b - a) for a, b in zip(A, B)])
        out.append(float(np.median(length / np.array([p.length for p in KSET.bones()]))))
    return out
