"""cobotsafe.physics: the robot in an independent multibody engine (MuJoCo), to check cobotsafe's
dynamics against it and to simulate impacts.

    import cobotsafe as cs
    from cobotsafe.physics import MujocoRobot
    robot = cs.robots.load("panda")
    sim = MujocoRobot(robot, gravity=False, damping=0.0)   # same URDF, same profile
    sim.set_state(q, qdot)                                 # cobotsafe's joint order
    B = sim.mass_matrix()                                  # MuJoCo's B(q), robot.joint_names order
    va, vb = sim.segment_endpoints_velocities()            # (L, 3) [m/s]
    inv_mR = sim.reflected_inverse_mass("link4", 0.5, n)   # n^T J_s B^-1 J_s^T n [1/kg]

MuJoCo is an optional extra: ``pip install 'cobotsafe[physics]'`` (``make python`` installs it).
What is built and every modelling choice are described in docs/physics.md.
"""

from .model import DEFAULT_TIMESTEP, GRAVITY, MujocoRobot, MujocoSegment, urdf_for_mujoco

__all__ = ["DEFAULT_TIMESTEP", "GRAVITY", "MujocoRobot", "MujocoSegment", "urdf_for_mujoco"]
