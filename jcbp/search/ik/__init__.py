"""Inverse kinematics for one or many pose targets in one call: `solve_ik` (and `IK`, its compiled,
reusable form).

Method — a damped, step-accepting specialisation of the eSNS CLIK to one pose task under the joint
box (thesis 4.3.4 with the joint position limits as the only inequality rows):

* task: e = [p − p_d; log(R R_dᵀ)] (position [m], rotation vector [rad], world frame) with the
  geometric Jacobian J (rows [v; ω]); weighted by W = diag(1, 1, 1, w, w, w), w = `rot_weight` [m/rad];
* step: the Levenberg–Marquardt (damped least-squares) solution of min ‖W(J Δq + e)‖² + λ‖Δq‖²,
  Δq = Jᵀ W (W J Jᵀ W + λ I)⁻¹(−W e), a 6×6 Cholesky solve written out scalar by scalar;
* hard limits as in SNS (Alg. 4.1): joints the step would push out of the box are saturated at
  their bound and the task is re-solved with the remaining joints (`sns_passes` rounds, then the
  candidate is clipped to the box, so every iterate is inside the limits);
* from the current state q_now (prefer="nearest"): a posture level Δq = k (q_now − q) below the
  pose, in the null space of its rows over the free joints (`_step`), so the redundancy goes
  toward the current state without trading the pose for it (eSNS priority, not a weighted cost);
  it yields while λ rises and fades out near convergence (`_posture`);
* step acceptance: the candidate replaces q only if it lowers ‖W e‖²; λ then shrinks by `down`,
  else it grows by `up` (per start). This is what keeps a start near a limit progressing where
  the thesis's CLIK (4.58) with a fixed gain scales its task towards zero;
* seed pruning: all `starts` run `first_iters` iterations, then the `keep` best of each problem
  are refined until one of them has converged, up to `iters` iterations in all; every `chunk`
  iterations a refined start whose λ has climbed to `restart_lam` (stalled, typically on the box
  boundary) restarts from a fresh uniform start, drawn by a counter-based hash (`_hash_uniform`:
  the same bits inside the GPU kernel, which has no jax.random, and outside);
* or no pruning (`prune=False`): the same refinement for all `starts` from the first iteration.

On the GPU the first phase is one Pallas kernel and the refinement another, one problem per block
(the block stops as soon as one of its starts has converged): no XLA loop, so nothing waits on
the host. Float32 Panda, 10,000 targets, CPU: 99.97 % solved pruned (3 local minima), 100 %
unpruned (README).

A start has converged when ‖p − p_d‖ < tol_pos and the rotation angle < tol_rot. Everything in the
loop is elementwise over the batch (`jcbp.search._soa`): no LAPACK call, no dot product (exact
float32 on GPUs too).

The package by concern: `options` (settings, statuses, result), `step` (the equations),
`schedule` (pruning, refinement, restarts), `kernel` (the Pallas backend), `solver` (`IK`, `solve_ik`).
"""

from .kernel import (
    _pack,
    _pallas_iterations,
    _pallas_launch,
    _pallas_refine,
    _rows,
    _target_rows,
    _target_unpack,
    _unpack,
)
from .options import (
    BACKENDS,
    IK_CAPS,
    IK_CAPS_WHY,
    LIMIT_TOL,
    POSTURE_EPS,
    POSTURE_FADE,
    PREFER,
    IKError,
    IKOptions,
    IKResult,
    IKStatus,
)
from .schedule import _hash_uniform, _mix32, _problem_keys, _refine, _restart_hashed, _run_iterations, _xla_refine
from .solver import _CACHE, _COLLIDERS, COLLISION_ATTEMPTS, IK, _collide, _fingerprint, solve_ik
from .step import (
    EPS_PIVOT,
    _cholesky_solve_arrays,
    _converged,
    _cost,
    _errors,
    _forward,
    _inward,
    _iterate,
    _posture,
    _quat_rows_to_mat,
    _residual,
    _Spec,
    _State,
    _status,
    _step,
    _step_arrays,
)

__all__ = ["BACKENDS", "COLLISION_ATTEMPTS", "EPS_PIVOT", "IK", "IKError", "IKOptions", "IKResult", "IKStatus",
           "LIMIT_TOL", "POSTURE_EPS", "POSTURE_FADE", "PREFER", "solve_ik"]  # fmt: skip
