"""Q-LMPVIC step times (issue 8): the high-level step (actor inference + the Lyapunov box (87) from the
ensemble's control-affine split) and the full training step (model + critic + CEM from N_h = 5
states + actor, Alg. 3 lines 9-19), each one jitted function, on the default JAX device, float32.
Also the MBRLC step (CEM every step) and a population session (users × motions, vmap, 1 kHz testbed
with online training) in simulated seconds per wall second.

Peer: the paper's rates on its hardware (Tab. 1: 1 GPU + 12 cores, ROS rt kernel): high level
6 Hz, training 1.2 Hz (Sec. 2.8); ratio = our rate / the paper's rate. Goals (issues 8, 16): ≥ 1 kHz
for the training step on an H100, ≥ 100 Hz on CPU. `--breakdown` times the four parts of the
training step (model update, critic, CEM from the N_h states, actor) as separate jitted functions
(the profile: which part to make faster) and prints the FLOP-bound rate of the CEM.

    python benchmarks/phrc_step.py [--sizes tab1,small] [--batch 20] [--session cpu] [--breakdown] [--append]
Records jax.devices() in its header; medians of --repeats runs after compilation, compile time apart.
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # this checkout's jcbp, not an installed one

import jax
import jax.numpy as jnp
import numpy as np

from jcbp.phrc import experiments, human, mbrlc, models, qlmpvic, session, testbed

PAPER_HL_HZ = 6.0  # Sec. 3.4.4
PAPER_TRAIN_HZ = 1.2  # Sec. 2.8

SIZES = {
    "tab1": {},  # Tab. 1: model 2 × 5 × 512, actor (67) 3 → 64 → 64 → 2, critic (77) 5 → 128 → 128 → 1, CEM 16 samples × 3 iterations × horizon 7
    "cpu": {"model_hidden": (128,) * 3},
    "small": {"model_hidden": (32, 32), "actor_hidden": (16, 16), "critic_hidden": (16, 16)},
}


def timed(f, *args, repeats=20):
    t0 = time.perf_counter()
    jax.block_until_ready(f(*args))
    compile_s = time.perf_counter() - t0
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(f(*args))
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts)), compile_s


def train_flops(cfg: qlmpvic.QConfig) -> float:
    """Forward multiply-adds ×2 of the CEM rollouts (dominant): N_h · samples · iterations · (horizon − 1)
    model steps (the last input is scored by the critic, (82)) · E · MLP."""
    sizes = (5, *cfg.model_hidden, 3)
    macs = sum(a * b for a, b in zip(sizes[:-1], sizes[1:]))
    c = cfg.cem
    return 2.0 * macs * cfg.n_h * c.samples * c.iterations * max(c.horizon - 1, 1) * cfg.ensemble


def bench_breakdown(name, repeats):
    """The training step's parts, each its own jitted function, on the same agent and batch."""
    import optax

    cfg = qlmpvic.QConfig(**SIZES[name])
    key = jax.random.PRNGKey(0)
    agent = qlmpvic.init(key, cfg)
    b = _batch()
    om = optax.adam(cfg.lr_model)
    parts = {
        "model update (9), Adam": lambda a, k: qlmpvic.model_steps(
            a.model, a.model_opt, a.norm, b, om, cfg.model_epochs
        )[0],
        "critic, N_h SGD steps (78)-(81)": lambda a, k: qlmpvic.critic_steps(a, b, cfg)[0].critic,
        "CEM from the N_h states (Alg. 2)": lambda a, k: qlmpvic.cem_targets(a, b.z_next, k, cfg),
        "actor, N_h Adam steps (73)-(75)": lambda a, k: qlmpvic.actor_steps(a, b.z_next, b.u, cfg)[0].actor,
    }
    rows = []
    for what, f in parts.items():
        t, c = timed(jax.jit(f), agent, key, repeats=repeats)
        rows.append((name, f"part: {what}", 1, t, c, float("nan")))
    return rows


def _batch():
    z = jnp.array([0.2, 0.5, 6.0], jnp.float32)
    return qlmpvic.Batch(
        jnp.tile(z, (5, 1)) * jnp.linspace(0.8, 1.2, 5)[:, None],
        jnp.tile(jnp.array([0.5, 1.0]), (5, 1)),
        jnp.tile(z, (5, 1)) * jnp.linspace(0.9, 1.3, 5)[:, None],
    )


def bench_size(name, batch, repeats):
    cfg = qlmpvic.QConfig(**SIZES[name])
    mcfg = mbrlc.MConfig(model_hidden=cfg.model_hidden)
    key = jax.random.PRNGKey(0)
    agent = qlmpvic.init(key, cfg)
    act, train = qlmpvic.jitted(cfg)
    z = jnp.array([0.2, 0.5, 6.0], jnp.float32)
    b = _batch()
    rows = []
    t, c = timed(act, agent, z, repeats=repeats)
    rows.append((name, "Q-LMPVIC high-level step (actor (67)-(69), Alg. 3 line 6)", 1, t, c, 1 / t / PAPER_HL_HZ))
    t, c = timed(train, agent, b, key, repeats=repeats)
    rows.append(
        (name, f"Q-LMPVIC training step ({train_flops(cfg) / 1e9:.2f} GFLOP CEM)", 1, t, c, 1 / t / PAPER_TRAIN_HZ)
    )
    agents = jax.vmap(lambda k: qlmpvic.init(k, cfg))(jax.random.split(key, batch))
    zs = jnp.tile(z, (batch, 1))
    bs = jax.tree_util.tree_map(lambda l: jnp.broadcast_to(l, (batch,) + l.shape), b)
    vact = jax.jit(jax.vmap(lambda a, z: qlmpvic.act(a, z, cfg)))
    vtrain = jax.jit(jax.vmap(lambda a, bb, k: qlmpvic.train(a, bb, k, cfg)))
    t, c = timed(vact, agents, zs, repeats=repeats)
    rows.append((name, "Q-LMPVIC high-level step, vmap over users", batch, t / batch, c, 1 / (t / batch) / PAPER_HL_HZ))
    t, c = timed(vtrain, agents, bs, jax.random.split(key, batch), repeats=max(repeats // 4, 3))
    rows.append(
        (name, "Q-LMPVIC training step, vmap over users", batch, t / batch, c, 1 / (t / batch) / PAPER_TRAIN_HZ)
    )
    ma = mbrlc.init(key, mcfg)
    mact, _ = mbrlc.jitted(mcfg)
    t, c = timed(mact, ma, z, key, repeats=repeats)
    rows.append((name, "MBRLC step (CEM every step)", 1, t, c, 1 / t / PAPER_HL_HZ))
    return rows


def bench_session(size_name, users, motions):
    """Population session: users × motions, Q-LMPVIC with online training, vmap; sim-s per wall-s."""
    sz = experiments.SIZES[size_name]
    tb = testbed.Testbed()
    qc, _ = experiments.configs(sz, tb)
    ctrl = session.qlmpvic_controller(qc)
    pop = human.sample_population(jax.random.PRNGKey(1), users)
    agent = qlmpvic.init(jax.random.PRNGKey(0), qc)
    nb = session.n_blocks_for(tb, qc.n_h, float(human.max_session_duration(motions)))
    f = jax.jit(jax.vmap(lambda h, k: session.run(tb, ctrl, agent, h, k, nb, True, motions)[1].z))
    t, c = timed(f, pop, jax.random.split(jax.random.PRNGKey(2), users), repeats=3)
    sim_s = nb * qc.n_h * tb.hl_dt * users
    return (
        size_name,
        f"population session {users} users × {motions} motions (1 kHz, online training)",
        users,
        t,
        c,
        sim_s / t,
    )


def bench_panda():
    """One high-level interval (167 ticks at 1 kHz) of the Panda torque testbed through the eSNS."""
    from jcbp.phrc import panda

    ptb = panda.PandaTestbed()
    q0 = panda.initial_configuration()
    r = panda.robot()
    p0, quat0 = panda.kin.frame_pose(r, q0, panda.FRAME)
    h = human.nominal()
    f = jax.jit(lambda s, k: panda.interval(ptb, h, s, 0.4, 500.0, 0.7, k, p0, quat0)[0].q)
    t, c = timed(f, panda.initial_state(q0), jax.random.PRNGKey(0), repeats=5)
    n = ptb.base.substeps
    return (
        "panda",
        f"Panda torque testbed, {n} ticks (eSNS + MJX M, h per tick)",
        1,
        t / n,
        c,
        (1.0 / (t / n)) / 1000.0,
    )


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="tab1,small")
    ap.add_argument("--batch", type=int, default=20)
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--session", default="cpu", help="experiments size for the population session ('' to skip)")
    ap.add_argument("--users", type=int, default=20)
    ap.add_argument("--motions", type=int, default=10)
    ap.add_argument("--panda", action="store_true", help="also time the Panda testbed tick (ratio vs 1 kHz real time)")
    ap.add_argument("--breakdown", action="store_true", help="also time the training step's parts (the profile)")
    ap.add_argument("--append", action="store_true", help="append the table to BENCHMARKS.md")
    args = ap.parse_args()
    devs = jax.devices()
    rows = []
    for s in filter(None, args.sizes.split(",")):
        rows += bench_size(s, args.batch, args.repeats)
        if args.breakdown:
            rows += bench_breakdown(s, args.repeats)
    if args.session:
        rows.append(bench_session(args.session, args.users, args.motions))
    if args.panda:
        rows.append(bench_panda())
    head = (
        f"## phrc_step — {datetime.date.today()} — {platform.node()} ({os.cpu_count()} cores visible), "
        f"devices {[str(d) for d in devs]} ({devs[0].device_kind}), float32, jax {jax.__version__}"
    )
    lines = [
        head,
        "",
        "peer: the paper's rates (Tab. 1 hardware, 1 GPU + 12 cores): high level 6 Hz, training 1.2 Hz; "
        "the session row's ratio is simulated seconds per wall second (all users); the panda row's ratio is tick rate / 1 kHz",
        "",
        "| size | step | batch | time per item [ms] | rate [Hz] | compile [s] | ratio vs paper |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, what, batch, t, c, ratio in rows:
        rate = 1 / t if "session" not in what else float("nan")  # per tick for the panda row; per part for "part:" rows
        lines.append(f"| {name} | {what} | {batch} | {t * 1e3:.3g} | {rate:.4g} | {c:.1f} | {ratio:.3g} |")
    table = "\n".join(lines)
    print(table)
    out = os.environ.get("OUT")
    if out:
        Path(out, "phrc_step.md").write_text(table + "\n")
    if args.append:
        with open(Path(__file__).resolve().parents[1] / "BENCHMARKS.md", "a") as fh:
            fh.write("\n" + table + "\n")


if __name__ == "__main__":
    main()
