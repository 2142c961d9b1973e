"""Every GPU measurement that README.md and BENCHMARKS.md report, in one device call.

    bash benchmarks/gpu/run.sh [--dry] [--only STEP,...] [--budget SECONDS]

Runs the benchmark scripts of benchmarks/ one after the other, each in its own process under its
own timeout, the headline IK table first, inside one overall budget (default 540 s, so that a
10-minute device command keeps a minute for start-up and the transfers). A step that no longer
fits is skipped and named in the summary (`--only` runs it in a later call). Everything a step
prints goes to its log; what it writes to $OUT (tables, JSON records, traces) is collected.

What comes back under $OUT (a device call returns at most 8 files, two folders deep):
    summary.md      the steps (status, wall time) and every goal of issue 29 checked on the records
    tables.md       every step's markdown table, in step order (what goes to BENCHMARKS.md)
    log.txt         every step's whole output
    results.tar.gz  each step's folder: tables, JSON records, traces

--dry runs every step on the CPU at the smallest sizes, the kernels in Pallas's interpreter (the
eSNS kernel on a 3-DoF case; search_geometric on its XLA path only: the approach kernel's
interpreted compile alone takes minutes), with no budget, and skips a peer whose sources are not
importable: `make test` runs it so that no step can rot
between GPU runs (tests/bench/test_gpu_dry.py). A dry run's numbers mean nothing.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import shutil
import signal
import subprocess
import sys
import tarfile
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
BENCH = ROOT / "benchmarks"

# the goals of issue 29 §5 (one H100/H200, one call)
GOAL_IK_RATIO = 3.0  # PyRoki time / jcbp time at every size
GOAL_IK_1000_MS = 5.0  # 1000 problems × 64 starts
GOAL_ESNS_RATE = 1e8  # solves/s, float32, case (a), with the kernel
GOAL_GEOM_RATIO = 10.0  # search_geometric: XLA time / kernel time
GOAL_FIRST_CALL_S = 60.0  # a kernel's first call (trace + Triton compile + run)


@dataclass(frozen=True)
class Step:
    name: str
    script: str
    full: tuple[str, ...]
    dry: tuple[str, ...]
    timeout: float  # [s], full run
    what: str


IK_SIZES = "1,10,100,1000,2000,4096"
STEPS = (
    Step(
        "search_ik",
        "search_ik.py",
        ("--robots", "panda", "--sizes", IK_SIZES, "--jcbp", "auto", "--repeats", "5"),
        ("--robots", "panda", "--sizes", "1", "--jcbp", "pallas-i", "--repeats", "1"),
        230,
        "Panda IK 1 … 4096 problems × 64 starts: jcbp auto (the pruned kernel), PyRoki, pytorch-kinematics; "
        "float32 FK accuracy of each",
    ),
    Step(
        "esns_throughput",
        "esns_throughput.py",
        ("--batches", "10000,100000,1000000", "--dtypes", "float32", "--reduce", "gs", "--kernel-blocks", "128")
        + ("--repeats", "3", "--qp-count", "100"),
        ("--case", "tiny", "--batches", "64", "--dtypes", "float32", "--reduce", "gs", "--kernel-blocks", "64")
        + ("--repeats", "1", "--qp-count", "5"),
        80,
        "batched eSNS, case (a), float32: the XLA path and the kernel, 10⁴ … 10⁶ problems",
    ),
    Step(
        "search_geometric",
        "search_geometric.py",
        ("--starts", "10000", "--backends", "xla,pallas"),
        # the approach kernel's interpreted compile of the welding task takes > 5 min on the 2-core
        # CPU: the dry run takes the XLA path; tests/search/test_approach_kernel.py checks the kernel
        ("--starts", "4", "--iters", "3", "--backends", "xla", "--tasks", "welding"),
        90,
        "approach search of the three geometric tasks, 10⁴ starts: the XLA path and the kernel",
    ),
    Step(
        "search_ik_more",
        "search_ik.py",
        ("--robots", "panda", "--sizes", "1,1000,4096", "--jcbp", "pallas-u,xla", "--repeats", "3"),
        ("--robots", "panda", "--sizes", "1", "--jcbp", "pallas-u-i,xla", "--repeats", "1"),
        70,
        "Panda IK, the other jcbp schedules: the unpruned kernel and the XLA path",
    ),
    Step(
        "profile_ik",
        "profile_ik.py",
        ("--sizes", "1,1000", "--lite", "--trace"),
        ("--sizes", "1", "--lite", "--backend", "xla"),
        35,
        "where an IK call spends its time (profiler trace)",
    ),
    Step(
        "phrc_step",
        "phrc_step.py",
        ("--sizes", "tab1", "--session", "cpu", "--users", "20", "--motions", "2", "--repeats", "10"),
        ("--sizes", "small", "--batch", "2", "--repeats", "1", "--session", ""),
        35,
        "Q-LMPVIC steps at the paper's Tab. 1 sizes and the population session",
    ),
)
PEERS = {"pyroki": "import pyroki, jaxls", "pk": "import pytorch_kinematics"}
PEER_STEPS = {"search_ik"}  # the steps that run the peers (the others compare jcbp's own variants)


def importable(stmt: str, env) -> bool:
    try:
        r = subprocess.run([sys.executable, "-c", stmt], env=env, capture_output=True, timeout=120)
    except subprocess.TimeoutExpired:
        return False
    return r.returncode == 0


def run_step(cmd, env, log: Path, timeout: float):
    """(status, exit code, wall seconds): the step's process group is killed at its timeout."""
    t0 = time.perf_counter()
    with open(log, "w") as fh:
        fh.write("$ " + " ".join(cmd) + "\n")
        fh.flush()
        proc = subprocess.Popen(cmd, cwd=BENCH, env=env, stdout=fh, stderr=subprocess.STDOUT, start_new_session=True)
        try:
            rc = proc.wait(timeout=timeout)
            status = "ok" if rc == 0 else "failed"
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
            rc, status = None, f"timeout ({timeout:.0f} s)"
    return status, rc, time.perf_counter() - t0


def load(folder: Path, name: str):
    p = folder / name
    return json.loads(p.read_text()) if p.exists() else []


def fmt(x, spec=".3g"):
    return "–" if x is None else format(x, spec)


def goals(work: Path) -> list[tuple[str, str, str]]:
    """(goal, measured, verdict) rows from the steps' JSON records."""
    rows = []
    ik = load(work / "search_ik", "search_ik.json") + load(work / "search_ik_more", "search_ik.json")
    by_p: dict[int, dict[str, dict]] = {}
    for r in ik:
        by_p.setdefault(r["P"], {})[r["solver"]] = r
    for P in sorted(by_p):
        res = by_p[P]
        jc = {k: v for k, v in res.items() if k.startswith("jcbp")}
        if not jc:
            continue
        best_name = min(jc, key=lambda k: jc[k]["time_ms"])
        best = jc[best_name]
        auto = jc.get("jcbp (auto)", best)
        viol = max(v["n_violating"] for v in jc.values())
        peer = res.get("PyRoki")
        if peer is None:
            rows.append((f"IK {P} × 64: jcbp ≥ {GOAL_IK_RATIO:g}× PyRoki", "PyRoki not run", "not measured"))
        else:
            ratio = peer["time_ms"] / auto["time_ms"]
            ok = ratio >= GOAL_IK_RATIO and auto["success"] >= peer["success"] and viol == 0
            rows.append(
                (
                    f"IK {P} × 64: jcbp (auto) ≥ {GOAL_IK_RATIO:g}× PyRoki, ≥ its success, 0 violations",
                    f"{auto['time_ms']:.2f} ms vs {peer['time_ms']:.2f} ms = {ratio:.2f}×; success "
                    f"{auto['success']:.4f} vs {peer['success']:.4f}; jcbp violating {viol} "
                    f"(fastest jcbp: {best_name} {best['time_ms']:.2f} ms)",
                    "met" if ok else "missed",
                )
            )
        if P == 1000:
            rows.append(
                (
                    f"IK 1000 × 64 < {GOAL_IK_1000_MS:g} ms",
                    f"auto {auto['time_ms']:.2f} ms; fastest {best_name} {best['time_ms']:.2f} ms",
                    "met" if auto["time_ms"] < GOAL_IK_1000_MS else "missed",
                )
            )
    kern_ik = [r for r in ik if "pallas" in r["solver"] or r["solver"] == "jcbp (auto)"]
    if kern_ik:  # a kernel's first call (trace + Triton compile + run), the worst shape named
        worst = max(kern_ik, key=lambda r: r["first_s"])
        rows.append(
            (
                f"IK kernel first call ≤ {GOAL_FIRST_CALL_S:g} s (every shape)",
                f"{min(r['first_s'] for r in kern_ik):.1f} … {worst['first_s']:.1f} s "
                f"(worst: {worst['solver']} at {worst['P']} problems)",
                "met" if worst["first_s"] <= GOAL_FIRST_CALL_S else "missed",
            )
        )
    es = load(work / "esns_throughput", "esns_throughput.json")
    kern = [r for r in es if r["variant"].startswith("pallas")]
    xla = [r for r in es if not r["variant"].startswith("pallas")]
    if kern:
        top = max(kern, key=lambda r: r["solves_per_s"])
        top_x = max(xla, key=lambda r: r["solves_per_s"]) if xla else None
        rows.append(
            (
                f"eSNS kernel ≥ {GOAL_ESNS_RATE:.0e} solves/s (float32, case (a))",
                f"kernel {top['solves_per_s']:.3g}/s at {top['batch']:,} ({top['variant']}); XLA path "
                + (f"{top_x['solves_per_s']:.3g}/s at {top_x['batch']:,}" if top_x else "–"),
                "met" if top["solves_per_s"] >= GOAL_ESNS_RATE else "missed",
            )
        )
        f = max(r["first_s"] for r in kern)
        rows.append(
            (
                f"eSNS kernel first call ≤ {GOAL_FIRST_CALL_S:g} s",
                f"max {f:.1f} s over {len(kern)} shapes",
                "met" if f <= GOAL_FIRST_CALL_S else "missed",
            )
        )
    elif es:
        rows.append(
            (
                f"eSNS kernel ≥ {GOAL_ESNS_RATE:.0e} solves/s",
                "the kernel rows are missing (see log.txt)",
                "not measured",
            )
        )
    geo = load(work / "search_geometric", "search_geometric.json")
    for task in dict.fromkeys(r["task"] for r in geo):
        by_b = {r["backend"]: r for r in geo if r["task"] == task}
        if "xla" in by_b and "pallas" in by_b:
            ratio = by_b["xla"]["second_s"] / by_b["pallas"]["second_s"]
            rows.append(
                (
                    f"{task}: kernel ≥ {GOAL_GEOM_RATIO:g}× the XLA path; first call ≤ {GOAL_FIRST_CALL_S:g} s",
                    f"{by_b['pallas']['second_s']:.2f} s vs {by_b['xla']['second_s']:.2f} s = {ratio:.2f}×; "
                    f"valid {by_b['pallas']['valid']:.3f} vs {by_b['xla']['valid']:.3f}; kernel first call "
                    f"{by_b['pallas']['first_s']:.1f} s",
                    "met" if ratio >= GOAL_GEOM_RATIO and by_b["pallas"]["first_s"] <= GOAL_FIRST_CALL_S else "missed",
                )
            )
        else:
            rows.append(
                (f"{task}: kernel ≥ {GOAL_GEOM_RATIO:g}× the XLA path", f"backends run: {sorted(by_b)}", "not measured")
            )
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dry", action="store_true", help="CPU, smallest sizes, kernels interpreted (CI)")
    ap.add_argument("--only", default="", help="comma list of steps to run (default: all, in order)")
    ap.add_argument("--budget", type=float, default=540.0, help="overall seconds for all steps")
    args = ap.parse_args()
    only = [s for s in args.only.split(",") if s]
    unknown = sorted(set(only) - {s.name for s in STEPS})
    if unknown:
        ap.error(f"unknown steps {unknown}; the steps are {[s.name for s in STEPS]}")
    t_start = time.perf_counter()
    out = Path(os.environ.get("OUT") or ROOT / "bench_out" / "gpu")
    out.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix="jcbp_gpu_"))
    env = dict(os.environ, PYTHONUNBUFFERED="1", MUJOCO_GL=os.environ.get("MUJOCO_GL", "disable"))
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), str(BENCH), env.get("PYTHONPATH", "")]))
    if args.dry:
        env["JAX_PLATFORMS"] = "cpu"
    # one persistent compilation cache for the whole call: a later step that compiles what an
    # earlier one did (profile_ik after search_ik) reads it instead of compiling again; the
    # first-call times of the first step that compiles a shape are unaffected
    env.setdefault("JAX_COMPILATION_CACHE_DIR", str(work / "jax_cache"))
    peers = [p for p, stmt in PEERS.items() if importable(stmt, env)]
    print(f"# benchmarks/gpu/run.py{' --dry' if args.dry else ''}: peers importable: {peers or 'none'}", flush=True)
    info = subprocess.run(
        [sys.executable, "-c", "import jax; d = jax.devices()[0]; print(jax.__version__, d.platform, d.device_kind)"],
        env=env,
        capture_output=True,
        text=True,
    )
    jax_line = info.stdout.strip() or f"(no JAX device: {(info.stderr.strip().splitlines() or ['?'])[-1]})"
    smi = shutil.which("nvidia-smi")
    card = (
        subprocess.run(
            [smi, "--query-gpu=name,driver_version,memory.total", "--format=csv,noheader"],
            capture_output=True,
            text=True,
        ).stdout.strip()
        if smi
        else "no nvidia-smi"
    )
    print(f"# jax {jax_line}; {card}", flush=True)
    results = []
    for step in STEPS:
        if only and step.name not in only:
            continue
        left = args.budget - (time.perf_counter() - t_start)
        timeout = min(step.timeout, left - 5) if not args.dry else 600.0  # a dry run has no budget
        if timeout < 15:
            results.append((step, "skipped (no time left in the budget)", None, 0.0))
            print(f"== {step.name}: skipped, {left:.0f} s left", flush=True)
            continue
        folder = work / step.name
        folder.mkdir()
        extra = ("--peers", ",".join(peers) or "none") if step.name in PEER_STEPS else ()
        if step.script == "search_ik.py" and step.name not in PEER_STEPS:
            extra = ("--peers", "none")
        cmd = [sys.executable, str(BENCH / step.script), *(step.dry if args.dry else step.full), *extra]
        print(f"== {step.name} (timeout {timeout:.0f} s): {' '.join(cmd[1:])}", flush=True)
        status, rc, wall = run_step(cmd, dict(env, OUT=str(folder)), folder / "log.txt", timeout)
        print(f"   {status} in {wall:.1f} s", flush=True)
        results.append((step, status, rc, wall))
    # --- what comes back ------------------------------------------------------------------------
    when = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    head = (
        f"## benchmarks/gpu/run.sh{' --dry' if args.dry else ''} — {when} — {platform.node()} "
        f"({os.cpu_count()} cores), jax {jax_line}, GPU: {card}"
    )
    lines = [
        head,
        "",
        f"peers importable: {', '.join(peers) or 'none'}",
        "",
        "| step | what | status | wall [s] |",
        "|---|---|---|---|",
    ]
    lines += [f"| {s.name} | {s.what} | {st} | {w:.1f} |" for s, st, _, w in results]
    g = goals(work)
    if g:
        lines += ["", "| goal (issue 29 §5) | measured | verdict |", "|---|---|---|"]
        lines += [f"| {a} | {b} | {c} |" for a, b, c in g]
    if args.dry:
        lines += ["", "A dry run (CPU, smallest sizes, kernels interpreted): its numbers mean nothing."]
    summary = "\n".join(lines) + "\n"
    tables, logs = [head, ""], []
    for s, st, _, _ in results:
        folder = work / s.name
        for md in sorted(folder.glob("*.md")):
            tables += [md.read_text().rstrip(), ""]
        if (folder / "log.txt").exists():
            logs += [f"===== {s.name}: {st}", (folder / "log.txt").read_text(errors="replace")]
    (out / "summary.md").write_text(summary)
    (out / "tables.md").write_text("\n".join(tables) + "\n")
    (out / "log.txt").write_text("\n".join(logs))
    with tarfile.open(out / "results.tar.gz", "w:gz") as tar:
        for s, *_ in results:
            if (work / s.name).exists():
                tar.add(work / s.name, arcname=s.name)
    shutil.rmtree(work, ignore_errors=True)
    print(summary, flush=True)
    failed = [s.name for s, st, _, _ in results if st != "ok"]
    if failed:
        print(f"# steps not ok: {failed}", flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
