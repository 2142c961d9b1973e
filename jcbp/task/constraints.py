"""Constraints e(q, p, t) between primitives (thesis Ch. 2-3), and their linearisation by autodiff.

A `Constraint` is a plain JAX function `fn(poses, q, t) → (m,)` of the PoC poses (a dict
(robot, frame) → (position (3,), quaternion (4,))), the stacked system configuration q and the
time t, with a kind: equality (e = 0) or inequality (lower ≤ e ≤ upper). The built-ins below are
made with the same mechanism as user constraints: `Constraint(fn, dim, pocs, ...)`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .. import kin
from ..kin.quat import T_prime, pose_error
from .geometry import Cylinder, Frame, Line, Plane, Point, Segment, Sphere, pocs_of, resolve

EQUALITY = "equality"
INEQUALITY = "inequality"
XYZ = ("x", "y", "z")


@dataclass(frozen=True)
class Constraint:
    """e(poses, q, t) (dim,) with kind EQUALITY (e = 0) or INEQUALITY (lower ≤ e ≤ upper, ±inf allowed).

    pocs: the (robot, frame) PoCs whose poses fn reads. robots: robots whose joints fn reads
    directly through q (E_q ≠ 0), checked against the System. bound_on: "value" (the bounds are on
    e, shaped into velocity/acceleration bounds by references.py) or "velocity" / "acceleration"
    (the bounds apply directly to ė = J_c q̇ + e_t or to ë, e.g. joint speed limits, the elbow
    velocity bound of 4.3.5-A). unit: the unit of e (figures label their axes with it; ė is in
    unit/s); row_names: a label per row (the collision pairs, the joints, x/y/z), or () for none.
    """

    fn: Callable
    dim: int
    pocs: tuple = ()
    kind: str = EQUALITY
    lower: np.ndarray | None = None
    upper: np.ndarray | None = None
    name: str = "constraint"
    robots: tuple = field(default=())
    bound_on: str = "value"
    unit: str = ""
    row_names: tuple = ()

    def __post_init__(self):
        if self.row_names and len(self.row_names) != self.dim:
            raise ValueError(f"{self.name}: {len(self.row_names)} row_names for {self.dim} rows")
        if self.bound_on not in ("value", "velocity", "acceleration"):
            raise ValueError(
                f"{self.name}: bound_on must be 'value', 'velocity' or 'acceleration', got {self.bound_on!r}"
            )
        if self.bound_on != "value" and self.kind != INEQUALITY:
            raise ValueError(f"{self.name}: bounds on the {self.bound_on} need kind {INEQUALITY!r}")
        if self.kind not in (EQUALITY, INEQUALITY):
            raise ValueError(f"{self.name}: kind must be {EQUALITY!r} or {INEQUALITY!r}, got {self.kind!r}")
        if self.kind == INEQUALITY:
            lo = np.broadcast_to(
                np.asarray(-np.inf if self.lower is None else self.lower, dtype=np.float64), (self.dim,)
            )
            hi = np.broadcast_to(
                np.asarray(np.inf if self.upper is None else self.upper, dtype=np.float64), (self.dim,)
            )
            if np.any(np.isnan(lo)) or np.any(np.isnan(hi)) or np.any(lo > hi):
                raise ValueError(f"{self.name}: lower {lo} > upper {hi} (or NaN)")
            object.__setattr__(self, "lower", lo.copy())
            object.__setattr__(self, "upper", hi.copy())


def _require(prim, types, cname, other):
    if not isinstance(prim, types):
        names = "/".join(t.__name__ for t in types)
        raise TypeError(f"{cname} needs a {names}, got {type(prim).__name__} (with {type(other).__name__})")


def coincident(a: Point, b: Point) -> Constraint:
    """Point–point coincidence, e = A − B (3,)."""
    _require(a, (Point,), "coincident", b)
    _require(b, (Point,), "coincident", a)
    return Constraint(
        lambda poses, q, t: resolve(a, poses, t) - resolve(b, poses, t),
        3,
        pocs_of(a, b),
        name="coincident",
        unit="m",
        row_names=XYZ,
    )


def _orthonormal_complement(d):
    """Two unit vectors (2, 3) orthogonal to unit d, smooth away from the switch of helper axis."""
    helper = jnp.where(jnp.abs(d[0]) < 0.9, jnp.array([1.0, 0.0, 0.0]), jnp.array([0.0, 1.0, 0.0]))
    u = jnp.cross(d, helper)
    u = u / jnp.linalg.norm(u)
    return jnp.stack([u, jnp.cross(d, u)])


def point_on_line(p: Point, line: Line) -> Constraint:
    """Point–line coincidence (2.2): null(dᵀ)(P − O) (2,), d the line's unit direction."""
    _require(p, (Point,), "point_on_line", line)
    _require(line, (Line,), "point_on_line", p)

    def fn(poses, q, t):
        o, d = resolve(line, poses, t)
        return _orthonormal_complement(d) @ (resolve(p, poses, t) - o)

    return Constraint(fn, 2, pocs_of(p, line), name="point_on_line", unit="m", row_names=("u₁", "u₂"))


def signed_distance(p: Point, plane: Plane, lower=0.0, upper=np.inf) -> Constraint:
    """SignedDistance(P, Π) = n·(P − O) within [lower, upper] [m] (2.6b-d); lower = upper makes it
    an equality (point on plane)."""
    _require(p, (Point,), "signed_distance", plane)
    _require(plane, (Plane,), "signed_distance", p)

    def fn(poses, q, t):
        o, n = resolve(plane, poses, t)
        return jnp.atleast_1d(n @ (resolve(p, poses, t) - o))

    if np.isfinite(lower) and lower == upper:
        return Constraint(
            lambda poses, q, t: fn(poses, q, t) - lower, 1, pocs_of(p, plane), name="point_on_plane", unit="m"
        )
    return Constraint(fn, 1, pocs_of(p, plane), INEQUALITY, lower, upper, name="signed_distance", unit="m")


def inside_sphere(p: Point, sphere: Sphere, radius: Callable | None = None) -> Constraint:
    """(3.39)-(3.40): e = ‖P − P_d(t)‖ − d_d(t) ≤ 0; `radius(t)` overrides the sphere's fixed radius."""
    _require(p, (Point,), "inside_sphere", sphere)
    _require(sphere, (Sphere,), "inside_sphere", p)

    def fn(poses, q, t):
        c, r = resolve(sphere, poses, t)
        r = r if radius is None else radius(t)
        return jnp.atleast_1d(jnp.linalg.norm(resolve(p, poses, t) - c) - r)

    return Constraint(fn, 1, pocs_of(p, sphere), INEQUALITY, -np.inf, 0.0, name="inside_sphere", unit="m")


def point_distance(a: Point, b: Point, lower=0.0, upper=np.inf) -> Constraint:
    """lower ≤ ‖A − B‖ ≤ upper [m] (a stand-off, a reach); lower = upper > 0 makes it an equality.
    The norm is not differentiable at A = B: keep lower > 0 or the points apart."""
    _require(a, (Point,), "point_distance", b)
    _require(b, (Point,), "point_distance", a)

    def fn(poses, q, t):
        return jnp.atleast_1d(jnp.linalg.norm(resolve(a, poses, t) - resolve(b, poses, t)))

    if np.isfinite(lower) and lower == upper:
        return Constraint(
            lambda poses, q, t: fn(poses, q, t) - lower, 1, pocs_of(a, b), name="point_distance", unit="m"
        )
    return Constraint(fn, 1, pocs_of(a, b), INEQUALITY, lower, upper, name="point_distance", unit="m")


ANGLE_CLIP = 1.0 - 1e-12  # asin' is unbounded at ±1 (line along the normal): the argument is clipped


def angle_line_plane(line: Line, plane: Plane, alpha_min: float) -> Constraint:
    """(2.4): α = asin(d·n) ≥ α_min [rad], written as e = α − α_min ≥ 0."""
    _require(line, (Line,), "angle_line_plane", plane)
    _require(plane, (Plane,), "angle_line_plane", line)

    def fn(poses, q, t):
        _, d = resolve(line, poses, t)
        _, n = resolve(plane, poses, t)
        return jnp.atleast_1d(jnp.arcsin(jnp.clip(d @ n, -ANGLE_CLIP, ANGLE_CLIP)) - alpha_min)

    return Constraint(fn, 1, pocs_of(line, plane), INEQUALITY, 0.0, np.inf, name="angle_line_plane", unit="rad")


def equal_distances(points, centre: Point) -> Constraint:
    """(3.43): ‖P_i − C‖ − ‖P_{i+1} − C‖ = 0 for consecutive points (len(points) − 1 rows)."""
    if len(points) < 2:
        raise ValueError("equal_distances needs at least two points")
    for p in (*points, centre):
        _require(p, (Point,), "equal_distances", centre)

    def fn(poses, q, t):
        c = resolve(centre, poses, t)
        d = jnp.stack([jnp.linalg.norm(resolve(p, poses, t) - c) for p in points])
        return d[:-1] - d[1:]

    return Constraint(fn, len(points) - 1, pocs_of(*points, centre), name="equal_distances", unit="m")


POSE_UNIT = "m (x, y, z), 1 (ε)"  # pose_error: position [m], then the quaternion error vector
POSE_ROWS = ("x", "y", "z", "εx", "εy", "εz")


def coincident_frames(frame: Frame, target: Frame) -> Constraint:
    """Frame–frame coincidence: e = pose_error(frame, target) (6,) of (4.54)-(4.55), position error
    then the orientation error of the quaternions (zero iff the frames coincide)."""
    _require(frame, (Frame,), "coincident_frames", target)
    _require(target, (Frame,), "coincident_frames", frame)

    def fn(poses, q, t):
        pos, quat = resolve(frame, poses, t)
        pos_d, quat_d = resolve(target, poses, t)
        return pose_error(pos, quat, pos_d, quat_d)

    return Constraint(fn, 6, pocs_of(frame, target), name="coincident_frames", unit=POSE_UNIT, row_names=POSE_ROWS)


def cartesian_pose(poc: tuple, pos_d: Callable, quat_d: Callable) -> Constraint:
    """Classic IK as a constraint (3.3.2): the PoC frame coincides with the goal p_d(t), (4.54)-(4.55)."""
    c = coincident_frames(
        Frame(np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]), poc=poc),
        Frame(
            np.zeros(3),
            np.array([1.0, 0.0, 0.0, 0.0]),
            motion=lambda t: (jnp.asarray(pos_d(t)), jnp.asarray(quat_d(t))),
        ),
    )
    return Constraint(c.fn, 6, (poc,), name="cartesian_pose", unit=POSE_UNIT, row_names=POSE_ROWS)


def joint_target(system: kin.System, robot: str, q_d: Callable) -> Constraint:
    """e = q_r − q_d(t) (dof_r,) for one robot of the system (3.3.2: J_c = I on its columns)."""
    sl = system.slice(robot)
    n = sl.stop - sl.start
    return Constraint(
        lambda poses, q, t: q[sl] - jnp.asarray(q_d(t)),
        n,
        (),
        name="joint_target",
        robots=(robot,),
        unit=_joint_unit(system.robot(robot)),
        row_names=system.robot(robot).joint_names,
    )


def _joint_unit(robot) -> str:
    kinds = {"rad" if t == kin.REVOLUTE else "m" for t in robot.joint_type}
    return " | ".join(sorted(kinds))


def joint_position_limits(system: kin.System, robot: str) -> Constraint:
    """q_min ≤ q_r ≤ q_max as inequality rows (e = q_r, C = I on the robot's columns)."""
    sl = system.slice(robot)
    r = system.robot(robot)
    return Constraint(
        lambda poses, q, t: q[sl],
        r.dof,
        (),
        INEQUALITY,
        r.q_min,
        r.q_max,
        name="joint_position_limits",
        robots=(robot,),
        unit=_joint_unit(r),
        row_names=r.joint_names,
    )


def _joint_rate_limits(system: kin.System, robot: str, bound_on: str) -> Constraint:
    """±(q̇_max | q̈_max) as rows on e = q_r, bounding its velocity or acceleration."""
    sl, r = system.slice(robot), system.robot(robot)
    lim = r.qd_max if bound_on == "velocity" else r.qdd_max
    return Constraint(
        lambda poses, q, t: q[sl],
        r.dof,
        (),
        INEQUALITY,
        -lim,
        lim,
        name=f"joint_{bound_on}_limits",
        robots=(robot,),
        bound_on=bound_on,
        unit=_joint_unit(r),
        row_names=r.joint_names,
    )


def joint_velocity_limits(system: kin.System, robot: str) -> Constraint:
    """−q̇_max ≤ q̇_r ≤ q̇_max as rows on e = q_r with bound_on="velocity"."""
    return _joint_rate_limits(system, robot, "velocity")


def joint_acceleration_limits(system: kin.System, robot: str) -> Constraint:
    """−q̈_max ≤ q̈_r ≤ q̈_max as rows on e = q_r with bound_on="acceleration"."""
    return _joint_rate_limits(system, robot, "acceleration")


def self_collision(system: kin.System, robot: str, d_min: float = 0.01) -> Constraint:
    """Signed distances of every collision pair of the robot's own model ≥ d_min [m]
    (`kin.collision_distances`: the robot alone as a `kin.Scene`; J_c by autodiff). Box–box pairs
    report a constant placeholder while apart (see `kin.scene`), so their rows act only on contact.
    For obstacles and the other robots use `collision(scene)`."""
    if not np.isfinite(d_min):
        raise ValueError(f"self_collision: d_min must be finite, got {d_min}")
    sl, r = system.slice(robot), system.robot(robot)
    names = kin.collision_pairs(r)[1]
    return Constraint(
        lambda poses, q, t: kin.collision_distances(r, q[sl]),
        len(names),
        (),
        INEQUALITY,
        d_min,
        np.inf,
        name="self_collision",
        robots=(robot,),
        unit="m",
        row_names=tuple(f"{a} – {b}" for a, b in names),
    )


def collision(scene: kin.Scene, d_min: float = 0.01) -> Constraint:
    """Signed distances of every geom pair of the scene (robot–obstacle, robot–robot, each robot's
    own pairs) ≥ d_min [m], from `kin.scene_distances`; J_c by autodiff. The scene's System must be
    the task's System (same robots, same order)."""
    if not np.isfinite(d_min):
        raise ValueError(f"collision: d_min must be finite, got {d_min}")
    names = scene.pairs[1]
    return Constraint(
        lambda poses, q, t: kin.scene_distances(scene, q),
        len(names),
        (),
        INEQUALITY,
        d_min,
        np.inf,
        name="collision",
        robots=scene.system.names,
        unit="m",
        row_names=tuple(f"{a} – {b}" for a, b in names),
    )


def link_velocity(poc: tuple, axis, upper=np.inf, lower=-np.inf) -> Constraint:
    """lower ≤ aᵀ ṗ_p ≤ upper [m/s] for a frame's velocity along a world axis a (the elbow
    y-velocity ≤ 0.35 m/s of 4.3.5-A): e = aᵀ p_p with bound_on="velocity"."""
    a = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
    return Constraint(
        lambda poses, q, t: jnp.atleast_1d(poses[poc][0] @ a),
        1,
        (poc,),
        INEQUALITY,
        lower,
        upper,
        name="link_velocity",
        bound_on="velocity",
        unit="m",
    )


def parallel(line: Line, segment: Segment) -> Constraint:
    """(2.6a): null(d_Lᵀ) d_P1P2 = 0 (2,), the line parallel to the segment."""
    _require(line, (Line, Cylinder), "parallel", segment)
    _require(segment, (Segment, Line), "parallel", line)

    def fn(poses, q, t):
        _, d = resolve(line, poses, t)
        a, b = resolve(segment, poses, t)
        ds = (b - a) / jnp.linalg.norm(b - a) if isinstance(segment, Segment) else b
        return _orthonormal_complement(d) @ ds

    return Constraint(fn, 2, pocs_of(line, segment), name="parallel", unit="1", row_names=("u₁", "u₂"))


def tangent(cylinder: Cylinder, plane: Plane, segment: Segment):
    """Tangent(S, Π₁, P1P2) (2.5) as the constraints (2.6a-d) / (3.47), for a cylinder S touching Π₁
    along the segment P1P2 on the side Π₁'s normal points to: (2.6a) axis ∥ P1P2 (2 rows);
    (2.6b) n₁·(P − P_Π₁) = r; (2.6c) n₂·(P − P_Π₂) = 0 with Π₂ ⟂ Π₁ through P1P2;
    (2.6d) l/2 ≤ n_B·(P_m − P_B) ≤ h − l/2, P the base centre on the axis.
    Returns (equality constraint (4 rows), inequality constraint (1 row))."""
    _require(cylinder, (Cylinder,), "tangent", plane)
    _require(plane, (Plane,), "tangent", cylinder)
    _require(segment, (Segment,), "tangent", cylinder)
    pocs = pocs_of(cylinder, plane, segment)
    par = parallel(cylinder, segment)

    def eq(poses, q, t):
        base, axis = resolve(cylinder, poses, t)
        o1, n1 = resolve(plane, poses, t)
        a, b = resolve(segment, poses, t)
        n2 = jnp.cross(n1, b - a)
        n2 = n2 / jnp.linalg.norm(n2)
        return jnp.concatenate([par.fn(poses, q, t), jnp.stack([n1 @ (base - o1) - cylinder.radius, n2 @ (base - a)])])

    def ineq(poses, q, t):
        base, axis = resolve(cylinder, poses, t)
        a, b = resolve(segment, poses, t)
        return jnp.atleast_1d(axis @ ((a + b) / 2 - base))

    if segment.motion is None:
        length = float(np.linalg.norm(np.asarray(segment.end) - np.asarray(segment.start)))
    else:  # a moving segment (a deburring segment shifted along the edge): its length at t = 0
        a0, b0 = segment.motion(0.0)
        length = float(np.linalg.norm(np.asarray(b0) - np.asarray(a0)))
    if length > cylinder.height:
        raise ValueError(f"tangent: the segment ({length:.4g} m) is longer than the cylinder ({cylinder.height:.4g} m)")
    return (
        Constraint(
            eq,
            4,
            pocs,
            name="tangent_eq",
            unit="1 (axis ∥ P1P2), m (distances)",
            row_names=("axis ∥ P1P2 u₁", "axis ∥ P1P2 u₂", "n₁ distance − r", "n₂ distance"),
        ),
        Constraint(ineq, 1, pocs, INEQUALITY, length / 2, cylinder.height - length / 2, name="tangent_iq", unit="m"),
    )


def link_position(poc: tuple, axis, lower=-np.inf, upper=np.inf) -> Constraint:
    """lower ≤ aᵀ p_p ≤ upper [m] for a frame's position along a world axis a (Tab. 4.5 elbow y)."""
    a = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
    return Constraint(
        lambda poses, q, t: jnp.atleast_1d(poses[poc][0] @ a),
        1,
        (poc,),
        INEQUALITY,
        lower,
        upper,
        name="link_position",
        unit="m",
    )


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Linearisation:
    """e (m,), J_c = E_q + E_p J (m, n) (3.10), e_t = ∂e/∂t (m,), E_q (m, n), E_p (m, 6K), J (6K, n)."""

    e: jax.Array
    J_c: jax.Array
    e_t: jax.Array
    E_q: jax.Array
    E_p: jax.Array
    J: jax.Array


def _pocs(constraints):
    out = []
    for c in constraints:
        for p in c.pocs:
            if p not in out:
                out.append(p)
    return tuple(out)


def check_against(system: kin.System, constraints):
    """ValueError for a constraint on a robot that is not in the System, KeyError for an unknown frame."""
    for c in constraints:
        for robot in tuple(p[0] for p in c.pocs) + tuple(c.robots):
            if robot not in system.names:
                raise ValueError(f"{c.name}: robot {robot!r} is not in the system {list(system.names)}")
        for robot, frame in c.pocs:
            system.robot(robot).frame_index(frame)


def _poses(system, q, pocs):
    return {poc: kin.system_frame_pose(system, q, poc[0], poc[1]) for poc in pocs}


def evaluate(system: kin.System, constraints, q: Float[ArrayLike, " n"], t: Float[ArrayLike, ""]) -> Float[Array, " m"]:
    """Stacked e(q, t) (Σ dim,) with the PoC poses from forward kinematics."""
    pocs = _pocs(constraints)
    poses = _poses(system, q, pocs)
    return jnp.concatenate([c.fn(poses, q, t) for c in constraints])


def linearise(system: kin.System, constraints, q: Float[ArrayLike, " n"], t: Float[ArrayLike, ""]) -> Linearisation:
    """e, E_q, E_p = E_pa T' (3.7), e_t and J_c = E_q + E_p J (3.10) for stacked constraints, with J the
    block matrix of (3.33) over all PoCs; all partial derivatives by autodiff."""
    constraints = tuple(constraints)
    check_against(system, constraints)
    q = jnp.asarray(q)
    t = jnp.asarray(t, dtype=q.dtype)
    pocs = _pocs(constraints)
    poses = _poses(system, q, pocs)
    flat = tuple(jnp.concatenate(poses[p]) for p in pocs)  # (7,) each

    def e_of(flat_poses, qq, tt):
        pp = {poc: (v[:3], v[3:]) for poc, v in zip(pocs, flat_poses)}
        return jnp.concatenate([c.fn(pp, qq, tt) for c in constraints])

    e = e_of(flat, q, t)
    E_pa, E_q, e_t = jax.jacfwd(e_of, argnums=(0, 1, 2))(flat, q, t)
    m = e.shape[0]
    if pocs:
        E_p = jnp.concatenate([Epa @ T_prime(v[3:]) for Epa, v in zip(E_pa, flat)], axis=1)
        J = kin.system_jacobian(system, q, pocs)
    else:
        E_p = jnp.zeros((m, 0), dtype=e.dtype)
        J = jnp.zeros((0, system.dof), dtype=e.dtype)
    return Linearisation(e=e, J_c=E_q + E_p @ J, e_t=e_t, E_q=E_q, E_p=E_p, J=J)


def second_order(
    system: kin.System, constraints, q: Float[ArrayLike, " n"], qd: Float[ArrayLike, " n"], t: Float[ArrayLike, ""]
) -> tuple[Float[Array, " m"], Float[Array, " m"], Float[Array, " m"]]:
    """(J̇_c q̇ (m,), ė_t (m,), ∂e_t/∂t (m,)) along q(t) with q̈ = 0 (3.34)-(3.35).

    ë = J_c q̈ + J̇_c q̇ + ė_t, where J̇_c and ė_t are total time derivatives along the motion
    (ė_t = ∂e_t/∂q q̇ + ∂e_t/∂t); the thesis writes only ∂e_t/∂t, which equals ė_t when e_t does
    not depend on q. One JVP each of J_c q̇ and e_t along (q̇, 1).
    """
    constraints = tuple(constraints)
    q, qd = jnp.asarray(q), jnp.asarray(qd)
    t = jnp.asarray(t, dtype=q.dtype)

    def jc_qd_and_et(qq, tt):
        lin = linearise(system, constraints, qq, tt)
        return lin.J_c @ qd, lin.e_t

    _, (jdot_qd, et_dot) = jax.jvp(jc_qd_and_et, (q, t), (qd, jnp.ones_like(t)))
    _, et_t = jax.jvp(lambda tt: linearise(system, constraints, q, tt).e_t, (t,), (jnp.ones_like(t),))
    return jdot_qd, et_dot, et_t
