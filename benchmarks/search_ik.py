"""Full-pose IK through the approach search (issue 6): Panda and iiwa7, P problems × S starts, joint
limits hard, against pytorch-kinematics' PseudoInverseIK on the same device and the same targets.

    python benchmarks/search_ik.py [--robots panda,iiwa7] [--problems 1,10,100] [--starts 64]
                                   [--dtype float32] [--append]

Targets: the flange body's pose at random configurations inside the limits (reachable by
construction). jcbp: `search.Approach` on `task.cartesian_pose` (one compiled search for every
target: the target is a parameter), iterations capped at --iters, per-start stop at |e|∞ < --tol, a problem's
loop ending when one start has converged (--until any; --until all runs every start out);
the returned solution of a problem is its start with the smallest error. pytorch-kinematics:
`PseudoInverseIK(num_retries=S, joint_limits=…)` with its defaults otherwise (its default limit
handling: enforce_joint_limits=True), its best retry per problem. Success: position error < 5 mm
and rotation error < 0.05 rad. Reported: median wall time of repeated calls after a warm-up
(compile excluded and reported apart), success rate, p98 errors, the largest joint-limit
violation of the returned solutions. Prints a markdown table; --append adds it to BENCHMARKS.md.
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import time
from pathlib import Path

import jcbp  # noqa: F401  (XLA CPU flag before JAX starts)
import jax
import jax.numpy as jnp
import numpy as np

from jcbp import kin, search, task

ROOT = Path(__file__).resolve().parents[1]
POS_OK, ROT_OK = 5e-3, 0.05


def rot_angle(qa, qb):
    return 2 * np.arccos(np.clip(np.abs(np.sum(qa * qb, axis=-1)), 0.0, 1.0))


def targets(robot, body, P, seed):
    rng = np.random.default_rng(seed)
    lo, hi = robot.q_min, robot.q_max
    qs = rng.uniform(lo, hi, size=(P, robot.dof))
    pos, quat = jax.vmap(lambda q: kin.frame_pose(robot, q, body))(jnp.asarray(qs))
    return np.asarray(pos), np.asarray(quat)


def evaluate(robot, body, q, pos, quat):
    p, r = jax.vmap(lambda x: kin.frame_pose(robot, x, body))(jnp.asarray(q, dtype=jnp.result_type(float)))
    ep = np.linalg.norm(np.asarray(p) - pos, axis=-1)
    er = rot_angle(np.asarray(r), quat)
    viol = np.max(np.maximum(np.maximum(robot.q_min - q, q - robot.q_max), 0.0))
    ok = (ep < POS_OK) & (er < ROT_OK)
    return dict(success=float(np.mean(ok)), p98_pos_mm=float(np.quantile(ep, 0.98) * 1e3),
                p98_rot_rad=float(np.quantile(er, 0.98)), max_limit_violation=float(viol))


def timed(fn, repeats):
    t0 = time.perf_counter()
    out = fn()
    first = time.perf_counter() - t0
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts)), first, out


def run_jcbp(robot, body, pos, quat, S, iters, tol, dtype, repeats, seed, until):
    system = kin.System((robot,))

    def levels(target):
        p, r = target
        return [[task.cartesian_pose((robot.name, body), lambda t: p, lambda t: r)]]

    ap = search.Approach(system, levels, iters=iters, gain=1.0, step=0.3, tol=tol, secondary=False,
                         check_collision=False, until=until)
    P = len(pos)
    starts = search.starts(system, P * S, jax.random.key(seed), "uniform").reshape(P, S, -1).astype(dtype)
    params = (jnp.asarray(pos, dtype), jnp.asarray(quat, dtype))
    def call():
        r = ap._run(starts, params)  # the compiled search `ap(…)` runs, without its input checks
        jax.block_until_ready(r.error)
        return r

    med, first, r = timed(call, repeats)
    err = np.where(np.asarray(r.in_limits), np.asarray(r.error), np.inf)
    best = np.argmin(err, axis=1)
    q = np.asarray(r.q)[np.arange(P), best].astype(np.float64)
    res = evaluate(robot, body, q, pos, quat)
    res.update(time_ms=med * 1e3, first_s=first, mean_iterations=float(np.mean(np.asarray(r.iterations))),
               start_success=float(np.mean(np.asarray(r.converged))))
    return res


def run_pk(robot, body, pos, quat, S, dtype, repeats, device):
    import mujoco
    import pytorch_kinematics as pk
    import torch

    pk.mjcf.JOINT_TYPE_MAP = {int(mujoco.mjtJoint.mjJNT_HINGE): "revolute", int(mujoco.mjtJoint.mjJNT_SLIDE): "prismatic"}
    tdt = torch.float32 if dtype == jnp.float32 else torch.float64
    chain = pk.build_serial_chain_from_mjcf(open(robot.mjcf_path).read(), body).to(dtype=tdt, device=device)
    lim = torch.tensor(np.stack([robot.q_min, robot.q_max], axis=1), dtype=tdt, device=device)
    ik = pk.PseudoInverseIK(chain, num_retries=S, joint_limits=lim)
    from scipy.spatial.transform import Rotation

    R = Rotation.from_quat(np.roll(quat, -1, axis=1)).as_matrix()
    tf = pk.Transform3d(pos=torch.tensor(pos, dtype=tdt, device=device),
                        rot=torch.tensor(R, dtype=tdt, device=device), dtype=tdt, device=device)

    def call():
        sol = ik.solve(tf)
        if device != "cpu":
            torch.cuda.synchronize()
        return sol

    med, first, sol = timed(call, repeats)
    e = (sol.err_pos + sol.err_rot).detach().cpu().numpy()
    best = np.argmin(e, axis=1)
    q = sol.solutions.detach().cpu().numpy()[np.arange(len(pos)), best].astype(np.float64)
    res = evaluate(robot, body, q, pos, quat)
    res.update(time_ms=med * 1e3, first_s=first)
    return res


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--robots", default="panda,iiwa7")
    ap.add_argument("--problems", default="1,10,100")
    ap.add_argument("--starts", type=int, default=64)
    ap.add_argument("--iters", type=int, default=100)
    ap.add_argument("--tol", type=float, default=1e-3)
    ap.add_argument("--dtype", default="float32")
    ap.add_argument("--until", default="any", choices=("any", "all"))
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-peer", action="store_true")
    ap.add_argument("--append", action="store_true")
    args = ap.parse_args()
    if args.dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    dtype = jnp.float32 if args.dtype == "float32" else jnp.float64
    dev = jax.devices()[0]
    try:
        import torch

        tdev = "cuda" if torch.cuda.is_available() else "cpu"
        torch.set_num_threads(os.cpu_count() or 1)
    except ImportError:
        tdev = None
    card = getattr(dev, "device_kind", str(dev))
    header = (f"### search_ik — {datetime.date.today()} — {platform.node()} ({os.cpu_count()} cores), JAX device {card}, "
              f"torch {tdev}, {args.dtype}, {args.starts} starts/problem, jcbp iters ≤ {args.iters}, tol {args.tol:g}, "
              f"until={args.until}")
    rows = ["| robot | problems | solver | time [ms] | success | start success | p98 pos [mm] | p98 rot [rad] | "
            "max limit viol. | mean iters | ratio (pk/jcbp) |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    print(header)
    for name in args.robots.split(","):
        robot = kin.load(name)
        body = robot.body_names[robot.frame_body[robot.frame_index("flange")]]
        for P in (int(x) for x in args.problems.split(",")):
            pos, quat = targets(robot, body, P, seed=P)
            a = run_jcbp(robot, body, pos, quat, args.starts, args.iters, args.tol, dtype, args.repeats, seed=P,
                         until=args.until)
            b = None if args.no_peer or tdev is None else run_pk(robot, body, pos, quat, args.starts, dtype,
                                                                 args.repeats, tdev)
            ratio = f"{b['time_ms'] / a['time_ms']:.2f}" if b else "–"
            rows.append(f"| {name} | {P} | jcbp | {a['time_ms']:.2f} | {a['success']:.3f} | {a['start_success']:.3f} | "
                        f"{a['p98_pos_mm']:.3g} | {a['p98_rot_rad']:.3g} | {a['max_limit_violation']:.2g} | "
                        f"{a['mean_iterations']:.1f} | {ratio} |")
            if b:
                rows.append(f"| {name} | {P} | pytorch-kinematics | {b['time_ms']:.2f} | {b['success']:.3f} | – | "
                            f"{b['p98_pos_mm']:.3g} | {b['p98_rot_rad']:.3g} | {b['max_limit_violation']:.2g} | – | |")
            print(rows[-2] if b else "", rows[-1], sep="\n", flush=True)
    table = "\n".join([header, "", *rows, ""])
    print(table)
    out = os.environ.get("OUT")
    if out:
        Path(out, "search_ik.md").write_text(table)
    if args.append:
        with open(ROOT / "BENCHMARKS.md", "a") as f:
            f.write("\n" + table)


if __name__ == "__main__":
    main()
