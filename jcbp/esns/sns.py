"""Flacco's Saturation in the Null Space (SNS) as a special case of eSNS (thesis Sec. 4.3.4).

Setting H = I, u_r = 0 and the joint box as the only inequality, at top priority (so that
C_{1→k} = I at every level), turns Alg. 4.1 into the multi-task SNS of Flacco, De Luca and Khatib
(2015): joint velocity (or acceleration) limits saturated one by one, task scaling when the
redundant DoFs are exhausted.
"""

from __future__ import annotations

import numpy as np

from .._check import real_array
from .problem import Level, Problem


def sns_problem(tasks, lower, upper, drifts=None) -> Problem:
    """Problem for SNS: tasks = [(J_k (m_k, n), xdot_k (m_k,)), ...] highest priority first,
    lower/upper (n,) the joint box (e.g. joint velocity bounds). drifts: optional per-task b''
    (e.g. J̇q̇ at acceleration level). The box is the inequality part of the first level."""
    if isinstance(tasks, (str, bytes, dict, set)) or not hasattr(tasks, "__iter__"):
        raise TypeError(f"sns_problem: tasks must be a list of (J, xdot) pairs, got {type(tasks).__name__}")
    tasks = list(tasks)
    if not tasks:
        raise ValueError("sns_problem needs at least one task: tasks is empty")
    for k, t in enumerate(tasks):
        if not (isinstance(t, (tuple, list)) and len(t) == 2):
            raise TypeError(f"sns_problem: tasks[{k}] must be a pair (J (m, n), xdot (m,)), got {type(t).__name__}")
    Js = [real_array(f"tasks[{k}]'s J", J) for k, (J, _) in enumerate(tasks)]
    xds = [real_array(f"tasks[{k}]'s xdot", xd) for k, (_, xd) in enumerate(tasks)]
    if Js[0].ndim != 2:
        raise ValueError(f"sns_problem: tasks[0]'s J has shape {Js[0].shape}, expected (m, n)")
    n = Js[0].shape[-1]
    box = []
    for name, x in (("lower", lower), ("upper", upper)):
        x = real_array(name, x)
        if x.shape not in ((), (n,)):
            raise ValueError(f"sns_problem: {name} has shape {x.shape}, expected () or ({n},) (n from tasks[0]'s J)")
        box.append(np.broadcast_to(x, (n,)))
    lower, upper = box
    if drifts is not None and (isinstance(drifts, (str, bytes, dict, set)) or not hasattr(drifts, "__iter__")):
        raise TypeError(
            f"sns_problem: drifts must be a list with one b'' (or None) per task, got {type(drifts).__name__}"
        )
    drifts = [None] * len(tasks) if drifts is None else list(drifts)
    if len(drifts) != len(tasks):
        raise ValueError(
            f"sns_problem: drifts has {len(drifts)} entries for {len(tasks)} tasks; give one per task (None for none)"
        )
    levels = []
    for k, (J, xd, dr) in enumerate(zip(Js, xds, drifts)):
        box = dict(C=np.eye(n), lower=lower, upper=upper) if k == 0 else {}
        levels.append(Level(A=J, b=xd, drift=None if dr is None else real_array(f"drifts[{k}]", dr), **box))
    return Problem(levels=tuple(levels), u_ref=np.zeros(n))  # H = I: metric omitted
