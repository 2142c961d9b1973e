"""The damped SNS iteration of `search.ik`, the one place of its equations: the pose residual and
its Jacobian, the cost and convergence tests, the saturating damped least-squares step (scalar
form for the kernel, array form for XLA), the posture level, step acceptance."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ... import kin
from .. import _soa
from .options import LIMIT_TOL, POSTURE_EPS, POSTURE_FADE, IKOptions, IKStatus


class _State(NamedTuple):
    """Per start, each field a list of arrays of one shape (the batch: problems × starts, or a
    kernel's block of starts)."""

    q: list  # dof × [rad | m], always inside the joint box
    cost: jax.Array  # ‖W e‖² at q
    lam: jax.Array  # damping λ
    done: jax.Array  # 1.0 once converged (or its problem solved): frozen; float, not bool, for the kernel
    it: jax.Array  # iterations taken while not done (float, for the kernel)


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
    from ...kin.fk import _frame_world, _geometric_jacobian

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
