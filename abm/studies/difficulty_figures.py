"""Figures of the difficulty study (issue 17): accuracy and decision time against each surface metric,
and a gallery of example surfaces, drawn from a study (abm.studies.difficulty) and the store only.

Like abm.studies.figures, every function returns a matplotlib Figure on an Agg canvas (no pyplot).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import polars as pl
from matplotlib.figure import Figure

from abm.studies import analysis
from abm.store import atomic
from abm.studies import difficulty
from abm.world import surface_metrics as M
from abm.studies.figures import _figure, to_png
from abm.world.scenario import run_surface

_MARKERS = "osD^v<>Pp*hX"
_SURFACE_COLOURS = ["#4c4c4c", "#1f77b4", "#2ca02c", "#d62728", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2",
                    "#17becf", "#bcbd22"]


def _styles(cells: pl.DataFrame) -> tuple[dict, dict]:
    surfaces = sorted(cells["surface"].unique().to_list(), key=analysis.surface_sort_key)
    groups = sorted(cells["group"].unique().to_list(), key=analysis._sort_key)
    colours = {s: _SURFACE_COLOURS[i % len(_SURFACE_COLOURS)] for i, s in enumerate(surfaces)}
    markers = {g: _MARKERS[i % len(_MARKERS)] for i, g in enumerate(groups)}
    return colours, markers


def figure_against_metrics(study: dict, target: str = "accuracy") -> Figure:
    """One panel per metric: every cell (group x surface x fill) at its mean metric value, with the
    cell's `target` ('accuracy' or 'decision') and its bootstrap 95 % interval; the panel title gives
    Spearman's rho across cells with its interval."""
    cells = study["cells"]
    corr = study["correlations"]
    if target == "accuracy":
        y, lo, hi, against, sign = "accuracy", "accuracy_ci_lo", "accuracy_ci_hi", "error_rate", -1.0
        ylabel = "accuracy (share of robots right at the end)"
    elif target == "decision":
        y, lo, hi, against, sign = "decision_s_median", "decision_ci_lo", "decision_ci_hi", "decision_s_median", 1.0
        ylabel = "median first decision (s)"
    else:
        raise ValueError(f"target={target!r}: 'accuracy' or 'decision'")
    colours, markers = _styles(cells)
    n = len(difficulty.METRICS)
    ncol = 4
    nrow = -(-(n + 1) // ncol)
    fig = _figure(figsize=(4.2 * ncol, 3.4 * nrow))
    axes = fig.subplots(nrow, ncol, squeeze=False).reshape(-1)
    for ax, metric in zip(axes, difficulty.METRICS):
        for surface in colours:
            for group in markers:
                part = cells.filter((pl.col("surface") == surface) & (pl.col("group") == group))
                if part.height == 0:
                    continue
                yv = part[y].to_numpy()
                err = np.abs(np.stack([yv - part[lo].to_numpy(), part[hi].to_numpy() - yv]))
                ax.errorbar(part[metric].to_numpy(), yv, yerr=np.nan_to_num(err), fmt=markers[group],
                            color=colours[surface], ms=4, lw=0.8, capsize=1.5, alpha=0.85)
        row = corr.filter((pl.col("metric") == metric) & (pl.col("target") == against)).row(0, named=True)
        rho, rlo, rhi = (sign * row[k] for k in ("rho", "rho_ci_lo", "rho_ci_hi"))
        rlo, rhi = sorted((rlo, rhi))
        ax.set_title(f"{difficulty.LABELS[metric]}: rho {rho:+.2f} [{rlo:+.2f}, {rhi:+.2f}]", fontsize=9)
        ax.set_xlabel(difficulty.LABELS[metric])
        ax.set_ylabel(ylabel, fontsize=8)
    legend_ax = axes[n]
    legend_ax.axis("off")
    for surface, c in colours.items():
        legend_ax.plot([], [], "s", color=c, label=surface)
    for group, m in markers.items():
        legend_ax.plot([], [], m, color="black", mfc="none", label=group)
    legend_ax.legend(loc="center", fontsize=8, frameon=False)
    for ax in axes[n + 1:]:
        ax.axis("off")
    what = "Accuracy" if target == "accuracy" else "Decision time"
    fig.suptitle(f"{what} against the surface's difficulty metrics — one point per cell (95 % intervals)",
                 fontsize=10)
    return fig


def examples(root, campaign: str, run_ids=None) -> dict[tuple[str, float], dict]:
    """{(surface, fill_ratio): the `runs` row of its smallest seed} (a run's surface depends on its seed,
    surface and fill only, not on its group)."""
    runs = analysis.with_surface(analysis.runs(root, campaign, run_ids).collect()).sort(["seed", "run_id"])
    out = {}
    for row in runs.iter_rows(named=True):
        out.setdefault((row["surface"], row["fill_ratio"]), row)
    return out


def figure_gallery(root, campaign: str, run_ids=None) -> Figure:
    """Example surfaces, one per surface (rows) and fill ratio (columns): the smallest seed's tiles,
    regenerated from its `runs` row (abm.world.scenario.run_surface), in the arena frame (y up), with its metrics."""
    ex = examples(root, campaign, run_ids)
    surfaces = sorted({s for s, _ in ex}, key=analysis.surface_sort_key)
    fills = sorted({f for _, f in ex})
    fig = _figure(figsize=(2.6 * len(fills) + 0.5, 3.0 * len(surfaces) + 0.4))
    axes = fig.subplots(len(surfaces), len(fills), squeeze=False)
    for i, surface in enumerate(surfaces):
        for j, f in enumerate(fills):
            ax = axes[i, j]
            ax.set_xticks([])
            ax.set_yticks([])
            row = ex.get((surface, f))
            if row is None:
                ax.axis("off")
                continue
            g = run_surface(row)
            m = M.metrics(g)
            ax.imshow(g, cmap="gray", vmin=0, vmax=1, origin="lower", interpolation="nearest")
            ax.set_title(f"{surface}\nf = {f:.2f}, seed {row['seed']}", fontsize=8)
            ax.set_xlabel(f"I {m['moran_i']:+.2f}  patches {m['n_patches']}\nboundary {m['boundary_share']:.2f}  "
                          f"H2 {m['block_entropy']:.2f} bits", fontsize=7)
    fig.suptitle(f"Example surfaces — campaign {campaign} (white = white tiles; I: Moran's I, H2: 2x2 block "
                 "entropy)", fontsize=9)
    return fig


def save_figures(study: dict, out_dir, root, campaign: str, *, run_ids=None, dpi: int = 130) -> dict[str, Path]:
    """difficulty_accuracy.png, difficulty_time.png, surface_gallery.png in out_dir."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    made = {"difficulty_accuracy": figure_against_metrics(study, "accuracy"),
            "difficulty_time": figure_against_metrics(study, "decision"),
            "surface_gallery": figure_gallery(root, campaign, run_ids)}
    paths = {}
    for name, fig in made.items():
        paths[name] = out_dir / f"{name}.png"
        atomic.write_bytes(paths[name], to_png(fig, dpi))
    return paths
