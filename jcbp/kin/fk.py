"""Forward kinematics, geometric/analytic Jacobians and J̇q̇ of named frames (thesis Sec. 3.2-3.3).

All functions take one configuration q (dof,) and are pure, jit- and vmap-able; the frame name
is static. Batches: `jax.vmap(lambda q: kin.jacobian(robot, q, "flange"))(qs)`.

The tree is walked in MuJoCo's body order (parents before children), unrolled at trace time and
restricted to the bodies the requested frame depends on.
"""

from __future__ import annotations

import functools
import inspect
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .._check import real_array
from .model import PRISMATIC, REVOLUTE, Robot
from .quat import T_prime, mat_to_quat, quat_to_mat


def check_q(robot: Robot, q, what: str = "q"):
    """q as an array of shape (dof,); ValueError naming the robot and its DoF otherwise."""
    q = jnp.asarray(q)
    if q.shape != (robot.dof,):
        hint = " (for a batch, use jax.vmap over the leading axis)" if q.ndim > 1 and q.shape[-1] == robot.dof else ""
        raise ValueError(
            f"robot {robot.name!r} has {robot.dof} DoF: {what} must have shape ({robot.dof},), got {q.shape}{hint}"
        )
    if not jnp.issubdtype(q.dtype, jnp.floating):
        q = q.astype(jnp.result_type(float))
    return q


def _named_arguments(jitted):
    """`jitted` behind a check of its arguments by name, before JAX converts them (whose errors for
    None or a string name no argument): robot a kin.Robot, q / qd real numbers, frame a str. Tracers
    pass (the shapes are checked inside, by `check_q`)."""
    params = list(inspect.signature(jitted).parameters)

    @functools.wraps(jitted)
    def call(*args, **kwargs):
        bound = dict(zip(params, args), **kwargs)
        robot = bound.get("robot")
        if not isinstance(robot, Robot):
            raise TypeError(f"robot must be a kin.Robot (kin.load, kin.from_file), got {type(robot).__name__}")
        for name in ("q", "qd"):
            x = bound.get(name, 0.0)
            if hasattr(x, "dtype"):  # arrays (tracers too): the dtype only, nothing copied to the host
                if np.dtype(x.dtype).kind not in "iuf":
                    raise TypeError(f"{name} must hold real numbers, got dtype {x.dtype}")
            else:
                real_array(name, x)
        if "frame" in bound and not isinstance(bound["frame"], str):
            raise TypeError(f"frame must be a frame name (str) of robot {robot.name!r}, got {bound['frame']!r}")
        return jitted(*args, **kwargs)

    for attr in ("lower", "trace", "eval_shape", "_cache_size", "clear_cache"):
        if hasattr(jitted, attr):
            setattr(call, attr, getattr(jitted, attr))
    return call


# Rotation products in full float32/float64: the default matmul precision of a float32 product on
# NVIDIA GPUs may be TF32 (10-bit mantissa), which put the URDF Panda's float32 FK 4.3e-4 m off
# MuJoCo C on an H200 (5.4e-7 m on the CPU).
HIGHEST = jax.lax.Precision.HIGHEST


def _mm(A, B):
    """3×3 products with any trailing batch dims: (3, 3, *b) @ (3, 3, *b)."""
    return jnp.einsum("ij...,jk...->ik...", A, B, precision=HIGHEST)


def _mv(A, v):
    """(3, 3, *b) @ (3, *b) → (3, *b)."""
    return jnp.einsum("ij...,j...->i...", A, v, precision=HIGHEST)


def _rot_about(axis, angle):
    """R = c I + s S(a) + (1 − c) a aᵀ for a unit axis a (3,); angle (*b,) → (3, 3, *b)."""
    c, s = jnp.cos(angle), jnp.sin(angle)
    x, y, z = axis[0], axis[1], axis[2]
    C = 1 - c
    return jnp.array(
        [
            [c + C * x * x, C * x * y - s * z, C * x * z + s * y],
            [C * x * y + s * z, c + C * y * y, C * y * z - s * x],
            [C * x * z - s * y, C * y * z + s * x, c + C * z * z],
        ]
    )


def _walk(robot: Robot, q, bodies):
    """World rotation/position of each body in `bodies` (a static, ancestor-closed set).

    q: (dof, *b) — one configuration (b = ()) or a batch kept in the trailing axes, so a batch is
    laid out as contiguous vectors (faster on the CPU than vmap's leading batch axis).
    Returns dicts body → R (3, 3, *b), body → p (3, *b), joint → (world axis (3, *b), anchor (3, *b)).
    """
    b_shape = q.shape[1:]
    ones = (1,) * len(b_shape)
    R_base = jnp.broadcast_to(quat_to_mat(jnp.asarray(robot.base_quat)).reshape((3, 3) + ones), (3, 3) + b_shape)
    p_base = jnp.broadcast_to(jnp.asarray(robot.base_pos).reshape((3,) + ones), (3,) + b_shape)
    body_pos = jnp.asarray(robot.body_pos)
    body_quat = jnp.asarray(robot.body_quat)
    joint_axis = jnp.asarray(robot.joint_axis)
    joint_pos = jnp.asarray(robot.joint_pos)
    qpos0 = jnp.asarray(robot.qpos0)
    Rs, ps, joints = {}, {}, {}
    for b in sorted(bodies):
        parent = robot.body_parent[b]
        R_par, p_par = (R_base, p_base) if parent < 0 else (Rs[parent], ps[parent])
        p = p_par + _mv(R_par, body_pos[b])
        R = _mm(R_par, quat_to_mat(body_quat[b]))
        for j in robot.body_joints[b]:
            axis_w = _mv(R, joint_axis[j])
            dq = q[j] - qpos0[j]
            anchor = p + _mv(R, joint_pos[j])
            if robot.joint_type[j] == REVOLUTE:
                R = _mm(R, _rot_about(joint_axis[j], dq))
                p = anchor - _mv(R, joint_pos[j])
            else:
                p = p + axis_w * dq
            joints[j] = (axis_w, anchor)
        Rs[b], ps[b] = R, p
    return Rs, ps, joints


def _closure(robot: Robot, body_list):
    out = set()
    for b in body_list:
        out.update(robot.ancestors(b))
    return out


def _frame_world(robot: Robot, q, fi: int, point=None):
    """(R_world_frame (3, 3, *b), p_world_point (3, *b), joints dict) for frame index fi."""
    b = robot.frame_body[fi]
    Rs, ps, joints = _walk(robot, q, _closure(robot, [b]))
    R = _mm(Rs[b], quat_to_mat(jnp.asarray(robot.frame_quat[fi])))
    p = ps[b] + _mv(Rs[b], jnp.asarray(robot.frame_pos[fi]))
    if point is not None:
        p = p + _mv(R, jnp.asarray(point))
    return R, p, joints


def _geometric_jacobian(robot: Robot, fi: int, p_world, joints):
    """(6, dof, *b): columns [a × (p − anchor); a] for hinges, [a; 0] for slides, 0 for joints not
    supporting the frame."""
    support = set(robot.supporting_joints(robot.frame_body[fi]))
    zero = jnp.zeros((6,) + p_world.shape[1:], dtype=p_world.dtype)
    cols = []
    for j in range(robot.dof):
        if j not in support:
            cols.append(zero)
            continue
        axis_w, anchor = joints[j]
        if robot.joint_type[j] == REVOLUTE:
            cols.append(jnp.concatenate([jnp.cross(axis_w, p_world - anchor, axis=0), axis_w]))
        else:
            cols.append(jnp.concatenate([axis_w, zero[:3]]))
    return jnp.stack(cols, axis=1)


@_named_arguments
@partial(jax.jit, static_argnames=("frame",))
def frame_pose(robot: Robot, q: Float[ArrayLike, " dof"], frame: str) -> tuple[Float[Array, " 3"], Float[Array, " 4"]]:
    """Pose of a named frame: position (3,) [m] and unit quaternion (η, εx, εy, εz) (4,), η ≥ 0."""
    q = check_q(robot, q)
    R, p, _ = _frame_world(robot, q, robot.frame_index(frame))
    return p, mat_to_quat(R)


@_named_arguments
@partial(jax.jit, static_argnames=("frame",))
def frame_transform(
    robot: Robot, q: Float[ArrayLike, " dof"], frame: str
) -> tuple[Float[Array, "3 3"], Float[Array, " 3"]]:
    """Rotation R_world_frame (3, 3) and position p_world_frame (3,) of a named frame."""
    q = check_q(robot, q)
    R, p, _ = _frame_world(robot, q, robot.frame_index(frame))
    return R, p


@_named_arguments
@jax.jit
def frame_poses(robot: Robot, q: Float[ArrayLike, " dof"]) -> tuple[Float[Array, "nf 3"], Float[Array, "nf 4"]]:
    """Poses of all named frames (robot.frame_names order): positions (nf, 3), quaternions (nf, 4)."""
    q = check_q(robot, q)
    Rs, ps, _ = _walk(robot, q, set(range(len(robot.body_names))))
    fb = list(robot.frame_body)
    R_b = jnp.stack([Rs[b] for b in fb])
    p_b = jnp.stack([ps[b] for b in fb])
    R_f = jnp.matmul(R_b, jax.vmap(quat_to_mat)(jnp.asarray(robot.frame_quat)), precision=HIGHEST)
    p_f = p_b + jnp.einsum("fij,fj->fi", R_b, jnp.asarray(robot.frame_pos), precision=HIGHEST)
    return p_f, jax.vmap(mat_to_quat)(R_f)


# Batch sizes for which the trailing-axis layout beat vmap on the CPU (2-core x86_64, float32,
# iiwa7 flange; benchmarks/kin_fk_jacobian.py, BENCHMARKS.md): 1024 and 10⁴ yes; 64 and 10⁵ no.
TRAILING_LAYOUT_BATCH = (512, 50_000)


@_named_arguments
@partial(jax.jit, static_argnames=("frame", "layout"))
def batch_pose_and_jacobian(
    robot: Robot,
    qs: Float[ArrayLike, "B dof"],
    frame: str,
    point: Float[ArrayLike, " 3"] | None = None,
    layout: str = "auto",
) -> tuple[Float[Array, "B 3"], Float[Array, "B 4"], Float[Array, "B 6 dof"]]:
    """Batched `pose_and_jacobian`: qs (B, dof) → positions (B, 3), quaternions (B, 4), J (B, 6, dof).

    Same numbers as `jax.vmap(pose_and_jacobian)` in either layout: "vmap" (batch in the leading
    axis) or "trailing" (batch kept in the trailing axis, i.e. contiguous vectors per scalar of the
    tree walk). "auto" takes "trailing" on the CPU for B in TRAILING_LAYOUT_BATCH, where it measured
    faster, and "vmap" otherwise.
    """
    qs = jnp.asarray(qs)
    if qs.ndim != 2 or qs.shape[1] != robot.dof:
        raise ValueError(
            f"robot {robot.name!r} has {robot.dof} DoF: qs must have shape (B, {robot.dof}), got {qs.shape}"
        )
    if layout not in ("auto", "vmap", "trailing"):
        raise ValueError(f"layout must be 'auto', 'vmap' or 'trailing', got {layout!r}")
    if not jnp.issubdtype(qs.dtype, jnp.floating):
        qs = qs.astype(jnp.result_type(float))
    if layout == "auto":
        lo, hi = TRAILING_LAYOUT_BATCH
        layout = "trailing" if jax.default_backend() == "cpu" and lo <= qs.shape[0] <= hi else "vmap"
    fi = robot.frame_index(frame)
    if layout == "vmap":

        def one(q):
            R, p, joints = _frame_world(robot, q, fi, point)
            return p, mat_to_quat(R), _geometric_jacobian(robot, fi, p, joints)

        return jax.vmap(one)(qs)
    R, p, joints = _frame_world(robot, qs.T, fi, point)
    J = _geometric_jacobian(robot, fi, p, joints)
    return p.T, mat_to_quat(R).T, jnp.moveaxis(J, -1, 0)


def reach(robot: Robot, frame: str) -> tuple[np.ndarray, float]:
    """(base point a₁ (3,) [m], bound r [m]): for every configuration, ‖p_frame(q) − a₁‖ ≤ r.

    a₁ is the anchor of the first joint on the chain to `frame` (fixed: nothing moves before it).
    Along the chain the distance between consecutive joint anchors is constant under revolute
    motion (both points are fixed in one body), so by the triangle inequality r is the sum of
    those distances (and the last anchor's to the frame) at q = qpos0, plus each prismatic
    joint's largest travel from qpos0 within its limits (inf for an unlimited one). A target
    farther than r from a₁ is out of reach whatever the solver does (`search.IKStatus.UNREACHABLE`)."""
    fi = robot.frame_index(frame)
    q = np.asarray(robot.qpos0, np.float64)
    with jax.ensure_compile_time_eval():
        _, p, joints = _frame_world(robot, jnp.asarray(q), fi)
    p = np.asarray(p, np.float64)
    chain = sorted(joints)
    if not chain:
        return p, 0.0
    pts = [np.asarray(joints[j][1], np.float64) for j in chain] + [p]
    r = float(sum(np.linalg.norm(b - a) for a, b in zip(pts[:-1], pts[1:])))
    for j in chain:
        if robot.joint_type[j] != REVOLUTE:
            lo, hi = float(robot.q_min[j]) - q[j], float(robot.q_max[j]) - q[j]
            r += max(abs(lo), abs(hi))
    return pts[0], r


@_named_arguments
@jax.jit
def body_transforms(robot: Robot, q: Float[ArrayLike, " dof"]) -> tuple[Float[Array, "nb 3 3"], Float[Array, "nb 3"]]:
    """World rotations (nb, 3, 3) and positions (nb, 3) of all bodies (robot.body_names order)."""
    q = check_q(robot, q)
    nb = len(robot.body_names)
    Rs, ps, _ = _walk(robot, q, set(range(nb)))
    return jnp.stack([Rs[b] for b in range(nb)]), jnp.stack([ps[b] for b in range(nb)])


@_named_arguments
@partial(jax.jit, static_argnames=("frame",))
def jacobian(
    robot: Robot, q: Float[ArrayLike, " dof"], frame: str, point: Float[ArrayLike, " 3"] | None = None
) -> Float[Array, "6 dof"]:
    """Geometric Jacobian J (6, dof) in the world frame, rows [v; ω], of a named frame's origin,
    or of `point` (3,) [m] given in that frame's coordinates (a point fixed on the frame)."""
    q = check_q(robot, q)
    fi = robot.frame_index(frame)
    _, p, joints = _frame_world(robot, q, fi, point)
    return _geometric_jacobian(robot, fi, p, joints)


@_named_arguments
@jax.jit
def frame_jacobians(robot: Robot, q: Float[ArrayLike, " dof"]) -> Float[Array, "nf 6 dof"]:
    """Geometric Jacobians (nf, 6, dof) of all named frames' origins (robot.frame_names order), one tree walk."""
    q = check_q(robot, q)
    Rs, ps, joints = _walk(robot, q, set(range(len(robot.body_names))))
    out = []
    for fi, b in enumerate(robot.frame_body):
        p = ps[b] + jnp.matmul(Rs[b], jnp.asarray(robot.frame_pos[fi]), precision=HIGHEST)
        out.append(_geometric_jacobian(robot, fi, p, joints))
    return jnp.stack(out)


@_named_arguments
@partial(jax.jit, static_argnames=("frame",))
def pose_and_jacobian(
    robot: Robot, q: Float[ArrayLike, " dof"], frame: str, point: Float[ArrayLike, " 3"] | None = None
) -> tuple[Float[Array, " 3"], Float[Array, " 4"], Float[Array, "6 dof"]]:
    """(position (3,), quaternion (4,), J (6, dof)) from one tree walk."""
    q = check_q(robot, q)
    fi = robot.frame_index(frame)
    R, p, joints = _frame_world(robot, q, fi, point)
    return p, mat_to_quat(R), _geometric_jacobian(robot, fi, p, joints)


@_named_arguments
@partial(jax.jit, static_argnames=("frame",))
def analytic_jacobian(
    robot: Robot, q: Float[ArrayLike, " dof"], frame: str, point: Float[ArrayLike, " 3"] | None = None
) -> Float[Array, "7 dof"]:
    """Analytic Jacobian J_a = ∂f/∂q (7, dof) of p = [p_p; p_o] (3.5); J_a = T' J by (3.7)."""
    p, quat, J = pose_and_jacobian(robot, q, frame, point)
    return T_prime(quat) @ J


@_named_arguments
@partial(jax.jit, static_argnames=("frame",))
def jdot_qdot(
    robot: Robot,
    q: Float[ArrayLike, " dof"],
    qd: Float[ArrayLike, " dof"],
    frame: str,
    point: Float[ArrayLike, " 3"] | None = None,
) -> Float[Array, " 6"]:
    """J̇ q̇ (6,) of a frame (or point on it): the acceleration of the point with q̈ = 0, [a; α].

    Computed as the directional derivative of J along q̇ (one JVP), times q̇.
    """
    q = check_q(robot, q)
    qd = check_q(robot, qd, "qd")
    _, Jdot = jax.jvp(lambda x: jacobian(robot, x, frame, point), (q,), (qd,))
    return Jdot @ qd


def check_configuration(robot: Robot, q, tol: float = 0.0):
    """Host-side check of a concrete q: ValueError on wrong shape, NaN/inf, or values outside
    [q_min − tol, q_max + tol], naming the joints. Returns q as a float64 NumPy array."""
    q = np.asarray(q, dtype=np.float64)
    check_q(robot, q)
    if not np.all(np.isfinite(q)):
        raise ValueError(
            f"robot {robot.name!r}: q has non-finite entries at joints "
            f"{[robot.joint_names[i] for i in np.flatnonzero(~np.isfinite(q))]}"
        )
    lo, hi = np.asarray(robot.q_min) - tol, np.asarray(robot.q_max) + tol
    out = np.flatnonzero((q < lo) | (q > hi))
    if out.size:
        raise ValueError(
            f"robot {robot.name!r}: q outside the joint limits at "
            + ", ".join(f"{robot.joint_names[i]}={q[i]:.4g} ∉ [{lo[i]:.4g}, {hi[i]:.4g}]" for i in out)
        )
    return q


__all__ = [
    "PRISMATIC",
    "REVOLUTE",
    "analytic_jacobian",
    "batch_pose_and_jacobian",
    "body_transforms",
    "check_configuration",
    "check_q",
    "frame_jacobians",
    "frame_pose",
    "frame_poses",
    "frame_transform",
    "jacobian",
    "jdot_qdot",
    "pose_and_jacobian",
]
