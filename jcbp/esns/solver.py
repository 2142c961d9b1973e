"""The eSNS solver family (thesis Sec. 4.3.4): basic (Alg. 4.1 + 4.2), Fast (4.34)-(4.37), Opt (Alg. 4.3).

One code path for velocity, acceleration and torque problems: Tab. 4.1 builds (A, b', b'', C, d̲, d̄)
and the solver never knows which it solves. Everything is traced once per shape: levels are a
Python loop (their count is static), each level's saturation loop is a `lax.while_loop` with a
static iteration cap and a `done` flag, so `vmap` over a batch gives every problem the answer it
gets alone.

Where the printed algorithms leave a case open, this transcription decides as follows (each is
covered by a test in tests/esns/):

* Alg. 4.2 runs over the rows that are active and not saturated (saturated rows hold by
  construction, their computed ρ is ~1e-10, not 0). A row with |ρ| below the feasibility
  tolerance cannot be moved by scaling: it gives (−∞, ∞) if it holds and an empty interval if it
  does not. Bounds are widened by half the tolerance of the violation test, so a row that holds
  within tolerance is not declared infeasible and a scaled solution is not left on the edge.
* The most critical constraint is Alg. 4.2's argmin s̄, taken over the *violated* rows only: over
  all rows it can pick a row that is not violated, for which line 22 has no saturation value
  (and the loop of Flacco's SNS, whose Alg. 2 has the same argmin, need not end). Rows that no
  scale moves come first, the largest violation first.
* The rank test compares rank(A_k P̂_{k-1}) with rank(A_k P_{k-1}) (the task's own rank at this
  level) instead of m_k, so a rank-deficient task is not scaled to zero at once; a saturation
  row that is linearly dependent on the saturation set (projected by P_{k-1}) fails it too,
  since saturating it would not enforce it.
* The best solution is stored whenever Alg. 4.2 finds a feasible scale above the stored one, or
  the first feasible one (Alg. 4.1 stores only s > s* with s* = 0, leaving line 28 undefined
  when every scale is 0). A level that never finds a feasible scale is INFEASIBLE: it is dropped
  (u_k = u_{k-1}, P_k = P_{k-1}, its inequality rows leave the cumulative set of lower levels).
* u_r is pursued at the last level that has an active row (u_{r,k} of (4.26)), so padding a
  problem with empty levels does not change its solution.
* Opt-eSNS checks the multipliers (4.47)/(4.49) when the current solution is admissible and
  removes the one saturated row with the most negative multiplier (a standard active-set step;
  Alg. 4.3 removes every wrong-signed row at once, which can cycle).

* Alg. 4.3 is optimal per level only where no row saturated at a level above is released at
  this one (Proposition 1 in `esns.algorithms`); `per_level_qp=True` is the correction, off by
  default.

* Fast-Opt ("fast_opt", thesis 4.3.6's open combination) runs Fast-eSNS's iteration and, at an
  admissible point with saturated rows, Opt-eSNS's check (4.47)/(4.49) in the whitened space
  (H = I there, so the formulas are Opt's with plain pseudo-inverses); a removal recomputes the
  terms and the CGS2 bases of the rows left. Only the additions are rank-one updates.

Basic and Opt work in u-space with the H-weighted pseudo-inverse of the thesis. Fast works in the
whitened coordinates v = Lᵀu (H = L Lᵀ), where X^{†H} = L^{-T}(X L^{-T})⁺ and every weighted
projector becomes an orthogonal one; the update vector χ of (4.36) is then r/‖r‖² with
r = P̂_k c_j, and (4.37) is a rank-one downdate of P̂_k. Since u_sat, u'' and u''' follow the same
downdate, Fast carries their sum and the scaled part u' only.

Cost: no LAPACK call in the default path of a problem without a metric. Each level starts from
the pseudo-inverse of A_k P_{k-1} by rank-revealing Gram-Schmidt in plain array ops, the
rank-deficient case included (`_level_reduce`, reduce="gs"): a batch then runs as fused array
ops on a GPU, where cuSOLVER's batched SVD was 81 % of the time (under vmap a `lax.cond` runs
both branches, so an SVD kept for the rare rank-deficient level ran for every problem).
reduce="svd" keeps the SVD there as the reference; both agree on the hypothesis suite. A problem
built without a metric (`Problem.metric_is_identity`) skips the Cholesky factor and every
whitening product; with a metric (acceleration/torque level), its Cholesky factor is LAPACK's.

Where the code is: `esns.linalg` (Gram-Schmidt, the level start, equilibration), `esns.level`
(the level machinery all methods share: the stacked and whitened problem, the typed loop state
`_LevelState`, the terms (4.28)-(4.31), Fast's factor updates, Alg. 4.2's scale and the
saturation rule, the loop's bookkeeping, `run_level`), `esns.algorithms` (one step function per
method: `basic_step` Alg. 4.1, `fast_step` (4.34)-(4.37), `opt_step` Alg. 4.3, `fast_opt_step`),
and here the levels run one after another (`_solve`, the function `esns.kernel` replays), and
`solve`, which validates and dispatches by method.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from .algorithms import ALGORITHMS
from .level import Tolerances as Tolerances  # re-exported (esns.Tolerances)
from .level import _LevelOut, _select, stack
from .level import run_level as _run_level
from .level import tolerances as tolerances
from .linalg import _inconsistent
from .problem import (
    INCONSISTENT,
    INFEASIBLE,
    INVALID,
    OK,
    SCALED,
    TASK_DROPPED,
    Problem,
    Solution,
    Status,
    WarmStart,
)

METHODS = ("basic", "fast", "opt", "fast_opt")
WARM_METHODS = ("opt", "fast_opt")  # the methods that take warm= (they can remove a wrong guess)
BACKENDS = ("xla", "pallas")  # the vmapped reference, or one Pallas kernel over the batch (esns.kernel)
REDUCTIONS = ("gs", "svd")  # how a level starts: Gram-Schmidt only (no LAPACK), or the SVD where GS cannot certify


@functools.partial(jax.jit, static_argnames=("method", "max_iter", "reduce", "pass_saturation", "per_level_qp"))
def _solve(
    problem: Problem,
    warm: WarmStart | None,
    method: str,
    max_iter: int | None,
    reduce: str = "gs",
    pass_saturation: bool = False,
    per_level_qp: bool = False,
) -> Solution:
    """One problem, traced once per shape (the kernel replays this function's jaxpr, `esns.kernel`):
    the levels one after another, each by `level.run_level` with the method's step function
    (`algorithms.ALGORITHMS[method]`), with the retries of a failed guess and of a task met at no
    scale, then the statuses."""
    alg = ALGORITHMS[method]
    sp = stack(problem, alg.whitened, reduce)
    N, L, dtype, tol = sp.N, sp.L, sp.dtype, sp.tol

    def run_level(k, u, P, enabled, guess=None, task_on=True):
        return _run_level(sp, alg, k, u, P, enabled, max_iter, guess=guess, task_on=task_on, per_level_qp=per_level_qp)

    def rerun_if_infeasible(k, u, P, enabled, first, **kw):
        """Run level k again with `kw` where `first` (its result) ended INFEASIBLE; lax.cond skips
        the pass otherwise (under vmap both branches run). Returns (tried, second result)."""
        tried = first[3].status == INFEASIBLE
        return tried, jax.lax.cond(tried, lambda: run_level(k, u, P, enabled, **kw), lambda: first)

    u = jnp.zeros((sp.n,), dtype)
    P = None
    enabled = jnp.ones((L,), bool)
    outs = []
    for k in range(N):
        if warm is not None:
            guess = (warm.saturated[k], warm.side[k])
        elif pass_saturation and k and L:
            guess = (outs[-1].sat, outs[-1].side)  # the level above's set (its rows are in this level's)
        else:
            guess = None
        first = run_level(k, u, P, enabled, guess)
        if guess is not None and L:
            # a guess whose saturation set admits no scale is retried cold: the previous cycle's set
            # can be wrong for this one (seen on 4.3.5-B: warm → no scale, cold → s = 1)
            tried, cold = rerun_if_infeasible(k, u, P, enabled, first)
            out = cold[3]._replace(
                it=first[3].it + jnp.where(tried, cold[3].it, 0), cap_hit=first[3].cap_hit | cold[3].cap_hit
            )
            first = (*cold[:3], out)
        u1, P1, en1, out = first
        if problem.levels[k].A.shape[0] and problem.levels[k].C.shape[0]:
            # the task could not be met at any scale (the unscaled drift b'' conflicts with the
            # inequalities): drop the task only and keep the level's inequality rows, if they hold
            # without it (TASK_DROPPED); only when they do not is the whole level dropped
            tried, (u2, P2, en2, out2) = rerun_if_infeasible(k, u, P, enabled, first, task_on=False)
            use2 = tried & (out2.status != INFEASIBLE)
            u1, P1, en1 = _select(use2, (u2, P2, en2), (u1, P1, en1))
            out = _LevelOut(
                sat=jnp.where(use2, out2.sat, out.sat),
                side=jnp.where(use2, out2.side, out.side),
                s=jnp.where(use2, 0.0, out.s).astype(dtype),
                status=jnp.where(use2, TASK_DROPPED, out.status).astype(jnp.int32),
                it=out.it + jnp.where(tried, out2.it, 0),
                cap_hit=out.cap_hit | (tried & out2.cap_hit),
            )
        u, P, enabled = u1, P1, en1
        outs.append(out)

    if alg.whitened and not sp.ident:
        u = sp.LinvT @ u
    outs = jax.tree.map(lambda *xs: jnp.stack(xs), *outs)  # one _LevelOut, levels stacked
    # a level met (OK or SCALED) whose own equalities contradict each other is INCONSISTENT
    incons = jnp.stack(
        [
            _inconsistent(sp.A[k], outs.s[k] * sp.bp[k] - sp.bpp[k], sp.eq_on[k], tol.rank, tol.consistent)
            for k in range(N)
        ]
    )
    incons = incons & ((outs.status == OK) | (outs.status == SCALED))
    valid = sp.valid
    status = jnp.where(valid, jnp.where(incons, INCONSISTENT, outs.status), INVALID).astype(jnp.int32)
    u = jnp.where(valid, u, jnp.nan)
    du = u - problem.u_ref.astype(dtype)
    return Solution(
        u=u,
        scales=jnp.where(valid, outs.s, 0.0),
        status=status,
        saturated=outs.sat & valid,
        side=jnp.where(valid, outs.side, 0).astype(jnp.int32),
        iterations=outs.it,
        cap_hit=outs.cap_hit,
        converged=valid & ~jnp.any(outs.cap_hit) & ~jnp.any(incons),
        cost=0.5 * du @ (problem.metric.astype(dtype) @ du),
    )


MAX_ITER = 2**31 - 1  # the loop counter is int32


class SolveError(ValueError):
    """`esns.solve(..., throw=True)`: a level failed (INFEASIBLE, INVALID, INCONSISTENT) or an
    iteration cap ended it; the message names each such level and its status."""


def solve(
    problem: Problem,
    method: str = "fast",
    max_iter: int | None = None,
    warm: WarmStart | None = None,
    throw: bool = False,
    reduce: str = "gs",
    pass_saturation: bool = False,
    backend: str = "xla",
    per_level_qp: bool = False,
) -> Solution:
    """Solve the prioritised problem (4.22)-(4.23) with eSNS.

    method: "basic" (Alg. 4.1 + 4.2), "fast" (QR/rank-one Fast-eSNS, same result to rounding) or
    "opt" (Opt-eSNS, Alg. 4.3: an unscaled first level is its QP (4.46); a lower level is where
    every row saturated above is saturated at it too, not in general — see per_level_qp; accepts
    `warm=` from a previous solution's `.warm`, of a problem of the same shape); "fast_opt"
    (Opt-eSNS's multiplier check on Fast-eSNS's whitened iteration: Opt's answer, also with
    `warm=`). max_iter:
    per-level iteration cap, a whole number in 1..2³¹−1 (default: stacked inequality rows + 1, three
    times that for opt and fast_opt); `Solution.cap_hit` says where it ended a level. A problem with
    leading batch dimensions is solved for every element (vmap); each gets the answer it gets alone.
    dtype: the problem's widest floating dtype (`Problem`: every array is promoted to it; complex
    input is refused).
    Never raises under jit: non-finite inputs or a non-SPD metric give status INVALID and u = NaN.
    throw=True (eager calls only): raise `SolveError` when a level's status `failed`
    (INFEASIBLE, INVALID, INCONSISTENT) or a cap ended a level; SCALED and TASK_DROPPED are
    answers, not failures.
    reduce: how each level starts (the pseudo-inverse, rank test and projector of A_k P_{k-1}):
    "gs" (default) by rank-revealing Gram-Schmidt in plain array ops, no LAPACK call, so a batch
    runs as fused array ops on a GPU; "svd" (the reference) calls the thresholded SVD where
    Gram-Schmidt cannot certify full rank. Both give the same answers to rounding on the
    hypothesis suite (tests/esns/test_random_problems.py).
    pass_saturation (opt and fast_opt; thesis 4.3.6's open question): each level after the first
    starts from the saturation set the level above ended with (its rows are all in this level's
    cumulative set), where that set passes this level's rank test, instead of from the empty set;
    a row the new task no longer needs is removed by the multiplier check. Without a warm start
    only (a warm start's own set for this level is the better guess).
    backend: "xla" (default; the reference) or "pallas": a batch (leading dimensions) solved by one
    Pallas kernel, one problem per lane (`esns.kernel`; Triton on a GPU, Pallas's interpreter
    elsewhere). Both give the same statuses, saturation sets and iterations, and u, scales and
    cost to rounding (tests/esns/test_kernel.py).
    per_level_qp (opt and fast_opt): the correction that makes every level solved without scaling
    its QP (4.46): u''' = P̂_k(u_{r,k} − u_{k-1}) instead of Alg. 4.1's P̂_k u_{r,k}, so a row
    saturated at a level above and released at this one takes its contribution to u with it.
    Off by default (the thesis's algorithm); where Alg. 4.3 is already optimal both give the same
    u to rounding (`esns.algorithms`, Proposition 1; tests/esns/test_opt_levels.py).
    """
    if not isinstance(backend, str) or backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if not isinstance(method, str) or method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if not isinstance(reduce, str) or reduce not in REDUCTIONS:
        raise ValueError(f"reduce must be one of {REDUCTIONS}, got {reduce!r}")
    if pass_saturation and method not in WARM_METHODS:
        raise ValueError(
            f"pass_saturation is for the methods that can remove a wrong guess, {WARM_METHODS}; got {method!r}"
        )
    if per_level_qp and method not in WARM_METHODS:
        raise ValueError(f"per_level_qp is for the methods with Opt's multiplier check, {WARM_METHODS}; got {method!r}")
    if max_iter is not None:
        if (
            isinstance(max_iter, (bool, np.bool_))
            or not isinstance(max_iter, (int, np.integer))
            or not 1 <= max_iter <= MAX_ITER
        ):
            raise ValueError(f"max_iter must be a whole number in 1..{MAX_ITER} (or None), got {max_iter!r}")
        max_iter = int(max_iter)
    if not isinstance(problem, Problem):
        raise TypeError(f"solve expects an esns.Problem, got {type(problem).__name__}")
    nb = len(problem.batch_shape)
    if warm is not None:
        if method not in WARM_METHODS:
            raise ValueError(
                "warm= is used by method='opt' and 'fast_opt' (Alg. 4.3's warm start; basic and fast "
                "never remove a saturated row, so a wrong guess could not be undone)"
            )
        if not isinstance(warm, WarmStart):
            raise TypeError(f"warm= expects an esns.WarmStart (a solution's .warm), got {type(warm).__name__}")
        shape = problem.batch_shape + (len(problem.levels), problem.n_inequalities)
        for name in ("saturated", "side"):
            got = tuple(np.shape(getattr(warm, name)))
            if got != shape:
                raise ValueError(
                    f"warm start: {name} has shape {got}, this problem needs {shape} (batch + (levels, "
                    f"inequality rows)); it comes from a problem of another shape"
                )
    opts = dict(
        method=method, max_iter=max_iter, reduce=reduce, pass_saturation=pass_saturation, per_level_qp=per_level_qp
    )
    if backend == "pallas":
        from . import kernel

        sol = kernel.solve(problem, warm, **opts)
    elif nb == 0:
        sol = _solve(problem, warm, **opts)
    elif _chunked(problem):
        sol = _solve_in_chunks(problem, warm, method, max_iter, reduce, pass_saturation, per_level_qp)
    else:
        sol = _batched(nb, method, max_iter, warm is not None, reduce, pass_saturation, per_level_qp)(problem, warm)
    if throw:
        _throw(sol)
    return sol


def _throw(sol):
    if isinstance(sol.status, jax.core.Tracer):
        raise TypeError("throw=True is for eager calls; under jit/vmap read Solution.status and .converged")
    status, cap = np.asarray(sol.status), np.asarray(sol.cap_hit)
    bad = []
    for idx in np.ndindex(status.shape):
        st = Status(int(status[idx]))
        where = f"problem {idx[:-1]} " if len(idx) > 1 else ""
        if st.failed:
            bad.append(f"{where}level {idx[-1] + 1}: {st.name} ({st.message})")
        elif cap[idx]:
            bad.append(f"{where}level {idx[-1] + 1}: the iteration cap ended it ({st.name} so far)")
    if bad:
        raise SolveError("; ".join(bad[:5]) + (f"; … {len(bad) - 5} more" if len(bad) > 5 else ""))


# On the CPU a batch larger than this is solved chunk by chunk (each chunk one call of the same
# compiled, vmapped solver; the last chunk padded with copies of the last problem). XLA's CPU
# runtime deadlocked here — every worker idle, the caller waiting in BlockUntilReady — on one
# vmapped Opt-eSNS solve of 2000 problems (jaxlib 0.10.2, 2 cores; twice in a row with
# --xla_cpu_multi_thread_eigen=false, and once in CI with the default flags), while the same
# problems in chunks of 250 always finished, and faster (each chunk runs only to its own slowest
# problem). GPU batches and solves under the caller's jit/vmap are not chunked.
CPU_CHUNK = 256


def _chunked(problem) -> bool:
    size = int(np.prod(problem.batch_shape))
    if size <= CPU_CHUNK or jax.default_backend() != "cpu":
        return False
    return not any(isinstance(x, jax.core.Tracer) for x in jax.tree.leaves(problem))


def _solve_in_chunks(problem, warm, method, max_iter, reduce, pass_saturation, per_level_qp=False):
    shape = problem.batch_shape
    size = int(np.prod(shape))
    nchunks = -(-size // CPU_CHUNK)
    pad = nchunks * CPU_CHUNK - size

    def prepare(x):
        x = jnp.reshape(x, (size,) + x.shape[len(shape) :])
        return jnp.concatenate([x, jnp.repeat(x[-1:], pad, axis=0)]) if pad else x

    flat_p = jax.tree.map(prepare, problem)
    flat_w = None if warm is None else jax.tree.map(prepare, warm)
    run = _batched(1, method, max_iter, warm is not None, reduce, pass_saturation, per_level_qp)
    outs = [
        run(
            *(
                jax.tree.map(lambda x, i=i: x[i * CPU_CHUNK : (i + 1) * CPU_CHUNK], t) if t is not None else None
                for t in (flat_p, flat_w)
            )
        )
        for i in range(nchunks)
    ]
    return jax.tree.map(lambda *xs: jnp.reshape(jnp.concatenate(xs)[:size], shape + xs[0].shape[1:]), *outs)


@functools.cache
def _batched(nb, method, max_iter, has_warm, reduce, pass_saturation, per_level_qp=False):
    fn = lambda p, w: _solve(  # noqa: E731
        p,
        w,
        method=method,
        max_iter=max_iter,
        reduce=reduce,
        pass_saturation=pass_saturation,
        per_level_qp=per_level_qp,
    )
    for _ in range(nb):
        fn = jax.vmap(fn, in_axes=(0, 0 if has_warm else None))
    return jax.jit(fn)
