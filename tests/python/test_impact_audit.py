"""The impact audit (issue 20, part 2; docs/validation.md): the contact model against analytic results, the
C step loop against the Python one, the timestep, and a small seeded audit of every bundled robot.

Each behaviour runs at the delta of the kernel's default energy model for the reaction it simulates
(docs/design.md §11): coasting, and the drive pushing for t_r = 0, 10, 50 ms then braking or going
torque-free. The issue's target, peak force <= limit in the multibody simulation, is asserted per (robot,
behaviour); so is what the model certifies (the robot's kinetic energy, from MuJoCo's own mass matrix, within
F^2/(2k) while coasting). The paper's two-body model, run through the same audit, exceeds the limit: the
audit can fail. Everything is seeded and deterministic.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

import cobotsafe as cs  # noqa: E402
from cobotsafe.physics import audit  # noqa: E402
from cobotsafe.physics.impact import (DEFAULT_BEHAVIOURS, Behaviour, Capsule, ImpactSimulator,  # noqa: E402
                                      add_human, library, two_body_peak)

SEED = 20
CASES = 24  # per robot: every region, both contact types, head-on and oblique
BEHAVIOURS = DEFAULT_BEHAVIOURS  # coast; brake after 0, 10, 50 ms; torque-free after 10, 50 ms


def striker(mass: float, dt: float = 2e-5, radius: float = 0.05) -> ImpactSimulator:
    """A point mass on three slide joints carrying a capsule along y: its reflected mass is `mass` in every
    direction and configuration."""
    spec = mujoco.MjSpec()
    spec.option.gravity = [0.0, 0.0, 0.0]
    spec.option.timestep = dt
    body = spec.worldbody.add_body(name="striker")
    body.explicitinertial = True
    body.mass = mass
    body.inertia = [1.0, 1.0, 1.0]
    for axis, tag in zip(np.eye(3), "xyz"):
        j = body.add_joint(name=f"striker/{tag}")
        j.type = mujoco.mjtJoint.mjJNT_SLIDE
        j.axis = axis
    add_human(spec)
    m = spec.compile()
    d = mujoco.MjData(m)
    bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "striker")
    jn = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"striker/{t}") for t in "xyz"]
    cap = Capsule(bid, np.array([0.0, -0.1, 0.0]), np.array([0.0, 0.1, 0.0]), radius)
    return ImpactSimulator(m, d, [cap], m.jnt_qposadr[jn], m.jnt_dofadr[jn])


def test_c_loop_builds():
    assert library() is not None, "the C step loop did not build (cobotsafe.physics.impact.library_error())"


@pytest.mark.parametrize("human_mass", [None, 40.0, 0.6])
@pytest.mark.parametrize("python", [False, True])
def test_two_body_peak_is_analytic(human_mass, python):
    """A constant reflected mass hitting the spring: peak v*sqrt(k*m_eff) (clamped or a free m_H)."""
    sim = striker(5.0)
    v, k = 0.4, 25e3
    point = np.array([0.05, 0.01, 0.0])  # on the capsule surface, the closest axis point at y = 0.01
    r = sim.run(np.zeros(3), np.array([v, 0.0, 0.0]), point, k, human_mass, python=python)
    want = two_body_peak(v, k, 1 / 5.0, 0.0 if human_mass is None else 1 / human_mass)
    assert r["status"] == "separated"
    assert abs(r["peak_force"] / want - 1) < 1e-5  # measured <= 2.4e-6 at dt = 2e-5 s: (omega dt)^2 / 8
    w = math.sqrt(k * (0.2 + (0.0 if human_mass is None else 1 / human_mass)))
    assert abs(r["duration"] - math.pi / w) < 3 * sim.timestep  # half a period of the contact spring


def test_reaction_is_analytic():
    """Clamped, constant mass m: the ideal drive for t_r, then (a) a ramp to rest over T_b: the compression is
    v*(t_r + T_b/2); (b) torque-free: a spring oscillation from compression v*t_r at speed v."""
    m, v, k, tr, tb = 5.0, 0.3, 25e3, 0.01, 0.04
    sim = striker(m)
    point = np.array([0.05, 0.0, 0.0])
    r = sim.run(np.zeros(3), np.array([v, 0.0, 0.0]), point, k, None, Behaviour(tr, "brake"), brake=tb)
    assert r["status"] == "at_rest"
    assert abs(r["peak_force"] / (k * v * (tr + tb / 2)) - 1) < 1e-6  # 2e-8: time summed in steps
    r = sim.run(np.zeros(3), np.array([v, 0.0, 0.0]), point, k, None, Behaviour(tr, "free"))
    want = k * math.hypot(v * tr, v * math.sqrt(m / k))
    assert r["status"] == "separated" and abs(r["peak_force"] / want - 1) < 1e-3  # measured 3.3e-4 (the kink at t_r)


@pytest.fixture(scope="module")
def panda_scene():
    robot = cs.robots.load("panda")
    w = audit._Worker("panda", "exact", 2e-5)
    sc = audit.draw_scene(robot, 5, SEED, w.region_names)
    return w, sc


def test_python_loop_matches_c_on_a_robot(panda_scene):
    w, sc = panda_scene
    qd = 0.05 * sc["qd_nominal"]
    a = w.sim.run(sc["q"], qd, sc["point"], 25e3, 3.0, Behaviour(0.002, "free"), t_max=0.004)
    b = w.sim.run(sc["q"], qd, sc["point"], 25e3, 3.0, Behaviour(0.002, "free"), t_max=0.004, python=True)
    assert a["steps"] == b["steps"] > 100
    assert abs(a["peak_force"] - b["peak_force"]) <= 1e-9 * a["peak_force"]
    assert np.allclose(a["q_peak"], b["q_peak"], rtol=0, atol=1e-12)


def test_timestep_converged(panda_scene):
    """dt = 2e-5 s against dt/4 on a robot impact (coasting, clamped and free m_H)."""
    _, sc = panda_scene
    robot = cs.robots.load("panda")
    qd = 0.1 * sc["qd_nominal"]
    peaks = {}
    for dt in (2e-5, 5e-6):
        sim = ImpactSimulator.for_robot(robot, timestep=dt)
        peaks[dt] = [sim.run(sc["q"], qd, sc["point"], 25e3, mh)["peak_force"] for mh in (None, 3.0)]
    for p, q in zip(peaks[2e-5], peaks[5e-6]):
        assert abs(p / q - 1) < 1e-5  # measured 6e-7 and 2e-7


_AUDITS = {}


def _audit(robot: str):
    if robot not in _AUDITS:
        _AUDITS[robot] = audit.audit_impacts(robot, cases=CASES, seed=SEED, workers=1, behaviours=BEHAVIOURS)
    return _AUDITS[robot]


@pytest.mark.parametrize("robot", cs.robots.names())
def test_small_audit_runs_and_the_kernel_meets_its_bound(robot):
    rows = _audit(robot)
    assert len(rows) == CASES * len(BEHAVIOURS)
    assert {r["effective_contact"] for r in rows} == {"quasi-static", "transient"}
    assert {r["direction"] for r in rows} == {"head_on", "oblique"}
    assert {r["region"] for r in rows} == set(cs.regions.region_names())
    assert all(r["status"] in ("separated", "at_rest") for r in rows)
    assert all(0.0 < r["delta"] <= 1.0 and r["peak_force"] > 0.0 for r in rows)
    assert {r["kernel_model"] for r in rows} == {"energy"} and {r["surface"] for r in rows} == {"union"}
    # what the energy model certifies while coasting: the robot's kinetic energy at the onset (MuJoCo's mass
    # matrix, not the kernel's) within the region's F^2/(2k), up to the d/T_s of the point EPSILON outside
    coast = [r for r in rows if r["behaviour"] == "coast"]
    for r in coast:
        slack = (1 + audit.EPSILON / audit.STOP_TIME / r["approach_speed"]) ** 2
        assert r["kinetic_energy"] <= r["energy_limit"] * slack * (1 + 1e-9), r
    # energy conservation while coasting: the spring never holds more than the robot's kinetic energy at onset
    assert all(r["peak_energy"] <= r["kinetic_energy"] * (1 + 1e-3) for r in coast)
    # the kernel's delta is at most the model's bound at the contact pair (it minimises over everything)
    assert all(r["delta"] <= min(1.0, r["delta_bound"]) * (1 + 1e-6) for r in rows)


def test_audit_is_deterministic_and_independent_of_workers():
    a = audit.audit_impacts("ur5", cases=3, seed=SEED, start=4, workers=1, behaviours=BEHAVIOURS[:1])
    b = audit.audit_impacts("ur5", cases=3, seed=SEED, start=4, workers=2, behaviours=BEHAVIOURS[:1])
    keys = ("index", "region", "delta", "peak_force", "duration")
    assert [tuple(r[k] for k in keys) for r in a] == [tuple(r[k] for k in keys) for r in b]


@pytest.mark.parametrize("robot", cs.robots.names())
@pytest.mark.parametrize("behaviour", [b.name for b in BEHAVIOURS])
def test_peak_force_within_limit(robot, behaviour):
    """The issue's target: peak force <= limit in the multibody simulation."""
    rows = [r for r in _audit(robot) if r["behaviour"] == behaviour]
    worst = max(rows, key=lambda r: r["ratio"])
    assert worst["ratio"] <= 1.0, (f"{robot} {behaviour}: peak/limit {worst['ratio']:.4f} (scene {worst['index']}, "
                                   f"{worst['region']}, {worst['effective_contact']})")


def test_the_paper_bound_fails_the_same_audit():
    """The audit can fail: the two-body model (the paper's eq. 2) at the same scenes exceeds the limit once the
    drive reacts (10 ms of an ideal drive against a clamped region), by far."""
    rows = audit.audit_impacts("panda", cases=12, seed=SEED, workers=1, model="two_body",
                               behaviours=(Behaviour(0.010, "brake"),))
    assert {r["kernel_model"] for r in rows} == {"two_body"}
    assert max(r["ratio"] for r in rows) > 2.0


def test_outputs(tmp_path):
    rows = _audit("panda")
    files = audit.write_outputs(rows, tmp_path)
    assert (tmp_path / "impacts.parquet").exists() and (tmp_path / "impacts.csv").exists()
    assert (tmp_path / "ratios.png").stat().st_size > 1000
    text = (tmp_path / "report.md").read_text()
    assert "| panda | coast |" in text and "Why coasting exceeds" in text
    back = audit.read_table(tmp_path / "impacts.parquet")
    assert len(back) == len(rows) and back[0]["peak_force"] == rows[0]["peak_force"]
    assert files["report"] == tmp_path / "report.md"


def test_cli_constant_inertia_warns(tmp_path, capsys):
    from cobotsafe.cli import main

    rc = main(["audit-impacts", "--robot", "ur5", "--cases", "2", "--out", str(tmp_path), "--workers", "1",
               "--behaviour", "coast", "--inertia", "constant"])   # the M/2 ablation runs the two-body model
    assert rc == 0
    err = capsys.readouterr().err
    assert "ablation" in err and "can exceed the limit" in err
    assert "**Warning:**" in (tmp_path / "report.md").read_text()
