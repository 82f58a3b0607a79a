"""People as skeletons (docs/human.md §11, docs/design.md §17): keypoint sets, capsules, sampling, and the safety
claims against independent references on seeded scenes.

- every (link, region) of the body model is enclosed by exactly one part, and on poses the radii were not fitted
  on every covered mesh vertex lies inside its part's capsule;
- the surface samples cover every capsule surface point within the covering radius (dense random points and
  a KD-tree), the axis samples within sqrt(r_max^2 + (h/2)^2);
- on seeded scenes, the skeleton's delta (its samples with the certified allowance of the covering radius) is
  never above the dense capsule body's (the true capsules' reference), nor above the dense labelled cloud of the
  body model itself (the documented bound is 0 on the motion library's poses).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("pinocchio")
pytest.importorskip("open3d")
from scipy.spatial import cKDTree  # noqa: E402

import skeleton_reference as R  # noqa: E402
from cobotsafe.contact import ContactModel  # noqa: E402
from cobotsafe.human.keypoints import BUNDLED, keypoint_set, parse_keypoint_set, read_keypoint_set  # noqa: E402
from cobotsafe.human.skeleton import (capsule_body, keypoints_of, part_coefficients, sample_axis,  # noqa: E402
                                      sample_surface)
from cobotsafe.human.skeleton_fit import covered_vertices, enclosure_margins, fit_parts  # noqa: E402
from cobotsafe.regions import region_names  # noqa: E402


# -- keypoint sets --------------------------------------------------------------------------------
@pytest.mark.parametrize("name", BUNDLED)
def test_every_body_surface_is_enclosed_by_one_part(name):
    kset, b = keypoint_set(name), R.body()
    tri = b.triangles.reshape(-1, 3)
    labels = b.label(np.repeat(b.triangle_part, 3), tri)
    on_model = {(b.links[li], b.regions[r]) for li, r in zip(np.repeat(b.triangle_link, 3), labels)}
    covered = [c for p in kset.parts for c in p.covers]
    assert sorted(covered) == sorted(on_model), name     # each once (the reader rejects twice), none left out
    assert len(kset.names) == {"coco17": 17, "body25": 25, "mocap23": 23}[name]
    assert set(kset.links) <= set(b.links)


@pytest.mark.parametrize("name", BUNDLED)
def test_radii_enclose_the_body_on_poses_not_fitted(name):
    kset, b = keypoint_set(name), R.body()
    rng = np.random.default_rng(11)
    poses = [R.scene(rng)[2] for _ in range(40)]
    margins = enclosure_margins(b, kset, poses)
    assert margins.max() <= 0.0, (name, kset.parts[int(margins.max(axis=0).argmax())].name, margins.max())


def test_the_fitted_table_is_what_the_fit_gives():
    """The bundled [fit] table is the fit's output for the current body model and motion library (coco17: the
    other sets share the code)."""
    kset = keypoint_set("coco17")
    radius, length = fit_parts(R.body(), read_keypoint_set("coco17", require_fit=False))
    assert radius == {p.name: p.radius for p in kset.parts}
    assert length == pytest.approx({p.name: p.length for p in kset.parts}, abs=1e-4)


def test_keypoints_of_the_body_model_are_its_joints():
    """Joint keypoints are the link origins (the body model's joint centres), independently of the set's table."""
    b = R.body()
    posed = b.pose(b.configuration({"left_elbow_Z": 0.8, "right_shoulder_Z": 1.0}), b.standing(1.0, 0.2, 2.0))
    kset = keypoint_set("coco17")
    kp = keypoints_of(kset, posed)
    for kname, link in (("left_elbow", "left_lowerarm"), ("right_wrist", "right_hand"), ("left_knee", "left_lowerleg")):
        np.testing.assert_allclose(kp[kset.index(kname)], posed.translation[b.links.index(link)], atol=1e-12)


def _table(**changes):
    import tomllib
    from importlib import resources

    t = tomllib.loads(resources.files("cobotsafe").joinpath("data/keypoints/coco17.toml").read_text())
    for key, value in changes.items():
        value(t) if callable(value) else t.__setitem__(key, value)
    return t


@pytest.mark.parametrize("change, message", [
    (dict(extra=1), "unknown key(s) extra"),
    (dict(k=lambda t: t["keypoint"][1].__setitem__("name", "nose")), "keypoint 1: name = 'nose' is listed twice"),
    (dict(k=lambda t: t["keypoint"][2].__setitem__("at", [0.0, float("nan"), 0.0])), "keypoint 2: at = "),
    (dict(k=lambda t: t["part"][3].__setitem__("b", ["left_pinky"])), "part 3: b names keypoint 'left_pinky'"),
    (dict(k=lambda t: t["part"][0].__setitem__("covers", [["middle_head", "elbow"]])), "covers region 'elbow'"),
    (dict(k=lambda t: t["fit"]["radius"].pop("trunk")), "fit.radius: trunk = None: expected a finite number > 0"),
    (dict(k=lambda t: t["part"][1]["covers"].append(["middle_head", "face"])),
     "['middle_head', 'face'] is covered by parts 'head' and 'neck'"),
])
def test_bad_keypoint_sets_are_rejected_naming_the_entry(change, message):
    with pytest.raises(ValueError) as err:
        parse_keypoint_set(_table(**change), "set.toml")
    assert message in str(err.value) and str(err.value).startswith("set.toml")


def test_bad_keypoints_name_the_keypoint():
    kset = keypoint_set("coco17")
    kp = np.zeros((17, 3))
    kp[9, 1] = np.inf
    with pytest.raises(ValueError, match=r"keypoints\[9\] \(left_wrist\) = \[0.0, inf, 0.0\]: expected finite"):
        capsule_body(kset, kp)
    with pytest.raises(ValueError, match=r"shape \(16, 3\): expected \(17, 3\)"):
        capsule_body(kset, kp[:16])
    with pytest.raises(ValueError, match="scale = -1"):
        capsule_body(kset, np.zeros((17, 3)), scale=-1)


def test_part_coefficients_are_the_smallest_of_the_enclosed_regions():
    kset = keypoint_set("coco17")
    for contact in ("quasi-static", "transient"):
        model = ContactModel(contact)
        c, h, label = part_coefficients(kset, model, region_names())
        for p, part in enumerate(kset.parts):
            cs_, hs = model.coefficients(part.regions)
            assert c[p] == min(cs_) and h[p] == min(hs)
            assert model.c(region_names()[label[p]]) == c[p]
    with pytest.raises(ValueError, match="part 'head' encloses region 'skull_forehead', which the region list"):
        part_coefficients(kset, ContactModel(), ("face", "neck"))


# -- sampling -------------------------------------------------------------------------------------
def _random_capsules(rng, n=6):
    a = rng.uniform(-1, 1, (n, 3))
    b = a + rng.normal(size=(n, 3)) * rng.uniform(0, 0.4, (n, 1))
    b[0] = a[0]                                              # a sphere
    return a, b, rng.uniform(0.02, 0.2, n)


@pytest.mark.parametrize("seed", range(6))
def test_surface_samples_cover_every_surface_point_within_epsilon(seed):
    from cobotsafe.human.skeleton import CapsuleBody

    rng = np.random.default_rng(seed)
    a, b, r = _random_capsules(rng)
    kset = keypoint_set("coco17")
    eps = rng.uniform(0.005, 0.04)
    body = CapsuleBody(kset, a, b, r)
    pts, part, cover = sample_surface(body, eps)
    assert cover == eps
    ref, ref_part = R.capsule_surface_dense(a, b, r, 2e5, rng)
    for p in range(len(r)):
        # on the surface: distance to the axis segment = radius
        seg = pts[part == p]
        from cobotsafe.human.skeleton_fit import segment_distance
        np.testing.assert_allclose(segment_distance(seg, a[p], b[p]), r[p], atol=1e-12)
        dist, _ = cKDTree(seg).query(ref[ref_part == p])
        assert dist.max() <= eps, (p, dist.max(), eps)
    # the bound is not loose by much: the worst point is more than half of epsilon away
    dist, _ = cKDTree(pts).query(ref)
    assert dist.max() > 0.5 * eps


@pytest.mark.parametrize("seed", range(4))
def test_axis_samples_cover_every_surface_point_within_their_radius(seed):
    from cobotsafe.human.skeleton import CapsuleBody

    rng = np.random.default_rng(100 + seed)
    a, b, r = _random_capsules(rng)
    h = rng.uniform(0.01, 0.05)
    pts, part, cover = sample_axis(CapsuleBody(keypoint_set("coco17"), a, b, r), h)
    assert cover == pytest.approx(math.hypot(r.max(), h / 2))
    ref, ref_part = R.capsule_surface_dense(a, b, r, 5e4, rng)
    for p in range(len(r)):
        dist, _ = cKDTree(pts[part == p]).query(ref[ref_part == p])
        assert dist.max() <= math.hypot(r[p], h / 2) + 1e-12


# -- the safety claims ----------------------------------------------------------------------------
CASES = 24


@pytest.mark.parametrize("contact", ["quasi-static", "transient"])
def test_skeleton_delta_never_above_the_dense_capsule_body_or_the_body_model(contact):
    """Seeded scenes: delta(skeleton samples + certified allowance of their covering radius) <= delta(dense
    uniform points of the same capsules) and <= delta(dense labelled cloud of the body model) (bound 0)."""
    rng = np.random.default_rng(2024 if contact == "quasi-static" else 2025)
    model = ContactModel(contact)
    limited = 0
    for i in range(CASES):
        name = BUNDLED[i % len(BUNDLED)]
        kset = keypoint_set(name)
        cp, hp, _ = part_coefficients(kset, model, region_names())
        q, dq, posed = R.scene(rng)
        body = capsule_body(kset, keypoints_of(kset, posed))
        eps = float(rng.choice([0.01, 0.02, 0.03]))
        ps, ks, cover = sample_surface(body, eps)
        pa, ka, cover_a = sample_axis(body, eps)
        dense, kd = R.capsule_surface_dense(body.a, body.b, body.radius, 40000, rng)
        mp, mc, mh = R.mesh_cloud(posed, model, seed=i)
        d_surface = R.kernel_delta(q, dq, ps, cp[ks], hp[ks], cover)
        d_axis = R.kernel_delta(q, dq, pa, cp[ka], hp[ka], cover_a)
        d_capsules = R.kernel_delta(q, dq, dense, cp[kd], hp[kd], 0.0)
        d_mesh = R.kernel_delta(q, dq, mp, mc, mh, 0.0)
        where = f"case {i} ({name}, eps {eps}): surface {d_surface}, axis {d_axis}, capsules {d_capsules}, mesh {d_mesh}"
        assert d_surface <= d_capsules and d_axis <= d_capsules, where
        assert d_surface <= d_mesh and d_axis <= d_mesh, where
        limited += d_mesh < 1.0
    assert limited >= CASES // 3      # the scenes put the person within reach, not all far away


def test_a_radius_too_small_is_caught_by_the_reference():
    """The test above can fail: capsules at half their radius, sampled without the covering allowance, let delta
    exceed the body model's."""
    rng = np.random.default_rng(7)
    model = ContactModel()
    kset = keypoint_set("coco17")
    cp, hp, _ = part_coefficients(kset, model, region_names())
    above = 0
    for i in range(12):
        q, dq, posed = R.scene(rng)
        body = capsule_body(kset, keypoints_of(kset, posed), scale=0.5)
        ps, ks, _ = sample_surface(body, 0.01)
        mp, mc, mh = R.mesh_cloud(posed, model, seed=i)
        above += R.kernel_delta(q, dq, ps, cp[ks], hp[ks], 0.0) > R.kernel_delta(q, dq, mp, mc, mh, 0.0) + 1e-9
    assert above > 0


def test_the_simulators_person_as_a_skeleton_against_its_own_surface_cloud():
    """End to end on the simulator's scene: its person's keypoints through the monitor's skeleton stage (check,
    track, sample) against the simulator's dense labelled surface of the same person, Baxter on its task."""
    from cobotsafe.monitor.skeletons import SkeletonConfig, SkeletonInput
    from cobotsafe.sim.human import make_scene
    from cobotsafe.sim.params import SimParams
    from cobotsafe.sim.trajectory import build_task

    traj = build_task(R.robot(), SimParams())
    person = make_scene("baxter", 3, 6.0)
    model = ContactModel()
    stage = SkeletonInput(SkeletonConfig(), model, region_names(), 1.6)
    kset = stage.kset
    limited = 0
    for t in np.arange(0.0, 6.0, 0.25):
        q, dq, _ = traj.state(float(t))
        assert stage.offer(10.0 + t, keypoints_of(kset, person.pose(float(t)))) is None
        d_skeleton = R.kernel_delta(q, dq, stage.points, stage.c, stage.h, stage.cover)
        surface = person.surface(float(t))
        d_cloud = R.kernel_delta(q, dq, surface.points, surface.c, surface.inv_mass, 0.0)
        assert d_skeleton <= d_cloud, (t, d_skeleton, d_cloud)
        limited += d_cloud < 1.0
    assert limited > 0


def test_keypoint_errors_within_the_bound_are_covered_by_the_allowance():
    """Keypoints off by up to e_kp (each, in any direction): the samples of the measured capsules with the
    allowance of covering radius + e_kp never give a higher delta than the body model's dense cloud, nor than
    the dense capsules of the true keypoints (design.md §17: the surfaces are within e_kp)."""
    rng = np.random.default_rng(31)
    model = ContactModel()
    kset = keypoint_set("body25")
    cp, hp, _ = part_coefficients(kset, model, region_names())
    e_kp = 0.03
    for i in range(16):
        q, dq, posed = R.scene(rng)
        true = keypoints_of(kset, posed)
        off = rng.normal(size=true.shape)
        off *= (e_kp * rng.uniform(0.5, 1.0, (len(true), 1))) / np.linalg.norm(off, axis=1, keepdims=True)
        ps, ks, cover = sample_surface(capsule_body(kset, true + off), 0.02)
        d_skeleton = R.kernel_delta(q, dq, ps, cp[ks], hp[ks], cover + e_kp)
        mp, mc, mh = R.mesh_cloud(posed, model, seed=i)
        body = capsule_body(kset, true)
        dense, kd = R.capsule_surface_dense(body.a, body.b, body.radius, 40000, rng)
        assert d_skeleton <= R.kernel_delta(q, dq, mp, mc, mh, 0.0), i
        assert d_skeleton <= R.kernel_delta(q, dq, dense, cp[kd], hp[kd], 0.0), i


def test_the_keypoints_displacement_bounds_the_body_moving_after_the_frame():
    """The skeleton of frame t with the allowance of covering radius + the largest keypoint displacement until
    t + dt never gives a higher delta than the body model's dense cloud at t + dt (design.md §17: a capsule
    whose ends move by d has its surface within d; the hand turning about the wrist stays in its sphere)."""
    from cobotsafe.human.motion import MOTIONS

    rng = np.random.default_rng(41)
    model = ContactModel()
    kset = keypoint_set("coco17")
    cp, hp, _ = part_coefficients(kset, model, region_names())
    b = R.body()
    for i in range(16):
        q, dq, _ = R.scene(rng)
        traj = MOTIONS[sorted(MOTIONS)[i % len(MOTIONS)]](b, start=b.standing(), seed=R.HELD_OUT_SEEDS[i % 4])
        k = int(rng.integers(len(traj.times) - 6))
        place = b.standing(rng.uniform(0.5, 1.0), rng.uniform(-0.3, 0.3), math.pi, floor=-0.95)
        now, later = (b.pose(traj.q[j], place @ traj.base[j]) for j in (k, k + int(rng.integers(1, 6))))
        kp_now, kp_later = keypoints_of(kset, now), keypoints_of(kset, later)
        moved = float(np.linalg.norm(kp_later - kp_now, axis=1).max())
        ps, ks, cover = sample_surface(capsule_body(kset, kp_now), 0.02)
        mp, mc, mh = R.mesh_cloud(later, model, seed=i)
        assert R.kernel_delta(q, dq, ps, cp[ks], hp[ks], cover + moved) <= R.kernel_delta(q, dq, mp, mc, mh, 0.0), i
