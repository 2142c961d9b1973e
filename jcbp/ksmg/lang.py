"""The task description language of thesis 5.1: four fields — Context, Motion Description,
Constraints, Stop Condition — of ExprTk-like statements, compiled into JAX functions.

    Context
      acc_des := 0.1;  p1_ini := [-0.61, 4.3, 0.852];  cyl_radius := DeburringTool.Cylinder.radius;
    Motion Description
      s := trapezoidal(time, acc_des, vel_cruise, path_length);
      P1 := createPoint('P1', p1_ini + s * (p1_end - p1_ini));
    Constraints
      Coincident(P1, DeburringTool.TCP, priority=1, K=5);
    Stop Condition
      s >= 1;

A statement is `name := expression` (Context, Motion Description) or an expression (Constraints,
Stop Condition), ended by `;` or the end of the line (a statement continues over lines while a
bracket is open). `#` and `//` start comments. Expressions use Python's operator syntax (`**` for
powers; `^` is refused, as ExprTk's power and Python's xor would disagree), vectors `[x, y, z]`,
'strings' (names of created primitives only), `and`/`or`/`not`, comparisons, `a if c else b`,
calls of the built-ins below with positional and keyword arguments, and `Object.Primitive.field`
access into the scene.

Safety: nothing is ever passed to `eval`/`exec`. Each expression is parsed by Python's `ast` and
walked against a whitelist of node types; names resolve only to task variables, scene objects,
their primitives, and the built-ins listed in `BUILTINS`; attribute access goes through the
scene's own tables (never Python's `getattr`), and a name or field starting with `_` is refused.
Sizes are capped (file, statement, nesting depth, number of statements, literal magnitude), and
every constant is checked to be finite. Errors are `TaskFileError` with file, line and column.

Time. `time` is implicit in Motion Description and Stop Condition. Every sub-expression that does
not depend on `time` is folded to a constant when the file is loaded (so profile parameters are
plain numbers); what depends on `time` becomes a JAX function of t. A primitive created from
time-varying data is a `jcbp.task` primitive whose `motion(t)` evaluates the Motion Description at t.
"""

from __future__ import annotations

import ast
import re
import unicodedata
import tomllib
import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np

from .. import task
from .._check import IDENTIFIER, did_you_mean, read_text_file, refuse_invisible
from ..task.geometry import Frame, Line, Plane, Point, Segment, Sphere
from .values import (
    NOT_NUMBERS,
    Ambiguous,
    ConstraintSet,
    Rectangle,
    Src,
    TaskFileError,
    Varying,
    _field,
    _kind,
    _name_arg,
    _num,
)

MAX_FILE_BYTES = 1_000_000
MAX_STATEMENT_CHARS = 4_000
MAX_STATEMENTS = 2_000
MAX_DEPTH = 32  # nesting of brackets / expression tree
MAX_MAGNITUDE = 1e12  # |literal| above this is refused: no quantity of a robot task needs it
MAX_STRING = 64
SECTIONS = ("context", "motion description", "constraints", "stop condition")
_TOML_FIELDS = {
    "context": "context",
    "motion": "motion description",
    "constraints": "constraints",
    "stop": "stop condition",
}


def _at(x, env):
    return x.fn(env) if isinstance(x, Varying) else jnp.asarray(x)


def _create(kind):
    def make(ctx, args, kw, node):
        src = ctx.src
        if kw:
            raise src.error(f"create{kind} takes no keyword arguments", node)
        need = {"Point": (2,), "Line": (3,), "LineSegment": (3,), "Plane": (2, 3)}[kind]
        if len(args) not in need:
            raise src.error(
                f"create{kind}('name', …) takes {' or '.join(map(str, need))} arguments, got {len(args)}", node
            )
        _name_arg(args[0], src, node)
        if kind == "Plane" and len(args) == 2:  # createPlane('name', Rectangle): the rectangle's plane
            r = args[1]
            if not isinstance(r, (Rectangle, Plane)):
                raise src.error(f"createPlane('name', R) needs a Rectangle or a Plane, got a {_kind(r)}", node)
            if isinstance(r, Plane):
                return r
            return Plane(np.asarray(r.centre), np.asarray(r.normal), poc=r.poc)
        vals = [
            a if isinstance(a, Varying) else _num(a, f"argument {i + 2} of create{kind}", src, node, shape=(3,))
            for i, a in enumerate(args[1:])
        ]
        for i, v in enumerate(vals):
            if isinstance(v, Varying):  # a time-varying vector: its shape is known once it is evaluated
                shape = ctx.program._probe(v, src, f"argument {i + 2} of create{kind}", node).shape
                if shape != (3,):
                    raise src.error(f"argument {i + 2} of create{kind} must have shape (3,), got {shape}", node)
        cls = {"Point": Point, "Line": Line, "LineSegment": Segment, "Plane": Plane}[kind]
        if not any(isinstance(v, Varying) for v in vals):
            try:
                return cls(*vals)
            except ValueError as err:
                raise src.error(f"create{kind}: {err}", node) from None
        env_at = ctx.env_at

        def motion(t):
            env = env_at(t)
            out = [_at(v, env) for v in vals]
            if kind in ("Line", "Plane"):
                out[1] = out[1] / jnp.linalg.norm(out[1])
            return out[0] if kind == "Point" else tuple(out)

        zeros = [np.zeros(3), np.array([0.0, 0.0, 1.0])] if kind in ("Line", "Plane") else [np.zeros(3), np.ones(3)]
        return cls(*(zeros[:1] if kind == "Point" else zeros), motion=motion)

    return make


def _world_position(ctx, args, kw, node):
    src = ctx.src
    if len(args) != 1 or kw:
        raise src.error("getWorldPosition(P) takes one primitive", node)
    p = args[0]
    if not isinstance(p, (Point, Frame, Sphere)):
        raise src.error(f"getWorldPosition needs a Point, Frame or Sphere, got a {_kind(p)}", node)

    def position(poses, t):
        r = task.resolve(p, poses, t)
        return r[0] if isinstance(p, (Frame, Sphere)) else r

    if p.poc is not None:  # on a robot: where the robots start
        return np.asarray(position(ctx.start_poses(p.poc, src, node), 0.0))
    if p.motion is not None:
        return Varying(lambda env: position({}, env["time"]))
    return np.asarray(position({}, 0.0))


def _trapezoidal(ctx, args, kw, node):
    """trapezoidal(time, acc, vel, length) → s ∈ [0, 1] (the normalised path parameter of 5.1)."""
    src = ctx.src
    if len(args) != 4 or kw:
        raise src.error("trapezoidal(time, acc, vel, length) takes 4 arguments", node)
    acc, vel, length = (float(_num(a, w, src, node)) for a, w in zip(args[1:], ("acc", "vel", "length")))
    if not (acc > 0 and vel > 0 and length > 0):
        raise src.error(f"trapezoidal needs acc > 0, vel > 0, length > 0; got {acc:g}, {vel:g}, {length:g}", node)
    tt = args[0]
    return _lift(lambda t: task.trapezoidal(t, acc, vel, length)[0] / length, [tt])


def _sinusoidal(ctx, args, kw, node):
    """sinusoidal(time, duration) → s ∈ [0, 1], rest to rest."""
    src = ctx.src
    if len(args) != 2 or kw:
        raise src.error("sinusoidal(time, duration) takes 2 arguments", node)
    d = float(_num(args[1], "duration", src, node))
    if not d > 0:
        raise src.error(f"sinusoidal needs duration > 0, got {d:g}", node)
    return _lift(lambda t: task.sinusoidal(t, d)[0], [args[0]])


def _lift(f, args):
    """f applied to the arguments: folded to a constant when none varies, a Varying otherwise."""
    if not any(isinstance(a, Varying) for a in args):
        return np.asarray(f(*[jnp.asarray(a) for a in args]))
    return Varying(lambda env: f(*[_at(a, env) for a in args]))


_MATH = {
    "sin": jnp.sin,
    "cos": jnp.cos,
    "tan": jnp.tan,
    "asin": jnp.arcsin,
    "acos": jnp.arccos,
    "atan": jnp.arctan,
    "sqrt": jnp.sqrt,
    "exp": jnp.exp,
    "log": jnp.log,
    "abs": jnp.abs,
    "deg2rad": jnp.deg2rad,
    "rad2deg": jnp.rad2deg,
    "norm": jnp.linalg.norm,
    "normalize": lambda v: v / jnp.linalg.norm(v),
}
_MATH2 = {"atan2": jnp.arctan2, "min": jnp.minimum, "max": jnp.maximum, "dot": jnp.dot, "cross": jnp.cross}


def _math(name, nargs):
    f = _MATH.get(name) or _MATH2.get(name)

    def call(ctx, args, kw, node):
        if len(args) != nargs or kw:
            raise ctx.src.error(f"{name} takes {nargs} argument{'s' if nargs > 1 else ''}, got {len(args)}", node)
        for a in args:
            _arith(a, ctx.src, node)
        return ctx.check(_lift(f, args), node)

    return call


def _clamp(ctx, args, kw, node):
    if len(args) != 3 or kw:
        raise ctx.src.error("clamp(lo, x, hi) takes 3 arguments", node)
    return ctx.check(_lift(lambda lo, x, hi: jnp.clip(x, lo, hi), args), node)


# constraint functions and actions are registered by `constraints_lib` (Coincident, Parallel, …)
from . import constraints_lib  # noqa: E402

BUILTINS = {
    "createPoint": _create("Point"),
    "createLine": _create("Line"),
    "createLineSegment": _create("LineSegment"),
    "createPlane": _create("Plane"),
    "getWorldPosition": _world_position,
    "trapezoidal": _trapezoidal,
    "sinusoidal": _sinusoidal,
    "clamp": _clamp,
    **{n: _math(n, 1) for n in _MATH},
    **{n: _math(n, 2) for n in _MATH2},
    **constraints_lib.FUNCTIONS,
}
# no infinities: a one-sided bound is written by leaving the other side out
CONSTANTS = {"pi": np.asarray(np.pi), "true": True, "false": False}


# --- compiling expressions ---------------------------------------------------------------------

_ALLOWED = (
    ast.Expression,
    ast.BinOp,
    ast.UnaryOp,
    ast.BoolOp,
    ast.Compare,
    ast.Call,
    ast.Name,
    ast.Load,
    ast.Attribute,
    ast.Constant,
    ast.List,
    ast.IfExp,
    ast.keyword,
    ast.Subscript,
    ast.Add,
    ast.Sub,
    ast.Mult,
    ast.Div,
    ast.Pow,
    ast.USub,
    ast.UAdd,
    ast.Not,
    ast.And,
    ast.Or,
    ast.Lt,
    ast.LtE,
    ast.Gt,
    ast.GtE,
    ast.Eq,
    ast.NotEq,
)
_BINOPS = {ast.Add: jnp.add, ast.Sub: jnp.subtract, ast.Mult: jnp.multiply, ast.Div: jnp.divide, ast.Pow: jnp.power}
_CMPOPS = {
    ast.Lt: jnp.less,
    ast.LtE: jnp.less_equal,
    ast.Gt: jnp.greater,
    ast.GtE: jnp.greater_equal,
    ast.Eq: jnp.equal,
    ast.NotEq: jnp.not_equal,
}
_REFUSED = {
    ast.BitXor: "'^' is not a power here: write x ** 2",
    ast.Lambda: "lambdas are not part of the language",
    ast.NamedExpr: "':=' only at the start of a statement",
    ast.Starred: "'*' unpacking is not allowed",
    ast.Dict: "dictionaries are not part of the language",
    ast.Tuple: "use [x, y, z] for vectors",
    ast.JoinedStr: "f-strings are not part of the language",
    ast.Slice: "slices are not allowed",
    ast.ListComp: "comprehensions are not part of the language",
    ast.GeneratorExp: "comprehensions are not part of the language",
}


class _Ctx:
    """What compiling one statement needs: its source position, the names in scope, and access to
    the Motion Description at a time t and to the robots' start poses."""

    def __init__(self, program, src, time_ok):
        self.program, self.src, self.time_ok = program, src, time_ok
        self.index = len(program.motion)  # the Motion Description statements before this one

    def env_at(self, t):
        return self.program.env_at(t, upto=self.index)

    def start_poses(self, poc, src, node):
        return self.program.start_poses(poc, src, node)

    def check(self, value, node):
        """Constants must be finite numbers (a folded 1e308 * 10 is refused here)."""
        if isinstance(value, np.ndarray) and value.dtype.kind == "f" and not np.all(np.isfinite(value)):
            raise self.src.error(f"the value is not finite ({value})", node)
        return value


def _compile(node, ctx, depth=0):
    src = ctx.src
    if depth > MAX_DEPTH:
        raise src.error(f"expression nested deeper than {MAX_DEPTH}", node)
    for bad, why in _REFUSED.items():
        if isinstance(node, bad) or (isinstance(node, ast.BinOp) and isinstance(node.op, bad)):
            raise src.error(why, node)
    if not isinstance(node, _ALLOWED) or (isinstance(node, ast.BinOp) and type(node.op) not in _BINOPS):
        raise src.error(f"{type(getattr(node, 'op', node)).__name__} is not part of the task language", node)
    rec = lambda n: _compile(n, ctx, depth + 1)  # noqa: E731

    if isinstance(node, ast.Expression):
        return rec(node.body)
    if isinstance(node, ast.Constant):
        v = node.value
        if isinstance(v, bool):
            return v
        if isinstance(v, (int, float)):
            if not (abs(v) <= MAX_MAGNITUDE):  # (NaN and ±inf fail too; huge ints never reach NumPy)
                raise src.error(f"number {v!r} is out of range (|x| ≤ {MAX_MAGNITUDE:g})", node)
            return np.asarray(float(v))
        if isinstance(v, str):
            if len(v) > MAX_STRING or not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", v):
                raise src.error(
                    f"a name string must be an identifier of at most {MAX_STRING} characters, got {v[:20]!r}", node
                )
            return v
        raise src.error(f"constant {type(v).__name__} is not part of the task language", node)
    if isinstance(node, ast.Name):
        return ctx.program.lookup(node.id, ctx, node)
    if isinstance(node, ast.Attribute):
        if node.attr.startswith("_"):
            raise src.error(f"field {node.attr!r}: names starting with '_' are not accessible", node)
        return _field(rec(node.value), node.attr, src, node)
    if isinstance(node, ast.List):
        items = [rec(e) for e in node.elts]
        if not items:
            raise src.error("an empty vector", node)
        for e, v in zip(node.elts, items):
            if not isinstance(v, Varying):
                _num(v, "a vector element", src, e)
        return ctx.check(_lift(lambda *xs: jnp.stack([jnp.asarray(x, float) for x in xs]), items), node)
    if isinstance(node, ast.Subscript):
        base = rec(node.value)
        idx = rec(node.slice)
        i = _num(idx, "an index", src, node.slice)
        if i != int(i):
            raise src.error("an index must be a whole number", node.slice)
        if isinstance(base, Varying):  # its shape: from the value at t = 0 (the same at every t)
            n = ctx.program._probe(base, src, "the indexed value", node.value).shape
        else:
            _arith(base, src, node.value)
            n = np.shape(base)
        if len(n) != 1:
            raise src.error(f"only a vector can be indexed, got a {'number' if not n else f'array {n}'}", node.value)
        if not isinstance(base, Varying):
            _num(base, "an indexed value", src, node.value, shape=n)
        if not 0 <= int(i) < n[0]:
            raise src.error(f"index {int(i)} out of range for a vector of {n[0]}", node.slice)
        return _lift(lambda b: b[int(i)], [base])
    if isinstance(node, ast.UnaryOp):
        v = rec(node.operand)
        if isinstance(node.op, ast.Not):
            return _lift(jnp.logical_not, [_bool(v, src, node.operand)])
        _arith(v, src, node.operand)
        return v if isinstance(node.op, ast.UAdd) else _lift(jnp.negative, [v])
    if isinstance(node, ast.BinOp):
        a, b = rec(node.left), rec(node.right)
        _arith(a, src, node.left)
        _arith(b, src, node.right)
        _shapes_agree(a, b, src, node)
        return ctx.check(_lift(_BINOPS[type(node.op)], [a, b]), node)
    if isinstance(node, ast.BoolOp):
        vals = [_bool(rec(v), src, v) for v in node.values]
        f = jnp.logical_and if isinstance(node.op, ast.And) else jnp.logical_or
        out = vals[0]
        for v in vals[1:]:
            out = _lift(f, [out, v])
        return out
    if isinstance(node, ast.Compare):
        left = rec(node.left)
        out = None
        for op, right_node in zip(node.ops, node.comparators):
            right = rec(right_node)
            for v, n in ((left, node.left), (right, right_node)):
                _arith(v, src, n)
                if not isinstance(v, Varying) and np.asarray(v).ndim:
                    raise src.error("comparisons are between scalars", n)
            c = _lift(_CMPOPS[type(op)], [left, right])
            out = c if out is None else _lift(jnp.logical_and, [out, c])
            left = right
        return out
    if isinstance(node, ast.IfExp):
        c, a, b = _bool(rec(node.test), src, node.test), rec(node.body), rec(node.orelse)
        _arith(a, src, node.body)
        _arith(b, src, node.orelse)
        return _lift(jnp.where, [c, a, b])
    if isinstance(node, ast.Call):
        if not isinstance(node.func, ast.Name):
            raise src.error("only the built-in functions can be called (a name followed by arguments)", node)
        name = node.func.id
        if name.startswith("_"):
            raise src.error(f"{name!r}: names starting with '_' are not accessible", node.func)
        if name not in BUILTINS:
            raise src.error(
                f"unknown function {name!r}{_hint(name, BUILTINS)}; known: {', '.join(sorted(BUILTINS))}", node.func
            )
        args = [rec(a) for a in node.args]
        kw = {}
        for k in node.keywords:
            if k.arg is None:
                raise src.error("'**' unpacking is not allowed", k)
            kw[k.arg] = (rec(k.value), k.value)
        return BUILTINS[name](ctx, args, kw, node)
    raise src.error(f"{type(node).__name__} is not part of the task language", node)  # pragma: no cover


def _hint(name, known):
    """Why an unknown name may not be the one meant: a non-ASCII look-alike letter (Cyrillic 'е' for
    'e'), or a close spelling of a known name."""
    odd = [(k, ch) for k, ch in enumerate(name) if not ch.isascii()]
    if odd:
        k, ch = odd[0]
        return (
            f" (character {k + 1}, {ch!r}, is {unicodedata.name(ch, 'a non-ASCII character')} U+{ord(ch):04X}, "
            f"not an ASCII letter)"
        )
    return did_you_mean(name, known)


def _arith(v, src, node):
    if isinstance(v, Varying):
        return
    if isinstance(v, NOT_NUMBERS):
        raise src.error(f"arithmetic on a {_kind(v)}", node)


def _bool(v, src, node):
    if isinstance(v, Varying):
        return v
    if isinstance(v, (bool, np.bool_)) or (isinstance(v, (np.ndarray, jax.Array)) and np.asarray(v).dtype == bool):
        return v
    raise src.error(f"expected a boolean (a comparison such as s >= 1), got a {_kind(v)}", node)


def _shapes_agree(a, b, src, node):
    if isinstance(a, Varying) or isinstance(b, Varying):
        return
    sa, sb = np.shape(a), np.shape(b)
    if sa and sb and sa != sb:
        raise src.error(f"vectors of different sizes: {sa[0]} and {sb[0]}", node)


# --- statements and files ------------------------------------------------------------------------


def split_statements(text: str, src: Src):
    """(statement text, Src) for each statement of a field: ended by ';' or a newline outside
    brackets; comments (# or //) dropped; strings kept whole."""
    out, buf, depth, start = [], [], 0, None
    line, col = src.line, src.col
    i, n = 0, len(text)
    quote = None
    opened = []
    while i < n:
        ch = text[i]
        if quote:
            buf.append(ch)
            if ch == quote:
                quote = None
            elif ch == "\n":
                raise TaskFileError("a string is not closed on its line", src.file, line, col)
        elif ch in "'\"":
            quote = ch
            start = start or (line, col)
            buf.append(ch)
        elif ch == "#" or text.startswith("//", i):
            while i < n and text[i] != "\n":
                i += 1
            continue
        elif ch in "([{":
            depth += 1
            opened.append((line, col))
            if depth > MAX_DEPTH:
                raise TaskFileError(f"brackets nested deeper than {MAX_DEPTH}", src.file, line, col)
            start = start or (line, col)
            buf.append(ch)
        elif ch in ")]}":
            depth -= 1
            if depth < 0:
                raise TaskFileError(f"unmatched {ch!r}", src.file, line, col)
            opened.pop()
            buf.append(ch)
        elif ch == ";" or (ch == "\n" and depth == 0):
            if depth > 0 and ch == ";":
                raise TaskFileError("';' inside brackets (a bracket is not closed)", src.file, *opened[-1])
            s = "".join(buf).strip()
            if s:
                out.append((s, Src(src.file, *start)))
            buf, start = [], None
        else:
            if not ch.isspace():
                start = start or (line, col)
            if buf or not ch.isspace():
                buf.append(ch)
        if ch == "\n":
            line, col = line + 1, 1
        else:
            col += 1
        i += 1
        if len(buf) > MAX_STATEMENT_CHARS:
            raise TaskFileError(f"a statement longer than {MAX_STATEMENT_CHARS} characters", src.file, *start)
    if quote:
        raise TaskFileError("a string is not closed", src.file, line, col)
    if depth > 0:
        raise TaskFileError("a bracket is not closed", src.file, *opened[-1])
    s = "".join(buf).strip()
    if s:
        out.append((s, Src(src.file, *start)))
    return out


_ASSIGN = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)\s*:=\s*")


def _parse(expr: str, src: Src, col_shift: int):
    s = Src(src.file, src.line, src.col + col_shift)
    try:
        tree = ast.parse(expr, mode="eval")
    except SyntaxError as err:
        line = src.line + (err.lineno or 1) - 1
        col = (s.col if (err.lineno or 1) == 1 else 1) + max((err.offset or 1) - 1, 0)
        raise TaskFileError(f"syntax error: {err.msg}", src.file, line, col) from None
    except (RecursionError, MemoryError, ValueError) as err:
        raise s.error(f"expression cannot be parsed ({type(err).__name__}: nested too deeply or too large)") from None
    return tree, s


_T0 = jnp.asarray(0.0)  # the time of the load-time probe (Program.env_at answers it from stored values)


class _Recording:
    """A read-only env that records which names a formula reads."""

    def __init__(self, data):
        self.data, self.read = data, set()

    def __getitem__(self, key):
        self.read.add(key)
        return self.data[key]


@dataclass
class Task:
    """One compiled task: its levels of constraints (priority 1 first), the gains per constraint
    name, the stop condition `stop(t) → bool` (a JAX function of time), and where it came from."""

    name: str
    levels: list  # [[task.Constraint, …], …], highest task priority first
    gains: dict
    stop: Callable
    variables: dict  # the Context and constant Motion Description values (numbers, primitives)
    env_at: Callable  # t → {variable: value} of the time-varying Motion Description (e.g. to draw targets)
    durations: tuple  # the durations of the actions' profiles, if any
    sources: dict = dataclasses.field(default_factory=dict)  # constraint name → "file:line" of its call


class Program:
    """Compiles one task's four fields against a scene's names."""

    def __init__(self, names: dict, start_poses: Callable | None = None, file: str = "<task>"):
        for k in names:
            if not IDENTIFIER.fullmatch(k):
                raise ValueError(f"scene name {k!r} is not an identifier (ASCII letter, then letters, digits, _)")
        self.scene_names = dict(names)
        self._start_poses = start_poses
        self.file = file
        self.constraint_srcs: list = []  # the Src of each ConstraintSet `constraints` returned, in order
        self.consts: dict = {}
        self.motion: dict = {}  # name → Varying, in the order of the Motion Description
        self._at0: dict = {}  # name → its value at t = 0 (each statement is evaluated once at load time)

    # names ---------------------------------------------------------------------------------
    def lookup(self, name, ctx, node):
        if name.startswith("_"):
            raise ctx.src.error(f"{name!r}: names starting with '_' are not accessible", node)
        if name == "time":
            if not ctx.time_ok:
                raise ctx.src.error("'time' is only defined in Motion Description and Stop Condition", node)
            return Varying(lambda env: env["time"])
        if name in self.consts:
            return self.consts[name]
        if name in self.motion:
            return Varying(lambda env, name=name: env[name])
        if name in self.scene_names:
            v = self.scene_names[name]
            if isinstance(v, Ambiguous):
                raise ctx.src.error(f"{name!r} is ambiguous: write one of {', '.join(v.options)}", node)
            return v
        if name in CONSTANTS:
            return CONSTANTS[name]
        if name in BUILTINS:
            raise ctx.src.error(f"{name!r} is a function: call it with arguments", node)
        known = sorted(set(self.consts) | set(self.motion) | set(self.scene_names))
        raise ctx.src.error(
            f"unknown name {name!r}{_hint(name, known)}; defined here: {', '.join(known) or 'nothing yet'}", node
        )

    def env_at(self, t, upto=None):
        if t is _T0:  # the load-time probe: the values at t = 0 were computed once, in order
            names = list(self.motion)[:upto]
            return {"time": t, **{k: self._at0[k] for k in names}}
        env = {"time": t}
        for k, (name, v) in enumerate(self.motion.items()):
            if upto is not None and k >= upto:
                break
            env[name] = v.fn(env)
        return env

    def start_poses(self, poc, src, node):
        if self._start_poses is None:
            raise src.error(
                f"getWorldPosition of a primitive on {poc[0]}/{poc[1]} needs the robots' start "
                f"configuration (load the task with a scene)",
                node,
            )
        return self._start_poses(poc)

    # fields (each a list of (statement, Src) from `split_statements`) ---------------------------
    def assignments(self, stmts, time_ok):
        probed = []
        for s, where in stmts:
            m = _ASSIGN.match(s)
            if not m:
                raise where.error("expected 'name := expression;'")
            name = m.group(1)
            if name.startswith("_") or name == "time" or name in BUILTINS or name in CONSTANTS:
                raise where.error(f"{name!r} is reserved and cannot be assigned")
            if name in self.scene_names:
                raise where.error(f"{name!r} is a scene name and cannot be assigned")
            if name in self.consts or name in self.motion:
                raise where.error(f"{name!r} is already defined")
            tree, s_expr = _parse(s[m.end() :], where, m.end())
            v = _compile(tree, _Ctx(self, s_expr, time_ok))
            if isinstance(v, ConstraintSet):
                raise s_expr.error("a constraint belongs in the Constraints field")
            if isinstance(v, Varying):
                self._at0[name] = self._probe(v, s_expr, name, trace=False)
                self.motion[name] = v
                probed.append((name, v, s_expr))
            else:
                self.consts[name] = v
        if probed:  # one trace of the whole field; only when it fails, one per statement to find where
            try:
                jax.eval_shape(lambda t: self.env_at(t), jnp.asarray(0.0))
            except Exception as err:  # noqa: BLE001 (a JAX error in the user's formulas, located below)
                for name, v, s_expr in probed:
                    self._probe(v, s_expr, name)
                raise probed[0][2].error(
                    f"the Motion Description cannot be traced: {type(err).__name__}: {str(err).splitlines()[0][:200]}"
                ) from None

    def _probe(self, v, src, name, node=None, trace=True):
        """Evaluate a time-varying value at t = 0 (and, with `trace`, trace it as under jit) so a bad
        formula fails at load time with its position, not inside a rollout. Returns the value at t = 0.

        Linear in the number of statements: the earlier Motion Description values enter as their
        stored values at t = 0 (eagerly) and as abstract inputs (traced), never by re-running the
        statements that made them."""
        env = _Recording(self.env_at(_T0, upto=len(self.motion)))
        try:
            val = np.asarray(v.fn(env))
            if trace:
                deps = {k: env.data[k] for k in env.read if k != "time"}
                jax.eval_shape(lambda t, d: v.fn({**d, "time": t}), jnp.asarray(0.0), deps)
        except TaskFileError:
            raise
        except Exception as err:  # a JAX shape/type error in the user's formula
            raise src.error(
                f"{name} cannot be evaluated: {type(err).__name__}: {str(err).splitlines()[0][:200]}", node
            ) from None
        if val.dtype.kind == "f" and not np.all(np.isfinite(val)):
            raise src.error(f"{name} is not finite at time = 0 ({val})", node)
        return val

    def _expressions(self, stmts, no_assignment, time_ok):
        """(value, parsed tree, Src) of each statement of a field that holds expressions only;
        `no_assignment` is the error for a `name := …` there."""
        for s, where in stmts:
            if _ASSIGN.match(s):
                raise where.error(no_assignment)
            tree, s_expr = _parse(s, where, 0)
            yield _compile(tree, _Ctx(self, s_expr, time_ok)), tree, s_expr

    def constraints(self, stmts, src):
        out = []
        for v, tree, s_expr in self._expressions(
            stmts, "the Constraints field holds constraint calls, not assignments", time_ok=False
        ):
            if not isinstance(v, ConstraintSet):
                what = "expected a constraint such as Coincident(A, B)"
                raise s_expr.error(
                    what
                    if not isinstance(tree.body, ast.Call)
                    else f"expected a constraint or an action, got a {_kind(v)}",
                    tree.body,
                )
            out.append(v)
            self.constraint_srcs.append(s_expr)
        if not out:
            raise TaskFileError("the Constraints field is empty", src.file, src.line, src.col)
        return out

    def stop(self, stmts):
        conds = []
        for v, tree, s_expr in self._expressions(
            stmts, "the Stop Condition is a boolean expression, not an assignment", time_ok=True
        ):
            _bool(v, s_expr, tree.body)
            if isinstance(v, Varying):  # what it yields at t = 0 must be a boolean too
                val = self._probe(v, s_expr, "the Stop Condition")
                if val.dtype != bool or val.ndim:
                    raise s_expr.error(
                        f"expected a boolean (a comparison such as s >= 1), got a time-varying "
                        f"{'number' if val.ndim == 0 else 'vector'}",
                        tree.body,
                    )
            conds.append(v)
        return conds


@dataclass(frozen=True)
class Section:
    """A field's text and where it starts in the file."""

    text: str
    src: Src


def _sections_from_text(text: str, file: str):
    """[(task name, {field: Section})] from the KSMG text layout: optional `Task <name>` lines, and
    the four headings alone on their lines (a trailing ':' allowed)."""
    tasks, cur, name, field_, buf, buf_src = [], {}, None, None, [], None

    def flush():
        nonlocal buf
        if field_ is not None:
            if field_ in cur:
                raise TaskFileError(
                    f"the field {field_.title()!r} appears twice in one task", file, buf_src.line - 1, 1
                )
            cur[field_] = Section("\n".join(buf), buf_src)
        buf = []

    lines = text.split("\n")
    for k, raw in enumerate(lines, start=1):
        head = raw.strip().rstrip(":").strip().lower()
        m = re.fullmatch(r"task\s+([A-Za-z_][A-Za-z0-9_]*)", raw.strip().rstrip(":").strip(), re.I)
        if m or head == "task":
            flush()
            if cur or name is not None:
                tasks.append((name, cur))
            cur, name, field_ = {}, (m.group(1) if m else f"task{len(tasks) + 1}"), None
            continue
        if head in SECTIONS:
            flush()
            field_, buf_src = head, Src(file, k + 1, 1)
            continue
        if field_ is None:
            if raw.strip() and not raw.strip().startswith(("#", "//")):
                raise TaskFileError(
                    "text before the first field; expected one of: Context, Motion Description, "
                    "Constraints, Stop Condition (or 'Task <name>')",
                    file,
                    k,
                    1,
                )
            continue
        buf.append(raw)
    flush()
    if cur or name is not None:
        tasks.append((name or "task1", cur))
    return tasks


def _sections_from_toml(text: str, file: str):
    """[[task]] tables with name, context, motion, constraints, stop (strings; use ''' for
    multi-line text so line and column numbers match the file)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        m = re.search(r"line (\d+), column (\d+)", str(err))
        raise TaskFileError(f"TOML: {err}", file, *(map(int, m.groups()) if m else (0, 0))) from None
    except RecursionError:  # tomllib parses nested arrays and inline tables recursively
        raise TaskFileError("TOML: arrays or tables nested too deeply", file, 1, 1) from None
    items = data.get("task")
    if not isinstance(items, list) or not items or set(data) - {"task"}:
        raise TaskFileError(
            "a TOML task file holds [[task]] tables only (name, context, motion, constraints, stop)", file, 1, 1
        )
    # where each field's text starts in the file, in order of appearance
    starts = [
        (m.group(1), text.count("\n", 0, m.end()) + 1, m.end())
        for m in re.finditer(r"^\s*(context|motion|constraints|stop)\s*=\s*('''|\"\"\"|'|\")", text, re.M)
    ]
    out, pos = [], 0
    for i, t in enumerate(items):
        if not isinstance(t, dict):
            raise TaskFileError("each [[task]] must be a table", file, 1, 1)
        bad = set(t) - set(_TOML_FIELDS) - {"name"}
        if bad:
            raise TaskFileError(
                f"task {i + 1}: unknown keys {sorted(bad)}; allowed: name, {', '.join(_TOML_FIELDS)}", file, 1, 1
            )
        secs = {}
        for key in [k for k in t if k in _TOML_FIELDS]:
            if not isinstance(t[key], str):
                raise TaskFileError(f"task {i + 1}: {key} must be a string", file, 1, 1)
            while pos < len(starts) and starts[pos][0] != key:
                pos += 1
            line, off = (starts[pos][1], starts[pos][2]) if pos < len(starts) else (0, 0)
            pos += 1
            multi = text[off - 3 : off] in ("'''", '"""')
            if multi and text[off : off + 1] == "\n":
                line, col = line + 1, 1
            else:
                col = off - text.rfind("\n", 0, off)
            secs[_TOML_FIELDS[key]] = Section(t[key], Src(file, line, col))
        out.append((str(t.get("name", f"task{i + 1}")), secs))
    return out


def parse_tasks(
    text: str, names: dict | None = None, *, file: str = "<task>", start_poses=None, fmt: str | None = None
) -> list:
    """Compile the tasks of a task description (KSMG text layout, or TOML with `fmt="toml"`) against
    the scene names `names` ({name: Namespace | primitive | number}). Returns [Task]."""
    if len(text.encode()) > MAX_FILE_BYTES:
        raise TaskFileError(f"the file is larger than {MAX_FILE_BYTES} bytes", file, 1, 1)
    if "\x00" in text:
        raise TaskFileError("the file contains a NUL byte", file, 1, 1)
    text = text.removeprefix("\ufeff")  # a UTF-8 byte-order mark
    refuse_invisible(text, lambda m, line, col: TaskFileError(m, file, line, col))
    raw = _sections_from_toml(text, file) if fmt == "toml" else _sections_from_text(text, file)
    if not raw:
        raise TaskFileError(
            "no task: expected the fields Context, Motion Description, Constraints, Stop Condition", file, 1, 1
        )
    fields = [
        (name, {k: (split_statements(sec.text, sec.src), sec.src) for k, sec in secs.items()}) for name, secs in raw
    ]
    if sum(len(stmts) for _, f in fields for stmts, _ in f.values()) > MAX_STATEMENTS:
        raise TaskFileError(f"more than {MAX_STATEMENTS} statements", file, 1, 1)
    tasks = []
    seen = set()
    for name, f in fields:
        if name in seen:
            raise TaskFileError(f"two tasks named {name!r}", file, 1, 1)
        seen.add(name)
        if "constraints" not in f:
            raise TaskFileError(f"task {name}: the Constraints field is missing", file, 1, 1)
        prog = Program(names or {}, start_poses, file)
        if "context" in f:
            prog.assignments(f["context"][0], time_ok=False)
        if "motion description" in f:
            prog.assignments(f["motion description"][0], time_ok=True)
        sets = prog.constraints(*f["constraints"])
        conds = prog.stop(f["stop condition"][0]) if "stop condition" in f else []
        tasks.append(_assemble(name, prog, sets, conds, f["constraints"][1]))
    return tasks


def _assemble(name, prog, sets, conds, src):
    """Levels by priority (1 first); every constraint gets a unique name (`coincident`,
    `coincident_2`, …) so its gains and its rows in the log can be told apart."""
    levels, gains, used, sources = [], {}, {}, {}
    where = {id(s): w for s, w in zip(sets, prog.constraint_srcs)}
    for p in sorted({s.priority for s in sets}):
        lvl = []
        for s in (s for s in sets if s.priority == p):
            for c in s.constraints:
                used[c.name] = used.get(c.name, 0) + 1
                c2 = c if used[c.name] == 1 else dataclasses.replace(c, name=f"{c.name}_{used[c.name]}")
                lvl.append(c2)
                if id(s) in where:
                    sources[c2.name] = f"{where[id(s)].file}:{where[id(s)].line}"
                if c.name in s.gains:
                    gains[c2.name] = s.gains[c.name]
        levels.append(lvl)
    durations = tuple(s.duration for s in sets if s.duration is not None)
    if conds:

        def stop(t):
            env = prog.env_at(t)
            out = jnp.asarray(False)
            for c in conds:
                out = out | jnp.asarray(_at(c, env), bool)
            return out
    elif durations:
        t_end = max(durations)

        def stop(t):
            return jnp.asarray(t) >= t_end
    else:
        raise TaskFileError(
            f"task {name}: the Stop Condition field is missing (needed unless an action gives the duration)",
            src.file,
            src.line,
            src.col,
        )
    return Task(name, levels, gains, stop, dict(prog.consts), prog.env_at, durations, sources)


def load_tasks(path, names: dict | None = None, start_poses=None) -> list:
    """Read and compile a task file: `.toml` ([[task]] tables) or the KSMG text layout (any other
    extension, e.g. `.task`)."""
    path = Path(path)
    text = read_text_file(
        path, MAX_FILE_BYTES, lambda m, line, col: TaskFileError(m, str(path), line, col), "task file"
    )
    return parse_tasks(
        text, names, file=str(path), start_poses=start_poses, fmt="toml" if path.suffix.lower() == ".toml" else None
    )
