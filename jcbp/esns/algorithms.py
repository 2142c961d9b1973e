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

When Alg. 4.3 is optimal per level
----------------------------------
Notation: level k ends admissible with saturation set S (rows of C_{1→k}) and scale s_k;
N = null(A_{1→k}) ∩ null(C_S), and P̂_k the H-orthogonal projector onto N (Alg. 4.3 line 9; H P̂_k
= P̂_kᵀ H). The QP of the level is (4.46) with s_1..s_k fixed.

**Proposition 1.** Let u_k be Alg. 4.3's answer at level k (admissible, every μ^sat of (4.47)/(4.49)
non-negative, the rows of [A_{1→k}; C_S] independent), and let no row outside S lie on its bound.
Then u_k solves (4.46) if and only if P̂_k u_{k-1} = 0. In particular it does when every row
saturated at a level above is in S (S_j ⊆ S for j < k; at k = 1 always, u_0 = 0); it need not
when a row saturated above is released at level k.

*Proof.* Every point that meets the level's equalities and S is w + z, z ∈ N, for one such point w.
The iterate is u_k = u_{k-1} + u_sat + u' + u'' + P̂_k u_{r,k} (4.27), where u_sat, u', u'' lie in
H⁻¹ range([A_{1→k}; C_S]ᵀ) (each is a weighted pseudo-inverse applied to a vector), the
H-orthogonal complement of N; so P̂_k(u_k − u_{k-1}) = P̂_k u_{r,k} and
P̂_k(u_k − u_{r,k}) = P̂_k u_{k-1}. The minimiser m of ½‖u − u_{r,k}‖²_H over that affine set is
the point with P̂_k(m − u_{r,k}) = 0; hence u_k = m + P̂_k u_{k-1}. (⇐) If P̂_k u_{k-1} = 0, u_k = m
and H(u_k − u_{r,k}) ⊥ N; then (4.47) gives multipliers with H(u_k − u_{r,k}) + A_{1→k}ᵀλ +
C_Sᵀμ^sat = 0, and μ^sat ≥ 0 with the rows outside S inactive is KKT (4.40) for the convex QP, so u_k
is its minimiser. (⇒) If v = −P̂_k u_{k-1} ≠ 0, moving along v keeps every equality and every row
of S; the rows outside S are strictly inside their bounds, so u_k + εv is feasible for small ε,
and the cost's derivative along v is (u_k − u_{r,k})ᵀHv = (m − u_{r,k})ᵀHv − ‖P̂_k u_{k-1}‖²_H =
−‖P̂_k u_{k-1}‖²_H < 0: u_k is not optimal. For the corollary: by induction, u_j − u_{j-1} ∈
H⁻¹ range([A_{1→j}; C_{S_j}]ᵀ) (u_{r,j} = 0 above the last active level), so u_{k-1} ∈
H⁻¹ range([A_{1→k-1}; C_{S_1 ∪ … ∪ S_{k-1}}]ᵀ), which is H-orthogonal to N when S_j ⊆ S. ∎

The thesis's argument (4.42) takes the first-order condition on N for granted ("admits always a
solution"); it holds for the increment u_k − u_{k-1}, which Alg. 4.1's u''' = P̂_k u_{r,k} pulls to
u_{r,k}, not for u_k. The correction (`esns.solve(..., per_level_qp=True)`) sets
u''' = P̂_k(u_{r,k} − u_{k-1}) at every level down to the last active one (below it there is no
row, and u is kept as Alg. 4.1 keeps it, so padding with empty levels changes nothing): then P̂_k(u_k − u_{r,k}) = 0 at every iterate, the (⇐) half holds
with no condition, and Opt's active-set iteration ends, where it ends admissible with μ^sat ≥ 0,
on the QP's answer. Fast's rank-one downdates (4.36) act on any u''' = P̂_k x, so Fast-Opt takes the
same correction. It is not the default: where Alg. 4.3 is optimal the answer is the same (the QP's
minimiser is unique), but the iterates, the iteration counts and, on scaled levels, the scale can
differ, and the thesis's case studies are reproduced with the algorithm as written.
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
    terms_from_bases,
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
    a saturated row. The state carries the inverse factors of Fast's bases (Qs = Gs C_s P_{k-1},
    Qt = Gt Â_k, each updated with its row), so (C_s P_{k-1})⁺ = Qsᵀ Gs and Â_k⁺ = Qtᵀ Gt and the
    multipliers cost two products, no factorisation; a removal rebuilds the bases of the rows left
    and their terms (4.31) from them (lax.cond: only then, except under vmap)."""
    ex = examine(lv, st)
    terms, Qs, Qt, ok, Gs, Gt = rank_one(
        lv, st.terms, st.Qs, st.Qt, ex.j, ex.d_j, ex.sigma[ex.j], ex.rho[ex.j], Gs=st.Gs
    )
    nxt, finish_ok, finish_scaled = saturate(st, ex, terms, ok, Qs=Qs, Qt=Qt, Gs=Gs, Gt=Gt)

    grad = ex.u_k - lv.urk
    proj = grad - lv.Tk.T @ (st.Gt.T @ (st.Qt @ grad))  # (I − Â⁺A)ᵀ (u − u_r)
    j_rm, beyond = wrong_signed(lv, st, -(st.Gs.T @ (st.Qs @ proj)))
    drop = finish_ok & jnp.any(st.sat) & beyond  # at an admissible point only
    sat_rm = st.sat.at[j_rm].set(False)

    def rebuilt():
        Qs_r, Gs_r, Qt_r, Gt_r = bases(lv, sat_rm, inverses=True)
        return terms_from_bases(lv, Qs_r, Gs_r, Qt_r, Gt_r, sat_rm, st.sat_d), Qs_r, Qt_r, Gs_r, Gt_r

    kept = (nxt.terms, nxt.Qs, nxt.Qt, nxt.Gs, nxt.Gt)
    rm_terms, Qs_rm, Qt_rm, Gs_rm, Gt_rm = jax.lax.cond(drop, rebuilt, lambda: kept)
    nxt = remove(nxt, st, drop, j_rm, rm_terms, Qs=Qs_rm, Qt=Qt_rm, Gs=Gs_rm, Gt=Gt_rm)
    return advance(lv, st, ex, nxt, finish_ok & ~drop, finish_scaled)


ALGORITHMS = {
    "basic": Algorithm(basic_step, whitened=False, carries="", removes=False),
    "fast": Algorithm(fast_step, whitened=True, carries="bases", removes=False),
    "opt": Algorithm(opt_step, whitened=False, carries="pinvs", removes=True),
    "fast_opt": Algorithm(fast_opt_step, whitened=True, carries="bases_inv", removes=True),
}
