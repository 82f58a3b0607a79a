"""The monitor's one-pass C++ cloud loader (cobotsafe/cloud.hpp, on a message's strided views) on the dtypes it
takes, against the same loader on the float64 copies the monitor makes of the others (64-bit or byte-swapped
fields): the same positions, c, 1/m_H and region codes, the same rejection with the same first offending index, and
the same delta from the monitor; and both against NumPy's own conversion of the same cloud."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

pytest.importorskip("pinocchio")

import cobotsafe as cs  # noqa: E402
from cobotsafe.monitor import Monitor, load_cell  # noqa: E402


def records(rng, n, label_dtype, step=16):
    """A PointCloud2-like buffer: float32 x, y, z at 0, 4, 8 and the label at 12; (xyz view, label view)."""
    raw = np.zeros(n * step, dtype=np.uint8)
    xyz = np.ndarray((n, 3), np.float32, buffer=raw, strides=(step, 4))
    lab = np.ndarray((n,), label_dtype, buffer=raw, offset=12, strides=(step,))
    xyz[:] = rng.uniform(-1.0, 1.5, (n, 3))
    lab[:] = rng.integers(0, 12, n)
    return xyz, lab


@pytest.fixture(scope="module", params=["quasi-static", "transient"])
def cell(request):
    """Panda's bundled cell, with the clamped (c only) or the transient contact model (c and 1/m_H per point)."""
    import tomllib
    from importlib import resources

    from cobotsafe.monitor import load_config

    data = tomllib.loads((resources.files("cobotsafe") / "data" / "cells" / "panda.toml").read_text())
    data["contact"]["model"] = request.param
    return cs.robots.load("panda"), load_config(data)


def fresh(robot, cfg):
    mon = Monitor(robot, cfg, timer=lambda: 0.0)    # compute time 0: no overrun on a loaded machine
    rng = np.random.default_rng(1)
    q = robot.random_configuration(rng)
    mon.joint_state(9.99, q, robot.random_velocity(rng, 0.5))
    return mon


@pytest.mark.parametrize("label_dtype", [np.uint8, np.uint16, np.int32, np.float32])
def test_fused_loader_equals_the_numpy_path(cell, label_dtype):
    robot, cfg = cell
    rng = np.random.default_rng(7)
    for trial in range(5):
        xyz, lab = records(rng, int(rng.integers(1, 3000)), label_dtype)
        fused, plain = fresh(robot, cfg), fresh(robot, cfg)
        assert fused.cloud(10.0, xyz, lab)
        # the copying path: int64 labels and a byte-swapped copy of the coordinates are not the loader's dtypes
        assert plain.cloud(10.0, xyz.astype(xyz.dtype.newbyteorder()), lab.astype(np.int64))
        n = len(xyz)
        names = ("_points", "_c", "_labels") + (() if fused._quasi_static else ("_h",))
        assert fused._quasi_static == (cfg.contact.model == "quasi-static")
        for name in names:
            assert np.array_equal(getattr(fused, name)[:n], getattr(plain, name)[:n]), name
        # and what NumPy makes of the same cloud: float64 positions, each point's region code and its table's c
        assert np.array_equal(fused._points[:n], xyz.astype(np.float64))
        assert np.array_equal(fused._labels[:n], lab.astype(np.int64))
        assert np.array_equal(fused._c[:n], fused._c_table[lab.astype(np.int64)])
        a, b = fused.step(10.01), plain.step(10.01)
        assert a.ok and b.ok and a.delta == b.delta and a.limiting == b.limiting and a.region == b.region


@pytest.mark.parametrize("fault", ["nan", "inf", "label_high", "label_negative", "label_fraction"])
def test_fused_loader_rejects_like_the_numpy_path(cell, fault):
    robot, cfg = cell
    rng = np.random.default_rng(3)
    dtype = np.float32 if fault == "label_fraction" else np.int16
    xyz, lab = records(rng, 500, dtype)
    for i in (123, 321):            # two bad points: the first one is named
        if fault == "nan":
            xyz[i, 1] = np.nan
        elif fault == "inf":
            xyz[i, 2] = -np.inf
        elif fault == "label_high":
            lab[i] = 12
        elif fault == "label_negative":
            lab[i] = -3
        else:
            lab[i] = 2.5
    fused, plain = fresh(robot, cfg), fresh(robot, cfg)
    assert not fused.cloud(10.0, xyz, lab)
    assert not plain.cloud(10.0, xyz.astype(xyz.dtype.newbyteorder()), lab.astype(lab.dtype.newbyteorder()))
    assert fused.rejected == plain.rejected and sum(fused.rejected.values()) == 1
    assert fused.watchdog.cloud.detail.startswith("point 123 ")
    assert plain.watchdog.cloud.detail.startswith("point 123 ")
    for mon in (fused, plain):
        out = mon.step(10.01)
        assert out.delta == 0.0 and not out.ok


@pytest.mark.parametrize("threads", [2, 3])
def test_a_cloud_split_over_the_kernels_threads_loads_and_rejects_as_one_thread(cell, threads):
    """cycle.threads > 1: a large cloud is converted in parts on the kernel's threads (cobotsafe/cloud.hpp's
    workspace overload); the buffers, the cycle's outputs and a rejection's message are those of one thread."""
    robot, cfg = cell
    many_cfg = dataclasses.replace(cfg, cycle=dataclasses.replace(cfg.cycle, threads=threads))
    rng = np.random.default_rng(5)
    xyz, lab = records(rng, 3 * 16384 + 77, np.uint16)
    one, many = fresh(robot, cfg), fresh(robot, many_cfg)
    assert many._workspace.threads == threads
    assert one.cloud(10.0, xyz, lab) and many.cloud(10.0, xyz, lab)
    n = len(xyz)
    for name in ("_points", "_c", "_labels") + (() if one._quasi_static else ("_h",)):
        assert np.array_equal(getattr(one, name)[:n], getattr(many, name)[:n]), name
    a, b = one.step(10.01), many.step(10.01)
    assert a.ok and b.ok and a.delta == b.delta and a.limiting == b.limiting and a.region == b.region
    for k, i in enumerate((n - 5, 2 * 16384 + 1)):   # a bad point in the last part, then one in an earlier part too
        xyz[i, 0] = np.nan
        assert not one.cloud(11.0 + k, xyz, lab) and not many.cloud(11.0 + k, xyz, lab)
        assert one.watchdog.cloud.detail == many.watchdog.cloud.detail
        assert many.watchdog.cloud.detail.startswith(f"point {i} ")
