"""The constraint functions and actions a task file may call (jcbp.ksmg.lang), each checked for the
primitive types it applies to, mapped onto jcbp.task's constraints:

| call | applies to | jcbp.task |
|---|---|---|
| Coincident(A, B) | Point–Point, Point–Line (either order), Point–Plane, Frame–Frame | coincident, point_on_line, signed_distance (= 0), coincident_frames |
| Parallel(L, S) | Line/Cylinder – Segment/Line | parallel |
| Tangent(C, Π, S) | Cylinder, Plane, Segment | tangent (2.6a-d) |
| Angle(L, Π, min) | Line, Plane, min [rad] | angle_line_plane (α ≥ min) |
| Distance(P, Π, lower=, upper=) | Point–Plane (signed), Point–Point | signed_distance, point_distance |
| Inside(P, S) | Point, Sphere | inside_sphere |
| LaserTracing / Welding / Deburring | see jcbp.ksmg.actions | the actions' constraint sets |

Every call takes the keywords `priority` (1 = the highest task level, default 1) and `K` (the
gain of (3.13)/(4.9), default the run's). Wrong arity, a keyword it does not know, or primitives it
does not apply to are errors with the call's position.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .. import task
from ..task.geometry import Cylinder, Frame, Line, Plane, Point, Segment, Sphere
from . import actions
from .values import ConstraintSet, Varying, _kind, _num

MAX_PRIORITY = 16


def _options(ctx, kw, allowed, node):
    """The common keywords (priority, K) and the call's own ones, as plain values."""
    src = ctx.src
    out = {}
    for k, (v, vnode) in kw.items():
        if k not in allowed and k not in ("priority", "K"):
            raise src.error(
                f"unknown keyword {k!r}; allowed: {', '.join(sorted(set(allowed) | {'priority', 'K'}))}", vnode
            )
        if isinstance(v, Varying):
            raise src.error(f"{k} must not depend on time", vnode)
        out[k] = (v, vnode)
    prio = 1
    if "priority" in out:
        p = _num(out["priority"][0], "priority", src, out["priority"][1])
        if p != int(p) or not 1 <= p <= MAX_PRIORITY:
            raise src.error(f"priority must be a whole number in 1..{MAX_PRIORITY}, got {p:g}", out["priority"][1])
        prio = int(p)
    K = None
    if "K" in out:
        K = float(_num(out["K"][0], "K", src, out["K"][1]))
        if not K > 0:
            raise src.error(f"K must be > 0, got {K:g}", out["K"][1])
    return prio, K, {k: v for k, v in out.items() if k not in ("priority", "K")}


def _arity(ctx, name, args, n, node, usage):
    if len(args) != n:
        raise ctx.src.error(f"{name} takes {n} primitives ({usage}), got {len(args)}", node)
    for a in args:
        if isinstance(a, Varying):
            raise ctx.src.error(
                f"{name}: a time-varying number is not a primitive; create one with createPoint(…) in "
                f"Motion Description",
                node,
            )


def _not_applicable(ctx, name, args, node, applies):
    kinds = " and a ".join(_kind(a) for a in args)
    return ctx.src.error(f"{name} is not applicable to a {kinds}; it applies to {applies}", node)


def _set(cons, prio, K, label):
    gains = {} if K is None else {c.name: task.Gains(K=K) for c in cons}
    return ConstraintSet(tuple(cons), prio, gains, None, label)


def _coincident(ctx, args, kw, node):
    prio, K, _ = _options(ctx, kw, (), node)
    _arity(ctx, "Coincident", args, 2, node, "A, B")
    a, b = args
    applies = "Point–Point, Point–Line, Point–Plane, Frame–Frame"
    if isinstance(a, Point) and isinstance(b, Point):
        c = task.coincident(a, b)
    elif isinstance(a, Point) and isinstance(b, Line):
        c = task.point_on_line(a, b)
    elif isinstance(a, Line) and isinstance(b, Point):
        c = task.point_on_line(b, a)
    elif isinstance(a, Point) and isinstance(b, Plane):
        c = task.signed_distance(a, b, 0.0, 0.0)
    elif isinstance(a, Plane) and isinstance(b, Point):
        c = task.signed_distance(b, a, 0.0, 0.0)
    elif isinstance(a, Frame) and isinstance(b, Frame):
        c = task.coincident_frames(a, b)
    else:
        raise _not_applicable(ctx, "Coincident", args, node, applies)
    return _set([c], prio, K, "Coincident")


def _parallel(ctx, args, kw, node):
    prio, K, _ = _options(ctx, kw, (), node)
    _arity(ctx, "Parallel", args, 2, node, "L, S")
    a, b = args
    if isinstance(a, (Segment,)) and isinstance(b, (Line, Cylinder)):
        a, b = b, a
    if not (isinstance(a, (Line, Cylinder)) and isinstance(b, (Segment, Line))):
        raise _not_applicable(ctx, "Parallel", args, node, "a Line or Cylinder with a Segment or Line")
    return _set([task.parallel(a, b)], prio, K, "Parallel")


def _tangent(ctx, args, kw, node):
    prio, K, _ = _options(ctx, kw, (), node)
    _arity(ctx, "Tangent", args, 3, node, "Cylinder, Plane, Segment")
    c, p, s = args
    if not (isinstance(c, Cylinder) and isinstance(p, Plane) and isinstance(s, Segment)):
        raise _not_applicable(ctx, "Tangent", args, node, "a Cylinder, a Plane and a Segment (in that order)")
    try:
        return _set(list(task.tangent(c, p, s)), prio, K, "Tangent")
    except ValueError as err:
        raise ctx.src.error(f"Tangent: {err}", node) from None


def _angle(ctx, args, kw, node):
    prio, K, opt = _options(ctx, kw, ("min",), node)
    if len(args) == 3 and "min" not in opt:
        alpha = args[2]
        args = args[:2]
        anode = node
    elif "min" in opt and len(args) == 2:
        alpha, anode = opt["min"]
    else:
        raise ctx.src.error("Angle takes a Line, a Plane and the minimum angle [rad]: Angle(L, Π, pi/3)", node)
    _arity(ctx, "Angle", args, 2, node, "Line, Plane, min")
    a, p = args
    if not (isinstance(a, Line) and isinstance(p, Plane)):
        raise _not_applicable(ctx, "Angle", args, node, "a Line and a Plane")
    amin = float(_num(alpha, "the minimum angle", ctx.src, anode))
    if not -np.pi / 2 <= amin < np.pi / 2:
        raise ctx.src.error(f"the minimum angle must be in [-π/2, π/2), got {amin:g}", anode)
    return _set([task.angle_line_plane(a, p, amin)], prio, K, "Angle")


def _bounds(ctx, opt, default_lower):
    lo = float(_num(opt["lower"][0], "lower", ctx.src, opt["lower"][1])) if "lower" in opt else default_lower
    hi = float(_num(opt["upper"][0], "upper", ctx.src, opt["upper"][1])) if "upper" in opt else np.inf
    if "value" in opt:
        if "lower" in opt or "upper" in opt:
            raise ctx.src.error("give either value= or lower=/upper=", opt["value"][1])
        lo = hi = float(_num(opt["value"][0], "value", ctx.src, opt["value"][1]))
    return lo, hi


def _distance(ctx, args, kw, node):
    prio, K, opt = _options(ctx, kw, ("lower", "upper", "value"), node)
    _arity(ctx, "Distance", args, 2, node, "P, Π or P, Q")
    a, b = args
    if isinstance(a, Plane) and isinstance(b, Point):
        a, b = b, a
    if isinstance(a, Point) and isinstance(b, Plane):
        lo, hi = _bounds(ctx, opt, -np.inf)
        if not (np.isfinite(lo) or np.isfinite(hi)):
            raise ctx.src.error("Distance(P, Π) needs lower=, upper= or value=", node)
        if lo > hi:
            raise ctx.src.error(f"Distance: lower {lo:g} > upper {hi:g}", node)
        return _set([task.signed_distance(a, b, lo, hi)], prio, K, "Distance")
    if isinstance(a, Point) and isinstance(b, Point):
        lo, hi = _bounds(ctx, opt, 0.0)
        if lo < 0 or lo > hi:
            raise ctx.src.error(f"Distance(P, Q): need 0 ≤ lower ≤ upper, got {lo:g}, {hi:g}", node)
        return _set([task.point_distance(a, b, lo, hi)], prio, K, "Distance")
    raise _not_applicable(ctx, "Distance", args, node, "Point–Plane (signed) and Point–Point")


def _inside(ctx, args, kw, node):
    prio, K, _ = _options(ctx, kw, (), node)
    _arity(ctx, "Inside", args, 2, node, "P, Sphere")
    a, s = args
    if not (isinstance(a, Point) and isinstance(s, Sphere)):
        raise _not_applicable(ctx, "Inside", args, node, "a Point and a Sphere")
    return _set([task.inside_sphere(a, s)], prio, K, "Inside")


def _action(name):
    """An action's call: keyword arguments only, named as the action's fields; its float fields
    must be constant numbers, the others go to the action, which checks their types."""
    cls = actions.ACTIONS[name]
    fields = tuple(f.name for f in dataclasses.fields(cls))
    numbers = {f.name for f in dataclasses.fields(cls) if str(f.type).startswith("float")}  # the process parameters

    def call(ctx, args, kw, node):
        if args:
            raise ctx.src.error(
                f"{name} takes keyword arguments only: {name}({', '.join(f'{k}=…' for k in fields)})", node
            )
        prio, K, opt = _options(ctx, kw, fields, node)
        values = {k: float(_num(v, k, ctx.src, vnode)) if k in numbers else v for k, (v, vnode) in opt.items()}
        if K is not None and "K" in fields:
            values["K"] = K
        try:
            act = cls(**values)
            cons = act.constraints
        except (TypeError, ValueError) as err:
            raise ctx.src.error(str(err) if str(err).startswith(name) else f"{name}: {err}", node) from None
        gains = dict(act.gains)
        if K is not None and "K" not in fields:  # Welding: K for both rows unless K_eq / K_iq say otherwise
            gains = {c.name: task.Gains(K=K) for c in cons} | gains
        return ConstraintSet(tuple(cons), prio, gains, act.duration, name)

    return call


FUNCTIONS = {
    "Coincident": _coincident,
    "Parallel": _parallel,
    "Tangent": _tangent,
    "Angle": _angle,
    "Distance": _distance,
    "Inside": _inside,
    **{n: _action(n) for n in actions.ACTIONS},
}
