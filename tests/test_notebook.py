"""notebooks/paper_figures.ipynb runs top to bottom against a small campaign (so it cannot rot)."""

from __future__ import annotations

from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient
from nbclient.exceptions import CellExecutionError

from abm.commands import evaluate as ev
from abm.config import SimConfig, StoreConfig
from abm.executors import ExecutorConfig
from test_analysis import build_store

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
    """Against a small simulated campaign (4 groups x 2 fill ratios x 3 seeds of 60 s, with series)."""
    store = tmp_path / "store"
    cfg = ev.EvaluateConfig(n_seeds=3, campaign="nb", report=False, progress=False,
                            store=StoreConfig(root=str(store)), sim=SimConfig(duration_s=60.0),
                            executor=ExecutorConfig(kind="inline"))  # (no process pool to start: the notebook's test)
    cfg.grid.fill_ratios = [0.48, 0.52]
    ev.evaluate(cfg)
    nb = _execute(store, "nb", monkeypatch)
    first = nb.cells[1]
    assert "ABM_STORE" in first.source and "ABM_CAMPAIGN" in first.source
    assert f"store {store}, campaign nb" in first.outputs[0]["text"]
    tables = [o["data"]["text/markdown"] for o in _outputs(nb, "text/markdown")]
    assert any("u-/optimized_u_minus" in t and "| 0.52 |" in t for t in tables)
    assert len(_outputs(nb, "image/png")) == 3


def test_notebook_fails_loudly_on_an_empty_campaign(tmp_path, monkeypatch):
    store = tmp_path / "store"
    build_store(store)
    with pytest.raises(CellExecutionError, match="has no runs"):
        _execute(store, "nothing_here", monkeypatch)


def test_notebook_runs_on_a_store_without_series(tmp_path, monkeypatch):
    store = tmp_path / "store"
    build_store(store, with_series=False)
    nb = _execute(store, "hand", monkeypatch)
    assert len(_outputs(nb, "image/png")) == 2
    assert any("no series recorded" in o.get("text", "") for c in nb.cells if c.cell_type == "code"
               for o in c.get("outputs", []))
