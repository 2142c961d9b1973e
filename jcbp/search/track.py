"""Tracking a path of poses: `track_ik` solves a sequence of targets, each warm-started from the
previous answer, in one compiled `lax.scan` — what retargeting and teleoperation need.

Each sample runs the damped SNS iterations of `search.ik` (the one place of their equations) from
the previous answer, with the joint box of that sample

    lo_k = max(q_min, q_{k−1} − q̇_max·dt),   hi_k = min(q_max, q_{k−1} + q̇_max·dt)

as its only inequality rows: the position limits and the joint-velocity bounds between two
samples are hard (every iterate is clipped into the box), so no answer leaves the limits and no
two consecutive answers differ by more than q̇_max·dt. A sample stops at tol_pos / tol_rot or
after `iters` iterations. The XLA path only (no Pallas kernel): one path is one sequential scan.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .. import kin
from .ik import (
    IK,
    IKOptions,
    IKResult,
    _converged,
    _cost,
    _errors,
    _fingerprint,
    _quat_rows_to_mat,
    _residual,
    _run_iterations,
    _State,
    _status,
)


def track_ik(
    robot: kin.Robot,
    frame: str,
    pos,
    quat,
    q0,
    *,
    dt: float,
    qd_max=None,
    iters: int = 32,
    dtype=None,
    **options,
) -> IKResult:
    """Solve the targets pos (N, 3) [m], quat (N, 4) (η, εx, εy, εz) in order from q0 (dof,), each
    from the previous answer, the samples dt [s] apart, with |q_k − q_{k−1}| ≤ qd_max·dt per joint
    (default the robot's q̇_max; an unlimited joint is bounded by its position limits only).
    Returns an `IKResult` over the N samples (status LIMIT_BLOCKED where a position or velocity
    bound stopped the task). Options: the `IKOptions` fields that shape one iteration (tol_pos,
    tol_rot, rot_weight, lam0, …)."""
    pos = np.atleast_2d(np.asarray(pos, np.float64))
    quat = np.atleast_2d(np.asarray(quat, np.float64))
    N = pos.shape[0]
    if pos.ndim != 2 or pos.shape[1] != 3 or N == 0:
        raise ValueError(f"pos must have shape (N, 3) with N ≥ 1, got {pos.shape}")
    if quat.shape != (N, 4):
        raise ValueError(f"quat must have shape ({N}, 4) matching pos, got {quat.shape}")
    if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(quat))):
        raise ValueError("pos and quat must be finite")
    nrm = np.linalg.norm(quat, axis=1)
    if np.any(np.abs(nrm - 1.0) > 1e-3):
        raise ValueError("every quat must be a unit quaternion (η, εx, εy, εz), |‖quat‖ − 1| ≤ 1e-3")
    q0 = np.asarray(q0, np.float64)
    if q0.shape != (robot.dof,) or not np.all(np.isfinite(q0)):
        raise ValueError(f"q0 must be a finite configuration ({robot.dof},), got shape {q0.shape}")
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be finite and > 0, got {dt!r}")
    if not (isinstance(iters, (int, np.integer)) and 1 <= iters <= 10_000):
        raise ValueError(f"iters must be an integer in [1, 10000], got {iters!r}")
    qd = np.asarray(robot.qd_max if qd_max is None else qd_max, np.float64)
    if qd.shape not in ((), (robot.dof,)) or np.any(~(qd > 0)):
        raise ValueError(f"qd_max must be > 0, a scalar or ({robot.dof},), got {qd_max!r}")
    dtype = jnp.dtype(dtype or jnp.result_type(float))
    ik, run = _compiled(robot, frame, IKOptions(**options, starts=1, keep=1, backend="xla"), int(iters))
    lo, hi = ik.box
    if np.any(q0 < lo) or np.any(q0 > hi):
        raise ValueError("q0 must be inside the joint limits")
    step = np.broadcast_to(qd * dt, (robot.dof,))
    return run(
        jnp.asarray(pos, dtype),
        jnp.asarray(quat / nrm[:, None], dtype),
        jnp.asarray(q0, dtype),
        jnp.asarray(np.where(np.isfinite(step), step, np.inf), dtype),
    )


_RUNS: dict = {}  # (robot fingerprint, frame, options, iters) → (IK, compiled path solve), as solve_ik's cache


def _compiled(robot, frame, opts, iters: int):
    key = (_fingerprint(robot), frame, opts, iters)
    hit = _RUNS.get(key)
    if hit is None:
        ik = IK(robot, frame, opts)
        hit = _RUNS[key] = (ik, jax.jit(lambda pos, quat, q0, step: _track(ik, iters, pos, quat, q0, step)))
    return hit


def _track(ik: IK, iters: int, pos, quat, q0, step):
    dt = q0.dtype
    base = ik._spec(dt)
    lo_l, hi_l = jnp.asarray(base.lo, dt), jnp.asarray(base.hi, dt)
    R_all = jnp.moveaxis(_quat_rows_to_mat(quat.T), -1, 0)  # (N, 3, 3)

    def sample(q_prev, xs):
        p_d, R_d = xs
        lo = jnp.maximum(lo_l, q_prev - step)
        hi = jnp.minimum(hi_l, q_prev + step)
        spec = base._replace(lo=tuple(lo), hi=tuple(hi))
        tgt = ([p_d[i][None] for i in range(3)], [[R_d[i, j][None] for j in range(3)] for i in range(3)])
        q = [jnp.clip(q_prev[j], lo[j], hi[j])[None] for j in range(q_prev.shape[0])]
        e, _ = _residual(spec, q, tgt)
        st = _State(
            q=q,
            cost=_cost(spec, e),
            lam=jnp.full((1,), spec.options.lam0, dt),
            done=jnp.where(_converged(spec, e), 1.0, 0.0).astype(dt),
            it=jnp.zeros((1,), dt),
        )
        st = _run_iterations(spec, st, tgt, iters)
        e, _ = _residual(spec, st.q, tgt)
        conv = _converged(spec, e)[0]
        q_new = jnp.stack([x[0] for x in st.q])
        pe, rot = (x[0] for x in _errors(e))
        status = _status(conv, False, q_new, lo, hi)  # the box of this sample: position and velocity bounds
        out = (q_new, pe, rot, conv, st.it[0].astype(jnp.int32), status)
        return q_new, out

    _, (q, pe, rot, conv, it, status) = jax.lax.scan(sample, q0, (pos, R_all))
    return IKResult(
        q=q,
        pos_error=pe,
        rot_error=rot,
        converged=conv,
        iterations=it,
        start_converged=conv.astype(dt),
        status=status,
    )
