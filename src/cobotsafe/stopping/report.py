"""The stopping report: tables (CSV and Markdown), figures (matplotlib, Agg) and the cell TOML values.

    paths = write_report(out, measurements, fits, skipped, robot=robot, config_file="cell.toml", meta={...})

Files in `out`: events.csv (one row per event), joints.csv (per event and joint), points.csv (per event and link
point), curve.csv (the fitted breakpoints), summary.json, report.md, stop_time_vs_speed.png, stops.png
(speed ratio over time from the trigger), distances.png, stop_time_curve.toml (the [[safety.stop_time_curve]]
tables) and, when the configuration came from a file, cell.toml: that file with its safety.stop_time replaced by
the curves, checked by loading it (relative paths in it are the original folder's, so it is written beside the
report only as the values to copy).
"""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path
from typing import Dict, List, Optional, Sequence

import numpy as np

from .events import Skipped
from .fit import CurveFit
from .measure import EventMeasurement, point_names
from .series import JointSeries


def curve_toml(fits: Sequence[CurveFit], *, margin: float, margin_time: float) -> str:
    lines = ["# T_s [s] against the speed ratio max_j |qdot_j| / velocity_limit_j [-], measured by cobotsafe stopping:",
             f"# at each breakpoint (1 + {margin:g}) x the slowest stop at or below that speed + {margin_time:g} s;",
             "# the monitor takes the value at the first breakpoint >= the nominal speed ratio (docs/stopping.md).",
             "# It replaces safety.stop_time (give one of the two)."]
    for f in fits:
        c = f.curve
        lines += ["", "[[safety.stop_time_curve]]",
                  f"payload = {c.payload!r}                 # [kg] holds for a payload up to this ({f.events} stops)",
                  "speed_ratio = [" + ", ".join(f"{x:.6g}" for x in c.speed_ratio) + "]   # [-]",
                  "stop_time = [" + ", ".join(f"{x:.6g}" for x in c.stop_time) + "]     # [s]"]
    return "\n".join(lines) + "\n"


def cell_with_curve(text: str, snippet: str) -> str:
    """The cell file's text with its [safety] stop_time line removed and the curve tables appended."""
    out, section = [], None
    for line in text.splitlines():
        head = re.match(r"\s*\[+\s*([^\]]+?)\s*\]+", line)
        if head:
            section = head.group(1)
        if section == "safety" and re.match(r"\s*stop_time\s*=", line):
            out.append("# stop_time: replaced by [[safety.stop_time_curve]] below (cobotsafe stopping)")
            continue
        out.append(line)
    return "\n".join(out) + "\n\n" + snippet


def _write_csv(path: Path, header: Sequence[str], rows: List[Sequence]) -> None:
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for r in rows:
            w.writerow([f"{x:.9g}" if isinstance(x, float) else x for x in r])


def _md_table(header: Sequence[str], rows: List[Sequence]) -> List[str]:
    fmt = [lambda x: f"{x:.4g}" if isinstance(x, float) else str(x)]
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(fmt[0](x) for x in r) + " |" for r in rows]
    return out


def _save(plt, fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _figures(out: Path, measurements, fits, series: Dict[str, JointSeries], robot) -> List[Path]:
    import matplotlib  # optional extra [sim]

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # optional extra [sim]

    paths = []
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for f in fits:
        c = f.curve
        line = ax.scatter(f.samples[:, 0], f.samples[:, 1], s=18, label=f"stops, payload {c.payload:g} kg")
        xs = np.concatenate([[0.0], np.repeat(c.speed_ratio, 2)[:-1]])
        ys = np.repeat(c.stop_time, 2)
        ax.plot(xs, ys, color=line.get_facecolor()[0], label=f"T_s(r), payload {c.payload:g} kg")
    ax.set_xlabel("speed ratio at the trigger max_j |qdot_j| / v_lim,j [-]")
    ax.set_ylabel("stop time T_s [s]")
    ax.set_xlim(left=0.0)
    ax.set_ylim(bottom=0.0)
    ax.legend(fontsize=8)
    ax.set_title("measured stops and the fitted envelope")
    paths.append(_save(plt, fig, out / "stop_time_vs_speed.png"))

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    vlim = np.asarray(robot.velocity_limit, dtype=float)
    for k, m in enumerate(measurements):
        js = series[m.source]
        sel = (js.t >= m.trigger_time - 0.1) & (js.t <= m.trigger_time + 1.3 * m.stop_time + 0.1)
        ax.plot(js.t[sel] - m.trigger_time, np.max(np.abs(js.dq[sel]) / vlim, axis=1), lw=1, label=f"stop {k}")
    ax.axvline(0.0, color="k", lw=0.8)
    ax.set_xlabel("time from the trigger [s]")
    ax.set_ylabel("speed ratio [-]")
    ax.set_title("the stops")
    if len(measurements) <= 12:
        ax.legend(fontsize=7)
    paths.append(_save(plt, fig, out / "stops.png"))

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    v = np.concatenate([m.point_speed for m in measurements])
    s = np.concatenate([m.point_distance for m in measurements])
    ax.scatter(v, s, s=6, label="link points")
    top = max(float(v.max()), 1e-3)
    for f in fits:
        ax.plot([0, top], [0, top * f.curve.max_stop_time], "--", lw=1,
                label=f"v x max T_s ({f.curve.payload:g} kg)")
    ax.set_xlabel("link point speed at the trigger [m/s]")
    ax.set_ylabel("stopping distance (path length) [m]")
    ax.legend(fontsize=8)
    ax.set_title("stopping distance of the link points")
    paths.append(_save(plt, fig, out / "distances.png"))
    return paths


def write_report(out, measurements: Sequence[EventMeasurement], fits: Sequence[CurveFit],
                 skipped: Sequence[Skipped], *, robot, series: Dict[str, JointSeries], margin: float,
                 margin_time: float, config_text: Optional[str] = None, check_cell=None,
                 meta: Optional[Dict] = None) -> List[Path]:
    """Write the report into the folder `out` (created). check_cell(text): raises ValueError when the cell TOML
    written is not a valid configuration."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    names = point_names(robot.segment_names)
    written: List[Path] = []
    ev_header = ("event", "source", "payload_kg", "trigger_time_s", "speed_ratio", "stop_time_s",
                 "equivalent_time_s", "fit_time_s", "envelope_s", "over_s")
    curve_of = {f.curve.payload: f.curve for f in fits}
    ev_rows = []
    for k, m in enumerate(measurements):
        env = curve_of[m.payload].at(m.speed_ratio)
        ev_rows.append((k, m.source, m.payload, m.trigger_time, m.speed_ratio, m.stop_time, m.equivalent_time,
                        m.fit_time, env, env - m.fit_time))
    _write_csv(out / "events.csv", ev_header, ev_rows)
    joint_rows = [(k, name, float(m.joint_speed[j]), float(m.joint_stop_time[j]), float(m.joint_distance[j]))
                  for k, m in enumerate(measurements) for j, name in enumerate(robot.joint_names)]
    _write_csv(out / "joints.csv", ("event", "joint", "initial_speed", "stop_time_s", "distance"), joint_rows)
    point_rows = [(k, name, float(m.point_speed[i]), float(m.point_stop_time[i]), float(m.point_distance[i]))
                  for k, m in enumerate(measurements) for i, name in enumerate(names)]
    _write_csv(out / "points.csv", ("event", "point", "initial_speed_m_s", "stop_time_s", "distance_m"), point_rows)
    curve_rows = [(f.curve.payload, r, t) for f in fits for r, t in zip(f.curve.speed_ratio, f.curve.stop_time)]
    _write_csv(out / "curve.csv", ("payload_kg", "speed_ratio", "stop_time_s"), curve_rows)
    written += [out / n for n in ("events.csv", "joints.csv", "points.csv", "curve.csv")]

    snippet = curve_toml(fits, margin=margin, margin_time=margin_time)
    (out / "stop_time_curve.toml").write_text(snippet, encoding="utf-8")
    written.append(out / "stop_time_curve.toml")
    if config_text is not None:
        cell = cell_with_curve(config_text, snippet)
        if check_cell is not None:
            check_cell(cell)
        (out / "cell.toml").write_text(cell, encoding="utf-8")
        written.append(out / "cell.toml")
    written += _figures(out, measurements, fits, series, robot)

    summary = {"meta": meta or {}, "events": len(measurements), "skipped": [s.__dict__ for s in skipped],
               "curves": [{"payload_kg": f.curve.payload, "speed_ratio": list(f.curve.speed_ratio),
                           "stop_time_s": list(f.curve.stop_time), "events": f.events, "raised": f.raised,
                           "over_s": {"min": float(f.over.min()), "median": float(np.median(f.over)),
                                      "max": float(f.over.max())},
                           "over_ratio": {"min": float(f.over_ratio.min()), "median": float(np.median(f.over_ratio)),
                                          "max": float(f.over_ratio.max())}} for f in fits]}
    (out / "summary.json").write_text(json.dumps(summary, indent=2), encoding="utf-8")
    written.append(out / "summary.json")

    md = ["# Stopping time and distance", "",
          f"Robot {robot.name} ({robot.nq} joints, {len(robot.segment_names)} segments); "
          f"{len(measurements)} stop events measured, {len(skipped)} triggers skipped. Method: docs/stopping.md.", ""]
    for key, value in (meta or {}).items():
        md.append(f"- {key}: {value}")
    md += ["", "## Events", ""]
    md += _md_table(("event", "payload [kg]", "t0 [s]", "speed ratio", "stop time [s]", "S/v time [s]",
                     "T_s sample [s]", "envelope [s]", "over [s]"),
                    [(r[0], r[2], r[3], r[4], r[5], r[6], r[7], r[8], r[9]) for r in ev_rows])
    md += ["", "## The fitted curves (stop_time_curve.toml)", ""]
    for f in fits:
        md += [f"Payload class {f.curve.payload:g} kg: {f.events} events; over-estimate of the events' T_s "
               f"samples {f.over.min():.4f} / {np.median(f.over):.4f} / {f.over.max():.4f} s (min / median / max), "
               f"ratio {f.over_ratio.min():.3f} / {np.median(f.over_ratio):.3f} / {f.over_ratio.max():.3f}"
               + (f"; {f.raised} breakpoints raised to a lighter class's value" if f.raised else "") + ".", ""]
        md += _md_table(("speed ratio", "T_s [s]"), list(zip(f.curve.speed_ratio, f.curve.stop_time)))
        md.append("")
    md += ["## Per joint (time [s] / distance / initial speed)", ""]
    md += _md_table(("event",) + tuple(robot.joint_names),
                    [(k,) + tuple(f"{m.joint_stop_time[j]:.3f} / {m.joint_distance[j]:.4f} / {m.joint_speed[j]:.3f}"
                                  for j in range(robot.nq)) for k, m in enumerate(measurements)])
    md += ["", "## Per link point, the largest over the events (points.csv has every event)", ""]
    rows = []
    for i, name in enumerate(names):
        rows.append((name, max(m.point_speed[i] for m in measurements), max(m.point_stop_time[i] for m in measurements),
                     max(m.point_distance[i] for m in measurements)))
    md += _md_table(("link point", "initial speed [m/s]", "stop time [s]", "distance [m]"),
                    [(r[0], float(r[1]), float(r[2]), float(r[3])) for r in rows])
    if skipped:
        md += ["", "## Skipped triggers", ""] + [f"- {s.trigger_time:.6f} s: {s.reason}" for s in skipped]
    md += ["", "## Figures", "", "![T_s against speed](stop_time_vs_speed.png)", "", "![stops](stops.png)", "",
           "![distances](distances.png)", ""]
    (out / "report.md").write_text("\n".join(md), encoding="utf-8")
    written.append(out / "report.md")
    return written
