"""IK for the daily loop (issue 31): one target at a time from the robot's current state, as a
controller or a teleoperation loop calls it.

    python benchmarks/ik_daily.py [--targets 200] [--append]

Panda (the zoo MJCF, frame flange), float64 as the tests run, q_now = home. Targets: the home
pose moved by a random offset of 5 cm (seed 0), same orientation. Per Python call of
`search.solve_ik(robot, "flange", pos, quat, q0=q_now, …)` after a warm-up call (compiled once):
p50 / p99 wall time, the largest position / rotation error, the statuses, and how near the
answer is: the joint distance to q_now (in units of each joint's range) against that of the
answer of 64 cold uniform starts (prefer="cost", no q0) for the same target. Rows: 64 starts
(one of them q_now) and `starts=1` (from q_now alone). Then `search.track_ik` of 1000 poses on a
5 cm circle (p50 of 20 whole-path calls, violations of the limits and velocity bounds). Prints a
markdown table; --append adds it to BENCHMARKS.md.
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from jcbp import kin, search  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--targets", type=int, default=200)
    ap.add_argument("--append", action="store_true")
    args = ap.parse_args()
    load = os.getloadavg()[0]
    robot = kin.load("panda")
    q_now = np.asarray(kin.home(robot), np.float64)
    p0, quat = (np.asarray(x) for x in kin.frame_pose(robot, jnp.asarray(q_now), "flange"))
    rng = np.random.default_rng(0)
    d = rng.normal(size=(args.targets, 3))
    targets = p0 + 0.05 * d / np.linalg.norm(d, axis=1, keepdims=True)
    span = robot.q_max - robot.q_min
    dist = lambda q: float(np.sum(((np.asarray(q) - q_now) / span) ** 2))  # noqa: E731
    cold = [search.solve_ik(robot, "flange", p, quat, key=i) for i, p in enumerate(targets)]
    rows = []
    for label, kw in (("64 starts, q_now one of them", {}), ("starts=1 (q_now alone)", dict(starts=1))):
        search.solve_ik(robot, "flange", targets[0], quat, q0=q_now, **kw)  # warm-up: compiles
        ts, outs = [], []
        for i, p in enumerate(targets):
            t0 = time.perf_counter()
            out = search.solve_ik(robot, "flange", p, quat, q0=q_now, key=i, **kw)
            jax.block_until_ready(out.q)
            ts.append(time.perf_counter() - t0)
            outs.append(out)
        conv = np.array([bool(o.converged) for o in outs])
        nearer = np.mean([dist(o.q) <= dist(c.q) + 1e-12 for o, c in zip(outs, cold) if bool(o.converged)])
        rows.append(
            f"| {label} | {np.percentile(ts, 50) * 1e3:.3f} | {np.percentile(ts, 99) * 1e3:.3f} | {conv.mean():.3f} | "
            f"{max(float(o.pos_error) for o in outs):.2g} | {max(float(o.rot_error) for o in outs):.2g} | "
            f"{np.median([dist(o.q) for o in outs]):.2g} | {np.median([dist(c.q) for c in cold]):.2g} | {nearer:.3f} |"
        )
        print(rows[-1], flush=True)
    # track_ik: 1000 poses on a 5 cm circle (10 s at 10 ms), from home
    N = 1000
    th = np.linspace(0.0, 2 * np.pi, N)
    path = p0 + 0.05 * np.stack([np.zeros(N), np.sin(th), 1 - np.cos(th)], axis=1)
    quats = np.tile(quat, (N, 1))
    search.track_ik(robot, "flange", path, quats, q_now, dt=0.01)  # compiles
    ts = []
    for _ in range(20):
        t0 = time.perf_counter()
        tr = search.track_ik(robot, "flange", path, quats, q_now, dt=0.01)
        jax.block_until_ready(tr.q)
        ts.append(time.perf_counter() - t0)
    q = np.asarray(tr.q)
    dq = np.abs(np.diff(np.vstack([q_now, q]), axis=0))
    viol = int(np.sum(dq > robot.qd_max * 0.01 * (1 + 1e-12)) + np.sum((q < robot.q_min) | (q > robot.q_max)))
    track_row = (
        f"track_ik, 1000 poses on a 5 cm circle, dt = 10 ms: p50 {np.percentile(ts, 50) * 1e3:.1f} ms per path "
        f"(p99 {np.percentile(ts, 99) * 1e3:.1f} ms), converged {np.mean(np.asarray(tr.converged)):.3f}, "
        f"max pos err {np.max(np.asarray(tr.pos_error)):.2g} m, mean iterations {np.mean(np.asarray(tr.iterations)):.2f}, "
        f"limit or velocity-bound violations {viol}"
    )
    print(track_row, flush=True)
    head = (
        f"### ik_daily — {datetime.date.today()} — {platform.node()} ({os.cpu_count()} cores, load {load:.1f} "
        f"before the run), jax {jax.__version__}, {jax.devices()[0].device_kind}, float64, Panda flange, "
        f"{args.targets} targets 5 cm from home, q0 = home\n\n"
        "| solve | p50 per call [ms] | p99 [ms] | converged | max pos err [m] | max rot err [rad] | "
        "median joint dist² to q_now | same, 64 cold starts | answers at least as near as cold |\n"
        "|---|---|---|---|---|---|---|---|---|\n"
    )
    table = head + "\n".join(rows) + "\n\n" + track_row + "\n"
    print(table)
    if args.append:
        with open(ROOT / "BENCHMARKS.md", "a") as fh:
            fh.write("\n" + table)


if __name__ == "__main__":
    main()
