"""Config-level entry points used by the commands: batched runs to store tables, PSO fitness, run ids.

Takes the plain dataclasses of `abm.config` (never a Hydra object), validates them, and calls the
engine. Everything here is deterministic in (config, seed).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import time
from collections.abc import Sequence

import numpy as np
import polars as pl

from abm import validate
from abm.world import patterns
from abm.config import ControllerConfig
from abm.engine import BatchInputs, BatchResult, simulate
from abm.engine import batch_inputs as engine_batch_inputs
from abm.store.results import result_tables
from abm.world.scenario import Scenario
from abm.versions import MODEL_VERSION

# What a run's id hashes (README "Results store"). A run's id depends only on what changes its outcome:
# the fields below, the seed, and the model version from 2 on. Fields that do not change an outcome
# (labels, capacities, threading) stay out.
_NOT_EFFECTIVE = {"name", "decisions_capacity", "threads", "batch_size", "max_placement_draws", "kernel"}
# Run-id version 1: the fields of the configs of sessions 1-5, always hashed (tests/data/run_ids.json pins
# the ids of a fixed set of those runs).
ID_FIELDS_V1 = {
    "arena": ("size_m", "tiles", "fill_ratio", "pattern", "margin_m", "colour_flip_prob"),
    "robot": ("n", "radius_m", "speed_mps", "track_m", "sensor_range_mm", "sensor_noise_mm", "heading", "placement"),
    "controller": ("tau", "s", "d_mm", "h", "alpha0", "beta0", "p_c", "theta", "feedback", "turn_steps_max",
                   "pause_steps"),
    "comms": ("latency_steps", "range_m", "drop_prob"),
    "sim": ("dt_s", "duration_s"),
}
# Fields added since, "group.field" -> the value that reproduces the runs made before the field existed.
# Such a field is hashed only when it differs from that value, so adding it changes no stored run's id.
# Every new config field of these groups must be listed here (or in _NOT_EFFECTIVE): run_id refuses others.
ID_FIELDS_ADDED: dict[str, object] = {
    # pattern parameters (issue 17); a pattern's id also leaves out the parameters it does not read
    "arena.block_side_tiles": 4, "arena.stripe_width_tiles": 4, "arena.stripe_orientation": "vertical",
    "arena.checker_cell_tiles": 1, "arena.image_path": None, "arena.image_threshold": None,
    "controller.strategy": "chiu2023",  # issue 16: decision strategies (the paper's rule before)
    "controller.explore_mean_s": 10.0, "controller.dissemination_g_s": 10.0,  # opinion rules only
    "controller.broadcast_every_steps": 12, "controller.majority_g": 2,
    "controller.params": {},  # issue 26: a plug-in strategy's own parameters (hashed with their defaults filled in)
    "arena.change_at_s": None, "arena.change_fill_ratio": None,  # issue 29: a surface that changes (null: none)
}


class UnclassifiedFieldError(RuntimeError):
    """A config field that is neither hashed (v1 or added) nor declared without effect."""


def _effective(group: str, obj) -> dict:
    d = dataclasses.asdict(obj)
    v1 = ID_FIELDS_V1[group]
    out = {}
    for k, v in d.items():
        if k in _NOT_EFFECTIVE:
            continue
        if k in v1:
            out[k] = v
            continue
        key = f"{group}.{k}"
        if key not in ID_FIELDS_ADDED:
            raise UnclassifiedFieldError(
                f"config field {key!r} is not classified for run ids: add it to abm.api.ID_FIELDS_ADDED with the "
                "value that reproduces earlier runs, or to _NOT_EFFECTIVE if it never changes an outcome")
        if v != ID_FIELDS_ADDED[key]:
            out[k] = v
    return out


def _effective_arena(arena) -> dict:
    """The arena's hashed fields: only the parameters its pattern reads, and a mask file by its content."""
    d = _effective("arena", arena)
    for k in patterns.unused_fields(arena):
        d.pop(k, None)
    if arena.pattern == "image" and "image_path" in d:
        d["image_path"] = "sha256:" + patterns.image_digest(arena.image_path)
    for k in ("change_at_s", "change_fill_ratio"):  # (issue 29) 30 and 30.0 are the same change
        if d.get(k) is not None:
            d[k] = float(d[k])
    return d


def effective_config(cfg, controller: ControllerConfig | None = None) -> dict:
    sc = Scenario.from_config(cfg)
    ctrl = cfg.controller if controller is None else controller
    ctrl_d = _effective("controller", ctrl)
    from abm import strategies

    own = strategies.get(ctrl.strategy).own_params() if ctrl.strategy in strategies.names() else ()
    if own:  # every own parameter, defaults included: a plug-in's new default must not reuse old run ids
        values = strategies.get(ctrl.strategy).param_values(ctrl)
        ctrl_d["params"] = {p.name: values[p.name] for p in own}
    for k in ("tau", "s", "h"):
        ctrl_d[k] = int(ctrl_d[k])
    ctrl_d["d_mm"] = float(ctrl_d["d_mm"])
    out = {
        "arena": _effective_arena(cfg.arena),
        "robot": _effective("robot", cfg.robot),
        "controller": ctrl_d,
        "comms": _effective("comms", cfg.comms),
        "sim": _effective("sim", cfg.sim),
        "penalty_s": sc.penalty_s,
    }
    faults = effective_faults(sc.faults)
    if faults:  # (issue 29) hashed only with faulty robots: the ids of fault-free runs stay what they were
        out["faults"] = faults
    return out


def effective_faults(f) -> dict:
    """The fault fields that change a run: the non-zero counts, crash_at_s with crashes, stuck_colour with stuck
    robots ({} without faults)."""
    out = {}
    if f.byzantine_n:
        out["byzantine_n"] = int(f.byzantine_n)
    if f.crash_n:
        out["crash_n"] = int(f.crash_n)
        out["crash_at_s"] = float(f.crash_at_s)
    if f.stuck_n:
        out["stuck_n"] = int(f.stuck_n)
        out["stuck_colour"] = int(f.stuck_colour)
    return out


def config_hash(cfg, controller: ControllerConfig | None = None) -> str:
    """Hash of the effective config (the same for every model version)."""
    blob = json.dumps(effective_config(cfg, controller), sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def run_id(cfg, controller: ControllerConfig | None, seed: int, model_version: int = MODEL_VERSION) -> str:
    """Stable id of a run: hash of its effective config, its seed and (from 2 on) the model version."""
    return run_id_of(config_hash(cfg, controller), seed, model_version)


def run_id_of(config_hash_: str, seed: int, model_version: int = MODEL_VERSION) -> str:
    """`run_id` from a config hash already computed (one hash serves every seed of a config)."""
    tail = "" if int(model_version) == 1 else f":model{int(model_version)}"
    return hashlib.sha256(f"{config_hash_}:{int(seed)}{tail}".encode()).hexdigest()[:20]


def config_hashes(cfg, controllers: Sequence[ControllerConfig]) -> list[str]:
    """`config_hash` of each controller, hashed once per distinct controller object (a batch usually
    shares one: hashing it per run cost more than writing the run's tables)."""
    memo: dict[int, str] = {}
    out = []
    for c in controllers:
        h = memo.get(id(c))
        if h is None:
            h = memo[id(c)] = config_hash(cfg, c)
        out.append(h)
    return out


def check(cfg, controllers: Sequence[ControllerConfig] | None = None) -> None:
    validate.check_scenario(cfg)
    for i, c in enumerate(controllers or ()):
        validate.check_controller(c, cfg.robot, prefix="controller" if len(controllers) == 1 else f"controllers[{i}]")


def check_placements(cfg, seeds: Sequence[int], keep_bytes: int = 0) -> np.ndarray:
    """Draw every seed's initial poses now, so an impossible swarm fails before any run. Returns the poses of the
    first seeds, float64 [k, 3, N] (x, y, heading of each robot), as many as fit in keep_bytes (0: none): a batch of
    them is `simulate_config(..., poses=...)` (abm run draws each seed's poses once)."""
    from abm.world.scenario import initial_poses

    sc = Scenario.from_config(cfg)
    n = sc.robot.n
    kept = np.empty((min(len(seeds), max(0, int(keep_bytes)) // (3 * 8 * max(1, n))), 3, n))
    for k, s in enumerate(seeds):
        p = initial_poses(sc, int(s))
        if k < len(kept):
            kept[k] = p
    return kept


def batch_inputs(cfg, seeds: Sequence[int], controllers: Sequence[ControllerConfig] | None = None, *,
                 poses: np.ndarray | None = None) -> BatchInputs:
    """A batch's per-run inputs (abm.engine.batch_inputs: surfaces, start poses, keys, ...), for
    `simulate_config(cfg, seeds, controllers, inputs=...)`; one strategy. poses: float64 [B, 3, N] of these seeds
    (check_placements' kept ones), None: drawn here."""
    seeds = [int(s) for s in seeds]
    controllers = [cfg.controller] * len(seeds) if controllers is None else list(controllers)
    split = None if poses is None else tuple(np.asarray(poses)[:, k, :] for k in range(3))
    return engine_batch_inputs(Scenario.from_config(cfg), controllers, seeds, poses=split)


def simulate_config(cfg, seeds: Sequence[int], controllers: Sequence[ControllerConfig] | None = None, *,
                    series_every_s: float | None = None, record_readings: bool = False,
                    msg_capacity: int = 0, threads: int | None = None,
                    inputs: BatchInputs | None = None, on_start=None) -> BatchResult:
    """Simulate one run per seed (abm.engine.simulate) of the validated config. inputs: `batch_inputs(cfg, seeds,
    controllers)` made beforehand (abm run makes the next batch's while the kernel runs this one); on_start: called
    just before the kernel call (abm.engine.simulate)."""
    seeds = [int(s) for s in seeds]
    controllers = [cfg.controller] * len(seeds) if controllers is None else list(controllers)
    check(cfg, controllers[:1] if len({id(c) for c in controllers}) == 1 else controllers)
    sc = Scenario.from_config(cfg) if inputs is None else inputs.scenario
    if inputs is not None and sc != Scenario.from_config(cfg):
        raise ValueError("simulate_config: inputs were made for another config")
    every = 0 if series_every_s is None else max(1, int(round(series_every_s / cfg.sim.dt_s)))
    # the engine scores each run against its own ground truth (abm.world.scenario.correct_decisions)
    return simulate(sc, controllers, seeds, series_every_steps=every, record_readings=record_readings,
                    msg_capacity=msg_capacity, threads=cfg.sim.threads if threads is None else threads, inputs=inputs,
                    on_start=on_start)


def warm(cfg, series_every_s: float | None = None) -> float:
    """Compile (or load from the cache) the kernel a batch of `cfg` runs on, with a run two steps long, before
    the runs are timed: a progress bar and runs/s then count simulation only. Returns the seconds it took."""
    t0 = time.perf_counter()
    tiny = dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, duration_s=2 * cfg.sim.dt_s),
                               arena=dataclasses.replace(cfg.arena, change_at_s=None, change_fill_ratio=None))
    simulate_config(tiny, [int(cfg.seed)], series_every_s=series_every_s)
    return time.perf_counter() - t0


def run_batch(cfg, seeds: Sequence[int], controllers: Sequence[ControllerConfig] | None = None, *,
              group: str | None = None, series_every_s: float | None = None, progress=None,
              threads: int | None = None) -> dict[str, pl.DataFrame]:
    """Simulate one run per seed as one batched call; return the store tables of SPEC 10.

    `progress` (optional) is called with the number of runs finished when the batch is done.
    """
    seeds = [int(s) for s in seeds]
    controllers = [cfg.controller] * len(seeds) if controllers is None else list(controllers)
    t0 = time.perf_counter()
    res = simulate_config(cfg, seeds, controllers, series_every_s=series_every_s, threads=threads)
    tables = batch_tables(cfg, res, group=group, wall_s=time.perf_counter() - t0)
    if progress is not None:
        progress(len(seeds))
    return tables


def batch_tables(cfg, res: BatchResult, *, group: str | None = None,
                 wall_s: float = float("nan")) -> dict[str, pl.DataFrame]:
    """The store tables of SPEC 10 of a batch simulated by `simulate_config(cfg, ...)` (its run ids,
    config hashes and labels); `wall_s` is the batch's simulation time (each run gets its share)."""
    seeds = res.seeds.tolist()
    hashes = config_hashes(cfg, res.controllers)
    ids = [run_id_of(h, s) for h, s in zip(hashes, seeds)]
    return result_tables(res, run_ids=ids, config_hashes=hashes, campaign=cfg.campaign,
                         group=group, wall_s=wall_s / max(1, len(seeds)))


def particle_controllers(base: ControllerConfig, positions: np.ndarray, feedback: bool | None = None):
    """Controllers for PSO positions [P, D] over the search space of `base.strategy` (abm.pso.space:
    (tau, s, d_mm) + the strategy's searchable parameters; chiu2023: (tau, s, d_mm, h)); tau, s and
    integer parameters (h) truncated to integers."""
    from abm.pso.space import space_of

    sp = space_of(base)
    return sp.controllers(base, np.asarray(positions, dtype=float).reshape(-1, sp.dim), feedback)


def evaluate_fitness(cfg, positions: np.ndarray, seeds: np.ndarray, feedback: bool | None = None,
                     threads: int | None = None) -> np.ndarray:
    """Run fitness [P, K] of PSO positions [P, D] (the search space of cfg.controller.strategy) on
    seeds [K] (same for all) or [P, K]."""
    from abm.pso.space import space_of

    positions = np.asarray(positions, dtype=float).reshape(-1, space_of(cfg.controller).dim)
    p = positions.shape[0]
    seeds = np.asarray(seeds, dtype=np.int64)
    if seeds.ndim == 1:
        seeds = np.broadcast_to(seeds, (p, seeds.shape[0]))
    k = seeds.shape[1]
    ctrls = particle_controllers(cfg.controller, positions, feedback)
    flat_ctrls = [c for c in ctrls for _ in range(k)]
    res = simulate_config(cfg, seeds.reshape(-1).tolist(), flat_ctrls, threads=threads)
    return res.fitness.reshape(p, k)
