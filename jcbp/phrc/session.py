"""Closed-loop sessions: a controller at the high level (Δ = substeps · dt), the 1 kHz testbed below,
online training every N_h steps (Alg. 3), all in one `lax.scan` so sessions of a population run
batched under `vmap` (one user per lane, the same answer as alone).

A controller is three pure functions over its own state pytree:
  act(cstate, z, key) → u (2,)   the high-level input (what the model learns with)
  impedance(u, z) → (x_d [m], K [N/m], ζ)
  train(cstate, Batch, key) → (cstate, info)
and optionally diag(cstate, z) → (4,), logged per high-level step (Q-LMPVIC: the box Ū(z) of (87),
[lo₁, lo₂, hi₁, hi₂], from the model in use at that step).
"""

from __future__ import annotations

import functools
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp

from . import human as hm
from . import mbrlc, qlmpvic
from . import testbed as tbm
from .qlmpvic import Batch


class Controller(NamedTuple):
    act: Callable
    impedance: Callable
    train: Callable | None
    n_h: int
    diag: Callable | None = None
    tick_gain: float | None = None


def _qlmpvic_box(a, z, cfg):
    lo, hi, _, _ = qlmpvic.lyapunov_box(a, z, cfg)
    return jnp.concatenate([lo, hi])


@functools.cache
def qlmpvic_controller(cfg: qlmpvic.QConfig, stiffness: float = 500.0) -> Controller:
    return Controller(
        lambda a, z, k: qlmpvic.act(a, z, cfg),
        lambda u, z: (u[0], jnp.asarray(stiffness, u.dtype), u[1]),
        lambda a, b, k: qlmpvic.train(a, b, k, cfg),
        cfg.n_h,
        lambda a, z: _qlmpvic_box(a, z, cfg),
    )


@functools.cache
def mbrlc_controller(cfg: mbrlc.MConfig) -> Controller:
    """CEM once per high-level step (act); setpoint per tick or held, K, ζ on z or not (mbrlc.impedance)."""
    return Controller(
        lambda a, z, k: mbrlc.act(a, z, k, cfg),
        lambda u, z: mbrlc.impedance(u, z, cfg),
        lambda a, b, k: mbrlc.train(a, b, k, cfg),
        cfg.n_h,
        None,
        cfg.tick_gain,
    )


def random_controller(u_min, u_max, impedance: Callable, n_h: int = 5, tick_gain: float | None = None) -> Controller:
    """Exploration: u uniform in the box, new every high-level step (data for model pre-training)."""
    lo, hi = jnp.asarray(u_min), jnp.asarray(u_max)
    return Controller(
        lambda a, z, k: jax.random.uniform(k, (2,), z.dtype, lo, hi), impedance, None, n_h, None, tick_gain
    )


@functools.cache
def fixed_controller(zeta: float = 0.7, stiffness: float = 500.0, tick: bool = False) -> Controller:
    """Reference without learning, ζ fixed: x_d = the measured position, set at each high-level step
    and held (tick False), or at every 1 kHz tick (tick True: the spring never acts, a mass-damper)."""
    return Controller(
        lambda a, z, k: jnp.stack([z[1], jnp.asarray(zeta, z.dtype)]),
        lambda u, z: (u[0], jnp.asarray(stiffness, u.dtype), u[1]),
        None,
        5,
        None,
        0.0 if tick else None,
    )


@functools.cache
def jitted_run(
    tb: tbm.Testbed, ctrl: Controller, n_blocks: int, learn: bool, n_motions: int, batched_state: bool | None
):
    """`run` jitted, cached per (testbed, controller, sizes): batched_state None → one user;
    False → vmap over users (shared controller state); True → vmap over users and states."""
    fn = lambda c, h, k: run(tb, ctrl, c, h, k, n_blocks, learn, n_motions)  # noqa: E731
    if batched_state is None:
        return jax.jit(fn)
    return jax.jit(jax.vmap(fn, in_axes=(0 if batched_state else None, 0, 0)))


class SessionLog(NamedTuple):
    z: jax.Array  # (n_hl, 3) state at each high-level step
    u: jax.Array  # (n_hl, 2)
    z_next: jax.Array  # (n_hl, 3)
    x_d: jax.Array  # (n_hl,)
    stiffness: jax.Array
    zeta: jax.Array
    box: jax.Array  # (n_hl, 4) the controller's diag (zeros without one)
    ticks: tbm.Tick  # fields (n_hl * substeps,)


def n_blocks_for(tb: tbm.Testbed, n_h: int, duration: float) -> int:
    """Training blocks (N_h high-level steps each) covering `duration` seconds."""
    return int(-(-duration // (tb.hl_dt * n_h)))


def run(
    tb: tbm.Testbed,
    ctrl: Controller,
    cstate,
    h: hm.Human,
    key,
    n_blocks: int,
    learn: bool = True,
    n_motions: int = hm.N_MOTIONS,
    x0: float = hm.WALL_LOW,
):
    """One session of n_blocks · N_h high-level steps. Returns (cstate, SessionLog, info of last block)."""
    s0 = tbm.initial_state(x0)
    s0 = jax.tree_util.tree_map(lambda l: l.astype(jnp.zeros(()).dtype), s0)

    def hl(cst):
        def step(carry, k):
            s, z = carry
            ka, ks = jax.random.split(k)
            u = ctrl.act(cst, z, ka)
            x_d, K, zeta = ctrl.impedance(u, z)
            box = ctrl.diag(cst, z) if ctrl.diag is not None else jnp.zeros(4, z.dtype)
            s, ticks = tbm.interval(tb, h, s, x_d, K, zeta, ks, n_motions, ctrl.tick_gain)
            z1 = tbm.observe(tb, s)
            return (s, z1), (z, u, z1, x_d, K, zeta, box, ticks)

        return step

    def block(carry, k):
        s, z, cst = carry
        k1, k2 = jax.random.split(k)
        (s, z), out = jax.lax.scan(hl(cst), (s, z), jax.random.split(k1, ctrl.n_h))
        info = {}
        if learn and ctrl.train is not None:
            cst, info = ctrl.train(cst, Batch(out[0], out[1], out[2]), k2)
        return (s, z, cst), (out, info)

    (_, _, cstate), (out, info) = jax.lax.scan(
        block, (s0, tbm.observe(tb, s0), cstate), jax.random.split(key, n_blocks)
    )
    flat = jax.tree_util.tree_map(lambda l: l.reshape((-1,) + l.shape[2:]), out)
    z, u, z1, x_d, K, zeta, box, ticks = flat
    ticks = jax.tree_util.tree_map(lambda l: l.reshape(-1), ticks)
    return cstate, SessionLog(z, u, z1, x_d, K, zeta, box, ticks), info
