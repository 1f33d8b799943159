"""Whole-command throughput (issue 18): `abm run` stores, through its writer thread, exactly the tables
of its batches; series parts keep their values whatever their encoding; the bench's whole-command
and thread-scaling sections."""

import pyarrow.parquet as pq
import pytest

from abm import api
from abm import bench
from abm import store
from abm.commands import run as run_cmd
from abm.config import BenchConfig, RecordConfig, StoreConfig
from abm.errors import ConfigError
from conftest import evaluate_small, make_cfg

TABLES = ("runs", "robots", "decisions", "series")


def test_run_stores_exactly_the_tables_of_its_batches(tmp_path):
    cfg = make_cfg(duration_s=20.0, sim={"batch_size": 2})
    cfg.n_seeds, cfg.seed = 5, 3
    cfg.store = StoreConfig(root=str(tmp_path / "store"))
    cfg.record = RecordConfig(series_every_s=1.0)
    run_cmd.run(cfg)  # three batches, written while the next one runs
    want = api.run_batch(cfg, range(3, 8), series_every_s=1.0)
    for t in TABLES:
        got = store.scan(cfg.store.root, t, "default").collect().drop("campaign", strict=False)
        keys = list(store.schemas.ROW_KEYS[t])
        got, ref = got.sort(keys), want[t].drop("campaign", strict=False).sort(keys)
        if t == "runs":
            got, ref = got.drop("wall_s"), ref.drop("wall_s")
        assert got.equals(ref.select(got.columns)), t
    part = store.visible_parts(cfg.store.root, "series", "default")[0].path
    cols = {c.path_in_schema: c for c in (pq.ParquetFile(part).metadata.row_group(0).column(i) for i in range(10))}
    assert cols["x"].compression == "UNCOMPRESSED" and cols["belief"].compression == "UNCOMPRESSED"
    assert cols["state"].compression == "ZSTD" and cols["tiles_covered"].compression == "ZSTD"


def test_bench_throughput_sections():
    threads = bench.bench_thread_scaling(make_cfg(duration_s=10.0), n_runs=4, threads=2, repeat=1)
    assert threads["runs"] == 4 and threads["threads"] >= 1
    assert threads["scaling"] == pytest.approx(threads["s_1thread"] / threads["s_threads"])
    overhead = bench.bench_command_overhead(5.0, n_runs=4, repeat=2)
    assert overhead["command_s"] > overhead["kernel_s"] > 0
    assert len(overhead["pairs"]) == 2
    ratios = sorted(c / k for c, k in overhead["pairs"])
    assert overhead["ratio"] == pytest.approx(sum(ratios) / 2)  # the median of two
    assert (overhead["ratio_min"], overhead["ratio_max"]) == pytest.approx(tuple(ratios))
    table = bench.format_throughput(overhead, threads)
    assert "abm run n_seeds=4" in table and "event kernel threads" in table
    for key, value in [("command_overhead_runs", 0), ("thread_scaling_threads", 0), ("thread_scaling", 2)]:
        with pytest.raises(ConfigError, match=key):
            bench.check_throughput(BenchConfig(**{key: value}))


def test_evaluate_on_threads_writes_the_inline_store(tmp_path, monkeypatch):
    import numba

    from abm import executors
    from abm.executors import ExecutorConfig

    roots = {kind: evaluate_small(tmp_path / kind, kind, 2 if kind == "threads" else 1) for kind in ("threads", "inline")}
    for t in TABLES:
        a, b = (store.scan(roots[k], t, "c").collect() for k in ("threads", "inline"))
        keys = list(store.schemas.ROW_KEYS[t])
        a, b = a.sort(keys), b.sort(keys)
        if t == "runs":
            a, b = a.drop("wall_s"), b.drop("wall_s")
        assert a.height and a.equals(b), t
    assert len(store.part_files(roots["threads"], "runs", "c")) == 6  # one part per chunk, as inline
    monkeypatch.setattr(numba, "threading_layer", lambda: "workqueue")  # not thread-safe: tasks take turns
    with executors.make_executor(ExecutorConfig(kind="threads", workers=2)) as ex:
        assert ex.serial and "one task at a time" in executors.describe(ex)
        assert [f.result() for f in [ex.submit(pow, 2, k) for k in range(4)]] == [1, 2, 4, 8]
