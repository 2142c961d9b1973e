"""Cross-entropy method, Alg. 2 of Roveda et al. 2022: Gaussian sampling of input sequences, saturation
to the box, elite refit with smoothing α; returns the best sample seen.
Defaults: Tab. 1, 16 samples, 3 iterations, 4 elites, horizon N = 7, with α = 0.9 of Sec. 3.4.4 (whose text
says 15 samples and N_it = 4: the paper contradicts itself; the table is taken, as the authors' public code
runs 3 iterations and 4 elites). `CEMConfig(samples=15, iterations=4)` is the text's variant."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp


@dataclasses.dataclass(frozen=True)
class CEMConfig:
    samples: int = 16  # Tab. 1
    iterations: int = 3  # Tab. 1
    elites: int = 4
    smoothing: float = 0.9  # α
    horizon: int = 7  # N

    def __post_init__(self):
        if not (1 <= self.elites <= self.samples) or self.iterations < 1 or self.horizon < 1:
            raise ValueError(f"CEM: need 1 ≤ elites ≤ samples, iterations ≥ 1, horizon ≥ 1; got {self}")
        if not 0.0 < self.smoothing <= 1.0:
            raise ValueError(f"CEM: smoothing α must be in (0, 1], got {self.smoothing}")


def cem(cost_fn, mean, std, lo, hi, key, cfg: CEMConfig):
    """Minimise cost_fn over sequences in the box [lo, hi].
    cost_fn: (samples, H, m) → (samples,); mean, std: (H, m); lo, hi broadcastable to (H, m).
    Returns (best sequence (H, m), its cost, final mean (H, m))."""
    lo = jnp.broadcast_to(lo, mean.shape)
    hi = jnp.broadcast_to(hi, mean.shape)
    mean = jnp.clip(mean, lo, hi)

    def body(carry, k):
        mu, sd, best, best_cost = carry
        eps = jax.random.normal(k, (cfg.samples,) + mu.shape, mu.dtype)
        u = jnp.clip(mu + sd * eps, lo, hi)  # Alg. 2 line 4: saturate
        c = cost_fn(u)
        c = jnp.where(jnp.isfinite(c), c, jnp.inf)
        _, idx = jax.lax.top_k(-c, cfg.elites)
        el = u[idx]
        mu = (1 - cfg.smoothing) * mu + cfg.smoothing * el.mean(0)
        sd = (1 - cfg.smoothing) * sd + cfg.smoothing * el.std(0)
        i = jnp.argmin(c)
        better = c[i] < best_cost
        return (mu, sd, jnp.where(better, u[i], best), jnp.where(better, c[i], best_cost)), None

    init = (mean, std, mean, jnp.asarray(jnp.inf, mean.dtype))
    (mu, _, best, best_cost), _ = jax.lax.scan(body, init, jax.random.split(key, cfg.iterations))
    return best, best_cost, mu
