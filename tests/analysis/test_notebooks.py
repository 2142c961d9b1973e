"""The notebooks run top to bottom at their small default sizes (FULL = False), and the numbers each
one closes with back what it shows.

Every notebook ends by printing one JSON line of its closing numbers; the checks below parse it and
test the notebook's claims (fast = basic, Opt = QP where unscaled, tuned cost below the start, …), so
a notebook that runs but shows something false fails. The notebooks are stored with their outputs
(the repository page and the documentation site show them); the test re-executes each one
(docs/execute_notebooks.py, as `make notebooks` does) and fails when the stored outputs are stale.
tests/phrc/test_notebook_cli.py does the same for qlmpvic.ipynb.
"""

import importlib.util
import json
import sys
from pathlib import Path

import nbformat
import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "docs"))
from execute_notebooks import execute, shape  # noqa: E402  (one way to run a notebook, shared with `make notebooks`)

from .test_cli import check_region_row  # noqa: E402  (the region rows are checked alike in both)

ROOT = REPO / "notebooks"
EXACT = 1e-9  # fast vs basic, batched vs single, Opt vs QP (4.46): rounding only (measured ≤ 1e-13)


def check_euler_vs_rk4(r):
    assert r["max_stable_gamma_T"]["rk4"] > r["max_stable_gamma_T"]["euler"]
    ff, no_ff = r["rk4_over_euler_max_e_p"]["feedforward"], r["rk4_over_euler_max_e_p"]["no_feedforward"]
    assert len(ff) == len(r["T"]) and max(ff) < 0.1  # Fig. 4.26: RK4's error far below Euler's with feed-forward …
    assert all(0.5 < x < 1.5 for x in no_ff)  # … and about the same without
    eu, rk = r["tab4_7"]["iterations"]["euler"], r["tab4_7"]["iterations"]["rk4"]
    assert all(12 <= e < k <= 40 for e, k in zip(eu[0], rk[0]))  # Tab. 4.7's first row (thesis 19 / 25): Euler fewer
    sig = sorted(r["spread"], key=float)
    assert (
        r["spread"][sig[0]]["rk4_faster"] == 0 and r["spread"][sig[-1]]["rk4_faster"] >= 1
    )  # RK4 faster only at large spread
    for ff in ("feedforward", "no_feedforward"):  # Fig. 4.29-4.32: RK4 stable and smoother through the singularity
        c = r["case3"][ff]
        assert not any(c["rk4"]["unstable"]) and all(
            a <= b * (1 + 1e-9) for a, b in zip(c["rk4"]["max_dqd"], c["euler"]["max_dqd"])
        )
    assert r["case3"]["no_feedforward"]["euler"]["unstable"][r["case3_gamma_T"].index(2.0)]


def check_convergence_bounds(r):
    for part, n in r["counts"].items():
        assert n["admissible"] > 0 and n["admitted_but_diverged"] == 0, part  # admits points, and only converging ones
        assert n["converged"] >= n["admissible"], part
        assert r["max_envelope_excess"][part] <= 1e-12, part  # every admitted run stays under (4.72)
    s, c = r["constants"]["sampled"], r["constants"]["certified"]
    assert (
        0 < c["sigma_star"] <= s["sigma_star"]
        and c["delta"] >= s["delta"]
        and c["mu"] >= s["mu"]
        and c["nu"] >= s["nu"]
    )
    assert r["counts"]["certified"]["admissible"] <= r["counts"]["sampled"]["admissible"]
    assert r["constants"]["time_varying"]["omega"] > 0 and r["constants"]["sampled"]["omega"] == 0
    for name, row in r["region"].items():  # issue 33 item 2: the region-of-attraction certificate
        check_region_row(row, name)
        assert 0 < row["half_width"] < row["certificate"]["box_hi"][0] - row["certificate"]["box_lo"][0], name


def check_esns_tour(r):
    small = r["small"]
    for m in ("basic", "fast", "opt"):
        assert small["scaled"][m]["status"] == ["scaled"] and small["scaled"][m]["scales"][0] == pytest.approx(
            0.625, abs=1e-9
        )
        assert small["scaled"][m]["saturated"] == [[0]]
        assert small["task_dropped"][m]["status"] == ["task dropped, inequalities kept"] and small["task_dropped"][m][
            "scales"
        ] == [0.0]
        assert small["infeasible"][m]["status"] == ["ok", "infeasible (dropped)", "ok"]
    assert r["max_abs_u_fast_minus_basic"] <= EXACT and r["statuses_equal"]
    assert r["max_abs_batched_minus_single"] <= EXACT and r["max_abs_rollout_minus_batch"] <= EXACT
    assert r["opt_vs_qp_unscaled"]["states"] >= 10 and r["opt_vs_qp_unscaled"]["max_abs_du"] <= 1e-8
    assert r["max_cost_opt_minus_basic"] <= 1e-12  # Opt never costs more than basic
    assert r["scaled_cycles"] > 0 and r["min_scale"] < 1  # the example does scale …
    assert (
        r["opt_vs_bigM_qp_scaled"]["states"] > 0 and r["opt_vs_bigM_qp_scaled"]["max_abs_ds"] <= 1e-6
    )  # … like the big-M QP
    assert r["rows_saturated"]  # and saturates rows
    assert (
        r["max_velocity_ratio"] <= 1 + 1e-9
        and r["max_abs_elbow_vy"] <= 0.35 + 1e-9
        and r["max_position_beyond_limits"] == 0
    )


def check_gain_tuning(r):
    assert r["grid_cost_finite"] and r["grid_shape"] == [7, 5]
    assert r["tuned"]["cost"] < 0.8 * r["start_cost"]  # Adam through the solver improves a poor start clearly
    assert r["refined"]["cost"] <= r["grid_best"]["cost"]
    assert r["tuned"]["cost"] < 1.1 * r["grid_best"]["cost"]  # and gets near the grid's best
    assert r["gradient_agrees_fraction"] >= 0.5  # forward mode = central differences away from switches
    # the one-level example: du0/dd̄ and ds/dd̄ on each side of its two switches
    assert r["kink"]["du0_dub"] == pytest.approx({"0.3": 1.0, "0.45": 1.0, "0.7": 0.0}, abs=1e-9)
    assert r["kink"]["ds_dub"] == pytest.approx({"0.3": 1.0, "0.45": 0.0, "0.7": 0.0}, abs=1e-9)
    assert r["min_limit_margin_at_max_K1"] < 0  # K₁T = 2: the discrete-time bound overshoots the limit


def check_approach_search(r):
    assert 0 < r["valid_fraction"] <= r["converged_fraction"] <= 1
    assert r["roberts"]["valid_fraction"] > 0
    assert r["distinct_targets"] >= 2
    assert r["max_abs_tip_error"] < r["tol"] and r["min_angle_margin"] > -r["tol"] and r["targets_within_limits"]
    assert r["max_error_converged"] < r["tol"]
    assert r["min_error_not_converged"] is None or r["min_error_not_converged"] >= r["tol"]
    assert r["max_iterations"] <= r["iters"]
    if importlib.util.find_spec("ompl") is not None:  # the plan extra (part of the test extra)
        assert r["path"]["planned"] and r["path"]["min_distance"] > 0 and r["path"]["duration_s"] > 0


CHECKS = {
    "euler_vs_rk4.ipynb": check_euler_vs_rk4,
    "convergence_bounds.ipynb": check_convergence_bounds,
    "esns_tour.ipynb": check_esns_tour,
    "gain_tuning.ipynb": check_gain_tuning,
    "approach_search.ipynb": check_approach_search,
}
NOTEBOOKS = tuple(CHECKS)
# the inline PNG figures each notebook must show (at least the one its first cell promises)
FIGURES = {**dict.fromkeys(NOTEBOOKS, 1), "euler_vs_rk4.ipynb": 5, "convergence_bounds.ipynb": 5}


def images(nb) -> int:
    """The image/png outputs of an executed notebook (what a reader sees displayed)."""
    return sum(
        "image/png" in o.get("data", {}) for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
    )


def closing_numbers(nb) -> dict:
    """The JSON line the last code cell prints last."""
    last = [c for c in nb.cells if c.cell_type == "code"][-1]
    text = "".join(
        o.get("text", "")
        for o in last.get("outputs", [])
        if o.get("output_type") == "stream" and o.get("name") == "stdout"
    )
    lines = [ln for ln in text.splitlines() if ln.startswith("{")]
    assert lines, f"the last cell printed no JSON line: {text[-500:]!r}"
    return json.loads(lines[-1])


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_notebook_executes_and_its_closing_numbers_hold(name):
    stored = nbformat.read(ROOT / name, as_version=4)
    nb = execute(ROOT / name, timeout=600)
    # the stored outputs (what the repository page and the documentation site show) are current:
    # every cell shows what a fresh run shows, and the stored closing line parses to the same keys
    assert shape(stored) == shape(nb), f"{name}: stored outputs are stale; run `make notebooks`"
    assert closing_numbers(stored).keys() == closing_numbers(nb).keys()
    outs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not any(o.get("output_type") == "error" for o in outs)
    assert images(nb) >= FIGURES[name], f"{name} displays {images(nb)} figures, promises {FIGURES[name]}"
    res = closing_numbers(nb)
    assert res["notebook"] == Path(name).stem and res["full"] is False
    # every multi-line panel of the closing figure names its lines in a legend (plot.unlabelled_panels)
    if name in ("esns_tour.ipynb", "approach_search.ipynb"):
        assert res["unlabelled_panels"] == [], res["unlabelled_panels"]
        assert res["legends_over_data"] == [], res["legends_over_data"]  # plot.legends_over_data
    CHECKS[name](res)
