"""Experiments of issue 8 (CLI `jcbp phrc <experiment>`): Sontag fields (Fig. 2-4), model fit
(Fig. 6-7), Q-LMPVIC vs MBRLC over a simulated population with and without payload (effort, jerk,
setpoint-force lag (Fig. 10), oscillations), training time from scratch. Every run writes a JSON
of all numbers (and PNG figures) to `out`.

Sizes: `small` (tests, notebook: tiny nets, few users/motions), `cpu` (20 users × 10 motions with
reduced model nets, what this repository's CPU numbers come from), `full` (Tab. 1 sizes everywhere;
meant for a GPU)."""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from . import human as hm
from . import mbrlc, metrics, models, qlmpvic, session, sontag
from . import testbed as tbm
from .cem import CEMConfig


@dataclasses.dataclass(frozen=True)
class Size:
    users: int = 20
    motions: int = 10
    explore_sessions: int = 8  # exploration sessions (random inputs) for the model pre-fit
    fit_epochs: int = 300
    pretrain_sessions: int = 6  # online sessions on the nominal user (the paper's pre-training)
    scratch_users: int = 5  # scenario iii: 5 users train from scratch
    scratch_sessions: int = 15
    model_hidden: tuple = (512,) * 5
    actor_hidden: tuple = (64,) * 3
    critic_hidden: tuple = (128,) * 3
    cem_horizon: int = 7
    ablation: bool = True  # also run Q-LMPVIC without the Lyapunov bounds (87)


SIZES = {
    "small": Size(users=3, motions=2, explore_sessions=2, fit_epochs=30, pretrain_sessions=2, scratch_users=2,
                  scratch_sessions=2, model_hidden=(32, 32), actor_hidden=(16, 16, 16), critic_hidden=(16, 16, 16),
                  cem_horizon=3, ablation=False),
    "cpu": Size(model_hidden=(128,) * 3),
    "full": Size(),
}


def configs(size: Size, tb: tbm.Testbed):
    cemc = CEMConfig(horizon=size.cem_horizon)
    q = qlmpvic.QConfig(model_hidden=size.model_hidden, actor_hidden=size.actor_hidden,
                        critic_hidden=size.critic_hidden, cem=cemc, dt_hl=tb.hl_dt, deadband=tb.deadband)
    m = mbrlc.MConfig(model_hidden=size.model_hidden, cem=cemc, dt_hl=tb.hl_dt,
                      wall_low=tb.wall_low, wall_high=tb.wall_high)
    return q, m


# ---------------------------------------------------------------- Fig. 2-4: Sontag fields


def sontag_fields(out: Path, n: int = 41, K_h=300.0, D_h=15.0, M_h=1.5, tb=tbm.Testbed()) -> dict:
    """h₁, h₂ (31) and the closed-loop field over (ẋ, f_h) for the analytic model (6) with constant
    human parameters (mid-range of human.RANGES), x on the quasi-static manifold x = -f_h / K_h."""
    M, Kt = tb.mass + M_h, tb.stiffness + K_h
    xd = np.linspace(-0.5, 0.5, n)
    fh = np.linspace(-20.0, 20.0, n)
    XD, FH = np.meshgrid(xd, fh)
    Z = jnp.stack([XD, -FH / K_h, FH], -1)

    def fields(z):
        f = jnp.stack([-(D_h * z[..., 0] + Kt * z[..., 1] - z[..., 2]) / M, z[..., 0], -K_h * z[..., 0]], -1)
        g1 = jnp.stack([Kt / M + 0 * z[..., 0], 0 * z[..., 0], 0 * z[..., 0]], -1)
        g2 = jnp.stack([-z[..., 0] / M, 0 * z[..., 0], 0 * z[..., 0]], -1)
        return f, g1, g2

    f, g1, g2 = fields(Z)
    a, b, _ = sontag.lie_derivatives(sontag.lyapunov_gradient(Z), f, g1, g2)
    h = sontag.sontag(a, b)
    zdot = f + g1 * h[..., :1] + g2 * h[..., 1:]
    vdot = jnp.sum(sontag.lyapunov_gradient(Z) * zdot, -1)
    res = {"grid": [n, n], "human": {"K_h": K_h, "D_h": D_h, "M_h": M_h},
           "max_Vdot": float(vdot.max()), "h1_range": [float(h[..., 0].min()), float(h[..., 0].max())],
           "h2_range": [float(h[..., 1].min()), float(h[..., 1].max())],
           "h1_jump_at_xdot0": float(np.abs(np.asarray(h[:, n // 2 + 1, 0] - h[:, n // 2 - 1, 0])).max())}
    _plot_fields(out, XD, FH, np.asarray(h), np.asarray(zdot))
    return res


def _plot_fields(out, XD, FH, h, zdot):
    from matplotlib.figure import Figure  # no pyplot: the caller's backend (a notebook's inline one) stays

    fig = Figure(figsize=(14, 4))
    axs = fig.subplots(1, 3)
    for i, ax in enumerate(axs[:2]):
        c = ax.contourf(XD, FH, h[..., i], 30)
        fig.colorbar(c, ax=ax)
        ax.set(xlabel="ẋ [m/s]", ylabel="f_h [N]", title=f"Sontag h{i + 1} (Fig. {2 + i})")
    axs[2].streamplot(XD, FH, zdot[..., 0], zdot[..., 2], density=1.2)
    axs[2].set(xlabel="ẋ [m/s]", ylabel="f_h [N]", title="closed loop (ẍ, ḟ_h) (Fig. 4)")
    fig.tight_layout()
    fig.savefig(out / "sontag_fields.png", dpi=90)


# ---------------------------------------------------------------- data, model fit (Fig. 6-7)


def _population_run(tb, ctrl, cstates, users, key, n_blocks, learn, motions, batched_state: bool):
    """vmap of session.run over users (and over controller states when batched_state)."""
    n = users.stiffness.shape[0]
    return session.jitted_run(tb, ctrl, n_blocks, learn, motions, batched_state)(cstates, users, jax.random.split(key, n))


def explore(tb, impedance, u_min, u_max, users, key, motions, n_h=5):
    """Transitions from random-input sessions (data for the model pre-fit): z, u, z_next (N, ·)."""
    ctrl = session.random_controller(u_min, u_max, impedance, n_h)
    dur = float(hm.max_session_duration(motions))
    nb = session.n_blocks_for(tb, n_h, dur)
    _, log, _ = _population_run(tb, ctrl, None, users, key, nb, False, motions, False)
    return (np.asarray(log.z).reshape(-1, 3), np.asarray(log.u).reshape(-1, 2), np.asarray(log.z_next).reshape(-1, 3))


def _stack_users(hs):
    return jax.tree_util.tree_map(lambda *x: jnp.stack(x), *hs)


def fit(agent, data, key, cfg, epochs, split=0.8):
    """Normaliser from the data (Sec. 2.3 item 3), random train/test split, offline fit (Fig. 6)."""
    z, u, zn = data
    perm = np.random.default_rng(int(jax.random.randint(key, (), 0, 2**30))).permutation(len(z))
    ntr = int(split * len(z))
    tr, te = perm[:ntr], perm[ntr:]
    norm = models.normaliser_from_data(jnp.asarray(z[tr]), jnp.asarray(u[tr]), jnp.asarray(zn[tr]))
    agent = agent._replace(norm=norm)
    j = lambda a: jnp.asarray(a)  # noqa: E731
    agent, ltr, lte = qlmpvic.fit_model(agent, j(z[tr]), j(u[tr]), j(zn[tr]), key, cfg, epochs=epochs,
                                        z_test=j(z[te]), u_test=j(u[te]), zn_test=j(zn[te]))
    return agent, np.asarray(ltr), np.asarray(lte), (z[te], u[te], zn[te])


def model_fit(out: Path, size: Size, key, tb=tbm.Testbed(), plot=True) -> tuple[dict, dict]:
    """Fig. 6 (train/test loss) and Fig. 7 (measured vs predicted Δz) for the Q-LMPVIC ensemble.
    Returns (json dict, fitted artefacts for the comparison)."""
    qc, mc = configs(size, tb)
    k = jax.random.split(key, 6)
    users = _stack_users([hm.nominal()] + [jax.tree_util.tree_map(lambda l: l[i], hm.sample_population(k[0], size.explore_sessions))
                                            for i in range(size.explore_sessions - 1)])
    q_imp = lambda u, z: (u[0], jnp.asarray(tb.stiffness, u.dtype), u[1])  # noqa: E731
    m_imp = lambda u, z: (mbrlc.setpoint(z, u[0], mc), u[0], u[1])  # noqa: E731
    t0 = time.perf_counter()
    qdata = explore(tb, q_imp, qc.u_min, qc.u_max, users, k[1], size.motions)
    mdata = explore(tb, m_imp, mc.u_min, mc.u_max, users, k[2], size.motions)
    t_explore = time.perf_counter() - t0
    qa = qlmpvic.init(k[3], qc)
    t0 = time.perf_counter()
    qa, qtr, qte, (zt, ut, znt) = fit(qa, qdata, k[4], qc, size.fit_epochs)
    t_fit = time.perf_counter() - t0
    ma = mbrlc.init(k[3], mc)
    ma_q = qlmpvic.Agent(ma.model, ma.model_opt, qa.actor, qa.actor_opt, qa.critic, qa.critic_opt, ma.norm)
    ma_q, mtr, mte, _ = fit(ma_q, mdata, k[5], qc, size.fit_epochs)
    ma = mbrlc.MAgent(ma_q.model, ma_q.model_opt, ma_q.norm)
    pred = np.asarray(qlmpvic.mean_delta(qa, jnp.asarray(zt), jnp.asarray(ut)))
    meas = znt - zt
    rmse = np.sqrt(np.mean((pred - meas) ** 2, 0))
    res = {"transitions": int(len(qdata[0])), "epochs": size.fit_epochs,
           "qlmpvic_train_loss": [float(qtr[0]), float(qtr[-1])], "qlmpvic_test_loss": [float(qte[0]), float(qte[-1])],
           "mbrlc_train_loss": [float(mtr[0]), float(mtr[-1])], "mbrlc_test_loss": [float(mte[0]), float(mte[-1])],
           "test_rmse_dz": {"dxdot_m_s": float(rmse[0]), "dx_m": float(rmse[1]), "dfh_N": float(rmse[2])},
           "test_std_dz": {"dxdot_m_s": float(meas[:, 0].std()), "dx_m": float(meas[:, 1].std()), "dfh_N": float(meas[:, 2].std())},
           "explore_s": t_explore, "fit_s": t_fit}
    if plot:
        _plot_fit(out, qtr, qte, meas, pred)
    return res, {"qlmpvic": qa, "mbrlc": ma}


def _plot_fit(out, tr, te, meas, pred):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(16, 3.5))
    axs = fig.subplots(1, 4)
    axs[0].semilogy(tr, "r", label="train")
    axs[0].semilogy(te, "b", label="test")
    axs[0].set(xlabel="epoch", ylabel="E_m (9), normalised", title="Fig. 6: ensemble loss")
    axs[0].legend()
    for i, name in enumerate(["Δẋ [m/s]", "Δx [m]", "Δf_h [N]"]):
        m = slice(0, 300)
        axs[i + 1].plot(meas[m, i], "k.", ms=3, label="measured")
        axs[i + 1].plot(pred[m, i], "r.", ms=3, label="predicted")
        axs[i + 1].set(title=f"Fig. 7: {name}", xlabel="test transition")
    axs[1].legend()
    fig.tight_layout()
    fig.savefig(out / "model_fit.png", dpi=90)


# ---------------------------------------------------------------- population comparison


def _metrics_all(log, users, tb, motions):
    n = users.stiffness.shape[0]
    rows = []
    for i in range(n):
        li = jax.tree_util.tree_map(lambda l: np.asarray(l[i]), log)
        h = jax.tree_util.tree_map(lambda l: l[i], users)
        rows.append(metrics.session_metrics(li, tb.dt, tb.hl_dt, float(hm.session_duration(h, motions)), motions))
    return rows


def _summary(rows):
    keys = rows[0].keys()
    return {k: {"mean": float(np.mean([r[k] for r in rows])), "std": float(np.std([r[k] for r in rows])),
                "per_user": [float(r[k]) for r in rows]} for k in keys}


def pretrain(tb, ctrl, agent, h, key, sessions, motions):
    """Online sessions on one user (the paper's pre-training by one author); per-session mean |f_h|."""
    dur = float(hm.session_duration(h, motions))
    nb = session.n_blocks_for(tb, ctrl.n_h, float(hm.max_session_duration(motions)))
    run = session.jitted_run(tb, ctrl, nb, True, motions, None)
    hist = []
    for k in jax.random.split(key, sessions):
        agent, log, info = run(agent, h, k)
        if "finite" in info and not bool(np.all(np.asarray(info["finite"]))):
            print(f"warning: non-finite updates dropped in pre-training: {np.asarray(~info['finite']).sum(0).tolist()}")
        hist.append(metrics.session_metrics(jax.tree_util.tree_map(np.asarray, log), tb.dt, tb.hl_dt, dur, motions)["mean_abs_force"])
    return agent, hist


def compare(out: Path, size: Size, key, tb=tbm.Testbed(), fitted=None) -> dict:
    """Q-LMPVIC vs MBRLC (and the fixed-impedance reference) over the population, without and with
    payload, each user one session of `motions` up-down motions with online learning on."""
    qc, mc = configs(size, tb)
    k = jax.random.split(key, 8)
    if fitted is None:
        _, fitted = model_fit(out, size, k[0], tb, plot=False)
    qctrl, mctrl = session.qlmpvic_controller(qc, tb.stiffness), session.mbrlc_controller(mc)
    qc_free = dataclasses.replace(qc, lyapunov=False)
    fctrl = session.qlmpvic_controller(qc_free, tb.stiffness)
    t0 = time.perf_counter()
    qa, qhist = pretrain(tb, qctrl, fitted["qlmpvic"], hm.nominal(), k[1], size.pretrain_sessions, size.motions)
    fa, fhist = (pretrain(tb, fctrl, fitted["qlmpvic"], hm.nominal(), k[1], size.pretrain_sessions, size.motions)
                 if size.ablation else (None, []))
    ma, mhist = pretrain(tb, mctrl, fitted["mbrlc"], hm.nominal(), k[2], size.pretrain_sessions, size.motions)
    t_pre = time.perf_counter() - t0
    res = {"pretrain_mean_abs_force": {"qlmpvic": qhist, "mbrlc": mhist, "qlmpvic_no_lyapunov": fhist},
           "pretrain_s": t_pre, "scenarios": {}}
    nb = session.n_blocks_for(tb, qc.n_h, float(hm.max_session_duration(size.motions)))
    for payload in (False, True):
        users = hm.sample_population(k[3], size.users, payload=payload)
        scen = {}
        runs = [("qlmpvic", qctrl, qa), ("mbrlc", mctrl, ma), ("fixed", session.fixed_controller(), None)]
        if size.ablation:
            runs.insert(2, ("qlmpvic_no_lyapunov", fctrl, fa))
        for name, ctrl, st in runs:
            t0 = time.perf_counter()
            _, log, info = _population_run(tb, ctrl, st, users, k[4], nb, True, size.motions, False)
            jax.block_until_ready(log)
            wall = time.perf_counter() - t0
            scen[name] = _summary(_metrics_all(log, users, tb, size.motions))
            scen[name]["wall_s"] = wall
            if "finite" in info:  # training blocks whose update (model, critic, actor, CEM) was non-finite
                bad = np.asarray(~info["finite"])
                scen[name]["nonfinite_blocks"] = bad.reshape(bad.shape[0] * bad.shape[1], -1).sum(0).tolist()
            if name.startswith("qlmpvic"):
                u = np.asarray(log.u)
                scen[name]["setpoint_at_a_bound_frac"] = float(np.mean(np.isclose(u[..., 0], qc.u_min[0])
                                                                       | np.isclose(u[..., 0], qc.u_max[0])))
                lo, hi, _, _ = jax.vmap(lambda z: qlmpvic.lyapunov_box(qa, z, qc))(jnp.asarray(log.z).reshape(-1, 3))
                scen[name]["lyapunov_box_collapsed_frac"] = [float(v) for v in np.mean(np.isclose(lo, hi), 0)]
        m = scen["mbrlc"]
        for qn in [n for n in ("qlmpvic", "qlmpvic_no_lyapunov") if n in scen]:  # users where the Q variant beats MBRLC
            q = scen[qn]
            scen[f"{qn}_better_frac"] = {kk: float(np.mean(np.array(q[kk]["per_user"]) < np.array(m[kk]["per_user"])))
                                         for kk in ("mean_abs_force", "peak_abs_force", "rms_jerk", "oscillations")}
            scen[f"{qn}_beats_mbrlc_on_effort"] = bool(q["mean_abs_force"]["mean"] < m["mean_abs_force"]["mean"])
        res["scenarios"]["payload" if payload else "no_payload"] = scen
    res["users"], res["motions"] = size.users, size.motions
    res["agents"] = {"qlmpvic": qa, "mbrlc": ma}
    return res


def training_time(size: Size, key, tb=tbm.Testbed(), reference=None) -> dict:
    """Scenario iii: Q-LMPVIC from scratch (fresh nets, task-knowledge normaliser) on `scratch_users`
    users, sessions one after another with online learning; simulated time until a session's mean
    |f_h| is within 10 % of `reference` (the pre-trained controller's population mean), else None."""
    qc, _ = configs(size, tb)
    ctrl = session.qlmpvic_controller(qc, tb.stiffness)
    k = jax.random.split(key, 3)
    users = hm.sample_population(k[0], size.scratch_users)
    agents = [qlmpvic.init(kk, qc) for kk in jax.random.split(k[1], size.scratch_users)]
    nb = session.n_blocks_for(tb, qc.n_h, float(hm.max_session_duration(size.motions)))
    run = session.jitted_run(tb, ctrl, nb, True, size.motions, None)  # the pre-training's compiled session
    hist = []
    for kk in jax.random.split(k[2], size.scratch_sessions):
        row = []
        for i, ki in enumerate(jax.random.split(kk, size.scratch_users)):
            h = jax.tree_util.tree_map(lambda l: l[i], users)
            agents[i], log, _ = run(agents[i], h, ki)
            li = jax.tree_util.tree_map(np.asarray, log)
            row.append(metrics.session_metrics(li, tb.dt, tb.hl_dt, float(hm.session_duration(h, size.motions)),
                                               size.motions)["mean_abs_force"])
        hist.append(row)
    hist = np.array(hist)  # (sessions, users)
    sess_s = nb * qc.n_h * tb.hl_dt
    res = {"session_s": sess_s, "mean_abs_force_per_session": hist.tolist(), "reference": reference}
    if reference is not None:
        ok = hist <= 1.1 * reference
        first = [int(np.argmax(ok[:, i])) + 1 if ok[:, i].any() else None for i in range(hist.shape[1])]
        res["minutes_to_acceptable"] = [None if f is None else f * sess_s / 60 for f in first]
    return res


def _jsonable(d):
    if isinstance(d, dict):
        return {k: _jsonable(v) for k, v in d.items() if k != "agents"}
    if isinstance(d, (list, tuple)):
        return [_jsonable(v) for v in d]
    if isinstance(d, (np.floating, np.integer)):
        return d.item()
    return d


EXPERIMENTS = ("fields", "model", "compare", "training", "all")


def run(experiment: str, out: Path, size: str = "small", seed: int = 0) -> dict:
    if experiment not in EXPERIMENTS:
        raise ValueError(f"unknown phrc experiment {experiment!r}; known: {', '.join(EXPERIMENTS)}")
    if size not in SIZES:
        raise ValueError(f"unknown size {size!r}; known: {', '.join(SIZES)}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    sz = SIZES[size]
    key = jax.random.PRNGKey(seed)
    k = jax.random.split(key, 4)
    res = {"size": size, "size_params": dataclasses.asdict(sz), "seed": seed, "devices": [str(d) for d in jax.devices()],
           "dtype": str(jnp.zeros(()).dtype)}
    t0 = time.perf_counter()
    if experiment in ("fields", "all"):
        res["fields"] = sontag_fields(out)
    fitted = None
    if experiment in ("model", "all", "compare"):
        res["model"], fitted = model_fit(out, sz, k[1])
    if experiment in ("compare", "all"):
        res["compare"] = compare(out, sz, k[2], fitted=fitted)
    if experiment in ("training", "all"):
        ref = res["compare"]["scenarios"]["no_payload"]["qlmpvic"]["mean_abs_force"]["mean"] if "compare" in res else None
        res["training"] = training_time(sz, k[3], reference=ref)
    res["wall_s"] = time.perf_counter() - t0
    res = _jsonable(res)
    (out / f"phrc_{experiment}.json").write_text(json.dumps(res, indent=1))
    return res


def add_arguments(p: argparse.ArgumentParser):
    p.add_argument("experiment", choices=EXPERIMENTS)
    p.add_argument("--out", type=Path, default=Path("phrc_out"))
    p.add_argument("--size", default="small", choices=tuple(SIZES))
    p.add_argument("--seed", type=int, default=0)


def main(args) -> int:
    res = run(args.experiment, args.out, args.size, args.seed)
    print(json.dumps({k: v for k, v in res.items() if k in ("size", "devices", "wall_s")}, indent=1))
    print(f"phrc_{args.experiment}.json and figures in {args.out}/")
    return 0
