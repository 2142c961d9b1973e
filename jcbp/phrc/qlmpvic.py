"""Q-LMPVIC (Roveda et al. 2022, Sec. 2.3-2.8, Alg. 1-3): an ensemble model of the human-robot
interaction, a Lyapunov-constrained MPC solved by an actor-critic Q-learning scheme with a light CEM.

The high-level input is u = [x̃_d, ζ̃] (setpoint [m], damping ratio, see testbed.py), bounded by
u_min = [0.3, 0.1], u_max = [0.7, 5.0] (Sec. 3.4.4).

Two jitted entry points (make them with `jitted(cfg)`):
- `act(agent, z)`: Alg. 3 lines 6-7, the actor's output (67)-(69) is applied. With
  `QConfig.project_applied` (not in the paper) it is first projected onto Ū(z) of (87).
- `train(agent, batch, key)`: one training block of Alg. 3 lines 9-19 on N_h transitions: the model
  update (9) (Adam), the critic Bellman update (78)-(81) per transition (SGD), CEM (Alg. 2) inside Ū
  from every z_{n+1}, and the actor update (73)-(75) towards the CEM action (Adam, lr 1e-4, 5e-5
  when operator and robot do not interact, Sec. 2.8 / 3.4.3).

`QConfig` holds every switch a comparison needs (one configuration, no code forks): `lyapunov` (Ū of
(87) or U in the CEM), `project_applied`, `sontag_band` (clip Sontag's h to a band first), `gamma`
(the critic's discount; (79) is undiscounted) and `cem_gamma` (Tab. 1's γ = 0.9, listed under CEM,
weighting the horizon of (82)). Choices the paper leaves open are listed in jcbp/phrc/README.md.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import optax

from . import models, sontag
from .cem import CEMConfig, cem


@dataclasses.dataclass(frozen=True)
class QConfig:
    """Hashable (a jit-static closure); every field is a number, tuple or flag."""

    model_hidden: tuple = (512,) * 5  # Tab. 1
    ensemble: int = 2
    actor_hidden: tuple = (64, 64)  # (67): three linear layers A₁ 64×3, A₂ 64×64, A₃ 2×64 (Tab. 1's "3 layers")
    critic_hidden: tuple = (128, 128)  # (77): C₁ 128×5, C₂ 128×128, C₃ 1×128
    lr_model: float = 1e-3  # Sec. 3.4.3
    lr_critic: float = 1e-3
    lr_actor: float = 1e-4
    lr_actor_idle: float = 5e-5
    gamma: float = 1.0  # critic discount: (79) is undiscounted
    cem_gamma: float = 0.9  # Tab. 1 (CEM): weight γ^k of the k-th step of (82)
    n_h: int = 5  # buffer N_h
    u_min: tuple = (0.3, 0.1)
    u_max: tuple = (0.7, 5.0)
    p1: float = sontag.P1
    p2: float = sontag.P2
    cem: CEMConfig = CEMConfig()
    dt_hl: float = 0.167  # Δ [s]
    force_scale: float = 10.0  # [N] cost normalisation r = (f_h / force_scale)²
    value_scale: float = 10.0  # Q̄ = value_scale · critic network output (targets of order 1)
    idle_force: float = 0.0  # [N] measured |f_h| at or below: no interaction (actor lr_actor_idle);
    #                          z's f_h is already dead-banded, so 0 means "inside the deadband"
    model_epochs: int = 1  # Adam steps on the buffer per training block
    critic_clip: float = 1.0  # global-norm clip of the critic's SGD step
    lyapunov: bool = True  # Ū = U ∩ L_U (87) in the CEM; False: Ū = U (ablation)
    project_applied: bool = False  # also project the applied action onto Ū (not in Alg. 3)
    sontag_band: tuple | None = None  # ((h1_lo, h2_lo), (h1_hi, h2_hi)): clip h (31) before (87)

    def __post_init__(self):
        if len(self.u_min) != 2 or len(self.u_max) != 2 or any(a >= b for a, b in zip(self.u_min, self.u_max)):
            raise ValueError(f"u_min {self.u_min} must be < u_max {self.u_max}, two inputs")
        if self.n_h < 1 or self.ensemble < 1 or not 0 < self.gamma <= 1 or not 0 < self.cem_gamma <= 1:
            raise ValueError("n_h ≥ 1, ensemble ≥ 1, 0 < γ ≤ 1 and 0 < cem_gamma ≤ 1 needed")
        if self.value_scale <= 0:
            raise ValueError(f"value_scale must be > 0, got {self.value_scale}")
        if self.sontag_band is not None and (
            len(self.sontag_band) != 2
            or any(len(b) != 2 for b in self.sontag_band)
            or any(a > b for a, b in zip(*self.sontag_band))
        ):
            raise ValueError(f"sontag_band must be ((lo1, lo2), (hi1, hi2)) with lo ≤ hi, got {self.sontag_band}")

    def small(self, **kw) -> "QConfig":
        """Reduced networks for tests/CPU experiments (the claims that do not depend on Tab. 1 sizes)."""
        d = dict(model_hidden=(32, 32), actor_hidden=(16, 16), critic_hidden=(16, 16))
        d.update(kw)
        return dataclasses.replace(self, **d)


class Agent(NamedTuple):
    model: tuple
    model_opt: optax.OptState
    actor: tuple
    actor_opt: optax.OptState
    critic: tuple
    critic_opt: optax.OptState
    norm: models.Normaliser


def _opts(cfg: QConfig):
    """Adam (model), Adam with a settable rate (actor), SGD (critic) — Sec. 3.4.3. The critic's SGD
    step is clipped to global norm `critic_clip` (our stabilisation: without it the bootstrapped
    targets diverged to NaN within a few sessions at lr 1e-3)."""
    return (
        optax.adam(cfg.lr_model),
        optax.inject_hyperparams(optax.adam)(learning_rate=cfg.lr_actor),
        optax.chain(optax.clip_by_global_norm(cfg.critic_clip), optax.sgd(cfg.lr_critic)),
    )


def _all_finite(tree):
    return jnp.all(jnp.stack([jnp.all(jnp.isfinite(l)) for l in jax.tree_util.tree_leaves(tree)]))


def _keep_finite(new, old):
    """new if every leaf is finite, else old (a non-finite update is dropped, and reported)."""
    ok = _all_finite(new)
    return jax.tree_util.tree_map(lambda n, o: jnp.where(ok, n, o), new, old), ok


def init(key, cfg: QConfig, norm: models.Normaliser | None = None, dtype=None) -> Agent:
    """Fresh networks; norm defaults to the task-knowledge estimate."""
    dtype = dtype or jnp.zeros(()).dtype
    norm = norm if norm is not None else models.normaliser_from_task(cfg.u_min, cfg.u_max, cfg.dt_hl, dtype)
    km, ka, kc = jax.random.split(key, 3)
    model = models.ensemble_init(km, cfg.ensemble, (5, *cfg.model_hidden, 3), dtype)
    actor = models.mlp_init(ka, (3, *cfg.actor_hidden, 2), dtype)
    critic = models.mlp_init(kc, (5, *cfg.critic_hidden, 1), dtype)
    om, oa, oc = _opts(cfg)
    return Agent(model, om.init(model), actor, oa.init(actor), critic, oc.init(critic), norm)


def _bounds(cfg, dtype):
    return jnp.asarray(cfg.u_min, dtype), jnp.asarray(cfg.u_max, dtype)


def mean_delta(agent: Agent, z, u):
    """Ensemble-mean Δz (..., 3)."""
    return models.model_delta(agent.model, agent.norm, z, u).mean(0)


def lyapunov_box(agent: Agent, z, cfg: QConfig):
    """Ū(z) of (87) from the learned model: lo, hi, h, b (each (..., 2))."""
    u_min, u_max = _bounds(cfg, z.dtype)
    band = None if cfg.sontag_band is None else tuple(jnp.asarray(b, z.dtype) for b in cfg.sontag_band)
    return sontag.lyapunov_box(
        lambda zz, uu: mean_delta(agent, zz, uu), z, u_min, u_max, cfg.dt_hl, cfg.p1, cfg.p2, band
    )


def actor(agent: Agent, z, cfg: QConfig):
    u_min, u_max = _bounds(cfg, z.dtype)
    return models.actor_apply(agent.actor, agent.norm, z, u_min, u_max)


def act(agent: Agent, z, cfg: QConfig):
    """The high-level step (Alg. 3 lines 6-7): the actor's u (2,) for the measured z (3,); with
    `project_applied` clipped to Ū(z) of (87) (U when `lyapunov` is off, which the actor meets anyway).
    Also the action of the SARSA target (Alg. 3 line 13), so the critic learns the applied policy."""
    u = actor(agent, z, cfg)
    if cfg.project_applied and cfg.lyapunov:
        lo, hi, _, _ = lyapunov_box(agent, z, cfg)
        u = jnp.clip(u, lo, hi)
    return u


def critic_value(critic, norm, z, u, cfg: QConfig):
    """Q̄ (77) in cost units: value_scale × the network's output."""
    return models.critic_apply(critic, norm, z, u) * cfg.value_scale


def stage_cost(z, cfg: QConfig):
    """r = (f_h / f_scale)² (17) with f_h = z[2]."""
    return (z[..., 2] / cfg.force_scale) ** 2


def critic_target(agent: Agent, critic, z1, cfg: QConfig):
    """Bellman target (79) for a transition into z1: r(z1) + γ Q̄(z1, ū(z1)) with ū the applied policy
    (Alg. 3 lines 13-15); γ = 1 as (79) is written."""
    return stage_cost(z1, cfg) + cfg.gamma * critic_value(critic, agent.norm, z1, act(agent, z1, cfg), cfg)


def actor_learning_rate(f_h, cfg: QConfig):
    """Sec. 2.8 / 3.4.3: lr_actor while operator and robot interact (measured |f_h| > idle_force), else
    lr_actor_idle. f_h is the dead-banded measurement of z, so idle_force = 0 is the deadband itself."""
    return jnp.where(jnp.abs(f_h) > cfg.idle_force, cfg.lr_actor, cfg.lr_actor_idle)


def mpc_cost(agent: Agent, z0, seqs, cfg: QConfig):
    """Cost (82) of sequences (S, H, 2) from z0 (3,): Σ_{k=1}^{H-1} γ_c^{k-1} r(z_k) + γ_c^{H-1} Q̄(z_{H-1}, u_{H-1}),
    γ_c = cem_gamma, each ensemble member rolled out on its own, costs averaged over members. → (S,)."""
    H = seqs.shape[1]
    disc = cfg.cem_gamma ** jnp.arange(H, dtype=z0.dtype)
    if H > 1:
        zs = models.ensemble_rollout(agent.model, agent.norm, z0, seqs[:, : H - 1])  # (H-1, E, S, 3)
        run = jnp.einsum("k,kes->es", disc[: H - 1], stage_cost(zs, cfg))
        z_last = zs[-1]
    else:
        run, z_last = 0.0, jnp.broadcast_to(z0, (agent.model[0][0].shape[0], seqs.shape[0], 3))
    term = critic_value(
        agent.critic, agent.norm, z_last, jnp.broadcast_to(seqs[:, H - 1], z_last.shape[:-1] + (2,)), cfg
    )
    return (run + disc[H - 1] * term).mean(0)


def cem_action(agent: Agent, z0, key, cfg: QConfig, with_cost: bool = False):
    """ū̄ of (72)/(82) by CEM inside Ū(z0) (U without `lyapunov`): first input of the best sequence (2,)."""
    u_min, u_max = _bounds(cfg, z0.dtype)
    lo, hi = lyapunov_box(agent, z0, cfg)[:2] if cfg.lyapunov else (u_min, u_max)
    H = cfg.cem.horizon
    mean = jnp.broadcast_to(actor(agent, z0, cfg), (H, 2))
    std = jnp.broadcast_to((u_max - u_min) / 4.0, (H, 2))
    best, cost, _ = cem(lambda s: mpc_cost(agent, z0, s, cfg), mean, std, lo, hi, key, cfg.cem)
    return (best[0], cost) if with_cost else best[0]


class Batch(NamedTuple):
    """N_h transitions (z_n, u_n, z_{n+1}): (N_h, 3), (N_h, 2), (N_h, 3)."""

    z: jax.Array
    u: jax.Array
    z_next: jax.Array


def model_loss(model, norm, b: Batch):
    """E_m (9) in normalised Δz units, summed over members, mean over transitions."""
    pred = models.model_delta(model, norm, b.z, b.u)
    e = (b.z_next - b.z - pred) / norm.out_std
    return 0.5 * jnp.sum(e**2, -1).mean(-1).sum()


def model_steps(model, opt_state, norm, b: Batch, opt, epochs: int):
    """`epochs` optimiser steps of the ensemble on the batch (one lax.scan); a non-finite result
    keeps the previous weights. Returns (model, opt_state, losses (epochs,), finite)."""

    def mstep(carry, _):
        m, st = carry
        loss, g = jax.value_and_grad(model_loss)(m, norm, b)
        upd, st = opt.update(g, st, m)
        return (optax.apply_updates(m, upd), st), loss

    (new, new_state), losses = jax.lax.scan(mstep, (model, opt_state), None, epochs)
    (new, new_state), ok = _keep_finite((new, new_state), (model, opt_state))
    return new, new_state, losses, ok


def critic_steps(agent: Agent, b: Batch, cfg: QConfig):
    """Alg. 3 lines 11-16: one SGD step of the critic per transition, in acquisition order, towards
    the target (79). Returns (agent, losses (N_h,), finite)."""
    oc = _opts(cfg)[2]

    def cstep(carry, tr):
        c, s = carry
        z, u, z1 = tr
        target = jax.lax.stop_gradient(critic_target(agent, c, z1, cfg))  # (79)
        # E_c (78), measured in the network's output units (÷ value_scale)
        loss, g = jax.value_and_grad(
            lambda cc: 0.5 * ((critic_value(cc, agent.norm, z, u, cfg) - target) / cfg.value_scale) ** 2
        )(c)
        upd, s = oc.update(g, s, c)
        return (optax.apply_updates(c, upd), s), loss

    (critic, critic_opt), losses = jax.lax.scan(cstep, (agent.critic, agent.critic_opt), (b.z, b.u, b.z_next))
    (critic, critic_opt), ok = _keep_finite((critic, critic_opt), (agent.critic, agent.critic_opt))
    return agent._replace(critic=critic, critic_opt=critic_opt), losses, ok


def cem_targets(agent: Agent, z_next, key, cfg: QConfig):
    """Alg. 3 line 18 for every z_{n+1} (N_h, 3) at once: the CEM actions (N_h, 2) and their costs (N_h,)."""
    return jax.vmap(lambda z1, k: cem_action(agent, z1, k, cfg, True))(z_next, jax.random.split(key, z_next.shape[0]))


def actor_steps(agent: Agent, z_next, targets, cfg: QConfig):
    """Alg. 3 line 19: one Adam step of the actor per transition towards its CEM action, E_a (73)-(75)
    in the normalised units of the tanh output; lr by `actor_learning_rate`. Returns (agent, losses, finite)."""
    oa = _opts(cfg)[1]
    u_min, u_max = _bounds(cfg, z_next.dtype)
    half = (u_max - u_min) / 2.0

    def astep(carry, tr):
        a, s = carry
        z1, ut = tr
        lr = actor_learning_rate(z1[2], cfg)
        s = s._replace(
            hyperparams={**s.hyperparams, "learning_rate": jnp.asarray(lr, s.hyperparams["learning_rate"].dtype)}
        )

        def loss_fn(aa):
            ua = models.actor_apply(aa, agent.norm, z1, u_min, u_max)
            return 0.5 * jnp.sum(((ua - ut) / half) ** 2)

        loss, g = jax.value_and_grad(loss_fn)(a)
        upd, s = oa.update(g, s, a)
        return (optax.apply_updates(a, upd), s), loss

    (act_p, actor_opt), losses = jax.lax.scan(astep, (agent.actor, agent.actor_opt), (z_next, targets))
    (act_p, actor_opt), ok = _keep_finite((act_p, actor_opt), (agent.actor, agent.actor_opt))
    return agent._replace(actor=act_p, actor_opt=actor_opt), losses, ok


def train(agent: Agent, b: Batch, key, cfg: QConfig):
    """One training block (Alg. 3 lines 9-19): model (line 10), critic (11-16), CEM targets and actor
    (17-19), each part on the result of the one before. Returns (agent, info dict of scalars)."""
    model, model_opt, mloss, ok_m = model_steps(
        agent.model, agent.model_opt, agent.norm, b, _opts(cfg)[0], cfg.model_epochs
    )
    agent = agent._replace(model=model, model_opt=model_opt)
    agent, closs, ok_c = critic_steps(agent, b, cfg)
    targets, cem_cost = cem_targets(agent, b.z_next, key, cfg)
    agent, aloss, ok_a = actor_steps(agent, b.z_next, targets, cfg)
    info = {
        "model_loss": mloss[-1],
        "critic_loss": closs.mean(),
        "actor_loss": aloss.mean(),
        "finite": jnp.stack([ok_m, ok_c, ok_a, jnp.all(jnp.isfinite(cem_cost))]),
    }  # model, critic, actor update kept; CEM costs finite
    return agent, info


@functools.cache
def jitted(cfg: QConfig):
    """(act, train) jitted for this configuration (cached: one compilation per config and shape)."""
    return jax.jit(functools.partial(act, cfg=cfg)), jax.jit(functools.partial(train, cfg=cfg))


def fit_model(
    agent: Agent,
    z,
    u,
    z_next,
    key,
    cfg: QConfig,
    epochs: int = 200,
    batch: int = 256,
    lr=None,
    z_test=None,
    u_test=None,
    zn_test=None,
):
    """Offline (pre-)training of the ensemble on recorded transitions (Fig. 6): minibatch Adam.
    Returns (agent, train losses (epochs,), test losses (epochs,) or None)."""
    opt = optax.adam(lr or cfg.lr_model)
    n = z.shape[0]
    bs = min(batch, n)
    steps = max(n // bs, 1)
    has_test = z_test is not None
    if not has_test:
        z_test, u_test, zn_test = z[:1], u[:1], z_next[:1]

    @jax.jit
    def run(model, key, z, u, z_next, z_test, u_test, zn_test):
        def epoch(carry, k):
            m, s = carry
            perm = jax.random.permutation(k, n)[: steps * bs].reshape(steps, bs)

            def step(c, idx):
                m, s = c
                loss, g = jax.value_and_grad(model_loss)(m, agent.norm, Batch(z[idx], u[idx], z_next[idx]))
                upd, s = opt.update(g, s, m)
                return (optax.apply_updates(m, upd), s), loss

            (m, s), losses = jax.lax.scan(step, (m, s), perm)
            test = model_loss(m, agent.norm, Batch(z_test, u_test, zn_test))
            return (m, s), (losses.mean(), test)

        (m, _), (tr, te) = jax.lax.scan(epoch, (model, opt.init(model)), jax.random.split(key, epochs))
        return m, tr, te

    model, tr, te = run(agent.model, key, z, u, z_next, z_test, u_test, zn_test)
    return agent._replace(model=model, model_opt=optax.adam(cfg.lr_model).init(model)), tr, (te if has_test else None)
