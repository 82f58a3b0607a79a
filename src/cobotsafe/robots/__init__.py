"""Bundled robot profiles (TOML data files beside this module) and their loader.

    import cobotsafe as cs
    robot = cs.robots.load("panda")          # cs.Robot, URDF from example-robot-data
    cs.robots.names()                        # ('baxter', 'panda', 'ur10', 'ur3', 'ur5', 'xarm7')
    print(cs.robots.list_robots())           # a table (the `cobotsafe robots` command)
    print(cs.robots.describe_robot("panda")) # segments, radii, mass, DOF, limits

Each profile names its URDF relative to a source folder: ``source = "example-robot-data"`` means
the ``robots/`` folder of the installed example-robot-data package, found at run time from the
package's metadata (or from $EXAMPLE_ROBOT_DATA_MODEL_DIR when set). The format is described in
docs/robots.md.
"""

from __future__ import annotations

import os
from functools import lru_cache
from importlib import metadata
from pathlib import Path
from typing import Optional, Tuple

PROFILE_DIR = Path(__file__).resolve().parent
_ERD = "example-robot-data"


@lru_cache(maxsize=None)
def data_share_dir() -> Optional[Path]:
    """The `share/` folder holding example-robot-data (the root of its package:// mesh paths), or None."""
    env = os.environ.get("EXAMPLE_ROBOT_DATA_MODEL_DIR")
    if env:
        robots = Path(env)
        if robots.is_dir():
            return robots.parent.parent
    try:
        dist = metadata.distribution(_ERD)
    except metadata.PackageNotFoundError:
        return None
    # cmeel wheels install under <site-packages>/cmeel.prefix/share/example-robot-data/
    for f in dist.files or ():
        if f.name == "package.xml" and f.parent.name == _ERD:
            share = Path(dist.locate_file(f)).parent.parent
            if (share / _ERD / "robots").is_dir():
                return share
    return None


def data_dir(source: str = _ERD) -> Path:
    """The folder a profile's `urdf` is relative to, for `source` (only example-robot-data is known)."""
    if source != _ERD:
        raise ValueError(f"source = {source!r}: expected '{_ERD}' (or give the URDF path to cobotsafe.Robot.from_urdf)")
    share = data_share_dir()
    if share is None:
        raise ValueError(f"the {_ERD} package is not installed: pip install 'cobotsafe[tools]'")
    return share / _ERD / "robots"


def names() -> Tuple[str, ...]:
    """Names of the bundled profiles."""
    return tuple(sorted(p.stem for p in PROFILE_DIR.glob("*.toml")))


def profile_path(name: str) -> Path:
    path = PROFILE_DIR / f"{name}.toml"
    if not isinstance(name, str) or not path.is_file():
        raise ValueError(f"robot {name!r}: no such bundled profile (expected one of {', '.join(names())})")
    return path


def read(name: str) -> dict:
    """The bundled profile `name` as a dict."""
    from ..robot import read_profile

    return read_profile(profile_path(name))


def urdf_path(profile: dict) -> Path:
    """Absolute URDF path of a profile (its `urdf` under its `source` folder, or absolute)."""
    urdf = profile.get("urdf")
    if not isinstance(urdf, str):
        raise ValueError(f"profile '{profile.get('name', '?')}' has urdf = {urdf!r}: expected a path")
    path = Path(urdf)
    if path.is_absolute():
        return path
    return data_dir(profile.get("source", _ERD)) / path


def load(name: str, *, inertia: str = "exact", payload=None):
    """The bundled robot `name` as a cobotsafe.Robot (inertia: "exact" or "constant"; payload: an
    extra cobotsafe.Payload or a list of them, added to the profile's)."""
    from ..robot import Robot

    profile = read(name)
    return Robot.from_urdf(urdf_path(profile), profile, inertia=inertia, payload=payload)


def _fmt(x: float, digits: int = 4) -> str:
    return f"{x:.{digits}f}"


def list_robots() -> str:
    """A printable table of the bundled profiles (for `cobotsafe robots`)."""
    rows = [("name", "DOF", "segments", "moving mass [kg]", "description")]
    for n in names():
        robot = load(n)
        rows.append((n, str(robot.nq), str(len(robot)), _fmt(robot.mass, 2), robot.profile.get("description", "")))
    widths = [max(len(r[i]) for r in rows) for i in range(4)]
    lines = ["  ".join(r[i].ljust(widths[i]) for i in range(4)) + "  " + r[4] for r in rows]
    return "\n".join(lines)


def describe_robot(name: str) -> str:
    """A printable description of bundled robot `name` (for `cobotsafe robot NAME`): source, DOF,
    masses, joint limits, locked joints, payloads and every segment with its radius."""
    robot = load(name)
    prof = robot.profile
    out = [f"{robot.name}: {prof.get('description', '')}".rstrip(": "),
           f"  URDF            {robot.urdf}",
           f"  DOF             {robot.nq}",
           f"  mass            {_fmt(robot.mass, 3)} kg moving (payload {_fmt(robot.payload_mass, 3)} kg included), "
           f"{_fmt(robot.model.inertias[0].mass, 3)} kg on the fixed base",
           f"  segments        {len(robot)}"]
    if robot.locked:
        out.append("  locked joints   " + ", ".join(f"{k} = {v:g}" for k, v in robot.locked.items()))
    for pname, joint, mass in robot.payloads:
        out.append(f"  payload         {pname}: {mass:g} kg on {robot.model.names[joint]}")
    out.append("")
    out.append(f"  {'joint':<26} {'lower':>9} {'upper':>9} {'velocity':>10}  unit")
    for i, jn in enumerate(robot.joint_names):
        u = robot.joint_units[i]
        out.append(f"  {jn:<26} {robot.lower[i]:9.4f} {robot.upper[i]:9.4f} {robot.velocity_limit[i]:10.4f}  "
                   f"{u}, {u}/s")
    out.append("")
    out.append(f"  {'segment':<24} {'body':<28} {'length [m]':>10} {'radius [m]':>10} {'m_R const [kg]':>15}")
    for k, seg in enumerate(robot.segment_specs):
        out.append(f"  {seg.name:<24} {_body_of(robot, seg.joint):<28} {seg.length:10.4f} {seg.radius:10.4f} "
                   f"{robot.constant_reflected_mass[k]:15.3f}")
    notes = prof.get("notes")
    if notes:
        out.append("")
        out.extend("  " + line for line in str(notes).strip().splitlines())
    return "\n".join(out)


def _body_of(robot, joint: int) -> str:
    from ..robot import _body_name

    return _body_name(robot.model, joint)


__all__ = ["PROFILE_DIR", "data_dir", "data_share_dir", "describe_robot", "list_robots", "load", "names",
           "profile_path", "read", "urdf_path"]
