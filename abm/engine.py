"""Public face of the batch kernel: prepare arrays, call `kernel.simulate_batch`, return a BatchResult.

Users never see a kernel signature. A result depends only on (scenario, controller, seed) per run:
every run's randomness is keyed by its own seed, so batch size, position and thread count do not
matter (tests/test_determinism.py).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numba
import numpy as np

from abm.kernels import stepped as K
from abm.kernels import events as KA
from abm.config import ControllerConfig
from abm.world.fitness import fitness_from_log
from abm import strategies
from abm.strategies.interface import NEVER, kernel_hooks, kernel_liar
from abm.world import change
from abm.world.scenario import (Scenario, controller_arrays, correct_decisions, fault_arrays, initial_poses, run_key,
                          strategy_arrays, tile_pattern)


@dataclass
class BatchResult:
    """Outputs of a batch of B runs with N robots each (arrays keep the leading batch axis)."""

    scenario: Scenario
    controllers: list[ControllerConfig]
    seeds: np.ndarray  # [B]
    white: np.ndarray  # [B, tiles^2] uint8
    init_pose: np.ndarray  # [B, N, 3]
    robot_int: np.ndarray  # [B, N, N_RI]  columns kernel.R_*
    robot_float: np.ndarray  # [B, N, N_RF]  columns kernel.F_*
    dec_step: np.ndarray  # [B, N, cap] step after which the decision was made (t + 1)
    dec_val: np.ndarray  # [B, N, cap]
    robot_fitness: np.ndarray  # [B, N]
    tiles_covered: np.ndarray  # [B]
    series_every_steps: int = 0
    series_pose: np.ndarray | None = None  # [B, R, N, 3]
    series_belief: np.ndarray | None = None  # [B, R, N]
    series_state: np.ndarray | None = None  # [B, R, N]
    series_decision: np.ndarray | None = None  # [B, R, N]
    series_covered: np.ndarray | None = None  # [B, R]
    series_readings: np.ndarray | None = None  # [B, R, N, 10] mm
    msg_log: np.ndarray | None = None  # [B, M, 5] columns kernel.M_*
    msg_count: np.ndarray | None = None  # [B]
    meta: dict = field(default_factory=dict)
    faults: np.ndarray | None = None  # [B, N, N_FT] (issue 29: abm.world.scenario.fault_arrays); None: no faults
    white_new: np.ndarray | None = None  # [B, tiles^2] uint8: the surface from scenario.change_step on (issue 29,
    # abm.world.change); None: no change

    @property
    def change_step(self) -> int | None:
        """The step from whose start the surface is white_new (None: no change)."""
        return self.scenario.change_step

    @property
    def truth_start(self) -> np.ndarray:
        """[B] the right decision (1 white) before any change (abm.world.scenario.correct_decisions)."""
        return correct_decisions(self.scenario, self.white)

    @property
    def truth_end(self) -> np.ndarray:
        """[B] the right decision at the end of the run: the changed surface's where the surface changes."""
        if self.white_new is None:
            return self.truth_start
        return change.truth_after(self.scenario, self.white_new)

    def truth_at(self, dec_step: np.ndarray) -> np.ndarray:
        """The truth each logged decision (dec_step [B, ...], as `dec_step`) is judged against: the one at the
        step it was made (abm.world.change.judged_truth)."""
        return change.judged_truth(dec_step, self.change_step, self.truth_start, self.truth_end)

    @property
    def fault_kind(self) -> np.ndarray:
        """[B, N] int: each robot's fault (abm.kernels.layout FAULT_*; 0: honest)."""
        if self.faults is None:
            return np.zeros(self.robot_fitness.shape, np.int64)
        return self.faults[..., K.FT_KIND]

    @property
    def honest(self) -> np.ndarray:
        """[B, N] bool: the robots without a fault."""
        return self.fault_kind == K.FAULT_NONE

    @property
    def fitness(self) -> np.ndarray:
        """SPEC 6's run fitness over the honest robots (every robot without faults)."""
        if self.faults is None:
            return self.robot_fitness.sum(axis=1)
        return np.where(self.honest, self.robot_fitness, 0.0).sum(axis=1)

    @property
    def n_decisions(self) -> np.ndarray:
        return self.robot_int[..., K.R_N_DEC]

    @property
    def final_decision(self) -> np.ndarray:
        return self.robot_int[..., K.R_FINAL]


KERNELS = ("events", "stepped")


def _dims(sc: Scenario, controllers, series_every: int, dec_cap: int, msg_cap: int, readings: bool, kernel: str,
          cell_min_robots: int | None = None, chunks: int = 1, queue_start: int | None = None, strategy=None,
          change_step: int | None = None):
    turn = {int(c.turn_steps_max) for c in controllers}
    pause = {int(c.pause_steps) for c in controllers}
    if len(turn) != 1 or len(pause) != 1:
        raise ValueError("controllers of one batch must share turn_steps_max and pause_steps")
    d = np.zeros(K.N_DIMS, np.int64)
    d[K.D_N] = sc.robot.n
    d[K.D_TILES] = sc.arena.tiles
    d[K.D_STEPS] = sc.n_steps
    d[K.D_TURN_MAX] = turn.pop()
    d[K.D_PAUSE] = pause.pop()
    d[K.D_LATENCY] = sc.comms.latency_steps
    d[K.D_SERIES_EVERY] = series_every
    d[K.D_DEC_CAP] = dec_cap
    d[K.D_MSG_CAP] = msg_cap
    d[K.D_READINGS] = int(readings)
    d[K.D_EVENTS] = int(kernel == "events")
    d[K.D_CELL_MIN] = K.CELL_MIN_ROBOTS if cell_min_robots is None else int(cell_min_robots)
    d[K.D_CHUNKS] = max(1, int(chunks))
    d[K.D_QUEUE_START] = K.QUEUE_START if queue_start is None else int(queue_start)
    if strategy is not None:
        d[K.D_TIMED] = int(strategy.timed)
        d[K.D_EACH] = int(strategy.messages == "each")
        d[K.D_RULE_INTS] = len(strategy.int_slots)
        d[K.D_RULE_FLOATS] = len(strategy.float_slots)
    d[K.D_CHANGE_STEP] = NEVER if change_step is None else int(change_step)
    return d


@dataclass
class BatchInputs:
    """What a batch's kernel call takes that is drawn per run (`batch_inputs`): surfaces, start poses, random keys,
    parameters, truths and faults of runs `seeds` under one strategy. Plain arrays, made without the kernel:
    `abm run` makes the next batch's on another thread while the kernel runs this one."""

    scenario: Scenario
    controllers: list[ControllerConfig]
    seeds: np.ndarray  # [B] int64
    strategy: object  # abm.strategies.base.Strategy (one per kernel call)
    white: np.ndarray  # [B, tiles^2] uint8
    x0: np.ndarray  # [B, N]
    y0: np.ndarray  # [B, N]
    th0: np.ndarray  # [B, N]
    keys: np.ndarray  # [B] uint64
    ci: np.ndarray
    cf: np.ndarray
    pi: np.ndarray
    pf: np.ndarray
    correct: np.ndarray  # [B]
    white_new: np.ndarray  # [B, tiles^2] (white itself without a change)
    correct_new: np.ndarray  # [B]
    faults: np.ndarray  # [B, N, N_FT]


def _batch_args(scenario: Scenario, controllers, seeds) -> tuple[np.ndarray, list[ControllerConfig]]:
    seeds = np.asarray(seeds, dtype=np.int64).reshape(-1)
    b = seeds.shape[0]
    if isinstance(controllers, ControllerConfig):
        controllers = [controllers] * b
    controllers = list(controllers)
    if len(controllers) != b:
        raise ValueError(f"{len(controllers)} controllers for {b} seeds")
    return seeds, controllers


def batch_inputs(scenario: Scenario, controllers: list[ControllerConfig] | ControllerConfig, seeds,
                 poses: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None) -> BatchInputs:
    """The per-run inputs of a batch whose controllers share one strategy. poses: (x0, y0, th0) [B, N] each, the
    runs' `initial_poses` already drawn (abm.api.check_placements keeps them); None: drawn here."""
    sc = scenario
    seeds, controllers = _batch_args(sc, controllers, seeds)
    b = seeds.shape[0]
    names = sorted({c.strategy for c in controllers})
    if len(names) > 1:
        raise ValueError(f"batch_inputs: one strategy per batch, got {names}")
    strategy = strategies.get(names[0] if names else "chiu2023")
    n = sc.robot.n
    white = np.stack([tile_pattern(sc, int(s)) for s in seeds]) if b else np.zeros((0, sc.arena.tiles**2), np.uint8)
    if poses is None:
        drawn = [initial_poses(sc, int(s)) for s in seeds]
        poses = tuple(np.array([p[k] for p in drawn]).reshape(b, n) for k in range(3))
    x0, y0, th0 = (np.asarray(p, dtype=np.float64).reshape(b, n) for p in poses)
    keys = np.array([run_key(int(s)) for s in seeds], dtype=np.uint64)
    ci, cf = controller_arrays(controllers, sc.sim.dt_s)
    pi, pf = strategy_arrays(strategy, controllers, sc.sim.dt_s)
    correct = correct_decisions(sc, white) if b else np.zeros(0, np.int64)  # per run (bernoulli: its own surface)
    if sc.has_change:  # (issue 29) the surface and truth from sc.change_step on
        white_new = np.stack([change.changed_white(sc.arena, int(s), white[k]) for k, s in enumerate(seeds)]) \
            if b else white.copy()
        correct_new = change.truth_after(sc, white_new) if b else correct.copy()
    else:  # never read: the kernels' change step is NEVER
        white_new, correct_new = white, correct
    if sc.has_faults:
        faults = np.stack([fault_arrays(sc, int(s)) for s in seeds]) if b else np.zeros((0, n, K.N_FT), np.int64)
    else:
        faults = np.zeros((b, n, K.N_FT), np.int64)
    return BatchInputs(sc, controllers, seeds, strategy, white, x0, y0, th0, keys, ci, cf, pi, pf, correct,
                       white_new, correct_new, faults)


def simulate(scenario: Scenario, controllers: list[ControllerConfig] | ControllerConfig, seeds,
             *, series_every_steps: int = 0, record_readings: bool = False, msg_capacity: int = 0,
             threads: int | None = None, kernel: str | None = None, cell_min_robots: int | None = None,
             queue_start: int | None = None, inputs: BatchInputs | None = None,
             on_start: Callable[[], None] | None = None) -> BatchResult:
    """Run len(seeds) simulations; controllers is one config for all or one per seed.

    kernel: "events" (each robot jumps to its next event) or "stepped" (every robot, every step);
    the results are identical (tests/test_kernels.py). cell_min_robots: swarms at least this large find
    their neighbours through a cell list (default kernel.CELL_MIN_ROBOTS; results do not depend on it).
    inputs: `batch_inputs(scenario, controllers, seeds)` made beforehand (one strategy), else made here.
    on_start: called once, when the arrays are ready, just before the kernel call (abm run hands its other threads
    their work there: their Python then runs while the kernel has released the GIL, not before it starts).
    """
    kernel = scenario.sim.kernel if kernel is None else kernel
    if kernel not in KERNELS:
        raise ValueError(f"kernel={kernel!r}: one of {KERNELS}")
    seeds, controllers = _batch_args(scenario, controllers, seeds)
    b = seeds.shape[0]
    kwargs = dict(series_every_steps=series_every_steps, record_readings=record_readings, msg_capacity=msg_capacity,
                  threads=threads, kernel=kernel, cell_min_robots=cell_min_robots, queue_start=queue_start)
    names = sorted({c.strategy for c in controllers})
    if inputs is not None:
        if (inputs.scenario is not scenario and inputs.scenario != scenario) or not np.array_equal(inputs.seeds, seeds) \
                or any(a is not c and a != c for a, c in zip(inputs.controllers, controllers)):
            raise ValueError("simulate: inputs were made for another scenario, seeds or controllers")
    elif len(names) > 1:  # one strategy's hooks per kernel call: the batch in one part per strategy
        parts = {name: [k for k, c in enumerate(controllers) if c.strategy == name] for name in names}
        results = {name: simulate(scenario, [controllers[k] for k in idx], seeds[idx], **kwargs,
                                  on_start=on_start if j == 0 else None)
                   for j, (name, idx) in enumerate(parts.items())}
        return _merged(results, parts, controllers, seeds)
    else:
        inputs = batch_inputs(scenario, controllers, seeds)
    sc = scenario
    n = sc.robot.n
    strategy = inputs.strategy
    white, x0, y0, th0, keys = inputs.white, inputs.x0, inputs.y0, inputs.th0, inputs.keys
    ci, cf, pi, pf = inputs.ci, inputs.cf, inputs.pi, inputs.pf
    correct, white_new, correct_new, faults = inputs.correct, inputs.white_new, inputs.correct_new, inputs.faults
    phys = sc.phys()
    layout = sc.layout()
    every = int(series_every_steps)
    n_rec = sc.n_steps // every + 1 if every > 0 else 0
    dec_cap = int(sc.sim.decisions_capacity)
    n_threads = numba.config.NUMBA_NUM_THREADS if threads is None else int(threads)
    previous = numba.get_num_threads()
    used_threads = max(1, min(n_threads, numba.config.NUMBA_NUM_THREADS))
    numba.set_num_threads(used_threads)
    try:
        while True:
            dims = _dims(sc, controllers, every, dec_cap, msg_capacity, record_readings, kernel, cell_min_robots,
                         used_threads, queue_start, strategy, sc.change_step)
            out_ri = np.zeros((b, n, K.N_RI), np.int64)
            out_rf = np.zeros((b, n, K.N_RF))
            dec_step = np.zeros((b, n, dec_cap), np.int64)
            dec_val = np.full((b, n, dec_cap), -1, np.int8)
            ser_pose = np.zeros((b, n_rec, n, 3))
            ser_belief = np.zeros((b, n_rec, n))
            ser_state = np.zeros((b, n_rec, n), np.int8)
            ser_dec = np.zeros((b, n_rec, n), np.int8)
            ser_cov = np.zeros((b, n_rec), np.int32)
            ser_read = np.zeros((b, n_rec if record_readings else 0, n, layout.shape[0]))
            msg_log = np.zeros((b, msg_capacity, K.N_M), np.int64)
            msg_count = np.zeros(b, np.int64)
            covered = np.zeros(b, np.int64)
            # the event kernel; message logs (and the rare batch it does not take) on the stepped kernel's
            # synchronous event mode (dims[D_EVENTS]): a default run compiles the event kernel only
            batch = KA.simulate_batch if kernel == "events" and KA.runs_here(dims) else K.simulate_batch
            if on_start is not None:
                on_start()
                on_start = None
            batch(white, x0, y0, th0, keys, ci, cf, phys, dims, layout, correct, out_ri, out_rf,
                             dec_step, dec_val, ser_pose, ser_belief, ser_state, ser_dec, ser_cov, ser_read,
                             msg_log, msg_count, covered, kernel_hooks(strategy.hooks), pi, pf, faults,
                             kernel_liar(strategy.liar), white_new, correct_new)
            if b == 0 or out_ri[..., K.R_N_DEC].max() <= dec_cap:
                break
            dec_cap = int(out_ri[..., K.R_N_DEC].max()) * 2  # rare: a robot flipped more than the log holds
    finally:
        numba.set_num_threads(previous)
    rf = fitness_from_log(dec_step, dec_val, out_ri[..., K.R_N_DEC], out_ri[..., K.R_FINAL], correct,
                          sc.sim.dt_s, sc.penalty_s, change_step=sc.change_step,
                          correct_new=correct_new if sc.has_change else None)
    res = BatchResult(
        scenario=sc, controllers=controllers, seeds=seeds, white=white,
        init_pose=np.stack([x0, y0, th0], axis=-1), robot_int=out_ri, robot_float=out_rf,
        dec_step=dec_step, dec_val=dec_val, robot_fitness=rf, tiles_covered=covered,
        faults=faults if sc.has_faults else None, white_new=white_new if sc.has_change else None,
    )
    if every > 0:
        res.series_every_steps = every
        res.series_pose, res.series_belief, res.series_state = ser_pose, ser_belief, ser_state
        res.series_decision, res.series_covered = ser_dec, ser_cov
        if record_readings:
            res.series_readings = ser_read
    if msg_capacity > 0:
        res.msg_log, res.msg_count = msg_log, msg_count
    return res


def _merged(results: dict, parts: dict, controllers: list, seeds: np.ndarray) -> BatchResult:
    """One BatchResult from per-strategy parts (`parts`: strategy -> the runs' positions in the batch), every
    array back in the batch's order (the decision logs padded to the widest)."""
    first = next(iter(results.values()))
    b = seeds.shape[0]
    out = BatchResult(scenario=first.scenario, controllers=controllers, seeds=seeds, white=None, init_pose=None,
                      robot_int=None, robot_float=None, dec_step=None, dec_val=None, robot_fitness=None,
                      tiles_covered=None, series_every_steps=first.series_every_steps)
    cap = max(r.dec_step.shape[2] for r in results.values())
    for name in ("white", "init_pose", "robot_int", "robot_float", "dec_step", "dec_val", "robot_fitness",
                 "tiles_covered", "series_pose", "series_belief", "series_state", "series_decision", "series_covered",
                 "series_readings", "msg_log", "msg_count", "faults", "white_new"):
        if getattr(first, name) is None:
            continue
        arrays = {k: getattr(r, name) for k, r in results.items()}
        if name in ("dec_step", "dec_val"):
            fill = 0 if name == "dec_step" else -1
            arrays = {k: np.pad(a, ((0, 0), (0, 0), (0, cap - a.shape[2])), constant_values=fill)
                      for k, a in arrays.items()}
        full = np.empty((b, *first_shape(arrays)), next(iter(arrays.values())).dtype)
        for k, idx in parts.items():
            full[idx] = arrays[k]
        setattr(out, name, full)
    return out


def first_shape(arrays: dict) -> tuple:
    return next(iter(arrays.values())).shape[1:]
