"""Sec. 3.4.2-C: deburring. A cylindrical deburring tool (radius r, height h) on the iiwa's flange
must lie tangent to the workpiece surface Π₁ along the edge P1P2 (length l ≤ h), the edge within
the tool's cutting length: the constraint set (3.47) = (2.6a-d), `task.tangent`:
e_eq,1-2 = null(d_Lᵀ) d_P1P2, e_eq,3 = n₁·(P − P_Π₁) − r, e_eq,4 = n₂·(P − P_Π₂),
l/2 ≤ n_B·(P_m − P_B) ≤ h − l/2; H = I, k_eq = k_iq = 2, T = 5 ms, 7 s.

The thesis gives no dimensions or placement. Ours: r = 5 mm, h = 40 mm, the tool's base 20 mm out
of the flange along its axis; a 20 mm edge centred at (0.5, 0, 0.3) m on a surface facing +x, running
45° down from +y; the iiwa starts at home (tool axis vertical, 45° from the edge: every row
violated at t = 0, as in the thesis). An edge at 90° to the start axis is a singular start for
(2.6a): ‖null(d_Lᵀ) d‖ = sin θ is stationary at θ = 90°, the task Jacobian loses rank and eSNS
scales the task to 0 there. Joint position limits (4.9) with K = 10 on the same level.
"""

from __future__ import annotations

import numpy as np

from .. import kin, sim, task
from ._base import Phase, Scenario, row_slice

KEY = "3.4.2-C"
TITLE = "deburring: a cylindrical tool tangent to the surface along the edge (3.47)"
K = 2.0
CYCLE = 0.005
DURATION = 7.0
RADIUS, HEIGHT, BASE_OFFSET = 0.005, 0.04, 0.02  # [m]
EDGE_DIR = np.array([0.0, np.cos(np.pi / 4), -np.sin(np.pi / 4)])  # in the surface, 45° down from +y
EDGE = np.array([0.5, 0.0, 0.3]) + np.outer([-0.01, 0.01], EDGE_DIR)
SURFACE_NORMAL = np.array([1.0, 0.0, 0.0])


def system():
    return kin.System((kin.load("iiwa7"),))


def constraints(sys_):
    tool = task.Cylinder(
        [0.0, 0.0, BASE_OFFSET], [0.0, 0.0, 1.0], radius=RADIUS, height=HEIGHT, poc=("iiwa7", "flange")
    )
    eq, iq = task.tangent(tool, task.Plane(EDGE.mean(axis=0), SURFACE_NORMAL), task.Segment(*EDGE))
    return [eq, iq, task.joint_position_limits(sys_, "iiwa7")]


def _claims(res):
    log = res.log
    ro = res.scenario.phases[0].rollout
    eq = np.abs(log.e[:, row_slice(ro, "tangent_eq")]).max(axis=1)
    iq = log.e[:, row_slice(ro, "tangent_iq")][:, 0]
    lo, hi = float(np.linalg.norm(EDGE[1] - EDGE[0])) / 2, HEIGHT - float(np.linalg.norm(EDGE[1] - EDGE[0])) / 2
    iq_viol = np.maximum(np.maximum(lo - iq, iq - hi), 0.0)
    return dict(
        e_eq_initial=float(eq[0]),
        e_eq_final=float(eq[-1]),
        e_iq_violation_initial_m=float(iq_viol[0]),
        e_iq_violation_final_m=float(iq_viol[-1]),
        t_eq_within_1mm=float(log.t[np.nonzero(eq < 1e-3)[0][0]]) if (eq < 1e-3).any() else None,
    )


def build(short: bool = False, method: str = "fast") -> Scenario:
    sys_ = system()
    r = sys_.robots[0]
    ro = sim.Rollout(
        sys_,
        [constraints(sys_)],
        T=CYCLE,
        method=method,
        gains=task.Gains(K=K),
        overrides={"joint_position_limits": task.Gains(K=10.0, v_max=r.qd_max)},
    )
    return Scenario(
        KEY,
        TITLE,
        sys_,
        [Phase("process", ro, 3.0 if short else DURATION)],
        kin.home(r),
        claims=_claims,
        assumptions=(
            "tool r = 5 mm, h = 40 mm, base 20 mm out of the flange",
            "edge: 20 mm at (0.5, 0, 0.3) m, 45° down from +y, surface normal +x; start at home",
            "joint position limits (4.9) with K = 10 on the same level",
        ),
    )
