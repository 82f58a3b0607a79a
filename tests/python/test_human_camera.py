"""The simulated depth camera (cobotsafe.human.DepthCamera) against an independent raycast of the
whole posed body in world coordinates (meshes read by the test's STL reader, placed by a fresh
Pinocchio model, the test's own pinhole rays), analytic ray-capsule distances and the mapping TOML."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("pinocchio")
o3d = pytest.importorskip("open3d")

from cobotsafe.human import Capsules, DepthCamera, HumanBody, StaticOccluders, default_scene  # noqa: E402
from cobotsafe.human.camera import HUMAN, ROBOT, STATIC  # noqa: E402

from human_reference import (IndependentBody, expected_region, mapping_table, pinhole_rays,  # noqa: E402
                             segments_distance)


@pytest.fixture(scope="module")
def scene():
    return default_scene("baxter")


@pytest.fixture(scope="module")
def independent():
    return IndependentBody()


def world_raycast(independent, posed, cam):
    """Per pixel: depth of the first body hit (inf: none), the hit mesh index, the hit point [m]."""
    meshes, frames = independent.posed(posed.q, posed.base)
    scene = o3d.t.geometry.RaycastingScene()
    centre = cam.position
    for _, _, tri in meshes:
        scene.add_triangles(o3d.core.Tensor((tri.reshape(-1, 3) - centre).astype(np.float32)),
                            o3d.core.Tensor(np.arange(3 * len(tri), dtype=np.uint32).reshape(-1, 3)))
    dirs = pinhole_rays(cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy, cam.rotation)
    rays = np.concatenate([np.zeros_like(dirs), dirs], axis=1).astype(np.float32)
    res = scene.cast_rays(o3d.core.Tensor(rays))
    t = res["t_hit"].numpy().astype(np.float64)
    gid = res["geometry_ids"].numpy().astype(np.int64)
    return t, gid, centre + t[:, None] * dirs, meshes, frames, dirs


def test_visible_points_are_the_first_hits(scene, independent):
    cam, posed = scene.camera, scene.posed
    frame = cam.capture(posed)                          # no robot: every first hit of the body
    t, gid, hit, meshes, frames, _ = world_raycast(independent, posed, cam)
    ref = np.flatnonzero(np.isfinite(t) & (t >= cam.min_range) & (t <= cam.max_range))
    got = frame.cloud.index
    assert np.all(np.diff(got) > 0)                      # pixel order
    common = np.intersect1d(got, ref)
    # float32 rays may flip single grazing pixels at silhouettes
    print("pixels only in one of the two:", len(got) + len(ref) - 2 * len(common))
    assert len(common) >= len(ref) - 5 and len(common) >= len(got) - 5, (len(got), len(ref), len(common))
    pos = {p: i for i, p in enumerate(got)}
    rows = np.array([pos[p] for p in common])
    z = (frame.cloud.points[rows] - cam.position) @ cam.rotation[:, 2]
    assert np.abs(z - t[common]).max() < 1e-5            # same surface, same depth [m]
    # labels: the mapping TOML evaluated at the independent hit point of the mesh the ray met
    table = mapping_table()
    names = np.asarray(frame.cloud.regions, dtype=object)[frame.cloud.labels[rows]]
    want = np.empty(len(common), dtype=object)
    for m, (link, mesh, _) in enumerate(meshes):
        sel = np.flatnonzero(gid[common] == m)
        if sel.size:
            M = frames[link]
            want[sel] = expected_region(table, link, mesh, (hit[common[sel]] - M[:3, 3]) @ M[:3, :3])
    print("labels that differ:", (names != want).sum())
    assert (names != want).sum() <= 5, (names != want).sum()
    print(f"default scene without the robot: {len(got)} human pixels, {100 * frame.human_fraction:.2f} % of the frame")


def test_culling_gives_every_ray_result(scene):
    cam, posed = scene.camera, scene.posed
    a = cam._cast_human(posed)
    b = cam._cast_human(posed, every_ray=True)
    for x, y in zip(a, b):
        assert np.array_equal(x, y)


def test_robot_hides_what_is_behind_it(scene):
    cam, posed = scene.camera, scene.posed
    caps = scene.capsules
    free = cam.capture(posed)
    seen = cam.capture(posed, capsules=caps)
    assert seen.occluded_pixels > 100 and seen.human_pixels == len(free.cloud) - seen.occluded_pixels
    # per pixel of the robot-free frame: how close the ray (camera -> its human point) comes to each capsule axis
    p0 = np.broadcast_to(cam.position, free.cloud.points.shape)
    ratio = np.full(len(free.cloud), np.inf)
    for a, b, r in zip(caps.a, caps.b, caps.radius):
        ratio = np.minimum(ratio, segments_distance(p0, free.cloud.points, a, b) / r)
    kept = np.isin(free.cloud.index, seen.cloud.index)
    assert not kept[ratio < 0.97].any()                   # behind the robot: not returned
    assert kept[ratio > 1.0].all()                        # clear of every capsule: returned
    assert (ratio < 0.97).sum() > 100
    same = np.isin(seen.cloud.index, free.cloud.index[ratio > 1.0])
    assert np.array_equal(seen.cloud.points[same], free.cloud.points[np.isin(free.cloud.index, seen.cloud.index[same])])
    print(f"default scene: {seen.human_pixels} human pixels ({100 * seen.human_fraction:.2f} % of 512 x 424), "
          f"{seen.occluded_pixels} hidden by the robot")


def test_a_body_part_hides_what_is_behind_it():
    body = HumanBody.load()
    posed = body.pose(np.zeros(body.nq), body.standing(0.0, 0.0, math.pi))   # facing -x
    cam = DepthCamera.look_at((-2.5, 0.0, 1.3), (0.0, 0.0, 1.2))             # in front of the person
    frame = cam.capture(posed)
    samples = body.sample_surface(20000, rng=4)
    cloud = samples.at(posed)
    thorax = body.links.index("middle_thorax")
    middle = (samples.link == thorax) & (np.abs(samples.local[:, 2]) < 0.05) & (np.abs(samples.local[:, 1] - 0.05) < 0.12)
    chest, back = middle & (samples.local[:, 0] > 0.09), middle & (samples.local[:, 0] < -0.09)
    assert chest.sum() > 20 and back.sum() > 20
    u, v, z = cam.project(cloud.points)
    pix = np.floor(v).astype(int) * cam.width + np.floor(u).astype(int)
    where = {p: i for i, p in enumerate(frame.cloud.index)}
    names = frame.cloud.names
    # a visible point: its pixel returns a point of the chest within the pixel's footprint
    for i in np.flatnonzero(chest):
        j = where[pix[i]]
        assert names[j] == "chest"
        assert np.linalg.norm(frame.cloud.points[j] - cloud.points[i]) < 2 * z[i] / cam.fx + 2e-3
    # a point on the back, behind the chest: its pixel returns the front, nothing near the back point
    nearest = np.min(np.linalg.norm(frame.cloud.points[None, :, :] - cloud.points[back][:, None, :], axis=2), axis=1)
    assert nearest.min() > 0.1
    for i in np.flatnonzero(back):
        j = where[pix[i]]
        front_z = (frame.cloud.points[j] - cam.position) @ cam.rotation[:, 2]
        assert front_z < z[i] - 0.15 and names[j] in ("chest", "neck", "upper_arm", "lower_arm", "hand")


def test_noise_moves_points_along_their_rays(scene):
    cam, posed = scene.camera, scene.posed
    clean = cam.capture(posed)
    noisy = cam.capture(posed, noise_std=0.01, rng=7)
    assert np.array_equal(clean.cloud.index, noisy.cloud.index) and np.array_equal(clean.cloud.labels, noisy.cloud.labels)
    ray = pinhole_rays(cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy, cam.rotation)[clean.cloud.index]
    ray /= np.linalg.norm(ray, axis=1, keepdims=True)       # each pixel's ray through its centre
    delta = noisy.cloud.points - clean.cloud.points
    assert np.abs(np.cross(delta, ray)).max() < 1e-12
    eps = np.einsum("ij,ij->i", delta, ray)
    assert abs(eps.std() - 0.01) < 0.0005 and abs(eps.mean()) < 0.0005
    z = (clean.cloud.points - cam.position) @ cam.rotation[:, 2]
    quad = cam.capture(posed, noise_quadratic=0.002, rng=7)
    eps2 = np.einsum("ij,ij->i", quad.cloud.points - clean.cloud.points, ray) / (0.002 * z * z)
    assert abs(eps2.std() - 1.0) < 0.05
    again = cam.capture(posed, noise_std=0.01, rng=7)
    assert np.array_equal(again.cloud.points, noisy.cloud.points)


def test_depth_image_and_human_fraction(scene):
    frame = scene.capture(depth_image=True)
    plain = scene.capture()
    assert np.array_equal(frame.cloud.points, plain.cloud.points)
    src = frame.source.ravel()
    assert (src == HUMAN).sum() == frame.human_pixels
    assert np.array_equal(np.flatnonzero(src == HUMAN), frame.cloud.index)
    assert (src == ROBOT).sum() > frame.occluded_pixels
    z = (frame.cloud.points - scene.camera.position) @ scene.camera.rotation[:, 2]
    assert np.abs(frame.depth.ravel()[frame.cloud.index] - z).max() < 1e-5
    assert 0.01 < frame.human_fraction < 0.06
    print(f"default scene (Baxter, person reaching in, camera behind the robot): human pixels "
          f"{frame.human_pixels} = {100 * frame.human_fraction:.2f} % of the frame (the paper: about 2-3 %), "
          f"robot {(src == ROBOT).sum()}, hidden human {frame.occluded_pixels}")


def test_range_and_static_occluders(scene):
    cam, posed = scene.camera, scene.posed
    near = DepthCamera(cam.rotation, cam.position, max_range=1.0)
    f = near.capture(posed)
    assert f.human_pixels == 0 and f.out_of_range_pixels == len(cam.capture(posed).cloud)
    # a wall half way between the camera and the person hides everything
    mid = cam.position + 0.5 * (posed.translation[0] - cam.position)
    n = cam.rotation[:, 2]
    e1, e2 = cam.rotation[:, 0] * 5, cam.rotation[:, 1] * 5
    v = np.array([mid - e1 - e2, mid + e1 - e2, mid + e1 + e2, mid - e1 + e2])
    wall = StaticOccluders([(v, np.array([[0, 1, 2], [0, 2, 3]]))])
    g = cam.capture(posed, occluders=wall, depth_image=True)
    assert g.human_pixels == 0 and g.occluded_pixels == len(cam.capture(posed).cloud)
    assert (g.source == STATIC).all() and np.allclose(g.depth, n @ (mid - cam.position))


def test_camera_errors(scene):
    with pytest.raises(ValueError, match="camera rotation"):
        DepthCamera(np.eye(3) * 2, (0, 0, 0))
    with pytest.raises(ValueError, match="camera width = 0"):
        DepthCamera(np.eye(3), (0, 0, 0), width=0)
    with pytest.raises(ValueError, match="camera fx = -1.0"):
        DepthCamera(np.eye(3), (0, 0, 0), fx=-1.0)
    with pytest.raises(ValueError, match="camera range"):
        DepthCamera(np.eye(3), (0, 0, 0), min_range=2.0, max_range=1.0)
    with pytest.raises(ValueError, match="parallel to up"):
        DepthCamera.look_at((0, 0, 0), (0, 0, 1))
    with pytest.raises(ValueError, match="expected a PosedBody"):
        scene.camera.capture(np.zeros(3))
    with pytest.raises(ValueError, match="noise_std = -0.1"):
        scene.camera.capture(scene.posed, noise_std=-0.1)
    with pytest.raises(ValueError, match=r"capsules: radius\[1\] = -0.1 m"):
        Capsules(np.zeros((2, 3)), np.ones((2, 3)), [0.1, -0.1])
    with pytest.raises(ValueError, match=r"capsules: a\[0\]"):
        Capsules(np.full((1, 3), np.nan), np.ones((1, 3)), [0.1])
