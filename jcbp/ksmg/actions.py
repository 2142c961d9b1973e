"""The higher-level API of thesis Sec. 2.3 (Fig. 2.10-2.11): a task is an *action* on *elements*
with process parameters, and the action generates the constraint set of Sec. 2.2.

    LaserTracing(tool=beam, target=point_or_segment, vel=…, acc=…)      (2.2.1: the beam passes through P)
    Welding(torch=axis, seam=segment, plane=plate, min_angle=π/3, …)     (2.2.2, 3.4.2-B)
    Deburring(tool=cylinder, edge=edge, depth=…, angle=…, vel=…, acc=…)  (2.2.3, Fig. 2.8-2.9, 5.4)

Each is a frozen dataclass with `constraints` (jcbp.task constraints), `gains` ({name: Gains}),
`duration` (the profile's, None for a fixed target) and `levels` (one level, for `sim.Rollout`
and `search.Approach`). The same classes are the task language's `LaserTracing(…)`, `Welding(…)`
and `Deburring(…)` (jcbp.ksmg.lang).

Deburring surface (Fig. 2.8; the thesis gives no formula, ours): the edge is where two faces with
outward unit normals n_a, n_b meet. The deburring surface is the plane whose outward normal is
n = normalise(cos(angle)·n_a + sin(angle)·n_b) — inclined by `angle` to face a — pushed `depth`
into the material from the edge line. It cuts face a at P1 and face b at P2 (at the edge's start);
P1P2 ⟂ edge is the segment the drill bit is tangent to (2.5), the rectangle P1P2 × edge is the
surface. The segment moves along the edge with a trapezoidal profile (5.1's
p_i := p_i,ini + s·edge_length·motion_dir).
"""

from __future__ import annotations

from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from .. import task
from ..task.geometry import Cylinder, Line, Plane, Point, Segment
from .values import Edge, Rectangle


def _check_profile(action):
    if not (np.isfinite(action.vel) and action.vel > 0 and np.isfinite(action.acc) and action.acc > 0):
        raise ValueError(f"{type(action).__name__}: vel and acc must be finite and > 0, got {action.vel}, {action.acc}")


def _need(action, name, types, what):
    value = getattr(action, name)
    if not isinstance(value, types):
        raise TypeError(f"{type(action).__name__}: {name} must be {what}, got {type(value).__name__}")


def _target(where, vel, acc):
    """(the point to reach, the profile's duration): a Point is held (None); a Segment's point runs
    start → end with a trapezoidal profile, in the segment's frame (so on a moving table too)."""
    if isinstance(where, Point):
        return where, None
    path = task.segment_path(np.asarray(where.start, float), np.asarray(where.end, float), acc, vel)
    return Point(np.zeros(3), poc=where.poc, motion=lambda t: path(t)[0]), path.duration


class _Action:
    """What the actions share: their constraints make one level."""

    @property
    def levels(self):
        return [list(self.constraints)]


@dataclass(frozen=True)
class LaserTracing(_Action):
    """The laser beam `tool` (a Line on the device) passes through `target`: a Point (held), or a
    Segment traced start → end with a trapezoidal profile (vel [m/s], acc [m/s²]). (2.2, 3.37)"""

    tool: Line
    target: Point | Segment
    vel: float = 0.05
    acc: float = 0.1
    K: float | None = None

    def __post_init__(self):
        _need(self, "tool", Line, "a Line (the beam)")
        _need(self, "target", (Point, Segment), "a Point or a Segment")
        _check_profile(self)

    @property
    def duration(self):
        return _target(self.target, self.vel, self.acc)[1]

    @property
    def constraints(self):
        return (task.point_on_line(_target(self.target, self.vel, self.acc)[0], self.tool),)

    @property
    def gains(self):
        return {} if self.K is None else {"point_on_line": task.Gains(K=self.K)}


@dataclass(frozen=True)
class Welding(_Action):
    """The torch tip — the origin of `torch`, a Line along the torch axis pointing from the tip up
    the torch — on the seam (a Segment run start → end with a trapezoidal profile, or a Point), with
    the torch axis at least `min_angle` [rad] from the workpiece `plane` (2.4, 3.4.2-B).
    K_eq, K_iq: the gains of the two constraints (thesis: 5 and 3)."""

    torch: Line
    seam: Segment | Point
    plane: Plane
    min_angle: float = np.pi / 3
    vel: float = 0.05
    acc: float = 0.1
    K_eq: float | None = None
    K_iq: float | None = None

    def __post_init__(self):
        _need(self, "torch", Line, "a Line (tip = origin)")
        _need(self, "seam", (Segment, Point), "a Segment or a Point")
        _need(self, "plane", Plane, "a Plane")
        if not (np.isfinite(self.min_angle) and 0 <= self.min_angle < np.pi / 2):
            raise ValueError(f"Welding: min_angle must be in [0, π/2), got {self.min_angle}")
        _check_profile(self)

    @property
    def duration(self):
        return _target(self.seam, self.vel, self.acc)[1]

    @property
    def constraints(self):
        tip = Point(np.asarray(self.torch.origin), poc=self.torch.poc)
        return (
            task.coincident(tip, _target(self.seam, self.vel, self.acc)[0]),
            task.angle_line_plane(self.torch, self.plane, self.min_angle),
        )

    @property
    def gains(self):
        g = {}
        if self.K_eq is not None:
            g["coincident"] = task.Gains(K=self.K_eq)
        if self.K_iq is not None:
            g["angle_line_plane"] = task.Gains(K=self.K_iq)
        return g


def deburring_surface(edge: Edge, depth: float, angle: float):
    """(P1, P2, Rectangle) of the deburring surface of `edge` for the process parameters depth [m]
    (> 0) and angle [rad] (0 < angle < π/2 from face a): see the module docstring."""
    if not (np.isfinite(depth) and depth > 0):
        raise ValueError(f"Deburring: depth must be finite and > 0, got {depth}")
    if not (np.isfinite(angle) and 0 < angle < np.pi / 2):
        raise ValueError(f"Deburring: angle must be in (0, π/2), got {angle}")
    a, b = np.asarray(edge.start, float), np.asarray(edge.end, float)
    na, nb = np.asarray(edge.normals, float)
    length = float(np.linalg.norm(b - a))
    e = (b - a) / length
    n = np.cos(angle) * na + np.sin(angle) * nb
    n /= np.linalg.norm(n)

    def into(face_n, other_n):
        """The unit direction in the face (⟂ its normal and the edge) pointing away from the edge."""
        m = np.cross(face_n, e)
        return m if m @ other_n < 0 else -m

    ma, mb = into(na, nb), into(nb, na)
    p1 = a + (-depth / (n @ ma)) * ma
    p2 = a + (-depth / (n @ mb)) * mb
    width = float(np.linalg.norm(p2 - p1))
    rect = Rectangle(centre=(p1 + p2) / 2 + e * length / 2, normal=n, u=e, length=length, width=width, poc=edge.poc)
    return p1, p2, rect


@dataclass(frozen=True)
class Deburring(_Action):
    """The drill bit `tool` (a Cylinder) slides tangent (2.5)-(2.6) to the deburring surface of
    `edge` (an Edge with its two face normals, on a fixed object) found from `depth` and `angle`
    (Fig. 2.8), the tangency segment P1P2 moving along the edge with a trapezoidal profile (vel, acc)."""

    tool: Cylinder
    edge: Edge
    depth: float
    angle: float
    vel: float = 0.01
    acc: float = 0.05
    K: float | None = None

    def __post_init__(self):
        _need(self, "tool", Cylinder, "a Cylinder (the drill bit)")
        _need(self, "edge", Edge, "an Edge (with its face normals)")
        if self.edge.poc is not None:
            raise ValueError(
                "Deburring: an edge on a moving object is not supported (its segment would need a "
                "motion in the PoC frame)"
            )
        _check_profile(self)
        p1, p2, _ = self.surface
        if np.linalg.norm(p2 - p1) > self.tool.height:
            raise ValueError(
                f"Deburring: the deburring surface is {np.linalg.norm(p2 - p1):.4g} m wide, more than the "
                f"drill bit's height {self.tool.height:.4g} m (less depth or an angle nearer 45°)"
            )

    @property
    def surface(self):
        return deburring_surface(self.edge, self.depth, self.angle)

    @property
    def _length(self):
        return float(np.linalg.norm(np.asarray(self.edge.end) - np.asarray(self.edge.start)))

    @property
    def duration(self):
        return task.trapezoidal_duration(self.acc, self.vel, self._length)

    @property
    def constraints(self):
        p1, p2, rect = self.surface
        a, b = np.asarray(self.edge.start, float), np.asarray(self.edge.end, float)
        length, direction = self._length, (b - a) / self._length
        acc, vel = self.acc, self.vel

        def motion(t):
            s = task.trapezoidal(t, acc, vel, length)[0] / length
            return jnp.asarray(p1) + s * length * direction, jnp.asarray(p2) + s * length * direction

        seg = Segment(np.zeros(3), np.ones(3), motion=motion)
        return task.tangent(self.tool, Plane(np.asarray(rect.centre), np.asarray(rect.normal)), seg)

    @property
    def gains(self):
        return {} if self.K is None else {"tangent_eq": task.Gains(K=self.K), "tangent_iq": task.Gains(K=self.K)}


ACTIONS = {"LaserTracing": LaserTracing, "Welding": Welding, "Deburring": Deburring}
