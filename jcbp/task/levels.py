"""Priority levels of constraints → solver problems, exactly as Tab. 4.1 (and Tab. 4.2, (4.4)).

This is the only place where the control level matters. A task is an ordered sequence of levels
(highest priority first), each a sequence of `Constraint`s; equality constraints give the rows
A u = s b' − b'' and inequality constraints the rows d̲ ≤ C u ≤ d̄ of one `esns.Level`:

| | velocity | acceleration | torque |
|---|---|---|---|
| u | q̇ | q̈ | τ' = τ − c − g |
| A, C | J_c | J_c | J_c M⁻¹ |
| b' | r_v (3.13) | r_a (4.6) | r_a (4.6) |
| b'' | 0 | J̇_c q̇ | J̇_c q̇ |
| d̲, d̄ | (4.9) | (4.16) − J̇_c q̇ | (4.16) − J̇_c q̇ |

plus, at torque level, the torque limits (4.4) as C = I, d = τ_lim − c − g rows on the first level.
Bounds on the value of e are shaped by (4.9)/(4.16); bounds declared on ė (`bound_on="velocity"`)
apply directly at velocity level and through ë ≥ −D(ė − ē) at second order; bounds on ë
(`bound_on="acceleration"`) need a second-order scheme.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .. import esns, kin
from .._check import did_you_mean
from .constraints import EQUALITY, linearise, second_order
from .references import (
    acceleration_lower_bound,
    acceleration_reference,
    acceleration_upper_bound,
    velocity_lower_bound,
    velocity_reference,
    velocity_upper_bound,
)

CONTROLS = ("velocity", "acceleration", "torque")


@dataclass(frozen=True)
class Gains:
    """Shaping of one constraint: K [1/s] (3.13/4.9), D [1/s] (4.6/4.16), v_max (v̄ of 4.9, units of
    ė), a_max (ā of 4.16, units of ë). Scalars or (dim,) arrays. At second order the bound (4.9) inside
    (4.16) uses K₁ = D⁻¹K (4.14)-(4.15)."""

    K: float | np.ndarray = 10.0
    D: float | np.ndarray = 20.0
    v_max: float | np.ndarray = np.inf
    a_max: float | np.ndarray = np.inf

    def __post_init__(self):
        """ValueError for a gain out of range (concrete values; traced ones, e.g. under a gain
        tuner's grad, pass): K, D finite and ≥ 0; v_max, a_max > 0 (inf: no limit)."""
        for name, finite in (("K", True), ("D", True), ("v_max", False), ("a_max", False)):
            x = getattr(self, name)
            if isinstance(x, jax.core.Tracer):
                continue
            if np.iscomplexobj(x):
                raise TypeError(f"Gains.{name} must be real, got {x!r}")
            try:
                a = np.asarray(x, dtype=np.float64)
            except (TypeError, ValueError):
                raise TypeError(f"Gains.{name} must be a number or an array of numbers, got {x!r}") from None
            if a.ndim > 1:
                raise TypeError(f"Gains.{name} must be a scalar or a (dim,) vector, got {x!r}")
            ok = (np.isfinite(a) & (a >= 0)) if finite else (a > 0)  # (NaN fails both)
            if not np.all(ok):
                rng = "finite and ≥ 0" if finite else "> 0 (inf for no limit)"
                raise ValueError(
                    f"Gains.{name} must be {rng} [{'1/s' if name in 'KD' else 'units of ė / ë'}], got {x!r}"
                )


def _check_overrides(overrides, names):
    """overrides must map names of the task's constraints to Gains: a misspelt name would leave
    that constraint on the default gains without a word."""
    if overrides is None:
        return
    if not isinstance(overrides, dict):
        raise TypeError(f"overrides must be a dict {{constraint name: Gains}}, got {type(overrides).__name__}")
    for key, g in overrides.items():
        if key not in names:
            raise ValueError(
                f"overrides: no constraint named {key!r} in the task{did_you_mean(key, names)}; constraints: {names}"
            )
        if not isinstance(g, Gains):
            raise TypeError(f"overrides[{key!r}] must be a task.Gains, got {type(g).__name__}")


def _gains(c, gains, overrides):
    g = (overrides or {}).get(c.name, gains)
    return (jnp.broadcast_to(jnp.asarray(x, float), (c.dim,)) for x in (g.K, g.D, g.v_max, g.a_max))


def _inequality_rows(system, cons, q, qd, t, control, gains, overrides):
    """(C (l, n), lower, upper) on u-space of the chosen control level, before the M⁻¹ factor."""
    lin = linearise(system, cons, q, t)
    if control != "velocity":
        jdq, et_dot, _ = second_order(system, cons, q, qd, t)
    C, lo, hi = [], [], []
    row = 0
    for c in cons:
        sl = slice(row, row + c.dim)
        row += c.dim
        K, D, vmax, amax = _gains(c, gains, overrides)
        e, Jc, et = lin.e[sl], lin.J_c[sl], lin.e_t[sl]
        up_f, lo_f = jnp.isfinite(c.upper), jnp.isfinite(c.lower)
        if control == "velocity":
            if c.bound_on == "value":
                d_hi = velocity_upper_bound(e - jnp.where(up_f, c.upper, 0.0), et, K, vmax)
                d_lo = velocity_lower_bound(e - jnp.where(lo_f, c.lower, 0.0), et, K, vmax)
            elif c.bound_on == "velocity":
                d_hi, d_lo = c.upper - et, c.lower - et
            else:
                raise ValueError(f"{c.name}: bounds on ë need control='acceleration' or 'torque'")
        else:
            v = Jc @ qd  # constraint velocity J_c q̇ (4.16)
            ed = v + et
            jd, etd = jdq[sl], et_dot[sl]
            if c.bound_on == "value":
                K1 = K / D
                rv_hi = velocity_upper_bound(e - jnp.where(up_f, c.upper, 0.0), et, K1, vmax)
                rv_lo = velocity_lower_bound(e - jnp.where(lo_f, c.lower, 0.0), et, K1, vmax)
                d_hi = acceleration_upper_bound(v, rv_hi, etd, D, amax) - jd
                d_lo = acceleration_lower_bound(v, rv_lo, etd, D, amax) - jd
            elif c.bound_on == "velocity":
                d_hi = -etd - D * (ed - c.upper) - jd
                d_lo = -etd - D * (ed - c.lower) - jd
            else:
                d_hi, d_lo = c.upper - etd - jd, c.lower - etd - jd
        d_hi = jnp.where(up_f, d_hi, jnp.inf)
        d_lo = jnp.where(lo_f, d_lo, -jnp.inf)
        # outside a limit by more than v̄/K the shaped recovery bound passes the speed cap: recover at the cap
        C.append(Jc)
        hi.append(jnp.maximum(d_hi, jnp.minimum(d_lo, vmax if control == "velocity" else amax)))
        lo.append(jnp.minimum(d_lo, d_hi))
    return jnp.concatenate(C), jnp.concatenate(lo), jnp.concatenate(hi)


def _equality_rows(system, cons, q, qd, t, control, gains, overrides):
    lin = linearise(system, cons, q, t)
    K = jnp.concatenate([next(iter(_gains(c, gains, overrides))) for c in cons])
    if control == "velocity":
        return lin.J_c, velocity_reference(lin.e, lin.e_t, K), jnp.zeros_like(lin.e)
    D = jnp.concatenate([list(_gains(c, gains, overrides))[1] for c in cons])
    jdq, et_dot, _ = second_order(system, cons, q, qd, t)
    e_dot = lin.J_c @ qd + lin.e_t
    # ë = J_c q̈ + J̇_c q̇ + ė_t: the total ė_t takes the place of ∂e_t/∂t in (4.6)
    return lin.J_c, acceleration_reference(lin.e, e_dot, et_dot, D, K), jdq


def system_dynamics(
    system: kin.System, q: Float[ArrayLike, " n"], qd: Float[ArrayLike, " n"]
) -> tuple[Float[Array, "n n"], Float[Array, " n"]]:
    """Block-diagonal M(q) (n, n) and h = c + g (n,) of the System, from MJX per robot."""
    Ms, hs = [], []
    for robot, qr, qdr in zip(system.robots, system.split(q), system.split(qd)):
        M, h = kin.mass_matrix_and_bias(robot, qr, qdr)
        Ms.append(M)
        hs.append(h)
    n = system.dof
    M = jnp.zeros((n, n), dtype=Ms[0].dtype)
    for sl, Mr in zip((system.slice(r) for r in system.names), Ms):
        M = M.at[sl, sl].set(Mr)
    return M, jnp.concatenate(hs)


def _state(what, x, n):
    """q or q̇ as a float array of shape (n,): a TypeError/ValueError naming it for strings, another
    shape or (eagerly) non-finite entries, before anything is linearised."""
    if not isinstance(x, jax.core.Tracer):
        try:
            a = np.asarray(x)
        except (TypeError, ValueError):
            raise TypeError(f"{what} must be an array of {n} numbers, got {x!r}") from None
        if a.dtype.kind not in "fiu":
            raise TypeError(f"{what} must hold real numbers, got dtype {a.dtype}")
        if a.shape != (n,):
            raise ValueError(f"{what} has shape {a.shape}; the system has {n} DoF, expected ({n},)")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{what} has non-finite entries at {np.flatnonzero(~np.isfinite(a)).tolist()}")
    elif x.shape != (n,):
        raise ValueError(f"{what} has shape {x.shape}; the system has {n} DoF, expected ({n},)")
    x = jnp.asarray(x)
    return x if jnp.issubdtype(x.dtype, jnp.floating) else x.astype(jnp.result_type(float))


def to_problem(
    system: kin.System,
    levels,
    q: Float[ArrayLike, " n"],
    qd: Float[ArrayLike, " n"],
    t: Float[ArrayLike, ""],
    *,
    control="velocity",
    gains: Gains = Gains(),
    overrides=None,
    metric=None,
    u_ref=None,
    torque_limits=True,
    dynamics=None,
) -> esns.Problem:
    """Map a task (levels of constraints, highest priority first) at state (q, q̇, t) to an
    `esns.Problem` by Tab. 4.1. overrides: {constraint name: Gains}. metric H and u_ref are in the
    control variable's space (q̇, q̈ or τ'); default H = I, u_ref = 0. dynamics: optional (M, h)
    to reuse; computed through MJX at torque level otherwise. torque_limits: add (4.4) rows at
    torque level (robots' actuator ranges). The solution's u is q̇, q̈ or τ' = τ − h.
    """
    if not isinstance(control, str) or control not in CONTROLS:
        raise ValueError(f"control must be one of {CONTROLS}, got {control!r}")
    levels = [tuple(lvl) for lvl in levels]
    if not levels or not all(levels):
        raise ValueError("a task needs at least one level, and every level at least one constraint")
    _check_overrides(overrides, [c.name for lvl in levels for c in lvl])
    n = system.dof
    q, qd = _state("q", q, n), _state("qd", qd, n)
    Minv = None
    if control == "torque":
        M, h = dynamics if dynamics is not None else system_dynamics(system, q, qd)
        Minv = jnp.linalg.inv(M)  # M is SPD and small; C M⁻¹ and A M⁻¹ are the Tab. 4.1 rows
    out = []
    for k, cons in enumerate(levels):
        eq = [c for c in cons if c.kind == EQUALITY]
        iq = [c for c in cons if c.kind != EQUALITY]
        kw = {}
        if eq:
            A, b, drift = _equality_rows(system, eq, q, qd, t, control, gains, overrides)
            kw.update(A=A if Minv is None else A @ Minv, b=b, drift=drift)
        if iq:
            C, lo, hi = _inequality_rows(system, iq, q, qd, t, control, gains, overrides)
            kw.update(C=C if Minv is None else C @ Minv, lower=lo, upper=hi)
        if control == "torque" and torque_limits and k == 0:
            tau_max = jnp.concatenate([jnp.asarray(r.tau_max) for r in system.robots])
            Ct, lt, ht = jnp.eye(n), -tau_max - h, tau_max - h
            if "C" in kw:
                kw.update(
                    C=jnp.concatenate([kw["C"], Ct]),
                    lower=jnp.concatenate([kw["lower"], lt]),
                    upper=jnp.concatenate([kw["upper"], ht]),
                )
            else:
                kw.update(C=Ct, lower=lt, upper=ht)
        out.append(esns.Level(**kw))
    return esns.Problem(levels=tuple(out), metric=metric, u_ref=jnp.zeros(n) if u_ref is None else u_ref)
