"""Selecting approach targets: rank the valid ones, count near-identical configurations once, and
the KSMG retry policy (when planning to a target fails, take the next)."""

from __future__ import annotations

import numpy as np

CRITERIA = ("distance", "margin", "manipulability", "error")


def _score(result, criterion):
    """Lower is better."""
    if callable(criterion):
        return np.asarray(criterion(result), dtype=np.float64)
    if criterion == "distance":
        return np.asarray(result.distance)
    if criterion == "margin":
        return -np.asarray(result.limit_margin)
    if criterion == "manipulability":
        return -np.asarray(result.manipulability)
    if criterion == "error":
        return np.asarray(result.error)
    raise ValueError(f"criterion must be one of {CRITERIA} or a function result → scores, got {criterion!r}")


def select(result, criterion="distance", tol: float = 1e-2, k: int | None = None):
    """Indices (into the flattened starts) of the valid targets, best first by `criterion`
    ("distance" to the current configuration, "margin" to the joint limits, "manipulability",
    "error", or a function result → scores, lower better), with configurations closer than `tol`
    (max-norm, rad|m) to a better one dropped; at most k."""
    if not (np.isfinite(tol) and tol >= 0):
        raise ValueError(f"tol must be finite and ≥ 0, got {tol}")
    q = np.asarray(result.q).reshape(-1, np.shape(result.q)[-1])
    valid = np.asarray(result.valid).reshape(-1)
    score = _score(result, criterion).reshape(-1)
    if score.shape != valid.shape:
        raise ValueError(f"criterion gave {score.shape} scores for {valid.shape} starts")
    cand = np.flatnonzero(valid & np.isfinite(score))
    cand = cand[np.argsort(score[cand], kind="stable")]
    kept: list[int] = []
    for i in cand:
        if kept and np.min(np.max(np.abs(q[kept] - q[i]), axis=1)) <= tol:
            continue
        kept.append(int(i))
        if k is not None and len(kept) >= k:
            break
    return np.asarray(kept, dtype=int)


def targets(result, criterion="distance", tol: float = 1e-2, k: int | None = None) -> np.ndarray:
    """The selected target configurations (K, dof), best first (see `select`)."""
    q = np.asarray(result.q).reshape(-1, np.shape(result.q)[-1])
    return q[select(result, criterion, tol, k)]


def first_plannable(q_current, candidates, plan):
    """KSMG retry policy: try the targets in order; `plan(q_current, target)` returns a path or
    None. Returns (index, target, path) of the first that plans, or None when none does."""
    for i, target in enumerate(np.asarray(candidates)):
        path = plan(q_current, target)
        if path is not None:
            return i, target, path
    return None
