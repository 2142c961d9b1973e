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
