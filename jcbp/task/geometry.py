"""Geometric primitives of thesis Ch. 2, fixed in the world, on a robot frame (a PoC), or moving in time.

A primitive holds its numbers in local coordinates and says where they live:
- `poc=None, motion=None`: fixed in the world;
- `poc=(robot, frame)`: fixed on that frame of that robot (the Point of Control of (3.3));
- `motion=f`: coordinates given by a JAX function of time (moving targets): world coordinates, or
  coordinates in the PoC frame when `poc` is given too (Point only: a target moving on a seam that
  the other robot carries).
`resolve(prim, poses, t)` returns its world coordinates, where `poses` maps each PoC to its
(position (3,), quaternion (4,)).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np

from ..kin.quat import quat_mul, quat_to_mat


def _static(default=None):
    return field(default=default, metadata=dict(static=True))


def _unit(v, what):
    a = np.asarray(v, dtype=np.float64)
    n = np.linalg.norm(a)
    if a.shape != (3,) or not np.isfinite(n) or n < 1e-12:
        raise ValueError(f"{what} must be a finite non-zero 3-vector, got {a}")
    return a / n


def _vec3(v, what):
    a = np.asarray(v, dtype=np.float64)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{what} must be a finite 3-vector, got {a}")
    return a


def _check_poc(poc):
    if poc is not None and not (isinstance(poc, tuple) and len(poc) == 2 and all(isinstance(x, str) for x in poc)):
        raise ValueError(f"poc must be a (robot name, frame name) tuple, got {poc!r}")
    return poc


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Point:
    """A point: `pos` (3,) [m] in the PoC frame, the world, or `motion(t)` → (3,) world."""

    pos: np.ndarray
    poc: tuple | None = _static()
    motion: Callable | None = _static()

    def __post_init__(self):
        _check_poc(self.poc)
        if isinstance(self.pos, np.ndarray) or isinstance(self.pos, (list, tuple)):
            object.__setattr__(self, "pos", _vec3(self.pos, "Point.pos"))


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Line:
    """A line through `origin` (3,) with unit direction `direction` (3,) (a laser beam, a torch axis)."""

    origin: np.ndarray
    direction: np.ndarray
    poc: tuple | None = _static()
    motion: Callable | None = _static()

    def __post_init__(self):
        _check_poc(self.poc)
        if isinstance(self.direction, (np.ndarray, list, tuple)):
            object.__setattr__(self, "origin", _vec3(self.origin, "Line.origin"))
            object.__setattr__(self, "direction", _unit(self.direction, "Line.direction"))


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Plane:
    """A plane through `point` (3,) with unit `normal` (3,)."""

    point: np.ndarray
    normal: np.ndarray
    poc: tuple | None = _static()
    motion: Callable | None = _static()

    def __post_init__(self):
        _check_poc(self.poc)
        if isinstance(self.normal, (np.ndarray, list, tuple)):
            object.__setattr__(self, "point", _vec3(self.point, "Plane.point"))
            object.__setattr__(self, "normal", _unit(self.normal, "Plane.normal"))


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Sphere:
    """A sphere of `radius` [m] about `centre` (3,)."""

    centre: np.ndarray
    radius: float
    poc: tuple | None = _static()
    motion: Callable | None = _static()

    def __post_init__(self):
        _check_poc(self.poc)
        if isinstance(self.centre, (np.ndarray, list, tuple)):
            object.__setattr__(self, "centre", _vec3(self.centre, "Sphere.centre"))
            if not float(self.radius) > 0:
                raise ValueError(f"Sphere.radius must be > 0, got {self.radius}")


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Segment:
    """A segment from `start` to `end` (3,) [m] (a seam, a deburring edge P1P2)."""

    start: np.ndarray
    end: np.ndarray
    poc: tuple | None = _static()
    motion: Callable | None = _static()

    def __post_init__(self):
        _check_poc(self.poc)
        if isinstance(self.start, (np.ndarray, list, tuple)):
            object.__setattr__(self, "start", _vec3(self.start, "Segment.start"))
            object.__setattr__(self, "end", _vec3(self.end, "Segment.end"))
            if np.linalg.norm(self.end - self.start) < 1e-12:
                raise ValueError("Segment has zero length (start == end)")


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Cylinder:
    """A cylinder (a drill bit): base centre `base` (3,), unit `axis` (3,) from the base, `radius`,
    `height` [m]. Its base plane Π_B has normal `axis` through `base`."""

    base: np.ndarray
    axis: np.ndarray
    radius: float
    height: float
    poc: tuple | None = _static()
    motion: Callable | None = _static()

    def __post_init__(self):
        _check_poc(self.poc)
        if isinstance(self.axis, (np.ndarray, list, tuple)):
            object.__setattr__(self, "base", _vec3(self.base, "Cylinder.base"))
            object.__setattr__(self, "axis", _unit(self.axis, "Cylinder.axis"))
            if not (float(self.radius) > 0 and float(self.height) > 0):
                raise ValueError(f"Cylinder radius and height must be > 0, got {self.radius}, {self.height}")


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Frame:
    """A frame: origin `pos` (3,) [m] and unit quaternion `quat` (4,) (w, x, y, z), in its PoC frame,
    the world, or `motion(t)` → (pos (3,), quat (4,)) in the world (a goal pose, a tool frame)."""

    pos: np.ndarray
    quat: np.ndarray
    poc: tuple | None = _static()
    motion: Callable | None = _static()

    def __post_init__(self):
        _check_poc(self.poc)
        if isinstance(self.quat, (np.ndarray, list, tuple)):
            object.__setattr__(self, "pos", _vec3(self.pos, "Frame.pos"))
            qa = np.asarray(self.quat, dtype=np.float64)
            n = np.linalg.norm(qa)
            if qa.shape != (4,) or not np.isfinite(n) or n < 1e-12:
                raise ValueError(f"Frame.quat must be a finite non-zero quaternion (w, x, y, z), got {qa}")
            object.__setattr__(self, "quat", qa / n)


def _pose(poses, poc):
    if poc not in poses:
        raise KeyError(f"PoC {poc} has no pose; known: {list(poses)}")
    return poses[poc]


def world_point(local, poc, motion, poses, t):
    """World coordinates of a point: local in its PoC frame, fixed in the world, or motion(t) — in
    the world, or in the PoC frame when the point has both (a seam point moving on a moving table)."""
    if motion is not None:
        local = motion(t)
    if poc is None:
        return jnp.asarray(local)
    pos, quat = _pose(poses, poc)
    return pos + quat_to_mat(quat) @ jnp.asarray(local)


def world_direction(local, poc, poses):
    if poc is None:
        return jnp.asarray(local)
    _, quat = _pose(poses, poc)
    return quat_to_mat(quat) @ jnp.asarray(local)


def resolve(prim, poses, t):
    """World coordinates of a primitive: Point → (3,); Frame → (position (3,), quaternion (4,)); Line, Plane, Segment, Cylinder → two (3,)
    vectors (origin/point/start/base and direction/normal/end/axis); Sphere → (centre, radius)."""
    if isinstance(prim, Point):
        return world_point(prim.pos, prim.poc, prim.motion, poses, t)
    if isinstance(prim, Frame):
        if prim.motion is not None:
            o, quat = prim.motion(t)
            return jnp.asarray(o), jnp.asarray(quat)
        if prim.poc is None:
            return jnp.asarray(prim.pos), jnp.asarray(prim.quat)
        _, pquat = _pose(poses, prim.poc)
        return world_point(prim.pos, prim.poc, None, poses, t), quat_mul(pquat, jnp.asarray(prim.quat))
    if isinstance(prim, Line):
        if prim.motion is not None:
            o, d = prim.motion(t)
            return jnp.asarray(o), jnp.asarray(d)
        return world_point(prim.origin, prim.poc, None, poses, t), world_direction(prim.direction, prim.poc, poses)
    if isinstance(prim, Plane):
        if prim.motion is not None:
            o, n = prim.motion(t)
            return jnp.asarray(o), jnp.asarray(n)
        return world_point(prim.point, prim.poc, None, poses, t), world_direction(prim.normal, prim.poc, poses)
    if isinstance(prim, Sphere):
        return world_point(prim.centre, prim.poc, prim.motion, poses, t), jnp.asarray(prim.radius)
    if isinstance(prim, Segment):
        if prim.motion is not None:
            a, b = prim.motion(t)
            return jnp.asarray(a), jnp.asarray(b)
        return world_point(prim.start, prim.poc, None, poses, t), world_point(prim.end, prim.poc, None, poses, t)
    if isinstance(prim, Cylinder):
        if prim.motion is not None:
            o, a = prim.motion(t)
            return jnp.asarray(o), jnp.asarray(a)
        return world_point(prim.base, prim.poc, None, poses, t), world_direction(prim.axis, prim.poc, poses)
    raise TypeError(f"not a jcbp.task primitive: {type(prim).__name__}")


def pocs_of(*prims):
    """The PoCs the primitives are attached to, in first-seen order."""
    out = []
    for p in prims:
        if p.poc is not None and p.poc not in out:
            out.append(p.poc)
    return tuple(out)
