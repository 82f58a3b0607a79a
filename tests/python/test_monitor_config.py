"""Cell configuration of the online monitor: bundled cells, defaults, paths, and errors that name the key."""

from __future__ import annotations

import copy
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

import cobotsafe as cs
from cobotsafe.monitor import cell_names, cell_path, load_cell, load_config, parse_config


def raw_cell(name: str = "baxter") -> dict:
    return tomllib.loads(cell_path(name).read_text())


def test_bundled_cells_load_and_carry_their_values():
    assert set(cell_names()) >= {"baxter", "panda"}
    b = load_cell("baxter")
    assert b.robot.profile == "baxter" and b.robot.is_bundled and b.robot.inertia == "exact"
    assert (b.safety.criterion, b.safety.stop_time, b.safety.min_distance) == ("mixed", 0.5, 0.05)
    assert b.safety.human_speed == 1.6 and b.safety.allowance == "certified"
    assert b.watchdog.max_cloud_age == 0.1 and b.watchdog.ramp_time == 0.5
    assert b.regions == cs.region_names()
    assert "head_pan" in b.inputs.ignore_joints
    assert [o.type for o in b.outputs] == ["float64", "csv", "bag"]
    assert b.source is not None and b.source.endswith("baxter.toml")
    p = load_cell("panda")
    speed = next(o for o in p.outputs if o.type == "speed_scaling")
    assert speed.topic == "/joint_trajectory_controller/speed_scaling_input"
    assert p.safety.stop_time == 0.3
    assert p.load_robot().name == "panda"


def test_defaults_from_an_empty_mapping():
    cfg = load_config({})
    assert cfg.robot.profile == "baxter"
    assert cfg.safety.criterion == "mixed" and cfg.contact.model == "quasi-static"
    assert cfg.regions == cs.region_names()
    assert [o.type for o in cfg.outputs] == ["csv", "bag"]
    assert cfg.view.host == "127.0.0.1" and cfg.view.enabled is False
    assert cfg.ros.distro == "jazzy"
    model = cfg.contact_model()
    assert math.isclose(model.c("hand"), cs.body_regions()["hand"].c())


def test_every_bundled_cell_key_is_documented():
    doc = (Path(__file__).resolve().parents[2] / "docs" / "monitor.md").read_text()
    for name in cell_names():
        raw = raw_cell(name)
        for section, table in raw.items():
            if isinstance(table, dict):
                for key in table:
                    assert f"`{section}.{key}`" in doc, f"{section}.{key} of cell {name} is not in docs/monitor.md"


def test_profile_path_relative_to_the_cell_file(tmp_path):
    # the bundled Panda profile without its last two capsules (hand, fingers), as a profile file of the cell's own
    text = cs.robots.profile_path("panda").read_text()
    parts = text.split("[[segment]]")
    assert len(parts) == 10
    (tmp_path / "profiles").mkdir()
    (tmp_path / "profiles" / "panda7.toml").write_text("[[segment]]".join(parts[:8]))
    (tmp_path / "cell.toml").write_text('[robot]\nprofile = "profiles/panda7.toml"\n')
    cfg = load_config(tmp_path / "cell.toml")
    assert not cfg.robot.is_bundled and Path(cfg.robot.profile).is_absolute()
    robot = cfg.load_robot()
    assert len(robot) == 7 and robot.nq == 7


def test_contact_table_and_override(tmp_path):
    raw = {"contact": {"model": "transient", "c_scale": 0.5, "override": {"hand": {"force_n": 70.0}}}}
    cfg = load_config(raw)
    model = cfg.contact_model()
    hand = cs.body_regions()["hand"]
    assert math.isclose(model.c("hand"), 0.5 * 2.0 * 70.0 / math.sqrt(hand.k))
    assert math.isclose(model.inv_mass("hand"), 1.0 / hand.mass)
    assert math.isclose(model.c("chest"), 0.5 * cs.body_regions()["chest"].c("transient"))
    table = tmp_path / "t.csv"
    rows = ["name,force_n,spring_constant_n_per_m,effective_mass_kg"]
    rows += [f"{n},{r.force / 2},{r.k},{r.mass}" for n, r in cs.body_regions().items()]
    table.write_text("\n".join(rows) + "\n")
    cfg = load_config({"contact": {"table": str(table)}})
    assert math.isclose(cfg.contact_model().c("face"), cs.body_regions()["face"].c() / 2)


def _set(raw: dict, dotted: str, value):
    keys = dotted.split(".")
    node = raw
    for k in keys[:-1]:
        node = node.setdefault(k, {})
    node[keys[-1]] = value


BAD = [
    ("watchdog.max_cloud_age", -1, "watchdog.max_cloud_age = -1: expected a number > 0 [s]"),
    ("watchdog.max_joint_age", 0, "watchdog.max_joint_age = 0"),
    ("watchdog.max_compute_time", "fast", "watchdog.max_compute_time = 'fast'"),
    ("watchdog.ramp_time", -0.1, "watchdog.ramp_time = -0.1: expected a number >= 0 [s]"),
    ("watchdog.clock_tolerance", float("nan"), "watchdog.clock_tolerance = nan"),
    ("watchdog.max_age", 1.0, "watchdog.max_age: unknown key"),
    ("safety.stop_time", 0.0, "safety.stop_time = 0.0: expected a number > 0 [s]"),
    ("safety.min_distance", -0.01, "safety.min_distance = -0.01"),
    ("safety.human_speed", True, "safety.human_speed = True"),
    ("safety.actuation_delay", -1, "safety.actuation_delay = -1"),
    ("safety.criterion", "iso", "safety.criterion = 'iso': expected one of 'mixed', 'ssm', 'pfl'"),
    ("safety.solver", "fast", "safety.solver = 'fast'"),
    ("safety.allowance", "none", "safety.allowance = 'none'"),
    ("safety.human_motion_during_stop", "yes", "safety.human_motion_during_stop = 'yes': expected true or false"),
    ("safety.speed", 1, "safety.speed: unknown key"),
    ("robot.profile", "kuka", "robot.profile = 'kuka'"),
    ("robot.inertia", "approx", "robot.inertia = 'approx'"),
    ("robot.urdf", "x.urdf", "robot.urdf: unknown key"),
    ("contact.model", "impact", "contact.model = 'impact'"),
    ("contact.c_scale", 1.5, "contact.c_scale = 1.5: expected a number > 0 and <= 1 [-]"),
    ("contact.c_scale", 0, "contact.c_scale = 0"),
    ("contact.table", "/nonexistent/table.toml", "contact.table = '/nonexistent/table.toml'"),
    ("contact.override", {"elbow": {"force_n": 1.0}}, "contact.override.elbow: unknown region"),
    ("contact.override", {"hand": {"force_n": -1.0}}, "contact.override.hand.force_n = -1.0"),
    ("contact.override", {"hand": {"grip": 1.0}}, "contact.override.hand.grip"),
    ("cycle.rate", -5, "cycle.rate = -5"),
    ("cycle.rate", 5.0, "cycle.rate = 5"),
    ("cycle.step_on_cloud", 1, "cycle.step_on_cloud = 1"),
    ("cycle.realtime_priority", 100, "cycle.realtime_priority = 100: expected an integer in [0, 99]"),
    ("cycle.realtime_priority", 1.5, "cycle.realtime_priority = 1.5"),
    ("cycle.gil_switch_interval", 0.0, "cycle.gil_switch_interval = 0.0: expected a number >= 1e-06"),
    ("inputs.expected_points", -1, "inputs.expected_points = -1: expected an integer in [0, 50000000]"),
    ("inputs.expected_points", 1e5, "inputs.expected_points = 100000.0"),
    ("inputs.joint_state_topic", "joint_states", "inputs.joint_state_topic = 'joint_states': expected a ROS topic"),
    ("inputs.cloud_topic", "", "inputs.cloud_topic = ''"),
    ("inputs.nominal_source", "guess", "inputs.nominal_source = 'guess'"),
    ("inputs.label_field", "z", "inputs.label_field = 'z'"),
    ("inputs.regions", ["hand", "elbow"], "inputs.regions[1] = 'elbow'"),
    ("inputs.regions", ["hand", "hand"], "inputs.regions: 'hand' appears more than once"),
    ("inputs.regions", [], "inputs.regions = []"),
    ("inputs.ignore_joints", "head_pan", "inputs.ignore_joints = 'head_pan'"),
    ("inputs.topics", [], "inputs.topics: unknown key"),
    ("ros.distro", "rolling", "ros.distro = 'rolling'"),
    ("ros.domain_id", 300, "ros.domain_id = 300"),
    ("view.port", 0, "view.port = 0"),
    ("view.host", 127, "view.host = 127"),
    ("view.per_point", "no", "view.per_point = 'no'"),
    ("outputs", {"type": "csv"}, "outputs is a dict"),
    ("outputs", [{"type": "modbus"}], "outputs[0].type = 'modbus'"),
    ("outputs", [{"type": "ur_rtde", "port": 70000}], "outputs[0].port = 70000"),
    ("outputs", [{"type": "float64", "topic": "delta"}], "outputs[0].topic = 'delta'"),
    ("outputs", [{"type": "speed_scaling", "controller": "a/b"}], "outputs[0].controller = 'a/b'"),
    ("outputs", [{"type": "speed_scaling", "topic": "x"}], "outputs[0].topic = 'x'"),
    ("outputs", [{"type": "speed_scaling", "namespace": "robot1"}], "outputs[0].namespace = 'robot1'"),
    ("outputs", [{"type": "speed_scaling", "topics": "/x"}], "outputs[0].topics: unknown key"),
    ("outputs", [{"type": "bag", "storage": "rosbag1"}], "outputs[0].storage = 'rosbag1'"),
    ("outputs", [{"type": "bag", "msgtype": "int"}], "outputs[0].msgtype = 'int'"),
    ("outputs", [{"type": "csv", "name": "../x.csv"}], "outputs[0].name = '../x.csv'"),
    ("outputs", [{"type": "float64"}, {"type": "float64"}], "outputs[1] writes to '/cobotsafe/delta'"),
    ("name", 3, "name = 3"),
    ("extras", {}, "extras: unknown key"),
]


@pytest.mark.parametrize("key, value, message", BAD, ids=[f"{k}={v!r}" for k, v, _ in BAD])
def test_bad_values_name_the_key(key, value, message):
    raw = copy.deepcopy(raw_cell("baxter"))
    _set(raw, key, value)
    with pytest.raises(ValueError) as err:
        parse_config(raw)
    assert message in str(err.value), str(err.value)


def test_file_errors_name_the_file(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        load_config(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[watchdog\nmax_cloud_age = 1\n")
    with pytest.raises(ValueError, match="bad.toml: not valid TOML"):
        load_config(bad)
    wrong = tmp_path / "wrong.toml"
    wrong.write_text("[watchdog]\nmax_cloud_age = -1\n")
    with pytest.raises(ValueError) as err:
        load_config(wrong)
    assert str(err.value) == f"{wrong}: watchdog.max_cloud_age = -1: expected a number > 0 [s]"


def test_configs_are_frozen():
    cfg = load_cell("baxter")
    with pytest.raises(AttributeError):
        cfg.safety.stop_time = 1.0   # type: ignore[misc]
    assert np.isfinite(cfg.watchdog.max_compute_time)


def test_cycle_threads_sizes_the_monitors_workspace():
    """cycle.threads (1-64, default 1) is the kernel's thread count: the Monitor's Workspace has it."""
    pytest.importorskip("pinocchio")
    from cobotsafe.monitor import Monitor

    assert load_config({}).cycle.threads == 1
    cfg = load_config({"robot": {"profile": "panda"}, "cycle": {"threads": 2}})
    assert cfg.cycle.threads == 2
    mon = Monitor.from_config(cfg)
    mon.reserve(100)
    assert mon._workspace.threads == 2
    for bad in (0, 65, 1.5, True):
        with pytest.raises(ValueError, match="cycle.threads"):
            load_config({"cycle": {"threads": bad}})
