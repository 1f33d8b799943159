"""Particle Swarm Optimization as ask/tell over explicit state (Chiu, Nagpal, Haghighat 2023, SPEC 8).

Contract. `PSOParams` (hyper-parameters, bounds) and `PSOState` (arrays, iteration, the
generator's bit-generator state, a seed counter) are frozen; `init`, `ask`, `tell` are pure:

    state = init(params, rng_seed)
    while not done(params, state):
        positions, seeds, tags = ask(params, state)        # no draws, no side effects
        state = tell(params, state, evaluate(positions, seeds))

`evaluate(positions [m, D] float64, seeds [m, k] int64) -> fitness [m, k] float64` (lower is
better) is the caller's business; this module never sees the simulator. A particle's fitness is
the aggregate mu + gamma * sigma of its k evaluations (sample sd, ddof = 1).

One iteration = one evaluation round. Iteration 0 evaluates the initial swarm; personal bests are
those positions and the initial global best is the best of them (lowest index on ties; the 1 %
margin only applies from iteration 1 on). In iteration t >= 1 rows 0..n-1 are the particles and,
with `reevaluate_pbest`, rows n..2n-1 re-evaluate the personal bests on fresh seeds (their
fitness becomes the aggregate over all their evaluations so far, and that is updated before a
particle's new fitness is compared against it). Personal bests are copies. Without
re-evaluation the global best is a separate record replaced, particle by particle in index
order, when a particle's current fitness < (1 - gbest_margin) * global best; with it, the global
best is the personal best of lowest fitness. After the bests are updated, every iteration but
the last moves the swarm.

Generator draws (numpy `Generator(PCG64)` from `np.random.default_rng(rng_seed)`), in this order:
init: positions of particles 1..n-1 (all n without `init_particle`) as
`uniform(lb, ub, (n-1, D))`, then velocities `uniform(-|ub|, |ub|, (n, D))`; every move:
`r1 = random((n, D))`, then `r2 = random((n, D))`. A move is
v = w v + w_p r1 (pbest - x) + w_n r2 (nbest - x); x = clip(x + v, lb, ub);
v = clip(v, -c (ub - lb), c (ub - lb)). Neighbourhood best: the global best (topology `global`)
or the best personal best among particles i-1, i, i+1 (topology `ring`, lowest index on ties).

Simulation seeds: `common` gives every row of every iteration seeds seed_start .. seed_start+k-1
(common random numbers); `fresh` gives each row k new seeds from a counter held in the state,
row by row in ask order, starting at seed_start.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import NamedTuple, Optional

import numpy as np

from abm.errors import ConfigError

PARTICLE, PBEST = 0, 1  # row kinds in an ask
KIND_NAMES = {PARTICLE: "particle", PBEST: "pbest"}
TOPOLOGIES = ("global", "ring")
SEED_MODES = ("common", "fresh")


def _finite(key: str, value) -> float:
    v = float(value)
    if not np.isfinite(v):
        raise ConfigError(key, value, "must be a finite number")
    return v


@dataclass(frozen=True)
class PSOParams:
    """Hyper-parameters. Bounds are per dimension; every check raises ConfigError."""

    lower: tuple[float, ...]
    upper: tuple[float, ...]
    n_particles: int = 15
    n_evals: int = 10
    n_iterations: int = 75
    w: float = 0.6
    w_p: float = 2.0
    w_n: float = 2.0
    v_clamp: float = 0.15  # |v| <= v_clamp * (ub - lb)
    topology: str = "ring"
    gbest_margin: float = 0.0  # used only without re-evaluation
    reevaluate_pbest: bool = True
    seeds: str = "fresh"
    seed_start: int = 0
    gamma: float = 1.1
    init_particle: Optional[tuple[float, ...]] = None  # particle 0 starts here if given
    seed_limit: Optional[int] = None  # training seeds must stay below this (held-out seeds)

    def __post_init__(self):
        lower = tuple(_finite("pso.lower", x) for x in (() if self.lower is None else self.lower))
        upper = tuple(_finite("pso.upper", x) for x in (() if self.upper is None else self.upper))
        if not lower or not upper:
            raise ConfigError("pso.lower/upper", (list(lower), list(upper)), "bounds must not be empty")
        if len(lower) != len(upper):
            raise ConfigError("pso.lower/upper", (list(lower), list(upper)), "need one lower and one upper bound per dimension")
        for j, (lo, hi) in enumerate(zip(lower, upper)):
            if not lo < hi:
                raise ConfigError(f"pso.bounds[{j}]", [lo, hi], "need lower < upper (bounds inverted or empty)")
        object.__setattr__(self, "lower", lower)
        object.__setattr__(self, "upper", upper)
        for key in ("n_particles", "n_evals", "n_iterations"):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ConfigError(f"pso.{key}", value, "must be an integer >= 1")
        for key in ("w", "w_p", "w_n", "gamma"):
            _finite(f"pso.{key}" if key != "gamma" else "fitness.gamma", getattr(self, key))
        if self.n_evals < 2 and self.gamma != 0:
            raise ConfigError("pso.n_evals", self.n_evals, "must be >= 2: the aggregate mu + gamma*sigma uses the sample sd (ddof=1)")
        if not (np.isfinite(self.v_clamp) and self.v_clamp > 0):
            raise ConfigError("pso.v_clamp", self.v_clamp, "must be > 0 (fraction of ub - lb)")
        if not (0 <= self.gbest_margin < 1):
            raise ConfigError("pso.gbest_margin", self.gbest_margin, "must be in [0, 1)")
        if self.topology not in TOPOLOGIES:
            raise ConfigError("pso.topology", self.topology, f"one of {list(TOPOLOGIES)}")
        if self.seeds not in SEED_MODES:
            raise ConfigError("pso.seeds", self.seeds, f"one of {list(SEED_MODES)}")
        if self.seed_start < 0:
            raise ConfigError("pso.seed_start", self.seed_start, "must be >= 0")
        if self.init_particle is not None:
            p = tuple(_finite("pso.init_particle", x) for x in self.init_particle)
            if len(p) != len(lower):
                raise ConfigError("pso.init_particle", list(p), f"needs {len(lower)} values")
            if any(not lo <= x <= hi for x, lo, hi in zip(p, lower, upper)):
                raise ConfigError("pso.init_particle", list(p), f"must lie inside the bounds {list(lower)} .. {list(upper)}")
            object.__setattr__(self, "init_particle", p)
        if self.seed_limit is not None and self.max_seed() >= self.seed_limit:
            raise ConfigError("pso.seed_start", self.seed_start,
                              f"training seeds would reach {self.max_seed()}, not below the held-out seeds from {self.seed_limit}")

    @property
    def dim(self) -> int:
        return len(self.lower)

    @property
    def lb(self) -> np.ndarray:
        return np.asarray(self.lower, dtype=np.float64)

    @property
    def ub(self) -> np.ndarray:
        return np.asarray(self.upper, dtype=np.float64)

    @property
    def v_max(self) -> np.ndarray:
        return self.v_clamp * (self.ub - self.lb)

    def rows(self, iteration: int) -> int:
        """Rows asked in `iteration`."""
        return self.n_particles * (2 if self.reevaluate_pbest and iteration > 0 else 1)

    def max_seed(self) -> int:
        """Largest training seed this configuration can use."""
        if self.seeds == "common":
            return self.seed_start + self.n_evals - 1
        total = sum(self.rows(t) for t in range(self.n_iterations)) * self.n_evals
        return self.seed_start + total - 1

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        for key in ("lower", "upper", "init_particle"):
            d[key] = None if d[key] is None else list(d[key])
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "PSOParams":
        d = dict(d)
        for key in ("lower", "upper", "init_particle"):
            if d.get(key) is not None:
                d[key] = tuple(d[key])
        return cls(**d)


PRESETS = {
    # exactly the paper's procedure (SPEC 8), without the original's pbest/gbest aliasing
    "chiu2023": dict(n_particles=15, n_evals=10, n_iterations=75, w=-0.1832, w_p=0.5287, w_n=3.1913,
                     v_clamp=0.15, topology="global", gbest_margin=0.01, reevaluate_pbest=False,
                     seeds="common", seed_start=0),
    # Pugh & Martinoli's noise-resistant PSO: re-evaluated personal bests, ring topology
    "noise_resistant": dict(n_particles=15, n_evals=10, n_iterations=75, w=0.6, w_p=2.0, w_n=2.0,
                            v_clamp=0.15, topology="ring", gbest_margin=0.0, reevaluate_pbest=True,
                            seeds="fresh", seed_start=0),
}


def preset(name: str, lower, upper, **overrides) -> PSOParams:
    if name not in PRESETS:
        raise ConfigError("pso", name, f"one of {sorted(PRESETS)}")
    return PSOParams(lower=tuple(lower), upper=tuple(upper), **{**PRESETS[name], **overrides})


@dataclass(frozen=True, eq=False)
class PSOState:
    """Everything that evolves. `positions` are the ones the next ask evaluates; `last_*` is the
    batch of the last tell (for the history tables). Histories are NaN / -1 padded on the right."""

    iteration: int  # completed evaluation rounds
    positions: np.ndarray  # [n, D]
    velocities: np.ndarray  # [n, D]
    fitness: np.ndarray  # [n] aggregate at the last evaluated positions (NaN before the first tell)
    pbest_positions: np.ndarray  # [n, D]
    pbest_fitness: np.ndarray  # [n]
    pbest_n_evals: np.ndarray  # [n] int64
    pbest_evals: np.ndarray  # [n, L] float64, NaN padded
    pbest_seeds: np.ndarray  # [n, L] int64, -1 padded
    gbest_position: np.ndarray  # [D]
    gbest_fitness: float
    gbest_particle: int  # particle the global best came from (-1 before the first tell)
    gbest_n_evals: int
    gbest_evals: np.ndarray  # [L]
    gbest_seeds: np.ndarray  # [L]
    seed_counter: int  # next fresh simulation seed
    rng_state: dict = field(repr=False)  # numpy bit_generator.state
    last_positions: np.ndarray = field(repr=False)  # [m, D]
    last_particle: np.ndarray = field(repr=False)  # [m]
    last_kind: np.ndarray = field(repr=False)  # [m] PARTICLE / PBEST
    last_seeds: np.ndarray = field(repr=False)  # [m, k]
    last_fitness: np.ndarray = field(repr=False)  # [m, k]

    ARRAYS = ("positions", "velocities", "fitness", "pbest_positions", "pbest_fitness", "pbest_n_evals",
              "pbest_evals", "pbest_seeds", "gbest_position", "gbest_evals", "gbest_seeds",
              "last_positions", "last_particle", "last_kind", "last_seeds", "last_fitness")
    SCALARS = ("iteration", "gbest_fitness", "gbest_particle", "gbest_n_evals", "seed_counter")

    def replace(self, **changes) -> "PSOState":
        return dataclasses.replace(self, **changes)


def states_equal(a: PSOState, b: PSOState) -> bool:
    """Bit-for-bit equality (NaN equal to NaN), including the generator state."""
    if a.rng_state != b.rng_state:
        return False
    for key in PSOState.SCALARS:
        x, y = getattr(a, key), getattr(b, key)
        if not (x == y or (isinstance(x, float) and np.isnan(x) and np.isnan(y))):
            return False
    for key in PSOState.ARRAYS:
        x, y = getattr(a, key), getattr(b, key)
        if x.shape != y.shape or x.dtype != y.dtype or not np.array_equal(x, y, equal_nan=x.dtype.kind == "f"):
            return False
    return True


class Tags(NamedTuple):
    particle: np.ndarray  # [m] particle index of each row
    kind: np.ndarray  # [m] PARTICLE or PBEST


def aggregate(evals: np.ndarray, gamma: float) -> np.ndarray:
    """mu + gamma * sigma along the last axis, NaNs ignored (sample sd, ddof = 1; 0 for one value)."""
    evals = np.asarray(evals, dtype=np.float64)
    mu = np.nanmean(evals, axis=-1)
    count = np.sum(~np.isnan(evals), axis=-1)
    if gamma == 0:
        return mu
    dev = np.where(np.isnan(evals), 0.0, evals - mu[..., None])
    var = np.sum(dev * dev, axis=-1) / np.maximum(count - 1, 1)
    return mu + gamma * np.sqrt(var)


def _generator(state_dict: dict) -> np.random.Generator:
    bit = np.random.PCG64()
    bit.state = state_dict
    return np.random.Generator(bit)


def init(params: PSOParams, rng_seed: int) -> PSOState:
    """Initial swarm (draw order in the module docstring)."""
    rng = np.random.default_rng(rng_seed)
    n, dim, k = params.n_particles, params.dim, params.n_evals
    lb, ub = params.lb, params.ub
    x = np.empty((n, dim), dtype=np.float64)
    if params.init_particle is not None:
        x[0] = params.init_particle
        x[1:] = rng.uniform(lb, ub, size=(n - 1, dim))
    else:
        x[:] = rng.uniform(lb, ub, size=(n, dim))
    v = rng.uniform(-np.abs(ub), np.abs(ub), size=(n, dim))
    nan_n = np.full(n, np.nan)
    return PSOState(
        iteration=0, positions=x, velocities=v, fitness=nan_n.copy(),
        pbest_positions=np.full((n, dim), np.nan), pbest_fitness=np.full(n, np.inf),
        pbest_n_evals=np.zeros(n, dtype=np.int64), pbest_evals=np.empty((n, 0)),
        pbest_seeds=np.empty((n, 0), dtype=np.int64),
        gbest_position=np.full(dim, np.nan), gbest_fitness=float("inf"), gbest_particle=-1,
        gbest_n_evals=0, gbest_evals=np.empty(0), gbest_seeds=np.empty(0, dtype=np.int64),
        seed_counter=int(params.seed_start), rng_state=rng.bit_generator.state,
        last_positions=np.empty((0, dim)), last_particle=np.empty(0, dtype=np.int64),
        last_kind=np.empty(0, dtype=np.int64), last_seeds=np.empty((0, k), dtype=np.int64),
        last_fitness=np.empty((0, k)),
    )


def done(params: PSOParams, state: PSOState) -> bool:
    return state.iteration >= params.n_iterations


def ask(params: PSOParams, state: PSOState) -> tuple[np.ndarray, np.ndarray, Tags]:
    """Rows to evaluate this iteration: positions [m, D], seeds [m, k] int64, tags. Pure."""
    if done(params, state):
        raise ValueError(f"the optimization is finished ({state.iteration} of {params.n_iterations} iterations)")
    n, k = params.n_particles, params.n_evals
    m = params.rows(state.iteration)
    idx = np.arange(n, dtype=np.int64)
    if m == n:
        positions, particle, kind = state.positions.copy(), idx, np.full(n, PARTICLE, dtype=np.int64)
    else:
        positions = np.concatenate([state.positions, state.pbest_positions])
        particle = np.concatenate([idx, idx])
        kind = np.concatenate([np.full(n, PARTICLE), np.full(n, PBEST)]).astype(np.int64)
    if params.seeds == "common":
        seeds = np.broadcast_to(params.seed_start + np.arange(k, dtype=np.int64), (m, k)).copy()
    else:
        seeds = (state.seed_counter + np.arange(m * k, dtype=np.int64)).reshape(m, k)
    return positions, seeds, Tags(particle, kind)


def _append(history: np.ndarray, n_used: np.ndarray, rows: np.ndarray, fill) -> np.ndarray:
    """Write rows[i] into history[i, n_used[i]:], widening the padded array if needed."""
    n, k = rows.shape
    width = int(n_used.max(initial=0)) + k
    if history.shape[1] < width:
        pad = np.full((n, width - history.shape[1]), fill, dtype=history.dtype)
        history = np.concatenate([history, pad], axis=1)
    else:
        history = history.copy()
    for i in range(n):
        history[i, n_used[i]:n_used[i] + k] = rows[i]
    return history


def ring_best(pbest_fitness: np.ndarray) -> np.ndarray:
    """Index of the best personal best among i-1, i, i+1 (mod n), lowest index on ties."""
    n = len(pbest_fitness)
    out = np.empty(n, dtype=np.int64)
    for i in range(n):
        cand = sorted({(i - 1) % n, i, (i + 1) % n})
        out[i] = min(cand, key=lambda j: (pbest_fitness[j], j))
    return out


def tell(params: PSOParams, state: PSOState, fitness: np.ndarray) -> PSOState:
    """Fold this iteration's fitness [m, k] into the bests, then (unless last) move the swarm."""
    positions, seeds, tags = ask(params, state)
    fitness = np.asarray(fitness, dtype=np.float64)
    if fitness.shape != seeds.shape:
        raise ValueError(f"fitness has shape {fitness.shape}, expected {seeds.shape}")
    if not np.all(np.isfinite(fitness)):
        raise ValueError("fitness holds non-finite values")
    n, k, gamma = params.n_particles, params.n_evals, params.gamma
    x = state.positions
    cur_evals, cur_seeds = fitness[:n], seeds[:n]
    cur = aggregate(cur_evals, gamma)

    pb_x, pb_fit, pb_n = state.pbest_positions.copy(), state.pbest_fitness.copy(), state.pbest_n_evals.copy()
    pb_evals, pb_seeds = state.pbest_evals, state.pbest_seeds
    gb_x, gb_fit, gb_i = state.gbest_position.copy(), state.gbest_fitness, state.gbest_particle
    gb_n, gb_evals, gb_seeds = state.gbest_n_evals, state.gbest_evals, state.gbest_seeds

    if state.iteration == 0:
        pb_x = x.copy()
        pb_fit = cur.copy()
        pb_n = np.full(n, k, dtype=np.int64)
        pb_evals, pb_seeds = cur_evals.copy(), cur_seeds.copy()
        gb_i = int(np.argmin(cur))
        gb_x, gb_fit = x[gb_i].copy(), float(cur[gb_i])
        gb_n, gb_evals, gb_seeds = k, cur_evals[gb_i].copy(), cur_seeds[gb_i].copy()
    else:
        if params.reevaluate_pbest:
            pb_evals = _append(pb_evals, pb_n, fitness[n:], np.nan)
            pb_seeds = _append(pb_seeds, pb_n, seeds[n:], -1)
            pb_n = pb_n + k
            pb_fit = aggregate(pb_evals, gamma)
        better = cur < pb_fit
        if np.any(better):
            pb_evals, pb_seeds = pb_evals.copy(), pb_seeds.copy()
            for i in np.flatnonzero(better):
                pb_x[i] = x[i]
                pb_fit[i] = cur[i]
                pb_n[i] = k
                pb_evals[i] = np.nan
                pb_evals[i, :k] = cur_evals[i]
                pb_seeds[i] = -1
                pb_seeds[i, :k] = cur_seeds[i]
        if params.reevaluate_pbest:
            gb_i = int(np.argmin(pb_fit))
            gb_x, gb_fit, gb_n = pb_x[gb_i].copy(), float(pb_fit[gb_i]), int(pb_n[gb_i])
            gb_evals, gb_seeds = pb_evals[gb_i, :gb_n].copy(), pb_seeds[gb_i, :gb_n].copy()
        else:
            for i in range(n):  # index order: a replacement raises the bar for the next particle
                if cur[i] < (1.0 - params.gbest_margin) * gb_fit:
                    gb_i, gb_x, gb_fit = i, x[i].copy(), float(cur[i])
                    gb_n, gb_evals, gb_seeds = k, cur_evals[i].copy(), cur_seeds[i].copy()

    new_x, new_v, rng_state = x.copy(), state.velocities.copy(), state.rng_state
    if state.iteration + 1 < params.n_iterations:
        rng = _generator(state.rng_state)
        r1 = rng.random((n, params.dim))
        r2 = rng.random((n, params.dim))
        nbest = np.broadcast_to(gb_x, x.shape) if params.topology == "global" else pb_x[ring_best(pb_fit)]
        v = params.w * state.velocities + params.w_p * r1 * (pb_x - x) + params.w_n * r2 * (nbest - x)
        new_x = np.clip(x + v, params.lb, params.ub)
        new_v = np.clip(v, -params.v_max, params.v_max)
        rng_state = rng.bit_generator.state

    return state.replace(
        iteration=state.iteration + 1, positions=new_x, velocities=new_v, fitness=cur,
        pbest_positions=pb_x, pbest_fitness=pb_fit, pbest_n_evals=pb_n, pbest_evals=pb_evals,
        pbest_seeds=pb_seeds, gbest_position=gb_x, gbest_fitness=gb_fit, gbest_particle=gb_i,
        gbest_n_evals=int(gb_n), gbest_evals=np.asarray(gb_evals, dtype=np.float64),
        gbest_seeds=np.asarray(gb_seeds, dtype=np.int64),
        seed_counter=state.seed_counter + (seeds.size if params.seeds == "fresh" else 0),
        rng_state=rng_state, last_positions=positions, last_particle=tags.particle,
        last_kind=tags.kind, last_seeds=seeds, last_fitness=fitness.copy(),
    )


def run(params: PSOParams, evaluate, rng_seed: int, state: PSOState | None = None, callback=None) -> PSOState:
    """Drive ask/tell to the end (optionally from `state`); `callback(state)` after every tell."""
    state = init(params, rng_seed) if state is None else state
    while not done(params, state):
        positions, seeds, _ = ask(params, state)
        state = tell(params, state, evaluate(positions, seeds))
        if callback is not None:
            callback(state)
    return state


def candidates(params: PSOParams, state: PSOState, n: int) -> list[tuple[str, np.ndarray, float]]:
    """Up to n distinct candidates for held-out validation, best first: the global best, then
    personal bests by fitness. Names: 'gbest', 'pbest-<particle>'."""
    out: list[tuple[str, np.ndarray, float]] = [("gbest", state.gbest_position.copy(), state.gbest_fitness)]
    for i in np.argsort(state.pbest_fitness, kind="stable"):
        if len(out) >= n:
            break
        p = state.pbest_positions[i]
        if any(np.array_equal(p, c[1]) for c in out):
            continue
        out.append((f"pbest-{int(i)}", p.copy(), float(state.pbest_fitness[i])))
    return out[:n]
