"""The values of the task language (jcbp.ksmg.lang): errors with positions, time-varying values,
the primitives the language adds to jcbp.task's (Rectangle, Edge), scene namespaces, and the
constraint sets a Constraints statement yields."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..task.geometry import Cylinder, Frame, Line, Plane, Point, Segment, Sphere


class TaskFileError(ValueError):
    """A task file that cannot be compiled: `file:line:col: message`."""

    def __init__(self, message: str, file: str = "<task>", line: int = 0, col: int = 0):
        self.message, self.file, self.line, self.col = message, str(file), int(line), int(col)
        super().__init__(f"{self.file}:{self.line}:{self.col}: {message}")


@dataclass(frozen=True)
class Src:
    """Where a statement starts: file, 1-based line and column."""

    file: str
    line: int
    col: int

    def error(self, message, node=None):
        if node is None or not hasattr(node, "lineno"):
            return TaskFileError(message, self.file, self.line, self.col)
        line = self.line + node.lineno - 1
        col = (self.col if node.lineno == 1 else 1) + node.col_offset
        return TaskFileError(message, self.file, line, col)


# --- values ------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Varying:
    """A value that depends on time: fn(env) with env the Motion Description's values at one t."""

    fn: Callable


@dataclass(frozen=True)
class Rectangle:
    """A rectangle (a deburring surface): centre, unit normal, unit `u` along its length, full
    `length` along u and `width` along n × u [m]."""

    centre: np.ndarray
    normal: np.ndarray
    u: np.ndarray
    length: float
    width: float
    poc: tuple | None = None


@dataclass(frozen=True)
class Edge:
    """A workpiece edge: the segment start → end where two faces meet, with the faces' outward unit
    normals `normals` (2, 3) (the data `Deburring` needs to find the deburring surface)."""

    start: np.ndarray
    end: np.ndarray
    normals: np.ndarray
    poc: tuple | None = None


PRIMITIVES = (Point, Line, Plane, Segment, Cylinder, Frame, Sphere, Rectangle, Edge)
# fields a task may read, per primitive type (the only attribute access there is)
FIELDS = {
    Point: ("pos",),
    Line: ("origin", "direction"),
    Plane: ("point", "normal"),
    Segment: ("start", "end", "length"),
    Cylinder: ("base", "axis", "radius", "height"),
    Frame: ("pos", "quat"),
    Sphere: ("centre", "radius"),
    Rectangle: ("centre", "normal", "u", "length", "width"),
    Edge: ("start", "end", "normals", "length"),
}


@dataclass(frozen=True)
class Ambiguous:
    """A bare primitive name that more than one scene object has (write `Object.Name`)."""

    name: str
    options: tuple


class Namespace:
    """A scene object (or the scene itself): named primitives and numbers, read-only. The task
    language reads these tables only; Python attributes of the object are never reachable."""

    def __init__(self, name: str, entries: dict):
        self._name, self._entries = name, dict(entries)

    def get(self, key, src, node):
        if key not in self._entries:
            raise src.error(
                f"{self._name} has no primitive or field {key!r}; it has: {', '.join(sorted(self._entries))}", node
            )
        return self._entries[key]

    def __repr__(self):
        return f"<object {self._name}>"


def _field(value, key, src, node):
    if isinstance(value, Namespace):
        return value.get(key, src, node)
    for t, names in FIELDS.items():
        if isinstance(value, t):
            if key not in names:
                raise src.error(f"a {t.__name__} has no field {key!r}; it has: {', '.join(names)}", node)
            if getattr(value, "motion", None) is not None:
                raise src.error(
                    f"{key!r} of a moving {t.__name__} depends on time; use getWorldPosition or the "
                    f"Motion Description variables it was made from",
                    node,
                )
            if key == "length" and t in (Segment, Edge):
                return np.asarray(np.linalg.norm(np.asarray(value.end) - np.asarray(value.start)), float)
            return np.asarray(getattr(value, key), float)
    raise src.error(f"field access {key!r} on a {_kind(value)}: only scene objects and primitives have fields", node)


def _kind(v):
    if isinstance(v, Varying):
        return "time-varying number"
    if isinstance(v, str):
        return "string"
    if isinstance(v, (bool, np.bool_)):
        return "boolean"
    if isinstance(v, (Namespace,)):
        return "scene object"
    if isinstance(v, PRIMITIVES):
        return type(v).__name__
    if isinstance(v, ConstraintSet):
        return "constraint"
    a = np.asarray(v)
    return "number" if a.ndim == 0 else f"vector of {a.shape[0]}" if a.ndim == 1 else f"array {a.shape}"


# --- constraints -----------------------------------------------------------------------------


@dataclass(frozen=True)
class ConstraintSet:
    """What one Constraints statement yields: jcbp.task constraints on one priority level (1 = the
    highest task level), their gains, and (for actions) the profile duration."""

    constraints: tuple
    priority: int = 1
    gains: dict = field(default_factory=dict)  # constraint name → task.Gains
    duration: float | None = None
    label: str = ""


NOT_NUMBERS = (str, bool, np.bool_, Namespace, ConstraintSet) + PRIMITIVES  # what arithmetic refuses


# --- the built-ins ---------------------------------------------------------------------------


def _num(x, what, src, node, shape=None):
    """A constant number/vector (np.ndarray) or an error naming what was expected."""
    if isinstance(x, Varying):
        raise src.error(f"{what} must not depend on time", node)
    if isinstance(x, NOT_NUMBERS):
        raise src.error(f"{what} must be a number{'' if shape is None else ' vector'}, got a {_kind(x)}", node)
    a = np.asarray(x, dtype=np.float64)
    if shape is not None and a.shape != shape:
        raise src.error(f"{what} must have shape {shape}, got {a.shape}", node)
    if shape is None and a.ndim != 0:
        raise src.error(f"{what} must be a scalar, got a {_kind(x)}", node)
    if not np.all(np.isfinite(a)):
        raise src.error(f"{what} is not finite ({a})", node)
    return a


def _name_arg(x, src, node):
    if not isinstance(x, str):
        raise src.error(f"the first argument must be the primitive's name as a 'string', got a {_kind(x)}", node)
    return x
