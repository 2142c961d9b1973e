"""Per-solve time of the eSNS solvers against the per-level QP route (quadprog, proxsuite).

(a) iiwa7 star of 4.3.5-A: one level, 6-row pose task + 7 joint rows shaped by (4.9) + elbow
    y-velocity row, velocity level. (b) the 17-DoF mobile dual arm, three levels of Tab. 4.6.
S states along the path are built by jcbp.task (Tab. 4.1), then solved inside one jitted
`lax.scan` so dispatch is amortised; the time per solve is the median of repeats / S. The QP
route solves the same problems level by level with (4.38) (big-M = 1e6) through qpsolvers, in a
Python loop (its own overhead included, as a user would run it). Prints a table and appends it to
BENCHMARKS.md. Run on one core: `taskset -c 0 python benchmarks/esns_solve.py`.
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import time

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from jcbp import esns, kin, task  # noqa: E402
from jcbp.cases import iiwa_star, mobile_dual  # noqa: E402


def build(case, S):
    sys_ = case.system()
    robot = sys_.robots[0]
    q0 = np.asarray(kin.home(robot))
    levels, overrides = case.task_levels(sys_, q0)
    ts = np.linspace(0.0, 8.0, S)
    states = [case.state(sys_, t, seed=i) for i, t in enumerate(ts)]
    Q = jnp.asarray(np.stack([s[0] for s in states]))
    QD = jnp.asarray(np.stack([s[1] for s in states]))
    T = jnp.asarray(ts)
    make = jax.jit(
        jax.vmap(lambda q, qd, t: task.to_problem(sys_, levels, q, qd, t, control="velocity", overrides=overrides))
    )
    return make(Q, QD, T)


def time_scan(problems, method, repeats):
    """method "<m>" or "<m>+warm" (each solve warm-started from the previous problem's solution)."""
    method, _, warm = method.partition("+")

    def run(ps):
        first = jax.tree.map(lambda x: x[0], ps)
        shapes = jax.eval_shape(lambda: esns.solve(first, method=method).warm) if warm else None
        w0 = jax.tree.map(lambda x: jnp.zeros(x.shape, x.dtype), shapes) if warm else None

        def step(carry, p):
            its, w = carry
            sol = esns.solve(p, method=method, warm=w)
            return (its + sol.iterations.sum().astype(its.dtype), sol.warm if warm else None), (sol.u, sol.scales)

        (its, _), out = jax.lax.scan(step, (jnp.zeros((), jnp.int32), w0), ps)
        return its, out

    f = jax.jit(run)
    t0 = time.perf_counter()
    its, out = f(problems)
    jax.block_until_ready(out)
    compile_s = time.perf_counter() - t0
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(f(problems))
        times.append(time.perf_counter() - t0)
    S = problems.metric.shape[0]
    return np.median(times) / S * 1e6, compile_s, int(its) / S, jax.tree.map(np.asarray, out)


def time_qp(problems, solver, count):
    from jcbp.esns import reference as ref

    S = problems.metric.shape[0]
    idx = np.linspace(0, S - 1, count).astype(int)
    singles = [jax.tree.map(lambda x: np.asarray(x[i]), problems) for i in idx]
    singles = [esns.Problem(levels=p.levels, metric=p.metric, u_ref=p.u_ref) for p in singles]
    out = []
    t0 = time.perf_counter()
    for p in singles:
        out.append(ref.solve_hierarchy(p, big_m=1e6, solver=solver))
    return (time.perf_counter() - t0) / count * 1e6, idx, out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--states", type=int, default=1000)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--qp-count", type=int, default=300)
    ap.add_argument("--methods", default=",".join(esns.METHODS + ("opt+warm", "fast_opt+warm")))
    ap.add_argument("--cases", default="a,b")
    ap.add_argument("--no-append", action="store_true")
    args = ap.parse_args()
    methods = args.methods.split(",")
    for needed in ("fast", "opt"):  # the rows below compare against them
        if needed not in methods:
            methods.insert(0, needed)
    rows = []
    cases = {"a": ("(a) iiwa7 star, 1 level", iiwa_star), "b": ("(b) mobile dual arm, 3 levels", mobile_dual)}
    for name, case in (cases[c] for c in args.cases.split(",")):
        probs = build(case, args.states)
        res = {m: time_scan(probs, m, args.repeats) for m in methods}
        qp = {s: time_qp(probs, s, args.qp_count) for s in ("quadprog", "proxqp")}
        u_fast = res["fast"][3][0]
        _, idx, qp_out = qp["quadprog"]
        scale_gap = np.mean([np.mean(o[1]) for o in qp_out]) - np.mean(res["opt"][3][1][idx])
        for m in methods:
            us, comp, its, (u_m, _) = res[m]
            if m != "fast":
                du = np.abs(u_m - res["opt" if "opt" in m else "fast"][3][0]).max()
                print(f"{name}: {m}: max |u − u_{'opt' if 'opt' in m else 'fast'}| = {du:.2g}", flush=True)
            rows.append((name, m, us, comp, its, qp["quadprog"][0] / us, qp["proxqp"][0] / us))
        print(f"{name}: mean scale QP(4.38) − Opt-eSNS = {scale_gap:+.3g}; |u_fast| max {np.abs(u_fast).max():.3g}")
        rows.append((name, "QP quadprog", qp["quadprog"][0], 0.0, 0.0, 1.0, np.nan))
        rows.append((name, "QP proxsuite (proxqp)", qp["proxqp"][0], 0.0, 0.0, np.nan, 1.0))
    dev = jax.devices()[0]
    head = (
        f"## esns_solve — {datetime.date.today()} — {platform.node()} ({os.cpu_count()} cores visible, "
        f"{dev.platform}: {dev.device_kind}), float64, {args.states} states per scan, jax {jax.__version__}; "
        "+warm: each solve warm-started from the previous state's solution\n\n"
        "| case | solver | µs / solve | compile [s] | iterations / solve | quadprog / this | proxsuite / this |\n"
        "|---|---|---|---|---|---|---|\n"
    )
    body = "".join(
        f"| {c} | {m} | {us:.2f} | {comp:.1f} | {its:.2f} | {r1:.1f} | {r2:.1f} |\n"
        for c, m, us, comp, its, r1, r2 in rows
    )
    publish(head + body, "esns_solve.md", append=not args.no_append)


def publish(table: str, name: str, append: bool):
    """Print a benchmark table, append it to BENCHMARKS.md if asked, and write it to $OUT/name
    when $OUT is set (a device run's results come back from there)."""
    print(table)
    if append:
        with open(os.path.join(os.path.dirname(__file__), "..", "BENCHMARKS.md"), "a") as fh:
            fh.write("\n" + table)
    out = os.environ.get("OUT")
    if out:
        with open(os.path.join(out, name), "w") as fh:
            fh.write(table)


def publish_json(records, name: str):
    """Write a benchmark's records to $OUT/name (JSON) when $OUT is set: what
    benchmarks/gpu/run.py reads for its summary."""
    out = os.environ.get("OUT")
    if out:
        import json

        with open(os.path.join(out, name), "w") as fh:
            json.dump(records, fh, indent=1, default=float)


if __name__ == "__main__":
    main()
