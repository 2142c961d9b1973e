"""Latency of the eSNS control step as generated C (`jcbp.codegen`), timed in C, against the same
step in JAX, mink and the quadprog route in the same run (issue 32).

    python benchmarks/codegen_latency.py [--calls 100000] [--states 1000] [--core 0] [--no-append]

The two cases of benchmarks/esns_latency.py (whose steps, states and peers this reuses): (a) iiwa7
star, one level (6-row pose task, 7 joint rows, the elbow row); (b) the 17-DoF mobile dual arm,
three levels of Tab. 4.6. Scopes: "state → u" is the whole `esns.compile_step` step (FK, autodiff
Jacobians, Tab. 4.1, the solve); "problem → u" the solve of the prebuilt problem's arrays. Each C
function is generated from that step's jaxpr, built with gcc -O2 -fno-fast-math -ffp-contract=off
and timed by a C harness (clock_gettime around each call, the S states cycled, `calls` calls, no
Python); its answers are compared with the JAX step's on the S states. The JAX rows time
`ControlStep.call_packed` one Python call at a time; mink (daqp) and the QP route (4.38, quadprog)
as in esns_latency. Everything runs pinned to one core (--core). Prints a table and appends it to
BENCHMARKS.md. A busy machine shows in p99/max: run it when nothing else runs.
"""

from __future__ import annotations

import argparse
import ctypes
import datetime
import os
import platform
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

FLAGS = ("-O2", "-std=c99", "-fno-fast-math", "-ffp-contract=off")
HARNESS = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "%(name)s.h"
static int cmp(const void *a, const void *b) { long x = *(const long *)a, y = *(const long *)b; return (x > y) - (x < y); }
int main(int argc, char **argv) {
    long S = atol(argv[1]), calls = atol(argv[2]);
    double *X = malloc(sizeof(double) * S * %(NAME)s_IN), out[%(NAME)s_OUT];
    long *t = malloc(sizeof(long) * calls);
    FILE *f = fopen(argv[3], "rb");
    if (!X || !t || !f || fread(X, sizeof(double), (size_t)S * %(NAME)s_IN, f) != (size_t)S * %(NAME)s_IN) return 1;
    fclose(f);
    double sink = 0;
    for (long i = 0; i < S; i++) %(name)s(X + (size_t)i * %(NAME)s_IN, out); /* warm-up pass */
    for (long i = 0; i < calls; i++) {
        struct timespec a, b;
        clock_gettime(CLOCK_MONOTONIC, &a);
        %(name)s(X + (size_t)(i %% S) * %(NAME)s_IN, out);
        clock_gettime(CLOCK_MONOTONIC, &b);
        t[i] = (b.tv_sec - a.tv_sec) * 1000000000L + (b.tv_nsec - a.tv_nsec);
        sink += out[0];
    }
    qsort(t, calls, sizeof(long), cmp);
    printf("%%ld %%ld %%ld %%g\n", t[calls / 2], t[(long)(calls * 0.99)], t[calls - 1], sink);
    return 0;
}
"""


def build_c(fn, X, name, tmp: Path):
    """Generate fn's C, build a shared library (for the comparison) and the timing harness; returns
    (ctypes function, harness path, C lines, generate [s], gcc [s] of the library)."""
    from jcbp import codegen

    t0 = time.perf_counter()
    h, c = codegen.c_function(fn, (np.zeros(X.shape[1]),), name, out_dir=tmp)
    t_gen = time.perf_counter() - t0
    lines = sum(1 for _ in open(c))
    t0 = time.perf_counter()
    so = tmp / f"{name}.so"
    subprocess.run(["gcc", *FLAGS, "-shared", "-fPIC", "-o", str(so), str(c), "-lm"], check=True)
    t_gcc = time.perf_counter() - t0
    (tmp / f"{name}_main.c").write_text(HARNESS % dict(name=name, NAME=name.upper()))
    exe = tmp / name
    subprocess.run(["gcc", *FLAGS, "-o", str(exe), str(tmp / f"{name}_main.c"), str(c), "-lm"], check=True, cwd=tmp)
    return getattr(ctypes.CDLL(str(so)), name), exe, lines, t_gen, t_gcc


def c_worst_difference(lib, fn, X, n_out):
    """Largest |C − JAX| / (1 + |JAX|) over the states (NaN where both are NaN counts as equal)."""
    import jax

    P = ctypes.POINTER(ctypes.c_double)
    ref = np.asarray(jax.jit(jax.vmap(fn))(X))
    worst = 0.0
    for x, r in zip(X, ref):
        out = np.zeros(n_out)
        lib(np.ascontiguousarray(x).ctypes.data_as(P), out.ctypes.data_as(P))
        both = np.isnan(out) & np.isnan(r)
        d = np.where(both, 0.0, np.abs(out - r) / (1.0 + np.abs(r)))
        worst = max(worst, float(np.max(d)))
    return worst


def time_c(exe, X, calls, tmp: Path):
    """(p50, p99, max) [µs] of the C function over `calls` calls, timed in C."""
    states = tmp / f"{exe.name}.bin"
    np.ascontiguousarray(X, np.float64).tofile(states)
    res = subprocess.run([str(exe), str(len(X)), str(calls), str(states)], check=True, capture_output=True, text=True)
    p50, p99, mx, _ = res.stdout.split()
    return int(p50) / 1e3, int(p99) / 1e3, int(mx) / 1e3


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--calls", type=int, default=100_000)
    ap.add_argument("--peer-calls", type=int, default=None, help="calls for the JAX / mink / QP rows (default --calls)")
    ap.add_argument("--states", type=int, default=1000)
    ap.add_argument("--core", type=int, default=0, help="pin the process (and the C harness) to this core (-1: no)")
    ap.add_argument("--cases", default="a,b")
    ap.add_argument("--no-append", action="store_true")
    args = ap.parse_args()
    load_before = os.getloadavg()[0]
    if args.core >= 0:
        os.sched_setaffinity(0, {args.core})  # children (gcc, the harness) inherit it
    import jax

    jax.config.update("jax_enable_x64", True)
    import esns_latency as el
    from esns_solve import publish

    from jcbp.cases import iiwa_star, mobile_dual
    from jcbp.esns import reference as ref

    peer_calls = args.peer_calls or args.calls
    cases = {
        "a": (
            "(a) iiwa7 star, 1 level",
            iiwa_star,
            el._mink_iiwa,
            {"state → u": ["fast"], "problem → u": ["fast", "opt", "fast_opt", "basic"]},
        ),
        "b": (
            "(b) mobile dual arm, 3 levels",
            mobile_dual,
            el._mink_mobile,
            {"state → u": ["fast"], "problem → u": ["fast"]},
        ),
    }
    tmp = Path(tempfile.mkdtemp(prefix="jcbp_codegen_latency_"))
    rows, builds, notes = [], [], []
    for key in args.cases.split(","):
        label, case, mink_case, scopes = cases[key]
        jax_rows, peers = {}, None
        for method in dict.fromkeys(m for ms in scopes.values() for m in ms):
            robot, states, full, X_full, solve_only, X_solve, singles = el.case_steps(case, args.states, method)
            if peers is None:  # mink and the QP route once per case (method-independent)
                mk = el.time_calls(*mink_case(robot, states), peer_calls)
                qp = el.time_calls(lambda p: ref.solve_hierarchy(p, big_m=1e6, solver="quadprog"), singles, peer_calls)
                peers = (mk, qp)
                rows.append((label, "state → Δq", "mink solve_ik (daqp)", "Python call", *mk, peer_calls, None))
                rows.append((label, "problem → u", "QP route (4.38), quadprog", "Python call", *qp, peer_calls, None))
            for scope, step, X in (("state → u", full, X_full), ("problem → u", solve_only, X_solve)):
                if method not in scopes[scope]:
                    continue
                jx = el.time_calls(step.call_packed, list(X), peer_calls)
                jax_rows[(scope, method)] = jx
                rows.append((label, scope, f"JAX eSNS {method}", "Python call", *jx, peer_calls, None))
                name = f"c{key}_{'state' if scope.startswith('state') else 'solve'}_{method}"
                lib, exe, lines, t_gen, t_gcc = build_c(step.fn, X, name, tmp)
                worst = c_worst_difference(lib, step.fn, X, step.layout.out_size)
                c = time_c(exe, X, args.calls, tmp)
                rows.append((label, scope, f"C eSNS {method}", "C call", *c, args.calls, (jx[0], *peers)))
                builds.append((label, scope, method, lines, t_gen, t_gcc, worst))
                print(rows[-1], builds[-1], flush=True)
    cores = sorted(os.sched_getaffinity(0))
    head = (
        f"## codegen_latency — {datetime.date.today()} — {platform.node()} ({os.cpu_count()} cores, pinned to "
        f"{cores}; load average before {load_before:.1f}), float64, gcc {' '.join(FLAGS)}, jax {jax.__version__}, "
        f"mink {el._version('mink')}; C timed in C, the others one Python call at a time\n\n"
        "| case | scope | solver | mode | p50 [µs] | p99 [µs] | max [µs] | samples | JAX call p50 / C | "
        "mink p50 / C | quadprog p50 / C |\n|---|---|---|---|---|---|---|---|---|---|---|\n"
    )
    fmt = lambda r: "" if r is None else f"{r:.0f}"  # noqa: E731
    body = ""
    for c_, sc, s, m, p50, p99, mx, k, ref_ in rows:
        ratios = (
            ("", "", "") if ref_ is None else tuple(fmt(r[0] / p50 if isinstance(r, tuple) else r / p50) for r in ref_)
        )
        body += f"| {c_} | {sc} | {s} | {m} | {p50:.2f} | {p99:.2f} | {mx:.0f} | {k} | {ratios[0]} | {ratios[1]} | {ratios[2]} |\n"
    body += (
        "\n| case | scope | method | C lines | generate [s] | gcc -O2 [s] | max rel. diff. C vs JAX |\n"
        "|---|---|---|---|---|---|---|\n"
        + "".join(f"| {a} | {b} | {m} | {n} | {g:.1f} | {cc:.1f} | {w:.1e} |\n" for a, b, m, n, g, cc, w in builds)
    )
    publish(head + body + "".join(notes), "codegen_latency.md", append=not args.no_append)


if __name__ == "__main__":
    main()
