"""Flacco's Saturation in the Null Space (SNS) as a special case of eSNS (thesis Sec. 4.3.4).

Setting H = I, u_r = 0 and the joint box as the only inequality, at top priority (so that
C_{1→k} = I at every level), turns Alg. 4.1 into the multi-task SNS of Flacco, De Luca and Khatib
(2015): joint velocity (or acceleration) limits saturated one by one, task scaling when the
redundant DoFs are exhausted.
"""

from __future__ import annotations

import numpy as np

from .problem import Level, Problem


def sns_problem(tasks, lower, upper, drifts=None) -> Problem:
    """Problem for SNS: tasks = [(J_k (m_k, n), xdot_k (m_k,)), ...] highest priority first,
    lower/upper (n,) the joint box (e.g. joint velocity bounds). drifts: optional per-task b''
    (e.g. J̇q̇ at acceleration level). The box is the inequality part of the first level."""
    tasks = list(tasks)
    if not tasks:
        raise ValueError("sns_problem needs at least one task")
    n = int(np.shape(tasks[0][0])[-1])
    lower = np.broadcast_to(np.asarray(lower, dtype=float), (n,))
    upper = np.broadcast_to(np.asarray(upper, dtype=float), (n,))
    drifts = [None] * len(tasks) if drifts is None else list(drifts)
    if len(drifts) != len(tasks):
        raise ValueError(
            f"sns_problem: drifts has {len(drifts)} entries for {len(tasks)} tasks; give one per task (None for none)"
        )
    for k, t in enumerate(tasks):
        if not (isinstance(t, (tuple, list)) and len(t) == 2):
            raise TypeError(f"sns_problem: tasks[{k}] must be a pair (J (m, n), xdot (m,)), got {type(t).__name__}")
    levels = []
    for k, ((J, xd), dr) in enumerate(zip(tasks, drifts)):
        box = dict(C=np.eye(n), lower=lower, upper=upper) if k == 0 else {}
        levels.append(Level(A=np.asarray(J, float), b=np.asarray(xd, float), drift=dr, **box))
    return Problem(levels=tuple(levels), u_ref=np.zeros(n))  # H = I: metric omitted
