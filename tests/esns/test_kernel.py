"""The Pallas eSNS kernel (`esns.solve(batch, backend="pallas")`) against the vmapped reference.

The kernel is the reference's own jaxpr replayed lane-wise (`jcbp._lanes`), so what is checked is
the replay: on hypothesis-drawn problems (metrics, ranks, contradictory rows, drift, u_ref, of a
small padded shape so the interpreter compiles in CI) the same statuses, saturation sets, sides,
iterations and cap flags, and u, scales and cost to rounding; non-finite input gives INVALID and
NaN as in the reference; the GPU kernel lowers to Triton IR for CUDA.
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from jcbp import _lanes, esns
from jcbp.esns import kernel

from . import problems as pr

SHAPE = (4, 2, 2, 3)  # DoF, levels, equality rows and inequality rows per level (padded)
N_PROBLEMS = 200


def _draw(n, shape):
    out = []

    @settings(max_examples=n, deadline=None, database=None, derandomize=True, suppress_health_check=list(HealthCheck))
    @given(pr.specs(shape=shape))
    def collect(spec):
        out.append(spec)

    collect()
    return out


@pytest.fixture(scope="module")
def batch():
    specs = _draw(N_PROBLEMS, SHAPE)
    assert {s.metric for s in specs} == {"identity", "spd", "ill"}
    return pr.stacked_problem(specs, SHAPE)


def _same(ref, got, u_rtol):
    ref, got = jax.tree.map(np.asarray, ref), jax.tree.map(np.asarray, got)
    for name in ("status", "saturated", "side", "iterations", "cap_hit", "converged"):
        np.testing.assert_array_equal(getattr(got, name), getattr(ref, name), err_msg=name)
    for name in ("u", "scales", "cost"):
        a, b = getattr(ref, name), getattr(got, name)
        np.testing.assert_array_equal(np.isnan(b), np.isnan(a), err_msg=name)
        ok = ~np.isnan(a)
        np.testing.assert_allclose(b[ok], a[ok], rtol=u_rtol, atol=u_rtol, err_msg=name)


@functools.partial(jax.jit, static_argnames="backend")
def _solve_poisoned(p, backend):
    """Problems 1 and 2 of the batch made non-finite (u_ref NaN, metric ∞), under jit: eagerly
    `Problem` refuses such values at once; under jit the solver must answer INVALID."""
    u_ref = p.u_ref.at[1, 0].set(jnp.nan)
    metric = p.metric.at[2, 0, 0].set(jnp.inf)
    return esns.solve(esns.Problem(levels=p.levels, metric=metric, u_ref=u_ref), method="fast", backend=backend)


def test_the_kernel_equals_the_reference_on_random_problems(batch):
    ref = _solve_poisoned(batch, "xla")
    got = _solve_poisoned(batch, "pallas")
    status = np.asarray(ref.status)
    assert (status[1:3] == esns.INVALID).all() and np.isnan(np.asarray(ref.u)[1:3]).all()
    statuses = set(status[3:].ravel().tolist())
    assert {esns.OK, esns.SCALED} <= statuses and len(statuses) >= 3, statuses  # not only easy problems
    assert np.asarray(ref.saturated).any()
    _same(ref, got, 1e-10)


def test_the_kernel_needs_a_batch_and_a_known_backend(batch):
    one = jax.tree.map(lambda x: x[0], batch)
    with pytest.raises(ValueError, match="leading batch"):
        esns.solve(one, backend="pallas")
    with pytest.raises(ValueError, match="backend must be one of"):
        esns.solve(batch, backend="cuda")
    with pytest.raises(ValueError, match="power of two"):
        kernel.solve(batch, block=48)


def test_the_esns_kernel_lowers_to_triton_for_cuda():
    """Lowered (not run: no GPU here) with jax.export: a primitive the Pallas Triton backend lacks
    fails here, not on the device. Case (a)'s shapes (iiwa7 star: 6 task rows, 8 inequality rows)."""
    from jcbp.cases import iiwa_star

    sys_ = iiwa_star.system()
    from jcbp import kin, task

    q0 = np.asarray(kin.home(sys_.robots[0]))
    levels, overrides = iiwa_star.task_levels(sys_, q0)
    q, qd = iiwa_star.state(sys_, 1.0, seed=0)[:2]
    p1 = task.to_problem(sys_, levels, jnp.asarray(q), jnp.asarray(qd), 1.0, control="velocity", overrides=overrides)
    p = jax.tree.map(
        lambda x: jnp.broadcast_to(
            jnp.asarray(x, jnp.float32 if jnp.issubdtype(x.dtype, jnp.floating) else x.dtype), (256,) + x.shape
        ),
        p1,
    )
    leaves, tree = jax.tree.flatten(p)
    f = jax.jit(lambda *l: kernel.solve(jax.tree.unflatten(tree, l), interpret=False))
    triton = "__gpu$xla.gpu.triton"
    exp = jax.export.export(
        f, platforms=["cuda"], disabled_checks=[jax.export.DisabledSafetyCheck.custom_call(triton)]
    )(*leaves)
    assert exp.mlir_module().count(triton) == 1


# --- the lane-wise interpreter on its own: each rule against vmap ----------------------------------
def _lanewise(fn, *xs):
    """fn over a batch (leading axis) by `_lanes.evaluate` of fn's one-problem jaxpr."""
    closed = jax.make_jaxpr(fn)(*(x[0] for x in xs))
    B = xs[0].shape[0]

    @jax.jit
    def run(*xs):
        outs = _lanes.evaluate(closed, [_lanes.to_lanes(x, 0) for x in xs], B)
        return [jnp.moveaxis(_lanes.from_lanes(o, B, a.dtype), -1, 0) for o, a in zip(outs, closed.out_avals)]

    return run(*xs)


def _fn(x, i, M):
    """Per-lane indices (gather, scatter, dynamic slice), argmin with a NaN, a data-dependent while,
    a cond, a scan, Cholesky and triangular solves."""
    y = x.at[i].set(x[(i + 1) % 3] * 2.0)
    z = jax.lax.dynamic_slice(x, (i,), (2,))
    w = jnp.where(x > 0, x, jnp.nan)
    a = jnp.argmin(w), jnp.argmax(x)

    def body(c):
        k, v = c
        return k + 1, v * 0.5

    k, v = jax.lax.while_loop(lambda c: c[1] > 0.1, body, (0, jnp.abs(x[0]) + 1.0))
    c = jax.lax.cond(x[1] > 0, lambda: jnp.sin(x), lambda: jnp.cos(x) * 3.0)
    s, ys = jax.lax.scan(lambda s, e: (s + e * e, s), 0.0, x)
    H = M @ M.T + jnp.eye(3)
    L = jnp.linalg.cholesky(H)
    sol = jax.scipy.linalg.solve_triangular(L, x, lower=True)
    sol2 = jax.scipy.linalg.solve_triangular(L.T, x, lower=False, trans=1)
    return y, z, a[0], a[1], k, v, c, s, ys, L, sol, sol2, jnp.sum(x), jnp.max(x), M @ x


@given(st.integers(0, 2**31 - 1))
@settings(max_examples=1, deadline=None, database=None, derandomize=True)
def test_each_lane_rule_equals_vmap(seed):
    rng = np.random.default_rng(seed)
    B = 64
    x = jnp.asarray(rng.normal(size=(B, 3)))
    x = (
        x.at[5, 0].set(jnp.nan).at[6].set(-1.0)
    )  # a NaN lane (argmin, while ends at once) and a lane with no positive entry
    i = jnp.asarray(rng.integers(0, 3, size=B), jnp.int32)
    M = jnp.asarray(rng.normal(size=(B, 3, 3)))
    ref = jax.vmap(_fn)(x, i, M)
    got = _lanewise(_fn, x, i, M)
    for r, g in zip(ref, got):
        np.testing.assert_allclose(np.asarray(g), np.asarray(r), rtol=1e-12, atol=1e-12)
