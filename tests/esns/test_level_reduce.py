"""The level start without LAPACK (`linalg._level_reduce`, reduce="gs"): the pseudo-inverse, the
row reduction W and the kept rows of D X, checked against NumPy's SVD pseudo-inverse on full-rank,
rank-deficient, wide and tall matrices, with masked rows."""

import jax
import numpy as np
import pytest

from jcbp.esns import linalg


def _cases():
    rng = np.random.default_rng(7)
    out = []
    for r, n, rank in [(3, 7, 3), (6, 7, 6), (6, 7, 4), (5, 5, 2), (9, 4, 4), (9, 4, 2), (4, 9, 1), (1, 3, 1)]:
        X = rng.standard_normal((r, rank)) @ rng.standard_normal((rank, n))
        D = 1.0 / np.linalg.norm(X, axis=1)
        out.append((f"{r}x{n}-rank{rank}", X, D))
    X = rng.standard_normal((5, 6))
    X[2] = 0.0  # a zero row
    D = np.where(np.arange(5) == 2, 0.0, 1.0 / np.maximum(np.linalg.norm(X, axis=1), 1e-300))
    D[4] = 0.0  # a masked row
    out.append(("masked", X, D))
    return out


@pytest.mark.parametrize("name,X,D", _cases(), ids=[c[0] for c in _cases()])
def test_gs_level_start_is_the_pseudo_inverse(name, X, D):
    run = jax.jit(lambda X, D: linalg._level_reduce(X, D, 1e-8, "gs"))
    Xp, W, kept = map(np.asarray, run(X, D))
    DX = D[:, None] * X
    ref = np.linalg.pinv(DX, rcond=1e-10) * D[None, :]
    np.testing.assert_allclose(Xp, ref, atol=1e-9 * (1 + np.abs(ref).max()))
    assert kept.sum() == np.linalg.matrix_rank(DX, tol=1e-8)
    # W maps the rows onto orthonormal rows spanning the row space (zero rows where not kept)
    Q = W @ X
    np.testing.assert_allclose(Q @ Q.T, np.diag(kept.astype(float)), atol=1e-10)
    P_gs = np.eye(X.shape[1]) - Xp @ X
    P_ref = np.eye(X.shape[1]) - np.linalg.pinv(DX, rcond=1e-10) @ DX
    np.testing.assert_allclose(P_gs, P_ref, atol=1e-10)
    # the SVD reference path gives the same pseudo-inverse
    Xs, _, _ = map(np.asarray, jax.jit(lambda X, D: linalg._level_reduce(X, D, 1e-8, "svd"))(X, D))
    np.testing.assert_allclose(Xp, Xs, atol=1e-9 * (1 + np.abs(ref).max()))


def test_gs_level_start_calls_no_lapack():
    """The batched level start lowers to plain array ops: no custom call (LAPACK/cuSOLVER)."""
    X = np.random.default_rng(0).standard_normal((64, 6, 7))
    D = np.ones((64, 6))
    hlo = jax.jit(jax.vmap(lambda X, D: linalg._level_reduce(X, D, 1e-8, "gs"))).lower(X, D).as_text()
    assert "custom_call" not in hlo
    hlo_svd = jax.jit(jax.vmap(lambda X, D: linalg._level_reduce(X, D, 1e-8, "svd"))).lower(X, D).as_text()
    assert "custom_call" in hlo_svd  # the check itself can fail
