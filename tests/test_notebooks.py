"""The research notebooks run top to bottom (nbclient, a fresh kernel each, CPU, small
settings) and are committed with their outputs stripped."""

from __future__ import annotations

from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = Path(__file__).resolve().parent.parent / "notebooks"
NAMES = sorted(p.name for p in NOTEBOOKS.glob("*.ipynb"))


def test_the_three_notebooks_exist():
    assert NAMES == ["analyse_experiment.ipynb", "plan_scenario.ipynb", "posture_call.ipynb"]


@pytest.mark.parametrize("name", NAMES)
def test_notebook_is_stored_without_outputs(name):
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    for cell in nb.cells:
        if cell.cell_type == "code":
            assert cell.outputs == [] and cell.execution_count is None, (name, cell.source[:40])


# CI runs the analysis notebook (25 s); the two that plan and render, 60-70 s each, run in the slow
# tier (pytest -m slow): CI's 20-minute budget (the experiment's tests took their place)
HEAVY = ("plan_scenario.ipynb", "posture_call.ipynb")


@pytest.mark.integration  # a fresh kernel each, 20-60 s a notebook
@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if n in HEAVY else n for n in NAMES])
def test_notebook_runs_top_to_bottom(name, tmp_path, monkeypatch):
    monkeypatch.setenv("VFI_JAX_NOTEBOOK_OUT", str(tmp_path / "out"))
    monkeypatch.setenv("MUJOCO_GL", "egl")
    monkeypatch.setenv("VFI_JAX_NOTEBOOK_QUICK", "1")  # small settings (the notebooks read it)
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    NotebookClient(nb, timeout=900, kernel_name="python3", resources={"metadata": {"path": str(NOTEBOOKS)}}).execute()
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs if o.output_type == "error"]
    assert not errors
    assert all(c.execution_count is not None for c in nb.cells if c.cell_type == "code")
