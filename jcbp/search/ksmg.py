"""The approach steps of the KSMG pipeline (thesis 5.2), shared by `jcbp demo` (jcbp.cases.welding)
and `jcbp run` (jcbp.ksmg.pipeline): targets from many starts, an OMPL path to the first reachable
one (the retry policy), and joint targets that track the time-parameterised path."""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np

from .. import kin, task
from .approach import Approach
from .planning import _Checker, plan, time_parameterise
from .sampling import starts
from .select import first_plannable, select

CANDIDATES = 10  # targets tried by the planner, best first
PLAN_TIME = 1.0  # [s] per candidate
SPEED, ACCEL = 0.8, 0.4  # fractions of q̇_max, q̈_max of the time parameterisation
MIN_MARGIN = 0.05  # targets nearer a joint limit (normalised by the range) are tried last


def approach_targets(
    scene: kin.Scene,
    levels,
    q_current,
    n: int = 64,
    d_safe: float = 0.01,
    seed: int = 0,
    sigma: float = 0.5,
    min_margin: float = MIN_MARGIN,
):
    """The distinct valid targets (K, dof) among n Gaussian starts (σ [rad] around q_current) solved
    by `Approach` on `levels` at t = 0 with every collision pair of the scene ≥ d_safe apart (MuJoCo
    C): nearest to q_current first, those closer than `min_margin` (normalised by the range) to a
    joint limit after the others. Returns (targets, info: starts, converged, valid, distinct,
    seconds, rejected (the count of starts per reason: not converged, joint limits, collision),
    colliding (per geom pair: how many collision-rejected starts had it as their closest pair and
    its smallest distance [m], most frequent first), and the first target's distance, min_distance
    and limit_margin). `rejection_summary(info)` says it in one line."""
    system = scene.system
    ap = Approach(system, levels, iters=100, q_current=q_current, d_safe=d_safe, scene=scene, collision_check="mujoco")
    t0 = time.perf_counter()
    res = ap(starts(system, n, jax.random.key(seed), "gaussian", seed=np.asarray(q_current), sigma=sigma))
    jax.block_until_ready(res.q)
    chosen = select(res, "distance", tol=1e-2)
    # targets within MIN_MARGIN of a joint limit go last: the process starts there and a limit that
    # close blocks the task as soon as it moves (the eSNS then scales it to 0)
    margin = np.asarray(res.limit_margin).reshape(-1)[chosen]
    chosen = np.concatenate([chosen[margin >= min_margin], chosen[margin < min_margin]]).astype(int)
    info = dict(
        starts=n,
        converged=int(np.sum(res.converged)),
        valid=int(np.sum(res.valid)),
        distinct=len(chosen),
        seconds=round(time.perf_counter() - t0, 2),
        **_rejections(scene, res, d_safe),
    )
    if len(chosen):
        i = int(chosen[0])
        info.update(
            distance=float(np.asarray(res.distance).reshape(-1)[i]),
            min_distance=float(np.asarray(res.min_distance).reshape(-1)[i]),
            limit_margin=float(np.asarray(res.limit_margin).reshape(-1)[i]),
        )
    return np.asarray(res.q)[chosen], info


def _rejections(scene, res, d_safe):
    """Why the starts that are not valid were rejected (the first failing test in the order
    converged, within limits, collision-free), and the closest pair of each collision reject."""
    conv, lim, free = (np.asarray(x).reshape(-1) for x in (res.converged, res.in_limits, res.collision_free))
    hit = conv & lim & ~free
    rejected = {
        "not converged": int(np.sum(~conv)),
        "joint limits": int(np.sum(conv & ~lim)),
        "collision": int(np.sum(hit)),
    }
    colliding = {}
    if hit.any():
        checker = _Checker(scene, d_safe)
        for x in np.asarray(res.q).reshape(-1, scene.system.dof)[hit]:
            dist, pair = checker.closest(x)
            if pair is not None:
                count, best = colliding.get(pair, (0, np.inf))
                colliding[pair] = (count + 1, min(best, float(dist)))
    ranked = sorted(colliding.items(), key=lambda kv: (-kv[1][0], kv[1][1]))
    return dict(
        rejected=rejected, colliding=[dict(pair=list(p), starts=c, min_distance=round(d, 5)) for p, (c, d) in ranked]
    )


def rejection_summary(info) -> str:
    """One line: the count per reason and the three most frequent closest colliding pairs."""
    text = ", ".join(f"{v} {k}" for k, v in info["rejected"].items())
    if info["colliding"]:
        pairs = "; ".join(
            f"{c['pair'][0]} – {c['pair'][1]} ({c['starts']} starts, down to {c['min_distance'] * 1e3:.1f} mm)"
            for c in info["colliding"][:3]
        )
        text += f"; closest colliding pairs: {pairs} (put an intended contact in the scene's allow)"
    return text


def plan_to_first(scene: kin.Scene, q_from, candidates, dt: float, d_safe: float = 0.005, seed: int = 0):
    """An OMPL RRT-Connect path from q_from to the first of the `CANDIDATES` best targets it reaches,
    time-parameterised at SPEED·q̇_max and ACCEL·q̈_max with step dt: (rank, trajectory, path), or
    None. (The velocity-level tracking of the sampled path, feed-forward of its secant slopes plus
    K = 50 feedback, reaches about twice the profile's acceleration in single cycles: hence 0.4.)"""
    found = first_plannable(
        q_from,
        np.asarray(candidates)[:CANDIDATES],
        lambda a, b: plan(scene, a, b, planner="rrtconnect", time_limit=PLAN_TIME, d_safe=d_safe, seed=seed),
    )
    if found is None:
        return None
    k, _, path = found
    traj = time_parameterise(
        path, qd_max=SPEED * scene.system.limits("qd_max"), qdd_max=ACCEL * scene.system.limits("qdd_max"), dt=dt
    )
    return k, traj, path


def tracking_levels(system: kin.System, traj):
    """One level of joint targets q_d(t) following a sampled trajectory (held at its end)."""
    t = jnp.asarray(traj.t)
    Q = jnp.asarray(traj.q)
    return [
        [
            task.joint_target(
                system,
                r.name,
                (lambda sl: lambda s: jax.vmap(lambda col: jnp.interp(s, t, col))(Q[:, sl].T))(system.slice(r.name)),
            )
            for r in system.robots
        ]
    ]
