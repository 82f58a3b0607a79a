"""A message's cloud read in place by the kernel (cobotsafe/cloud.hpp's LabelledCloudView, Workspace.scale_cloud):
bit for bit the result of the loader's float64 copy (Workspace.load_cloud, then scale), on every label dtype, thread
count and impact model; and the monitor, fed views of an immutable message, reads it in place with the same outputs
and the same rejections as when it converts a copy."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

pytest.importorskip("pinocchio")

import cobotsafe as cs  # noqa: E402
from cobotsafe.monitor import Monitor, load_cell  # noqa: E402

REGIONS = 12


def record_bytes(rng, n, label_dtype, step=16) -> bytes:
    """A PointCloud2-like buffer (float32 x, y, z at 0, 4, 8, the label at 12) as an immutable bytes object."""
    raw = np.zeros(n * step, dtype=np.uint8)
    xyz = np.ndarray((n, 3), np.float32, buffer=raw, strides=(step, 4))
    lab = np.ndarray((n,), label_dtype, buffer=raw, offset=12, strides=(step,))
    xyz[:] = rng.uniform(-1.0, 1.5, (n, 3))
    lab[:] = rng.integers(0, REGIONS, n)
    return raw.tobytes()


def records(rng, n, label_dtype, step=16):
    """The (xyz, label) views of a fresh message's bytes, as a decoded message has them."""
    return views(record_bytes(rng, n, label_dtype, step), n, label_dtype, step)


def views(data: bytes, n, label_dtype, step=16):
    buf = memoryview(data)
    xyz = np.lib.stride_tricks.as_strided(np.frombuffer(buf, np.float32), shape=(n, 3), strides=(step, 4),
                                          writeable=False)
    lab = np.ndarray((n,), label_dtype, buffer=buf, offset=12, strides=(step,))
    return xyz, lab


def same_result(a: cs.Result, b: cs.Result, per_point: bool) -> None:
    assert a.delta == b.delta and a.limiting == b.limiting
    assert a.pairs_solved == b.pairs_solved and a.reordered == b.reordered
    assert np.array_equal(a.segment_delta, b.segment_delta)
    if per_point:
        assert np.array_equal(a.point_delta, b.point_delta)


@pytest.mark.parametrize("label_dtype", [np.uint8, np.uint16, np.int32, np.float32, np.float64])
@pytest.mark.parametrize("threads", [1, 2])
def test_scale_cloud_is_the_loaded_clouds_scale(label_dtype, threads):
    robot = cs.robots.load("panda")
    cfg = load_cell("panda")
    tables = Monitor(robot, cfg)
    table_c, table_h, table_k = tables._c_table, np.linspace(0.0, 0.4, len(tables._c_table)), tables._k_table
    rng = np.random.default_rng(11)
    limited = 0
    for trial in range(6):
        n = int(rng.integers(1, 3000)) if trial % 3 else 2 * 16384 + 5   # a cloud split over the threads too
        xyz, lab = records(rng, n, label_dtype, step=16 if np.dtype(label_dtype).itemsize <= 4 else 24)
        q = robot.random_configuration(rng)
        seg = robot.segments(q, robot.random_velocity(rng, 0.8), path_acceleration=True)
        seg.radius = np.asarray(robot.radius) + 0.05 + 0.3 * rng.uniform()
        ws = cs.Workspace(len(robot), n, threads)
        points, c, h, codes = np.empty((n, 3)), np.empty(n), np.empty(n), np.empty(n, np.int32)
        for model, reaction_time in (("two_body", 0.0), ("energy", 0.0), ("energy", 0.02)):
            for per_point in (False, True):
                params = cs.Parameters(stop_time=0.3, min_distance=0.05, criterion="mixed", impact_model=model,
                                       contact_reaction_time=reaction_time, per_point=per_point)
                issue, _ = ws.load_cloud(xyz, lab, table_c, table_h, points, c, h, codes)
                assert issue == cs.CloudIssue.none
                k = table_k[codes] if reaction_time > 0 else None
                loaded, in_place = cs.Result(), cs.Result()
                ws.scale(seg, cs.Human(points, c, h, k), params, loaded)
                ws.scale_cloud(seg, xyz, lab, table_c, table_h, table_k if reaction_time > 0 else None, params,
                               in_place)
                same_result(loaded, in_place, per_point)
                limited += loaded.delta < 1.0
    assert limited > 6     # the comparisons are of limited deltas too


def test_scale_cloud_names_a_bad_point_and_a_bad_table_entry():
    robot = cs.robots.load("panda")
    rng = np.random.default_rng(2)
    seg = robot.segments(robot.random_configuration(rng), robot.random_velocity(rng, 0.5))
    table_c = np.full(REGIONS, 0.8)
    params = cs.Parameters(impact_model="two_body")
    ws = cs.Workspace(len(robot), 600, 1)
    raw = np.zeros(600 * 16, np.uint8)
    xyz = np.ndarray((600, 3), np.float32, buffer=raw, strides=(16, 4))
    lab = np.ndarray((600,), np.uint16, buffer=raw, offset=12, strides=(16,))
    xyz[:] = rng.uniform(-1, 1, (600, 3))
    lab[:] = 3
    lab[417] = REGIONS
    with pytest.raises(ValueError, match=r"labels\[417\] = 12: expected an integer region code in 0\.\.11"):
        ws.scale_cloud(seg, xyz, lab, table_c, None, None, params, cs.Result())
    lab[417] = 2
    xyz[55, 2] = np.inf
    with pytest.raises(ValueError, match=r"points\[55\] = inf"):
        ws.scale_cloud(seg, xyz, lab, table_c, None, None, params, cs.Result())
    xyz[55, 2] = 0.0
    bad = table_c.copy()
    bad[5] = -1.0
    with pytest.raises(ValueError, match=r"region_c\[5\] = -1"):
        ws.scale_cloud(seg, xyz, lab, bad, None, None, params, cs.Result())
    with pytest.raises(TypeError):    # a dtype it does not read: the caller converts
        ws.scale_cloud(seg, xyz.astype(np.float16), lab, table_c, None, None, params, cs.Result())


@pytest.fixture(scope="module", params=["quasi-static", "transient", "reacting"])
def cell(request):
    """Panda's bundled cell with the clamped or the transient contact model, or with a contact reaction time (each
    point's k from its region)."""
    import tomllib
    from importlib import resources

    from cobotsafe.monitor import load_config

    data = tomllib.loads((resources.files("cobotsafe") / "data" / "cells" / "panda.toml").read_text())
    data["contact"]["model"] = "transient" if request.param == "transient" else "quasi-static"
    if request.param == "reacting":
        data["safety"]["contact_reaction_time"] = 0.02
    return cs.robots.load("panda"), load_config(data)


def fresh(robot, cfg, threads=1):
    cfg = dataclasses.replace(cfg, cycle=dataclasses.replace(cfg.cycle, threads=threads))
    mon = Monitor(robot, cfg, timer=lambda: 0.0)    # compute time 0: no overrun on a loaded machine
    rng = np.random.default_rng(1)
    mon.joint_state(9.99, robot.random_configuration(rng), robot.random_velocity(rng, 0.5))
    return mon


@pytest.mark.parametrize("threads", [1, 2])
def test_the_monitor_reads_an_immutable_message_in_place_with_the_copys_outputs(cell, threads):
    robot, cfg = cell
    rng = np.random.default_rng(9)
    in_place, copied = fresh(robot, cfg, threads), fresh(robot, cfg, threads)
    limited = 0
    for trial in range(5):
        n = int(rng.integers(1, 4000)) if trial else 2 * 16384 + 3
        xyz, lab = records(rng, n, np.uint16)
        stamp = 10.0 + trial
        assert in_place.cloud(stamp, xyz, lab)
        assert copied.cloud(stamp, np.array(xyz), np.array(lab))       # writable arrays: converted into buffers
        assert in_place._view is not None and copied._view is None
        q, dq = robot.random_configuration(rng), robot.random_velocity(rng, 0.6)
        for mon in (in_place, copied):
            mon.joint_state(stamp + 0.005, q, dq)
        for k in range(2):
            a = in_place.step(stamp + 0.01 + 0.001 * k, per_point=True)
            b = copied.step(stamp + 0.01 + 0.001 * k, per_point=True)
            assert a.ok and b.ok
            assert (a.delta, a.kernel_delta, a.limiting, a.region, a.points) == \
                   (b.delta, b.kernel_delta, b.limiting, b.region, b.points)
            assert np.array_equal(a.point_delta, b.point_delta) and np.array_equal(a.allowance, b.allowance)
            limited += 0.0 < a.kernel_delta < 1.0
        got, want = in_place.latest_cloud(), copied.latest_cloud()
        assert got[0] == want[0] and np.array_equal(got[1], want[1]) and np.array_equal(got[2], want[2])
    assert limited >= 4    # the person limits the robot in most cycles: the comparisons are of real deltas


@pytest.mark.parametrize("fault", ["nan", "label_high", "label_fraction"])
def test_a_bad_message_read_in_place_is_refused_as_the_copy_is(fault):
    robot, cfg = cs.robots.load("panda"), load_cell("panda")
    rng = np.random.default_rng(3)
    dtype = np.float32 if fault == "label_fraction" else np.int16
    raw = bytearray(record_bytes(rng, 500, dtype))
    arr = np.frombuffer(raw, np.uint8)
    for i in (123, 321):            # two bad points: the first one is named
        if fault == "nan":
            arr[16 * i + 4: 16 * i + 8] = np.frombuffer(np.float32(np.nan).tobytes(), np.uint8)
        elif fault == "label_high":
            arr[16 * i + 12: 16 * i + 14] = np.frombuffer(np.int16(REGIONS).tobytes(), np.uint8)
        else:
            arr[16 * i + 12: 16 * i + 16] = np.frombuffer(np.float32(2.5).tobytes(), np.uint8)
    bad_xyz, bad_lab = views(bytes(raw), 500, dtype)
    in_place, copied = fresh(robot, cfg), fresh(robot, cfg)
    assert not in_place.cloud(10.0, bad_xyz, bad_lab)
    assert not copied.cloud(10.0, np.array(bad_xyz), np.array(bad_lab))
    assert in_place.rejected == copied.rejected and sum(in_place.rejected.values()) == 1
    assert in_place.watchdog.cloud.detail == copied.watchdog.cloud.detail
    assert in_place.watchdog.cloud.detail.startswith("point 123 ")
    for mon in (in_place, copied):
        out = mon.step(10.01)
        assert out.delta == 0.0 and not out.ok


def test_a_message_the_kernel_cannot_read_in_place_is_converted():
    """Big-endian fields (a PointCloud2 with is_bigendian) or a float16 label: not read in place (the kernel reads the
    machine's byte order and the PointField types), converted as any writable cloud, with the same outputs."""
    robot, cfg = cs.robots.load("panda"), load_cell("panda")
    rng = np.random.default_rng(4)
    n = 900
    xyz, lab = records(rng, n, np.uint16)
    swapped = memoryview(np.array(xyz, dtype=">f4").tobytes())
    big_xyz = np.frombuffer(swapped, dtype=">f4").reshape(n, 3)
    big_lab = np.frombuffer(memoryview(np.array(lab, dtype=">u2").tobytes()), dtype=">u2")
    assert not big_xyz.flags.writeable
    half_lab = np.frombuffer(memoryview(np.asarray(lab, dtype=np.float16).tobytes()), dtype=np.float16)
    reference = fresh(robot, cfg)
    assert reference.cloud(10.0, np.array(xyz), np.array(lab))
    want = reference.step(10.01)
    for points, labels in ((big_xyz, big_lab), (xyz, half_lab)):
        mon = fresh(robot, cfg)
        assert mon.cloud(10.0, points, labels)
        assert mon._view is None
        got = mon.step(10.01)
        assert got.ok and (got.delta, got.limiting, got.region) == (want.delta, want.limiting, want.region)
