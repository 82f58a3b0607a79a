"""The online safety monitor (issue 6): live or recorded streams in, delta out, with a fail-safe watchdog.

    from cobotsafe.monitor import CellConfig, load_config, Monitor, MonitorOutput
    cfg = load_config("cell.toml")              # or load_cell("baxter"); ValueError naming the key
    mon = Monitor.from_config(cfg)              # or Monitor(robot, cfg)
    mon.joint_state(stamp, q, dq_nominal)
    mon.cloud(stamp, points, labels)
    out = mon.step(now)                         # out.delta, out.ok, out.reason, the limiting pair, ages, timing

ROS 2 messages and bags (rosbags) live in cobotsafe.monitor.ros_msgs and .bag, offline replay in .replay,
simulator scenes as bags in .simbag; see docs/monitor.md.
"""

from .config import (CellConfig, ContactConfig, CycleConfig, InputConfig, OutputConfig, RobotConfig, RosConfig,
                     SafetyConfig, ViewConfig, WatchdogConfig, cell_names, cell_path, load_cell, load_config,
                     parse_config, resolve_config)
from .monitor import CSV_FIELDS, Monitor, MonitorOutput, allowance_radii
from .watchdog import REASONS

__all__ = ["CellConfig", "ContactConfig", "CycleConfig", "InputConfig", "OutputConfig", "RobotConfig", "RosConfig",
           "SafetyConfig", "ViewConfig", "WatchdogConfig", "cell_names", "cell_path", "load_cell", "load_config",
           "parse_config", "resolve_config", "CSV_FIELDS", "Monitor", "MonitorOutput", "allowance_radii", "REASONS"]
