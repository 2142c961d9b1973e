"""The four eSNS methods, one step function each over the shared level state (`esns.level`).

A step is one pass of the saturation loop (`repeat … until limits violated = FALSE`) at level k:
it reads the iterate of `_LevelState`, and returns the next state. What every method shares —
Alg. 4.2's scale and the most critical row (`examine`), committing a saturation (`saturate`), the
multiplier test (`wrong_signed`), the bookkeeping of the best scaled solution and of the cap
(`advance`), the terms (4.28)-(4.31) and the Gram-Schmidt factors — is in `esns.level`, so each
function below is its algorithm's own lines only. `ALGORITHMS` maps `esns.solve`'s method names
to them.

* `basic_step`: Alg. 4.1 (thesis p. 4.3.4), the terms recomputed for each new saturation set.
* `fast_step`: Fast-eSNS (4.34)-(4.37): the same iteration, a saturation as a rank-one update in
  the whitened space v = Lᵀu.
* `opt_step`: Opt-eSNS, Alg. 4.2/4.3: Alg. 4.1's iteration and, at an admissible point, the
  multipliers (4.47) and the removal of the most wrong-signed saturated row (4.49).
* `fast_opt_step`: Fast-Opt (4.3.6's open combination): Fast's iteration and Opt's check.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .level import (
    Algorithm,
    _Level,
    _LevelState,
    advance,
    bases,
    examine,
    rank_one,
    remove,
    saturate,
    terms_from_scratch,
    wrong_signed,
)


def basic_step(lv: _Level, st: _LevelState) -> _LevelState:
    """Basic eSNS, one iteration of Alg. 4.1 (lines 6-31) with Alg. 4.2.

    u_k = u_{k-1} + u_sat + u' + u'' + u''' (4.27); if a row of (4.28) is violated, Alg. 4.2 gives
    the scale and the most critical row j; j joins the saturation set and the terms (4.31) are
    formed again for the new set (lines 17-25) where the rank test rank(A_k P̂_{k-1}) holds
    (line 19); otherwise the level ends on the best scaled solution (line 27)."""
    ex = examine(lv, st)
    sat = st.sat.at[ex.j].set(True)
    terms, ok, _, _ = terms_from_scratch(lv, sat, st.sat_d.at[ex.j].set(ex.d_j))
    nxt, finish_ok, finish_scaled = saturate(st, ex, terms, ok)
    return advance(lv, st, ex, nxt, finish_ok, finish_scaled)


def fast_step(lv: _Level, st: _LevelState) -> _LevelState:
    """Fast-eSNS, one iteration: Alg. 4.1's, the saturation of row j as the rank-one update
    (4.34)-(4.37) of the terms (`level.rank_one`, whitened: χ = P̂c/‖P̂c‖²) and of the
    Gram-Schmidt bases Qs, Qt the state carries, instead of forming (4.31) again."""
    ex = examine(lv, st)
    terms, Qs, Qt, ok = rank_one(lv, st.terms, st.Qs, st.Qt, ex.j, ex.d_j, ex.sigma[ex.j], ex.rho[ex.j])
    nxt, finish_ok, finish_scaled = saturate(st, ex, terms, ok, Qs=Qs, Qt=Qt)
    return advance(lv, st, ex, nxt, finish_ok, finish_scaled)


def opt_step(lv: _Level, st: _LevelState) -> _LevelState:
    """Opt-eSNS, one iteration of Alg. 4.3 (lines 15-25): Alg. 4.1's iteration (line 16), the
    pseudo-inverses Â_k^{†H} and Ĉ_k^{†H} of the new set carried; at an admissible point the
    multipliers μ̃ = −(H (I − Â_k^{†H} A_k) Ĉ_k^{†H})ᵀ (u_k − u_{r,k}) (4.47, line 17) and the
    sign test (4.49, lines 18-20). Where a multiplier has the wrong sign, the one most wrong
    leaves the set (line 21; Alg. 4.3 removes every wrong-signed row at once, which can cycle)
    and the loop goes on (line 22)."""
    sp = lv.sp
    ex = examine(lv, st)
    sat = st.sat.at[ex.j].set(True)
    terms, ok, Ahp, Csp = terms_from_scratch(lv, sat, st.sat_d.at[ex.j].set(ex.d_j))
    nxt, finish_ok, finish_scaled = saturate(st, ex, terms, ok, Ahp=Ahp, Csp=Csp)

    grad = sp.H @ (ex.u_k - lv.urk)
    proj = grad - lv.Tk.T @ (st.Ahp.T @ grad)  # (I − Â†A)ᵀ H (u − u_r)
    j_rm, beyond = wrong_signed(lv, st, -(st.Csp.T @ proj))
    rm_terms, _, Ahp_rm, Csp_rm = terms_from_scratch(lv, st.sat.at[j_rm].set(False), st.sat_d)
    drop = finish_ok & beyond  # at an admissible point only
    nxt = remove(nxt, st, drop, j_rm, rm_terms, Ahp=Ahp_rm, Csp=Csp_rm)
    return advance(lv, st, ex, nxt, finish_ok & ~drop, finish_scaled)


def fast_opt_step(lv: _Level, st: _LevelState) -> _LevelState:
    """Fast-Opt, one iteration: Fast-eSNS's (rank-one additions, whitened, where H = I so (4.47) is
    Opt's with plain pseudo-inverses) and Opt-eSNS's check (4.47)/(4.49) at an admissible point with
    a saturated row. The pseudo-inverses the check needs are formed only there (lax.cond), and a
    removal forms the terms (4.31) and the CGS2 bases of the rows left from scratch."""
    sp = lv.sp
    ex = examine(lv, st)
    terms, Qs, Qt, ok = rank_one(lv, st.terms, st.Qs, st.Qt, ex.j, ex.d_j, ex.sigma[ex.j], ex.rho[ex.j])
    nxt, finish_ok, finish_scaled = saturate(st, ex, terms, ok, Qs=Qs, Qt=Qt)

    check = finish_ok & jnp.any(st.sat)  # at an admissible point with a saturated row

    def multipliers():
        _, _, Ahp, Csp = terms_from_scratch(lv, st.sat, st.sat_d)
        grad = ex.u_k - lv.urk
        return -(Csp.T @ (grad - lv.Tk.T @ (Ahp.T @ grad)))

    mu_t = jax.lax.cond(check, multipliers, lambda: jnp.zeros((sp.L,), sp.dtype))
    j_rm, beyond = wrong_signed(lv, st, mu_t)
    drop = check & beyond
    sat_rm = st.sat.at[j_rm].set(False)

    def rebuilt():
        return (terms_from_scratch(lv, sat_rm, st.sat_d)[0], *bases(lv, sat_rm))

    rm_terms, Qs_rm, Qt_rm = jax.lax.cond(drop, rebuilt, lambda: (nxt.terms, nxt.Qs, nxt.Qt))
    nxt = remove(nxt, st, drop, j_rm, rm_terms, Qs=Qs_rm, Qt=Qt_rm)
    return advance(lv, st, ex, nxt, finish_ok & ~drop, finish_scaled)


ALGORITHMS = {
    "basic": Algorithm(basic_step, whitened=False, carries="", removes=False),
    "fast": Algorithm(fast_step, whitened=True, carries="bases", removes=False),
    "opt": Algorithm(opt_step, whitened=False, carries="pinvs", removes=True),
    "fast_opt": Algorithm(fast_opt_step, whitened=True, carries="bases", removes=True),
}
