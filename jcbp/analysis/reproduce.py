"""`jcbp reproduce fig4.24 | tab4.7 | fig4.26 | fig4.29 | theorem1`: figures (PNG) and JSON of Sec. 4.4."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

TITLES = {
    "fig4.24": "Fig. 4.24: CLIK iterations to converge vs γT, Euler vs RK4 (iiwa7, constant pose)",
    "tab4.7": "Tab. 4.7: Euler vs RK4 iterations from 9 random initial configurations",
    "fig4.26": "Fig. 4.26: tracking error vs T with and without feed-forward, Euler vs RK4",
    "fig4.29": "Fig. 4.29: joint-velocity jumps through a singularity, Euler vs RK4",
    "theorem1": "Theorem 1: convergence constants and admissible (γ, ‖e₀‖) sets vs rollouts (4.4.2)",
}
KEYS = tuple(TITLES)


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
    from . import studies, theorem1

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
        r = studies.tab4_7(steps=150 if short else studies.MAX_ITER)
        fig, ax = plt.subplots(figsize=(6, 4))
        for integ in ("euler", "rk4"):
            ax.plot(r["e_p0"], r["iterations"][integ], "o-", label=integ)
        ax.set_xlabel("‖e_p0‖ [m]")
        ax.set_ylabel("iterations to ‖e‖ < tol")
        ax.legend()
    elif key == "fig4.26":
        r = studies.fig4_26(Ts=(0.005, 0.01, 0.02, 0.05) if short else studies.T_FIG426, duration=2.0 if short else studies.DURATION)
        fig, ax = plt.subplots(figsize=(6, 4))
        for ff in ("feedforward", "no_feedforward"):
            for integ in ("euler", "rk4"):
                ax.loglog(r["T"], r[ff][integ]["max_e_p"], "o-", label=f"{integ}, {ff}")
        ax.set_xlabel("T [s]")
        ax.set_ylabel("max ‖e_p‖ [m]")
        ax.legend(fontsize=7)
    elif key == "fig4.29":
        r = studies.fig4_29()
        fig, axs = plt.subplots(2, 2, figsize=(9, 6), sharex=True)
        for i, ff in enumerate(("feedforward", "no_feedforward")):
            for j, integ in enumerate(("euler", "rk4")):
                qd = r[ff][integ]["_qd"]
                for k, g in enumerate(r["gamma_T"]):
                    if not r[ff][integ]["unstable"][k]:
                        axs[i, j].plot(r[ff][integ]["_t"], np.linalg.norm(qd[k], axis=-1), label=f"γT = {g:g}")
                axs[i, j].set_title(f"{integ}, {ff}")
                axs[i, j].set_ylabel("‖q̇‖ [rad/s]")
        axs[0, 0].legend(fontsize=6)
    else:
        r = theorem1_pose_study(short=short)
        fig, ax = plt.subplots(figsize=(6, 4))
        G, E = np.meshgrid(r["gamma_T"], r["e0"], indexing="ij")
        ax.scatter(G[r["converged"]], E[r["converged"]], marker="o", facecolors="none", edgecolors="tab:blue", label="rollout converges")
        ax.scatter(G[~r["converged"]], E[~r["converged"]], marker="x", color="tab:red", label="rollout fails")
        ax.scatter(G[r["admissible"]], E[r["admissible"]], marker=".", color="k", label="Theorem 1 admits")
        ax.set_yscale("log")
        ax.set_xlabel("γT")
        ax.set_ylabel("‖e₀‖")
        ax.legend(fontsize=7)
        r = dict(constants=r["constants"].as_dict(), counts=r["counts"], gamma_T=r["gamma_T"], T=r["T"], e0=r["e0"],
                 admissible_469=r["admissible_469"], admissible_470=r["admissible_470"], converged=r["converged"],
                 gamma_max_469=r["gamma_max_469"])
    r = {k: v for k, v in r.items() if k != "e_norm"}
    fig.suptitle(f"jcbp reproduce {key}")
    fig.tight_layout()
    png = out / f"{stem}.png"
    fig.savefig(png, dpi=100)
    plt.close(fig)
    rep = dict(key=key, short=short, figure=str(png), **_jsonable(r))
    (out / f"{key}.json").write_text(json.dumps(rep, indent=1))
    return rep


def theorem1_pose_study(short=False):
    """Theorem 1 on the iiwa pose task (case 1's goal): region q* ± 0.1 rad, T = 0.01 s."""
    from . import studies, theorem1

    log = studies._clik("case1", "euler").run(studies.Q0_CASE1, 100.0, 0.01, steps=40)
    qs = np.asarray(log.q[-1])
    reg = theorem1.Region.around(qs, 0.1)
    d = np.random.default_rng(1).normal(size=7)
    b = theorem1.Bounds(studies.system(), studies.case1_task())
    return theorem1.study(studies._clik("case1", "euler"), b, reg, qs, d, np.geomspace(1e-5, 0.08, 8 if short else 16),
                          (0.05, 0.2, 0.5, 0.9, 1.5, 2.2) if short else np.linspace(0.05, 2.5, 12), 0.01, 120 if short else 300,
                          samples=4096 if short else 65536)
