"""Guaranteed bounds on Theorem 1's constants (σ*, δ, ω, μ) for a pose task over a joint box, by
branch-and-bound with second-order Taylor models of the autodiff derivatives and global analytic
bounds of the kinematics' higher derivatives. `theorem1.Bounds.constants` samples: its values are
attained (σ* from above, δ, μ from below), these are certified (σ* from below, δ, μ from above).

Scope: a `clik.PoseTarget` on a chain of revolute joints, with a constant orientation reference, so
e(q, t) = f(q) − [p_d(t); 0] with f(q) = [p(q); −e_o(q)]; the q- and t-parts separate (no mixed
derivatives). Then over R = Q × [t_lo, t_hi]:

- J_c = ∂f/∂q depends on q only: σ*, δ are over the box Q;
- e_t = −[ṗ_d(t); 0]: ω = sup_t ‖ṗ_d‖, given by the caller (`ref_speed`, the reference's own bound,
  e.g. A w for A sin(w t));
- ∇²_θ e_i = blockdiag(∇²_q f_i(q), −p̈_d,i(t)): μ = max(μ_q, sup_t max_i |p̈_d,i|) (`ref_accel`).

Global derivative bounds (the derivation, for unit vectors u, v, w, … ∈ Rⁿ):

- position. For joints j₁ < … < j_r of the chain with world axes a_j(q) and anchors o_j(q) (a_j, o_j
  depend on q_i, i < j only): ∂p/∂q_j = a_j × (p − o_j), ∂a_j/∂q_i = a_i × a_j and ∂(p − o_j)/∂q_i =
  a_i × (p − o_j) for i < j (every vector downstream of joint i turns with a_i). By induction (the
  derivative of a nested cross product of vectors that all turn with a_i is a_i × it), for sorted
  indices i₁ ≤ … ≤ i_k: ∂ᵏp/∂q_{i₁}…∂q_{i_k} = a_{i₁} × (a_{i₂} × … (a_{i_k} × (p − o_{i_k}))), of norm
  ≤ ρ_{i_k}, ρ_j = Σ_{l ≥ j} ‖o_{l+1} − o_l‖ + ‖p − o_last‖ ≥ ‖p − o_j‖ (each segment is rigid: its
  length is read at any configuration). A vector-valued k-linear form T satisfies ‖T[u₁,…,u_k]‖ ≤
  ‖T‖_F Π‖u_l‖ (Cauchy-Schwarz), so ‖Dᵏp[u₁,…,u_k]‖ ≤ P_k = (Σ_{i₁…i_k} ρ²_{max(i)})^{1/2};
- orientation. p_o(q) = ±A₀ ⊗ E₁(q₁) ⊗ A₁ ⊗ … ⊗ E_r(q_r) ⊗ A_r with unit quaternions A_l and
  E_j = (cos(q_j/2), sin(q_j/2) a_j): ∂E_j/∂q_j = ½ (0, a_j) ⊗ E_j, so each k-th partial has norm
  2⁻ᵏ (norms multiply) and ‖Dᵏp_o[u…]‖ ≤ O_k = 2⁻ᵏ r^{k/2}. e_o(p_o) = η ε_d − η_d ε − S(ε_d) ε is
  linear in p_o, three rows of the orthogonal left product with p_o,d: norm 1, so ‖Dᵏe_o‖ ≤ O_k —
  on the region where ⟨p_o, p_o,d⟩ keeps its sign (jcbp takes p_o on p_o,d's hemisphere); checked:
  |⟨p_o(c), p_o,d⟩| > ½ Σ_j h_j over the box (‖Dp_o[u]‖ ≤ ½ ‖u‖₁).
- For the stacked rows, K_k = (P_k² + O_k²)^{1/2} bounds ‖(Dᵏe_i[u, …, u, e_j])_{i,j}‖_F, the matrix
  of the last slot's contractions (Frobenius of the whole tensor), and each row alone.

Cell bounds, cell c ± h (‖d‖ ≤ ‖h‖ for θ = c + d), with the derivatives J, H_i = ∇²f_i, D³f at c:

- δ: J(c + d) = J + DJ[d] + R, ‖R‖₂ ≤ ½ sup_ξ ‖D²J(ξ)[d, d]‖_F ≤ ½ D₂, D₂ = min(Σ-form of |D³f(c)|
  with |d| ≤ h, ‖D³f(c)‖_F ‖h‖²) + K₄ ‖h‖³ (D²J is K₄-Lipschitz); ‖·‖₂ is convex, so the affine part's
  maximum over the box is at a vertex d = s ∘ h, s ∈ {±1}ⁿ: δ ≤ max_s ‖J + DJ[s ∘ h]‖₂ + ½ D₂;
- σ*: M = J Jᵀ, M(c + d) = M + DM[d] + R_M, ‖R_M‖ ≤ ½ sup ‖D²M[d, d]‖ with D²M[d,d] = 2 sym(D²J[d,d] Jᵀ)
  + 2 DJ[d] DJ[d]ᵀ, so ‖R_M‖ ≤ δ_cell D₂ + g², g = max_s ‖DJ(c)[s ∘ h]‖₂ + K₃ ‖h‖² ≥ sup_ξ ‖DJ(ξ)[d]‖;
  λ_min of an affine symmetric family is concave, so its minimum over the box is at a vertex:
  σ* ≥ min_s λ_min(M + DM[s ∘ h]) − δ_cell D₂ − g² (Weyl);
- μ_q: H_i(c + d) = H_i + D³f_i[d] + R_i, ‖R_i‖₂ ≤ ½ K₄ ‖h‖²: μ_q ≤ max_{i,s} ‖H_i + D³f_i[s ∘ h]‖₂
  + ½ K₄ ‖h‖².

Branch-and-bound: the box is split (halving its widest side) where a cell's bound is worse than
the best attained value (at the cell centres) by more than tol (relative); the certified constant
is the worst bound over the leaves, valid whenever the search stops (`converged` says whether it
got within tol). Centre values are attained: certified ≥ attained ≥ any sample (δ, μ; ≤ for σ*).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

from .. import kin
from ..kin.fk import _frame_world
from ..kin.model import REVOLUTE
from .clik import PoseTarget
from .theorem1 import OK, SINGULAR, SINGULAR_RTOL, Constants, Region


@dataclass(frozen=True)
class DerivativeBounds:
    """Global bounds of the task's k-th derivatives (k = 3, 4) over all configurations: K3, K4 (see
    the module docstring), with their parts: rho (r,) [m] per chain joint, P3, P4 [m], O3, O4 [-]."""

    K3: float
    K4: float
    rho: tuple
    P3: float
    P4: float
    O3: float
    O4: float


def derivative_bounds(system: kin.System, target: PoseTarget) -> DerivativeBounds:
    """K3, K4 of the pose task's f(q) for its PoC's revolute chain (TypeError/ValueError otherwise)."""
    if not isinstance(target, PoseTarget):
        raise TypeError(f"derivative_bounds needs a clik.PoseTarget, got {type(target).__name__}")
    robot_name, frame = target.poc
    r = system.robot(robot_name)
    fi = r.frame_index(frame)
    chain = [j for b in r.ancestors(r.frame_body[fi]) for j in r.body_joints[b]]
    if list(chain) != sorted(chain):
        raise ValueError(f"{robot_name}: the joints supporting {frame!r} are not numbered along the chain")
    if any(r.joint_type[j] != REVOLUTE for j in chain):
        raise ValueError(f"{robot_name}: certified bounds cover revolute chains only")
    q0 = jnp.asarray(r.qpos0, float)
    _, p, joints = _frame_world(r, q0, fi)
    anchors = [np.asarray(joints[j][1]) for j in chain] + [np.asarray(p)]
    seg = [float(np.linalg.norm(anchors[i + 1] - anchors[i])) for i in range(len(chain))]
    rho = np.cumsum(seg[::-1])[::-1]  # ρ_j = Σ_{l ≥ j} segment lengths
    rr = len(chain)

    def frob(k):
        # Σ over index k-tuples of ρ²_{max index}: #tuples with max index = i is (i+1)^k − i^k
        cnt = np.array([(i + 1) ** k - i**k for i in range(rr)], float)
        return float(np.sqrt(np.sum(cnt * rho**2)))

    P3, P4 = frob(3), frob(4)
    O3, O4 = 2.0**-3 * rr**1.5, 2.0**-4 * rr**2
    return DerivativeBounds(
        K3=float(np.hypot(P3, O3)), K4=float(np.hypot(P4, O4)), rho=tuple(rho.tolist()), P3=P3, P4=P4, O3=O3, O4=O4
    )


@dataclass
class Certified:
    """Certified constants (σ* a lower bound, δ, μ, ν, ω upper bounds, δ' = δ/σ*) and the search:
    attained (the best centre value found: σ* from above, δ, μ_q from below), gap (relative, certified
    vs attained), cells (evaluated), converged (every gap ≤ tol), derivative bounds."""

    constants: Constants
    attained: dict
    gap: dict
    cells: int
    converged: bool
    tol: float
    derivatives: DerivativeBounds
    hemisphere_margin: float = field(default=0.0)

    def as_dict(self):
        d = dict(
            constants=self.constants.as_dict(),
            attained=self.attained,
            gap=self.gap,
            cells=self.cells,
            converged=self.converged,
            tol=self.tol,
            hemisphere_margin=self.hemisphere_margin,
            derivatives=dict(vars(self.derivatives)),
        )
        d["derivatives"]["rho"] = list(self.derivatives.rho)
        return d


class Certifier:
    """Branch-and-bound certificates of σ*, δ, μ_q for a `PoseTarget` on a system (module docstring).
    Build once per task; the cell evaluation is jitted for a fixed chunk of cells."""

    def __init__(self, system: kin.System, target: PoseTarget, *, chunk: int = 128):
        self.system, self.target = system, target
        self.derivs = derivative_bounds(system, target)
        c = target.constraint()
        self.m, self.n = c.dim, system.dof
        self.chunk = int(chunk)
        self._quat_d = np.asarray(target.quat_d(jnp.zeros(())))
        robot_name, frame = target.poc
        sl = system.slice(robot_name)

        def f(q):
            return c.fn({target.poc: kin.system_frame_pose(system, q, robot_name, frame)}, q, jnp.zeros((), q.dtype))

        def quat_dot(q):
            _, quat = kin.system_frame_pose(system, q, robot_name, frame)
            return jnp.abs(quat @ jnp.asarray(self._quat_d))

        self._f, self._sl = f, sl
        S = np.array(list(itertools.product((-1.0, 1.0), repeat=self.n)))  # (2ⁿ, n) vertex signs
        self._S = jnp.asarray(S)
        self._eval = jax.jit(jax.vmap(self._cell))
        self._quat = jax.jit(jax.vmap(quat_dot))

    def _cell(self, c, h):
        """Centre values (σ, δ, μ_q) and cell bounds (σ lower, δ upper, μ_q upper) at cell c ± h."""
        d = self.derivs
        J = jax.jacfwd(self._f)(c)
        H = jax.jacfwd(jax.jacfwd(self._f))(c)  # (m, n, n): H[i, a, b] = ∂²f_i/∂q_a∂q_b, ∂_bJ = H[:, :, b]
        D3 = jax.jacfwd(jax.jacfwd(jax.jacfwd(self._f)))(c)  # (m, n, n, n)
        r2 = jnp.sum(h**2)
        r3 = r2 * jnp.sqrt(r2)
        V = self._S * h  # (V, n) vertex offsets
        # ‖D²J(ξ)[d, d]‖_F ≤ min(ℓ1 form of |D³f(c)|, ‖D³f(c)‖_F ‖h‖²) + K4 ‖h‖³ over the cell
        l1 = jnp.sqrt(jnp.sum(jnp.einsum("ijab,a,b->ij", jnp.abs(D3), h, h) ** 2))
        d2J = jnp.minimum(l1, jnp.sqrt(jnp.sum(D3**2)) * r2) + d.K4 * r3
        # σ*: λ_min(M + DM[d]) at the vertices − ½ sup‖D²M[d, d]‖, ‖D²M[d,d]‖ ≤ 2 δ d2J + 2 g²
        DJv = jnp.einsum("vb,mab->vma", V, H)  # DJ(c)[v] (V, m, n)
        Jv = J[None] + DJv
        top = jnp.linalg.eigvalsh(Jv @ jnp.swapaxes(Jv, -1, -2))[:, -1]
        delta_ub = jnp.sqrt(jnp.max(top)) + 0.5 * d2J
        # sup_ξ ‖DJ(ξ)[d]‖₂ ≤ max_v ‖DJ(c)[v]‖₂ + K3 ‖h‖²
        g = jnp.sqrt(jnp.max(jnp.linalg.eigvalsh(DJv @ jnp.swapaxes(DJv, -1, -2))[:, -1])) + d.K3 * r2
        M = J @ J.T
        dM = jnp.einsum("vb,mab,ka->vmk", V, H, J)  # Σ_b s_b h_b ∂_bJ Jᵀ
        Mv = M[None] + dM + jnp.swapaxes(dM, -1, -2)
        sigma_lb = jnp.min(jnp.linalg.eigvalsh(Mv)[:, 0]) - (delta_ub * d2J + g**2)
        Hv = H[None] + jnp.einsum("vc,mabc->vmab", V, D3)  # (V, m, n, n)
        Hv = 0.5 * (Hv + jnp.swapaxes(Hv, -1, -2))
        mu_ub = jnp.max(jnp.abs(jnp.linalg.eigvalsh(Hv))) + 0.5 * d.K4 * r2
        ev = jnp.linalg.eigvalsh(0.5 * (H + jnp.swapaxes(H, -1, -2)))
        lam = jnp.linalg.eigvalsh(M)
        centre = jnp.stack([lam[0], jnp.sqrt(lam[-1]), jnp.max(jnp.abs(ev))])
        return centre, jnp.stack([sigma_lb, delta_ub, mu_ub])

    def _evaluate(self, C, Hw):
        N, k = len(C), self.chunk
        cen, bnd = [], []
        for s in range(0, N, k):
            c, h = C[s : s + k], Hw[s : s + k]
            pad = k - len(c)
            if pad:
                c, h = np.concatenate([c, np.repeat(c[-1:], pad, 0)]), np.concatenate([h, np.repeat(h[-1:], pad, 0)])
            a, b = self._eval(jnp.asarray(c), jnp.asarray(h))
            cen.append(np.asarray(a)[: k - pad])
            bnd.append(np.asarray(b)[: k - pad])
        return np.concatenate(cen), np.concatenate(bnd)

    def _search(self, C, Hw, tol, max_cells):
        """Branch-and-bound on σ*, δ, μ_q together from the cells C ± Hw. Returns (leaves' bounds (N, 3),
        best centre values (3,), cells evaluated, converged)."""
        sign = np.array([-1.0, 1.0, 1.0])  # maximise sign * value
        cen, bnd = self._evaluate(C, Hw)
        best = (sign * cen).max(axis=0)
        evaluated = len(C)
        while True:
            excess = sign * bnd - best - tol * np.abs(best)  # > 0: the cell's bound is not within tol
            active = np.any(excess > 0, axis=1)
            if not active.any() or evaluated >= max_cells:
                return bnd, sign * best, evaluated, not active.any()
            idx = np.flatnonzero(active)
            score = np.max(excess[idx] / np.maximum(np.abs(best), 1e-300), axis=1)
            idx = idx[np.argsort(-score)][: max(1, min(len(idx), (max_cells - evaluated) // 2, 4 * self.chunk))]
            Cs, Hs = C[idx], Hw[idx].copy()
            ax = np.argmax(Hs, axis=1)
            Hs[np.arange(len(idx)), ax] /= 2
            off = np.zeros_like(Hs)
            off[np.arange(len(idx)), ax] = Hs[np.arange(len(idx)), ax]
            Cn, Hn = np.concatenate([Cs - off, Cs + off]), np.concatenate([Hs, Hs])
            c2, b2 = self._evaluate(Cn, Hn)
            evaluated += len(Cn)
            keep = np.ones(len(C), bool)
            keep[idx] = False
            C, Hw = np.concatenate([C[keep], Cn]), np.concatenate([Hw[keep], Hn])
            bnd = np.concatenate([bnd[keep], b2])
            best = np.maximum(best, (sign * c2).max(axis=0))

    def constants(
        self,
        region: Region,
        *,
        ref_speed: float = 0.0,
        ref_accel: float = 0.0,
        tol: float = 0.01,
        max_cells: int = 20000,
        splits: int = 2,
    ) -> Certified:
        """Certified σ*, δ, δ', ω = ref_speed, μ = max(μ_q, ref_accel), ν = √m μ / 2 over the region.

        ref_speed, ref_accel: sup over [t_lo, t_hi] of ‖ṗ_d‖ [m/s] and max_i |p̈_d,i| [m/s²] (the
        reference's own bounds; 0 for a constant goal). splits: the box starts as splitsⁿ cells; the
        search evaluates at most max_cells (then stops with converged False: the bounds still hold)."""
        if region.q_lo.shape != (self.n,):
            raise ValueError(f"Region has {region.q_lo.shape[0]} joints, the system has {self.n} DoF")
        if not (ref_speed >= 0 and ref_accel >= 0 and np.isfinite(ref_speed) and np.isfinite(ref_accel)):
            raise ValueError(f"need finite ref_speed, ref_accel ≥ 0, got {ref_speed}, {ref_accel}")
        if not (0 < tol and int(max_cells) == max_cells and max_cells > 0):
            raise ValueError(f"need tol > 0 and a positive integer max_cells, got {tol}, {max_cells}")
        lo, hi = region.q_lo, region.q_hi
        h0 = (hi - lo) / (2 * splits)
        grid = [lo[j] + h0[j] * (2 * np.arange(splits) + 1) for j in range(self.n)]
        C = np.stack(np.meshgrid(*grid, indexing="ij"), -1).reshape(-1, self.n)
        Hw = np.tile(h0, (len(C), 1))
        centre = 0.5 * (lo + hi)
        margin = float(np.asarray(self._quat(jnp.asarray(centre[None])))[0] - 0.5 * np.sum(0.5 * (hi - lo)))
        if margin <= 0:
            raise ValueError(
                "the box may cross the orientation reference's opposite hemisphere (⟨p_o, p_o,d⟩ = 0): "
                "the quaternion error is not smooth there; split the region"
            )
        bnd, best, cells, ok = self._search(C, Hw, tol, max_cells)
        sigma, delta, mu_q = float(bnd[:, 0].min()), float(bnd[:, 1].max()), float(bnd[:, 2].max())
        mu = max(mu_q, float(ref_accel))
        singular = not (sigma > SINGULAR_RTOL * delta**2)
        attained = dict(sigma_star=float(best[0]), delta=float(best[1]), mu_q=float(best[2]))
        cert = dict(sigma_star=sigma, delta=delta, mu_q=mu_q)
        gap = {k: abs(cert[k] - attained[k]) / abs(attained[k]) for k in cert}
        c = Constants(
            sigma_star=max(sigma, 0.0),
            delta=delta,
            delta_prime=np.inf if singular else delta / sigma,
            omega=float(ref_speed),
            mu=mu,
            nu=np.sqrt(self.m) * mu / 2,
            m=self.m,
            status=SINGULAR if singular else OK,
            samples=cells,
            sampled={},
            argext={},
        )
        return Certified(
            constants=c,
            attained=attained,
            gap=gap,
            cells=cells,
            converged=ok,
            tol=tol,
            derivatives=self.derivs,
            hemisphere_margin=margin,
        )
