"""Issue 27, class 8: `abm run`'s summary comes from running aggregates, not from every run's rows."""

from __future__ import annotations

import polars as pl
import pytest

from abm import api
from abm.studies.summary import RunningSummary, run_summary
from conftest import make_cfg


def test_running_summary_of_batches_equals_the_summary_of_all_runs():
    tables = [api.run_batch(make_cfg(duration_s=5.0), list(range(k, k + 3))) for k in (0, 3, 6)]
    running = RunningSummary()
    for t in tables:
        running.add(t["runs"], t["robots"])
    got = running.result()
    want = run_summary(pl.concat([t["runs"] for t in tables]), pl.concat([t["robots"] for t in tables]))
    assert got.keys() == want.keys() and got["runs"] == 9
    for k, v in want.items():
        assert got[k] == pytest.approx(v, rel=1e-12, nan_ok=True), k
    assert not hasattr(running, "runs")  # no rows kept: only aggregates and one fitness per run
