"""The level machinery every eSNS method shares (thesis Sec. 4.3.4-4.3.6).

What is here, in the order a level runs:

* `stack`: the problem's levels stacked, validated and sanitised, rows equilibrated by powers of
  two, the metric factored and the rows whitened (v = Lᵀu, H = L Lᵀ), in one `_Stacked`.
* `run_level`: one priority level k. It starts from the pseudo-inverse of A_k P_{k-1}
  (`linalg._level_reduce`, (4.25)), forms the level's constants `_Level`, the initial
  `_LevelState` (a cold start or a guessed saturation set, Alg. 4.3 lines 3-4), runs the method's
  step function in a `lax.while_loop` until its `done` flag (static cap `_Level.cap`), and forms
  the level's answer (`_LevelOut`, u_k, P_k).
* What a step function is made of: `terms_from_scratch` (the terms (4.28)-(4.31) of a saturation
  set, with the rank test and the pseudo-inverses (4.47) needs), `bases` and `rank_one` (Fast-eSNS's
  Gram-Schmidt factors and their update (4.36)-(4.37)), `examine` (Alg. 4.2's scale and the
  saturation rule: the most critical violated row), `saturate` (commit row j where the rank
  test admits it), `wrong_signed` (the multiplier test (4.49)) and `advance` (the loop's
  bookkeeping: best scaled solution, iteration cap, how the level ends).

The step functions themselves, one per algorithm, are in `esns.algorithms`; `esns.solver` runs
the levels one after another and dispatches by method. The choices where the printed algorithms
leave a case open are listed in `esns.solver`'s docstring.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .linalg import _cgs2, _cgs2_rows, _gs, _gs_pinv, _level_reduce, _pow2_rows, _row_scale
from .problem import INFEASIBLE, OK, SCALED, Problem, _dtype


class Tolerances(NamedTuple):
    """Named tolerances, all relative; a row whose largest entry is outside [2^-10, 2^10) is first
    scaled by a power of two into [1, 2) (exact), so "1" below is within 2^±10 of the row's own
    scale, never an absolute floor that swallows it. feas: a row is violated when it exceeds its
    bound by more than feas·(1 + |bound|) (of the scaled row). rank: singular values (of row-equilibrated matrices) and
    residual norms below rank (relative to the row norm) count as zero. mu: multipliers (4.47) of
    the wrong sign smaller than mu·(1 + max|μ̃|) are ignored. consistent: a level's equalities
    contradict each other (INCONSISTENT) when a dependent row misses its right-hand side by more
    than consistent·(max|rhs| + max|u|)."""

    feas: float
    rank: float
    mu: float
    consistent: float = 1e-6


def tolerances(dtype) -> Tolerances:
    if jnp.finfo(dtype).bits >= 64:
        return Tolerances(feas=1e-10, rank=1e-8, mu=1e-9, consistent=1e-6)
    return Tolerances(feas=2e-5, rank=1e-4, mu=1e-4, consistent=1e-2)


class _Terms(NamedTuple):
    """A level's solution u_k = u_{k-1} + fixed + s·task, split as (4.31) needs it: task = u' (the
    part scaled by s), fixed = u_sat + u'' + u''' (Fast-eSNS's downdates (4.36) act on their sum)."""

    fixed: jax.Array
    task: jax.Array

    def total(self, scale=1.0):
        return self.fixed + scale * self.task


class _LevelState(NamedTuple):
    """The saturation loop's state at one level (Alg. 4.1 / 4.3): the saturation set and its
    terms, the method's carried factors, the best scaled solution so far, and how the level
    ends (the outputs are formed after the loop from the last iteration's input)."""

    it: jax.Array  # iterations so far
    done: jax.Array
    sat: jax.Array  # (L,) saturated rows
    sat_d: jax.Array  # (L,) the bound each saturated row is held at
    side: jax.Array  # (L,) −1 lower, +1 upper, 0 free
    terms: _Terms
    Qs: jax.Array  # fast/fast_opt: orthonormal saturated rows (whitened), else empty
    Qt: jax.Array  # fast/fast_opt: the task's rows in their null space, else empty
    Ahp: jax.Array  # opt: the task's pinv under the saturation set, else empty
    Csp: jax.Array  # opt: the saturated rows' pinv, else empty
    Gs: jax.Array  # fast_opt: Qs = Gs (C_s P_{k-1}), so (C_s P_{k-1})⁺ = Qsᵀ Gs; else empty
    Gt: jax.Array  # fast_opt: Qt = Gt Â_k, so Â_k⁺ = Qtᵀ Gt; else empty
    best_s: jax.Array
    have_best: jax.Array
    best_terms: _Terms
    best_sat: jax.Array
    best_side: jax.Array
    u_last: jax.Array
    sat_last: jax.Array
    side_last: jax.Array
    cur_ok: jax.Array  # the last iterate is admissible (status OK)
    use_best: jax.Array  # the level ends on the best scaled solution
    cap_hit: jax.Array


class _LevelOut(NamedTuple):
    """What a level reports: its scale, status, saturation set and side, iterations, cap hit."""

    s: jax.Array
    status: jax.Array
    sat: jax.Array
    side: jax.Array
    it: jax.Array
    cap_hit: jax.Array


def _select(pred, a, b):
    return jax.tree.map(lambda x, y: jnp.where(pred, x, y), a, b)


def _fin(x):
    return jnp.where(jnp.isfinite(x), jnp.abs(x), 0.0)


class Algorithm(NamedTuple):
    """One eSNS method as `run_level` runs it. step: one iteration of the saturation loop,
    (_Level, _LevelState) → _LevelState. whitened: it works in v = Lᵀu (Fast's space) instead of
    u-space with H-weighted pseudo-inverses. carries: the factors its state carries, "bases"
    (Qs, Qt), "bases_inv" (Qs, Qt and their inverse factors Gs, Gt), "pinvs" (Ahp, Csp) or "" (none). removes: it removes saturated rows (Opt's check),
    so it takes a guessed saturation set and three times the default iteration cap."""

    step: Callable
    whitened: bool
    carries: str
    removes: bool


# --- the problem, stacked -------------------------------------------------------------------------


class _Stacked(NamedTuple):
    """The problem as the levels see it (`stack`): every level's equalities (lists over levels,
    rows masked and equilibrated), the inequalities of all levels stacked (L rows), validity,
    the metric's factor and the method's space (m: u-space for basic/opt, whitened for fast)."""

    n: int
    N: int
    L: int
    row_level: np.ndarray  # (L,) the level of each inequality row (static)
    dtype: object
    tol: Tolerances
    reduce: str
    ident: bool  # H = I (static): no Cholesky factor, no whitening products
    valid: jax.Array
    H: jax.Array
    LinvT: jax.Array | None  # L^{-T}, None for H = I
    A: list  # u-space equalities, for the consistency test
    bp: list
    bpp: list
    eq_on: list
    iq_on: jax.Array
    lo: jax.Array
    hi: jax.Array
    D_A: list  # 1/‖row‖ of the whitened equality rows
    tol_lo: jax.Array
    tol_hi: jax.Array
    tol_row: jax.Array
    lo_t: jax.Array  # bounds widened by the violation test's tolerance
    hi_t: jax.Array
    last_active: jax.Array  # the level that pursues u_r
    Am: list  # the method's space: equalities, inequalities, u_r
    Cm: jax.Array
    ur_m: jax.Array
    C_ref: jax.Array  # norms of the whitened inequality rows
    to_w: Callable  # method space → whitened
    from_w: Callable
    eye: jax.Array


def stack(problem: Problem, whitened: bool, reduce: str) -> _Stacked:
    """Stack, validate and sanitise the levels; whiten (H = L Lᵀ) where the method needs it."""
    n = problem.n
    levels = problem.levels
    N = len(levels)
    dtype = jnp.result_type(_dtype(levels, problem.metric, problem.u_ref), jnp.float32)  # the widest (problem.py)
    tol = tolerances(dtype)
    f = lambda x: jnp.asarray(x, dtype)  # noqa: E731
    ident = problem.metric_is_identity

    l_sizes = [int(lvl.C.shape[0]) for lvl in levels]
    L = sum(l_sizes)
    row_level = np.repeat(np.arange(N), l_sizes)
    H, u_r = f(problem.metric), f(problem.u_ref)
    eq_on = [jnp.asarray(lvl.eq_mask, bool) for lvl in levels]
    A = [jnp.where(on[:, None], f(lvl.A), 0.0) for lvl, on in zip(levels, eq_on)]
    bp = [jnp.where(on, f(lvl.b), 0.0) for lvl, on in zip(levels, eq_on)]
    bpp = [jnp.where(on, f(lvl.drift), 0.0) for lvl, on in zip(levels, eq_on)]
    if L:
        iq_on = jnp.concatenate([jnp.asarray(lvl.iq_mask, bool) for lvl in levels])
        C = jnp.where(iq_on[:, None], jnp.concatenate([f(lvl.C) for lvl in levels]), 0.0)
        lo = jnp.concatenate([f(lvl.lower) for lvl in levels])
        hi = jnp.concatenate([f(lvl.upper) for lvl in levels])
    else:
        iq_on = jnp.zeros((0,), bool)
        C, lo, hi = jnp.zeros((0, n), dtype), jnp.zeros((0,), dtype), jnp.zeros((0,), dtype)
    # a row far from unit scale is scaled by a power of two (exact) to a largest entry in [1, 2): no
    # norm below can overflow (A × 1e200) or vanish, and the tolerances stay relative to the row's
    # own scale (C × 1e-12 with bounds × 1e-12 is the same problem, not one the feasibility band
    # swallows); rows within 2^±ROW_BAND are left as they are
    eqs = [_pow2_rows(a) for a in A]
    A, bp, bpp = (
        [a * e[:, None] for a, e in zip(A, eqs)],
        [b * e for b, e in zip(bp, eqs)],
        [d * e for d, e in zip(bpp, eqs)],
    )
    e_C = _pow2_rows(C)
    C, lo, hi = C * e_C[:, None], lo * e_C, hi * e_C

    eye = jnp.eye(n, dtype=dtype)
    finite = lambda x: jnp.all(jnp.isfinite(x))  # noqa: E731
    if ident:
        valid = finite(H)
    else:
        Lc = jnp.linalg.cholesky(H)
        valid = finite(Lc)
    valid = valid & finite(u_r) & finite(C)
    for a, b1, b2 in zip(A, bp, bpp):
        valid = valid & finite(a) & finite(b1) & finite(b2)
    valid = valid & ~jnp.any(iq_on & (jnp.isnan(lo) | jnp.isnan(hi) | (lo > hi) | (lo == jnp.inf) | (hi == -jnp.inf)))
    u_r = jnp.where(valid, u_r, 0.0)
    A = [jnp.where(valid, a, 0.0) for a in A]
    bp = [jnp.where(valid, b, 0.0) for b in bp]
    bpp = [jnp.where(valid, b, 0.0) for b in bpp]
    eq_on = [on & valid for on in eq_on]
    iq_on = iq_on & valid
    C = jnp.where(valid, C, 0.0)
    lo = jnp.where(iq_on, lo, -jnp.inf)
    hi = jnp.where(iq_on, hi, jnp.inf)

    if ident:
        H = eye
        LinvT = None
        whiten = unwhiten = lambda X: X  # noqa: E731
        A_w, C_w, ur_w = A, C, u_r
    else:
        Lc = jnp.where(valid, Lc, eye)
        H = jnp.where(valid, H, eye)
        LinvT = jax.scipy.linalg.solve_triangular(Lc, eye, lower=True).T  # L^{-T}
        whiten, unwhiten = (lambda X: X @ LinvT), (lambda X: LinvT @ X)  # noqa: E731
        A_w, C_w, ur_w = [a @ LinvT for a in A], C @ LinvT, Lc.T @ u_r
    D_A = [_row_scale(a, on) for a, on in zip(A_w, eq_on)]
    tol_lo = tol.feas * (1.0 + _fin(lo))
    tol_hi = tol.feas * (1.0 + _fin(hi))
    tol_row = jnp.maximum(tol_lo, tol_hi)
    lo_t, hi_t = lo - tol_lo, hi + tol_hi

    # u_{r,k}: pursued at the last level that has an active row
    has_rows = jnp.stack([jnp.any(eq_on[k]) | jnp.any(iq_on[row_level == k]) for k in range(N)])
    last_active = jnp.where(jnp.any(has_rows), N - 1 - jnp.argmax(has_rows[::-1]), N - 1)

    # the method's space: basic/opt in u-space with the H-weighted pinv, fast/fast_opt whitened
    if whitened:
        Am, Cm, ur_m = A_w, C_w, ur_w
        to_w = from_w = lambda X: X  # noqa: E731
    else:
        Am, Cm, ur_m = A, C, u_r
        to_w, from_w = whiten, unwhiten
    return _Stacked(
        n=n,
        N=N,
        L=L,
        row_level=row_level,
        dtype=dtype,
        tol=tol,
        reduce=reduce,
        ident=ident,
        valid=valid,
        H=H,
        LinvT=LinvT,
        A=A,
        bp=bp,
        bpp=bpp,
        eq_on=eq_on,
        iq_on=iq_on,
        lo=lo,
        hi=hi,
        D_A=D_A,
        tol_lo=tol_lo,
        tol_hi=tol_hi,
        tol_row=tol_row,
        lo_t=lo_t,
        hi_t=hi_t,
        last_active=last_active,
        Am=Am,
        Cm=Cm,
        ur_m=ur_m,
        C_ref=jnp.linalg.norm(C_w, axis=-1),
        to_w=to_w,
        from_w=from_w,
        eye=eye,
    )


# --- one level: its constants and the pieces of a step --------------------------------------------


class _Level(NamedTuple):
    """One priority level k as its saturation loop sees it (closed over by the loop, never carried).
    Arrays in the method's space; first: k has no level above (P_{k-1} = I is not multiplied)."""

    sp: _Stacked
    first: bool
    cap: int  # the iteration cap (static)
    u_prev: jax.Array  # u_{k-1}
    urk: jax.Array  # u_{r,k} of (4.26): u_r at the last active level, else 0
    target: jax.Array  # what u''' = P̂_k(·) pulls to: u_{r,k} (Alg. 4.1/4.3), u_{r,k} − u_{k-1} (per_level_qp)
    P_in: jax.Array  # P_{k-1}
    active: jax.Array  # (L,) inequality rows of this level and above, enabled
    Tk: jax.Array  # the task reduced to orthonormal rows (whitened), and its right-hand sides
    bT: jax.Array
    dT: jax.Array
    keep: jax.Array  # its rows kept by the rank-revealing start
    T_ref: jax.Array
    TP0: jax.Array  # Tk P_{k-1}: the task in the null space of the levels above


def gs_pinv(lv: _Level, X, on, ref):
    """H-weighted pseudo-inverse (thresholded) of the rows `on` of X, in the method's space."""
    sp = lv.sp
    Xp, ok = _gs_pinv(sp.to_w(X), on, ref, sp.tol.rank)
    return sp.from_w(Xp), ok


def terms_from_scratch(lv: _Level, sat, sat_d):
    """The terms (4.28)-(4.31) of a saturation set: u_sat = (C_s P_{k-1})^{†H}(d_s − C_s u_{k-1})
    (4.28), u'' and u''' (4.29)-(4.30) through the task's pseudo-inverse under the set, u' = Â^{†H} b'
    (4.31); the rank test (saturated and task rows independent), and the pinvs Â^{†H}, (C_s P)^{†H}
    that the multipliers (4.47) need: (terms, ok, Â^{†H}, (C_s P)^{†H})."""
    sp = lv.sp
    CsP = jnp.where(sat[:, None], sp.Cm, 0.0) @ lv.P_in
    Csp, ok_s = gs_pinv(lv, CsP, sat, sp.C_ref)
    Ph_prev = lv.P_in - Csp @ CsP
    TP = lv.Tk @ Ph_prev
    Tp, ok_t = gs_pinv(lv, TP, lv.keep, lv.T_ref)
    Ph = Ph_prev - Tp @ TP
    u_sat = Csp @ jnp.where(sat, sat_d - sp.Cm @ lv.u_prev, 0.0)
    fixed = u_sat + Tp @ (-lv.dT - lv.Tk @ (lv.u_prev + u_sat)) + Ph @ lv.target
    return _Terms(fixed, Tp @ lv.bT), ok_s & ok_t, Tp, Csp


def terms_from_bases(lv: _Level, Qs, Gs, Qt, Gt, sat, sat_d):
    """`terms_from_scratch`'s terms (4.28)-(4.31), whitened, from the orthonormal bases and their
    inverse factors (`bases(..., inverses=True)`): (C_s P)⁺ = Qsᵀ Gs, Â⁺ = Qtᵀ Gt and
    P̂_k = P_{k-1} − QsᵀQs − QtᵀQt, with no pseudo-inverse formed."""
    sp = lv.sp
    u_sat = Qs.T @ (Gs @ jnp.where(sat, sat_d - sp.Cm @ lv.u_prev, 0.0))
    t = lv.target if lv.first else lv.P_in @ lv.target
    ph_t = t - Qs.T @ (Qs @ t) - Qt.T @ (Qt @ t)
    fixed = u_sat + Qt.T @ (Gt @ (-lv.dT - lv.Tk @ (lv.u_prev + u_sat))) + ph_t
    return _Terms(fixed, Qt.T @ (Gt @ lv.bT))


def bases(lv: _Level, sat, inverses=False):
    """Fast-eSNS's whitened bases for a saturation set, from scratch: Qs (the saturated rows
    projected by P_{k-1}, orthonormal, row j at index j) and Qt (the task in their null space);
    inverses=True: (Qs, Gs, Qt, Gt) with the factors Qs = Gs C_s P_{k-1}, Qt = Gt Â_k."""
    sp = lv.sp
    Qs, Gs, _ = _gs(jnp.where(sat[:, None], sp.Cm, 0.0) @ lv.P_in, sat, sp.C_ref, sp.tol.rank)
    Qt, Gt, _ = _gs(_cgs2_rows(lv.TP0, Qs), lv.keep, lv.T_ref, sp.tol.rank)
    return (Qs, Gs, Qt, Gt) if inverses else (Qs, Qt)


def rank_one(lv: _Level, terms, Qs, Qt, j, d_j, sigma_j, rho_j, Gs=None):
    """Fast-eSNS: append row j to the augmented task by (4.36)-(4.37), whitened. With
    χ = P̂ c/‖P̂ c‖², u_sat gains χ(d_j − c·(u_{k-1} + u_sat)) and u'', u''', u' each lose
    χ(c·term), so fixed gains χ(d_j − σ_j) and task loses χ ρ_j (c·χ = 1: row j then holds).

    P̂ is never formed: Qs (the saturated rows, orthonormal, row j at index j) and Qt (the
    task in their null space) are kept by CGS2, and P̂ c = c − Qsᵀ Qs c − Qtᵀ Qt c. A
    rank-one downdate of P̂ itself loses idempotence after a few nearly dependent rows and
    then admits dependent ones (|u| ~ 1e16 seen on 4.3.5-C). The rank test is basic's:
    row j independent of the saturated rows (CGS2 residual against C_ref) and every task
    row still independent after it (`_gs` of the task against ref 1, in row order).
    Returns (terms, Qs, Qt, ok); given Gs (Qs = Gs C_s P_{k-1}), also the updated inverse factors
    (…, Gs, Gt): row j of Gs is (e_j − coefficients of x on Qs · Gs)/‖r_s‖, as in `_gs`."""
    sp = lv.sp
    x = sp.Cm[j] if lv.first else lv.P_in @ sp.Cm[j]
    c1 = Qs @ x  # `_cgs2`, with its coefficients
    y = x - c1 @ Qs
    c2 = Qs @ y
    r_s = y - c2 @ Qs
    n_s = jnp.linalg.norm(r_s)
    ok_s = n_s > sp.tol.rank * sp.C_ref[j]
    Qs_new = Qs.at[j].set(jnp.where(ok_s, r_s / jnp.where(ok_s, n_s, 1.0), 0.0))
    Qt_new, Gt_new, ok_t = _gs(_cgs2_rows(lv.TP0, Qs_new), lv.keep, lv.T_ref, sp.tol.rank)
    r = _cgs2(r_s, Qt)
    nr2 = r @ r
    ok = ok_s & ok_t & (nr2 > 0)
    chi = r / jnp.where(ok, nr2, 1.0)
    new = _Terms(terms.fixed + chi * (d_j - sigma_j), terms.task - chi * rho_j)
    if Gs is None:
        return new, Qs_new, Qt_new, ok
    e_j = jnp.arange(Gs.shape[0]) == j
    g_j = jnp.where(ok_s, (e_j - (c1 + c2) @ Gs) / jnp.where(ok_s, n_s, 1.0), 0.0)
    return new, Qs_new, Qt_new, ok, Gs.at[j].set(g_j), Gt_new


def alg42(lv: _Level, rho, sigma, cand):
    """Task scaling factor (Alg. 4.2) and each row's own feasible scale range."""
    sp = lv.sp
    tiny = jnp.abs(rho) <= sp.tol_row
    rho_s = jnp.where(tiny, 1.0, rho)
    # bounds widened by half the tolerance: a scaled solution lands inside the band the
    # violation test accepts, not on its edge (where rounding would re-trigger it)
    a, b = (sp.lo - 0.5 * sp.tol_lo - sigma) / rho_s, (sp.hi + 0.5 * sp.tol_hi - sigma) / rho_s
    s_lo, s_hi = jnp.minimum(a, b), jnp.maximum(a, b)
    inside = (sigma >= sp.lo_t) & (sigma <= sp.hi_t)
    s_lo = jnp.where(tiny, jnp.where(inside, -jnp.inf, jnp.inf), s_lo)
    s_hi = jnp.where(tiny, jnp.where(inside, jnp.inf, -jnp.inf), s_hi)
    s_lo = jnp.where(cand, s_lo, -jnp.inf)
    s_hi = jnp.where(cand, s_hi, jnp.inf)
    s_max, s_min = jnp.min(s_hi, initial=jnp.inf), jnp.max(s_lo, initial=-jnp.inf)
    feasible = ~((s_min > s_max) | (s_max < 0) | (s_min > 1))
    return jnp.where(feasible, jnp.clip(s_max, 0.0, 1.0), 0.0), feasible, s_lo, s_hi


class _Examined(NamedTuple):
    """One iterate examined (`examine`): u_k and the row terms σ = C(u_{k-1} + fixed), ρ = C·task,
    whether a row is violated, Alg. 4.2's scale and whether it beats the stored one, and the most
    critical row j with the bound d_j it would be saturated at."""

    u_k: jax.Array
    sigma: jax.Array
    rho: jax.Array
    any_v: jax.Array
    scale: jax.Array
    better: jax.Array
    j: jax.Array
    d_j: jax.Array
    side_j: jax.Array


def examine(lv: _Level, st: _LevelState) -> _Examined:
    """Alg. 4.1 lines 8-23 up to the saturation: the iterate u_k = u_{k-1} + fixed + task, its
    violated rows (active, not saturated), the scale of Alg. 4.2 and the saturation rule: the most
    critical row is the argmin s̄ of Alg. 4.2 over the violated rows, rows that no scale can move
    (s̄ = −∞) first and the largest violation among them first."""
    sp = lv.sp
    terms = st.terms
    u_fixed = lv.u_prev + terms.fixed
    u_k = u_fixed + terms.task
    rho = sp.Cm @ terms.task
    sigma = sp.Cm @ u_fixed
    phi = sigma + rho
    cand = lv.active & ~st.sat
    v_lo = cand & (phi < sp.lo_t)
    v_hi = cand & (phi > sp.hi_t)
    viol = v_lo | v_hi
    any_v = jnp.any(viol)
    scale, feasible, s_lo, s_hi = alg42(lv, rho, sigma, cand)
    better = any_v & feasible & ((scale > st.best_s) | ~st.have_best)

    amount = jnp.where(v_lo, (sp.lo_t - phi) / (1.0 + _fin(sp.lo)), (phi - sp.hi_t) / (1.0 + _fin(sp.hi)))
    key = jnp.where(s_hi == -jnp.inf, -1e30 * (1.0 + amount), s_hi)
    # s̄ = +∞ (a one-sided row violated at its finite side, which only s > 1 would fix): last,
    # but always below the +∞ that marks rows that are not violated
    key = jnp.where(key == jnp.inf, 1e30 / (1.0 + amount), key)
    j = jnp.argmin(jnp.where(viol, key, jnp.inf))
    at_lo = v_lo[j]
    return _Examined(
        u_k=u_k,
        sigma=sigma,
        rho=rho,
        any_v=any_v,
        scale=scale,
        better=better,
        j=j,
        d_j=jnp.where(at_lo, sp.lo[j], sp.hi[j]),
        side_j=jnp.where(at_lo, -1, 1).astype(jnp.int32),
    )


def saturate(st: _LevelState, ex: _Examined, terms, ok, **factors):
    """Alg. 4.1 lines 22-23: saturate the most critical row j at d_j with the terms (and the
    method's factors) formed for it, where a row is violated and the rank test admits it. Returns
    the proposed next saturation set and terms (a `_LevelState` whose bookkeeping `advance` does),
    whether the iterate is admissible (line 9: no row violated) and whether the level ends scaled
    (a violated row the rank test refuses, line 27)."""
    commit = ex.any_v & ok
    finish_scaled = ex.any_v & ~ok
    finish_ok = ~ex.any_v
    nxt = st._replace(
        terms=_select(commit, terms, st.terms),
        sat=jnp.where(commit, st.sat.at[ex.j].set(True), st.sat),
        sat_d=jnp.where(commit, st.sat_d.at[ex.j].set(ex.d_j), st.sat_d),
        side=jnp.where(commit, st.side.at[ex.j].set(ex.side_j), st.side),
        **{name: jnp.where(commit, x, getattr(st, name)) for name, x in factors.items()},
    )
    return nxt, finish_ok, finish_scaled


def wrong_signed(lv: _Level, st: _LevelState, mu_t):
    """(4.49): the saturated row whose multiplier has the most wrong sign, and whether it is
    beyond the tolerance. μ = −μ̃ at a lower bound, +μ̃ at an upper one."""
    wrong = jnp.where(st.sat, jnp.where(st.side < 0, mu_t, -mu_t), -jnp.inf)
    mu_tol = lv.sp.tol.mu * (1.0 + jnp.max(jnp.where(st.sat, jnp.abs(mu_t), 0.0), initial=0.0))
    j_rm = jnp.argmax(wrong)
    return j_rm, wrong[j_rm] > mu_tol


def remove(nxt: _LevelState, st: _LevelState, pred, j_rm, terms, **factors):
    """Alg. 4.3 line 13: where `pred`, row j_rm leaves the saturation set of `st` (the iterate's),
    with the terms and factors formed without it."""
    return nxt._replace(
        terms=_select(pred, terms, nxt.terms),
        sat=jnp.where(pred, st.sat.at[j_rm].set(False), nxt.sat),
        side=jnp.where(pred, st.side.at[j_rm].set(0), nxt.side),
        **{name: jnp.where(pred, x, getattr(nxt, name)) for name, x in factors.items()},
    )


def advance(lv: _Level, st: _LevelState, ex: _Examined, nxt: _LevelState, finish_ok, finish_scaled):
    """The loop's bookkeeping after a step (Alg. 4.1 lines 16-17, 24-28): store the iterate's terms
    when its scale beats the stored one, count the iteration, and decide how the level ends —
    admissible (OK), on the best scaled solution (SCALED), or, at the cap, on an admissible current
    solution, else the best scaled one, else dropped. `nxt`: the next saturation set and terms."""
    it = st.it + 1
    finished = finish_ok | finish_scaled
    at_cap = ~finished & (it >= lv.cap)
    cur_ok = finish_ok | (at_cap & ~ex.any_v)
    have_best = st.have_best | ex.better
    return nxt._replace(
        it=it,
        done=finished | at_cap,
        best_s=jnp.where(ex.better, ex.scale, st.best_s),
        have_best=have_best,
        best_terms=_select(ex.better, st.terms, st.best_terms),
        best_sat=jnp.where(ex.better, st.sat, st.best_sat),
        best_side=jnp.where(ex.better, st.side, st.best_side),
        u_last=ex.u_k,
        sat_last=st.sat,
        side_last=st.side,
        cur_ok=cur_ok,
        use_best=~cur_ok & (finish_scaled | at_cap) & have_best,
        cap_hit=at_cap,
    )


# --- one level, run ------------------------------------------------------------------------------


def run_level(
    sp: _Stacked, alg: Algorithm, k, u_prev, P, enabled, max_iter, guess=None, task_on=True, per_level_qp=False
):
    """Level k by `alg`: returns (u_k, P_k, enabled, _LevelOut). P: P_{k-1} in the method's space,
    None for the identity (first level). enabled: (L,) rows of the levels kept so far; a dropped
    level's own rows leave it. task_on=False: the level's inequality rows alone (its equality task
    dropped). guess: (saturated, side) over the L rows to start from (a warm start's, or the level
    above's), None for a cold start. max_iter: the cap, None for the default. per_level_qp: u''' =
    P̂_k(u_{r,k} − u_{k-1}) instead of Alg. 4.1's P̂_k u_{r,k} (`esns.algorithms`, Proposition 1)."""
    dtype, L, n, tol, row_level = sp.dtype, sp.L, sp.n, sp.tol, sp.row_level
    Ak, bk, dk, DAk = sp.Am[k], sp.bp[k], sp.bpp[k], sp.D_A[k]
    if not task_on:
        Ak, bk, dk, DAk = jnp.zeros_like(Ak), jnp.zeros_like(bk), jnp.zeros_like(dk), jnp.zeros_like(DAk)
    rows_k = jnp.asarray(row_level <= k)
    active = sp.iq_on & enabled & rows_k
    urk = jnp.where(sp.last_active == k, sp.ur_m, 0.0)
    P_in = sp.eye if P is None else P
    At = Ak if P is None else Ak @ P
    Xp, W, keep = _level_reduce(sp.to_w(At), DAk, tol.rank, sp.reduce)
    Atp = sp.from_w(Xp)
    P_k = P_in - Atp @ At  # (4.25)
    # the level's task reduced to orthonormal rows (same solutions while rank(A P̂) = rank(A P))
    Tk, bT, dT = W @ Ak, W @ bk, W @ dk
    default_cap = int(np.sum(row_level <= k)) + 1
    lv = _Level(
        sp=sp,
        first=P is None,
        cap=max_iter if max_iter is not None else (3 * default_cap if alg.removes else default_cap),
        u_prev=u_prev,
        urk=urk,
        # below the last active level there is nothing to optimise: u is kept (as Alg. 4.1 keeps it)
        target=jnp.where(sp.last_active >= k, urk - u_prev, urk) if per_level_qp else urk,
        P_in=P_in,
        active=active,
        Tk=Tk,
        bT=bT,
        dT=dT,
        keep=keep,
        T_ref=jnp.ones(Tk.shape[:1], dtype),
        TP0=Tk if P is None else Tk @ P_in,
    )

    empty = jnp.zeros((L,), bool)
    if alg.whitened:
        terms0, Ahp0, Csp0 = _Terms(Atp @ (-dk - Ak @ u_prev) + P_k @ lv.target, Atp @ bk), None, None
    else:
        terms0, _, Ahp0, Csp0 = terms_from_scratch(lv, empty, jnp.zeros((L,), dtype))
    sat0, satd0, side0 = empty, jnp.zeros((L,), dtype), jnp.zeros((L,), jnp.int32)
    has_bases = alg.carries in ("bases", "bases_inv")
    Qs0 = jnp.zeros((L, n), dtype) if has_bases else jnp.zeros((0,), dtype)
    Qt0 = lv.TP0 if has_bases else jnp.zeros((0,), dtype)  # W A P: orthonormal rows (_level_reduce)
    empty_f = jnp.zeros((0,), dtype)
    # fast_opt: Qs = Gs C_s P (no row yet), Qt = Gt Â: Qt0 is W A P, orthonormal already
    Gs0 = jnp.zeros((L, L), dtype) if alg.carries == "bases_inv" else empty_f
    Gt0 = jnp.diag(keep.astype(dtype)) if alg.carries == "bases_inv" else empty_f
    if guess is not None:
        # Alg. 4.3 lines 3-4: start from a guessed saturation set (the previous solve's, or the
        # level above's) where it passes the rank test (the terms (4.31) formed for it at once;
        # the carried factors rebuilt for it); its active rows only
        w_sat = jnp.asarray(guess[0], bool) & active
        w_side = jnp.where(w_sat, jnp.sign(jnp.asarray(guess[1])).astype(jnp.int32), 0)
        w_sat = w_sat & (w_side != 0)
        w_d = jnp.where(w_side > 0, sp.hi, sp.lo)
        w_d = jnp.where(w_sat, w_d, 0.0)
        carried = {"bases": (Qs0, Qt0), "bases_inv": (Qs0, Gs0, Qt0, Gt0), "pinvs": (Ahp0, Csp0), "": ()}[alg.carries]

        def guessed():
            w_terms, w_ok, w_Ahp, w_Csp = terms_from_scratch(lv, w_sat, w_d)
            factors = {
                "bases": lambda: bases(lv, w_sat),
                "bases_inv": lambda: bases(lv, w_sat, inverses=True),
                "pinvs": lambda: (w_Ahp, w_Csp),
                "": tuple,
            }[alg.carries]
            return w_terms, w_ok, factors()

        # an empty guess costs nothing (lax.cond: one branch alone, except under vmap)
        has_guess = jnp.any(w_sat)
        w_terms, w_ok, w_carried = jax.lax.cond(has_guess, guessed, lambda: (terms0, jnp.zeros((), bool), carried))
        use = w_ok & has_guess
        terms0 = _select(use, w_terms, terms0)
        if alg.carries == "bases":
            Qs0, Qt0 = _select(use, w_carried, carried)
        elif alg.carries == "bases_inv":
            Qs0, Gs0, Qt0, Gt0 = _select(use, w_carried, carried)
        elif alg.carries == "pinvs":
            Ahp0, Csp0 = _select(use, w_carried, carried)
        sat0, satd0, side0 = _select(use, (w_sat, w_d, w_side), (sat0, satd0, side0))

    if L == 0:  # equalities only: (4.26) in one step
        out = _LevelOut(
            s=jnp.ones((), dtype),
            status=jnp.asarray(OK, jnp.int32),
            sat=empty,
            side=side0,
            it=jnp.zeros((), jnp.int32),
            cap_hit=jnp.zeros((), bool),
        )
        return u_prev + terms0.total(), P_k, enabled, out

    state = _LevelState(
        it=jnp.zeros((), jnp.int32),
        done=jnp.zeros((), bool),
        sat=sat0,
        sat_d=satd0,
        side=side0,
        terms=terms0,
        Qs=Qs0,
        Qt=Qt0,
        Ahp=Ahp0 if alg.carries == "pinvs" else jnp.zeros((0,), dtype),
        Csp=Csp0 if alg.carries == "pinvs" else jnp.zeros((0,), dtype),
        Gs=Gs0,
        Gt=Gt0,
        best_s=jnp.zeros((), dtype),
        have_best=jnp.zeros((), bool),
        best_terms=terms0,
        best_sat=sat0,
        best_side=side0,
        u_last=u_prev,
        sat_last=sat0,
        side_last=side0,
        cur_ok=jnp.zeros((), bool),
        use_best=jnp.zeros((), bool),
        cap_hit=jnp.zeros((), bool),
    )
    st = jax.lax.while_loop(lambda s: ~s.done, lambda s: alg.step(lv, s), state)
    cur_ok, use_best, best_s = st.cur_ok, st.use_best, st.best_s
    out = _LevelOut(
        s=jnp.where(cur_ok, 1.0, jnp.where(use_best, best_s, 0.0)).astype(dtype),
        status=jnp.where(cur_ok, OK, jnp.where(use_best, jnp.where(best_s < 1, SCALED, OK), INFEASIBLE)).astype(
            jnp.int32
        ),
        sat=jnp.where(cur_ok, st.sat_last, use_best & st.best_sat),
        side=jnp.where(cur_ok, st.side_last, jnp.where(use_best, st.best_side, 0)).astype(jnp.int32),
        it=st.it,
        cap_hit=st.cap_hit,
    )
    dropped = ~cur_ok & ~use_best
    u_k = jnp.where(cur_ok, st.u_last, jnp.where(use_best, u_prev + st.best_terms.total(best_s), u_prev))
    P_next = jnp.where(dropped, P_in, P_k)
    enabled = jnp.where(dropped & (jnp.asarray(row_level) == k), False, enabled)
    return u_k, P_next, enabled, out
