"""Problems met in the thesis cases that broke a method, kept as fixtures (tests/esns/data)."""

from pathlib import Path

import numpy as np
import pytest

from jcbp import esns

DATA = Path(__file__).parent / "data"
FIELDS = ("A", "b", "drift", "C", "lower", "upper", "eq_mask", "iq_mask")


def load_problem(name):
    d = np.load(DATA / name)
    levels = tuple(esns.Level(**{f: d[f"{k}_{f}"] for f in FIELDS}) for k in range(int(d["n_levels"])))
    return esns.Problem(levels=levels, metric=d["metric"], u_ref=d["u_ref"])


def test_fast_equals_basic_on_the_4_3_5_c_state_where_rank_one_updates_blew_up():
    """4.3.5-C (17 DoF, 3 levels) at t = 4.570 s: Fast-eSNS once returned |u| ≈ 1.6e16 with every
    level OK, where basic and Opt drop level 3 (INFEASIBLE) with |u| ≈ 0.17."""
    prob = load_problem("fast_4_3_5_C_t4570.npz")
    basic = esns.solve(prob, method="basic")
    fast = esns.solve(prob, method="fast")
    assert np.abs(np.asarray(basic.u)).max() < 1.0
    np.testing.assert_array_equal(fast.status, basic.status)
    np.testing.assert_allclose(fast.u, basic.u, atol=1e-9)


def test_opt_warm_start_with_a_stale_saturation_set_is_retried_cold():
    """4.3.5-B at t = 0.073 s: warm-started from the previous cycle's set {joint 2 upper, joint 3
    lower, joint 4 upper}, Opt-eSNS found no scale and (then) dropped the task, u = 0; a cold start
    gives s = 1. A warm start that admits no scale is now retried cold."""
    prob = load_problem("opt_warm_4_3_5_B_t0073.npz")
    d = np.load(DATA / "opt_warm_4_3_5_B_t0073.npz")
    warm = esns.WarmStart(saturated=d["warm_saturated"], side=d["warm_side"])
    cold = esns.solve(prob, method="opt")
    hot = esns.solve(prob, method="opt", warm=warm)
    assert int(cold.status[0]) == esns.OK and float(cold.scales[0]) == 1.0
    np.testing.assert_array_equal(hot.status, cold.status)
    np.testing.assert_allclose(hot.u, cold.u, atol=1e-9)


@pytest.mark.parametrize("method", ["opt", "fast_opt"])
def test_a_stale_warm_start_is_retried_cold_and_an_exact_one_takes_one_iteration(method):
    """The 4.3.5-B state again, for both methods that take warm= (Fast-Opt's warm start rebuilds
    its whitened bases for the guessed set): the stale set gives the cold answer, and the cold
    solution's own set as the guess gives the same u in a single iteration."""
    prob = load_problem("opt_warm_4_3_5_B_t0073.npz")
    d = np.load(DATA / "opt_warm_4_3_5_B_t0073.npz")
    cold = esns.solve(prob, method=method)
    stale = esns.solve(prob, method=method, warm=esns.WarmStart(saturated=d["warm_saturated"], side=d["warm_side"]))
    np.testing.assert_array_equal(stale.status, cold.status)
    np.testing.assert_allclose(stale.u, cold.u, atol=1e-9)
    exact = esns.solve(prob, method=method, warm=cold.warm)
    np.testing.assert_array_equal(exact.status, cold.status)
    np.testing.assert_allclose(exact.u, cold.u, atol=1e-9)
    assert int(np.sum(exact.iterations)) <= int(np.sum(cold.iterations))
    if np.any(np.asarray(cold.saturated)):
        assert int(np.sum(exact.iterations)) == 1


def test_fast_opt_equals_opt_and_basic_fast_refuse_warm_starts():
    prob = load_problem("opt_warm_4_3_5_B_t0073.npz")
    opt, fo = esns.solve(prob, method="opt"), esns.solve(prob, method="fast_opt")
    np.testing.assert_allclose(fo.u, opt.u, atol=1e-9)
    for m in ("basic", "fast"):
        with pytest.raises(ValueError, match="warm= is used by method='opt' and 'fast_opt'"):
            esns.solve(prob, method=m, warm=opt.warm)
        with pytest.raises(ValueError, match="pass_saturation"):
            esns.solve(prob, method=m, pass_saturation=True)


def _two_levels():
    """Level 1: u0 + u1 = 2 with u0 ≤ 0.5 (saturated: u = (0.5, 1.5, 0)); level 2: u0 − u1 + u2 = 0,
    whose step in the null space of level 1's task pushes u0 above 0.5 again."""
    inf = np.inf
    l1 = esns.Level(A=[[1.0, 1.0, 0.0]], b=[2.0], C=[[1.0, 0.0, 0.0]], lower=[-inf], upper=[0.5])
    l2 = esns.Level(A=[[1.0, -1.0, 1.0]], b=[0.0], C=np.zeros((0, 3)), lower=np.zeros(0), upper=np.zeros(0))
    return esns.Problem(levels=(l1, l2))


@pytest.mark.parametrize("method", ["opt", "fast_opt"])
def test_passing_the_saturation_set_to_the_next_level_saves_its_iteration(method):
    """pass_saturation: level 2 starts with level 1's saturated row u0 ≤ 0.5 (still needed), so it
    ends after one iteration instead of two, with the same u (the QP answer of each level)."""
    prob = _two_levels()
    cold = esns.solve(prob, method=method)
    passed = esns.solve(prob, method=method, pass_saturation=True)
    assert list(np.asarray(cold.status)) == [esns.OK, esns.OK]
    np.testing.assert_array_equal(passed.status, cold.status)
    np.testing.assert_allclose(passed.u, cold.u, atol=1e-12)
    assert float(cold.u[0]) == pytest.approx(0.5)
    assert list(np.asarray(cold.iterations)) == [2, 2]
    assert list(np.asarray(passed.iterations)) == [2, 1]
