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

The saturation loop's state is one `_LevelState` (typed, a `lax.while_loop` carry); the
method-specific parts are `add` (Fast's rank-one update or basic/Opt's recomputation),
`opt_removal` and `fast_opt_removal` (the multiplier check (4.47)/(4.49)).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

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
    _dtype,
)

METHODS = ("basic", "fast", "opt", "fast_opt")
WARM_METHODS = ("opt", "fast_opt")  # the methods that take warm= (they can remove a wrong guess)
BACKENDS = ("xla", "pallas")  # the vmapped reference, or one Pallas kernel over the batch (esns.kernel)
REDUCTIONS = ("gs", "svd")  # how a level starts: Gram-Schmidt only (no LAPACK), or the SVD where GS cannot certify


class Tolerances(NamedTuple):
    """Named tolerances, all relative; a row whose largest entry is outside [2^-10, 2^10) is first
    scaled by a power of two into [1, 2) (exact), so "1" below is within 2^±10 of the row's own
    scale, never an absolute floor that swallows it. feas: a row is violated when it exceeds its
    bound by more than feas·(1 + |bound|) (of the scaled row). rank: singular values (of row-equilibrated matrices) and
    residual norms below rank (relative to the row norm) count as zero. mu: multipliers (4.47) of
    the wrong sign smaller than mu·(1 + max|μ̃|) are ignored. consistent: a level's equalities
    contradict each other (INCONSISTENT) when a dependent row misses its right-hand side by more
    than consistent·(max|rhs| + max|u|)."""

    feas: float
    rank: float
    mu: float
    consistent: float = 1e-6


def tolerances(dtype) -> Tolerances:
    if jnp.finfo(dtype).bits >= 64:
        return Tolerances(feas=1e-10, rank=1e-8, mu=1e-9, consistent=1e-6)
    return Tolerances(feas=2e-5, rank=1e-4, mu=1e-4, consistent=1e-2)


def _svd_reduce(X, D, rank_tol):
    """Thresholded SVD of the row-equilibrated X (r, n): D X = U S Vᵀ, singular values below rank_tol dropped.

    Returns the pseudo-inverse X⁺ = (D X)⁺ D (n, r), the reduction W = S⁻¹Uᵀ D (min(r, n), r)
    that maps the rows of X onto an orthonormal basis of its row space (zero rows for the dropped
    directions): W X = V_rᵀ, and which rows of W are kept. Masked or zero rows (D = 0) never need
    damping. Only reached through `_level_reduce`, outside the saturation loop.
    """
    U, S, Vt = jnp.linalg.svd(D[:, None] * X, full_matrices=False)
    keep = S > rank_tol
    s_inv = jnp.where(keep, 1.0 / jnp.where(keep, S, 1.0), 0.0)
    W = (s_inv[:, None] * U.T) * D[None, :]
    return Vt.T @ W, W, keep[: min(X.shape)]


def _level_reduce(X, D, rank_tol, reduce="gs"):
    """X⁺, W and kept rows (as `_svd_reduce` returns them) of the row-equilibrated D X, D X = L Q by CGS2.

    reduce="gs" (the default; no LAPACK call, so a batch of problems runs as fused array ops on
    any device): `_gs` keeps the rows whose residual against the rows before them exceeds
    rank_tol (rows are unit after D) and writes every other row as its coefficients on the kept
    ones, so L (r, r) has full column rank on the kept columns. Then X⁺ = Qᵀ L⁺ D is the
    pseudo-inverse of the rank-revealed D X (least squares over all rows, minimum norm: the SVD's
    answer when the dropped rows are dependent to rounding), and W = L⁺ D maps the rows of X onto
    the orthonormal rows Q (zero rows for the dropped ones). L⁺ comes from a second `_gs`, of Lᵀ.
    Where the rows are independent, L⁺ = L⁻¹ to rounding.

    reduce="svd" (the reference): as "gs" when every row is independent with σ_min(D X) ≥
    1/‖L⁻¹‖_F above twice rank_tol; otherwise (rank-deficient or nearly so, or more rows than
    columns) the thresholded SVD decides, through `lax.cond` (under vmap both branches run).
    """
    r, n = X.shape
    if r == 0:
        return jnp.zeros((n, 0), X.dtype), jnp.zeros((0, 0), X.dtype), jnp.zeros((0,), bool)
    on = D > 0
    if reduce == "svd":
        if r > n:
            return _svd_reduce(X, D, rank_tol)
        Q, G, ok = _gs(D[:, None] * X, on, jnp.ones((r,), X.dtype), rank_tol)
        full = ok & (jnp.sum(G * G) * (2.0 * rank_tol) ** 2 < 1.0)
        W = G * D[None, :]
        return jax.lax.cond(full, lambda: (Q.T @ W, W, on), lambda: _svd_reduce(X, D, rank_tol))
    Q, G, Lf, kept, all_ok = _gs_factor(D[:, None] * X, on, jnp.ones((r,), X.dtype), rank_tol)

    def l_pinv():  # L⁺ by `_gs` of Lᵀ, whose row i is column i of L (zero unless row i was kept)
        Lt = Lf.T
        Q2, G2, _, _, _ = _gs_factor(Lt, kept, jnp.linalg.norm(Lt, axis=-1), rank_tol)
        return G2.T @ Q2

    # every active row kept: L⁺ = L⁻¹ = G (lax.cond: one branch alone, except under vmap)
    W = jax.lax.cond(all_ok, lambda: G, l_pinv) * D[None, :]  # L⁺ D
    return Q.T @ W, W, kept


def _gs(X, on, ref, rank_tol):
    """Gram-Schmidt (CGS2) of the rows `on` of X (r, n), in pure array ops: X_on = L Q.

    Rows are orthogonalised in order; row i counts as independent when its residual exceeds
    rank_tol·ref[i] (ref: the norm of the row before any projection, so a row that a projector
    has nearly annihilated is not blown up). Dependent or switched-off rows get zero rows in Q
    (r, n) and G = L⁻¹ (r, r). Returns Q, G and whether every `on` row is independent.
    """
    Q, G, _, _, all_ok = _gs_factor(X, on, ref, rank_tol)
    return Q, G, all_ok


def _gs_factor(X, on, ref, rank_tol):
    """`_gs`, also returning L (r, r: X_on = L Q, a dependent row's coefficients on the kept rows
    and no diagonal) and which rows were kept: (Q, G, L, kept, all_ok)."""
    r, n = X.shape
    if r == 0:  # (fori_loop traces its body even for zero trips)
        z = jnp.zeros((0, 0), X.dtype)
        return jnp.zeros((0, n), X.dtype), z, z, jnp.zeros((0,), bool), jnp.ones((), bool)
    eye_r = jnp.eye(r, dtype=X.dtype)

    def step(i, carry):
        Q, G, Lf, kept, all_ok = carry
        x = jnp.where(on[i], X[i], 0.0)
        c1 = Q @ x
        y = x - c1 @ Q
        c2 = Q @ y
        y = y - c2 @ Q
        coeff = c1 + c2
        nrm = jnp.linalg.norm(y)
        ok = on[i] & (nrm > rank_tol * ref[i])
        inv = jnp.where(ok, 1.0 / jnp.where(ok, nrm, 1.0), 0.0)
        Q = Q.at[i].set(y * inv)
        G = G.at[i].set(jnp.where(ok, (eye_r[i] - coeff @ G) * inv, 0.0))  # rows of L⁻¹, X = L Q
        Lf = Lf.at[i].set(jnp.where(on[i], coeff + jnp.where(ok, nrm, 0.0) * eye_r[i], 0.0))
        return Q, G, Lf, kept.at[i].set(ok), all_ok & (ok | ~on[i])

    z = jnp.zeros((r, r), X.dtype)
    init = (jnp.zeros((r, n), X.dtype), z, z, jnp.zeros((r,), bool), jnp.ones((), bool))
    return jax.lax.fori_loop(0, r, step, init)


def _cgs2(x, Q):
    """x minus its projection on the orthonormal (or zero) rows of Q, classical Gram-Schmidt twice."""
    y = x - (Q @ x) @ Q
    return y - (Q @ y) @ Q


def _cgs2_rows(X, Q):
    """`_cgs2` for every row of X."""
    Y = X - (X @ Q.T) @ Q
    return Y - (Y @ Q.T) @ Q


def _gs_pinv(X, on, ref, rank_tol):
    """Pseudo-inverse X⁺ (n, r) of the rows `on` of X (r, n) by `_gs` (exact when every `on` row is
    independent; dependent or switched-off rows get zero columns) and whether they all are.
    Inside the saturation loop only: LAPACK custom calls inside a batched while_loop deadlock the
    XLA CPU runtime at batch sizes around 300 (jaxlib 0.10.2, seen here), so none are used there.
    """
    r, n = X.shape
    if r == 0:
        return jnp.zeros((n, 0), X.dtype), jnp.ones((), bool)
    Q, G, all_ok = _gs(X, on, ref, rank_tol)
    return Q.T @ G, all_ok


ROW_BAND = 10  # rows whose largest |entry| is in [2^-10, 2^10) keep their scale (and the tolerances' meaning)


def _pow2_rows(X):
    """Per row of X (r, n): 1 when its largest |entry| is within [2^-ROW_BAND, 2^ROW_BAND), else the
    power of two 2^k that brings it into [1, 2) (1 for zero or non-finite rows, which the validity
    test handles); scaling by a power of two is exact."""
    m = jnp.max(jnp.abs(X), axis=-1, initial=0.0)
    _, ex = jnp.frexp(jnp.where(jnp.isfinite(m) & (m > 0), m, 1.0))  # m ∈ [2^(ex−1), 2^ex)
    lim = jnp.finfo(X.dtype).maxexp - 2
    inside = (ex >= 1 - ROW_BAND) & (ex <= ROW_BAND)
    return jnp.ldexp(jnp.ones_like(m), jnp.where(inside, 0, jnp.clip(1 - ex, -lim, lim)))


def _inconsistent(A, rhs, on, rank_tol, rel):
    """Whether the rows `on` of A u = rhs (A: (m, n), rows already equilibrated) contradict each
    other: the minimum-norm solution over a maximal independent subset (`_gs`) leaves a residual
    on a dependent row above rel·(max|rhs| + max|u|) — 0·u = 1, or a·u = 0.5 with a·u = −0.5.
    Relative to the problem's own scale, with no absolute floor."""
    if A.shape[0] == 0:
        return jnp.zeros((), bool)
    ref = jnp.linalg.norm(A, axis=-1)
    Xp, _ = _gs_pinv(A, on, ref, rank_tol)
    u = Xp @ jnp.where(on, rhs, 0.0)
    r = jnp.where(on, A @ u - rhs, 0.0)
    scale = jnp.max(jnp.abs(jnp.where(on, rhs, 0.0)), initial=0.0) + jnp.max(jnp.abs(u), initial=0.0)
    return jnp.any(jnp.abs(r) > rel * scale)


def _row_scale(X_whitened, on):
    """1/‖row‖ for active non-zero rows of the whitened matrix, 0 otherwise."""
    nrm = jnp.linalg.norm(X_whitened, axis=-1)
    good = on & (nrm > 0)
    return jnp.where(good, 1.0 / jnp.where(good, nrm, 1.0), 0.0)


class _Terms(NamedTuple):
    """A level's solution u_k = u_{k-1} + fixed + s·task, split as (4.31) needs it: task = u' (the
    part scaled by s), fixed = u_sat + u'' + u''' (Fast-eSNS's downdates (4.36) act on their sum)."""

    fixed: jax.Array
    task: jax.Array

    def total(self, scale=1.0):
        return self.fixed + scale * self.task


class _LevelState(NamedTuple):
    """The saturation loop's state at one level (Alg. 4.1 / 4.3): the saturation set and its
    terms, the method's carried factors, the best scaled solution so far, and how the level
    ends (the outputs are formed after the loop from the last iteration's input)."""

    it: jax.Array  # iterations so far
    done: jax.Array
    sat: jax.Array  # (L,) saturated rows
    sat_d: jax.Array  # (L,) the bound each saturated row is held at
    side: jax.Array  # (L,) −1 lower, +1 upper, 0 free
    terms: _Terms
    Qs: jax.Array  # fast/fast_opt: orthonormal saturated rows (whitened), else empty
    Qt: jax.Array  # fast/fast_opt: the task's rows in their null space, else empty
    Ahp: jax.Array  # opt: the task's pinv under the saturation set, else empty
    Csp: jax.Array  # opt: the saturated rows' pinv, else empty
    best_s: jax.Array
    have_best: jax.Array
    best_terms: _Terms
    best_sat: jax.Array
    best_side: jax.Array
    u_last: jax.Array
    sat_last: jax.Array
    side_last: jax.Array
    cur_ok: jax.Array  # the last iterate is admissible (status OK)
    use_best: jax.Array  # the level ends on the best scaled solution
    cap_hit: jax.Array


class _LevelOut(NamedTuple):
    """What a level reports: its scale, status, saturation set and side, iterations, cap hit."""

    s: jax.Array
    status: jax.Array
    sat: jax.Array
    side: jax.Array
    it: jax.Array
    cap_hit: jax.Array


def _select(pred, a, b):
    return jax.tree.map(lambda x, y: jnp.where(pred, x, y), a, b)


@functools.partial(jax.jit, static_argnames=("method", "max_iter", "reduce", "pass_saturation"))
def _solve(
    problem: Problem,
    warm: WarmStart | None,
    method: str,
    max_iter: int | None,
    reduce: str = "gs",
    pass_saturation: bool = False,
) -> Solution:
    n = problem.n
    levels = problem.levels
    N = len(levels)
    dtype = jnp.result_type(_dtype(levels, problem.metric, problem.u_ref), jnp.float32)  # the widest (problem.py)
    tol = tolerances(dtype)
    f = lambda x: jnp.asarray(x, dtype)  # noqa: E731
    ident = problem.metric_is_identity  # static: H = I, no Cholesky factor, no whitening products

    # --- stack, validate, sanitise -------------------------------------------------------------
    l_sizes = [int(lvl.C.shape[0]) for lvl in levels]
    L = sum(l_sizes)
    row_level = np.repeat(np.arange(N), l_sizes)
    H, u_r = f(problem.metric), f(problem.u_ref)
    eq_on = [jnp.asarray(lvl.eq_mask, bool) for lvl in levels]
    A = [jnp.where(on[:, None], f(lvl.A), 0.0) for lvl, on in zip(levels, eq_on)]
    bp = [jnp.where(on, f(lvl.b), 0.0) for lvl, on in zip(levels, eq_on)]
    bpp = [jnp.where(on, f(lvl.drift), 0.0) for lvl, on in zip(levels, eq_on)]
    if L:
        iq_on = jnp.concatenate([jnp.asarray(lvl.iq_mask, bool) for lvl in levels])
        C = jnp.where(iq_on[:, None], jnp.concatenate([f(lvl.C) for lvl in levels]), 0.0)
        lo = jnp.concatenate([f(lvl.lower) for lvl in levels])
        hi = jnp.concatenate([f(lvl.upper) for lvl in levels])
    else:
        iq_on = jnp.zeros((0,), bool)
        C, lo, hi = jnp.zeros((0, n), dtype), jnp.zeros((0,), dtype), jnp.zeros((0,), dtype)
    # a row far from unit scale is scaled by a power of two (exact) to a largest entry in [1, 2): no
    # norm below can overflow (A × 1e200) or vanish, and the tolerances stay relative to the row's
    # own scale (C × 1e-12 with bounds × 1e-12 is the same problem, not one the feasibility band
    # swallows); rows within 2^±ROW_BAND are left as they are
    eqs = [_pow2_rows(a) for a in A]
    A, bp, bpp = (
        [a * e[:, None] for a, e in zip(A, eqs)],
        [b * e for b, e in zip(bp, eqs)],
        [d * e for d, e in zip(bpp, eqs)],
    )
    e_C = _pow2_rows(C)
    C, lo, hi = C * e_C[:, None], lo * e_C, hi * e_C

    eye = jnp.eye(n, dtype=dtype)
    finite = lambda x: jnp.all(jnp.isfinite(x))  # noqa: E731
    if ident:
        valid = finite(H)
    else:
        Lc = jnp.linalg.cholesky(H)
        valid = finite(Lc)
    valid = valid & finite(u_r) & finite(C)
    for a, b1, b2 in zip(A, bp, bpp):
        valid = valid & finite(a) & finite(b1) & finite(b2)
    valid = valid & ~jnp.any(iq_on & (jnp.isnan(lo) | jnp.isnan(hi) | (lo > hi) | (lo == jnp.inf) | (hi == -jnp.inf)))
    u_r = jnp.where(valid, u_r, 0.0)
    A = [jnp.where(valid, a, 0.0) for a in A]
    bp = [jnp.where(valid, b, 0.0) for b in bp]
    bpp = [jnp.where(valid, b, 0.0) for b in bpp]
    eq_on = [on & valid for on in eq_on]
    iq_on = iq_on & valid
    C = jnp.where(valid, C, 0.0)
    lo = jnp.where(iq_on, lo, -jnp.inf)
    hi = jnp.where(iq_on, hi, jnp.inf)

    if ident:
        H = eye
        LinvT = None
        whiten = unwhiten = lambda X: X  # noqa: E731
        A_w, C_w, ur_w = A, C, u_r
    else:
        Lc = jnp.where(valid, Lc, eye)
        H = jnp.where(valid, H, eye)
        LinvT = jax.scipy.linalg.solve_triangular(Lc, eye, lower=True).T  # L^{-T}
        whiten, unwhiten = (lambda X: X @ LinvT), (lambda X: LinvT @ X)  # noqa: E731
        A_w, C_w, ur_w = [a @ LinvT for a in A], C @ LinvT, Lc.T @ u_r
    D_A = [_row_scale(a, on) for a, on in zip(A_w, eq_on)]
    fin = lambda x: jnp.where(jnp.isfinite(x), jnp.abs(x), 0.0)  # noqa: E731
    tol_lo = tol.feas * (1.0 + fin(lo))
    tol_hi = tol.feas * (1.0 + fin(hi))
    tol_row = jnp.maximum(tol_lo, tol_hi)
    lo_t, hi_t = lo - tol_lo, hi + tol_hi

    # u_{r,k}: pursued at the last level that has an active row
    has_rows = jnp.stack([jnp.any(eq_on[k]) | jnp.any(iq_on[row_level == k]) for k in range(N)])
    last_active = jnp.where(jnp.any(has_rows), N - 1 - jnp.argmax(has_rows[::-1]), N - 1)

    # --- method space: basic/opt in u-space with H-weighted pinv, fast whitened --------------
    whitened = method in ("fast", "fast_opt")
    if whitened:
        Am, Cm, ur_m = A_w, C_w, ur_w
        to_w = from_w = lambda X: X  # noqa: E731
    else:
        Am, Cm, ur_m = A, C, u_r
        to_w, from_w = whiten, unwhiten
    C_ref = jnp.linalg.norm(C_w, axis=-1)

    def gs_pinv(X, on, ref):
        """H-weighted pseudo-inverse (thresholded) of the rows `on` of X, in the method's space."""
        Xp, ok = _gs_pinv(to_w(X), on, ref, tol.rank)
        return from_w(Xp), ok

    # --- one priority level ------------------------------------------------------------------
    def run_level(k, u_prev, P, enabled, guess=None, task_on=True):
        """P: P_{k-1} in the method's space, None for the identity (first level). task_on=False:
        the level's inequality rows alone (its equality task dropped). guess: (saturated, side) over
        the L rows to start from (a warm start's, or the level above's), None for a cold start."""
        Ak, bk, dk, DAk = Am[k], bp[k], bpp[k], D_A[k]
        if not task_on:
            Ak, bk, dk, DAk = jnp.zeros_like(Ak), jnp.zeros_like(bk), jnp.zeros_like(dk), jnp.zeros_like(DAk)
        rows_k = jnp.asarray(row_level <= k)
        active = iq_on & enabled & rows_k
        urk = jnp.where(last_active == k, ur_m, 0.0)
        P_in = eye if P is None else P
        At = Ak if P is None else Ak @ P
        Xp, W, keep = _level_reduce(to_w(At), DAk, tol.rank, reduce)
        Atp = from_w(Xp)
        P_k = P_in - Atp @ At  # (4.25)
        # the level's task reduced to orthonormal rows (same solutions while rank(A P̂) = rank(A P))
        Tk, bT, dT = W @ Ak, W @ bk, W @ dk
        T_ref = jnp.ones(Tk.shape[:1], dtype)
        cap = (
            max_iter
            if max_iter is not None
            else (
                int(np.sum(row_level <= k)) + 1
                if method not in ("opt", "fast_opt")
                else 3 * (int(np.sum(row_level <= k)) + 1)
            )
        )

        def scratch(sat, sat_d):
            """Terms (4.31) for a given saturation set, rank test, and the pinvs (4.47) needs."""
            CsP = jnp.where(sat[:, None], Cm, 0.0) @ P_in
            Csp, ok_s = gs_pinv(CsP, sat, C_ref)
            Ph_prev = P_in - Csp @ CsP
            TP = Tk @ Ph_prev
            Tp, ok_t = gs_pinv(TP, keep, T_ref)
            Ph = Ph_prev - Tp @ TP
            u_sat = Csp @ jnp.where(sat, sat_d - Cm @ u_prev, 0.0)
            fixed = u_sat + Tp @ (-dT - Tk @ (u_prev + u_sat)) + Ph @ urk
            return _Terms(fixed, Tp @ bT), ok_s & ok_t, Tp, Csp

        TP0 = Tk if P is None else Tk @ P_in  # the task in the null space of the levels above

        def bases(sat):
            """Fast-eSNS's whitened bases for a saturation set, from scratch: Qs (the saturated rows
            projected by P_{k-1}, orthonormal, row j at index j) and Qt (the task in their null space)."""
            Qs, _, _ = _gs(jnp.where(sat[:, None], Cm, 0.0) @ P_in, sat, C_ref, tol.rank)
            Qt, _, _ = _gs(_cgs2_rows(TP0, Qs), keep, T_ref, tol.rank)
            return Qs, Qt

        def rank_one(terms, Qs, Qt, j, d_j, sigma_j, rho_j):
            """Fast-eSNS: append row j to the augmented task by (4.36)-(4.37), whitened. With
            χ = P̂ c/‖P̂ c‖², u_sat gains χ(d_j − c·(u_{k-1} + u_sat)) and u'', u''', u' each lose
            χ(c·term), so fixed gains χ(d_j − σ_j) and task loses χ ρ_j (c·χ = 1: row j then holds).

            P̂ is never formed: Qs (the saturated rows, orthonormal, row j at index j) and Qt (the
            task in their null space) are kept by CGS2, and P̂ c = c − Qsᵀ Qs c − Qtᵀ Qt c. A
            rank-one downdate of P̂ itself loses idempotence after a few nearly dependent rows and
            then admits dependent ones (|u| ~ 1e16 seen on 4.3.5-C). The rank test is basic's:
            row j independent of the saturated rows (CGS2 residual against C_ref) and every task
            row still independent after it (`_gs` of the task against ref 1, in row order)."""
            x = Cm[j] if P is None else P_in @ Cm[j]
            r_s = _cgs2(x, Qs)
            n_s = jnp.linalg.norm(r_s)
            ok_s = n_s > tol.rank * C_ref[j]
            Qs_new = Qs.at[j].set(jnp.where(ok_s, r_s / jnp.where(ok_s, n_s, 1.0), 0.0))
            Qt_new, _, ok_t = _gs(_cgs2_rows(TP0, Qs_new), keep, T_ref, tol.rank)
            r = _cgs2(r_s, Qt)
            nr2 = r @ r
            ok = ok_s & ok_t & (nr2 > 0)
            chi = r / jnp.where(ok, nr2, 1.0)
            new = _Terms(terms.fixed + chi * (d_j - sigma_j), terms.task - chi * rho_j)
            return new, Qs_new, Qt_new, ok

        def alg42(rho, sigma, cand):
            """Task scaling factor (Alg. 4.2) and each row's own feasible scale range."""
            tiny = jnp.abs(rho) <= tol_row
            rho_s = jnp.where(tiny, 1.0, rho)
            # bounds widened by half the tolerance: a scaled solution lands inside the band the
            # violation test accepts, not on its edge (where rounding would re-trigger it)
            a, b = (lo - 0.5 * tol_lo - sigma) / rho_s, (hi + 0.5 * tol_hi - sigma) / rho_s
            s_lo, s_hi = jnp.minimum(a, b), jnp.maximum(a, b)
            inside = (sigma >= lo_t) & (sigma <= hi_t)
            s_lo = jnp.where(tiny, jnp.where(inside, -jnp.inf, jnp.inf), s_lo)
            s_hi = jnp.where(tiny, jnp.where(inside, jnp.inf, -jnp.inf), s_hi)
            s_lo = jnp.where(cand, s_lo, -jnp.inf)
            s_hi = jnp.where(cand, s_hi, jnp.inf)
            s_max, s_min = jnp.min(s_hi, initial=jnp.inf), jnp.max(s_lo, initial=-jnp.inf)
            feasible = ~((s_min > s_max) | (s_max < 0) | (s_min > 1))
            return jnp.where(feasible, jnp.clip(s_max, 0.0, 1.0), 0.0), feasible, s_lo, s_hi

        empty = jnp.zeros((L,), bool)
        if whitened:
            terms0, Ahp0, Csp0 = _Terms(Atp @ (-dk - Ak @ u_prev) + P_k @ urk, Atp @ bk), None, None
        else:
            terms0, _, Ahp0, Csp0 = scratch(empty, jnp.zeros((L,), dtype))
        sat0, satd0, side0 = empty, jnp.zeros((L,), dtype), jnp.zeros((L,), jnp.int32)
        Qs0 = jnp.zeros((L, n), dtype) if whitened else jnp.zeros((0,), dtype)
        Qt0 = TP0 if whitened else jnp.zeros((0,), dtype)  # W A P: orthonormal rows already (_level_reduce)
        if guess is not None:
            # Alg. 4.3 lines 3-4: start from a guessed saturation set (the previous solve's, or the
            # level above's) where it passes the rank test (the terms (4.31) formed for it at once;
            # whitened bases rebuilt for it); its active rows only
            w_sat = jnp.asarray(guess[0], bool) & active
            w_side = jnp.where(w_sat, jnp.sign(jnp.asarray(guess[1])).astype(jnp.int32), 0)
            w_sat = w_sat & (w_side != 0)
            w_d = jnp.where(w_side > 0, hi, lo)
            w_d = jnp.where(w_sat, w_d, 0.0)
            carried = (Qs0, Qt0) if whitened else ((Ahp0, Csp0) if method == "opt" else ())

            def guessed():
                w_terms, w_ok, w_Ahp, w_Csp = scratch(w_sat, w_d)
                return w_terms, w_ok, bases(w_sat) if whitened else ((w_Ahp, w_Csp) if method == "opt" else ())

            # an empty guess costs nothing (lax.cond: one branch alone, except under vmap)
            has_guess = jnp.any(w_sat)
            w_terms, w_ok, w_carried = jax.lax.cond(has_guess, guessed, lambda: (terms0, jnp.zeros((), bool), carried))
            use = w_ok & has_guess
            terms0 = _select(use, w_terms, terms0)
            if whitened:
                Qs0, Qt0 = _select(use, w_carried, carried)
            elif method == "opt":
                Ahp0, Csp0 = _select(use, w_carried, carried)
            sat0, satd0, side0 = _select(use, (w_sat, w_d, w_side), (sat0, satd0, side0))

        if L == 0:  # equalities only: (4.26) in one step
            out = _LevelOut(
                s=jnp.ones((), dtype),
                status=jnp.asarray(OK, jnp.int32),
                sat=empty,
                side=side0,
                it=jnp.zeros((), jnp.int32),
                cap_hit=jnp.zeros((), bool),
            )
            return u_prev + terms0.total(), P_k, enabled, out

        state = _LevelState(
            it=jnp.zeros((), jnp.int32),
            done=jnp.zeros((), bool),
            sat=sat0,
            sat_d=satd0,
            side=side0,
            terms=terms0,
            Qs=Qs0,
            Qt=Qt0,
            Ahp=Ahp0 if method == "opt" else jnp.zeros((0,), dtype),
            Csp=Csp0 if method == "opt" else jnp.zeros((0,), dtype),
            best_s=jnp.zeros((), dtype),
            have_best=jnp.zeros((), bool),
            best_terms=terms0,
            best_sat=sat0,
            best_side=side0,
            u_last=u_prev,
            sat_last=sat0,
            side_last=side0,
            cur_ok=jnp.zeros((), bool),
            use_best=jnp.zeros((), bool),
            cap_hit=jnp.zeros((), bool),
        )

        def add(st: _LevelState, terms, j, d_j, sigma, rho):
            """Saturate row j at d_j: the new terms, whether the rank test admits it, and the
            method's own carried factors (whitened bases for fast/fast_opt, pinvs for opt)."""
            sat_add = st.sat.at[j].set(True)
            if whitened:
                new_terms, Qs, Qt, ok = rank_one(terms, st.Qs, st.Qt, j, d_j, sigma[j], rho[j])
                return new_terms, ok, dict(Qs=Qs, Qt=Qt)
            new_terms, ok, Ahp, Csp = scratch(sat_add, st.sat_d.at[j].set(d_j))
            return new_terms, ok, (dict(Ahp=Ahp, Csp=Csp) if method == "opt" else {})

        def wrong_signed(st: _LevelState, mu_t):
            """(4.49): the saturated row whose multiplier has the most wrong sign, and whether it is
            beyond the tolerance. μ = −μ̃ at a lower bound, +μ̃ at an upper one."""
            wrong = jnp.where(st.sat, jnp.where(st.side < 0, mu_t, -mu_t), -jnp.inf)
            mu_tol = tol.mu * (1.0 + jnp.max(jnp.where(st.sat, jnp.abs(mu_t), 0.0), initial=0.0))
            j_rm = jnp.argmax(wrong)
            return j_rm, wrong[j_rm] > mu_tol

        def opt_removal(st: _LevelState, u_k, admissible):
            """Opt-eSNS (Alg. 4.3): at an admissible point, the multipliers (4.47) of the saturated
            rows from the carried pinvs; returns (remove, j_rm, the terms and factors without it)."""
            grad = H @ (u_k - urk)
            proj = grad - Tk.T @ (st.Ahp.T @ grad)  # (I − Â†A)ᵀ H (u − u_r)
            j_rm, beyond = wrong_signed(st, -(st.Csp.T @ proj))
            sat_rm = st.sat.at[j_rm].set(False)
            rm_terms, _, Ahp_rm, Csp_rm = scratch(sat_rm, st.sat_d)
            return admissible & beyond, j_rm, rm_terms, dict(Ahp=Ahp_rm, Csp=Csp_rm)

        def fast_opt_removal(st: _LevelState, u_k, admissible, next_terms, factors):
            """Fast-Opt: Opt-eSNS's check (4.47)/(4.49) on Fast-eSNS's whitened iteration (H = I
            there): the pinvs it needs are formed only at an admissible point with a saturated row
            (lax.cond), and a removal rebuilds the CGS2 bases of the rows left."""
            check = admissible & jnp.any(st.sat)

            def multipliers():
                _, _, Ahp, Csp = scratch(st.sat, st.sat_d)
                grad = u_k - urk
                return -(Csp.T @ (grad - Tk.T @ (Ahp.T @ grad)))

            mu_t = jax.lax.cond(check, multipliers, lambda: jnp.zeros((L,), dtype))
            j_rm, beyond = wrong_signed(st, mu_t)
            remove = check & beyond
            sat_rm = st.sat.at[j_rm].set(False)

            def rebuilt():
                return (scratch(sat_rm, st.sat_d)[0], *bases(sat_rm))

            rm_terms, Qs_rm, Qt_rm = jax.lax.cond(remove, rebuilt, lambda: (next_terms, factors["Qs"], factors["Qt"]))
            return remove, j_rm, rm_terms, dict(Qs=Qs_rm, Qt=Qt_rm)

        def body(st: _LevelState) -> _LevelState:
            terms = st.terms
            u_fixed = u_prev + terms.fixed
            u_k = u_fixed + terms.task
            rho = Cm @ terms.task
            sigma = Cm @ u_fixed
            phi = sigma + rho
            cand = active & ~st.sat
            v_lo = cand & (phi < lo_t)
            v_hi = cand & (phi > hi_t)
            viol = v_lo | v_hi
            any_v = jnp.any(viol)
            scale, feasible, s_lo, s_hi = alg42(rho, sigma, cand)
            better = any_v & feasible & ((scale > st.best_s) | ~st.have_best)

            # most critical: argmin s̄ of Alg. 4.2 over the violated rows; rows that no scale can
            # move (s̄ = −∞) first, the largest violation among them first
            amount = jnp.where(v_lo, (lo_t - phi) / (1.0 + fin(lo)), (phi - hi_t) / (1.0 + fin(hi)))
            key = jnp.where(s_hi == -jnp.inf, -1e30 * (1.0 + amount), s_hi)
            # s̄ = +∞ (a one-sided row violated at its finite side, which only s > 1 would fix): last,
            # but always below the +∞ that marks rows that are not violated
            key = jnp.where(key == jnp.inf, 1e30 / (1.0 + amount), key)
            j = jnp.argmin(jnp.where(viol, key, jnp.inf))
            at_lo = v_lo[j]
            d_j = jnp.where(at_lo, lo[j], hi[j])
            side_j = jnp.where(at_lo, -1, 1).astype(jnp.int32)

            add_terms, ok, add_factors = add(st, terms, j, d_j, sigma, rho)
            commit_add = any_v & ok
            finish_scaled = any_v & ~ok
            finish_ok = ~any_v
            next_terms = _select(commit_add, add_terms, terms)
            next_sat = jnp.where(commit_add, st.sat.at[j].set(True), st.sat)
            next_satd = jnp.where(commit_add, st.sat_d.at[j].set(d_j), st.sat_d)
            next_side = jnp.where(commit_add, st.side.at[j].set(side_j), st.side)
            factors = {name: jnp.where(commit_add, x, getattr(st, name)) for name, x in add_factors.items()}

            if method in ("opt", "fast_opt"):
                if method == "opt":
                    remove, j_rm, rm_terms, rm_factors = opt_removal(st, u_k, finish_ok)
                else:
                    remove, j_rm, rm_terms, rm_factors = fast_opt_removal(st, u_k, finish_ok, next_terms, factors)
                next_terms = _select(remove, rm_terms, next_terms)
                next_sat = jnp.where(remove, st.sat.at[j_rm].set(False), next_sat)
                next_side = jnp.where(remove, st.side.at[j_rm].set(0), next_side)
                factors = {name: jnp.where(remove, x, factors[name]) for name, x in rm_factors.items()}
                finish_ok = finish_ok & ~remove

            it = st.it + 1
            finished = finish_ok | finish_scaled
            at_cap = ~finished & (it >= cap)
            # at the cap: keep an admissible current solution, else the best scaled one, else drop
            cur_ok = finish_ok | (at_cap & ~any_v)
            have_best = st.have_best | better
            return st._replace(
                it=it,
                done=finished | at_cap,
                sat=next_sat,
                sat_d=next_satd,
                side=next_side,
                terms=next_terms,
                best_s=jnp.where(better, scale, st.best_s),
                have_best=have_best,
                best_terms=_select(better, terms, st.best_terms),
                best_sat=jnp.where(better, st.sat, st.best_sat),
                best_side=jnp.where(better, st.side, st.best_side),
                u_last=u_k,
                sat_last=st.sat,
                side_last=st.side,
                cur_ok=cur_ok,
                use_best=~cur_ok & (finish_scaled | at_cap) & have_best,
                cap_hit=at_cap,
                **factors,
            )

        st = jax.lax.while_loop(lambda s: ~s.done, body, state)
        cur_ok, use_best, best_s = st.cur_ok, st.use_best, st.best_s
        out = _LevelOut(
            s=jnp.where(cur_ok, 1.0, jnp.where(use_best, best_s, 0.0)).astype(dtype),
            status=jnp.where(cur_ok, OK, jnp.where(use_best, jnp.where(best_s < 1, SCALED, OK), INFEASIBLE)).astype(
                jnp.int32
            ),
            sat=jnp.where(cur_ok, st.sat_last, use_best & st.best_sat),
            side=jnp.where(cur_ok, st.side_last, jnp.where(use_best, st.best_side, 0)).astype(jnp.int32),
            it=st.it,
            cap_hit=st.cap_hit,
        )
        dropped = ~cur_ok & ~use_best
        u_k = jnp.where(cur_ok, st.u_last, jnp.where(use_best, u_prev + st.best_terms.total(best_s), u_prev))
        P_next = jnp.where(dropped, P_in, P_k)
        enabled = jnp.where(dropped & (jnp.asarray(row_level) == k), False, enabled)
        return u_k, P_next, enabled, out

    u = jnp.zeros((n,), dtype)
    P = None
    enabled = jnp.ones((L,), bool)
    outs = []

    def rerun_if_infeasible(k, u, P, enabled, first, **kw):
        """Run level k again with `kw` where `first` (its result) ended INFEASIBLE; lax.cond skips
        the pass otherwise (under vmap both branches run). Returns (tried, second result)."""
        tried = first[3].status == INFEASIBLE
        return tried, jax.lax.cond(tried, lambda: run_level(k, u, P, enabled, **kw), lambda: first)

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
        if levels[k].A.shape[0] and l_sizes[k]:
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

    if whitened and not ident:
        u = LinvT @ u
    outs = jax.tree.map(lambda *xs: jnp.stack(xs), *outs)  # one _LevelOut, levels stacked
    # a level met (OK or SCALED) whose own equalities contradict each other is INCONSISTENT
    incons = jnp.stack(
        [_inconsistent(A[k], outs.s[k] * bp[k] - bpp[k], eq_on[k], tol.rank, tol.consistent) for k in range(N)]
    )
    incons = incons & ((outs.status == OK) | (outs.status == SCALED))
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
) -> Solution:
    """Solve the prioritised problem (4.22)-(4.23) with eSNS.

    method: "basic" (Alg. 4.1 + 4.2), "fast" (QR/rank-one Fast-eSNS, same result to rounding) or
    "opt" (Opt-eSNS, Alg. 4.3, optimal when no scaling occurs; accepts `warm=` from a previous
    solution's `.warm`, of a problem of the same shape); "fast_opt" (Opt-eSNS's multiplier check on
    Fast-eSNS's whitened iteration: Opt's answer, also with `warm=`). max_iter:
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
    if backend == "pallas":
        from . import kernel

        sol = kernel.solve(
            problem, warm, method=method, max_iter=max_iter, reduce=reduce, pass_saturation=pass_saturation
        )
    elif nb == 0:
        sol = _solve(problem, warm, method=method, max_iter=max_iter, reduce=reduce, pass_saturation=pass_saturation)
    elif _chunked(problem):
        sol = _solve_in_chunks(problem, warm, method, max_iter, reduce, pass_saturation)
    else:
        sol = _batched(nb, method, max_iter, warm is not None, reduce, pass_saturation)(problem, warm)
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


def _solve_in_chunks(problem, warm, method, max_iter, reduce, pass_saturation):
    shape = problem.batch_shape
    size = int(np.prod(shape))
    nchunks = -(-size // CPU_CHUNK)
    pad = nchunks * CPU_CHUNK - size

    def prepare(x):
        x = jnp.reshape(x, (size,) + x.shape[len(shape) :])
        return jnp.concatenate([x, jnp.repeat(x[-1:], pad, axis=0)]) if pad else x

    flat_p = jax.tree.map(prepare, problem)
    flat_w = None if warm is None else jax.tree.map(prepare, warm)
    run = _batched(1, method, max_iter, warm is not None, reduce, pass_saturation)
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


@functools.lru_cache(maxsize=None)
def _batched(nb, method, max_iter, has_warm, reduce, pass_saturation):
    fn = lambda p, w: _solve(  # noqa: E731
        p, w, method=method, max_iter=max_iter, reduce=reduce, pass_saturation=pass_saturation
    )
    for _ in range(nb):
        fn = jax.vmap(fn, in_axes=(0, 0 if has_warm else None))
    return jax.jit(fn)
