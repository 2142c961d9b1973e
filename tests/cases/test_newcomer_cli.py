"""What a newcomer meets first: `jcbp --version`, `jcbp list` with every key `reproduce` takes, a
quiet first MJX use (no "Failed to import warp" lines), the `py.typed` marker."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

import jcbp
from jcbp import cases, cli
from jcbp.analysis import reproduce

REPO = Path(__file__).resolve().parents[2]


def test_version_names_jcbp_and_its_runtime(capsys):
    with pytest.raises(SystemExit) as done:
        cli.main(["--version"])
    assert done.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith(f"jcbp {jcbp.__version__} (jax ") and "mujoco " in out


def test_list_names_every_key_reproduce_takes(capsys):
    assert cli.main(["list"]) == 0
    rows = [ln.split("|")[1].strip() for ln in capsys.readouterr().out.splitlines()[2:]]
    assert rows == list(cases.KEYS) + list(reproduce.KEYS)


def test_the_first_mjx_use_prints_nothing():
    code = (
        "import jcbp, numpy as np; from jcbp import kin; "
        "scene = kin.Scene(kin.System((kin.load('iiwa7'),))); print(len(scene.pairs[1]))"
    )
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, (str(REPO), os.environ.get("PYTHONPATH")))))
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip().isdigit() and "warp" not in (run.stdout + run.stderr).lower(), run.stdout + run.stderr


def test_the_package_is_marked_typed():
    assert (Path(jcbp.__file__).parent / "py.typed").exists()
    assert '"jcbp" = ["py.typed"]' in (REPO / "pyproject.toml").read_text()
