"""Batched eSNS throughput (issue 4): case (a), the iiwa7 star problem of 4.3.5-A (one level:
6-row pose task + 7 joint rows + elbow row, velocity level), at batch 10³ … 10⁶ on the default
JAX device (an H100 when run there), float64 and float32.

The batch is S = 1000 distinct states built by jcbp.task (Tab. 4.1), tiled to B problems; one
jitted `esns.solve` over the batch (vmap). Peers in the same run: (1) the per-level QP route
(4.38) through quadprog on this host's CPU, one core, in a Python loop; (2) "MJX-style batched
dense solves": the same batch's equality part only, u = H⁻¹Aᵀ(A H⁻¹ Aᵀ)⁻¹ b by batched
Cholesky/solve on the device — what a dense batched linear-algebra route costs without any
inequality handling (a floor, not an equivalent). Iterations per solve are reported alongside.
Prints a table and writes it to $OUT/esns_throughput.md (append it to BENCHMARKS.md by hand or
with --append).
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
from _trace import print_trace  # noqa: E402
from esns_solve import build, publish, publish_json, time_qp  # noqa: E402  (same problems as the one-core benchmark)

from jcbp import esns  # noqa: E402
from jcbp.cases import iiwa_star, mobile_dual  # noqa: E402
from jcbp.esns import kernel  # noqa: E402


def tile(problems, B, dtype):
    S = problems.u_ref.shape[0]
    reps = -(-B // S)
    return jax.tree.map(
        lambda x: jnp.asarray(
            jnp.concatenate([x] * reps)[:B], dtype if jnp.issubdtype(x.dtype, jnp.floating) else x.dtype
        ),
        problems,
    )


def timed(f, *args, repeats):
    """(median steady time, output, first-call time: trace + compile + one run) [s]."""
    t0 = time.perf_counter()
    out = f(*args)
    jax.block_until_ready(out)
    first = time.perf_counter() - t0
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(f(*args))
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts)), out, first


def tiny(S, seed=0):
    """S random 3-DoF problems of one level: 2 equality rows, the box |u| ≤ 0.5 (the dry run's case:
    the smallest that saturates, so the kernel's every path is compiled in seconds, not minutes)."""
    rng = np.random.default_rng(seed)
    lvl = esns.Level(
        A=rng.normal(size=(S, 2, 3)),
        b=rng.normal(size=(S, 2)),
        C=np.broadcast_to(np.eye(3), (S, 3, 3)).copy(),
        lower=np.full((S, 3), -0.5),
        upper=np.full((S, 3), 0.5),
    )
    return esns.Problem(levels=(lvl,))


@jax.jit
def dense_equality(p):
    lv = p.levels[0]
    A, b = lv.A, lv.b
    H = (
        jnp.broadcast_to(jnp.eye(A.shape[-1], dtype=A.dtype), A.shape[:-2] + (A.shape[-1],) * 2)
        if p.metric_is_identity
        else p.metric
    )
    HiAt = jnp.linalg.solve(H, jnp.swapaxes(A, -1, -2))
    G = A @ HiAt
    lam = jnp.linalg.solve(G, b[..., None])
    return (HiAt @ lam)[..., 0]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--batches", default="1000,10000,100000,1000000")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--qp-count", type=int, default=200)
    ap.add_argument("--dtypes", default="float64,float32")
    ap.add_argument("--reduce", default="gs", help="comma list of level starts: gs (no LAPACK), svd (reference)")
    ap.add_argument(
        "--kernel-blocks",
        default="",
        help="comma list of lanes per program: add esns.solve(backend='pallas') (reduce gs) with each block",
    )
    ap.add_argument("--trace", type=int, default=0, help="print a profiler trace of 3 solves at this batch")
    ap.add_argument(
        "--case", default="a", choices=("a", "b", "tiny"), help="a: 4.3.5-A; b: the 17-DoF case; tiny: 3 DoF (dry run)"
    )
    ap.add_argument("--methods", default="fast", help="comma list of esns.solve methods (each with every --reduce)")
    ap.add_argument("--append", action="store_true")
    args = ap.parse_args()
    base = {"a": lambda: build(iiwa_star, 1000), "b": lambda: build(mobile_dual, 1000), "tiny": lambda: tiny(1000)}[
        args.case
    ]()
    qp_us, _, _ = time_qp(base, "quadprog", args.qp_count)
    qp_rate = 1e6 / qp_us
    rows = []
    reduces = args.reduce.split(",")
    methods = args.methods.split(",")
    solvers = {
        (r if methods == ["fast"] else f"{m} {r}"): jax.jit(lambda p, m=m, r=r: esns.solve(p, method=m, reduce=r))
        for m in methods
        for r in reduces
    }
    for b in (int(x) for x in args.kernel_blocks.split(",") if x):
        solvers[f"pallas b={b}"] = jax.jit(
            lambda p, b=b: kernel.solve(p, method="fast", block=b)
        )  # backend="pallas", this block
    for dt in args.dtypes.split(","):
        dtype = jnp.dtype(dt)
        for B in (int(x) for x in args.batches.split(",")):
            p = tile(base, B, dtype)
            td, _, _ = timed(dense_equality, p, repeats=args.repeats)
            first = None
            for red, solve in solvers.items():
                try:
                    t, sol, t_first = timed(solve, p, repeats=args.repeats)
                except Exception as e:  # a kernel that does not compile here: say so, keep the other rows
                    print(f"{red} at batch {B}: {type(e).__name__}: {str(e)[:300]}", flush=True)
                    continue
                print(f"  {red}: first call {t_first:.1f} s, steady {t * 1e3:.2f} ms", flush=True)
                its = float(np.mean(np.asarray(sol.iterations)))
                nan = int(np.isnan(np.asarray(sol.u)).any(axis=-1).sum())
                same = "–"
                if first is None:
                    first = jax.tree.map(np.asarray, sol)
                else:  # against the first variant: statuses, and u relative to 1 + |u|
                    du = np.abs(np.asarray(sol.u) - first.u).max() / (1 + np.abs(first.u).max())
                    st = "same statuses" if np.array_equal(np.asarray(sol.status), first.status) else "STATUSES DIFFER"
                    same = f"{st}, Δu {du:.1g}"
                rows.append((dt, B, red, B / t, t_first, its, nan, B / td, B / t / qp_rate, same))
                print(rows[-1], flush=True)
                if B == args.trace:
                    print_trace(lambda s=solve, p=p: jax.block_until_ready(s(p)), 3)
                del sol
            del p, first
            publish_rows(args, rows, qp_rate, final=False)
    publish_rows(args, rows, qp_rate, final=True)


CASES = {"a": "case (a) iiwa7 star", "b": "case (b) 17-DoF mobile dual arm", "tiny": "tiny 3-DoF case (dry run)"}


def publish_rows(args, rows, qp_rate, final):
    """The table and records so far to $OUT (after every batch, so a run stopped at its time
    limit keeps the finished rows); printed and appended to BENCHMARKS.md only when final."""
    if not final and not os.environ.get("OUT"):
        return
    dev = jax.devices()[0]
    head = (
        f"## esns_throughput — {datetime.date.today()} — {platform.node()} ({dev.platform}: {dev.device_kind}), "
        f"jax {jax.__version__}, {CASES[args.case]}, methods {args.methods}, batch of tiled distinct states; "
        "level start gs = Gram-Schmidt only (no LAPACK), svd = the SVD reference, pallas b = the whole solve "
        "(gs) as one Pallas kernel, b problems per program\n\n"
        f"quadprog QP route (4.38) on this host's CPU, one core: {qp_rate:.3g} solves/s\n\n"
        "| dtype | batch | level start | eSNS solves/s | first call [s] | iterations / solve | NaN rows "
        "| dense equality-only solves/s | eSNS / quadprog | vs the first row |\n"
        "|---|---|---|---|---|---|---|---|---|---|\n"
    )
    body = "".join(
        f"| {dt} | {B:,} | {red} | {r:.3g} | {t1:.1f} | {its:.2f} | {nan} | {rd:.3g} | {ratio:.3g} | {same} |\n"
        for dt, B, red, r, t1, its, nan, rd, ratio, same in rows
    )
    if final:
        publish(head + body, "esns_throughput.md", append=args.append)
    else:
        with open(os.path.join(os.environ["OUT"], "esns_throughput.md"), "w") as fh:
            fh.write(head + body)
    keys = ("dtype", "batch", "variant", "solves_per_s", "first_s", "iterations", "nan_rows", "dense_per_s")
    records = [dict(zip(keys, r[:8]), vs_quadprog=r[8], vs_first=r[9]) for r in rows]
    publish_json(records, "esns_throughput.json")


if __name__ == "__main__":
    main()
