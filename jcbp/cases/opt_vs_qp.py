"""Sec. 4.3.5-B, Tab. 4.4: basic eSNS vs Opt-eSNS vs a QP solver with big-M on the iiwa star.

The LBR iiwa 7 tracks the star of 4.3.5-A with its TCP position only (3 equality rows, 4 redundant
DoF), 8 s (1 s per ray), from q0 below, under the inequality rows of 4.3.5-A (joint position
limits through (4.9) with K = 10 and v̄ = q̇_max, elbow y-velocity ≤ 0.35 m/s), all on one priority
level; velocity level, H = I, u_r = 0, task reference (4.5) with K = 50, T = 1 ms.

Four closed loops, each on its own trajectory: basic eSNS and Opt-eSNS (`sim.Rollout`, jitted),
and the QP route (4.38) for M = 10³ and 10⁸ (`esns.reference.solve_hierarchy` through qpsolvers'
quadprog, a dual active-set method, where the thesis used qpOASES): a NumPy loop that builds the
problem with a jitted `task.to_problem` each cycle and integrates q ← q + T u (Euler, as the
rollout). A cycle whose QP fails (solver reports infeasible) applies u = 0 and is counted.
Tab. 4.4 reports, per method, the average task scale and the average cost ½(u − u_r)ᵀH(u − u_r)
(= ½|q̇|² here) over the cycles of the run.

The star is the path of 4.3.5-A ("tracks the Cartesian trajectory described in Sect. 4.3.5-A"),
centred at the TCP of Tab. 4.3's q0, 8.9 cm from the TCP at this case's q0: the task starts with that
error and K = 50, so the first 73 ms are scaled. This reading gives mean scales close to Tab. 4.4's
(basic 0.9949 against 0.9939, 8 s). The other reading, `centre="q0"` (the star starts at the TCP),
is never scaled in our model: every method then has mean scale 1 and basic = Opt exactly.

Our 8 s run (velocity level, Euler, quadprog): basic eSNS already returns the optimal saturation
sets: basic, Opt-eSNS and the QP with M = 10⁸ have the same mean scale (0.994899) and cost
(0.591142) to 1e-8; M = 10³ trades scale for cost (0.993755, 0.591049); no QP failed. Our costs
are about 0.56× Tab. 4.4's (its 1.0533 / 1.0459). While this case was built, Opt-eSNS's warm start
returned TASK_DROPPED (s = 0, u = 0) at t = 0.073 s where a cold start gives s = 1; the solver now
retries a warm start that admits no scale cold (tests/esns/test_regressions.py keeps that state).

Beyond the thesis, the table has Fast-eSNS and Fast-Opt eSNS rows (Tab. 4.4 has neither, so THESIS
has none), each on its own closed loop, and `agreement` compares Fast-Opt with Opt, Fast with basic
(and Opt with basic). Our 8 s run: Fast-Opt = Opt and Fast = basic at every cycle (same status and
saturation set, |Δ mean scale| = 0, |Δ mean cost| ≤ 2.3e-16, |Δu| ≤ 8e-14 rad/s); the 8000-cycle
loops take 0.23-0.39 s (Fast), 0.43-0.44 s (Fast-Opt), 0.61-0.69 s (Opt), 0.41-0.65 s (basic)
against 4.3-10 s for the quadprog loops (two runs on the shared 2-core VM, after compilation, the
task's linearisation included).
"""

from __future__ import annotations

import time
from types import SimpleNamespace

import jax
import jax.numpy as jnp
import numpy as np

from .. import esns, kin, sim, task
from . import iiwa_star
from ._base import Phase, Scenario, limit_violation, timed_rollout, trajectory_agreement

KEY = "4.3.5-B"
TITLE = "iiwa TCP position on the star: basic vs Opt-eSNS vs big-M QP (Tab. 4.4)"
CYCLE = 0.001  # [s]
DURATION = 8.0  # [s], 8 rays × 1 s
SHORT = 2.0  # [s]
Q0 = np.array([-0.9, 2.0, 2.1721, -1.8055, -2.0893, 1.9834, 0.0])  # [rad], 4.3.5-B
Q0_435A = np.array([-0.7854, 2.0502, 2.0721, -1.6563, -2.0893, 2.0342, 0.0])  # [rad], Tab. 4.3
CENTRES = ("4.3.5-A", "q0")  # the star centre: the TCP at Tab. 4.3's q0 (the 4.3.5-A path) or at this q0
CENTRE_TEXT = {
    "4.3.5-A": "the TCP at Tab. 4.3's q0, i.e. the path of 4.3.5-A (8.9 cm from the TCP at this q0)",
    "q0": "the TCP at this case's q0",
}
TASK_GAIN = task.Gains(K=50.0)  # (4.5)
JOINT_K = 10.0  # [1/s], (4.9)
BIG_M = (1e3, 1e8)
QP_SOLVER = "quadprog"
ESNS_METHODS = ("basic", "fast", "opt", "fast_opt")  # Tab. 4.4 has basic and Opt; Fast, Fast-Opt beyond it
AGREEMENT = (("fast_opt", "opt"), ("fast", "basic"), ("opt", "basic"))  # (method, the one it is compared with)
THESIS = {
    "basic": dict(mean_scale=0.9939, mean_cost=1.0533),
    "opt": dict(mean_scale=0.9944, mean_cost=1.0459),
    "qp_M1e3": dict(mean_scale=0.9917, mean_cost=1.0443),
    "qp_M1e8": dict(mean_scale=0.9944, mean_cost=1.0459),
}


def system():
    return iiwa_star.system()


def star_centre(sys_: kin.System, centre: str = "4.3.5-A"):
    """The star centre [m]: the TCP at Tab. 4.3's q0 ("4.3.5-A", the path of 4.3.5-A, 8.9 cm from the
    TCP at this case's q0) or the TCP at this case's q0 ("q0", the path starts where the TCP is)."""
    if centre not in CENTRES:
        raise ValueError(f"centre must be one of {CENTRES}, got {centre!r}")
    q = Q0_435A if centre == "4.3.5-A" else Q0
    return np.asarray(kin.system_frame_pose(sys_, jnp.asarray(q), *iiwa_star.TCP)[0])


def task_levels(sys_: kin.System, centre: str = "4.3.5-A"):
    """One level: TCP position on the star (1 s per ray, centre by `star_centre`), joint position
    limits (4.9), elbow y-velocity within ±0.35 m/s. Returns (levels, overrides)."""
    star = task.star_path(star_centre(sys_, centre), ray_time=1.0)
    tcp = task.coincident(
        task.Point(np.zeros(3), poc=iiwa_star.TCP), task.Point(np.zeros(3), motion=lambda t: star(t)[0])
    )
    joints = task.joint_position_limits(sys_, "iiwa7")
    elbow = task.link_velocity(("iiwa7", "elbow"), [0.0, 1.0, 0.0], iiwa_star.ELBOW_VY_MAX, -iiwa_star.ELBOW_VY_MAX)
    r = sys_.robot("iiwa7")
    overrides = {joints.name: task.Gains(K=JOINT_K, v_max=np.asarray(r.qd_max))}
    return [(tcp, joints, elbow)], overrides


def rollout(sys_, levels, overrides, method):
    return sim.Rollout(sys_, levels, T=CYCLE, control="velocity", method=method, gains=TASK_GAIN, overrides=overrides)


def problem_fn(sys_, levels, overrides):
    """Jitted (q, q̇, t) → esns.Problem of the task (Tab. 4.1, velocity level), compiled once."""
    return jax.jit(
        lambda q, qd, t: task.to_problem(
            sys_, levels, q, qd, t, control="velocity", gains=TASK_GAIN, overrides=overrides
        )
    )


def qp_loop(sys_, levels, overrides, q0, steps, big_m, solver=QP_SOLVER, make_problem=None):
    """The QP closed loop: per cycle (4.38) by `reference.solve_hierarchy`, then q ← q + T u.
    Returns dict of NumPy arrays t, q, u (S, n), scale, cost (S,), failed (S,) bool, and wall_s."""
    from ..esns import reference

    make_problem = make_problem or problem_fn(sys_, levels, overrides)
    n = sys_.dof
    q, qd, t = np.asarray(q0, float).copy(), np.zeros(n), 0.0
    out = dict(
        t=np.zeros(steps),
        q=np.zeros((steps, n)),
        u=np.zeros((steps, n)),
        scale=np.zeros(steps),
        cost=np.zeros(steps),
        failed=np.zeros(steps, bool),
    )
    jax.block_until_ready(make_problem(q, qd, t))  # compile outside the timing
    t0 = time.perf_counter()
    for k in range(steps):
        prob = make_problem(q, qd, t)
        u, scales, ok = reference.solve_hierarchy(prob, big_m=big_m, solver=solver)
        failed = not bool(ok[0])
        if failed:
            u = np.zeros(n)
        out["t"][k], out["q"][k], out["u"][k] = t, q, u
        d = u - np.asarray(prob.u_ref)
        cost = 0.5 * d @ np.asarray(prob.metric) @ d
        out["scale"][k], out["cost"][k], out["failed"][k] = 0.0 if failed else scales[0], cost, failed
        q, qd, t = q + CYCLE * u, u, t + CYCLE
    out["wall_s"] = time.perf_counter() - t0
    return out


def _row(scale, cost):
    return dict(mean_scale=float(np.mean(scale)), mean_cost=float(np.mean(cost)))


def max_abs_elbow_vy(sys_, q, qd):
    """max over cycles of |ẏ| of the elbow centre [m/s] (world y row of its Jacobian times q̇)."""
    J = np.asarray(jax.vmap(lambda x: kin.jacobian(sys_.robots[0], x, "elbow"))(jnp.asarray(q)))
    return float(np.abs(np.einsum("sj,sj->s", J[:, 1, :], qd)).max())


def _claims(res):
    scen = res.scenario
    sys_, levels, overrides, steps = (scen.extra[k] for k in ("system", "levels", "overrides", "steps"))
    ran = scen.phases[0].rollout.method
    logs, wall, first = {ran: res.log}, {ran: res.wall_s[0]}, {ran: res.compile_s[0]}
    for method in ESNS_METHODS:
        if method not in logs:
            logs[method], first[method], wall[method] = timed_rollout(
                rollout(sys_, levels, overrides, method), scen.q0, steps
            )
    tab = {m: dict(_row(logs[m].scales[:, 0], logs[m].cost), wall_s=round(wall[m], 3)) for m in ESNS_METHODS}
    viol = {m: limit_violation(sys_, logs[m]) for m in ESNS_METHODS}
    elbow = {m: max_abs_elbow_vy(sys_, logs[m].q, logs[m].qd) for m in ESNS_METHODS}
    make_problem = problem_fn(sys_, levels, overrides)
    for M in BIG_M:
        name = f"qp_M{M:.0e}".replace("e+0", "e")
        run = qp_loop(sys_, levels, overrides, scen.q0, steps, M, make_problem=make_problem)
        ok = ~run["failed"]
        row = _row(run["scale"], run["cost"])
        row.update(
            failures=int(run["failed"].sum()),
            t_first_failure=float(run["t"][run["failed"]][0]) if run["failed"].any() else None,
            mean_scale_solved=float(run["scale"][ok].mean()) if ok.any() else None,
            mean_cost_solved=float(run["cost"][ok].mean()) if ok.any() else None,
            max_limit_violation=limit_violation(sys_, _qp_log(run)),
            wall_s=round(run["wall_s"], 2),
        )
        tab[name] = row
        elbow[name] = max_abs_elbow_vy(sys_, run["q"], run["u"])
    return dict(
        tab_4_4=tab,
        eSNS_limit_violation=viol,
        max_abs_elbow_vy=elbow,
        elbow_vy_limit=iiwa_star.ELBOW_VY_MAX,
        min_scale_by_method={m: float(logs[m].scales.min()) for m in ESNS_METHODS},
        cycles_by_status_by_method={
            m: {
                esns.STATUS_NAMES[c]: int((logs[m].status[:, 0] == c).sum())
                for c in sorted(esns.STATUS_NAMES)
                if (logs[m].status[:, 0] == c).any()
            }
            for m in ESNS_METHODS
        },
        t_task_dropped={
            m: [round(float(x), 4) for x in logs[m].t[logs[m].status[:, 0] == esns.TASK_DROPPED]] for m in ESNS_METHODS
        },
        mean_iterations_by_method={m: float(logs[m].iterations.sum(axis=1).mean()) for m in ESNS_METHODS},
        first_call_s_by_method={m: round(first[m], 2) for m in ESNS_METHODS},
        agreement={f"{a}_vs_{b}": trajectory_agreement(logs[a], logs[b]) for a, b in AGREEMENT},
        qp_solver=QP_SOLVER,
        star_centre=scen.extra["centre"],
        thesis=dict(tab_4_4=THESIS),
    )


def _qp_log(run):
    """The fields `limit_violation` reads: q, q̇ (= u at velocity level), q̈ by backward difference."""
    u = run["u"]
    return SimpleNamespace(q=run["q"], qd=u, qdd=np.diff(u, axis=0, prepend=np.zeros((1, u.shape[1]))) / CYCLE)


def build(short: bool = False, method: str = "basic", centre: str = "4.3.5-A") -> Scenario:
    """The case, run with `method`; its claims run every other method of ESNS_METHODS on its own
    closed loop, and the two big-M QPs."""
    sys_ = system()
    levels, overrides = task_levels(sys_, centre)
    duration = SHORT if short else DURATION
    ro = rollout(sys_, levels, overrides, method)
    steps = int(round(duration / CYCLE))
    return Scenario(
        KEY,
        TITLE,
        sys_,
        [Phase("process", ro, duration)],
        Q0,
        claims=_claims,
        assumptions=(
            f"star centre: {CENTRE_TEXT[centre]}; star in the world y-z plane, rays "
            "counter-clockwise from +y, out and back in 0.5 s each (our reading of Fig. 4.2)",
            f"joint position limits: (4.9) with K = {JOINT_K:g}, v̄ = q̇_max of Tab. 4.3; at "
            "velocity level no acceleration cap enters the bounds",
            "elbow y-velocity rows bound ė directly (no shaping gain)",
            f"QP route: qpsolvers' {QP_SOLVER} on (4.38) (the thesis used qpOASES); a failed "
            "cycle applies u = 0 and counts with scale 0 and cost 0 in the means",
            "each method runs its own closed loop from q0; the means are over every cycle",
        ),
        extra=dict(system=sys_, levels=levels, overrides=overrides, steps=steps, centre=centre),
    )
