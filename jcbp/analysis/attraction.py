"""A certificate of the region of attraction of the discrete CLIK map (thesis law (4.58), Euler (4.59)
and RK4 (4.60)) for a constant pose goal, by interval branch-and-bound over boxes of joint space.

The map. With a constant goal (v_d = 0) one sample of `clik.Clik` is q⁺ = F(q) = q + Δ(q),
Δ = T Σ_i w_i r_i, r_i = g(q_i), q_i = q + c_i T r_{i−1} (Euler: one stage; RK4: (4.60)), with the
velocity g(q) = −γ J^#(q) e(q), J the PoC's geometric Jacobian [v; ω], J^# = Jᵀ(J Jᵀ)⁻¹ and
e = f(q) = [p − p_d; −e_o] (`kin.pose_error`). It depends on γ and T through a = γT only.

Two facts of the pose task make a ratio form possible without dividing by an interval that contains
0. (i) J_c = ∂e/∂q = Λ(q) J with Λ = diag(I₃, L_o(q)): the angular rows of J_c are −De_o(p_o)·½(0, ω)⊗p_o,
linear in ω = J_ω q̇, so L_o(q) = −G·½ M(p_o) with G (3×4, orthonormal rows: p_o,d unit) and M (4×3,
orthonormal columns: p_o unit); hence ‖L_o‖ ≤ ½, J_c J^# = Λ, and σ_min(J) ≥ σ_min(J_c)/‖Λ‖ = σ_min(J_c),
so ‖J^#‖ ≤ η := σ*^{−1/2} with σ* a lower bound of λ_min(J_c J_cᵀ) (`rigorous.RigorousCertifier.cell_parts`:
the larger of its vertex and Weyl bounds). (ii) Taylor with the Lagrange remainder, ‖e(q + u) − e(q) − J_c(q) u‖ ≤ ½ K ‖u‖² and
‖J_c(q + u) − J_c(q)‖₂ ≤ K ‖u‖ with K = √m μ (μ ≥ max_i ‖∇²e_i‖₂ on the segment: ‖D²e[u, v]‖ ≤
(Σ_i (uᵀH_i v)²)^{1/2}, and ‖DJ_c[u]‖₂ ≤ ‖DJ_c[u]‖_F = (Σ_i ‖H_i u‖²)^{1/2}).

The stage recursion (`_cell_bounds`). For q in a cell B, s = ‖e(q)‖, and every stage point inside
the inflated cell B̃ = B ⊕ [−h̃, h̃] (checked): e(q_i) = P_i e(q) + ρ_i with ‖ρ_i‖ ≤ k_i s² and
n_i = ‖e(q_i)‖ ≤ β_i s, β_i = ‖P_i‖ + k_i s̄ (s̄ ≥ s on the cell). With L_i = Λ(q_i) ∈ Λ(B̃) and
E_i = (J_c(q) − J_c(q_i)) J^#(q_i) (‖E_i‖ ≤ K η ‖q − q_i‖ ≤ K η² c_i a β_{i−1} s):
J_c(q) r_i = −γ (L_i + E_i) e(q_i), so
    P_1 = I, k_1 = 0;  P_i = I − c_i a L_{i−1} P_{i−1},
    k_i = c_i a (k_{i−1} + K η² c_{i−1} a β_{i−2} β_{i−1}) + ½ K c_i² a² η² β_{i−1}²,
    e(F(q)) = P_F e + ρ_F, P_F = I − a Σ_i w_i L_i P_i,
    k_F = a Σ_i w_i (k_i + K η² c_i a β_{i−1} β_i) + ½ K a² η² (Σ_i w_i β_i)²,
and ‖e(F(q))‖ ≤ ρ_B s with ρ_B = ‖P_F‖ + k_F s̄, ‖F(q) − q‖ ≤ τ_B s with τ_B = a η Σ_i w_i β_i (‖L‖ ≤ 1).
P_i and P_F are evaluated as interval matrices (position block: the scalar polynomial; orientation
block: 3×3 interval matrices with every L_i the enclosure of L_o over B̃), their 2-norms by a
verified eigenvalue bound of PᵀP (`rigorous.eig_bounds`). The stage displacements c_i a η β_{i−1} s̄
and τ_B s̄ are checked ≤ h̃, so every q_i and F(q) lie in B̃ where σ*, μ, L_o were enclosed. Everything
that enters ρ_B, τ_B is an outward-rounded enclosure (`interval`); floats only choose h̃ and splits.

The invariant set — the heart of the proof. The iiwa7 has 7 joints and 6 task rows: {e = 0} is a curve
(the self-motion manifold) that leaves every box, so no sublevel set {‖e‖ ≤ c} ∩ B⁺ is forward invariant
by a boundary argument (min ‖e‖ on ∂B⁺ is 0). Instead the certificate bounds the distance travelled.
Let B⁺ be a box, c > 0 a level, and suppose every cell of a partition of B⁺ that meets {‖e‖ ≤ c} is
certified with ρ_B ≤ ρ < 1 and τ_B ≤ τ (cells with inf ‖e‖ > c are excluded, rigorously). With
κ = τ/(1 − ρ) and d(q) = min_j min(q_j − lo_j, hi_j − q_j) (the ∞-distance to ∂B⁺), the set

    S = {q ∈ B⁺ : ‖e(q)‖ ≤ c and κ ‖e(q)‖ ≤ d(q)}

is forward invariant and ‖e‖ decreases strictly on it: for q ∈ S with s = ‖e(q)‖ > 0, q lies in a
certified cell, so ‖e(F(q))‖ ≤ ρ s < s ≤ c, and d(F(q)) ≥ d(q) − ‖F(q) − q‖_∞ ≥ κ s − τ s = κ ρ s
≥ κ ‖e(F(q))‖ ≥ 0 (d is 1-Lipschitz in the ∞-norm, ‖·‖_∞ ≤ ‖·‖₂, and κ − τ = κρ), so F(q) ∈ B⁺ and
F(q) ∈ S; s = 0 is a fixed point. By induction every run from S stays in S with ‖e_k‖ ≤ ρᵏ ‖e_0‖ and
Σ_k ‖q_{k+1} − q_k‖ ≤ κ ‖e_0‖: q_k converges to a point of {e = 0} inside B⁺. The proof uses nothing
about the runs beyond the cell bounds (unlike Theorem 1, which assumes the iterates stay in Q).
Membership of a point in S is decided rigorously (`RegionCertificate.contains`: the enclosure of
‖e(q)‖ at the point); the largest cube q_g ± r inside S is `RegionCertificate.half_width`.

Not covered: the model is the float model taken as exact (as in `interval`); a moving goal (v_d ≠ 0).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np

from . import interval as iv
from .clik import INTEGRATORS, TABLEAU, PoseTarget, amplification
from .rigorous import RigorousCertifier, eig_bounds

CERTIFIED, EXCLUDED, OPEN = 0, 1, 2  # a cell's state after one evaluation


@dataclass
class RegionCertificate:
    """What `certify_region` proves (module docstring): for the map of `integrator` at γT = gamma_T,
    every run from S = {q ∈ box: ‖e(q)‖ ≤ level, κ ‖e(q)‖ ≤ d(q, ∂box)} stays in S and converges,
    ‖e_k‖ ≤ ρᵏ ‖e_0‖ — when `certified` is True. box_lo, box_hi (n,) [rad]; rho, tau, kappa upper
    bounds (rounded up); cells: evaluated; leaves: (certified, excluded, open) at the end; seconds."""

    integrator: str
    gamma_T: float
    level: float
    box_lo: np.ndarray
    box_hi: np.ndarray
    certified: bool
    rho: float
    tau: float
    kappa: float
    cells: int
    leaves: tuple
    seconds: float
    _owner: object = field(default=None, repr=False)

    def norm_e(self, q) -> iv.Interval:
        """Enclosure of ‖e(q)‖ at points q (N, n)."""
        return self._owner.norm_e(np.atleast_2d(q))

    def contains(self, q) -> np.ndarray:
        """True where the point q (N, n) is proved to lie in S (False: not proved, or outside)."""
        if not self.certified:
            return np.zeros(np.atleast_2d(q).shape[0], bool)
        q = np.atleast_2d(np.asarray(q, float))
        s = self.norm_e(q).hi
        dlo = np.nextafter(np.minimum(q - self.box_lo, self.box_hi - q), -np.inf).min(-1)  # d(q), rounded down
        inside = np.all((q >= self.box_lo) & (q <= self.box_hi), -1)
        ks = (iv.Interval.point(s) * self.kappa).hi
        return inside & (s <= self.level) & (ks <= dlo)

    def half_width(self, centre, tries: int = 12) -> float:
        """The largest r (bisection, `tries` steps) for which the cube centre ± r is proved inside S:
        sup ‖e‖ over it ≤ ‖e(centre)‖ + δ √n r (δ ≥ sup ‖J_c‖ on the cube, rigorous) and that ≤
        min(level, (min_j dist_j − r)/κ), dist_j the distance of centre to the box's faces."""
        if not self.certified:
            return 0.0
        centre = np.asarray(centre, float)
        o = self._owner
        dist = np.nextafter(np.minimum(centre - self.box_lo, self.box_hi - centre), -np.inf).min()
        if dist <= 0:
            return 0.0
        e0 = o.norm_e(centre[None]).hi[0]
        _, po = o._jets0(centre[None])
        margin = (po * iv.Interval.point(np.broadcast_to(o.qd, po.shape))).sum(-1).lo[0]
        lo, hi = 0.0, float(dist)
        for _ in range(tries):
            r = 0.5 * (lo + hi)
            if margin <= 0.5 * o.n * r * (1 + 1e-12):  # e_o smooth on the cube (p_o on p_o,d's hemisphere)
                hi = r
                continue
            _, bnd = o.rc._cells(centre[None], np.full((1, o.n), r))
            sup = (iv.Interval.point(np.array([bnd[0, 1]])) * (np.sqrt(o.n) * (1 + 1e-15)) * r + e0).hi[0]
            room = (iv.Interval.point(np.array([dist])) - r).lo[0]
            ok = sup <= self.level and (iv.Interval.point(np.array([sup])) * self.kappa).hi[0] <= room
            lo, hi = (r, hi) if ok else (lo, r)
        return lo

    def as_dict(self) -> dict:
        return {
            k: (getattr(self, k).tolist() if isinstance(getattr(self, k), np.ndarray) else getattr(self, k))
            for k in ("integrator", "gamma_T", "level", "box_lo", "box_hi", "certified", "rho", "tau", "kappa",
                      "cells", "leaves", "seconds")
        }  # fmt: skip


class _Region:
    """The per-cell bounds of the module docstring for one pose target (wraps `RigorousCertifier`)."""

    def __init__(self, system, target: PoseTarget, chunk: int = 16):
        self.rc = RigorousCertifier(system, target, chunk=chunk)
        self.n = self.rc.n
        self.m = 6
        self.qd = self.rc._quat_d
        self.pd = self.rc._pos_d

    def _jets0(self, c):
        (f,), po, _ = iv.pose_jets(self.rc.robot, self.rc.frame, self.qd, c, pos_d=self.pd, order=0)
        return f, po

    def norm_e(self, c):
        f, _ = self._jets0(np.atleast_2d(c))
        return f.sqr().sum(-1).sqrt()

    def L_o(self, po: iv.Interval) -> iv.Interval:
        """L_o (N, 3, 3) over quaternion enclosures po (N, 4): column k = −e_o(½ (0, e_k) ⊗ p_o)."""
        N = po.shape[0]
        qd = iv.Interval.point(np.broadcast_to(self.qd, (N, 4)))
        eta_d, eps_d = qd[:, :1], iv.stack([qd[:, 1], qd[:, 2], qd[:, 3]], -1)
        cols = []
        for k in range(3):
            ek = np.zeros((N, 4))
            ek[:, k + 1] = 0.5
            x = iv.qmul(iv.Interval.point(ek), po)
            eta, eps = x[:, :1], iv.stack([x[:, 1], x[:, 2], x[:, 3]], -1)
            e_o = eta * eps_d - eta_d * eps - iv.cross(eps_d, eps)
            cols.append(-e_o)
        return iv.stack(cols, -1)

    def cell_bounds(self, C, Hw, a, integrator, level, infl):
        """Per cell (c ± h, inflation h̃ (N,)): (state, s_lo, s_hi, ρ_B, τ_B, needed inflation)."""
        C = np.asarray(C, float)
        # a cell is c ± h; widened by a relative 1e-10 so that the float centres and half-widths of a
        # split still cover their parent (the gaps are an ulp of |c| ≲ 4e-16 rad)
        Hw = np.asarray(Hw, float) * (1 + 1e-10) + 1e-14
        N, n = C.shape
        Hp = np.nextafter(Hw + infl[:, None], np.inf)
        parts = self.rc.cell_parts(C, Hp)
        sigma = np.maximum(parts["sigma"], parts["sigma_weyl"])  # both rigorous lower bounds of λ_min(J_c J_cᵀ)
        delta, mu = parts["delta"], parts["mu"]
        f, po = self._jets0(C)
        P = iv.Interval.point
        en = f.sqr().sum(-1).sqrt()
        hn = P(Hw).sqr().sum(-1).sqrt()
        spread = hn * delta
        s_lo = (en - spread).lo
        s_hi = np.minimum((en + spread).hi, level)
        # the quaternion stays on p_o,d's hemisphere over B̃ (‖∂p_o/∂q_j‖ = ½): e_o smooth there
        h1 = (P(Hp).sum(-1) * 0.5).hi
        dot = (po * P(np.broadcast_to(self.qd, po.shape))).sum(-1).lo
        quat_ok = dot > h1 * (1 + 1e-12)
        good = (sigma > 0) & quat_ok
        sig = np.where(good, sigma, 1.0)
        eta2 = P(1.0) / P(sig)
        eta = eta2.sqrt()
        K = P(np.sqrt(6.0) * (1 + 1e-15)) * P(mu)  # √m μ, √6 rounded up
        Po = po + iv.Interval(-h1[:, None], h1[:, None])
        Lo = self.L_o(Po)
        aI = P(np.full(N, a))
        cs, ws = TABLEAU[integrator]
        ws = [P(float(Fraction(w).limit_denominator(100).numerator)) / P(float(Fraction(w).limit_denominator(100).denominator))
              for w in ws]  # the exact weights 1/6, 1/3 enclosed (the floats are not) # fmt: skip
        I3 = P(np.broadcast_to(np.eye(3), (N, 3, 3)))
        sI = P(np.full(N, s_hi))

        def norm(p, Pm):  # ‖diag(p I₃, Pm)‖₂ upper bound
            top = eig_bounds(iv.matmul(Pm.swap(), Pm), "max")
            return np.maximum(p.mag(), P(np.maximum(top, 0.0)).sqrt().hi)

        pp, Pm, k, beta = [], [], [], []
        need = np.zeros(N)
        for i, ci in enumerate(cs):
            if i == 0:
                p_i, P_i, k_i = P(np.ones(N)), I3, P(np.zeros(N))
            else:
                c_prev = cs[i - 1]
                b_prev2 = beta[i - 2] if i >= 2 else P(np.ones(N))
                p_i = 1.0 - aI * ci * pp[i - 1]
                P_i = I3 - iv.matmul(Lo, Pm[i - 1]) * (aI * ci).expand(-1).expand(-1)
                k_i = aI * ci * (k[i - 1] + K * eta2 * aI * c_prev * b_prev2 * beta[i - 1])
                k_i = k_i + K * eta2 * (aI * ci).sqr() * beta[i - 1].sqr() * 0.5
                need = np.maximum(need, (aI * ci * eta * beta[i - 1] * sI).hi)
            b_i = P(norm(p_i, P_i)) + k_i * sI
            pp.append(p_i)
            Pm.append(P_i)
            k.append(k_i)
            beta.append(iv.Interval(b_i.hi))
        pF, PF, kF, wb = P(np.ones(N)), I3, P(np.zeros(N)), P(np.zeros(N))
        for i, (ci, wi) in enumerate(zip(cs, ws)):
            b_prev = beta[i - 1] if i >= 1 else P(np.ones(N))
            pF = pF - aI * wi * pp[i]
            PF = PF - iv.matmul(Lo, Pm[i]) * (aI * wi).expand(-1).expand(-1)
            kF = kF + aI * wi * (k[i] + K * eta2 * aI * ci * b_prev * beta[i])
            wb = wb + beta[i] * wi
        kF = kF + K * eta2 * (aI * wb).sqr() * 0.5
        rho = P(norm(pF, PF)) + kF * sI
        tau = aI * eta * wb
        need = np.maximum(need, (tau * sI).hi)
        ok_disp = need <= infl
        state = np.full(N, OPEN)
        state[good & ok_disp] = CERTIFIED  # provisionally: the caller compares ρ_B with its target
        state[s_lo > level] = EXCLUDED
        return state, s_lo, s_hi, rho.hi, tau.hi, need


def certify_region(
    system,
    target: PoseTarget,
    *,
    integrator: str,
    gamma_T: float,
    centre,
    radius,
    level: float,
    rho_max: float | None = None,
    kappa_max: float = np.inf,
    max_cells: int = 4000,
    h_split: float = 0.02,
    chunk: int = 16,
    progress: bool = False,
    _region: _Region | None = None,
) -> RegionCertificate:
    """Prove the invariant set S of the module docstring for the box centre ± radius (n,) [rad] and
    the level c = level [units of e] by branch-and-bound; see `RegionCertificate`.

    A cell is certified when its bounds (module docstring) give ρ_B ≤ rho_max (default: halfway
    between the linear rate max(|a(γT)|, |a(γT/2)|) of `clik.amplification` and 1) and τ_B/(1 − ρ_B) ≤
    kappa_max (a split rule only: κ itself is computed from the worst ρ_B, τ_B), with all stage points
    inside its inflation; it is dropped when inf ‖e‖ > level on it; otherwise it is halved
    along its widest side. The box starts as cells of half-width ≤ h_split. At most max_cells
    evaluations; if open cells remain, certified is False (nothing is claimed). progress: tqdm bar."""
    if integrator not in INTEGRATORS:
        raise ValueError(f"integrator must be one of {INTEGRATORS}, got {integrator!r}")
    if not (0 < gamma_T and level > 0):
        raise ValueError(f"need γT > 0 and level > 0, got {gamma_T}, {level}")
    reg = _region or _Region(system, target, chunk=chunk)
    n = reg.n
    centre = np.asarray(centre, float)
    radius = np.broadcast_to(np.asarray(radius, float), (n,)).copy()
    if np.any(radius <= 0):
        raise ValueError("radius must be > 0 in every joint")
    lin = max(abs(float(amplification(integrator, gamma_T))), abs(float(amplification(integrator, gamma_T / 2))))
    if lin >= 1:
        raise ValueError(f"γT = {gamma_T} is outside the linear stability range of {integrator}")
    rmax = 0.5 * (1 + lin) if rho_max is None else float(rho_max)
    lo, hi = centre - radius, centre + radius
    splits = np.maximum(1, np.ceil(radius / h_split).astype(int))
    h0 = radius / splits
    grid = np.meshgrid(*[lo[j] + h0[j] * (2 * np.arange(splits[j]) + 1) for j in range(n)], indexing="ij")
    C = np.stack([g.ravel() for g in grid], -1)
    Hw = np.broadcast_to(h0, C.shape).copy()
    t0 = time.perf_counter()
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=max_cells, desc=f"{integrator} γT={gamma_T:g}", unit="cell")
    cells, rho, tau = 0, 0.0, 0.0
    n_cert = n_excl = 0
    infl_scale = 1.5
    try:
        while len(C) and cells < max_cells:
            take = min(len(C), max(chunk, 1), max_cells - cells)
            c, h, C, Hw = C[:take], Hw[:take], C[take:], Hw[take:]
            # float guide for the inflation: a η β s̄ with η from the centre's J_c, β ≈ 1
            sc = reg.norm_e(c).hi + np.sqrt((h**2).sum(-1)) * 2.0
            infl = np.minimum(infl_scale * gamma_T * np.minimum(sc, level) / np.sqrt(0.02) + 1e-6, 0.5)
            st, s_lo, s_hi, r, t, need = reg.cell_bounds(c, h, gamma_T, integrator, level, infl)
            again = (st == OPEN) & (need > infl) & (need < 0.5)
            if again.any():  # retry with the inflation the bounds asked for
                st2, _, _, r2, t2, need2 = reg.cell_bounds(c[again], h[again], gamma_T, integrator, level,
                                                          need[again] * 1.05)  # fmt: skip
                st[again], r[again], t[again] = st2, r2, t2
            cells += take
            if bar is not None:
                bar.update(take)
            with np.errstate(divide="ignore"):
                done = (st == CERTIFIED) & (r <= rmax) & (t / np.maximum(1 - r, 0) <= kappa_max)
            n_cert += int(done.sum())
            n_excl += int((st == EXCLUDED).sum())
            if done.any():
                rho, tau = max(rho, float(r[done].max())), max(tau, float(t[done].max()))
            split = ~done & (st != EXCLUDED)
            if split.any():
                cs, hs = c[split], h[split].copy()
                j = np.argmax(hs, -1)
                hs[np.arange(len(hs)), j] *= 0.5
                off = np.zeros_like(hs)
                off[np.arange(len(hs)), j] = hs[np.arange(len(hs)), j]
                C = np.concatenate([C, cs - off, cs + off])
                Hw = np.concatenate([Hw, hs, hs])
    finally:
        if bar is not None:
            bar.close()
    ok = len(C) == 0 and n_cert > 0 and rho < 1
    P = iv.Interval.point
    kappa = float((P(np.array([tau])) / (P(1.0) - rho)).hi[0]) if ok else float("inf")
    return RegionCertificate(
        integrator=integrator,
        gamma_T=float(gamma_T),
        level=float(level),
        box_lo=lo,
        box_hi=hi,
        certified=bool(ok),
        rho=rho,
        tau=tau,
        kappa=kappa,
        cells=cells,
        leaves=(n_cert, n_excl, len(C)),
        seconds=time.perf_counter() - t0,
        _owner=reg,
    )


# the iiwa7 pose study: certified vs Theorem-1 vs simulated sets in a 2-D slice ---------------------------------
SLICE = (1, 3)  # joints q2, q4 (0-based 1, 3) varied, the others at the goal
GAMMA_T = (0.1, 0.5, 0.9)
R_PLUS = 0.02  # [rad] the certified box q* ± R_PLUS
T_SIM = 0.01  # [s] the rollouts' T (the map depends on γT only)


def guess_level(integrator, gamma_T, radius, eta0):
    """(level, split rule for κ) for which S's two conditions bind together (float guide only): with
    the float estimate κ₀ = γT η₀ / (1 − linear rate), η₀ = ‖J_c^#‖ at the goal, cells are split until
    their own κ_B ≤ 2 κ₀, and c = R/(2 κ₀) (a cube q* ± r inside S needs κ sup ‖e‖ ≤ R − r)."""
    lin = max(abs(float(amplification(integrator, gamma_T))), abs(float(amplification(integrator, gamma_T / 2))))
    k0 = gamma_T * eta0 / (1 - lin)
    return float(radius / (2 * k0)), 2 * k0


def slice_grid(centre, half, points, joints=SLICE):
    """Configurations (points², n) on the square centre ± half in `joints`, the others at centre, and
    the two axes (points,) each."""
    centre = np.asarray(centre, float)
    ax = [centre[j] + np.linspace(-half, half, points) for j in joints]
    A, B = np.meshgrid(*ax, indexing="ij")
    Q = np.broadcast_to(centre, A.shape + centre.shape).copy()
    Q[..., joints[0]], Q[..., joints[1]] = A, B
    return Q.reshape(-1, centre.size), ax


def study(
    *,
    integrators=("euler", "rk4"),
    gamma_T=GAMMA_T,
    radius: float = R_PLUS,
    max_cells: int = 3000,
    cert_points: int = 161,
    fine_half: float | None = None,
    sim_half: float = 1.5,
    sim_points: int = 41,
    steps: int = 500,
    tol: float = 1e-6,
    check_points: int = 64,
    theorem1_constants=None,
    theorem1_cells: int = 64,
    progress: bool = False,
) -> dict:
    """Issue 33 item 2 on the iiwa7 case-1 pose goal (`studies.case1_task`, goal configuration q*):
    per (integrator, γT) the certificate of `certify_region` on q* ± radius at `guess_level` (halved
    once if not certified), its 7-D half-width, and in the slice of `SLICE` (others at q*):

    - certified: rigorous membership of the points of a cert_points² grid over q* ± fine_half (default
      radius), area [rad²] (points × grid cell: S is a thin band along the slice's soft direction, so
      the grid must be fine across it), and whether check_points of them (evenly spread over S's
      points) converge when rolled out;
    - theorem1: the points of a cert_points² grid over q* ± radius inside Q = q* ± studies.R_T1 that
      (4.69) ∪ (4.70) admits with
      certified constants over Q (`rigorous`; J_c law and Euler, T = studies.T_T1 — Theorem 1's own setting);
    - simulated: `Clik` (thesis law) rollouts from a sim_points² grid over q* ± sim_half, `steps` samples
      at T_SIM, converged = ‖e‖ < tol (studies.TOL) — area [rad²] and the certified / simulated ratio."""
    import jax.numpy as jnp

    from . import studies, theorem1
    from .clik import Clik, iterations_to_converge

    system, target = studies.system(), studies.case1_task()
    qs = studies.q_star()
    reg = _Region(system, target)
    J0 = reg.rc.jets(qs[None])[1]
    eta0 = 1.0 / np.sqrt(np.linalg.eigvalsh(J0.mid[0] @ J0.mid[0].T)[0])
    Qc, axc = slice_grid(qs, radius, cert_points)
    dA_c = (axc[0][1] - axc[0][0]) * (axc[1][1] - axc[1][0])
    Qf, axf = slice_grid(qs, radius if fine_half is None else fine_half, cert_points)
    dA_f = (axf[0][1] - axf[0][0]) * (axf[1][1] - axf[1][0])
    norm_f = reg.norm_e(Qf)
    Qs, axs = slice_grid(qs, sim_half, sim_points)
    dA_s = (axs[0][1] - axs[0][0]) * (axs[1][1] - axs[1][0])
    norm_c = reg.norm_e(Qc)
    if theorem1_constants is None:
        region1 = theorem1.Region.around(qs, studies.R_T1)
        theorem1_constants = (
            studies.rigorous_certifier().constants(region1, tol=0.02, max_cells=theorem1_cells).constants
        )
    in_Q = np.all(np.abs(Qc - qs) <= studies.R_T1, -1)
    rows = []
    for integ in integrators:
        clik = Clik(system, target, integrator=integ)
        for a in gamma_T:
            lev, kap = guess_level(integ, a, radius, eta0)
            for _ in range(2):
                cert = certify_region(system, target, integrator=integ, gamma_T=a, centre=qs, radius=radius, level=lev,
                                      kappa_max=kap, max_cells=max_cells, h_split=radius, progress=progress,
                                      _region=reg)  # fmt: skip
                if cert.certified:
                    break
                lev *= 0.5
            inside = cert.contains(Qf)
            sim = clik.batch(jnp.asarray(Qs), a / T_SIM, T_SIM, steps=steps)
            conv_s = iterations_to_converge(np.asarray(sim.e_norm), tol) >= 0
            idx = np.flatnonzero(inside)
            idx = (
                idx[np.unique(np.linspace(0, len(idx) - 1, min(check_points, len(idx))).astype(int))]
                if len(idx)
                else idx
            )
            n_conv = 0
            if len(idx):
                rc_ = clik.batch(jnp.asarray(Qf[idx]), a / T_SIM, T_SIM, steps=steps)
                n_conv = int((iterations_to_converge(np.asarray(rc_.e_norm), tol) >= 0).sum())
            adm = theorem1.admissible(a / studies.T_T1, norm_c.hi, studies.T_T1, theorem1_constants)["any"] & in_Q
            area_c, area_s = float(inside.sum() * dA_f), float(conv_s.sum() * dA_s)
            rows.append(
                dict(
                    integrator=integ,
                    gamma_T=a,
                    certificate=cert.as_dict(),
                    half_width=cert.half_width(qs),
                    certified_area=area_c,
                    certified_points=int(inside.sum()),
                    certified_points_checked=int(len(idx)),
                    certified_points_converged=n_conv,
                    max_certified_e=float(norm_f.hi[inside].max()) if inside.any() else 0.0,
                    theorem1_area=float(adm.sum() * dA_c),
                    theorem1_points=int(adm.sum()),
                    max_theorem1_e=float(norm_c.hi[adm].max()) if adm.any() else 0.0,
                    simulated_area=area_s,
                    simulated_fraction_of_grid=float(conv_s.mean()),
                    certified_over_simulated=area_c / area_s if area_s > 0 else 0.0,
                    _inside=inside,
                    _theorem1=adm,
                    _converged=conv_s.reshape(sim_points, sim_points),
                )
            )
    return dict(
        q_star=qs,
        slice=list(SLICE),
        radius=radius,
        sim_half=sim_half,
        steps=steps,
        tol=tol,
        T=T_SIM,
        goal_half_width=0.2,
        theorem1_constants=dict(
            sigma_star=theorem1_constants.sigma_star,
            delta_prime=theorem1_constants.delta_prime,
            nu=theorem1_constants.nu,
            T=studies.T_T1,
            region=studies.R_T1,
        ),  # fmt: skip
        rows=rows,
        _axes=dict(cert=[a.tolist() for a in axc], fine=[a.tolist() for a in axf], sim=[a.tolist() for a in axs]),
    )


def table(res) -> str:
    """The study's rows as Markdown: the certificate (ρ, κ, level, cells, s), the 7-D half-width
    against the 0.2 rad goal, and the slice areas (certified, Theorem 1, simulated)."""
    lines = [
        "| integrator | γT | certified | level c | ρ | κ | cells | time [s] | 7-D half-width [rad] (goal 0.2) "
        "| slice: certified [rad²] | Theorem 1 [rad²] | simulated [rad²] | certified / simulated |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in res["rows"]:
        c = r["certificate"]
        lines.append(
            f"| {r['integrator']} | {r['gamma_T']:g} | {'yes' if c['certified'] else 'no'} | {c['level']:.3g} "
            f"| {c['rho']:.4f} | {c['kappa']:.3g} | {c['cells']} | {c['seconds']:.0f} | {r['half_width']:.2e} "
            f"({r['half_width'] / res['goal_half_width']:.1e} of it) | {r['certified_area']:.2e} "
            f"| {r['theorem1_area']:.2e} | {r['simulated_area']:.3g} | {r['certified_over_simulated']:.1e} |"
        )
    return "\n".join(lines)
