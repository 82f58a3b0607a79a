"""One TOML file configures a robot cell for the online monitor (docs/monitor.md §2).

    cfg = load_config("cell.toml")            # or load_config(mapping), or load_cell("baxter")
    cfg.safety.stop_time                      # [s]

Every section is a frozen dataclass with the unit beside each field. Unknown keys, wrong types and
out-of-range values raise ValueError naming the dotted key, the value and what was expected, e.g.
``watchdog.max_cloud_age = -1: expected a number > 0 [s]`` (prefixed by the file when read from one).
"""

from __future__ import annotations

import os
import tomllib
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any, Mapping, Optional, Tuple, Union

from .. import _core
from .. import robots as _robots
from ..cell_geometry import SHAPE_KINDS, CellGeometry
from ..clamping import MARGIN, THICKNESS
from ..checks import flag, integer_in, known_dotted_keys, number_in, one_of, ros_topic, text, unique_names
from ..contact import ContactModel
from ..kernel import CRITERIA, DEFAULTS, SOLVERS
from ..regions import CONTACTS, BodyRegion, body_regions, load_table, parse_table, region_names
from ..profile import read_profile
from ..robot import INERTIA_MODELS, Robot
from ..stopping.curve import StopTimeCurve, parse_curves
from .outputs import OutputConfig, check_destinations, parse_output
from .skeletons import SkeletonConfig, parse_skeleton

ALLOWANCES = ("certified", "distance")
IMPACT_MODELS = ("energy", "two_body")
NOMINAL_SOURCES = ("topic", "joint_states")
DISTROS = ("humble", "jazzy")
TOML_FLAG = "true or false"       # what a flag is, in TOML's spelling


# ---------------------------------------------------------------------------------------------
# Sections (frozen; units beside every field)
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RobotConfig:
    profile: str = "baxter"             # bundled profile name (cobotsafe.robots.names()) or a profile TOML path
    inertia: str = "exact"              # "exact" (B(q)) or "constant" (ISO/TS 15066 m_R = M/2 + payload)

    @property
    def is_bundled(self) -> bool:
        return self.profile in _robots.names()


@dataclass(frozen=True)
class SafetyConfig:
    criterion: str = "mixed"            # "mixed" (SSM + PFL, the paper), "ssm" or "pfl"
    solver: str = "exact"               # "exact" or "paper" (Algorithm 1, verified)
    stop_time: float = DEFAULTS.stop_time        # [s] T_s: braking time from full nominal speed (the kernel's default)
    min_distance: float = DEFAULTS.min_distance  # [m] d_min: closer pairs follow pure PFL under "mixed" (the kernel's)
    human_speed: float = 1.6            # [m/s] v_h: bound on the speed of any human point (ISO 13855 K)
    actuation_delay: float = 0.02       # [s] delta emitted -> delta acting at the joints
    allowance: str = "certified"        # "certified" (covers the change of approach direction, §4) or "distance"
    human_motion_during_stop: bool = False  # add v_h x T_s to the human allowance (ISO/TS 15066 S_h term)
    # the PFL term (docs/design.md §11): "energy" (the robot's kinetic energy; holds in the impact audit) or
    # "two_body" (the paper's eq. 2, which a coasting or driven arm can exceed: docs/validation.md)
    impact_model: str = "energy"
    contact_reaction_time: float = 0.0  # [s] t_r: the drive keeps its velocity this long after a contact, then
                                        #     goes torque-free (energy model; the cell's detection + controller)
    # [[safety.stop_time_curve]]: T_s [s] as a function of the speed ratio, one curve per payload class
    # (cobotsafe.stopping.curve, docs/stopping.md); () = the constant stop_time. With curves, stop_time is their
    # largest value (for any reader that needs one constant) and the monitor evaluates T_s(r) each cycle.
    stop_time_curve: Tuple[StopTimeCurve, ...] = ()


@dataclass(frozen=True)
class ContactConfig:
    model: str = "quasi-static"         # "quasi-static" (clamped, 1/m_H = 0) or "transient" (free)
    c_scale: float = 1.0                # [-] global factor on c = F/sqrt(k), 0 < c_scale <= 1
    table: str = ""                     # "" = the bundled ISO/TS 15066 table; else a TOML/CSV table path
    override: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)  # region -> fields replaced
    regions: Mapping[str, BodyRegion] = field(default_factory=dict, repr=False)  # the resolved table

    def contact_model(self) -> ContactModel:
        return ContactModel(self.model, scale=self.c_scale, table=self.regions)


@dataclass(frozen=True)
class WatchdogConfig:
    max_joint_age: float = 0.05         # [s] a joint state older than this at a cycle -> delta = 0
    max_cloud_age: float = 0.1          # [s] a cloud older than this at a cycle -> delta = 0 (3 frames at 30 Hz)
    max_compute_time: float = 0.01      # [s] bound on one cycle's compute; above it the delta is not emitted
    clock_tolerance: float = 0.001      # [s] stamps up to this far ahead of the monitor clock are accepted;
                                        #     every age in the allowance is increased by it
    ramp_time: float = 0.5              # [s] after a stop, delta may rise 0 -> 1 over this time (0 = step)


@dataclass(frozen=True)
class CycleConfig:
    rate: float = 100.0                 # [Hz] watchdog / output cycles (live; replay adds them between clouds);
                                        #     0 = cycle only when a cloud arrives (replay only)
    step_on_cloud: bool = True          # also cycle right after each cloud message
    realtime_priority: int = 0          # [-] live: 1-99 runs the cycle thread under SCHED_FIFO at this priority
                                        #     (Linux; needs root, CAP_SYS_NICE or an rtprio limit); 0 = normal
    gil_switch_interval: float = 0.005  # [s] live: Python's thread switch interval while the monitor runs
                                        #     (sys.setswitchinterval; how long a thread may hold the GIL while
                                        #     the cycle thread waits for it; 0.005 is Python's default)
    threads: int = 1                    # [-] the kernel's threads (its Workspace's): the pair scan split by
                                        #     segments, the same result for any count (docs/design.md §9)


@dataclass(frozen=True)
class InputConfig:
    joint_state_topic: str = "/joint_states"                     # sensor_msgs/JointState: measured positions
    nominal_topic: str = "/cobotsafe/nominal_joint_states"       # sensor_msgs/JointState: velocity = qdot_n
    nominal_source: str = "topic"       # "topic": qdot_n from nominal_topic; "joint_states": from joint_state_topic
    cloud_topic: str = "/cobotsafe/human_cloud"                  # sensor_msgs/PointCloud2, robot base frame
    cloud_frame: str = ""               # expected header.frame_id of the cloud ("" = not checked)
    label_field: str = "label"          # PointCloud2 field with the region code (uint8/uint16/int32/float)
    regions: Tuple[str, ...] = ()       # label code i -> region name regions[i]
    ignore_joints: Tuple[str, ...] = ()  # JointState names that are not robot joints (others -> rejected)
    expected_points: int = 0            # live: the cloud size to prepare for before the first cycle (buffers and
                                        #     the kernel's workspace; 0 = on the first cloud, which then costs more)


@dataclass(frozen=True)
class RosConfig:
    distro: str = "jazzy"               # "jazzy" or "humble": message definitions and type hashes
    domain_id: Optional[int] = None     # [-] ROS domain id; None (not set): ROS_DOMAIN_ID, else 0, as rmw_zenoh
    router: str = "tcp/127.0.0.1:7447"  # Zenoh router endpoint (rmw_zenoh's default)
    router_listen: Tuple[str, ...] = ()  # endpoints a router started by `--start-router` listens on; () = the
                                        #     router endpoint's port on 127.0.0.1 ("tcp/[::]:7447": all, as rmw_zenohd)
    shared_memory: bool = False         # Zenoh shared memory for the monitor's session and a router it starts
                                        #     (rmw_zenoh ships it off; docs/monitor-io.md)


@dataclass(frozen=True)
class ViewConfig:
    enabled: bool = False
    host: str = "127.0.0.1"             # bind address (loopback by default)
    port: int = 8080
    per_point: bool = True              # compute the per-point delta for the view (costs kernel time)


@dataclass(frozen=True)
class GeometryConfig:
    """[geometry]: the cell's rigid shapes and the reach that decides clamped or free (docs/design.md §16)."""

    shapes: CellGeometry = field(default_factory=CellGeometry)  # [[geometry.plane]], [[geometry.box]], [[geometry.mesh]]
    margin: float = MARGIN              # [m] added to every region's thickness
    thickness: Mapping[str, float] = field(default_factory=dict)  # region -> [m] part depth (THICKNESS + overrides)
    pinch_segments: Tuple[str, ...] = ()  # robot segments that pinch on their own (a gripper's jaws)


@dataclass(frozen=True)
class CellConfig:
    name: str
    description: str
    robot: RobotConfig
    safety: SafetyConfig
    contact: ContactConfig
    watchdog: WatchdogConfig
    cycle: CycleConfig
    inputs: InputConfig
    outputs: Tuple[OutputConfig, ...]   # [[outputs]]: their types, keys and checks are outputs.OUTPUT_TYPES'
    ros: RosConfig
    view: ViewConfig
    source: Optional[str] = None        # the file it was read from
    geometry: Optional[GeometryConfig] = None   # None (no [geometry]): contact.model holds for every point
    skeleton: Optional[SkeletonConfig] = None   # None (no [skeleton]): the labelled cloud is the only human input

    @property
    def regions(self) -> Tuple[str, ...]:
        """Label code i -> region name (inputs.regions)."""
        return self.inputs.regions

    def contact_model(self) -> ContactModel:
        return self.contact.contact_model()

    def profile_path(self) -> Path:
        """The robot profile TOML (bundled or the configured path)."""
        if self.robot.is_bundled:
            return _robots.profile_path(self.robot.profile)
        return Path(self.robot.profile)

    def load_robot(self):
        """The cobotsafe.Robot the cell names."""
        if self.robot.is_bundled:
            return _robots.load(self.robot.profile, inertia=self.robot.inertia)
        profile = read_profile(self.robot.profile)
        return Robot.from_urdf(_robots.urdf_path(profile), profile, inertia=self.robot.inertia)


# ---------------------------------------------------------------------------------------------
# Sections: every message names the dotted key (the value checks are cobotsafe.checks')
# ---------------------------------------------------------------------------------------------
def _section(key: str, raw: Mapping, allowed) -> Mapping:
    value = raw.get(key, {})
    if not isinstance(value, Mapping):
        raise ValueError(f"{key} is a {type(value).__name__}: expected a table [{key}]")
    known_dotted_keys(key, value, allowed)
    return value


def _fields(cls) -> Tuple[str, ...]:
    return tuple(cls.__dataclass_fields__)


# ---------------------------------------------------------------------------------------------
# Parsing
# ---------------------------------------------------------------------------------------------
_TOP = ("name", "description", "robot", "safety", "contact", "watchdog", "cycle", "inputs", "outputs", "ros", "view",
        "geometry")
_TOP += ("skeleton",)   # [skeleton]: people as keypoints (cobotsafe.monitor.skeletons)
def _resolve(path: str, base: Optional[Path]) -> str:
    try:
        p = Path(path).expanduser()
    except RuntimeError:   # "~user/..." of an unknown user: taken literally (then reported as not found)
        p = Path(path)
    if not p.is_absolute() and base is not None:
        p = base / p
    return str(p)


def _robot(raw: Mapping, base: Optional[Path]) -> RobotConfig:
    sec = _section("robot", raw, _fields(RobotConfig))
    profile = text("robot.profile", sec.get("profile", RobotConfig.profile))
    if profile not in _robots.names():
        path = Path(_resolve(profile, base))
        if not path.is_file():
            raise ValueError(f"robot.profile = {profile!r}: expected a bundled profile "
                             f"({', '.join(_robots.names())}) or an existing profile TOML file")
        profile = str(path)
    inertia = one_of("robot.inertia", sec.get("inertia", RobotConfig.inertia), INERTIA_MODELS)
    return RobotConfig(profile=profile, inertia=inertia)


def _safety(raw: Mapping) -> SafetyConfig:
    sec = _section("safety", raw, _fields(SafetyConfig))
    d = SafetyConfig()
    curves, stop_time = (), number_in("safety.stop_time", sec.get("stop_time", d.stop_time), "s", minimum=0,
                                      strict=True)
    if "stop_time_curve" in sec:
        if "stop_time" in sec:
            raise ValueError("safety.stop_time and safety.stop_time_curve are both given: expected one of them "
                             "(a constant T_s or the measured curve)")
        curves = parse_curves("safety.stop_time_curve", sec["stop_time_curve"])
        stop_time = max(c.max_stop_time for c in curves)
    return SafetyConfig(
        criterion=one_of("safety.criterion", sec.get("criterion", d.criterion), CRITERIA),
        solver=one_of("safety.solver", sec.get("solver", d.solver), SOLVERS),
        stop_time=stop_time, stop_time_curve=curves,
        min_distance=number_in("safety.min_distance", sec.get("min_distance", d.min_distance), "m", minimum=0),
        human_speed=number_in("safety.human_speed", sec.get("human_speed", d.human_speed), "m/s", minimum=0),
        actuation_delay=number_in("safety.actuation_delay", sec.get("actuation_delay", d.actuation_delay), "s",
                                   minimum=0),
        allowance=one_of("safety.allowance", sec.get("allowance", d.allowance), ALLOWANCES),
        human_motion_during_stop=flag("safety.human_motion_during_stop",
                                      sec.get("human_motion_during_stop", d.human_motion_during_stop), TOML_FLAG),
        impact_model=one_of("safety.impact_model", sec.get("impact_model", d.impact_model), IMPACT_MODELS),
        contact_reaction_time=_reaction_time(sec.get("contact_reaction_time", d.contact_reaction_time)),
    )


def _reaction_time(value) -> float:
    t = number_in("safety.contact_reaction_time", value, "s", minimum=0)
    if not t <= _core_max_reaction_time():
        raise ValueError(f"safety.contact_reaction_time = {value!r} s: expected at most "
                         f"{_core_max_reaction_time():g} s (a drive pushing longer is not a reaction)")
    return t


def _core_max_reaction_time() -> float:
    return float(_core.max_contact_reaction_time)


def _contact(raw: Mapping, base: Optional[Path]) -> ContactConfig:
    sec = _section("contact", raw, ("model", "c_scale", "table", "override"))
    d = ContactConfig()
    model = one_of("contact.model", sec.get("model", d.model), CONTACTS)
    c_scale = number_in("contact.c_scale", sec.get("c_scale", d.c_scale), "-", minimum=0, strict=True, maximum=1)
    table = text("contact.table", sec.get("table", ""), empty=True)
    if table:
        path = _resolve(table, base)
        try:
            regions = load_table(path)
        except ValueError as exc:
            raise ValueError(f"contact.table = {table!r}: {exc}") from None
        table = path
    else:
        regions = body_regions()
    override = sec.get("override", {})
    if not isinstance(override, Mapping):
        raise ValueError(f"contact.override is a {type(override).__name__}: expected tables [contact.override.<region>]")
    if override:
        for name, rec in override.items():
            if name not in regions:
                raise ValueError(f"contact.override.{name}: unknown region: expected one of {', '.join(regions)}")
            if not isinstance(rec, Mapping) or not rec:
                raise ValueError(f"contact.override.{name} = {rec!r}: expected a table of region fields "
                                 f"(force_n, spring_constant_n_per_m, effective_mass_kg, ...)")
        merged = {}
        for name, reg in regions.items():
            entry = {"label": reg.label, "force_n": reg.force, "spring_constant_n_per_m": reg.k,
                     "effective_mass_kg": reg.mass, "transient_factor": reg.transient_factor,
                     "transient": reg.transient_allowed}
            if reg.pressure:
                entry["pressure_pa"] = dict(reg.pressure)
            entry.update(override.get(name, {}))
            merged[name] = entry
        try:
            regions = parse_table({"regions": merged}, "contact.override", known=region_names())
        except ValueError as exc:
            raise ValueError(str(exc).replace("contact.override: regions.", "contact.override.")) from None
    return ContactConfig(model=model, c_scale=c_scale, table=table,
                         override={k: dict(v) for k, v in override.items()}, regions=regions)


def _watchdog(raw: Mapping) -> WatchdogConfig:
    sec = _section("watchdog", raw, _fields(WatchdogConfig))
    d = WatchdogConfig()

    def pos(key):
        return number_in(f"watchdog.{key}", sec.get(key, getattr(d, key)), "s", minimum=0, strict=True)

    return WatchdogConfig(
        max_joint_age=pos("max_joint_age"), max_cloud_age=pos("max_cloud_age"),
        max_compute_time=pos("max_compute_time"),
        clock_tolerance=number_in("watchdog.clock_tolerance", sec.get("clock_tolerance", d.clock_tolerance), "s",
                                   minimum=0),
        ramp_time=number_in("watchdog.ramp_time", sec.get("ramp_time", d.ramp_time), "s", minimum=0))


def _cycle(raw: Mapping) -> CycleConfig:
    sec = _section("cycle", raw, _fields(CycleConfig))
    rate = number_in("cycle.rate", sec.get("rate", CycleConfig.rate), "Hz", minimum=0, maximum=10000)
    on_cloud = flag("cycle.step_on_cloud", sec.get("step_on_cloud", CycleConfig.step_on_cloud), TOML_FLAG)
    if rate == 0 and not on_cloud:
        raise ValueError("cycle.rate = 0 and cycle.step_on_cloud = false: expected a rate > 0 [Hz] or cycles on "
                         "cloud messages (else the monitor never runs)")
    priority = integer_in("cycle.realtime_priority", sec.get("realtime_priority", CycleConfig.realtime_priority),
                          minimum=0, maximum=99)
    switch = number_in("cycle.gil_switch_interval", sec.get("gil_switch_interval", CycleConfig.gil_switch_interval),
                       "s", minimum=1e-6, maximum=1.0)
    threads = integer_in("cycle.threads", sec.get("threads", CycleConfig.threads), minimum=1, maximum=_core.max_threads)
    return CycleConfig(rate=rate, step_on_cloud=on_cloud, realtime_priority=priority, gil_switch_interval=switch,
                       threads=threads)


def _inputs(raw: Mapping, table: Mapping[str, BodyRegion]) -> InputConfig:
    sec = _section("inputs", raw, _fields(InputConfig))
    d = InputConfig()
    regions = unique_names("inputs.regions", sec.get("regions", list(table)))
    if not regions:
        raise ValueError("inputs.regions = []: expected the region name of each label code (at least one)")
    for i, name in enumerate(regions):
        if name not in table:
            raise ValueError(f"inputs.regions[{i}] = {name!r}: expected a region of the body-region table "
                             f"({', '.join(table)})")
    label_field = text("inputs.label_field", sec.get("label_field", d.label_field))
    if label_field in ("x", "y", "z"):
        raise ValueError(f"inputs.label_field = {label_field!r}: expected a field other than x, y, z")
    return InputConfig(
        joint_state_topic=ros_topic("inputs.joint_state_topic", sec.get("joint_state_topic", d.joint_state_topic)),
        nominal_topic=ros_topic("inputs.nominal_topic", sec.get("nominal_topic", d.nominal_topic)),
        nominal_source=one_of("inputs.nominal_source", sec.get("nominal_source", d.nominal_source), NOMINAL_SOURCES),
        cloud_topic=ros_topic("inputs.cloud_topic", sec.get("cloud_topic", d.cloud_topic)),
        cloud_frame=text("inputs.cloud_frame", sec.get("cloud_frame", d.cloud_frame), empty=True),
        label_field=label_field,
        regions=regions,
        ignore_joints=unique_names("inputs.ignore_joints", sec.get("ignore_joints", [])),
        expected_points=integer_in("inputs.expected_points", sec.get("expected_points", d.expected_points), minimum=0,
                                   maximum=50_000_000),
    )


def _geometry(raw: Mapping, base: Optional[Path], contact: ContactConfig) -> Optional[GeometryConfig]:
    if "geometry" not in raw:
        return None
    sec = _section("geometry", raw, SHAPE_KINDS + ("margin", "thickness", "pinch_segments"))
    if contact.model != "quasi-static":
        raise ValueError(f"geometry is given with contact.model = {contact.model!r}: expected contact.model = "
                         f"'quasi-static' (the geometry decides which points may take the transient limits)")
    margin = number_in("geometry.margin", sec.get("margin", MARGIN), "m", minimum=0, maximum=1)
    given = sec.get("thickness", {})
    if not isinstance(given, Mapping):
        raise ValueError(f"geometry.thickness is a {type(given).__name__}: expected a table region = depth [m]")
    thickness = dict(THICKNESS)
    for name, value in given.items():
        if name not in contact.regions:
            raise ValueError(f"geometry.thickness.{name}: unknown region: expected one of {', '.join(contact.regions)}")
        thickness[name] = number_in(f"geometry.thickness.{name}", value, "m", minimum=0, strict=True, maximum=2)
    return GeometryConfig(shapes=CellGeometry.parse(sec, base=base), margin=margin, thickness=thickness,
                          pinch_segments=unique_names("geometry.pinch_segments", sec.get("pinch_segments", [])))


def _outputs(raw: Mapping) -> Tuple[OutputConfig, ...]:
    entries = raw.get("outputs", [{"type": "csv"}, {"type": "bag"}])
    if not isinstance(entries, list):
        raise ValueError(f"outputs is a {type(entries).__name__}: expected an array of tables [[outputs]]")
    out = tuple(parse_output(f"outputs[{i}]", e) for i, e in enumerate(entries))
    check_destinations(out)
    return out


def _ros(raw: Mapping) -> RosConfig:
    sec = _section("ros", raw, _fields(RosConfig))
    d = RosConfig()
    return RosConfig(distro=one_of("ros.distro", sec.get("distro", d.distro), DISTROS),
                     domain_id=None if "domain_id" not in sec else integer_in("ros.domain_id", sec["domain_id"],
                                                                              minimum=0, maximum=232),
                     router=text("ros.router", sec.get("router", d.router)),
                     router_listen=unique_names("ros.router_listen", sec.get("router_listen", [])),
                     shared_memory=flag("ros.shared_memory", sec.get("shared_memory", d.shared_memory)))


def _view(raw: Mapping) -> ViewConfig:
    sec = _section("view", raw, _fields(ViewConfig))
    d = ViewConfig()
    return ViewConfig(enabled=flag("view.enabled", sec.get("enabled", d.enabled), TOML_FLAG),
                      host=text("view.host", sec.get("host", d.host)),
                      port=integer_in("view.port", sec.get("port", d.port), minimum=1, maximum=65535),
                      per_point=flag("view.per_point", sec.get("per_point", d.per_point), TOML_FLAG))


def parse_config(raw: Mapping, *, base: Optional[Path] = None, source: Optional[str] = None) -> CellConfig:
    """A CellConfig from a parsed TOML mapping; relative paths are taken from `base` (the file's folder)."""
    if not isinstance(raw, Mapping):
        raise ValueError(f"the cell configuration is a {type(raw).__name__}: expected a table")
    known_dotted_keys("", raw, _TOP)
    contact = _contact(raw, base)
    cfg = CellConfig(
        name=text("name", raw.get("name", Path(source).stem if source else "cell")),
        description=text("description", raw.get("description", ""), empty=True),
        robot=_robot(raw, base), safety=_safety(raw), contact=contact, watchdog=_watchdog(raw), cycle=_cycle(raw),
        inputs=_inputs(raw, contact.regions), outputs=_outputs(raw), ros=_ros(raw), view=_view(raw), source=source,
        geometry=_geometry(raw, base, contact))
    cfg = replace(cfg, skeleton=parse_skeleton(raw, base, cfg.cycle.rate, cfg.inputs))
    wd = cfg.watchdog
    if cfg.cycle.rate > 0 and 1.0 / cfg.cycle.rate > wd.max_cloud_age:
        raise ValueError(f"cycle.rate = {cfg.cycle.rate:g}: a cycle period of {1.0 / cfg.cycle.rate:g} s exceeds "
                         f"watchdog.max_cloud_age = {wd.max_cloud_age:g} s: expected a rate >= "
                         f"{1.0 / wd.max_cloud_age:g} Hz (a dropped cloud must stop the robot within one period)")
    return cfg


def load_config(source: Union[str, os.PathLike, Mapping]) -> CellConfig:
    """A cell configuration from a TOML file or a mapping. Raises ValueError naming the key (and the file)."""
    if isinstance(source, Mapping):
        return parse_config(source)
    path = Path(source)
    if not path.is_file():
        raise ValueError(f"cell configuration {path} does not exist")
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except ValueError as exc:   # TOMLDecodeError, UnicodeDecodeError, an integer of more than 4300 digits
        raise ValueError(f"{path}: not valid TOML: {exc}") from None
    try:
        return parse_config(raw, base=path.resolve().parent, source=str(path))
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None


def cell_names() -> Tuple[str, ...]:
    """Names of the bundled cells (src/cobotsafe/data/cells/*.toml)."""
    folder = resources.files("cobotsafe").joinpath("data/cells")
    return tuple(sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml")))


def cell_path(name: str) -> Path:
    path = Path(str(resources.files("cobotsafe").joinpath(f"data/cells/{name}.toml")))
    if not isinstance(name, str) or not path.is_file():
        raise ValueError(f"cell {name!r}: no such bundled cell (expected one of {', '.join(cell_names())})")
    return path


def load_cell(name: str) -> CellConfig:
    """A bundled cell configuration by name ("baxter", "panda")."""
    return load_config(cell_path(name))


def resolve_config(source: Union[str, os.PathLike, Mapping, CellConfig]) -> CellConfig:
    """A CellConfig from a CellConfig, a mapping, a file path or a bundled cell name."""
    if isinstance(source, CellConfig):
        return source
    if isinstance(source, str) and not Path(source).exists() and source in cell_names():
        return load_cell(source)
    return load_config(source)
