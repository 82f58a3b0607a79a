"""The human side of cobotsafe (docs/human.md): body model, labelled clouds, depth camera, files,
motions and the swept allowance. Pinocchio, Open3D and SciPy are imported on first use.

    body = cs.human.HumanBody.load()                       # example-robot-data's human, ISO/TS 15066 labels
    posed = body.pose(q, body.standing(1.2, 0.0, np.pi))   # joint angles [rad], base placement [m]
    cloud = body.sample(posed, 5000, rng=1)                # LabelledCloud: points [m], labels, velocities
    frame = cs.human.DepthCamera.look_at(eye, target).capture(posed, capsules=cs.human.Capsules.of_robot(robot, q))
    c, h = frame.cloud.coefficients(cs.ContactModel())     # per-point c [sqrt(N*m)], 1/m_H [1/kg]
    sw = cs.human.swept(frame.cloud, reaction_time=0.1, stop_time=0.5)   # ISO 13855 allowance
"""

from .body import HumanBody, PosedBody, SurfaceSamples, read_mapping
from .camera import KINECT_V2, CameraFrame, Capsules, DepthCamera, StaticOccluders
from .cloud import LabelledCloud, concatenate
from .cloud_io import read_cloud, read_npz, read_pcd, read_ply, write_cloud, write_npz, write_ply
from .motion import MOTIONS, Trajectory, lean_in, reach, stand_sway, walk_in_out
from .scene import Scene, default_scene
from .swept import ISO_13855_WALKING_SPEED, SweptCloud, allowance, swept

__all__ = ["HumanBody", "PosedBody", "SurfaceSamples", "read_mapping", "KINECT_V2", "CameraFrame", "Capsules",
           "DepthCamera", "StaticOccluders", "LabelledCloud", "concatenate", "read_cloud", "read_npz", "read_pcd",
           "read_ply", "write_cloud", "write_npz", "write_ply", "MOTIONS", "Trajectory", "lean_in", "reach",
           "stand_sway", "walk_in_out", "Scene", "default_scene", "ISO_13855_WALKING_SPEED", "SweptCloud",
           "allowance", "swept"]
