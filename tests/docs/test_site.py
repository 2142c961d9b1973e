"""The documentation site builds with no warning (what `make docs` runs), its API pages cover every
public name of the eight layers, and a notebook page shows the notebook's figures."""

import importlib
import re
import subprocess
import sys
import types
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
LAYERS = ("kin", "task", "esns", "sim", "search", "analysis", "ksmg", "phrc")


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    pytest.importorskip("sphinx")
    out = tmp_path_factory.mktemp("html")
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "sphinx",
            "-W",
            "--keep-going",
            "-q",
            "-b",
            "html",
            "-d",
            str(out / ".doctrees"),
            "docs",
            str(out),
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert r.returncode == 0, r.stderr[-5000:]
    assert "WARNING" not in r.stderr and "ERROR" not in r.stderr, r.stderr[-5000:]
    return out


@pytest.mark.parametrize("layer", LAYERS)
def test_api_page_covers_every_public_name(site, layer):
    html = (site / "api" / f"{layer}.html").read_text()
    mod = importlib.import_module(f"jcbp.{layer}")
    missing = []
    for name in mod.__all__:
        obj = getattr(mod, name)
        if isinstance(obj, types.ModuleType):
            # a submodule: its own section, or named as the implementation of the layer's names
            if f'id="module-jcbp.{layer}.{name}"' not in html and f"jcbp.{layer}.{name}</span>" not in html:
                missing.append(name)
        elif f'id="jcbp.{layer}.{name}"' not in html:
            missing.append(name)
    assert not missing, f"jcbp.{layer}: not on its API page: {missing}"


def test_a_notebook_page_shows_its_figures(site):
    html = (site / "_notebooks" / "euler_vs_rk4.html").read_text()
    imgs = re.findall(r'<img[^>]+src="([^"]+\.png)"', html)
    assert len(imgs) >= 5, imgs  # the five figures the notebook promises (tests/analysis/test_notebooks.py)
    for src in imgs:
        assert (site / "_notebooks" / src).resolve().is_file(), src


def test_every_guide_page_is_reachable_from_the_index(site):
    index = (site / "index.html").read_text()
    for page in sorted((REPO / "docs").glob("guide/*.md")):
        assert f'href="guide/{page.stem}.html"' in index, page.name
