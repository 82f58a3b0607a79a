"""Every bad input raises ValueError naming the quantity, the index, the value and what was expected
(design §7)."""

from __future__ import annotations

import re

import numpy as np
import pytest

import cobotsafe as cs
from paper_model import scale_two_body  # noqa: E402
from reference import random_segment

SEGMENT_ARRAYS = ("a", "b", "va", "vb", "maa", "mab", "mbb", "radius")
L, N = 3, 4  # segments and points of the valid base scene


def base_scene():
    """A valid scene: 3 rigid segments (the middle one a capsule), 4 points, per-point c and 1/m_H."""
    rng = np.random.default_rng(7)
    segs = [random_segment(rng, radius=r, length=0.3) for r in (0.0, 0.05, 0.02)]
    seg = {name: np.array([getattr(s, name) for s in segs]) for name in SEGMENT_ARRAYS}
    human = dict(points=np.array([[0.5, 0.0, 0.0], [0.0, 0.6, 0.0], [0.0, 0.0, 0.7], [0.8, 0.8, 0.0]]),
                 c=np.array([0.3, 0.5, 0.7, 0.9]), inv_human_mass=np.array([0.1, 0.0, 0.2, 0.05]))
    return seg, human


def scale(seg, human, **params):
    args = dict(human)
    points, c = args.pop("points"), args.pop("c")
    return scale_two_body(cs.Segments(**seg), points, c, **{**args, **params})


def raises(seg, human, *fragments, **params):
    """scale() must raise ValueError whose message holds every fragment (literal text)."""
    with pytest.raises(ValueError) as info:
        scale(seg, human, **params)
    message = str(info.value)
    for fragment in fragments:
        assert fragment in message, f"{fragment!r} missing from the message {message!r}"
    return message


def numbers_in(message):
    return [float(x) for x in re.findall(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?", message)]


def test_base_scene_is_valid():
    res = scale(*base_scene())
    assert 0.0 <= res.delta <= 1.0


# ---------------------------------------------------------------------------------------------
# Shapes
# ---------------------------------------------------------------------------------------------
WRONG_SEGMENT_SHAPES = [
    ("a", (L, 2)), ("a", (L,)), ("a", (L, 3, 1)),
    ("b", (L - 1, 3)), ("b", (L, 4)),
    ("va", (L + 1, 3)), ("va", (3,)),
    ("vb", (L, 2)),
    ("maa", (L, 3)), ("maa", (L, 3, 2)), ("maa", (L - 1, 3, 3)),
    ("mab", (L, 2, 3)), ("mab", (L + 1, 3, 3)),
    ("mbb", (L, 9)), ("mbb", (3, 3)),
    ("radius", (L + 1,)), ("radius", (L, 1)),
]


@pytest.mark.parametrize("name, shape", WRONG_SEGMENT_SHAPES, ids=[f"{n}{s}" for n, s in WRONG_SEGMENT_SHAPES])
def test_wrong_segment_array_shape(name, shape):
    seg, human = base_scene()
    seg[name] = np.zeros(shape)
    with pytest.raises(ValueError) as info:
        cs.Segments(**seg)
    message = str(info.value)
    assert message.startswith(name + " "), message          # the quantity
    assert "expected" in message, message                   # the expectation
    assert str(tuple(shape)) in message or f"has {shape[0]} rows" in message, message  # the offending shape


WRONG_HUMAN_SHAPES = [
    ("points", (N, 2)), ("points", (N,)), ("points", (N, 3, 1)),
    ("c", (N + 1,)), ("c", (N - 1,)), ("c", (N, 1)),
    ("inv_human_mass", (N + 2,)), ("inv_human_mass", (N, 2)),
]


@pytest.mark.parametrize("name, shape", WRONG_HUMAN_SHAPES, ids=[f"{n}{s}" for n, s in WRONG_HUMAN_SHAPES])
def test_wrong_human_array_shape(name, shape):
    seg, human = base_scene()
    human[name] = np.zeros(shape)
    message = raises(seg, human, name, "expected")
    assert message.startswith(name + " "), message


@pytest.mark.parametrize("name, shape", [("points", (N, 2)), ("c", (N, 1))])
def test_point_array_shape_message_does_not_call_the_point_count_L(name, shape):
    # L is the number of segments everywhere else (docs, Segments); a point array is (N, 3) or (N,).
    seg, human = base_scene()
    human[name] = np.zeros(shape)
    message = raises(seg, human, name)
    assert "(L" not in message, f"message for a point array speaks of L: {message!r}"


def test_segments_must_be_segments():
    seg, human = base_scene()
    with pytest.raises(ValueError, match=r"segments is a dict: expected cobotsafe.Segments"):
        scale_two_body(seg, human["points"], human["c"])


def test_unreadable_array():
    seg, human = base_scene()
    seg["va"] = [["x", 0, 0]] * L
    with pytest.raises(ValueError, match=r"^va could not be read as an array of floats"):
        cs.Segments(**seg)


# ---------------------------------------------------------------------------------------------
# Values: NaN, inf, signs
# ---------------------------------------------------------------------------------------------
NON_FINITE = [
    ("a", (2, 1)), ("b", (0, 2)), ("va", (1, 0)), ("vb", (2, 2)),
    ("maa", (1, 0, 0)), ("mab", (2, 1, 2)), ("mbb", (0, 2, 2)), ("radius", (2,)),
]


@pytest.mark.parametrize("bad", (np.nan, np.inf, -np.inf), ids=("nan", "inf", "-inf"))
@pytest.mark.parametrize("name, where", NON_FINITE, ids=[n for n, _ in NON_FINITE])
def test_non_finite_segment_value(name, where, bad):
    seg, _ = base_scene()
    seg[name] = seg[name].copy()
    seg[name][where] = bad
    if name in ("maa", "mbb"):  # keep it symmetric so that finiteness is what fails
        seg[name][(where[0], where[2], where[1])] = bad
    with pytest.raises(ValueError) as info:
        cs.Segments(**seg)
    message = str(info.value)
    for fragment in (f"{name}[{where[0]}]", str(bad), "expected a finite number"):
        assert fragment in message, (fragment, message)


@pytest.mark.parametrize("bad", (np.nan, np.inf, -np.inf), ids=("nan", "inf", "-inf"))
@pytest.mark.parametrize("name, where", [("points", (2, 1)), ("c", (3,)), ("inv_human_mass", (1,))])
def test_non_finite_human_value(name, where, bad):
    seg, human = base_scene()
    human[name] = human[name].copy()
    human[name][where] = bad
    raises(seg, human, f"{name}[{where[0]}]", str(bad), "expected a finite number")


def test_negative_radius():
    seg, human = base_scene()
    seg["radius"] = np.array([0.0, 0.05, -0.01])
    with pytest.raises(ValueError) as info:
        cs.Segments(**seg)
    for fragment in ("radius[2]", "-0.01", "expected a radius >= 0"):
        assert fragment in str(info.value), str(info.value)


def test_negative_scalar_radius():
    seg, _ = base_scene()
    seg["radius"] = -0.5
    with pytest.raises(ValueError, match=r"radius\[0\] = -0\.5 m: expected a radius >= 0"):
        cs.Segments(**seg)


def test_negative_c():
    seg, human = base_scene()
    human["c"] = np.array([0.3, 0.5, -0.25, 0.9])
    raises(seg, human, "c[2]", "-0.25", "expected", ">= 0")


def test_negative_scalar_c():
    seg, human = base_scene()
    human["c"] = -1.0
    raises(seg, human, "c[0]", "-1", "expected", ">= 0")


def test_negative_inv_human_mass():
    seg, human = base_scene()
    human["inv_human_mass"] = np.array([0.1, 0.0, 0.2, -0.05])
    raises(seg, human, "inv_human_mass[3]", "-0.05", "expected", ">= 0")


@pytest.mark.parametrize("criterion", ("mixed", "ssm", "pfl"))
def test_value_checks_hold_for_every_criterion(criterion):
    seg, human = base_scene()
    human["c"] = np.array([0.3, np.nan, 0.7, 0.9])
    raises(seg, human, "c[1]", "nan", criterion=criterion)


# ---------------------------------------------------------------------------------------------
# Parameters
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("value, fragments", [
    (0.0, ("stop_time = 0", "expected T_s > 0")),
    (-0.5, ("stop_time = -0.5", "expected T_s > 0")),
    (np.nan, ("stop_time = nan", "expected a finite number")),
    (np.inf, ("stop_time = inf", "expected a finite number")),
])
def test_bad_stop_time(value, fragments):
    raises(*base_scene(), *fragments, stop_time=value)


@pytest.mark.parametrize("value, fragments", [
    (-0.01, ("min_distance = -0.01", "expected >= 0")),
    (np.nan, ("min_distance = nan", "expected a finite number")),
    (-np.inf, ("min_distance = -inf", "expected a finite number")),
])
def test_bad_min_distance(value, fragments):
    raises(*base_scene(), *fragments, min_distance=value)


def test_zero_min_distance_is_valid():
    assert 0.0 <= scale(*base_scene(), min_distance=0.0).delta <= 1.0


@pytest.mark.parametrize("name, value", [("criterion", "Mixed"), ("criterion", "iso"), ("criterion", None),
                                         ("solver", "fast"), ("solver", "")])
def test_unknown_names(name, value):
    expected = "'mixed', 'ssm', 'pfl'" if name == "criterion" else "'exact', 'paper'"
    raises(*base_scene(), f"{name} = {value!r}", f"expected one of {expected}", **{name: value})


def test_non_numeric_parameter():
    raises(*base_scene(), "stop_time = 'fast'", "expected a number of seconds", stop_time="fast")


# ---------------------------------------------------------------------------------------------
# Mass blocks
# ---------------------------------------------------------------------------------------------
def with_block(name, k, block):
    seg, human = base_scene()
    seg[name] = seg[name].copy()
    seg[name][k] = block
    return seg


def segments_error(seg):
    with pytest.raises(ValueError) as info:
        cs.Segments(**seg)
    return str(info.value)


@pytest.mark.parametrize("name", ("maa", "mbb"))
def test_block_not_symmetric(name):
    seg, _ = base_scene()
    block = seg[name][1].copy()
    block[0, 2] += 1e-3  # far above 1e-9 * max|m|
    message = segments_error(with_block(name, 1, block))
    for fragment in (f"{name}[1]", "not symmetric", "expected <="):
        assert fragment in message, message
    assert any(np.isclose(x, 1e-3, rtol=1e-3) for x in numbers_in(message)), message  # the asymmetry


def test_tiny_asymmetry_is_accepted():
    seg, _ = base_scene()
    block = seg["maa"][0].copy()
    block[0, 1] *= 1.0 + 1e-13  # rounding-level, as from Pinocchio
    cs.Segments(**with_block("maa", 0, block))


@pytest.mark.parametrize("name", ("maa", "mbb"))
def test_block_not_psd(name):
    # Symmetric, one clearly negative eigenvalue.
    bad = np.diag([0.2, 0.1, -0.05])
    message = segments_error(with_block(name, 2, bad))
    for fragment in (f"{name}[2]", "not positive semi-definite", "expected >="):
        assert fragment in message, message
    assert any(np.isclose(x, -0.05, rtol=1e-6) for x in numbers_in(message)), message  # lambda_min


def test_six_by_six_not_psd_although_blocks_are():
    # maa = mbb = I/10 are PSD and mab = diag(0.1, 0.2, 0.2) keeps rigidity along r_ba = e_x
    # ((maa - mab) e_x = 0), but [[maa, mab], [mab^T, mbb]] has eigenvalue 0.1 - 0.2 = -0.1.
    I = np.eye(3) / 10.0
    mab = np.diag([0.1, 0.2, 0.2])
    m6 = np.block([[I, mab], [mab.T, I]])
    lam = np.linalg.eigvalsh(m6)[0]
    assert lam < 0 and np.all(np.linalg.eigvalsh(I) >= 0)
    v = [[0.0, 1.0, 0.0]]
    with pytest.raises(ValueError) as info:
        cs.Segments(a=[[0, 0, 0]], b=[[1, 0, 0]], va=v, vb=v, maa=[I], mab=[mab], mbb=[I])
    message = str(info.value)
    for fragment in ("[[maa, mab], [mab^T, mbb]][0]", "not positive semi-definite", "expected >="):
        assert fragment in message, message
    assert any(np.isclose(x, lam, rtol=1e-6) for x in numbers_in(message)), (lam, message)


def test_semi_definite_blocks_are_accepted():
    # A point mass seen through a rank-deficient Jacobian: PSD, singular, valid.
    P = np.diag([0.1, 0.1, 0.0])
    v = [[0.0, 1.0, 0.0]]
    cs.Segments(a=[[0, 0, 0]], b=[[1, 0, 0]], va=v, vb=v, maa=[P], mab=[P], mbb=[P])


# ---------------------------------------------------------------------------------------------
# Rigidity (ERRATA §8)
# ---------------------------------------------------------------------------------------------
def test_velocities_not_rigid():
    seg, _ = base_scene()
    rba = seg["b"][1] - seg["a"][1]
    seg["vb"] = seg["vb"].copy()
    seg["vb"][1] += 0.5 * rba / np.linalg.norm(rba)  # b moves away from a along the axis: stretching
    residual = abs(np.dot(rba, seg["vb"][1] - seg["va"][1]))
    message = segments_error(seg)
    for fragment in ("segment 1", "not rigid", "r_ba . (vb - va)", "expected <="):
        assert fragment in message, message
    assert any(np.isclose(x, residual, rtol=1e-5) for x in numbers_in(message)), (residual, message)


def test_rounding_level_velocity_residual_is_accepted():
    seg, _ = base_scene()
    rba = seg["b"][0] - seg["a"][0]
    seg["vb"] = seg["vb"].copy()
    seg["vb"][0] += 1e-9 * rba / np.linalg.norm(rba)  # 1e-9 m/s along the axis, inside 1e-6 relative
    cs.Segments(**seg)


def test_mass_blocks_of_two_bodies_not_rigid():
    # Endpoints on two different bodies: independent Jacobians, PSD M6, but J_a^T r_ba != J_b^T r_ba.
    rng = np.random.default_rng(3)
    nv = 6
    Binv = np.linalg.inv(np.diag(rng.uniform(1.0, 5.0, nv)))
    J_a, J_b = rng.normal(size=(3, nv)), rng.normal(size=(3, nv))
    maa, mab, mbb = J_a @ Binv @ J_a.T, J_a @ Binv @ J_b.T, J_b @ Binv @ J_b.T
    maa, mbb = 0.5 * (maa + maa.T), 0.5 * (mbb + mbb.T)
    a, b = np.zeros(3), np.array([0.3, 0.0, 0.0])
    residual = np.linalg.norm((maa - mab) @ (b - a))
    zero = [[0.0, 0.0, 0.0]]  # at rest: the velocity check passes
    with pytest.raises(ValueError) as info:
        cs.Segments(a=[a], b=[b], va=zero, vb=zero, maa=[maa], mab=[mab], mbb=[mbb])
    message = str(info.value)
    for fragment in ("segment 0", "not rigid", "(maa - mab) r_ba", "expected <="):
        assert fragment in message, message
    assert any(np.isclose(x, residual, rtol=1e-5) for x in numbers_in(message)), (residual, message)


def test_mass_blocks_not_rigid_on_the_b_side():
    # (maa - mab) r_ba = 0 but (mab^T - mbb) r_ba != 0: with x in the null space of J_a,
    # J_b = J_a - r_ba (B x)^T / |r_ba|^2 gives J_a B^-1 (J_a - J_b)^T r_ba = J_a x = 0 and
    # J_b B^-1 (J_a - J_b)^T r_ba = J_b x = -r_ba (x^T B x)/|r_ba|^2 != 0.
    rng = np.random.default_rng(4)
    nv = 4
    B = np.diag(rng.uniform(1.0, 5.0, nv))
    J_a = rng.normal(size=(3, nv))
    x = np.linalg.svd(J_a)[2][-1]  # J_a x = 0
    rba = np.array([0.0, 0.25, 0.0])
    J_b = J_a - np.outer(rba, B @ x) / np.dot(rba, rba)
    Binv = np.linalg.inv(B)
    maa, mab, mbb = J_a @ Binv @ J_a.T, J_a @ Binv @ J_b.T, J_b @ Binv @ J_b.T
    maa, mbb = 0.5 * (maa + maa.T), 0.5 * (mbb + mbb.T)
    assert np.linalg.norm((maa - mab) @ rba) < 1e-12
    residual = np.linalg.norm((mab.T - mbb) @ rba)
    zero = [[0.0, 0.0, 0.0]]
    with pytest.raises(ValueError) as info:
        cs.Segments(a=[[0, 0, 0]], b=[rba], va=zero, vb=zero, maa=[maa], mab=[mab], mbb=[mbb])
    message = str(info.value)
    for fragment in ("segment 0", "not rigid", "(mab^T - mbb) r_ba", "expected <="):
        assert fragment in message, message
    assert any(np.isclose(x, residual, rtol=1e-5) for x in numbers_in(message)), (residual, message)


def test_first_bad_segment_is_named():
    # Two bad segments: the message names the first.
    seg, _ = base_scene()
    seg["radius"] = np.array([0.0, -1.0, -2.0])
    with pytest.raises(ValueError, match=r"radius\[1\] = -1 m"):
        cs.Segments(**seg)


def test_sphere_with_two_velocities_is_not_rigid():
    # a == b is one point: it cannot move with two velocities, nor have two inverse-mass blocks.
    I = np.eye(3)[None] / 10.0
    with pytest.raises(ValueError, match=r"segment 0 is not rigid: \|vb - va \(a sphere, a = b\)\|"):
        cs.Segments(a=[[0.0, 0.0, 0.0]], b=[[0.0, 0.0, 0.0]], va=[[1.0, 0.0, 0.0]], vb=[[0.0, 1.0, 0.0]],
                    maa=I, mab=I, mbb=I)
    with pytest.raises(ValueError, match=r"segment 0 is not rigid: \|maa - mab, mbb - mab \(a sphere"):
        cs.Segments(a=[[0.0, 0.0, 0.0]], b=[[0.0, 0.0, 0.0]], va=[[1.0, 0.0, 0.0]], vb=[[1.0, 0.0, 0.0]],
                    maa=I, mab=I, mbb=2 * I)
