"""Theorem 1 of thesis 4.4.2 (4.62)-(4.75): convergence of the Euler CLIK (4.62) for time-varying tasks.

Constants over a region R = Q × [t₀, t₁] (Q a box of joint configurations), for the stacked equality
task e(q, t) (m,) with θ = (q, t):

- σ*  (assumption 1) = min_R σ_min(J_c J_cᵀ) = min_R σ_min(J_c)²;
- δ   (assumption 2) = max_R ‖J_c‖₂;  δ' = δ/σ* (4.63), a bound on ‖J_c^#‖;
- ω   (assumption 3) = max_R ‖e_t‖₂;
- μ   (assumption 4) = max_R max_i ‖∂²e_i/∂θ²‖₂ (the full (n+1)×(n+1) Hessian, `jax.hessian`);
- ν   the remainder constant of (4.65). We use the Lagrange form of Taylor's theorem per row:
  r_i = ½ θ̃ᵀ ∇²e_i(θ + ζ_i θ̃) θ̃, so |r_i| ≤ ½ μ ‖θ̃‖² and ‖r‖₂ ≤ √m max_i |r_i|, i.e.
  ν = √m μ / 2 with ‖θ̃‖² = ‖q̃‖² + t̃² (the bound of Lemma 1 of Falco and Natale 2011 that the
  thesis cites; it needs the segment θ → θ + θ̃ inside R, i.e. the iterates stay in Q).

Each constant is the extreme over uniform samples of R (vmapped autodiff Jacobians and
Hessians, chunked), refined by gradient ascent (optax Adam, `refine_steps`, finite-difference
gradients of the autodiff quantities) from the `top_k` worst samples, in box coordinates
θ = lo + (hi − lo)(1 + tanh z)/2 so the iterates stay in R. Sampling
and refinement give attained values, i.e. lower bounds of the true maxima (upper bounds of σ*): the
admissible sets from them are as sound as those estimates. `certify.Certifier` gives guaranteed
bounds (σ* from below, δ, μ from above) for pose targets; `study(..., constants=...)` takes them.
`priority_constants` / `study_levels`: the extension to prioritised levels (jcbp/analysis/README.md).

Lemma 2: α² + bα + c = 0 with b = γT − 2 − 2γT²νδ'²ω, c = 1 − γT + 2γT²νδ'²ω + γ²T²νδ'²β,
β = T²ν(δ'²ω² + 1) (4.67).

Admissible (γ, ‖e₀‖):
- (4.69): 0 < γ < min(1/T, (1 − 2Tνδ'²ω)/(T³ν²δ'²(δ'²ω² + 1))), ω ≤ 1/(2Tνδ'²) and ‖e₀‖ < β/(1 − α),
  α the larger root of (4.67) (either root works in the proof; the larger gives the larger set);
- (4.70): 0 < γ < min(1/T, (1 − 2Tνδ'²ω)/(Tνδ'²‖e₀‖)), ẽ_l < ‖e₀‖ < ẽ_u, ω < 1/(4Tνδ'²) − νT,
  T < 1/(2νδ'), with ẽ_l, ẽ_u the roots of (4.75): γ²Tνδ'² ẽ² + (2γTνδ'²ω − γ) ẽ + Tν(1 + δ'²ω²) = 0.
  (4.71) as printed, "γ²T²νδ'²ẽ² + (γT − 2γT²νδ'²ω) − β = 0", drops the ẽ of the linear term and
  flips two signs; multiplied by T, (4.75) is the equation the proof derives, and we use it.

The guaranteed envelope (4.72): ‖e_k‖ ≤ (ẽ₀ − ẽ_s) α^k + ẽ_s, ẽ_s = β/(1 − α), with α and φ of
the case that applies.

σ* ≈ 0 (the region touches a singularity, σ* ≤ SINGULAR_RTOL δ²): status "singular", the theorem
does not apply, δ' = inf and both sets are empty — never NaN.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np
import optax

from .. import kin, task
from .clik import PoseTarget

SINGULAR_RTOL = 1e-10  # σ* ≤ SINGULAR_RTOL δ²: singular region
OK, SINGULAR = "ok", "singular"
NAMES = ("sigma_min_JJt", "norm_J", "norm_e_t", "max_hessian_norm")


@dataclass(frozen=True)
class Region:
    """R = Q × [t_lo, t_hi]: joint box q_lo ≤ q ≤ q_hi (n,) [rad | m] and a time interval [s]."""

    q_lo: np.ndarray
    q_hi: np.ndarray
    t_lo: float = 0.0
    t_hi: float = 0.0

    def __post_init__(self):
        lo, hi = np.asarray(self.q_lo, float), np.asarray(self.q_hi, float)
        if lo.shape != hi.shape or lo.ndim != 1:
            raise ValueError(f"Region: q_lo {lo.shape} and q_hi {hi.shape} must be the same (n,) shape")
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(lo <= hi)):
            raise ValueError(f"Region: need finite q_lo ≤ q_hi, got {lo}, {hi}")
        if not (np.isfinite(self.t_lo) and np.isfinite(self.t_hi) and self.t_lo <= self.t_hi):
            raise ValueError(f"Region: need finite t_lo ≤ t_hi, got {self.t_lo}, {self.t_hi}")
        object.__setattr__(self, "q_lo", lo)
        object.__setattr__(self, "q_hi", hi)

    @classmethod
    def around(cls, q, radius, t_lo=0.0, t_hi=0.0):
        q = np.asarray(q, float)
        return cls(q - radius, q + radius, t_lo, t_hi)

    @property
    def lo(self):
        return np.concatenate([self.q_lo, [self.t_lo]])

    @property
    def hi(self):
        return np.concatenate([self.q_hi, [self.t_hi]])

    def contains(self, q, t=None, atol=1e-9):
        q = np.asarray(q)
        inside = np.all((q >= self.q_lo - atol) & (q <= self.q_hi + atol), axis=-1)
        if t is not None:
            t = np.asarray(t)
            inside = inside & (t >= self.t_lo - atol) & (t <= self.t_hi + atol)
        return inside


@dataclass
class Constants:
    """The constants of assumptions 1-4 and (4.63), (4.65) over a region, with where they were found
    (argext: θ = (q, t) of each extreme, in NAMES order) and the sampled-only values."""

    sigma_star: float
    delta: float
    delta_prime: float
    omega: float
    mu: float
    nu: float
    m: int
    status: str
    samples: int
    sampled: dict = field(default_factory=dict)
    argext: dict = field(default_factory=dict)

    def as_dict(self):
        d = {
            k: getattr(self, k)
            for k in ("sigma_star", "delta", "delta_prime", "omega", "mu", "nu", "m", "status", "samples")
        }
        d["sampled"] = self.sampled
        d["argext"] = {k: np.asarray(v).tolist() for k, v in self.argext.items()}
        d["delta_prime"] = None if not np.isfinite(self.delta_prime) else self.delta_prime
        d["nu_lemma"] = (
            "Lagrange remainder per row, |r_i| <= mu/2 ||theta~||^2, ||r|| <= sqrt(m) mu/2 (Falco & Natale 2011, Lemma 1)"
        )
        return d


class Bounds:
    """Pointwise quantities of assumptions 1-4 for a task on a system, jitted and vmapped once."""

    def __init__(self, system: kin.System, constraints):
        """constraints: equality `task.Constraint`s, or a `clik.PoseTarget` (its pose constraint)."""
        constraints = (constraints.constraint(),) if isinstance(constraints, PoseTarget) else constraints
        self.system, self.constraints = system, tuple(constraints)
        for c in self.constraints:
            if c.kind != task.EQUALITY:
                raise ValueError(f"{c.name}: Theorem 1 is for equality tasks, got kind {c.kind!r}")
        task.check_against(system, self.constraints)
        self.m = sum(c.dim for c in self.constraints)
        self.n = system.dof
        self._batch = jax.jit(jax.vmap(self.pointwise))
        self._chunk = None
        self._refine = self._refine_impl

    def e_theta(self, theta):
        return task.evaluate(self.system, self.constraints, theta[:-1], theta[-1])

    def pointwise(self, theta):
        """(σ_min(J_c J_cᵀ), ‖J_c‖₂, ‖e_t‖₂, max_i ‖∇²_θ e_i‖₂) at θ = (q, t) (n+1,). One forward-over-
        forward pass gives the Hessian (m, n+1, n+1) and, as its by-product, [J_c e_t] = ∂e/∂θ."""

        def jac(th):
            Jt = jax.jacfwd(self.e_theta)(th)
            return Jt, Jt

        H, Jt = jax.jacfwd(jac, has_aux=True)(theta)
        J, et = Jt[:, :-1], Jt[:, -1]
        s = jnp.linalg.svd(J, compute_uv=False)
        smin = s[-1] if self.m <= self.n else jnp.zeros((), s.dtype)
        H = 0.5 * (H + jnp.swapaxes(H, -1, -2))
        hn = jnp.max(jnp.abs(jnp.linalg.eigvalsh(H)), axis=-1)
        return jnp.stack([smin**2, s[0], jnp.linalg.norm(et), jnp.max(hn)])

    def _eval(self, th):
        """Pointwise quantities (N, 4) of θ (N, n+1) through the compiled sampling function
        (padded to its chunk shape: no new compile)."""
        N, c = len(th), self._chunk
        out = []
        for s in range(0, N, c):
            blk = th[s : s + c]
            pad = np.concatenate([blk, np.repeat(blk[-1:], c - len(blk), axis=0)]) if len(blk) < c else blk
            out.append(np.asarray(self._batch(jnp.asarray(pad)))[: len(blk)])
        return np.concatenate(out)

    def _refine_impl(self, theta0, lo, hi, steps, lr, h):
        """Projected gradient ascent (optax Adam) of each quantity from its worst samples, in box
        coordinates θ = lo + (hi − lo)(1 + tanh z)/2. theta0: (4, K, n+1), row k the starts of
        quantity k. The gradient in z is a central finite difference (step h) of the autodiff
        quantities, evaluated by the compiled sampling function. Not autodiff of the quantities:
        that needs third derivatives of the kinematics (minutes to compile); not one jitted loop:
        batched SVD/eigh inside it hung the XLA CPU runtime (jaxlib 0.10.2, cf. esns.linalg._gs_pinv)."""
        lo, hi = np.asarray(lo), np.asarray(hi)
        sign = np.array([-1.0, 1.0, 1.0, 1.0])
        width = hi - lo
        to_theta = lambda z: lo + width * 0.5 * (1 + np.tanh(z))  # noqa: E731
        u = np.where(width > 0, (np.asarray(theta0) - lo) / np.where(width > 0, width, 1.0), 0.5)
        z = np.arctanh(np.clip(2 * u - 1, -1 + 1e-9, 1 - 1e-9))
        Q, K, d = z.shape
        eye = np.eye(d) * h
        opt = optax.adam(lr)
        state = opt.init(jnp.asarray(z))
        best, best_z = np.full((Q, K), -np.inf), z.copy()
        for it in range(steps + 1):
            pts = np.concatenate(
                [z[:, :, None, :], z[:, :, None, :] + eye, z[:, :, None, :] - eye], axis=2
            )  # (Q, K, 1+2d, d)
            v = self._eval(to_theta(pts).reshape(-1, d)).reshape(Q, K, 1 + 2 * d, 4)
            v = sign[:, None, None] * v[np.arange(Q), :, :, np.arange(Q)]  # quantity k at its own points (Q, K, 1+2d)
            val = v[..., 0]
            better = val > best
            best, best_z = np.where(better, val, best), np.where(better[..., None], z, best_z)
            if it == steps:
                break
            g = (v[..., 1 : 1 + d] - v[..., 1 + d :]) / (2 * h)
            g = np.where(np.isfinite(g), g, 0.0)
            upd, state = opt.update(jnp.asarray(-g), state, jnp.asarray(z))  # optax minimises: ascend
            z = np.asarray(optax.apply_updates(jnp.asarray(z), upd))
        return sign[:, None] * best, to_theta(best_z)

    def sample(self, region: Region, samples: int, key, chunk: int = 4096):
        """Uniform samples θ (S, n+1) of the region and their pointwise quantities (S, 4)."""
        if region.q_lo.shape != (self.n,):
            raise ValueError(f"Region has {region.q_lo.shape[0]} joints, the system has {self.n} DoF")
        if int(samples) != samples or samples < 1:
            raise ValueError(f"samples must be a positive integer, got {samples!r}")
        lo, hi = jnp.asarray(region.lo), jnp.asarray(region.hi)
        if self._chunk is None:
            self._chunk = int(chunk)
        chunk = self._chunk  # one chunk shape per Bounds: one compile
        thetas, vals = [], []
        done = 0
        while done < samples:
            key, sub = jax.random.split(key)
            th = lo + (hi - lo) * jax.random.uniform(
                sub, (chunk, self.n + 1), dtype=lo.dtype
            )  # fixed chunk shape: one compile
            vals.append(np.asarray(self._batch(th)))
            thetas.append(np.asarray(th))
            done += chunk
        th, v = np.concatenate(thetas)[:samples], np.concatenate(vals)[:samples]
        return th, v

    def constants(
        self,
        region: Region,
        *,
        samples: int = 4096,
        key=None,
        top_k: int = 8,
        refine_steps: int = 30,
        lr: float = 0.05,
        chunk: int = 4096,
    ) -> Constants:
        """σ*, δ, δ', ω, μ, ν over the region (sampling + optax refinement)."""
        key = jax.random.PRNGKey(0) if key is None else key
        th, v = self.sample(region, samples, key, chunk=min(chunk, samples))
        v = np.where(np.isfinite(v), v, np.array([0.0, np.inf, np.inf, np.inf]))
        ext, arg, sampled = [], {}, {}
        lo, hi = jnp.asarray(region.lo), jnp.asarray(region.hi)
        sign = np.array([-1.0, 1.0, 1.0, 1.0])
        K = min(top_k, len(v))
        idx = np.argsort(-(sign * v), axis=0)[:K].T  # (4, K) worst samples of each quantity
        if refine_steps > 0:
            rv, rth = self._refine(jnp.asarray(th[idx]), lo, hi, steps=int(refine_steps), lr=lr, h=1e-4)
            rv, rth = np.asarray(rv), np.asarray(rth)
        for k, name in enumerate(NAMES):
            best, best_th = v[idx[k, 0], k], th[idx[k, 0]]
            sampled[name] = float(best)
            if refine_steps > 0:
                j = int(np.argmax(sign[k] * rv[k]))
                if np.isfinite(rv[k, j]) and sign[k] * rv[k, j] > sign[k] * best:
                    best, best_th = rv[k, j], rth[k, j]
            ext.append(float(best))
            arg[name] = best_th
        sigma, delta, omega, mu = ext
        sigma = max(sigma, 0.0)
        singular = not (sigma > SINGULAR_RTOL * delta**2)
        dp = np.inf if singular else delta / sigma
        return Constants(
            sigma_star=sigma,
            delta=delta,
            delta_prime=dp,
            omega=omega,
            mu=mu,
            nu=np.sqrt(self.m) * mu / 2,
            m=self.m,
            status=SINGULAR if singular else OK,
            samples=int(samples),
            sampled=sampled,
            argext=arg,
        )


# Lemma 2 and the admissible sets ----------------------------------------------------------------


def _counts(grid, adm, applies, emp, under) -> dict:
    """The summary counts of a study: grid points, admitted (and admitted inside Q), converged, and
    the admitted points that diverged or left the envelope (both must be 0 for a sound condition)."""
    return dict(
        grid=int(grid),
        admissible=int(adm["any"].sum()),
        admissible_in_Q=int(applies.sum()),
        converged=int(emp["converged"].sum()),
        admitted_but_diverged=int((applies & ~emp["converged"]).sum()),
        admitted_above_envelope=int((applies & ~under).sum()),
    )


def lemma2_roots(gamma, T, nu, delta_p, omega):
    """Roots (α₁ ≤ α₂) of (4.67) for γ (any shape); NaN-free: complex pairs give (nan-free) inf."""
    g = np.asarray(gamma, float)
    if not np.isfinite(delta_p):
        inf = np.full(g.shape, np.inf)
        return inf, inf
    beta = T**2 * nu * (delta_p**2 * omega**2 + 1)
    b = g * T - 2 - 2 * g * T**2 * nu * delta_p**2 * omega
    c = 1 - g * T + 2 * g * T**2 * nu * delta_p**2 * omega + g**2 * T**2 * nu * delta_p**2 * beta
    disc = b**2 - 4 * c
    r = np.sqrt(np.maximum(disc, 0.0))
    a1, a2 = (-b - r) / 2, (-b + r) / 2
    real = disc >= 0
    return np.where(real, a1, np.inf), np.where(real, a2, np.inf)


def gamma_max_469(T, nu, delta_p, omega):
    """The γ bound of (4.69) (0 where the ω condition fails or the theorem does not apply)."""
    if not np.isfinite(delta_p):
        return 0.0
    if omega > 1 / (2 * T * nu * delta_p**2):
        return 0.0
    g2 = (1 - 2 * T * nu * delta_p**2 * omega) / (T**3 * nu**2 * delta_p**2 * (delta_p**2 * omega**2 + 1))
    return float(min(1 / T, g2))


def admissible(gamma, e0, T, c: Constants):
    """Masks over a (γ, ‖e₀‖) grid (broadcast): (set (4.69), set (4.70), envelope data).

    Returns dict(A, B, any, alpha, e_s): α and ẽ_s = β/(1 − α) of the case that applies (inf where none)."""
    g = np.asarray(gamma, float)
    e = np.asarray(e0, float)
    g, e = np.broadcast_arrays(g, e)
    none = np.zeros(g.shape, bool)
    inf = np.full(g.shape, np.inf)
    if c.status != OK or not np.isfinite(c.delta_prime):
        return dict(A=none, B=none, any=none, alpha=inf, e_s=inf)
    nu, dp, om = c.nu, c.delta_prime, c.omega
    beta = T**2 * nu * (dp**2 * om**2 + 1)
    # (4.69)
    _, a2 = lemma2_roots(g, T, nu, dp, om)
    phiA = np.where(a2 < 1, beta / np.maximum(1 - a2, 1e-300), 0.0)
    A = (g > 0) & (g < gamma_max_469(T, nu, dp, om)) & (a2 > 0) & (a2 < 1) & (e < phiA)
    # (4.70) with the roots of (4.75)
    qa = g**2 * T * nu * dp**2
    qb = 2 * g * T * nu * dp**2 * om - g
    qc = T * nu * (1 + dp**2 * om**2)
    disc = qb**2 - 4 * qa * qc
    r = np.sqrt(np.maximum(disc, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        el = np.where((disc >= 0) & (qa > 0), (-qb - r) / (2 * qa), np.inf)
        eu = np.where((disc >= 0) & (qa > 0), (-qb + r) / (2 * qa), -np.inf)
        g_e = np.where(e > 0, (1 - 2 * T * nu * dp**2 * om) / (T * nu * dp**2 * np.where(e > 0, e, 1.0)), np.inf)
    cond_w = om < 1 / (4 * T * nu * dp**2) - nu * T
    cond_T = T < 1 / (2 * nu * dp)
    B = (g > 0) & (g < np.minimum(1 / T, g_e)) & (el < e) & (e < eu) & cond_w & cond_T
    alphaB = 1 - g * T + 2 * g * T**2 * nu * dp**2 * om + g**2 * T**2 * nu * dp**2 * e
    alpha = np.where(A, a2, np.where(B, alphaB, np.inf))
    with np.errstate(divide="ignore", invalid="ignore"):
        e_s = np.where(A | B, beta / (1 - np.where(A | B, alpha, 0.0)), np.inf)
    return dict(A=A, B=B, any=A | B, alpha=alpha, e_s=e_s)


def envelope(e0, alpha, e_s, steps):
    """(4.72): ẽ_k = (ẽ₀ − ẽ_s) α^k + ẽ_s, (…, steps); inf where no case applies."""
    e0, alpha, e_s = (np.asarray(x, float)[..., None] for x in (e0, alpha, e_s))
    k = np.arange(steps)
    ok = np.isfinite(alpha) & np.isfinite(e_s)
    with np.errstate(invalid="ignore", over="ignore"):
        out = (e0 - e_s) * np.where(ok, alpha, 0.0) ** k + e_s
    return np.where(ok, out, np.inf)


# empirical boundary -----------------------------------------------------------------------------------
def grid_start_configurations(q_ref, direction, scales):
    """q0(s) = q_ref + s d for the scales s (S,) → (S, n) (seeded direction from the caller)."""
    d = np.asarray(direction, float)
    d = d / np.linalg.norm(d)
    return np.asarray(q_ref, float)[None] + np.asarray(scales, float)[:, None] * d[None]


def empirical(clik, q0s, gammas, T, steps, t0=0.0, rel_tol=1e-2, abs_tol=1e-6):
    """Euler CLIK (4.62) rollouts over the grid q0s (E, n) × γ (G,), vmapped in one batch.
    Returns dict(e0 (E,), e_norm (G, E, steps), converged (G, E), q (G, E, steps, n))."""
    E, G = len(q0s), len(gammas)
    Q = np.tile(np.asarray(q0s), (G, 1))
    g = np.repeat(np.asarray(gammas, float), E)
    log = clik.batch(Q, g, T, steps=steps, t0=t0)
    en = np.asarray(log.e_norm).reshape(G, E, steps)
    e0 = en[0, :, 0]
    bad = ~np.isfinite(en).all(axis=-1) | (en.max(axis=-1) >= 1e3)
    conv = ~bad & (en[..., -1] < rel_tol * e0[None] + abs_tol)
    return dict(
        e0=e0,
        e_norm=en,
        converged=conv,
        q=np.asarray(log.q).reshape(G, E, steps, -1),
        t=np.asarray(log.t)[0],
        e=np.asarray(log.e).reshape(G, E, steps, -1),
    )


def study(
    clik,
    bounds: Bounds,
    region: Region,
    q_ref,
    direction,
    scales,
    gamma_T,
    T,
    steps,
    *,
    samples=4096,
    refine_steps=20,
    key=None,
    abs_tol=1e-6,
    constants: Constants | None = None,
) -> dict:
    """The bound and the empirical boundary together: constants over the region (sampled by `bounds`,
    or the given ones, e.g. `certify.Certifier`'s), the admissible sets on the (γ, ‖e₀‖) grid of the
    rollouts, Euler CLIK rollouts (4.62) from q_ref + s d, and the soundness counts: where the theorem
    admits (γ, e₀) and the run stays in Q, the run must converge and stay under the envelope (4.72)."""
    c = (
        bounds.constants(region, samples=samples, key=key, refine_steps=refine_steps)
        if constants is None
        else constants
    )
    gammas = np.asarray(gamma_T, float) / T
    q0s = grid_start_configurations(q_ref, direction, scales)
    emp = empirical(clik, q0s, gammas, T, steps, t0=region.t_lo, abs_tol=abs_tol)
    G, E = emp["converged"].shape
    adm = admissible(gammas[:, None], emp["e0"][None, :], T, c)
    env = envelope(np.broadcast_to(emp["e0"][None], (G, E)), adm["alpha"], adm["e_s"], steps)
    in_q = (
        region.contains(emp["q"], emp["t"][None, None, :]).all(axis=-1)
        if region.t_hi > region.t_lo
        else region.contains(emp["q"]).all(axis=-1)
    )
    under = np.all(emp["e_norm"] <= env * (1 + 1e-9) + 1e-12, axis=-1)
    applies = adm["any"] & in_q
    return dict(
        constants=c,
        gamma=gammas,
        gamma_T=np.asarray(gamma_T, float),
        T=T,
        e0=emp["e0"],
        converged=emp["converged"],
        admissible_469=adm["A"],
        admissible_470=adm["B"],
        admissible=adm["any"],
        stays_in_Q=in_q,
        under_envelope=under,
        e_norm=emp["e_norm"],
        e=emp["e"],
        envelope=env,
        counts=_counts(G * E, adm, applies, emp, under),
        gamma_max_469=gamma_max_469(T, c.nu, c.delta_prime, c.omega) if c.status == OK else 0.0,
    )


# Theorem 1 for prioritised levels (jcbp/analysis/README.md, "Theorem 1 for several priority levels") ----------
def priority_constants(c: Constants, dims) -> Constants:
    """Effective constants of the L-level prioritised CLIK (`clik.PriorityClik`) from the constants c
    of the stacked task (all levels' rows; σ* of the stacked J_c): with η = 1/√σ* ≥ ‖J̃_l^#‖ (the Schur
    complement J_l N_{l−1} J_lᵀ has λ_min ≥ σ*), a_j = η Π_{l>j} (1 + δ η), A = max_j a_j = a_1,
    Ω = ω Σ_j a_j and ν̄ = Σ_l √m_l μ / 2, the recursion of s_k = Σ_l ‖e_l,k‖ is (4.73) with
    δ' → A, ω → Ω / A, ν → ν̄: Theorem 1's sets (4.69)/(4.70) on (γ, s_0) with these are sufficient.
    Returned as a Constants (delta_prime = A, omega = Ω/A, nu = ν̄) for `admissible` / `envelope`."""
    dims = tuple(int(x) for x in dims)
    if sum(dims) != c.m or any(x < 1 for x in dims):
        raise ValueError(f"level sizes {dims} must be positive and add up to the stacked task's m = {c.m}")
    if c.status != OK:
        return Constants(
            sigma_star=c.sigma_star,
            delta=c.delta,
            delta_prime=np.inf,
            omega=c.omega,
            mu=c.mu,
            nu=np.inf,
            m=c.m,
            status=c.status,
            samples=c.samples,
        )
    eta = 1 / np.sqrt(c.sigma_star)
    L = len(dims)
    a = np.array([eta * (1 + c.delta * eta) ** (L - 1 - j) for j in range(L)])
    A = float(a.max())
    nu = float(sum(np.sqrt(x) for x in dims) * c.mu / 2)
    return Constants(
        sigma_star=c.sigma_star,
        delta=c.delta,
        delta_prime=A,
        omega=float(c.omega * a.sum() / A),
        mu=c.mu,
        nu=nu,
        m=c.m,
        status=OK,
        samples=c.samples,
        sampled=dict(levels=list(dims), a=a.tolist()),
    )


def study_levels(
    pclik,
    constants: Constants,
    region: Region,
    q_ref,
    direction,
    scales,
    gamma_T,
    T,
    steps,
    *,
    abs_tol=1e-6,
    combine=None,
) -> dict:
    """The L-level condition against `PriorityClik` rollouts (Euler) from q_ref + s d over γ = γT/T:
    s_0 = Σ_l ‖e_l,0‖ per start, the sets of `admissible` with `priority_constants`, the envelope
    (4.72) against s_k, and the counts (as `study`: where it admits and the run stays in Q, the run
    must converge and s_k stay under the envelope). combine: the map to the effective constants
    (default `priority_constants`; `rigorous.priority_constants` rounds it up)."""
    ce = (combine or priority_constants)(constants, pclik.dims)
    gammas = np.asarray(gamma_T, float) / T
    q0s = grid_start_configurations(q_ref, direction, scales)
    emp = empirical(pclik, q0s, gammas, T, steps, t0=region.t_lo, abs_tol=abs_tol)
    cuts = np.cumsum((0,) + tuple(pclik.dims))
    s = sum(np.linalg.norm(emp["e"][..., a:b], axis=-1) for a, b in zip(cuts[:-1], cuts[1:]))  # (G, E, steps)
    G, E = emp["converged"].shape
    s0 = s[0, :, 0]
    adm = admissible(gammas[:, None], s0[None, :], T, ce)
    env = envelope(np.broadcast_to(s0[None], (G, E)), adm["alpha"], adm["e_s"], steps)
    in_q = region.contains(emp["q"]).all(axis=-1)
    under = np.all(s <= env * (1 + 1e-9) + 1e-12, axis=-1)
    applies = adm["any"] & in_q
    return dict(
        constants=ce,
        stacked=constants,
        gamma=gammas,
        gamma_T=np.asarray(gamma_T, float),
        T=T,
        s0=s0,
        converged=emp["converged"],
        admissible=adm["any"],
        stays_in_Q=in_q,
        under_envelope=under,
        s=s,
        e=emp["e"],
        envelope=env,
        counts=_counts(G * E, adm, applies, emp, under),
    )


def boundary(gamma, T, c: Constants, e_grid):
    """The admissible set's extent in ‖e₀‖ per γ (boundary curves of (4.69) ∪ (4.70) for plots): on
    the grid e_grid (E,) (log-spaced, fine), the smallest and largest admitted ‖e₀‖ per γ (G,) —
    (lo (G,), hi (G,)), NaN where no ‖e₀‖ of the grid is admitted."""
    adm = admissible(np.asarray(gamma, float)[:, None], np.asarray(e_grid, float)[None, :], T, c)["any"]
    e = np.broadcast_to(np.asarray(e_grid, float)[None], adm.shape)
    lo = np.where(adm.any(axis=1), np.where(adm, e, np.inf).min(axis=1), np.nan)
    hi = np.where(adm.any(axis=1), np.where(adm, e, -np.inf).max(axis=1), np.nan)
    return lo, hi
