"""1-DoF pHRC testbed along z: the low-level Cartesian impedance (Roveda et al. 2022, eq. 1-2 along
one translational DoF) closed with a simulated human, eq. (3)-(7), at 1 kHz.

Per 1 kHz tick (symplectic Euler, which is what a 1 kHz impedance loop integrating its commanded
acceleration does, and which conserves a modified energy exactly when the human and damping are
removed; see `modified_energy`):

    f_hand   = K_h (x_ref(t) - x) - D_h ẋ - M_h ẍ⁻           (human, human.py; ẍ⁻: previous tick)
    f_sensor = f_hand - m_p ẍ⁻ + noise                          (payload inertia not compensated)
    f_meas   = deadband_2N(lowpass(f_sensor))                   (the controller's f_ext)
    ẍ        = (f_meas + f_wall - D_r ẋ - K_r (x - x_d)) / M_r  (eq. 2; f_wall: virtual walls 0.3/0.7 m)
    ẋ ← ẋ + ẍ dt,  x ← x + ẋ dt

M_r = 10 kg, K_r = 500 N/m (Sec. 3.4.1). The high level sets x_d and the damping; the damping is
passed as a damping *ratio* ζ (D_r = 2 ζ √(K_r M_r), the paper's own parametrisation of D_r in 2.1):
the paper's input range u₂ ∈ [0.1, 5.0] only makes sense as a ratio (as N s/m it would be < 4 % of
critical damping of the 10 kg / 500 N/m impedance). D_r is linear in ζ, so the control-affine form
(7) is kept. Non-optimised DoFs use ζ = 0.7 (the Panda testbed; here there is only z).

The high-level state is z = [ẋ, x, f_h] with f_h the measured (filtered, dead-banded) force.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp

from . import human as hm


@dataclasses.dataclass(frozen=True)
class Testbed:
    """Static testbed constants (hashable: used as a jit-static closure)."""

    mass: float = 10.0  # M_r [kg], Sec. 3.4.1
    stiffness: float = 500.0  # K_r [N/m]
    damping_ratio: float = 0.7  # ζ on non-optimised DoFs
    dt: float = 1e-3  # [s] 1 kHz low level
    substeps: int = 167  # low-level ticks per high-level step: Δ = 0.167 s ≈ 6 Hz (Sec. 3.4.4)
    wall_low: float = hm.WALL_LOW  # [m]
    wall_high: float = hm.WALL_HIGH  # [m]
    wall_stiffness: float = 2.0e4  # [N/m] virtual-wall spring (our choice: 40× K_r)
    wall_damping: float = 400.0  # [N s/m]
    deadband: float = 2.0  # [N] force deadband (issue)
    filter_hz: float = 30.0  # [Hz] first-order low-pass on the force estimate (our choice)

    def __post_init__(self):
        if self.mass <= 0 or self.stiffness < 0 or self.dt <= 0 or self.substeps < 1:
            raise ValueError(f"testbed: mass > 0, stiffness ≥ 0, dt > 0, substeps ≥ 1 needed, got {self}")
        if not self.wall_low < self.wall_high:
            raise ValueError(f"testbed: wall_low {self.wall_low} must be < wall_high {self.wall_high}")

    @property
    def hl_dt(self) -> float:
        """Δ [s], the high-level sampling time."""
        return self.dt * self.substeps


class LowLevel(NamedTuple):
    """Low-level state (scalars, or (n,) under vmap)."""

    t: jax.Array  # [s]
    x: jax.Array  # [m]
    v: jax.Array  # [m/s]
    a: jax.Array  # [m/s²] last commanded acceleration
    f_filt: jax.Array  # [N] low-passed sensor force (before the deadband)


class Tick(NamedTuple):
    """What one 1 kHz tick logs."""

    x: jax.Array
    v: jax.Array
    a: jax.Array
    f_hand: jax.Array  # [N] the force the human exerts (effort metrics)
    f_meas: jax.Array  # [N] what the controller sees
    x_d: jax.Array  # [m] impedance setpoint


def damping_from_ratio(zeta, stiffness, mass):
    """D = 2 ζ √(K M) (Sec. 2.1)."""
    return 2.0 * zeta * jnp.sqrt(stiffness * mass)


def deadband(f, width):
    """Zero inside ±width, shifted outside (continuous)."""
    return jnp.sign(f) * jnp.maximum(jnp.abs(f) - width, 0.0)


def initial_state(x0=hm.WALL_LOW) -> LowLevel:
    z = jnp.zeros(())
    return LowLevel(t=z, x=z + x0, v=z, a=z, f_filt=z)


def observe(tb: Testbed, s: LowLevel) -> jax.Array:
    """z = [ẋ, x, f_h] (3,), f_h the measured (dead-banded) force."""
    return jnp.stack([s.v, s.x, deadband(s.f_filt, tb.deadband)])


def interval(
    tb: Testbed,
    h: hm.Human,
    s: LowLevel,
    x_d,
    stiffness,
    zeta,
    key,
    n_motions: int = hm.N_MOTIONS,
    tick_gain: float | None = None,
):
    """Run `tb.substeps` ticks at constant stiffness [N/m] and damping ratio ζ.
    Setpoint: tick_gain None → x_d [m] held for the whole interval; a number c → recomputed at every
    1 kHz tick from that tick's measurement, x_d = clip(x + c f_meas / K, walls) (x_d argument unused),
    so the spring adds K (x_d - x) = c f_meas away from the walls (MBRLC's law, mbrlc.py).
    Returns (state, Tick log with leading axis substeps)."""
    D = damping_from_ratio(zeta, stiffness, tb.mass)
    noise = h.noise_std * jax.random.normal(key, (tb.substeps,), dtype=s.x.dtype)
    alpha = 1.0 - jnp.exp(-2.0 * jnp.pi * tb.filter_hz * tb.dt)

    def tick(s: LowLevel, n):
        x_ref = hm.reference(h, s.t, n_motions)
        f_hand = h.stiffness * (x_ref - s.x) - h.damping * s.v - h.mass * s.a
        f_sensor = f_hand - h.payload * s.a + n
        f_filt = s.f_filt + alpha * (f_sensor - s.f_filt)
        f_meas = deadband(f_filt, tb.deadband)
        xd = x_d if tick_gain is None else jnp.clip(s.x + tick_gain * f_meas / stiffness, tb.wall_low, tb.wall_high)
        below, above = tb.wall_low - s.x, s.x - tb.wall_high
        f_wall = (
            tb.wall_stiffness * jnp.maximum(below, 0.0)
            - tb.wall_stiffness * jnp.maximum(above, 0.0)
            - tb.wall_damping * s.v * ((below > 0) | (above > 0))
        )
        a = (f_meas + f_wall - D * s.v - stiffness * (s.x - xd)) / tb.mass
        v = s.v + a * tb.dt
        x = s.x + v * tb.dt
        return LowLevel(t=s.t + tb.dt, x=x, v=v, a=a, f_filt=f_filt), Tick(x, v, a, f_hand, f_meas, xd + 0 * x)

    return jax.lax.scan(tick, s, noise)


def energy(tb: Testbed, x, v, x_d, stiffness=None):
    """Mechanical energy of the impedance ½M ẋ² + ½K (x - x_d)² [J]."""
    K = tb.stiffness if stiffness is None else stiffness
    return 0.5 * tb.mass * v**2 + 0.5 * K * (x - x_d) ** 2


def modified_energy(tb: Testbed, x_prev, v, x_d, stiffness=None):
    """The quadratic invariant of symplectic Euler for the undamped, unforced impedance.
    With e = x - x_d and the tick v⁺ = v - h (K/M) e, e⁺ = e + h v⁺, the quantity
    H̃ = ½M (v⁺)² + ½K e e⁺ is exactly conserved (to rounding). Arguments: x_prev the position before
    a tick, v the velocity after it (so e⁺ = e + h v)."""
    K = tb.stiffness if stiffness is None else stiffness
    e = x_prev - x_d
    return 0.5 * tb.mass * v**2 + 0.5 * K * e * (e + tb.dt * v)
