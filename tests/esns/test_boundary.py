"""The solver's boundary: bad input is a TypeError/ValueError naming the field, badly scaled rows
give the answer of the well-scaled problem, contradictory equalities are INCONSISTENT (not OK),
statuses print by name and `throw=True` raises for a failed level."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jcbp import esns

A1 = np.array([[1.0, 2.0, 0.0]])
B1 = np.array([1.0])
C3 = np.eye(3)
LO, HI = -0.3 * np.ones(3), 0.3 * np.ones(3)
U_REF = np.array([0.5, -0.2, 0.4])


def _prob(a=1.0, c=1.0, **kw):
    return esns.Problem(
        levels=(esns.Level(C=c * C3, lower=c * LO, upper=c * HI), esns.Level(A=a * A1, b=a * B1)), u_ref=U_REF, **kw
    )


@pytest.mark.parametrize("a, c", [(1e200, 1.0), (1e-200, 1.0), (1.0, 1e-12), (1.0, 1e250), (1e-12, 1e-12)])
def test_badly_scaled_rows_give_the_well_scaled_answer(a, c):
    ref = esns.solve(_prob(), method="basic")
    for method in esns.METHODS:
        sol = esns.solve(_prob(a, c), method=method)
        np.testing.assert_array_equal(sol.status, ref.status)
        np.testing.assert_allclose(sol.u, ref.u, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(sol.scales, ref.scales, rtol=1e-9)


@pytest.mark.parametrize(
    "A, b", [(np.zeros((1, 3)), np.ones(1)), (np.array([[1.0, 1.0, 0.0], [1.0, 1.0, 0.0]]), np.array([0.5, -0.5]))]
)
def test_contradictory_equalities_are_inconsistent_not_ok(A, b):
    for method in esns.METHODS:
        sol = esns.solve(esns.Problem(levels=(esns.Level(A=A, b=b),)), method=method)
        assert sol.statuses == (esns.Status.INCONSISTENT,) and not bool(sol.converged), method
        with pytest.raises(esns.SolveError, match="level 1: INCONSISTENT"):
            esns.solve(esns.Problem(levels=(esns.Level(A=A, b=b),)), method=method, throw=True)
    # the same rows with a consistent right-hand side are fine
    sol = esns.solve(esns.Problem(levels=(esns.Level(A=A, b=A @ np.array([0.1, 0.2, 0.3])),)), throw=True)
    assert sol.statuses == (esns.Status.OK,) and bool(sol.converged)


def test_status_prints_by_name_and_keeps_the_integer_codes():
    from jcbp.esns.problem import OK, SCALED

    assert str(esns.Status.SCALED) == "SCALED" and esns.Status.SCALED == SCALED == 1 and OK == esns.OK == 0
    assert "scaled" in esns.Status.SCALED.message
    sol = esns.solve(_prob())
    assert [str(s) for s in sol.statuses] == ["OK", "SCALED"] and repr(sol.statuses) == "(Status.OK, Status.SCALED)"
    with pytest.raises(TypeError, match="eager calls"):
        jax.jit(lambda p: esns.solve(p, throw=True).u)(_prob())


@pytest.mark.parametrize("max_iter", [2**31, 2**40, 0, -1, 1.5, True, "3", float("inf")])
def test_max_iter_out_of_range_is_refused(max_iter):
    with pytest.raises(ValueError, match=r"max_iter must be a whole number in 1\.\.2147483647"):
        esns.solve(_prob(), max_iter=max_iter)


def test_a_float32_metric_in_a_float64_problem_is_promoted_not_the_problem_demoted():
    p = esns.Problem(
        levels=(esns.Level(A=A1, b=B1 / 3.0),), metric=np.eye(3, dtype=np.float32), u_ref=U_REF.astype(np.float32)
    )
    sol = esns.solve(p)
    assert sol.u.dtype == jnp.float64
    np.testing.assert_allclose(A1 @ np.asarray(sol.u), B1 / 3.0, rtol=1e-14)


@pytest.mark.parametrize(
    "make, exc, match",
    [
        (lambda: esns.Problem(levels=(esns.Level(A=A1 + 1j, b=B1),)), TypeError, "Level 1: A is complex"),
        (lambda: esns.Problem(levels=(esns.Level(A=A1, b=B1),), u_ref=np.ones(3) * 1j), TypeError, "u_ref is complex"),
        (lambda: esns.Problem(levels=(esns.Level(A=np.array(["a", "b", "c"])[None], b=B1),)), TypeError, "dtype <U1"),
        (
            lambda: esns.Problem(levels=(esns.Level(A=np.ones(3), b=B1),)),
            ValueError,
            r"Level 1: A has shape \(3,\); it must be a matrix",
        ),
        (
            lambda: esns.Problem(levels=(esns.Level(A=A1, b=B1),), u_ref=np.ones(4)),
            ValueError,
            r"u_ref has shape \(4,\): its length must be n = 3 \(from Level 1's A\)",
        ),
        (lambda: esns.Problem(levels=esns.Level(A=A1, b=B1)), TypeError, r"write levels=\(level,\)"),
        (lambda: esns.Problem(levels=(A1,)), TypeError, r"levels\[0\] is a ndarray, expected an esns.Level"),
        (lambda: esns.Level(A=[[1.0, 2.0], [3.0]]), ValueError, "Level A is not a rectangular array"),
    ],
)
def test_bad_problems_are_refused_with_the_field_named(make, exc, match):
    with pytest.raises(exc, match=match):
        make()


def test_a_warm_start_from_a_problem_of_another_shape_is_refused():
    warm = esns.solve(_prob(), method="opt").warm
    other = esns.Problem(levels=(esns.Level(C=np.eye(3)[:2], lower=LO[:2], upper=HI[:2]), esns.Level(A=A1, b=B1)))
    with pytest.raises(ValueError, match=r"warm start: saturated has shape \(2, 3\), this problem needs \(2, 2\)"):
        esns.solve(other, method="opt", warm=warm)


# --- round 2: counts that must match, caps, subnormals, dtypes ---------------------------------
def test_sns_problem_with_fewer_drifts_than_tasks_is_refused_not_a_dropped_task():
    tasks = [(A1, B1), (np.eye(3), np.ones(3))]
    with pytest.raises(ValueError, match="drifts has 1 entries for 2 tasks; give one per task"):
        esns.sns_problem(tasks, LO, HI, drifts=[np.zeros(1)])
    with pytest.raises(TypeError, match=r"tasks\[1\] must be a pair \(J \(m, n\), xdot \(m,\)\)"):
        esns.sns_problem([(A1, B1), A1], LO, HI)
    assert len(esns.sns_problem(tasks, LO, HI, drifts=[None, np.zeros(3)]).levels) == 2


@pytest.mark.parametrize(
    "field, value, match",
    [
        ("upper", np.array([1e-310, 0.3, 0.3]), r"Level 1: upper has a subnormal entry 1e-310 at \(0,\)"),
        ("b", np.array([4e-320]), r"Level 2: b has a subnormal entry 4e-320"),
        ("metric", 5e-324 * np.eye(3), r"metric H has a subnormal entry 5e-324 at \(0, 0\)"),
        ("metric32", np.float32(1e-40) * np.eye(3, dtype=np.float32), r"float32's smallest normal"),
    ],
)
def test_subnormal_inputs_are_refused_not_flushed_to_zero_under_an_ok_status(field, value, match):
    """XLA flushes subnormals: a bound of 1e-310 would be solved as 0 and reported OK."""
    levels = [esns.Level(C=C3, lower=LO, upper=HI), esns.Level(A=A1, b=B1)]
    kw = {}
    if field == "upper":
        levels[0] = esns.Level(C=C3, lower=LO, upper=value)
    elif field == "b":
        levels[1] = esns.Level(A=A1, b=value)
    elif field == "metric32":
        levels = [esns.Level(C=C3.astype(np.float32), lower=LO.astype(np.float32), upper=HI.astype(np.float32))]
        kw = dict(metric=value)
    else:
        kw = dict(metric=value)
    with pytest.raises(ValueError, match=match):
        esns.Problem(levels=tuple(levels), **kw)


def test_a_tiny_but_normal_metric_gives_the_answer_of_the_identity():
    """The solution is the same for c·H (c > 0): 1e-300·I is solved like I (5e-324·I is refused above)."""
    sol = esns.solve(esns.Problem(levels=(esns.Level(A=A1, b=B1),), metric=1e-300 * np.eye(3)))
    np.testing.assert_allclose(sol.u, esns.solve(esns.Problem(levels=(esns.Level(A=A1, b=B1),))).u, rtol=1e-12)


def test_float16_problems_are_refused_naming_the_field():
    with pytest.raises(TypeError, match="Level 1: A has dtype float16; eSNS solves in float32 or float64"):
        esns.Problem(levels=(esns.Level(A=A1.astype(np.float16), b=B1),))
    with pytest.raises(TypeError, match="metric has dtype float16"):
        esns.Problem(levels=(esns.Level(A=A1, b=B1),), metric=np.eye(3, dtype=np.float16))


def test_level_and_row_counts_have_caps_and_large_levels_warn_with_the_expected_time():
    with pytest.raises(ValueError, match=f"Problem has {esns.problem.MAX_LEVELS + 1} levels; at most"):
        esns.Problem(levels=tuple(esns.Level(A=A1, b=B1) for _ in range(esns.problem.MAX_LEVELS + 1)))
    with pytest.raises(ValueError, match=f"Level 1 has {esns.problem.MAX_ROWS + 1} rows"):
        esns.Problem(levels=(esns.Level(C=np.zeros((esns.problem.MAX_ROWS + 1, 3))),))
    with pytest.warns(UserWarning, match=r"Level 1 has 501 rows: .* ~90 s at 2000"):
        esns.Problem(levels=(esns.Level(A=np.ones((501, 3)), b=np.ones(501)),))
