"""The simulator's speed-ups change no result: per-process caches leave no state behind, and the pruned contact
search and perception gap return exactly what the whole-surface computation returns."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

pytest.importorskip("pinocchio")
pytest.importorskip("toppra")
pytest.importorskip("open3d")

import cobotsafe as cs  # noqa: E402
from cobotsafe.sim import human, simulate as sim  # noqa: E402
from cobotsafe.sim.params import SimParams  # noqa: E402

SEED = 5


def _fields(run):
    out = {f.name: getattr(run, f.name) for f in dataclasses.fields(run)
           if f.name not in ("wall_time", "kernel_time", "contacts", "snapshot")}
    out["contacts"] = [dataclasses.astuple(c) for c in run.contacts]
    out["snapshot"] = run.snapshot
    return out


def _same(x, y) -> bool:
    if isinstance(x, dict):
        return x.keys() == y.keys() and all(_same(x[k], y[k]) for k in x)
    if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
        x, y = np.asarray(x), np.asarray(y)
        return x.dtype == y.dtype and (np.array_equal(x, y, equal_nan=x.dtype.kind == "f"))
    if isinstance(x, (list, tuple)):
        return len(x) == len(y) and all(_same(a, b) for a, b in zip(x, y))
    return x == y or (x != x and y != y)


def test_a_warm_run_equals_a_cold_one():
    """The robot models, the nominal task and the scene are cached per process: a second run of the same spec, on
    the caches the first one filled (the scene's per-instant poses and surfaces included), gives the same Run."""
    params = SimParams(duration=2.0, human_peak_speed=None, human_speed=0.0, perception_gap=0.0)
    sim._robot.cache_clear()
    sim._nominal_task.cache_clear()
    human._cached_scene.cache_clear()
    cold = simulate_run(params)
    other = sim.simulate("baxter", "pfl", SEED + 1, params)     # another scenario in between
    warm = simulate_run(params)
    assert sim._nominal_task.cache_info().hits >= 2 and human._cached_scene.cache_info().hits >= 1
    a, b = _fields(cold), _fields(warm)
    for key in a:
        assert _same(a[key], b[key]), key
    assert not np.array_equal(other.min_distance, cold.min_distance)


def simulate_run(params):
    return sim.simulate("baxter", "mixed", SEED, params)


def test_cached_surfaces_are_read_only():
    scene = human.make_scene("baxter", SEED, 3.0, peak_speed=0.25, cameras=2)
    assert human.make_scene("baxter", SEED, 3.0, peak_speed=0.25, cameras=2) is scene
    surf = scene.surface(1.0)
    assert scene.surface(1.0) is surf
    with pytest.raises(ValueError):
        surf.points[0, 0] = 0.0


@pytest.mark.parametrize("robot", ["baxter", "panda"])
def test_pruned_contact_search_equals_the_whole_surface(robot):
    """_nearest_surface and _scene_gap (bounding spheres of sample groups) against _surface_distance and
    perception_gap over all 8,000 samples, bit for bit, robots placed at random and moved into the person."""
    rob = cs.robots.load(robot)
    scene = human.make_scene(robot, SEED, 12.0, station=dict(distance=0.9))
    radius = np.asarray(rob.radius)
    rng = np.random.default_rng(0)
    for j in range(40):
        t = float(rng.uniform(0.0, 12.0))
        q = rng.uniform(rob.lower, rob.upper)
        a, b = rob.positions(q)
        shift = rng.uniform(-0.2, 0.8) * np.array([1.0, 0.0, 0.0])    # some poses reach into the body
        a, b = a + shift, b + shift
        surf = scene.surface(t)
        assert sim._nearest_surface(scene, t, a, b, radius) == sim._surface_distance(surf.points, a, b, radius)
        visible = scene.visible(t, (a, b, radius))
        for reach in (0.05, sim.GAP_REACH):
            assert sim._scene_gap(scene, t, visible, a, b, radius, reach) == \
                sim.perception_gap(surf, visible, a, b, radius, reach)
