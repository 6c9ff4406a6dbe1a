"""Every notebook in notebooks/ runs top to bottom on a short horizon, and is committed clean.

The notebooks check their own results with asserts; here they are executed with nbclient in a
kernel of this interpreter (a kernelspec written for the test, so that a ``python3`` kernelspec
of some other installation cannot be picked up) with ``SCOOTER_DRAKE_NOTEBOOK_SHORT=1``, which
the notebooks read to shorten the maneuver and use the lumped rider.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = sorted((Path(__file__).resolve().parent.parent / "notebooks").glob("*.ipynb"))
KERNEL_NAME = "scooter-drake-test"
CELL_TIMEOUT_S = 120
TOTAL_BUDGET_S = 300.0  # the issue: all notebooks in under 5 minutes together


@pytest.fixture
def kernel(tmp_path, monkeypatch) -> str:
    spec = tmp_path / "jupyter" / "kernels" / KERNEL_NAME
    spec.mkdir(parents=True)
    (spec / "kernel.json").write_text(
        json.dumps(
            {
                "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
                "display_name": "scooter-drake test",
                "language": "python",
            }
        )
    )
    monkeypatch.setenv("JUPYTER_PATH", str(tmp_path / "jupyter"))
    monkeypatch.setenv("SCOOTER_DRAKE_NOTEBOOK_SHORT", "1")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    return KERNEL_NAME


def test_there_are_notebooks():
    assert any(path.name == "01_quickstart.ipynb" for path in NOTEBOOKS)


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_is_committed_with_outputs_cleared(path):
    notebook = nbformat.read(path, as_version=4)
    for number, cell in enumerate(notebook.cells):
        if cell.cell_type == "code":
            assert not cell.outputs, f"{path.name} cell {number} has outputs: clear them"
            assert cell.execution_count is None, f"{path.name} cell {number} has a count"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_runs(path, kernel, tmp_path):
    notebook = nbformat.read(path, as_version=4)
    client = NotebookClient(
        notebook,
        timeout=CELL_TIMEOUT_S,
        kernel_name=kernel,
        resources={"metadata": {"path": str(tmp_path)}},  # files the notebook writes go here
    )
    start = time.perf_counter()
    client.execute()  # raises CellExecutionError naming the cell on a failed assert
    elapsed = time.perf_counter() - start
    assert elapsed < TOTAL_BUDGET_S, f"{path.name} took {elapsed:.1f} s on the short horizon"
    errors = [
        output
        for cell in notebook.cells
        if cell.cell_type == "code"
        for output in cell.outputs
        if output.output_type == "error"
    ]
    assert not errors
