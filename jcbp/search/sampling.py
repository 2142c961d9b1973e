"""Starts for the approach search: uniform, quasi-random (Halton, Roberts' R_d) or Gaussian around a
seed, in the joint box. Deterministic for a key: the quasi-random sequences get a random shift
modulo 1 (a Cranley–Patterson rotation) drawn from the key, so two keys give two low-discrepancy
sets and one key always the same set."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .. import kin

SAMPLERS = ("halton", "roberts", "uniform", "gaussian")
_PRIMES = (
    2,
    3,
    5,
    7,
    11,
    13,
    17,
    19,
    23,
    29,
    31,
    37,
    41,
    43,
    47,
    53,
    59,
    61,
    67,
    71,
    73,
    79,
    83,
    89,
    97,
    101,
    103,
    107,
    109,
    113,
    127,
    131,
    137,
    139,
    149,
    151,
    157,
    163,
    167,
    173,
)


def joint_box(system: kin.System, unbounded: float = np.pi):
    """(lo, hi) (dof,) of the search box: the joint limits; an unbounded joint gets home ± `unbounded`."""
    lo, hi = system.limits("q_min"), system.limits("q_max")
    home = np.concatenate([kin.home(r) for r in system.robots])
    lo = np.where(np.isfinite(lo), lo, home - unbounded)
    hi = np.where(np.isfinite(hi), hi, home + unbounded)
    return lo, hi


def halton(n: int, d: int) -> np.ndarray:
    """The first n points (n, d) of the Halton sequence in [0, 1)^d (radical inverses in the first d
    primes, index from 1)."""
    if d > len(_PRIMES):
        raise ValueError(f"halton: at most {len(_PRIMES)} dimensions, got {d}")
    out = np.zeros((n, d))
    idx = np.arange(1, n + 1)
    for j, b in enumerate(_PRIMES[:d]):
        k, f, x = idx.copy(), 1.0, np.zeros(n)
        while np.any(k > 0):
            f /= b
            x += f * (k % b)
            k //= b
        out[:, j] = x
    return out


def roberts(n: int, d: int) -> np.ndarray:
    """Roberts' R_d sequence (n, d): frac(i·α), α_j = φ_d^{−(j+1)}, φ_d the real root of x^{d+1} = x + 1."""
    phi = 2.0
    for _ in range(64):
        phi = (1.0 + phi) ** (1.0 / (d + 1))
    alpha = phi ** -(np.arange(1, d + 1))
    return np.mod(0.5 + np.arange(1, n + 1)[:, None] * alpha[None, :], 1.0)


def starts(
    system: kin.System, n: int, key, sampler: str = "halton", seed=None, sigma: float = 0.3, box=None
) -> jnp.ndarray:
    """n start configurations (n, dof) inside the joint box (or `box` = (lo, hi)).
    sampler: halton | roberts | uniform | gaussian (around `seed` (dof,) with std `sigma` [rad|m],
    clipped to the box)."""
    if sampler not in SAMPLERS:
        raise ValueError(f"sampler must be one of {SAMPLERS}, got {sampler!r}")
    if int(n) != n or n < 1:
        raise ValueError(f"n must be a positive integer, got {n!r}")
    lo, hi = joint_box(system) if box is None else (np.asarray(box[0], float), np.asarray(box[1], float))
    d = system.dof
    if lo.shape != (d,) or hi.shape != (d,) or np.any(~np.isfinite(lo)) or np.any(~np.isfinite(hi)) or np.any(lo > hi):
        raise ValueError(f"the search box must be finite (lo, hi) of shape ({d},) with lo ≤ hi, got {lo}, {hi}")
    if sampler == "uniform":
        u = jax.random.uniform(key, (n, d), dtype=jnp.result_type(float))
    elif sampler == "gaussian":
        if seed is None:
            raise ValueError("sampler='gaussian' needs a seed configuration")
        seed = jnp.asarray(seed, dtype=jnp.result_type(float))
        if seed.shape != (d,):
            raise ValueError(f"seed must have shape ({d},), got {seed.shape}")
        x = seed + sigma * jax.random.normal(key, (n, d), dtype=seed.dtype)
        return jnp.clip(x, lo, hi)
    else:
        base = halton(n, d) if sampler == "halton" else roberts(n, d)
        shift = jax.random.uniform(key, (d,), dtype=jnp.result_type(float))
        u = jnp.mod(jnp.asarray(base) + shift, 1.0)
    return jnp.asarray(lo) + u * jnp.asarray(hi - lo)
