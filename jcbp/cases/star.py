"""Sec. 4.3.5-A: the LBR iiwa 7 on the star path at velocity, acceleration and torque level (one
priority level: TCP pose, joint position/velocity/acceleration limits through (4.9)/(4.16), elbow
y-velocity ≤ 0.35 m/s), from q0 of Tab. 4.3, T = 1 ms, 12 s.

- velocity: H = M, u_r = 0, bounds (4.9) with K = 10, task reference (4.5) with K = 50.
- acceleration: H = M, bounds (4.16) with D = 40, K₁ = 10 (K = D K₁ = 400), task (4.6) with
  K = 400, D = 40, u_r = −20 q̇.
- torque: H = M⁻¹, u_r = −M·20 q̇, same references and bounds; the plant has every mass and inertia
  +10 % (`Robot.with_mass_scale`), standing in for the model error the thesis reports on the real robot.
"""

from __future__ import annotations

import numpy as np

from .. import kin, sim, task
from . import iiwa_star
from ._base import Phase, Scenario, variant

CYCLE = 0.001
K_DAMP = 20.0
PLANT_MASS_SCALE = 1.1
VARIANTS = ("velocity", "acceleration", "torque")


def _gains(control, r):
    if control == "velocity":
        return task.Gains(K=50.0), task.Gains(K=10.0, v_max=r.qd_max, a_max=r.qdd_max)
    return task.Gains(K=400.0, D=40.0), task.Gains(K=400.0, D=40.0, v_max=r.qd_max, a_max=r.qdd_max)


def _claims(res):
    import jax

    from ._base import limit_violation

    log, sys_ = res.log, res.scenario.system
    v = limit_violation(sys_, log)
    J = np.asarray(jax.vmap(lambda q: kin.jacobian(sys_.robots[0], q, "elbow"))(log.q))
    elbow_vy = np.einsum("sj,sj->s", J[:, 1, :], log.qd)  # (world y row of the linear part)
    return dict(
        scale_min=float(log.scales.min()),
        max_abs_elbow_vy=float(np.abs(elbow_vy).max()),
        elbow_vy_limit=iiwa_star.ELBOW_VY_MAX,
        acceleration_limit_violated=bool(v["acceleration"] > 1e-6),
    )


def build_variant(control: str, short: bool = False, method: str = "basic") -> Scenario:
    sys_ = iiwa_star.system()
    r = sys_.robots[0]
    q0 = np.array([-0.7854, 2.0502, 2.0721, -1.6563, -2.0893, 2.0342, 0.0])  # Tab. 4.3
    levels, _ = iiwa_star.task_levels(sys_, q0)
    task_gain, joint_gain = _gains(control, r)
    overrides = {"joint_position_limits": joint_gain, "link_velocity": task.Gains(K=10.0, D=40.0)}
    kw = {}
    if control == "velocity":
        kw = dict(metric="mass")
    elif control == "acceleration":
        kw = dict(metric="mass", u_ref=sim.damping_reference(K_DAMP, "acceleration"))
    else:
        plant = kin.System((r.with_mass_scale(PLANT_MASS_SCALE),))
        kw = dict(metric="inverse_mass", u_ref=sim.damping_reference(K_DAMP, "torque"), plant=plant)
    ro = sim.Rollout(sys_, levels, T=CYCLE, control=control, method=method, gains=task_gain, overrides=overrides, **kw)
    return Scenario(
        f"4.3.5-A-{control}",
        f"iiwa star path (Fig. 4.2) at {control} level",
        sys_,
        [Phase("process", ro, 2.0 if short else 12.0)],
        q0,
        claims=_claims,
        assumptions=("elbow y-velocity row: D = 40 at second order",)
        + ((f"plant masses and inertias ×{PLANT_MASS_SCALE}",) if control == "torque" else ()),
    )


velocity, acceleration, torque = (
    variant(f"4.3.5-A-{c}", f"iiwa star path (Fig. 4.2) at {c} level", build_variant, c, method="basic")
    for c in VARIANTS
)
