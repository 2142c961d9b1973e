"""`jcbp reproduce fig4.24` writes its figure and the iterations per γ per integrator (short run)."""

import json

from jcbp import cli


def test_reproduce_fig4_24_writes_json_and_figure(tmp_path):
    assert cli.main(["reproduce", "fig4.24", "--out", str(tmp_path), "--short"]) == 0
    rep = json.loads((tmp_path / "fig4.24.json").read_text())
    assert set(rep["iterations"]) == {"euler", "rk4"}
    assert len(rep["iterations"]["euler"]) == len(rep["gamma_T"])
    assert rep["max_stable_gamma_T"]["rk4"] > rep["max_stable_gamma_T"]["euler"]
    assert (tmp_path / "fig4_24.png").stat().st_size > 0
