"""The paper's evaluation figures (Chiu et al. 2023, Figures 4-6), drawn from the results store only.

A campaign of several surfaces (abm.world.patterns) gets one row of panels per surface.

Each `figure_*` function reads a campaign through `abm.studies.analysis` and returns a matplotlib Figure
(drawn on an Agg canvas without pyplot, so no global backend is touched and nothing is shown); `save_figures` writes them as PNG. The worst-case fitness line is
n_robots x penalty, with n_robots from the store and the penalty from the fitness config.
"""

from __future__ import annotations

from pathlib import Path

import io

import numpy as np
import polars as pl
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from abm.studies import analysis
from abm.store import atomic
from abm.config import FitnessConfig

# One colour per controller role, lighter shade for the baseline.
_COLOURS = {"empirical": "#8c8c8c", "optimized": "#1f77b4"}
_MODE_COLOURS = {"u-": {"empirical": "#9e9e9e", "optimized": "#1f77b4"},
                 "u+": {"empirical": "#c9a26b", "optimized": "#d62728"}}
FIGURE5_FILL_RATIO = 0.52
FIGURE6_FILL_RATIO = 0.52


def _colour(group: str) -> str:
    feedback, controller = analysis.split_group(group)
    role = "empirical" if controller == analysis.BASELINE else "optimized"
    return _MODE_COLOURS.get(feedback, _COLOURS)[role]


def _figure(figsize) -> Figure:
    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def to_png(fig: Figure, dpi: int = 110) -> bytes:
    """PNG bytes of a figure (what the notebook displays)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


def _modes(groups) -> list[str]:
    """Feedback modes present, u- before u+."""
    return sorted({analysis.split_group(g)[0] for g in groups}, key=lambda m: analysis._sort_key(m + "/")[:2])


def _groups(values: dict) -> list[str]:
    return sorted({g for g, _, _ in values}, key=analysis._sort_key)


def _surfaces(values: dict) -> list[str]:
    """Surfaces present (one row of panels each); ['random'] for an empty campaign."""
    return sorted({s for _, s, _ in values}, key=analysis.surface_sort_key) or ["random"]


def _where(surface: str, several: bool) -> str:
    return f", {surface}" if several else ""


def figure4_fitness(root, campaign: str, *, fitness: FitnessConfig | None = None, run_ids=None,
                    jitter_seed: int = 0) -> Figure:
    """Figure 4: fitness per fill ratio, box + jittered points, one box per group; one panel per surface."""
    values = analysis.fitness_by_cell(root, campaign, run_ids)
    groups = _groups(values)
    surfaces = _surfaces(values)
    ratios = sorted({f for _, _, f in values})
    rng = np.random.default_rng(jitter_seed)
    fig = _figure(figsize=(max(7.5, 2.4 * len(ratios) + 2.5), 4.2 * len(surfaces)))
    axes = fig.subplots(len(surfaces), 1, squeeze=False)[:, 0]
    width = 0.8 / max(len(groups), 1)
    worst = analysis.worst_fitness(root, campaign, fitness)
    for ax, surface in zip(axes, surfaces):
        for gi, group in enumerate(groups):
            pos, data = [], []
            for fi, f in enumerate(ratios):
                x = values.get((group, surface, f))
                if x is None or len(x) == 0:
                    continue
                pos.append(fi + (gi - (len(groups) - 1) / 2) * width)
                data.append(x)
            if not data:
                continue
            colour = _colour(group)
            ax.boxplot(data, positions=pos, widths=width * 0.8, showfliers=False, patch_artist=True,
                       boxprops=dict(facecolor=colour, alpha=0.35, edgecolor=colour),
                       medianprops=dict(color="black"), whiskerprops=dict(color=colour),
                       capprops=dict(color=colour))
            for p, x in zip(pos, data):
                jitter = rng.uniform(-0.3, 0.3, len(x)) * width
                ax.scatter(p + jitter, x, s=6, color=colour, alpha=0.7, linewidths=0)
            ax.scatter([], [], color=colour, label=group)
        ax.axhline(worst, color="black", ls="--", lw=0.8, label=f"worst case ({worst:,.0f} s)")
        ax.set_xticks(range(len(ratios)), [f"{f:.2f}" for f in ratios])
        ax.set_xlabel("fill ratio f (share of white tiles)")
        ax.set_ylabel("fitness (s, lower is better)")
        ax.set_title(f"Fitness per fill ratio — campaign {campaign}" + _where(surface, len(surfaces) > 1))
        ax.set_ylim(bottom=0, top=worst * 1.04)
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0)
    return fig


def figure5_data(root, campaign: str, *, fill_ratio: float = FIGURE5_FILL_RATIO, n_tiles: int | None = None,
                 run_ids=None) -> tuple[float, dict[str, pl.DataFrame]] | None:
    """What Figure 5 draws: the fill ratio shown and {surface: analysis.belief_coverage frame} (surfaces
    with series only); None if the campaign recorded no `series`."""
    f = analysis.nearest_fill_ratio(root, campaign, fill_ratio, run_ids)
    if f is None:
        return None
    surfaces = analysis.surfaces(root, campaign, run_ids)
    frames = {s: analysis.belief_coverage(root, campaign, f, n_tiles=n_tiles, run_ids=run_ids, surface=s)
              for s in surfaces}
    frames = {s: df for s, df in frames.items() if df.height}
    return (f, frames) if frames else None


def figure5_belief(root, campaign: str, *, fill_ratio: float = FIGURE5_FILL_RATIO, n_tiles: int | None = None,
                   run_ids=None, data=False) -> Figure | None:
    """Figure 5: swarm-average belief p = P(f < 0.5) over time, mean +/- sd over runs, with
    coverage (share of tiles sampled at least once); one panel per feedback mode and surface.
    None if the campaign recorded no `series`. `data`: `figure5_data`'s result, if already computed."""
    if data is False:
        data = figure5_data(root, campaign, fill_ratio=fill_ratio, n_tiles=n_tiles, run_ids=run_ids)
    if data is None:
        return None
    f, frames = data
    modes = _modes([g for df in frames.values() for g in df["group"].unique().to_list()])
    several = len(frames) > 1
    fig = _figure(figsize=(5.2 * len(modes), 4.0 * len(frames)))
    axes = fig.subplots(len(frames), len(modes), sharey=True, squeeze=False)
    for row, (surface, df) in zip(axes, frames.items()):
        for ax, mode in zip(row, modes):
            for group in sorted(df["group"].unique().to_list(), key=analysis._sort_key):
                if analysis.split_group(group)[0] != mode:
                    continue
                g = df.filter(pl.col("group") == group).sort("t_s")
                t = g["t_s"].to_numpy()
                m = g["belief_mean"].to_numpy()
                sd = np.nan_to_num(g["belief_sd"].to_numpy())
                colour = _colour(group)
                ax.plot(t, m, color=colour, label=f"{group} belief")
                ax.fill_between(t, np.clip(m - sd, 0, 1), np.clip(m + sd, 0, 1), color=colour, alpha=0.2,
                                linewidth=0)
                ax.plot(t, g["coverage_mean"].to_numpy(), color=colour, ls=":", label=f"{group} coverage")
            ax.axhline(0.5, color="black", lw=0.5, alpha=0.5)
            ax.set_ylim(0, 1)
            ax.set_xlabel("time (s)")
            ax.set_title(f"{mode}, f = {f:.2f}" + _where(surface, several))
            ax.legend(fontsize=7, loc="best")
        row[0].set_ylabel("belief p = P(f < 0.5) / coverage (share of tiles)")
    fig.suptitle(f"Belief and coverage over time — campaign {campaign} (mean ± sd over runs)", fontsize=10)
    return fig


def log_bins(values: np.ndarray, n_bins: int = 20) -> np.ndarray:
    """Logarithmically spaced bin edges covering all positive values."""
    pos = values[values > 0]
    if len(pos) == 0:
        return np.logspace(0, 1, n_bins + 1)
    lo, hi = float(pos.min()), float(pos.max())
    if hi <= lo:
        lo, hi = lo / 1.5, hi * 1.5
    return np.logspace(np.log10(lo), np.log10(hi), n_bins + 1)


def figure6_histograms(root, campaign: str, *, fill_ratio: float = FIGURE6_FILL_RATIO,
                       fitness: FitnessConfig | None = None, n_bins: int = 20, run_ids=None) -> Figure | None:
    """Figure 6: log-binned fitness histograms at f = 0.52, one panel per feedback mode and surface."""
    f = analysis.nearest_fill_ratio(root, campaign, fill_ratio, run_ids)
    if f is None:
        return None
    cells = {(g, s): x for (g, s, ff), x in analysis.fitness_by_cell(root, campaign, run_ids).items() if ff == f}
    surfaces = sorted({s for _, s in cells}, key=analysis.surface_sort_key)
    modes = _modes([g for g, _ in cells])
    edges = log_bins(np.concatenate(list(cells.values())), n_bins)
    worst = analysis.worst_fitness(root, campaign, fitness)
    fig = _figure(figsize=(5.2 * len(modes), 3.8 * len(surfaces)))
    axes = fig.subplots(len(surfaces), len(modes), sharey=True, squeeze=False)
    for row, surface in zip(axes, surfaces):
        values = {g: x for (g, s), x in cells.items() if s == surface}
        for ax, mode in zip(row, modes):
            for group in sorted(values, key=analysis._sort_key):
                if analysis.split_group(group)[0] != mode:
                    continue
                x = values[group]
                ax.hist(np.clip(x, edges[0], edges[-1]), bins=edges, color=_colour(group), alpha=0.5,
                        label=f"{group} (n = {len(x)})", edgecolor=_colour(group))
            ax.axvline(worst, color="black", ls="--", lw=0.8, label=f"worst case ({worst:,.0f} s)")
            ax.set_xscale("log")
            ax.set_xlabel("fitness (s, log bins)")
            ax.set_title(f"{mode}, f = {f:.2f}" + _where(surface, len(surfaces) > 1))
            ax.legend(fontsize=7, loc="upper left")
        row[0].set_ylabel("runs")
        row[0].yaxis.set_major_locator(MaxNLocator(integer=True))
    fig.suptitle(f"Fitness distribution — campaign {campaign}", fontsize=10)
    return fig


def _save(fig: Figure, path: Path, dpi: int) -> None:
    atomic.write_bytes(path, to_png(fig, dpi))


def save_figures(root, campaign: str, out_dir, *, fitness: FitnessConfig | None = None,
                 n_tiles: int | None = None, run_ids=None, dpi: int = 130) -> dict[str, Path]:
    """Write figure4_fitness.png, figure5_belief.png (if series were recorded) and
    figure6_histograms.png into out_dir; returns {name: path} of those written."""
    from concurrent.futures import ThreadPoolExecutor

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {}

    def save(name: str, fig: Figure | None) -> None:
        if fig is not None:
            paths[name] = out_dir / f"{name}.png"
            _save(fig, paths[name], dpi)

    # Figure 5's series statistics (polars and numpy, mostly without the GIL) while 4 and 6 are drawn
    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="abm-figure5") as pool:
        belief = pool.submit(figure5_data, root, campaign, n_tiles=n_tiles, run_ids=run_ids)
        save("figure4_fitness", figure4_fitness(root, campaign, fitness=fitness, run_ids=run_ids))
        save("figure6_histograms", figure6_histograms(root, campaign, fitness=fitness, run_ids=run_ids))
        save("figure5_belief", figure5_belief(root, campaign, data=belief.result()))
    return {name: paths[name] for name in ("figure4_fitness", "figure5_belief", "figure6_histograms") if name in paths}
