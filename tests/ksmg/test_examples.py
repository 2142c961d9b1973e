"""The shipped examples run end to end through `jcbp run` (short process horizons) and meet their
constraints: equalities converge, inequalities and joint limits hold, every collision pair stays
apart — in the cluttered deburring cell the robot keeps a positive distance to the cube."""

import json
from pathlib import Path

import numpy as np
import pytest

from jcbp import cli

ROOT = Path(__file__).resolve().parents[2] / "examples"
EXAMPLES = {
    "following_a_line": ("following_a_line/scene.toml", "following_a_line/task.task"),
    "deburring": ("deburring/scene.toml", "deburring/task.task"),
    "deburring_cluttered": ("deburring_cluttered/scene.toml", "deburring/task.task"),
    "welding": ("welding/scene.toml", "welding/task.toml"),
}


def _run(name, out, animate=False):
    scene, taskfile = EXAMPLES[name]
    argv = ["run", str(ROOT / scene), str(ROOT / taskfile), "--short", "--out", str(out)]
    assert cli.main(argv + ([] if animate else ["--no-animation"])) == 0
    return json.loads((out / "summary.json").read_text())


@pytest.mark.parametrize("name", list(EXAMPLES))
def test_example_runs_end_to_end_and_meets_its_constraints(name, tmp_path, monkeypatch):
    if name == "deburring_cluttered":  # KSMG's retry: the first process is declared failed, the next
        from jcbp.ksmg import pipeline  # target that differs from it by > DIVERSE is tried

        real, calls = pipeline._process_ok, []
        monkeypatch.setattr(pipeline, "_process_ok", lambda ph: bool(calls.append(1) or len(calls) > 1) and real(ph))
    rep = _run(name, tmp_path, animate=name == "deburring_cluttered")
    phases = {ph["phase"]: ph for ph in rep["phases"]}
    assert set(phases) == {"approach", "process", "retreat"}
    if name == "welding":  # two tasks in sequence: the second starts where the first ends, no approach
        assert [(ph["task"], ph["phase"]) for ph in rep["phases"]] == [
            ("weld", "approach"),
            ("weld", "process"),
            ("weld2", "process"),
            ("retreat", "retreat"),
        ]
    proc = phases["process"]
    assert proc["e_eq_final"] < 1e-3
    assert proc.get("e_iq_violation_max_second_half", 0.0) < 1e-6
    for ph in rep["phases"]:
        assert ph["limit_violation"]["position"] == 0.0
        assert ph["limit_violation"]["velocity"] < 1e-6
        assert ph["min_distance_m"] > 0.0, ph
        assert all(d > 0.0 for d in ph["min_distance_to"].values()), ph
    assert proc["min_distance_m"] >= 0.01 - 1e-3  # d_safe, as top-priority inequality rows
    motion = np.load(tmp_path / "motion.npz")
    csv = (tmp_path / "motion.csv").read_text().splitlines()
    assert len(csv) == len(motion["t"]) + 1 and np.all(np.diff(motion["t"]) > 0)
    assert not np.isnan(motion["q"]).any()
    for f in rep["outputs"]:
        assert (tmp_path / f).stat().st_size > 0
    if name == "deburring_cluttered":
        assert phases["approach"]["process_failed_from"] == [0] and phases["approach"]["target_rank"] > 0
        assert "Cube" in proc["min_distance_to"]
        assert min(ph["min_distance_to"]["Cube"] for ph in rep["phases"]) > 0.0
        assert any(f.endswith(".gif") for f in rep["outputs"])


def test_run_exits_2_with_a_clear_message_when_no_target_exists(tmp_path, capsys):
    scene = tmp_path / "scene.toml"
    scene.write_text(
        '[run]\nstarts = 8\n\n[[robot]]\nmodel = "iiwa7"\n\n[[tool]]\nname = "Tool"\nrobot = "iiwa7"\n'
        'frame = "tcp"\nprimitives.Tip = { type = "point", pos = [0, 0, 0] }\n'
    )
    far = tmp_path / "far.task"
    far.write_text(
        "Context\nP := createPoint('P', [3.0, 0.0, 0.5])\nConstraints\nCoincident(P, Tool.Tip)\n"
        "Stop Condition\ntime >= 1\n"
    )
    assert cli.main(["run", str(scene), str(far), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "no valid approach target among 8 starts" in err
    bad = tmp_path / "bad.task"
    bad.write_text("Constraints\nCoincident(P, Tool.Tip)\n")
    assert cli.main(["run", str(scene), str(bad)]) == 2
    assert f"{bad}:2:12: unknown name 'P'" in capsys.readouterr().err
