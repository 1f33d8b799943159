"""Looking after a results store: info, verify, repair, compact (the `abm store` verb).

Every verb first recognises the root as a store (`recognise`: the marker `abm-store.json`, or only
store folders in it) and works on a store whose every part is bad.

- `info`: per table and campaign, the rows, runs, parts, bytes and schema versions a reader sees.
- `verify`: checks every part's checksum and reads it in full with the store's reader; lists
  unreadable (zero-byte, truncated, not Parquet), corrupt (checksum), foreign, retyped and newer
  files, links out of the store, duplicate run ids, stored runs that lack robots or decisions rows,
  and the leftovers that readers ignore (parts of a batch whose writer died before its commit or
  whose runs part is bad, of an unfinished compaction, parts a finished compaction superseded,
  stale temporaries).
- `repair`: per campaign, under the compaction lock and the writers' lock, moves every bad or
  left-over file to `<root>/_quarantine/<stamp>/` (same relative path) with the whole batch of a
  bad part (runs first: its runs are then not stored, and a resume runs them again), and takes
  runs with missing rows out of every table; a `NOTE.md` lists each move before it is made; never
  deletes, never moves what is outside the table folders. Parts of a newer abm stay where they are.
- `compact`: rewrites a campaign's parts of each table into few large ones, keeping one copy of
  every run. The new parts carry the list of parts they supersede; readers switch to them when the
  last one is renamed into place, so a kill at any moment leaves a readable store with no run lost
  or doubled. Superseded parts are deleted after the switch (a later compaction finishes that); a
  campaign already compacted is left as it is.
"""

from __future__ import annotations

import fcntl
import json
import os
import re
import time
import uuid
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import polars as pl
import pyarrow as pa
import pyarrow.parquet as pq

from abm.store import schemas
from abm import store
from abm.store.schemas import ROW_KEYS, RUN_TABLES, SCHEMAS

STALE_TMP_S = 600.0  # a temporary older than this belongs to no live writer


@dataclass(frozen=True)
class Problem:
    kind: str  # unreadable | foreign | newer | duplicate | uncommitted | unfinished_compaction | superseded | stale_tmp
    path: Path | None
    detail: str
    table: str = ""
    campaign: str = ""

    def line(self, root: Path) -> str:
        where = str(self.path.relative_to(root)) if self.path is not None else f"{self.table}/campaign={self.campaign}"
        return f"{self.kind:<22} {where}: {self.detail}"


# ------------------------------------------------------------------ what is a store
STORE_ENTRIES = {*SCHEMAS, store.LOCK_DIR, store.QUARANTINE_DIR, store.MARKER}


def _store_entry(name: str) -> bool:
    return name in STORE_ENTRIES or name.startswith((".probe-", f".{store.MARKER}."))


def recognise(root: str | os.PathLike) -> Path:
    """The root, if it is a store: it has the marker `abm-store.json`, or (a store written before the
    marker) holds nothing but store folders. Anything else (a project folder, `.`, a home) is refused
    with one line before any verb reads or moves a file in it."""
    root = store.check_root(root)
    if not root.is_dir():
        raise store.StoreError(f"store.root={str(root)!r} is not a folder: name an existing store folder")
    if store.read_marker(root) is not None:
        return root
    others = sorted(e.name for e in root.iterdir() if not _store_entry(e.name))
    if others:
        shown = ", ".join(repr(n) for n in others[:3]) + (f" and {len(others) - 3} more" if len(others) > 3 else "")
        raise store.StoreError(f"store.root={str(root)!r} is not an abm store: it has no {store.MARKER} and holds "
                               f"{shown}, which no store holds; name the store's own folder (default outputs/store)")
    return root


def _check_not_newer(root: Path) -> None:
    """Repair and compact refuse a store marked by a newer abm: it may hold files this one does not know."""
    marker = store.read_marker(root)
    if marker is not None and int(marker["schema_version"]) > schemas.SCHEMA_VERSION:
        raise store.NewerStoreError(f"store.root={str(root)!r} was written by an abm of schema version "
                                    f"{marker['schema_version']}, this abm knows up to {schemas.SCHEMA_VERSION}: "
                                    "upgrade abm to repair or compact it")


# ------------------------------------------------------------------ reading every part, bad ones included
def _bad(exc: store.StoreError) -> tuple[str, str]:
    """(problem kind, detail) of an inspect_part failure."""
    if isinstance(exc, store.NewerStoreError):
        return "newer", str(exc)
    if isinstance(exc, store.BadPartError):
        return ("unreadable" if exc.reason.startswith(("is unreadable", "cannot be read")) else "foreign"), exc.reason
    return "foreign", str(exc).split("; ")[0]


def _read_full(path: Path, table: str, campaign: str, rows: int) -> str | None:
    """None if the whole part reads with the store's own reader and has its footer's row count, else why not."""
    try:
        n = store.scan_files([path], table, campaign).collect().height
    except Exception as exc:  # noqa: BLE001 - whatever the reader raises on a damaged file is the finding
        return (str(exc).splitlines() or [type(exc).__name__])[0][:200]
    if n != rows:
        return f"{n} rows read, its footer says {rows}"
    return None


def _check_part(root: Path, f: Path, table: str, camp: str, full: bool, notes: list[str]):
    """(Part, None) for a good part, (None, Problem) for a bad one; with `full` its checksum and data too."""
    try:
        part = store.inspect_part(f, table, root)
    except store.StoreError as exc:
        kind, detail = _bad(exc)
        return None, Problem(kind, f, detail, table, camp)
    if not full:
        return part, None
    try:
        carried, actual = store.checksum_of(f)
    except (OSError, ValueError, pa.ArrowException) as exc:
        return None, Problem("unreadable", f, f"cannot be read ({exc})", table, camp)
    if carried is None:
        notes.append(f"no checksum   {f.relative_to(root)}: written before parts carried one; read in full instead")
    elif carried != actual:
        return None, Problem("corrupt", f, f"its bytes do not match its checksum (changed since written: {actual[:19]}"
                             f"... against {carried[:19]}...)", table, camp)
    why = _read_full(f, table, camp, part.rows)
    if why is not None:
        return None, Problem("unreadable", f, f"data pages do not read ({why})", table, camp)
    return part, None


def _committed(runs_parts: list[store.Part]) -> set[tuple[str, str]]:
    """(campaign, batch) of every batch whose runs part is among the good `runs_parts` (or was compacted)."""
    _, superseded = store._resolve(runs_parts)
    out = {(p.campaign, p.batch) for p in runs_parts if p.batch}
    for camp, name in superseded:
        m = store._PART_RE.match(name)
        if m:
            out.add((camp, m.group(1)))
    return out


@dataclass
class _Scan:
    """What verify found: the problems and, per table, the good parts and the visible ones among them."""

    problems: list[Problem]
    good: dict[str, list[store.Part]]
    visible: dict[str, list[store.Part]]


def _scan(root: Path, full: bool, campaign: str | None, notes: list[str]) -> _Scan:
    problems: list[Problem] = []
    now = time.time()
    if campaign is None:
        for entry in sorted(root.iterdir()):
            if not _store_entry(entry.name):
                notes.append(f"outside       {entry.name}: not a store table; left alone (abm never moves "
                             "what is outside the table folders)")
    good: dict[str, list[store.Part]] = {}
    visible: dict[str, list[store.Part]] = {}
    for table in ["runs"] + [t for t in SCHEMAS if t != "runs"]:  # runs first: the other tables' commit point
        folder = store.table_dir(root, table)
        good[table], visible[table] = [], []
        if folder.is_symlink() and not store.inside(root, folder):
            problems.append(Problem("link_out", folder, f"a link out of the store (to {os.path.realpath(folder)!r}); "
                                    "never followed, left alone: replace it with the table's folder", table))
            continue
        if not folder.is_dir():
            continue
        subs = sorted(folder.iterdir()) if campaign is None else [folder / f"campaign={campaign}"]
        for sub in subs:
            if campaign is not None and not (sub.is_dir() or sub.is_symlink()):
                continue
            if sub.is_symlink() and not store.inside(root, sub):
                problems.append(Problem("link_out", sub, f"a link out of the store (to {os.path.realpath(sub)!r}); "
                                        "never followed, left alone", table, sub.name.split("=", 1)[-1]))
                continue
            if not (sub.is_dir() and sub.name.startswith("campaign=")):
                problems.append(Problem("foreign", sub, f"not a campaign folder of table {table!r}", table))
                continue
            camp = sub.name.split("=", 1)[1]
            for f in sorted(sub.iterdir()):
                if f.is_symlink() and not store.inside(root, f):
                    problems.append(Problem("link_out", f, f"a link out of the store (to {os.path.realpath(f)!r}); "
                                            "not followed", table, camp))
                elif f.name.endswith(".tmp") and f.name.startswith("."):
                    if now - f.lstat().st_mtime > STALE_TMP_S:
                        problems.append(Problem("stale_tmp", f, "temporary of a writer that did not finish", table, camp))
                elif not (f.is_file() and store._PART_RE.match(f.name)):
                    problems.append(Problem("foreign", f, "not a part file (part-<id>.parquet)", table, camp))
                else:
                    part, prob = _check_part(root, f, table, camp, full, notes)
                    if prob is not None:
                        problems.append(prob)
                    else:
                        good[table].append(part)
        parts = good[table]
        vis, superseded = store._resolve(parts)
        complete = store._complete_compactions(parts)
        vis_names = {(p.campaign, p.name) for p in vis}
        for p in parts:
            if (p.campaign, p.name) in vis_names:
                continue
            if (p.campaign, p.name) in superseded:
                problems.append(Problem("superseded", p.path, "replaced by a finished compaction; ignored by readers",
                                        table, p.campaign))
            elif p.compaction and (p.campaign, p.compaction["id"]) not in complete:
                problems.append(Problem("unfinished_compaction", p.path, "part of a compaction that did not finish; "
                                        "ignored by readers", table, p.campaign))
        if table in RUN_TABLES and table != "runs":  # a newer abm's runs part commits its batch too
            committed = _committed(good["runs"]) | {
                (p.campaign, m.group(1)) for p in problems if p.kind == "newer" and p.table == "runs"
                and (m := store._PART_RE.match(p.path.name))}
            kept = []
            for p in vis:
                if p.batch is not None and (p.campaign, p.batch) not in committed:
                    problems.append(Problem("uncommitted", p.path, "its batch has no good runs part (writer stopped "
                                            "before its commit, or its runs part is bad); ignored by readers",
                                            table, p.campaign))
                else:
                    kept.append(p)
            vis = kept
        visible[table] = vis
        if table == "runs":
            problems += _duplicates(root, vis)
    # a table or campaign folder that is not followed hides rows: its runs are not judged incomplete
    blind = {p.campaign or "*" for p in problems if p.kind == "link_out" and p.table in RUN_TABLES}
    problems += _incomplete(root, visible, blind)
    return _Scan(problems, good, visible)


def _incomplete_ids(runs: list[store.Part], robots: list[store.Part], decisions: list[store.Part],
                    series: list[store.Part]) -> list[str]:
    """The stored runs with rows missing from `robots` (a run has n_robots of them), `decisions` (as many as its
    robots' n_decisions add up to) or `series` (runs.series_rows, where recorded): what a lost part that held
    many runs leaves behind."""
    return (store.frame_of(runs, "runs").select("run_id", "n_robots", "series_rows").unique("run_id")
            .join(store.frame_of(robots, "robots").group_by("run_id")
                  .agg(pl.len().alias("n_rob"), pl.col("n_decisions").sum().alias("n_dec_expected")),
                  on="run_id", how="left")
            .join(store.frame_of(decisions, "decisions").group_by("run_id").agg(pl.len().alias("n_dec")),
                  on="run_id", how="left")
            .join(store.frame_of(series, "series").group_by("run_id").agg(pl.len().alias("n_ser")),
                  on="run_id", how="left")
            .with_columns(pl.col("n_rob", "n_dec", "n_dec_expected", "n_ser").fill_null(0))
            .filter((pl.col("n_rob") != pl.col("n_robots")) | (pl.col("n_dec") != pl.col("n_dec_expected"))
                    | (pl.col("series_rows").is_not_null() & (pl.col("n_ser") != pl.col("series_rows"))))
            .collect()["run_id"].to_list())


def _incomplete(root: Path, visible: dict[str, list[store.Part]], blind: set[str]) -> list[Problem]:
    """A problem per campaign with stored runs that lack rows (`_incomplete_ids`)."""
    out = []
    if "*" in blind:
        return []
    camps = sorted({p.campaign for p in visible.get("runs", [])} - blind)
    for camp in camps:
        parts = {t: [p for p in visible.get(t, []) if p.campaign == camp] for t in RUN_TABLES}
        ids = _incomplete_ids(parts["runs"], parts["robots"], parts["decisions"], parts["series"])
        if ids:
            out.append(Problem("incomplete_runs", None, f"{len(ids)} stored run(s) lack rows in robots, decisions "
                               f"or series (first: {ids[0]}); repair takes them out of the store so that a resume "
                               "runs them again", "runs", camp))
    return out


def verify(root: str | os.PathLike, full: bool = True, campaign: str | None = None,
           notes: list[str] | None = None) -> list[Problem]:
    """Every problem of the store (module docstring); `full` checks every part's checksum and reads its
    data, not only its footer. Works on a store whose every part is bad. `notes` gets what is not a
    problem but worth a line (parts without checksum, entries outside the table folders)."""
    root = Path(root)
    if not root.is_dir():
        return []
    return _scan(root, full, campaign, notes if notes is not None else []).problems


def _duplicates(root: Path, visible: list[store.Part]) -> list[Problem]:
    out = []
    by_camp: dict[str, list[store.Part]] = {}
    for p in visible:
        by_camp.setdefault(p.campaign, []).append(p)
    for camp, parts in by_camp.items():
        seen: dict[str, Path] = {}
        for p in sorted(parts, key=lambda p: (p.path.stat().st_mtime_ns, p.name)):  # the later copy is the duplicate
            ids = pq.read_table(p.path, columns=["run_id"]).column(0).to_pylist()
            dup = [r for r in ids if r in seen]
            within = len(ids) - len(set(ids))
            if dup or within:
                first = seen[dup[0]] if dup else p.path
                out.append(Problem("duplicate", p.path, f"{len(dup) + within} of its {len(ids)} run ids are stored "
                                   f"before (first: {dup[0] if dup else 'within this part'} in "
                                   f"{first.relative_to(root)})", "runs", camp))
            for r in ids:
                seen.setdefault(r, p.path)
    return out


# ------------------------------------------------------------------ info
# what polars raises on a part whose pages do not decode: an error, or (polars 2.2, a flipped byte in a page, at
# random as its decoding tasks interleave) a panic of its engine, which Python sees as a BaseException
UNDECODABLE = (pl.exceptions.PolarsError, pl.exceptions.PanicException, OSError)


def _run_figures(parts: list[store.Part], table: str) -> tuple[int, str]:
    """The distinct runs of `parts` and (table runs) their model versions, as `info` lists them."""
    lf = store.frame_of(parts, table)
    runs = lf.select(pl.col("run_id").n_unique()).collect().item()
    if table != "runs":
        return runs, ""
    return runs, ",".join(str(v) for v in sorted(lf.select(pl.col("model_version").unique())
                                                 .collect()["model_version"].to_list()))


def _decodes(part: store.Part, table: str) -> bool:
    try:
        _run_figures([part], table)
    except UNDECODABLE:
        return False
    return True


def info(root: str | os.PathLike) -> pl.DataFrame:
    """One row per (table, campaign): what a reader sees, plus files readers ignore. Bad parts count as
    ignored (`abm store verify` names them): info works on a store whose every part is bad."""
    root = Path(root)
    scan = _scan(root, False, None, [])
    rows = []
    for table in SCHEMAS:
        if not store.table_dir(root, table).is_dir() or (store.table_dir(root, table).is_symlink()
                                                        and not store.inside(root, store.table_dir(root, table))):
            continue
        files: dict[str, int] = {}
        for sub in store.table_dir(root, table).glob("campaign=*"):
            if sub.is_dir() and store.inside(root, sub):
                files[sub.name.split("=", 1)[1]] = sum(1 for f in sub.glob("part-*.parquet"))
        for camp in sorted(files):
            visible = [p for p in scan.visible[table] if p.campaign == camp]
            runs = None
            models = ""
            if table in RUN_TABLES and visible:
                try:
                    runs, models = _run_figures(visible, table)
                except UNDECODABLE:  # a page that does not decode (info reads no checksum):
                    visible = [p for p in visible if _decodes(p, table)]  # that part counts as ignored
                    runs, models = _run_figures(visible, table)
            rows.append(dict(table=table, campaign=camp, rows=sum(p.rows for p in visible), runs=runs,
                             parts=len(visible), ignored_parts=files[camp] - len(visible),
                             bytes=sum(p.bytes for p in visible),
                             schema_versions=",".join(str(v) for v in sorted({p.version for p in visible})),
                             model_versions=models))
    return pl.DataFrame(rows, schema={"table": pl.String, "campaign": pl.String, "rows": pl.Int64, "runs": pl.Int64,
                                      "parts": pl.Int64, "ignored_parts": pl.Int64, "bytes": pl.Int64,
                                      "schema_versions": pl.String, "model_versions": pl.String})


def format_info(df: pl.DataFrame, root) -> str:
    lines = [f"store {str(root)!r} (this abm writes schema version {schemas.SCHEMA_VERSION})"]
    if df.height == 0:
        return lines[0] + ": empty"
    head = f"{'table':<11} {'campaign':<24} {'rows':>10} {'runs':>8} {'parts':>6} {'ignored':>7} {'MB':>9}  schema  model"
    lines.append(head)
    for r in df.iter_rows(named=True):
        runs = "" if r["runs"] is None else str(r["runs"])
        lines.append(f"{r['table']:<11} {r['campaign']:<24} {r['rows']:>10} {runs:>8} {r['parts']:>6} "
                     f"{r['ignored_parts']:>7} {r['bytes'] / 1e6:>9.3f}  {r['schema_versions']:<6}  {r['model_versions']}")
    lines.append(f"total: {df['rows'].sum()} rows in {df['parts'].sum()} parts, {df['bytes'].sum() / 1e6:.3f} MB"
                 + (f"; {df['ignored_parts'].sum()} ignored parts: `abm store verify` says why"
                    if df["ignored_parts"].sum() else ""))
    return "\n".join(lines)


# ------------------------------------------------------------------ locks
class CompactionBusy(store.StoreError):
    pass


def _compaction_lock(root: Path, campaign: str, what: str = "compact"):
    """Non-blocking lock of one campaign's compaction and repair (they exclude each other)."""
    folder = root / store.LOCK_DIR
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd = os.open(folder / f"campaign={campaign}.compact.lock", os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as exc:
        raise store.StoreWriteError(f"store.root={str(root)!r} is not writable ({exc.strerror}): `abm store "
                                    f"{what}` needs to lock campaign {campaign!r}") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise CompactionBusy(f"campaign={campaign!r}: an `abm store compact` or `abm store repair` of this "
                             "campaign is running; run this again when it has finished") from None
    return fd


@contextmanager
def admin_lock(root: Path, campaign: str, what: str):
    """What repair holds per campaign: the compaction lock (a compaction in flight makes it refuse) and
    the writers' lock (writers wait; repair never sees a batch between its renames)."""
    fd = _compaction_lock(root, campaign, what)
    try:
        with store.campaign_lock(root, campaign):
            yield
    finally:
        os.close(fd)


# ------------------------------------------------------------------ repair
BATCH_KINDS = {"unreadable", "foreign", "corrupt", "uncommitted"}  # a bad part takes its whole batch with it
_BATCH_NAME = re.compile(r"^part-[0-9a-f]{32}\.parquet$")  # write_tables' parts: part-<batch id>.parquet


def _batch_files(root: Path, campaign: str, name: str) -> list[Path]:
    """The parts of one batch in every run table, `runs` first: moving it first un-commits the batch."""
    out = []
    for t in ["runs"] + [t for t in RUN_TABLES if t != "runs"]:
        f = store.table_dir(root, t) / f"campaign={campaign}" / name
        if f.is_file() and not f.is_symlink():
            out.append(f)
    return out


class RepairError(store.StoreError):
    """Repair could not move or note what it meant to (read-only store, full disk): one line."""


def repair(root: str | os.PathLike) -> tuple[Path | None, list[tuple[Problem, list[Path]]], list[Problem]]:
    """Quarantine every bad or left-over file; returns (quarantine folder, moved, left alone).

    Per campaign, under the compaction lock and the writers' lock, it verifies again and then moves:
    a bad part of a batch with every part of its batch (the runs part first, so the batch's runs are
    un-committed and a resume runs them again), runs with missing rows out of every table (rewritten
    parts without them, as a compaction; the originals moved). The NOTE.md that lists the moves is
    written before the first move. Nothing outside the table folders is moved, nothing is deleted."""
    root = recognise(root)
    _check_not_newer(root)
    problems = verify(root)
    moved: list[tuple[Problem, list[Path]]] = []
    left: list[Problem] = []
    if not problems:
        return None, moved, left
    stamp = time.strftime("%Y%m%d-%H%M%S") + "-" + uuid.uuid4().hex[:6]
    qdir = root / store.QUARANTINE_DIR / stamp
    note = [f"# abm store repair {time.strftime('%Y-%m-%d %H:%M:%S')}", "",
            "Files moved here from the store (same relative paths); nothing was deleted.", ""]
    q = _Quarantine(root, qdir, note)
    loose = [p for p in problems if not p.campaign]
    for prob in loose:  # entries of a table folder that are no campaign folder: no campaign's lock covers them
        _settle(root, q, prob, moved, left, set())
    for camp in sorted({p.campaign for p in problems if p.campaign}):
        try:
            with admin_lock(root, camp, "repair"):
                probs = verify(root, campaign=camp)  # again, under the locks: a writer may have committed meanwhile
                done: set[Path] = {p.path for p in probs if p.kind == "newer"}  # a newer abm's: never moved
                for prob in sorted(probs, key=lambda p: p.kind == "incomplete_runs"):
                    _settle(root, q, prob, moved, left, done)
        except CompactionBusy as exc:
            left.append(Problem("busy", None, str(exc), "", camp))
    q.finish()
    return (qdir if q.started else None), moved, left


class _Quarantine:
    """Moves files into one quarantine folder; NOTE.md lists a move before the move is made."""

    def __init__(self, root: Path, qdir: Path, note: list[str]):
        self.root, self.qdir, self.note, self.started = root, qdir, note, False

    def _write_note(self, lines: list[str]) -> None:
        from abm.store.atomic import write_text

        try:
            self.qdir.mkdir(parents=True, exist_ok=True)
            write_text(self.qdir / "NOTE.md", "\n".join(lines) + "\n")
        except OSError as exc:
            raise RepairError(f"cannot write {str(self.qdir / 'NOTE.md')!r} ({exc.strerror}): nothing more was "
                              "moved; free space or make the store writable and run `abm store repair` again") from None
        self.started = True

    def move(self, files: list[Path], line: str) -> None:
        self.note.append(line)
        self._write_note(self.note)
        for f in files:
            dest = self.qdir / f.relative_to(self.root)
            try:
                dest.parent.mkdir(parents=True, exist_ok=True)
                os.replace(f, dest)
            except OSError as exc:
                raise RepairError(f"cannot move {str(f)!r} to {str(dest)!r} ({exc.strerror}): make the store "
                                  "writable and run `abm store repair` again") from None

    def finish(self) -> None:
        pass


def _settle(root: Path, q: _Quarantine, prob: Problem, moved: list, left: list, done: set[Path]) -> None:
    """Move what `prob` is about (with its batch where a run must stay whole), or leave it with a reason."""
    if prob.kind in ("newer", "link_out", "busy") or (prob.path is None and prob.kind != "incomplete_runs"):
        left.append(prob)
        return
    if prob.kind == "incomplete_runs":
        files = _take_out_incomplete(root, q, prob.campaign)
        moved.append((prob, files))
        return
    if prob.path in done and prob.kind != "newer":
        return
    files = [prob.path]
    if prob.kind == "duplicate":
        part = store.inspect_part(prob.path, "runs", root)
        ids = store._part_run_ids(part)
        others = set()
        for p in store.visible_parts(root, "runs", prob.campaign):
            if p.path != prob.path and p.path not in done:
                others |= store._part_run_ids(p)
        if not set(ids) <= others:  # partly new: keep it; compaction keeps one copy of each run
            left.append(Problem("duplicate", prob.path, prob.detail + "; partly new runs: run "
                                f"`abm store compact campaign={prob.campaign}` to keep one copy of each",
                                "runs", prob.campaign))
            return
        if part.batch:
            files = _batch_files(root, prob.campaign, prob.path.name)
    elif prob.kind in BATCH_KINDS and prob.table in RUN_TABLES and _BATCH_NAME.match(prob.path.name):
        files = _batch_files(root, prob.campaign, prob.path.name) or [prob.path]
        if prob.path not in files:
            files.append(prob.path)
    files = [f for f in files if f not in done and (f.exists() or f.is_symlink())]
    if not files:
        return
    q.move(files, f"- `{prob.path.relative_to(root)}` ({prob.kind}): {prob.detail}"
           + (f" (with its batch: {len(files)} files)" if len(files) > 1 else ""))
    done.update(files)
    moved.append((prob, files))


def _take_out_incomplete(root: Path, q: _Quarantine, campaign: str) -> list[Path]:
    """Take the campaign's runs with missing rows out of every run table: each part holding rows of them
    is rewritten without them as a one-part compaction that supersedes it (readers switch at the rename),
    and the original is then moved to the quarantine. `runs` goes last, so a kill in between leaves the
    runs still reported incomplete, never rows of a run without its run."""
    scan = _scan(root, False, campaign, [])
    bad = [p for p in scan.problems if p.kind == "incomplete_runs"]
    if not bad:
        return []
    v = scan.visible
    ids = _incomplete_ids(v.get("runs", []), v.get("robots", []), v.get("decisions", []), v.get("series", []))
    drop = pl.Series(ids, dtype=pl.String).implode()
    files: list[Path] = []
    for table in [t for t in RUN_TABLES if t != "runs"] + ["runs"]:
        for part in scan.visible.get(table, []):
            df = store.frame_of([part], table).collect()
            if not df["run_id"].is_in(drop).any():
                continue
            rest = df.filter(~pl.col("run_id").is_in(drop))
            cid = uuid.uuid4().hex[:12]
            q.move([], f"- `{part.path.relative_to(root)}`: rewritten without {df.height - rest.height} rows of "
                   f"{len(ids)} incomplete run(s) (new part part-c{cid}-0000.parquet); the original moved here")
            if rest.height:
                meta = {schemas.META_COMPACTION: json.dumps({"id": cid, "index": 0, "n_parts": 1,
                                                             "supersedes": [part.name]}).encode()}
                if part.batch:
                    meta[schemas.META_BATCH] = part.batch.encode()
                new = part.path.with_name(f"part-c{cid}-0000.parquet")
                store._commit([(store._write_tmp(store._arrow(table, rest, meta), new, root), new)])
            q.move([part.path], f"  moved `{part.path.relative_to(root)}`")
            files.append(part.path)
    return files


# ------------------------------------------------------------------ compact
@dataclass
class CompactResult:
    table: str
    parts_before: int
    rows_before: int
    parts_after: int
    rows_after: int
    seconds: float


def _leftovers(root: Path, table: str, campaign: str) -> list[Path]:
    """Superseded parts and parts of unfinished compactions: copies that readers ignore."""
    parts = [store.inspect_part(f, table, root) for f in store.part_files(root, table, campaign)]
    visible, superseded = store._resolve(parts)
    names = {p.name for p in visible}
    return [p.path for p in parts if p.name not in names and ((p.campaign, p.name) in superseded or p.compaction)]


def _compacted(visible: list[store.Part]) -> bool:
    """Whether these visible parts are already what a compaction makes: at most one part, or the parts of
    one compaction, at the current schema version (compacting them again would rewrite them for nothing)."""
    if any(p.version < schemas.SCHEMA_VERSION for p in visible):
        return False
    if len(visible) <= 1:
        return True
    ids = {p.compaction["id"] if p.compaction else None for p in visible}
    return None not in ids and len(ids) == 1


def compact_table(root: Path, table: str, campaign: str, target_rows: int) -> tuple[CompactResult, list[Path]] | None:
    """Write the compacted parts of one table (the last rename switches readers); returns the
    result and the files it made obsolete (deleted by the caller after the grace period)."""
    t0 = time.perf_counter()
    stale = _leftovers(root, table, campaign)
    visible = store.visible_parts(root, table, campaign)
    rows_before = sum(p.rows for p in visible)
    if not stale and _compacted(visible):
        return None
    cid = uuid.uuid4().hex[:12]
    # everything this compaction makes obsolete: the visible parts and the leftovers of earlier ones (their
    # superseded originals stay superseded once the parts that superseded them are deleted with this one)
    supersedes = [p.name for p in visible] + [f.name for f in stale]
    keys = ROW_KEYS.get(table)
    groups: list[list[store.Part]] = [[]]  # consecutive parts of about target_rows rows: one new part each
    for p in visible:
        if groups[-1] and sum(q.rows for q in groups[-1]) + p.rows > target_rows:
            groups.append([])
        groups[-1].append(p)
    n = len(groups)
    folder = store.table_dir(root, table) / f"campaign={campaign}"
    seen_runs: set[str] = set()
    rows_after = 0
    for i, group in enumerate(groups):
        df = pl.DataFrame(schema=store.frame_of([], table).collect_schema())
        if group:
            index = {str(p.path): k for k, p in enumerate(group)}
            df = (store.frame_of(group, table).with_columns(pl.lit(0).alias("_part")).collect()
                  if len(group) == 1 else
                  store.scan_files([p.path for p in group], table, campaign, include_file_paths="_file").collect())
            if "_file" in df.columns:
                df = df.with_columns(pl.col("_file").replace_strict(index, return_dtype=pl.Int64).alias("_part")
                                     ).drop("_file")
                df = store.fill_defaults(df, table, min(p.version for p in group))
            if keys is not None:  # a run stored twice keeps the rows of its first part
                if seen_runs:
                    df = df.filter(~pl.col("run_id").is_in(pl.Series(sorted(seen_runs), dtype=pl.String).implode()))
                df = (df.filter(pl.col("_part") == pl.col("_part").min().over("run_id"))
                        .unique(subset=list(keys), keep="first", maintain_order=True))
                seen_runs.update(df["run_id"].unique().to_list())
            df = df.drop("_part")
        meta = {schemas.META_COMPACTION: json.dumps({"id": cid, "index": i, "n_parts": n,
                                                     "supersedes": supersedes}).encode()}
        arrow = store._arrow(table, df, meta)
        path = folder / f"part-c{cid}-{i:04d}.parquet"
        tmp = store._write_tmp(arrow, path, root)
        try:
            store._commit([(tmp, path)])  # the last one switches readers
        except OSError as exc:  # a read-only store, a full disk: readers still see the parts as they were
            store._unlink(tmp)
            raise store.StoreWriteError(f"cannot write compacted part {str(path)!r} ({exc.strerror or exc}): the "
                                        "campaign's parts are unchanged for readers; make the store writable and "
                                        "run `abm store compact` again") from None
        rows_after += arrow.num_rows
    obsolete = [p.path for p in visible] + stale
    return CompactResult(table, len(visible), rows_before, n, rows_after, time.perf_counter() - t0), obsolete


# the temporary of a compacted part: .part-c<12 hex>-<4 digits>.parquet.<32 hex>.tmp (a writer's has no '-')
_COMPACTION_TMP = re.compile(r"^\.part-c[0-9a-f]{12}-\d{4}\.parquet\.[0-9a-f]{32}\.tmp$")


def compact(root: str | os.PathLike, campaign: str, target_rows: int = 2_000_000,
            grace_s: float = 2.0, tables=None) -> list[CompactResult]:
    """Compact every table of `campaign` (module docstring)."""
    root = recognise(root)
    _check_not_newer(root)
    store.check_campaign(campaign)
    if not any(store.part_files(root, t, campaign) for t in SCHEMAS if store.table_dir(root, t).is_dir()):
        raise store.StoreError(f"campaign={campaign!r} has no parts in store.root={str(root)!r}")
    fd = _compaction_lock(root, campaign)
    try:
        store._mark(root)
        for table in SCHEMAS:  # temporaries of killed compactions (a live one would hold the lock), and only
            folder = store.table_dir(root, table) / f"campaign={campaign}"  # those: a writer's may start with c
            for tmp in folder.glob(".part-c*.tmp"):
                if _COMPACTION_TMP.match(tmp.name):
                    store._unlink(tmp)
        out, obsolete = [], []
        for table in tables or [t for t in SCHEMAS if t != "runs"] + ["runs"]:
            if store.table_dir(root, table).is_dir():
                r = compact_table(root, table, campaign, target_rows)
                if r is not None:
                    out.append(r[0])
                    obsolete += r[1]
        if obsolete and grace_s > 0:  # readers that listed the old sets just before the switch finish
            time.sleep(grace_s)
        for f in obsolete:
            store._unlink(f)
        for folder in {f.parent for f in obsolete}:
            store._fsync_dir(folder)
        return out
    finally:
        os.close(fd)
