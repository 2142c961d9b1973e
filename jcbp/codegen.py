"""C code from a jittable function of fixed shapes: `c_function(fn, example_args, name)` writes
`name.h` and `name.c` — C99, libm only, no allocation, no globals, re-entrant.

How. `jcbp._lanes` replays the function's one-problem jaxpr element by element (constants folded,
no dot, no gather, no LAPACK). Traced with one lane, that replay is a jaxpr of scalar operations
on (1,) arrays, `while` loops, `cond`s and nothing else; this module writes that jaxpr out as C,
one statement per equation: a `while` stays a loop, a `cond` an `if` chain. The C function is the
solver's own equations, not a second transcription. A primitive this writer does not know is
refused by name at generation time (`CodegenError`).

The generated function is `void name(const T *in, T *out)`: the arguments' elements flattened in
order (each argument row-major), then the outputs the same way; T is `double` (dtype float64) or
`float` (float32). Integer and boolean inputs and outputs travel as T (exact below 2^53 / 2^24).
Floating-point semantics are C's: compile without -ffast-math (the tests use -O2 -fno-fast-math
-ffp-contract=off, which keeps IEEE results of +, −, ×, ÷ and sqrt equal to XLA's; libm's
transcendental functions may differ from XLA's in the last bits).
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from . import _lanes

__all__ = ["CodegenError", "c_function", "c_solve", "c_step", "scalar_jaxpr"]


class CodegenError(NotImplementedError):
    """The function uses something the C writer cannot express (named in the message)."""


def scalar_jaxpr(fn, example_args):
    """The one-lane replay of fn at example_args (arrays of fixed shapes) as a ClosedJaxpr whose
    inputs are the arguments' elements (flattened, each a (1,) array) and outputs likewise, plus
    the output avals of fn."""
    args = [jnp.asarray(a) for a in example_args]
    closed = jax.make_jaxpr(fn)(*args)
    sizes = [int(np.prod(a.shape, dtype=int)) for a in args]

    def replay(*flat):
        objs, k = [], 0
        for a, n in zip(args, sizes):
            o = np.empty(a.shape, dtype=object)
            for i, idx in enumerate(np.ndindex(a.shape)):
                o[idx] = flat[k + i]
            objs.append(o)
            k += n
        try:
            outs = _lanes.evaluate(closed, objs, B=1)
        except CodegenError:
            raise
        except NotImplementedError as err:  # the lane replay's refusal names the primitive
            raise CodegenError(f"codegen: {err}") from None
        res = []
        for o, aval in zip(outs, closed.out_avals):
            for e in np.asarray(o, object).ravel():
                res.append(jnp.full((1,), e, aval.dtype) if isinstance(e, np.generic) else e.astype(aval.dtype))
        return res

    flat_args = [jnp.zeros((1,), a.dtype) for a, n in zip(args, sizes) for _ in range(n)]
    scalar = jax.make_jaxpr(replay)(*flat_args)
    return _dce(scalar), closed.out_avals


def _dce(closed):
    """The jaxpr without the equations no output needs (the replay leaves some; C would warn)."""
    try:
        from jax._src.interpreters import partial_eval as pe
    except ImportError:  # pragma: no cover - a JAX without it: keep every equation
        return closed
    jaxpr, used = pe.dce_jaxpr(closed.jaxpr, [True] * len(closed.jaxpr.outvars), instantiate=True)
    if not all(used):  # an unused input stays an argument of the C function
        jaxpr = jaxpr.replace(invars=closed.jaxpr.invars) if hasattr(jaxpr, "replace") else jaxpr
    return jax.extend.core.ClosedJaxpr(jaxpr, closed.consts) if not hasattr(jaxpr, "consts") else jaxpr


# --- the C writer ---------------------------------------------------------------------------------
_CTYPE = {
    np.dtype(np.float64): "double",
    np.dtype(np.float32): "float",
    np.dtype(np.int32): "int32_t",
    np.dtype(np.uint32): "uint32_t",
    np.dtype(np.int64): "int64_t",
    np.dtype(np.uint64): "uint64_t",
    np.dtype(np.int8): "int8_t",
    np.dtype(np.uint8): "uint8_t",
    np.dtype(np.int16): "int16_t",
    np.dtype(np.bool_): "int",
}
_BIN = {
    "add": "+",
    "add_any": "+",
    "sub": "-",
    "mul": "*",
    "div": "/",
    "lt": "<",
    "le": "<=",
    "gt": ">",
    "ge": ">=",
    "eq": "==",
    "ne": "!=",
}
_BITS = {"and": "&", "or": "|", "xor": "^", "shift_left": "<<", "shift_right_logical": ">>"}
_MATH1 = {
    "sqrt": "sqrt",
    "exp": "exp",
    "log": "log",
    "sin": "sin",
    "cos": "cos",
    "tan": "tan",
    "asin": "asin",
    "acos": "acos",
    "atan": "atan",
    "sinh": "sinh",
    "cosh": "cosh",
    "tanh": "tanh",
    "asinh": "asinh",
    "acosh": "acosh",
    "atanh": "atanh",
    "log1p": "log1p",
    "expm1": "expm1",
    "floor": "floor",
    "ceil": "ceil",
    "abs": "fabs",
    "cbrt": "cbrt",
    "exp2": "exp2",
    "log2": "log2",
    "erf": "erf",
}
_MATH2 = {"atan2": "atan2", "pow": "pow", "rem": "fmod", "nextafter": "nextafter", "max": "fmax", "min": "fmin"}
_IDENTITY = {"broadcast_in_dim", "reshape", "squeeze", "expand_dims", "copy", "copy_p", "optimization_barrier"}
_REDUCE = {"reduce_max", "reduce_min", "reduce_sum", "reduce_or", "reduce_and", "reduce_prod", "argmax", "argmin"}


def _literal(v, dtype) -> str:
    dtype = np.dtype(dtype)
    v = np.asarray(v, dtype).reshape(-1)[0]
    if dtype.kind == "f":
        x = float(v)
        if math.isnan(x):
            return "NAN"
        if math.isinf(x):
            return "INFINITY" if x > 0 else "(-INFINITY)"
        lit = x.hex() + ("f" if dtype == np.float32 else "")
        return f"({lit})" if lit.startswith("-") else lit
    if dtype == np.bool_:
        return "1" if bool(v) else "0"
    if dtype.kind == "u":
        return f"{int(v)}u" + ("ll" if dtype.itemsize == 8 else "")
    i = int(v)
    suffix = "ll" if dtype.itemsize == 8 else ""
    if i == np.iinfo(dtype).min:  # no negative literal of the type's minimum in C
        return f"({i + 1}{suffix} - 1)"
    return f"({i}{suffix})" if i < 0 else f"{i}{suffix}"


class _Writer:
    def __init__(self, real: str):
        self.lines, self.count, self.real = [], 0, real
        self.f32 = real == "float"

    def new(self, dtype) -> str:
        self.count += 1
        return f"v{self.count}"

    def ctype(self, dtype) -> str:
        dtype = np.dtype(dtype)
        if dtype not in _CTYPE:
            raise CodegenError(f"codegen: no C type for dtype {dtype}")
        return _CTYPE[dtype]

    def emit(self, depth, s):
        self.lines.append("    " * depth + s)

    def fn(self, name, dtype) -> str:
        return f"{name}f" if np.dtype(dtype) == np.float32 else name

    def jaxpr(self, jaxpr, consts, args, depth):
        """Write the equations of jaxpr (its invars bound to the C expressions args); returns the
        C expressions of its outvars."""
        env = {}

        def read(a):
            if hasattr(a, "val"):  # a Literal
                return _literal(a.val, a.aval.dtype)
            return env[a]

        for v, c in zip(jaxpr.constvars, consts):
            c = np.asarray(c)
            if c.size != 1:
                raise CodegenError(f"codegen: a constant of shape {c.shape} in the scalar jaxpr")
            env[v] = _literal(c, c.dtype)
        for v, a in zip(jaxpr.invars, args):
            env[v] = a
        for eqn in jaxpr.eqns:
            ins = [read(a) for a in eqn.invars]
            outs = self.eqn(eqn, ins, depth)
            for v, o in zip(eqn.outvars, outs):
                env[v] = o
        return [read(a) for a in jaxpr.outvars]

    def assign(self, dtype, expr, depth) -> str:
        v = self.new(dtype)
        self.emit(depth, f"const {self.ctype(dtype)} {v} = {expr};")
        return v

    def eqn(self, eqn, ins, depth):
        name, p = eqn.primitive.name, eqn.params
        outs = eqn.outvars
        for o in outs:
            if int(np.prod(o.aval.shape, dtype=int)) != 1 and name not in ("while", "cond"):
                raise CodegenError(f"codegen: {name} has an output of shape {o.aval.shape} in the scalar jaxpr")
        dt = np.dtype(outs[0].aval.dtype) if outs else None
        T = self.ctype(dt) if dt is not None else None
        if name in _IDENTITY or name in _REDUCE and name not in ("argmax", "argmin"):
            return [ins[0]]
        if name in ("argmax", "argmin"):
            return ["0"]
        if name in _BIN:
            a, b = ins
            if name in ("add", "add_any", "sub", "mul", "div") and dt == np.bool_:
                raise CodegenError(f"codegen: {name} on booleans")
            if dt.kind == "i" and name in (
                "add",
                "add_any",
                "sub",
                "mul",
            ):  # XLA wraps; C's signed overflow is undefined
                U = f"uint{8 * dt.itemsize}_t"
                return [self.assign(dt, f"({T})(({U}){a} {_BIN[name]} ({U}){b})", depth)]
            if dt.kind in "iu" and name == "div":  # XLA: x / 0 = −1 (all ones), INT_MIN / −1 = INT_MIN
                U = f"uint{8 * dt.itemsize}_t"
                guard = f"({b} == 0) ? ({T})-1 : "
                if dt.kind == "i":
                    guard += f"({b} == -1) ? ({T})(({U})0 - ({U}){a}) : "
                return [self.assign(dt, f"{guard}({a} / {b})", depth)]
            return [self.assign(dt, f"{a} {_BIN[name]} {b}", depth)]
        if name in _BITS or name == "shift_right_arithmetic":
            a, b = ins
            if dt == np.bool_ and name in ("and", "or", "xor"):
                return [self.assign(dt, f"({a} {_BITS[name]} {b}) & 1", depth)]
            if name.startswith("shift"):  # XLA: a shift by ≥ the width gives 0 (or the sign); C's is undefined
                W = 8 * dt.itemsize
                U, S = f"uint{W}_t", f"int{W}_t"
                if name == "shift_left":
                    expr = f"(({U}){b} < {W}u) ? ({T})(({U}){a} << {b}) : ({T})0"
                elif name == "shift_right_logical":
                    expr = f"(({U}){b} < {W}u) ? ({T})(({U}){a} >> {b}) : ({T})0"
                else:
                    expr = f"({T})((({U}){b} < {W}u) ? (({S}){a} >> {b}) : ((({S}){a} < 0) ? ({S})-1 : ({S})0))"
                return [self.assign(dt, expr, depth)]
            return [self.assign(dt, f"{a} {_BITS[name]} {b}", depth)]
        if name == "not":
            return [self.assign(dt, f"!{ins[0]}" if dt == np.bool_ else f"~{ins[0]}", depth)]
        if name == "neg":
            if dt.kind == "i":  # wraps at the minimum, as XLA
                U = f"uint{8 * dt.itemsize}_t"
                return [self.assign(dt, f"({T})(({U})0 - ({U}){ins[0]})", depth)]
            return [self.assign(dt, f"-({ins[0]})", depth)]
        if name == "sign":
            x = ins[0]
            return [self.assign(dt, f"({x} > 0) ? ({T})1 : (({x} < 0) ? ({T})-1 : {x})", depth)]
        if name in _MATH1:
            if dt.kind != "f":
                if name == "abs":
                    return [self.assign(dt, f"({ins[0]} < 0 ? -{ins[0]} : {ins[0]})", depth)]
                raise CodegenError(f"codegen: {name} on {dt}")
            return [self.assign(dt, f"{self.fn(_MATH1[name], dt)}({ins[0]})", depth)]
        if name in _MATH2:
            a, b = ins
            if name in ("max", "min"):
                # XLA's max/min propagate NaN (fmax/fmin do not)
                op = ">" if name == "max" else "<"
                if dt.kind == "f":  # and, on equal operands, +0 for max / −0 for min (XLA's, in either order)
                    zero = f"signbit({a}) ? {b} : {a}" if name == "max" else f"signbit({a}) ? {a} : {b}"
                    expr = (
                        f"({a} != {a} || {b} != {b}) ? ({a} + {b}) : (({a} == {b}) ? ({zero}) : "
                        f"(({a} {op} {b}) ? {a} : {b}))"
                    )
                else:
                    expr = f"({a} {op} {b}) ? {a} : {b}"
                return [self.assign(dt, expr, depth)]
            if name == "rem" and dt.kind != "f":  # XLA: x % 0 = x, INT_MIN % −1 = 0
                neg1 = f"({b} == -1) ? ({T})0 : " if dt.kind == "i" else ""
                return [self.assign(dt, f"({b} == 0) ? {a} : {neg1}({a} % {b})", depth)]
            return [self.assign(dt, f"{self.fn(_MATH2[name], dt)}({a}, {b})", depth)]
        if name == "square":
            return [self.assign(dt, f"{ins[0]} * {ins[0]}", depth)]
        if name == "one_minus_square":
            return [self.assign(dt, f"(({T})1 + {ins[0]}) * (({T})1 - {ins[0]})", depth)]
        if name == "rsqrt":
            return [self.assign(dt, f"({T})1 / {self.fn('sqrt', dt)}({ins[0]})", depth)]
        if name == "integer_pow":
            y = int(p["y"])
            x = ins[0]
            if y == 0:
                return [self.assign(dt, f"({T})1", depth)]
            # square and multiply in the order of jax's own lowering (lax._integer_pow)
            k, acc, base = abs(y), None, x
            while k > 0:
                if k & 1:
                    acc = base if acc is None else self.assign(dt, f"{acc} * {base}", depth)
                k >>= 1
                if k > 0:
                    base = self.assign(dt, f"{base} * {base}", depth)
            return [self.assign(dt, f"({T})1 / {acc}", depth) if y < 0 else self.assign(dt, acc, depth)]
        if name == "is_finite":
            return [self.assign(dt, f"isfinite({ins[0]}) ? 1 : 0", depth)]
        if name == "round":
            method = int(getattr(p.get("rounding_method"), "value", p.get("rounding_method", 0)))
            fn = "rint" if method == 1 else "round"  # 1: to nearest even
            return [self.assign(dt, f"{self.fn(fn, dt)}({ins[0]})", depth)]
        if name == "clamp":
            lo, x, hi = ins
            return [self.assign(dt, f"({x} < {lo}) ? {lo} : (({x} > {hi}) ? {hi} : {x})", depth)]
        if name == "convert_element_type":
            src = np.dtype(eqn.invars[0].aval.dtype)
            if dt == np.bool_:
                return [self.assign(dt, f"({ins[0]} != 0)", depth)]
            if src.kind == "f" and dt.kind in "iu":
                # XLA: NaN → 0, saturating at the type's bounds
                info = np.iinfo(dt)
                x = ins[0]
                return [
                    self.assign(
                        dt,
                        f"({x} != {x}) ? 0 : (({x} >= {float(info.max)}) ? {_literal(info.max, dt)} : "
                        f"(({x} <= {float(info.min)}) ? {_literal(info.min, dt)} : ({T}){x}))",
                        depth,
                    )
                ]
            return [self.assign(dt, f"({T}){ins[0]}", depth)]
        if name == "bitcast_convert_type":
            src = np.dtype(eqn.invars[0].aval.dtype)
            if src.itemsize != dt.itemsize:
                raise CodegenError("codegen: bitcast_convert_type between sizes")
            v = self.new(dt)
            self.emit(depth, f"{T} {v}; {{ {self.ctype(src)} t_ = {ins[0]}; memcpy(&{v}, &t_, sizeof {v}); }}")
            return [v]
        if name == "select_n":
            pred, *cases = ins
            if len(cases) == 1:
                return [cases[0]]
            if len(cases) == 2:
                return [self.assign(dt, f"{pred} ? {cases[1]} : {cases[0]}", depth)]
            expr = cases[-1]
            for k in range(len(cases) - 2, -1, -1):
                expr = f"({pred} == {k}) ? {cases[k]} : ({expr})"
            return [self.assign(dt, expr, depth)]
        if name in (
            "jit",
            "pjit",
            "closed_call",
            "core_call",
            "remat",
            "checkpoint",
            "custom_jvp_call",
            "custom_vjp_call",
        ):
            sub = p.get("jaxpr", p.get("call_jaxpr", p.get("fun_jaxpr")))
            jaxpr, consts = _lanes._jaxpr_and_consts(sub)
            return self.jaxpr(jaxpr, consts, ins, depth)
        if name == "while":
            return self.while_(eqn, ins, depth)
        if name == "cond":
            return self.cond(eqn, ins, depth)
        raise CodegenError(f"codegen: no C for primitive {name!r}")

    def while_(self, eqn, ins, depth):
        p = eqn.params
        nc, nb = p["cond_nconsts"], p["body_nconsts"]
        cconsts, bconsts, init = ins[:nc], ins[nc : nc + nb], ins[nc + nb :]
        cj, cc = _lanes._jaxpr_and_consts(p["cond_jaxpr"])
        bj, bc = _lanes._jaxpr_and_consts(p["body_jaxpr"])
        carry = []
        for x, v in zip(init, eqn.outvars):
            c = self.new(v.aval.dtype)
            self.emit(depth, f"{self.ctype(v.aval.dtype)} {c} = {x};")
            carry.append(c)
        self.emit(depth, "for (;;) {")
        (pred,) = self.jaxpr(cj, cc, list(cconsts) + carry, depth + 1)
        self.emit(depth + 1, f"if (!({pred})) break;")
        new = self.jaxpr(bj, bc, list(bconsts) + carry, depth + 1)
        # a new value that is another carry (a pass-through or a swap) is read before any is written
        new = [
            self.assign(v.aval.dtype, n, depth + 1) if n in carry and n != c else n
            for c, n, v in zip(carry, new, eqn.outvars)
        ]
        for c, n in zip(carry, new):
            if c != n:
                self.emit(depth + 1, f"{c} = {n};")
        self.emit(depth, "}")
        return carry

    def cond(self, eqn, ins, depth):
        branches = eqn.params["branches"]
        index, ops = ins[0], ins[1:]
        outs = []
        for v in eqn.outvars:
            o = self.new(v.aval.dtype)
            self.emit(depth, f"{self.ctype(v.aval.dtype)} {o};")
            outs.append(o)
        for b, br in enumerate(branches):
            jaxpr, consts = _lanes._jaxpr_and_consts(br)
            head = "if" if b == 0 else "} else if"
            last = b == len(branches) - 1
            if len(branches) == 1:
                self.emit(depth, "{")
            elif last and b > 0:
                self.emit(depth, "} else {")
            else:
                # lax.cond clamps the index into range
                test = f"{index} <= {b}" if b == 0 else f"{index} == {b}"
                self.emit(depth, f"{head} ({test}) {{")
            res = self.jaxpr(jaxpr, consts, list(ops), depth + 1)
            for o, r in zip(outs, res):
                self.emit(depth + 1, f"{o} = {r};")
        self.emit(depth, "}")
        return outs


_DEF = re.compile(r"^\s*const [a-z0-9_]+ (v\d+) = ")
_VAR = re.compile(r"\bv\d+\b")


def _drop_dead(lines):
    """Remove the `const` definitions nothing reads (values of a branch or loop body that the
    replay computes and no output needs; they are pure expressions), until none is left."""
    uses: dict = {}
    defs = {}
    toks = []
    for i, line in enumerate(lines):
        m = _DEF.match(line)
        names = _VAR.findall(line)
        if m:
            defs[m.group(1)] = i
            names = names[1:]  # the defined name itself
        toks.append(names)
        for n in names:
            uses[n] = uses.get(n, 0) + 1
    alive = [True] * len(lines)
    work = [v for v in defs if uses.get(v, 0) == 0]
    while work:
        v = work.pop()
        i = defs[v]
        if not alive[i]:
            continue
        alive[i] = False
        for n in toks[i]:
            uses[n] -= 1
            if uses[n] == 0 and n in defs:
                work.append(n)
    return [line for line, a in zip(lines, alive) if a]


def c_function(fn, example_args, name: str, dtype=np.float64, out_dir=".") -> tuple[Path, Path]:
    """Write `name.h` and `name.c` under out_dir for fn at the shapes of example_args; returns the
    two paths. The C function `void name(const T *in, T *out)` takes the arguments' elements
    flattened in order and writes the outputs' likewise (see the module docstring); `name_IN` and
    `name_OUT` in the header give the counts. dtype: float64 (T = double) or float32 (float)."""
    if not name.isidentifier() or not name.isascii():
        raise ValueError(f"codegen: name must be a C identifier, got {name!r}")
    dtype = np.dtype(dtype)
    if dtype not in (np.dtype(np.float64), np.dtype(np.float32)):
        raise ValueError(f"codegen: dtype must be float64 or float32, got {dtype}")
    for k, a in enumerate(example_args):
        adt = np.asarray(a).dtype
        if adt.kind == "f" and adt != dtype:
            raise ValueError(
                f"codegen: example_args[{k}] is {adt} but dtype is {dtype}: pass {dtype} arguments "
                "(the function's own arithmetic decides the C types)"
            )
    closed, out_avals = scalar_jaxpr(fn, example_args)
    real = "double" if dtype == np.float64 else "float"
    w = _Writer(real)
    n_in = len(closed.jaxpr.invars)
    args = []
    for k, v in enumerate(closed.jaxpr.invars):
        dt = np.dtype(v.aval.dtype)
        args.append(w.assign(dt, f"({w.ctype(dt)})in[{k}]", 1))
    outs = w.jaxpr(closed.jaxpr, closed.consts, args, 1)
    for k, o in enumerate(outs):
        w.emit(1, f"out[{k}] = ({real}){o};")
    w.lines = _drop_dead(w.lines)
    guard = f"{name.upper()}_H"
    header = (
        f"/* Generated by jcbp.codegen: do not edit. */\n#ifndef {guard}\n#define {guard}\n\n"
        f"#define {name.upper()}_IN {n_in}\n#define {name.upper()}_OUT {len(outs)}\n\n"
        f"void {name}(const {real} *in, {real} *out);\n\n#endif\n"
    )
    body = (
        f'/* Generated by jcbp.codegen: do not edit. */\n#include <math.h>\n#include <stdint.h>\n#include <string.h>\n#include "{name}.h"\n\n'
        f"void {name}(const {real} *in, {real} *out)\n{{\n" + "\n".join(w.lines) + "\n}\n"
    )
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    h, c = out_dir / f"{name}.h", out_dir / f"{name}.c"
    h.write_text(header)
    c.write_text(body)
    return h, c


def c_step(problem_builder, example_state, name: str, *, method: str = "fast", max_iter=None, names=None, out_dir="."):
    """The control step `state ↦ esns.solve(problem_builder(*state), method)` of `esns.compile_step`
    as C: writes name.h, name.c and name.json (the packing) under out_dir and returns the three
    paths. In: the state arrays flattened and concatenated (C order), as `esns.compile_step`'s
    layout; out: u (n,), scales (N,), status (N,), converged (1,), then the saturation set
    `saturated` (N, L) and `side` (N, L) of the stacked inequality rows (0/1, and −1/0/+1), all as
    T (double, or float without jax_enable_x64). Every method."""
    import json

    from .esns.step import _layout, _packed

    layout = _layout(problem_builder, example_state, method, names)
    step = _packed(problem_builder, layout, method, max_iter, saturation=True)
    dt = np.dtype(layout.dtype)
    size = jax.eval_shape(step, jnp.zeros(layout.size, dt)).shape[0]
    L = (size - layout.out_size) // (2 * layout.levels)  # the stacked inequality rows
    h, c = c_function(step, (np.zeros(layout.size, dt),), name, dtype=dt, out_dir=out_dir)
    spec = json.loads(layout.to_json())
    spec["outputs"] += [
        {"name": "saturated", "shape": [layout.levels, L]},
        {"name": "side", "shape": [layout.levels, L]},
    ]
    spec["method"] = method
    j = Path(out_dir) / f"{name}.json"
    j.write_text(json.dumps(spec, indent=1))
    return h, c, j


def c_solve(example_problem, name: str, *, method: str = "fast", max_iter=None, out_dir="."):
    """The bare solve `esns.solve(problem, method)` for problems of example_problem's shapes (one
    problem, concrete arrays) as C: name.h, name.c and name.json as `c_step` writes them, the
    inputs being the problem's arrays in `jax.tree` order, each named by its path in name.json
    (e.g. "levels[0].A"). A field that is None in the example (no metric: H = I) stays None."""
    from .esns.problem import Problem

    if not isinstance(example_problem, Problem):
        raise TypeError(
            f"codegen.c_solve: example_problem must be an esns.Problem, got {type(example_problem).__name__}"
        )
    paths, treedef = jax.tree_util.tree_flatten_with_path(example_problem)
    leaves = [np.asarray(x) for _, x in paths]
    names = [jax.tree_util.keystr(p).lstrip(".") for p, _ in paths]
    return c_step(
        lambda *xs: jax.tree_util.tree_unflatten(treedef, xs),
        tuple(leaves),
        name,
        method=method,
        max_iter=max_iter,
        names=names,
        out_dir=out_dir,
    )
