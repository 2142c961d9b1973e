"""MBRLC baseline (Roveda et al. 2020, J. Intell. Robot. Syst. 100:417-433, ref. [20] of the Q-LMPVIC
paper) as the 2022 paper describes it and as the authors' public code runs it.

The 2022 paper (Sec. 1, the paragraph on [20]) says: an ensemble of *five* ANNs learns the interaction
dynamics and is kept updated during the task; an MPC solved by CEM at every control step optimises the
impedance *damping and stiffness* to minimise the human's force; "the impedance control setpoint update
law is predefined, and its optimization is not considered"; no stability constraint. It does not write
the setpoint law out, nor say on which axis the optimised impedance acts. Each choice below, and its source:

- `ensemble = 5`: the paper, Sec. 1 ("an ensemble of five ANNs"). The authors' comparison script
  (github.com/Andrea8Testa/Laboratorio, Package/MBRL_controller_confronto.py) builds 2 networks
  (`num_ensembles = 2`); Sec. 2.3 item 1 says the size was chosen "from 2 to 5" — we take the paper's 5.
- `setpoint_rate = "tick"`, `setpoint_gain = -0.1`: the setpoint recomputed at every 1 kHz tick from that
  tick's dead-banded force, x_d = x - 0.1 f_h / K_z. Source: the authors' low-level controller
  (franka_example_controllers/src/cartesian_impedance_MBRL_controller.cpp, `update()`: the z setpoint is
  set from the impedance's own position and the dead-banded external force at every call of the 1 kHz
  loop, with K_z the translational stiffness); read there for this package, not stated in the paper.
  With f_ext the force on the robot, the spring then adds K (x_d - x) = -0.1 f_h: the robot is a
  mass-damper driven by 0.9 f_h. The code also clips x_d to [0.35, 0.65] in its own frame; we clip to the
  testbed's walls (`wall_low`, `wall_high`), as the frames are not known to match.
- `impedance_axis = "rotation"`: the CEM's K and ζ are written into the impedance's first *rotational*
  axis (index 3 of the 6 × 6 stiffness/damping matrices in the same `update()`), so z keeps K = 500 N/m
  and ζ = 0.7 (`z_stiffness`, `z_damping_ratio`, Sec. 3.4.1's values). The paper cannot confirm this (it
  says only that stiffness and damping are optimised; the Python script's comment says "in z direction"):
  `impedance_axis = "z"` (variant `mbrlc_z`) applies them on z instead, the paper's text.
- CEM once per high-level step Δ = 167 ms (6 Hz; the script's `rospy.Rate(6)`), the same step as
  Q-LMPVIC's; inputs u = [K, ζ], K ∈ [200, 1000] N/m around the nominal 500 N/m (ours; the code uses
  [50, 5000]), ζ ∈ [0.1, 5.0] (the code's range). Cost Σ γ^k (f_h / 10 N)² (the code: Σ 3 |f_h|).
- Same normalisation, CEM settings (Tab. 1: 16 samples, 3 iterations, 4 elites, horizon 7; the script:
  5 iterations, 8 elites) and model updates every N_h = 5 steps as Q-LMPVIC, so the comparison isolates
  the controller structure.

Named variants (`MConfig` methods): `.held()` — this package's former law, x_d = x held for the whole Δ,
K and ζ on z (reported as "mbrlc_hold"); `.assist()` — held x_d = x + f_h / K (the human's push doubled,
"mbrlc_assist"), neither what the paper nor the code does."""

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

SETPOINT_RATES = ("tick", "hold")
AXES = ("rotation", "z")


@dataclasses.dataclass(frozen=True)
class MConfig:
    model_hidden: tuple = (512,) * 5
    ensemble: int = 5  # Sec. 1: five ANNs (the authors' comparison script: 2)
    lr_model: float = 1e-3
    gamma: float = 0.9
    n_h: int = 5
    u_min: tuple = (200.0, 0.1)  # [N/m], ratio
    u_max: tuple = (1000.0, 5.0)
    setpoint_gain: float = -0.1  # c of x_d = x + c f_h / K_z (the authors' controller: -0.1)
    setpoint_rate: str = "tick"  # "tick": recomputed at 1 kHz (the authors' code); "hold": held over Δ
    impedance_axis: str = "rotation"  # where the CEM's K, ζ act: "rotation" (the code) or "z" (the text)
    z_stiffness: float = 500.0  # [N/m] K on z when the CEM's K goes to the rotation (Sec. 3.4.1)
    z_damping_ratio: float = 0.7  # ζ on z then (Sec. 3.4.1: non-optimised DoFs)
    wall_low: float = 0.3
    wall_high: float = 0.7
    cem: CEMConfig = CEMConfig()
    dt_hl: float = 0.167
    force_scale: float = 10.0
    model_epochs: int = 1

    def __post_init__(self):
        if any(a >= b for a, b in zip(self.u_min, self.u_max)) or min(self.u_min[0], self.u_max[0]) <= 0:
            raise ValueError(f"MBRLC: need 0 < u_min < u_max, got {self.u_min}, {self.u_max}")
        if self.setpoint_rate not in SETPOINT_RATES:
            raise ValueError(f"MBRLC: setpoint_rate must be one of {SETPOINT_RATES}, got {self.setpoint_rate!r}")
        if self.impedance_axis not in AXES:
            raise ValueError(f"MBRLC: impedance_axis must be one of {AXES}, got {self.impedance_axis!r}")
        if self.ensemble < 1 or self.z_stiffness <= 0 or self.z_damping_ratio <= 0:
            raise ValueError("MBRLC: ensemble ≥ 1, z_stiffness > 0 and z_damping_ratio > 0 needed")

    def held(self) -> MConfig:
        """This package's former law: x_d = x held over the whole Δ = 167 ms, the CEM's K and ζ on z."""
        return dataclasses.replace(self, setpoint_gain=0.0, setpoint_rate="hold", impedance_axis="z")

    def assist(self, gain: float = 1.0) -> MConfig:
        """Held x_d = x + gain · f_h / K, K and ζ on z (gain 1 doubles the human's push); not the paper's."""
        return dataclasses.replace(self.held(), setpoint_gain=gain)

    @property
    def tick_gain(self) -> float | None:
        """The testbed's per-tick setpoint gain (testbed.interval), None when the setpoint is held."""
        return self.setpoint_gain if self.setpoint_rate == "tick" else None

    def small(self, **kw) -> MConfig:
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
    """The predefined setpoint law x_d = clip(x + c f_h / K, walls) [m]; z = [ẋ, x, f_h], K [N/m].
    With `setpoint_rate = "tick"` the testbed evaluates the same law at every 1 kHz tick
    (testbed.interval's tick_gain); this value is then the one at the start of the step (logged)."""
    return jnp.clip(z[1] + cfg.setpoint_gain * z[2] / stiffness, cfg.wall_low, cfg.wall_high)


def impedance(u, z, cfg: MConfig):
    """(x_d [m], K_z [N/m], ζ_z) on the controlled axis z for the CEM's u = [K, ζ]: with
    `impedance_axis = "rotation"` u acts on a rotational axis the 1-DoF testbed does not have, and z
    keeps (z_stiffness, z_damping_ratio)."""
    if cfg.impedance_axis == "z":
        K, zeta = u[0], u[1]
    else:
        K, zeta = jnp.asarray(cfg.z_stiffness, u.dtype), jnp.asarray(cfg.z_damping_ratio, u.dtype)
    return setpoint(z, K, cfg), K, zeta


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
