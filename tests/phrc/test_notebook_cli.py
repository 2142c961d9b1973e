"""The CLI subcommand and the notebook (executed at SIZE = "small", as CI runs it)."""

import json
import sys
from pathlib import Path

import pytest

from jcbp import cli

ROOT = Path(__file__).resolve().parents[2]


def test_cli_phrc_fields_writes_json_with_nonpositive_vdot(tmp_path):
    assert cli.main(["phrc", "fields", "--out", str(tmp_path)]) == 0
    res = json.loads((tmp_path / "phrc_fields.json").read_text())
    assert res["fields"]["max_Vdot"] <= 0.0  # (44) on the whole grid
    assert res["fields"]["h1_jump_at_xdot0"] > 0.0  # the discontinuity of Fig. 2 at ẋ = 0
    assert (tmp_path / "sontag_fields.png").exists() and res["devices"]


def test_cli_phrc_rejects_unknown_experiment():
    with pytest.raises(SystemExit):
        cli.main(["phrc", "nonsense"])


def test_notebook_executes_at_small_size(tmp_path):
    pytest.importorskip("nbclient")
    import nbformat

    sys.path.insert(0, str(ROOT / "docs"))
    from execute_notebooks import execute, shape

    path = ROOT / "notebooks" / "qlmpvic.ipynb"
    stored = nbformat.read(path, as_version=4)
    nb = execute(path, timeout=600, cwd=tmp_path)
    assert shape(stored) == shape(nb), "qlmpvic.ipynb: stored outputs are stale; run `make notebooks`"
    shown = sum(
        "image/png" in o.get("data", {}) for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
    )
    assert shown >= 3  # the Sontag fields, the model fit and one user's session (Fig. 10), displayed
    res = json.loads((tmp_path / "qlmpvic_out" / "notebook.json").read_text())
    cmp = res["compare"]
    assert cmp["seeds"] == 2 and len(cmp["per_seed"]) == 2
    for scen in ("no_payload", "payload"):
        for name in ("qlmpvic", "mbrlc", "fixed"):
            row = cmp["stats"][scen][name]["mean_abs_force"]
            assert row["mean"] > 0 and row["ci95"] >= 0 and len(row["per_seed"]) == 2
        assert 0.0 <= cmp["stats"][scen]["qlmpvic"]["mean_abs_force"]["win_frac_vs_mbrlc"]["mean"] <= 1.0
    # the notebook displays its figures (not only saves them): one image/png output per figure
    pngs = [
        o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []) if "image/png" in o.get("data", {})
    ]
    assert len(pngs) == 5, len(pngs)  # Sontag fields, model fit, indicators (Fig. 8/11), session (Fig. 10), learning
