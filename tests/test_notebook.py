"""notebooks/paper_figures.ipynb runs top to bottom against a small campaign (so it cannot rot)."""

from __future__ import annotations

import os
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient
from nbclient.exceptions import CellExecutionError

from test_analysis import CAMPAIGN, build_store

NOTEBOOK = Path(__file__).resolve().parent.parent / "notebooks" / "paper_figures.ipynb"


def _execute(store, campaign, monkeypatch):
    monkeypatch.setenv("ABM_STORE", str(store))
    monkeypatch.setenv("ABM_CAMPAIGN", campaign)
    nb = nbformat.read(NOTEBOOK, as_version=4)
    NotebookClient(nb, timeout=120, kernel_name="python3",
                   resources={"metadata": {"path": str(NOTEBOOK.parent)}}).execute()
    return nb


def _outputs(nb, kind):
    return [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
            if kind in o.get("data", {})]


def test_notebook_shows_the_table_and_three_figures(tmp_path, monkeypatch):
    store = tmp_path / "store"
    build_store(store)
    nb = _execute(store, CAMPAIGN, monkeypatch)
    first = nb.cells[1]
    assert "ABM_STORE" in first.source and "ABM_CAMPAIGN" in first.source
    assert f"store {store}, campaign {CAMPAIGN}" in first.outputs[0]["text"]
    tables = [o["data"]["text/markdown"] for o in _outputs(nb, "text/markdown")]
    assert any("u-/optimized_u_minus" in t and "| 0.52 |" in t for t in tables)
    assert len(_outputs(nb, "image/png")) == 3


def test_notebook_fails_loudly_on_an_empty_campaign(tmp_path, monkeypatch):
    store = tmp_path / "store"
    build_store(store)
    with pytest.raises(CellExecutionError, match="has no runs"):
        _execute(store, "nothing_here", monkeypatch)
