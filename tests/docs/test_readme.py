"""Every Python block of the README and of the documentation pages (docs/) is a file under
examples/docs/ (its first line names it), and
every such file runs, as a user would run it: its own process, from the repository root, with the
README's settings (mink's tests/test_docs.py does the same for its docs). Shell blocks (make, jcbp
run/view, jupyter) are commands the other tests cover; the task-file block compiles to the shipped task."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
DOCS = REPO / "examples" / "docs"
FENCE = re.compile(r"^```(\w*)\n(.*?)^```", re.S | re.M)


PAGES = [REPO / "README.md", *sorted((REPO / "docs").rglob("*.md"))]  # the README and the site's pages


def blocks(kind, pages=PAGES):
    return [
        body
        for page in pages
        if "_build" not in page.parts and "api" not in page.relative_to(REPO).parts[:2]
        for lang, body in FENCE.findall(page.read_text())
        if lang == kind
    ]


def test_the_readme_is_an_entry_point():
    text = (REPO / "README.md").read_text()
    assert len(text.splitlines()) <= 150
    for cmd in ("make demo", "make test", "source .venv/bin/activate", "make install-test", "make docs"):
        assert cmd in text, cmd
    assert len(blocks("python", [REPO / "README.md"])) >= 2  # its examples are tested files
    for link in FENCE.sub("", text).split("](")[1:]:  # every relative link points at a file of the repository
        target = link.split(")")[0].split("#")[0]
        if target and "://" not in target:
            assert (REPO / target).exists(), target


def test_every_python_block_of_the_readme_is_a_docs_example_and_back():
    named = {}
    for body in blocks("python"):
        first = body.splitlines()[0]
        m = re.fullmatch(r"# (examples/docs/\w+\.py)", first)
        assert m, f"a README or docs Python block does not start with '# examples/docs/<name>.py': {first!r}"
        assert (REPO / m.group(1)).read_text() == body, f"{m.group(1)} differs from its README block"
        named[m.group(1)] = body
    files = {f"examples/docs/{p.name}" for p in DOCS.glob("*.py")}
    assert files == set(named), f"docs files without a README or docs block: {sorted(files - set(named))}"


def test_the_task_file_block_compiles_to_the_shipped_deburring_task(tmp_path):
    """The README's (condensed) task file gives the constraints of examples/deburring/task.task."""
    import jax.numpy as jnp
    import numpy as np

    from jcbp import task
    from jcbp.ksmg import load_tasks
    from jcbp.ksmg.scenefile import load_scene

    (text,) = [b for b in blocks("") if b.startswith("Context\n")]
    (tmp_path / "readme.task").write_text(text)
    loaded = load_scene(REPO / "examples" / "deburring" / "scene.toml")
    e = []
    for path in (tmp_path / "readme.task", REPO / "examples" / "deburring" / "task.task"):
        (tk,) = load_tasks(path, loaded.names, start_poses=loaded.start_poses)
        cons = [c for lvl in tk.levels for c in lvl]
        e.append([np.asarray(task.evaluate(loaded.system, cons, jnp.asarray(loaded.q_start), t)) for t in (0.0, 1.0)])
    np.testing.assert_allclose(np.concatenate(e[0]), np.concatenate(e[1]), atol=1e-12)


SLOW = {"closed_loop", "scene_search", "ik"}  # ~25 s of CPU each (ik: minutes); covered by tests/sim and tests/search


@pytest.mark.parametrize(
    "name",
    [pytest.param(p.stem, marks=pytest.mark.slow) if p.stem in SLOW else p.stem for p in sorted(DOCS.glob("*.py"))],
)
def test_docs_example_runs(name):
    env = dict(
        os.environ,
        PYTHONPATH=os.pathsep.join(filter(None, (str(REPO), os.environ.get("PYTHONPATH")))),
        MPLBACKEND="Agg",
    )
    run = subprocess.run(
        [sys.executable, str(DOCS / f"{name}.py")], cwd=REPO, env=env, capture_output=True, text=True, timeout=900
    )
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    assert "warp" not in (run.stdout + run.stderr).lower()  # quiet imports
