"""Optimizer state -> rows of the store's `pso`, `pso_evals` and `validation` tables (SPEC 10).

`iteration_tables` reads the batch of the last tell held in the state (`last_*`), so the rows of
an iteration can be (re)written from its checkpoint alone. In `pso`, `fitness` is a particle's
aggregate at its evaluated position, `n_evals` the evaluations behind it, `pbest_fitness` and
`gbest_fitness` the bests after that iteration's update. `pso_evals.kind` is `particle` or `pbest`
(a personal best's re-evaluation).

Positions are rows over a search space's `names` (abm.pso.space; default chiu2023's
(tau, s, d_mm, h)); each name has its own column in `pso` and `validation` (PARAM_COLUMNS), and
the columns of parameters the space does not search are null. `pso.strategy` names the strategy.
"""

from __future__ import annotations

import json

import numpy as np
import polars as pl

from abm.pso.config import PARAM_NAMES
from abm.pso.core import KIND_NAMES, PARTICLE, PSOState

# every search parameter with a column in `pso` and `validation` (abm.store.schemas), in schema order
PARAM_COLUMNS = ("tau", "s", "d_mm", "h", "p_c", "explore_mean_s", "dissemination_g_s")


def _coords(positions: np.ndarray, names=PARAM_NAMES, repeat: int = 1) -> dict:
    """Every PARAM_COLUMNS column of rows over `names`, each row `repeat` times; null where not searched. The
    searched parameters without a column of their own (a plug-in's) go into `strategy_params` (JSON)."""
    positions = np.asarray(positions, dtype=np.float64)
    names = tuple(names)
    if positions.ndim != 2 or positions.shape[1] != len(names):
        raise ValueError(f"positions of shape {positions.shape} are not {tuple(names)} rows")
    n = positions.shape[0] * repeat
    out = {c: np.repeat(positions[:, names.index(c)], repeat) if c in names
           else pl.Series(c, [None] * n, dtype=pl.Float64) for c in PARAM_COLUMNS}
    extra = [k for k, name in enumerate(names) if name not in PARAM_COLUMNS]
    if extra:
        rows = [json.dumps({names[k]: float(row[k]) for k in extra}, sort_keys=True) for row in positions]
        out["strategy_params"] = pl.Series("strategy_params", [r for r in rows for _ in range(repeat)], dtype=pl.String)
    else:
        out["strategy_params"] = pl.Series("strategy_params", [None] * n, dtype=pl.String)
    return out


def iteration_tables(optimization_id: str, state: PSOState, names=PARAM_NAMES,
                     strategy: str = "chiu2023") -> dict[str, pl.DataFrame]:
    """Rows of iteration `state.iteration - 1` (the last one told); positions over `names`."""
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
        **_coords(state.last_positions[rows], names),
        "fitness": state.fitness[particle],
        "n_evals": np.full(n, state.last_fitness.shape[1], dtype=np.int32),
        "pbest_fitness": state.pbest_fitness[particle],
        "gbest_fitness": np.full(n, state.gbest_fitness),
        "strategy": [strategy] * n,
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
                     fitness: np.ndarray, param_names=PARAM_NAMES) -> pl.DataFrame:
    """One row per (candidate, held-out seed); fitness [c, S], seeds [S]; positions over `param_names`."""
    c, s = fitness.shape
    coords = _coords(positions, param_names, repeat=s)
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
        .agg(*(pl.col(c).first() for c in PARAM_COLUMNS if c in df.columns),
             pl.len().alias("n"), pl.col("fitness").median().alias("median"),
             pl.col("fitness").mean().alias("mean"), pl.col("fitness").std(ddof=1).alias("sd"))
        .with_columns((pl.col("mean") + gamma * pl.col("sd").fill_null(0.0)).alias("aggregate"))
    )
