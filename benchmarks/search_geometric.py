"""Geometric approach tasks (issue 6 §5), where pose IK does not apply: the t = 0 constraints of
the welding (3.4.2-B: tip on the seam start, torch ≥ 60°; 4 of 8 DoF constrained), deburring
(3.4.2-C: the cylinder tangent to the surface along the edge; 5 of 7) and the three-laser iiwa
(3.4.2-A-iiwa: three beams through their targets; 6 of 7) cases. N starts (Halton) per task through
`search.Approach` (limits hard, until="all"), collision-checked in MuJoCo C (the robots' own and
mutual pairs; the welding allows the torch–plate contact). Reported: success rate (valid =
converged ∧ in limits ∧ collision-free), distinct valid targets (max-norm tolerance 1e-2 rad),
mean iterations, wall time (first call, incl. compile, and a second call).

    python benchmarks/search_geometric.py [--starts 10000] [--backends xla,pallas] [--tasks welding]
                                          [--append]

Writes its table and records to $OUT/search_geometric.{md,json} when $OUT is set.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import time
from pathlib import Path

import jcbp  # noqa: F401
import jax

jax.config.update("jax_enable_x64", True)
import numpy as np  # noqa: E402

from jcbp import kin, search  # noqa: E402
from jcbp.cases import deburring, laser, welding  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def tasks():
    w = welding.system()
    yield "3.4.2-B welding", w, welding.process_task(w)[0], kin.Scene(w, allow=(welding.TORCH_ON_PLATE,))
    d = deburring.system()
    yield "3.4.2-C deburring", d, [deburring.constraints(d)], kin.Scene(d)
    scen = laser.iiwa.build(short=True)
    sys_ = scen.system
    yield "3.4.2-A three lasers (iiwa)", sys_, scen.phases[0].rollout.levels, kin.Scene(sys_)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--starts", type=int, default=10_000)
    ap.add_argument("--iters", type=int, default=150)
    ap.add_argument("--backends", default="xla", help="comma list: xla (the reference), pallas (one kernel)")
    ap.add_argument("--tasks", default="", help="comma list of words; run the tasks whose name holds one (default all)")
    ap.add_argument("--append", action="store_true")
    args = ap.parse_args()
    wanted = [w for w in args.tasks.split(",") if w]
    dev = jax.devices()[0]
    header = (
        f"### search_geometric — {datetime.date.today()} — {platform.node()} ({os.cpu_count()} cores), "
        f"JAX device {getattr(dev, 'device_kind', dev)}, float64, {args.starts} Halton starts, iters ≤ {args.iters}"
    )
    rows = [
        "| task | backend | constrained DoF | converged | valid (success) | distinct valid | mean iters | "
        "first call [s] | second call [s] | vs the first backend |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    print(header)
    records = []
    for name, sys_, levels, scene in tasks():
        if wanted and not any(w in name for w in wanted):
            continue
        first_r = None
        for backend in args.backends.split(","):
            approach = search.Approach(
                sys_, levels, iters=args.iters, scene=scene, collision_check="mujoco", d_safe=0.0, backend=backend
            )
            starts = search.starts(sys_, args.starts, jax.random.key(0), "halton")
            t0 = time.perf_counter()
            try:
                r = approach(starts)
                jax.block_until_ready(r.q)
            except Exception as e:  # a kernel that does not compile here: say so, keep the other rows
                print(f"{name} {backend}: {type(e).__name__}: {str(e)[:300]}", flush=True)
                continue
            first = time.perf_counter() - t0
            t0 = time.perf_counter()
            r = approach(starts)
            jax.block_until_ready(r.q)
            second = time.perf_counter() - t0
            same = "–"
            if first_r is None:
                first_r = r
            else:
                agree = np.mean(np.asarray(r.converged) == np.asarray(first_r.converged))
                dq = np.max(np.abs(np.asarray(r.q) - np.asarray(first_r.q)))
                same = f"converged agree {agree:.4f}, max Δq {dq:.1g}"
            rows_e = sum(c.dim for lv in levels for c in lv if c.bound_on == "value" and c.kind == "equality")
            distinct = len(search.select(r, "distance", tol=1e-2))
            rows.append(
                f"| {name} | {backend} | {rows_e} eq. rows of {sys_.dof} | {np.mean(np.asarray(r.converged)):.3f} | "
                f"{np.mean(np.asarray(r.valid)):.3f} | {distinct} | {np.mean(np.asarray(r.iterations)):.1f} | "
                f"{first:.1f} | {second:.1f} | {same} |"
            )
            print(rows[-1], flush=True)
            records.append(
                dict(
                    task=name,
                    backend=backend,
                    starts=args.starts,
                    converged=float(np.mean(np.asarray(r.converged))),
                    valid=float(np.mean(np.asarray(r.valid))),
                    distinct=distinct,
                    first_s=first,
                    second_s=second,
                )
            )
            if os.environ.get("OUT"):  # after every row: a run stopped at its time limit keeps these
                Path(os.environ["OUT"], "search_geometric.json").write_text(json.dumps(records, indent=1))
    table = "\n".join([header, "", *rows, ""])
    print(table)
    out = os.environ.get("OUT")
    if out:
        Path(out, "search_geometric.md").write_text(table)
        Path(out, "search_geometric.json").write_text(json.dumps(records, indent=1))
    if args.append:
        with open(ROOT / "BENCHMARKS.md", "a") as f:
            f.write("\n" + table)


if __name__ == "__main__":
    main()
