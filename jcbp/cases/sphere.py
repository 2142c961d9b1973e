"""Sec. 3.4.1-A: single robot, single PoC. The LBR iiwa 7 keeps its tool tip P within a time-varying
distance d_d(t) of a moving point P_d(t) (3.39)-(3.40): e = ‖P − P_d(t)‖ − d_d(t) ≤ 0, with
P_d(t) = P_d,0 + A sin(2πt/T_d)·(1, 1, 1), d_d(t) = d_d,0 + A_d sin(2πt/T_d + π/2),
P_d,0 = (0.5, 0.5, 0.5) m, A = 0.1 m, T_d = 2.5 s, d_d,0 = 0.1 m, A_d = 0.05 m; bound (3.17) with
k = 5, H = I, T = 5 ms, 7 s.

The thesis does not give q0, only that the tip starts outside the sphere and is inside from
t = 0.8 s on. Ours: the tip 0.285 m from P_d,0 along (1, 1, 1)/√3 (e(0) = 0.135 m), reached from
the iiwa's home configuration by a jcbp rollout (`start_configuration`); the tip is inside from
t = 0.42 s on. The recovery time is sensitive to q0: offsets of 0.25 / 0.28 / 0.285 / 0.29 / 0.30 m
gave 0.28 / 0.39 / 0.42 / 1.10 / 1.30 s (fast-eSNS, float64).

Note on (3.17): with the bound active the minimum-norm solution gives ė = −k e exactly, so e only
decays towards 0 and the tip is carried across the surface by the sphere's own motion (the e_t
term), not by the controller; the recovery time depends on q0 accordingly.
"""

from __future__ import annotations

import functools

import jax.numpy as jnp
import numpy as np

from .. import kin, sim, task
from ._base import Phase, Scenario

KEY = "3.4.1-A"
TITLE = "iiwa tool tip inside a moving sphere of varying radius (3.39)-(3.40)"
ROBOT = "iiwa7"
P_D0, A_P, T_D, D_D0, A_D = np.array([0.5, 0.5, 0.5]), 0.1, 2.5, 0.1, 0.05
K = 5.0
CYCLE = 0.005
START_OFFSET = 0.285  # [m] from P_d,0 along (1, 1, 1)/√3


def centre(t):
    return jnp.asarray(P_D0) + A_P * jnp.sin(2 * jnp.pi * t / T_D) * jnp.ones(3)


def radius(t):
    return D_D0 + A_D * jnp.sin(2 * jnp.pi * t / T_D + jnp.pi / 2)


def system():
    return kin.System((kin.load(ROBOT),))


def constraint():
    tip = task.Point(np.zeros(3), poc=(ROBOT, "tcp"))
    return task.inside_sphere(tip, task.Sphere(np.zeros(3), D_D0, motion=centre), radius=radius)


@functools.lru_cache(maxsize=2)
def start_configuration(offset: float = START_OFFSET):
    """q0 with the tip at P_d,0 + offset·(1, 1, 1)/√3: 3 s of point coincidence from home (k = 5)."""
    sys_ = system()
    goal = task.Point(P_D0 + offset * np.ones(3) / np.sqrt(3))
    reach = sim.Rollout(
        sys_,
        [[task.coincident(task.Point(np.zeros(3), poc=(ROBOT, "tcp")), goal), task.joint_position_limits(sys_, ROBOT)]],
        T=CYCLE,
        gains=task.Gains(K=5.0),
    )
    _, (q, _, _) = reach(kin.home(sys_.robots[0]), steps=600)
    return np.asarray(q)


def _claims(res):
    log = res.log
    e = log.e[:, 0]
    inside = np.nonzero(e < 0)[0]
    t_rec = float(log.t[inside[0]]) if inside.size else None
    stays = bool(inside.size and np.all(e[inside[0] :] < 1e-6))
    return dict(
        t_recover=t_rec,
        stays_inside=stays,
        e_initial_m=float(e[0]),
        e_max_after_recover_m=float(e[inside[0] :].max()) if inside.size else None,
        thesis=dict(t_recover=0.8),
    )


def build(short: bool = False, method: str = "fast") -> Scenario:
    sys_ = system()
    ro = sim.Rollout(sys_, [[constraint()]], T=CYCLE, method=method, gains=task.Gains(K=K))
    return Scenario(
        KEY,
        TITLE,
        sys_,
        [Phase("process", ro, 2.0 if short else 7.0)],
        start_configuration(),
        claims=_claims,
        assumptions=(f"q0: tip {START_OFFSET} m from P_d,0 along (1,1,1)/√3, reached from home",),
    )
