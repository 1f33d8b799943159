"""`abm store info|verify|repair|compact`: bad parts found and quarantined, compaction atomic under kill -9."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import polars as pl
import pyarrow.parquet as pq
import pytest

from abm import api
from abm.store import schemas
from abm import store
from abm.store import admin as store_admin
from conftest import abm_here, make_cfg

FIXTURE = Path(__file__).parent / "data" / "store_v1"
ABM = str(Path(sys.executable).with_name("abm"))
N_RUNS = 300


def _abm(*args, cwd, **kw):
    env = dict(os.environ, NUMBA_NUM_THREADS="2")
    return subprocess.run([ABM, *args], capture_output=True, text=True, cwd=cwd, env=env, timeout=300, **kw)


def _split_by_run(tables: dict[str, pl.DataFrame]) -> list[dict[str, pl.DataFrame]]:
    ids = tables["runs"]["run_id"].to_list()
    return [{t: df.filter(pl.col("run_id") == r) for t, df in tables.items()} for r in ids]


@pytest.fixture(scope="module")
def many_parts(tmp_path_factory) -> Path:
    """A campaign of N_RUNS short runs, each written by its own batch (N_RUNS parts per table). Set-up only: its
    writes skip fsync (1,800 of them, seconds of waiting on the disk; the tests read it or work on a copy)."""
    root = tmp_path_factory.mktemp("many") / "store"
    cfg = make_cfg(duration_s=5.0)
    tables = api.run_batch(cfg, list(range(N_RUNS)))
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(os, "fsync", lambda fd: None)
        for one in _split_by_run(tables):
            store.write_tables(root, "c", one)
    return root


def _snapshot(root: Path, campaign: str = "c") -> dict[str, pl.DataFrame]:
    keys = {"runs": ["run_id"], "robots": ["run_id", "robot"], "decisions": ["run_id", "robot", "t_s"]}
    return {t: store.scan(root, t, campaign).collect().drop("wall_s", strict=False).sort(k) for t, k in keys.items()}


def _assert_same(a: dict, b: dict) -> None:
    for t in a:
        assert a[t].equals(b[t]), t


def test_info_counts_what_readers_see(many_parts, capsys, monkeypatch):
    df = store_admin.info(many_parts)
    runs = df.filter(pl.col("table") == "runs").row(0, named=True)
    assert (runs["rows"], runs["runs"], runs["parts"], runs["ignored_parts"]) == (N_RUNS, N_RUNS, N_RUNS, 0)
    assert runs["schema_versions"] == str(schemas.SCHEMA_VERSION) and runs["bytes"] == sum(
        f.stat().st_size for f in (many_parts / "runs" / "campaign=c").glob("*.parquet"))
    monkeypatch.chdir(many_parts.parent)  # `abm store info` in this process
    code, out, err = abm_here(capsys, "store", "info", f"store.root={many_parts}")
    assert code == 0 and "runs" in out and f"{N_RUNS}" in out, err


def test_verify_and_repair_find_and_quarantine_bad_parts(tmp_path):
    root = tmp_path / "store"
    shutil.copytree(FIXTURE, root)
    assert store_admin.verify(root) == []
    before = {p: p.read_bytes() for p in root.rglob("*.parquet")}
    truncated = sorted((root / "robots" / "campaign=fixture_eval").glob("*.parquet"))[0]
    truncated.write_bytes(before[truncated][:-100])
    foreign = root / "runs" / "campaign=fixture" / "notes.csv"
    foreign.write_text("a,b\n")
    misplaced = root / "decisions" / "campaign=fixture" / "part-misplaced.parquet"  # a runs part, wrong table
    shutil.copy(sorted((root / "runs" / "campaign=fixture").glob("*.parquet"))[0], misplaced)
    dup = root / "runs" / "campaign=fixture" / "part-copy.parquet"  # the same runs once more
    shutil.copy(sorted((root / "runs" / "campaign=fixture").glob("*.parquet"))[0], dup)
    found = {(p.kind, p.path.name if p.path else p.campaign) for p in store_admin.verify(root)}
    # the truncated robots part (a version-1 part of no batch) held rows of runs that stay stored: incomplete
    assert found == {("unreadable", truncated.name), ("foreign", "notes.csv"), ("incomplete_runs", "fixture_eval"),
                     ("foreign", "part-misplaced.parquet"), ("duplicate", "part-copy.parquet")}, found
    lost = set(pq.read_table(sorted((FIXTURE / "robots" / "campaign=fixture_eval").glob("*.parquet"))[0])["run_id"]
               .to_pylist())
    p = _abm("store", "verify", f"store.root={root}", cwd=tmp_path)
    assert p.returncode == 1 and "5 problem(s)" in p.stdout and p.stdout.count("\n") == 7, p.stdout
    assert "no checksum: 17 part(s)" in p.stdout  # the fixture's parts, written before checksums

    p = _abm("store", "repair", f"store.root={root}", cwd=tmp_path)
    assert p.returncode == 0, p.stdout + p.stderr
    assert store_admin.verify(root) == []
    q = next((root / "_quarantine").iterdir())
    note = (q / "NOTE.md").read_text()
    for f in (truncated, foreign, misplaced, dup):
        moved = q / f.relative_to(root)
        assert moved.is_file() and not f.exists() and f.name in note
    assert (q / truncated.relative_to(root)).read_bytes() == before[truncated][:-100]  # moved, not rewritten
    assert store.scan(root, "runs", "fixture").collect().height == 3  # every run of the other campaign once
    runs = store.scan(root, "runs", "fixture_eval").collect()["run_id"]
    assert runs.len() == 8 - len(lost) and runs.n_unique() == runs.len() and not lost & set(runs)  # whole or absent
    assert _abm("store", "verify", f"store.root={root}", cwd=tmp_path).returncode == 0


def test_uncommitted_batches_are_invisible_and_repaired(tmp_path):
    root = tmp_path / "store"
    tables = api.run_batch(make_cfg(duration_s=5.0), [0, 1])
    store.write_tables(root, "c", tables)
    orphan = {t: df for t, df in api.run_batch(make_cfg(duration_s=5.0), [2]).items()}
    store.write_tables(root, "c", orphan)
    runs_part = [p for p in store.visible_parts(root, "runs", "c") if p.rows == 1][0].path
    runs_part.unlink()  # as if the writer died before renaming its runs part in
    assert store.scan(root, "robots", "c").collect().height == 2 * 4  # its robots rows are not visible
    kinds = sorted(p.kind for p in store_admin.verify(root))
    assert kinds == ["uncommitted", "uncommitted"]  # robots and decisions parts of that batch
    store_admin.repair(root)
    assert store_admin.verify(root) == []


def test_compact_rewrites_parts_and_keeps_every_run_once(many_parts, tmp_path, capsys, monkeypatch):
    """`abm store compact` in this process (the real processes: the kill -9 and readers tests below)."""
    root = tmp_path / "store"
    shutil.copytree(many_parts, root)
    shutil.copy(next((root / "runs" / "campaign=c").glob("*.parquet")),
                root / "runs" / "campaign=c" / "part-dup.parquet")  # one run stored twice (a v1-style copy)
    before = _snapshot(root)
    assert store.scan(root, "runs", "c").collect().height == N_RUNS + 1
    monkeypatch.chdir(tmp_path)
    code, out, err = abm_here(capsys, "store", "compact", f"store.root={root}", "campaign=c", "grace_s=0")
    assert code == 0, err
    assert "parts    301 -> 1" in out
    for t in ("runs", "robots", "decisions"):
        assert len(list((root / t / "campaign=c").glob("*.parquet"))) == 1, t
    after = _snapshot(root)
    assert after["runs"].height == N_RUNS and after["runs"]["run_id"].n_unique() == N_RUNS
    _assert_same({t: before[t].unique(maintain_order=True) for t in before}, after)
    assert store_admin.verify(root) == []
    code, out, _ = abm_here(capsys, "store", "compact", f"store.root={root}", "campaign=c")
    assert code == 0 and "nothing to do" in out


# A real `abm store compact` (the console script's path) that SIGKILLs itself at one chosen moment:
# "commit TABLE I" just before the I-th compacted part of TABLE is renamed in (its temporary written, the parts
# before it committed); "grace" in the grace period (every table switched, nothing deleted); "delete I" just
# before the I-th obsolete part is deleted.
_KILLED_AT = """
import os, signal, sys, time
from abm import store
from abm.cli import console
from abm.store import admin
moment, at = sys.argv[1], sys.argv[2]
n_unlinks = [0]
def die():
    os.kill(os.getpid(), signal.SIGKILL)
commit, unlink = store._commit, store._unlink
def _commit(pairs):
    path = pairs[-1][1]
    if moment == "commit" and path.parent.parent.name == at.split()[0] and path.name.endswith(
            "-%04d.parquet" % int(at.split()[1])):
        die()
    commit(pairs)
def _unlink(path):
    if moment == "delete" and not path.name.startswith("."):
        n_unlinks[0] += 1
        if n_unlinks[0] == int(at):
            die()
    unlink(path)
class _Time:
    def __getattr__(self, name):
        return getattr(time, name)
    def sleep(self, s):
        if moment == "grace":
            die()
        time.sleep(s)
store._commit, store._unlink, admin.time = _commit, _unlink, _Time()
sys.argv = ["abm", *sys.argv[3:]]
console()
"""


@pytest.fixture(scope="module")
def few_parts(tmp_path_factory) -> Path:
    """40 runs, one batch (one part per table) each, written without fsync (set-up only)."""
    root = tmp_path_factory.mktemp("few") / "store"
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(os, "fsync", lambda fd: None)
        for one in _split_by_run(api.run_batch(make_cfg(duration_s=5.0), list(range(40)))):
            store.write_tables(root, "c", one)
    return root


def test_compact_survives_kill_9_in_every_phase(few_parts, tmp_path):
    """Kill -9 `abm store compact` once in each phase of a compaction, one after the other on the same store
    (8 robots parts, 4 decisions parts, 2 runs parts of 20 rows each; tables in that order): half-way through
    the robots parts (an unfinished compaction), between two tables (robots switched, decisions not), half-way
    through the runs parts, in the grace period (every table switched, nothing deleted), half-way through the
    deletion of the obsolete parts, before the first compacted part is renamed in (its temporary on disk).
    The process kills itself at that point (module's `_KILLED_AT`), so the phase is hit by construction, and
    what each phase leaves is asserted. After each kill the store holds every run exactly once; a later
    compaction finishes and clears the killed ones' temporaries and leftovers."""
    root = tmp_path / "store"
    shutil.copytree(few_parts, root)
    expected = _snapshot(root)
    args = ["store", "compact", "campaign=c", "target_rows=20", "grace_s=0.3", f"store.root={root}"]
    env = dict(os.environ, NUMBA_NUM_THREADS="2")
    phases = [("commit", "robots 4", {"unfinished_compaction"}), ("commit", "decisions 0", {"superseded"}),
              ("commit", "runs 1", {"superseded", "unfinished_compaction"}), ("grace", "-", {"superseded"}),
              ("delete", "60", {"superseded"}), ("commit", "robots 0", {"temporary"})]
    for moment, at, left in phases:
        p = subprocess.run([sys.executable, "-c", _KILLED_AT, moment, at, *args], cwd=tmp_path, env=env,
                           capture_output=True, text=True, timeout=300)
        assert p.returncode == -signal.SIGKILL, (moment, at, p.stderr)
        _assert_same(expected, _snapshot(root))
        kinds = {q.kind for q in store_admin.verify(root, full=False)} | (
            {"temporary"} if list(root.rglob(".part-c*.tmp")) else set())
        assert left <= kinds, (moment, at, kinds)
    assert list(root.rglob(".part-c*.tmp"))  # the killed ones' temporaries
    assert _abm(*args, cwd=tmp_path).returncode == 0
    assert not [p for p in store_admin.verify(root) if p.kind != "stale_tmp"]
    _assert_same(expected, _snapshot(root))
    assert not list(root.rglob(".part-c*.tmp"))  # the last compaction cleared the killed ones' temporaries


def test_readers_during_a_compaction_see_the_old_or_the_new_set(many_parts, tmp_path):
    root = tmp_path / "store"
    shutil.copytree(many_parts, root)
    counts, errors = [], []
    stop = threading.Event()

    def read_loop():
        while not stop.is_set():
            try:
                counts.append(store.scan(root, "robots", "c").select(pl.len()).collect().item())
            except Exception as exc:  # noqa: BLE001 - any failure is what the test looks for
                errors.append(repr(exc))

    reader = threading.Thread(target=read_loop)
    reader.start()
    try:
        # grace_s: the default (2 s) a reader that listed the old set has to read it; 0.5 s was once too short
        # for this reader thread on a loaded machine (tests in parallel)
        p = _abm("store", "compact", f"store.root={root}", "campaign=c", "target_rows=200", "grace_s=2",
                 cwd=tmp_path)
    finally:
        stop.set()
        reader.join()
    assert p.returncode == 0, p.stderr
    assert errors == [] and len(counts) > 10
    assert set(counts) == {4 * N_RUNS}
    assert len(list((root / "robots" / "campaign=c").glob("*.parquet"))) == 6  # 1,200 rows / 200


def test_store_verb_bad_input(tmp_path, capsys, monkeypatch):
    """In this process (the console script's exit status: the real `abm store` processes above)."""
    root, empty = tmp_path / "s", tmp_path / "empty"
    shutil.copytree(FIXTURE, root)
    empty.mkdir()
    cases = [(["compact", f"store.root={empty}"], ["campaign=None is invalid"]),
             (["info", f"store.root={tmp_path / 'nope'}"], ["store.root=", "existing store folder"]),
             (["tidy"], ["action 'tidy' is unknown"]),
             (["compact", f"store.root={root}", "campaign=nope"], ["campaign='nope' has no parts"])]
    monkeypatch.chdir(tmp_path)
    for args, wanted in cases:
        code, _, err = abm_here(capsys, "store", *args)
        assert code == 2 and all(w in err for w in wanted), (args, err)


def test_a_compaction_interrupted_after_an_earlier_ones_cleanup_loses_and_doubles_nothing(many_parts, tmp_path):
    """A finished compaction A whose clean-up was killed leaves its superseded originals; compaction B then
    supersedes A's parts and those originals, so deleting A's parts first never brings the originals back."""
    root = tmp_path / "store"
    shutil.copytree(many_parts, root)
    expected = _snapshot(root)
    result, obsolete_a = store_admin.compact_table(root, "robots", "c", 100)  # A written, nothing deleted
    assert result.parts_after == 12 and len(obsolete_a) == N_RUNS
    for f in obsolete_a[: N_RUNS // 2]:  # A's clean-up killed halfway
        f.unlink()
    _assert_same(expected, _snapshot(root))
    a_parts = [p.path for p in store.visible_parts(root, "robots", "c")]
    result_b, obsolete_b = store_admin.compact_table(root, "robots", "c", 10_000)
    assert set(a_parts) <= set(obsolete_b) and len(obsolete_b) == len(a_parts) + N_RUNS // 2
    for f in a_parts:  # B's clean-up killed right after deleting A's parts
        f.unlink()
    _assert_same(expected, _snapshot(root))
    assert store.scan(root, "robots", "c").collect().height == 4 * N_RUNS
