"""The networks of Q-LMPVIC as plain JAX pytrees (no flax): MLPs, the model-approximator ensemble
(Sec. 2.3, Tab. 1: 2 nets, 5 × 512, ReLU, predicting Δz), input/output normalisation (2.3 item 3),
the actor (67)-(71) (3 × 64, tanh output denormalised to [u_min, u_max]) and the critic (77) (3 × 128).

Parameters: an MLP is a tuple of (W (in, out), b (out,)) pairs; an ensemble stacks them with a
leading member axis (E, ...)."""

from __future__ import annotations

from typing import NamedTuple, Sequence

import jax
import jax.numpy as jnp


def mlp_init(key, sizes: Sequence[int], dtype=None):
    """He-uniform (ReLU) weights, zero biases; sizes = (in, hidden..., out)."""
    if len(sizes) < 2 or min(sizes) < 1:
        raise ValueError(f"MLP sizes must be ≥ 2 positive ints, got {tuple(sizes)}")
    dtype = dtype or jnp.zeros(()).dtype
    keys = jax.random.split(key, len(sizes) - 1)
    params = []
    for k, n_in, n_out in zip(keys, sizes[:-1], sizes[1:]):
        lim = jnp.sqrt(6.0 / n_in)
        params.append((jax.random.uniform(k, (n_in, n_out), dtype, -lim, lim), jnp.zeros((n_out,), dtype)))
    return tuple(params)


def mlp_apply(params, x, out=None):
    """ReLU hidden layers, linear (out=None) or `out` output activation; x (..., in) → (..., out)."""
    for W, b in params[:-1]:
        x = jax.nn.relu(x @ W + b)
    W, b = params[-1]
    y = x @ W + b
    return y if out is None else out(y)


def ensemble_init(key, n_members: int, sizes, dtype=None):
    if n_members < 1:
        raise ValueError(f"ensemble size must be ≥ 1, got {n_members}")
    return jax.vmap(lambda k: mlp_init(k, sizes, dtype))(jax.random.split(key, n_members))


def ensemble_apply(params, x):
    """x (..., in) → (E, ..., out): every member on the same input."""
    return jax.vmap(lambda p: mlp_apply(p, x))(params)


def n_params(params) -> int:
    return sum(int(l.size) for l in jax.tree_util.tree_leaves(params))


class Normaliser(NamedTuple):
    """Mean/std of the model's inputs (z, u) (5,) and outputs Δz (3,) (Sec. 2.3 item 3)."""

    in_mean: jax.Array
    in_std: jax.Array
    out_mean: jax.Array
    out_std: jax.Array


def normaliser_from_data(z, u, z_next, floor=1e-6) -> Normaliser:
    """Statistics of measured transitions z (n, 3), u (n, 2), z_next (n, 3)."""
    zu = jnp.concatenate([z, u], axis=-1)
    dz = z_next - z
    return Normaliser(zu.mean(0), jnp.maximum(zu.std(0), floor), dz.mean(0), jnp.maximum(dz.std(0), floor))


def normaliser_from_task(u_min, u_max, dt_hl: float, dtype=None) -> Normaliser:
    """The 'rough estimate from knowledge of the task' (Sec. 2.3 item 3): z = [ẋ, x, f_h] about
    [0 ± 0.3 m/s, 0.5 ± 0.12 m, 0 ± 8 N], u uniform in its box, Δz over Δ of the same order."""
    dtype = dtype or jnp.zeros(()).dtype
    u_min, u_max = jnp.asarray(u_min, dtype), jnp.asarray(u_max, dtype)
    in_mean = jnp.concatenate([jnp.array([0.0, 0.5, 0.0], dtype), 0.5 * (u_min + u_max)])
    in_std = jnp.concatenate([jnp.array([0.3, 0.12, 8.0], dtype), (u_max - u_min) / jnp.sqrt(12.0)])
    out_std = jnp.array([0.3, 0.3 * dt_hl, 8.0], dtype)
    return Normaliser(in_mean, in_std, jnp.zeros(3, dtype), out_std)


def model_delta(params, norm: Normaliser, z, u):
    """Δz (E, ..., 3) predicted by every member for z (..., 3), u (..., 2) (raw units), eq. (8)."""
    x = (jnp.concatenate([z, u], axis=-1) - norm.in_mean) / norm.in_std
    return ensemble_apply(params, x) * norm.out_std + norm.out_mean


def ensemble_rollout(params, norm: Normaliser, z0, seqs):
    """Every member rolled out on its own from z0 (3,) under input sequences seqs (S, H, 2) by (8),
    z_{k+1} = z_k + f̌(z_k, u_k) → (H, E, S, 3), the states z_1 … z_H. Members × samples form one
    batched product per layer, (E, S, in) @ (E, in, out), at every horizon step."""
    E = jax.tree_util.tree_leaves(params)[0].shape[0]
    S = seqs.shape[0]

    def step(z, u):  # z (E, S, 3), u (S, 2)
        x = (jnp.concatenate([z, jnp.broadcast_to(u, (E, S, 2))], axis=-1) - norm.in_mean) / norm.in_std
        z1 = z + jax.vmap(mlp_apply)(params, x) * norm.out_std + norm.out_mean
        return z1, z1

    return jax.lax.scan(step, jnp.broadcast_to(z0, (E, S, 3)), jnp.swapaxes(seqs, 0, 1))[1]


def actor_apply(params, norm: Normaliser, z, u_min, u_max):
    """ū = tanh(MLP(ẑ)) · u_std + u_avr, eq. (67)-(71); z (..., 3) → (..., 2)."""
    zn = (z - norm.in_mean[:3]) / norm.in_std[:3]
    u_nm = mlp_apply(params, zn, out=jnp.tanh)
    return u_nm * (u_max - u_min) / 2.0 + (u_max + u_min) / 2.0


def critic_apply(params, norm: Normaliser, z, u):
    """Q̄(z, u), eq. (77); (..., 3), (..., 2) → (...)."""
    x = (jnp.concatenate([z, u], axis=-1) - norm.in_mean) / norm.in_std
    return mlp_apply(params, x)[..., 0]
