"""eSNS on hand-made cases: Flacco's SNS as a special case, batching, dtypes, the nasty inputs."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

from jcbp import esns

from . import problems as pr
from .flacco_sns import sns

SNS_RTOL = 1e-10
F32_RTOL = 2e-3  # float32 against float64 on well-conditioned problems (measured max ~3e-4)


def _batch(problems):
    return jax.tree.map(lambda *x: np.stack(x), *problems)


def _sns_case(seed, m):
    rng = np.random.default_rng(seed)
    n = 7
    J = rng.normal(size=(m, n))
    xd = rng.normal(size=m) * rng.choice([0.1, 1.0, 5.0])
    lo, hi = -rng.uniform(0.2, 1.5, n), rng.uniform(0.2, 1.5, n)
    Jp, xp, em = np.zeros((6, n)), np.zeros(6), np.zeros(6, bool)
    Jp[:m], xp[:m], em[:m] = J, xd, True
    lvl = esns.Level(A=Jp, b=xp, eq_mask=em, C=np.eye(n), lower=lo, upper=hi)
    return esns.Problem(levels=(lvl,), metric=np.eye(n), u_ref=np.zeros(n)), (J, xd, lo, hi)


@pytest.mark.parametrize("method", ["basic", "fast"])
def test_sns_special_case_equals_flacco_single_task_sns(method):
    cases = [_sns_case(s, 3 + s % 4) for s in range(300)]
    sol = jax.tree.map(np.asarray, esns.solve(_batch([c[0] for c in cases]), method=method))
    scaled = 0
    for i, (_, (J, xd, lo, hi)) in enumerate(cases):
        u_ref, s_ref = sns(J, xd, lo, hi)
        np.testing.assert_allclose(sol.u[i], u_ref, atol=SNS_RTOL * (1 + np.abs(u_ref).max()))
        assert abs(sol.scales[i, 0] - s_ref) <= 1e-9 or sol.status[i, 0] == esns.INFEASIBLE
        scaled += s_ref < 1
    assert scaled > 50


def test_sns_problem_helper_builds_the_box_at_top_priority():
    rng = np.random.default_rng(3)
    J1, J2 = rng.normal(size=(3, 7)), rng.normal(size=(2, 7))
    p = esns.sns_problem([(J1, np.ones(3)), (J2, np.ones(2))], -np.ones(7), np.ones(7))
    np.testing.assert_array_equal(p.levels[0].C, np.eye(7))
    assert p.levels[1].C.shape == (0, 7)
    sol = esns.solve(p)
    assert np.all(np.abs(np.asarray(sol.u)) <= 1 + 1e-9)


@pytest.fixture(scope="module")
def few_specs():
    out = []

    @settings(max_examples=24, deadline=None, database=None, derandomize=True, suppress_health_check=list(HealthCheck))
    @given(pr.specs())
    def collect(spec):
        out.append(spec)

    collect()
    return out


@pytest.mark.parametrize("method", ["fast", "opt"])
def test_cpu_chunking_of_large_batches_gives_the_unchunked_answers(few_specs, method, monkeypatch):
    """Batches above esns.solver.CPU_CHUNK are solved chunk by chunk on the CPU (the last chunk
    padded): the same statuses, saturation sets and iteration counts as one vmapped call, u,
    scales and costs to rounding, for a 2-D batch too. (Not bit for bit: XLA's CPU code for a
    batch of 5 and one of 24 can order the small sums differently, seen ≤ 1e-15.)"""
    batch = pr.stacked_problem(few_specs)
    whole = jax.tree.map(np.asarray, esns.solve(batch, method=method))
    monkeypatch.setattr(esns.solver, "CPU_CHUNK", 5)  # 24 problems: 4 full chunks and a padded one
    assert esns.solver._chunked(batch)
    chunked = jax.tree.map(np.asarray, esns.solve(batch, method=method))
    grid = jax.tree.map(lambda x: x.reshape((4, 6) + x.shape[1:]), batch)
    sol2 = jax.tree.map(lambda x: np.asarray(x).reshape((24,) + x.shape[2:]), esns.solve(grid, method=method))
    for other in (chunked, sol2):
        for a, b in zip(jax.tree.leaves(whole), jax.tree.leaves(other)):
            if np.issubdtype(a.dtype, np.floating):
                np.testing.assert_allclose(b, a, rtol=1e-12, atol=1e-12)
            else:
                np.testing.assert_array_equal(b, a)
    assert not bool(jax.jit(lambda p: jnp.asarray(esns.solver._chunked(p)))(batch))  # under jit: one vmapped solve


@pytest.mark.parametrize(
    "method", [pytest.param(m, marks=pytest.mark.slow) if m == "fast_opt" else m for m in esns.METHODS]
)  # fast_opt: ~4 min of compiles on 2 cores
def test_vmap_equals_loop_and_second_call_compiles_nothing(few_specs, method):
    batch = pr.stacked_problem(few_specs)
    sol_b = jax.tree.map(np.asarray, esns.solve(batch, method=method))
    singles = [pr.problem_of(pr.padded(s)) for s in few_specs]
    esns.solve(singles[0], method=method)  # compile the single-problem entry point
    size = esns.solver._solve._cache_size()
    for i, p in enumerate(singles):
        sol = jax.tree.map(np.asarray, esns.solve(p, method=method))
        np.testing.assert_array_equal(sol.status, sol_b.status[i])
        np.testing.assert_allclose(sol.u, sol_b.u[i], rtol=0, atol=1e-12 * (1 + np.abs(sol.u).max()))
    assert esns.solver._solve._cache_size() == size
    batched = esns.solver._batched(1, method, None, False, "gs", False)  # the one solve() uses
    before = batched._cache_size()
    esns.solve(batch, method=method)
    assert batched._cache_size() == before


def test_padding_with_zero_columns_rows_and_levels_does_not_change_the_solution(few_specs):
    for spec in few_specs[:2]:
        own = jax.tree.map(np.asarray, esns.solve(pr.problem_of(pr.build(spec)), method="fast"))
        pad = jax.tree.map(np.asarray, esns.solve(pr.problem_of(pr.padded(spec)), method="fast"))
        np.testing.assert_allclose(pad.u[: spec.n], own.u, atol=1e-12 * (1 + np.abs(own.u).max()))
        np.testing.assert_array_equal(pad.status[: len(spec.levels)], own.status)


def test_float32_agrees_with_float64_on_well_conditioned_problems(few_specs):
    good = [s for s in few_specs if s.metric != "ill" and s.b_exponent >= 0]
    p64 = pr.stacked_problem(good)
    p32 = jax.tree.map(lambda x: x.astype(np.float32) if x.dtype == np.float64 else x, p64)
    s64 = jax.tree.map(np.asarray, esns.solve(p64))
    s32 = jax.tree.map(np.asarray, esns.solve(p32))
    assert s32.u.dtype == np.float32
    same = (s32.status == s64.status).all(axis=1)
    assert same.mean() >= 0.8
    du = np.abs(s32.u - s64.u).max(axis=1) / (1 + np.abs(s64.u).max(axis=1))
    assert du[same].max() <= F32_RTOL


def _two_dof_box(lo, hi, b, **kw):
    return esns.Level(A=np.array([[1.0, 1.0]]), b=np.array([b]), C=np.eye(2), lower=lo, upper=hi, **kw)


def test_nan_in_one_problem_of_a_batch_flags_it_and_changes_no_other():
    rng = np.random.default_rng(0)
    probs = [esns.Problem(levels=(_two_dof_box(-np.ones(2), np.ones(2), rng.normal() * 3),)) for _ in range(5)]
    clean = jax.tree.map(np.asarray, esns.solve(_batch(probs)))
    bad = _batch(probs)
    A = np.array(bad.levels[0].A)
    A[2, 0, 0] = np.nan  # e.g. a Jacobian computed under jit at a bad state: construction cannot see it
    lv = bad.levels[0]

    @jax.jit
    def solve_with(A):
        level = esns.Level(A=A, b=lv.b, drift=lv.drift, C=lv.C, lower=lv.lower, upper=lv.upper)
        return esns.solve(esns.Problem(levels=(level,), metric=bad.metric, u_ref=bad.u_ref))

    sol = jax.tree.map(np.asarray, solve_with(A))
    assert sol.status[2, 0] == esns.INVALID and not sol.converged[2] and np.all(np.isnan(sol.u[2]))
    keep = [0, 1, 3, 4]
    np.testing.assert_array_equal(sol.u[keep], clean.u[keep])
    np.testing.assert_array_equal(sol.status[keep], clean.status[keep])


def test_infeasible_level_is_dropped_and_lower_levels_are_still_solved():
    contradictory = esns.Level(
        C=np.array([[1.0, 0, 0], [1.0, 0, 0]]), lower=np.array([1.0, -np.inf]), upper=np.array([np.inf, 0.0])
    )
    task = esns.Level(A=np.array([[0.0, 1.0, 0.0]]), b=np.array([0.5]))
    box = esns.Level(C=np.eye(3), lower=-np.ones(3), upper=np.ones(3))
    sol = esns.solve(esns.Problem(levels=(box, contradictory, task)), method="basic")
    np.testing.assert_array_equal(sol.status, [esns.OK, esns.INFEASIBLE, esns.OK])
    assert float(sol.scales[1]) == 0.0
    np.testing.assert_allclose(sol.u, [0.0, 0.5, 0.0], atol=1e-12)


@pytest.mark.parametrize("method", esns.METHODS)
def test_a_task_whose_drift_conflicts_with_the_limits_is_dropped_and_the_limits_kept(method):
    """A u = s b' − b'' with b'' = −1 needs u₀ = 1 at every scale, the level's own row says u₀ ≤ 0.5:
    the task is dropped (TASK_DROPPED, scale 0), the row is kept and u_r pursued within it."""
    lvl = esns.Level(
        A=np.array([[1.0, 0.0]]),
        b=np.array([0.3]),
        drift=np.array([-1.0]),
        C=np.array([[1.0, 0.0]]),
        lower=np.array([-np.inf]),
        upper=np.array([0.5]),
    )
    sol = esns.solve(esns.Problem(levels=(lvl,), u_ref=np.array([2.0, -1.0])), method=method)
    assert int(sol.status[0]) == esns.TASK_DROPPED and float(sol.scales[0]) == 0.0
    np.testing.assert_allclose(sol.u, [0.5, -1.0], atol=1e-12)
    assert bool(sol.saturated[0, 0])


def test_singular_task_gives_finite_scaled_answer_not_nan():
    # a rank-deficient task (two parallel rows, inconsistent targets): least squares, then bounded
    A = np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    lvl = esns.Level(A=A, b=np.array([1.0, 3.0]), C=np.eye(3), lower=-np.ones(3), upper=np.ones(3))
    for method in esns.METHODS:
        sol = esns.solve(esns.Problem(levels=(lvl,)), method=method)
        u = np.asarray(sol.u)
        assert np.all(np.isfinite(u)) and np.all(np.abs(u) <= 1 + 1e-9)
        # the two targets contradict each other: reported, not OK (issue 17)
        assert int(sol.status[0]) == esns.INCONSISTENT and not bool(sol.converged)
        np.testing.assert_allclose(u[0], 1.0, atol=1e-9)  # LS target 2, saturated at the bound


def test_tiny_references_and_near_zero_rho_rows_do_not_blow_up():
    A = np.array([[1.0, 1.0, 0.0]])
    C = np.array([[0.0, 0.0, 1.0], [1.0, -1.0, 0.0], [1e-13, 1e-13, 0.0]])
    for b in (1e-9, 1e-12):
        lvl = esns.Level(A=A, b=np.array([b]), C=C, lower=np.array([-1, -1e-10, -1.0]), upper=np.array([1, 1e-10, 1.0]))
        sol = esns.solve(esns.Problem(levels=(lvl,)), method="fast")
        u = np.asarray(sol.u)
        assert int(sol.status[0]) == esns.OK
        np.testing.assert_allclose(u, [b / 2, b / 2, 0.0], atol=1e-15)


def test_start_outside_the_bounds_is_recovered_by_the_shaped_bounds():
    # q beyond q_max: the (4.9)-shaped velocity bounds exclude 0 and push back; the solver saturates there
    q, q_max, K, v_max = 1.04, 1.0, 10.0, 0.5
    upper = min(-K * (q - q_max), v_max)
    lvl = esns.Level(
        A=np.array([[1.0, 1.0]]),
        b=np.array([0.3]),
        C=np.array([[1.0, 0.0]]),
        lower=np.array([-v_max]),
        upper=np.array([upper]),
    )
    for method in esns.METHODS:
        sol = esns.solve(esns.Problem(levels=(lvl,)), method=method)
        u = np.asarray(sol.u)
        assert u[0] <= upper + 1e-12 and u[0] >= -v_max - 1e-12
        np.testing.assert_allclose(u.sum(), 0.3, atol=1e-12)


def test_opt_warm_start_reuses_the_saturation_set():
    rng = np.random.default_rng(5)
    J = rng.normal(size=(3, 7))
    p = esns.sns_problem([(J, 4.0 * rng.normal(size=3))], -0.3 * np.ones(7), 0.3 * np.ones(7))
    cold = esns.solve(p, method="opt")
    warm = esns.solve(p, method="opt", warm=cold.warm)
    np.testing.assert_allclose(warm.u, cold.u, atol=1e-12)
    assert int(cold.saturated.sum()) >= 1
    assert int(warm.iterations[0]) < int(cold.iterations[0])


def test_bad_input_gives_clear_errors_before_tracing():
    ok = esns.Level(A=np.ones((1, 3)), b=np.ones(1))
    with pytest.raises(ValueError, match="columns"):
        esns.Problem(levels=(esns.Level(C=np.ones((2, 4)), lower=np.zeros(2), upper=np.ones(2)),), metric=np.eye(3))
    with pytest.raises(ValueError, match="lower"):
        esns.Problem(levels=(esns.Level(C=np.eye(3), lower=np.ones(3), upper=np.zeros(3)),))
    with pytest.raises(ValueError, match="positive definite"):
        esns.Problem(levels=(ok,), metric=-np.eye(3))
    with pytest.raises(ValueError, match="symmetric"):
        esns.Problem(levels=(ok,), metric=np.triu(np.ones((3, 3))) + np.eye(3))
    with pytest.raises(ValueError, match="shape"):
        esns.Problem(levels=(esns.Level(A=np.ones((2, 3)), b=np.ones(3)),))
    with pytest.raises(ValueError, match="non-finite"):
        esns.Problem(levels=(esns.Level(A=np.full((1, 3), np.nan), b=np.ones(1)),))
    with pytest.raises(ValueError, match="method"):
        esns.solve(esns.Problem(levels=(ok,)), method="qp")
    with pytest.raises(ValueError, match="warm"):
        p = esns.Problem(levels=(ok,))
        esns.solve(p, method="basic", warm=esns.solve(p).warm)


def test_invalid_metric_under_jit_gives_status_not_nan_silently():
    p = esns.Problem(levels=(esns.Level(A=np.ones((1, 3)), b=np.ones(1)),))
    f = jax.jit(lambda H: esns.solve(esns.Problem(levels=p.levels, metric=H, u_ref=p.u_ref)))
    sol = f(-jnp.eye(3))
    assert int(sol.status[0]) == esns.INVALID and not bool(sol.converged)
