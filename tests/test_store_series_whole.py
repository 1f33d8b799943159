"""Issue 27, class 2 for the series: a lost compacted `series` part held rows of many runs. `runs.series_rows`
(schema 5) says how many each run wrote, so verify reports the runs that lack them and repair makes them
re-runnable; after a resume every run has all its rows in every table again."""

from __future__ import annotations

import polars as pl

from abm import store
from abm.store import admin as store_admin
from test_store_faults import _abm, _assert_whole_after_repair_and_resume, _clone, _parts, clean  # noqa: F401


def test_runs_record_their_series_rows(clean):  # noqa: F811
    runs = store.scan(clean, "runs", "a").collect()
    series = store.scan(clean, "series", "a").collect()
    per_run = series.group_by("run_id").agg(pl.len().alias("n"))
    joined = runs.join(per_run, on="run_id")
    assert joined.height == runs.height and (joined["series_rows"] == joined["n"]).all()
    assert (runs["series_rows"] > 0).all()


def test_a_lost_compacted_series_part_leaves_no_run_without_its_series(clean, tmp_path):  # noqa: F811
    root = tmp_path / "store"
    _clone(clean, root, [])
    assert _abm("store", "compact", f"store.root={root}", "campaign=a", "grace_s=0", cwd=tmp_path).returncode == 0
    (ser,) = _parts(root, "series", "a")
    ser.write_bytes(ser.read_bytes()[:-30])
    kinds = sorted(p.kind for p in store_admin.verify(root))
    assert kinds == ["incomplete_runs", "unreadable"], kinds
    _assert_whole_after_repair_and_resume(clean, root, ["a"])
