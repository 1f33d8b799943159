"""The difficulty study (issue 17): surfaces as a grid dimension (plan, chunks, cells, summaries), the
study's statistics against hand computations, `abm evaluate grid=difficulty` end to end and
notebooks/difficulty.ipynb executed on its campaign."""

from __future__ import annotations

import contextlib
import dataclasses
import math
from pathlib import Path

import nbformat
import numpy as np
import polars as pl
import pytest
from nbclient import NotebookClient
from nbclient.exceptions import CellExecutionError
from scipy.stats import spearmanr

from abm import api
from abm.studies import analysis
from abm.studies import difficulty
from abm import store
from abm.commands import evaluate as ev
from abm.config import SimConfig, StoreConfig
from abm.errors import ConfigError
from abm.executors import ExecutorConfig
from conftest import abm_here
from test_analysis import frame

NOTEBOOK = Path(__file__).resolve().parent.parent / "notebooks" / "difficulty.ipynb"


def tiny(tmp_path, **kw) -> ev.EvaluateConfig:
    cfg = ev.EvaluateConfig(n_seeds=2, campaign="d", out_dir=str(tmp_path / "out"), report=False, progress=False,
                            store=StoreConfig(root=str(tmp_path / "store")), sim=SimConfig(duration_s=20.0),
                            executor=ExecutorConfig(kind="inline"))
    cfg.grid.fill_ratios = [0.48, 0.52]
    return dataclasses.replace(cfg, **kw)


# --- the plan ---------------------------------------------------------------------------------------

def test_surfaces_multiply_the_grid_and_random_keeps_the_paper_ids(tmp_path):
    paper = ev.plan(tiny(tmp_path))
    cfg = tiny(tmp_path)
    cfg.grid.patterns = ["random", "blocks:2", "stripes:width=2,orientation=horizontal"]
    jobs = ev.plan(cfg)
    assert len(jobs) == 4 * 3 * 2 * 2
    assert sorted({j.surface for j in jobs}) == ["blocks:side=2", "random", "stripes:width=2,orientation=horizontal"]
    assert len({j.run_id for j in jobs}) == len(jobs)
    # the random surface of a difficulty grid is the paper grid's: same ids, so campaigns can share runs
    assert [j.run_id for j in jobs if j.surface == "random"] == [j.run_id for j in paper]
    for j in jobs:
        assert j.run_id == api.run_id(ev.run_config(cfg, j.fill_ratio, j.surface), j.controller, j.seed)
    chunks = ev.chunks(jobs, 64)
    assert all(len({(j.fill_ratio, j.surface) for j in c}) == 1 for c in chunks)
    assert sum(map(len, chunks)) == len(jobs)


def test_an_empty_pattern_list_runs_the_arenas_own_surface(tmp_path):
    cfg = tiny(tmp_path)
    cfg.arena = dataclasses.replace(cfg.arena, pattern="blocks", block_side_tiles=3)
    jobs = ev.plan(cfg)
    assert {j.surface for j in jobs} == {"blocks:side=3"}
    rc = ev.run_config(cfg, 0.52, jobs[0].surface)
    assert (rc.arena.pattern, rc.arena.block_side_tiles, rc.arena.fill_ratio) == ("blocks", 3, 0.52)


@pytest.mark.parametrize("patterns, match", [
    (["blocks", "blocks:4"], r"grid.patterns=\['blocks', 'blocks:4'\] is invalid: must not repeat surfaces"),
    (["hexagons"], r"grid.patterns='hexagons' is invalid"),
    (["checkerboard"], r"grid.patterns='checkerboard:cell=1' is invalid: at grid fill ratio 0.48: arena.fill_ratio=0.48"),
    (["image:path=/no/such.png"], r"grid.patterns='image:path=/no/such.png,threshold=rank' is invalid: .*arena.image_path"),
    (["blocks:side=0"], r"arena.block_side_tiles=0"),
])
def test_bad_surfaces_are_one_line_errors(tmp_path, patterns, match):
    cfg = tiny(tmp_path)
    cfg.grid.patterns = patterns
    with pytest.raises(ConfigError, match=match) as err:
        ev.plan(cfg)
    assert "\n" not in str(err.value)


def test_the_difficulty_grid_composes():
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from abm import hydra_conf

    with initialize_config_dir(config_dir=hydra_conf.CONF_DIR, version_base=None):
        cfg = OmegaConf.to_object(compose(config_name="evaluate", overrides=["grid=difficulty"]))
        assert cfg.campaign == "difficulty" and cfg.record.series_every_s is None and cfg.grid.difficulty
        assert cfg.grid.patterns == ["random", "blocks:2", "blocks:4", "blocks:8", "stripes:4"]
        assert cfg.grid.fill_ratios == [0.40, 0.48, 0.52, 0.60] and len(cfg.grid.groups) == 6
        assert cfg.n_seeds == 100 and cfg.sim.duration_s == 3600
        paper = OmegaConf.to_object(compose(config_name="evaluate"))
        assert (paper.campaign, paper.record.series_every_s, paper.grid.patterns) == ("paper", 1.0, [])
        quoted = OmegaConf.to_object(compose(config_name="evaluate", overrides=[
            "grid=difficulty", "campaign=x", "grid.patterns=[random,'stripes:width=2,orientation=horizontal']"]))
        assert quoted.campaign == "x" and quoted.grid.patterns[1] == "stripes:width=2,orientation=horizontal"


# --- cells and summaries split by surface --------------------------------------------------------------

def test_summaries_split_by_surface_and_compare_within_it(tmp_path):
    cfg = tiny(tmp_path)
    cfg.grid.patterns = ["random", "blocks:4"]
    ev.evaluate(cfg)
    root = cfg.store.root
    s = analysis.summarize(root, "d", n_boot=100)
    assert s.height == 4 * 2 * 2
    assert s.select("surface", "fill_ratio").unique(maintain_order=True).rows() == [
        ("random", 0.48), ("random", 0.52), ("blocks:side=4", 0.48), ("blocks:side=4", 0.52)]
    runs = analysis.with_surface(store.scan(root, "runs", "d").collect())
    for row in s.iter_rows(named=True):
        cell = runs.filter((pl.col("group") == row["group"]) & (pl.col("surface") == row["surface"])
                           & (pl.col("fill_ratio") == row["fill_ratio"]))
        assert row["n_runs"] == cell.height == 2
        assert row["median_fitness"] == pytest.approx(float(np.median(cell["fitness"].to_numpy())))
        if row["baseline"] is not None:
            base = runs.filter((pl.col("group") == row["baseline"]) & (pl.col("surface") == row["surface"])
                               & (pl.col("fill_ratio") == row["fill_ratio"]))["fitness"].to_numpy()
            m = float(np.median(base))
            expected = 100 * (1 - float(np.median(cell["fitness"].to_numpy())) / m) if m else math.nan
            assert row["median_reduction_pct"] == pytest.approx(expected, nan_ok=True)
    # the random cells are those of a random-only campaign of the same runs: other surfaces change nothing
    paper_ids = [j.run_id for j in ev.plan(tiny(tmp_path))]
    alone = analysis.summarize(root, "d", n_boot=100, run_ids=paper_ids)
    assert alone.equals(s.filter(pl.col("surface") == "random"))
    table = analysis.format_table(s)
    assert "| surface |" in table.splitlines()[0] and "| blocks:side=4 | 0.52 |" in table


# --- the study's statistics on a hand-made store ---------------------------------------------------------

SURFACES = {"random": ("random", "", 0.0, 40), "blocks:side=4": ("blocks", "side=4", 0.7, 5),
            "stripes:width=4,orientation=vertical": ("stripes", "width=4,orientation=vertical", 0.75, 6)}


def _hand_store(root) -> dict:
    """2 groups x 3 surfaces x 2 fills x 6 seeds; robots_correct and decision times chosen per cell."""
    runs, robots, truth = [], [], {}
    for gi, group in enumerate(["u-/empirical", "u+/empirical"]):
        for si, (label, (pattern, params, moran, patches)) in enumerate(SURFACES.items()):
            for fi, f in enumerate([0.48, 0.60]):
                correct = [(seed + gi + si + fi) % 5 for seed in range(6)]
                truth[(group, label, f)] = correct
                for seed in range(6):
                    rid = f"{group}-{label}-{f}-{seed}"
                    runs.append(dict(run_id=rid, campaign="h", seed=seed, group=group, fill_ratio=f,
                                     fill_ratio_true=math.ceil(f * 256) / 256, n_robots=4,
                                     robots_correct=correct[seed], pattern=pattern, pattern_params=params, tiles=16,
                                     moran_i=moran + 0.01 * seed, n_patches=patches + seed,
                                     mean_patch_tiles=256 / (patches + seed), boundary_share=0.5 - moran / 2,
                                     block_entropy=4 - 2 * moran, feedback=group.startswith("u+")))
                    for r in range(4):
                        decided = not (seed == 1 and r == 0)
                        robots.append(dict(run_id=rid, robot=r, first_decision=1 if decided else -1,
                                           first_decision_s=(10.0 * (r + 1) + seed + 7 * si) if decided else math.nan))
    store.write_tables(root, "h", {"runs": frame("runs", runs), "robots": frame("robots", robots),
                                   "decisions": frame("decisions", [])})
    return truth


def test_study_cells_correlations_and_intervals_by_hand(tmp_path):
    truth = _hand_store(tmp_path)
    s = difficulty.study(tmp_path, "h", n_boot=400, seed=3)
    cells, corr = s["cells"], s["correlations"]
    assert cells.height == 12 and s["pooled"].height == 6
    for row in cells.iter_rows(named=True):
        correct = truth[(row["group"], row["surface"], row["fill_ratio"])]
        assert row["accuracy"] == pytest.approx(sum(correct) / 24)
        assert row["accuracy_ci_lo"] <= row["accuracy"] <= row["accuracy_ci_hi"]
        si = list(SURFACES).index(row["surface"])
        times = [10.0 * (r + 1) + k + 7 * si for k in range(6) for r in range(4) if not (k == 1 and r == 0)]
        assert row["decision_s_median"] == pytest.approx(np.median(times))
        assert row["decided_share"] == pytest.approx(23 / 24)
        assert row["moran_i"] == pytest.approx(SURFACES[row["surface"]][2] + 0.025)
        assert row["fill_distance"] == pytest.approx(abs(math.ceil(row["fill_ratio"] * 256) / 256 - 0.5))
    for r in corr.iter_rows(named=True):
        x, y = cells[r["metric"]].to_numpy(), cells[r["target"]].to_numpy()
        if np.ptp(x) == 0:
            assert math.isnan(r["rho"])
            continue
        assert r["rho"] == pytest.approx(spearmanr(x, y).statistic)
        assert r["rho_ci_lo"] <= r["rho"] + 1e-12 and r["rho"] <= r["rho_ci_hi"] + 1e-12 or math.isnan(r["rho_ci_lo"])
        strata = [(cells["group"].to_numpy() == g) & (cells["fill_ratio"].to_numpy() == f)
                  for g in ("u-/empirical", "u+/empirical") for f in (0.48, 0.60)]
        each = [spearmanr(x[m], y[m]).statistic for m in strata if np.ptp(x[m]) > 0 and np.ptp(y[m]) > 0]
        assert r["n_strata"] == len(each)
        if each:
            assert r["within_rho"] == pytest.approx(np.mean(each))
            assert r["within_ci_lo"] <= r["within_rho"] + 1e-12 and r["within_rho"] <= r["within_ci_hi"] + 1e-12
        else:
            assert math.isnan(r["within_rho"])
    again = difficulty.study(tmp_path, "h", n_boot=400, seed=3)
    assert all(again[k].equals(s[k]) for k in s)
    md = difficulty.format_study(s)
    assert "| blocks:side=4 | 0.60 |" in md and "Best predictor of the error rate" in md
    with pytest.raises(ValueError, match="has no runs"):
        difficulty.study(tmp_path, "nothing")


# --- abm evaluate grid=difficulty end to end, and the notebook on its campaign ---------------------------

@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    """`abm evaluate grid=difficulty` of a small campaign, in this process."""
    tmp = tmp_path_factory.mktemp("difficulty")
    # two of the preset's six groups, a baseline and its optimized group: the figures, most of the time here, are
    # drawn per group and feedback mode (one mode: half the panels); the preset itself is
    # test_the_difficulty_grid_composes's, both modes in one study test_study_cells_correlations_and_intervals_by_hand's
    args = ["evaluate", "grid=difficulty", "n_seeds=2", "sim.duration_s=30", "grid.fill_ratios=[0.48,0.60]",
            "grid.groups=[u+/empirical,u+/optimized_u_plus]",
            f"store.root={tmp / 'store'}", f"out_dir={tmp / 'eval'}", "progress=false", "n_boot=100"]
    with contextlib.chdir(tmp):
        code, out, err = abm_here(None, *args)
    assert code == 0, err
    return tmp, out


def test_evaluate_grid_difficulty_writes_the_study(campaign):
    tmp, out = campaign
    assert "campaign 'difficulty': 40 runs in the grid" in out and "Best predictor of the error rate" in out
    folder = tmp / "eval" / "difficulty"
    names = {p.name for p in folder.iterdir()}
    assert {"summary.md", "difficulty.md", "difficulty_cells.parquet", "difficulty_pooled.parquet",
            "difficulty_correlations.parquet", "difficulty_accuracy.png", "difficulty_time.png",
            "surface_gallery.png", "figure4_fitness.png"} <= names
    assert "figure5_belief.png" not in names  # no series in the difficulty grid
    cells = pl.read_parquet(folder / "difficulty_cells.parquet")
    assert cells.height == 2 * 5 * 2 and set(cells["surface"]) == {
        "random", "blocks:side=2", "blocks:side=4", "blocks:side=8", "stripes:width=4,orientation=vertical"}
    # clustering grows with the patch side, as stored per run
    moran = dict(cells.group_by("surface").agg(pl.col("moran_i").mean()).iter_rows())
    assert moran["random"] < moran["blocks:side=2"] < moran["blocks:side=4"] < moran["blocks:side=8"]
    runs = store.scan(tmp / "store", "runs", "difficulty").collect()
    assert runs.height == 40 and runs["moran_i"].null_count() == 0


@pytest.fixture(scope="module")
def notebook(campaign):
    """notebooks/difficulty.ipynb executed on the campaign; then, in the same kernel (its start and imports paid
    once), the notebook's own first two code cells again with ABM_CAMPAIGN naming a campaign without runs:
    (the executed notebook, the CellExecutionError of that second pass or None)."""
    tmp, _ = campaign
    nb = nbformat.read(NOTEBOOK, as_version=4)
    code = [c for c in nb.cells if c.cell_type == "code"]
    again = [nbformat.v4.new_code_cell("import os\nos.environ['ABM_CAMPAIGN'] = 'nothing_here'")]
    again += [nbformat.v4.new_code_cell(c.source) for c in code[:2]]
    error = None
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("ABM_STORE", str(tmp / "store"))
        mp.setenv("ABM_CAMPAIGN", "difficulty")
        mp.setenv("ABM_N_BOOT", "100")
        client = NotebookClient(nb, timeout=300, kernel_name="python3",
                                resources={"metadata": {"path": str(NOTEBOOK.parent)}})
        with client.setup_kernel():
            for index, cell in enumerate(nb.cells):
                client.execute_cell(cell, index)
            client.nb = nbformat.v4.new_notebook(cells=again)
            try:
                for index, cell in enumerate(again):
                    client.execute_cell(cell, index)
            except CellExecutionError as e:
                error = e
    return nb, again, error


def _outputs(nb, kind):
    return [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []) if kind in o.get("data", {})]


def test_notebook_shows_the_study(notebook):
    nb, _, _ = notebook
    assert "campaign difficulty" in nb.cells[1].outputs[0]["text"]
    tables = [o["data"]["text/markdown"] for o in _outputs(nb, "text/markdown")]
    assert any("| blocks:side=8 | 0.60 |" in t for t in tables)
    assert any("Spearman rho" in t for t in tables)
    assert any("| u+/optimized_u_plus | stripes:width=4,orientation=vertical | 0.48 |" in t for t in tables)
    assert len(_outputs(nb, "image/png")) == 3
    text = [o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert any("best predictor of the error rate" in t for t in text)


def test_notebook_fails_loudly_on_an_empty_campaign(notebook):
    _, again, error = notebook
    assert "campaign nothing_here" in again[1].outputs[0]["text"]  # the notebook's cell read the new campaign
    assert error is not None and "has no runs" in str(error)
    assert again[2].outputs[-1]["output_type"] == "error" and again[2].outputs[-1]["ename"] == "ValueError"
