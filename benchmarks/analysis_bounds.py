"""Benchmark: Theorem-1 constants over N samples of (q, t) for the iiwa pose task (case 1 of 4.4.1),
and a gain sweep of star-path rollouts (velocity level, 1 ms). Prints a table and appends it to
BENCHMARKS.md; records jax.devices(). Never asserts on time.

    python benchmarks/analysis_bounds.py [--samples 1000000] [--sweep 10000] [--sweep-seconds 8] [--no-append]
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import time
from pathlib import Path

import jcbp  # noqa: F401  (XLA flags before JAX starts)
import jax
import numpy as np

jax.config.update("jax_enable_x64", True)


def theorem1_constants(samples: int, chunk: int):
    from jcbp.analysis import studies, theorem1

    log = studies._clik("case1", "euler", law="task").run(studies.Q0_CASE1, 100.0, 0.01, steps=40)
    reg = theorem1.Region.around(np.asarray(log.q[-1]), 0.1)
    b = theorem1.Bounds(studies.system(), studies.case1_task())
    t0 = time.perf_counter()
    b.constants(reg, samples=chunk, chunk=chunk, refine_steps=0)  # compile
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    c = b.constants(reg, samples=samples, chunk=chunk, refine_steps=0)
    sample_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    b.constants(reg, samples=chunk, chunk=chunk, refine_steps=10)
    refine_s = time.perf_counter() - t0
    return dict(compile_s=compile_s, sample_s=sample_s, refine_s=refine_s, c=c)


def star_sweep(n: int, seconds: float, chunk: int):
    from jcbp.analysis import sweep
    from jcbp.cases import star

    scen = star.build_variant("velocity", method="fast")
    ro = scen.phases[0].rollout
    k = int(round(np.sqrt(n)))
    grid = dict(K=np.geomspace(5, 100, k), K1=np.geomspace(1, 30, max(1, n // k)))
    chunk = min(chunk, int(np.prod([len(v) for v in grid.values()])))
    t0 = time.perf_counter()
    first = dict(K=grid["K"][:1], K1=grid["K1"][:chunk])  # one chunk: compile + one chunk's run
    sweep.sweep(ro, scen.q0, duration=seconds, grid=first, chunk=chunk, progress=False)
    first_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    out = sweep.sweep(ro, scen.q0, duration=seconds, grid=grid, chunk=chunk, progress=True)
    run_s = time.perf_counter() - t0
    n_first = int(np.prod([len(v) for v in first.values()]))
    compile_s = max(first_s - run_s * n_first / int(np.prod(out["shape"])), 0.0)
    return dict(compile_s=compile_s, run_s=run_s, rollouts=int(np.prod(out["shape"])), best=out["best"])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=1_000_000)
    ap.add_argument("--chunk", type=int, default=16384)
    ap.add_argument("--sweep", type=int, default=10_000)
    ap.add_argument("--sweep-seconds", type=float, default=8.0)
    ap.add_argument("--sweep-chunk", type=int, default=256)
    ap.add_argument("--no-append", action="store_true")
    a = ap.parse_args()
    devs = jax.devices()
    th = theorem1_constants(a.samples, a.chunk)
    sw = star_sweep(a.sweep, a.sweep_seconds, a.sweep_chunk) if a.sweep > 0 else None
    today = datetime.date.today().isoformat()
    lines = [
        f"## analysis_bounds — {today} — {platform.node()} ({os.cpu_count()} cores), devices {devs}, float64, jax {jax.__version__}",
        "",
        "| what | size | compile [s] | run [s] | per item |",
        "|---|---|---|---|---|",
        f"| Theorem-1 constants, iiwa pose task (sampling, vmapped autodiff J and Hessian) | {a.samples} samples | "
        f"{th['compile_s']:.1f} | {th['sample_s']:.1f} | {1e6 * th['sample_s'] / a.samples:.1f} µs/sample |",
        f"| + optax refinement (10 FD-Adam steps from the 8 worst samples of each constant) | 4 × 8 starts | – | {th['refine_s']:.1f} | |",
    ]
    if sw:
        lines.append(
            f"| gain sweep, star path velocity level, {a.sweep_seconds:g} s at 1 ms, fast-eSNS | {sw['rollouts']} rollouts | "
            f"{sw['compile_s']:.1f} | {sw['run_s']:.1f} | {sw['run_s'] / sw['rollouts']:.3f} s/rollout |"
        )
    c = th["c"]
    lines += [
        "",
        f"constants: σ* = {c.sigma_star:.4g}, δ = {c.delta:.4g}, δ' = {c.delta_prime:.4g}, ω = {c.omega:.3g}, "
        f"μ = {c.mu:.4g}, ν = {c.nu:.4g} ({c.status})",
        "",
    ]
    txt = "\n".join(lines)
    print(txt)
    if not a.no_append:
        with open(Path(__file__).resolve().parents[1] / "BENCHMARKS.md", "a") as f:
            f.write("\n" + txt + "\n")
    out = os.environ.get("OUT")
    if out:
        Path(out, "analysis_bounds.md").write_text(txt + "\n")


if __name__ == "__main__":
    main()
