"""Sec. 4.3.5-D: the mobile dual arm moves its base sideways along y (x and yaw held) while both
TCPs hold their positions; three 3-D tasks on three levels with the joint position and velocity
limits on the first, base_y's upper limit raised to 1.4 m (the virtual wall of Fig. 4.20). As the
base pulls away, the arms run into their limits: task 3 is dropped first, then task 2, and the
base stops at the wall. Velocity level, H = I, u_r = 0, bounds (4.9) with K = 10, references (4.5)
with K = 100, T = 1 ms.

The thesis gives no base trajectory: ours is y_d(t) = v t with v = 0.1 m/s for 16 s (to 1.6 m, past
the wall). Dropped means the level's task scale is 0 (SCALED with s = 0, TASK_DROPPED or INFEASIBLE).
Nor does it say which arm's hold is task 2. Moving towards +y the left arm (on the +y side) reaches
its limits first, so the left hold goes first: with the left TCP on level 2 the drop order is [2, 3]
(level 2 at 4.62 s, level 3 at 12.57 s, basic eSNS); with the right TCP on level 2, as here, it is
the thesis's [3, 2].
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np

from .. import kin, sim, task
from ._base import Phase, Scenario

KEY = "4.3.5-D"
TITLE = "mobile dual arm: three 3-D tasks dropped in decreasing priority (Fig. 4.20-4.22)"
ROBOT = "mobile_dual_iiwa"
CYCLE = 0.001
BASE_Y_MAX = 1.4  # [m]
BASE_VEL = 0.1  # [m/s]
DURATION = 16.0  # [s]
Q0 = np.array(
    [0, 0, 0, 2.3562, 0.7854, 0, -1.5708, -0.5847, 0.5236, -0.4363, 0.7854, -0.7854, 0, 1.5708, 0.5847, -0.5236, 0.4363]
)


def system():
    r = kin.load(ROBOT)
    q_max = np.array(r.q_max)
    q_max[r.joint_index("base_y")] = BASE_Y_MAX
    return kin.System((dataclasses.replace(r, q_max=q_max),))


def task_levels(sys_):
    q0 = jnp.asarray(Q0)
    base0 = q0[:3]
    base = task.Constraint(
        lambda poses, q, t: q[:3] - (base0 + jnp.array([0.0, BASE_VEL, 0.0]) * t),
        3,
        (),
        name="base_sideways",
        robots=(ROBOT,),
    )
    holds = []
    for side in ("left", "right"):
        p0, _ = kin.system_frame_pose(sys_, q0, ROBOT, f"{side}_tcp")
        holds.append(task.coincident(task.Point(np.zeros(3), poc=(ROBOT, f"{side}_tcp")), task.Point(np.asarray(p0))))
    r = sys_.robots[0]
    joints = task.joint_position_limits(sys_, ROBOT)
    overrides = {joints.name: task.Gains(K=10.0, v_max=r.qd_max)}
    return [(joints, base), (holds[1],), (holds[0],)], overrides  # level 2: right TCP, level 3: left TCP


def _claims(res):
    log = res.log
    dropped_at = {}
    for k in range(1, log.scales.shape[1]):
        idx = np.nonzero(log.scales[:, k] <= 1e-9)[0]
        dropped_at[k + 1] = float(log.t[idx[0]]) if idx.size else None
    order = [k for k, t in sorted(dropped_at.items(), key=lambda kv: (kv[1] is None, kv[1])) if t is not None]
    return dict(
        drop_order=order,
        t_dropped={str(k): v for k, v in dropped_at.items()},
        base_y_final_m=float(log.q[-1, 1]),
        thesis=dict(drop_order=[3, 2]),
    )


def build(short: bool = False, method: str = "fast") -> Scenario:
    sys_ = system()
    levels, overrides = task_levels(sys_)
    ro = sim.Rollout(sys_, levels, T=CYCLE, method=method, gains=task.Gains(K=100.0), overrides=overrides)
    return Scenario(
        KEY,
        TITLE,
        sys_,
        [Phase("process", ro, 4.0 if short else DURATION)],
        Q0,
        claims=_claims,
        assumptions=(f"base y_d(t) = {BASE_VEL} m/s · t for {DURATION:g} s",),
    )
