"""The pHRC testbed on the Franka Panda with torque control (issue 8, deliverable 1b): the
Cartesian impedance (eq. 1) is realised through the acceleration-level eSNS with joint limits — the
thesis's future work of 4.3.6 joining both papers — and turned into joint torques with the MJX
dynamics; the human acts on the flange along z.

Per 1 kHz tick:
  impedance (1): p̈_des = M_t⁻¹(f - D_t ṗ - K_t (p - p_d)) with f = [0, 0, f_meas], p_d = [x0, y0, x̃_d];
                 ω̇_des = M_φ⁻¹(-D_φ ω - K_φ φ), φ the rotation vector from the initial orientation;
                 M_t = 10 kg, K_t = 500 N/m, M_φ = 10 kg m², K_φ = 50 N m/rad, ζ = 0.7 except the
                 optimised damping along z (Sec. 3.4.1);
  eSNS (Tab. 4.1, acceleration level, metric H = M(q), u_r = -20 q̇):
     level 1: joint rows lower ≤ q̈ ≤ upper from position/velocity/acceleration limits (4.9)+(4.16),
              and torque rows -τ̄ ≤ M q̈ + h - Jᵥᵀ f_meas ≤ τ̄;
     level 2: the impedance task J q̈ = s·[p̈_des; ω̇_des] - J̇ q̇;
  torque: τ = M q̈ + h - Jᵥᵀ f_meas (the measured human force compensated, as an impedance
          controller with force feedback does); plant: M q̈_true = τ - h + Jᵥᵀ f_hand;
  symplectic Euler on (q, q̇).
"""

from __future__ import annotations

import dataclasses
import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .. import esns, kin, task
from ..kin import quat as kq
from . import human as hm
from . import testbed as tbm

FRAME = "flange"
K_POS_LIMIT = 10.0  # K₁ of (4.9) on joint position limits [1/s]
D_LIMIT = 40.0  # D of (4.16) [1/s]
K_NULL_DAMP = 20.0  # u_r = -20 q̇ (as jcbp.cases.star)


@dataclasses.dataclass(frozen=True)
class PandaTestbed:
    base: tbm.Testbed = tbm.Testbed()
    rot_mass: float = 10.0  # M_φ [kg m²]
    rot_stiffness: float = 50.0  # K_φ [N m/rad]


class PandaState(NamedTuple):
    t: jax.Array
    q: jax.Array  # (7,)
    qd: jax.Array  # (7,)
    a: jax.Array  # flange z acceleration of the previous tick [m/s²]
    f_filt: jax.Array


@functools.cache
def robot():
    return kin.load("panda")


def initial_configuration(z0: float = hm.WALL_LOW, xy=(0.45, 0.0), iters: int = 200):
    """q with the flange at (x, y, z0), orientation of the ready pose (damped least squares, offline)."""
    r = robot()
    q = np.array([0.0, -0.3, 0.0, -2.4, 0.0, 2.1, 0.785])
    _, quat_d = kin.frame_pose(r, jnp.asarray(q), FRAME)
    target = jnp.array([xy[0], xy[1], z0])

    @jax.jit
    def step(q):
        p, qu = kin.frame_pose(r, q, FRAME)
        e = kq.pose_error(p, qu, target, quat_d)
        J = kin.jacobian(r, q, FRAME)
        Jt = jnp.concatenate([J[:3], 0.5 * J[3:]])
        dq = -Jt.T @ jnp.linalg.solve(Jt @ Jt.T + 1e-4 * jnp.eye(6), e)
        return jnp.clip(q + dq, r.q_min + 0.05, r.q_max - 0.05), jnp.linalg.norm(e)

    qj = jnp.asarray(q)
    for _ in range(iters):
        qj, err = step(qj)
    if float(err) > 1e-6:
        raise ValueError(f"initial configuration not reached (pose error {float(err):.2e})")
    return qj


def initial_state(q0) -> PandaState:
    z = jnp.zeros((), q0.dtype)
    return PandaState(z, q0, jnp.zeros_like(q0), z, z)


def observe(ptb: PandaTestbed, s: PandaState):
    """z = [ż, z, f_h] of the flange, as the 1-DoF testbed's observe."""
    r = robot()
    p, _ = kin.frame_pose(r, s.q, FRAME)
    v = kin.jacobian(r, s.q, FRAME)[:3] @ s.qd
    return jnp.stack([v[2], p[2], tbm.deadband(s.f_filt, ptb.base.deadband)])


def _limit_rows(r, q, qd):
    """lower ≤ q̈ ≤ upper from q, q̇ limits (4.9) with K₁ and (4.16) with D, capped at q̈_max."""
    vu = task.references.velocity_upper_bound(q - r.q_max, 0.0, K_POS_LIMIT, r.qd_max)
    vl = task.references.velocity_lower_bound(q - r.q_min, 0.0, K_POS_LIMIT, r.qd_max)
    au = task.references.acceleration_upper_bound(qd, vu, 0.0, D_LIMIT, r.qdd_max)
    al = task.references.acceleration_lower_bound(qd, vl, 0.0, D_LIMIT, r.qdd_max)
    return jnp.minimum(al, au), au


def interval(
    ptb: PandaTestbed,
    h: hm.Human,
    s: PandaState,
    x_d,
    stiffness,
    zeta,
    key,
    p0,
    quat0,
    n_motions: int = hm.N_MOTIONS,
    method: str = "basic",
):
    """`substeps` ticks of the Panda testbed at constant (x̃_d, K_z, ζ_z). Returns (state, log dict)."""
    tb = ptb.base
    r = robot()
    n = r.dof
    noise = h.noise_std * jax.random.normal(key, (tb.substeps,), dtype=s.q.dtype)
    alpha = 1.0 - jnp.exp(-2.0 * jnp.pi * tb.filter_hz * tb.dt)
    K = jnp.array([tb.stiffness, tb.stiffness, stiffness])
    D = jnp.stack(
        [tbm.damping_from_ratio(tb.damping_ratio, tb.stiffness, tb.mass)] * 2
        + [tbm.damping_from_ratio(zeta, stiffness, tb.mass)]
    )
    D_rot = tbm.damping_from_ratio(tb.damping_ratio, ptb.rot_stiffness, ptb.rot_mass)
    tau_max = jnp.asarray(r.tau_max)

    def tick(s: PandaState, nz):
        p, qu = kin.frame_pose(r, s.q, FRAME)
        J = kin.jacobian(r, s.q, FRAME)
        jdqd = kin.jdot_qdot(r, s.q, s.qd, FRAME)
        M, hb = kin.mass_matrix_and_bias(r, s.q, s.qd)
        v = J @ s.qd
        x_ref = hm.reference(h, s.t, n_motions)
        f_hand = h.stiffness * (x_ref - p[2]) - h.damping * v[2] - h.mass * s.a
        f_sensor = f_hand - h.payload * s.a + nz
        f_filt = s.f_filt + alpha * (f_sensor - s.f_filt)
        f_meas = tbm.deadband(f_filt, tb.deadband)
        below, above = tb.wall_low - p[2], p[2] - tb.wall_high
        f_wall = (
            tb.wall_stiffness * jnp.maximum(below, 0.0)
            - tb.wall_stiffness * jnp.maximum(above, 0.0)
            - tb.wall_damping * v[2] * ((below > 0) | (above > 0))
        )
        p_d = jnp.stack([p0[0], p0[1], x_d])
        f = jnp.stack([0.0 * f_meas, 0.0 * f_meas, f_meas + f_wall])
        acc_t = (f - D * v[:3] - K * (p - p_d)) / tb.mass
        phi = -2.0 * kq.orientation_error(qu, quat0)  # rotation vector actual − desired (small angles)
        acc_r = (-D_rot * v[3:] - ptb.rot_stiffness * phi) / ptb.rot_mass
        Jf = J[:3].T @ jnp.array([0.0, 0.0, 1.0]) * f_meas  # Jᵥᵀ f_meas (7,)
        lo, hi = _limit_rows(r, s.q, s.qd)
        lvl1 = esns.Level(
            C=jnp.concatenate([jnp.eye(n), M]),
            lower=jnp.concatenate([lo, -tau_max - hb + Jf]),
            upper=jnp.concatenate([hi, tau_max - hb + Jf]),
        )
        lvl2 = esns.Level(A=J, b=jnp.concatenate([acc_t, acc_r]), drift=jdqd)
        sol = esns.solve(esns.Problem(levels=(lvl1, lvl2), metric=M, u_ref=-K_NULL_DAMP * s.qd), method=method)
        qdd_cmd = jnp.where(jnp.all(jnp.isfinite(sol.u)), sol.u, -K_NULL_DAMP * s.qd)
        tau = M @ qdd_cmd + hb - Jf
        qdd = jnp.linalg.solve(M, tau - hb + J[:3].T @ jnp.array([0.0, 0.0, 1.0]) * f_hand)
        qd = s.qd + tb.dt * qdd
        q = s.q + tb.dt * qd
        a_z = (J[:3] @ qdd + jdqd[:3])[2]
        log = {
            "z": p[2],
            "vz": v[2],
            "az": a_z,
            "f_hand": f_hand,
            "f_meas": f_meas,
            "tau": tau,
            "q": q,
            "scale": sol.scales[-1],
            "xy_err": jnp.linalg.norm(p[:2] - p0[:2]),
        }
        return PandaState(s.t + tb.dt, q, qd, a_z, f_filt), log

    return jax.lax.scan(tick, s, noise)


def run(ptb: PandaTestbed, ctrl_act, impedance, cstate, h: hm.Human, key, n_hl: int, q0, n_motions: int = hm.N_MOTIONS):
    """A session of n_hl high-level steps with a (non-learning) high-level policy on the Panda."""
    r = robot()
    p0, quat0 = kin.frame_pose(r, q0, FRAME)
    s0 = initial_state(q0)

    def step(carry, k):
        s = carry
        ka, ks = jax.random.split(k)
        z = observe(ptb, s)
        u = ctrl_act(cstate, z, ka)
        x_d, Kz, zeta = impedance(u, z)
        s, log = interval(ptb, h, s, x_d, Kz, zeta, ks, p0, quat0, n_motions)
        return s, (z, u, log)

    _, (z, u, log) = jax.lax.scan(step, s0, jax.random.split(key, n_hl))
    log = jax.tree_util.tree_map(lambda l: l.reshape((-1,) + l.shape[2:]), log)
    return z, u, log
