"""The Parquet results store (SPEC 10): fixed schemas, hive partitions by campaign, atomic parts.

Layout: ``<root>/<table>/campaign=<name>/part-<unique>.parquet``. Every writer writes its own
part files (temp name, fsync, rename), never rewriting another's, so a killed process leaves at
most a stray ``.tmp`` file that readers ignore.
"""

from __future__ import annotations

import os
import re
import uuid
from pathlib import Path

import polars as pl
import pyarrow as pa
import pyarrow.parquet as pq

from abm.atomic import atomic_path

_I64, _I32, _I8, _F64, _STR, _BOOL = pa.int64(), pa.int32(), pa.int8(), pa.float64(), pa.string(), pa.bool_()

SCHEMAS: dict[str, pa.Schema] = {
    "runs": pa.schema(
        [
            ("run_id", _STR), ("campaign", _STR), ("seed", _I64), ("group", _STR),
            ("fill_ratio", _F64), ("fill_ratio_true", _F64), ("n_robots", _I32),
            ("tau", _I64), ("s", _I64), ("d_mm", _F64), ("h", _I64), ("alpha0", _F64),
            ("beta0", _F64), ("p_c", _F64), ("theta", _F64), ("feedback", _BOOL),
            ("duration_s", _F64), ("fitness", _F64), ("robots_correct", _I32),
            ("all_first_correct", _BOOL), ("n_flips", _I64), ("config_hash", _STR), ("wall_s", _F64),
        ]
    ),
    "robots": pa.schema(
        [
            ("run_id", _STR), ("robot", _I32), ("final_decision", _I8), ("first_decision", _I8),
            ("n_decisions", _I64), ("first_decision_s", _F64), ("last_decision_s", _F64),
            ("fitness", _F64), ("n_obs", _I64), ("msgs_sent", _I64), ("msgs_delivered", _I64),
            ("msgs_dropped", _I64), ("msgs_consumed", _I64), ("ca_steps", _I64),
            ("ca_longest_steps", _I64), ("x_m", _F64), ("y_m", _F64), ("theta_rad", _F64),
        ]
    ),
    "decisions": pa.schema(
        [("run_id", _STR), ("robot", _I32), ("t_s", _F64), ("decision", _I8), ("correct", _BOOL)]
    ),
    "series": pa.schema(
        [
            ("run_id", _STR), ("t_s", _F64), ("robot", _I32), ("x", _F64), ("y", _F64),
            ("theta_rad", _F64), ("belief", _F64), ("state", _I8), ("decision", _I8),
            ("tiles_covered", _I32),
        ]
    ),
    "pso": pa.schema(
        [
            ("optimization_id", _STR), ("iteration", _I32), ("particle", _I32), ("tau", _F64),
            ("s", _F64), ("d_mm", _F64), ("h", _F64), ("fitness", _F64), ("n_evals", _I32),
            ("pbest_fitness", _F64), ("gbest_fitness", _F64),
        ]
    ),
    "pso_evals": pa.schema(
        [
            ("optimization_id", _STR), ("iteration", _I32), ("particle", _I32), ("kind", _STR),
            ("seed", _I64), ("fitness", _F64),
        ]
    ),
    "validation": pa.schema(
        [
            ("optimization_id", _STR), ("candidate", _STR), ("tau", _F64), ("s", _F64),
            ("d_mm", _F64), ("h", _F64), ("seed", _I64), ("fitness", _F64),
        ]
    ),
}

_CAMPAIGN_RE = re.compile(r"^[A-Za-z0-9_.\-]+$")


class StoreError(ValueError):
    """A store that cannot be used as asked (bad name, foreign schema, not writable)."""


def check_campaign(name: str) -> str:
    if not isinstance(name, str) or not _CAMPAIGN_RE.match(name):
        raise StoreError(f"campaign={name!r} is not allowed: use letters, digits, '_', '-', '.'")
    return name


def _atomic_write_parquet(table: pa.Table, path: Path) -> None:
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp, compression="zstd")


def table_dir(root: str | os.PathLike, table: str) -> Path:
    if table not in SCHEMAS:
        raise StoreError(f"table={table!r} is not a store table: one of {sorted(SCHEMAS)}")
    return Path(root) / table


def check_writable(root: str | os.PathLike) -> Path:
    """Create the store root if needed and prove it is writable; raise StoreError otherwise."""
    root = Path(root)
    try:
        root.mkdir(parents=True, exist_ok=True)
        probe = root / f".probe-{uuid.uuid4().hex}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise StoreError(f"store.root={str(root)!r} is not writable: {exc.strerror}") from None
    return root


def check_schema(root: str | os.PathLike, table: str) -> None:
    """Raise StoreError if existing parts of `table` were written with another schema."""
    expected = SCHEMAS[table]
    for part in sorted(table_dir(root, table).glob("campaign=*/part-*.parquet"))[:1]:
        found = pq.read_schema(part)
        found = pa.schema([f for f in found if f.name != "campaign" or "campaign" in expected.names])
        if not found.equals(expected, check_metadata=False):
            raise StoreError(
                f"store.root={str(root)!r} holds a '{table}' table of another schema ({part.name}); "
                "use another store.root"
            )


def write(root: str | os.PathLike, table: str, campaign: str, df: pl.DataFrame | pa.Table) -> Path | None:
    """Write one new part of `table` for `campaign`; returns its path (None if df is empty)."""
    check_campaign(campaign)
    schema = SCHEMAS[table]
    arrow = df.to_arrow() if isinstance(df, pl.DataFrame) else df
    if arrow.num_rows == 0:
        return None
    missing = set(schema.names) - set(arrow.column_names)
    if missing:
        raise StoreError(f"table {table!r}: missing columns {sorted(missing)}")
    arrow = arrow.select(schema.names).cast(schema)
    folder = table_dir(root, table) / f"campaign={campaign}"
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"part-{uuid.uuid4().hex}.parquet"
    _atomic_write_parquet(arrow, path)
    return path


def write_tables(root: str | os.PathLike, campaign: str, tables: dict[str, pl.DataFrame]) -> list[Path]:
    """Write several tables of one batch; `runs` last, so a run counts as stored only when all
    its rows are (readers and resume logic key on `runs`)."""
    order = sorted(tables, key=lambda t: t == "runs")
    paths = [write(root, t, campaign, tables[t]) for t in order]
    return [p for p in paths if p is not None]


def scan(root: str | os.PathLike, table: str, campaign: str | None = None) -> pl.LazyFrame:
    """Lazy frame over every part of `table` (with its `campaign` column from the partition)."""
    folder = table_dir(root, table)
    schema = SCHEMAS[table]
    pl_schema = pl.Schema(pl.from_arrow(schema.empty_table()).schema)
    files = sorted(folder.glob("campaign=*/part-*.parquet"))
    if campaign is not None:
        files = [f for f in files if f.parent.name == f"campaign={campaign}"]
    if not files:
        empty = pl.from_arrow(schema.empty_table())
        if "campaign" not in empty.columns:
            empty = empty.with_columns(pl.lit(None, dtype=pl.String).alias("campaign"))
        return empty.lazy()
    lf = pl.scan_parquet([str(f) for f in files], hive_partitioning=True, schema=pl_schema,
                         hive_schema={"campaign": pl.String} if "campaign" not in schema.names else None)
    return lf


def stored_run_ids(root: str | os.PathLike, campaign: str) -> set[str]:
    if not table_dir(root, "runs").exists():
        return set()
    return set(scan(root, "runs", campaign).select("run_id").collect()["run_id"].to_list())
