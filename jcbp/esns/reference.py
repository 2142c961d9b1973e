"""QP route for the prioritised problem: per-level QPs (4.38) and (4.46) through qpsolvers.

Test/bench extra only (`pip install jcbp[test]`): used as the independent reference of the eSNS
solvers and as the peer in the benchmarks (Tab. 4.4 comparison). NumPy in, NumPy out, one
problem at a time (no batch dimensions).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

try:
    import qpsolvers
except ImportError as err:  # pragma: no cover - exercised only without the extra
    raise ImportError("jcbp.esns.reference needs qpsolvers: pip install 'jcbp[test]'") from err

from .problem import Problem


@dataclass
class LevelData:
    A: np.ndarray
    b: np.ndarray
    drift: np.ndarray
    C: np.ndarray
    lower: np.ndarray
    upper: np.ndarray


def level_data(problem: Problem):
    """The active rows of every level as NumPy arrays (masked rows removed)."""
    if problem.batch_shape:
        raise ValueError("the QP reference solves one problem at a time (no batch dimensions)")
    out = []
    for lvl in problem.levels:
        e = np.asarray(lvl.eq_mask, bool)
        i = np.asarray(lvl.iq_mask, bool)
        out.append(
            LevelData(
                np.asarray(lvl.A, float)[e],
                np.asarray(lvl.b, float)[e],
                np.asarray(lvl.drift, float)[e],
                np.asarray(lvl.C, float)[i],
                np.asarray(lvl.lower, float)[i],
                np.asarray(lvl.upper, float)[i],
            )
        )
    return out


def _last_active(data):
    act = [k for k, d in enumerate(data) if len(d.b) or len(d.lower)]
    return act[-1] if act else len(data) - 1


def _inequalities(data, upto, enabled):
    C = [d.C for k, d in enumerate(data[: upto + 1]) if enabled[k]]
    lo = [d.lower for k, d in enumerate(data[: upto + 1]) if enabled[k]]
    hi = [d.upper for k, d in enumerate(data[: upto + 1]) if enabled[k]]
    n = data[0].A.shape[1]
    C = np.concatenate(C) if C else np.zeros((0, n))
    lo = np.concatenate(lo) if lo else np.zeros(0)
    hi = np.concatenate(hi) if hi else np.zeros(0)
    up, dn = np.isfinite(hi), np.isfinite(lo)
    return np.concatenate([C[up], -C[dn]]), np.concatenate([hi[up], -lo[dn]])


def level_qp(problem: Problem, k: int, prev_scales, *, scale=None, big_m=None, enabled=None, solver="quadprog"):
    """Solve the QP of level k (0-based). prev_scales: s_1..s_{k-1} of the levels above.

    scale given: (4.46), the task scale fixed; returns (u, scale). big_m given: (4.38), s_k a
    variable in [0, 1] with the penalty ½M(1 − s_k)²; returns (u, s_k). enabled: per-level flags,
    dropped levels contribute neither equalities nor inequalities. Returns (None, None) when the
    QP solver reports infeasibility.
    """
    if (scale is None) == (big_m is None):
        raise ValueError("give exactly one of scale= (4.46) or big_m= (4.38)")
    data = level_data(problem)
    n = problem.n
    enabled = [True] * len(data) if enabled is None else list(enabled)
    H = np.array(problem.metric, dtype=float)  # a copy: quadprog rejects read-only buffers (views of jax arrays)
    u_rk = np.asarray(problem.u_ref, float) if k == _last_active(data) else np.zeros(n)
    eqA, eqb = [], []
    for i in range(k):
        if enabled[i] and len(data[i].b):
            eqA.append(data[i].A)
            eqb.append(prev_scales[i] * data[i].b - data[i].drift)
    G, h = _inequalities(data, k, enabled)
    d = data[k]
    if scale is not None:
        if len(d.b):
            eqA.append(d.A)
            eqb.append(scale * d.b - d.drift)
        Aeq = np.concatenate(eqA) if eqA else None
        beq = np.concatenate(eqb) if eqb else None
        u = qpsolvers.solve_qp(H, -H @ u_rk, G if len(h) else None, h if len(h) else None, Aeq, beq, solver=solver)
        return (None, None) if u is None else (u, scale)
    # (4.38): ξ = [u; s]
    Theta = np.zeros((n + 1, n + 1))
    Theta[:n, :n] = H
    Theta[n, n] = big_m
    q = np.concatenate([-H @ u_rk, [-big_m]])
    rows = [np.hstack([a, np.zeros((a.shape[0], 1))]) for a in eqA]
    rhs = list(eqb)
    if len(d.b):
        rows.append(np.hstack([d.A, -d.b[:, None]]))
        rhs.append(-d.drift)
    Aeq = np.concatenate(rows) if rows else None
    beq = np.concatenate(rhs) if rhs else None
    Gx = np.hstack([G, np.zeros((G.shape[0], 1))]) if len(h) else np.zeros((0, n + 1))
    s_row = np.zeros((2, n + 1))
    s_row[0, n], s_row[1, n] = 1.0, -1.0  # 0 ≤ s ≤ 1 (s = 1 for a level without equality rows)
    s_rhs = np.array([1.0, 0.0 if len(d.b) else -1.0])
    Gx, hx = np.concatenate([Gx, s_row]), np.concatenate([h, s_rhs])
    xi = qpsolvers.solve_qp(Theta, q, Gx, hx, Aeq, beq, solver=solver)
    return (None, None) if xi is None else (xi[:n], float(np.clip(xi[n], 0.0, 1.0)))


def solve_hierarchy(problem: Problem, *, big_m=1e6, solver="quadprog"):
    """The QP route: (4.38) level by level in priority order. Returns (u, scales, feasible flags).
    A level whose QP is infeasible is dropped, as eSNS drops it (scale 0)."""
    data = level_data(problem)
    N = len(data)
    scales, enabled = [0.0] * N, [True] * N
    u = np.zeros(problem.n)
    for k in range(N):
        uk, sk = level_qp(problem, k, scales, big_m=big_m, enabled=enabled, solver=solver)
        if uk is None:
            enabled[k] = False
            continue
        u, scales[k] = uk, sk
    return u, np.asarray(scales), np.asarray(enabled)
