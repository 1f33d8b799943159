"""The difficulty study (issue 17): how the surface moves accuracy and decision time, from the store.

Cells are (group, surface, fill ratio) as in abm.studies.analysis. Per cell, from the `runs` and `robots` tables:
- accuracy: share of robots whose final decision is right (`robots_correct`, judged against each run's
  own surface), with a percentile bootstrap 95 % interval resampling runs; error_rate = 1 - accuracy;
- decision time: median first-decision time of the robots that decided, with a bootstrap interval
  resampling runs (all robots of a drawn run), and the share of robots that decided;
- the surface metrics (abm.world.surface_metrics), averaged over the cell's runs, and fill_distance =
  |fill_ratio_true - 0.5| (the paper's only difficulty knob).
`pooled` is the same per (surface, fill ratio) over all groups.

Which metric predicts difficulty: Spearman's rank correlation across cells of each metric (cell mean)
with the error rate and with the median decision time, a percentile bootstrap interval resampling
cells, and scipy's p-value; and the same within strata of one group and one fill ratio (the surfaces
under the same controller at the same fill: Spearman's rho inside each stratum, averaged over the
strata, with a bootstrap interval resampling strata), which asks whether a metric still orders the
surfaces once the controller and the fill are fixed. Every interval uses a numpy Generator seeded
from (seed, cell or metric), so the study is a pure function of the store's rows and the seed.
"""

from __future__ import annotations

import math
import warnings
import zlib
from pathlib import Path

import numpy as np
import polars as pl
from scipy.stats import rankdata, spearmanr

from abm.studies import analysis
from abm.store.atomic import atomic_path

METRICS = ("fill_distance", "fill_ratio_true", "moran_i", "n_patches", "mean_patch_tiles", "boundary_share",
           "block_entropy")
TARGETS = ("error_rate", "decision_s_median")
CELL = ["group", "surface", "fill_ratio"]
POOLED = ["surface", "fill_ratio"]
LABELS = {
    "fill_distance": "distance of the fill from 0.5", "fill_ratio_true": "true fill ratio", "moran_i": "Moran's I",
    "n_patches": "patches (both colours)", "mean_patch_tiles": "mean patch size (tiles)",
    "boundary_share": "boundary share", "block_entropy": "2x2 block entropy (bits)",
    "error_rate": "error rate", "decision_s_median": "median first decision (s)", "accuracy": "accuracy",
}


def _rng(seed: int, *key) -> np.random.Generator:
    return np.random.default_rng([int(seed), zlib.crc32("|".join(map(repr, key)).encode())])


def _quantiles(x: np.ndarray, level: float) -> tuple[float, float]:
    x = x[np.isfinite(x)]
    if len(x) == 0:
        return (math.nan, math.nan)
    q = (1 - level) / 2
    lo, hi = np.quantile(x, [q, 1 - q])
    return float(lo), float(hi)


def load(root, campaign: str, run_ids=None) -> tuple[pl.DataFrame, pl.DataFrame]:
    """(runs with `surface` and `fill_distance`, robots) of the campaign, sorted by cell and seed."""
    runs = analysis.with_surface(analysis.runs(root, campaign, run_ids).collect())
    runs = runs.with_columns((pl.col("fill_ratio_true") - 0.5).abs().alias("fill_distance")).sort([*CELL, "seed",
                                                                                                  "run_id"])
    robots = (analysis.robots(root, campaign, run_ids).select("run_id", "robot", "first_decision", "first_decision_s")
              .collect().sort(["run_id", "robot"]))
    return runs, robots


def _decision_matrix(run_ids: list[str], robots: pl.DataFrame) -> np.ndarray:
    """[runs, max robots] first-decision times, NaN for robots that never decided (and padding)."""
    rb = robots.filter(pl.col("run_id").is_in(run_ids))
    index = {r: i for i, r in enumerate(run_ids)}
    width = max(1, int(rb["robot"].max()) + 1) if rb.height else 1
    out = np.full((len(run_ids), width), np.nan)
    t = rb["first_decision_s"].fill_null(math.nan).to_numpy().astype(float)
    t[rb["first_decision"].to_numpy() < 0] = math.nan
    out[[index[r] for r in rb["run_id"].to_list()], rb["robot"].to_numpy()] = t
    return out


def cells(runs: pl.DataFrame, robots: pl.DataFrame, keys: list[str], *, n_boot: int = 2000, seed: int = 0,
          level: float = 0.95) -> pl.DataFrame:
    """One row per `keys` cell: runs, accuracy and median decision time with intervals, metric means."""
    rows = []
    for key, r in runs.partition_by(keys, as_dict=True, maintain_order=True).items():
        correct = r["robots_correct"].to_numpy().astype(float)
        n_rob = r["n_robots"].to_numpy().astype(float)
        rng = _rng(seed, *key, "accuracy")
        pick = rng.integers(0, r.height, size=(n_boot, r.height))
        acc = correct.sum() / n_rob.sum()
        acc_lo, acc_hi = _quantiles(correct[pick].sum(1) / n_rob[pick].sum(1), level)
        times = _decision_matrix(r["run_id"].to_list(), robots)
        decided = np.isfinite(times)
        med = float(np.median(times[decided])) if decided.any() else math.nan
        pick = _rng(seed, *key, "decision").integers(0, r.height, size=(n_boot, r.height))
        with warnings.catch_warnings():  # a resample in which nobody decided: NaN, left out of the interval
            warnings.simplefilter("ignore", RuntimeWarning)
            meds = np.nanmedian(times[pick].reshape(n_boot, -1), axis=1)
        t_lo, t_hi = _quantiles(meds, level)
        row = dict(zip(keys, key))
        row.update(n_runs=r.height, accuracy=acc, accuracy_ci_lo=acc_lo, accuracy_ci_hi=acc_hi,
                   error_rate=1.0 - acc, decided_share=float(decided.sum() / n_rob.sum()),
                   decision_s_median=med, decision_ci_lo=t_lo, decision_ci_hi=t_hi)
        for m in METRICS:
            v = r[m].cast(pl.Float64).fill_null(math.nan).to_numpy()
            row[m] = float(np.nanmean(v)) if np.isfinite(v).any() else math.nan
            row[f"{m}_sd"] = float(np.nanstd(v, ddof=1)) if np.isfinite(v).sum() > 1 else math.nan
        rows.append(row)
    if not rows:
        return pl.DataFrame()
    out = pl.DataFrame(rows)
    return _sort(out, keys)


def _sort(df: pl.DataFrame, keys: list[str]) -> pl.DataFrame:
    surfaces = sorted(df["surface"].unique().to_list(), key=analysis.surface_sort_key)
    df = df.join(pl.DataFrame({"surface": surfaces, "_s": list(range(len(surfaces)))}), on="surface")
    order = ["_s", "fill_ratio"]
    if "group" in keys:
        groups = sorted(df["group"].unique().to_list(), key=analysis._sort_key)
        df = df.join(pl.DataFrame({"group": groups, "_g": list(range(len(groups)))}), on="group")
        order.append("_g")
    return df.sort(order).drop([c for c in ("_s", "_g") if c in df.columns])


def spearman_rows(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Spearman's rho of each row pair of x, y [R, n] (average ranks for ties; NaN where a row is constant
    or has fewer than 3 values)."""
    x, y = np.atleast_2d(x), np.atleast_2d(y)
    if x.shape[1] < 3:
        return np.full(x.shape[0], math.nan)
    rx = rankdata(x, axis=1) - (x.shape[1] + 1) / 2
    ry = rankdata(y, axis=1) - (y.shape[1] + 1) / 2
    with np.errstate(invalid="ignore", divide="ignore"):
        return (rx * ry).sum(1) / np.sqrt((rx * rx).sum(1) * (ry * ry).sum(1))


def correlations(cell_rows: pl.DataFrame, *, n_boot: int = 2000, seed: int = 0, level: float = 0.95) -> pl.DataFrame:
    """Spearman rho of every metric with every target across cells, overall and within (group, fill
    ratio) strata (cells where the metric or the target is undefined are left out)."""
    out = []
    keys = [k for k in ("group", "fill_ratio") if k in cell_rows.columns]
    stratum_all = cell_rows.select(pl.concat_str([pl.col(k).cast(pl.String) for k in keys], separator="|")).to_series()
    stratum_all = stratum_all.to_numpy()
    for target in TARGETS:
        for m in METRICS:
            x_all = cell_rows[m].to_numpy().astype(float)
            y_all = cell_rows[target].to_numpy().astype(float)
            ok = np.isfinite(x_all) & np.isfinite(y_all)
            x, y, stratum = x_all[ok], y_all[ok], stratum_all[ok]
            n = len(x)
            rho, p = (math.nan, math.nan)
            if n >= 3 and np.ptp(x) > 0 and np.ptp(y) > 0:
                res = spearmanr(x, y)
                rho, p = float(res.statistic), float(res.pvalue)
            idx = _rng(seed, m, target, "overall").integers(0, max(n, 1), size=(n_boot, n))
            lo, hi = _quantiles(spearman_rows(x[idx], y[idx]), level) if n else (math.nan, math.nan)
            each = np.array([spearman_rows(x[stratum == k], y[stratum == k])[0] for k in dict.fromkeys(stratum)])
            each = each[np.isfinite(each)]  # a stratum where the metric or the target does not vary says nothing
            within, wlo, whi = math.nan, math.nan, math.nan
            if len(each):
                within = float(each.mean())
                pick = _rng(seed, m, target, "within").integers(0, len(each), size=(n_boot, len(each)))
                wlo, whi = _quantiles(each[pick].mean(axis=1), level)
            out.append(dict(metric=m, target=target, n_cells=int(n), rho=rho, rho_ci_lo=lo, rho_ci_hi=hi,
                            p_value=p, n_strata=int(len(each)), within_rho=within, within_ci_lo=wlo,
                            within_ci_hi=whi))
    return pl.DataFrame(out)


def study(root, campaign: str, *, n_boot: int = 2000, seed: int = 0, run_ids=None) -> dict[str, pl.DataFrame]:
    """{'cells': per (group, surface, fill), 'pooled': per (surface, fill), 'correlations': ...}."""
    runs, robots = load(root, campaign, run_ids)
    if runs.height == 0:
        raise ValueError(f"campaign {campaign!r} has no runs in {root}")
    per_cell = cells(runs, robots, CELL, n_boot=n_boot, seed=seed)
    return {"cells": per_cell, "pooled": cells(runs, robots, POOLED, n_boot=n_boot, seed=seed),
            "correlations": correlations(per_cell, n_boot=n_boot, seed=seed)}


def _f(v, fmt: str) -> str:
    return "–" if v is None or (isinstance(v, float) and math.isnan(v)) else fmt.format(v)


def _ci(row, col: str, lo: str, hi: str, fmt: str) -> str:
    return f"{_f(row[col], fmt)} [{_f(row[lo], fmt)}, {_f(row[hi], fmt)}]"


def format_cells(df: pl.DataFrame) -> str:
    """Accuracy and median first decision (with 95 % intervals) and the metric means, as markdown."""
    has_group = "group" in df.columns
    head = (["group"] if has_group else []) + ["surface", "f", "runs", "accuracy [95% CI]", "decided",
                                               "median first decision s [95% CI]", "Moran's I", "patches",
                                               "boundary", "entropy"]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    for r in df.iter_rows(named=True):
        cells_ = ([r["group"]] if has_group else []) + [
            r["surface"], f"{r['fill_ratio']:.2f}", str(r["n_runs"]),
            _ci(r, "accuracy", "accuracy_ci_lo", "accuracy_ci_hi", "{:.3f}"), _f(r["decided_share"], "{:.2f}"),
            _ci(r, "decision_s_median", "decision_ci_lo", "decision_ci_hi", "{:.1f}"),
            _f(r["moran_i"], "{:.3f}"), _f(r["n_patches"], "{:.1f}"), _f(r["boundary_share"], "{:.3f}"),
            _f(r["block_entropy"], "{:.2f}")]
        lines.append("| " + " | ".join(cells_) + " |")
    return "\n".join(lines) + "\n"


def format_correlations(df: pl.DataFrame) -> str:
    head = ["metric", "target", "cells", "Spearman rho [95% CI]", "p", "strata",
            "within group and fill: mean rho [95% CI]"]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    for r in df.iter_rows(named=True):
        lines.append("| " + " | ".join([
            LABELS[r["metric"]], LABELS[r["target"]], str(r["n_cells"]),
            _ci(r, "rho", "rho_ci_lo", "rho_ci_hi", "{:+.2f}"), _f(r["p_value"], "{:.2g}"), str(r["n_strata"]),
            _ci(r, "within_rho", "within_ci_lo", "within_ci_hi", "{:+.2f}")]) + " |")
    return "\n".join(lines) + "\n"


def best_predictors(corr: pl.DataFrame, column: str = "rho") -> dict[str, str]:
    """{target: the metric with the largest |rho| (column `rho` across cells, `within_rho` within
    group and fill)}, ignoring NaN."""
    out = {}
    for target in TARGETS:
        part = corr.filter((pl.col("target") == target) & pl.col(column).is_not_nan())
        if part.height:
            out[target] = part.sort(pl.col(column).abs(), descending=True)["metric"][0]
    return out


def format_study(s: dict[str, pl.DataFrame], per_cell: bool = True) -> str:
    """The study as markdown: pooled table, correlations, best predictors (and with per_cell every cell)."""
    lines = ["## Per surface and fill ratio (all groups pooled)", "", format_cells(s["pooled"]),
             "## Rank correlation of each metric with difficulty across cells (group x surface x fill)", "",
             format_correlations(s["correlations"])]
    for column, where in (("rho", "across cells"), ("within_rho", "within group and fill ratio")):
        lines += [f"Best predictor of the {LABELS[t]} {where} (largest |rho|): {LABELS[m]}"
                  for t, m in best_predictors(s["correlations"], column).items()]
    if per_cell:
        lines += ["", "## Per cell", "", format_cells(s["cells"])]
    return "\n".join(lines) + "\n"


def write_study(s: dict[str, pl.DataFrame], out_dir, *, title: str | None = None) -> list[Path]:
    """difficulty.md and difficulty_{cells,pooled,correlations}.parquet in out_dir (each atomic)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    md = (f"# {title}\n\n" if title else "") + format_study(s)
    paths = [out_dir / "difficulty.md"]
    with atomic_path(paths[0]) as tmp:
        tmp.write_text(md, encoding="utf-8")
    for name, df in s.items():
        path = out_dir / f"difficulty_{name}.parquet"
        with atomic_path(path) as tmp:
            df.write_parquet(tmp)
        paths.append(path)
    return paths
