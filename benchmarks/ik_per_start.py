"""Per-start convergence of `search.IK` under hard limits (issue 15's "≥ 50 % of uniform random
starts converge within 20 iterations"), and what bounds it.

    python benchmarks/ik_per_start.py [--targets 64] [--starts 64] [--iters 20,50,200]

Panda URDF (benchmarks/data/panda_kin.urdf, panda_hand_tcp), float32, the XLA path. Targets: the
poses of uniform random q inside the limits (reachable by construction). Every start is refined on
its own (keep = starts, no pruning, no restarts) for K iterations; a start has converged at
0.1 mm / 1e-3 rad. Rows: the Panda's joint box, and the same robot with its box widened to
±2π on every joint (what soft limits allow), so the share of starts lost to the hard limits shows.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import jcbp  # noqa: F401  (XLA flags before JAX starts)
import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from search_ik import PANDA_URDF, MujocoFK  # noqa: E402

from jcbp import kin, search  # noqa: E402

FRAME = "panda_hand_tcp"


def rates(robot, pos, quat, starts, iters):
    out = {}
    for k in iters:
        ik = search.IK(robot, FRAME, starts=starts, keep=starts, first_iters=k, iters=k, restart_lam=None)
        res = ik(pos, quat, key=1, dtype=jnp.float32)
        per_target = np.asarray(res.start_converged)
        out[k] = (float(per_target.mean()), float(np.mean(per_target == 0)))
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--targets", type=int, default=64)
    ap.add_argument("--starts", type=int, default=64)
    ap.add_argument("--iters", default="20,50,200")
    args = ap.parse_args()
    iters = [int(x) for x in args.iters.split(",")]
    robot = kin.from_file(PANDA_URDF)
    fk = MujocoFK(PANDA_URDF, FRAME)
    rng = np.random.default_rng(7)
    pos, quat = fk(rng.uniform(fk.q_min, fk.q_max, size=(args.targets, robot.dof)))
    wide = dataclasses.replace(robot, q_min=np.full(robot.dof, -2 * np.pi), q_max=np.full(robot.dof, 2 * np.pi))
    print(
        f"### ik_per_start — {jax.devices()[0].device_kind}, jax {jax.__version__}, Panda URDF, float32, "
        f"{args.targets} targets × {args.starts} uniform starts, each start refined alone\n"
    )
    print("| joint box | " + " | ".join(f"converged ≤ {k} it. (targets with none)" for k in iters) + " |")
    print("|---|" + "---|" * len(iters))
    for name, rob in (("Panda limits (hard)", robot), ("widened to ±2π", wide)):
        r = rates(rob, pos, quat, args.starts, iters)
        print(f"| {name} | " + " | ".join(f"{100 * a:.1f} % ({100 * b:.1f} %)" for a, b in r.values()) + " |")


if __name__ == "__main__":
    main()
