"""Per-cycle latency of a real-time control step (esns.compile_step) against mink and the QP route.

The two cases of benchmarks/esns_solve.py: (a) iiwa7 star, one level (6-row pose task, joint
position limits shaped by (4.9) with the Tab. 4.3 velocity limits, elbow y-velocity ≤ 0.35 m/s);
(b) 17-DoF mobile dual arm, three levels of Tab. 4.6. S distinct states (as esns_solve builds
them) are cycled through. Rows, all in one process, on one core (`--core`, default 0):

* eSNS step, state → u: `compile_step(state ↦ task.to_problem ∘ solve)`, i.e. FK, Jacobians,
  Tab. 4.1 and the solve. eSNS solve, problem → u: the prebuilt Tab. 4.1 problem's arrays are the
  step's input (the scope of esns_solve's figures).
* "scan": inside one jitted lax.scan over S states; a latency sample is one scan's time / S, so
  p50/p99/max are over calls/S scans. "call": one Python call per cycle, each timed (perf_counter_ns): `step.call_packed(x)` with
  the state already packed (`step(q, qd, t)` adds the copy into the step's buffer).
* mink (PyPI, `solve_ik`, one step, daqp): same MJCF, the same (4.9)-shaped joint and elbow rows
  as mink `Limit`s; the tasks become weighted FrameTasks (mink has no
  priorities), per call `Configuration.update(q)`, `set_target`, `solve_ik`. State → Δq.
* QP route: `esns.reference.solve_hierarchy` (4.38), quadprog, on the prebuilt problem (solve scope).

Prints a table and appends it to BENCHMARKS.md: `python benchmarks/esns_latency.py`. A busy
machine shows in p99/max: run it when nothing else runs, and compare only rows of one run.
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import time

import numpy as np

# mink's Levenberg-Marquardt damping (added to the QP Hessian): the tasks leave 1 (a) and 10 (b)
# directions free, and daqp needs a strictly convex QP; eSNS regularises them with u_ref = 0, H = I
DAMPING = 1e-6
JOINT_K = 10.0  # [1/s], the joint rows' K of iiwa_star / mobile_dual (overrides)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--calls", type=int, default=100_000, help="latency samples per row (per-call rows)")
    ap.add_argument("--peer-calls", type=int, default=None, help="calls for the mink / QP rows (default --calls)")
    ap.add_argument("--states", type=int, default=1000)
    ap.add_argument("--core", type=int, default=0, help="pin the process to this core (-1: leave as is)")
    ap.add_argument("--method", default="fast")
    ap.add_argument("--no-append", action="store_true")
    args = ap.parse_args()
    load_before = os.getloadavg()[0]  # read before the measurements (they load the machine themselves)
    if args.core >= 0:
        os.sched_setaffinity(0, {args.core})  # before JAX starts its thread pools
    import jax

    jax.config.update("jax_enable_x64", True)
    from esns_solve import publish

    from jcbp.cases import iiwa_star, mobile_dual

    peer_calls = args.peer_calls or args.calls
    rows = []
    for name, case, mink_case in (
        ("(a) iiwa7 star, 1 level", iiwa_star, _mink_iiwa),
        ("(b) mobile dual arm, 3 levels", mobile_dual, _mink_mobile),
    ):
        rows += run_case(name, case, mink_case, args.states, args.calls, peer_calls, args.method)
    dev = jax.devices()[0]
    cores = sorted(os.sched_getaffinity(0))
    head = (
        f"## esns_latency — {datetime.date.today()} — {platform.node()} ({os.cpu_count()} cores, pinned to "
        f"{cores}; load average before {load_before:.1f}), {dev.platform}, float64, "
        f"eSNS method={args.method}, jax {jax.__version__}, mink {_version('mink')}\n\n"
        "| case | scope | solver | mode | p50 [µs] | p99 [µs] | max [µs] | samples | mink p50 / this | "
        "quadprog p50 / this |\n|---|---|---|---|---|---|---|---|---|---|\n"
    )
    body = "".join(
        f"| {c} | {sc} | {s} | {m} | {p50:.1f} | {p99:.1f} | {mx:.0f} | {k} | {r1:.2f} | {r2:.2f} |\n"
        for c, sc, s, m, p50, p99, mx, k, r1, r2 in rows
    )
    publish(head + body, "esns_latency.md", append=not args.no_append)


def _version(pkg):
    from importlib.metadata import version

    return version(pkg)


def percentiles(samples_ns):
    s = np.asarray(samples_ns, float) / 1e3
    return float(np.percentile(s, 50)), float(np.percentile(s, 99)), float(s.max())


def time_calls(fn, inputs, calls):
    """fn(inputs[i % S]) timed one call at a time after one warm-up pass over the inputs."""
    for x in inputs:
        fn(x)
    S = len(inputs)
    out = np.empty(calls, np.int64)
    clock = time.perf_counter_ns
    for i in range(calls):
        x = inputs[i % S]
        t0 = clock()
        fn(x)
        out[i] = clock() - t0
    return percentiles(out)


def time_scan(fn, X, calls):
    """Per-solve time of one jitted lax.scan of fn over X (S, size); calls // S scans."""
    import jax

    run = jax.jit(lambda X: jax.lax.scan(lambda c, x: (c, fn(x)), 0, X)[1])
    jax.block_until_ready(run(X))
    S = X.shape[0]
    reps = max(1, calls // S)
    out = np.empty(reps, np.int64)
    for r in range(reps):
        t0 = time.perf_counter_ns()
        jax.block_until_ready(run(X))
        out[r] = (time.perf_counter_ns() - t0) // S
    return percentiles(out), reps * S


def case_steps(case, S, method):
    """The case's S states and its two compiled steps: (robot, states, full step state → u, its
    packed inputs (S, ·), the solve-only step problem → u, its packed inputs, the S problems)."""
    import jax
    import jax.numpy as jnp

    from jcbp import esns, kin, task

    sys_ = case.system()
    robot = sys_.robots[0]
    q0 = np.asarray(kin.home(robot))
    levels, overrides = case.task_levels(sys_, q0)
    ts = np.linspace(0.0, 8.0, S)
    states = [case.state(sys_, t, seed=i) for i, t in enumerate(ts)]
    Q = np.stack([s[0] for s in states])
    QD = np.stack([s[1] for s in states])

    def build(q, qd, t):
        return task.to_problem(sys_, levels, q, qd, t, control="velocity", overrides=overrides)

    full = esns.compile_step(build, (Q[0], QD[0], ts[0]), method=method, names=("q", "qd", "t"))
    X_full = np.concatenate([Q, QD, ts[:, None]], axis=1)

    problems = jax.jit(jax.vmap(build))(jnp.asarray(Q), jnp.asarray(QD), jnp.asarray(ts))
    leaves, treedef = jax.tree.flatten(problems)
    leaves = [np.asarray(x) for x in leaves]
    solve_only = esns.compile_step(
        lambda *xs: jax.tree.unflatten(treedef, xs), tuple(x[0] for x in leaves), method=method
    )
    X_solve = np.concatenate([x.reshape(S, -1).astype(float) for x in leaves], axis=1)
    singles = [
        esns.Problem(levels=p.levels, metric=p.metric, u_ref=p.u_ref)
        for p in (jax.tree.unflatten(treedef, [x[i] for x in leaves]) for i in range(S))
    ]
    return robot, states, full, X_full, solve_only, X_solve, singles


def run_case(name, case, mink_case, S, calls, peer_calls, method):
    import jax.numpy as jnp

    from jcbp.esns import reference as ref

    robot, states, full, X_full, solve_only, X_solve, singles = case_steps(case, S, method)
    res = {}
    for scope, step, X in (("state → u", full, X_full), ("problem → u", solve_only, X_solve)):
        res[(scope, "scan")] = time_scan(step.fn, jnp.asarray(X), calls)
        res[(scope, "call")] = (time_calls(step.call_packed, list(X), calls), calls)
    # the two compiled steps give the same u (same problems, same solver)
    gap = max(
        np.abs(full.call_packed(X_full[i])[: robot.dof] - solve_only.call_packed(X_solve[i])[: robot.dof]).max()
        for i in range(0, S, max(1, S // 20))
    )

    qp = time_calls(lambda p: ref.solve_hierarchy(p, big_m=1e6, solver="quadprog"), singles, peer_calls)
    mink_fn, mink_inputs = mink_case(robot, states)
    mk = time_calls(mink_fn, mink_inputs, peer_calls)

    rows = []
    for (scope, mode), ((p50, p99, mx), k) in res.items():
        rows.append((name, scope, f"eSNS {method}", mode, p50, p99, mx, k, mk[0] / p50, qp[0] / p50))
    rows.append((name, "state → Δq", "mink solve_ik (daqp)", "call", *mk, peer_calls, 1.0, qp[0] / mk[0]))
    rows.append((name, "problem → u", "QP route (4.38), quadprog", "call", *qp, peer_calls, mk[0] / qp[0], 1.0))
    print(f"{name}: max |u(state → u) − u(problem → u)| = {gap:.2g}")
    return rows


def _band_49(value, lower, upper, K, v_max):
    """(4.9) bounds on the rate of `value` [units/s], as jcbp.task.levels shapes them (the recovery
    from outside a band capped at v̄): returns (lower, upper)."""
    hi = np.minimum(K * (upper - value), v_max)
    lo = np.maximum(K * (lower - value), -v_max)
    return np.minimum(lo, hi), np.maximum(hi, np.minimum(lo, v_max))


def _mink_limit(mink, rows):
    """A mink Limit from rows(configuration) → (J (r, nv), rate lower (r,), rate upper (r,)):
    lower dt ≤ J Δq ≤ upper dt, i.e. the same rows eSNS gets at velocity level."""

    class Rows(mink.Limit):
        def compute_qp_inequalities(self, configuration, dt):
            J, lo, hi = rows(configuration)
            return mink.limits.Constraint(G=np.vstack([J, -J]), h=np.concatenate([hi * dt, -lo * dt]))

    return Rows()


def _mink_setup(robot):
    """mink's model and configuration, and the joint rows of iiwa_star / mobile_dual: (4.9) with
    K = 10 and v̄ = q̇_max on the position limits (mink's ConfigurationLimit + VelocityLimit would
    be infeasible outside a limit by more than v̄ dt, where (4.9) recovers at v̄)."""
    import mink
    import mujoco

    model = mujoco.MjModel.from_xml_path(robot.mjcf_path)
    cfg = mink.Configuration(model)
    eye = np.eye(model.nv)
    joints = _mink_limit(mink, lambda c: (eye, *_band_49(c.q, robot.q_min, robot.q_max, JOINT_K, robot.qd_max)))
    return mink, mujoco, model, cfg, [joints]


def _site_world_jacobian(mujoco, model, data, site):
    jp = np.zeros((3, model.nv))
    mujoco.mj_jacSite(model, data, jp, None, site)
    return jp


def _mink_iiwa(robot, states):
    """4.3.5-A with mink: FrameTask on the TCP (pose on the star, initial orientation), the joint rows,
    the elbow y-velocity bound |J_y q̇| ≤ 0.35 m/s."""
    from jcbp import kin, task
    from jcbp.cases import iiwa_star

    dt = 0.001
    mink, mujoco, model, cfg, limits = _mink_setup(robot)
    elbow = model.site("elbow").id
    v = np.array([iiwa_star.ELBOW_VY_MAX])
    limits.append(_mink_limit(mink, lambda c: (_site_world_jacobian(mujoco, model, c.data, elbow)[1:2], -v, v)))
    tcp = mink.FrameTask("tcp", "site", position_cost=1.0, orientation_cost=1.0)
    # the targets the eSNS pose task tracks (iiwa_star.task_levels): the star around the TCP at
    # home, the orientation held
    pos0, quat0 = kin.system_frame_pose(iiwa_star.system(), np.asarray(kin.home(robot)), *iiwa_star.TCP)
    star = task.star_path(np.asarray(pos0))
    rot = mink.SO3(np.asarray(quat0, float))
    inputs = [
        (np.asarray(q, float), mink.SE3.from_rotation_and_translation(rot, np.asarray(star(t)[0], float)))
        for q, _, t in states
    ]

    def step(inp):
        q, target = inp
        cfg.update(q)
        tcp.set_target(target)
        return mink.solve_ik(cfg, [tcp], dt, "daqp", damping=DAMPING, limits=limits)

    return step, inputs


def _mink_mobile(robot, states):
    """4.3.5-C with mink: the base y trajectory and both TCP position tasks as weighted FrameTasks
    (position only; mink has no priority levels), the joint rows, the elbow y position bands of
    Tab. 4.5 shaped by (4.9) with mobile_dual's K = 10, v̄ = 0.5 m/s."""
    from jcbp import kin, task
    from jcbp.cases import mobile_dual as md

    dt = md.CYCLE
    mink, mujoco, model, cfg, limits = _mink_setup(robot)
    g = md.task_levels(md.system(), np.asarray(kin.home(robot)))[1]["link_position"]
    sites = [(model.site("left_elbow").id, md.LEFT_ELBOW_Y), (model.site("right_elbow").id, md.RIGHT_ELBOW_Y)]

    def elbow_rows(c):
        J = np.stack([_site_world_jacobian(mujoco, model, c.data, sid)[1] for sid, _ in sites])
        y = np.array([c.data.site_xpos[sid][1] for sid, _ in sites])
        lo, hi = (np.array([b[i] for _, b in sites]) for i in (0, 1))
        return (J, *_band_49(y, lo, hi, g.K, g.v_max))

    limits.append(_mink_limit(mink, elbow_rows))
    sys_ = md.system()
    q_home = np.asarray(kin.home(robot))
    left0, _ = kin.system_frame_pose(sys_, q_home, md.ROBOT, "left_tcp")
    right0, _ = kin.system_frame_pose(sys_, q_home, md.ROBOT, "right_tcp")
    base0, _ = kin.system_frame_pose(sys_, q_home, md.ROBOT, "base_centre")
    star = task.star_path(np.asarray(left0), ray_time=1.0)
    d = np.asarray(right0) - md.C0
    circle = task.circle_path(md.C0, md.R0, 8.0, start_angle=float(np.arctan2(-d[0], d[1])))
    tasks = [
        mink.FrameTask("base_centre", "site", position_cost=[0.0, 1.0, 0.0], orientation_cost=0.0),
        mink.FrameTask("left_tcp", "site", position_cost=1.0, orientation_cost=0.0),
        mink.FrameTask("right_tcp", "site", position_cost=1.0, orientation_cost=0.0),
    ]
    ident = mink.SO3.identity()
    inputs = []
    for q, _, t in states:
        s, _, _ = task.trapezoidal(t, md.BASE_ACC, md.BASE_VEL, 0.5)
        base = np.asarray(base0, float).copy()
        base[1] = float(s)
        targets = [
            mink.SE3.from_rotation_and_translation(ident, np.asarray(p, float))
            for p in (base, star(t)[0], circle(t)[0])
        ]
        inputs.append((np.asarray(q, float), targets))

    def step(inp):
        q, targets = inp
        cfg.update(q)
        for tk, tg in zip(tasks, targets):
            tk.set_target(tg)
        return mink.solve_ik(cfg, tasks, dt, "daqp", damping=DAMPING, limits=limits)

    return step, inputs


if __name__ == "__main__":
    main()
