"""Structure-of-arrays kinematics for the batched IK hot path.

Every quantity is a Python list of scalars, each scalar either a Python float (a constant of the
model, folded at trace time: products with 0 and ±1 vanish) or an array of shape (B,) (one value
per start). All arithmetic is therefore elementwise over the batch, with no dot products and no
LAPACK calls, so XLA fuses a whole iteration into a few loop kernels and float32 is exact float32
arithmetic on every backend (a float32 `dot` on NVIDIA GPUs may run in TF32).

The kinematic conventions are those of `jcbp.kin.model` (MuJoCo's): a body's frame is its parent's
∘ (body_pos, body_quat) ∘ its joints in order; a hinge turns by q − qpos0 about its axis through
its anchor, a slide moves along its axis.
"""

from __future__ import annotations

import numbers

import jax.numpy as jnp
import numpy as np

from ..kin.model import REVOLUTE, Robot

SNAP = 1e-12  # model constants within this of 0 or ±1 are taken as exactly that (rounded rotations)


def _mat(quat) -> np.ndarray:
    """Rotation matrix of a constant quaternion (η, εx, εy, εz), in NumPy float64."""
    w, x, y, z = np.asarray(quat, float) / np.linalg.norm(quat)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def is_const(x) -> bool:
    return isinstance(x, numbers.Real)


def _snap(x: float) -> float:
    x = float(x)
    for v in (0.0, 1.0, -1.0):
        if abs(x - v) < SNAP:
            return v
    return x


def mul(a, b):
    if is_const(a) and is_const(b):
        return a * b
    if is_const(a):
        a, b = b, a
    if is_const(b):
        if b == 0.0:
            return 0.0
        if b == 1.0:
            return a
        if b == -1.0:
            return -a
    return a * b


def add(a, b):
    if is_const(a) and a == 0.0:
        return b
    if is_const(b) and b == 0.0:
        return a
    return a + b


def sub(a, b):
    return add(a, mul(b, -1.0))


def dot(xs, ys):
    out = 0.0
    for x, y in zip(xs, ys):
        out = add(out, mul(x, y))
    return out


def matmul(A, B):
    """3×3 lists: A @ B."""
    return [[dot(A[i], [B[k][j] for k in range(3)]) for j in range(3)] for i in range(3)]


def matvec(A, v):
    return [dot(A[i], v) for i in range(3)]


def cross(a, b):
    return [
        sub(mul(a[1], b[2]), mul(a[2], b[1])),
        sub(mul(a[2], b[0]), mul(a[0], b[2])),
        sub(mul(a[0], b[1]), mul(a[1], b[0])),
    ]


def const_mat(R) -> list:
    return [[_snap(R[i][j]) for j in range(3)] for i in range(3)]


def const_vec(v) -> list:
    return [_snap(x) for x in v]


def _rot_about(axis, c, s):
    """Rodrigues' rotation about a constant unit axis by the angle with cosine c and sine s (B,)."""
    ax = const_vec(axis)
    nz = [i for i in range(3) if ax[i] != 0.0]
    if len(nz) == 1:  # a coordinate axis: the exact matrix, no (1 − c) terms to cancel
        i = nz[0]
        j, k = (i + 1) % 3, (i + 2) % 3
        sg = ax[i]
        R = [[0.0] * 3 for _ in range(3)]
        R[i][i] = 1.0
        R[j][j], R[k][k] = c, c
        R[k][j], R[j][k] = mul(s, sg), mul(s, -sg)
        return R
    x, y, z = ax
    C = 1.0 - c
    S = [[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]]
    return [
        [add(add(c if i == j else 0.0, mul(s, S[i][j])), mul(C, ax[i] * ax[j])) for j in range(3)] for i in range(3)
    ]


def chain(robot: Robot, frame: str):
    """The static data of the kinematic chain from the base to a named frame.

    Returns (base, steps, joints, frame): base = (R, p) of the model in the world, steps a list over
    the chain's bodies of (R_body, p_body, [(joint index, type, axis, anchor, qpos0), ...]) with
    constants as 3×3 / 3 lists, joints the supporting joint indices (DoF order), and frame = (R, p)
    the frame's constant offset in its body.
    """
    fi = robot.frame_index(frame)
    body = robot.frame_body[fi]
    steps = []
    for b in robot.ancestors(body):
        js = [
            (
                j,
                robot.joint_type[j],
                np.asarray(robot.joint_axis[j], float),
                np.asarray(robot.joint_pos[j], float),
                float(robot.qpos0[j]),
            )
            for j in robot.body_joints[b]
        ]
        steps.append((const_mat(_mat(robot.body_quat[b])), const_vec(np.asarray(robot.body_pos[b], float)), js))
    base = (const_mat(_mat(robot.base_quat)), const_vec(np.asarray(robot.base_pos, float)))
    frame_off = (const_mat(_mat(robot.frame_quat[fi])), const_vec(np.asarray(robot.frame_pos[fi], float)))
    return base, steps, tuple(robot.supporting_joints(body)), frame_off


def forward(robot: Robot, chain_data, q):
    """Pose and geometric Jacobian of the chain's frame for a batch of configurations.

    q: list over all DoF of (B,) arrays. Returns R (3×3 list), p (3 list) of the frame in the world,
    and J: 6 rows × dof columns (lists), rows [v; ω], 0.0 for joints that do not support the frame.
    """
    (R, p), steps, _, (R_f, p_f) = chain_data
    axes = {}
    for R_b, p_b, js in steps:
        p = [add(p[i], v) for i, v in enumerate(matvec(R, p_b))]
        R = matmul(R, R_b)
        for j, kind, axis, anchor_b, q0 in js:
            a_w = matvec(R, const_vec(axis))
            anchor_r = matvec(R, const_vec(anchor_b))
            anchor = [add(p[i], anchor_r[i]) for i in range(3)]
            dq = sub(q[j], q0)
            if kind == REVOLUTE:
                R = matmul(R, _rot_about(axis, jnp.cos(dq), jnp.sin(dq)))
                back = matvec(R, const_vec(anchor_b))
                p = [sub(anchor[i], back[i]) for i in range(3)]
            else:
                p = [add(p[i], mul(a_w[i], dq)) for i in range(3)]
            axes[j] = (kind, a_w, anchor)
    off = matvec(R, p_f)
    p = [add(p[i], off[i]) for i in range(3)]
    R = matmul(R, R_f)
    J = [[0.0] * robot.dof for _ in range(6)]
    for j, (kind, a_w, anchor) in axes.items():
        if kind == REVOLUTE:
            lin = cross(a_w, [sub(p[i], anchor[i]) for i in range(3)])
            col = lin + a_w
        else:
            col = a_w + [0.0, 0.0, 0.0]
        for r in range(6):
            J[r][j] = col[r]
    return R, p, J


def rotation_error(R, R_d):
    """Rotation error vector 2 sin(θ/2)·a (3 list) of R R_dᵀ (world frame; θ, a its angle and axis),
    the vector part of the error quaternion doubled: its rate is the world angular velocity ω to
    first order, its norm grows monotonically with θ on [0, π]. R, R_d: 3×3 lists of arrays.
    Computed as vee(E − Eᵀ)/2 / cos(θ/2) with cos(θ/2) = √((1 + tr E)/4), E = R R_dᵀ; only
    +, ×, √ (no atan2), so it lowers to a GPU kernel as it is. θ = π exactly gives 0 (no axis)."""
    E = [[dot(R[i], R_d[j]) for j in range(3)] for i in range(3)]
    v = [0.5 * (E[2][1] - E[1][2]), 0.5 * (E[0][2] - E[2][0]), 0.5 * (E[1][0] - E[0][1])]  # sin θ · a
    h2 = 0.25 * (1.0 + E[0][0] + E[1][1] + E[2][2])  # cos²(θ/2)
    tiny = float(np.finfo(np.float32).tiny)
    inv = 1.0 / jnp.sqrt(jnp.maximum(h2, tiny))
    return [v[0] * inv, v[1] * inv, v[2] * inv]


def cholesky_solve(A, b, eps):
    """Solve A x = b for symmetric positive definite m×m A (list of lists of (B,)), unrolled.
    Pivots are floored at eps (relative to nothing: A carries the damping that keeps it SPD)."""
    m = len(b)
    L = [[0.0] * m for _ in range(m)]
    inv = [0.0] * m
    for i in range(m):
        for j in range(i + 1):
            s = A[i][j]
            for k in range(j):
                s = sub(s, mul(L[i][k], L[j][k]))
            if i == j:
                d = jnp.sqrt(jnp.maximum(s, eps))
                L[i][i] = d
                inv[i] = 1.0 / d
            else:
                L[i][j] = mul(s, inv[j])
    y = [0.0] * m
    for i in range(m):
        s = b[i]
        for k in range(i):
            s = sub(s, mul(L[i][k], y[k]))
        y[i] = mul(s, inv[i])
    x = [0.0] * m
    for i in reversed(range(m)):
        s = y[i]
        for k in range(i + 1, m):
            s = sub(s, mul(L[k][i], x[k]))
        x[i] = mul(s, inv[i])
    return x
