"""One simulated run as a value (RunSpec) and a worker that keeps its set-up between runs (SimWorker).

A run is fully named by (robot, criterion, seed, SimParams): `RunSpec.run_id` hashes exactly that, so a campaign
can tell a finished run from a new one, and the same spec gives the same Run on any worker (simulate is
deterministic). `SimWorker` keeps what does not depend on the seed (the nominal trajectories, the robot models)
so that a process running many runs pays that set-up once: reproduce's process pool and the campaign's Ray actors
both run specs through it.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import asdict, dataclass
from typing import Dict, Tuple

from ..checks import integer
from .params import CRITERIA, SimParams

THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
# SimParams fields added after campaigns were run, with their neutral value: a run id hashes such a field only when
# it differs from that value, so the ids (and the finished runs) of earlier campaigns stay valid.
LATER_FIELDS = {"camera_side_shift": 0.0, "camera_height_shift": 0.0}
# The SimParams fields the nominal trajectory depends on (trajectory.build_task, joint_limits).
TRAJECTORY_FIELDS = ("velocity_fraction", "accel_per_velocity", "ramp_up_time", "stop_time", "dwell")


@dataclass(frozen=True)
class RunSpec:
    """One closed-loop run: robot, criterion, scenario seed and every parameter (SI units in SimParams)."""

    robot: str
    criterion: str
    seed: int
    params: SimParams

    def __post_init__(self):
        from .reproduce import ROBOTS

        if self.robot not in ROBOTS:
            raise ValueError(f"RunSpec.robot = {self.robot!r}: expected one of {', '.join(ROBOTS)}")
        if self.criterion not in CRITERIA:
            raise ValueError(f"RunSpec.criterion = {self.criterion!r}: expected one of {', '.join(CRITERIA)}")
        if integer("RunSpec.seed", self.seed, "an integer >= 0") < 0:
            raise ValueError(f"RunSpec.seed = {self.seed!r}: expected an integer >= 0")
        object.__setattr__(self, "seed", int(self.seed))
        if not isinstance(self.params, SimParams):
            raise ValueError(f"RunSpec.params = {type(self.params).__name__}: expected a SimParams")
        self.params.check()

    def key(self) -> Dict:
        """Everything the run depends on, as plain JSON values (LATER_FIELDS at their neutral value left out)."""
        params = {k: v for k, v in asdict(self.params).items() if not (k in LATER_FIELDS and v == LATER_FIELDS[k])}
        return dict(robot=self.robot, criterion=self.criterion, seed=self.seed, params=params)

    @property
    def run_id(self) -> str:
        """16 hex digits of SHA-256 over key(): equal specs, equal ids; any changed field, another id."""
        text = json.dumps(self.key(), sort_keys=True, allow_nan=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def single_threaded() -> None:
    """One BLAS/OpenMP thread in this process (set before NumPy/Open3D start their pools): a worker already uses
    its core, extra threads only contend, and one fixed thread count keeps every product's last bits, hence the
    closed-loop histories, the same wherever a run executes."""
    for var in THREAD_VARIABLES:
        os.environ.setdefault(var, "1")


class SimWorker:
    """Runs RunSpecs, keeping the nominal trajectory per (robot, trajectory fields) between runs."""

    def __init__(self):
        self._trajectories: Dict[Tuple, object] = {}

    def trajectory(self, robot: str, params: SimParams):
        """The nominal task of `robot` under `params` (built once per distinct trajectory fields, then shared: a
        NominalTrajectory is not changed by a run)."""
        from .simulate import robot_for
        from .trajectory import build_task

        key = (robot,) + tuple(getattr(params, name) for name in TRAJECTORY_FIELDS)
        if key not in self._trajectories:
            self._trajectories[key] = build_task(robot_for(robot, "mixed"), params)
        return self._trajectories[key]

    def run(self, spec: RunSpec, progress=None):
        """The Run of spec (cobotsafe.sim.simulate.Run)."""
        from .simulate import simulate

        return simulate(spec.robot, spec.criterion, spec.seed, spec.params,
                        trajectory=self.trajectory(spec.robot, spec.params), progress=progress)
