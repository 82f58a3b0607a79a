"""The closed-loop simulation (cobotsafe.sim): the nominal task, the path-rate plant, the independent audits,
the latency/deceleration guarantee, determinism, and `reproduce` end to end with the summary.json schema.

Every safety claim is checked against a computation that does not share the code under test: the audit
against the kernel on random states, the plant against an explicit Euler integration of its rule, the
executed motion's joint accelerations by finite differences, the speed at contact from the definition.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

pytest.importorskip("pinocchio")
pytest.importorskip("toppra")
pytest.importorskip("open3d")

import cobotsafe as cs  # noqa: E402
from cobotsafe import samples  # noqa: E402
from cobotsafe.sim import audit  # noqa: E402
from cobotsafe.sim.human import HumanCloud, make_scene, SPEED_BOUND  # noqa: E402
from cobotsafe.sim.params import CRITERIA, SimParams  # noqa: E402
from cobotsafe.sim.scaling import PathRatePlant, SafetyFunction  # noqa: E402
from cobotsafe.sim.simulate import simulate  # noqa: E402
from cobotsafe.sim.trajectory import build_task, joint_limits  # noqa: E402

SEED = 7
# The frozen, wholly seen person is the premise itself: no allowance for motion or for unseen parts.
STILL = dict(human_speed=0.0, perception_gap=0.0)


@pytest.fixture(scope="module")
def baxter():
    return cs.robots.load("baxter")


@pytest.fixture(scope="module")
def task(baxter):
    return build_task(baxter, SimParams())


class FrozenScene:
    """The simulation's person held still at time t0 (velocities zero) and seen whole (every surface sample,
    no occlusion): the premise of the guarantee, which is about the robot side, not about perception."""

    def __init__(self, inner, t0):
        self.inner, self.t0 = inner, t0
        self.name = f"{inner.name}, frozen at {t0:.2f} s, seen whole"
        self.max_point_speed = 0.0

    def visible(self, t, capsules):
        return self.surface(t)

    def surface(self, t):
        s = self.inner.surface(self.t0)
        return HumanCloud(s.points, s.regions, s.c, s.inv_mass, np.zeros_like(s.points))

    def allowance(self, cloud, radius):
        return self.inner.allowance(cloud, radius)


@pytest.fixture(scope="module")
def frozen_reach():
    """The person with the right/left hand furthest into the shared workspace during the first reach."""
    scene = make_scene("baxter", SEED, 12.0, station=dict(distance=1.2))   # close: the hand enters the robot's path
    start, kind, length = next(item for item in scene.schedule if item[1] == "reach")
    times = np.linspace(start, start + length, 40)
    t0 = min(times, key=lambda t: scene.surface(t).points[:, 0].min())
    return FrozenScene(scene, float(t0))


# ---------------------------------------------------------------------------------------------
# The nominal task
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["baxter", "panda"])
def test_task_within_joint_limits(name):
    robot = cs.robots.load(name)
    params = SimParams()
    traj = build_task(robot, params)
    vmax, anom, _ = joint_limits(robot, params)
    taus, q, qd, qdd = traj.sample(0.001)
    assert traj.duration > 1.0
    assert (q >= robot.lower - 1e-9).all() and (q <= robot.upper + 1e-9).all()
    assert (np.abs(qd) <= vmax * (1 + 1e-6)).all(), np.abs(qd / vmax).max()
    assert (np.abs(qdd) <= anom * (1 + 1e-6)).all(), np.abs(qdd / anom).max()
    # continuous and cyclic: the end of the cycle is where it starts, at rest
    assert np.allclose(traj.q(0.0), traj.q(np.nextafter(traj.duration, 0)), atol=1e-9)
    assert np.allclose(traj.state(0.0)[1], 0, atol=1e-9)
    # finite differences of q agree with the reported velocity (same nominal time base)
    h = 1e-5
    for tau in np.linspace(0.05, traj.duration - 0.05, 23):
        fd = (traj.q(tau + h) - traj.q(tau - h)) / (2 * h)
        assert np.allclose(fd, traj.state(tau)[1], atol=2e-4), tau


def test_joint_limits_reject_braking_beyond_capability(baxter):
    with pytest.raises(ValueError, match="accel_per_velocity"):
        SimParams(accel_per_velocity=1.0).check()


# ---------------------------------------------------------------------------------------------
# The path-rate plant: bounded deceleration, exact integration
# ---------------------------------------------------------------------------------------------
def test_plant_matches_euler_integration_and_rate_bounds():
    rng = np.random.default_rng(3)
    T_s, T_up = 0.5, 0.4
    plant = PathRatePlant(T_s, T_up)
    t = 0.0
    for _ in range(30):
        t += rng.uniform(0.02, 0.3)
        plant.schedule(t, float(rng.choice([0.0, 1.0, rng.uniform()])))
    commands = list(plant.pending)
    # the rule, integrated independently with tiny Euler steps
    dt, sigma, tau, cmd, k = 1e-5, 0.0, 0.0, 0.0, 0
    euler = []
    grid = np.arange(0.0, t + 0.5, 0.05)
    g = 0
    for i in range(int((t + 0.5) / dt) + 1):
        now = i * dt
        while k < len(commands) and commands[k][0] <= now:
            cmd = commands[k][1]
            k += 1
        while g < len(grid) and grid[g] <= now:
            euler.append((sigma, tau))
            g += 1
        rate = (1 / T_up) if cmd > sigma else (-1 / T_s)
        step = rate * dt
        new = sigma + step
        if (cmd - sigma) * (cmd - new) <= 0:
            new = cmd
        tau += 0.5 * (sigma + new) * dt
        sigma = new
    prev = None
    for (s_ref, tau_ref), tg in zip(euler, grid):
        plant.advance_to(tg)
        assert abs(plant.sigma - s_ref) < 1e-4
        assert abs(plant.tau - tau_ref) < 1e-4
        if prev is not None:
            rate = (plant.sigma - prev) / 0.05
            assert -1 / T_s - 1e-9 <= rate <= 1 / T_up + 1e-9
        prev = plant.sigma


def test_executed_joint_accelerations_within_capability(baxter, task, frozen_reach):
    """Brakes and ramps of the path rate never ask the joints for more than their capability."""
    params = SimParams(duration=5.0, **STILL)
    run = simulate("baxter", "ssm", SEED, params, scene=frozen_reach, trajectory=task)
    _, _, capability = joint_limits(baxter, params)
    plant = PathRatePlant(params.stop_time, params.ramp_up_time)
    for when, delta in zip(run.decision_t + params.latency, run.decision_delta):
        plant.schedule(when, delta)
    h = 1e-3
    ts = np.arange(0.0, params.duration, h)
    q = []
    for t in ts:
        plant.advance_to(t)
        q.append(task.q(plant.tau))
    q = np.array(q)
    acc = (q[2:] - 2 * q[1:-1] + q[:-2]) / h ** 2
    assert (np.abs(acc) <= capability * 1.02 + 0.05).all(), np.abs(acc / capability).max()
    assert run.sigma.min() < 0.5 < run.sigma.max()      # the run did brake and run


# ---------------------------------------------------------------------------------------------
# The independent audit
# ---------------------------------------------------------------------------------------------
def _random_cases(robot, seed: int, trials: int = 3):
    """(trial, q, dq, points, c, 1/m_H) of seeded random states with a person in front (Panda: moved into its
    workspace), half the points with a free 40 kg human mass."""
    rng = np.random.default_rng(seed)
    for trial in range(trials):
        q, dq = samples.robot_state(robot, rng)
        pts, c, _, _ = samples.visible_person(rng, 800)
        if robot.name == "panda":
            q = robot.random_configuration(rng)
            pts = pts - [0.5, 0.0, -0.4]
        yield trial, q, dq, pts, c, np.where(rng.random(len(pts)) < 0.5, 0.0, 1 / 40)


@pytest.mark.parametrize("name", ["baxter", "panda"])
@pytest.mark.parametrize("inertia", ["exact", "constant"])
def test_dense_audit_agrees_with_the_kernel(name, inertia):
    robot = cs.robots.load(name, inertia=inertia)
    for trial, q, dq, pts, c, h in _random_cases(robot, 11):
        st = audit.robot_state(robot, q, dq)
        for crit in ("pfl", "ssm", "mixed"):
            res = cs.scale_robot(robot, q, dq, pts, c, impact_model="two_body", stop_time=0.5, min_distance=0.05, criterion=crit,
                                 inv_human_mass=h)
            dense = audit.dense_delta(st, pts, c, h, crit, 0.5, 0.05)
            # dense sampling can only find values attained: never below the exact optimum
            assert dense.delta >= res.delta * (1 - 1e-9) - 1e-12, (trial, crit)
            # and it finds it (pfl with mixed 1/m_H: the kernel's documented lower bound, min over h)
            assert dense.delta <= res.delta * (1 + 1e-6) + 1e-9, (trial, crit, dense.delta, res.delta)


@pytest.mark.parametrize("name", ["baxter", "panda"])
def test_dense_energy_audit_agrees_with_the_kernel(name):
    """The audit's energy model (formed here: blocks v v^T from the Jacobians, c / sqrt(qd^T B qd) from Pinocchio's
    CRBA) against the kernel's impact_model="energy", every criterion, near and far points (the pure-PFL zone
    included)."""
    robot = cs.robots.load(name)
    for trial, q, dq, pts, c, h in _random_cases(robot, 23):     # the energy bound holds for any human mass
        st = audit.robot_state(robot, q, dq, impact_model="energy")
        W = dq @ robot.mass_matrix(q) @ dq
        assert st.energy_scale == pytest.approx(1 / math.sqrt(W), rel=1e-12)
        for crit in ("pfl", "ssm", "mixed"):
            res = cs.scale_robot(robot, q, dq, pts, c, impact_model="energy", stop_time=0.5, min_distance=0.05,
                                 criterion=crit, inv_human_mass=h)
            dense = audit.dense_delta(st, pts, c, h, crit, 0.5, 0.05)
            assert dense.delta >= res.delta * (1 - 1e-9) - 1e-12, (trial, crit)
            assert dense.delta <= res.delta * (1 + 1e-6) + 1e-9, (trial, crit, dense.delta, res.delta)
    with pytest.raises(ValueError, match="impact_model"):
        audit.robot_state(robot, q, dq, impact_model="energetic")
    with pytest.raises(ValueError, match="exact"):
        audit.robot_state(cs.robots.load(name, inertia="constant"), q, dq, impact_model="energy")


def test_energy_impact_check_is_the_kinetic_energy_against_the_limit(baxter):
    """Under the energy model a contact is over the limit exactly when qd^T B qd > c^2 (F^2/(2k) against the
    kinetic energy), whatever its direction."""
    rng = np.random.default_rng(4)
    q, dq = samples.robot_state(baxter, rng)
    k, s = 9, 0.5
    Ja, Jb = baxter.segment_jacobians(q)
    a, b = baxter.positions(q)
    v = ((1 - s) * Ja[k] + s * Jb[k]) @ dq
    point = a[k] + s * (b[k] - a[k]) + 0.3 * v / np.linalg.norm(v)
    c = cs.body_regions()["hand"].c()
    W = float(dq @ baxter.mass_matrix(q) @ dq)
    for scale, over in ((0.99 * c / math.sqrt(W), False), (1.01 * c / math.sqrt(W), True)):
        chk = audit.impact_check(baxter, q, dq * scale, k, s, point, c, 1 / 40, impact_model="energy")
        assert chk.over_limit is over
        assert chk.limit == pytest.approx(chk.approach_speed * c / (scale * math.sqrt(W)), rel=1e-9)


def test_auditor_catches_an_injected_violation(baxter):
    rng = np.random.default_rng(5)
    q, dq = samples.robot_state(baxter, rng)
    pts, c, _, _ = samples.visible_person(rng, 1500)
    h = np.zeros(len(pts))
    st = audit.robot_state(baxter, q, dq)
    dq = 4.0 * dq                                        # fast enough that every criterion limits
    st = audit.robot_state(baxter, q, dq)
    for crit in ("pfl", "ssm", "mixed"):
        delta = cs.scale_robot(baxter, q, dq, pts, c, criterion=crit, impact_model="two_body").delta
        assert delta < 1
        dense = audit.dense_delta(st, pts, c, h, crit, 0.5, 0.05, threshold=delta * 1.01)
        assert not audit.is_violation(delta, dense.delta)
        assert audit.is_violation(delta * 1.01, dense.delta)       # 1 % too fast is caught


def test_impact_audit_catches_a_contact_above_the_limit(baxter):
    rng = np.random.default_rng(2)
    q, dq = samples.robot_state(baxter, rng)
    k = 9                                                    # a wrist segment
    Ja, Jb = baxter.segment_jacobians(q)
    a, b = baxter.positions(q)
    s = 0.5
    v = ((1 - s) * Ja[k] + s * Jb[k]) @ dq
    n = v / np.linalg.norm(v)
    point = a[k] + s * (b[k] - a[k]) + baxter.radius[k] * n   # on the surface, straight ahead of the motion
    c = cs.body_regions()["hand"].c()
    # the limit from the definition, computed here: c sqrt(n^T J_s B^-1 J_s^T n)
    Js = (1 - s) * Ja[k] + s * Jb[k]
    limit = c * math.sqrt(n @ Js @ np.linalg.inv(baxter.mass_matrix(q)) @ Js.T @ n)
    speed = float(np.linalg.norm(v))
    for scale, over in ((0.99 * limit / speed, False), (1.02 * limit / speed, True)):
        chk = audit.impact_check(baxter, q, dq * scale, k, s, point, c, 0.0)
        assert chk.limit == pytest.approx(limit, rel=1e-9)
        assert chk.approach_speed == pytest.approx(speed * scale, rel=1e-9)
        assert chk.over_limit is over


def test_closed_loop_without_safety_is_caught(task, frozen_reach):
    """A controller that always commands full speed: the sample audit and the impact audit both catch it."""
    params = SimParams(duration=6.0, **STILL)
    run = simulate("baxter", "mixed", SEED, params, scene=frozen_reach, trajectory=task,
                   decide_override=lambda decision: 1.0)
    assert run.violations > 0
    assert (run.violation & ~run.stale_ok).sum() > 0          # the person is still: nothing explains them
    assert run.contacts and run.impacts_over_limit > 0
    # the contacts simulated in MuJoCo from their onset states catch it too
    assert all(math.isfinite(c.peak_force) and c.force_limit > 0 for c in run.contacts)
    assert run.forces_over_limit > 0


def test_energy_model_contacts_stay_within_the_force_limit_in_mujoco(task, frozen_reach):
    """The kernel's energy model in the closed loop: every contact, simulated in MuJoCo from its onset state (the
    robot coasting into the region's spring), stays within the region's force limit."""
    params = SimParams(duration=6.0, impact_model="energy", **STILL)
    run = simulate("baxter", "mixed", SEED, params, scene=frozen_reach, trajectory=task)
    assert run.violations == 0                   # the dense audit of the energy model itself
    assert run.impacts_over_limit == 0           # the kinetic energy at every onset within the limit
    assert run.contacts and all(math.isfinite(c.force_ratio) for c in run.contacts)
    assert run.forces_over_limit == 0, [(c.t, c.region, c.force_ratio) for c in run.contacts]
    assert run.tau_end > 0.05 * params.duration


# ---------------------------------------------------------------------------------------------
# The latency / deceleration guarantee (docs/simulation.md §3)
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("criterion", ["pfl", "ssm", "mixed"])
def test_latency_guarantee_with_a_still_person(task, frozen_reach, criterion):
    """With 120 ms latency and the braking bound, the executed speed satisfies the criterion at every
    recorded instant (dense audit at the true state), SSM never touches, and contacts stay within the limit."""
    params = SimParams(duration=6.0, **STILL)
    run = simulate("baxter", criterion, SEED, params, scene=frozen_reach, trajectory=task)
    assert run.violations == 0, run.t[run.violation]
    assert run.impacts_over_limit == 0
    if criterion == "ssm":
        assert not run.contacts
    assert run.sigma.min() < 1.0                       # the person did slow the robot down
    assert run.tau_end > 0.1 * params.duration         # and the robot did work


def test_largest_command_against_a_dense_search():
    """largest_command is safe for every position the robot can reach, checked densely from the definition:
    with the kernel's delta(x) piecewise linear between the look-ahead samples (what the sampling resolves), the
    path rate stays <= sigma_max = max(sigma, delta) over the hold's reach T_c sigma_max and obeys
    sigma^2 <= delta^2 - 2 (x - reach) / T_s beyond; and no command more than the sampling's resolution
    larger is safe by the same dense check."""
    from cobotsafe.sim.scaling import largest_command

    rng = np.random.default_rng(11)
    T_c, T_s = 0.133, 0.5
    offsets = np.linspace(0.0, T_c + T_s / 2, 40)
    x = np.linspace(0.0, offsets[-1], 8001)

    def safe(command, values, sigma):
        true = np.interp(x, offsets, values)
        reach = T_c * max(sigma, command)
        hold = x <= reach
        ok_hold = (command <= true[hold] * (1 + 1e-9) + 1e-12).all()
        brake = command ** 2 - 2 * (x[~hold] - reach) / T_s
        ok_brake = (brake <= true[~hold] ** 2 * (1 + 1e-9) + 1e-12).all()
        return ok_hold and ok_brake

    loose = 0
    for case in range(300):
        values = np.clip(rng.uniform(-0.3, 1.2, len(offsets)), 0.0, 1.0) * rng.uniform(0, 1)
        if case % 2:          # smooth profiles too, like a kernel's delta along a path
            values = np.clip(0.5 + 0.4 * np.sin(rng.uniform(2, 30) * offsets + rng.uniform(0, 6)), 0, 1)
        sigma = 0.0 if case % 3 == 0 else rng.uniform(0, 1)        # the path rate when the command takes effect
        got = largest_command(offsets, values, T_c, T_s, sigma)
        assert 0.0 <= got <= 1.0
        assert safe(got, values, sigma), case
        if got < 1.0 and safe(got + 0.05, values, sigma):
            loose += 1
    assert loose < 30            # conservative only within the sampling's resolution, in few cases


class NaiveSafetyFunction(SafetyFunction):
    """The kernel at the state of the capture time, no prediction, no look-ahead: latency ignored."""

    def decide(self, frame_time, plant, points, c, inv_mass):
        dec = super().decide(frame_time, plant, points, c, inv_mass)
        q, qd, _ = self.trajectory.state(plant.tau)
        res = cs.scale(self.robot.segments(q, qd), points, c, stop_time=self.params.stop_time,
                       min_distance=self.params.min_distance, criterion=self.kernel_criterion,
                       inv_human_mass=inv_mass)
        dec.delta = res.delta
        return dec


def test_ignoring_the_latency_is_caught(task, frozen_reach):
    """The same still person, latency not accounted for: the audit finds violations (the check has teeth)."""
    params = SimParams(duration=6.0, **STILL)
    run = simulate("baxter", "mixed", SEED, params, scene=frozen_reach, trajectory=task,
                   safety_factory=NaiveSafetyFunction)
    assert run.violations > 0


def test_setups_are_what_the_docs_say():
    """The named setups (docs/simulation.md §9): the paper's stated assumptions, the certified premise."""
    paper, cert = SimParams.for_setup("paper"), SimParams.for_setup("certified")
    assert (paper.controller, paper.human_speed, paper.perception_gap, paper.cameras, paper.impact_model,
            paper.c_scale, paper.command_margin) == ("capture_state", 0.0, 0.0, 1, "two_body", 1.0, 0.0)
    assert (cert.controller, cert.impact_model, cert.cameras) == ("look_ahead", "energy", 2)
    assert cert.human_speed >= cert.human_peak_speed and cert.perception_gap > 0
    assert paper.human_peak_speed == cert.human_peak_speed            # the same person in both
    assert SimParams.for_setup("paper_natural").human_peak_speed is None
    assert SimParams().setup == "certified" and cert.certified and not paper.certified
    assert paper.setup == "paper" and paper.with_(latency=0.1).setup == "paper"     # timing is not the setup
    assert paper.with_(human_speed=0.1).setup == "custom" and not cert.with_(impact_model="two_body").certified
    with pytest.raises(ValueError, match="setup = 'yumi'"):
        SimParams.for_setup("yumi")
    with pytest.raises(ValueError, match="controller"):
        SimParams(controller="predictive").check()


def test_paper_controller_is_caught_by_the_audit(task, frozen_reach):
    """The paper setup's controller (the kernel at the captured state, latency absorbed in T_s) with a still person
    seen whole: the audit finds violations no scene change explains (it is not certified), and the certified
    controller on the same scene has none."""
    still = dict(human_speed=0.0, perception_gap=0.0, human_peak_speed=None)
    paper = SimParams.for_setup("paper", duration=6.0, **still)
    run = simulate("baxter", "mixed", SEED, paper, scene=frozen_reach, trajectory=task)
    assert (run.violation & ~run.stale_ok).sum() > 0
    assert np.all(run.decision_points > 0)
    cert = SimParams.for_setup("certified", duration=6.0, **still)
    ok = simulate("baxter", "mixed", SEED, cert, scene=frozen_reach, trajectory=task)
    assert ok.violations == 0 and ok.impacts_over_limit == 0


def test_camera_shift_moves_the_main_camera():
    """SimParams.camera_side_shift / camera_height_shift move the main camera's position (it keeps looking at the
    chest); out-of-range values are named."""
    base = make_scene("baxter", SEED, 2.0, peak_speed=0.25, cameras=2)
    moved = make_scene("baxter", SEED, 2.0, peak_speed=0.25, cameras=2, camera_shift=(0.3, -0.2))
    assert np.allclose(moved.camera.position - base.camera.position, [0.0, 0.3, -0.2])
    assert np.array_equal(moved.cameras[1].position, base.cameras[1].position)       # the overhead one stays
    one = make_scene("baxter", SEED, 2.0, peak_speed=0.25, cameras=1, camera_shift=(0.3, -0.2))
    assert len(one.cameras) == 1 and np.array_equal(one.camera.position, moved.camera.position)
    for bad in ((1.5, 0.0), (0.0, float("nan")), (0.1,)):
        with pytest.raises(ValueError, match="camera_shift"):
            make_scene("baxter", SEED, 2.0, camera_shift=bad)
    with pytest.raises(ValueError, match="camera_side_shift"):
        SimParams(camera_side_shift=2.0).check()


def test_human_speed_bound_holds(baxter):
    """The fast person (the scripts at their own tempo) stays within SPEED_BOUND, the contact search's step bound."""
    scene = make_scene("baxter", SEED, 20.0)
    pts = scene.surface_samples
    fastest = 0.0
    for t in np.arange(0.0, 20.0, 0.05):
        cloud = pts.at(scene.pose(float(t)))
        fastest = max(fastest, float(np.linalg.norm(cloud.velocities, axis=1).max()))
    assert 0.3 < fastest <= SPEED_BOUND, fastest


def test_slowed_person_within_its_peak_speed(baxter):
    """The slowed person (the premise of the default allowance): no body surface point moves faster than
    peak_speed, checked on the true surface samples at 100 Hz (not with the scene's own SpeedBound), and the
    SpeedBound is an upper bound of the exact maximum over the mesh vertices at every checked pose."""
    from cobotsafe.sim.human import SpeedBound

    peak = 0.25
    scene = make_scene("baxter", SEED, 20.0, peak_speed=peak)
    assert scene.max_point_speed == peak and scene.measured_peak <= peak
    assert {kind for _, kind, _ in scene.schedule} <= {"reach", "lean_in"}
    bound = SpeedBound(scene.body)
    verts = scene.body.triangles.reshape(-1, 3)
    owner = np.repeat(scene.body.triangle_link, 3)
    fastest = 0.0
    for t in np.arange(0.0, 20.0, 0.01):
        posed = scene.pose(float(t))
        cloud = scene.surface_samples.at(posed)
        fastest = max(fastest, float(np.linalg.norm(cloud.velocities, axis=1).max()))
        if round(t * 100) % 50 == 0:      # every 0.5 s: the bound against the exact vertex maximum
            world = posed.to_world(owner, verts)            # the triangles are stored in their link frames
            exact = float(np.linalg.norm(posed.point_velocity(owner, world), axis=1).max())
            assert bound.at(posed) >= exact * (1 - 1e-9), t
    assert 0.05 < fastest <= peak * (1 + 1e-6), fastest


def test_perception_gap_measures_the_unseen_part():
    """perception_gap: 0 with no body near, the largest distance from a near surface point to the visible cloud
    otherwise, checked against a brute-force nearest-neighbour search."""
    from cobotsafe.sim.simulate import perception_gap

    rng = np.random.default_rng(3)
    surface = HumanCloud(rng.uniform(-0.2, 0.2, (300, 3)), np.zeros(300, int), np.ones(300), np.zeros(300),
                         np.zeros((300, 3)))
    seen = surface.subset(np.arange(0, 300, 3))
    a, b, radius = np.array([[0.0, 0.0, 0.0]]), np.array([[0.1, 0.0, 0.0]]), np.array([0.05])
    gap = perception_gap(surface, seen, a, b, radius, reach=0.3)
    brute = np.linalg.norm(surface.points[:, None] - seen.points[None], axis=2).min(axis=1).max()
    assert gap == pytest.approx(brute, rel=1e-12)
    far = np.array([[5.0, 0.0, 0.0]])
    assert perception_gap(surface, seen, far, far, radius, reach=0.3) == 0.0


# ---------------------------------------------------------------------------------------------
# Determinism and the command end to end
# ---------------------------------------------------------------------------------------------
def test_deterministic_for_a_fixed_seed(task):
    params = SimParams(duration=2.5)
    a = simulate("baxter", "mixed", SEED, params, trajectory=task)
    b = simulate("baxter", "mixed", SEED, params, trajectory=task)
    for field in ("t", "tau", "sigma", "command", "min_distance", "ee_velocity", "ee_distance", "audit_delta",
                  "decision_delta", "decision_points"):
        assert np.array_equal(getattr(a, field), getattr(b, field)), field
    assert [c.t for c in a.contacts] == [c.t for c in b.contacts]
    c = simulate("baxter", "mixed", SEED + 1, params, trajectory=task)
    assert not np.array_equal(a.min_distance, c.min_distance)     # the seed matters


def test_reproduce_end_to_end_and_schema(tmp_path):
    from cobotsafe.sim.reproduce import main, reproduce

    out = tmp_path / "run"
    summary = reproduce("baxter", seed=3, out=out, params=SimParams(duration=1.5), processes=2, progress=False)
    data = json.loads((out / "summary.json").read_text())
    assert data == json.loads(json.dumps(summary))
    assert set(data) == {"criteria", "tests", "robot", "seed", "duration_s", "setup", "certified", "setups"}
    assert data["setup"] == "certified" and data["certified"] is True and set(data["setups"]) == {"certified"}
    assert set(data["criteria"]) == set(CRITERIA)
    for name, rec in data["criteria"].items():
        assert set(rec) == {"r", "ee_velocity", "throughput_cycles_per_min", "violations", "impacts_over_limit",
                            "forces_over_limit", "unexplained_violations", "contacts"}
        for key in ("r", "ee_velocity"):
            assert set(rec[key]) == {"mean", "std", "p25", "p75", "max", "n"}
            assert isinstance(rec[key]["n"], int)
        assert isinstance(rec["violations"], int) and isinstance(rec["impacts_over_limit"], int)
        assert 0 <= rec["unexplained_violations"] <= rec["violations"]
        assert rec["throughput_cycles_per_min"] >= 0
    assert set(data["tests"]) == {"r_pfl_lt_ssm_p", "r_ssm_lt_mixed_p", "v_pfl_lt_ssm_p", "v_ssm_lt_mixed_p"}
    assert data["robot"] == "baxter" and data["seed"] == 3 and data["duration_s"] == 1.5
    report = (out / "report.md").read_text()
    assert "What was reproduced" in "\n".join(report.splitlines()[:4])
    assert "Table I" in report and "paper" in report and "How and why" in report
    for png in ("fig1_allowed_speed.png", "fig5_r_distribution.png", "fig6_r_boxplot.png",
                "fig7_ee_velocity_distribution.png", "fig8_ee_velocity_boxplot.png", "delta_distance_time.png",
                "scene_snapshot.png"):
        assert (out / "certified" / png).stat().st_size > 1000, png
        assert f"(certified/{png})" in report
    # the command-line entry point rejects a bad robot with a clear message
    with pytest.raises(SystemExit):
        main(["--robot", "yumi", "--out", str(tmp_path / "x")])


def test_reproduce_shows_the_setups_side_by_side(tmp_path):
    """The paper setup beside the certified one (and the natural-speed run), named, marked, in the first lines."""
    from cobotsafe.sim.reproduce import reproduce

    out = tmp_path / "both"
    summary = reproduce("baxter", seed=3, out=out, setups=("paper", "certified"), duration=1.0, processes=2,
                        progress=False)
    assert summary["setup"] == "paper" and summary["certified"] is False
    assert list(summary["setups"]) == ["paper", "certified"] and summary["setups"]["certified"]["certified"] is True
    head = (out / "report.md").read_text().splitlines()[0]
    assert "paper (NOT CERTIFIED)" in head and "certified (certified)" in head
    assert (out / "paper" / "report.md").exists() and (out / "certified" / "summary.json").exists()
    for bad, match in ((("paper", "paper"), "twice"), (("fast",), r"setups\[0\]"), ("paper", "sequence")):
        with pytest.raises(ValueError, match=match):
            reproduce("baxter", out=tmp_path / "x", setups=bad, progress=False)


def test_bad_parameters_are_named():
    with pytest.raises(ValueError, match="SimParams.latency"):
        SimParams(latency=-0.1).check()
    with pytest.raises(ValueError, match="SimParams.velocity_fraction"):
        SimParams(velocity_fraction=1.5).check()
    with pytest.raises(ValueError, match="criterion"):
        simulate("baxter", "fast", 1, SimParams(duration=1.0))
