"""4.3.5-B (Tab. 4.4): basic eSNS vs Opt-eSNS vs the big-M QP on the iiwa star, TCP position only,
with the Fast and Fast-Opt rows beyond the thesis.

The Tab. 4.4 claims on the short (2 s) horizon; Opt-eSNS against the fixed-scale QP (4.46) on logged
states of an 8 s Opt-eSNS run (the later rays saturate joint rows at scale 1)."""

import dataclasses

import jax
import numpy as np
import pytest

from jcbp import cases, esns
from jcbp.cases import opt_vs_qp

reference = pytest.importorskip("jcbp.esns.reference")

ORDER_TOL = 1e-12  # Opt vs basic means: equal up to rounding is allowed
# Fast-Opt vs Opt and Fast vs basic: the same rows chosen, projections formed differently (whitened
# bases vs pseudo-inverses), so each cycle's u differs by rounding (measured ≤ 8e-14 over the 2 s
# loop). A mean over 2000 cycles within 1e-12 leaves no room for one cycle's scale to differ by
# more than 2e-9; a different row choice at a scaled cycle moves s and u by ≥ 1e-3.
SAME_MEAN_TOL = 1e-12
SAME_U_TOL = 1e-9  # [rad/s]
QP_MATCH_TOL = 1e-6  # |u_opt − u_qp|∞ [rad/s]
LIMIT_TOL = 1e-6  # normalised joint limit violation; elbow [m/s]
N_STATES = 10


@pytest.fixture(scope="module")
def short_run():
    scen = opt_vs_qp.build(short=True, method="opt")
    res = cases.run(scen, repeats=1)
    return cases.report(res), res


@pytest.fixture(scope="module")
def full_opt_log():
    sys_ = opt_vs_qp.system()
    levels, overrides = opt_vs_qp.task_levels(sys_)
    ro = opt_vs_qp.rollout(sys_, levels, overrides, "opt")
    log, _ = ro(opt_vs_qp.Q0, steps=int(round(opt_vs_qp.DURATION / opt_vs_qp.CYCLE)))
    return sys_, levels, overrides, jax.tree_util.tree_map(np.asarray, log)


def test_tab_4_4_layout_holds_every_method_and_the_thesis_numbers(short_run):
    rep, _ = short_run
    tab = rep["tab_4_4"]
    assert set(tab) == {"basic", "fast", "opt", "fast_opt", "qp_M1e3", "qp_M1e8"}
    for row in tab.values():
        assert 0.0 <= row["mean_scale"] <= 1.0 and row["mean_cost"] >= 0.0 and row["wall_s"] > 0.0
    assert set(rep["thesis"]["tab_4_4"]) == set(tab) - {"fast", "fast_opt"}  # beyond the thesis
    assert rep["qp_solver"] == "quadprog"
    assert rep["min_scale_by_method"]["basic"] < 1.0  # the initial transient is scaled


def test_opt_esns_mean_scale_is_not_below_basic(short_run):
    tab = short_run[0]["tab_4_4"]
    assert tab["opt"]["mean_scale"] >= tab["basic"]["mean_scale"] - ORDER_TOL


def test_opt_esns_mean_cost_is_not_above_basic(short_run):
    tab = short_run[0]["tab_4_4"]
    assert tab["opt"]["mean_cost"] <= tab["basic"]["mean_cost"] + ORDER_TOL


@pytest.mark.parametrize("method, same_as", [("fast_opt", "opt"), ("fast", "basic")])
def test_fast_variant_gives_the_same_tab_4_4_row_and_trajectory_as_its_reference(short_run, method, same_as):
    """Fast-Opt = Opt and Fast = basic on the 2 s star loop, each run on its own closed loop:
    the means of Tab. 4.4, every cycle's status and u, over a run whose start is scaled."""
    rep, _ = short_run
    tab, agree = rep["tab_4_4"], rep["agreement"][f"{method}_vs_{same_as}"]
    assert rep["min_scale_by_method"][method] < 0.5 and rep["cycles_by_status_by_method"][method]["scaled"] > 10
    assert tab[method]["mean_scale"] == pytest.approx(tab[same_as]["mean_scale"], abs=SAME_MEAN_TOL, rel=0)
    assert tab[method]["mean_cost"] == pytest.approx(tab[same_as]["mean_cost"], abs=SAME_MEAN_TOL, rel=0)
    assert agree["max_abs_d_mean_scale"] <= SAME_MEAN_TOL and agree["abs_d_mean_cost"] <= SAME_MEAN_TOL
    assert agree["cycles_status_differ"] == 0
    assert agree["max_abs_du"] <= SAME_U_TOL, agree
    assert rep["cycles_by_status_by_method"][method] == rep["cycles_by_status_by_method"][same_as]


def test_opt_esns_never_drops_the_task_at_velocity_level(short_run):
    """Inside the joint limits u = 0 meets every (4.9) and elbow row, so s = 0 is always admissible
    and the task is never met at no scale: TASK_DROPPED cannot be right here."""
    assert short_run[0]["t_task_dropped"]["opt"] == []


def test_basic_esns_never_drops_the_task_at_velocity_level(short_run):
    assert short_run[0]["t_task_dropped"]["basic"] == []


def test_every_esns_solution_keeps_the_joint_and_elbow_limits(short_run, full_opt_log):
    rep, _ = short_run
    assert set(rep["eSNS_limit_violation"]) == {"basic", "fast", "opt", "fast_opt"}
    for method in rep["eSNS_limit_violation"]:
        v = rep["eSNS_limit_violation"][method]
        assert v["position"] <= LIMIT_TOL and v["velocity"] <= LIMIT_TOL, method
        assert rep["max_abs_elbow_vy"][method] <= rep["elbow_vy_limit"] + LIMIT_TOL, method
    sys_, _, _, log = full_opt_log
    v = cases.limit_violation(sys_, log)
    assert v["position"] <= LIMIT_TOL and v["velocity"] <= LIMIT_TOL
    assert opt_vs_qp.max_abs_elbow_vy(sys_, log.q, log.qd) <= opt_vs_qp.iiwa_star.ELBOW_VY_MAX + LIMIT_TOL


def test_qp_runs_either_succeed_or_count_their_failures(short_run):
    rep, res = short_run
    steps = res.scenario.extra["steps"]
    for name in ("qp_M1e3", "qp_M1e8"):
        row = rep["tab_4_4"][name]
        assert isinstance(row["failures"], int) and 0 <= row["failures"] <= steps
        if row["failures"] == 0:
            assert row["t_first_failure"] is None
            assert row["mean_scale_solved"] == pytest.approx(row["mean_scale"], abs=1e-15)
            assert row["max_limit_violation"]["position"] <= LIMIT_TOL
            assert row["max_limit_violation"]["velocity"] <= LIMIT_TOL
            assert rep["max_abs_elbow_vy"][name] <= rep["elbow_vy_limit"] + LIMIT_TOL
        else:
            assert row["t_first_failure"] is not None


def test_qp_with_small_big_m_trades_task_scale_for_cost_and_large_m_matches_basic(short_run):
    """(4.38) with M = 10³ gives up task scale for ½|u|², with M = 10⁸ almost none (Tab. 4.4)."""
    tab = short_run[0]["tab_4_4"]
    assert tab["qp_M1e3"]["mean_scale"] < tab["qp_M1e8"]["mean_scale"] <= 1.0
    assert tab["qp_M1e3"]["mean_cost"] < tab["qp_M1e8"]["mean_cost"]
    assert tab["qp_M1e8"]["mean_scale"] == pytest.approx(tab["basic"]["mean_scale"], abs=1e-6)
    assert tab["qp_M1e8"]["mean_cost"] == pytest.approx(tab["basic"]["mean_cost"], abs=1e-6)


def test_opt_esns_matches_the_fixed_scale_qp_where_unscaled(full_opt_log):
    """At logged states where Opt-eSNS kept s = 1 (status OK), its u is the minimiser of (4.46) with
    s = 1 on the same problem. Most picked states have saturated rows."""
    sys_, levels, overrides, log = full_opt_log
    ok = log.status[:, 0] == esns.OK
    sat = ok & log.saturated[:, 0].any(axis=1)
    free = ok & ~log.saturated[:, 0].any(axis=1)
    assert sat.sum() >= N_STATES, "the 8 s run should saturate rows at scale 1"
    pick = np.concatenate(
        [
            np.nonzero(sat)[0][np.linspace(0, sat.sum() - 1, N_STATES - 2).astype(int)],
            np.nonzero(free)[0][[0, free.sum() // 2]],
        ]
    )
    make_problem = opt_vs_qp.problem_fn(sys_, levels, overrides)
    qd_prev = np.vstack([np.zeros((1, sys_.dof)), log.u[:-1]])  # the q̇ the controller saw
    for k in pick:
        prob = make_problem(log.q[k], qd_prev[k], log.t[k])
        # a writable metric: quadprog rejects the read-only view np.asarray gives of a jax array
        prob = dataclasses.replace(prob, metric=np.array(prob.metric))
        u_qp, _ = reference.level_qp(prob, 0, [], scale=1.0, solver="quadprog")
        assert u_qp is not None, f"cycle {k}: the fixed-scale QP is infeasible where Opt-eSNS found s = 1"
        np.testing.assert_allclose(
            log.u[k], u_qp, atol=QP_MATCH_TOL, rtol=0, err_msg=f"cycle {k}, t = {log.t[k]:.3f} s"
        )
