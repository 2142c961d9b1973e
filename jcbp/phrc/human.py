"""Simulated human partners for the pHRC testbed: a mass-spring-damper hand tracking minimum-jerk
targets between the virtual walls (Roveda et al. 2022, Sec. 3.1: walls at 0.3 and 0.7 m, 10 up-down
motions), a seeded population, and the optional sealing-gun payload (scenario ii).

The hand force on the robot is the equilibrium-point model (Flash & Hogan 1985; Gomi & Osu 1998,
ref. [27] of the paper):  f_hand = K_h (x_ref(t) - x) - D_h ẋ - M_h ẍ,  with x_ref the minimum-jerk
virtual trajectory  x_ref = x0 + (x1 - x0)(10 s³ - 15 s⁴ + 6 s⁵),  s = t / T  (Flash & Hogan 1985).

Parameter ranges (per user, drawn uniformly; documented choices, not fitted data):
- K_h ∈ [100, 600] N/m: endpoint stiffness of the relaxed-to-moderately-cocontracted human arm in
  maintained posture, Tsuji, Morasso, Goto & Ito 1995 ("Human hand impedance characteristics during
  maintained posture", Biol. Cybern. 72:475-485) report hand stiffness of a few hundred N/m;
  Dolan, Friedman & Nagurka 1993 (IEEE SMC 23(3):698-709) the same order.  Lakatos et al. 2011
  (the paper's ref. [51], used for its Fig. 2-3) estimate arm stiffness in this range too.
- D_h ∈ [5, 30] N s/m: hand viscosity of the same studies (Tsuji et al. 1995; Dolan et al. 1993).
- M_h ∈ [0.5, 2.5] kg: effective hand/arm mass at the endpoint (Tsuji et al. 1995 report endpoint
  inertia of the order of 1 kg; Dolan et al. 1993 similar).
  The ranges are taken from the order of magnitude these papers report, rounded; they were not
  re-read from their tables for this package (no access here) — treat them as documented assumptions.
- stroke time T ∈ [1.2, 2.4] s per 0.4 m stroke, dwell ∈ [0.3, 0.8] s at each wall: our choice for a
  deliberate vertical guidance motion (peak speed 1.875·0.4/T = 0.31…0.63 m/s).
- force-sensor noise σ ∈ [0.2, 0.8] N (white, per 1 kHz sample; the Franka's joint-torque-based wrench
  estimate is of this order at rest), and the 2 N deadband of the issue (applied in the testbed).
- payload: 2.0 kg (scenario ii, "Makita cordless caulking gun"; the tool's catalogue mass with a
  cartridge is about 2 kg — our estimate), gravity-compensated, its inertia not: the sensor reads
  f_hand - m_p ẍ.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

WALL_LOW = 0.3  # [m] virtual wall / lower target, Sec. 3.1
WALL_HIGH = 0.7  # [m]
N_MOTIONS = 10  # up-down motions per session, Sec. 3.1
PAYLOAD_KG = 2.0  # [kg] sealing gun (scenario ii), our estimate

RANGES = {  # uniform ranges, see the module docstring for the sources
    "stiffness": (100.0, 600.0),  # K_h [N/m]
    "damping": (5.0, 30.0),  # D_h [N s/m]
    "mass": (0.5, 2.5),  # M_h [kg]
    "stroke_time": (1.2, 2.4),  # [s]
    "dwell_time": (0.3, 0.8),  # [s]
    "noise_std": (0.2, 0.8),  # [N]
}


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Human:
    """One simulated user (all fields scalars) or a population (all fields (n,))."""

    stiffness: jax.Array  # K_h [N/m]
    damping: jax.Array  # D_h [N s/m]
    mass: jax.Array  # M_h [kg]
    stroke_time: jax.Array  # T [s], one 0.3 → 0.7 m stroke
    dwell_time: jax.Array  # [s] at each wall
    noise_std: jax.Array  # force-sensor noise σ [N]
    payload: jax.Array  # [kg] tool mass carried by the robot (0: scenario i)


def nominal(payload: bool = False) -> Human:
    """The mid-range user (our stand-in for the author who pre-trained the controllers)."""
    mid = {k: jnp.asarray(0.5 * (lo + hi)) for k, (lo, hi) in RANGES.items()}
    return Human(**mid, payload=jnp.asarray(PAYLOAD_KG if payload else 0.0))


def make(**kw) -> Human:
    """A user from explicit values (missing fields: nominal); ValueError on non-physical values."""
    base = dataclasses.asdict(nominal())
    unknown = set(kw) - set(base)
    if unknown:
        raise ValueError(f"unknown human fields {sorted(unknown)}")
    base.update({k: jnp.asarray(v, dtype=float) for k, v in kw.items()})
    for k in ("stiffness", "damping", "mass", "noise_std", "payload"):
        if bool(jnp.any(base[k] < 0)):
            raise ValueError(f"human {k} must be ≥ 0, got {base[k]}")
    for k in ("stroke_time", "dwell_time"):
        if bool(jnp.any(base[k] <= 0)):
            raise ValueError(f"human {k} must be > 0, got {base[k]}")
    return Human(**base)


def sample_population(key: jax.Array, n: int, payload: bool = False) -> Human:
    """n users, fields (n,), uniform in RANGES; deterministic for a key."""
    if n < 1:
        raise ValueError(f"population size must be ≥ 1, got {n}")
    keys = jax.random.split(key, len(RANGES))
    fields = {k: jax.random.uniform(kk, (n,), minval=lo, maxval=hi) for kk, (k, (lo, hi)) in zip(keys, RANGES.items())}
    return Human(**fields, payload=jnp.full((n,), PAYLOAD_KG if payload else 0.0))


def session_duration(h: Human, n_motions: int = N_MOTIONS):
    """[s] n up-down motions: each is dwell, up stroke, dwell, down stroke."""
    return n_motions * 2.0 * (h.stroke_time + h.dwell_time)


def max_session_duration(n_motions: int = N_MOTIONS) -> float:
    return n_motions * 2.0 * (RANGES["stroke_time"][1] + RANGES["dwell_time"][1])


def min_jerk(s):
    """Minimum-jerk profile 10s³ - 15s⁴ + 6s⁵ on s ∈ [0, 1] (Flash & Hogan 1985), clipped outside."""
    s = jnp.clip(s, 0.0, 1.0)
    return s**3 * (10.0 - 15.0 * s + 6.0 * s**2)


def reference(h: Human, t, n_motions: int = N_MOTIONS):
    """The hand's virtual (equilibrium) trajectory x_ref(t) [m]; after the session it rests at the low wall."""
    T, w = h.stroke_time, h.dwell_time
    period = 2.0 * (T + w)
    tau = jnp.mod(t, period)
    up = min_jerk((tau - w) / T)
    down = 1.0 - min_jerk((tau - 2.0 * w - T) / T)
    frac = jnp.where(tau < w + T, up, down)
    frac = jnp.where(t < n_motions * period, frac, 0.0)
    return WALL_LOW + (WALL_HIGH - WALL_LOW) * frac
