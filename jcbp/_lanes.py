"""Lane-wise evaluation of a per-problem jaxpr: every array element becomes one value per lane.

`evaluate(closed_jaxpr, args)` runs the jaxpr of a function of one problem (fixed shapes) on a
batch of problems held *element-wise*: each argument is a NumPy object array of the per-problem
shape whose entries are either a NumPy scalar (a constant, the same for every lane) or an array of
shape (B,) (one value per lane). Every primitive is replayed on these entries, so the whole solve
becomes elementwise arithmetic on (B,) vectors: no dot products, no gathers, no LAPACK, nothing
that needs a shape other than (B,). That is what a Pallas (Triton) kernel with one problem per
lane can run, and what XLA fuses into few loop kernels; the per-problem function stays the only
place its equations are written (the kernel is derived from it, not re-typed).

Semantics are those of `jax.vmap` over the lanes:
* a `while` runs while any lane's condition holds; a lane whose condition is false keeps its carry;
* a `cond` with a per-lane index runs every branch that some lane takes (a branch no lane takes is
  skipped at run time by `lax.cond` on "any lane") and selects per lane;
* `scan` (static length) is unrolled, so loop indices become constants;
* gather, scatter and dynamic slices with a per-lane index are written as a select over every
  index value from 0 to the operand's largest dimension − 1, each evaluated with the primitive's
  own semantics (clip, fill or drop); a lane index outside that range is clamped into it first,
  which is dynamic_slice's semantics but not FILL_OR_DROP's (jnp normalises negative indices
  before the primitive, so only indices ≥ the largest dimension differ).
Constants are folded in their own dtype by NumPy (`x·0 → 0`, `x·1 → x`, `x + 0 → x`, `select` on a
constant predicate, boolean identities); `x·0 → 0` does not propagate a NaN or ∞ in x, which the
vmapped reference would — use it on functions that sanitise their non-finite inputs.
Products and sums are accumulated in index order: results agree with the vmapped function to
rounding, not bit for bit.
"""

from __future__ import annotations

import functools
import itertools

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax
from jax.extend import core as jcore

__all__ = ["evaluate", "to_lanes", "from_lanes", "lanes_of", "pallas_map"]


# --- entries: a NumPy scalar (constant) or a (B,) array -----------------------------------------
def _is_c(x) -> bool:
    return isinstance(x, np.generic)


def _const(v, dtype):
    return np.asarray(v, dtype=dtype)[()]


class _Ctx:
    """The lane count B, and a stack of caches (one per trace: the kernel's body, each loop body
    and branch) that binds an elementwise primitive on the same inputs once (common
    subexpressions of the unrolled arithmetic); an inner trace reads the outer caches, never the
    reverse, so no value leaves the trace it was made in. Entries keep their inputs alive, so the
    ids in the keys stay unique."""

    def __init__(self, B: int):
        self.B = B
        self.caches = [{}]

    def _key(self, x):
        return ("c", x.dtype.str, x.tobytes()) if _is_c(x) else ("v", id(x))

    def _lookup(self, key):
        for cache in reversed(self.caches):
            hit = cache.get(key)
            if hit is not None:
                return hit[0]
        return None

    def vec(self, x, dtype):
        if _is_c(x):
            key = ("full", np.dtype(dtype).str, self._key(x))
            hit = self._lookup(key)
            if hit is None:
                hit = lax.full((self.B,), x, dtype=dtype)
                self.caches[-1][key] = (hit, x)
            return hit
        return x if x.dtype == dtype else self.bind(lax.convert_element_type_p, _convert_params(dtype), [x])

    def bind(self, prim, params, xs):
        """prim.bind(*xs, **params) on (B,) vectors, once per distinct (prim, params, inputs)."""
        try:
            key = (prim.name, tuple(sorted(params.items())), tuple(self._key(x) for x in xs))
            hash(key)
        except TypeError:
            return prim.bind(*xs, **params)
        hit = self._lookup(key)
        if hit is None:
            hit = prim.bind(*xs, **params)
            self.caches[-1][key] = (hit, xs)
        return hit

    def scoped(self, fn):
        """fn traced in a new trace (a loop body or a branch): its own cache level."""

        def run(*a):
            self.caches.append({})
            try:
                return fn(*a)
            finally:
                self.caches.pop()

        return run


def _convert_params(dtype):
    return dict(new_dtype=np.dtype(dtype), weak_type=False, sharding=None)


def to_lanes(x, batch_axis: int = -1) -> np.ndarray:
    """An array with a batch axis → object array of the per-problem shape, entries (B,) arrays."""
    x = jnp.moveaxis(jnp.asarray(x), batch_axis, -1)
    out = np.empty(x.shape[:-1], dtype=object)
    for idx in np.ndindex(out.shape):
        out[idx] = x[idx]
    return out


def from_lanes(obj: np.ndarray, B: int, dtype) -> jax.Array:
    """Object array of entries → array of shape obj.shape + (B,)."""
    flat = [jnp.full((B,), e, dtype) if _is_c(e) else e.astype(dtype) for e in np.asarray(obj, object).ravel()]
    if not flat:
        return jnp.zeros(np.shape(obj) + (B,), dtype)
    return jnp.stack(flat).reshape(np.shape(obj) + (B,))


def lanes_of(args) -> int:
    for a in args:
        for e in np.asarray(a, object).ravel():
            if not _is_c(e):
                return int(e.shape[0])
    raise ValueError("no argument has a per-lane entry")


def _obj_const(v) -> np.ndarray:
    v = np.asarray(v)
    out = np.empty(v.shape, dtype=object)
    for idx in np.ndindex(v.shape):
        out[idx] = v[idx]
    return out


# --- elementwise primitives ----------------------------------------------------------------------
_NP = {
    "add": np.add,
    "add_any": np.add,
    "sub": np.subtract,
    "mul": np.multiply,
    "neg": np.negative,
    "max": np.maximum,
    "min": np.minimum,
    "abs": np.abs,
    "sqrt": np.sqrt,
    "exp": np.exp,
    "log": np.log,
    "sign": np.sign,
    "floor": np.floor,
    "ceil": np.ceil,
    "is_finite": np.isfinite,
    "eq": np.equal,
    "ne": np.not_equal,
    "lt": np.less,
    "le": np.less_equal,
    "gt": np.greater,
    "ge": np.greater_equal,
    "and": np.bitwise_and,
    "or": np.bitwise_or,
    "xor": np.bitwise_xor,
    "not": np.invert,
    "pow": np.power,
}
_ELEMENTWISE = set(_NP) | {
    "div",
    "rem",
    "exp2",
    "log1p",
    "expm1",
    "tanh",
    "logistic",
    "sin",
    "cos",
    "tan",
    "asin",
    "acos",
    "atan",
    "atan2",
    "sinh",
    "cosh",
    "rsqrt",
    "cbrt",
    "integer_pow",
    "square",
    "one_minus_square",  # jax ≥ 0.11: 1 − x², as (1 + x)(1 − x) (the derivatives of tanh, asin, acos, atanh)
    "log2",  # jax ≥ 0.11 binds log2_p (0.10: log x / log 2)
    "asinh",
    "acosh",
    "atanh",
    "nextafter",
    "round",
    "erf",
    "erfc",
    "shift_left",
    "shift_right_arithmetic",
    "shift_right_logical",
    "convert_element_type",
    "bitcast_convert_type",
    "select_n",
    "clamp",
    "copy",
    "copy_p",
    "reduce_precision",
    "population_count",
    "clz",
}


def _fold(name, params, xs, dtype):
    """NumPy value of an elementwise primitive on constants, or None where it has no rule here."""
    with np.errstate(all="ignore"):
        if name in _NP:
            return _const(_NP[name](*xs), dtype)
        if name == "div":
            a, b = xs
            if np.issubdtype(dtype, np.integer):
                return None if b == 0 else _const(int(a / b), dtype)
            return _const(np.true_divide(a, b), dtype)
        if name == "select_n":
            return _const(xs[1 + int(xs[0])], dtype)
        if name == "convert_element_type":
            src = np.asarray(xs[0]).dtype
            if np.issubdtype(src, np.floating) and not np.issubdtype(dtype, np.floating):
                return None  # float → int/bool: XLA's rounding of NaN/out-of-range differs from NumPy's
            return _const(xs[0], dtype)
        if name == "integer_pow":
            return _const(np.power(xs[0], params["y"]), dtype)
        if name == "square":
            return _const(np.multiply(xs[0], xs[0]), dtype)
        if name == "one_minus_square":
            return _const(_one_minus_square(xs[0], dtype), dtype)
        if name in ("copy", "copy_p"):
            return _const(xs[0], dtype)
        if name == "clamp":
            lo, x, hi = xs
            return _const(np.minimum(np.maximum(x, lo), hi), dtype)
    return None


def _one_minus_square(x, dtype):
    """NumPy's 1 − x² in `dtype` as jax ≥ 0.11's one_minus_square_p computes it: (1 + x)(1 − x), which
    keeps the bits that x² would round away near |x| = 1 (jax/_src/lax/lax.py, one_minus_square_p
    and its lowering `mul(add(_one(x), x), sub(_one(x), x))`)."""
    one = np.asarray(1, dtype)[()]
    x = np.asarray(x, dtype)[()]
    return np.multiply(np.add(one, x), np.subtract(one, x))


def _simplify(name, xs, dtype):
    """An algebraic identity with one constant operand, or None."""
    floating = np.issubdtype(dtype, np.floating)
    if name == "mul" and floating:
        for c, o in ((xs[0], xs[1]), (xs[1], xs[0])):
            if _is_c(c) and not _is_c(o):
                if c == 0:
                    return _const(0, dtype)
                if c == 1:
                    return o
    if name in ("add", "add_any"):
        for c, o in ((xs[0], xs[1]), (xs[1], xs[0])):
            if _is_c(c) and not _is_c(o) and c == 0 and (floating or np.issubdtype(dtype, np.integer)):
                return o
    if name == "sub" and _is_c(xs[1]) and not _is_c(xs[0]) and xs[1] == 0:
        return xs[0]
    if name == "div" and floating and _is_c(xs[1]) and not _is_c(xs[0]) and xs[1] == 1:
        return xs[0]
    if name in ("and", "or") and dtype == np.bool_:
        for c, o in ((xs[0], xs[1]), (xs[1], xs[0])):
            if _is_c(c) and not _is_c(o):
                if name == "and":
                    return _const(False, dtype) if not c else o
                return _const(True, dtype) if c else o
    if name == "select_n":
        if _is_c(xs[0]):
            return xs[1 + int(xs[0])]
        if all(x is xs[1] for x in xs[2:]):
            return xs[1]
    if name == "convert_element_type" and not _is_c(xs[0]) and xs[0].dtype == dtype:
        return xs[0]
    return None


def _elementwise(ctx, prim, params, ins, aval):
    shape, dtype = aval.shape, np.dtype(aval.dtype)
    name = prim.name
    ins = [np.broadcast_to(a, shape) if a.shape != shape else a for a in ins]  # select_n's scalar predicate
    out = np.empty(shape, dtype=object)
    for idx in np.ndindex(shape):
        xs = [a[idx] for a in ins]
        if all(_is_c(x) for x in xs):
            v = _fold(name, params, xs, dtype)
            if v is not None:
                out[idx] = v
                continue
        else:
            v = _simplify(name, xs, dtype)
            if v is not None:
                out[idx] = v
                continue
        vs = [ctx.vec(x, x.dtype) for x in xs]
        out[idx] = ctx.bind(prim, params, vs)
    return out


# --- selection of whole object arrays -----------------------------------------------------------
def _where(ctx, mask, a, b, dtype):
    """Per lane: a where mask else b (mask: an entry), elementwise over object arrays a, b."""
    if _is_c(mask):
        return a if bool(mask) else b
    out = np.empty(a.shape, dtype=object)
    for idx in np.ndindex(a.shape):
        x, y = a[idx], b[idx]
        if x is y or (_is_c(x) and _is_c(y) and x == y and np.signbit(x) == np.signbit(y)):
            out[idx] = x
        else:
            out[idx] = ctx.bind(lax.select_n_p, {}, [mask, ctx.vec(y, dtype), ctx.vec(x, dtype)])
    return out


def _cases(ctx, indices, sizes, compute, dtype):
    """compute(const index tuple) for constant indices; for per-lane ones, a select over every
    in-range combination (each per-lane index clamped into [0, size − 1])."""
    if all(_is_c(i) for i in indices):
        return compute(tuple(int(i) for i in indices))
    lane = [k for k, i in enumerate(indices) if not _is_c(i)]
    clamped = {
        k: lax.clamp(jnp.zeros((), indices[k].dtype), indices[k], jnp.asarray(max(sizes[k] - 1, 0), indices[k].dtype))
        for k in lane
    }
    out = None
    for combo in itertools.product(*(range(max(sizes[k], 1)) for k in lane)):
        idx = list(indices)
        for k, v in zip(lane, combo):
            idx[k] = v
        res = compute(tuple(int(i) for i in idx))
        if out is None:
            out = res
            continue
        mask = None
        for k, v in zip(lane, combo):
            m = clamped[k] == v
            mask = m if mask is None else mask & m
        out = _where(ctx, mask, res, out, dtype)
    return out


def _positions(prim, params, consts):
    """Where each output element of a gather/scatter with constant indices comes from: run the
    primitive on integer position arrays (operand ≥ 0, updates < 0)."""
    with jax.ensure_compile_time_eval():
        return np.asarray(prim.bind(*consts, **params))


# --- structural primitives ---------------------------------------------------------------------
def _broadcast_in_dim(x, shape, broadcast_dimensions):
    mid = [1] * len(shape)
    for src, d in enumerate(broadcast_dimensions):
        mid[d] = x.shape[src]
    return np.array(np.broadcast_to(x.reshape(mid), shape))


def _dot_general(ctx, a, b, dimension_numbers, dtype):
    (lc, rc), (lb, rb) = dimension_numbers
    af = [d for d in range(a.ndim) if d not in lc and d not in lb]
    bf = [d for d in range(b.ndim) if d not in rc and d not in rb]
    A = np.transpose(a, list(lb) + af + list(lc))
    Bm = np.transpose(b, list(rb) + bf + list(rc))
    nb = int(np.prod([a.shape[d] for d in lb], dtype=int))
    na = int(np.prod([a.shape[d] for d in af], dtype=int))
    nf = int(np.prod([b.shape[d] for d in bf], dtype=int))
    nk = int(np.prod([a.shape[d] for d in lc], dtype=int))
    A = A.reshape(nb, na, nk)
    Bm = Bm.reshape(nb, nf, nk)
    out = np.empty((nb, na, nf), dtype=object)
    zero = _const(0, dtype)
    for i, j, k in itertools.product(range(nb), range(na), range(nf)):
        acc = None
        for t in range(nk):
            x, y = A[i, j, t], Bm[i, k, t]
            p = _binop(ctx, "mul", x, y, dtype)
            if _is_c(p) and p == 0:
                continue
            acc = p if acc is None else _binop(ctx, "add", acc, p, dtype)
        out[i, j, k] = zero if acc is None else acc
    shape = [a.shape[d] for d in lb] + [a.shape[d] for d in af] + [b.shape[d] for d in bf]
    return out.reshape(shape)


_LAX = {  # the binary operations the rules emit, as lax functions (their primitive and params come from a trace)
    "add": lax.add,
    "sub": lax.sub,
    "mul": lax.mul,
    "div": lax.div,
    "max": lax.max,
    "min": lax.min,
    "and": lax.bitwise_and,
    "or": lax.bitwise_or,
}


@functools.cache
def _lax_eqn(fn, arity, dtype):
    """(primitive, params) of `fn` on scalars of `dtype`, as this jax version binds it: an emitted
    operation then carries exactly the params the primitive expects (mul_p's out_dtype, sqrt_p's
    accuracy, …), so its jaxpr prints and lowers like one that jax wrote."""
    eqn = jax.make_jaxpr(fn)(*[np.zeros((), dtype)] * arity).eqns[0]
    return eqn.primitive, dict(eqn.params)


def _binop(ctx, name, x, y, dtype):
    if _is_c(x) and _is_c(y):
        return _fold(name, {}, [x, y], dtype)
    s = _simplify(name, [x, y], dtype)
    if s is not None:
        return s
    xv, yv = ctx.vec(x, dtype), ctx.vec(y, dtype)
    prim, params = _lax_eqn(_LAX[name], 2, np.dtype(xv.dtype))
    return ctx.bind(prim, params, [xv, yv])


def _reduce(ctx, x, axes, name, dtype, identity):
    keep = [d for d in range(x.ndim) if d not in axes]
    n_red = int(np.prod([x.shape[d] for d in axes], dtype=int))  # 0 for an empty axis: the identity
    y = np.transpose(x, keep + list(axes)).reshape([x.shape[d] for d in keep] + [n_red])
    out = np.empty(y.shape[:-1], dtype=object)
    for idx in np.ndindex(out.shape):
        acc = None
        for e in y[idx]:
            acc = e if acc is None else _binop(ctx, name, acc, e, dtype)
        out[idx] = _const(identity, dtype) if acc is None else acc
    return out


def _argminmax(ctx, x, axis, index_dtype, smaller, dt):
    y = np.moveaxis(x, axis, -1)
    out = np.empty(y.shape[:-1], dtype=object)
    for idx in np.ndindex(out.shape):
        row = y[idx]
        best, arg = row[0], _const(0, index_dtype)
        for k in range(1, row.shape[0]):
            e = row[k]
            if _is_c(e) and _is_c(best):
                with np.errstate(all="ignore"):
                    take = (e < best if smaller else e > best) or (np.isnan(e) and not np.isnan(best))
                if take:
                    best, arg = e, _const(k, index_dtype)
                continue
            ev, bv = ctx.vec(e, dt), ctx.vec(best, dt)
            take = (ev < bv if smaller else ev > bv) | ((ev != ev) & (bv == bv))
            best = lax.select(take, ev, bv)
            arg = lax.select(take, ctx.vec(_const(k, index_dtype), index_dtype), ctx.vec(arg, index_dtype))
        out[idx] = arg
    return out


# --- the interpreter ----------------------------------------------------------------------------
def evaluate(closed: jcore.ClosedJaxpr, args, B: int | None = None):
    """Run `closed` (one problem's jaxpr) lane-wise on `args` (object arrays; see the module
    docstring); returns its outputs as object arrays."""
    args = [np.asarray(a, dtype=object) if isinstance(a, np.ndarray) else _obj_const(a) for a in args]
    ctx = _Ctx(B if B is not None else lanes_of(args))
    return _closed_eval(ctx, closed, args)


def _eval(ctx, jaxpr, consts, args):
    env = {}

    def read(v):
        if isinstance(v, jcore.Literal):
            return _obj_const(np.asarray(v.val, dtype=v.aval.dtype))
        return env[v]

    for v, x in zip(jaxpr.constvars, consts):
        env[v] = x
    for v, x in zip(jaxpr.invars, args):
        env[v] = x
    for eqn in jaxpr.eqns:
        ins = [read(v) for v in eqn.invars]
        outs = _apply(ctx, eqn, ins)
        for v, o in zip(eqn.outvars, outs):
            if not isinstance(v, jcore.DropVar):
                env[v] = o
    return [read(v) for v in jaxpr.outvars]


def _jaxpr_and_consts(sub):
    """(jaxpr, consts) of a sub-jaxpr as an equation's params hold it. jax ≤ 0.10: a ClosedJaxpr
    (`.jaxpr`, `.consts`) or a bare Jaxpr (no constants); jax ≥ 0.11 merged the two classes
    (jax/_src/core.py: `ClosedJaxpr = Jaxpr`), a Jaxpr carrying `consts` for its `constvars`
    and `.jaxpr` a legacy accessor returning itself."""
    jaxpr = getattr(sub, "jaxpr", sub)
    consts = list(getattr(sub, "consts", None) or ())
    if len(consts) != len(jaxpr.constvars):
        raise NotImplementedError(
            f"lanes: a sub-jaxpr with {len(jaxpr.constvars)} constant inputs and {len(consts)} values for them"
        )
    return jaxpr, consts


def _closed_eval(ctx, closed, args):
    jaxpr, consts = _jaxpr_and_consts(closed)
    return _eval(ctx, jaxpr, [_obj_const(np.asarray(c)) for c in consts], args)


def _row(x, i):
    """x[i] as an object array (for a 1-D x, NumPy's x[i] would be the entry itself)."""
    return np.array(x[i : i + 1]).reshape(x.shape[1:])


def _flatten(objs):
    return [e for o in objs for e in o.ravel()]


def _unflatten(flat, like):
    out, k = [], 0
    for o in like:
        n = o.size
        arr = np.empty(o.shape, dtype=object)
        for idx, e in zip(np.ndindex(o.shape), flat[k : k + n]):
            arr[idx] = e
        out.append(arr)
        k += n
    return out


def _apply(ctx, eqn, ins):
    prim, p = eqn.primitive, eqn.params
    name = prim.name
    avals = [v.aval for v in eqn.outvars]
    if name in _ELEMENTWISE:
        return [_elementwise(ctx, prim, p, ins, avals[0])]
    if name in ("jit", "pjit", "closed_call", "core_call", "remat", "checkpoint"):
        return _closed_eval(ctx, p.get("jaxpr", p.get("call_jaxpr")), ins)
    if name in ("custom_jvp_call", "custom_vjp_call", "custom_vjp_call_jaxpr"):
        # call_jaxpr takes every input, the num_consts leading ones included (custom_derivatives.py)
        return _closed_eval(ctx, p.get("call_jaxpr", p.get("fun_jaxpr")), ins)
    if name == "device_put":  # placement only: each operand passes through
        return [np.array(x) for x in ins]
    if name == "broadcast_in_dim":
        return [_broadcast_in_dim(ins[0], p["shape"], p["broadcast_dimensions"])]
    if name == "reshape":
        return [np.array(ins[0].reshape(p["new_sizes"]))]
    if name == "squeeze":
        return [np.array(np.squeeze(ins[0], axis=tuple(p["dimensions"])))]
    if name == "expand_dims":
        return [np.array(np.expand_dims(ins[0], tuple(p["dimensions"])))]
    if name == "transpose":
        return [np.array(np.transpose(ins[0], p["permutation"]))]
    if name == "rev":
        return [np.array(np.flip(ins[0], axis=tuple(p["dimensions"])))]
    if name == "concatenate":
        return [np.concatenate(ins, axis=p["dimension"])]
    if name == "stack":
        return [np.stack(ins, axis=p["axis"])]
    if name == "split":
        cuts = np.cumsum(p["sizes"])[:-1]
        return [np.array(x) for x in np.split(ins[0], cuts, axis=p["axis"])]
    if name == "unstack":
        y = np.moveaxis(ins[0], p["axis"], 0)
        return [_row(y, i) for i in range(y.shape[0])]
    if name == "slice":
        sl = tuple(
            slice(s, e, st)
            for s, e, st in zip(p["start_indices"], p["limit_indices"], p["strides"] or [1] * ins[0].ndim)
        )
        return [np.array(ins[0][sl])]
    if name == "iota":
        shape, dim = p["shape"], p["dimension"]
        v = np.broadcast_to(np.arange(shape[dim]).reshape([-1 if d == dim else 1 for d in range(len(shape))]), shape)
        return [_obj_const(v.astype(p["dtype"]))]
    if name == "pad":
        x, val = ins
        cfg = p["padding_config"]
        if any(lo < 0 or hi < 0 for lo, hi, _ in cfg):
            raise NotImplementedError("lanes: negative padding")
        shape = [lo + hi + (n - 1) * (it + 1) + 1 if n else lo + hi for (lo, hi, it), n in zip(cfg, x.shape)]
        out = np.empty(shape, dtype=object)
        out[...] = val[()]
        sl = tuple(slice(lo, lo + (n - 1) * (it + 1) + 1 if n else lo, it + 1) for (lo, hi, it), n in zip(cfg, x.shape))
        out[sl] = x
        return [out]
    if name == "dot_general":
        return [_dot_general(ctx, ins[0], ins[1], p["dimension_numbers"], np.dtype(avals[0].dtype))]
    if name in ("reduce_sum", "reduce_max", "reduce_min", "reduce_and", "reduce_or", "reduce_prod"):
        dt = np.dtype(avals[0].dtype)
        op = {"reduce_sum": "add", "reduce_max": "max", "reduce_min": "min", "reduce_and": "and", "reduce_or": "or"}
        if name == "reduce_prod":
            raise NotImplementedError("lanes: reduce_prod")
        ident = {
            "add": 0,
            "and": True,
            "or": False,
            "max": -np.inf if np.issubdtype(dt, np.floating) else np.iinfo(dt).min if dt != np.bool_ else False,
            "min": np.inf if np.issubdtype(dt, np.floating) else np.iinfo(dt).max if dt != np.bool_ else True,
        }[op[name]]
        return [_reduce(ctx, ins[0], tuple(p["axes"]), op[name], dt, ident)]
    if name in ("argmin", "argmax"):
        (axis,) = p["axes"]
        return [
            _argminmax(
                ctx, ins[0], axis, np.dtype(p["index_dtype"]), name == "argmin", np.dtype(eqn.invars[0].aval.dtype)
            )
        ]
    if name == "dynamic_slice":
        x, idx = ins[0], [i[()] for i in ins[1:]]
        sizes = p["slice_sizes"]
        ranges = [n - s + 1 for n, s in zip(x.shape, sizes)]
        return [
            _cases(
                ctx,
                idx,
                ranges,
                lambda ii: np.array(x[tuple(slice(i, i + s) for i, s in zip(ii, sizes))]),
                np.dtype(avals[0].dtype),
            )
        ]
    if name == "dynamic_update_slice":
        x, upd, idx = ins[0], ins[1], [i[()] for i in ins[2:]]
        ranges = [n - s + 1 for n, s in zip(x.shape, upd.shape)]

        def put(ii):
            out = np.array(x)
            out[tuple(slice(i, i + s) for i, s in zip(ii, upd.shape))] = upd
            return out

        return [_cases(ctx, idx, ranges, put, np.dtype(avals[0].dtype))]
    if name in ("gather", "scatter"):
        return [_gather_scatter(ctx, prim, p, ins, avals[0])]
    if name == "cholesky":
        return [_cholesky(ctx, ins[0], np.dtype(avals[0].dtype))]
    if name == "triangular_solve":
        return [_triangular_solve(ctx, ins[0], ins[1], p, np.dtype(avals[0].dtype))]
    if name == "while":
        return _while(ctx, p, ins)
    if name == "scan":
        return _scan(ctx, p, ins)
    if name == "cond":
        return _cond(ctx, p, ins, avals)
    folded = _fold_constant_eqn(eqn, ins)
    if folded is not None:
        return folded
    raise NotImplementedError(f"lanes: no rule for primitive {name!r}")


def _fold_constant_eqn(eqn, ins):
    """The outputs of an equation whose every input element is a constant (index bookkeeping such
    as MJX's sort of static body ids), computed by XLA itself on those constants; None otherwise."""
    if eqn.params.get("jaxpr") is not None or not all(
        (isinstance(x, np.ndarray) and all(_is_c(e) for e in x.ravel())) or _is_c(x) for x in ins
    ):
        return None
    vals = [np.asarray(np.asarray(x, object).tolist(), dtype=v.aval.dtype) for x, v in zip(ins, eqn.invars)]
    with jax.ensure_compile_time_eval():  # evaluated now, not staged into the trace being built
        outs = eqn.primitive.bind(*vals, **eqn.params)
    outs = outs if eqn.primitive.multiple_results else [outs]
    res = []
    for o, v in zip(outs, eqn.outvars):
        o = np.asarray(o, dtype=v.aval.dtype)
        arr = np.empty(o.shape, dtype=object)
        for idx in np.ndindex(o.shape):
            arr[idx] = _const(o[idx], o.dtype)
        res.append(arr)
    return res


def _sqrt(ctx, x, dtype):
    """A Cholesky pivot's square root: folded, or bound through `ctx.bind` like every other
    elementwise operation (sqrt_p's params as this jax version's `lax.sqrt` gives them, `_lax_eqn`)."""
    if _is_c(x):
        return _fold("sqrt", {}, [x], dtype)
    xv = ctx.vec(x, dtype)
    prim, params = _lax_eqn(lax.sqrt, 1, np.dtype(xv.dtype))
    return ctx.bind(prim, params, [xv])


def _cholesky(ctx, a, dtype):
    """Lower Cholesky factor of each trailing (n, n) matrix, column by column (Cholesky-Banachiewicz);
    a matrix that is not positive definite gets NaN entries (sqrt of a negative pivot), as the
    LAPACK-backed primitive's NaN-filled result is detected downstream by a finiteness test."""
    out = np.empty(a.shape, dtype=object)
    for bidx in np.ndindex(a.shape[:-2]):
        A = a[bidx]
        n = A.shape[-1]
        L = np.full((n, n), _const(0, dtype), dtype=object)
        for j in range(n):
            acc = A[j, j]
            for k in range(j):
                acc = _binop(ctx, "sub", acc, _binop(ctx, "mul", L[j, k], L[j, k], dtype), dtype)
            L[j, j] = _sqrt(ctx, acc, dtype)
            for i in range(j + 1, n):
                acc = A[i, j]
                for k in range(j):
                    acc = _binop(ctx, "sub", acc, _binop(ctx, "mul", L[i, k], L[j, k], dtype), dtype)
                L[i, j] = _binop(ctx, "div", acc, L[j, j], dtype)
        out[bidx] = L
    return out


def _triangular_solve(ctx, a, b, p, dtype):
    """op(A) X = B (left_side) or X op(A) = B, A triangular, by substitution."""
    if p.get("conjugate_a") and np.issubdtype(dtype, np.complexfloating):
        raise NotImplementedError("lanes: complex triangular_solve")
    out = np.empty(b.shape, dtype=object)
    for bidx in np.ndindex(a.shape[:-2]):
        A, Bm = a[bidx], b[bidx]
        lower, unit = p["lower"], p["unit_diagonal"]
        if p["transpose_a"]:
            A, lower = A.T, not lower
        if not p["left_side"]:  # X A = B  ⇔  Aᵀ Xᵀ = Bᵀ
            A, Bm, lower = A.T, Bm.T, not lower
        n, m = Bm.shape
        X = np.empty((n, m), dtype=object)
        order = range(n) if lower else range(n - 1, -1, -1)
        for c in range(m):
            for i in order:
                acc = Bm[i, c]
                ks = range(i) if lower else range(i + 1, n)
                for k in ks:
                    acc = _binop(ctx, "sub", acc, _binop(ctx, "mul", A[i, k], X[k, c], dtype), dtype)
                X[i, c] = acc if unit else _binop(ctx, "div", acc, A[i, i], dtype)
        out[bidx] = X if p["left_side"] else X.T
    return out


def _gather_scatter(ctx, prim, p, ins, aval):
    """gather(operand, indices) / scatter(operand, indices, updates) (replace) through positions."""
    x, ind = ins[0], ins[1]
    dt = np.dtype(aval.dtype)
    ind_e = list(ind.ravel())
    # per-lane index entries: enumerate each over the operand's largest dimension (clamped there)
    size = max(x.shape) if x.ndim else 1

    def compute(const_idx):
        iv = np.asarray(const_idx, dtype=np.asarray(ind_e[0]).dtype if _is_c(ind_e[0]) else ind_e[0].dtype)
        iv = iv.reshape(ind.shape)
        pos = np.arange(x.size, dtype=np.int32).reshape(x.shape)
        if prim.name == "gather":
            at = _positions(prim, p, [pos, iv])
            flat = x.ravel()
            out = np.empty(at.shape, dtype=object)
            for idx in np.ndindex(at.shape):
                k = int(at[idx])
                out[idx] = flat[k] if 0 <= k < x.size else _const(p.get("fill_value") or np.nan, dt)
            return out
        upd = ins[2]
        upos = -(np.arange(upd.size, dtype=np.int32) + 1).reshape(upd.shape)
        at = _positions(prim, p, [pos, iv, upos])
        flat, uflat = x.ravel(), upd.ravel()
        out = np.empty(at.shape, dtype=object)
        for idx in np.ndindex(at.shape):
            k = int(at[idx])
            out[idx] = flat[k] if k >= 0 else uflat[-k - 1]
        return out

    return _cases(ctx, ind_e, [size] * len(ind_e), compute, dt)


def _any(v):
    """Whether any lane of a bool vector is set (as a max over int32: Pallas Triton has no reduce_or)."""
    return jnp.max(v.astype(jnp.int32)) > 0


def _vec_all(ctx, objs, avals):
    return [
        np.vectorize(lambda e, dt=np.dtype(a.dtype): ctx.vec(e, dt), otypes=[object])(o) if o.size else o
        for o, a in zip(objs, avals)
    ]


def _while(ctx, p, ins):
    cj, bj = p["cond_jaxpr"], p["body_jaxpr"]
    nc, nb = p["cond_nconsts"], p["body_nconsts"]
    cconsts, bconsts, init = ins[:nc], ins[nc : nc + nb], ins[nc + nb :]
    avals = bj.out_avals
    init = _vec_all(ctx, init, avals)
    like = init

    def pred(objs):
        (c,) = _closed_eval(ctx, cj, list(cconsts) + objs)
        return c[()]

    c0 = pred(init)
    if _is_c(c0) and not bool(c0):
        return init

    def cond_fn(flat):
        c = pred(_unflatten(flat, like))
        return jnp.asarray(bool(c)) if _is_c(c) else _any(c)

    def body_fn(flat):
        objs = _unflatten(flat, like)
        c = pred(objs)
        new = _closed_eval(ctx, bj, list(bconsts) + objs)
        new = [_where(ctx, c, n, o, np.dtype(a.dtype)) for n, o, a in zip(new, objs, avals)]
        return _flatten(_vec_all(ctx, new, avals))

    out = lax.while_loop(ctx.scoped(cond_fn), ctx.scoped(body_fn), _flatten(init))
    return _unflatten(list(out), like)


def _scan_counts(p):
    """(constants, carries) a scan equation's inputs begin with. jax ≤ 0.10 names the counts
    (num_consts, num_carry); jax 0.11 dropped both params for `ft_in`, a FlatTree of the three input
    groups (consts, carry, xs), and `ft_out` of (carry, ys): jax/_src/lax/control_flow/loops.py
    binds `ft_in=ft.pack((ft.nones(len(consts)), ft.nones(num_carry), ft.nones(num_xs)))` and reads
    `num_consts, num_carry, num_xs = _map(len, ft_in.unpack())`, as here."""
    if "num_consts" in p:
        return p["num_consts"], p["num_carry"]
    if "ft_in" in p:
        nconst, ncarry, _ = (len(g) for g in p["ft_in"].unpack())
        return nconst, ncarry
    raise NotImplementedError(f"lanes: a scan with params {sorted(p)}")


def _scan(ctx, p, ins):
    (nconst, ncarry), length = _scan_counts(p), p["length"]
    consts, carry, xs = ins[:nconst], list(ins[nconst : nconst + ncarry]), ins[nconst + ncarry :]
    ys = []
    order = range(length - 1, -1, -1) if p["reverse"] else range(length)
    for i in order:
        out = _closed_eval(ctx, p["jaxpr"], list(consts) + carry + [_row(x, i) for x in xs])
        carry, y = out[:ncarry], out[ncarry:]
        ys.append(y)
    if p["reverse"]:
        ys = ys[::-1]
    n_ys = len(p["jaxpr"].out_avals) - ncarry
    stacked = []
    for k in range(n_ys):
        aval = p["jaxpr"].out_avals[ncarry + k]
        stacked.append(np.stack([y[k] for y in ys]) if ys else np.empty((0,) + aval.shape, dtype=object))
    return carry + stacked


def _cond(ctx, p, ins, avals):
    branches = p["branches"]
    index, ops = ins[0][()], ins[1:]
    if _is_c(index):
        return _closed_eval(ctx, branches[int(np.clip(index, 0, len(branches) - 1))], list(ops))
    idx = lax.clamp(jnp.int32(0), index.astype(jnp.int32), jnp.int32(len(branches) - 1))
    outs = None
    for b, br in enumerate(branches):
        like = [np.empty(a.shape, dtype=object) for a in avals]

        def run(br=br):
            res = _closed_eval(ctx, br, list(ops))
            return _flatten(_vec_all(ctx, res, avals))

        def skip():
            return [jnp.zeros((ctx.B,), a.dtype) for a in avals for _ in range(int(np.prod(a.shape, dtype=int)))]

        flat = lax.cond(_any(idx == b), ctx.scoped(run), skip)
        res = _unflatten(list(flat), like)
        if outs is None:
            outs = res
        else:
            outs = [_where(ctx, idx == b, r, o, np.dtype(a.dtype)) for r, o, a in zip(res, outs, avals)]
    return outs


# --- one Pallas kernel over a batch -----------------------------------------------------------------
BLOCK = 128  # lanes per program
NUM_WARPS = 4


def _pow2(n: int) -> int:
    return 1 << max(n - 1, 0).bit_length()


def pallas_map(closed, args, nb: int, dtype, *, block=None, num_warps=None, interpret=None):
    """`closed` (a one-element jaxpr) over a batch as one Pallas kernel, one element per lane.

    args: arrays with nb leading batch dimensions (the same for all), the rest each element's
    shape as in `closed`. Every argument is flattened to rows of `dtype` (bools as 0/1), stacked
    into one (rows, N) array (rows padded to a power of two, N to a multiple of `block` with
    copies of the last element); the outputs come back the same way and are cast to their own
    dtypes (integers rounded: exact while below 2^24 in float32). block: lanes per program, a
    power of two (default 128); interpret: Pallas's interpreter (default: off a GPU only).
    """
    from jax.experimental import pallas as pl

    F = np.dtype(dtype)
    batch = tuple(args[0].shape[:nb])
    N = int(np.prod(batch, dtype=int))
    block = BLOCK if block is None else int(block)
    if block < 1 or block & (block - 1):
        raise ValueError(f"block must be a power of two, got {block}")
    block = min(block, _pow2(N))
    if interpret is None:
        interpret = jax.default_backend() != "gpu"
    in_avals = [(tuple(a.shape), np.dtype(a.dtype)) for a in closed.in_avals]
    rows = [jnp.reshape(jnp.asarray(x), (N, -1)).T.astype(F) for x in args]
    sizes = [r.shape[0] for r in rows]
    R = sum(sizes)
    Rp = _pow2(max(R, 1))
    X = jnp.concatenate(rows + [jnp.zeros((Rp - R, N), F)])
    Np = -(-N // block) * block
    if Np != N:
        X = jnp.concatenate([X, jnp.repeat(X[:, -1:], Np - N, axis=1)], axis=1)
    out_avals = [(tuple(a.shape), np.dtype(a.dtype)) for a in closed.out_avals]
    out_sizes = [int(np.prod(s, dtype=int)) for s, _ in out_avals]
    Ro = _pow2(max(sum(out_sizes), 1))

    def kernel(x_ref, o_ref):
        ins, r = [], 0
        for (shape, dt), n in zip(in_avals, sizes):
            obj = np.empty(shape, dtype=object)
            for k, idx in enumerate(np.ndindex(shape)):
                v = x_ref[r + k, :]
                obj[idx] = (v != 0) if dt == np.bool_ else v.astype(dt)
            ins.append(obj)
            r += n
        r = 0
        for o in evaluate(closed, ins, block):
            for e in o.ravel():
                o_ref[r, :] = lax.full((block,), e, F) if _is_c(e) else e.astype(F)
                r += 1
        for k in range(r, Ro):
            o_ref[k, :] = jnp.zeros((block,), F)

    kw = {}
    if not interpret:
        from jax.experimental.pallas import triton as plgpu

        warps = NUM_WARPS if num_warps is None else int(num_warps)
        kw["compiler_params"] = plgpu.CompilerParams(num_warps=max(1, min(warps, block // 32)), num_stages=1)
    Y = pl.pallas_call(
        kernel,
        out_shape=jax.ShapeDtypeStruct((Ro, Np), F),
        grid=(Np // block,),
        in_specs=[pl.BlockSpec((Rp, block), lambda i: (0, i))],
        out_specs=pl.BlockSpec((Ro, block), lambda i: (0, i)),
        interpret=interpret,
        **kw,
    )(X)
    outs, r = [], 0
    for (shape, dt), n in zip(out_avals, out_sizes):
        y = Y[r : r + n, :N].T.reshape(batch + shape)
        if dt == np.bool_:
            y = y != 0
        elif np.issubdtype(dt, np.integer):
            y = jnp.round(y).astype(dt)
        else:
            y = y.astype(dt)
        outs.append(y)
        r += n
    return outs
