"""The human in the scene at time t: what the simulation needs from the human side.

Two views of the same person:
- `visible(t, capsules)`: the labelled cloud the depth camera sees at t, with the robot's capsules
  occluding it (what the safety function gets);
- `surface(t)`: the person's true surface, all sides, labelled (what the impact audit checks).
plus `allowance(cloud, radius)`: the cloud augmented for human motion over `radius` [m].

Every cloud carries per-point c [sqrt(N*m)] and 1/m_H [1/kg] from its body-region labels
(cs.body_regions(), contact type and global factor of SimParams).

`make_scene()` binds this interface to the human modules of the package (cobotsafe.human and
cobotsafe.contact): the posed body model, the simulated depth camera with robot occlusion, the
scripted motions and the swept augmentation.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Protocol, Tuple

import numpy as np


@dataclass(frozen=True)
class HumanCloud:
    """Labelled human points, SI units, robot base frame."""

    points: np.ndarray                       # (N, 3) [m]
    regions: np.ndarray                      # (N,) body-region names (keys of cs.body_regions())
    c: np.ndarray                            # (N,) [sqrt(N*m)] F_max/sqrt(k), contact type and c_scale applied
    inv_mass: np.ndarray                     # (N,) [1/kg] 1/m_H (0 for clamped, quasi-static contact)
    velocities: Optional[np.ndarray] = None  # (N, 3) [m/s] true point velocities, when known

    def __len__(self) -> int:
        return int(self.points.shape[0])

    def subset(self, index) -> "HumanCloud":
        v = None if self.velocities is None else self.velocities[index]
        return HumanCloud(self.points[index], self.regions[index], self.c[index], self.inv_mass[index], v)


Capsules = Tuple[np.ndarray, np.ndarray, np.ndarray]   # a (L, 3) [m], b (L, 3) [m], radius (L,) [m]


class HumanScene(Protocol):
    name: str
    max_point_speed: float   # [m/s] bound on the speed of any point of the person over the whole run

    def visible(self, t: float, capsules: Capsules) -> HumanCloud: ...

    def surface(self, t: float) -> HumanCloud: ...

    def allowance(self, cloud: HumanCloud, radius: float) -> HumanCloud: ...


# ---------------------------------------------------------------------------------------------
# The binding to the human modules (cobotsafe.human: body model, depth camera, motions, swept cloud)
# ---------------------------------------------------------------------------------------------
# Where the person works, per robot [m]: distance of the standing point ahead of the robot base (a reach
# then brings the hand into the shared workspace, where the robot places its parts), floor height in the
# robot base frame (as cobotsafe.human.scene.PLACEMENT).
STATIONS = {"baxter": dict(distance=1.45, floor=-0.95), "panda": dict(distance=1.2, floor=-0.8)}
DEFAULT_STATION = dict(distance=1.25, floor=-0.8)
MOTION_WEIGHTS = (("reach", 0.55), ("lean_in", 0.25), ("walk_in_out", 0.20))  # seeded choice of the next motion
SPEED_BOUND = 2.5     # [m/s] bound on any body point's speed in these scripts (checked in tests/python/test_sim.py)
RATE = 200.0          # [Hz] the motion is tabulated at this rate and interpolated linearly


class BodyScene:
    """The person of the simulation: example-robot-data's human model (cobotsafe.human.body) working at a
    station in front of the robot, seen by a 512 x 424 depth camera behind the robot (cobotsafe.human.camera).

    Motion (cobotsafe.human.motion): stand_sway over the whole run, plus a seeded sequence of reach (one
    arm into the shared workspace and back), lean_in and walk_in_out separated by 0.3-1.5 s at rest. The
    walk script walks forward and back; here its base displacement is mirrored so that the person steps
    back out of the cell and walks in again to the station (rather than walking into the robot).
    Velocities are the scripts' exact derivatives, summed like the positions.
    """

    def __init__(self, robot_name: str, seed: int, duration: float, contact_model, min_distance: float,
                 surface_points: int = 8000, station: Optional[dict] = None):
        from cobotsafe.human import motion
        from cobotsafe.human.body import HumanBody
        from cobotsafe.human.camera import DepthCamera

        station = dict(STATIONS.get(robot_name, DEFAULT_STATION), **(station or {}))
        self.name = f"cobotsafe.human body model at {station['distance']:.2f} m, scripted motions (seed {seed})"
        self.body = body = HumanBody.load()
        self.model = contact_model
        self.min_distance = float(min_distance)
        self.max_point_speed = SPEED_BOUND
        x, floor = station["distance"], station["floor"]
        self.start = start = body.standing(x, 0.0, np.pi, floor=floor)
        self.camera = DepthCamera.look_at((-0.9, -0.6, floor + 2.05), (x, 0.0, floor + 1.2))
        self.surface_samples = body.sample_surface(surface_points, rng=np.random.default_rng([seed, 7]))
        rng = np.random.default_rng([seed, 11])
        n = int(np.ceil((duration + 1.0) * RATE)) + 1
        self.times = np.arange(n) / RATE
        rest = body.configuration({"left_elbow_Z": motion.REST_ELBOW, "right_elbow_Z": motion.REST_ELBOW})
        q = np.tile(rest, (n, 1))
        dq = np.zeros((n, body.nq))
        trans = np.tile(start[:3, 3], (n, 1))
        lin = np.zeros((n, 3))
        sway = motion.stand_sway(body, start=start, duration=self.times[-1], seed=int(rng.integers(2**31)), rate=RATE)
        m = min(n, len(sway))
        q[:m] += sway.q[:m] - rest
        dq[:m] += sway.dq[:m]
        trans[:m] += sway.base[:m, :3, 3] - start[:3, 3]
        lin[:m] += sway.base_twist[:m, :3]
        self.rotation = np.tile(start[:3, :3], (n, 1, 1))
        self.rotation[:m] = sway.base[:m, :3, :3]
        ang = np.zeros((n, 3))
        ang[:m] = sway.base_twist[:m, 3:]
        kinds, weights = zip(*MOTION_WEIGHTS)
        self.schedule = []
        t = float(rng.uniform(0.3, 1.0))
        while t < duration:
            kind = str(rng.choice(kinds, p=np.array(weights) / sum(weights)))
            tr = motion.MOTIONS[kind](body, start=start, seed=int(rng.integers(2**31)), rate=RATE)
            i0 = int(round(t * RATE))
            m = min(len(tr), n - i0)
            sign = -1.0 if kind == "walk_in_out" else 1.0
            q[i0:i0 + m] += tr.q[:m] - rest
            dq[i0:i0 + m] += tr.dq[:m]
            trans[i0:i0 + m] += sign * (tr.base[:m, :3, 3] - start[:3, 3])
            lin[i0:i0 + m] += sign * tr.base_twist[:m, :3]
            self.schedule.append((t, kind, tr.times[-1]))
            t += tr.times[-1] + float(rng.uniform(0.3, 1.5))
        # summed scripts may pass a joint limit by a little: clip (the pose must stay valid), stop that joint
        lo, hi = body.lower, body.upper
        clipped = (q < lo) | (q > hi)
        self.q = np.clip(q, lo, hi)
        self.dq = np.where(clipped, 0.0, dq)
        self.trans, self.lin, self.ang = trans, lin, ang

    def pose(self, t: float):
        """The posed body (with link velocities) at time t [s]."""
        x = min(max(t * RATE, 0.0), len(self.times) - 1.000001)
        i = int(x)
        w = x - i
        lerp = lambda a: (1.0 - w) * a[i] + w * a[i + 1]  # noqa: E731
        base = np.eye(4)
        base[:3, :3] = self.rotation[i if w < 0.5 else i + 1]
        base[:3, 3] = lerp(self.trans)
        return self.body.pose(np.clip(lerp(self.q), self.body.lower, self.body.upper), base, lerp(self.dq),
                              np.concatenate([lerp(self.lin), lerp(self.ang)]))

    def _convert(self, cloud) -> HumanCloud:
        c, h = self.model.arrays(cloud.labels, cloud.regions)
        return HumanCloud(cloud.points, np.asarray(cloud.regions, dtype=object)[cloud.labels], c, h, cloud.velocities)

    def visible(self, t: float, capsules: Capsules) -> HumanCloud:
        from cobotsafe.human.camera import Capsules as Occluders

        frame = self.camera.capture(self.pose(t), capsules=Occluders(*capsules))
        return self._convert(frame.cloud)

    def surface(self, t: float) -> HumanCloud:
        return self._convert(self.surface_samples.at(self.pose(t)))

    def allowance(self, cloud: HumanCloud, radius: float) -> HumanCloud:
        """The cloud swept by `radius` [m] (cobotsafe.human.swept: a grid filling the dilated volume, spacing
        chosen so the kernel's pure-PFL zone covers every point of it)."""
        if radius <= 0 or len(cloud) == 0:
            return cloud
        from cobotsafe.human.cloud import LabelledCloud
        from cobotsafe.human.swept import swept

        regions = tuple(sorted(set(cloud.regions.tolist())))
        code = {r: k for k, r in enumerate(regions)}
        labels = np.array([code[r] for r in cloud.regions], dtype=np.int32)
        sw = swept(LabelledCloud(cloud.points, labels, regions), radius=radius, contact=self.model,
                   min_distance=self.min_distance, spacing=2 * self.min_distance / np.sqrt(3.0) * 0.999)
        names = np.asarray(sw.regions, dtype=object)[sw.labels]
        return HumanCloud(sw.points, names, sw.c, sw.inv_human_mass)


def make_scene(robot_name: str, seed: int, duration: float, contact: str = "quasi-static", c_scale: float = 1.0,
               min_distance: float = 0.05, station: Optional[dict] = None) -> HumanScene:
    """The human of the simulation for a robot (its workspace sets where the person stands), seeded.

    station: overrides of STATIONS[robot] (distance [m] ahead of the robot base, floor [m])."""
    from cobotsafe.contact import ContactModel

    return BodyScene(robot_name, seed, duration, ContactModel(contact, scale=c_scale), min_distance,
                     station=station)
