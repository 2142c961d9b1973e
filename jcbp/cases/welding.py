"""Sec. 3.4.2-B: multi-robot welding. The torch on the KR 6 R900 AGILUS keeps its tip P on a target
P_d that runs along the seam (three segments with trapezoidal profiles) on a virtual plane fixed to
the DKP-400 pan-tilt table, with the torch axis at least α_min = π/3 from that plane:
e_eq = P − P_d (3 rows, k_eq = 5), e_iq = asin(d_L·n_Π) − α_min ≥ 0 (k_iq = 3); H = I, T = 5 ms, 9 s.
Joint position and velocity limits of both robots are added on the same level (K = 10).

As the main job (`jcbp demo`) the case runs the KSMG pipeline of thesis 5.2: approach (the
approach search `jcbp.search` finds configurations meeting the task's t = 0 constraints from
Gaussian starts around home, collision-free, the nearest to home is taken, and a joint motion
moves there), process (the welding task for the seam's duration), retreat (back home, exponentially at 2 /s within
the joint velocity limits). Each phase's task clock starts at 0.

The thesis gives neither the placement, the seam nor q0. Ours: the table 0.75 m in front of the
AGILUS base (which stands 0.4 m high); the seam is a U of three 20 cm segments on the table top,
3 s each; q0 puts the tip on the seam start with the torch 35° from the plane (the angle constraint
is violated at t = 0, as in the thesis).
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np

from .. import kin, search, sim, task
from ._base import Phase, Scenario, row_slice

KEY = "3.4.2-B"
TITLE = "multi-robot welding: AGILUS + DKP-400, torch angle ≥ π/3"
AGILUS, TABLE = "kr6r900", "dkp400"
ALPHA_MIN = np.pi / 3
K_EQ, K_IQ, K_JOINT = 5.0, 3.0, 10.0
CYCLE = 0.005
TORCH_ON_PLATE = ("kr6r900/tool_col", "dkp400/plate_col")  # the contact the process intends
RETREAT_S = 3.0  # [s]
SEAM = np.array([[-0.1, -0.1, 0.0], [0.1, -0.1, 0.0], [0.1, 0.1, 0.0], [-0.1, 0.1, 0.0]])  # table frame [m]
SEAM_ACC, SEAM_VEL = 0.16, 0.08  # [m/s², m/s]: 3 s per 20 cm segment, 9 s in all
Q0 = np.array([0.0492, -0.6845, 1.0255, 0.4485, 2.0869, 0.0, 0.0, 0.0])  # tip on the seam start, torch at 35°


def system():
    return kin.System((kin.load(AGILUS, base_pos=[0.0, 0.0, 0.4]), kin.load(TABLE, base_pos=[0.75, 0.0, 0.0])))


def home(sys_):
    return np.concatenate([kin.home(r) for r in sys_.robots])


def process_task(sys_):
    """One level: P − P_d = 0, the torch angle, the joint limits. Returns (levels, overrides)."""
    seam = task.polyline_path(SEAM, SEAM_ACC, SEAM_VEL)
    tip = task.Point(np.zeros(3), poc=(AGILUS, "tcp"))
    target = task.Point(np.zeros(3), poc=(TABLE, "table_centre"), motion=lambda t: seam(t)[0])
    torch = task.Line(np.zeros(3), [0.0, 0.0, -1.0], poc=(AGILUS, "tcp"))  # from the tip up the torch
    plane = task.Plane(np.zeros(3), [0.0, 0.0, 1.0], poc=(TABLE, "table_centre"))
    cons = [task.coincident(tip, target), task.angle_line_plane(torch, plane, ALPHA_MIN)]
    overrides = {"coincident": task.Gains(K=K_EQ), "angle_line_plane": task.Gains(K=K_IQ)}
    for r in sys_.robots:  # one name per robot, so each gets its own v̄
        lim = dataclasses.replace(task.joint_position_limits(sys_, r.name), name=f"position_limits_{r.name}")
        cons += [lim, task.joint_velocity_limits(sys_, r.name)]
        overrides[lim.name] = task.Gains(K=K_JOINT, v_max=r.qd_max)
    return [cons], overrides, seam


def _joint_motion(sys_, qa, qb, duration):
    """A joint-space move qa → qb with a sinusoidal profile, for every robot (approach / retreat)."""
    qa, qb = np.asarray(qa, float), np.asarray(qb, float)
    cons = [
        task.joint_target(
            sys_,
            r.name,
            (lambda sl: lambda t: jnp.asarray(qa[sl]) + task.sinusoidal(t, duration)[0] * jnp.asarray(qb[sl] - qa[sl]))(
                sys_.slice(r.name)
            ),
        )
        for r in sys_.robots
    ]
    return [cons]


def approach_target(sys_, n: int = 64, seed: int = 0):
    """The KSMG approach targets: the valid configurations among n Gaussian starts (σ = 0.5 rad
    around home) solved by `search.Approach` on the process task at t = 0, with the robots'
    collision pairs ≥ 1 cm apart (`kin.Scene(sys_)` less the torch–plate pair the weld needs;
    MuJoCo C), nearest to home first (`search.approach_targets`). Returns (targets, info, scene)."""
    levels, _, _ = process_task(sys_)
    scene = kin.Scene(sys_, allow=(TORCH_ON_PLATE,))
    targets, info = search.approach_targets(scene, levels, home(sys_), n=n, d_safe=0.01, seed=seed)
    if not len(targets):
        raise RuntimeError(f"approach search: no valid target among {n} starts ({info})")
    return targets, info, scene


def approach_path(scene, q_home, candidates, info):
    """KSMG: an OMPL RRT-Connect path from home to the first candidate it can plan to (the retry
    policy), time-parameterised within the joint velocity and acceleration limits
    (`search.plan_to_first`). Returns (trajectory, target) or (None, first candidate) when OMPL is
    not installed."""
    try:
        import ompl  # noqa: F401
    except ImportError:
        info["planner"] = "none (ompl not installed: joint motion)"
        return None, candidates[0]
    found = search.plan_to_first(scene, q_home, candidates, CYCLE, d_safe=0.005, seed=0)
    if found is None:
        raise RuntimeError("approach: no collision-free path to any of the 10 best targets")
    k, traj, path = found
    info.update(
        planner="OMPL RRT-Connect",
        target_rank=k,
        waypoints=len(path.q),
        path_s=float(traj.t[-1]),
        path_min_distance=float(search.check_path(scene, path.q)),
    )
    return traj, candidates[k]


def _claims(res):
    ph, log = res.phase("process")
    ang = log.e[:, row_slice(ph.rollout, "angle_line_plane")][:, 0]
    pos = np.linalg.norm(log.e[:, row_slice(ph.rollout, "coincident")], axis=1)
    bad = np.nonzero(ang < -1e-6)[0]
    t_ok = (
        float(log.t[bad[-1] + 1] - log.t[0]) if bad.size and bad[-1] + 1 < len(ang) else (0.0 if not bad.size else None)
    )
    after = log.t - log.t[0] >= (t_ok if t_ok is not None else np.inf)
    return dict(
        t_angle_ok=t_ok,
        angle_deg_initial=float(np.rad2deg(ang[0] + ALPHA_MIN)),
        angle_deg_min_after_ok=float(np.rad2deg(ang[after].min() + ALPHA_MIN)) if after.any() else None,
        max_tip_error_after_ok_m=float(pos[after].max()) if after.any() else None,
        thesis=dict(t_angle_ok=2.2),
    )


def build(short: bool = False, method: str = "fast", pipeline: bool = False) -> Scenario:
    """pipeline: the KSMG approach/process/retreat of `jcbp demo`, with the AGILUS's self-collision
    distances (MJX, ≥ 1 cm) as a top-priority level above the welding task."""
    sys_ = system()
    levels, overrides, seam = process_task(sys_)
    if pipeline:
        levels = [[task.self_collision(sys_, AGILUS, d_min=0.01)]] + levels
    duration = 3.0 if short else seam.duration
    process = sim.Rollout(sys_, levels, T=CYCLE, method=method, overrides=overrides)
    phases = [Phase("process", process, duration)]
    q0, extra = Q0, dict(seam=seam)
    if pipeline:
        q_home = home(sys_)
        candidates, info, scene = approach_target(sys_)
        traj, target = approach_path(scene, q_home, candidates, info)
        extra["approach"] = info
        if traj is None:
            move = 1.0 if short else 2.0
            motion = _joint_motion(sys_, q_home, target, move)
        else:
            move, motion = float(traj.t[-1]), search.tracking_levels(sys_, traj)
        phases.insert(
            0,
            Phase("approach", sim.Rollout(sys_, motion, T=CYCLE, method=method, gains=task.Gains(K=50.0)), move + 0.5),
        )
        q0 = q_home
        if not short:  # back home at the rate K = 2 /s, within the joint velocity limits
            back = [
                task.joint_target(sys_, r.name, (lambda sl: lambda t: jnp.asarray(q_home[sl]))(sys_.slice(r.name)))
                for r in sys_.robots
            ]
            back += [task.joint_velocity_limits(sys_, r.name) for r in sys_.robots]
            phases.append(
                Phase("retreat", sim.Rollout(sys_, [back], T=CYCLE, method=method, gains=task.Gains(K=2.0)), RETREAT_S)
            )
    return Scenario(
        KEY,
        TITLE,
        sys_,
        phases,
        q0,
        claims=_claims,
        extra=extra,
        assumptions=(
            "placement: table 0.75 m in front of the AGILUS (base 0.4 m high)",
            "seam: a U of three 20 cm segments on the table top, trapezoidal, 3 s each",
            "q0: the approach search's target (pipeline)"
            if pipeline
            else "q0: tip on the seam start, torch 35° from the plane",
            "joint position and velocity limits on the task's level (K = 10)",
        ),
    )
