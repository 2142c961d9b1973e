"""Benchmark: Theorem 1's constants for the iiwa7 pose task (case-1 goal, one level) certified in
outward-rounded interval arithmetic (`analysis.rigorous.RigorousCertifier`) over q* ± R, beside the
float64 Taylor-model certifier's numbers for the same search where --float is given. Prints a table
and appends it to BENCHMARKS.md with the date, the machine and its load. Never asserts on time.

    python benchmarks/certify_rigorous.py [--radius 0.02] [--cells 3000] [--chunk 16] [--float] [--no-append]
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import subprocess
import time
from pathlib import Path

import jcbp  # noqa: F401  (XLA flags before JAX starts)
import jax

jax.config.update("jax_enable_x64", True)


def main():
    from jcbp.analysis import rigorous, studies, theorem1

    ap = argparse.ArgumentParser()
    ap.add_argument("--radius", type=float, default=studies.R_T1)
    ap.add_argument("--cells", type=int, default=3000)
    ap.add_argument("--chunk", type=int, default=16)
    ap.add_argument("--tol", type=float, default=0.02)
    ap.add_argument("--float", action="store_true", help="also run certify.Certifier (float64) on the same box")
    ap.add_argument("--no-append", action="store_true")
    a = ap.parse_args()
    load0 = os.getloadavg()[0]
    reg = theorem1.Region.around(studies.q_star(), a.radius)
    t0 = time.perf_counter()
    rc = rigorous.RigorousCertifier(studies.system(), studies.case1_task(), chunk=a.chunk)
    build_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    cr = rc.constants(reg, tol=a.tol, max_cells=a.cells, progress=True)
    run_s = time.perf_counter() - t0
    load1 = os.getloadavg()[0]
    rows = [("interval (rigorous)", cr, build_s, run_s)]
    if a.float:
        t0 = time.perf_counter()
        cf = studies.certifier().constants(reg, tol=a.tol, max_cells=a.cells)
        rows.append(("float64 Taylor models", cf, float("nan"), time.perf_counter() - t0))
    rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    lines = [
        f"### certify_rigorous — {datetime.date.today().isoformat()} — {platform.node()} ({os.cpu_count()} cores, "
        f"load {load0:.1f} before / {load1:.1f} after, shared), float64, jax {jax.__version__}, on {rev}; iiwa7 flange pose "
        f"task, q* ± {a.radius:g} rad, tol {a.tol:g}, at most {a.cells} cells",
        "",
        "| certifier | cells | converged | σ* ≥ | δ ≤ | μ ≤ | ν ≤ | δ′ ≤ | gaps σ*/δ/μ_q | K3, K4 | build [s] | search [s] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, c, b, r in rows:
        k = c.constants
        g = c.gap
        lines.append(
            f"| {name} | {c.cells} | {c.converged} | {k.sigma_star:.6g} | {k.delta:.6g} | {k.mu:.6g} | {k.nu:.6g} | "
            f"{k.delta_prime:.5g} | {g['sigma_star']:.4f}/{g['delta']:.4f}/{g['mu_q']:.4f} | "
            f"{c.derivatives.K3:.4f}, {c.derivatives.K4:.4f} | {b:.1f} | {r:.1f} |"
        )
    text = "\n".join(lines)
    print(text)
    if not a.no_append:
        p = Path(__file__).resolve().parents[1] / "BENCHMARKS.md"
        p.write_text(p.read_text().rstrip("\n") + "\n\n" + text + "\n")


if __name__ == "__main__":
    main()
