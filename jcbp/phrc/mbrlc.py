"""MBRLC baseline (Roveda et al. 2020, J. Intell. Robot. Syst. 100:417-433) as the Q-LMPVIC paper
describes it (Roveda et al. 2022, Sec. 1.2): an ensemble of ANNs learns the interaction dynamics and is
kept updated during the task; an MPC solved by CEM at *every* control step optimises the impedance
*stiffness and damping* to minimise the predicted interaction force; "the impedance control setpoint
update law is predefined, and its optimization is not considered"; no stability constraint.

Inputs u = [K_r, ζ_r]: stiffness in [200, 1000] N/m around the nominal 500 N/m (our range; the
authors' public code uses [50, 5000]), damping ratio in [0.1, 5.0] (the Q-LMPVIC range).
The 2022 paper does not write the predefined law out. `setpoint_gain` c_sp sets it,
x_d = clip(x + c_sp f_h / K_r, walls):
- c_sp = 0 (default, `MConfig()`): the setpoint is the measured position at every step — a law
  with nothing optimised or added, so the robot moves only by the human's own force against the
  optimised K and D (the reading we take as the paper's baseline);
- c_sp = 1 (`MConfig().assist()`, reported as "mbrlc_assist"): the spring adds the measured force
  once more along the intended direction (the human's push is doubled) — the stronger variant this
  package used before; not what the paper describes.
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
    setpoint_gain: float = 0.0  # c_sp of x_d = x + c_sp f_h / K (0: the paper's predefined law, see above)
    wall_low: float = 0.3
    wall_high: float = 0.7
    cem: CEMConfig = CEMConfig()
    dt_hl: float = 0.167
    force_scale: float = 10.0
    model_epochs: int = 1

    def __post_init__(self):
        if any(a >= b for a, b in zip(self.u_min, self.u_max)) or min(self.u_min[0], self.u_max[0]) <= 0:
            raise ValueError(f"MBRLC: need 0 < u_min < u_max, got {self.u_min}, {self.u_max}")

    def assist(self, gain: float = 1.0) -> "MConfig":
        """The stronger, non-paper variant: x_d = x + gain · f_h / K (gain 1 doubles the human's push)."""
        return dataclasses.replace(self, setpoint_gain=gain)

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
    """The predefined setpoint law x_d = clip(x + c_sp f_h / K, walls) [m]; z = [ẋ, x, f_h], K [N/m]."""
    return jnp.clip(z[1] + cfg.setpoint_gain * z[2] / stiffness, cfg.wall_low, cfg.wall_high)


def mpc_cost(agent: MAgent, z0, seqs, cfg: MConfig):
    """Σ_{k=1}^{H} γ^{k-1} (f_h,k / f_scale)² over the horizon, members rolled out separately, averaged. (S,)"""
    zs = models.ensemble_rollout(agent.model, agent.norm, z0, seqs)  # (H, E, S, 3)
    disc = cfg.gamma ** jnp.arange(seqs.shape[1], dtype=z0.dtype)
    return jnp.einsum("k,kes->s", disc, (zs[..., 2] / cfg.force_scale) ** 2) / zs.shape[1]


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
    model, mo, loss, ok = model_steps(
        agent.model, agent.model_opt, agent.norm, b, optax.adam(cfg.lr_model), cfg.model_epochs
    )
    return agent._replace(model=model, model_opt=mo), {"model_loss": loss[-1], "finite": ok}


@functools.cache
def jitted(cfg: MConfig):
    return jax.jit(functools.partial(act, cfg=cfg)), jax.jit(functools.partial(train, cfg=cfg))
