"""cobotsafe.physics.MujocoRobot: the robot rebuilt in MuJoCo from the same URDF and profile, against
cobotsafe's Pinocchio-based Robot (docs/physics.md).

For every bundled robot, at CONFIGS seeded random configurations inside the joint limits, MuJoCo's own
computations are compared with what cobotsafe.Robot gives the kernel:
B(q) (mj_fullM vs Pinocchio's CRBA), the endpoints a, b and their Jacobians J_a, J_b (mj_jac vs the
Robot's Jacobians), the endpoint velocities va, vb (MuJoCo's body velocities, mj_objectVelocity, vs
J qdot_n), the inverse-mass blocks maa, mab, mbb (MuJoCo's factor, mj_solveM, vs Pinocchio's
computeMinverse) and n^T M(s) n = 1/m_R at random axis points and directions (vs Robot.reflected_mass).

Tolerance: RTOL = 1e-9, normwise. For each quantity X at one configuration (all segments together),
max |X_mujoco - X_cobotsafe| <= RTOL * max |X_cobotsafe|, and for the scalar n^T M(s) n,
|difference| <= RTOL * (value + the largest inverse-mass entry of the robot at that configuration).
Both engines work in double precision: B, J, positions and velocities come from recursions over at
most 8 bodies (error ~ 10 eps ~ 2e-15); the B^-1 products lose about cond(B) more, and cond(B) <= 3e4
over the bundled robots' random configurations (UR10, xArm 7 are the worst), so ~ 1e-11 at worst.
The measured differences are 1e-16 to 1e-13 (docs/physics.md); 1e-9 keeps a margin of > 100 over
the worst-case estimate while any modelling difference (a wrong inertia, frame or locked value, a lost
body, a swapped joint) shows up at 1e-6 or more. The normwise form (not entry by entry) is what
makes zeros safe: a point that cannot move along n has 1/m_R = 0 exactly in Pinocchio and 0 or
~1e-35 in MuJoCo.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")
pin = pytest.importorskip("pinocchio")

import cobotsafe as cs  # noqa: E402
from cobotsafe.physics import GRAVITY, MujocoRobot  # noqa: E402

NAMES = cs.robots.names()
CONFIGS = 25      # seeded random configurations per robot
DIRECTIONS = 4    # random (segment, s, n) per configuration for n^T M(s) n
RTOL = 1e-9
SEED = 20


def seed_for(name: str) -> int:
    return SEED * 1000 + sum(map(ord, name))


def close(label: str, got: np.ndarray, want: np.ndarray, where: str, scale: float = None) -> float:
    """Assert max |got - want| <= RTOL * scale, scale = max |want| unless given (an all-zero `want` then needs
    |got| < 1e-30); return the normwise relative difference."""
    got, want = np.asarray(got), np.asarray(want)
    assert got.shape == want.shape, f"{where}: {label} has shape {got.shape}, cobotsafe's {want.shape}"
    diff = float(np.abs(got - want).max())
    scale = float(np.abs(want).max()) if scale is None else float(scale)
    assert diff <= RTOL * max(scale, 1e-300) or diff < 1e-30, (
        f"{where}: {label} differs by {diff:.3e} (scale {scale:.3e}, rtol {RTOL})")
    return diff / scale if scale > 0 else 0.0


@pytest.fixture(scope="module")
def pair():
    cache = {}

    def get(name):
        if name not in cache:
            robot = cs.robots.load(name)
            cache[name] = (robot, MujocoRobot(robot, gravity=False, damping=0.0))
        return cache[name]

    return get


def states(robot, count=CONFIGS):
    rng = np.random.default_rng(seed_for(robot.name))
    for i in range(count):
        yield i, robot.random_configuration(rng), robot.random_velocity(rng)


# ---------------------------------------------------------------------------------------------
# What is built
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", NAMES)
def test_model_is_the_urdf_and_profile(pair, name):
    robot, sim = pair(name)
    m = sim.model
    # the robot's joints only (locked ones folded away), by name, hinge/slide as in Pinocchio
    assert m.njnt == robot.nq and m.nv == robot.nq and m.nq == robot.nq
    assert tuple(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, int(j)) for j in sim.joint_ids) == robot.joint_names
    for jname in robot.locked:
        assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, jname) == -1
    assert sorted(sim.dof_index.tolist()) == list(range(robot.nq))
    # no geometry at all: inertias come from the URDF only, nothing can collide
    assert m.ngeom == 0 and m.nmesh == 0
    # every URDF link is a body of the same name (fusestatic off)
    bodies = {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) for b in range(m.nbody)}
    links = {f.name for f in robot.model.frames if f.type == pin.FrameType.BODY}
    if "world" not in links:   # Panda, Baxter: no URDF link named "world" (UR, xArm: it is MuJoCo's world body)
        bodies.discard("world")
    assert bodies == links
    # the explicit choices, not the URDF's <dynamics> (Panda 0.003, Baxter 0.7 N m s/rad)
    assert np.array_equal(m.dof_damping, np.zeros(robot.nq))
    assert np.array_equal(m.dof_frictionloss, np.zeros(robot.nq))
    assert np.array_equal(m.dof_armature, np.zeros(robot.nq))
    assert not m.jnt_limited.any()
    assert np.array_equal(m.opt.gravity, np.zeros(3))
    # the moving mass is the robot's (checked on build too)
    moving = [b for b in range(1, m.nbody) if m.body_weldid[b] != 0]
    assert math.isclose(m.body_mass[moving].sum(), robot.mass, rel_tol=1e-12)
    assert sim.segment_names == robot.segment_names
    np.testing.assert_array_equal([s.radius for s in sim.segments], robot.radius)


def test_baxter_joint_order_is_mapped_by_name(pair):
    """MuJoCo orders Baxter's right arm first, Pinocchio the left arm: the maps are not the identity."""
    robot, sim = pair("baxter")
    assert robot.joint_names[0].startswith("left_")
    assert sim.dof_index[0] == 7 and sim.dof_index[7] == 0
    q = robot.random_configuration(3)
    sim.set_state(q)
    np.testing.assert_array_equal(sim.q, q)
    np.testing.assert_array_equal(sim.data.qpos[sim.qpos_index], q)


def test_choices_are_applied():
    robot = cs.robots.load("panda")
    d = np.linspace(0.1, 0.7, robot.nq)
    sim = MujocoRobot(robot, gravity=True, damping=d, frictionloss=0.2, armature=0.01, joint_limits=True,
                      timestep=2e-4, integrator="mjINT_RK4")
    m = sim.model
    np.testing.assert_array_equal(m.dof_damping[sim.dof_index], d)
    np.testing.assert_array_equal(m.dof_frictionloss, np.full(robot.nq, 0.2))
    np.testing.assert_array_equal(m.dof_armature, np.full(robot.nq, 0.01))
    np.testing.assert_array_equal(m.opt.gravity, [0.0, 0.0, -GRAVITY])
    assert m.opt.timestep == 2e-4 and m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    assert m.jnt_limited.all()
    np.testing.assert_array_equal(m.jnt_range[sim.joint_ids], np.stack([robot.lower, robot.upper], axis=1))
    with pytest.raises(ValueError, match="damping"):
        MujocoRobot(robot, damping=[0.1, 0.2])
    with pytest.raises(ValueError, match="damping"):
        MujocoRobot(robot, damping=-1.0)
    with pytest.raises(ValueError, match="gravity"):
        MujocoRobot(robot, gravity=[0.0, 9.81])
    with pytest.raises(ValueError, match="integrator"):
        MujocoRobot(robot, integrator="leapfrog")
    with pytest.raises(ValueError, match="q has shape"):
        sim.set_state(np.zeros(3))
    with pytest.raises(ValueError, match="finite"):
        sim.set_state(np.full(robot.nq, np.nan))


# ---------------------------------------------------------------------------------------------
# Agreement with cobotsafe's Robot, every bundled robot
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", NAMES)
def test_mass_matrix_agrees(pair, name):
    robot, sim = pair(name)
    for i, q, dq in states(robot):
        sim.set_state(q, dq)
        B = sim.mass_matrix()
        close("B(q)", B, robot.mass_matrix(q), f"{name} config {i}")
        np.testing.assert_array_equal(B, B.T)


@pytest.mark.parametrize("name", NAMES)
def test_endpoints_and_jacobians_agree(pair, name):
    robot, sim = pair(name)
    for i, q, dq in states(robot):
        sim.set_state(q, dq)
        where = f"{name} config {i}"
        a, b = sim.segment_endpoints()
        ra, rb = robot.positions(q)
        close("a", a, ra, where)
        close("b", b, rb, where)
        Ja, Jb = sim.segment_jacobians()
        rJa, rJb = robot.segment_jacobians(q)
        close("J_a", Ja, rJa, where)
        close("J_b", Jb, rJb, where)


@pytest.mark.parametrize("name", NAMES)
def test_endpoint_velocities_agree(pair, name):
    robot, sim = pair(name)
    for i, q, dq in states(robot):
        sim.set_state(q, dq)
        seg = robot.segments(q, dq)
        va, vb = sim.segment_endpoints_velocities()
        close("va", va, seg.va, f"{name} config {i}")
        close("vb", vb, seg.vb, f"{name} config {i}")
        # the body-velocity route and the Jacobian route agree inside MuJoCo too
        Ja, Jb = sim.segment_jacobians()
        close("va (J qdot)", Ja @ dq, va, f"{name} config {i}")


@pytest.mark.parametrize("name", ["panda", "baxter"])
def test_axis_points_in_world_and_body_coordinates(pair, name):
    """r_s = (1 - s) a + s b on body a: its velocity (given in world or body coordinates) is (1 - s) va + s vb and
    its Jacobian (1 - s) J_a + s J_b."""
    robot, sim = pair(name)
    rng = np.random.default_rng(seed_for(name) + 3)
    for i, q, dq in states(robot, 5):
        sim.set_state(q, dq)
        seg = robot.segments(q, dq)
        Ja, Jb = robot.segment_jacobians(q)
        # one scale per quantity over the whole robot (a point on a first joint's axis has v = 0, J = 0)
        sp, sv, sj = (max(np.abs(x).max(), np.abs(y).max()) for x, y in ((seg.a, seg.b), (seg.va, seg.vb), (Ja, Jb)))
        where = f"{name} config {i}"
        for k, mseg in enumerate(sim.segments):
            s = float(rng.uniform())
            local = mseg.axis_point(s)
            world = sim.point_position(mseg.body_a, local)
            close("r_s", world, (1 - s) * seg.a[k] + s * seg.b[k], where, sp)
            v = (1 - s) * seg.va[k] + s * seg.vb[k]
            close("v(r_s)", sim.point_velocity(mseg.body_a, local), v, where, sv)
            close("v(r_s) world", sim.point_velocity(mseg.body_a, world, world=True), v, where, sv)
            J = (1 - s) * Ja[k] + s * Jb[k]
            close("J(r_s) world", sim.point_jacobian(mseg.body_a, world, world=True), J, where, sj)


@pytest.mark.parametrize("name", NAMES)
def test_inverse_mass_blocks_agree(pair, name):
    robot, sim = pair(name)
    for i, q, dq in states(robot):
        sim.set_state(q, dq)
        seg = robot.segments(q, dq)
        maa, mab, mbb = sim.segment_inverse_mass_blocks()
        where = f"{name} config {i}"
        close("maa", maa, seg.maa, where)
        close("mab", mab, seg.mab, where)
        close("mbb", mbb, seg.mbb, where)


@pytest.mark.parametrize("name", NAMES)
def test_reflected_inverse_mass_agrees(pair, name):
    robot, sim = pair(name)
    rng = np.random.default_rng(seed_for(name) + 1)
    for i, q, dq in states(robot):
        sim.set_state(q, dq)
        seg = robot.segments(q, dq)
        scale = max(np.abs(seg.maa).max(), np.abs(seg.mbb).max())
        for _ in range(DIRECTIONS):
            k, s, n = int(rng.integers(len(robot))), float(rng.uniform()), rng.normal(size=3)
            got = sim.reflected_inverse_mass(k, s, n)
            m_r = robot.reflected_mass(q, k, s, n)
            want = 0.0 if math.isinf(m_r) else 1.0 / m_r
            assert abs(got - want) <= RTOL * (want + scale), (
                f"{name} config {i} segment {robot.segment_names[k]} s={s:.3f}: n^T M n {got!r} vs {want!r}")
            # the same from the blocks: M(s) = (1-s)^2 maa + s(1-s)(mab + mab^T) + s^2 mbb
            nn = n / np.linalg.norm(n)
            Ms = (1 - s) ** 2 * seg.maa[k] + s * (1 - s) * (seg.mab[k] + seg.mab[k].T) + s ** 2 * seg.mbb[k]
            assert abs(got - nn @ Ms @ nn) <= RTOL * (want + scale)


def test_a_point_that_cannot_move_has_zero_inverse_mass(pair):
    """Baxter's upper shoulder lies on joint s0's axis, which alone moves it: 1/m_R = 0 in every direction
    (exactly 0 in Pinocchio; 0 to ~1e-35 in MuJoCo)."""
    robot, sim = pair("baxter")
    k = robot.segment_names.index("left_upper_shoulder")
    for i, q, dq in states(robot, 5):
        sim.set_state(q, dq)
        for n in np.eye(3):
            assert math.isinf(robot.reflected_mass(q, k, 0.5, n))
            assert abs(sim.reflected_inverse_mass(k, 0.5, n)) < 1e-25
            assert math.isinf(sim.reflected_mass(k, 0.5, n)) or sim.reflected_mass(k, 0.5, n) > 1e25


# ---------------------------------------------------------------------------------------------
# The dynamics the simulation integrates (what the impact audit steps)
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", NAMES)
def test_bias_forces_and_forward_dynamics_agree(pair, name):
    """C(q, qdot) qdot + g(q) (gravity on, Pinocchio's own vector) and qddot = B^-1 (tau - C qdot - g - D qdot)
    against Pinocchio's RNEA and ABA on cobotsafe's model."""
    robot, _ = pair(name)
    damping = np.linspace(0.5, 2.0, robot.nq)
    g = np.asarray(robot.model.gravity.linear)
    sim = MujocoRobot(robot, gravity=g, damping=damping)
    model = robot.model
    data = model.createData()
    rng = np.random.default_rng(seed_for(name) + 2)
    for i, q, dq in states(robot, 5):
        tau = rng.normal(size=robot.nq) * 5.0
        sim.set_state(q, dq)
        sim.apply_joint_torques(tau)
        sim.forward()
        where = f"{name} config {i}"
        close("C qdot + g", sim.bias_forces(), pin.rnea(model, data, q, dq, np.zeros(robot.nq)), where)
        close("damping force", sim.passive_forces(), -damping * dq, where)
        close("qddot", sim.joint_accelerations(), pin.aba(model, data, q, dq, tau - damping * dq), where)


def test_coasting_conserves_kinetic_energy():
    """No gravity, no damping, no torque: the robot coasts and 1/2 qdot^T B qdot stays constant (RK4)."""
    robot = cs.robots.load("ur5")
    sim = MujocoRobot(robot, timestep=1e-4, integrator="mjINT_RK4")
    rng = np.random.default_rng(7)
    sim.set_state(robot.random_configuration(rng), robot.random_velocity(rng, 0.5))
    e0 = sim.kinetic_energy()
    sim.step(2000)
    assert sim.data.time == pytest.approx(0.2)
    assert abs(sim.kinetic_energy() - e0) <= 1e-8 * e0


# ---------------------------------------------------------------------------------------------
# Profiles beyond the bundled ones: locked revolute joints, payloads, capsules, added bodies
# ---------------------------------------------------------------------------------------------
def _custom_panda():
    """Panda with two revolute joints locked away from zero and a payload with a full inertia and a capsule,
    plus an extra cs.Payload: exercises the folding of a locked hinge and the welded payload bodies."""
    profile = cs.robots.read("panda")
    profile = dict(profile, locked=dict(profile["locked"], panda_joint4=-1.7, panda_joint7=0.9),
                   payload=[{"name": "tool", "frame": "panda_hand_tcp", "mass": 1.3, "com": [0.01, -0.02, -0.04],
                             "inertia": [4e-3, 5e-3, 2e-3, 1e-4, -2e-4, 3e-4], "a": [0, 0, -0.1], "b": [0, 0, 0.02],
                             "radius": 0.03}])
    extra = cs.Payload(mass=0.4, com=(0.0, 0.03, 0.0), frame="panda_link5", name="cable")
    robot = cs.Robot.from_urdf(cs.robots.urdf_path(profile), profile, payload=extra)
    return robot, extra


def test_locked_revolute_joints_and_payloads():
    robot, extra = _custom_panda()
    assert robot.nq == 5 and "tool" in robot.segment_names
    sim = MujocoRobot(robot, extra_payloads=[extra])
    for i, q, dq in states(robot, 8):
        sim.set_state(q, dq)
        seg = robot.segments(q, dq)
        where = f"custom panda config {i}"
        close("B(q)", sim.mass_matrix(), robot.mass_matrix(q), where)
        a, b = sim.segment_endpoints()
        close("a", a, seg.a, where)
        close("b", b, seg.b, where)
        va, vb = sim.segment_endpoints_velocities()
        close("vb", vb, seg.vb, where)
        maa, mab, mbb = sim.segment_inverse_mass_blocks()
        close("maa", maa, seg.maa, where)
        close("mab", mab, seg.mab, where)
        close("mbb", mbb, seg.mbb, where)
    with pytest.raises(ValueError, match="moving mass"):
        MujocoRobot(robot)   # the extra payload not given: the masses differ


def test_capsules_do_not_change_the_dynamics(pair):
    robot, sim = pair("panda")
    with_caps = MujocoRobot(robot, capsules=True)
    m = with_caps.model
    assert m.ngeom == len(robot)
    assert (m.geom_contype == 0).all() and (m.geom_conaffinity == 0).all()
    np.testing.assert_array_equal(m.geom_size[:, 0], robot.radius)
    q = robot.random_configuration(11)
    sim.set_state(q)
    with_caps.set_state(q)
    np.testing.assert_array_equal(with_caps.mass_matrix(), sim.mass_matrix())
    # each capsule's axis runs from a to b (geom frame: z along the axis, half length in size[1])
    a, b = robot.positions(q)
    for k, gid in enumerate(with_caps.capsule_geoms):
        centre, axis = with_caps.data.geom_xpos[gid], with_caps.data.geom_xmat[gid].reshape(3, 3)[:, 2]
        half = m.geom_size[gid, 1] if m.geom_type[gid] == mujoco.mjtGeom.mjGEOM_CAPSULE else 0.0
        ends = sorted([centre - half * axis, centre + half * axis], key=lambda p: np.linalg.norm(p - a[k]))
        np.testing.assert_allclose(ends[0], a[k], atol=1e-12)
        np.testing.assert_allclose(ends[1], b[k], atol=1e-12)


def test_edit_adds_bodies_without_disturbing_the_robot(pair):
    """An `edit` (what the impact audit does) adds a 10 kg mass on a slide joint: the robot's blocks are
    unchanged and the joint maps still find the robot's joints."""
    robot, sim = pair("ur5")

    def add_human(spec):
        body = spec.worldbody.add_body(name="human", pos=[0.6, 0.0, 0.4], mass=10.0, inertia=[0.1, 0.1, 0.1])
        body.add_joint(name="human_x", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[1.0, 0.0, 0.0])

    edited = MujocoRobot(robot, edit=add_human)
    assert edited.model.nv == robot.nq + 1
    q, dq = robot.random_configuration(5), robot.random_velocity(5)
    sim.set_state(q, dq)
    edited.set_state(q, dq)
    np.testing.assert_array_equal(edited.mass_matrix(), sim.mass_matrix())
    for x, y in zip(edited.segment_inverse_mass_blocks(), sim.segment_inverse_mass_blocks()):
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-15)
    np.testing.assert_allclose(edited.segment_endpoints_velocities()[1], sim.segment_endpoints_velocities()[1],
                               rtol=0, atol=1e-15)
