"""The resilience study (issue 29 item 4): `abm evaluate grid=resilience` — the grid's variants axis and its
'*' groups, one-line errors, a small campaign end to end (its table recomputed from the stored runs, its figures,
resume) and notebooks/resilience.ipynb on it."""

from __future__ import annotations

import contextlib
import math
import re
import zlib
from pathlib import Path

import numpy as np
import polars as pl
import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf
from scipy.stats import binomtest

from abm import api, cli, hydra_conf, store, strategies
from abm.commands import evaluate as ev
from abm.errors import ConfigError
from abm.studies import figures, resilience_figures, strategy_study
from conftest import abm_here, execute_notebook

NOTEBOOK = Path(__file__).resolve().parent.parent / "notebooks" / "resilience.ipynb"
GROUPS = "grid.groups=[u-/empirical,dmvd:u-/empirical]"
VARIANTS = ("grid.variants=[{faults.byzantine_n:0},{faults.byzantine_n:3},"
            "{faults.crash_n:2,faults.crash_at_s:60},{faults.stuck_n:4,faults.stuck_colour:0}]")
SMALL = ["grid=resilience", "n_seeds=6", "sim.duration_s=120", "grid.fill_ratios=[0.40,0.60]", GROUPS, VARIANTS,
         "n_boot=200", "progress=false"]


def _cfg(*overrides):
    ev.register()
    with initialize_config_dir(config_dir=hydra_conf.CONF_DIR, version_base=None):
        return OmegaConf.to_object(compose("evaluate", overrides=list(overrides)))


def _own_label(name: str) -> str:
    mode = ev.own_mode(strategies.get(name))
    return f"{mode}/empirical" if name == "chiu2023" else f"{name}:{mode}/empirical"


# --- the grid -------------------------------------------------------------------------------------------

def test_the_resilience_grid_is_every_strategy_on_n20_against_each_fault_setting():
    cfg = _cfg("grid=resilience")
    assert (cfg.robot.n, cfg.arena.size_m, cfg.arena.tiles, cfg.robot.placement) == (20, 2.25, 36, "sequential")
    assert cfg.campaign == "resilience" and cfg.n_seeds == 100 and cfg.record.series_every_s is None
    assert cfg.grid.resilience and not cfg.grid.strategies and cfg.grid.fill_ratios == [0.40, 0.48, 0.52, 0.60]
    jobs = ev.plan(cfg)
    names = strategies.names()
    assert "kunanimity" in names  # the example plug-in is installed with the test extra: "*" takes it too
    assert len(jobs) == len(names) * 14 * 4 * 100
    groups = list(dict.fromkeys(j.group for j in jobs))
    assert sorted(groups) == sorted(_own_label(n) for n in names)
    assert groups[:6] == ["u-/empirical", "individual:u-/empirical", "ebert2020:u+/empirical", "dmvd:u-/empirical",
                          "dmmd:u-/empirical", "dc:u-/empirical"]  # built-ins in their order, then plug-ins
    settings = {}
    for j in jobs[:: cfg.n_seeds]:
        f = ev.run_config(cfg, j.fill_ratio, j.surface, j.variant).faults
        settings[(f.byzantine_n, f.crash_n, f.crash_at_s if f.crash_n else None, f.stuck_n,
                  f.stuck_colour if f.stuck_n else None)] = True
    assert sorted(settings) == sorted([(b, 0, None, 0, None) for b in range(10)]
                                      + [(0, c, 1800.0, 0, None) for c in (2, 5)]
                                      + [(0, 0, None, s, 0) for s in (2, 5)])
    assert len({j.run_id for j in jobs}) == len(jobs)


def test_fault_free_runs_keep_their_ids_and_faults_change_them():
    """A variant {faults.byzantine_n: 0} is the config itself: the same run ids as a grid without variants (and as
    grid=strategies on the same swarm); a faulty variant hashes its faults."""
    base = ["n_seeds=3", "swarm=n20", "grid.fill_ratios=[0.40]", "grid.groups=[u-/empirical,dmvd:u-/empirical]"]
    plain = ev.plan(_cfg(*base))
    zero = ev.plan(_cfg(*base, "grid.variants=[{faults.byzantine_n:0}]"))
    assert [j.run_id for j in zero] == [j.run_id for j in plain]
    strat = {j.run_id for j in ev.plan(_cfg("grid=strategies", *base[:3]))}
    assert {j.run_id for j in plain} <= strat
    faulty = ev.plan(_cfg(*base, "grid.variants=[{faults.byzantine_n:2}]"))
    assert not {j.run_id for j in faulty} & {j.run_id for j in plain}
    cfg = _cfg(*base, "grid.variants=[{faults.byzantine_n:2}]")
    for j in faulty:  # the ids the engine gives them (abm run with the same faults)
        rc = ev.run_config(cfg, j.fill_ratio, j.surface, j.variant)
        assert rc.faults.byzantine_n == 2 and j.run_id == api.run_id(rc, j.controller, j.seed)


def test_star_groups_expand_to_the_registered_strategies():
    assert ev.expand_groups(["*/empirical"]) == [_own_label(n) for n in
                                                 [*strategies.BUILT_IN, *sorted(set(strategies.names())
                                                                                - set(strategies.BUILT_IN))]]
    # a mode for all: those without it are left out (the opinion rules and individual have no u+)
    assert ev.expand_groups(["*:u+/empirical"]) == ["u+/empirical", "ebert2020:u+/empirical"]
    assert ev.expand_groups(["*:u-/optimized_u_minus"])[:3] == [
        "u-/optimized_u_minus", "individual:u-/optimized_u_minus", "ebert2020:u-/optimized_u_minus"]
    # a group listed too is not repeated, wherever it stands
    both = ev.expand_groups(["dmvd:u-/empirical", "*/empirical", "u+/empirical"])
    assert both[0] == "dmvd:u-/empirical" and both[-1] == "u+/empirical" and len(both) == len(set(both))
    assert len(both) == len(strategies.names()) + 1


@pytest.mark.parametrize("label", ["*", "*/", "*:u0/empirical", "*x/empirical", "*/a/b", "*/nope"])
def test_bad_star_groups_are_one_line_errors(label):
    with pytest.raises(ConfigError, match=rf"^grid\.groups={re.escape(repr(label))} is invalid: must be .*'\*/<preset>'"):
        ev.plan(_cfg("n_seeds=1", f"grid.groups=['{label}']"))


def test_a_variant_that_is_not_a_map_is_a_one_line_error():
    cfg = _cfg("n_seeds=1")
    cfg.grid.variants = [{"faults.byzantine_n": 1}, 3]  # (from Python: the CLI's schema refuses it already)
    with pytest.raises(ConfigError, match=r"^grid\.variants\[1\]=3 is invalid: must be a map of config keys"):
        ev.plan(cfg)


def test_the_paper_figures_of_several_fault_settings_draw_the_fault_free_runs():
    cfg = _cfg("n_seeds=2", "grid.fill_ratios=[0.52]", "grid.groups=[u-/empirical]",
               "grid.variants=[{faults.byzantine_n:1},{faults.byzantine_n:0},{faults.stuck_n:1}]")
    jobs = ev.plan(cfg)
    assert ev.figure_run_ids(cfg, jobs) == [j.run_id for j in jobs if j.variant == (("faults.byzantine_n", 0),)]
    one = _cfg("n_seeds=2", "grid.fill_ratios=[0.52]", "faults=byzantine")  # one fault setting: every run
    assert ev.figure_run_ids(one, ev.plan(one)) == [j.run_id for j in ev.plan(one)]
    only_faulty = _cfg("n_seeds=2", "grid.fill_ratios=[0.52]", "grid.variants=[{faults.byzantine_n:1},{faults.crash_n:1}]")
    assert ev.figure_run_ids(only_faulty, ev.plan(only_faulty)) == []


def test_variants_may_override_arena_and_comms_too():
    cfg = _cfg("n_seeds=2", "grid.fill_ratios=[0.52]", "grid.groups=[u-/empirical]",
               "grid.variants=[{},{comms.drop_prob:0.5},{arena:{colour_flip_prob:0.1}}]")
    jobs = ev.plan(cfg)
    assert len(jobs) == 6 and len({j.run_id for j in jobs}) == 6
    rcs = [ev.run_config(cfg, j.fill_ratio, j.surface, j.variant) for j in jobs[::2]]
    assert [(rc.comms.drop_prob, rc.arena.colour_flip_prob) for rc in rcs] == [(0.0, 0.0), (0.5, 0.0), (0.0, 0.1)]
    assert [len(c) for c in ev.chunks(jobs, 64)] == [2, 2, 2]  # one engine call per variant


BAD_VARIANTS = {
    "more faulty robots than robots": ("grid.variants=[{faults.byzantine_n:1},{faults.byzantine_n:15,faults.stuck_n:6}]",
                                       "grid.variants[1]={'faults.byzantine_n': 15, 'faults.stuck_n': 6} is invalid: "
                                       "faults.byzantine_n + faults.crash_n + faults.stuck_n=21 is invalid: must be at "
                                       "most robot.n=20"),
    "unknown key": ("grid.variants=[{faults.liars:2}]", "grid.variants[0]='faults.liars' is invalid: must be a key in"),
    "an axis of its own": ("grid.variants=[{arena.fill_ratio:0.4}]", "an axis of its own"),
    "wrong type": ("grid.variants=[{faults.byzantine_n:many}]", "grid.variants[0].faults.byzantine_n='many' is invalid"),
    "negative count": ("grid.variants=[{faults.crash_n:-1}]", "faults.crash_n=-1 is invalid: must be an integer"),
    "repeated": ("grid.variants=[{faults.byzantine_n:2},{faults.byzantine_n:2}]", "must not repeat variants"),
    "the same runs": ("grid.variants=[{},{faults.crash_at_s:100}]",
                      "grid.variants[1]={'faults.crash_at_s': 100} is invalid: runs exactly the same config as "
                      "grid.variants[0]"),
    "not a map": ("grid.variants=[3]", "grid.variants=[3]; Cannot assign int to Dict[str, Any]"),  # the schema's
}


@pytest.mark.parametrize("name", list(BAD_VARIANTS))
def test_bad_variants_are_one_line_errors_through_the_cli_and_write_nothing(name, tmp_path, capsys):
    override, message = BAD_VARIANTS[name]
    args = ["abm", "evaluate", "grid=resilience", "n_seeds=2", "sim.duration_s=5", override,
            f"store.root={tmp_path / 'store'}", f"out_dir={tmp_path / 'out'}"]
    with pytest.raises(SystemExit) as exc:
        cli.main(args)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("abm evaluate: error: "), err
    assert message in err[0], err[0]
    assert list(tmp_path.iterdir()) == []


# --- a small campaign end to end -------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    """2 strategies x 4 fault settings x f in {0.40, 0.60} x 6 seeds of 120 s, 20 robots: 96 runs (in this
    process)."""
    tmp = tmp_path_factory.mktemp("resilience")
    args = [*SMALL, f"store.root={tmp / 'store'}", f"out_dir={tmp / 'out'}"]
    with contextlib.chdir(tmp):
        code, out, err = abm_here(None, "evaluate", *args)
    assert code == 0, err[-3000:]
    return tmp, args, out


def test_the_campaign_stores_each_fault_setting(campaign):
    tmp, _, stdout = campaign
    assert "96 runs in the grid, 0 already stored, 96 to run" in stdout
    runs = store.scan(tmp / "store", "runs", "resilience").collect()
    assert runs.height == 96 and runs["run_id"].n_unique() == 96 and set(runs["n_robots"]) == {20}
    settings = runs.group_by("byzantine_n", "crash_n", "crash_at_s", "stuck_n", "stuck_colour").len().sort("len")
    got = sorted((r[0], r[1], r[2] if r[1] else None, r[3]) for r in settings.iter_rows())
    assert got == [(0, 0, None, 0), (0, 0, None, 4), (0, 2, 60.0, 0), (3, 0, None, 0)]
    assert set(settings["len"]) == {24}
    robots = store.scan(tmp / "store", "robots", "resilience").collect()
    per_run = robots.group_by("run_id").agg(*(pl.col("fault").eq(k).sum().alias(k) for k in ("byzantine", "crash",
                                                                                             "stuck")))
    joined = runs.join(per_run, on="run_id")
    assert (joined["byzantine"] == joined["byzantine_n"]).all() and (joined["crash"] == joined["crash_n"]).all()
    assert (joined["stuck"] == joined["stuck_n"]).all()


def test_the_table_is_the_stored_runs_honest_metrics(campaign):
    tmp, _, stdout = campaign
    out = tmp / "out" / "resilience"
    table = pl.read_parquet(out / "resilience.parquet")
    assert table.height == 2 * 4 * 2 and set(table["n_runs"]) == {6}
    assert sorted(set(table["fault"])) == ["byzantine", "crash", "none", "stuck"]
    assert "| dmvd:u-/empirical | random | byzantine=3 | 0.60 | 6 |" in stdout
    assert "| u-/empirical | random | stuck=4:black | 0.40 | 6 |" in (out / "resilience.md").read_text()
    runs = store.scan(tmp / "store", "runs", "resilience").collect()
    for r in table.iter_rows(named=True):
        cell = runs.filter((pl.col("group") == r["group"]) & (pl.col("fill_ratio") == r["fill_ratio"])
                           & (pl.col("byzantine_n") == r["byzantine_n"]) & (pl.col("crash_n") == r["crash_n"])
                           & (pl.col("stuck_n") == r["stuck_n"])).sort("seed")
        assert cell.height == 6 and r["fault_n"] == r["byzantine_n"] + r["crash_n"] + r["stuck_n"]
        k = int(cell["honest_all_final_correct"].sum())
        assert r["exit_prob"] == k / 6
        ci = binomtest(k, 6).proportion_ci(0.95, method="wilson")
        assert r["exit_prob_lo"] == pytest.approx(max(0.0, ci.low), abs=1e-12)
        assert r["exit_prob_hi"] == pytest.approx(min(1.0, ci.high), abs=1e-12)
        assert r["accuracy"] == pytest.approx(cell["honest_accuracy"].mean(), abs=1e-12)  # 20 - fault_n honest each
        cons = cell["honest_consensus_s"].drop_nulls().to_numpy()
        assert len(cons) == k  # consensus exactly where every honest robot ends right
        if k == 0:
            assert math.isnan(r["consensus_s_median"])
        else:
            assert r["consensus_s_median"] == np.median(cons)
        if k >= 2:  # the percentile bootstrap of the median, seeded by (boot_seed, cell)
            key = f"{r['group']}|random|{r['fill_ratio']:.6f}" + ("" if r["faults"] == "none" else f"|{r['faults']}")
            rng = np.random.default_rng([0, zlib.crc32(key.encode())])
            meds = np.median(cons[rng.integers(0, k, size=(200, k))], axis=1)
            assert (r["consensus_s_lo"], r["consensus_s_hi"]) == (np.quantile(meds, 0.025), np.quantile(meds, 0.975))
            assert r["consensus_s_lo"] <= r["consensus_s_median"] <= r["consensus_s_hi"]
    # the faulty robots are not counted: a swarm all right has its honest robots all right, not the other way round
    assert (runs["honest_all_final_correct"] | ~runs["all_final_correct"]).all()
    # fault-free cells: the honest metrics are the swarm's
    clean = runs.filter(pl.col("byzantine_n") + pl.col("crash_n") + pl.col("stuck_n") == 0)
    assert (clean["honest_all_final_correct"] == clean["all_final_correct"]).all()


def test_the_summary_splits_cells_by_fault_setting(campaign):
    tmp, _, _ = campaign
    out = tmp / "out" / "resilience"
    summary = pl.read_parquet(out / "summary.parquet")
    assert summary.height == 16 and sorted(set(summary["faults"])) == [
        "byzantine=3", "crash=2 by 60s", "none", "stuck=4:black"]
    assert "| faults |" in (out / "summary.md").read_text()
    runs = store.scan(tmp / "store", "runs", "resilience").collect()
    row = summary.filter((pl.col("group") == "u-/empirical") & (pl.col("faults") == "byzantine=3")
                         & (pl.col("fill_ratio") == 0.40)).row(0, named=True)
    cell = runs.filter((pl.col("group") == "u-/empirical") & (pl.col("byzantine_n") == 3) & (pl.col("fill_ratio") == 0.40))
    assert row["accuracy"] == pytest.approx(cell["honest_accuracy"].mean(), abs=1e-12)
    assert row["median_fitness"] == cell["fitness"].median()


def test_the_figures_are_written(campaign):
    tmp, _, stdout = campaign
    out = tmp / "out" / "resilience"
    for name in ("resilience_byzantine_exit", "resilience_byzantine_consensus", "resilience_crash_stuck",
                 "figure4_fitness"):
        assert (out / f"{name}.png").stat().st_size > 10_000, name
    assert "summary and 5 figures" in stdout  # figures 4 and 6 (fault-free runs; no series) and the three above
    table = pl.read_parquet(out / "resilience.parquet")
    assert resilience_figures.save_figures(table.filter(pl.col("fault") == "none"), tmp / "none") == {}
    only_byzantine = resilience_figures.save_figures(table.filter(pl.col("fault") != "stuck")
                                                     .filter(pl.col("fault") != "crash"), tmp / "byz")
    assert sorted(only_byzantine) == ["resilience_byzantine_consensus", "resilience_byzantine_exit"]


def test_a_second_evaluate_runs_nothing(campaign, capsys, monkeypatch):
    tmp, args, _ = campaign
    root = tmp / "store"
    before = sorted(p.name for p in root.rglob("*.parquet"))
    table = pl.read_parquet(tmp / "out" / "resilience" / "resilience.parquet")
    # the report's tables are written again (and compared below); its figures, nearly all of the time here and
    # drawn from the same store, are the first evaluate's (test_the_figures_are_written)
    drawn = []
    for module in (figures, resilience_figures):
        monkeypatch.setattr(module, "save_figures", lambda *a, _m=module.__name__, **k: drawn.append(_m) or {})
    with contextlib.chdir(tmp):
        cli.main(["abm", "evaluate", *args])
    assert drawn == [figures.__name__, resilience_figures.__name__]  # the report ran up to its figures
    assert "96 already stored, 0 to run" in capsys.readouterr().out
    assert sorted(p.name for p in root.rglob("*.parquet")) == before
    assert pl.read_parquet(tmp / "out" / "resilience" / "resilience.parquet").equals(table)  # reproducible


def test_notebook_shows_the_study(campaign, monkeypatch):
    tmp, _, _ = campaign
    _, outs = execute_notebook(NOTEBOOK, monkeypatch, ABM_STORE=tmp / "store", ABM_CAMPAIGN="resilience", ABM_N_BOOT=200)
    text = "".join(o.get("text", "") for o in outs)
    assert "96 runs of 20 robots, 4 fault settings" in text and "96 runs in 16 cells" in text
    assert any("| dmvd:u-/empirical | random | crash=2 by 60s | 0.40 | 6 |" in o.get("data", {}).get("text/markdown", "")
               for o in outs)
    assert sum("image/png" in o.get("data", {}) for o in outs) == 3
    table = strategy_study.study(tmp / "store", "resilience", n_boot=200)
    assert table.equals(pl.read_parquet(tmp / "out" / "resilience" / "resilience.parquet"))
