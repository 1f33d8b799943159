"""Replays (abm.replay, `abm replay`): files read back with rerun's own reader (rerun.chunk.RrdReader)."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
import polars as pl
import pyarrow as pa
import pyarrow.compute  # noqa: F401  (pa.compute)
import pytest
from rerun.chunk import RrdReader

from abm import api, replay
from abm import store
from abm.kernels import stepped as K
from abm.config import RunConfig
from abm.errors import ConfigError
from abm.kernels.sensing import sensor_layout
from conftest import abm_here

ABM = str(Path(sys.executable).with_name("abm"))
ROW_ID = "rerun.controls.RowId"


def _cfg(tmp_path: Path, seed: int = 2, duration_s: float = 60.0, every: int = 25, **record) -> RunConfig:
    cfg = RunConfig(seed=seed, n_seeds=1)
    cfg.sim.duration_s = duration_s
    cfg.store.root = str(tmp_path / "store")
    cfg.record = dataclasses.replace(cfg.record, rrd_dir=str(tmp_path / "rrd"), rrd_every_steps=every, **record)
    return cfg


def _read(path: Path) -> dict[str, dict]:
    """entity path -> {'static': [record batches], 'rows': temporal record batch sorted by step}."""
    static, temporal = defaultdict(list), defaultdict(list)
    for chunk in RrdReader(path).stream():
        (static if chunk.is_static else temporal)[chunk.entity_path.lstrip("/")].append(chunk.to_record_batch())
    out = {}
    for path_ in set(static) | set(temporal):
        rows = None
        if temporal[path_]:
            tab = pa.Table.from_batches([b.drop_columns([ROW_ID]) for b in temporal[path_]],
                                        schema=temporal[path_][0].drop_columns([ROW_ID]).schema)
            rows = tab.sort_by([("step", "ascending")])
        out[path_] = {"static": static[path_], "rows": rows}
    return out


def _one(col) -> pa.Array:
    return col.combine_chunks() if isinstance(col, pa.ChunkedArray) else col


def _flat(col, depth: int) -> np.ndarray:
    arr = _one(col)
    for _ in range(depth):
        arr = arr.flatten()
    return arr.to_numpy(zero_copy_only=False)


def _lengths(col) -> np.ndarray:
    return np.asarray(pa.compute.list_value_length(_one(col)).to_numpy(zero_copy_only=False))


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("replay")
    cfg = _cfg(tmp)
    (rep,) = replay.replay_runs(cfg)
    res = replay.simulate(cfg, [cfg.seed])
    return cfg, rep, res, _read(rep.path)


def test_entity_paths_exist(recorded):
    cfg, rep, res, ent = recorded
    n = cfg.robot.n
    expected = {replay.TILES, replay.WALLS, replay.RADIO_LINKS, replay.RADIO_SENT, replay.RADIO_DELIVERED,
                replay.DECISIONS, replay.COVERAGE, replay.INFO}
    for i in range(n):
        expected |= {replay.body_path(i), replay.heading_path(i), replay.rays_path(i), replay.belief_path(i),
                     replay.state_path(i)}
    assert expected <= set(ent), sorted(expected - set(ent))
    assert not any(p.startswith("robots/4") for p in ent)
    assert rep.path.suffix == ".rrd" and rep.path.exists() and rep.size_bytes == rep.path.stat().st_size
    assert not list(rep.path.parent.glob(".*.tmp"))
    (entry,) = RrdReader(rep.path).recordings()
    assert entry.application_id == "abm" and entry.recording_id.startswith(rep.run_id)
    assert RrdReader(rep.path).blueprints() == []


def test_rows_match_decimation_and_timelines(recorded):
    cfg, rep, res, ent = recorded
    every = cfg.record.rrd_every_steps
    n_steps = int(round(cfg.sim.duration_s / cfg.sim.dt_s))
    r = n_steps // every + 1
    assert rep.n_samples == r == 301
    steps = np.arange(r) * every
    for path in [replay.body_path(0), replay.heading_path(3), replay.rays_path(1), replay.belief_path(2),
                 replay.state_path(0), replay.COVERAGE]:
        rows = ent[path]["rows"]
        assert rows.num_rows == r, path
        assert set(rows.column_names) >= {"step", "sim_time"}
        assert "log_time" not in rows.column_names and "log_tick" not in rows.column_names
        np.testing.assert_array_equal(rows["step"].to_numpy(), steps)
        ns = rows["sim_time"].cast(pa.int64()).to_numpy()
        np.testing.assert_array_equal(ns, steps * 8_000_000)  # dt = 8 ms exactly
    # ten rays per row
    np.testing.assert_array_equal(_lengths(ent[replay.rays_path(0)]["rows"]["LineStrips2D:strips"]), 10)


def test_positions_and_beliefs_equal_store_series(recorded):
    cfg, rep, res, ent = recorded
    every_s = cfg.record.rrd_every_steps * cfg.sim.dt_s
    series = api.run_batch(cfg, [cfg.seed], series_every_s=every_s)["series"]
    assert series["run_id"].unique().to_list() == [rep.run_id]
    for i in range(cfg.robot.n):
        s = series.filter(pl.col("robot") == i).sort("t_s")
        rows = ent[replay.body_path(i)]["rows"]
        pos = _flat(rows["Points2D:positions"], 2).reshape(-1, 2)
        np.testing.assert_array_equal(pos[:, 0], s["x"].to_numpy().astype(np.float32))
        np.testing.assert_array_equal(pos[:, 1], s["y"].to_numpy().astype(np.float32))
        np.testing.assert_allclose(rows["sim_time"].cast(pa.int64()).to_numpy() / 1e9, s["t_s"].to_numpy(),
                                   rtol=0, atol=1e-9)
        belief = _flat(ent[replay.belief_path(i)]["rows"]["Scalars:scalars"], 1)
        np.testing.assert_array_equal(belief, s["belief"].to_numpy())  # float64, exactly
        state = _flat(ent[replay.state_path(i)]["rows"]["Scalars:scalars"], 1)
        np.testing.assert_array_equal(state, s["state"].to_numpy())
        # body colour follows the decision column
        colours = _flat(rows["Points2D:colors"], 1)
        want = np.array([replay.DECISION_COLOURS[int(d)] for d in s["decision"].to_numpy()], np.uint32)
        np.testing.assert_array_equal(colours, want)
        # heading arrow points along theta
        vec = _flat(ent[replay.heading_path(i)]["rows"]["Arrows2D:vectors"], 2).reshape(-1, 2)
        np.testing.assert_allclose(np.arctan2(vec[:, 1], vec[:, 0]),
                                   np.arctan2(np.sin(s["theta_rad"]), np.cos(s["theta_rad"])), atol=1e-5)
    cov = _flat(ent[replay.COVERAGE]["rows"]["Scalars:scalars"], 1)
    np.testing.assert_array_equal(cov, series.filter(pl.col("robot") == 0).sort("t_s")["tiles_covered"].to_numpy())
    assert rep.fitness == float(res.fitness[0])


def test_rays_follow_readings_and_highlight_below_d(recorded):
    cfg, rep, res, ent = recorded
    layout = sensor_layout()
    d = res.controllers[0].d_mm
    n_below = 0
    for i in range(cfg.robot.n):
        rows = ent[replay.rays_path(i)]["rows"]
        seg = _flat(rows["LineStrips2D:strips"], 3).reshape(-1, 10, 2, 2).astype(np.float64)
        readings = res.series_readings[0, :, i, :]
        length_mm = np.hypot(*(seg[:, :, 1] - seg[:, :, 0]).transpose(2, 0, 1)) * 1000
        np.testing.assert_allclose(length_mm, readings, atol=0.05)
        pose = res.series_pose[0, :, i]
        c, s = np.cos(pose[:, 2])[:, None], np.sin(pose[:, 2])[:, None]
        ox = pose[:, 0:1] + c * layout[None, :, 0] - s * layout[None, :, 1]
        np.testing.assert_allclose(seg[:, :, 0, 0], ox, atol=1e-6)
        colours = _flat(rows["LineStrips2D:colors"], 1).reshape(-1, 10)
        below = readings < d
        n_below += int(below.sum())
        np.testing.assert_array_equal(colours == replay.RAY_BELOW_D, below)
    assert n_below > 0  # a 60 s run meets walls


def test_arena_radio_and_decisions(recorded):
    cfg, rep, res, ent = recorded
    tiles = cfg.arena.tiles
    (tb,) = ent[replay.TILES]["static"]
    centers = _flat(tb.column("Boxes2D:centers"), 2).reshape(-1, 2)
    colours = _flat(tb.column("Boxes2D:colors"), 1)
    assert len(centers) == tiles * tiles
    white = res.white[0]
    k = 5 * tiles + 7  # tile ix=7, iy=5
    np.testing.assert_allclose(centers[k], [(7 + 0.5) / tiles, (5 + 0.5) / tiles], atol=1e-7)
    np.testing.assert_array_equal(colours == replay.TILE_COLOURS[1], white == 1)
    assert ent[replay.TILES]["rows"] is None and ent[replay.WALLS]["static"]
    # radio: every delivery of the log, at its delivery step
    total = int(res.msg_count[0])
    assert total > 0 and rep.msgs_logged == rep.msgs_total == total
    delivered = ent[replay.RADIO_DELIVERED]["rows"]
    assert delivered.num_rows == total
    np.testing.assert_array_equal(delivered["step"].to_numpy(), np.sort(res.msg_log[0, :total, K.M_DELIVER_STEP]))
    sent = ent[replay.RADIO_SENT]["rows"]
    n_sends = len({(int(a), int(b)) for a, b in res.msg_log[0, :total, [K.M_SEND_STEP, K.M_SENDER]].T})
    assert sent.num_rows == n_sends
    links = ent[replay.RADIO_LINKS]["rows"]
    assert _lengths(links["Arrows2D:vectors"]).sum() == total
    # decisions: one event per new decision, at dec_step
    n_dec = int(res.robot_int[0, :, K.R_N_DEC].sum())
    dec = ent.get(replay.DECISIONS, {"rows": None})["rows"]
    assert (dec.num_rows if dec is not None else 0) == n_dec
    if n_dec:
        want = sorted(int(res.dec_step[0, i, j]) for i in range(cfg.robot.n)
                      for j in range(int(res.robot_int[0, i, K.R_N_DEC])))
        np.testing.assert_array_equal(dec["step"].to_numpy(), want)
    (info,) = ent[replay.INFO]["static"]
    text = info.column("TextDocument:text")[0].as_py()[0]
    assert rep.run_id in text and "not in the store" in text


def _content(path: Path) -> list:
    """Every chunk as (entity, static, data, metadata) without rerun's chunk and row ids.

    Metadata is compared as dicts: rerun writes the same keys in varying order.
    """
    out = []
    for chunk in RrdReader(path).stream():
        rb = chunk.to_record_batch().drop_columns([ROW_ID])
        meta = {k: v for k, v in (rb.schema.metadata or {}).items() if k != b"rerun:id"}
        fields = [(f.name, str(f.type), dict(f.metadata or {})) for f in rb.schema]
        out.append((chunk.entity_path, chunk.is_static, rb.replace_schema_metadata(None), (meta, fields)))
    key = lambda c: (c[0], c[1], c[2].num_rows, str(c[2].schema))  # noqa: E731
    return sorted(out, key=key)


def test_same_run_twice_same_content(tmp_path):
    a = _cfg(tmp_path / "a", seed=4, duration_s=20.0)
    b = _cfg(tmp_path / "b", seed=4, duration_s=20.0)
    (ra,), (rb,) = replay.replay_runs(a), replay.replay_runs(b)
    ca, cb = _content(ra.path), _content(rb.path)
    assert len(ca) == len(cb) > 20
    for x, y in zip(ca, cb):
        assert x[0] == y[0] and x[1] == y[1] and x[3] == y[3]
        assert x[2].equals(y[2]), x[0]
    # only rerun's chunk and row ids (time-based TUIDs) differ
    ids = lambda p: {c.id for c in RrdReader(p).stream()}  # noqa: E731
    assert ids(ra.path).isdisjoint(ids(rb.path))
    # and a different seed gives different content
    c = _cfg(tmp_path / "c", seed=5, duration_s=20.0)
    (rc,) = replay.replay_runs(c)
    body = lambda cs: [x[2] for x in cs if x[0] == "/robots/0/body"][0]  # noqa: E731
    assert not body(ca).equals(body(_content(rc.path)))


@pytest.mark.parametrize("arena", [
    {"pattern": "stripes", "stripe_width_tiles": 3, "fill_ratio": 0.48},
    {"pattern": "bernoulli", "fill_ratio": 0.5},
])
def test_the_tiles_are_the_runs_own_surface(tmp_path, arena):
    """Issue 17: a replay draws the run's pattern and matches the run stored with that pattern."""
    from abm.world import patterns
    from abm.world.scenario import surface

    cfg = _cfg(tmp_path, seed=6, duration_s=20.0)
    cfg.arena = dataclasses.replace(cfg.arena, **arena)
    store.write_tables(cfg.store.root, "surf", api.run_batch(cfg, [6]))
    (rep,) = replay.replay_runs(cfg)
    assert rep.store_match is True
    (tb,) = _read(rep.path)[replay.TILES]["static"]
    colours = _flat(tb.column("Boxes2D:colors"), 1)
    np.testing.assert_array_equal(colours == replay.TILE_COLOURS[1], surface(cfg, 6).reshape(-1))
    (info,) = _read(rep.path)[replay.INFO]["static"]
    text = info.column("TextDocument:text")[0].as_py()[0]
    assert f"surface `{patterns.label(cfg.arena)}`: Moran's I" in text


def test_full_resolution_and_message_log_overflow(tmp_path, monkeypatch):
    cfg = _cfg(tmp_path, seed=1, duration_s=4.0, every=1)
    monkeypatch.setattr(replay, "MSG_LOG_MAX", 5)
    (rep,) = replay.replay_runs(cfg)
    ent = _read(rep.path)
    assert rep.n_samples == 501 and ent[replay.body_path(0)]["rows"].num_rows == 501
    np.testing.assert_array_equal(ent[replay.body_path(0)]["rows"]["step"].to_numpy(), np.arange(501))
    assert rep.msgs_total > 5 and rep.msgs_logged == 5
    assert ent[replay.RADIO_DELIVERED]["rows"].num_rows == 5
    text = ent[replay.INFO]["static"][0].column("TextDocument:text")[0].as_py()[0]
    assert f"logged 5 of {rep.msgs_total}" in text and "log full" in text
    assert any("log full" in line for line in replay.describe(rep))


def test_record_runs_caps_at_max_runs(tmp_path):
    cfg = _cfg(tmp_path, duration_s=5.0, rrd_max_runs=2)
    notes = []
    paths = replay.record_runs(cfg, [7, 8, 9], note=notes.append)
    assert len(paths) == 2 and all(p.exists() for p in paths)
    assert "seed7_" in paths[0].name and "seed8_" in paths[1].name
    assert notes and "first 2 of 3" in notes[0]
    assert [RrdReader(p).recordings()[0].recording_id.split("-")[0] for p in paths] == [
        api.run_id(cfg, cfg.controller, s) for s in (7, 8)]


def test_bad_record_values_raise(tmp_path):
    with pytest.raises(ConfigError, match="record.rrd_every_steps"):
        replay.replay_runs(_cfg(tmp_path, every=0))
    with pytest.raises(ConfigError, match="record.rrd_max_runs"):
        replay.record_runs(_cfg(tmp_path, rrd_max_runs=0), [1])
    cfg = _cfg(tmp_path)
    cfg.n_seeds = 9
    with pytest.raises(ConfigError, match="n_seeds"):
        replay.replay_runs(cfg)
    assert not (tmp_path / "rrd").exists()


def _abm(*args, cwd):
    return subprocess.run([ABM, "replay", *args], capture_output=True, text=True, cwd=cwd, timeout=300)


def test_cli_replay_prints_path_and_checks_store(tmp_path, capsys, monkeypatch):
    """Real `abm replay` processes (its console script, exit statuses 0 and 1); the stored run's check between
    them in this process."""
    rrd, root = tmp_path / "rrd", tmp_path / "store"
    common = ["seed=3", "sim.duration_s=30", f"record.rrd_dir={rrd}", f"store.root={root}"]
    p = _abm(*common, cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    last = p.stdout.strip().splitlines()[-1]
    assert last.endswith(".rrd") and Path(last).is_file() and Path(last).parent == rrd
    assert "not in the store" in p.stdout
    # the same run stored by a batch of the engine: its fitness is checked and matches
    cfg = _cfg(tmp_path, seed=3, duration_s=30.0)
    tables = api.run_batch(cfg, [3])
    store.write_tables(root, "c1", tables)
    monkeypatch.chdir(tmp_path)
    code, out, err = abm_here(capsys, "replay", *common)
    assert code == 0, err
    assert "equals the stored fitness" in out and "campaign c1" in out
    assert Path(out.strip().splitlines()[-1]).is_file()
    # a stored fitness that differs: error, exit 1
    bad = {"runs": tables["runs"].with_columns(pl.col("fitness") + 1.0)}
    store.write_tables(root, "c2", bad)
    p = _abm(*common, cwd=tmp_path)
    assert p.returncode == 1
    err = p.stderr.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("abm replay: error:") and "differs" in err[0]


def test_cli_bad_value_one_line_error_no_file(tmp_path, capsys, monkeypatch):
    """In this process (the console script: test_cli_replay_prints_path_and_checks_store)."""
    rrd = tmp_path / "rrd"
    monkeypatch.chdir(tmp_path)
    code, out, err = abm_here(capsys, "replay", "seed=3", "sim.duration_s=30", f"record.rrd_dir={rrd}",
                              "record.rrd_every_steps=0")
    assert code != 0
    err = err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("abm replay: error:") and "record.rrd_every_steps" in err[0]
    assert out.strip() == ""
    assert not rrd.exists() or not list(rrd.iterdir())


@pytest.mark.parametrize("name", ["dmvd", "kunanimity"])
def test_an_opinion_rules_radio_is_shown_as_opinions(tmp_path, name):
    """A rule's broadcast is not a colour (the opinion rules send opinion | k | m): the replay writes what the
    rule's declaration says it means (Strategy.describe_message), built-in or plug-in."""
    from abm import strategies

    cfg = _cfg(tmp_path, duration_s=40.0)
    cfg.controller = strategies.get(name).controller(dataclasses.replace(cfg.controller, tau=28))
    (rep,) = replay.replay_runs(cfg)
    rows = _read(rep.path)[replay.RADIO_DELIVERED]["rows"]
    texts = [t for cell in rows.column("TextLog:text").to_pylist() for t in (cell if isinstance(cell, list) else [cell])]
    assert len(texts) > 10 and all("rho = " in t and ("white" in t or "black" in t) for t in texts)


def test_faulty_robots_are_marked(tmp_path):
    """Issue 29: a faulty robot's body label carries its fault and its heading arrow its fault's colour; an
    honest robot's neither."""
    from abm.config import FaultsConfig

    cfg = _cfg(tmp_path, duration_s=20.0)
    cfg.faults = FaultsConfig(byzantine_n=1, stuck_n=1, stuck_colour=1)
    (rep,) = replay.replay_runs(cfg)
    res = replay.simulate(cfg, [cfg.seed])
    kinds = res.fault_kind[0]
    assert sorted(kinds.tolist()) == [0, 0, K.FAULT_BYZANTINE, K.FAULT_STUCK]
    ent = _read(rep.path)
    for i, kind in enumerate(kinds.tolist()):
        labels = _flat(ent[replay.body_path(i)]["rows"]["Points2D:labels"], 1)
        (head,) = ent[replay.heading_path(i)]["static"]
        colour = int(_flat(head.column("Arrows2D:colors"), 1)[0])
        if kind:
            assert all(str(lb).endswith(f"[{K.FAULT_NAMES[kind]}]") for lb in labels)
            assert colour == replay.FAULT_COLOURS[kind]
        else:
            assert not any("[" in str(lb) for lb in labels)
            assert colour == int(replay.ROBOT_COLOURS[i])


def test_a_changing_surface_is_shown_before_and_after(tmp_path):
    """Issue 29: a surface that changes during the run is logged twice on the timelines, the surface before at step
    0 and after at the change step (no static tiles then), with a surface event at the change; decisions are judged
    against the truth when they were made."""
    from abm.world.change import changed_surface
    from abm.world.scenario import surface

    cfg = _cfg(tmp_path, duration_s=20.0)
    cfg.arena = dataclasses.replace(cfg.arena, change_at_s=10.0, change_fill_ratio=0.25)
    (rep,) = replay.replay_runs(cfg)
    res = replay.simulate(cfg, [cfg.seed])
    ent = _read(rep.path)
    tiles = cfg.arena.tiles
    rows = ent[replay.TILES]["rows"]
    np.testing.assert_array_equal(rows["step"].to_numpy(), [0, 1250])
    np.testing.assert_array_equal(_lengths(rows["Boxes2D:colors"]), [tiles * tiles] * 2)
    colours = _flat(rows["Boxes2D:colors"], 1).reshape(2, -1)
    before, after = surface(cfg, cfg.seed).reshape(-1), changed_surface(cfg, cfg.seed).reshape(-1)
    np.testing.assert_array_equal(colours[0] == replay.TILE_COLOURS[1], before)
    np.testing.assert_array_equal(colours[1] == replay.TILE_COLOURS[1], after)
    assert before.sum() == 134 and after.sum() == 64
    assert not any(b.num_columns and "Boxes2D:colors" in b.column_names for b in ent[replay.TILES]["static"])
    event = ent[replay.SURFACE_EVENTS]["rows"]
    assert event["step"].to_numpy().tolist() == [1250]
    text = _flat(event["TextLog:text"], 1)[0]
    assert "70 tiles flip" in str(text) and "white -> black" in str(text)
    (info,) = ent[replay.INFO]["static"]
    assert "the surface changes at 10 s (step 1250): 70 tiles flip" in info.column("TextDocument:text")[0].as_py()[0]
    dec = ent.get(replay.DECISIONS, {"rows": None})["rows"]
    if dec is not None:
        for step, line in zip(dec["step"].to_numpy(), _flat(dec["TextLog:text"], 1)):
            value = 0 if "black (" in str(line) else 1
            truth = 0 if step > 1250 else 1
            assert str(line).endswith("(correct)" if value == truth else "(wrong)"), line
    assert rep.robots_correct == int((res.final_decision[0] == 0).sum())
