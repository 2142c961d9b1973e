"""eSNS on 2000 hypothesis-drawn prioritised problems (3..17 DoF, 1..4 levels, random ranks, metrics,
bounds, zero rows, rows with ρ ≈ 0, contradictory rows), all padded to one shape and solved in
one batch per method.

What we found (checked below; numbers from the 2000-problem draw):
* Invariants hold for every method: no NaN, scales in [0, 1], every equality of a level that was
  kept holds to 1e-9 wherever the stacked equalities have full row rank, every inequality of a
  kept level holds.
* Fast-eSNS equals basic eSNS to ~1e-12 (same scales and statuses; in 1 of 2000 problems a row
  lying on its bound to rounding was saturated by one and not the other, with the same u).
* Opt-eSNS equals quadprog's solution of (4.46) on every single-level problem solved without
  scaling, and its cost is not above basic's when both solve every level unscaled. On multi-level
  problems, where the thesis's optimality argument (4.38)-(4.49) is per level only, that holds in
  all but a few: in one session's draw (hypothesis drew other problems when tests/sim shared the
  session) a 4-level problem had Opt's cost 0.5 % above basic's (38.64 vs 38.44).
* The thesis's claim that eSNS finds an admissible solution whenever one exists does not hold in
  general: basic eSNS never removes a saturated row, so the greedy order can exhaust the DoFs
  and declare a level infeasible that a QP (4.38) solves. This happened for ~2 % of levels here
  (mostly pure inequality levels with dependent rows); Opt-eSNS has the same limitation since it
  only removes rows from an admissible point. Its add/drop steps can also cycle until the cap.
"""

import jax
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

from jcbp import esns
from jcbp.esns import reference as ref

from . import problems as pr

N_PROBLEMS = 2000
EQ_RTOL = 1e-9
IQ_RTOL = 1e-9
FAST_BASIC_RTOL = 1e-10
OPT_QP_RTOL = 1e-8
FAST_OPT_RTOL = 1e-9  # Fast-Opt against Opt: the same saturation path, whitened arithmetic (max seen 2e-11)
# the methods the shared fixture solves; Fast-Opt's batched solver compiles for minutes on 2 CPU
# cores, so its comparison is a slow test with its own solve
SHARED = ("basic", "fast", "opt")


def _draw_specs(n):
    out = []

    @settings(max_examples=n, deadline=None, database=None, derandomize=True, suppress_health_check=list(HealthCheck))
    @given(pr.specs())
    def collect(spec):
        out.append(spec)

    collect()
    return out


@pytest.fixture(scope="module")
def specs():
    return _draw_specs(N_PROBLEMS)


@pytest.fixture(scope="module")
def solutions(specs):
    P = pr.stacked_problem(specs)
    return {m: jax.tree.map(np.asarray, esns.solve(P, method=m)) for m in SHARED}


def _tol(x, rtol):
    return rtol * (1.0 + np.where(np.isfinite(x), np.abs(x), 0.0))


@pytest.mark.parametrize("method", SHARED)
def test_invariants_hold_on_2000_random_problems(specs, solutions, method):
    _check_invariants(specs, solutions[method])


def _check_invariants(specs, sol):
    assert len(specs) == N_PROBLEMS
    assert not np.any(np.isnan(sol.u))
    assert np.all((sol.scales >= 0) & (sol.scales <= 1))
    # INCONSISTENT: rank-deficient levels with a random drift b'' (their rows contradict each other)
    assert set(np.unique(sol.status)) <= {esns.OK, esns.SCALED, esns.INFEASIBLE, esns.TASK_DROPPED, esns.INCONSISTENT}
    checked_eq = 0
    for i, spec in enumerate(specs):
        raw = pr.build(spec)
        u = sol.u[i, : spec.n]
        assert np.all(sol.u[i, spec.n :] == 0.0), "padded DoFs must stay exactly zero"
        A_kept = []
        for k, lv in enumerate(raw["levels"]):
            if sol.status[i, k] == esns.INFEASIBLE:
                continue
            if len(lv["b"]) and sol.status[i, k] != esns.TASK_DROPPED:
                A_kept.append(lv["A"])
                stacked = np.concatenate(A_kept)
                if np.linalg.matrix_rank(stacked, tol=1e-8 * np.abs(stacked).max()) == stacked.shape[0]:
                    r = lv["A"] @ u - (sol.scales[i, k] * lv["b"] - lv["drift"])
                    scale = (
                        1 + np.abs(lv["b"]).max() + np.abs(lv["drift"]).max() + np.abs(lv["A"]).max() * np.abs(u).max()
                    )
                    assert np.abs(r).max() <= EQ_RTOL * scale, (i, k)
                    checked_eq += 1
            c = lv["C"] @ u
            assert np.all(c >= lv["lower"] - _tol(lv["lower"], IQ_RTOL)), (i, k)
            assert np.all(c <= lv["upper"] + _tol(lv["upper"], IQ_RTOL)), (i, k)
    assert checked_eq > 1000


@pytest.mark.slow
def test_fast_opt_equals_opt_and_quadprog_when_single_level_unscaled(specs, solutions):
    """Fast-Opt (Opt's multiplier check on Fast's whitened iteration): Opt's statuses, u and
    saturation path, never a higher cost, quadprog's (4.46) on unscaled single-level problems, and
    the invariants."""
    f = jax.tree.map(np.asarray, esns.solve(pr.stacked_problem(specs), method="fast_opt"))
    o = solutions["opt"]
    _check_invariants(specs, f)
    np.testing.assert_array_equal(f.status, o.status)
    du = np.abs(f.u - o.u).max(axis=1) / (1 + np.abs(o.u).max(axis=1))
    assert du.max() <= FAST_OPT_RTOL
    assert np.all(f.cost <= o.cost * (1 + 1e-9) + 1e-12)
    compared = 0
    for i, spec in enumerate(specs):
        if len(spec.levels) == 1 and f.status[i, 0] == esns.OK and not f.cap_hit[i].any() and not spec.levels[0][1]:
            u_qp, _ = ref.level_qp(pr.problem_of(pr.build(spec)), 0, [], scale=1.0)
            if u_qp is not None:
                assert np.abs(f.u[i, : spec.n] - u_qp).max() <= OPT_QP_RTOL * (1 + np.abs(u_qp).max()), i
                compared += 1
    assert compared >= 300, compared


def _assert_same_to_rounding(got, ref):
    """The same statuses, u and scales to FAST_BASIC_RTOL, and the same saturation sets but in ≤ 0.2 %
    of the problems (a row that sits on its bound to rounding may be saturated by one and not the
    other, with the same u)."""
    np.testing.assert_array_equal(got.status, ref.status)
    du = np.abs(got.u - ref.u).max(axis=1) / (1 + np.abs(ref.u).max(axis=1))
    assert du.max() <= FAST_BASIC_RTOL
    np.testing.assert_allclose(got.scales, ref.scales, atol=FAST_BASIC_RTOL)
    differ = (got.saturated != ref.saturated).any(axis=(1, 2))
    assert differ.mean() <= 0.002, np.where(differ)[0]


def test_fast_equals_basic_to_rounding(solutions):
    _assert_same_to_rounding(solutions["fast"], solutions["basic"])


def test_opt_matches_quadprog_when_single_level_unscaled_and_never_costs_more_than_basic(specs, solutions):
    b, o = solutions["basic"], solutions["opt"]
    compared = qp_failed = both_ok = higher = 0
    for i, spec in enumerate(specs):
        nl = len(spec.levels)
        if (o.status[i, :nl] == esns.OK).all() and (b.status[i, :nl] == esns.OK).all():
            both_ok += 1
            if not o.cost[i] <= b.cost[i] * (1 + 1e-9) + 1e-12:
                assert nl > 1 or o.cap_hit[i].any(), (i, spec)  # one level: the QP optimum, never above basic
                higher += 1
        if nl == 1 and o.status[i, 0] == esns.OK and not o.cap_hit[i].any():
            if spec.levels[0][1]:
                continue  # rank-deficient equalities: quadprog needs independent equality rows
            u_qp, _ = ref.level_qp(pr.problem_of(pr.build(spec)), 0, [], scale=1.0)
            if u_qp is None:  # quadprog gives up on some degenerate (dependent-row) problems
                qp_failed += 1
                continue
            u = o.u[i, : spec.n]
            assert np.abs(u - u_qp).max() <= OPT_QP_RTOL * (1 + np.abs(u_qp).max()), i
            compared += 1
    assert compared >= 300 and qp_failed <= 0.05 * compared, (compared, qp_failed)
    assert higher <= 0.005 * both_ok, (higher, both_ok)  # multi-level: the per-level argument only


def test_dropped_levels_are_rarely_feasible_for_a_qp(specs, solutions):
    """Finding (module docstring): greedy saturation can miss a feasible point; measure how often."""
    sol = solutions["basic"]
    missed = dropped = levels = 0
    for i, spec in enumerate(specs):
        prob = pr.problem_of(pr.build(spec))
        enabled = [s != esns.INFEASIBLE for s in sol.status[i, : len(spec.levels)]]
        levels += len(spec.levels)
        for k, ok in enumerate(enabled):
            if ok:
                continue
            dropped += 1
            trial = enabled[:k] + [True] + enabled[k + 1 :]
            u, _ = ref.level_qp(prob, k, list(sol.scales[i]), big_m=1e6, enabled=trial)
            missed += u is not None
    assert dropped > 0
    assert missed / levels < 0.04, (missed, dropped, levels)


def test_gram_schmidt_level_start_equals_the_svd_reference(specs, solutions):
    """reduce="gs" (the default: no LAPACK call, for batches on a GPU) against reduce="svd" (the SVD
    wherever Gram-Schmidt cannot certify full rank) on the 2000 problems, random ranks included:
    the same statuses, u and scales to rounding, and the same saturation sets but where a row lies
    on its bound to rounding (one problem of the 2000: 217, whose u agrees to 5e-12)."""
    s = jax.tree.map(np.asarray, esns.solve(pr.stacked_problem(specs), method="fast", reduce="svd"))
    _assert_same_to_rounding(solutions["fast"], s)
