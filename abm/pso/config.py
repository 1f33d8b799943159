"""Config schemas of `abm optimize`: the `pso` group, the cheap test objectives, and the primary
`optimize` config; `params_from_config` turns a PSOConfig into core.PSOParams. The `executor`
group (ExecutorConfig, check_executor) is shared with `abm evaluate` and lives in abm.executors;
it is re-exported here."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

from abm import config as C
from abm.errors import ConfigError
from abm.executors import EXECUTORS, ExecutorConfig, check_executor  # noqa: F401 - the shared `executor` group
from abm.pso.core import PSOParams

EMPIRICAL_PARTICLE = (282.0, 564.0, 50.0, 0.0)  # the paper's p = (tau, s, d, h)
OPTIMUM_U_MINUS = (56.0, 178.0, 29.0, 17.0)  # the paper's p*_{u-}
PARAM_NAMES = ("tau", "s", "d_mm", "h")
BOUNDS = ("paper", "code")
OBJECTIVES = ("swarm", "sphere", "rastrigin")


@dataclass
class PSOConfig:
    """The `pso` group (presets conf/pso/chiu2023.yaml, conf/pso/noise_resistant.yaml)."""

    name: str = "noise_resistant"
    n_particles: int = 15
    n_evals: int = 10  # evaluations per particle (and per re-evaluated personal best) per iteration
    n_iterations: int = 75  # evaluation rounds, the initial swarm included
    topology: str = "ring"  # global | ring
    w: float = 0.6
    w_p: float = 2.0
    w_n: float = 2.0
    v_clamp: float = 0.15  # |v| <= v_clamp * (ub - lb)
    gbest_margin: float = 0.0  # chiu2023: 0.01 (replace only when 1 % better)
    reevaluate_pbest: bool = True
    seeds: str = "fresh"  # common: seeds seed_start.. for every particle and iteration | fresh
    seed_start: int = 0
    bounds: str = "paper"  # paper (Table I) | code (s <= t_a, h <= 7972)
    lower: Optional[list[float]] = None  # explicit bounds override the named ones
    upper: Optional[list[float]] = None
    init_particle: Optional[list[float]] = field(default_factory=lambda: list(EMPIRICAL_PARTICLE))
    n_validate_candidates: int = 3  # best distinct candidates re-validated on held-out seeds
    n_validation_seeds: int = 100  # 0: no validation
    validation_seed_start: int = 1_000_000  # held-out seeds; training seeds must stay below


@dataclass
class ObjectiveConfig:
    """What a particle is scored on: the swarm simulator, or a cheap noisy test function of the
    same 4-D box (for tests and demos; its optimum sits at `optimum`)."""

    name: str = "swarm"  # swarm | sphere | rastrigin
    noise_sd: float = 0.1
    optimum: list[float] = field(default_factory=lambda: list(OPTIMUM_U_MINUS))
    delay_s: float = 0.0  # sleep per evaluated chunk (tests of kill/resume)


@dataclass
class OptimizeConfig(C.ScenarioGroups):
    """`abm optimize`: PSO of (tau, s, d, h) on the swarm's fitness at arena.fill_ratio."""

    seed: int = 0  # seeds the optimizer's generator
    campaign: str = "default"
    resume: Optional[str] = None  # a run folder to continue from its checkpoint
    out_dir: str = "outputs/optimize/default"
    progress: bool = True
    pso: PSOConfig = field(default_factory=PSOConfig)
    executor: ExecutorConfig = field(default_factory=ExecutorConfig)
    objective: ObjectiveConfig = field(default_factory=ObjectiveConfig)


def named_bounds(name: str) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(lower, upper) of (tau, s, d, h): the paper's Table I, or the original code's."""
    t_s, t_a = C.T_S_STEPS, C.T_A_STEPS
    lower = (t_s / 5, t_s / 5, 5.0, 0.0)
    if name == "paper":
        return lower, (5 * t_s, 5 * t_a, 145.0, 128.0)
    if name == "code":
        return lower, (5 * t_s, t_a, 145.0, 7972.0)
    raise ConfigError("pso.bounds", name, f"one of {list(BOUNDS)}")


def bounds_from_config(cfg: PSOConfig) -> tuple[tuple[float, ...], tuple[float, ...]]:
    lower, upper = named_bounds(cfg.bounds)
    if cfg.lower is not None:
        lower = tuple(cfg.lower)
    if cfg.upper is not None:
        upper = tuple(cfg.upper)
    if len(lower) != len(PARAM_NAMES) or len(upper) != len(PARAM_NAMES):
        raise ConfigError("pso.lower/upper", (list(lower), list(upper)),
                          f"need {len(PARAM_NAMES)} values each, for {list(PARAM_NAMES)} (bounds empty?)")
    return lower, upper


def params_from_config(cfg: PSOConfig, gamma: float) -> PSOParams:
    """Validated core parameters; raises ConfigError naming the bad key."""
    for key in ("n_validate_candidates",):
        if getattr(cfg, key) < 1:
            raise ConfigError(f"pso.{key}", getattr(cfg, key), "must be >= 1")
    for key in ("n_validation_seeds", "validation_seed_start"):
        if getattr(cfg, key) < 0:
            raise ConfigError(f"pso.{key}", getattr(cfg, key), "must be >= 0")
    lower, upper = bounds_from_config(cfg)
    return PSOParams(
        lower=lower, upper=upper, n_particles=cfg.n_particles, n_evals=cfg.n_evals,
        n_iterations=cfg.n_iterations, w=cfg.w, w_p=cfg.w_p, w_n=cfg.w_n, v_clamp=cfg.v_clamp,
        topology=cfg.topology, gbest_margin=cfg.gbest_margin, reevaluate_pbest=cfg.reevaluate_pbest,
        seeds=cfg.seeds, seed_start=cfg.seed_start, gamma=gamma,
        init_particle=None if cfg.init_particle is None else tuple(cfg.init_particle),
        seed_limit=cfg.validation_seed_start if cfg.n_validation_seeds > 0 else None,
    )
