"""The paper's Figure 3 (PSO progression) drawn from the store's `pso` table: every particle's
fitness per iteration (dots), the swarm mean, the mean personal best and the global best."""

from __future__ import annotations

import os
from pathlib import Path

import polars as pl

from abm import store


def progression(root: str | os.PathLike, campaign: str, optimization_id: str) -> tuple[pl.DataFrame, pl.DataFrame]:
    """(particle rows, per-iteration summary) of one optimization."""
    rows = (store.scan(root, "pso", campaign).filter(pl.col("optimization_id") == optimization_id)
            .collect().unique(["iteration", "particle"], keep="last").sort(["iteration", "particle"]))
    summary = (rows.group_by("iteration").agg(
        pl.col("fitness").mean().alias("swarm_mean"), pl.col("pbest_fitness").mean().alias("pbest_mean"),
        pl.col("gbest_fitness").first().alias("gbest")).sort("iteration"))
    return rows, summary


def figure3(root: str | os.PathLike, campaign: str, optimization_id: str, out: str | os.PathLike,
            title: str | None = None) -> Path:
    """Write Figure 3 of one optimization as a PNG (Agg canvas, no pyplot state touched)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    rows, summary = progression(root, campaign, optimization_id)
    if rows.is_empty():
        raise ValueError(f"the store at {root} holds no pso rows of {optimization_id!r} in campaign {campaign!r}")
    fig = Figure(figsize=(8, 4.5), dpi=120)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.scatter(rows["iteration"], rows["fitness"], s=9, color="tab:green", alpha=0.6, label="particle fitness")
    ax.plot(summary["iteration"], summary["swarm_mean"], color="tab:purple", lw=1.5, label="swarm mean")
    ax.plot(summary["iteration"], summary["pbest_mean"], color="tab:orange", lw=1.5, label="mean personal best")
    ax.plot(summary["iteration"], summary["gbest"], color="black", lw=2, drawstyle="steps-post", label="global best")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("iteration")
    ax.set_ylabel("fitness  (mu + gamma sigma, lower is better)")
    ax.set_title(title or f"PSO progression: {optimization_id}")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, format="png")
    return out
