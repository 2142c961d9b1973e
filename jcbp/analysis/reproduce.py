"""`jcbp reproduce fig4.24 | tab4.7 | fig4.26 | fig4.29 … fig4.32 | theorem1 | region`: figures (PNG) and JSON of Sec. 4.4.

The CLIK studies use the thesis's law (4.58) with the geometric Jacobian (`Clik` law "geometric");
Theorem 1 is stated for (4.62) and runs the J_c law ("task")."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

TITLES = {
    "fig4.24": "Fig. 4.24: CLIK iterations to converge vs γT, Euler vs RK4 (iiwa7, constant pose)",
    "tab4.7": "Tab. 4.7: Euler vs RK4 iterations, 5 starts matched to each row's initial errors",
    "fig4.26": "Fig. 4.26: tracking error vs T with and without feed-forward, Euler vs RK4",
    "fig4.29": "Fig. 4.29: case 3 with feed-forward, joint velocities, Euler vs RK4",
    "fig4.30": "Fig. 4.30: case 3 with feed-forward, tracking error, Euler vs RK4",
    "fig4.31": "Fig. 4.31: case 3 without feed-forward, joint velocities, Euler vs RK4",
    "fig4.32": "Fig. 4.32: case 3 without feed-forward, tracking error, Euler vs RK4",
    "theorem1": "Theorem 1: certified convergence constants and admissible (γ, ‖e₀‖) sets vs rollouts (4.4.2)",
    "region": "Region of attraction: certified invariant set vs Theorem 1 vs simulated, (q2, q4) slice (issue 33)",
}
KEYS = tuple(TITLES)
CASE3 = {
    "fig4.29": ("feedforward", "qd"),
    "fig4.30": ("feedforward", "e"),
    "fig4.31": ("no_feedforward", "qd"),
    "fig4.32": ("no_feedforward", "e"),
}  # Case 3: (feedforward?, joint velocity | tracking error)


def _jsonable(d):
    if isinstance(d, dict):
        return {k: _jsonable(v) for k, v in d.items() if not str(k).startswith("_")}
    if isinstance(d, (list, tuple)):
        return [_jsonable(v) for v in d]
    if isinstance(d, np.ndarray):
        return d.tolist()
    if isinstance(d, (np.floating, np.integer, np.bool_)):
        return d.item()
    return d


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def run(key: str, out: Path, short: bool = False) -> dict:
    from . import studies

    if key not in KEYS:
        raise KeyError(f"unknown analysis key {key!r}; known: {list(KEYS)}")
    out.mkdir(parents=True, exist_ok=True)
    plt = _plt()
    stem = key.replace(".", "_")
    if key == "fig4.24":
        r = studies.fig4_24(steps=150 if short else studies.MAX_ITER)
        fig, axs = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
        for ax, integ in zip(axs, ("euler", "rk4")):
            for k, g in enumerate(r["gamma_T"]):
                ax.semilogy(np.maximum(r["e_norm"][integ][k], 1e-17), label=f"γT = {g:g}")
            ax.set_title(integ)
            ax.set_ylabel("‖e‖")
        axs[1].set_xlabel("iteration")
        axs[0].legend(fontsize=6, ncol=3)
    elif key == "tab4.7":
        rows = studies.TAB4_7_ROWS[::4] if short else studies.TAB4_7_ROWS
        r = studies.tab4_7(per_row=2 if short else 5, steps=150 if short else studies.MAX_ITER, rows=rows)
        r["table"] = tab4_7_table(r)
        r["spread"] = studies.tab4_7_spread(
            spreads=(0.2, 1.4) if short else studies.SPREADS,
            n=9 if short else 32,
            steps=150 if short else studies.MAX_ITER,
        )["spread"]
        fig, axs = plt.subplots(1, 2, figsize=(10, 4))
        th = r["thesis"]
        for integ, col in (("euler", "tab:blue"), ("rk4", "tab:orange")):
            ep, it = np.asarray(r["e_p0"]), np.asarray(r["iterations"][integ], float)
            axs[0].scatter(ep.ravel(), np.where(it < 0, np.nan, it).ravel(), s=14, color=col, label=f"{integ} (ours)")
            axs[0].plot(th["e_p0"], th[integ], "--", marker="s", color=col, mfc="none", label=f"{integ} (thesis)")
        axs[0].set_xlabel("‖e_p0‖ [m]")
        axs[0].set_ylabel(f"iterations to ‖e‖ < {r['tol']:g} (cap {r['steps']})")
        axs[0].set_title(
            f"Tab. 4.7: {r['per_row']} starts per row matched to its errors (seed {r['seed']})", fontsize=9
        )
        axs[0].legend(fontsize=7)
        sig = sorted(r["spread"])
        for name in ("rk4_faster", "tie", "euler_never", "rk4_never"):
            axs[1].plot(sig, [r["spread"][s][name] for s in sig], "o-", label=name)
        axs[1].set_xscale("log")
        axs[1].set_xlabel("q0 spread σ [rad]")
        axs[1].set_ylabel(f"starts of {len(r['spread'][sig[0]]['euler'])}")
        axs[1].legend(fontsize=7)
    elif key == "fig4.26":
        r = studies.fig4_26(
            Ts=(0.005, 0.01, 0.02, 0.05) if short else studies.T_FIG426, duration=2.0 if short else studies.DURATION
        )
        fig, ax = plt.subplots(figsize=(6, 4))
        for ff in ("feedforward", "no_feedforward"):
            for integ in ("euler", "rk4"):
                ax.loglog(r["T"], r[ff][integ]["max_e_p"], "o-", label=f"{integ}, {ff}")
        ax.set_xlabel("T [s]")
        ax.set_ylabel("max ‖e_p‖ [m]")
        ax.legend(fontsize=7)
    elif key in CASE3:
        r = studies.fig4_29()
        ff, what = CASE3[key]
        fig, axs = plt.subplots(
            1 if what == "qd" else 2, 2, figsize=(10, 4 if what == "qd" else 6), sharex=True, squeeze=False
        )
        for j, integ in enumerate(("euler", "rk4")):
            d = r[ff][integ]
            for k, g in enumerate(r["gamma_T"]):
                lab = f"γT = {g:g}" + (" (unstable)" if d["unstable"][k] else "")
                if what == "qd":
                    if not d["unstable"][k]:
                        axs[0, j].plot(d["_t"], np.linalg.norm(d["_qd"][k], axis=-1), label=lab)
                    axs[0, j].set_ylabel("‖q̇‖ [rad/s]")
                else:
                    if not d["unstable"][k]:
                        axs[0, j].semilogy(d["_t"], np.maximum(d["_e_p"][k], 1e-12), label=lab)
                        axs[1, j].semilogy(d["_t"], np.maximum(d["_e_o"][k], 1e-12), label=lab)
                    axs[0, j].set_ylabel("‖e_p‖ [m]")
                    axs[1, j].set_ylabel("‖e_o‖ [-] (sin of half the angle)")
            axs[0, j].set_title(f"{integ}, {ff.replace('_', ' ')}")
            axs[-1, j].set_xlabel("t [s]")
        axs[0, 0].legend(fontsize=6)
    elif key == "region":
        from . import attraction

        small = dict(gamma_T=(0.1, 0.9), max_cells=200, cert_points=81, sim_points=9, steps=300)
        r = attraction.study(**(small if short else dict(theorem1_cells=256)), progress=not short)
        r["table"] = attraction.table(r)
        fig, axs = plt.subplots(1, 2, figsize=(12, 5))
        qs, (i, j), R = r["q_star"], r["slice"], r["radius"]
        c0, c1 = np.meshgrid(*(np.asarray(a) - qs[k] for a, k in zip(r["_axes"]["cert"], (i, j))), indexing="ij")
        f0, f1 = np.meshgrid(*(np.asarray(a) - qs[k] for a, k in zip(r["_axes"]["fine"], (i, j))), indexing="ij")
        for row in r["rows"]:
            ins = row["_inside"].reshape(f0.shape)
            lab = f"certified: {row['integrator']}, γT = {row['gamma_T']:g}"
            axs[0].plot(f0[ins], f1[ins], "o", ms=3, mfc="none", label=lab)
            adm = row["_theorem1"].reshape(c0.shape)
            axs[1].plot(c0[adm], c1[adm], ".", ms=2, label=f"Theorem 1 admits: γT = {row['gamma_T']:g}")
        titles = ("certified invariant set S (grid points)", "Theorem 1 (J_c law, Euler, T = 5 ms)")
        for ax, w, title in zip(axs, (f0.max(), R), titles):
            ax.set_xlim(-w, w)
            ax.set_ylim(-w, w)
            ax.set_xlabel(f"q{i + 1} − q*{i + 1} [rad]")
            ax.set_ylabel(f"q{j + 1} − q*{j + 1} [rad]")
            ax.set_title(title, fontsize=9)
            ax.legend(fontsize=6)
    else:
        res = studies.theorem1_study(short=short)
        fig, axs = plt.subplots(1, 3, figsize=(15, 4.5))
        panels = (
            ("constant", res["constant"]["sampled"], "e0", "‖e₀‖", "constant goal: sampled vs certified constants"),
            ("time_varying", res["time_varying"], "e0", "‖e₀‖", "moving goal (ω > 0), certified"),
            ("levels", res["levels"], "s0", "s₀ = ‖e_p,0‖ + ‖e_o,0‖", "two levels (position > orientation), certified"),
        )
        for ax, (name, r, ekey, elabel, title) in zip(axs, panels):
            boundary_plot(ax, r, ekey, res if name == "constant" else None)
            ax.set_title(title, fontsize=9)
            ax.set_ylabel(elabel + " (stacked: m and quaternion error)")
        axs[0].legend(fontsize=6, loc="lower left")
        r = theorem1_json(res)
    r = {k: v for k, v in r.items() if k != "e_norm"}
    fig.suptitle(f"jcbp reproduce {key}")
    fig.tight_layout()
    png = out / f"{stem}.png"
    fig.savefig(png, dpi=100)
    plt.close(fig)
    rep = dict(key=key, short=short, figure=str(png), **_jsonable(r))
    (out / f"{key}.json").write_text(json.dumps(rep, indent=1))
    return rep


def tab4_7_table(r) -> str:
    """The rows of `studies.tab4_7` beside the thesis's, as Markdown (a count −1 is printed as
    "> cap": no convergence within the iteration cap)."""
    cap = r["steps"]
    fmt = lambda xs: ", ".join(f"> {cap}" if x < 0 else str(x) for x in xs)  # noqa: E731
    th = r["thesis"]
    lines = [
        f"Tab. 4.7 (γ = 1/T, T = {r['T']:g} s): converged at the first k with ‖e_k‖₂ < {r['tol']:g}, at most {cap}"
        f" iterations; {r['per_row']} starts per row matched to its (‖e_p0‖, ‖e_o0‖) (seed {r['seed']})",
        "| ‖e_p0‖ [m] | ‖e_o0‖ | thesis Euler | thesis RK4 | Euler (ours) | RK4 (ours) | RK4 faster |",
        "|---|---|---|---|---|---|---|",
    ]
    for i in range(len(th["e_p0"])):
        lines.append(
            f"| {th['e_p0'][i]:.3f} | {th['e_o0'][i]:.3f} | {th['euler'][i]} | {th['rk4'][i]} | "
            f"{fmt(r['iterations']['euler'][i])} | {fmt(r['iterations']['rk4'][i])} | {r['rk4_faster'][i]} of {r['per_row']} |"
        )
    return "\n".join(lines)


def boundary_plot(ax, r, ekey, constant=None):
    """Rollouts over the (γT, ‖e₀‖) grid (converged o, failed x) with the admissible set's boundary
    curves (4.69) ∪ (4.70); for the constant case both the sampled and the certified sets."""
    from . import theorem1

    e0 = np.asarray(r[ekey])
    G, E = np.meshgrid(r["gamma_T"], e0, indexing="ij")
    conv = np.asarray(r["converged"])
    ax.scatter(G[conv], E[conv], marker="o", facecolors="none", edgecolors="tab:blue", label="rollout converges")
    ax.scatter(G[~conv], E[~conv], marker="x", color="tab:red", label="rollout fails")
    gg = np.linspace(1e-3, max(r["gamma_T"]), 400)
    eg = np.geomspace(e0.min() / 10, e0.max() * 10, 600)
    sets = [("certified" if constant is None else "sampled", r["constants"])]
    if constant is not None:
        sets.append(("certified", constant["constant"]["certified"]["constants"]))
    for (label, c), col in zip(sets, ("k", "tab:green")):
        lo, hi = theorem1.boundary(gg / r["T"], r["T"], c, eg)
        ax.fill_between(gg, lo, hi, color=col, alpha=0.15, label=f"admitted ({label} constants)")
        ax.plot(gg, hi, color=col, lw=1)
    ax.set_yscale("log")
    ax.set_xlabel("γT")


def theorem1_json(res):
    """The JSON part of `studies.theorem1_study`: constants, counts, grids and masks."""

    def part(r, ekey="e0"):
        return dict(
            constants=r["constants"].as_dict(),
            counts=r["counts"],
            gamma_T=r["gamma_T"],
            T=r["T"],
            e0=r[ekey],
            admissible=r["admissible"],
            converged=r["converged"],
            stays_in_Q=r["stays_in_Q"],
        )

    out = {name: part(res["constant"][name]) for name in ("sampled", "certified")}
    out["certificate"] = res["certificate"].as_dict()
    out["time_varying"] = dict(part(res["time_varying"]), reference=res["time_varying"]["reference"])
    out["levels"] = dict(part(res["levels"], "s0"), stacked=res["levels"]["stacked"].as_dict())
    return out
