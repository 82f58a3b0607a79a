"""The Python face of the kernel keeps C++'s shape (include/cobotsafe/types.hpp): Parameters, Workspace, Result
with its LimitingPair and Status, the enums; the stateful call for the hot loop gives what the one-shot cs.scale
gives, bit for bit, whatever result object it fills."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

import cobotsafe as cs
from cobotsafe import _core
from reference import random_case_at


def _inputs(case, energy: float = 1e4):
    seg = cs.Segments(**case.segment_arrays(), kinetic_energy=energy)
    return seg, cs.Human(case.points, case.c, case.inv_human_mass)


def _state(result: cs.Result):
    """Every output of a Result, arrays as lists: equal states are bit-identical results."""
    return tuple(v.tolist() if isinstance(v, np.ndarray) else v for v in result.__getstate__())


@pytest.mark.parametrize("criterion", cs.CRITERIA)
@pytest.mark.parametrize("model", cs.IMPACT_MODELS)
def test_workspace_call_equals_the_one_shot_call(criterion, model):
    """One Workspace and one Result reused over 60 random scenes of different sizes: each call's result is the
    one-shot call's, bit for bit (limiting pair, counts and the per-segment and per-point deltas)."""
    ws = cs.Workspace(max_segments=3, max_points=40)
    result = cs.Result()
    limited = 0
    for j in range(60):
        case = random_case_at(9100 + cs.CRITERIA.index(criterion), j, criterion=criterion, n_points=(1, 40))
        seg, human = _inputs(case)
        params = cs.Parameters(stop_time=case.stop_time, min_distance=case.min_distance, criterion=criterion,
                               impact_model=model, per_point=True)
        status = ws.scale(seg, human, params, result)
        assert status == result.status == cs.Status.ok
        one_shot = cs.scale(seg, case.points, case.c, case.stop_time, case.min_distance, criterion,
                            inv_human_mass=case.inv_human_mass, impact_model=model, per_point=True)
        assert _state(result) == _state(one_shot), j
        assert result.limiting == one_shot.limiting and isinstance(result.limiting, cs.LimitingPair)
        assert len(result.segment_delta) == len(seg) and len(result.point_delta) == len(human)
        limited += result.limited
    assert limited > 20   # the scenes limit: the comparison is not one of deltas at 1


def test_result_mirrors_the_cpp_struct():
    case = random_case_at(9200, 3, criterion="mixed")
    seg, human = _inputs(case)
    res = cs.scale(seg, case.points, case.c, solver="paper", paper_max_iterations=7)
    assert isinstance(res.status, cs.Status) and res.status.name == "ok" and not res.timed_out
    assert res.issue.status == cs.Status.ok
    assert set(("delta", "limiting", "paper_iterations", "pairs_solved", "paper_fallbacks", "reordered",
                "segment_delta", "point_delta", "paper_iteration_histogram")) <= set(dir(res))
    assert res.point_delta is None                          # per_point off
    assert len(res.paper_iteration_histogram) == 7 + 2      # k = 0..k_max, and the cap
    assert not res.segment_delta.flags.writeable
    back = pickle.loads(pickle.dumps(res))                  # Ray and process pools carry results
    assert _state(back) == _state(res) and back.limiting == res.limiting
    pair = cs.LimitingPair(2, 5, 0.25, 0.1, 1.5, 0.7)
    assert pickle.loads(pickle.dumps(pair)) == pair and not cs.LimitingPair().limited and pair.limited


def test_status_and_cloud_issue_are_the_cpp_enums():
    # every C++ status by its status_name(); the error values are negative as in types.hpp
    names = [s.name for s in cs.Status]
    assert names[:2] == ["ok", "stopped_time_budget"] and len(names) == len(set(names)) == 25
    assert all(s.value < 0 for s in cs.Status if s.name.startswith("error_"))
    assert [i.name for i in cs.CloudIssue] == ["none", "non_finite", "label_out_of_range", "label_not_integral"]
    assert cs.CRITERIA == tuple(m.name for m in cs.Criterion) == ("mixed", "ssm", "pfl")


def test_parameters_are_cpps_with_its_defaults():
    p = cs.Parameters()
    assert (p.stop_time, p.min_distance, p.criterion, p.solver) == (0.5, 0.05, cs.Criterion.mixed, cs.Solver.exact)
    assert cs.DEFAULTS.stop_time == p.stop_time and cs.DEFAULTS.impact_model == cs.ImpactModel.energy
    with pytest.raises(AttributeError, match="read-only"):
        cs.DEFAULTS.stop_time = 1.0
    q = cs.Parameters(stop_time=0.3, criterion="ssm", solver=cs.Solver.paper, per_point=True)
    assert (q.stop_time, q.criterion, q.solver, q.per_point) == (0.3, cs.Criterion.ssm, cs.Solver.paper, True)
    assert pickle.loads(pickle.dumps(q)) == q and q != p
    with pytest.raises(ValueError, match="no field 'stop_tim'"):
        cs.Parameters(stop_tim=0.3)
    with pytest.raises(ValueError, match="criterion = 'fast': expected one of mixed, ssm, pfl"):
        cs.Parameters(criterion="fast")


def test_workspace_errors_name_the_quantity():
    case = random_case_at(9300, 0, criterion="mixed", n_segments=(3, 3), n_points=(6, 6))
    seg, human = _inputs(case)
    params = cs.Parameters(impact_model="two_body")
    result = cs.Result()
    with pytest.raises(ValueError, match="points"):                 # capacity: 6 points in a workspace of 5
        cs.Workspace(3, 5).scale(seg, human, params, result)
    with pytest.raises(ValueError, match="segments"):
        cs.Workspace(2, 6).scale(seg, human, params, result)
    assert result.status == cs.Status.error_capacity and result.delta == 0.0
    bad = cs.Human(case.points, -np.asarray(case.c))
    with pytest.raises(ValueError, match=r"c\[0\]"):                # the check's own message (Result.issue)
        cs.Workspace(3, 6).scale(seg, bad, params, result)
    assert result.status == cs.Status.error_negative_c and result.issue.quantity == "c" and result.issue.index == 0
    for name, args in (("segments", (human, human, params, result)), ("human", (seg, case.points, params, result)),
                       ("params", (seg, human, {}, result)), ("result", (seg, human, params, None))):
        with pytest.raises(ValueError, match=name):
            cs.Workspace(3, 6).scale(*args)
    with pytest.raises(ValueError, match="max_points"):
        cs.Workspace(3, -1)


def test_human_checks_shapes_and_does_not_copy():
    pts = np.random.default_rng(0).uniform(-1, 1, (50, 3))
    c = np.full(50, 0.5)
    human = cs.Human(pts, c)
    assert np.shares_memory(human.points, pts) and np.shares_memory(human.c, c) and len(human) == 50
    assert cs.Human(pts.astype(np.float32), 0.5).c.shape == (50,)   # converted; a scalar is every point's
    with pytest.raises(ValueError, match=r"points has shape \(50, 2\)"):
        cs.Human(pts[:, :2], c)
    with pytest.raises(ValueError, match="c has 49 rows"):
        cs.Human(pts, c[:49])


def test_a_time_budget_of_zero_is_none_as_in_cpp():
    case = random_case_at(9400, 1, criterion="ssm", n_points=(30, 40))
    seg, human = _inputs(case)
    plain = cs.scale(seg, case.points, case.c, criterion="ssm")
    zero = cs.scale(seg, case.points, case.c, criterion="ssm", time_budget=0)
    assert _state(zero) == _state(plain) and zero.status == cs.Status.ok
    res = cs.Result()
    with pytest.raises(ValueError, match="time_budget"):
        cs.Workspace(len(seg), len(human)).scale(seg, human, cs.Parameters(criterion="ssm", time_budget=-1.0), res)
    assert res.status == cs.Status.error_time_budget and res.delta == 0.0


def test_the_binding_checks_row_counts_itself():
    """Whatever the Python layer checked: a SegmentArrays whose arrays disagree in rows never reaches the kernel."""
    L = 2
    z3, z33 = np.zeros((L, 3)), np.zeros((L, 3, 3))
    nan = float("nan")
    arrays = _core.segment_arrays(z3, z3, z3, z3, z33, z33, z33, np.zeros(L), nan, nan, None)
    with pytest.raises(ValueError, match=r"c has shape \(3,\): expected 4 rows"):
        _core.Workspace(L, 4).scale(arrays, np.zeros((4, 3)), np.zeros(3), None, None, _core.Parameters(),
                                    _core.Result())
    with pytest.raises(TypeError):   # a trailing dimension: nb::shape
        _core.segment_arrays(np.zeros((L, 2)), z3, z3, z3, z33, z33, z33, np.zeros(L), nan, nan, None)


def test_threads_give_one_threads_result():
    """A Workspace of 2 or 3 threads (the pair scan split by segments) gives one thread's Result bit for bit, counts
    included, on random scenes, per-point deltas (one thread) too; the Monitor takes its count from cycle.threads."""
    one, two, three = cs.Workspace(3, 40), cs.Workspace(3, 40, threads=2), cs.Workspace(3, 40, threads=3)
    assert (one.threads, two.threads, three.threads) == (1, 2, 3)
    compared = 0
    for criterion in cs.CRITERIA:
        for j in range(40):
            case = random_case_at(9500 + cs.CRITERIA.index(criterion), j, criterion=criterion, n_points=(1, 40))
            seg, human = _inputs(case)
            for per_point in (False, True):
                params = cs.Parameters(stop_time=case.stop_time, min_distance=case.min_distance, criterion=criterion,
                                       per_point=per_point, impact_model="two_body")
                results = [cs.Result(), cs.Result(), cs.Result()]
                for ws, res in zip((one, two, three), results):
                    ws.scale(seg, human, params, res)
                assert _state(results[1]) == _state(results[0]) == _state(results[2]), (criterion, j, per_point)
                compared += 1
    assert compared == 240
    with pytest.raises(ValueError, match="threads = 0"):
        cs.Workspace(3, 40, threads=0)
