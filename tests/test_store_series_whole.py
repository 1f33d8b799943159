"""Issue 27, class 2 for the series: a lost compacted `series` part held rows of many runs. `runs.series_rows`
(schema 5) says how many each run wrote, so verify reports the runs that lack them and repair makes them
re-runnable (tests/test_store_faults.py, the compacted-part test's series case); here: the count is right."""

from __future__ import annotations

import polars as pl

from abm import store
from test_store_faults import clean  # noqa: F401


def test_runs_record_their_series_rows(clean):  # noqa: F811
    runs = store.scan(clean, "runs", "a").collect()
    series = store.scan(clean, "series", "a").collect()
    per_run = series.group_by("run_id").agg(pl.len().alias("n"))
    joined = runs.join(per_run, on="run_id")
    assert joined.height == runs.height and (joined["series_rows"] == joined["n"]).all()
    assert (runs["series_rows"] > 0).all()
