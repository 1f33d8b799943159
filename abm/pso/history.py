"""Optimizer state -> rows of the store's `pso`, `pso_evals` and `validation` tables (SPEC 10).

`iteration_tables` reads the batch of the last tell held in the state (`last_*`), so the rows of
an iteration can be (re)written from its checkpoint alone. In `pso`, `fitness` is a particle's
aggregate at its evaluated position, `n_evals` the evaluations behind it, `pbest_fitness` and
`gbest_fitness` the bests after that iteration's update. `pso_evals.kind` is `particle` or `pbest`
(a personal best's re-evaluation).
"""

from __future__ import annotations

import numpy as np
import polars as pl

from abm.pso.config import PARAM_NAMES
from abm.pso.core import KIND_NAMES, PARTICLE, PSOState


def _coords(positions: np.ndarray) -> dict[str, np.ndarray]:
    positions = np.asarray(positions, dtype=np.float64)
    if positions.ndim != 2 or positions.shape[1] != len(PARAM_NAMES):
        raise ValueError(f"positions of shape {positions.shape} are not (tau, s, d_mm, h) rows")
    return {name: positions[:, j] for j, name in enumerate(PARAM_NAMES)}


def iteration_tables(optimization_id: str, state: PSOState) -> dict[str, pl.DataFrame]:
    """Rows of iteration `state.iteration - 1` (the last one told)."""
    if state.iteration < 1:
        raise ValueError("no iteration has been told yet")
    it = state.iteration - 1
    rows = state.last_kind == PARTICLE
    particle = state.last_particle[rows]
    n = len(particle)
    pso = pl.DataFrame({
        "optimization_id": [optimization_id] * n,
        "iteration": np.full(n, it, dtype=np.int32),
        "particle": particle.astype(np.int32),
        **_coords(state.last_positions[rows]),
        "fitness": state.fitness[particle],
        "n_evals": np.full(n, state.last_fitness.shape[1], dtype=np.int32),
        "pbest_fitness": state.pbest_fitness[particle],
        "gbest_fitness": np.full(n, state.gbest_fitness),
    })
    m, k = state.last_fitness.shape
    evals = pl.DataFrame({
        "optimization_id": [optimization_id] * (m * k),
        "iteration": np.full(m * k, it, dtype=np.int32),
        "particle": np.repeat(state.last_particle, k).astype(np.int32),
        "kind": [KIND_NAMES[int(c)] for c in np.repeat(state.last_kind, k)],
        "seed": state.last_seeds.reshape(-1).astype(np.int64),
        "fitness": state.last_fitness.reshape(-1),
    })
    return {"pso": pso, "pso_evals": evals}


def validation_table(optimization_id: str, names: list[str], positions: np.ndarray, seeds: np.ndarray,
                     fitness: np.ndarray) -> pl.DataFrame:
    """One row per (candidate, held-out seed); fitness [c, S], seeds [S]."""
    c, s = fitness.shape
    coords = {k: np.repeat(v, s) for k, v in _coords(positions).items()}
    return pl.DataFrame({
        "optimization_id": [optimization_id] * (c * s),
        "candidate": [name for name in names for _ in range(s)],
        **coords,
        "seed": np.tile(np.asarray(seeds, dtype=np.int64), c),
        "fitness": np.asarray(fitness, dtype=np.float64).reshape(-1),
    })


def validation_summary(df: pl.DataFrame, gamma: float) -> pl.DataFrame:
    """Per candidate: n, median, mean, sd, aggregate (mu + gamma sd), in first-appearance order."""
    return (
        df.group_by("candidate", maintain_order=True)
        .agg(pl.col("tau").first(), pl.col("s").first(), pl.col("d_mm").first(), pl.col("h").first(),
             pl.len().alias("n"), pl.col("fitness").median().alias("median"),
             pl.col("fitness").mean().alias("mean"), pl.col("fitness").std(ddof=1).alias("sd"))
        .with_columns((pl.col("mean") + gamma * pl.col("sd").fill_null(0.0)).alias("aggregate"))
    )
