"""`jcbp reproduce <key> --short` for every Sec. 4.4 key of `jcbp.analysis.reproduce.KEYS`: one CLI
run per key writes the figure and the JSON, and the JSON holds the claim of its study (the full
studies are checked in test_clik_studies.py and test_theorem1.py). A key added to KEYS without a
check here fails `test_every_reproduce_key_has_a_check`. Each --short run takes 1–40 s on 2 cores; theorem1
(~2 min, the certifier's compile) is marked slow."""

import json

import numpy as np
import pytest

from jcbp import cli
from jcbp.analysis import reproduce


def check_fig4_24(rep):
    assert set(rep["iterations"]) == {"euler", "rk4"}
    assert len(rep["iterations"]["euler"]) == len(rep["gamma_T"])
    assert rep["max_stable_gamma_T"]["rk4"] > rep["max_stable_gamma_T"]["euler"]


def check_tab4_7(rep):
    it = {k: np.asarray(v) for k, v in rep["iterations"].items()}
    th = rep["thesis"]
    assert set(it) == {"euler", "rk4"} and it["euler"].shape == it["rk4"].shape == (len(th["e_p0"]), rep["per_row"])
    np.testing.assert_allclose(rep["e_p0"], np.repeat(np.asarray(th["e_p0"])[:, None], rep["per_row"], 1), atol=1e-9)
    assert np.all(it["euler"] > 0) and np.all(it["rk4"] > 0)  # every start converges at γ = 1/T with both
    assert np.all(it["euler"][0] < it["rk4"][0])  # Euler faster at the smallest error, as in the thesis
    assert rep["gamma"] == pytest.approx(1 / rep["T"]) and f"at most {rep['steps']}" in rep["table"]
    big = max(rep["spread"], key=float)
    assert rep["spread"][big]["rk4_faster"] >= 1  # at a large q0 spread RK4 needs fewer iterations for some starts


def check_fig4_26(rep):
    ff, no_ff = rep["feedforward"], rep["no_feedforward"]
    e, r = np.asarray(ff["euler"]["max_e_p"]), np.asarray(ff["rk4"]["max_e_p"])
    assert len(e) == len(rep["T"]) and np.all(r < 0.1 * e)  # with feed-forward RK4 is far more accurate …
    ratio = np.asarray(no_ff["rk4"]["max_e_p"]) / np.asarray(no_ff["euler"]["max_e_p"])
    assert np.all((ratio > 0.5) & (ratio < 1.5))  # … without it about the same
    assert np.all(np.diff(e) > 0)  # the error grows with T
    assert not any(ff["euler"]["diverged"] + ff["rk4"]["diverged"])


def check_fig4_29(rep):
    g = rep["gamma_T"]
    for ff in ("feedforward", "no_feedforward"):
        assert not any(rep[ff]["rk4"]["unstable"])  # RK4 stays stable through the singularity at every γT …
        assert np.all(
            np.asarray(rep[ff]["rk4"]["max_dqd"]) <= np.asarray(rep[ff]["euler"]["max_dqd"]) * (1 + 1e-9)
        )  # … and smoother
    assert rep["no_feedforward"]["euler"]["unstable"][g.index(2.0)]  # Euler diverges at γ = 2/T
    assert rep["feedforward"]["rk4"]["min_abs_q4"] < 0.01  # the path goes through the stretched elbow


def check_fig4_30_to_32(rep):
    check_fig4_29(rep)  # the same Case-3 study, drawn as tracking errors / without feed-forward
    assert rep["feedforward"]["euler"]["max_e_p"][rep["gamma_T"].index(1.0)] < 0.01


def check_theorem1(rep):
    for name in ("sampled", "certified", "time_varying", "levels"):
        part, n = rep[name], rep[name]["counts"]
        assert n["grid"] == len(part["gamma_T"]) * len(part["e0"])
        assert n["admissible"] > 0 and n["admitted_but_diverged"] == 0 and n["admitted_above_envelope"] == 0  # sound
        assert np.shape(part["admissible"]) == np.shape(part["converged"]) == (len(part["gamma_T"]), len(part["e0"]))
        assert part["constants"]["status"] == "ok" and part["constants"]["sigma_star"] > 0
    s, c = rep["sampled"]["constants"], rep["certified"]["constants"]
    assert c["sigma_star"] <= s["sigma_star"] and c["delta"] >= s["delta"] and c["mu"] >= s["mu"]  # certified is worse
    assert rep["certified"]["counts"]["admissible"] <= rep["sampled"]["counts"]["admissible"]
    omega = rep["time_varying"]["constants"]["omega"]
    assert omega > 0 and omega == pytest.approx(rep["time_varying"]["reference"]["speed"])  # the moving goal's ω


def check_region_row(row, name=""):
    """One (integrator, γT) row of `attraction.study`: certified with ρ < 1, every certified grid
    point that was rolled out converged, and S inside the simulated set (also the notebook's check)."""
    assert row["certificate"]["certified"] and row["certificate"]["rho"] < 1, name
    assert row["certified_points_checked"] >= 1, name
    assert row["certified_points_converged"] == row["certified_points_checked"], name
    assert 0 < row["certified_area"] <= row["simulated_area"], name


def check_region(rep):
    assert rep["rows"] and "| integrator |" in rep["table"]
    for row in rep["rows"]:
        check_region_row(row)


CHECKS = {
    "fig4.24": check_fig4_24,
    "tab4.7": check_tab4_7,
    "fig4.26": check_fig4_26,
    "fig4.29": check_fig4_29,
    "fig4.30": check_fig4_30_to_32,
    "fig4.31": check_fig4_30_to_32,
    "fig4.32": check_fig4_30_to_32,
    "theorem1": check_theorem1,
    "region": check_region,
}


def test_every_reproduce_key_has_a_check():
    assert set(CHECKS) == set(reproduce.KEYS)


SLOW = (
    "theorem1",
    "region",
)  # ~2 min each (certifiers, rollouts); their claims also run in CI through convergence_bounds.ipynb


@pytest.mark.parametrize("key", [pytest.param(k, marks=pytest.mark.slow) if k in SLOW else k for k in reproduce.KEYS])
def test_reproduce_short_writes_json_and_figure(key, tmp_path):
    assert cli.main(["reproduce", key, "--out", str(tmp_path), "--short"]) == 0
    rep = json.loads((tmp_path / f"{key}.json").read_text())
    assert rep["key"] == key and rep["short"] is True
    png = tmp_path / f"{key.replace('.', '_')}.png"
    assert png.stat().st_size > 0 and rep["figure"] == str(png)
    CHECKS[key](rep)
