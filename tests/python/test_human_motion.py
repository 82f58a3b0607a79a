"""Scripted motions (velocities against finite differences, limits, seeds, speeds) and the swept
allowance (every point the moving human reaches within the allowance is covered, checked point by
point with KD-trees and by distance dominance for robot points)."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("pinocchio")
pytest.importorskip("open3d")
from scipy.spatial import cKDTree  # noqa: E402

from cobotsafe.contact import ContactModel  # noqa: E402
from cobotsafe.human import MOTIONS, HumanBody, LabelledCloud, allowance, reach, swept, walk_in_out  # noqa: E402

from human_reference import segment_distance  # noqa: E402


@pytest.fixture(scope="module")
def body():
    return HumanBody.load()


def rotation_log(R):
    """Rotation vector of R (|angle| < pi)."""
    angle = math.acos(max(-1.0, min(1.0, (np.trace(R) - 1) / 2)))
    if angle < 1e-12:
        return np.zeros(3)
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    return w * angle / (2 * math.sin(angle))


@pytest.mark.parametrize("name", sorted(MOTIONS))
def test_velocities_are_the_derivatives(body, name):
    start = body.standing(1.2, 0.3, 2.5)
    traj = MOTIONS[name](body, start=start, seed=4, rate=4000.0)
    dt = traj.times[1] - traj.times[0]

    def integral_matches(x, dx, tol):
        # x(t + dt) - x(t - dt) equals the integral of dx by Simpson's rule: to O(dt^5), and to
        # O(dt^2 * jump of x'') where the jerk of a minimum-jerk step switches on (x'' has a kink there)
        simpson = (dx[:-2] + 4 * dx[1:-1] + dx[2:]) * dt / 3
        assert np.abs((x[2:] - x[:-2]) - simpson).max() < tol

    integral_matches(traj.q, traj.dq, 1e-7)
    integral_matches(traj.base[:, :3, 3], traj.base_twist[:, :3], 1e-9)
    ang = np.array([rotation_log(traj.base[i + 1, :3, :3] @ traj.base[i - 1, :3, :3].T) / (2 * dt)
                    for i in range(1, len(traj) - 1, 37)])
    assert np.abs(traj.base_twist[1:-1:37, 3:] - ang).max() < 1e-5
    # per-point velocities of the posed body against the motion of the same surface points
    samples = body.sample_surface(300, rng=1)
    for i in (len(traj) // 4, len(traj) // 2, 3 * len(traj) // 4):
        v = samples.at(traj.pose(body, i)).velocities
        fdp = (samples.at(traj.pose(body, i + 1)).points - samples.at(traj.pose(body, i - 1)).points) / (2 * dt)
        assert np.abs(v - fdp).max() < 1e-3, (name, i)
    if name == "stand_sway":   # sways about the start placement
        assert np.abs(traj.base[:, :3, 3] - start[:3, 3]).max() <= 0.04
    else:
        assert np.array_equal(traj.base[0], start)


@pytest.mark.parametrize("name", sorted(MOTIONS))
def test_seeds_limits_and_speeds(body, name):
    fn = MOTIONS[name]
    a, b, c = fn(body, seed=7), fn(body, seed=7), fn(body, seed=8)
    assert np.array_equal(a.q, b.q) and np.array_equal(a.base, b.base) and a.parameters == b.parameters
    assert not (a.q.shape == c.q.shape and np.array_equal(a.q, c.q))
    samples = body.sample_surface(2000, rng=2)
    worst = 0.0
    for seed in range(6):
        traj = fn(body, seed=seed)
        assert np.all(traj.q >= body.lower - 1e-9) and np.all(traj.q <= body.upper + 1e-9)
        for i in range(0, len(traj), 3):
            v = samples.at(traj.pose(body, i)).velocities
            worst = max(worst, float(np.linalg.norm(v, axis=1).max()))
    print(f"{name}: fastest surface point over 6 seeds {worst:.2f} m/s")
    if name != "walk_in_out":   # the swinging feet of a walk move faster than the body
        assert worst <= 1.6


def test_motions_do_what_they_say(body):
    start = body.standing(1.2, 0.0, math.pi)          # facing -x
    tr = reach(body, start=start, side="right", seed=1)
    hand = body.links.index("right_hand")
    x = np.array([tr.pose(body, i).translation[hand] for i in range(len(tr))])
    assert (x[0, 0] - x[:, 0].min()) > 0.3 and abs(x[-1, 0] - x[0, 0]) < 1e-6   # forward and back
    wk = walk_in_out(body, start=start, seed=1)
    travel = wk.base[:, 0, 3]
    assert (1.2 - travel.min()) == pytest.approx(wk.parameters["distance [m]"], rel=1e-9)
    assert travel[-1] == pytest.approx(1.2, abs=1e-12)
    with pytest.raises(ValueError, match="side = 'middle'"):
        reach(body, side="middle")
    with pytest.raises(ValueError, match="rate = 0"):
        reach(body, rate=0)
    with pytest.raises(ValueError, match="start"):
        reach(body, start=np.eye(3))


# ---------------------------------------------------------------------------------------------
# Swept allowance
# ---------------------------------------------------------------------------------------------
def check_coverage(sw, future: LabelledCloud, start: LabelledCloud, c_of, h_of):
    """Every future point x (region r) within the allowance of its start position: a swept point with
    c <= c_r and 1/m_H <= h_r within a = h*sqrt(3)/2. Returns the number of points checked."""
    a = sw.spacing * math.sqrt(3) / 2
    tree = cKDTree(sw.points)
    moved = np.linalg.norm(future.points - start.points, axis=1)
    inside = moved <= sw.allowance
    hits = tree.query_ball_point(future.points[inside], a * (1 + 1e-9))
    for x, lab, near in zip(future.points[inside], future.labels[inside], hits):
        near = np.asarray(near, dtype=int)
        ok = (sw.c[near] <= c_of[lab]) & (sw.inv_human_mass[near] <= h_of[lab])
        assert ok.any(), (x, lab)
    return int(inside.sum()), int((~inside).sum())


@pytest.mark.parametrize("contact", ["quasi-static", "transient"])
def test_swept_cloud_covers_the_moving_human(body, contact):
    model = ContactModel(contact)
    c_of, h_of = model.coefficients(body.regions)
    samples = body.sample_surface(1500, rng=3)
    traj = reach(body, start=body.standing(1.2, 0.0, math.pi), seed=2, rate=30.0)
    T_r, T_s = 0.1, 0.5
    steps = int(round((T_r + T_s) * 30))
    checked = 0
    for i0 in (10, 40):   # reaching out, and at the far end
        now = samples.at(traj.pose(body, i0))
        sw = swept(now, reaction_time=T_r, stop_time=T_s, spacing=0.05, contact=model)
        assert sw.allowance == pytest.approx(1.6 * 0.6) and sw.originals == len(now)
        assert np.array_equal(sw.points[:len(now)], now.points)
        for i in range(i0 + 1, i0 + steps + 1):
            n_in, n_out = check_coverage(sw, samples.at(traj.pose(body, i)), now, c_of, h_of)
            assert n_out == 0          # nobody outruns 1.6 m/s in this reach
            checked += n_in
        # distance dominance: for robot points o outside the swept volume and every region level,
        # the nearest swept point with c <= c_r is no farther than any future point of region r
        rng = np.random.default_rng(i0)
        centre = now.points.mean(axis=0)
        dirs = rng.normal(size=(150, 3))
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        robot = centre + dirs * rng.uniform(1.2, 2.5, (150, 1))
        futures = [samples.at(traj.pose(body, i)) for i in range(i0 + 1, i0 + steps + 1)]
        for r in np.unique(now.labels):
            fut = np.concatenate([f.points[f.labels == r] for f in futures])
            near_future = cKDTree(fut).query(robot)[0]
            ok = (sw.c <= c_of[r]) & (sw.inv_human_mass <= h_of[r])
            near_swept = cKDTree(sw.points[ok]).query(robot)[0]
            assert np.all(near_swept <= near_future + 1e-12), body.regions[r]
    print(f"swept allowance ({contact}): {checked} future surface points checked, all covered")


def test_a_robot_inside_the_swept_volume_is_within_min_distance(body):
    cloud = body.sample(body.pose(np.zeros(body.nq), body.standing(1.2, 0.0, math.pi)), 2000, rng=5)
    sw = swept(cloud, reaction_time=0.1, stop_time=0.5, spacing=0.05)
    # a capsule 0.5 m in front of the chest (the person could be there before the robot stops)
    a, b, radius = np.array([0.55, -0.2, 1.3]), np.array([0.55, 0.2, 1.3]), 0.05
    assert segment_distance(cloud.points, a, b).min() - radius > 0.4
    assert segment_distance(sw.points, a, b).min() - radius < 0.05       # in the kernel's pure-PFL zone
    face = sw.labels == body.regions.index("face")
    assert face.any() and sw.c[face].max() <= ContactModel().c("face") + 1e-15


def test_swept_arguments(body):
    cloud = body.sample(body.pose(np.zeros(body.nq)), 200, rng=1)
    assert allowance(0.1, 0.5) == pytest.approx(0.96)
    assert allowance(0.1, 0.5, human_speed=2.0) == pytest.approx(1.2)
    r = swept(cloud, radius=0.2, spacing=0.04, include_cloud=False)
    assert r.originals == 0 and r.allowance == 0.2
    with pytest.raises(ValueError, match="give reaction_time and stop_time"):
        swept(cloud, stop_time=0.5)
    with pytest.raises(ValueError, match="either radius"):
        swept(cloud, radius=0.2, stop_time=0.5, reaction_time=0.1)
    with pytest.raises(ValueError, match=r"spacing = 0.1 m: half a cell diagonal \(0.0866 m\) exceeds min_distance"):
        swept(cloud, radius=0.2, spacing=0.1)
    with pytest.raises(ValueError, match="stop_time = -0.5"):
        swept(cloud, reaction_time=0.1, stop_time=-0.5)
    with pytest.raises(ValueError, match="cells"):
        swept(cloud, radius=5.0, spacing=0.005, min_distance=0.05)
