"""Where one `search.IK` call spends its time: whole call, its parts, and a profiler trace.

    python benchmarks/profile_ik.py [--sizes 1,1000] [--backend auto] [--trace]

Panda URDF (benchmarks/data/panda_kin.urdf, panda_hand_tcp), float32, 64 starts, the targets of
benchmarks/search_ik.py. Per size it prints the median wall time of: the whole call; the jitted
draw of starts and keys alone; the jitted solve alone (inputs already on the device); the solve
with the refinement cut off (first phase only: 64 starts × first_iters); and the iterations the
returned start took (mean, max). With --trace it records `jax.profiler` traces of 5 whole calls
and prints the 15 events with the most total time per process (device streams and host threads),
so kernel time, launch gaps and host work can be told apart.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import jcbp  # noqa: F401  (XLA flags before JAX starts)

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _trace import print_trace  # noqa: E402
from search_ik import PANDA_URDF, STARTS, MujocoFK, timed  # noqa: E402

from jcbp import kin, search  # noqa: E402

FRAME = "panda_hand_tcp"


def median_ms(fn, repeats=20):
    return 1e3 * timed(fn, repeats)[0]  # search_ik's timer: a warm-up call, then the median


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="1,1000")
    ap.add_argument("--backend", default="auto")
    ap.add_argument("--trace", action="store_true")
    ap.add_argument(
        "--lite",
        action="store_true",
        help="skip the first-phase-only and kin-walk variants (2 compiles fewer per size)",
    )
    args = ap.parse_args()
    print(f"# profile_ik: {jax.devices()[0].device_kind}, jax {jax.__version__}, backend {args.backend}")
    robot = kin.from_file(PANDA_URDF)
    fk = MujocoFK(PANDA_URDF, FRAME)
    ik = search.IK(robot, FRAME, backend=args.backend, starts=STARTS)
    first_only = search.IK(robot, FRAME, options=dataclasses.replace(ik.options, iters=ik.options.first_iters))
    print(f"  resolved backend: {ik.backend()}")
    for P in [int(s) for s in args.sizes.split(",")]:
        rng = np.random.default_rng(P)  # the targets of search_ik.py
        pos, quat = fk(rng.uniform(fk.q_min, fk.q_max, size=(P, robot.dof)))
        key = jax.random.key(P)
        call = lambda: jax.block_until_ready(ik(pos, quat, key=key, dtype=jnp.float32).q)  # noqa: E731
        t_call = median_ms(call)
        q0, keys = ik._draw_jit(key, P, jnp.dtype(jnp.float32), False)
        pos_d, quat_d = jnp.asarray(pos, jnp.float32), jnp.asarray(quat, jnp.float32)
        t_draw = median_ms(lambda: jax.block_until_ready(ik._draw_jit(key, P, jnp.dtype(jnp.float32), False)))
        t_run = median_ms(lambda: jax.block_until_ready(ik._run(pos_d, quat_d, q0, keys).q))
        t_first = t_kin = float("nan")
        if not args.lite:
            t_first = median_ms(lambda: jax.block_until_ready(first_only._run(pos_d, quat_d, q0, keys).q))
        if ik.backend() == "pallas" and not args.lite:  # the residuals outside the kernel through kin's walk instead
            other = search.IK(robot, FRAME, options=ik.options)
            other._soa_outside = False  # before its first call, which traces `_solve`
            t_kin = median_ms(lambda: jax.block_until_ready(other._run(pos_d, quat_d, q0, keys).q))
        flat = search.IK(robot, FRAME, options=dataclasses.replace(ik.options, prune=False))
        t_flat = median_ms(lambda: jax.block_until_ready(flat(pos, quat, key=key, dtype=jnp.float32).q))
        t_flat_run = median_ms(lambda: jax.block_until_ready(flat._run(pos_d, quat_d, q0, keys).q))
        out_flat = flat._run(pos_d, quat_d, q0, keys)
        out = ik._run(pos_d, quat_d, q0, keys)
        it = np.asarray(out.iterations)
        print(
            f"P={P}: call {t_call:.3f} ms | draw {t_draw:.3f} | solve {t_run:.3f} | first phase only {t_first:.3f}"
            f" | solve with kin's walk outside the kernel {t_kin:.3f}"
            f" | converged {float(np.mean(np.asarray(out.converged))):.4f}"
            f" | iterations mean {it.mean():.1f} max {it.max()}"
        )
        print(
            f"P={P} unpruned (prune=False): call {t_flat:.3f} ms | solve {t_flat_run:.3f}"
            f" | converged {float(np.mean(np.asarray(out_flat.converged))):.4f}"
            f" | iterations mean {np.asarray(out_flat.iterations).mean():.1f}"
        )
        if args.trace:
            print_trace(call, 5)
            print("  unpruned:")
            print_trace(lambda: jax.block_until_ready(flat(pos, quat, key=key, dtype=jnp.float32).q), 5)


if __name__ == "__main__":
    main()
