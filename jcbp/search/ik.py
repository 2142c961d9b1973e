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
"""

from __future__ import annotations

import dataclasses
import enum
import hashlib
import weakref
from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .. import _shard, kin
from .._check import did_you_mean
from .._check import real_array as _real_array
from . import _soa


class IKStatus(enum.IntEnum):
    """Why a problem ended as it did (`IKResult.status`), decided in this order:

    INVALID: the target holds a non-finite number (nothing solved; q is NaN).
    CONVERGED: within tol_pos and tol_rot.
    UNREACHABLE: not converged, and the target is farther from the chain's base point than
      `kin.reach`'s bound, so no configuration reaches it (e.g. a target given in millimetres).
    LIMIT_BLOCKED: not converged, and the best start ends with a joint on its bound (the box stops
      the task; another start, or wider limits, may do).
    LOCAL_MINIMUM: not converged, every joint of the best start inside its box.
    IN_COLLISION (with a scene): no answer found that reaches the pose with every pair of the
      scene at least d_safe apart; q is the last collision-avoiding iterate (see `IK.explain`).
    """

    CONVERGED = 0
    LOCAL_MINIMUM = 1
    LIMIT_BLOCKED = 2
    UNREACHABLE = 3
    INVALID = 4
    IN_COLLISION = 5


class IKError(RuntimeError):
    """`solve_ik(..., throw=True)` when a problem did not converge; the message says why, per problem."""


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class IKResult:
    """Per problem (leading axes as the targets given): q (…, dof) the chosen start's configuration
    (the converged one nearest to the current state with prefer="nearest", else the lowest cost),
    pos_error [m], rot_error [rad], converged, iterations (that start's), `start_converged` (…,)
    the fraction of the refined starts that converged, `status` (…,) an `IKStatus` code, and with
    a scene `min_distance` (…,) [m], the smallest signed distance over the scene's pairs at q
    (None without a scene)."""

    q: jax.Array
    pos_error: jax.Array
    rot_error: jax.Array
    converged: jax.Array
    iterations: jax.Array
    start_converged: jax.Array
    status: jax.Array
    min_distance: jax.Array | None = None

    @property
    def statuses(self) -> tuple:
        """The status of each problem as `IKStatus` members (reads the array back)."""
        return tuple(IKStatus(int(x)) for x in np.asarray(self.status).reshape(-1))


class _State(NamedTuple):
    """Per start, each field a list of arrays of one shape (the batch: problems × starts, or a
    kernel's block of starts)."""

    q: list  # dof × [rad | m], always inside the joint box
    cost: jax.Array  # ‖W e‖² at q
    lam: jax.Array  # damping λ
    done: jax.Array  # 1.0 once converged (or its problem solved): frozen; float, not bool, for the kernel
    it: jax.Array  # iterations taken while not done (float, for the kernel)


# Caps on the integer options: the starts are held per problem in memory and the iterations run as
# fixed trip counts, so 2**31 starts or 10**9 iterations would exhaust memory or run for hours.
IK_CAPS = dict(starts=100_000, keep=100_000, iters=100_000, first_iters=100_000, chunk=100_000, sns_passes=100,
               block=4096, num_warps=32)  # fmt: skip
IK_CAPS_WHY = "starts are held in memory per problem and iterations are fixed trip counts"


@dataclass(frozen=True)
class IKOptions:
    """Solver settings (all static). See the module docstring. backend: "xla" (the reference path:
    fused XLA loops), "pallas" (one GPU kernel per phase, one start per lane; `interpret` runs it
    on the CPU), or "auto" (pallas on a GPU, xla elsewhere)."""

    starts: int = 64
    keep: int = 4
    first_iters: int = 8
    iters: int = 64
    chunk: int = 8
    tol_pos: float = 1e-4  # [m]
    tol_rot: float = 1e-3  # [rad]
    rot_weight: float = 0.3  # [m/rad]
    lam0: float = 1e-2
    down: float = 0.3
    up: float = 4.0
    lam_min: float = 1e-7
    lam_max: float = 1e4
    max_step: float = 1.0  # [rad | m] per iteration, ∞-norm
    restart_lam: float | None = 10.0  # a refined start whose λ reached this restarts from a fresh uniform start
    sns_passes: int = 2
    position_only: bool = False
    prune: bool = True  # False: no pruning, every start iterates until its problem is solved (one GPU kernel)
    backend: str = "auto"
    prefer: str = "auto"  # which converged start is returned: "nearest" (to the current state), "cost", "auto"
    posture_gain: float = 0.5  # from the current state: gain of the posture level toward it (0: none)
    block: int = 128
    num_warps: int = 4
    interpret: bool = False

    def __post_init__(self):
        nonneg = ("first_iters", "sns_passes")
        ints = dict(
            starts=self.starts,
            keep=self.keep,
            first_iters=self.first_iters,
            iters=self.iters,
            chunk=self.chunk,
            sns_passes=self.sns_passes,
            block=self.block,
            num_warps=self.num_warps,
        )
        for k, v in ints.items():
            if isinstance(v, bool) or not (isinstance(v, (int, np.integer)) and v >= (0 if k in nonneg else 1)):
                raise ValueError(
                    f"IK option {k} must be a {'non-negative' if k in nonneg else 'positive'} integer, got {v!r}"
                )
        for k, cap in IK_CAPS.items():
            if ints[k] > cap:
                raise ValueError(f"IK option {k} = {ints[k]} is beyond its cap of {cap} ({IK_CAPS_WHY})")
        if self.keep > self.starts:
            raise ValueError(f"IK option keep ({self.keep}) cannot exceed starts ({self.starts})")
        if self.first_iters > self.iters:
            raise ValueError(f"IK option first_iters ({self.first_iters}) cannot exceed iters ({self.iters})")
        pos = dict(
            tol_pos=self.tol_pos,
            tol_rot=self.tol_rot,
            rot_weight=self.rot_weight,
            lam0=self.lam0,
            lam_min=self.lam_min,
            lam_max=self.lam_max,
            max_step=self.max_step,
        )
        for k, v in pos.items():
            if not (isinstance(v, (int, float, np.floating)) and np.isfinite(v) and v > 0):
                raise ValueError(f"IK option {k} must be finite and > 0, got {v!r}")
        if not (isinstance(self.posture_gain, (int, float, np.floating)) and 0 <= self.posture_gain <= 1):
            raise ValueError(f"IK option posture_gain must be in [0, 1], got {self.posture_gain!r}")
        if not self.tol_rot < np.pi:
            raise ValueError(f"IK option tol_rot must be below π, got {self.tol_rot!r}")
        if not (0 < self.down < 1 < self.up and np.isfinite(self.up)):
            raise ValueError(f"IK options need 0 < down < 1 < up, got down={self.down!r}, up={self.up!r}")
        if self.restart_lam is not None and not (np.isfinite(self.restart_lam) and self.restart_lam > self.lam0):
            raise ValueError(f"IK option restart_lam must be None or finite and > lam0, got {self.restart_lam!r}")
        if not self.lam_min <= self.lam0 <= self.lam_max:
            raise ValueError(
                f"IK options need lam_min ≤ lam0 ≤ lam_max, got {self.lam_min}, {self.lam0}, {self.lam_max}"
            )
        for k in ("prune", "position_only", "interpret"):
            if not isinstance(getattr(self, k), (bool, np.bool_)):
                raise ValueError(f"IK option {k} must be True or False, got {getattr(self, k)!r}")
        if self.prefer not in PREFER:
            raise ValueError(f"IK option prefer must be one of {PREFER}, got {self.prefer!r}")
        if self.backend not in BACKENDS:
            raise ValueError(f"IK option backend must be one of {BACKENDS}, got {self.backend!r}")
        if self.block & (self.block - 1):
            raise ValueError(f"IK option block must be a power of two, got {self.block}")


BACKENDS = ("auto", "xla", "pallas")
PREFER = ("auto", "nearest", "cost")  # auto: nearest when a current state q0 (dof,) / (P, dof) is given
LIMIT_TOL = 1e-6  # [of the joint's range] a joint this close to its bound counts as on it (LIMIT_BLOCKED)
POSTURE_EPS = 1e-6  # [m²] regularisation of the pose level's null-space projector (posture level)
POSTURE_FADE = 100.0  # the posture level fades out below this many tol_pos of ‖W e‖


class _Spec(NamedTuple):
    """Everything static an iteration needs: the chain, the options and the box as Python floats
    (in the working dtype, rounded inwards)."""

    robot: kin.Robot
    frame: str
    chain: tuple
    options: IKOptions
    lo: tuple
    hi: tuple
    in_kernel: bool = False


def _forward(spec: _Spec, q):
    """(R 3×3 list, p 3 list, J 6 × dof list) of the frame at q (dof list of arrays).

    In the Pallas kernel: the scalar-by-scalar SoA walk (`_soa.forward`, constants folded). On the
    XLA path: `jcbp.kin`'s own tree walk with the batch in the trailing axes, whose 3×3 products
    are dot ops that XLA materialises — with the SoA walk, XLA's CPU fusion copies the whole
    kinematic chain into each of its ~100 consumers (20× the work, seen on jaxlib 0.10.2). Both
    are checked against MuJoCo C and each other in tests/search/test_ik.py.
    """
    if spec.in_kernel:
        return _soa.forward(spec.robot, spec.chain, q)
    from ..kin.fk import _frame_world, _geometric_jacobian

    fi = spec.robot.frame_index(spec.frame)
    R, p, joints = _frame_world(spec.robot, jnp.stack(q), fi)
    J = _geometric_jacobian(spec.robot, fi, p, joints)
    return (
        [[R[i, j] for j in range(3)] for i in range(3)],
        [p[i] for i in range(3)],
        [[J[i, j] for j in range(spec.robot.dof)] for i in range(6)],
    )


def _residual(spec: _Spec, q, target):
    """(error rows e (3 or 6 list), J rows (list of dof lists)) at q (dof list)."""
    R, p, J = _forward(spec, q)
    p_d, R_d = target[0], target[1]
    e = [p[i] - p_d[i] for i in range(3)]
    if spec.options.position_only:
        return e, J[:3]
    return e + _soa.rotation_error(R, R_d), J


def _cost(spec: _Spec, e):
    c = e[0] * e[0] + e[1] * e[1] + e[2] * e[2]
    if len(e) > 3:
        c = c + spec.options.rot_weight**2 * (e[3] * e[3] + e[4] * e[4] + e[5] * e[5])
    return c


def _converged(spec: _Spec, e):
    o = spec.options
    ok = (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]) < o.tol_pos**2
    if len(e) > 3:
        ok = ok & ((e[3] * e[3] + e[4] * e[4] + e[5] * e[5]) < (2.0 * np.sin(0.5 * o.tol_rot)) ** 2)
    return ok


def _errors(e):
    """(position error [m], rotation angle [rad]) of error rows e (3 or 6 list); 0 rad without
    rotation rows (position_only)."""
    pe = jnp.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
    if len(e) == 3:
        return pe, jnp.zeros_like(pe)
    half = 0.5 * jnp.sqrt(e[3] * e[3] + e[4] * e[4] + e[5] * e[5])
    return pe, 2.0 * jnp.arcsin(jnp.minimum(half, 1.0))


def _status(converged, far, q, lo, hi):
    """The `IKStatus` codes (int32) of answers q (…, dof) in the box [lo, hi] (dof,): converged,
    else out of reach (`far`), else on a joint bound (within LIMIT_TOL of its range), else a local
    minimum."""
    span = jnp.maximum(hi - lo, 1e-12)
    on_bound = jnp.any((q - lo <= LIMIT_TOL * span) | (hi - q <= LIMIT_TOL * span), axis=-1)
    blocked = jnp.where(on_bound, int(IKStatus.LIMIT_BLOCKED), int(IKStatus.LOCAL_MINIMUM))
    return jnp.where(converged, int(IKStatus.CONVERGED), jnp.where(far, int(IKStatus.UNREACHABLE), blocked)).astype(
        jnp.int32
    )


def _posture(spec: _Spec, st, target, cost):
    """The posture level's desired step z = k·f·(q_ref − q) (dof list), or None without a posture
    reference (target[2]). f = min(1, λ₀/λ)·min(1, ‖W e‖/(POSTURE_FADE·tol_pos)): the level yields
    while the damping rises (rejected steps) and fades out near convergence, where its null-space
    motion would drift the pose at second order and hold the error above tol."""
    o = spec.options
    if len(target) < 3 or not o.posture_gain:
        return None
    f = jnp.minimum(1.0, o.lam0 / st.lam) * jnp.minimum(1.0, jnp.sqrt(cost) / (POSTURE_FADE * o.tol_pos))
    return [o.posture_gain * f * (r - x) for r, x in zip(target[2], st.q)]


def _step(spec: _Spec, q, e, J, lam, z=None):
    """The damped SNS candidate q + α Δq (dof list), inside the box: joints the step would push out
    of the box are saturated at their bound and the task re-solved with the others (Alg. 4.1's
    saturation with the joint box as the only inequalities, no task scaling). z (dof list, or
    None): a lower level's desired step (the posture), taken in the null space of the pose rows
    over the free joints — z − J_fᵀ(J_f J_fᵀ + εI)⁻¹ J_f z, ε = POSTURE_EPS — so it never changes
    the pose to first order (priority, not a weighted cost); the saturation test sees the sum."""
    o = spec.options
    n, m = len(q), len(e)
    lo, hi = spec.lo, spec.hi
    w = [1.0, 1.0, 1.0] + [o.rot_weight] * (m - 3)
    JW = [[_soa.mul(w[i], J[i][j]) for j in range(n)] for i in range(m)]
    free = [None] * n  # None: free for every start (no saturation yet)
    fix = [0.0] * n
    dq = fix
    for p in range(max(o.sns_passes, 1)):
        Jf = [
            [
                JW[i][j]
                if free[j] is None or (_soa.is_const(JW[i][j]) and JW[i][j] == 0.0)
                else jnp.where(free[j], JW[i][j], 0.0)
                for j in range(n)
            ]
            for i in range(m)
        ]
        r = [-(w[i] * _soa.add(e[i], _soa.dot(J[i], fix))) for i in range(m)]
        A = [[_soa.add(_soa.dot(Jf[i], Jf[k]), lam if i == k else 0.0) for k in range(m)] for i in range(m)]
        y = _soa.cholesky_solve(A, r, EPS_PIVOT)
        dq = [_soa.dot([Jf[i][j] for i in range(m)], y) for j in range(n)]
        if z is not None:  # level 2: the posture in the null space of the pose rows (free joints)
            zf = [z[j] if free[j] is None else jnp.where(free[j], z[j], 0.0) for j in range(n)]
            B = [[_soa.add(_soa.dot(Jf[i], Jf[k]), POSTURE_EPS if i == k else 0.0) for k in range(m)] for i in range(m)]
            v = _soa.cholesky_solve(B, [_soa.dot(Jf[i], zf) for i in range(m)], EPS_PIVOT)
            dq = [_soa.add(dq[j], zf[j] - _soa.dot([Jf[i][j] for i in range(m)], v)) for j in range(n)]
        dq = [d if free[j] is None else jnp.where(free[j], d, fix[j]) for j, d in enumerate(dq)]
        if p == o.sns_passes - 1:
            break
        new_fix, new_free = [], []
        for j in range(n):
            qn = q[j] + dq[j]
            over, under = qn > hi[j], qn < lo[j]
            f = (over | ~over) if free[j] is None else free[j]
            new_fix.append(jnp.where(f & over, hi[j] - q[j], jnp.where(f & under, lo[j] - q[j], fix[j])))
            new_free.append(f & ~(over | under))
        fix, free = new_fix, new_free
    big = jnp.abs(dq[0])
    for d in dq[1:]:
        big = jnp.maximum(big, jnp.abs(d))
    alpha = jnp.minimum(1.0, o.max_step / jnp.maximum(big, EPS_PIVOT))
    return [jnp.minimum(jnp.maximum(q[j] + alpha * dq[j], lo[j]), hi[j]) for j in range(n)]


EPS_PIVOT = 1e-30  # floor of the Cholesky pivots and of ‖Δq‖∞ (λ ≥ lam_min keeps the system SPD)


def _dot(spec, subscripts, a, b):
    """The small contractions of the damped step, as dots (which XLA materialises) at full precision.
    Not as products summed over one axis: that form returned wrong steps on XLA's CPU backend once
    the batch grew (jaxlib 0.10.2: Panda, 64 starts, 50 targets 100 % converged, 400 targets 97.8 %,
    2000 targets 3.8 %; with these dots 99.9 % at 2000 and 99.97 % at 10,000)."""
    return jnp.einsum(subscripts, a, b, precision=jax.lax.Precision.HIGHEST)


def _step_arrays(spec: _Spec, q, e, J, lam, z=None):
    """`_step` in array form for the XLA path (q (dof, *b), e (m, *b), J (m, dof, *b), z (dof, *b)
    or None): the same operations in the same order, with the sums as dot products, which XLA
    materialises (the scalar form's Cholesky chain is otherwise copied into each of its consumers
    by XLA's CPU fusion). Returns the candidate as a dof list."""
    o = spec.options
    m = e.shape[0]
    col = lambda x: jnp.asarray(x, q.dtype).reshape((-1,) + (1,) * (q.ndim - 1))  # noqa: E731
    lo, hi = col(spec.lo), col(spec.hi)
    w = col([1.0, 1.0, 1.0] + [o.rot_weight] * (m - 3))
    JW = w[:, None] * J
    free = jnp.ones(q.shape, bool)
    fix = jnp.zeros_like(q)
    eye = jnp.eye(m, dtype=q.dtype).reshape((m, m) + (1,) * (q.ndim - 1))
    for p in range(max(o.sns_passes, 1)):
        Jf = jnp.where(free[None], JW, 0.0)
        r = -w * (e + _dot(spec, "ij...,j...->i...", J, fix))
        A = _dot(spec, "ik...,jk...->ij...", Jf, Jf) + lam * eye
        y = _cholesky_solve_arrays(spec, A, r)
        dq = _dot(spec, "ij...,i...->j...", Jf, y)
        if z is not None:  # level 2: the posture in the null space of the pose rows (free joints)
            zf = jnp.where(free, z, 0.0)
            B = _dot(spec, "ik...,jk...->ij...", Jf, Jf) + POSTURE_EPS * eye
            v = _cholesky_solve_arrays(spec, B, _dot(spec, "ij...,j...->i...", Jf, zf))
            dq = dq + (zf - _dot(spec, "ij...,i...->j...", Jf, v))
        dq = jnp.where(free, dq, fix)
        if p == o.sns_passes - 1:
            break
        qn = q + dq
        over, under = qn > hi, qn < lo
        fix = jnp.where(free & over, hi - q, jnp.where(free & under, lo - q, fix))
        free = free & ~(over | under)
    alpha = jnp.minimum(1.0, o.max_step / jnp.maximum(jnp.max(jnp.abs(dq), axis=0), EPS_PIVOT))
    return list(jnp.minimum(jnp.maximum(q + alpha * dq, lo), hi))


def _cholesky_solve_arrays(spec, A, b):
    """`_soa.cholesky_solve` on arrays A (m, m, *b), b (m, *b), column by column with dots."""
    m = b.shape[0]
    rows = []  # rows[i]: L[i, :i+1] as (i+1, *b)
    inv = []
    for i in range(m):
        Li = []
        for j in range(i + 1):
            if j:  # Σ_{k<j} L[i, k] L[j, k]; Li holds L[i, :j] so far
                Lj = jnp.stack(Li) if i == j else rows[j][:j]
                s = A[i, j] - _dot(spec, "k...,k...->...", Lj, jnp.stack(Li))
            else:
                s = A[i, j]
            if i == j:
                d = jnp.sqrt(jnp.maximum(s, EPS_PIVOT))
                Li.append(d)
                inv.append(1.0 / d)
            else:
                Li.append(s * inv[j])
        rows.append(jnp.stack(Li))
    y = []
    for i in range(m):
        s = b[i] - (_dot(spec, "k...,k...->...", rows[i][:i], jnp.stack(y)) if i else 0.0)
        y.append(s * inv[i])
    x = [None] * m
    for i in reversed(range(m)):
        s = y[i]
        if i < m - 1:
            Lcol = jnp.stack([rows[k][i] for k in range(i + 1, m)])
            s = s - _dot(spec, "k...,k...->...", Lcol, jnp.stack(x[i + 1 :]))
        x[i] = s * inv[i]
    return jnp.stack(x)


def _iterate(spec: _Spec, st: _State, target) -> _State:
    """One damped SNS iteration with step acceptance for every start (elementwise)."""
    o = spec.options
    e, J = _residual(spec, st.q, target)
    z = _posture(spec, st, target, st.cost)
    if spec.in_kernel:
        cand = _step(spec, st.q, e, J, st.lam, z)
    else:
        cand = _step_arrays(
            spec,
            jnp.stack(st.q),
            jnp.stack(e),
            jnp.stack(
                [jnp.stack([jnp.broadcast_to(x, st.cost.shape).astype(st.cost.dtype) for x in row]) for row in J]
            ),
            st.lam,
            None if z is None else jnp.stack(z),
        )
    e_c, _ = _residual(spec, cand, target)
    cost_c = _cost(spec, e_c)
    live = st.done < 0.5
    better = (cost_c < st.cost) & live
    q = [jnp.where(better, c, x) for c, x in zip(cand, st.q)]
    lam = jnp.where(
        live, jnp.where(better, jnp.maximum(st.lam * o.down, o.lam_min), jnp.minimum(st.lam * o.up, o.lam_max)), st.lam
    )
    done = jnp.where(better & _converged(spec, e_c), 1.0, st.done)
    return _State(
        q=q, cost=jnp.where(better, cost_c, st.cost), lam=lam, done=done, it=st.it + jnp.where(live, 1.0, 0.0)
    )


def _run_iterations(spec: _Spec, st: _State, target, count: int) -> _State:
    """`count` iterations; stops early once every start is done (the whole batch, or one block)."""

    def cond(c):
        s, k = c
        return (k < count) & (jnp.min(s.done) < 0.5)

    def body(c):
        s, k = c
        return _iterate(spec, s, target), k + 1

    return jax.lax.while_loop(cond, body, (st, jnp.zeros((), jnp.int32)))[0]


def _mix32(x):
    """A bijective 32-bit integer finaliser (the "lowbias32" constants of C. Wellons' hash-prospector):
    uint32 in, uint32 out, wrapping arithmetic — the same bits in XLA and in a Triton kernel."""
    x = x ^ (x >> 16)
    x = x * jnp.uint32(0x7FEB352D)
    x = x ^ (x >> 15)
    x = x * jnp.uint32(0x846CA68B)
    return x ^ (x >> 16)


def _hash_uniform(seed, k, j, dtype):
    """Uniform [0, 1) numbers of a counter-based hash of (seed (2 × uint32 arrays: the problem's key
    and the start), counter k (scalar), joint j (Python int)): the restart draws of the refinement,
    which must be the same inside the GPU kernel (no jax.random there) and outside."""
    a, b = seed
    c = k.astype(jnp.uint32) * jnp.uint32(0x9E3779B9) + jnp.uint32((j * 0x85EBCA6B + 0x27D4EB2F) & 0xFFFFFFFF)
    h = _mix32(a ^ _mix32(b ^ _mix32(c)))
    return (h >> 8).astype(dtype) * dtype.type(2.0**-24)


def _restart_hashed(spec: _Spec, s: _State, target, seed, k) -> _State:
    """Starts stalled at a local minimum (λ driven up to restart_lam by rejected steps) begin again
    from a fresh uniform start drawn by `_hash_uniform` (counter k: the iteration)."""
    o = spec.options
    dt = s.cost.dtype
    stalled = (s.lam >= o.restart_lam) & (s.done < 0.5)
    fresh = [a + _hash_uniform(seed, k, j, dt) * (b - a) for j, (a, b) in enumerate(zip(spec.lo, spec.hi))]
    q = [jnp.where(stalled, f, x) for f, x in zip(fresh, s.q)]
    e, _ = _residual(spec, q, target)
    return s._replace(q=q, cost=jnp.where(stalled, _cost(spec, e), s.cost), lam=jnp.where(stalled, o.lam0, s.lam))


def _refine(spec: _Spec, st: _State, target, seed, solved, count: int) -> _State:
    """The refinement (of the kept starts, or of all with prune=False): every start iterates until
    one start of its problem has converged (`solved(state)`: per start, 1.0 once its problem is
    solved, else 0.0) or `count` iterations have passed; every `chunk` iterations the stalled starts
    restart (`_restart_hashed`). In the Pallas kernel a block is one problem, so `solved` is a block
    reduction and the block stops on its own."""
    o = spec.options

    def cond(c):
        s, k = c
        return (k < count) & (jnp.min(solved(s)) < 0.5)

    def body(c):
        s, k = c
        if o.restart_lam is not None:
            s = jax.lax.cond(
                (k > 0) & (k % o.chunk == 0), lambda x: _restart_hashed(spec, x, target, seed, k), lambda x: x, s
            )
        s = _iterate(spec, s, target)
        return s._replace(done=jnp.maximum(s.done, solved(s))), k + 1

    st = st._replace(done=jnp.maximum(st.done, solved(st)))
    return jax.lax.while_loop(cond, body, (st, jnp.zeros((), jnp.int32)))[0]


def _xla_refine(spec: _Spec, st: _State, target, seed, count: int) -> _State:
    """`_refine` over (P, S) arrays (the reference path)."""
    solved = lambda s: jnp.broadcast_to(jnp.max(s.done, axis=-1, keepdims=True), s.done.shape)  # noqa: E731
    return _refine(spec, st, target, seed, solved, count)


# --- the Pallas kernel: one start per lane, the state packed in rows ------------------------------
def _rows(spec: _Spec) -> int:
    n = spec.robot.dof + 4
    return 1 << (n - 1).bit_length()


def _pack(st: _State, rows: int):
    """State → (rows, *batch): q, cost, lam, done, it, then zero padding (power-of-two rows)."""
    xs = list(st.q) + [st.cost, st.lam, st.done, st.it]
    xs += [jnp.zeros_like(st.cost)] * (rows - len(xs))
    return jnp.stack(xs)


def _unpack(x, dof: int) -> _State:
    return _State(q=[x[j] for j in range(dof)], cost=x[dof], lam=x[dof + 1], done=x[dof + 2], it=x[dof + 3])


def _target_rows(target):
    """Target → (rows, *batch): p, R (row-major), then the posture reference if any, zero-padded to
    a power of two rows."""
    p, R = target[0], target[1]
    xs = list(p) + [R[i][j] for i in range(3) for j in range(3)] + (list(target[2]) if len(target) > 2 else [])
    rows = 1 << (len(xs) - 1).bit_length()
    return jnp.stack(xs + [jnp.zeros_like(xs[0])] * (rows - len(xs)))


def _target_unpack(t, dof: int = 0):
    """`_target_rows`' rows back (dof > 0: with the posture reference)."""
    out = ([t[i] for i in range(3)], [[t[3 + 3 * i + j] for j in range(3)] for i in range(3)])
    return out + ([t[12 + j] for j in range(dof)],) if dof else out


def _pallas_launch(spec: _Spec, st: _State, target, run, block: int, seed=None) -> _State:
    """Run `run(spec, state, target[, seed])` (the SoA iterations) as one Pallas kernel over the flat
    starts, `block` lanes per program. Inputs in rows: the state, the target, the seeds (uint32)."""
    from jax.experimental import pallas as pl

    o = spec.options
    dof = spec.robot.dof
    rows = _rows(spec)
    shape = st.cost.shape
    t_rows = _target_rows(target)
    ins = [_pack(st, rows).reshape(rows, -1), t_rows.reshape(t_rows.shape[0], -1)]
    posture = dof if len(target) > 2 else 0
    if seed is not None:
        ins.append(jnp.stack(seed).reshape(2, -1))  # seeds of the starts' shape
    N = ins[0].shape[1]
    pad = (-N) % block
    if pad:
        ins = [jnp.concatenate([x, jnp.repeat(x[:, -1:], pad, axis=1)], axis=1) for x in ins]

    spec = spec._replace(in_kernel=True)

    def kernel(*refs):
        s_ref, t_ref, o_ref = refs[0], refs[1], refs[-1]
        s = _unpack([s_ref[r, :] for r in range(rows)], dof)
        t = _target_unpack([t_ref[r, :] for r in range(12 + posture)], posture)
        if seed is None:
            s = run(spec, s, t)
        else:
            s = run(spec, s, t, (refs[2][0, :], refs[2][1, :]))
        for r, x in enumerate(list(s.q) + [s.cost, s.lam, s.done, s.it]):
            o_ref[r, :] = x

    kw = {}
    if not o.interpret:
        from jax.experimental.pallas import triton as plgpu

        warps = max(1, min(o.num_warps, block // 32))
        kw["compiler_params"] = plgpu.CompilerParams(num_warps=warps, num_stages=1)
    out = pl.pallas_call(
        kernel,
        out_shape=jax.ShapeDtypeStruct(ins[0].shape, ins[0].dtype),
        grid=(ins[0].shape[1] // block,),
        in_specs=[pl.BlockSpec((x.shape[0], block), lambda i: (0, i)) for x in ins],
        out_specs=pl.BlockSpec((rows, block), lambda i: (0, i)),
        interpret=o.interpret,
        **kw,
    )(*ins)
    return _unpack(out[:, :N].reshape((rows,) + shape), dof)


def _pallas_iterations(spec: _Spec, st: _State, target, count: int) -> _State:
    """`_run_iterations` as one Pallas kernel over flat starts (each block stops when all its lanes
    are done)."""
    N = st.cost.size
    block = min(spec.options.block, 1 << max(N - 1, 0).bit_length())
    return _pallas_launch(spec, st, target, lambda sp, s, t: _run_iterations(sp, s, t, count), block)


def _pallas_refine(spec: _Spec, st: _State, target, seed, count: int) -> _State:
    """`_refine` as one Pallas kernel, one problem per block: its starts padded to a
    power of two with copies of its last start (which follow that start's path exactly, restart
    draws included, so they change nothing)."""
    P, S = st.cost.shape
    Sp = 1 << max(S - 1, 0).bit_length()
    if Sp != S:
        padf = lambda x: jnp.concatenate([x, jnp.repeat(x[:, -1:], Sp - S, axis=1)], axis=1)  # noqa: E731
        st = jax.tree.map(padf, st)
        target = jax.tree.map(padf, target)
        seed = tuple(padf(x) for x in seed)
    solved = lambda s: jnp.broadcast_to(jnp.max(s.done), s.done.shape)  # noqa: E731
    out = _pallas_launch(spec, st, target, lambda sp, s, t, sd: _refine(sp, s, t, sd, solved, count), Sp, seed=seed)
    return jax.tree.map(lambda x: x[:, :S], out)


class IK:
    """Batched IK of one robot frame, compiled once per (robot, frame, options, dtype, batch shape).

    `IK(robot, "flange")(pos, quat)` solves the targets pos (P, 3) [m], quat (P, 4) (η, εx, εy, εz)
    — or one target (3,), (4,) — from `options.starts` uniform random starts per target drawn
    from `key` (or given: q0 (P, S, dof) or (S, dof)). With `position_only`, quat is ignored.
    devices (a `jax.sharding.Mesh` or a list of devices, across processes after
    `jcbp.configure_distributed`): the problems are split over them by `shard_map` (each device
    runs the same solver, Pallas kernel included, on its slice; the answers are those of the
    one-device run) and the result comes back as NumPy arrays.
    """

    def __init__(self, robot: kin.Robot, frame: str, options: IKOptions | None = None, **kw):
        if not isinstance(robot, kin.Robot):
            raise TypeError(f"IK expects a kin.Robot, got {type(robot).__name__}")
        self.robot, self.frame = robot, frame
        self.options = dataclasses.replace(options or IKOptions(), **kw)
        self.chain = _soa.chain(robot, frame)  # KeyError naming close frames when unknown
        lo, hi = np.asarray(robot.q_min, float), np.asarray(robot.q_max, float)
        if np.any(~np.isfinite(lo)) or np.any(~np.isfinite(hi)):
            # unbounded joints: the box used for starts and clipping is home ± π
            home = kin.home(robot)
            lo = np.where(np.isfinite(lo), lo, home - np.pi)
            hi = np.where(np.isfinite(hi), hi, home + np.pi)
        self.box = (lo, hi)
        self.reach = kin.reach(robot, frame)  # (base point, bound): UNREACHABLE targets
        self._run = jax.jit(self._solve, static_argnames=("nearest",))
        # from the current state: the drawn starts with the first replaced by q_now (P, dof), one call
        self._run_now = jax.jit(
            lambda pos, quat, q_now, key, from_seed: self._solve(
                pos, quat, *self._draw_now(key, q_now, from_seed), nearest=True
            ),
            static_argnums=4,
        )
        # draw and solve in one compiled call (one dispatch: at a few problems the call's fixed
        # cost is the whole time), from a seed (uint32) or a typed PRNG key
        self._run_drawn = jax.jit(
            lambda pos, quat, key, from_seed: self._solve(
                pos, quat, *self._draw(key, pos.shape[0], pos.dtype, from_seed)
            ),
            static_argnums=3,
        )
        self._draw_jit = jax.jit(self._draw, static_argnums=(1, 2, 3))
        self._first = jax.jit(lambda out: jax.tree.map(lambda x: x[0], out))
        self._soa_outside = True  # read when `_solve` is traced (benchmarks/profile_ik.py compares both)
        self._sharded = {}  # mesh → the compiled shard_map of _solve

    def _spec(self, dtype) -> _Spec:
        lo, hi = _inward(self.box[0], self.box[1], dtype)
        return _Spec(
            self.robot, self.frame, self.chain, self.options, tuple(float(x) for x in lo), tuple(float(x) for x in hi)
        )

    def backend(self) -> str:
        b = self.options.backend
        if b == "auto":
            return "pallas" if jax.default_backend() == "gpu" else "xla"
        return b

    def _solve(self, pos, quat, q0, keys, nearest=False):
        """pos (P, 3), quat (P, 4), q0 (P, S, dof), keys (P, 2) uint32 (restart draws) → IKResult over P.
        nearest: q0[:, 0] is the current state; that start is never pruned, every start runs the
        posture level toward it (posture_gain > 0), and of the converged
        starts the one nearest to it (joint distance in units of each joint's range) is returned."""
        o = self.options
        dt = q0.dtype
        spec = self._spec(dt)
        iterations = _pallas_iterations if self.backend() == "pallas" else _run_iterations
        # the residuals outside the kernels (start, report): with the kernel, the SoA walk,
        # which XLA fuses into a few elementwise GPU kernels (kin's walk is ~100 small dots and
        # launches); on the XLA path kin's walk (the SoA walk's fusions blow up on XLA's CPU)
        outer = spec._replace(in_kernel=True) if self.backend() == "pallas" and self._soa_outside else spec
        R_d = _quat_rows_to_mat(quat.T)  # (3, 3, P)
        P = pos.shape[0]

        def target(S):
            p = [jnp.broadcast_to(pos[:, i, None], (P, S)) for i in range(3)]
            R = [[jnp.broadcast_to(R_d[i, j][:, None], (P, S)) for j in range(3)] for i in range(3)]
            if not (nearest and o.posture_gain):
                return p, R
            # the posture level: every start of a problem toward its current state q0[:, 0]
            return p, R, [jnp.broadcast_to(q0[:, :1, j], (P, S)) for j in range(q0.shape[-1])]

        lo, hi = jnp.asarray(spec.lo, dt), jnp.asarray(spec.hi, dt)
        q = list(jnp.moveaxis(jnp.clip(q0, lo, hi), -1, 0))
        tgt = target(q0.shape[1])
        e, _ = _residual(outer, q, tgt)
        st = _State(
            q=q,
            cost=_cost(spec, e),
            lam=jnp.full((P, q0.shape[1]), o.lam0, dt),
            done=jnp.where(_converged(spec, e), 1.0, 0.0).astype(dt),
            it=jnp.zeros((P, q0.shape[1]), dt),
        )
        S = q0.shape[1]
        start_word = jnp.arange(S, dtype=jnp.uint32) * jnp.uint32(0x632BE5AB)
        seed = (jnp.broadcast_to(keys[:, :1], (P, S)), keys[:, 1:] ^ start_word[None, :])
        refine = _pallas_refine if self.backend() == "pallas" else _xla_refine
        if not o.prune:
            st = refine(spec, st, tgt, seed, o.iters)
        else:
            if o.first_iters:
                st = iterations(spec, st, tgt, o.first_iters)
            # seed pruning: the `keep` lowest costs of each problem go on, with their starts' seeds
            # (from the current state, its start always goes on)
            rank = -st.cost if not nearest else jnp.where(jnp.arange(S) == 0, jnp.inf, -st.cost)
            _, idx = jax.lax.top_k(rank, o.keep)  # (P, keep)
            kept = lambda x: jnp.take_along_axis(x, idx, axis=-1)  # noqa: E731
            st = jax.tree.map(kept, st)
            tgt = target(o.keep)
            if o.iters > o.first_iters:
                st = refine(spec, st, tgt, tuple(kept(x) for x in seed), o.iters - o.first_iters)
        # report: the best kept start of each problem (converged ones first, then lowest cost)
        e, _ = _residual(outer, st.q, tgt)
        conv = _converged(spec, e)
        pe, rot = _errors(e)
        span = [max(h - l, 1e-12) for l, h in zip(spec.lo, spec.hi)]
        if nearest:  # converged starts by their distance to the current state, in [0, 1): before any other
            d = sum(((x - q0[:, :1, j]) / span[j]) ** 2 for j, x in enumerate(st.q))
            score = jnp.where(conv, d / (1.0 + d), 1.0 + jnp.minimum(_cost(spec, e), 0.5))
        else:
            score = jnp.where(conv, 0.0, 1.0) + jnp.minimum(_cost(spec, e), 0.5)
        b = jnp.argmin(score, axis=-1)
        pick = lambda x: jnp.take_along_axis(x, b[:, None], axis=-1)[:, 0]  # noqa: E731
        q_best = jnp.stack([pick(x) for x in st.q], axis=-1)
        converged = pick(conv)
        # why: out of reach (the chain's bound), converged, on a joint bound, or a local minimum
        base, bound = self.reach
        far = jnp.sum((pos - jnp.asarray(base, dt)) ** 2, axis=-1) > jnp.asarray(bound, dt) ** 2 * (1 + 1e-6)
        status = _status(converged, far, q_best, *(jnp.asarray(x, dt) for x in (spec.lo, spec.hi)))
        return IKResult(
            q=q_best,
            pos_error=pick(pe),
            rot_error=pick(rot),
            converged=converged,
            iterations=pick(st.it).astype(jnp.int32),
            start_converged=jnp.mean(conv.astype(dt), axis=-1),
            status=status,
        )

    def starts_for(self, P: int, key, dtype) -> jax.Array:
        """Uniform random starts (P, S, dof) inside the joint box."""
        lo, hi = self.box
        u = jax.random.uniform(key, (P, self.options.starts, self.robot.dof), dtype=dtype)
        return jnp.asarray(lo, dtype) + u * jnp.asarray(hi - lo, dtype)

    def __call__(self, pos, quat=None, *, key=None, q0=None, dtype=None, devices=None) -> IKResult:
        """Solve for pos (3,) / (P, 3) [m] and quat (4,) / (P, 4). q0: the current state (dof,) or
        (P, dof) — one start per problem, the other `starts` − 1 drawn, the converged answer
        nearest to it returned (prefer="auto") — or every start (S, dof) shared / (P, S, dof).
        A target row holding NaN or inf is not solved: its status is INVALID and its q NaN."""
        try:
            dtype = jnp.dtype(jnp.result_type(float) if dtype is None else dtype)
        except (TypeError, ValueError):
            raise TypeError(f"dtype must be float32 or float64, got {dtype!r}") from None
        if dtype not in (jnp.float32, jnp.float64):
            raise TypeError(f"dtype must be float32 or float64, got {dtype}")
        pos = _real_array("pos", pos)
        single = pos.ndim == 1
        pos = np.atleast_2d(pos)
        if pos.ndim != 2 or pos.shape[1] != 3:
            raise ValueError(f"pos must have shape (3,) or (P, 3), got {np.shape(pos)}")
        P = pos.shape[0]
        if P == 0:
            raise ValueError("pos holds no target: shape (0, 3)")
        if self.options.position_only:
            quat = np.tile([1.0, 0.0, 0.0, 0.0], (P, 1))
        else:
            if quat is None:
                raise ValueError("quat is required (or build the IK with position_only=True)")
            quat = np.atleast_2d(_real_array("quat", quat))
            if quat.shape != (P, 4):
                raise ValueError(f"quat must have shape (4,) or (P, 4) matching pos (P = {P}), got {quat.shape}")
        # rows with a non-finite number are INVALID: solved for a stand-in target, reported as NaN
        invalid = ~(np.all(np.isfinite(pos), axis=1) & np.all(np.isfinite(quat), axis=1))
        if invalid.any():
            pos, quat = pos.copy(), quat.copy()
            pos[invalid], quat[invalid] = self.reach[0], [1.0, 0.0, 0.0, 0.0]
        nrm = np.linalg.norm(quat, axis=1)
        if np.any(np.abs(nrm - 1.0) > 1e-3):
            bad = int(np.argmax(np.abs(nrm - 1.0)))
            raise ValueError(
                f"every quat must be a unit quaternion (η, εx, εy, εz), |‖quat‖ − 1| ≤ 1e-3: row {bad} has norm {nrm[bad]:.6g}"
            )
        quat = quat / nrm[:, None]
        mesh = _shard.mesh_of(devices)
        pos_d, quat_d = pos.astype(dtype), quat.astype(dtype)
        if not (key is None or isinstance(key, (int, np.integer, jax.Array)) and not isinstance(key, bool)):
            raise TypeError(f"key must be None, an integer seed or a jax.random key, got {type(key).__name__}")
        seeded = key is None or (isinstance(key, (int, np.integer)) and 0 <= key < 2**32)
        if seeded:  # drawn as from jax.random.key(key)
            key = np.uint32(0 if key is None else key)
        elif isinstance(key, (int, np.integer)):
            key = jax.random.key(key)
        q_now = None
        if q0 is not None:
            q0 = _real_array("q0", q0)
            dof = self.robot.dof
            q_now = self.current_state(q0, P)
            if q_now is None and q0.ndim == 2 and q0.shape[1:] == (dof,):
                q0 = np.broadcast_to(q0, (P,) + q0.shape)
            if q_now is None and (q0.ndim != 3 or q0.shape[0] != P or q0.shape[2:] != (dof,)):
                raise ValueError(
                    f"q0 must be the current state ({dof},) or ({P}, {dof}), or the starts (S, {dof}) or "
                    f"({P}, S, {dof}); got {q0.shape}"
                )
            if not np.all(np.isfinite(q0)):
                raise ValueError("q0 must be finite")
            if q_now is None and q0.shape[1] < self.options.keep:
                raise ValueError(f"q0 has {q0.shape[1]} starts per problem, fewer than keep = {self.options.keep}")
        if q_now is not None:
            q_now_d = jnp.asarray(q_now, dtype)
            if mesh is None:
                out = self._run_now(pos_d, quat_d, q_now_d, key, seeded)
                return self._finish(out, invalid, single)
            q0, keys = self._draw_now(key, q_now_d, seeded)
        elif q0 is None:
            # the starts and the restart keys are drawn on the device (eager random ops and
            # conversions cost ~1 ms of dispatch per call, more than a small batch's solve), by
            # the same `_draw` for the one-device and the sharded run, so their answers agree bit
            # for bit; on one device the draw is part of the solve's compiled call
            if mesh is None:
                out = self._run_drawn(pos_d, quat_d, key, seeded)
                return self._finish(out, invalid, single)
            q0, keys = self._draw_jit(key, P, dtype, seeded)
        else:
            k = jax.random.key(key) if seeded else key
            q0, keys = jnp.asarray(q0, dtype), _problem_keys(k, P)
        nearest = q_now is not None
        if mesh is None:
            out = self._run(pos_d, quat_d, q0, keys, nearest=nearest)
        else:
            if (mesh, nearest) not in self._sharded:
                self._sharded[mesh, nearest] = _shard.sharded(lambda *a: self._solve(*a, nearest=nearest), mesh, 4)
            out = _shard.run(self._sharded[mesh, nearest], mesh, (pos_d, quat_d, np.asarray(q0), np.asarray(keys)))
        return self._finish(out, invalid, single)

    def current_state(self, q0: np.ndarray, P: int):
        """q0 read as the current state — (dof,), or (P, dof) unless prefer="cost" (then starts) — as
        (P, dof); None when q0 is starts."""
        dof = self.robot.dof
        if q0.shape == (dof,) or (q0.shape == (P, dof) and self.options.prefer != "cost"):
            return np.broadcast_to(q0, (P, dof))
        return None

    def _finish(self, out: IKResult, invalid, single) -> IKResult:
        if invalid.any():  # INVALID rows: no answer
            bad = jnp.asarray(invalid)
            nan = lambda x: jnp.where(bad.reshape((-1,) + (1,) * (x.ndim - 1)), jnp.nan, x)  # noqa: E731
            out = dataclasses.replace(
                out,
                q=nan(out.q),
                pos_error=nan(out.pos_error),
                rot_error=nan(out.rot_error),
                converged=out.converged & ~bad,
                status=jnp.where(bad, int(IKStatus.INVALID), out.status).astype(jnp.int32),
            )
        return self._first(out) if single else out

    def _draw_now(self, key, q_now, from_seed=False):
        """`_draw`, with each problem's first start replaced by its current state q_now (P, dof)."""
        q0, keys = self._draw(key, q_now.shape[0], q_now.dtype, from_seed)
        return q0.at[:, 0].set(q_now), keys

    def explain(self, out: IKResult, pos) -> list[str]:
        """One line per problem that did not converge: its status and the numbers behind it."""
        pos = np.atleast_2d(np.asarray(pos, np.float64))
        base, bound = self.reach
        lines = []
        for i, st in enumerate(np.asarray(out.status).reshape(-1)):
            st = IKStatus(int(st))
            if st == IKStatus.CONVERGED:
                continue
            if st == IKStatus.INVALID:
                why = "the target holds NaN or inf"
            elif st == IKStatus.IN_COLLISION:
                dm = (
                    ""
                    if out.min_distance is None
                    else f" (closest pair {float(np.asarray(out.min_distance).reshape(-1)[i]):.3g} m)"
                )
                why = f"no collision-free answer found: the pose is reached only with a pair closer than d_safe{dm}"
            elif st == IKStatus.UNREACHABLE:
                d = float(np.linalg.norm(pos[i] - base))
                why = (
                    f"the target is {d:.4g} m from the chain's base point, beyond its reach bound {bound:.4g} m"
                    " (a target in millimetres?)"
                )
            else:
                pe, re = (
                    float(np.asarray(out.pos_error).reshape(-1)[i]),
                    float(np.asarray(out.rot_error).reshape(-1)[i]),
                )
                why = f"best start ends {pe:.3g} m / {re:.3g} rad from the target" + (
                    " with a joint on its bound" if st == IKStatus.LIMIT_BLOCKED else ", inside the joint box"
                )
            lines.append(f"problem {i}: {st.name.lower()}: {why}")
        return lines

    def _draw(self, key, P, dtype, from_seed=False):
        """The uniform starts (P, S, dof) and the per-problem restart keys (P, 2) of a typed PRNG key
        (or of a uint32 seed, from_seed: its jax.random.key)."""
        if from_seed:
            key = jax.random.key(key)
        return self.starts_for(P, key, dtype), _problem_keys(key, P)


def _problem_keys(key, P):
    """One restart key per problem (P, 2) uint32, so a problem's answer does not depend on the sharding."""
    return jax.random.key_data(jax.random.split(jax.random.fold_in(key, 1), P))


def _quat_rows_to_mat(q):
    """Rotation matrices (3, 3, *b) of unit quaternions (4, *b) (η, εx, εy, εz)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    return jnp.stack(
        [
            jnp.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)]),
            jnp.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)]),
            jnp.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]),
        ]
    )


def _inward(lo, hi, dtype):
    """The joint box in the working dtype, rounded inwards (a float32 q_max rounded up would let a
    clipped q exceed the float64 limit by an ulp)."""
    dt = np.dtype(dtype)
    lo_c, hi_c = lo.astype(dt), hi.astype(dt)
    lo_c = np.where(lo_c.astype(np.float64) < lo, np.nextafter(lo_c, np.asarray(np.inf, dt)), lo_c)
    hi_c = np.where(hi_c.astype(np.float64) > hi, np.nextafter(hi_c, np.asarray(-np.inf, dt)), hi_c)
    return lo_c, hi_c


_CACHE: dict = {}


_FINGERPRINTS: dict = {}  # id(robot) → (weak reference, fingerprint): hashing reads every leaf back


def _fingerprint(robot: kin.Robot) -> str:
    hit = _FINGERPRINTS.get(id(robot))
    if hit is not None and hit[0]() is robot:
        return hit[1]
    fp = _hash_robot(robot)
    try:
        _FINGERPRINTS[id(robot)] = (weakref.ref(robot), fp)
    except TypeError:  # not weakly referenceable: hash every call
        pass
    return fp


def _hash_robot(robot: kin.Robot) -> str:
    h = hashlib.sha1()
    for leaf in jax.tree.leaves(robot):
        h.update(np.ascontiguousarray(np.asarray(leaf, np.float64)).tobytes())
    h.update(
        repr(
            (robot.name, robot.body_parent, robot.body_joints, robot.joint_type, robot.frame_names, robot.frame_body)
        ).encode()
    )
    return h.hexdigest()


_COLLIDERS: dict = {}
COLLISION_ATTEMPTS = 3  # pose IK draws tried per problem whose answers stay in collision after repair


def _collide(ik, ik_key, out, pos, quat, scene, d_safe, q_scene, iters, key=None, q0=None):
    """The collision stage (`search.collide.Collider`, cached like the IK) on out."""
    from . import collide
    from .collide import Collider

    ck = (ik_key, scene, repr(d_safe), repr(iters))
    col = _COLLIDERS.get(ck)
    if col is None:
        col = _COLLIDERS[ck] = Collider(ik, scene, d_safe, iters)
    single = np.ndim(out.status) == 0
    pos2 = np.atleast_2d(np.asarray(pos, np.float64))
    quat2 = (
        np.tile([1.0, 0.0, 0.0, 0.0], (pos2.shape[0], 1))
        if ik.options.position_only
        else np.atleast_2d(np.asarray(quat, np.float64))
    )
    quat2 = quat2 / np.where(
        np.isfinite(quat2).all(axis=1, keepdims=True), np.linalg.norm(quat2, axis=1, keepdims=True), 1.0
    )
    if single:
        out = jax.tree.map(lambda x: x[None], out)
    out = col(out, pos2, quat2, q_scene)
    # answers still in collision: new starts (other draws of the pose IK), then the check and repair
    # again, up to COLLISION_ATTEMPTS in all; batches padded as the repair's (`collide.bucket`)
    if key is None or isinstance(key, (int, np.integer)):
        base = jax.random.key(0 if key is None else int(key))
    elif jnp.issubdtype(jnp.asarray(key).dtype, jax.dtypes.prng_key):
        base = key
    else:  # a raw uint32 key (jax.random.PRNGKey)
        base = jax.random.wrap_key_data(jnp.asarray(key, jnp.uint32))
    # the current state (dof,) / (P, dof), if one was given: the retries start from it too
    q_now = None
    if q0 is not None:
        q_now = ik.current_state(np.asarray(q0, np.float64), pos2.shape[0])
    for attempt in range(1, COLLISION_ATTEMPTS):
        todo = np.flatnonzero(np.asarray(out.status) == int(IKStatus.IN_COLLISION))
        for lo in range(0, todo.size, collide.BUCKETS[-1]):  # in chunks of the largest batch
            redo = todo[lo : lo + collide.BUCKETS[-1]]
            pad = np.concatenate([redo, np.repeat(redo[-1:], collide.bucket(redo.size) - redo.size)])
            kw = dict(key=jax.random.fold_in(jax.random.fold_in(base, attempt), lo), dtype=out.q.dtype)
            if q_now is not None:
                kw["q0"] = q_now[pad]
            again = col(ik(pos2[pad], quat2[pad], **kw), pos2[pad], quat2[pad], q_scene)
            better = np.asarray(again.converged)[: redo.size]
            take = redo[better]
            if take.size:
                put = lambda x, y, t=take, n=redo.size, b=better: jnp.asarray(x).at[t].set(jnp.asarray(y)[:n][b])  # noqa: E731
                out = jax.tree.map(put, out, again)
    return jax.tree.map(lambda x: x[0], out) if single else out


def solve_ik(
    robot: kin.Robot,
    frame: str,
    pos,
    quat=None,
    *,
    key=None,
    q0=None,
    dtype=None,
    devices=None,
    throw: bool = False,
    scene: kin.Scene | None = None,
    d_safe: float = 0.01,
    q_scene=None,
    collision_iters: int = 60,
    **options,
) -> IKResult:
    """Solve IK for one target (pos (3,), quat (4,)) or many (P, 3), (P, 4) in one call.

    Returns an `IKResult` (the chosen start per target, its errors, whether it converged, and an
    `IKStatus` saying why). q0: the robot's current state (dof,) or (P, dof): one start per
    problem, and the converged answer nearest to it is returned (see `IK.__call__` for starts).
    throw=True raises `IKError` naming each problem that did not converge and why. The compiled
    solver is cached per (robot, frame, options): later calls with the same shapes compile
    nothing. Options: the fields of `IKOptions` (starts, keep, iters, tol_pos, tol_rot,
    rot_weight, position_only, prefer, …); keep defaults to min(4, starts). Joint limits are hard:
    every returned q is inside the box. devices: a `jax.sharding.Mesh` or a list of devices to
    split the problems over (see `IK`).

    scene: a `kin.Scene` holding the robot (by name; other robots held at their part of q_scene,
    default home): every returned answer has all the scene's pairs ≥ d_safe [m] apart, or the status
    IN_COLLISION (answers closer are repaired by eSNS with the distances as the top inequality level
    and the pose below it, up to collision_iters iterations: `jcbp.search.collide`); the result's
    min_distance says how far. Not with devices.
    """
    if not isinstance(robot, kin.Robot):
        raise TypeError(f"robot must be a kin.Robot (kin.load, kin.from_file), got {type(robot).__name__}")
    if not isinstance(frame, str):
        raise TypeError(f"frame must be a frame name (str) of robot {robot.name!r}, got {frame!r}")
    unknown = sorted(set(options) - {f.name for f in dataclasses.fields(IKOptions)})
    if unknown:
        raise TypeError(
            f"solve_ik: unknown option {unknown[0]!r}{did_you_mean(unknown[0], [f.name for f in dataclasses.fields(IKOptions)])}; "
            f"options are the fields of IKOptions and the keywords of solve_ik"
        )
    if "starts" in options and "keep" not in options and isinstance(options["starts"], (int, np.integer)):
        options["keep"] = max(1, min(IKOptions.keep, int(options["starts"])))
    opts = IKOptions(**options)
    k = (_fingerprint(robot), frame, opts)
    ik = _CACHE.get(k)
    if ik is None:
        ik = _CACHE[k] = IK(robot, frame, opts)
    out = ik(pos, quat, key=key, q0=q0, dtype=dtype, devices=devices)
    if scene is not None:
        if devices is not None:
            raise ValueError(
                "solve_ik: scene= and devices= cannot be combined (the collision stage runs on one device)"
            )
        out = _collide(ik, k, out, pos, quat, scene, d_safe, q_scene, collision_iters, key, q0)
    if throw and not bool(np.all(np.asarray(out.converged))):
        lines = ik.explain(out, pos)
        more = f"\n… and {len(lines) - 10} more" if len(lines) > 10 else ""
        raise IKError(
            f"{len(lines)} of {np.size(out.converged)} IK problems did not converge:\n" + "\n".join(lines[:10]) + more
        )
    return out
