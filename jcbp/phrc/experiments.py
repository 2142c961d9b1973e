"""Experiments of issues 8, 16 and 35 (CLI `jcbp phrc <experiment>`): Sontag fields (Fig. 2-4), model fit
(Fig. 6-7), Q-LMPVIC and its variants vs MBRLC as the authors run it (mbrlc.py), its former 167 ms hold
and the fixed-impedance controllers over a simulated population with and without payload, repeated over
seeds (effort, peak force, jerk, setpoint-force lag (Fig. 10), extra reversals, the Lyapunov-box coverage
of the applied action; mean ± 95 % CI over seeds, per-user win fractions against MBRLC, paired
differences to the references), training time from scratch. Every run writes a JSON of all numbers and
PNG figures (Fig. 8/11-like bars of physical measures, a Fig. 10-like session, learning curves, Sontag
fields) to `out`; `merge_runs` joins runs that share seeds and keys.

Sizes: `small` (tests, notebook: tiny nets, few users/motions, 2 seeds), `cpu` (5 seeds × 20 users × 10
motions with reduced model nets, what this repository's CPU numbers come from), `full` (Tab. 1 sizes
everywhere; meant for a GPU)."""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from scipy import stats

from . import human as hm
from . import mbrlc, metrics, models, qlmpvic, session, sontag
from . import testbed as tbm
from .cem import CEMConfig


@dataclasses.dataclass(frozen=True)
class Size:
    users: int = 20
    motions: int = 10
    seeds: int = 5  # independent repetitions of the whole pipeline (exploration, fit, pre-training, population)
    explore_sessions: int = 8  # exploration sessions (random inputs) for the model pre-fit
    fit_epochs: int = 300
    pretrain_sessions: int = 6  # online sessions on the nominal user (the paper's pre-training)
    scratch_users: int = 5  # scenario iii: 5 users train from scratch
    scratch_sessions: int = 15
    model_hidden: tuple = (512,) * 5
    actor_hidden: tuple = (64, 64)  # (67)
    critic_hidden: tuple = (128, 128)  # (77)
    cem_horizon: int = 7
    variants: tuple = (
        "qlmpvic",
        "qlmpvic_projected",
        "qlmpvic_no_lyapunov",
        "qlmpvic_band",
        "mbrlc",
        "mbrlc_z",
        "mbrlc_hold",
        "fixed",
        "fixed_tick",
    )


SIZES = {
    "small": Size(
        users=3,
        motions=2,
        seeds=2,
        explore_sessions=2,
        fit_epochs=30,
        pretrain_sessions=2,
        scratch_users=2,
        scratch_sessions=2,
        model_hidden=(32, 32),
        actor_hidden=(16, 16),
        critic_hidden=(16, 16),
        cem_horizon=3,
        variants=("qlmpvic", "mbrlc", "fixed"),
    ),
    "cpu": Size(model_hidden=(128,) * 3),
    "full": Size(),
}

AUTHORS_BAND = ((0.48, 2.0), (0.52, 3.0))  # the clip of h in the authors' public code (h₁ [m], h₂)
REFERENCES = ("mbrlc", "fixed", "fixed_tick", "fixed_tick@0.3")  # paired differences diff_vs_<ref> in statistics()
INDICATORS = ("mean_abs_force", "peak_abs_force", "rms_jerk", "oscillations", "setpoint_force_lag")


def configs(size: Size, tb: tbm.Testbed):
    """The paper's Q-LMPVIC and MBRLC configurations at this size."""
    cemc = CEMConfig(horizon=size.cem_horizon)
    q = qlmpvic.QConfig(
        model_hidden=size.model_hidden,
        actor_hidden=size.actor_hidden,
        critic_hidden=size.critic_hidden,
        cem=cemc,
        dt_hl=tb.hl_dt,
    )
    m = mbrlc.MConfig(
        model_hidden=size.model_hidden, cem=cemc, dt_hl=tb.hl_dt, wall_low=tb.wall_low, wall_high=tb.wall_high
    )
    return q, m


def variant_controllers(size: Size, tb: tbm.Testbed) -> dict:
    """name → (family "qlmpvic" | "mbrlc" | None, Controller, config): every variant one switch away from
    the paper's configuration."""
    q, m = configs(size, tb)
    qv = {
        "qlmpvic": q,
        "qlmpvic_projected": dataclasses.replace(q, project_applied=True),
        "qlmpvic_no_lyapunov": dataclasses.replace(q, lyapunov=False),
        "qlmpvic_band": dataclasses.replace(q, sontag_band=AUTHORS_BAND),
    }
    mv = {
        "mbrlc": m,  # the authors' code: x_d = x - 0.1 f_h / K at 1 kHz, K and ζ on a rotation axis
        "mbrlc_z": dataclasses.replace(m, impedance_axis="z"),  # the same, K and ζ on z (the paper's text)
        "mbrlc_hold": m.held(),  # the former baseline: x_d = x held over Δ, K and ζ on z
        "mbrlc_assist": m.assist(),
    }
    fixed = {"fixed": False, "fixed_tick": True}  # x_d = x held over Δ / at every tick; "<name>@ζ" sets ζ
    out = {}
    for name in size.variants:
        base, _, zeta = name.partition("@")
        if name in qv:
            out[name] = ("qlmpvic", session.qlmpvic_controller(qv[name], tb.stiffness), qv[name])
        elif name in mv:
            out[name] = ("mbrlc", session.mbrlc_controller(mv[name]), mv[name])
        elif base in fixed:
            try:
                z = float(zeta) if zeta else tb.damping_ratio
            except ValueError:
                raise ValueError(f"variant {name!r}: the damping ratio after '@' must be a number") from None
            if z <= 0:
                raise ValueError(f"variant {name!r}: the damping ratio must be > 0")
            out[name] = (None, session.fixed_controller(z, tb.stiffness, fixed[base]), None)
        else:
            raise ValueError(f"unknown variant {name!r}; known: {', '.join([*qv, *mv, *fixed])} (fixed@ζ too)")
    return out


# ---------------------------------------------------------------- Fig. 2-4: Sontag fields


def analytic_fields(z, K_h, D_h, M_h, tb=tbm.Testbed()):
    """f, g₁, g₂ of the analytic model (6)/(33)-(36) along z (each (..., 3)) with u₂ the damping *ratio*
    of testbed.py: D_r = 2 ζ √(K_r M_r) is linear in ζ, so g₂ = [-2 √(K_r M_r) ẋ / M, 0, 0], M = M_r + M_h,
    K_tot = K_r + K_h, z = [ẋ, x, f_h] (x measured from the setpoint's origin)."""
    M, Kt = tb.mass + M_h, tb.stiffness + K_h
    zero = 0 * z[..., 0]
    f = jnp.stack([-(D_h * z[..., 0] + Kt * z[..., 1] - z[..., 2]) / M, z[..., 0], -K_h * z[..., 0]], -1)
    g1 = jnp.stack([Kt / M + zero, zero, zero], -1)
    g2 = jnp.stack([-tbm.damping_from_ratio(1.0, tb.stiffness, tb.mass) * z[..., 0] / M, zero, zero], -1)
    return f, g1, g2


def sontag_fields(out: Path, n: int = 41, K_h=300.0, D_h=15.0, M_h=1.5, tb=tbm.Testbed()) -> dict:
    """h₁, h₂ (31) and the closed-loop field over (ẋ, f_h) for the analytic model (6) with constant
    human parameters (mid-range of human.RANGES), x on the quasi-static manifold x = -f_h / K_h."""
    xd = np.linspace(-0.5, 0.5, n)
    fh = np.linspace(-20.0, 20.0, n)
    XD, FH = np.meshgrid(xd, fh)
    Z = jnp.stack([XD, -FH / K_h, FH], -1)
    f, g1, g2 = analytic_fields(Z, K_h, D_h, M_h, tb)
    a, b, _ = sontag.lie_derivatives(sontag.lyapunov_gradient(Z), f, g1, g2)
    h = sontag.sontag(a, b)
    zdot = f + g1 * h[..., :1] + g2 * h[..., 1:]
    vdot = jnp.sum(sontag.lyapunov_gradient(Z) * zdot, -1)
    res = {
        "grid": [n, n],
        "human": {"K_h": K_h, "D_h": D_h, "M_h": M_h},
        "max_Vdot": float(vdot.max()),
        "h1_range": [float(h[..., 0].min()), float(h[..., 0].max())],
        "h2_range": [float(h[..., 1].min()), float(h[..., 1].max())],
        "h1_jump_at_xdot0": float(np.abs(np.asarray(h[:, n // 2 + 1, 0] - h[:, n // 2 - 1, 0])).max()),
    }
    _plot_fields(out, XD, FH, np.asarray(h), np.asarray(zdot))
    return res


def _plot_fields(out, XD, FH, h, zdot):
    from matplotlib.figure import Figure  # no pyplot: the caller's backend (a notebook's inline one) stays

    fig = Figure(figsize=(14, 4))
    axs = fig.subplots(1, 3)
    for i, ax in enumerate(axs[:2]):
        c = ax.contourf(XD, FH, h[..., i], 30)
        fig.colorbar(c, ax=ax)
        ax.set(xlabel="ẋ [m/s]", ylabel="f_h [N]", title=f"Sontag h{i + 1} [{('m', 'ratio')[i]}] (Fig. {2 + i})")
    axs[2].streamplot(XD, FH, zdot[..., 0], zdot[..., 2], density=1.2)
    axs[2].set(xlabel="ẋ [m/s]", ylabel="f_h [N]", title="closed loop (ẍ, ḟ_h) (Fig. 4)")
    fig.tight_layout()
    fig.savefig(out / "sontag_fields.png", dpi=90)


# ---------------------------------------------------------------- data, model fit (Fig. 6-7)


def _population_run(tb, ctrl, cstates, users, key, n_blocks, learn, motions, batched_state: bool):
    """vmap of session.run over users (and over controller states when batched_state)."""
    n = users.stiffness.shape[0]
    return session.jitted_run(tb, ctrl, n_blocks, learn, motions, batched_state)(
        cstates, users, jax.random.split(key, n)
    )


def explore(tb, impedance, u_min, u_max, users, key, motions, n_h=5, tick_gain=None):
    """Transitions from random-input sessions (data for the model pre-fit): z, u, z_next (N, ·)."""
    ctrl = session.random_controller(u_min, u_max, impedance, n_h, tick_gain)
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
    agent, ltr, lte = qlmpvic.fit_model(
        agent,
        j(z[tr]),
        j(u[tr]),
        j(zn[tr]),
        key,
        cfg,
        epochs=epochs,
        z_test=j(z[te]),
        u_test=j(u[te]),
        zn_test=j(zn[te]),
    )
    return agent, np.asarray(ltr), np.asarray(lte), (z[te], u[te], zn[te])


def model_fit(out: Path, size: Size, key, tb=tbm.Testbed(), plot=True) -> tuple[dict, dict]:
    """Fig. 6 (train/test loss) and Fig. 7 (measured vs predicted Δz) for the Q-LMPVIC ensemble; the MBRLC
    ensembles (one per setpoint law among the variants) fitted the same way on their own exploration data.
    Returns (json dict, fitted agents by variant name: every Q-LMPVIC variant shares one model)."""
    qc, _ = configs(size, tb)
    mconfs = {n: c for n, (fam, _, c) in variant_controllers(size, tb).items() if fam == "mbrlc"}
    k = jax.random.split(key, 6)
    users = _stack_users(
        [hm.nominal()]
        + [
            jax.tree_util.tree_map(lambda l: l[i], hm.sample_population(k[0], size.explore_sessions))
            for i in range(size.explore_sessions - 1)
        ]
    )
    q_imp = lambda u, z: (u[0], jnp.asarray(tb.stiffness, u.dtype), u[1])  # noqa: E731
    t0 = time.perf_counter()
    qdata = explore(tb, q_imp, qc.u_min, qc.u_max, users, k[1], size.motions)
    t_explore = time.perf_counter() - t0
    qa = qlmpvic.init(k[3], qc)
    t0 = time.perf_counter()
    qa, qtr, qte, (zt, ut, znt) = fit(qa, qdata, k[4], qc, size.fit_epochs)
    t_fit = time.perf_counter() - t0
    fitted = {n: qa for n, (fam, _, _) in variant_controllers(size, tb).items() if fam == "qlmpvic"}
    res = {
        "transitions": int(len(qdata[0])),
        "epochs": size.fit_epochs,
        "qlmpvic_train_loss": [float(qtr[0]), float(qtr[-1])],
        "qlmpvic_test_loss": [float(qte[0]), float(qte[-1])],
    }
    for name, mc in mconfs.items():
        m_imp = lambda u, z, mc=mc: mbrlc.impedance(u, z, mc)  # noqa: E731
        mdata = explore(tb, m_imp, mc.u_min, mc.u_max, users, k[2], size.motions, tick_gain=mc.tick_gain)
        ma = mbrlc.init(k[3], mc)
        ma_q = qlmpvic.Agent(ma.model, ma.model_opt, qa.actor, qa.actor_opt, qa.critic, qa.critic_opt, ma.norm)
        ma_q, mtr, mte, _ = fit(ma_q, mdata, k[5], qc, size.fit_epochs)
        fitted[name] = mbrlc.MAgent(ma_q.model, ma_q.model_opt, ma_q.norm)
        res[f"{name}_train_loss"], res[f"{name}_test_loss"] = (
            [float(mtr[0]), float(mtr[-1])],
            [float(mte[0]), float(mte[-1])],
        )
    pred = np.asarray(qlmpvic.mean_delta(qa, jnp.asarray(zt), jnp.asarray(ut)))
    meas = znt - zt
    rmse = np.sqrt(np.mean((pred - meas) ** 2, 0))
    res.update(
        {
            "test_rmse_dz": {"dxdot_m_s": float(rmse[0]), "dx_m": float(rmse[1]), "dfh_N": float(rmse[2])},
            "test_std_dz": {
                "dxdot_m_s": float(meas[:, 0].std()),
                "dx_m": float(meas[:, 1].std()),
                "dfh_N": float(meas[:, 2].std()),
            },
            "explore_s": t_explore,
            "fit_s": t_fit,
        }
    )
    if plot:
        _plot_fit(out, qtr, qte, meas, pred)
    return res, fitted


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


def _force_by_motion(log, users, tb, motions) -> list:
    """Population mean |f_hand| per up-down motion of the session (online learning on). (motions,)"""
    f = np.asarray(log.ticks.f_hand)
    dur = np.asarray(hm.session_duration(users, motions))  # (users,)
    rows = [metrics.force_by_window(f[i], tb.dt, float(dur[i]), motions) for i in range(f.shape[0])]
    return np.mean(rows, 0).tolist()


def _summary(rows):
    return {
        k: {
            "mean": float(np.mean([r[k] for r in rows])),
            "std": float(np.std([r[k] for r in rows])),
            "per_user": [float(r[k]) for r in rows],
        }
        for k in rows[0]
    }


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
        hist.append(
            metrics.session_metrics(jax.tree_util.tree_map(np.asarray, log), tb.dt, tb.hl_dt, dur, motions)[
                "mean_abs_force"
            ]
        )
    return agent, hist


def box_collapsed_fraction(box) -> list:
    """Fraction of logged steps where Ū of (87) is a single point, per input; box (..., 4) = [lo, hi] as
    session.SessionLog.box logs it (the model in use at each step)."""
    lo, hi = np.asarray(box)[..., :2].reshape(-1, 2), np.asarray(box)[..., 2:].reshape(-1, 2)
    return [float(v) for v in np.mean(np.isclose(lo, hi), 0)]


def compare_seed(size: Size, key, tb=tbm.Testbed(), fitted=None, keep_logs: bool = False) -> dict:
    """One repetition: pre-train every variant on the nominal user (from the same fitted models), then
    the population (without and with payload; the same users and session keys for every variant), each
    user one session of `motions` up-down motions with online learning on. Per-user indicators."""
    variants = variant_controllers(size, tb)
    k = jax.random.split(key, 8)
    if fitted is None:
        _, fitted = model_fit(Path("."), size, k[0], tb, plot=False)
    res = {"pretrain_mean_abs_force": {}, "scenarios": {}}
    agents = {}
    t0 = time.perf_counter()
    for name, (fam, ctrl, _) in variants.items():
        if fam is not None:
            agents[name], res["pretrain_mean_abs_force"][name] = pretrain(
                tb,
                ctrl,
                fitted[name],
                hm.nominal(),
                k[1] if fam == "qlmpvic" else k[2],
                size.pretrain_sessions,
                size.motions,
            )
        else:
            agents[name] = None
    res["pretrain_s"] = time.perf_counter() - t0
    logs = {}
    for payload in (False, True):
        scen_name = "payload" if payload else "no_payload"
        users = hm.sample_population(k[3], size.users, payload=payload)
        scen = {}
        for name, (fam, ctrl, _) in variants.items():
            t0 = time.perf_counter()
            nb = session.n_blocks_for(tb, ctrl.n_h, float(hm.max_session_duration(size.motions)))
            _, log, info = _population_run(tb, ctrl, agents[name], users, k[4], nb, True, size.motions, False)
            jax.block_until_ready(log)
            scen[name] = {"wall_s": time.perf_counter() - t0, **_summary(_metrics_all(log, users, tb, size.motions))}
            scen[name]["mean_abs_force_by_motion"] = _force_by_motion(log, users, tb, size.motions)
            if "finite" in info:  # training blocks whose update (model, critic, actor, CEM) was non-finite
                bad = np.asarray(~info["finite"])
                scen[name]["nonfinite_blocks"] = bad.reshape(bad.shape[0] * bad.shape[1], -1).sum(0).tolist()
            if fam == "qlmpvic":
                u = np.asarray(log.u)
                scen[name]["setpoint_at_a_bound_frac"] = float(
                    np.mean(
                        np.isclose(u[..., 0], variants[name][2].u_min[0])
                        | np.isclose(u[..., 0], variants[name][2].u_max[0])
                    )
                )
                scen[name]["lyapunov_box_collapsed_frac"] = box_collapsed_fraction(log.box)
                scen[name]["applied_in_box_frac"] = metrics.applied_in_box_fraction(log.u, log.box)
            if keep_logs and not payload:
                logs[name] = jax.tree_util.tree_map(lambda l: np.asarray(l[0]), log)  # user 0
        res["scenarios"][scen_name] = scen
    res["agents"] = agents
    if keep_logs:
        res["session_logs"] = logs
    return res


def _ci95(x):
    """Mean and half-width of the 95 % Student-t interval of the mean of x (n ≥ 2; 0 for n = 1)."""
    x = np.asarray(x, float)
    n = len(x)
    half = float(stats.t.ppf(0.975, n - 1) * x.std(ddof=1) / np.sqrt(n)) if n > 1 else 0.0
    return {"mean": float(x.mean()), "ci95": half, "per_seed": x.tolist()}


def statistics(seed_results: list) -> dict:
    """Over seeds, per scenario, variant and indicator: population mean ± 95 % CI (the seed is the
    independent unit: users of one seed share its trained agents), the per-user win fraction against
    MBRLC (the same user and session keys; ties do not count as wins) and the paired differences to every
    reference variant present (REFERENCES: MBRLC and the fixed-impedance controllers), `diff_vs_<ref>`."""
    out = {}
    for scen in seed_results[0]["scenarios"]:
        out[scen] = {}
        names = list(seed_results[0]["scenarios"][scen])
        for name in names:
            row = {}
            for ind in INDICATORS:
                per = [r["scenarios"][scen][name][ind]["per_user"] for r in seed_results]
                row[ind] = _ci95([np.mean(p) for p in per])
                for rname in REFERENCES:
                    if rname == name or rname not in names:
                        continue
                    ref = [r["scenarios"][scen][rname][ind]["per_user"] for r in seed_results]
                    if rname == "mbrlc":
                        row[ind]["win_frac_vs_mbrlc"] = _ci95(
                            [np.mean(np.array(p) < np.array(q)) for p, q in zip(per, ref)]
                        )
                    row[ind][f"diff_vs_{rname}"] = _ci95([np.mean(p) - np.mean(q) for p, q in zip(per, ref)])
            if "lyapunov_box_collapsed_frac" in seed_results[0]["scenarios"][scen][name]:
                row["lyapunov_box_collapsed_frac"] = [
                    _ci95([r["scenarios"][scen][name]["lyapunov_box_collapsed_frac"][i] for r in seed_results])
                    for i in range(2)
                ]
            if "applied_in_box_frac" in seed_results[0]["scenarios"][scen][name]:
                row["applied_in_box_frac"] = _ci95(
                    [r["scenarios"][scen][name]["applied_in_box_frac"]["both"] for r in seed_results]
                )
            out[scen][name] = row
    return out


def merge_seed_results(base: list, extra: list, rtol: float = 0.0) -> list:
    """Per-seed results of two runs with the same seeds and keys (`compare` with the same --seed and
    size), variants of both in one list, for `statistics`. Every variant present in both must agree
    user by user on every indicator (to rtol; 0: exactly), which shows the two runs simulated the same
    users with the same pipeline; else ValueError. `extra`'s entries are kept for the shared ones."""
    if len(base) < len(extra):
        raise ValueError(f"merge: base has {len(base)} seeds, extra {len(extra)}")
    merged = []
    for i, (b, e) in enumerate(zip(base, extra)):
        r = {"scenarios": {}}
        for scen, variants in e["scenarios"].items():
            for name in set(variants) & set(b["scenarios"][scen]):
                for ind in INDICATORS:
                    x, y = b["scenarios"][scen][name][ind]["per_user"], variants[name][ind]["per_user"]
                    if not np.allclose(x, y, rtol=rtol, atol=0.0):
                        raise ValueError(f"merge: seed {i} {scen} {name} {ind} differs between the runs")
            r["scenarios"][scen] = {**b["scenarios"][scen], **variants}
        merged.append(r)
    return merged


def load_per_seed(path: Path, rename: dict | None = None) -> list:
    """The per-seed results of a run's JSON (phrc_compare/all.json, a partial JSON, or a compare dict
    written by hand), variants renamed by `rename` (old → new)."""
    d = json.loads(Path(path).read_text())
    per = d["compare"]["per_seed"] if "compare" in d else d["per_seed"]
    rename = rename or {}
    return [
        {"scenarios": {sc: {rename.get(n, n): v for n, v in vs.items()} for sc, vs in r["scenarios"].items()}}
        for r in per
    ]


def merge_runs(out: Path, runs: list) -> dict:
    """Join runs [(json path, rename)] with `merge_seed_results` (the seeds all share), write
    `phrc_merged.json` (stats, table) and the indicator figure to `out`; returns the stats."""
    per = load_per_seed(*runs[0])
    for path, rename in runs[1:]:
        other = load_per_seed(path, rename)
        n = min(len(per), len(other))
        per = merge_seed_results(per[:n], other[:n])
    st = statistics(per)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    res = {"runs": [[str(p), r] for p, r in runs], "seeds": len(per), "stats": st, "table": table(st)}
    (out / "phrc_merged.json").write_text(json.dumps(_jsonable(res), indent=1))
    plot_indicators(out, st)
    return st


def compare(out: Path, size: Size, key, tb=tbm.Testbed(), seeds: int | None = None, fitted0=None, plot=True) -> dict:
    """`seeds` repetitions of model fit + compare_seed (seed i uses fold_in(key, i); seed 0 may reuse the
    fitted models of `fitted0`), statistics over them, figures; a partial JSON after every seed."""
    n_seeds = size.seeds if seeds is None else seeds
    if n_seeds < 1:
        raise ValueError(f"seeds must be ≥ 1, got {n_seeds}")
    per_seed = []
    t0 = time.perf_counter()
    for i in range(n_seeds):
        ki = jax.random.fold_in(key, i)
        kf, kc = jax.random.split(ki)
        if not any(fam for fam, _, _ in variant_controllers(size, tb).values()):
            fitted = {}  # nothing learns: no model to fit
        else:
            fitted = fitted0 if (i == 0 and fitted0 is not None) else model_fit(out, size, kf, tb, plot=False)[1]
        r = compare_seed(size, kc, tb, fitted, keep_logs=(i == 0))
        per_seed.append(r)
        if i == 0:
            save_session_logs(out, r["session_logs"])
        print(f"phrc compare: seed {i + 1}/{n_seeds} done ({time.perf_counter() - t0:.0f} s)", flush=True)
        (out / "phrc_compare_partial.json").write_text(
            json.dumps(_jsonable({"seeds_done": i + 1, "per_seed": per_seed}))
        )
    res = {
        "seeds": n_seeds,
        "users": size.users,
        "motions": size.motions,
        "variants": list(size.variants),
        "stats": statistics(per_seed),
        "per_seed": per_seed,
        "wall_s": time.perf_counter() - t0,
        "agents": per_seed[0]["agents"],
        "session_logs": per_seed[0]["session_logs"],
    }
    if plot:
        plot_indicators(out, res["stats"])
        plot_session(out, res["session_logs"], tb)
    return res


SESSION_FIELDS = ("x_d", "stiffness", "zeta", "u")
TICK_FIELDS = ("x", "f_hand", "x_d")


def save_session_logs(out: Path, logs: dict):
    """The Fig. 10 session logs (seed 0, user 0) as `session_logs.npz`, so the figure can be redrawn
    without the run (`load_session_logs`)."""
    arrays = {f"{n}/{f}": np.asarray(getattr(log, f)) for n, log in logs.items() for f in SESSION_FIELDS}
    arrays.update({f"{n}/ticks.{f}": np.asarray(getattr(log.ticks, f)) for n, log in logs.items() for f in TICK_FIELDS})
    np.savez_compressed(out / "session_logs.npz", **arrays)


def load_session_logs(path: Path) -> dict:
    """name → a namespace with the fields of SESSION_FIELDS and ticks.TICK_FIELDS (what plot_session reads)."""
    from types import SimpleNamespace

    d = np.load(path)
    names = dict.fromkeys(k.split("/")[0] for k in d.files)
    return {
        n: SimpleNamespace(
            **{f: d[f"{n}/{f}"] for f in SESSION_FIELDS},
            ticks=SimpleNamespace(**{f: d[f"{n}/ticks.{f}"] for f in TICK_FIELDS}),
        )
        for n in names
    }


def table(stats_: dict) -> str:
    """The comparison as text: mean ± 95 % CI over seeds, the per-user win fraction against MBRLC and
    (Q-LMPVIC variants) the fraction of steps whose applied action lies in the Lyapunov box Ū of (87)."""
    lines = [
        f"{'scenario':10s} {'variant':20s} "
        + " ".join(f"{i:>22s}" for i in INDICATORS)
        + f" {'win|f| vs MBRLC':>16s} {'applied in Ū':>16s}"
    ]
    for scen, sc in stats_.items():
        for name, row in sc.items():
            cells = " ".join(f"{row[i]['mean']:12.4g} ± {row[i]['ci95']:<7.3g}" for i in INDICATORS)
            w = row["mean_abs_force"].get("win_frac_vs_mbrlc")
            wins = f"{w['mean']:8.2f} ± {w['ci95']:<5.2f}" if w else f"{'—':>16s}"
            c = row.get("applied_in_box_frac")
            cov = f"{c['mean']:8.3f} ± {c['ci95']:<5.3f}" if c else f"{'—':>16s}"
            lines.append(f"{scen:10s} {name:20s} {cells} {wins} {cov}")
    return "\n".join(lines)


LABELS = {  # physical measures of the simulated sessions; the paper's Figs. 8/11/14 are questionnaire ratings
    "mean_abs_force": "mean |f_h| [N] (effort)",
    "peak_abs_force": "peak |f_h| [N]",
    "rms_jerk": "RMS jerk [m/s³] (smoothness)",
    "oscillations": "extra velocity reversals (stability)",
    "setpoint_force_lag": "setpoint-force lag [s] (Fig. 10)",
}
INDICATOR_TITLE = (
    "physical measures, mean over seeds ± 95 % CI (the paper's Figs. 8 / 11 / 14 are questionnaire ratings)"
)


def _canvas(fig):
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    return fig


def plot_indicators(out: Path, stats_: dict):
    """Fig. 8/11-like, in physical units: one panel per indicator, bars per variant (mean over seeds,
    95 % CI whiskers), no payload (scenario i) and payload (scenario ii) side by side; the legend is
    one row below the panels, outside every axes. Returns the Figure."""
    from matplotlib.figure import Figure  # no pyplot: the caller's backend (a notebook's inline one) stays

    scens = list(stats_)
    names = list(stats_[scens[0]])
    fig = _canvas(Figure(figsize=(4 * len(INDICATORS), 4.6)))
    axs = fig.subplots(1, len(INDICATORS))
    w = 0.8 / len(names)
    for ax, ind in zip(axs, INDICATORS):
        for j, name in enumerate(names):
            m = [stats_[s][name][ind]["mean"] for s in scens]
            c = [stats_[s][name][ind]["ci95"] for s in scens]
            ax.bar(np.arange(len(scens)) + (j - (len(names) - 1) / 2) * w, m, w, yerr=c, capsize=3, label=name)
        ax.set_xticks(range(len(scens)), scens)
        ax.set_title(LABELS[ind], fontsize=9)
    handles, labels = axs[0].get_legend_handles_labels()
    fig.suptitle(INDICATOR_TITLE, fontsize=10)
    fig.tight_layout(rect=(0, 0.1, 1, 0.95))
    fig.legend(handles, labels, loc="lower center", ncol=len(names), fontsize=8, frameon=False)
    fig.savefig(out / "fig8_11_indicators.png", dpi=80)
    return fig


def plot_session(out: Path, logs: dict, tb=tbm.Testbed()):
    """Fig. 10-like: one user's session (seed 0, user 0, no payload), one row per variant (no overlay):
    the applied setpoint x_d (1 kHz) with the position x, the hand force, ζ and K on z. Returns the Figure."""
    from matplotlib.figure import Figure

    names = list(logs)
    fig = _canvas(Figure(figsize=(15, 1.8 * len(names) + 0.8)))
    axs = fig.subplots(len(names), 4, sharex=True, squeeze=False)
    for r, name in enumerate(names):
        log = logs[name]
        t = np.arange(len(log.ticks.x)) * tb.dt
        t_hl = np.arange(len(log.x_d)) * tb.hl_dt
        axs[r, 0].plot(t, log.ticks.x_d, "C0", lw=0.8, label="x_d")
        axs[r, 0].plot(t, log.ticks.x, "k:", lw=0.8, label="x")
        axs[r, 1].plot(t, log.ticks.f_hand, "C3", lw=0.6)
        axs[r, 2].step(t_hl, log.zeta, "C2", where="post", lw=1)
        axs[r, 3].step(t_hl, log.stiffness, "C4", where="post", lw=1)
        axs[r, 0].set_ylabel(name, fontsize=9)
    for c, title in enumerate(("x_d (—), x (⋯) [m]", "f_hand [N]", "ζ on z", "K on z [N/m]")):
        axs[0, c].set_title(title, fontsize=9)
        axs[-1, c].set_xlabel("t [s]")
    fig.suptitle("one session (seed 0, user 0, no payload), one row per variant, cf. Fig. 10", fontsize=10)
    fig.tight_layout()
    fig.savefig(out / "fig10_session.png", dpi=80)
    return fig


def plot_learning(out: Path, per_seed: list, training: dict | None):
    """Learning curves, one panel each: mean |f_h| per pre-training session (nominal user), per up-down
    motion of the population session without payload (online learning on; from `compare` alone), both
    mean ± sd over seeds per variant, and — when scenario iii ran — per training-from-scratch session
    per user. Returns the Figure."""
    from matplotlib.figure import Figure

    n_panels = 2 if training is None else 3
    fig = _canvas(Figure(figsize=(6 * n_panels, 4)))
    axs = fig.subplots(1, n_panels)
    for name in per_seed[0].get("pretrain_mean_abs_force", {}):
        h = np.array([r["pretrain_mean_abs_force"][name] for r in per_seed])
        axs[0].errorbar(np.arange(1, h.shape[1] + 1), h.mean(0), yerr=h.std(0), capsize=2, label=name)
    axs[0].set(xlabel="pre-training session (nominal user)", ylabel="mean |f_h| [N]", title="pre-training")
    scen = per_seed[0].get("scenarios", {}).get("no_payload", {})
    for name in scen:
        h = np.array([r["scenarios"]["no_payload"][name]["mean_abs_force_by_motion"] for r in per_seed])
        axs[1].errorbar(np.arange(1, h.shape[1] + 1), h.mean(0), yerr=h.std(0), capsize=2, label=name)
    axs[1].set(
        xlabel="up-down motion of the session",
        ylabel="population mean |f_h| [N]",
        title="within the population session (no payload)",
    )
    for ax in axs[:2]:
        if ax.has_data():
            ax.legend(fontsize=7)
    if training is not None:
        hist = np.array(training["mean_abs_force_per_session"])
        minutes = np.arange(1, hist.shape[0] + 1) * training["session_s"] / 60
        for i in range(hist.shape[1]):
            axs[2].plot(minutes, hist[:, i], marker=".", label=f"user {i}")
        if training.get("reference") is not None:
            axs[2].axhline(1.1 * training["reference"], color="k", ls="--", lw=0.8, label="1.1 × pre-trained")
        axs[2].legend(fontsize=7)
        axs[2].set(
            xlabel="simulated training time [min]",
            ylabel="session mean |f_h| [N]",
            title="Q-LMPVIC from scratch (scenario iii)",
        )
    fig.suptitle("learning curves, mean ± sd over seeds", fontsize=10)
    fig.tight_layout()
    fig.savefig(out / "learning_curves.png", dpi=80)
    return fig


def replot(out: Path, tb=tbm.Testbed()):
    """Redraw the comparison figures from a finished (or partial) run's files in `out`: the JSON
    (phrc_<experiment>.json, else phrc_compare_partial.json) and session_logs.npz."""
    out = Path(out)
    for name in ("phrc_compare.json", "phrc_all.json"):
        if (out / name).exists():
            res = json.loads((out / name).read_text())
            cmp, training = res["compare"], res.get("training")
            break
    else:
        part = json.loads((out / "phrc_compare_partial.json").read_text())
        cmp, training = {"per_seed": part["per_seed"], "stats": statistics(part["per_seed"])}, None
    plot_indicators(out, cmp["stats"])
    plot_learning(out, cmp["per_seed"], training)
    if (out / "session_logs.npz").exists():
        plot_session(out, load_session_logs(out / "session_logs.npz"), tb)
    return cmp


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
            row.append(
                metrics.session_metrics(li, tb.dt, tb.hl_dt, float(hm.session_duration(h, size.motions)), size.motions)[
                    "mean_abs_force"
                ]
            )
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
        return {k: _jsonable(v) for k, v in d.items() if k not in ("agents", "session_logs")}
    if isinstance(d, (list, tuple)):
        return [_jsonable(v) for v in d]
    if isinstance(d, (np.floating, np.integer)):
        return d.item()
    return d


EXPERIMENTS = ("fields", "model", "compare", "training", "all")


def run(
    experiment: str,
    out: Path,
    size: str = "small",
    seed: int = 0,
    seeds: int | None = None,
    variants: tuple | None = None,
) -> dict:
    """`variants` (names of variant_controllers) replaces the size's list."""
    if experiment not in EXPERIMENTS:
        raise ValueError(f"unknown phrc experiment {experiment!r}; known: {', '.join(EXPERIMENTS)}")
    if size not in SIZES:
        raise ValueError(f"unknown size {size!r}; known: {', '.join(SIZES)}")
    sz = SIZES[size]
    if variants is not None:
        sz = dataclasses.replace(sz, variants=tuple(variants))
        variant_controllers(sz, tbm.Testbed())  # unknown names fail here, before any work
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    key = jax.random.PRNGKey(seed)
    k = jax.random.split(key, 4)
    res = {
        "size": size,
        "size_params": dataclasses.asdict(sz),
        "seed": seed,
        "devices": [str(d) for d in jax.devices()],
        "dtype": str(jnp.zeros(()).dtype),
    }
    t0 = time.perf_counter()
    if experiment in ("fields", "all"):
        res["fields"] = sontag_fields(out)
    fitted = None
    if experiment in ("model", "all", "compare"):
        res["model"], fitted = model_fit(out, sz, k[1])
    if experiment in ("compare", "all"):
        res["compare"] = compare(out, sz, k[2], seeds=seeds, fitted0=fitted)
    if experiment in ("training", "all"):
        ref = res["compare"]["stats"]["no_payload"]["qlmpvic"]["mean_abs_force"]["mean"] if "compare" in res else None
        res["training"] = training_time(sz, k[3], reference=ref)
    if experiment in ("compare", "training", "all"):
        plot_learning(
            out,
            res["compare"]["per_seed"] if "compare" in res else [{"pretrain_mean_abs_force": {}}],
            res.get("training"),
        )
    res["wall_s"] = time.perf_counter() - t0
    if "compare" in res:
        res["table"] = table(res["compare"]["stats"])
    res = _jsonable(res)
    (out / f"phrc_{experiment}.json").write_text(json.dumps(res, indent=1))
    return res


def add_arguments(p: argparse.ArgumentParser):
    p.add_argument("experiment", choices=EXPERIMENTS)
    p.add_argument("--out", type=Path, default=Path("phrc_out"))
    p.add_argument("--size", default="small", choices=tuple(SIZES))
    p.add_argument("--seed", type=int, default=0, help="base key; repetition i uses fold_in(key, i)")
    p.add_argument(
        "--seeds", type=int, default=None, help="repetitions of the comparison (default: the size's, 5 at cpu/full)"
    )
    p.add_argument(
        "--variants",
        default=None,
        help="comma-separated variants to compare (default: the size's list; fixed@0.3: fixed with ζ = 0.3)",
    )


def main(args) -> int:
    variants = None if args.variants is None else tuple(v.strip() for v in args.variants.split(",") if v.strip())
    res = run(args.experiment, args.out, args.size, args.seed, args.seeds, variants)
    print(json.dumps({k: v for k, v in res.items() if k in ("size", "devices", "wall_s")}, indent=1))
    if "table" in res:
        print(res["table"])
    print(f"phrc_{args.experiment}.json and figures in {args.out}/")
    return 0
