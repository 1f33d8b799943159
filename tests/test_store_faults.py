"""Issue 27: the store's own tools never lose data. `abm` commands on real files, in this process (`_here`) but
for what needs a process of its own (a full disk, a compaction's lock against a repair, Ctrl-C): every bad part (zero-byte, truncated, foreign, retyped, newer, a
flipped byte) ends, after `abm store repair` and a resume, in a store where every run is whole and `verify`
is clean; a root is a store before a verb touches it; repair and compaction exclude each other; campaign
names stay below their folders."""

from __future__ import annotations

import contextlib
import json
import os
import resource
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import polars as pl
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from abm.store import schemas
from abm import store
from abm.store import admin as store_admin
from conftest import abm_here, one_line

ABM = str(Path(sys.executable).with_name("abm"))
RUN = ["n_seeds=6", "sim.batch_size=2", "store.write_runs=2", "sim.duration_s=5", "record.series_every_s=1", "progress=false"]
KEYS = {"runs": ["run_id"], "robots": ["run_id", "robot"], "decisions": ["run_id", "robot", "t_s"],
        "series": ["run_id", "t_s", "robot"]}


def _abm(*args, cwd, **kw):
    env = dict(os.environ, NUMBA_NUM_THREADS="1")
    return subprocess.run([ABM, *args], capture_output=True, text=True, cwd=cwd, env=env, timeout=300, **kw)


_one_line = one_line  # (conftest)


@pytest.fixture(scope="module")
def clean(tmp_path_factory) -> Path:
    """Campaign `a`: 6 runs in 3 batches, each with runs, robots, decisions and series parts (written in this
    process)."""
    root = tmp_path_factory.mktemp("clean") / "store"
    with contextlib.chdir(root.parent):
        code, _, err = abm_here(None, "run", f"store.root={root}", "campaign=a", *RUN)
    assert code == 0, err
    assert len(store.part_files(root, "runs", "a")) == 3 and len(store.part_files(root, "series", "a")) == 3
    return root


def _snapshot(root: Path, campaign: str) -> dict[str, pl.DataFrame]:
    return {t: store.scan(root, t, campaign).collect().drop("wall_s", "campaign", strict=False).sort(k)
            for t, k in KEYS.items()}


def _clone(clean: Path, root: Path, campaigns) -> None:
    """A copy of the clean store with campaign `a` also under each of `campaigns`."""
    shutil.copytree(clean, root)
    for camp in campaigns:
        for t in KEYS:
            shutil.copytree(root / t / "campaign=a", root / t / f"campaign={camp}")


def _parts(root: Path, table: str, campaign: str) -> list[Path]:
    return sorted((root / table / f"campaign={campaign}").glob("part-*.parquet"))


def _flip_a_data_byte(path: Path) -> None:
    data = bytearray(path.read_bytes())
    footer_start = len(data) - 8 - int.from_bytes(data[-8:-4], "little")
    data[footer_start // 2] ^= 0x10  # in the pages (the footer is most of a small part)
    path.write_bytes(bytes(data))


def _here(*args, cwd) -> subprocess.CompletedProcess:
    """`abm ARGS` in this process, run from `cwd`: its exit status, stdout and stderr. What a store command finds,
    moves and prints; the console script's own exit path keeps its real processes (`_abm`: a repair on a full disk,
    a compaction beside a repair, Ctrl-C; test_store_admin: verify, repair and compact)."""
    with contextlib.chdir(cwd):
        code, out, err = abm_here(None, *args)
    return subprocess.CompletedProcess(["abm", *args], code, out, err)


def _run_here(root: Path, campaign: str) -> None:
    """The resume `abm run` in this process: what it stores is the point, not how its process ends."""
    from abm import cli

    cli.main(["abm", "run", f"store.root={root}", f"campaign={campaign}", *RUN])


def _assert_whole_after_repair_and_resume(clean: Path, root: Path, campaigns) -> None:
    v, i = (_here("store", verb, f"store.root={root}", cwd=root.parent) for verb in ("verify", "info"))
    assert v.returncode == 1, v.stdout + v.stderr  # problems found, not a refusal (exit 2)
    assert i.returncode == 0, i.stderr
    r = _here("store", "repair", f"store.root={root}", cwd=root.parent)
    assert r.returncode == 0, r.stdout + r.stderr
    assert store_admin.verify(root) == []
    for camp in campaigns:  # a resume runs again what repair took out; every run then has all its rows
        _run_here(root, camp)
    want = _snapshot(clean, "a")
    for camp in campaigns:
        got = _snapshot(root, camp)
        for t in KEYS:
            assert got[t].equals(want[t]), (camp, t)
    assert store_admin.verify(root) == []


def test_repair_repairs_every_kind_of_bad_runs_part(clean, tmp_path):
    """Class 1: a zero-byte, truncated, foreign, retyped or bit-flipped runs part (the batches' commit
    point) no longer makes verify, info and repair refuse; repair moves it with its batch."""
    root = tmp_path / "store"
    kinds = ["zero", "truncated", "foreign", "retyped", "flipped"]
    _clone(clean, root, kinds)
    (_parts(root, "runs", "zero")[0]).write_bytes(b"")
    t = _parts(root, "runs", "truncated")[1]
    t.write_bytes(t.read_bytes()[:-50])
    pq.write_table(pa.table({"x": [1, 2]}), _parts(root, "runs", "foreign")[0])
    r = _parts(root, "runs", "retyped")[0]
    tab = pq.read_table(r)
    pq.write_table(tab.set_column(tab.schema.get_field_index("seed"), "seed", tab["seed"].cast(pa.float64()))
                   .replace_schema_metadata(tab.schema.metadata), r)
    _flip_a_data_byte(_parts(root, "runs", "flipped")[2])
    found = {p.campaign: p.kind for p in store_admin.verify(root) if p.table == "runs"}
    assert found == {"zero": "unreadable", "truncated": "unreadable", "foreign": "foreign", "retyped": "foreign",
                     "flipped": "corrupt"}, found
    _assert_whole_after_repair_and_resume(clean, root, kinds)


def test_info_counts_a_part_that_makes_polars_panic_as_ignored(clean, tmp_path, monkeypatch):
    """A page that does not decode makes polars raise an error or (polars 2.2, at random) panic, a BaseException:
    either way `info` reads the parts one by one and counts that one as ignored."""
    root = tmp_path / "store"
    _clone(clean, root, [])
    bad = _parts(root, "runs", "a")[1]
    real = store_admin._run_figures

    def figures(parts, table):
        if any(p.path == bad for p in parts):
            raise pl.exceptions.PanicException("assertion `left == right` failed")
        return real(parts, table)

    monkeypatch.setattr(store_admin, "_run_figures", figures)
    runs = store_admin.info(root).filter(pl.col("table") == "runs").row(0, named=True)
    assert (runs["parts"], runs["ignored_parts"], runs["runs"]) == (2, 1, 4)  # 3 parts of 2 runs each


def test_a_newer_runs_part_is_left_and_reported_not_a_refusal(clean, tmp_path):
    root = tmp_path / "store"
    _clone(clean, root, [])
    newer = _parts(root, "runs", "a")[0]
    tab = pq.read_table(newer)
    meta = dict(tab.schema.metadata)
    meta[schemas.META_SCHEMA_VERSION] = str(schemas.SCHEMA_VERSION + 1).encode()
    pq.write_table(tab.replace_schema_metadata(meta), newer)
    v = _here("store", "verify", f"store.root={root}", cwd=tmp_path)
    assert v.returncode == 1 and "newer" in v.stdout
    assert _here("store", "info", f"store.root={root}", cwd=tmp_path).returncode == 0
    r = _here("store", "repair", f"store.root={root}", cwd=tmp_path)
    assert r.returncode == 1 and "left  newer" in r.stdout and newer.is_file()  # never moved: a newer abm's


def test_a_bad_part_of_any_run_table_takes_its_batch_out(clean, tmp_path):
    """Class 2 and 5: a truncated robots part, a flipped byte in a series part (which a reader would read
    as another value), a zero-byte decisions part: their batches' runs are un-committed, resumed whole."""
    root = tmp_path / "store"
    _clone(clean, root, ["r", "s", "d"])
    rob = _parts(root, "robots", "r")[0]
    rob.write_bytes(rob.read_bytes()[:-30])
    ser = _parts(root, "series", "s")[1]
    _flip_a_data_byte(ser)
    _parts(root, "decisions", "d")[2].write_bytes(b"")
    kinds = {(p.campaign, p.kind) for p in store_admin.verify(root)}
    assert {("r", "unreadable"), ("s", "corrupt"), ("d", "unreadable")} <= kinds, kinds
    r = _here("store", "repair", f"store.root={root}", cwd=tmp_path)
    assert r.returncode == 0 and "(+3 files of its batch)" in r.stdout, r.stdout
    assert (root / "_quarantine").is_dir() and not ser.exists()
    assert store.scan(root, "runs", "s").collect().height == 4  # the batch of 2 runs un-committed
    for camp in ("r", "s", "d"):
        _run_here(root, camp)
        got, want = _snapshot(root, camp), _snapshot(clean, "a")
        assert all(got[t].equals(want[t]) for t in KEYS), camp
    assert store_admin.verify(root) == []


@pytest.mark.parametrize("table", ["robots", "series"])
def test_a_lost_compacted_part_leaves_no_run_without_its_rows(clean, tmp_path, table):
    """Class 2 for parts of many runs: a compacted robots (or series: runs.series_rows, schema 5) part truncated.
    Verify reports the runs that lack rows; repair rewrites the parts holding them without them; a resume
    stores them whole again."""
    root = tmp_path / "store"
    _clone(clean, root, [])
    assert _here("store", "compact", f"store.root={root}", "campaign=a", "grace_s=0", cwd=tmp_path).returncode == 0
    (rob,) = _parts(root, table, "a")
    rob.write_bytes(rob.read_bytes()[:-30])
    kinds = sorted(p.kind for p in store_admin.verify(root))
    assert kinds == ["incomplete_runs", "unreadable"], kinds
    _assert_whole_after_repair_and_resume(clean, root, ["a"])


def test_old_parts_without_checksum_or_marker_read_verify_and_resume(clean, tmp_path, capsys, monkeypatch):
    """Parts written before checksums (and a store without the marker) stay a store: verify is clean
    and says "no checksum", a resume appends to it."""
    root = tmp_path / "store"
    _clone(clean, root, [])
    (root / store.MARKER).unlink()
    for f in root.rglob("part-*.parquet"):  # as an abm before issue 27 wrote them: no abm.checksum
        tab = pq.read_table(f)
        meta = {k: v for k, v in tab.schema.metadata.items() if k != schemas.META_CHECKSUM}
        pq.write_table(tab.replace_schema_metadata(meta), f)
    v = _here("store", "verify", f"store.root={root}", cwd=tmp_path)
    assert v.returncode == 0 and "no checksum: 12 part(s)" in v.stdout, v.stdout
    monkeypatch.chdir(tmp_path)  # the resume in this process: what it stores
    code, _, err = abm_here(capsys, "run", f"store.root={root}", "campaign=a", "seed=6", *RUN)
    assert code == 0, err
    assert store.scan(root, "runs", "a").collect().height == 12
    assert json.loads((root / store.MARKER).read_text())["schema_version"] == schemas.SCHEMA_VERSION


def test_the_root_is_a_store(clean, tmp_path, capsys, monkeypatch):
    """Class 4: a `key=value` folder above the root is no column; a project folder is not a store; an
    empty root is refused; a link out of the store is refused, not followed."""
    root = tmp_path / "seed=5" / "store"
    shutil.copytree(clean, root)
    seeds = store.scan(root, "runs", "a").collect()["seed"].sort().to_list()
    assert seeds == list(range(6))
    p = _here("store", "compact", f"store.root='{root}'", "campaign=a", "grace_s=0", cwd=tmp_path)  # quoted: hydra
    assert p.returncode == 0, p.stderr
    assert sorted(pq.read_table(_parts(root, "runs", "a")[0])["seed"].to_pylist()) == list(range(6))

    project = tmp_path / "project"
    (project / ".git").mkdir(parents=True)
    (project / "README.md").write_text("hello\n")
    shutil.copytree(clean / "runs", project / "runs")
    before = sorted(str(p.relative_to(project)) for p in project.rglob("*"))
    verbs = ("repair", "verify", "compact campaign=a", "info")
    monkeypatch.chdir(project)  # the refusals in this process (exit status 2 and one line each)
    for verb in verbs:
        code, _, err = abm_here(capsys, "store", *verb.split(), "store.root=.")
        assert code == 2 and "is not an abm store" in _one_line(err), (verb, err)
    assert sorted(str(p.relative_to(project)) for p in project.rglob("*")) == before  # nothing moved
    for args in (["store", "repair", "store.root="], ["store", "info", "store.root="],
                 ["run", "store.root=", "n_seeds=1", "sim.duration_s=1", "progress=false"]):
        code, _, err = abm_here(capsys, *args)
        assert code == 2 and "empty path" in _one_line(err), (args, err)
    assert sorted(str(p.relative_to(project)) for p in project.rglob("*")) == before
    monkeypatch.chdir(tmp_path)

    other = tmp_path / "other"  # a second store; the first links its robots table into it
    shutil.copytree(clean, other)
    linked = tmp_path / "linked"
    shutil.copytree(clean, linked)
    shutil.rmtree(linked / "robots")
    (linked / "robots").symlink_to(other / "robots")
    with pytest.raises(store.StoreError, match="link that leads out"):
        store.scan(linked, "robots", "a")
    r = _here("store", "repair", f"store.root={linked}", cwd=tmp_path)
    assert r.returncode == 1 and "left  link_out" in r.stdout
    assert len(_parts(other, "robots", "a")) == 3 and not (linked / "_quarantine" / "robots").exists()


def test_repair_and_compaction_exclude_each_other(clean, tmp_path, capsys, monkeypatch):
    """Class 3: `abm store repair` during an `abm store compact` moves nothing of the campaign; the
    compaction's clean-up deletes its own temporaries only, never a writer's whose batch starts with c.
    The compaction is a real process (its lock against another process's repair); the repair and the second
    compaction run in this process (no start-up to wait for: the repair meets the lock as soon as the first
    compacted part is seen)."""
    root = tmp_path / "store"
    _clone(clean, root, [])
    want = _snapshot(root, "a")
    writer_tmp = root / "robots" / "campaign=a" / f".part-c{'0' * 31}.parquet.{'1' * 32}.tmp"
    writer_tmp.write_bytes(b"a live writer's temporary")
    env = dict(os.environ, NUMBA_NUM_THREADS="1")
    # grace_s: the compaction holds its lock this long after its parts are written, so the repair started
    # then meets it even when the tests run in parallel on a loaded machine (this process descheduled)
    comp = subprocess.Popen([ABM, "store", "compact", f"store.root={root}", "campaign=a", "target_rows=5",
                             "grace_s=4"], cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    t0 = time.time()
    while not list(root.glob("*/campaign=a/part-c*-*.parquet")) and time.time() - t0 < 60:
        time.sleep(0.02)
    monkeypatch.chdir(tmp_path)
    code, rout, rerr = abm_here(capsys, "store", "repair", f"store.root={root}")
    out, err = comp.communicate(timeout=120)
    assert comp.returncode == 0, err
    assert code == 1 and "busy" in rout and not (root / "_quarantine").exists(), rout + rerr
    assert writer_tmp.is_file()
    got = _snapshot(root, "a")
    assert all(got[t].equals(want[t]) for t in KEYS)
    code, again, _ = abm_here(capsys, "store", "compact", f"store.root={root}", "campaign=a", "target_rows=5")
    assert code == 0 and "nothing to do" in again  # class 9: compacted is compacted
    writer_tmp.unlink()
    assert store_admin.verify(root) == []


@pytest.mark.parametrize("name", [".", "..", "x" * 300])
def test_campaign_names_stay_below_their_folders(tmp_path, capsys, monkeypatch, name):
    """Class 6 and 9: '.', '..' and a name longer than a file name may be are refused before simulating."""
    monkeypatch.chdir(tmp_path)
    code, _, err = abm_here(capsys, "run", f"store.root={tmp_path / 'store'}", f"campaign={name}", "n_seeds=1",
                            "sim.duration_s=1", "progress=false")
    assert code == 2 and "is not allowed" in _one_line(err)
    assert not (tmp_path / "store").exists()


def test_repair_on_a_full_disk_moves_nothing_and_says_so(clean, tmp_path):
    """Class 9: the NOTE.md is written before the first move; if it cannot be, nothing is moved."""
    root = tmp_path / "store"
    _clone(clean, root, [])
    bad = _parts(root, "robots", "a")[0]
    bad.write_bytes(b"")

    def full_disk():
        resource.setrlimit(resource.RLIMIT_FSIZE, (0, 0))

    p = _abm("store", "repair", f"store.root={root}", cwd=tmp_path, preexec_fn=full_disk)
    assert p.returncode == 2 and "NOTE.md" in _one_line(p.stderr), p.stderr
    assert bad.is_file() and len(_parts(root, "runs", "a")) == 3
    assert _here("store", "repair", f"store.root={root}", cwd=tmp_path).returncode == 0
    assert store_admin.verify(root) == [] and store.scan(root, "runs", "a").collect().height == 4


def test_ctrl_c_during_compact_is_one_line_and_loses_nothing(clean, tmp_path):
    root = tmp_path / "store"
    _clone(clean, root, [])
    want = _snapshot(root, "a")
    env = dict(os.environ, NUMBA_NUM_THREADS="1")
    comp = subprocess.Popen([ABM, "store", "compact", f"store.root={root}", "campaign=a", "target_rows=5",
                             "grace_s=5"], cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    t0 = time.time()
    while len(list(root.glob("runs/campaign=a/part-c*-*.parquet"))) < 2 and time.time() - t0 < 60:
        time.sleep(0.05)
    comp.send_signal(signal.SIGINT)
    _, err = comp.communicate(timeout=60)
    assert comp.returncode == 130 and "interrupted" in _one_line(err)
    got = _snapshot(root, "a")
    assert all(got[t].equals(want[t]) for t in KEYS)
