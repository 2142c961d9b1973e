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
from jaxtyping import Array, ArrayLike, Float

from .fk import check_q
from .model import Robot, compile_model
from .quat import quat_mul, quat_to_mat

# A margin this large turns every candidate geom pair into a reported contact, so MJX returns
# the signed distance of all pairs MuJoCo's filters keep (contype/conaffinity, parent, exclude).
DISTANCE_MARGIN = 100.0  # [m]


_WARP_MESSAGES = ("Failed to import warp:", "Failed to import mujoco_warp:")


def _mjx():
    """mujoco.mjx. Its first import prints two lines when its optional Warp backend is absent (jcbp
    does not use Warp): they are filtered out here; anything else it prints passes through. Every
    import of mujoco.mjx in jcbp goes through this function."""
    import contextlib
    import io
    import sys

    if "mujoco.mjx" in sys.modules:
        return sys.modules["mujoco.mjx"]
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        from mujoco import mjx
    rest = [ln for ln in buf.getvalue().splitlines() if not ln.startswith(_WARP_MESSAGES)]
    if rest:
        print("\n".join(rest))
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
        mx = mx.replace(
            body_mass=mx.body_mass.at[1:].multiply(s), body_inertia=mx.body_inertia.at[1:].multiply(s[:, None])
        )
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
def mass_matrix(robot: Robot, q: Float[ArrayLike, " dof"]) -> Float[Array, "dof dof"]:
    """Joint-space inertia matrix M(q) (dof, dof) [kg·m² | kg], from MJX (mj_crb + mj_fullM)."""
    return _smooth_dynamics(robot, q, None, mass=True, bias=False)[0]


@jax.jit
def bias_forces(robot: Robot, q: Float[ArrayLike, " dof"], qd: Float[ArrayLike, " dof"]) -> Float[Array, " dof"]:
    """h(q, q̇) = c(q, q̇) + g(q) (dof,) [N·m | N]: Coriolis, centrifugal and gravity, from MJX (mj_rne)."""
    return _smooth_dynamics(robot, q, qd, mass=False, bias=True)[1]


@jax.jit
def mass_matrix_and_bias(
    robot: Robot, q: Float[ArrayLike, " dof"], qd: Float[ArrayLike, " dof"]
) -> tuple[Float[Array, "dof dof"], Float[Array, " dof"]]:
    """(M(q) (dof, dof), h(q, q̇) (dof,)) from one MJX pass (what a torque-level step needs)."""
    return _smooth_dynamics(robot, q, qd, mass=True, bias=True)


@jax.jit
def gravity_forces(robot: Robot, q: Float[ArrayLike, " dof"]) -> Float[Array, " dof"]:
    """g(q) (dof,): the bias forces at rest."""
    return bias_forces(robot, q, jnp.zeros_like(jnp.asarray(q, dtype=jnp.result_type(float))))


@jax.jit
def forward_dynamics(
    robot: Robot, q: Float[ArrayLike, " dof"], qd: Float[ArrayLike, " dof"], tau: Float[ArrayLike, " dof"]
) -> Float[Array, " dof"]:
    """q̈ = M(q)⁻¹ (τ − h(q, q̇)) (dof,), rigid-body dynamics without contacts, limits or friction."""
    tau = check_q(robot, tau, "tau")
    M, h = mass_matrix_and_bias(robot, q, qd)
    c = jax.scipy.linalg.cho_factor(M)
    return jax.scipy.linalg.cho_solve(c, tau - h)


@jax.jit
def inverse_dynamics(
    robot: Robot, q: Float[ArrayLike, " dof"], qd: Float[ArrayLike, " dof"], qdd: Float[ArrayLike, " dof"]
) -> Float[Array, " dof"]:
    """τ = M(q) q̈ + h(q, q̇) (dof,)."""
    qdd = check_q(robot, qdd, "qdd")
    M, h = mass_matrix_and_bias(robot, q, qd)
    return M @ qdd + h


def _contact(d):
    """MJX's contact arrays (newer MJX keeps them in the JAX implementation's data)."""
    impl = getattr(d, "_impl", None)
    return impl.contact if impl is not None and hasattr(impl, "contact") else d.contact


def _robot_scene(robot: Robot):
    """The robot's own file as a one-robot Scene at the origin: self-distances do not depend on the
    base placement, so the scene is static even when the Robot is traced."""
    return _file_scene(robot.mjcf_path, robot.name)


@functools.lru_cache(maxsize=32)
def _file_scene(path: str, name: str):
    from .model import from_file
    from .scene import Scene
    from .system import System

    return Scene(System((from_file(path, name=name),)))


def collision_pairs(robot: Robot):
    """Geom pairs (P, 2) (geom ids of the robot's scene model, `kin.Scene`) whose distances
    `collision_distances` reports, and their names."""
    return _robot_scene(robot).pairs


def collision_distances(robot: Robot, q: Float[ArrayLike, " dof"]) -> Float[Array, " P"]:
    """Signed distance (P,) [m] of every collision pair of the robot's own model that MuJoCo's
    filters keep (negative = penetration), pair order as `collision_pairs(robot)`: the robot alone
    as a `kin.Scene` (see `kin.scene_distances` for which pairs are exact)."""
    from .scene import scene_distances

    return scene_distances(_robot_scene(robot), check_q(robot, q))
