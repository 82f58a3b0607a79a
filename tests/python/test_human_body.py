"""The body model (cobotsafe.human.HumanBody): mapping, posing, labelled sampling, velocities.

References: the URDF XML (every visual mesh), the meshes read with the test's own STL reader and
placed by a fresh Pinocchio model (human_reference.IndependentBody), Open3D's point-to-mesh distance,
the mapping TOML evaluated from its text, and finite differences."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("pinocchio")
pytest.importorskip("open3d")

from cobotsafe.human import HumanBody, read_mapping  # noqa: E402
from cobotsafe.regions import region_names  # noqa: E402

from human_reference import (IndependentBody, distance_to_mesh, expected_region, mapping_table, rot_about,  # noqa: E402
                             urdf_visuals)


@pytest.fixture(scope="module")
def body():
    return HumanBody.load()


@pytest.fixture(scope="module")
def independent():
    return IndependentBody()


def random_q(body, rng, fraction=0.6):
    mid, half = (body.lower + body.upper) / 2, (body.upper - body.lower) / 2
    return mid + fraction * half * rng.uniform(-1, 1, body.nq)


def random_base(rng):
    T = np.eye(4)
    T[:3, :3] = rot_about(rng.normal(size=3), rng.uniform(0, np.pi))
    T[:3, 3] = rng.uniform(-2, 2, 3)
    return T


def test_mapping_covers_every_visual_mesh(body):
    visuals = urdf_visuals()
    assert len(visuals) == len(body.parts) == 23
    parts = {(body.links[k], mesh) for k, mesh, _ in body.parts}
    assert parts == set(visuals)
    table = mapping_table()
    for k, mesh, region in body.parts:
        want = [p["region"] for p in table["part"] if body.links[k] in p["links"] and p["mesh"] == mesh]
        assert want == [region]
    # every standard region is carried by some part of the body
    carried = {r for _, _, r in body.parts} | {s["region"] for p in table["part"] for s in p.get("split", [])}
    assert carried == set(region_names())


def test_samples_lie_on_the_mesh_of_their_link(body, independent, rng):
    table = mapping_table()
    for trial in range(3):
        q = random_q(body, rng)
        base = random_base(rng)
        samples = body.sample_surface(4000, rng=rng)
        cloud = samples.at(body.pose(q, base))
        meshes, frames = independent.posed(q, base)
        names = np.asarray(cloud.regions, dtype=object)[cloud.labels]
        for p, (link, mesh, tri) in enumerate(meshes):
            assert (body.links[body.parts[p][0]], body.parts[p][1]) == (link, mesh)
            mine = np.flatnonzero(samples.part == p)
            if mine.size == 0:
                continue
            d = distance_to_mesh(cloud.points[mine], tri)     # exact, float64
            assert d.max() < 1e-9, (trial, link, mesh, d.max())
            # the region the mapping gives at that place of that link
            M = frames[link]
            local = (cloud.points[mine] - M[:3, 3]) @ M[:3, :3]
            assert np.array_equal(names[mine], expected_region(table, link, mesh, local)), (link, mesh)


def test_head_split_into_face_and_skull(body, independent):
    samples = body.sample_surface(40000, rng=5)
    names = np.asarray(body.regions)[samples.labels]
    head = [p for p, (k, mesh, _) in enumerate(body.parts) if mesh == "head_mesh"][0]
    on_head = samples.part == head
    face, skull = on_head & (names == "face"), on_head & (names == "skull_forehead")
    assert face.sum() > 200 and skull.sum() > 200 and (face | skull).sum() == on_head.sum()
    assert np.all(samples.local[face, 0] >= 0.0) and np.all(samples.local[face, 1] <= 0.16)
    assert np.all((samples.local[skull, 0] < 0.0) | (samples.local[skull, 1] > 0.16))
    assert set(names[samples.part == [p for p, (k, m, _) in enumerate(body.parts) if m == "neck_mesh"][0]]) == {"neck"}


def test_sampling_is_uniform_over_the_area(body, independent):
    meshes, _ = independent.posed(np.zeros(body.nq), np.eye(4))
    area = np.array([0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1).sum()
                     for _, _, t in meshes])
    assert body.area == pytest.approx(area.sum(), rel=1e-9)
    n = 60000
    samples = body.sample_surface(n, rng=11)
    counts = np.bincount(samples.part, minlength=len(body.parts))
    p = area / area.sum()
    z = (counts - n * p) / np.sqrt(n * p * (1 - p))
    assert np.abs(z).max() < 5.0, z
    assert len(body.sample_surface(density=1000.0, rng=1)) == math.ceil(1000.0 * body.area)
    a, b = body.sample_surface(100, rng=3), body.sample_surface(100, rng=3)
    assert np.array_equal(a.local, b.local) and np.array_equal(a.labels, b.labels)


def test_standing_puts_the_soles_on_the_floor(body, independent):
    for heading in (0.0, 1.0, math.pi):
        base = body.standing(0.3, -0.2, heading, floor=-0.95)
        meshes, frames = independent.posed(np.zeros(body.nq), base)
        world = np.concatenate([t.reshape(-1, 3) for _, _, t in meshes])
        assert world[:, 2].min() == pytest.approx(-0.95, abs=1e-9)
        forward = np.array([math.cos(heading), math.sin(heading), 0.0])
        toes = np.concatenate([t.reshape(-1, 3) for link, _, t in meshes if link.endswith("_foot")])
        pelvis = frames["middle_pelvis"][:3, 3]
        assert ((toes - pelvis) @ forward).max() > 0.15                    # the toes point forward
        assert frames["middle_head"][:3, 3][2] > pelvis[2] + 0.4          # the head is up
        left = frames["left_upperleg"][:3, 3] - pelvis                     # the left leg on the left
        assert left @ np.array([-math.sin(heading), math.cos(heading), 0.0]) > 0.05


def _moved_base(base, twist, dt):
    T = base.copy()
    T[:3, :3] = rot_about(twist[3:], np.linalg.norm(twist[3:]) * dt) @ base[:3, :3] if np.any(twist[3:]) else base[:3, :3]
    T[:3, 3] = base[:3, 3] + twist[:3] * dt
    return T


def test_point_velocities_match_finite_differences(body, rng):
    samples = body.sample_surface(500, rng=rng)
    for trial in range(4):
        q, base = random_q(body, rng, 0.5), random_base(rng)
        dq = rng.uniform(-2, 2, body.nq)
        twist = np.concatenate([rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3)])
        cloud = samples.at(body.pose(q, base, dq, twist))
        eps = 1e-6
        plus = samples.at(body.pose(q + eps * dq, _moved_base(base, twist, eps))).points
        minus = samples.at(body.pose(q - eps * dq, _moved_base(base, twist, -eps))).points
        fd = (plus - minus) / (2 * eps)
        assert np.abs(cloud.velocities - fd).max() < 1e-6 * (1 + np.abs(fd).max()), trial
    # no velocities given: none returned
    assert samples.at(body.pose(q, base)).velocities is None


def test_pose_checks(body):
    q = np.zeros(body.nq)
    bad = q.copy()
    j = body.joint_names.index("left_knee_Z")
    bad[j] = -0.5
    with pytest.raises(ValueError, match=r"q\[\d+\] \(left_knee_Z\) = -0.5 rad is outside the joint limits \[0, 3.14"):
        body.pose(bad)
    with pytest.raises(ValueError, match="q has 35 entries: expected 36"):
        body.pose(q[:-1])
    nan = q.copy()
    nan[3] = np.nan
    with pytest.raises(ValueError, match=r"q\[3\] \(left_knee_Z\) = nan"):
        body.pose(nan)
    with pytest.raises(ValueError, match="base is not a rigid placement"):
        body.pose(q, np.diag([2.0, 1.0, 1.0, 1.0]))
    with pytest.raises(ValueError, match="base_twist"):
        body.pose(q, None, None, [1, 2, 3])
    with pytest.raises(ValueError, match="joint 'left_wrist'"):
        body.configuration({"left_wrist": 0.1})
    with pytest.raises(ValueError, match="either count"):
        body.sample_surface()
    with pytest.raises(ValueError, match="density = -1.0"):
        body.sample_surface(density=-1.0)


def test_mapping_errors(tmp_path):
    header, rules = read_mapping()
    good = mapping_table()
    bad_region = {**good, "part": [dict(good["part"][0], region="forehead")] + good["part"][1:]}
    with pytest.raises(ValueError, match=r"part 0.region = 'forehead': unknown region name"):
        read_mapping(bad_region)
    bad_split = {**good, "part": [dict(good["part"][0], split=[{"region": "face", "x_mn": 0.0}])] + good["part"][1:]}
    with pytest.raises(ValueError, match=r"part 0.split\[0\]: unknown key\(s\) x_mn"):
        read_mapping(bad_split)
    with pytest.raises(ValueError, match="listed twice"):
        read_mapping({**good, "part": good["part"] + [good["part"][0]]})
    missing = {**good, "part": good["part"][1:]}   # the head mesh left out
    with pytest.raises(ValueError, match=r"head_mesh.STL of link 'middle_head' has no entry in the region mapping"):
        HumanBody.load(mapping=missing)
    extra = {**good, "part": good["part"] + [{"links": ["middle_tail"], "mesh": "tail_mesh", "region": "pelvis"}]}
    with pytest.raises(ValueError, match="lists link 'middle_tail' mesh 'tail_mesh', which the URDF"):
        HumanBody.load(mapping=extra)
    path = tmp_path / "map.toml"
    path.write_text("urdf = 'x'\n[[part]\n")
    with pytest.raises(ValueError, match="map.toml: not valid TOML"):
        read_mapping(path)
