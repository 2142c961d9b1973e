"""Lyapunov pieces of Q-LMPVIC (Roveda et al. 2022, Sec. 2.3-2.4 and 2.7):

- the control-affine split (11)-(13) of a learned one-step model f̌(z, u) = Δz, evaluated at the true
  (raw, de-normalised) inputs u = (0, 0), (1, 0), (0, 1);
- the Lyapunov function (32) V_L = ½ P₁ ẋ² + ½ P₂ f_h² (P₁ = 1e-5, P₂ = 4e-4, Sec. 3.4.2) and its
  Lie derivatives a, b_i, β (26)-(29);
- Sontag's point-wise min-norm controller (31), h_i = -b_i (a + √(a² + β² q(β))) / β, h = 0 at β = 0,
  with q(β) = β² (as in [49], the paper's example);
- the per-input bounds (85)-(87) that define Ū = U ∩ L_U.
"""

from __future__ import annotations

import jax.numpy as jnp

P1 = 1e-5  # Sec. 3.4.2
P2 = 4e-4


def control_affine_split(delta_fn, z, dt: float = 1.0):
    """f, g₁, g₂ (each (..., 3)) by (11)-(13): f = f̌(z, 0, 0), g_i = f̌(z, e_i) - f.
    delta_fn(z, u) → Δz over one high-level step; dividing by dt = Δ turns the increments into
    continuous-time vector fields (as (7) is written); dt = 1 returns the increments."""
    zero = jnp.zeros(z.shape[:-1] + (2,), z.dtype)
    e1 = zero.at[..., 0].set(1.0)
    e2 = zero.at[..., 1].set(1.0)
    f = delta_fn(z, zero)
    return f / dt, (delta_fn(z, e1) - f) / dt, (delta_fn(z, e2) - f) / dt


def lyapunov(z, p1=P1, p2=P2):
    """V_L (32); z = [ẋ, x, f_h] (..., 3)."""
    return 0.5 * p1 * z[..., 0] ** 2 + 0.5 * p2 * z[..., 2] ** 2


def lyapunov_gradient(z, p1=P1, p2=P2):
    """∇V_L = [P₁ ẋ, 0, P₂ f_h]."""
    return jnp.stack([p1 * z[..., 0], jnp.zeros_like(z[..., 1]), p2 * z[..., 2]], axis=-1)


def lie_derivatives(grad, f, g1, g2):
    """a = ∇V·f (26), b = [∇V·g₁, ∇V·g₂] (27)-(28), β = Σ b_i² (29)."""
    a = jnp.sum(grad * f, -1)
    b = jnp.stack([jnp.sum(grad * g1, -1), jnp.sum(grad * g2, -1)], -1)
    return a, b, jnp.sum(b**2, -1)


def sontag(a, b, q=lambda beta: beta**2):
    """Sontag's controller (31): h (..., 2). β = 0 (exactly, or below the dtype's smallest normal
    number, where 1/β overflows) gives h = 0; the division is guarded so no NaN/inf is formed."""
    beta = jnp.sum(b**2, -1)
    ok = beta > jnp.finfo(beta.dtype).tiny
    beta_safe = jnp.where(ok, beta, 1.0)
    scale = (a + jnp.sqrt(a**2 + beta_safe**2 * q(beta_safe))) / beta_safe
    return jnp.where(ok[..., None], -b * scale[..., None], 0.0)


def lyapunov_bounds(b, h, u_min, u_max):
    """Per-input box Ū of (87): b_i > 0 → [u_min, h_i], b_i < 0 → [h_i, u_max], b_i = 0 → U.
    When (87) is empty (h_i outside U on the infeasible side) the box collapses to the point of U
    nearest to h_i — the input that violates (85) least. Returns lo, hi (..., 2) with lo ≤ hi."""
    u_min, u_max = jnp.asarray(u_min), jnp.asarray(u_max)
    hc = jnp.clip(h, u_min, u_max)
    lo = jnp.where(b < 0, hc, u_min)
    hi = jnp.where(b > 0, hc, u_max)
    return lo + 0 * hi, hi + 0 * lo  # both broadcast to the common shape


def lyapunov_box(delta_fn, z, u_min, u_max, dt: float, p1=P1, p2=P2, band=None):
    """Ū at z for the learned model delta_fn (ensemble mean): lo, hi, h, b. band = (lo (2,), hi (2,))
    clips h to that band before (87) (not in the paper; the authors' public code clips h₁ to
    [0.48, 0.52] m and h₂ to [2, 3]); None: h as (31) gives it."""
    f, g1, g2 = control_affine_split(delta_fn, z, dt)
    a, b, _ = lie_derivatives(lyapunov_gradient(z, p1, p2), f, g1, g2)
    h = sontag(a, b)
    if band is not None:
        h = jnp.clip(h, band[0], band[1])
    lo, hi = lyapunov_bounds(b, h, u_min, u_max)
    return lo, hi, h, b
