"""Flacco, Khatib and De Luca's single-task SNS (ICRA 2012, Alg. 1-2), transcribed in NumPy from
the paper's algorithm as an independent oracle for `esns.sns_problem`.

q̇ = q̇_N + (J W)^# (s ẋ − J q̇_N): W selects the joints that are not saturated, q̇_N holds the
saturated joints at their limits; the most critical joint is saturated each iteration and the
task is scaled once the redundancy is used up.
"""

import numpy as np


def scaling_factor(a, b, lo, hi, violated):
    with np.errstate(divide="ignore", invalid="ignore"):
        s_lo = np.where(a != 0, (lo - b) / a, -np.inf)
        s_hi = np.where(a != 0, (hi - b) / a, np.inf)
    swap = s_lo > s_hi
    s_lo, s_hi = np.where(swap, s_hi, s_lo), np.where(swap, s_lo, s_hi)
    s_max, s_min = s_hi.min(), s_lo.max()
    # Alg. 2 takes argmin over all joints; a joint that is not violated can win it (then line 16 of
    # Alg. 1 has no limit to saturate it at and the loop never ends), so the oracle, like jcbp,
    # restricts the choice to the violated joints.
    j = int(np.argmin(np.where(violated, s_hi, np.inf)))
    if s_min > s_max or s_max < 0 or s_min > 1:
        return 0.0, j
    return min(s_max, 1.0), j


def sns(J, xd, lo, hi, eps=1e-10):
    m, n = J.shape
    W, qN = np.eye(n), np.zeros(n)
    s, s_best, W_best, qN_best = 1.0, 0.0, np.eye(n), np.zeros(n)
    for _ in range(n + 1):
        pinv = np.linalg.pinv(J @ W)
        qd = qN + pinv @ (s * xd - J @ qN)
        violated = (qd < lo - eps) | (qd > hi + eps)
        if not np.any(violated):
            return qd, s
        # saturated joints do not move with s: a_j is 0 in exact arithmetic, ~1e-17 from pinv, and
        # (bound − b_j)/a_j of such a joint would then be a spurious O(1) scale
        a = np.where(np.diag(W) == 0.0, 0.0, pinv @ xd)
        b = qd - a
        task_scale, j = scaling_factor(a, b, lo, hi, violated)
        if task_scale > s_best:
            s_best, W_best, qN_best = task_scale, W.copy(), qN.copy()
        W[j, j] = 0.0
        qN[j] = hi[j] if qd[j] > hi[j] else lo[j]
        if np.linalg.matrix_rank(J @ W) < m:
            s, W, qN = s_best, W_best, qN_best
            return qN + np.linalg.pinv(J @ W) @ (s * xd - J @ qN), s
    raise RuntimeError("SNS did not terminate")
