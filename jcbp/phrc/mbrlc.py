"""MBRLC baseline (Roveda et al. 2020, J. Intell. Robot. Syst. 100:417-433, as described in Roveda et
al. 2022, Sec. 1.2 and 1.3): an ensemble of ANNs learns the interaction dynamics; an MPC solved by CEM
at *every* high-level step chooses the impedance stiffness and damping minimising the predicted
interaction force; the setpoint follows a predefined update law, no Lyapunov constraint.

Inputs u = [K_r, ζ_r]: stiffness in [200, 1000] N/m around the nominal 500 N/m (our range), damping
ratio in [0.1, 5.0] (the Q-LMPVIC range). The predefined setpoint law (our reading: the 2020 paper is
not in this repository) places the setpoint where the robot's spring adds the measured human force
once more along the intended direction, x_d = clip(x + c_sp f_h / K_r, walls), c_sp = 1.
Same ensemble, normalisation, CEM settings and model updates (every N_h steps) as Q-LMPVIC, so the
comparison isolates the controller structure."""

from __future__ import annotations

import dataclasses
import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import optax

from . import models
from .cem import CEMConfig, cem
from .qlmpvic import Batch, model_steps


@dataclasses.dataclass(frozen=True)
class MConfig:
    model_hidden: tuple = (512,) * 5
    ensemble: int = 2
    lr_model: float = 1e-3
    gamma: float = 0.9
    n_h: int = 5
    u_min: tuple = (200.0, 0.1)  # [N/m], ratio
    u_max: tuple = (1000.0, 5.0)
    setpoint_gain: float = 1.0  # c_sp
    wall_low: float = 0.3
    wall_high: float = 0.7
    cem: CEMConfig = CEMConfig()
    dt_hl: float = 0.167
    force_scale: float = 10.0
    model_epochs: int = 1

    def __post_init__(self):
        if any(a >= b for a, b in zip(self.u_min, self.u_max)) or min(self.u_min[0], self.u_max[0]) <= 0:
            raise ValueError(f"MBRLC: need 0 < u_min < u_max, got {self.u_min}, {self.u_max}")

    def small(self, **kw) -> "MConfig":
        d = dict(model_hidden=(32, 32))
        d.update(kw)
        return dataclasses.replace(self, **d)


class MAgent(NamedTuple):
    model: tuple
    model_opt: optax.OptState
    norm: models.Normaliser


def init(key, cfg: MConfig, norm: models.Normaliser | None = None, dtype=None) -> MAgent:
    dtype = dtype or jnp.zeros(()).dtype
    norm = norm if norm is not None else models.normaliser_from_task(cfg.u_min, cfg.u_max, cfg.dt_hl, dtype)
    model = models.ensemble_init(key, cfg.ensemble, (5, *cfg.model_hidden, 3), dtype)
    return MAgent(model, optax.adam(cfg.lr_model).init(model), norm)


def setpoint(z, stiffness, cfg: MConfig):
    """The predefined setpoint law x_d = clip(x + c_sp f_h / K, walls)."""
    return jnp.clip(z[1] + cfg.setpoint_gain * z[2] / stiffness, cfg.wall_low, cfg.wall_high)


def mpc_cost(agent: MAgent, z0, seqs, cfg: MConfig):
    """Σ_k γ^k (f_h,k+1 / f_scale)² over the horizon, members rolled out separately, averaged. (S,)"""
    H = seqs.shape[1]

    def member(p):
        def step(z, u):
            z1 = z + models.model_delta(jax.tree_util.tree_map(lambda l: l[None], p), agent.norm, z, u)[0]
            return z1, z1

        zs = jax.lax.scan(step, jnp.broadcast_to(z0, (seqs.shape[0], 3)), jnp.swapaxes(seqs, 0, 1))[1]
        return jnp.einsum("k,ks->s", cfg.gamma ** jnp.arange(H, dtype=z0.dtype), (zs[..., 2] / cfg.force_scale) ** 2)

    return jax.vmap(member)(agent.model).mean(0)


def act(agent: MAgent, z, key, cfg: MConfig):
    """CEM at every step: u = [K, ζ] (2,)."""
    lo, hi = jnp.asarray(cfg.u_min, z.dtype), jnp.asarray(cfg.u_max, z.dtype)
    H = cfg.cem.horizon
    mean = jnp.broadcast_to((lo + hi) / 2, (H, 2))
    std = jnp.broadcast_to((hi - lo) / 4, (H, 2))
    best, _, _ = cem(lambda s: mpc_cost(agent, z, s, cfg), mean, std, lo, hi, key, cfg.cem)
    return best[0]


def train(agent: MAgent, b: Batch, key, cfg: MConfig):
    """Model update on the buffer (Adam)."""
    model, mo, loss, ok = model_steps(agent.model, agent.model_opt, agent.norm, b, optax.adam(cfg.lr_model),
                                    cfg.model_epochs)
    return agent._replace(model=model, model_opt=mo), {"model_loss": loss[-1], "finite": ok}


@functools.cache
def jitted(cfg: MConfig):
    return jax.jit(functools.partial(act, cfg=cfg)), jax.jit(functools.partial(train, cfg=cfg))
