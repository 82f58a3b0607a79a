"""`cobotsafe campaign` (cobotsafe.sim.campaign): the campaign's runs, resumption, the Parquet tables and the report,
on Ray started here and on a real two-node Ray cluster on 127.0.0.1 (`ray start`), whose rows must equal the local
run's: each run is deterministic wherever it executes."""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("ray")
pytest.importorskip("pyarrow")
pytest.importorskip("pandas")
pytest.importorskip("toppra")
pytest.importorskip("open3d")

from cobotsafe.sim.campaign import Campaign, finished_ids, run_campaign  # noqa: E402
from cobotsafe.sim.campaign_report import read_tables  # noqa: E402
from cobotsafe.sim.params import SimParams  # noqa: E402
from cobotsafe.sim.records import EXECUTION_COLUMNS  # noqa: E402
from cobotsafe.sim.worker import RunSpec  # noqa: E402

# Tiny: one robot, two scenarios, two criteria, 1.5 s simulated each (a few seconds per run).
TINY = dict(setups=("paper",), robots=("baxter",), seeds=(3, 4), criteria=("pfl", "mixed"), duration=1.5)
RAY = [str(Path(sys.executable).with_name("ray"))]


def test_campaign_names_bad_input():
    for kwargs, match in ((dict(setups=("fast",)), r"setups\[0\]"), (dict(setups=()), "setups is empty"), (dict(robots=("yumi",)), r"robots\[0\]"),
                          (dict(criteria=("pfl", "ssn")), r"criteria\[1\]"), (dict(seeds=(1, 1)), "twice"),
                          (dict(seeds=(-1,)), r"seeds\[0\]"), (dict(grid={"velocity_fraction": (0.5,)}), "grid"),
                          (dict(draws={"stop_time": (0.6, 0.4)}), "low <= high"),
                          (dict(grid={"stop_time": (0.5,)}, draws={"stop_time": (0.4, 0.6)}), "both"),
                          (dict(duration=-1.0), "duration")):
        with pytest.raises(ValueError, match=match):
            Campaign(**{**TINY, **kwargs})


def test_runs_grid_draws_and_ids():
    camp = Campaign(**{**TINY, "seeds": (0, 1), "grid": {"stop_time": (0.4, 0.5)},
                       "draws": {"human_distance": (1.5, 1.7)}})
    runs = camp.runs()
    assert len(runs) == 2 * 2 * 2                            # seeds x grid x criteria (TINY: 2 seeds)
    assert len({r.run_id for r in runs}) == len(runs)
    assert [r.run_id for r in runs] == [r.run_id for r in camp.runs()]     # deterministic
    for seed in (0, 1):
        drawn = {r.params.human_distance for r in runs if r.seed == seed}
        assert len(drawn) == 1 and 1.5 <= drawn.pop() <= 1.7   # one draw per scenario, every criterion shares it
    assert {r.params.stop_time for r in runs} == {0.4, 0.5}
    # camera poses as an axis; a field added later (LATER_FIELDS) at its neutral value leaves the id as it was
    cams = Campaign(**{**TINY, "grid": {"camera_side_shift": (0.0, 0.3)}}).runs()
    assert sorted({r.params.camera_side_shift for r in cams}) == [0.0, 0.3] and len({r.run_id for r in cams}) == 8
    base = RunSpec("baxter", "pfl", 3, SimParams.for_setup("paper", duration=1.5))
    assert "camera_side_shift" not in base.key()["params"]
    assert "camera_side_shift" in RunSpec("baxter", "pfl", 3, base.params.with_(camera_side_shift=0.3)).key()["params"]
    assert all(r.params.controller == "capture_state" for r in runs)   # the paper setup's fields
    both = Campaign(**{**TINY, "setups": ("paper", "certified")}).runs()
    assert [r.params.setup for r in both] == ["paper"] * 4 + ["certified"] * 4
    # the id is of the spec: equal specs, equal ids; one field changed, another id
    p = SimParams.for_setup("paper", duration=1.5)
    assert RunSpec("baxter", "pfl", 3, p).run_id == RunSpec("baxter", "pfl", 3, SimParams.for_setup("paper",
                                                                                                   duration=1.5)).run_id
    assert RunSpec("baxter", "pfl", 3, p).run_id != RunSpec("baxter", "pfl", 3, p.with_(latency=0.1)).run_id
    with pytest.raises(ValueError, match="RunSpec.criterion"):
        RunSpec("baxter", "fast", 3, p)


def _comparable(frames):
    """The tables with the execution columns dropped, rows in run id order."""
    out = {}
    for name, df in frames.items():
        if not len(df):
            out[name] = df
            continue
        df = df.drop(columns=[c for c in EXECUTION_COLUMNS if c in df.columns])
        keys = ["run_id"] + (["index"] if "index" in df.columns else []) + (["t"] if name == "contacts" else [])
        out[name] = df.sort_values(keys).reset_index(drop=True)
    return out


def _assert_equal_tables(a, b):
    import pandas.testing as pdt

    for name in ("runs", "samples", "contacts"):
        pdt.assert_frame_equal(a[name], b[name], check_exact=True, obj=name)


@pytest.fixture(scope="module")
def local_run(tmp_path_factory):
    """The tiny campaign on Ray started here (one actor)."""
    out = tmp_path_factory.mktemp("campaign-local")
    summary = run_campaign(Campaign(**TINY), out, workers=1, progress=False)
    return out, summary


def test_local_campaign_tables_report_and_resume(local_run, tmp_path):
    out, summary = local_run
    frames = read_tables(out)
    runs, samples = frames["runs"], frames["samples"]
    assert sorted(runs.criterion) == ["mixed", "mixed", "pfl", "pfl"] and set(runs.setup) == {"paper"}
    assert not runs.certified.any()
    n = int(runs.samples.iloc[0])
    assert n == int(np.floor(1.5 / 0.12 + 1e-9)) + 1 and len(samples) == 4 * n    # one row per recorded sample
    # summary.json keeps reproduce's keys, pooled
    s = json.loads((out / "summary.json").read_text())
    for name in ("pfl", "mixed"):
        c = s["criteria"][name]
        assert {"mean", "n", "ci95"} <= set(c["r"]) and {"violations", "impacts_over_limit", "forces_over_limit",
                                                         "throughput_cycles_per_min"} <= set(c)
        assert c["r"]["n"] == int(runs[runs.criterion == name].r_n.sum())
        assert c["violations"] == int(runs[runs.criterion == name].violations.sum())
    assert {"r_pfl_lt_ssm_p", "r_ssm_lt_mixed_p", "v_pfl_lt_ssm_p", "v_ssm_lt_mixed_p"} <= set(s["tests"])
    assert s["setup"] == "paper" and s["certified"] is False
    assert set(s["setups"]) == {"paper"}
    report = (out / "report.md").read_text()
    assert "NOT CERTIFIED" in report.splitlines()[0] and "What was reproduced" in "\n".join(report.splitlines()[:4])
    assert (out / "paper" / "fig5_r_distribution.png").stat().st_size > 1000 and "(paper/fig5_r_distribution.png)" in report
    # resumable: a second start over the same folder runs nothing; one more seed runs only that seed's runs
    before = {p.name: p.stat().st_mtime_ns for p in (out / "runs").glob("*.parquet")}
    copy = tmp_path / "again"
    shutil.copytree(out, copy)
    run_campaign(Campaign(**TINY), copy, workers=1, progress=False, report=False)
    log = [json.loads(line) for line in (copy / "executions.jsonl").read_text().splitlines()]
    assert log[-1]["executed"] == 0 and log[-1]["skipped"] == 4
    assert {p.name: p.stat().st_mtime_ns for p in (copy / "runs").glob("*.parquet")} == before
    more = Campaign(**{**TINY, "seeds": (3, 4, 5), "criteria": ("pfl",)})
    run_campaign(more, copy, workers=1, progress=False, report=False)
    log = [json.loads(line) for line in (copy / "executions.jsonl").read_text().splitlines()]
    assert log[-1]["executed"] == 1 and log[-1]["skipped"] == 2
    assert finished_ids(copy) >= {r.run_id for r in more.runs()}
    # --report-only: the union of every finished run in the folder
    from cobotsafe.sim.campaign import main

    assert main(["--report-only", "--out", str(copy), "--no-progress"]) == 0
    union = json.loads((copy / "summary.json").read_text())
    assert union["runs"] == 5 and union["per_seed"]["seeds"] == 3 and union["seeds"] == [3, 4, 5]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start_node(args, env, log: Path) -> subprocess.Popen:
    """`ray start ... --block` in a session of its own: the node lives as long as this process, and stopping it
    stops only this node (`ray stop` would stop every Ray node of the machine, a user's running campaign too)."""
    return subprocess.Popen(RAY + ["start", "--block"] + args, env=env, stdout=log.open("w"), stderr=subprocess.STDOUT,
                            start_new_session=True)


def _stop_nodes(nodes, temp: Path) -> None:
    for p in nodes:
        try:
            os.killpg(p.pid, signal.SIGTERM)
        except ProcessLookupError:
            pass
    for p in nodes:
        try:
            p.wait(timeout=30)
        except subprocess.TimeoutExpired:
            pass
        try:      # whatever of the node outlived its `ray start` in its process group (the per-node agents do)
            os.killpg(p.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        p.wait(timeout=10)
    # and whatever left the group (the node processes name its session folder under temp)
    subprocess.run(["pkill", "-KILL", "-f", str(temp)], timeout=30)


def test_two_node_cluster_gives_the_local_rows(local_run, tmp_path):
    """A Ray head and one more worker node on 127.0.0.1 (`ray start`), one CPU each; the tiny campaign through
    --address with two actors (one per node, by their CPU; one scenario each); its rows equal the local run's. The
    cluster (only it) is stopped however the test ends."""
    out_local, _ = local_run
    port = _free_port()
    temp = Path(f"/tmp/cs-ray-{os.getpid()}-{port}")       # short: Ray's socket paths must stay under 107 chars
    env = dict(os.environ, RAY_USAGE_STATS_ENABLED="0", OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1",
               PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}")
    address = f"127.0.0.1:{port}"
    nodes = []
    try:
        nodes.append(_start_node(["--head", "--node-ip-address=127.0.0.1", f"--port={port}", "--num-cpus=1",
                                  "--include-dashboard=false", f"--temp-dir={temp}", "--disable-usage-stats"], env,
                                 tmp_path / "head.log"))
        check = (
            "import ray, sys, time\n"
            "for attempt in range(90):\n"
            "    try:\n"
            "        ray.init(address=%r, log_to_driver=False); break\n"
            "    except Exception:\n"
            "        time.sleep(1)\n"
            "for _ in range(%d):\n"
            "    if len([n for n in ray.nodes() if n['Alive']]) == %d: break\n"
            "    time.sleep(1)\n"
            "print(len([n for n in ray.nodes() if n['Alive']]), int(ray.cluster_resources().get('CPU', 0)))")
        up = subprocess.run([sys.executable, "-c", check % (address, 90, 1)], env=env, timeout=180,
                            capture_output=True, text=True)
        assert up.stdout.split()[-2:] == ["1", "1"], up.stdout + up.stderr + (tmp_path / "head.log").read_text()
        nodes.append(_start_node([f"--address={address}", "--node-ip-address=127.0.0.1", "--num-cpus=1"], env,
                                 tmp_path / "node.log"))
        up = subprocess.run([sys.executable, "-c", check % (address, 90, 2)], env=env, timeout=180,
                            capture_output=True, text=True)
        assert up.stdout.split()[-2:] == ["2", "2"], up.stdout + up.stderr + (tmp_path / "node.log").read_text()
        out = tmp_path / "campaign-cluster"
        cli = subprocess.run([sys.executable, "-m", "cobotsafe.cli", "campaign", "--setup", "paper", "--robot", "baxter",
                              "--seeds", "2", "--first-seed", "3", "--criteria", "pfl,mixed", "--duration", "1.5",
                              "--out", str(out), "--address", address, "--workers", "2", "--no-progress"],
                             env=env, timeout=420, capture_output=True, text=True)
        assert cli.returncode == 0, cli.stdout + cli.stderr
    finally:
        _stop_nodes(nodes, temp)
        shutil.rmtree(temp, ignore_errors=True)
    _assert_equal_tables(_comparable(read_tables(out_local)), _comparable(read_tables(out)))
    log = json.loads((out / "executions.jsonl").read_text().splitlines()[-1])
    assert log["address"] == address and log["executed"] == 4
