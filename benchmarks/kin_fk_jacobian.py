"""FK + flange Jacobian throughput for iiwa7: jcbp vs pytorch-kinematics vs MJX, same run, same card.

    python benchmarks/kin_fk_jacobian.py [--batches 1 64 1024 10000 100000] [--no-append]

Every peer computes the flange pose and the 6×7 flange Jacobian for a batch of configurations,
float32. jcbp: `kin.batch_pose_and_jacobian` (layout auto; and, as a second column, jit(vmap(kin.pose_and_jacobian))). pytorch-kinematics: `jacobian_tensor(th,
ret_eef_pose=True)` under torch.compile (eager if compilation fails; the table says which).
MJX: jit(vmap(kinematics + mjx.jac at the flange site)). Times are medians of repeated calls
after warm-up; compile (first-call) times are reported separately. Results are printed and
appended to BENCHMARKS.md with date, machine and card.
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

import jcbp  # noqa: F401  (sets the XLA CPU flag before JAX starts)
import jax
import jax.numpy as jnp
import numpy as np

from jcbp import kin

ROOT = Path(__file__).resolve().parents[1]


def _median_time(fn, min_time=0.3, max_reps=200):
    fn()  # warm
    times = []
    t_start = time.perf_counter()
    while len(times) < 5 or (time.perf_counter() - t_start < min_time and len(times) < max_reps):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _time_jax(f, qs_np):
    """(median run time, first-call time, Jacobians) of a jitted batched f on float32 configurations."""
    qs = jax.device_put(jnp.asarray(qs_np, dtype=jnp.float32))
    t0 = time.perf_counter()
    jax.block_until_ready(f(qs))
    compile_s = time.perf_counter() - t0
    run_s = _median_time(lambda: jax.block_until_ready(f(qs)))
    return run_s, compile_s, np.asarray(f(qs)[2])


def bench_jcbp(robot, qs_np):
    """The batched entry point, layout="auto"."""
    return _time_jax(jax.jit(lambda qs: kin.batch_pose_and_jacobian(robot, qs, "flange")), qs_np)


def bench_jcbp_vmap(robot, qs_np):
    """jax.vmap over the single-configuration function, as users write it."""
    return _time_jax(jax.jit(jax.vmap(lambda q: kin.pose_and_jacobian(robot, q, "flange"))), qs_np)


def bench_mjx(robot, qs_np):
    from mujoco import mjx

    m = kin.compile_model(robot.mjcf_path)
    mx = mjx.put_model(m)
    site = m.site("flange")
    body = int(site.bodyid[0])
    d0 = mjx.make_data(mx)

    def one(q):
        d = mjx.kinematics(mx, d0.replace(qpos=q))
        p = d.site_xpos[site.id]
        jp, jr = mjx.jac(mx, d, p, body)
        return p, d.site_xmat[site.id], jnp.concatenate([jp.T, jr.T])

    return _time_jax(jax.jit(jax.vmap(one)), qs_np)


def bench_pk(robot, qs_np, device):
    import torch
    import pytorch_kinematics as pk
    import mujoco

    pk.mjcf.JOINT_TYPE_MAP = {
        int(mujoco.mjtJoint.mjJNT_HINGE): "revolute",
        int(mujoco.mjtJoint.mjJNT_SLIDE): "prismatic",
    }
    chain = pk.build_serial_chain_from_mjcf(open(robot.mjcf_path).read(), "flange").to(
        dtype=torch.float32, device=device
    )
    th = torch.tensor(qs_np, dtype=torch.float32, device=device)
    sync = (lambda: torch.cuda.synchronize()) if device != "cpu" else (lambda: None)

    def eager(x):
        return chain.jacobian_tensor(x, ret_eef_pose=True)

    mode = "compiled"
    try:
        fn = torch.compile(eager, fullgraph=True, dynamic=False)
        t0 = time.perf_counter()
        with torch.no_grad():
            fn(th)
        sync()
        compile_s = time.perf_counter() - t0
    except Exception as exc:  # report and fall back to eager
        print(
            f"  pytorch-kinematics torch.compile failed ({type(exc).__name__}: {str(exc)[:120]}); eager",
            file=sys.stderr,
        )
        fn, mode = eager, "eager"
        t0 = time.perf_counter()
        with torch.no_grad():
            fn(th)
        sync()
        compile_s = time.perf_counter() - t0

    def call():
        with torch.no_grad():
            out = fn(th)
        sync()
        return out

    run_s = _median_time(call)
    J, _ = call()
    return run_s, compile_s, J.detach().cpu().numpy(), mode


def machine_description():
    cpu = platform.processor() or platform.machine()
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores"


def card_description():
    dev = jax.devices()[0]
    if dev.platform == "cpu":
        return "none (CPU)"
    try:
        out = subprocess.run(
            ["nvidia-smi", "--query-gpu=name", "--format=csv,noheader"], capture_output=True, text=True
        )
        return out.stdout.strip().splitlines()[0]
    except Exception:
        return dev.device_kind


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--batches", type=int, nargs="+", default=[1, 64, 1024, 10_000, 100_000])
    ap.add_argument("--no-append", action="store_true")
    ap.add_argument("--skip-mjx-above", type=int, default=10**9)
    args = ap.parse_args(argv)

    robot = kin.load("iiwa7")
    gpu = jax.devices()[0].platform == "gpu"
    torch_device = "cuda" if gpu else "cpu"
    rng = np.random.default_rng(0)
    rows = []
    print(f"iiwa7 FK + flange Jacobian, float32, JAX backend {jax.devices()[0].platform}, torch device {torch_device}")
    header = "| batch | jcbp [µs] | jcbp vmap [µs] | pk [µs] | MJX [µs] | pk / jcbp | MJX / jcbp | jcbp configs/s | max abs(J − J_pk) | jcbp compile [s] | pk compile [s] ({mode}) | MJX compile [s] |"
    for B in args.batches:
        qs = rng.uniform(robot.q_min, robot.q_max, size=(B, robot.dof)).astype(np.float32)
        t_j, c_j, J_j = bench_jcbp(robot, qs)
        t_v, _, J_v = bench_jcbp_vmap(robot, qs)
        assert np.abs(J_v - J_j).max() < 1e-5  # same numbers, two layouts
        t_p, c_p, J_p, mode = bench_pk(robot, qs, torch_device)
        if B <= args.skip_mjx_above:
            t_m, c_m, _ = bench_mjx(robot, qs)
        else:
            t_m, c_m = float("nan"), float("nan")
        err = float(np.abs(J_j - J_p).max())
        rows.append((B, t_j, t_v, t_p, t_m, c_j, c_p, c_m, err, mode))
        print(
            f"  batch {B:>7}: jcbp {t_j * 1e6:10.1f} µs  vmap {t_v * 1e6:10.1f} µs  pk[{mode}] {t_p * 1e6:10.1f} µs  MJX {t_m * 1e6:10.1f} µs  "
            f"pk/jcbp {t_p / t_j:6.2f}  MJX/jcbp {t_m / t_j:8.2f}  max|ΔJ| {err:.1e}",
            flush=True,
        )

    mode = rows[0][-1]
    lines = [header.replace("{mode}", mode), "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for B, t_j, t_v, t_p, t_m, c_j, c_p, c_m, err, _ in rows:
        lines.append(
            f"| {B} | {t_j * 1e6:.1f} | {t_v * 1e6:.1f} | {t_p * 1e6:.1f} | {t_m * 1e6:.1f} | {t_p / t_j:.2f} | {t_m / t_j:.1f} | "
            f"{B / t_j:.3g} | {err:.1e} | {c_j:.2f} | {c_p:.2f} | {c_m:.2f} |"
        )
    table = "\n".join(lines)
    versions = f"jax {jax.__version__}"
    try:
        import mujoco
        import torch

        versions += f", torch {torch.__version__}, mujoco {mujoco.__version__}"
    except ImportError:
        pass
    block = (
        f"\n## kin: FK + flange Jacobian, iiwa7 ({datetime.date.today().isoformat()})\n\n"
        f"- machine: {machine_description()}; card: {card_description()}; {versions}\n"
        f"- command: `python benchmarks/kin_fk_jacobian.py`; float32; medians after warm-up; "
        f"peers: pytorch-kinematics `jacobian_tensor(ret_eef_pose=True)` ({mode}), MJX kinematics + `mjx.jac`\n"
        f"- XLA_FLAGS: `{os.environ.get('XLA_FLAGS', '')}`\n\n{table}\n"
    )
    print(block)
    if not args.no_append:
        with open(ROOT / "BENCHMARKS.md", "a") as fh:
            fh.write(block)
    out = os.environ.get("OUT")
    if out:
        Path(out, "kin_fk_jacobian.md").write_text(block)


if __name__ == "__main__":
    main()
