"""Benchmark: strong and weak scaling over 1, 2, 4, 8 devices (those `jax.devices()` offers) of
(a) the batched IK search (`search.IK`, iiwa7 flange, reachable pose targets × `--starts` starts)
and (b) the star-path gain sweep (`analysis.sweep`, Sec. 4.3.5-A velocity level, fast-eSNS).

Strong scaling: a fixed total (IK problems; sweep rollouts); weak: a fixed amount per device.
Per row: wall time (median of `--repeats` after a compiling call; compile time separately),
efficiency vs 1 device (strong: t₁ / (n tₙ); weak: t₁ / tₙ) and the host↔device transfer share
(placing the inputs on the devices + fetching the results, over the whole time). One device runs
the unsharded program; n > 1 the `shard_map` program jcbp uses for devices=. Never asserts on time.

    python benchmarks/scaling.py [--append]                 # GPU sizes: 10⁴, 10⁵ IK problems × 64 starts,
                                                            # 10⁴ rollouts of 8 s (strong), 2048 per device (weak)
    python benchmarks/scaling.py --parts sweep-strong ...   # one table per command (a 10⁴-rollout sweep
                                                            # takes ≈ 250 s on one H100)
    python benchmarks/scaling.py --cpu-devices 4 --smoke    # CPU smoke run on 4 forced host devices

With `--cpu-devices N` the script forces N CPU host devices (XLA_FLAGS) before JAX starts; the
table is then labelled a CPU smoke run. Writes the table to $OUT/scaling.md when OUT is set.
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import statistics
import sys
import time
from pathlib import Path

ap = argparse.ArgumentParser()
ap.add_argument("--counts", default="1,2,4,8", help="device counts (those above len(jax.devices()) are skipped)")
ap.add_argument("--ik-strong", default="10000,100000", help="IK problems in all (strong scaling)")
ap.add_argument("--ik-weak", type=int, default=10000, help="IK problems per device (weak scaling)")
ap.add_argument("--starts", type=int, default=64)
ap.add_argument("--iters", type=int, default=64)
ap.add_argument("--sweep-strong", type=int, default=10000, help="rollouts in all (strong scaling)")
ap.add_argument("--sweep-weak", type=int, default=2048, help="rollouts per device (weak scaling)")
ap.add_argument("--sweep-seconds", type=float, default=8.0)
ap.add_argument("--chunk", type=int, default=256, help="sweep rollouts per device and call")
ap.add_argument("--repeats", type=int, default=3)
ap.add_argument(
    "--parts",
    default="ik-strong,ik-weak,sweep-strong,sweep-weak",
    help="which tables to run (split a long GPU run over several commands)",
)
ap.add_argument("--dtype", default="float32", choices=("float32", "float64"))
ap.add_argument("--cpu-devices", type=int, default=0, help="force this many CPU host devices (smoke run)")
ap.add_argument("--smoke", action="store_true", help="tiny sizes: 64 IK problems × 16 starts, 16 × 0.05 s rollouts")
ap.add_argument("--append", action="store_true", help="append the table to BENCHMARKS.md")
a = ap.parse_args()
if a.smoke:
    a.ik_strong, a.ik_weak, a.starts, a.iters = "64", 16, 16, 24
    a.sweep_strong, a.sweep_weak, a.sweep_seconds, a.chunk = 16, 4, 0.05, 4
if a.cpu_devices:
    os.environ["JAX_PLATFORMS"] = "cpu"
    os.environ["XLA_FLAGS"] = (
        os.environ.get("XLA_FLAGS", "") + f" --xla_force_host_platform_device_count={a.cpu_devices}"
    )

import jcbp  # (XLA flags before JAX starts)

jcbp.configure_distributed()  # several hosts: JAX_COORDINATOR_ADDRESS / JAX_NUM_PROCESSES / JAX_PROCESS_ID
import jax

if a.dtype == "float64":
    jax.config.update("jax_enable_x64", True)
import numpy as np

from jcbp import _shard, kin, search


def _block(x):
    return jax.tree.map(lambda y: y.block_until_ready() if hasattr(y, "block_until_ready") else y, x)


def stages(fn, mesh, batched):
    """(put, compute, fetch) seconds of one call of fn over the batched host arrays: inputs to the
    devices, the computation, results back as NumPy (mesh None: one device, no padding)."""
    n = len(jax.tree.leaves(batched)[0])
    t0 = time.perf_counter()
    args = jax.device_put(batched) if mesh is None else _shard.put(mesh, batched, n)
    _block(args)
    t1 = time.perf_counter()
    out = _block(fn(*args))
    t2 = time.perf_counter()
    if mesh is None:
        jax.device_get(out)
    else:
        _shard.fetch(out, n)
    t3 = time.perf_counter()
    return np.array([t1 - t0, t2 - t1, t3 - t2])


def measure(run_once, warm=None):
    """(compile + first call [s], median total [s], transfer share) of run_once() → stage times;
    warm (default run_once) is the first, compiling call."""
    t0 = time.perf_counter()
    (warm or run_once)()
    first = time.perf_counter() - t0
    runs = [run_once() for _ in range(a.repeats)]
    tot = [float(r.sum()) for r in runs]
    i = tot.index(statistics.median_low(tot))
    return first, tot[i], float((runs[i][0] + runs[i][2]) / runs[i].sum())


def ik_case(robot, ik, P, n, dt):
    rng = np.random.default_rng(0)
    q = rng.uniform(0.8 * robot.q_min, 0.8 * robot.q_max, (P, robot.dof))
    pos, quat = jax.vmap(lambda x: kin.frame_pose(robot, x, "flange"))(jax.numpy.asarray(q, dt))
    pos, quat = np.asarray(pos, dt), np.asarray(quat, dt)
    q0 = np.asarray(ik.starts_for(P, jax.random.key(1), dt))
    mesh = _shard.mesh_of(jax.devices()[:n])
    if mesh is not None and mesh not in ik._sharded:
        ik._sharded[mesh] = _shard.sharded(ik._solve, mesh, 3)
    fn = ik._run if mesh is None else ik._sharded[mesh]
    first, t, share = measure(lambda: stages(fn, mesh, (pos, quat, q0)))
    res = ik(pos, quat, q0=q0, devices=jax.devices()[:n] if n > 1 else None)
    return first, t, share, float(np.mean(np.asarray(res.converged)))


def sweep_case(ro, q0, N, n):
    from jcbp.analysis import sweep as SW

    mesh = _shard.mesh_of(jax.devices()[:n])
    steps = max(1, int(round(a.sweep_seconds / ro.T)))
    fn = SW._sweep_fn(
        ro, ("K", "K1"), float(ro.T), steps, None, jax.numpy.asarray(q0, float), jax.numpy.zeros(len(q0)), mesh
    )
    k = int(np.ceil(np.sqrt(N)))
    pts = np.array(np.meshgrid(np.geomspace(5, 100, k), np.geomspace(1, 30, k))).reshape(2, -1).T[:N]
    per = a.chunk * n

    def run_once(stop=N):
        tot = np.zeros(3)
        for s in range(0, stop, per):
            blk = pts[s : s + per]
            blk = np.concatenate([blk, np.repeat(blk[-1:], per - len(blk), axis=0)]) if len(blk) < per else blk
            tot += stages(fn, mesh, (blk,))
        return tot

    first, t, share = measure(run_once, warm=lambda: run_once(1))  # compile + one call
    return first, t, share


def main():
    devs = jax.devices()
    counts = [n for n in (int(c) for c in a.counts.split(",")) if n <= len(devs)]
    dt = np.dtype(a.dtype)
    robot = kin.load("iiwa7")
    ik = search.IK(robot, "flange", search.IKOptions(starts=a.starts, keep=min(4, a.starts), iters=a.iters))
    rows = []

    def add(what, mode, size, n, first, t, t1, share, extra=""):
        eff = t1 / (n * t) if mode == "strong" else t1 / t
        rows.append(
            f"| {what} | {mode} | {size} | {n} | {first:.2f} | {t:.3f} | {eff:.2f} | {100 * share:.1f} | {extra} |"
        )
        print(rows[-1], flush=True)

    parts = set(a.parts.split(","))
    for P in (int(x) for x in a.ik_strong.split(",")) if "ik-strong" in parts else ():
        t1 = None
        for n in counts:
            first, t, share, succ = ik_case(robot, ik, P, n, dt)
            t1 = t if n == 1 else t1
            add("IK iiwa7", "strong", f"{P} × {a.starts}", n, first, t, t1, share, f"success {succ:.3f}")
    t1 = None
    for n in counts if "ik-weak" in parts else ():
        first, t, share, succ = ik_case(robot, ik, a.ik_weak * n, n, dt)
        t1 = t if n == 1 else t1
        add("IK iiwa7", "weak", f"{a.ik_weak} × {a.starts} per device", n, first, t, t1, share, f"success {succ:.3f}")

    from jcbp.cases import star

    scen = star.build_variant("velocity", method="fast")
    ro = scen.phases[0].rollout
    for mode, size in (("strong", lambda n: a.sweep_strong), ("weak", lambda n: a.sweep_weak * n)):
        if f"sweep-{mode}" not in parts:
            continue
        t1 = None
        for n in counts:
            first, t, share = sweep_case(ro, scen.q0, size(n), n)
            t1 = t if n == 1 else t1
            label = f"{a.sweep_strong} rollouts" if mode == "strong" else f"{a.sweep_weak} rollouts per device"
            add(
                f"star sweep {a.sweep_seconds:g} s at {ro.T * 1e3:g} ms",
                mode,
                label,
                n,
                first,
                t,
                t1,
                share,
                f"{a.chunk} per device and call",
            )

    kind = devs[0].device_kind
    smoke = " — CPU SMOKE RUN on forced host devices (not a GPU result)" if devs[0].platform == "cpu" else ""
    head = (
        f"## scaling — {datetime.date.today().isoformat()} — {platform.node()} ({os.cpu_count()} cores), "
        f"{len(devs)} × {kind} ({devs[0].platform}), {jax.process_count()} process(es), {a.dtype}, jax {jax.__version__}{smoke}"
    )
    lines = [
        head,
        "",
        f"`python benchmarks/scaling.py {' '.join(sys.argv[1:])}`",
        "",
        "| what | scaling | size | devices | first call [s] | time [s] | efficiency | transfer [%] | note |",
        "|---|---|---|---|---|---|---|---|---|",
        *rows,
    ]
    txt = "\n".join(lines)
    print(txt)
    if jax.process_index() != 0:
        return
    if a.append:
        with open(Path(__file__).resolve().parents[1] / "BENCHMARKS.md", "a") as f:
            f.write("\n" + txt + "\n")
    out = os.environ.get("OUT")
    if out:
        Path(out, "scaling.md").write_text(txt + "\n")


if __name__ == "__main__":
    main()
