"""Trajectory profiles: path parameter s(t) ∈ [0, 1] with ṡ, s̈ (thesis 3.4, 4.3.5; KSMG 5.2)."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np


def trapezoidal(time, acc, vel, length):
    """Trapezoidal velocity profile along a path of `length` [m | rad]: returns (s, ṡ, s̈) of the
    travelled distance, with acceleration `acc`, cruise velocity `vel`; a triangular profile when
    the length is too short to reach `vel`. time [s] may be an array."""
    if not (acc > 0 and vel > 0 and length >= 0):
        raise ValueError(f"trapezoidal needs acc > 0, vel > 0, length ≥ 0; got {acc}, {vel}, {length}")
    vel = min(vel, float(np.sqrt(acc * length)))  # triangular if the cruise speed is not reached
    t_a = vel / acc
    t_end = (length / vel + t_a) if vel > 0 else 0.0
    t = jnp.clip(jnp.asarray(time), 0.0, t_end)
    s_acc = 0.5 * acc * t**2
    s_cruise = 0.5 * acc * t_a**2 + vel * (t - t_a)
    s_dec = length - 0.5 * acc * (t_end - t) ** 2
    s = jnp.where(t < t_a, s_acc, jnp.where(t < t_end - t_a, s_cruise, s_dec))
    sd = jnp.where(t < t_a, acc * t, jnp.where(t < t_end - t_a, vel, acc * (t_end - t)))
    sdd = jnp.where(t < t_a, acc, jnp.where(t < t_end - t_a, 0.0, -acc))
    moving = (jnp.asarray(time) >= 0) & (jnp.asarray(time) <= t_end)
    return s, jnp.where(moving, sd, 0.0), jnp.where(moving, sdd, 0.0)


def trapezoidal_duration(acc, vel, length):
    vel = min(vel, float(np.sqrt(acc * length)))
    return length / vel + vel / acc if vel > 0 else 0.0


def sinusoidal(time, duration):
    """s(t) = (1 − cos(π t / T_d)) / 2 on [0, T_d] (rest to rest), with ṡ, s̈; constant outside."""
    if not duration > 0:
        raise ValueError(f"duration must be > 0, got {duration}")
    t = jnp.clip(jnp.asarray(time), 0.0, duration)
    w = jnp.pi / duration
    inside = (jnp.asarray(time) >= 0) & (jnp.asarray(time) <= duration)
    return (
        0.5 * (1 - jnp.cos(w * t)),
        jnp.where(inside, 0.5 * w * jnp.sin(w * t), 0.0),
        jnp.where(inside, 0.5 * w**2 * jnp.cos(w * t), 0.0),
    )
