"""Execute the notebooks in place at their small sizes (FULL = False), as the tests do, so that the
stored outputs (what the repository page and the documentation site show) are current:

    .venv/bin/python docs/execute_notebooks.py [NAME.ipynb ...]     (make notebooks)

tests/analysis/test_notebooks.py and tests/phrc/test_notebook_cli.py re-execute each notebook and
fail when its stored outputs differ from a fresh run's (figures per cell, the closing numbers).
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

import nbformat
from nbclient import NotebookClient

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = ROOT / "notebooks"


def execute(path: Path, timeout: int = 900, cwd: Path | None = None):
    """The notebook at `path` executed as the tests execute it (this checkout's jcbp on the path,
    LLVM's backend optimisation off: compile time dominates at these sizes), its stored outputs
    dropped first; the kernel runs in `cwd` (default: the notebook's folder). Returns the notebook."""
    env = {
        "PYTHONPATH": os.pathsep.join(filter(None, (str(ROOT), os.environ.get("PYTHONPATH")))),
        "XLA_FLAGS": (os.environ.get("XLA_FLAGS", "") + " --xla_backend_optimization_level=0").strip(),
        "MPLBACKEND": "Agg",  # as under the tests (conftest): the notebooks display their figures themselves
    }
    old = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    try:
        nb = nbformat.read(path, as_version=4)
        for c in nb.cells:
            if c.cell_type == "code":
                c.outputs, c.execution_count = [], None
        NotebookClient(
            nb, timeout=timeout, kernel_name="python3", resources={"metadata": {"path": str(cwd or path.parent)}}
        ).execute()
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    return nb


def shape(nb) -> list[tuple]:
    """What a reader sees of each code cell, as kinds: per cell, its outputs' types (stream name,
    or the MIME types shown) in order. Two runs of a current notebook have the same shape (the
    numbers and pixels may differ in their last digits; the tests check the numbers)."""
    out = []
    for c in nb.cells:
        if c.cell_type != "code":
            continue
        kinds = []
        for o in c.get("outputs", []):
            if o.get("output_type") == "stream":
                kinds.append(("stream", o.get("name")))
            elif o.get("output_type") == "error":
                kinds.append(("error", o.get("ename")))
            else:
                kinds.append(
                    (o.get("output_type"), tuple(sorted(k for k in o.get("data", {}) if k.startswith("image/"))))
                )
        out.append(tuple(_merge_streams(kinds)))
    return out


def _merge_streams(kinds):
    merged = []
    for k in kinds:
        if not (merged and k[0] == "stream" and merged[-1] == k):
            merged.append(k)
    return merged


def main(names):
    paths = (
        [NOTEBOOKS / n for n in names]
        if names
        else sorted(p for p in NOTEBOOKS.glob("*.ipynb") if not p.stem.endswith("_run"))
    )
    for p in paths:
        t0 = time.perf_counter()
        with tempfile.TemporaryDirectory() as tmp:  # what a notebook writes (qlmpvic_out/) stays out of the tree
            nb = execute(p, cwd=Path(tmp) if p.stem == "qlmpvic" else None)
        nb.metadata.pop("widgets", None)
        nbformat.write(nb, p)
        print(f"{p.name}: executed in {time.perf_counter() - t0:.0f} s", flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
