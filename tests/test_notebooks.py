"""Execute every notebook of ``notebooks/`` (a failing cell fails the test).

The notebooks are stored as jupytext "percent" scripts (``notebooks/NN_name.py``: reviewable diffs, no
outputs in git); this test builds each ``.ipynb`` with jupytext, executes it with nbclient in a fresh
kernel in short mode (``CIMPC_NOTEBOOK_SHORT=1``) and writes the executed notebook, outputs included,
to ``$CIMPC_ARTIFACTS/notebooks/`` (default ``<repo>/out/notebooks/``).  Open one with Jupyter, or make
it by hand: ``jupytext --to ipynb notebooks/01_lcp_solver.py``.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
NOTEBOOKS = sorted((REPO / "notebooks").glob("[0-9][0-9]_*.py"))
CELL_TIMEOUT_S = 300
KERNEL = "cimpc-notebook-test"


@pytest.fixture(scope="module")
def kernel_name(tmp_path_factory):
    """A kernelspec running this interpreter (so the notebooks see this environment's cimpc_drake, whatever
    other ``python3`` kernels the machine has), found through ``JUPYTER_PATH``."""
    root = tmp_path_factory.mktemp("jupyter")
    spec_dir = root / "kernels" / KERNEL
    spec_dir.mkdir(parents=True)
    (spec_dir / "kernel.json").write_text(json.dumps({
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "cimpc_drake tests", "language": "python"}))
    old = os.environ.get("JUPYTER_PATH")
    os.environ["JUPYTER_PATH"] = os.pathsep.join([str(root)] + ([old] if old else []))
    yield KERNEL
    if old is None:
        os.environ.pop("JUPYTER_PATH", None)
    else:
        os.environ["JUPYTER_PATH"] = old


def test_there_are_notebooks():
    assert len(NOTEBOOKS) >= 4, [p.name for p in NOTEBOOKS]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs(path, monkeypatch, kernel_name):
    import jupytext  # the test extra's notebook packages: missing ones fail the test, they do not skip it
    import nbclient
    import nbformat

    monkeypatch.setenv("CIMPC_NOTEBOOK_SHORT", "1")  # the kernel inherits the environment
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", os.environ.get("OPENBLAS_NUM_THREADS", "1"))
    monkeypatch.setenv("MPLBACKEND", "module://matplotlib_inline.backend_inline")
    out = Path(os.environ.get("CIMPC_ARTIFACTS", REPO / "out")) / "notebooks"
    out.mkdir(parents=True, exist_ok=True)
    nb = jupytext.read(path)
    client = nbclient.NotebookClient(nb, timeout=CELL_TIMEOUT_S, kernel_name=kernel_name,
                                     resources={"metadata": {"path": str(out)}})
    try:
        client.execute()
    finally:
        nbformat.write(nb, out / f"{path.stem}.ipynb")
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []) if o.output_type == "error"]
    assert not errors
