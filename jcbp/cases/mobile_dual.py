"""Sec. 4.3.5-C, Tab. 4.6: the 17-DoF mobile dual-arm system, three priority levels.

1: joint position and velocity limits (17 rows) | base y trajectory (1 row)
2: left elbow y position limits (Tab. 4.5)       | left TCP on the star (3 rows, 8 s, 1 s per ray)
3: right elbow y position limits (Tab. 4.5)      | right TCP on the circle c0, r0 = 0.15 m (3 rows, 8 s)

Tab. 4.6 lists the left elbow on level 3; the text under it says the right elbow, which we use.
The base y trajectory goes 0 → 0.5 m with a trapezoidal profile in 8 s (the thesis gives no
acceleration or cruise speed; ours: 0.08 m/s cruise, 8 s in all). H = I, u_r = 0, bounds (4.9)
with K = 10, task references (4.5) with K = 100, T = 1 ms, basic eSNS in the thesis.

Beyond the thesis, `compare_methods` runs basic, Opt and Fast-Opt eSNS each on its own 8 s closed
loop. Ours (float64): Fast-Opt has Opt's status and saturation set at every cycle, |Δs| ≤ 1.9e-7
and |Δu| ≤ 3.2e-6 (rounding grown where level 3 runs at scale 0.015 near 3.99 s; |Δq| ≤ 3.3e-9),
in a quarter of Opt's wall time (8 s loop: 3.1-4.7 s vs 16.6-18.7 s on the shared 2-core VM).
Both part from basic at 3.176 s, where their level 3 first scales (basic's at 3.352 s); with Opt's
saturation sets level 2 scales from 7.136 s in 303 cycles (min 0.172), with basic's from 7.153 s
in 235 (min 0.315).
"""

from __future__ import annotations

import itertools

import jax.numpy as jnp
import numpy as np

from .. import esns, kin, task
from ..task.constraints import Constraint

ROBOT = "mobile_dual_iiwa"
C0 = np.array([1.0496, -0.6635, 1.0690])  # [m] circle centre, 4.3.5-C
R0 = 0.15  # [m]
LEFT_ELBOW_Y = (0.6, 0.85)  # [m], Tab. 4.5
RIGHT_ELBOW_Y = (-0.75, -0.5)
BASE_VEL = 0.08  # [m/s]
BASE_ACC = BASE_VEL / (8.0 - 0.5 / BASE_VEL)  # [m/s²]: 0.5 m in 8 s
KEY = "4.3.5-C"
TITLE = "mobile dual arm, 17 DoF, three priority levels (Tab. 4.6)"
CYCLE = 0.001
TASK_GAIN = task.Gains(K=100.0)  # (4.5)
COMPARED = ("basic", "opt", "fast_opt")  # `compare_methods`: the thesis's, the optimal, Fast-Opt


def system():
    return kin.System((kin.load(ROBOT),))


def task_levels(sys_: kin.System, q0):
    q0 = jnp.asarray(q0)
    left0, _ = kin.system_frame_pose(sys_, q0, ROBOT, "left_tcp")
    star = task.star_path(np.asarray(left0), ray_time=1.0)
    right0, _ = kin.system_frame_pose(sys_, q0, ROBOT, "right_tcp")
    d = np.asarray(right0) - C0  # the circle starts where the right TCP is (circle_path: c + r(cos θ ŷ − sin θ x̂))
    circle = task.circle_path(C0, R0, 8.0, start_angle=float(np.arctan2(-d[0], d[1])))
    poc_base = (ROBOT, "base_centre")

    def base_y(poses, q, t):
        s, _, _ = task.trapezoidal(t, BASE_ACC, BASE_VEL, 0.5)
        return jnp.atleast_1d(poses[poc_base][0][1] - s)

    base = Constraint(base_y, 1, (poc_base,), name="base_y")
    left = task.coincident(
        task.Point(np.zeros(3), poc=(ROBOT, "left_tcp")), task.Point(np.zeros(3), motion=lambda t: star(t)[0])
    )
    right = task.coincident(
        task.Point(np.zeros(3), poc=(ROBOT, "right_tcp")), task.Point(np.zeros(3), motion=lambda t: circle(t)[0])
    )
    joints = task.joint_position_limits(sys_, ROBOT)
    r = sys_.robot(ROBOT)
    left_elbow = task.link_position((ROBOT, "left_elbow"), [0, 1, 0], *LEFT_ELBOW_Y)
    right_elbow = task.link_position((ROBOT, "right_elbow"), [0, 1, 0], *RIGHT_ELBOW_Y)
    overrides = {
        joints.name: task.Gains(K=10.0, D=20.0, v_max=np.asarray(r.qd_max), a_max=np.asarray(r.qdd_max)),
        "link_position": task.Gains(K=10.0, D=20.0, v_max=0.5, a_max=5.0),
    }
    return [(joints, base), (left_elbow, left), (right_elbow, right)], overrides


def state(sys_: kin.System, t: float, seed: int = 0):
    rng = np.random.default_rng(seed)
    q0 = np.asarray(kin.home(sys_.robot(ROBOT)))
    return q0 + 0.02 * rng.normal(size=q0.shape), 0.1 * rng.normal(size=q0.shape), t


def _claims(res):
    log = res.log
    below = {}
    for k in range(log.scales.shape[1]):
        idx = np.nonzero(log.scales[:, k] < 1 - 1e-9)[0]
        below[f"level_{k + 1}"] = float(log.t[idx[0]]) if idx.size else None
    return dict(
        t_scale_below_1=below, thesis=dict(t_scale_below_1={"level_1": None, "level_2": 5.86, "level_3": 5.634})
    )


def rollout(sys_, levels, overrides, method):
    from .. import sim

    return sim.Rollout(sys_, levels, T=CYCLE, method=method, gains=TASK_GAIN, overrides=overrides)


def compare_methods(methods=COMPARED, duration: float = 8.0, state=None) -> dict:
    """Each of `methods` on its own closed loop of the case for `duration` [s], from `state` =
    (q, q̇, t0) (default: home at rest, t0 = 0): per method the smallest scale per level, cycles by
    status per level, mean iterations, the wall time of the run after compilation [s] and of its
    first call [s]; `agreement` compares every pair (`_base.trajectory_agreement`)."""
    from ._base import timed_rollout, trajectory_agreement

    sys_ = system()
    q_home = np.asarray(kin.home(sys_.robot(ROBOT)))
    levels, overrides = task_levels(sys_, q_home)  # the paths start at home's TCPs, as `build`
    q, qd, t0 = (q_home, None, 0.0) if state is None else state
    steps = int(round(duration / CYCLE))
    logs, by = {}, {}
    for m in methods:
        logs[m], first, wall = timed_rollout(rollout(sys_, levels, overrides, m), q, steps, qd0=qd, t0=t0)
        by[m] = dict(
            min_scale=[float(x) for x in logs[m].scales.min(axis=0)],
            cycles_by_status={
                esns.STATUS_NAMES[c]: [int(x) for x in (logs[m].status == c).sum(axis=0)]
                for c in sorted(esns.STATUS_NAMES)
                if (logs[m].status == c).any()
            },
            mean_iterations=float(logs[m].iterations.sum(axis=1).mean()),
            wall_s=round(wall, 3),
            first_call_s=round(first, 2),
        )
    return dict(
        duration_s=duration,
        t0=float(t0),
        by_method=by,
        agreement={
            f"{a}_vs_{b}": trajectory_agreement(logs[a], logs[b]) for a, b in itertools.combinations(methods, 2)
        },
    )


def build(short: bool = False, method: str = "basic"):
    from ._base import Phase, Scenario

    sys_ = system()
    q0 = np.asarray(kin.home(sys_.robot(ROBOT)))
    levels, overrides = task_levels(sys_, q0)
    ro = rollout(sys_, levels, overrides, method)
    return Scenario(
        KEY,
        TITLE,
        sys_,
        [Phase("process", ro, 1.0 if short else 8.0)],
        q0,
        claims=_claims,
        assumptions=(
            "base y: trapezoidal 0 → 0.5 m in 8 s, cruise 0.08 m/s",
            "circle c0: starts at the right TCP's q0 position (1.6 mm off the circle), trapezoidal in arc length with 2 s acceleration phases",
            "elbow rows shaped with K = 10, v̄ = 0.5 m/s",
        ),
    )
