"""Linear algebra of the eSNS levels in plain array ops (no LAPACK call unless reduce="svd").

Rank-revealing Gram-Schmidt (CGS2) and the pseudo-inverses built on it, the level start
`_level_reduce` (the pseudo-inverse, rank and projector of A_k P_{k-1}), the exact power-of-two
row equilibration and the consistency test of a level's equalities. Used by `esns.level` (the
level machinery) and `esns.solver`; none of it knows which eSNS method runs.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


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
