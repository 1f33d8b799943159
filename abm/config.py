"""Typed configuration schemas (plain dataclasses) for every config group.

These are the only config objects in the package. The CLI registers them with Hydra's
ConfigStore (see `abm.hydra_conf`); the engine never sees them: `abm.world.scenario` turns them into
arrays. Defaults are the SPEC's `chiu2023` values.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Optional

# Search-space constants of the paper (SPEC 8), derived from speed, tile and arena size.
SPEED_MPS = 0.0276816
DT_S = 0.008
T_S_STEPS = (0.0625 / SPEED_MPS) / DT_S  # 282.23 steps to cross one tile
T_A_STEPS = (1.0 / SPEED_MPS) / DT_S  # 4515.6 steps to cross the arena


@dataclass
class ArenaConfig:
    size_m: float = 1.0
    tiles: int = 16
    fill_ratio: float = 0.52
    pattern: str = "random"
    margin_m: float = 0.05  # initial centres are drawn on [margin, size - margin]^2
    colour_flip_prob: float = 0.0  # optional colour-sensor noise
    # pattern parameters (abm.world.patterns), each read only by its pattern
    block_side_tiles: int = 4  # blocks: mean patch side
    stripe_width_tiles: int = 4  # stripes: width of a white stripe
    stripe_orientation: str = "vertical"  # stripes: vertical (parallel to y) | horizontal
    checker_cell_tiles: int = 1  # checkerboard: cell side
    image_path: Optional[str] = None  # image: a .png or .npy mask
    image_threshold: Optional[float] = None  # image: white where the resampled mask >= it; null: the n_white brightest
    # a surface that changes during the run (issue 29, docs/change.md): at change_at_s the fewest tiles flip to make
    # the pattern's white count at change_fill_ratio, and the ground truth switches with it (both null: no change)
    change_at_s: Optional[float] = None
    change_fill_ratio: Optional[float] = None


@dataclass
class RobotConfig:
    n: int = 4
    radius_m: float = 0.015
    speed_mps: float = SPEED_MPS
    track_m: float = 0.027
    sensor_range_mm: float = 150.0
    sensor_noise_mm: float = 2.0
    heading: str = "cardinal"  # cardinal (0/90/180/270 deg, chiu2023) | uniform
    placement: str = "redraw_all"  # redraw_all (SPEC 2: redraw the whole set) | sequential (large swarms)
    max_placement_draws: int = 10_000


@dataclass
class ControllerConfig:
    name: str = "empirical"
    tau: int = 282
    s: int = 564
    d_mm: float = 50.0
    h: int = 0
    alpha0: float = 0.0
    beta0: float = 0.0
    p_c: float = 0.95
    theta: float = 0.5
    feedback: bool = False
    turn_steps_max: int = 50
    pause_steps: int = 5
    strategy: str = "chiu2023"  # the decision rule (abm.strategies; `strategy=<name>` sets it and its defaults)
    # opinion rules (dmvd, dmmd, dc; STRATEGIES.md): exploration ~ Exp(explore_mean_s), dissemination
    # ~ Exp(dissemination_g_s * rho), a broadcast every broadcast_every_steps; dmmd's majority over majority_g
    explore_mean_s: float = 10.0
    dissemination_g_s: float = 10.0
    broadcast_every_steps: int = 12
    majority_g: int = 2
    # a plug-in strategy's own parameters by name (abm.strategies.base: those not fields above); its preset
    # `strategy=<name>` fills in the declared defaults
    params: dict[str, Any] = field(default_factory=dict)


@dataclass
class CommsConfig:
    latency_steps: int = 1
    range_m: Optional[float] = None  # None: unlimited
    drop_prob: float = 0.0


@dataclass
class FaultsConfig:
    """Faulty robots (issue 29; docs/faults.md): which robots they are is drawn per run (abm.world.scenario.fault_arrays)."""

    byzantine_n: int = 0  # robots whose every broadcast is a lie (the rule's liar message: the wrong colour / opinion)
    crash_n: int = 0  # robots that stop for good at a step drawn uniformly in [0, crash_at_s] (an obstacle from then)
    crash_at_s: float = 0.0  # latest crash time (0: crashed from the start)
    stuck_n: int = 0  # robots whose colour sensor always reads stuck_colour
    stuck_colour: int = 0  # 0 black, 1 white


@dataclass
class SimConfig:
    dt_s: float = DT_S
    duration_s: float = 3600.0
    decisions_capacity: int = 256  # per robot; doubled automatically on overflow
    threads: Optional[int] = None  # numba threads for a batch; None: all cores
    batch_size: int = 64  # runs per batched engine call
    kernel: str = "events"  # events (robots run on their own clocks, jumping trivial stretches) | stepped; identical results


@dataclass
class FitnessConfig:
    penalty_s: Optional[float] = None  # None: penalty_base_s + penalty_per_robot_s * n
    penalty_base_s: float = 3600.0
    penalty_per_robot_s: float = 100.0
    gamma: float = 1.1


@dataclass
class StoreConfig:
    root: str = "outputs/store"
    write_runs: int = 1024  # abm run: runs gathered into one stored batch (fewer, larger parts; a kill re-runs at most these)


@dataclass
class RecordConfig:
    series_every_s: Optional[float] = None
    rrd: bool = False
    rrd_dir: str = "outputs/rrd"
    rrd_every_steps: int = 25  # default decimation of replays (0.2 s)
    rrd_max_runs: int = 8


@dataclass
class ScenarioGroups:
    """The config groups every simulating verb shares (run, evaluate, optimize, replay)."""

    arena: ArenaConfig = field(default_factory=ArenaConfig)
    robot: RobotConfig = field(default_factory=RobotConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    comms: CommsConfig = field(default_factory=CommsConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    fitness: FitnessConfig = field(default_factory=FitnessConfig)
    store: StoreConfig = field(default_factory=StoreConfig)
    faults: FaultsConfig = field(default_factory=FaultsConfig)


@dataclass
class RunConfig(ScenarioGroups):
    """`abm run`: n_seeds runs of one config."""

    seed: int = 0
    n_seeds: int = 10
    campaign: str = "default"
    record: RecordConfig = field(default_factory=RecordConfig)
    progress: bool = True


@dataclass
class BenchConfig:
    """`abm bench`: the canonical scenario timed single-threaded, batched and in pure Python."""

    presets: list[str] = field(default_factory=lambda: ["empirical", "optimized_u_minus"])
    n_runs: int = 128  # seeds per canonical timing (issue 18: at least 128)
    duration_s: float = 3600.0
    reference_duration_s: float = 20.0
    out_dir: str = "outputs/bench"
    # scaling section (abm.bench.scaling): one PSO iteration's batch (15 particles x 10 seeds) on
    # executor=local vs executor=dask (LocalCluster), scaling_workers single-threaded workers each
    scaling: bool = True
    scaling_runs: int = 150
    scaling_duration_s: float = 3600.0
    scaling_workers: int = 2
    scaling_repeat: int = 2  # best of this many timings of local and of dask
    swarm_sizes: list[int] = field(default_factory=lambda: [4, 100, 1000, 10_000])  # [] to skip (abm.bench.swarm)
    # decision strategies timed on the canonical scenario (their defaults, the empirical walk); null: every
    # registered one (installed plug-ins included); [] to skip
    strategies: Optional[list[str]] = None
    swarm_duration_s: float = 300.0  # simulated seconds per swarm-size timing (short runs time their start-up)
    # whole-command overhead (abm.bench.bench_command_overhead): `abm run` of command_overhead_runs
    # canonical runs (duration_s each) as a subprocess vs the kernel calls of the same batches in-process
    command_overhead: bool = True
    command_overhead_runs: int = 1024
    command_overhead_repeat: int = 3  # pairs (command, kernel calls) in turns: the median of their ratios
    # event-kernel thread scaling (abm.bench.bench_thread_scaling): one batch of thread_scaling_runs
    # canonical runs on 1 thread and on thread_scaling_threads (null: every core)
    thread_scaling: bool = True
    thread_scaling_runs: int = 128
    thread_scaling_threads: Optional[int] = None
    thread_scaling_repeat: int = 2
    arena: ArenaConfig = field(default_factory=ArenaConfig)
    robot: RobotConfig = field(default_factory=RobotConfig)
    comms: CommsConfig = field(default_factory=CommsConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    fitness: FitnessConfig = field(default_factory=FitnessConfig)
    extra: dict[str, Any] = field(default_factory=dict)
