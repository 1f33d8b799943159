"""Layer 4, the results store (SPEC 10): this module is the Parquet store itself (atomic batch writes, the
reader `scan`, resume by run id); schemas.py (the versioned table schemas), results.py (a batch's results ->
table rows), admin.py (`abm store info|verify|repair|compact`), atomic.py (temp + rename writes).
May import: abm.kernels, abm.strategies, abm.world, abm.store, abm.engine's BatchResult (results.py) and the
base modules; never the studies, commands or CLI (tests/test_layers.py).

The Parquet results store (SPEC 10): versioned schemas, hive partitions by campaign, atomic parts.

Layout: ``<root>/<table>/campaign=<name>/part-<unique>.parquet``; schemas in `abm.store.schemas`.

What a reader sees (`scan`, the one reader of every table):
- every readable part, lined up to the current schema (older parts get the newer columns as their
  documented defaults); a part that cannot be read, of a newer version, or of a changed column
  type fails with one line naming the file (and `abm store repair` where that helps);
- a part of a run table (robots, decisions, series) written by `write_tables` only once the `runs`
  part of the same batch exists: that rename is a batch's commit point, so a writer killed or
  failing mid-batch leaves nothing visible;
- compacted parts (`abm store compact`) only once all parts of their compaction exist, and then
  never the parts they supersede: the last rename switches readers from the old set to the new.

Writers: every part is written to a temporary name and renamed (fsync'd). `write_tables` holds a
per-campaign lock file (`<root>/.locks/`, fcntl) while it checks which runs are stored and writes
the rest, so concurrent writers (Hydra multirun, two shells) store every run exactly once.

A root is a store: the first part written puts a marker file (`abm-store.json`, with the writer's
schema version) in it, and the admin verbs (abm.store.admin) touch only a root that has one (or
that holds nothing but store folders: a store written before the marker). Partition values are
taken from the folder below the root only (`campaign=` of the part's own folder), never from the
root's path, and a link that leads out of the root is refused rather than followed. Every part
carries the SHA-256 of its bytes before the Parquet footer in its metadata (`abm.checksum`), which
`abm store verify` checks.
"""

from __future__ import annotations

import errno
import fcntl
import hashlib
import json
import os
import re
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import polars as pl
import pyarrow as pa
import pyarrow.parquet as pq

from abm.store import schemas
from abm.store.atomic import _fsync_dir
from abm.store.schemas import RUN_TABLES, SCHEMA_VERSION, SCHEMAS  # noqa: F401  (SCHEMAS: public)

_CAMPAIGN_RE = re.compile(r"^[A-Za-z0-9_.\-]+$")
_PART_RE = re.compile(r"^part-([A-Za-z0-9_.\-]+)\.parquet$")
LOCK_DIR = ".locks"
QUARANTINE_DIR = "_quarantine"
MARKER = "abm-store.json"  # written with a store's first part: what makes a folder a store
# A campaign's longest folder or file name is its compaction lock, `campaign=<name>.compact.lock`, and a
# filesystem allows 255 bytes per name: names up to this length fit everywhere abm puts them.
MAX_CAMPAIGN_CHARS = 200


class StoreError(ValueError):
    """A store that cannot be used as asked (bad name, foreign or newer schema, not writable)."""


class BadPartError(StoreError):
    """A part file that cannot be read (truncated, not Parquet) or does not belong to its table."""

    def __init__(self, path: Path, reason: str, root: str | os.PathLike | None = None):
        self.path, self.reason = Path(path), reason
        where = f" store.root={str(root)!r}" if root is not None else ""
        super().__init__(f"store part {str(path)!r} {reason}; run `abm store repair{where}` "
                         f"to move it to {QUARANTINE_DIR}/ (or `abm store verify` to list every problem)")


class NewerStoreError(StoreError):
    """A part written by a newer abm (a newer schema version): refused, never repaired."""


class SchemaMismatchError(StoreError):
    """A part whose column has another type than the table's schema: refused (repair quarantines it)."""


def check_campaign(name: str) -> str:
    """A campaign name is one folder name below every table and out_dir: letters, digits, '_', '-', '.',
    not only dots ('.' and '..' name the folder itself or its parent), at most MAX_CAMPAIGN_CHARS."""
    if not isinstance(name, str) or not _CAMPAIGN_RE.match(name):
        raise StoreError(f"campaign={name!r} is not allowed: use letters, digits, '_', '-', '.'")
    if set(name) == {"."}:
        raise StoreError(f"campaign={name!r} is not allowed: a name of dots only names a folder's own or parent "
                         "folder; use letters, digits, '_', '-', '.'")
    if len(name.encode()) > MAX_CAMPAIGN_CHARS:
        raise StoreError(f"campaign={name[:20]}... ({len(name.encode())} bytes) is not allowed: at most "
                         f"{MAX_CAMPAIGN_CHARS} bytes, so that its folders and lock files fit the filesystem")
    return name


def check_root(root: str | os.PathLike) -> Path:
    """An empty store.root would mean the current folder: refused, the store must be named."""
    if str(root).strip() == "":
        raise StoreError("store.root='' is not allowed: an empty path would mean the current folder; "
                         "name the store's folder (default outputs/store)")
    return Path(root)


def read_marker(root: str | os.PathLike) -> dict | None:
    """The store's marker (None if it has none); raises StoreError if it is not one of abm's."""
    path = Path(root) / MARKER
    try:
        data = json.loads(path.read_text())
        int(data["schema_version"])
    except FileNotFoundError:
        return None
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise StoreError(f"store.root={str(root)!r}: {MARKER} is not an abm store marker ({exc}); "
                         "move it away if the folder is not a store") from None
    return data


def ensure_marker(root: str | os.PathLike) -> None:
    """Write the marker if the store has none, or one of an older schema version (atomic)."""
    from abm.store.atomic import write_text

    marker = read_marker(root)
    if marker is not None and int(marker["schema_version"]) >= SCHEMA_VERSION:
        return
    write_text(Path(root) / MARKER, json.dumps({"abm_store": True, "schema_version": SCHEMA_VERSION}) + "\n")


def inside(root: str | os.PathLike, path: Path) -> bool:
    """Whether `path`, links resolved, lies in `root` (links resolved): links out of a store are refused."""
    real_root = os.path.realpath(root)
    real = os.path.realpath(path)
    return real == real_root or real.startswith(real_root.rstrip(os.sep) + os.sep)


class LinkOutError(StoreError):
    """A table folder, campaign folder or part that is a link leading out of the store: never followed."""

    def __init__(self, path: Path, root):
        self.path = Path(path)
        super().__init__(f"store path {str(path)!r} is a link that leads out of store.root={str(root)!r} "
                         f"(to {os.path.realpath(path)!r}): refused, not followed; replace it with the files")


def table_dir(root: str | os.PathLike, table: str) -> Path:
    if table not in SCHEMAS:
        raise StoreError(f"table={table!r} is not a store table: one of {sorted(SCHEMAS)}")
    return Path(root) / table


def check_writable(root: str | os.PathLike) -> Path:
    """Create the store root if needed and prove it is writable; raise StoreError otherwise."""
    root = check_root(root)
    try:
        root.mkdir(parents=True, exist_ok=True)
        probe = root / f".probe-{uuid.uuid4().hex}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise StoreError(f"store.root={str(root)!r} is not writable: {exc.strerror}") from None
    return root


# ------------------------------------------------------------------ parts and their footers
@dataclass(frozen=True)
class Part:
    """One part file as its footer describes it."""

    path: Path
    table: str
    campaign: str
    version: int  # schema version it was written at
    names: tuple[str, ...]  # its columns
    rows: int
    bytes: int
    batch: str | None  # write_tables batch id (None: a part of a single write, or version 1)
    compaction: dict | None  # {"id", "index", "n_parts", "supersedes"} for compacted parts

    @property
    def name(self) -> str:
        return self.path.name


# Per-process caches of what parts hold, bounded so a process's memory does not grow with the campaign
# (issue 27, class 8): past the bound, parts not cached are read again when asked about.
_FOOTERS: dict[tuple[str, int, int], Part] = {}
FOOTERS_MAX = 65_536  # parts (a few hundred bytes each: their column names are shared)
_NAMES: dict[tuple, tuple] = {}  # one tuple of column names per distinct schema


def _logical(t: pa.DataType) -> pa.DataType:
    """Arrow types that are the same Parquet type (polars writes strings as large_string)."""
    if pa.types.is_large_string(t) or pa.types.is_string_view(t):
        return pa.string()
    return t


def inspect_part(path: Path, table: str, root=None) -> Part:
    """Read a part's footer (cached by path, size and mtime) and check it against `table`'s schema.
    Raises BadPartError (unreadable, foreign) or NewerStoreError (newer version, changed type)."""
    try:
        st = path.stat()
    except FileNotFoundError:
        raise _Vanished(path) from None
    except OSError as exc:
        raise BadPartError(path, f"cannot be read ({exc.strerror})", root) from None
    key = (str(path), st.st_size, st.st_mtime_ns)
    hit = _FOOTERS.get(key)
    if hit is not None:
        return hit
    try:
        meta = pq.read_metadata(path)
        arrow = meta.schema.to_arrow_schema()
    except (OSError, pa.ArrowException) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise BadPartError(path, f"is unreadable (truncated or not Parquet: {msg})", root) from None
    kv = arrow.metadata or {}
    version = int(kv.get(schemas.META_SCHEMA_VERSION, b"1"))
    if version > SCHEMA_VERSION:
        raise NewerStoreError(f"table {table!r}: part {str(path)!r} was written at schema version {version}, "
                              f"this abm reads up to {SCHEMA_VERSION}: upgrade abm to read this store")
    written_table = kv.get(schemas.META_TABLE)
    if written_table is not None and written_table.decode() != table:
        raise BadPartError(path, f"belongs to table {written_table.decode()!r}, not {table!r}", root)
    known = schemas.columns(table)
    for fld in arrow:
        col = known.get(fld.name)
        if col is None:  # a newer abm marks its parts with their version (refused above)
            raise BadPartError(path, f"has column {fld.name!r} unknown to table {table!r} (schema version "
                               f"{version}): a foreign file", root)
        if not _logical(fld.type).equals(col.type):
            raise SchemaMismatchError(
                f"table {table!r}, column {fld.name!r}: type {fld.type} in part {str(path)!r}, this abm "
                f"expects {col.type}; `abm store repair` moves the part to {QUARANTINE_DIR}/")
    missing = [c.name for c in known.values() if c.added_in <= version and c.name not in arrow.names
               and not (c.name == "campaign" and table != "runs")]
    if missing:
        raise BadPartError(path, f"lacks columns {missing} of table {table!r} (schema version {version}): "
                           "a foreign file", root)
    comp = kv.get(schemas.META_COMPACTION)
    batch = kv.get(schemas.META_BATCH)
    part = Part(path=path, table=table, campaign=path.parent.name.split("=", 1)[1], version=version,
                names=_NAMES.setdefault(tuple(arrow.names), tuple(arrow.names)), rows=meta.num_rows, bytes=st.st_size,
                batch=batch.decode() if batch else None, compaction=json.loads(comp) if comp else None)
    if len(_FOOTERS) < FOOTERS_MAX:
        _FOOTERS[key] = part
    return part


def part_files(root: str | os.PathLike, table: str, campaign: str | None = None) -> list[Path]:
    """Every `part-*.parquet` file of `table` (optionally of one campaign), sorted by path. A table
    folder, campaign folder or part that is a link out of the root raises LinkOutError. (os.scandir: the
    entries' types come with the listing, so a writer's check of a 200,000-run campaign lists its 3,125
    parts in milliseconds, not one stat per test.)"""
    folder = table_dir(root, table)
    if folder.is_symlink() and not inside(root, folder):
        raise LinkOutError(folder, root)
    try:
        with os.scandir(folder) as it:
            subs = sorted((e for e in it if e.name.startswith("campaign=")
                           and (campaign is None or e.name == f"campaign={campaign}")), key=lambda e: e.name)
    except (FileNotFoundError, NotADirectoryError):
        return []
    out = []
    for sub in subs:
        if sub.is_symlink() and not inside(root, sub.path):
            raise LinkOutError(Path(sub.path), root)
        try:
            with os.scandir(sub.path) as it:
                entries = sorted((e for e in it if e.name.startswith("part-") and e.name.endswith(".parquet")),
                                 key=lambda e: e.name)
        except (FileNotFoundError, NotADirectoryError):
            continue
        for e in entries:
            if e.is_symlink() and not inside(root, e.path):
                raise LinkOutError(Path(e.path), root)
            if e.is_file():
                out.append(Path(e.path))
    return out


def _complete_compactions(parts: list[Part]) -> set[tuple[str, str]]:
    """(campaign, compaction id) of every compaction whose parts are all present."""
    seen: dict[tuple[str, str], set[int]] = {}
    need: dict[tuple[str, str], int] = {}
    for p in parts:
        if p.compaction:
            k = (p.campaign, p.compaction["id"])
            seen.setdefault(k, set()).add(int(p.compaction["index"]))
            need[k] = int(p.compaction["n_parts"])
    return {k for k, idx in seen.items() if len(idx) == need[k]}


def _resolve(parts: list[Part]) -> tuple[list[Part], set[tuple[str, str]]]:
    """The visible parts among `parts` (one table) and the (campaign, name) of superseded ones."""
    complete = _complete_compactions(parts)
    superseded = {(p.campaign, name) for p in parts if p.compaction and (p.campaign, p.compaction["id"]) in complete
                  for name in p.compaction["supersedes"]}
    visible = [p for p in parts
               if (p.compaction is None or (p.campaign, p.compaction["id"]) in complete)
               and (p.campaign, p.name) not in superseded]
    return visible, superseded


class _Vanished(Exception):
    """A part deleted between listing and reading (a compaction's clean-up): list again."""


def _inspect_all(root, table: str, campaign: str | None) -> list[Part]:
    for _ in range(5):
        try:
            return [inspect_part(f, table, root) for f in part_files(root, table, campaign)]
        except _Vanished:
            continue
    return [inspect_part(f, table, root) for f in part_files(root, table, campaign)]


def committed_batches(root, campaign: str | None = None) -> set[tuple[str, str]]:
    """(campaign, batch) of every batch whose `runs` part was written (visible or compacted since)."""
    if not table_dir(root, "runs").is_dir():
        return set()
    parts = _inspect_all(root, "runs", campaign)
    _, superseded = _resolve(parts)
    out = {(p.campaign, p.batch) for p in parts if p.batch}
    for camp, name in superseded:
        m = _PART_RE.match(name)
        if m:
            out.add((camp, m.group(1)))
    return out


def visible_parts(root: str | os.PathLike, table: str, campaign: str | None = None) -> list[Part]:
    """The parts a reader of `table` sees (module docstring), checked; raises on a bad part."""
    if not table_dir(root, table).is_dir():
        return []
    visible, _ = _resolve(_inspect_all(root, table, campaign))
    if table in RUN_TABLES and table != "runs" and any(p.batch for p in visible):
        committed = committed_batches(root, campaign)
        visible = [p for p in visible if p.batch is None or (p.campaign, p.batch) in committed]
    return visible


def check_schema(root: str | os.PathLike, table: str) -> None:
    """Raise StoreError if a part of `table` cannot be read by this abm (unreadable, newer, changed type)."""
    if table_dir(root, table).is_dir():
        _inspect_all(root, table, None)


# ------------------------------------------------------------------ reading
def _pl_schema(table: str) -> pl.Schema:
    return pl.Schema(pl.from_arrow(SCHEMAS[table].empty_table()).schema)


def _empty(table: str) -> pl.LazyFrame:
    empty = pl.from_arrow(SCHEMAS[table].empty_table())
    if "campaign" not in empty.columns:
        empty = empty.with_columns(pl.lit(None, dtype=pl.String).alias("campaign"))
    return empty.lazy()


def scan_files(paths: list[Path], table: str, campaign: str, **kw) -> pl.LazyFrame:
    """Lazy frame over part files of one campaign of `table` in the current schema, `campaign` set
    from the campaign folder. Hive partitioning is off: a `key=value` folder in the root's own path
    (`.../seed=5/store`) must not become a column."""
    lf = pl.scan_parquet([str(p) for p in paths], hive_partitioning=False, schema=_pl_schema(table),
                         missing_columns="insert", **kw)
    return lf.with_columns(pl.lit(campaign, dtype=pl.String).alias("campaign"))


def frame_of(parts: list[Part], table: str) -> pl.LazyFrame:
    """Lazy frame over `parts` of `table` in the current schema (plus `campaign` from the partition)."""
    if not parts:
        return _empty(table)
    by_camp: dict[str, list[Path]] = {}
    for p in parts:
        by_camp.setdefault(p.campaign, []).append(p.path)
    frames = [scan_files(paths, table, camp) for camp, paths in by_camp.items()]
    lf = frames[0] if len(frames) == 1 else pl.concat(frames, how="vertical")
    return fill_defaults(lf, table, min(p.version for p in parts))


def fill_defaults(frame, table: str, oldest_version: int):
    """Columns added after `oldest_version` get their documented default where they are null."""
    fills = [pl.col(c.name).fill_null(pl.lit(c.default).cast(pl.from_arrow(pa.array([], c.type)).dtype))
             for c in schemas.columns(table).values() if c.added_in > oldest_version and c.default is not None]
    return frame.with_columns(fills) if fills else frame


def scan(root: str | os.PathLike, table: str, campaign: str | None = None) -> pl.LazyFrame:
    """Lazy frame over every visible part of `table` (with its `campaign` column from the partition),
    in the current schema. The one reader of the store: analysis, figures, notebooks, resume, replay."""
    return frame_of(visible_parts(root, table, campaign), table)


_RUN_IDS: dict[str, np.ndarray | frozenset] = {}  # a part's run ids, sorted fixed-width bytes (20 B an id)
RUN_IDS_MAX = 4_000_000  # ids cached in all (about 100 MB at most)
_run_ids_cached = 0


def _ids_of(part: Part) -> np.ndarray | frozenset:
    """A runs part's ids: a sorted bytes array (a frozenset of str if any id is not ASCII), cached while the
    cache holds fewer than RUN_IDS_MAX ids."""
    global _run_ids_cached
    key = f"{part.path}:{part.bytes}"
    ids = _RUN_IDS.get(key)
    if ids is None:
        try:
            values = pq.read_table(part.path, columns=["run_id"]).column(0).to_pylist()
        except (OSError, pa.ArrowException) as exc:
            raise BadPartError(part.path, f"is unreadable ({str(exc).splitlines()[0]})") from None
        try:
            if any(v is None for v in values):
                raise UnicodeEncodeError("ascii", "", 0, 1, "a null id")
            ids = np.unique(np.array(values, dtype=bytes)) if values else np.array([], dtype="S1")
        except UnicodeEncodeError:
            ids = frozenset(values)
        if _run_ids_cached + len(ids) <= RUN_IDS_MAX:
            _RUN_IDS[key] = ids
            _run_ids_cached += len(ids)
    return ids


def _as_str(ids) -> frozenset:
    return ids if isinstance(ids, frozenset) else frozenset(v.decode() for v in ids.tolist())


def _part_run_ids(part: Part) -> frozenset:
    return _as_str(_ids_of(part))


def stored_run_ids(root: str | os.PathLike, campaign: str) -> set[str]:
    """Run ids stored for `campaign` (reads only parts not seen before in this process)."""
    out: set[str] = set()
    for p in visible_parts(root, "runs", campaign):
        out |= _part_run_ids(p)
    return out


def stored_among(root: str | os.PathLike, campaign: str, run_ids) -> set[str]:
    """Those of `run_ids` stored for `campaign`: memory of the order of run_ids, not of the campaign."""
    want = list(dict.fromkeys(run_ids))
    try:
        keys = np.array(want, dtype=bytes)
    except UnicodeEncodeError:
        keys = None
    found = np.zeros(len(want), bool)
    for p in visible_parts(root, "runs", campaign):
        ids = _ids_of(p)
        if isinstance(ids, frozenset) or keys is None:
            found |= np.array([r in _as_str(ids) for r in want], bool)
        elif len(ids):  # ids sorted: a binary search of each key
            at = np.minimum(np.searchsorted(ids, keys), len(ids) - 1)
            found |= ids[at] == keys
    return {r for r, f in zip(want, found.tolist()) if f}


# ------------------------------------------------------------------ writing
class StoreWriteError(StoreError):
    """A part could not be written (disk full, read-only); nothing of its batch is visible."""


def _arrow(table: str, df: pl.DataFrame | pa.Table, meta: dict[bytes, bytes]) -> pa.Table:
    schema = SCHEMAS[table]
    arrow = df.to_arrow() if isinstance(df, pl.DataFrame) else df
    missing = set(schema.names) - set(arrow.column_names)
    if missing:
        raise StoreError(f"table {table!r}: missing columns {sorted(missing)}")
    arrow = arrow.select(schema.names).cast(schema)
    base = {schemas.META_SCHEMA_VERSION: str(SCHEMA_VERSION).encode(), schemas.META_TABLE: table.encode()}
    return arrow.replace_schema_metadata({**base, **meta})


# Parquet encodings of a table's parts, where they differ from the default (every column dictionary-
# encoded and zstd-compressed); the values read back the same either way. The series' numbers hardly
# repeat within a page, so only its run ids get a dictionary, and zstd shrinks its floats by a few % only:
# a 64-run part of the paper's 1-s series (922k rows) takes 80 ms to write with x, y, theta, belief
# uncompressed against 120 ms with only x, y uncompressed, for 10 % more bytes (29.9 MB against 27.1 MB).
DICTIONARY_ONLY = {"series": ("run_id",)}
UNCOMPRESSED = {"series": ("x", "y", "theta_rad", "belief")}


def _write_options(arrow: pa.Table) -> dict:
    """pq.write_table options of a part (the exceptions above, by the part's table)."""
    table = (arrow.schema.metadata or {}).get(schemas.META_TABLE, b"").decode()
    names = arrow.column_names
    opts: dict = {"compression": "zstd"}
    if table in DICTIONARY_ONLY:
        opts["use_dictionary"] = [c for c in names if c in DICTIONARY_ONLY[table]]
    if table in UNCOMPRESSED:
        opts["compression"] = {c: ("none" if c in UNCOMPRESSED[table] else "zstd") for c in names}
    return opts


class _HashingFile:
    """A file that hashes what is written through it (the Parquet writer's sink)."""

    def __init__(self, fh):
        self.fh, self.sha, self.n = fh, hashlib.sha256(), 0

    def write(self, data) -> int:
        self.sha.update(data)
        self.n += len(data)
        return self.fh.write(data)

    def flush(self) -> None:
        self.fh.flush()

    def tell(self) -> int:
        return self.n

    def writable(self) -> bool:
        return True

    def close(self) -> None:  # the caller closes the file
        pass

    @property
    def closed(self) -> bool:
        return False


def _write_parquet(arrow: pa.Table, where: Path, **opts) -> None:
    """Write a part with its checksum: the SHA-256 of every byte before the footer (magic, pages, page
    headers, dictionaries), put in the footer's metadata before it is written (see `checksum_of`)."""
    with open(where, "wb") as fh:
        sink = _HashingFile(fh)
        writer = pq.ParquetWriter(sink, arrow.schema, **opts)
        try:
            writer.write_table(arrow)
            writer.add_key_value_metadata({schemas.META_CHECKSUM.decode(): "sha256:" + sink.sha.hexdigest()})
        finally:
            writer.close()


def checksum_of(path: Path) -> tuple[str | None, str]:
    """(the checksum a part carries or None for a part written before checksums, the checksum of its
    bytes now); raises OSError or ValueError if the file has no Parquet footer to go by."""
    data = Path(path).read_bytes()
    if len(data) < 12 or data[-4:] != b"PAR1":
        raise ValueError("no Parquet footer")
    footer_len = int.from_bytes(data[-8:-4], "little")
    start = len(data) - 8 - footer_len
    if start < 4:
        raise ValueError("footer length out of range")
    kv = pq.read_metadata(pa.BufferReader(data)).metadata or {}
    carried = kv.get(schemas.META_CHECKSUM)
    return (carried.decode() if carried else None), "sha256:" + hashlib.sha256(memoryview(data)[:start]).hexdigest()


def _write_tmp(arrow: pa.Table, path: Path, root) -> Path:
    """Write `arrow` to a temporary name beside `path` and fsync it; returns the temporary path."""
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        _write_parquet(arrow, tmp, **_write_options(arrow))
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
    except OSError as exc:
        _unlink(tmp)
        why = exc.strerror or os.strerror(exc.errno or errno.EIO)
        raise StoreWriteError(f"cannot write {str(path)!r} in store.root={str(root)!r}: {why}; nothing of "
                              "this batch was kept: fix the fault and re-run the same command to finish") from None
    return tmp


def _unlink(path: Path) -> None:
    try:
        path.unlink()
    except OSError:
        pass


def _commit(pairs: list[tuple[Path, Path]]) -> None:
    """Rename temporaries into place in order (the last is the commit point)."""
    for tmp, path in pairs:
        os.replace(tmp, path)
    for folder in {p.parent for _, p in pairs}:
        _fsync_dir(folder)


def write(root: str | os.PathLike, table: str, campaign: str, df: pl.DataFrame | pa.Table) -> Path | None:
    """Write one new part of `table` for `campaign`; returns its path (None if df is empty)."""
    check_campaign(campaign)
    arrow = _arrow(table, df, {})
    if arrow.num_rows == 0:
        return None
    path = table_dir(root, table) / f"campaign={campaign}" / f"part-{uuid.uuid4().hex}.parquet"
    tmp = _write_tmp(arrow, path, root)
    try:
        _mark(root)
        _commit([(tmp, path)])
    except BaseException:
        _unlink(tmp)
        raise
    return path


def _mark(root) -> None:
    """ensure_marker, as a write failure (StoreWriteError) if the root cannot take it."""
    try:
        ensure_marker(root)
    except OSError as exc:
        raise StoreWriteError(f"cannot write {MARKER} in store.root={str(root)!r}: {exc.strerror}; nothing "
                              "was kept: fix the fault and re-run the same command to finish") from None


@contextmanager
def campaign_lock(root: str | os.PathLike, campaign: str) -> Iterator[None]:
    """Exclusive lock of one campaign's writers (fcntl; released if the process dies)."""
    folder = Path(root) / LOCK_DIR
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd = os.open(folder / f"campaign={campaign}.lock", os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as exc:
        raise StoreWriteError(f"store.root={str(root)!r} is not writable: {exc.strerror}") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)


@dataclass(frozen=True)
class Written:
    """What one write_tables call stored: its part files and the runs it left out as already stored."""

    paths: list[Path]
    skipped_runs: int


def load_writer() -> None:
    """Import what a process's first write imports on first use: pyarrow.compute, which Table.cast loads (0.12 s).
    abm run calls it on its writer thread while the first batch runs, not after the last one (its only write when
    n_seeds <= store.write_runs)."""
    import pyarrow.compute  # noqa: F401


def write_tables(root: str | os.PathLike, campaign: str, tables: dict[str, pl.DataFrame],
                 skip_stored: bool = True) -> Written:
    """Write the tables of one batch as parts of one batch id; `runs` is renamed in last, so a run
    counts as stored only when all its rows are. With `skip_stored`, runs whose id is already stored
    for the campaign (by this or another process) are left out: every run is stored exactly once.
    A failed write removes this batch's temporaries and raises StoreWriteError (nothing visible)."""
    check_campaign(campaign)
    batch = uuid.uuid4().hex
    meta = {schemas.META_BATCH: batch.encode()}
    order = sorted(tables, key=lambda t: t == "runs")
    skipped = 0
    with campaign_lock(root, campaign):
        if skip_stored and "runs" in tables:
            batch_ids = tables["runs"]["run_id"].unique(maintain_order=True).to_list()
            stored = stored_among(root, campaign, batch_ids)
            new_ids = [r for r in batch_ids if r not in stored]
            if len(new_ids) < tables["runs"].height:
                skipped = tables["runs"].height - len(new_ids)
                keep = pl.Series(new_ids, dtype=pl.String)
                tables = {t: (df.filter(pl.col("run_id").is_in(keep.implode())) if t in RUN_TABLES else df)
                          for t, df in tables.items()}
                tables["runs"] = tables["runs"].unique(subset=["run_id"], keep="first", maintain_order=True)
        pairs: list[tuple[Path, Path]] = []
        try:
            for t in order:
                arrow = _arrow(t, tables[t], meta)
                if arrow.num_rows == 0:
                    continue
                path = table_dir(root, t) / f"campaign={campaign}" / f"part-{batch}.parquet"
                pairs.append((_write_tmp(arrow, path, root), path))
        except BaseException:
            for tmp, _ in pairs:
                _unlink(tmp)
            raise
        try:
            if pairs:
                _mark(root)
            _commit(pairs)
        except StoreWriteError:
            for tmp, _ in pairs:
                _unlink(tmp)
            raise
        except OSError as exc:
            for tmp, _ in pairs:
                _unlink(tmp)
            raise StoreWriteError(f"cannot rename a part into store.root={str(root)!r}: {exc.strerror}") from None
    return Written([p for _, p in pairs], skipped)
