"""The example notebook executes against a database built by direct Store writes (no training)."""

from __future__ import annotations

from pathlib import Path

import nbformat
from nbclient import NotebookClient

from tests.study.test_results import build_small_db

REPO = Path(__file__).resolve().parents[2]
NOTEBOOK = REPO / "reports" / "notebooks" / "micro_study.ipynb"


def test_example_notebook_executes(tmp_path, monkeypatch):
    url = build_small_db(tmp_path / "nb.db")
    monkeypatch.setenv("AUGSTUDY_DB", url)
    monkeypatch.setenv("AUGSTUDY_STUDY", "small")
    monkeypatch.setenv("PYTHONPATH", str(REPO))
    monkeypatch.setenv("MPLBACKEND", "module://matplotlib_inline.backend_inline")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    NotebookClient(nb, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}).execute()
    outputs = [o for cell in nb.cells if cell.cell_type == "code" for o in cell.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    assert any("image/png" in o.get("data", {}) for o in outputs)  # the curve was drawn
    excluded, iqm = [o["data"]["text/plain"] for o in nb.cells[6].outputs if "data" in o]
    assert "augmentation=none" in iqm and "augmentation=pad_crop" in iqm
    assert "status failed" in excluded  # what does not count is shown, with why
    assert any("ExcludedRunsWarning" in o.get("text", "") for o in nb.cells[6].outputs)
