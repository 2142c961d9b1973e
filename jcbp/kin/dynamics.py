"""MJX bridge: M(q), bias forces h = c(q, q̇) + g(q), forward dynamics, collision distances.

The MJX model is built from the same file as the `Robot` (cached per file and dtype); the
robot's base placement is applied to the MJX model's root bodies, so gravity and contacts see
the robot where it stands.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from .fk import check_q
from .model import Robot, compile_model
from .quat import quat_mul, quat_to_mat

# A margin this large turns every candidate geom pair into a reported contact, so MJX returns
# the signed distance of all pairs MuJoCo's filters keep (contype/conaffinity, parent, exclude).
DISTANCE_MARGIN = 100.0  # [m]


def _mjx():
    from mujoco import mjx  # prints that its optional Warp backend is absent; it is not used

    return mjx


@functools.lru_cache(maxsize=32)
def _mjx_model(path: str, x64: bool, distance: bool = False):
    mjx = _mjx()
    m = compile_model(path)
    if distance:
        import copy

        m = copy.copy(m)
        m.geom_margin[:] = DISTANCE_MARGIN
    with jax.ensure_compile_time_eval():  # may be first called while tracing; cache concrete arrays
        return mjx.put_model(m)


def mjx_model(robot: Robot, distance: bool = False):
    """The MJX model of the robot's file, with the robot's base placement applied."""
    mx = _mjx_model(robot.mjcf_path, bool(jax.config.jax_enable_x64), distance)
    roots = [b for b, p in enumerate(robot.body_parent) if p < 0]
    base_q = jnp.asarray(robot.base_quat)
    R = quat_to_mat(base_q)
    ids = np.array(roots) + 1  # MuJoCo body 0 is the world
    pos = mx.body_pos.at[ids].set(jnp.asarray(robot.base_pos) + mx.body_pos[ids] @ R.T)
    quat = mx.body_quat.at[ids].set(jax.vmap(lambda qb: quat_mul(base_q, qb))(mx.body_quat[ids]))
    mx = mx.replace(body_pos=pos, body_quat=quat)
    if robot.mass_scale is not None:
        s = jnp.asarray(robot.mass_scale, dtype=mx.body_mass.dtype)
        mx = mx.replace(body_mass=mx.body_mass.at[1:].multiply(s),
                        body_inertia=mx.body_inertia.at[1:].multiply(s[:, None]))
    return mx


def _data(robot: Robot, mx, q, qd=None):
    mjx = _mjx()
    d = mjx.make_data(mx)
    n = robot.dof
    if mx.nq != n:
        raise ValueError(f"{robot.mjcf_path}: MJX model has nq = {mx.nq}, robot {robot.name!r} has {n} DoF")
    d = d.replace(qpos=q.astype(d.qpos.dtype))
    if qd is not None:
        d = d.replace(qvel=qd.astype(d.qvel.dtype))
    return d


def _smooth_dynamics(robot: Robot, q, qd, mass: bool, bias: bool):
    """One MJX pass: kinematics, then mj_crb (for M) and/or mj_comVel + mj_rne (for h)."""
    mjx = _mjx()
    q = check_q(robot, q)
    qd = None if qd is None else check_q(robot, qd, "qd")
    mx = mjx_model(robot)
    d = _data(robot, mx, q, qd)
    d = mjx.com_pos(mx, mjx.kinematics(mx, d))
    M = h = None
    if mass:
        M = mjx.full_m(mx, mjx.crb(mx, d))
    if bias:
        h = mjx.rne(mx, mjx.com_vel(mx, d)).qfrc_bias
    return M, h


@jax.jit
def mass_matrix(robot: Robot, q):
    """Joint-space inertia matrix M(q) (dof, dof) [kg·m² | kg], from MJX (mj_crb + mj_fullM)."""
    return _smooth_dynamics(robot, q, None, mass=True, bias=False)[0]


@jax.jit
def bias_forces(robot: Robot, q, qd):
    """h(q, q̇) = c(q, q̇) + g(q) (dof,) [N·m | N]: Coriolis, centrifugal and gravity, from MJX (mj_rne)."""
    return _smooth_dynamics(robot, q, qd, mass=False, bias=True)[1]


@jax.jit
def mass_matrix_and_bias(robot: Robot, q, qd):
    """(M(q) (dof, dof), h(q, q̇) (dof,)) from one MJX pass (what a torque-level step needs)."""
    return _smooth_dynamics(robot, q, qd, mass=True, bias=True)


@jax.jit
def gravity_forces(robot: Robot, q):
    """g(q) (dof,): the bias forces at rest."""
    return bias_forces(robot, q, jnp.zeros_like(jnp.asarray(q, dtype=jnp.result_type(float))))


@jax.jit
def forward_dynamics(robot: Robot, q, qd, tau):
    """q̈ = M(q)⁻¹ (τ − h(q, q̇)) (dof,), rigid-body dynamics without contacts, limits or friction."""
    tau = check_q(robot, tau, "tau")
    M, h = mass_matrix_and_bias(robot, q, qd)
    c = jax.scipy.linalg.cho_factor(M)
    return jax.scipy.linalg.cho_solve(c, tau - h)


@jax.jit
def inverse_dynamics(robot: Robot, q, qd, qdd):
    """τ = M(q) q̈ + h(q, q̇) (dof,)."""
    qdd = check_q(robot, qdd, "qdd")
    M, h = mass_matrix_and_bias(robot, q, qd)
    return M @ qdd + h


def _contact(d):
    """MJX's contact arrays (newer MJX keeps them in the JAX implementation's data)."""
    impl = getattr(d, "_impl", None)
    return impl.contact if impl is not None and hasattr(impl, "contact") else d.contact


@functools.lru_cache(maxsize=32)
def _contact_layout(path: str, x64: bool):
    """Static map from MJX contact slots to geom pairs: (pairs (P, 2), slot → pair index (C,))."""
    mjx = _mjx()
    mx = _mjx_model(path, x64, True)
    with jax.ensure_compile_time_eval():
        d = mjx.make_data(mx)
        d = mjx.collision(mx, mjx.kinematics(mx, d))
    geom = np.asarray(_contact(d).geom)
    pairs, slot = np.unique(np.sort(geom, axis=1), axis=0, return_inverse=True)
    return pairs, slot.reshape(-1)


def collision_pairs(robot: Robot):
    """Geom pairs (P, 2) (MuJoCo geom ids) whose distance `collision_distances` reports, and their names."""
    import mujoco

    pairs, _ = _contact_layout(robot.mjcf_path, bool(jax.config.jax_enable_x64))
    m = compile_model(robot.mjcf_path)
    names = [
        (mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, int(a)) or f"geom{a}",
         mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, int(b)) or f"geom{b}")
        for a, b in pairs
    ]
    return pairs, names


@jax.jit
def collision_distances(robot: Robot, q):
    """Signed distance (P,) [m] of every collision pair MuJoCo's filters keep (negative = penetration),
    from MJX's narrow phase; pair order as `collision_pairs(robot)`.

    Exact (= MuJoCo C `mj_geomDistance`) for sphere/capsule pairs, which is all the zoo's arm links
    use. For a pair with a box, MJX resolves only contact: the value is exact when the geoms touch
    or penetrate and is a positive placeholder (1 m) when they are apart.
    """
    mjx = _mjx()
    q = check_q(robot, q)
    pairs, slot = _contact_layout(robot.mjcf_path, bool(jax.config.jax_enable_x64))
    mx = mjx_model(robot, distance=True)
    d = _data(robot, mx, q)
    d = mjx.collision(mx, mjx.kinematics(mx, d))
    return jax.ops.segment_min(_contact(d).dist, jnp.asarray(slot), num_segments=len(pairs))
