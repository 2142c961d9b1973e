"""Problem and solution types of the generalised control problem (thesis Sec. 4.3.3, Tab. 4.1-4.2).

A priority level holds equality rows A u = s b' − b'' (b' = `b` is scaled by the task scale s,
b'' = `drift` is not, Tab. 4.2) and inequality rows lower ≤ C u ≤ upper (4.18). Row counts are
static; `eq_mask` / `iq_mask` switch rows off without changing shapes, so problems of different
sizes share one compiled solver (pad with zero rows / zero columns and mask them).

All types are immutable pytrees. Leading batch dimensions are allowed on every array (common to
all of them); `esns.solve` maps over them.
"""

from __future__ import annotations

import enum
import warnings
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

# Level status codes (Solution.status, one per level); `Status` names them.
OK = 0  # all rows of the level met without task scaling
SCALED = 1  # b' of the level was scaled by s < 1 to meet the inequalities
INFEASIBLE = 2  # no admissible solution: the level was dropped (scale 0), lower levels still solved
INVALID = 3  # non-finite input or non-SPD metric in this problem: u is NaN
TASK_DROPPED = 4  # the equality task was met at no scale (its unscaled drift b'' conflicts with the
#                   inequalities): the task is dropped (scale 0), the level's inequality rows are kept
INCONSISTENT = 5  # the level's own equalities contradict each other (0·u = 1, or a·u = 0.5 and
#                   a·u = −0.5): u meets them in the least-squares sense only; converged is False


class Status(enum.IntEnum):
    """The status of one level of a `Solution` (`Solution.status` holds these as int32 under jit;
    `Solution.statuses` gives them as `Status` eagerly). Prints by name: `str(Status.SCALED)` is
    "SCALED"; `Status.SCALED.message` says what it means."""

    OK = OK
    SCALED = SCALED
    INFEASIBLE = INFEASIBLE
    INVALID = INVALID
    TASK_DROPPED = TASK_DROPPED
    INCONSISTENT = INCONSISTENT

    def __str__(self):
        return self.name

    def __repr__(self):
        return f"Status.{self.name}"

    @property
    def message(self) -> str:
        return _MESSAGES[self]

    @property
    def failed(self) -> bool:
        """What `esns.solve(..., throw=True)` raises for: the level has no answer that meets it."""
        return self in (Status.INFEASIBLE, Status.INVALID, Status.INCONSISTENT)


_MESSAGES = {
    Status.OK: "every row of the level met, no task scaling",
    Status.SCALED: "the task b' scaled by s < 1 to meet the inequalities",
    Status.INFEASIBLE: "no admissible solution: the level was dropped (scale 0), lower levels still solved",
    Status.INVALID: "non-finite input or a metric that is not SPD: u is NaN",
    Status.TASK_DROPPED: "the task met at no scale (its drift b'' conflicts with the inequalities): the task "
    "dropped, the level's inequalities kept",
    Status.INCONSISTENT: "the level's equalities contradict each other: met in the least-squares sense only",
}
STATUS_NAMES = {
    OK: "ok",
    SCALED: "scaled",
    INFEASIBLE: "infeasible (dropped)",
    INVALID: "invalid input",
    TASK_DROPPED: "task dropped, inequalities kept",
    INCONSISTENT: "inconsistent equalities",
}


def _is_concrete(x):
    return isinstance(x, (np.ndarray, np.generic)) or (isinstance(x, jax.Array) and not isinstance(x, jax.core.Tracer))


def _as_array(x, what="a field"):
    """Lists and Python numbers become arrays; arrays, tracers and pytree placeholders pass through."""
    if isinstance(x, (str, bytes, dict, set)):
        raise TypeError(f"{what} must be an array of real numbers, got {type(x).__name__}")
    if isinstance(x, (list, tuple, int, float, complex)):
        try:
            return np.asarray(x)
        except ValueError:
            raise ValueError(f"{what} is not a rectangular array of numbers") from None
    return x


def _check_dtype(what, x, mask=False):
    """Numbers only: complex input is refused, not cast (the imaginary part would be dropped), and
    so are strings, objects and dates."""
    dt = getattr(x, "dtype", None)
    if dt is None:
        return
    dt = np.dtype(dt)
    if dt.kind == "c":
        raise TypeError(f"{what} is complex ({dt}); eSNS solves real problems only")
    if dt.kind in ("U", "S", "O", "M", "m"):
        raise TypeError(f"{what} has dtype {dt}; expected {'booleans' if mask else 'real numbers'}")
    if dt.name in ("float16", "bfloat16") or (dt.kind == "f" and dt.itemsize < 4):
        raise TypeError(f"{what} has dtype {dt}; eSNS solves in float32 or float64 (cast it)")


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Level:
    """One priority level (4.23): A u = s·b − drift (equalities), lower ≤ C u ≤ upper (inequalities).

    A: (m, n), b: (m,) the scaled part b', drift: (m,) the unscaled part b''; C: (l, n),
    lower/upper: (l,) with ±inf allowed. m = 0 or l = 0 make a pure inequality or pure equality
    level; pass None (or omit) for an empty part. eq_mask (m,) / iq_mask (l,): False switches a row off.
    """

    A: jax.Array | None = None
    b: jax.Array | None = None
    drift: jax.Array | None = None
    C: jax.Array | None = None
    lower: jax.Array | None = None
    upper: jax.Array | None = None
    eq_mask: jax.Array | None = None
    iq_mask: jax.Array | None = None

    def __post_init__(self):
        for name in ("A", "b", "drift", "C", "lower", "upper", "eq_mask", "iq_mask"):
            object.__setattr__(self, name, _as_array(getattr(self, name), f"Level {name}"))


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Problem:
    """min ½(u − u_ref)ᵀ H (u − u_ref) over the hierarchy `levels` (4.22)-(4.23).

    levels: tuple of Level, highest priority first. metric: H (n, n) SPD (default I).
    u_ref: (n,) (default 0), pursued in the null space of the whole hierarchy (u''' = P̂_N u_r).
    Construction fills empty parts with (0, n) arrays and checks shapes, SPD-ness and
    lower ≤ upper (values only when the arrays are concrete, i.e. outside jit).
    metric_is_identity: static, set when the metric is omitted; H = I is then known before
    tracing and the solver skips the Cholesky factor and the whitening products. It is part of
    the pytree structure, so it survives jit, vmap and tree maps (which must then keep the metric
    the identity); problems that differ only in it compile separately.
    """

    levels: tuple
    metric: jax.Array | None = None
    u_ref: jax.Array | None = None
    n: int = field(default=0, metadata=dict(static=True))
    metric_is_identity: bool = field(default=False, metadata=dict(static=True))

    def __post_init__(self):
        if isinstance(self.levels, Level):
            raise TypeError("levels must be a tuple of Level, got one Level: write levels=(level,)")
        try:
            levels = tuple(self.levels)
        except TypeError:
            raise TypeError(f"levels must be a tuple of Level, got {type(self.levels).__name__}") from None
        object.__setattr__(self, "levels", levels)
        if not levels:
            raise ValueError("Problem needs at least one Level")
        for k, l in enumerate(levels, start=1):
            if not isinstance(l, Level):
                raise TypeError(f"levels[{k - 1}] is a {type(l).__name__}, expected an esns.Level")
        _check_sizes(levels)
        leaves = [self.metric, self.u_ref] + [getattr(l, k) for l in levels for k in ("A", "C")]
        if any(
            x is not None
            and not (hasattr(x, "shape") and hasattr(x, "ndim"))  # jit's ArgInfo (`.lower`) has a shape only
            and not isinstance(x, (list, tuple, int, float, complex, str, bytes, dict, set))
            for x in leaves
        ):
            return  # pytree machinery rebuilding with placeholders: nothing to check
        metric, u_ref = _as_array(self.metric, "metric"), _as_array(self.u_ref, "u_ref")
        _check_dtype("metric", metric)
        _check_dtype("u_ref", u_ref)
        for k, l in enumerate(levels, start=1):
            for name in ("A", "b", "drift", "C", "lower", "upper", "eq_mask", "iq_mask"):
                _check_dtype(f"Level {k}: {name}", getattr(l, name), mask=name.endswith("mask"))
            for name in ("A", "C"):
                x = getattr(l, name)
                if x is not None and x.ndim < 2:
                    raise ValueError(
                        f"Level {k}: {name} has shape {tuple(x.shape)}; it must be a matrix (rows, n) "
                        f"— one row is {name}=[[…]]"
                    )
        n, n_from = _infer_n(levels, metric, u_ref)
        batch, batch_from = _batch_and_source(levels, metric, u_ref)
        dtype = _dtype(levels, metric, u_ref)
        if u_ref is not None and (u_ref.ndim == 0 or u_ref.shape[-1] != n):
            raise ValueError(f"u_ref has shape {tuple(u_ref.shape)}: its length must be n = {n} (from {n_from})")
        if metric is None:
            object.__setattr__(self, "metric_is_identity", True)
            metric = np.broadcast_to(np.eye(n, dtype=dtype), batch + (n, n))
        if u_ref is None:
            u_ref = np.zeros(batch + (n,), dtype=dtype)
        _check_shape("metric", metric, batch + (n, n))
        _check_shape("u_ref", u_ref, batch + (n,))
        where = f"n = {n} variables from {n_from}" + (f", batch {batch} from {batch_from}" if batch else "")
        levels = tuple(_complete_level(i + 1, l, n, batch, dtype, where) for i, l in enumerate(levels))
        # concrete arrays are promoted here, so a mixed-dtype problem compiles as its promoted one
        levels = tuple(
            Level(
                **{
                    k: _promote(getattr(l, k), dtype) if k in _FLOAT_FIELDS else getattr(l, k)
                    for k in ("A", "b", "drift", "C", "lower", "upper", "eq_mask", "iq_mask")
                }
            )
            for l in levels
        )
        object.__setattr__(self, "levels", levels)
        object.__setattr__(self, "metric", _promote(metric, dtype))
        object.__setattr__(self, "u_ref", _promote(u_ref, dtype))
        object.__setattr__(self, "n", n)
        _check_values(self)

    @property
    def batch_shape(self):
        return tuple(self.metric.shape[:-2])

    @property
    def n_inequalities(self):
        return sum(int(l.C.shape[-2]) for l in self.levels)


def _infer_n(levels, metric, u_ref):
    """n and where it was read (for the message when another array disagrees)."""
    if metric is not None:
        if metric.ndim < 2:
            raise ValueError(f"metric has shape {tuple(metric.shape)}, expected (n, n)")
        return int(metric.shape[-1]), "the metric"
    for k, l in enumerate(levels, start=1):
        for name in ("A", "C"):
            x = getattr(l, name)
            if x is not None:
                return int(x.shape[-1]), f"Level {k}'s {name}"
    if u_ref is not None and u_ref.ndim:
        return int(u_ref.shape[-1]), "u_ref"
    raise ValueError("Problem: cannot infer the number of variables n (give metric, u_ref or a non-empty level)")


def _batch_shape(levels, metric, u_ref):
    return _batch_and_source(levels, metric, u_ref)[0]


def _batch_and_source(levels, metric, u_ref):
    """The leading batch shape and where it was read (for the messages of the other arrays)."""
    if metric is not None:
        return tuple(metric.shape[:-2]), "the metric"
    if u_ref is not None:
        return tuple(u_ref.shape[:-1]), "u_ref"
    for k, l in enumerate(levels, start=1):
        for name, x in (("A", l.A), ("C", l.C)):
            if x is not None:
                return tuple(x.shape[:-2]), f"Level {k}'s {name}"
    return (), "none"


def _dtype(levels, metric, u_ref):
    """The problem's dtype: the widest floating dtype of its arrays (integers promote to it; all
    integers give the default float). Every array is solved in it: a float32 metric in a float64
    problem is promoted, never the problem demoted."""
    floats = [
        x.dtype
        for x in [metric, u_ref] + [getattr(l, k) for l in levels for k in _FLOAT_FIELDS]
        if x is not None and jnp.issubdtype(x.dtype, jnp.floating)
    ]
    return jnp.result_type(*floats) if floats else jnp.result_type(float)


_FLOAT_FIELDS = ("A", "b", "drift", "C", "lower", "upper")


def _promote(x, dtype):
    """x in the problem's dtype when it is a concrete array of another (tracers keep theirs; the
    solver promotes them the same way)."""
    if _is_concrete(x) and x.dtype != dtype:
        return x.astype(dtype)
    return x


def _check_shape(what, x, shape):
    if tuple(x.shape) != tuple(shape):
        raise ValueError(f"{what} has shape {tuple(x.shape)}, expected {tuple(shape)}")


def _complete_level(k, lvl, n, batch, dtype, where=""):
    if lvl.A is None and (lvl.b is not None or lvl.drift is not None):
        raise ValueError(f"Level {k}: b or drift given without A")
    if lvl.C is None and (lvl.lower is not None or lvl.upper is not None):
        raise ValueError(f"Level {k}: lower/upper given without C")
    m = 0 if lvl.A is None else int(lvl.A.shape[-2])
    l = 0 if lvl.C is None else int(lvl.C.shape[-2])
    A = np.zeros(batch + (0, n), dtype) if lvl.A is None else lvl.A
    C = np.zeros(batch + (0, n), dtype) if lvl.C is None else lvl.C
    if A.ndim != len(batch) + 2 or A.shape[-1] != n:
        raise ValueError(f"Level {k}: A has shape {tuple(A.shape)}, expected {batch + (m, n)} ({where})")
    if C.ndim != len(batch) + 2 or C.shape[-1] != n:
        raise ValueError(
            f"Level {k}: C has {C.shape[-1] if C.ndim else '?'} columns (shape {tuple(C.shape)}), "
            f"the problem has n = {n} variables"
        )
    b = np.zeros(batch + (m,), dtype) if lvl.b is None else lvl.b
    drift = np.zeros(batch + (m,), dtype) if lvl.drift is None else lvl.drift
    lower = np.full(batch + (l,), -np.inf, dtype) if lvl.lower is None else lvl.lower
    upper = np.full(batch + (l,), np.inf, dtype) if lvl.upper is None else lvl.upper
    eq_mask = np.ones(batch + (m,), bool) if lvl.eq_mask is None else lvl.eq_mask
    iq_mask = np.ones(batch + (l,), bool) if lvl.iq_mask is None else lvl.iq_mask
    for name, x, shape in (
        ("A", A, batch + (m, n)),
        ("b", b, batch + (m,)),
        ("drift", drift, batch + (m,)),
        ("C", C, batch + (l, n)),
        ("lower", lower, batch + (l,)),
        ("upper", upper, batch + (l,)),
        ("eq_mask", eq_mask, batch + (m,)),
        ("iq_mask", iq_mask, batch + (l,)),
    ):
        if tuple(x.shape) != shape:
            rows = {"b": " (one per row of A)", "drift": " (one per row of A)", "lower": " (one per row of C)",
                    "upper": " (one per row of C)", "eq_mask": " (one per row of A)", "iq_mask": " (one per row of C)"}  # fmt: skip
            raise ValueError(
                f"Level {k}: {name} has shape {tuple(x.shape)}, expected {shape}{rows.get(name, '')} ({where})"
            )
    return Level(A=A, b=b, drift=drift, C=C, lower=lower, upper=upper, eq_mask=eq_mask, iq_mask=iq_mask)


# Size caps: the levels are unrolled in the compiled solver, and a level's time grows steeply with
# its rows (the audit of issue 36 measured 0.7 / 6.4 / 90 s for one equality level of 500 / 1000 /
# 2000 rows on a 2-core CPU), so a level beyond WARN_ROWS warns and one beyond MAX_ROWS is refused.
MAX_LEVELS = 256
MAX_ROWS = 10_000  # equality + inequality rows of one level
WARN_ROWS = 500


def _check_sizes(levels):
    if len(levels) > MAX_LEVELS:
        raise ValueError(f"Problem has {len(levels)} levels; at most {MAX_LEVELS} (each is unrolled in the solver)")
    for k, lvl in enumerate(levels, start=1):
        rows = sum(int(x.shape[-2]) for x in (lvl.A, lvl.C) if x is not None and getattr(x, "ndim", 0) >= 2)
        if rows > MAX_ROWS:
            raise ValueError(f"Level {k} has {rows} rows (A and C); at most {MAX_ROWS} per level")
        if rows > WARN_ROWS:
            warnings.warn(
                f"Level {k} has {rows} rows: a level's solve time grows about with the cube of its rows "
                f"(an audit measured ~0.7 s at 500 rows, ~6 s at 1000 and ~90 s at 2000 on a 2-core CPU)",
                stacklevel=4,
            )


def _refuse_subnormal(what, x, dtype):
    """XLA on CPU and GPU flushes subnormal numbers to zero, so a bound of 1e-310 would be solved as
    0 while the status says OK: such entries are refused (scale the problem instead)."""
    a = np.asarray(x)
    if a.dtype.kind != "f":
        return
    tiny = np.finfo(dtype).tiny
    bad = (a != 0) & (np.abs(a) < tiny)
    if np.any(bad):
        i = tuple(int(v) for v in np.argwhere(bad)[0])
        raise ValueError(
            f"{what} has a subnormal entry {float(a[i])!r} at {i} (|x| below {np.dtype(dtype).name}'s smallest normal "
            f"{tiny:.3g}): XLA computes it as 0; scale the problem so its entries are 0 or normal numbers"
        )


def _check_values(p: Problem):
    """Value checks for concrete inputs (skipped under tracing: the solver then reports INVALID)."""
    H = p.metric
    dtype = np.dtype(H.dtype)
    for name, x in [("metric H", H), ("u_ref", p.u_ref)] + [
        (f"Level {k}: {f}", getattr(lvl, f)) for k, lvl in enumerate(p.levels, start=1) for f in _FLOAT_FIELDS
    ]:
        if _is_concrete(x):
            _refuse_subnormal(name, x, dtype)
    if _is_concrete(H):
        Hn = np.asarray(H, dtype=np.float64)
        if not np.all(np.isfinite(Hn)):
            raise ValueError("metric H has non-finite entries")
        asym = np.max(np.abs(Hn - np.swapaxes(Hn, -1, -2)), initial=0.0)
        if asym > 1e-9 * max(1.0, np.max(np.abs(Hn), initial=0.0)):
            raise ValueError(f"metric H is not symmetric (max |H − Hᵀ| = {asym:.3g})")
        try:
            np.linalg.cholesky(Hn)
        except np.linalg.LinAlgError:
            raise ValueError("metric H is not positive definite (Cholesky failed); use a SPD weighting") from None
    for k, lvl in enumerate(p.levels, start=1):
        if _is_concrete(lvl.lower) and _is_concrete(lvl.upper) and _is_concrete(lvl.iq_mask):
            lo, hi, on = np.asarray(lvl.lower), np.asarray(lvl.upper), np.asarray(lvl.iq_mask, bool)
            bad = on & (np.isnan(lo) | np.isnan(hi) | (lo > hi) | (lo == np.inf) | (hi == -np.inf))
            if np.any(bad):
                i = np.argwhere(bad)[0]
                raise ValueError(
                    f"Level {k}: inequality row {tuple(int(x) for x in i)} has lower {lo[tuple(i)]} "
                    f"> upper {hi[tuple(i)]} (or NaN / an infinite bound on the wrong side)"
                )
        for name in ("A", "b", "drift", "C"):
            x = getattr(lvl, name)
            if _is_concrete(x) and not np.all(np.isfinite(np.asarray(x))):
                raise ValueError(f"Level {k}: {name} has non-finite entries")
    if _is_concrete(p.u_ref) and not np.all(np.isfinite(np.asarray(p.u_ref))):
        raise ValueError("u_ref has non-finite entries")


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class WarmStart:
    """Saturation sets of a previous solve (Alg. 4.3 lines 3-4): saturated (N, L) bool, side (N, L)
    −1 (at lower) / +1 (at upper) / 0, over the stacked inequality rows of all levels."""

    saturated: jax.Array
    side: jax.Array


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Solution:
    """Result of `esns.solve`.

    u: (n,). scales: (N,) task scales s_k ∈ [0, 1] (1 for a level without equality rows that is
    met). status: (N,) codes OK / SCALED / INFEASIBLE / INVALID / TASK_DROPPED / INCONSISTENT (`Status`). saturated, side: (N, L) the
    saturation set of each level over the stacked inequality rows C_{1→N} (side −1 lower, +1
    upper). iterations: (N,) loop iterations per level; cap_hit: (N,) the iteration cap ended the
    level. converged: () every level ended by its own rule (no cap, valid input, consistent equalities). cost: () ½(u − u_ref)ᵀH(u − u_ref).
    """

    u: jax.Array
    scales: jax.Array
    status: jax.Array
    saturated: jax.Array
    side: jax.Array
    iterations: jax.Array
    cap_hit: jax.Array
    converged: jax.Array
    cost: jax.Array

    @property
    def statuses(self) -> tuple:
        """The statuses as `Status` (eager, one problem): e.g. (Status.OK, Status.SCALED)."""
        return tuple(Status(int(x)) for x in np.asarray(self.status).reshape(-1))

    @property
    def warm(self) -> WarmStart:
        """The saturation sets to pass as `warm=` to the next solve (Opt-eSNS warm start)."""
        return WarmStart(saturated=self.saturated, side=self.side)
