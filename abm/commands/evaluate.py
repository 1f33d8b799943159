"""`abm evaluate`: the paper's evaluation grid (SPEC 9) into the results store, then its summary and figures.

A grid is groups ("[<strategy>:]<u-|u+>/<controller preset>"; "*/<preset>": every registered strategy) x
variants (`grid.variants`: config overrides such as {faults.byzantine_n: 3}; empty: the config's own) x surfaces
(`grid.patterns`, labels of abm.world.patterns; empty: the arena's own) x fill ratios x seeds, all of one duration. Every
run's id is the engine's hash of its effective config and seed, so a campaign is resumable: runs
already in the store are skipped, the rest are simulated in chunks of at most `sim.batch_size` runs
(one batched engine call each, one task of the `executor` group: `threads` of this process (default),
`local` process pool, `inline`, or `dask`), and this process writes each chunk's tables as soon as its
task completes (in a writer thread, while the next chunks compute), `runs` last.
A kill loses at most the chunks in flight; a lost Dask worker loses nothing (its tasks are re-run
elsewhere, and workers never write). The summary (`summary.md`, `summary.parquet`) and the figures
are then made from the store only, into `<out_dir>/<campaign>/`; a grid with `difficulty: true`
(conf/grid/difficulty.yaml) also gets the difficulty study (abm.studies.difficulty: difficulty.md / .parquet,
rank correlations, figures against each surface metric and a gallery of example surfaces), one with
`strategies: true` the strategies study, one with `resilience: true` (conf/grid/resilience.yaml) the resilience
study (abm.studies.strategy_study over the fault settings: resilience.md / .parquet and its figures), one with
`change: true` (conf/grid/change.yaml) the change study (the same over surface changes: change.md / .parquet and
abm.studies.change_figures).
"""

from __future__ import annotations

import dataclasses
import importlib
import math
import sys
import threading
import time
from collections import deque
from concurrent.futures import FIRST_COMPLETED, Executor, Future, ThreadPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import hydra
from hydra.core.config_store import ConfigStore
from omegaconf import OmegaConf

from abm import api, budget, executors, hydra_conf, validate
from abm.studies import analysis
from abm.world import patterns
from abm import store
from abm import config as C
from abm.errors import ConfigError
from abm.executors import ExecutorConfig

FEEDBACK_MODES = {"u-": False, "u+": True}
STORE_TABLES = ("runs", "robots", "decisions", "series")
ALL_STRATEGIES = "*"  # a group label's strategy meaning every registered strategy (plug-ins included)
# config groups a grid variant may override, and the keys it may not (those are axes of their own)
VARIANT_GROUPS = ("faults", "arena", "comms")
VARIANT_EXCLUDED = ("arena.fill_ratio", "arena.pattern", *(f"arena.{f}" for f in patterns.PARAM_FIELDS))


@dataclass
class GridConfig:
    """Groups x surfaces x fill ratios; seeds (seed .. seed + n_seeds - 1) and duration (sim.duration_s)
    are top level."""

    # "[<strategy>:]<u-|u+>/<preset>"; "*:<u-|u+>/<preset>": every registered strategy that has that mode;
    # "*/<preset>": every registered strategy in its own mode (its fixed or default feedback, else u-)
    groups: list[str] = field(default_factory=lambda: [
        "u-/empirical", "u-/optimized_u_minus", "u+/empirical", "u+/optimized_u_plus"])
    # config overrides, one grid axis: each a map of "group.key" (groups faults, arena, comms) to a value, e.g.
    # {faults.byzantine_n: 3} or {faults.crash_n: 2, faults.crash_at_s: 1800}; empty: the config's own
    variants: list[dict[str, Any]] = field(default_factory=list)
    fill_ratios: list[float] = field(default_factory=lambda: [0.40, 0.48, 0.52, 0.60])
    # surfaces, as abm.world.patterns labels ("random", "blocks:4", "stripes:width=2,orientation=horizontal"),
    # parameters not given taken from arena.*; empty: the arena's own surface (arena.pattern and its parameters)
    patterns: list[str] = field(default_factory=list)
    difficulty: bool = False  # also report the difficulty study (abm.studies.difficulty)
    strategies: bool = False  # also report the strategies study (abm.studies.strategy_study)
    resilience: bool = False  # also report the resilience study (the strategies study over the fault settings)
    change: bool = False  # also report the change study (the strategies study over surface changes)


@dataclass
class EvaluateConfig(C.ScenarioGroups):
    seed: int = 0
    n_seeds: int = 100
    campaign: str = "paper"
    out_dir: str = "outputs/evaluate"  # summary and figures go to <out_dir>/<campaign>/
    report: bool = True  # summary table + figures after the runs
    n_boot: int = 2000  # bootstrap resamples for the 95 % intervals
    boot_seed: int = 0
    grid: GridConfig = field(default_factory=GridConfig)
    # series at 1 s of simulated time: belief and coverage over time (Figure 5)
    record: C.RecordConfig = field(default_factory=lambda: C.RecordConfig(series_every_s=1.0))
    executor: ExecutorConfig = field(default_factory=lambda: ExecutorConfig(kind="threads"))
    progress: bool = True


def register() -> None:
    hydra_conf.register()
    cs = ConfigStore.instance()
    cs.store(name="grid_schema", group="grid", node=GridConfig)
    cs.store(name="executor_schema", group="executor", node=ExecutorConfig)
    cs.store(name="evaluate_schema", node=EvaluateConfig)


@dataclass(frozen=True)
class Job:
    group: str
    fill_ratio: float
    seed: int
    controller: C.ControllerConfig
    run_id: str
    surface: str = "random"  # abm.world.patterns label
    variant: tuple = ()  # (("faults.byzantine_n", 3), ...): the grid variant's overrides, sorted by key


def _group_syntax() -> str:
    from abm import strategies

    presets = sorted(p.stem for p in (Path(hydra_conf.CONF_DIR) / "controller").glob("*.yaml"))
    return (f"must be '[<strategy>:]<u-|u+>/<controller preset>' with a preset in {presets} and a strategy in "
            f"{strategies.names()}, or '*:<u-|u+>/<preset>' / '*/<preset>' for every registered strategy")


def own_mode(strategy) -> str:
    """The feedback mode a strategy runs in by itself: its fixed or default `feedback`, else u-."""
    feedback = strategy.fixed.get("feedback", strategy.defaults.get("feedback", False))
    return "u+" if feedback else "u-"


def expand_groups(labels) -> list[str]:
    """`grid.groups` with each '*' entry replaced by one group per registered strategy (built-ins in their
    order, then plug-ins by name), labelled as the store labels them ('u-/empirical' for the paper's rule,
    'ebert2020:u+/empirical'): '*/<preset>' in each strategy's own mode, '*:<u-|u+>/<preset>' in that mode
    (strategies without it left out). A group already listed is not repeated."""
    from abm import strategies

    out: list[str] = []
    for label in labels:
        if not (isinstance(label, str) and label.startswith(ALL_STRATEGIES)):
            out.append(label)
            continue
        rest = label[len(ALL_STRATEGIES):]
        mode = None
        if rest.startswith(":"):
            mode, _, preset = rest[1:].partition("/")
            if mode not in FEEDBACK_MODES:
                raise ConfigError("grid.groups", label, _group_syntax())
        elif rest.startswith("/"):
            preset = rest[1:]
        else:
            raise ConfigError("grid.groups", label, _group_syntax())
        presets = [p.stem for p in (Path(hydra_conf.CONF_DIR) / "controller").glob("*.yaml")]
        if preset not in presets:
            raise ConfigError("grid.groups", label, _group_syntax())
        names = [n for n in strategies.BUILT_IN if n in strategies.names()]
        names += [n for n in strategies.names() if n not in names]
        expanded = []
        for name in names:
            s = strategies.get(name)
            m = own_mode(s) if mode is None else mode
            if "feedback" in s.fixed and s.fixed["feedback"] != FEEDBACK_MODES[m]:
                continue  # no such mode
            expanded.append(f"{m}/{preset}" if name == "chiu2023" else f"{name}:{m}/{preset}")
        if not expanded:
            raise ConfigError("grid.groups", label, f"no registered strategy has the mode {mode}")
        out += [g for g in expanded if g not in out and g not in labels]
    return out


def _flatten(entry: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in entry.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def variant_keys() -> list[str]:
    """The keys a grid variant may set."""
    groups = {"faults": C.FaultsConfig, "arena": C.ArenaConfig, "comms": C.CommsConfig}
    return [f"{g}.{f.name}" for g in VARIANT_GROUPS for f in dataclasses.fields(groups[g])
            if f"{g}.{f.name}" not in VARIANT_EXCLUDED]


def grid_variants(cfg: EvaluateConfig) -> list[tuple]:
    """`grid.variants` as sorted ((key, value), ...) tuples, each checked against its group's schema;
    [()] (the config's own) when empty."""
    entries = list(cfg.grid.variants)
    if not entries:
        return [()]
    allowed = variant_keys()
    out = []
    for i, entry in enumerate(entries):
        if not isinstance(entry, dict):
            raise ConfigError(f"grid.variants[{i}]", entry,
                              "must be a map of config keys to values, e.g. {faults.byzantine_n: 3}")
        items = _flatten(entry)
        for key, value in items.items():
            if key not in allowed:
                why = (f" ({key} is an axis of its own: grid.fill_ratios / grid.patterns)" if key in VARIANT_EXCLUDED
                       else "")
                raise ConfigError(f"grid.variants[{i}]", key, f"must be a key in {allowed}{why}")
            if not (value is None or isinstance(value, (bool, int, float, str))):
                raise ConfigError(f"grid.variants[{i}].{key}", value, "must be a single value (a number, string or null)")
            group, _, name = key.partition(".")
            try:  # the value's type, as the group's schema takes it on the command line
                OmegaConf.merge(OmegaConf.structured(getattr(cfg, group)), {name: value})
            except Exception as exc:
                raise ConfigError(f"grid.variants[{i}].{key}", value,
                                  " ".join(str(exc).splitlines()[0].split())) from None
        out.append(tuple(sorted(items.items())))
    for i, v in enumerate(out):
        if out.index(v) != i:
            raise ConfigError("grid.variants", entries[i], f"must not repeat variants (grid.variants[{out.index(v)}])")
    return out


def variant_label(variant: tuple) -> str:
    """'faults.byzantine_n=3,faults.crash_n=0' ('' for the config's own)."""
    return ",".join(f"{k}={v}" for k, v in variant)


def apply_variant(cfg, variant: tuple):
    """A config (EvaluateConfig or RunConfig) with a grid variant's overrides."""
    changes: dict[str, dict] = {}
    for key, value in variant:
        group, _, name = key.partition(".")
        changes.setdefault(group, {})[name] = value
    return dataclasses.replace(cfg, **{g: dataclasses.replace(getattr(cfg, g), **kv) for g, kv in changes.items()})


def group_controller(label, base: C.ControllerConfig, robot: C.RobotConfig) -> C.ControllerConfig:
    """'u+/empirical' -> the `empirical` preset's parameters on top of `controller.*`, feedback on;
    'ebert2020:u+/empirical' -> the same under strategy ebert2020 (its defaults, then the preset's
    walk parameters tau, s, d_mm; the feedback mode as labelled)."""
    from abm import strategies

    presets = sorted(p.stem for p in (Path(hydra_conf.CONF_DIR) / "controller").glob("*.yaml"))
    allowed = _group_syntax()
    if not isinstance(label, str) or label.count("/") != 1 or label.count(":") > 1:
        raise ConfigError("grid.groups", label, allowed)
    strategy = None
    if ":" in label:
        strategy, rest = label.split(":")
        if strategy not in strategies.names():
            raise ConfigError("grid.groups", label, allowed)
        mode, preset = rest.split("/")
    else:
        mode, preset = label.split("/")
    if mode not in FEEDBACK_MODES or preset not in presets:
        raise ConfigError("grid.groups", label, allowed)
    values = OmegaConf.load(Path(hydra_conf.CONF_DIR) / "controller" / f"{preset}.yaml")
    values.pop("defaults", None)
    merged = OmegaConf.merge(OmegaConf.structured(base), values)
    ctrl = OmegaConf.to_object(merged)
    ctrl = dataclasses.replace(ctrl, name=preset, feedback=FEEDBACK_MODES[mode])
    if strategy is not None:
        s = strategies.get(strategy)
        ctrl = s.controller(ctrl, feedback=FEEDBACK_MODES[mode])
        if "feedback" in s.fixed and s.fixed["feedback"] != FEEDBACK_MODES[mode]:
            raise ConfigError("grid.groups", label, f"strategy {strategy} has no {mode} mode")
    validate.check_controller(ctrl, robot, prefix=f"grid.groups[{label}]")
    return ctrl


def run_config(cfg: EvaluateConfig, fill_ratio: float, surface: str | None = None,
               variant: tuple = ()) -> C.RunConfig:
    """The `abm run` config of one fill ratio, surface and variant of the grid (what the engine and run ids see)."""
    if variant:
        cfg = apply_variant(cfg, variant)
    arena = dataclasses.replace(cfg.arena, fill_ratio=float(fill_ratio))
    if surface is not None and surface != patterns.label(arena):
        arena = patterns.apply_label(arena, surface)
    return C.RunConfig(
        seed=cfg.seed, n_seeds=cfg.n_seeds, campaign=cfg.campaign,
        arena=arena, robot=cfg.robot,
        controller=cfg.controller, comms=cfg.comms, sim=cfg.sim, fitness=cfg.fitness, store=cfg.store,
        record=cfg.record, progress=cfg.progress, faults=cfg.faults,
    )


def grid_surfaces(cfg: EvaluateConfig) -> list[str]:
    """The grid's surfaces as canonical labels (`grid.patterns`, or the arena's own when it is empty)."""
    entries = list(cfg.grid.patterns)
    if not entries:
        if cfg.arena.pattern not in patterns.PATTERNS:
            raise ConfigError("arena.pattern", cfg.arena.pattern, f"must be one of {list(patterns.PATTERNS)}")
        return [patterns.label(cfg.arena)]
    labels = [patterns.label(patterns.apply_label(cfg.arena, e, key="grid.patterns")) for e in entries]
    dup = sorted({e for e, lab in zip(entries, labels) if labels.count(lab) > 1})
    if dup:
        raise ConfigError("grid.patterns", entries, f"must not repeat surfaces (the same surface: {dup})")
    return labels


def plan(cfg: EvaluateConfig) -> list[Job]:
    """Every run of the grid, validated; raises ConfigError on bad input before anything runs."""
    groups, ratios = list(cfg.grid.groups), list(cfg.grid.fill_ratios)
    if not groups:
        raise ConfigError("grid.groups", groups, "must name at least one group, e.g. [u-/empirical]")
    if not ratios:
        raise ConfigError("grid.fill_ratios", ratios, "must hold at least one fill ratio in [0, 1]")
    for key, seq in (("grid.groups", groups), ("grid.fill_ratios", ratios)):
        dup = sorted({str(x) for x in seq if seq.count(x) > 1})
        if dup:
            raise ConfigError(key, seq, f"must not repeat entries (repeated: {dup})")
    for f in ratios:
        if isinstance(f, bool) or not isinstance(f, (int, float)) or not 0.0 <= f <= 1.0:
            raise ConfigError("grid.fill_ratios", f, "each fill ratio must be a number in [0, 1]")
    validate.check_seeds(cfg.seed, cfg.n_seeds)
    if isinstance(cfg.n_boot, bool) or not isinstance(cfg.n_boot, int) or cfg.n_boot < 1:
        raise ConfigError("n_boot", cfg.n_boot, "must be an integer >= 1")
    groups = expand_groups(groups)
    controllers = {g: group_controller(g, cfg.controller, cfg.robot) for g in groups}
    variants = grid_variants(cfg)
    surfaces = grid_surfaces(cfg)
    seeds = range(cfg.seed, cfg.seed + cfg.n_seeds)
    n_runs = len(seeds) * len(groups) * len(ratios) * len(surfaces) * len(variants)
    swarms: set = set()  # (arena size, margin): initial poses depend on the seed and the swarm only
    jobs: list[Job] = []
    used: set[int] = set()
    for f in ratios:
        for surface in surfaces:
            hashes: dict[str, tuple] = {}
            for vi, variant in enumerate(variants):
                if _no_change(variant, f):  # a change to the fill it starts from: not a change, not in the grid
                    continue
                used.add(vi)
                rc = run_config(cfg, f, surface, variant)
                try:
                    validate.check_scenario(rc)
                except ConfigError as exc:
                    if variant and _passes(run_config(cfg, f, surface)):  # the variant's own doing
                        raise ConfigError(f"grid.variants[{vi}]", dict(variant), str(exc)) from None
                    # a surface that does not allow this fill ratio, a missing mask file
                    if not cfg.grid.patterns or not exc.key.startswith("arena."):
                        raise
                    raise ConfigError("grid.patterns", surface, f"at grid fill ratio {f:g}: {exc}") from None
                swarm = (rc.arena.size_m, rc.arena.margin_m, rc.arena.tiles)
                if swarm not in swarms:
                    swarms.add(swarm)
                    budget.check_memory(rc, budget.batch_runs(rc, n_runs), cfg.record.series_every_s)
                    api.check_placements(rc, seeds)
                for g, ctrl in controllers.items():
                    h = api.config_hash(rc, ctrl)
                    if h in hashes:
                        g0, v0 = hashes[h]
                        if v0 == vi:
                            raise ConfigError("grid.groups", g, f"runs exactly the same controller as {g0!r}")
                        raise ConfigError(f"grid.variants[{vi}]", dict(variant),
                                          f"runs exactly the same config as grid.variants[{v0}] "
                                          f"({dict(variants[v0]) or 'the config itself'})")
                    hashes[h] = (g, vi)
                    for k in seeds:
                        jobs.append(Job(g, float(f), k, ctrl, api.run_id_of(h, k), surface, variant))
    for vi, variant in enumerate(variants):
        if vi not in used:
            raise ConfigError(f"grid.variants[{vi}]", dict(variant), f"changes the surface to a fill ratio it "
                              f"starts from at every grid fill ratio {ratios}: no run of it would change")
    return jobs


def _no_change(variant: tuple, fill_ratio: float) -> bool:
    """Whether a variant's surface change (arena.change_fill_ratio) goes to the fill ratio the run starts from:
    such a pair is left out of the grid (conf/grid/change.yaml: 0.40 -> 0.60 and 0.60 -> 0.40 from one list)."""
    to = dict(variant).get("arena.change_fill_ratio")
    return to is not None and not isinstance(to, bool) and isinstance(to, (int, float)) and abs(to - fill_ratio) < 1e-9


def _passes(rc: C.RunConfig) -> bool:
    try:
        validate.check_scenario(rc)
    except ConfigError:
        return False
    return True


def check_store(cfg: EvaluateConfig, create: bool = True) -> None:
    """Campaign name and table schemas; with `create`, also make the root and prove it writable."""
    store.check_campaign(cfg.campaign)
    if create:
        store.check_writable(cfg.store.root)
    for table in STORE_TABLES:
        store.check_schema(cfg.store.root, table)


def pending(cfg: EvaluateConfig, jobs: list[Job], announce: bool = True) -> list[Job]:
    """The jobs whose run id is not in the store yet (reads the store only)."""
    stored = store.stored_run_ids(cfg.store.root, cfg.campaign)
    todo = [j for j in jobs if j.run_id not in stored]
    if announce:
        print(f"abm evaluate: campaign {cfg.campaign!r}: {len(jobs)} runs in the grid, "
              f"{len(jobs) - len(todo)} already stored, {len(todo)} to run", flush=True)
    return todo


def chunks(todo: list[Job], batch_size: int) -> list[list[Job]]:
    """Per fill ratio, surface and variant (one engine call shares a scenario), near-equal chunks of at most
    batch_size."""
    out = []
    by_key: dict[tuple, list[Job]] = {}
    for j in todo:
        by_key.setdefault((j.fill_ratio, j.surface, j.variant), []).append(j)
    for part in by_key.values():
        n = math.ceil(len(part) / batch_size)
        size = math.ceil(len(part) / n)
        out += [part[i:i + size] for i in range(0, len(part), size)]
    return out


TAIL_MIN_RUNS = 8  # `split_tail` leaves chunks this small whole (an engine call costs milliseconds)


def split_tail(chunks: list[list[Job]], slots: int, min_runs: int = TAIL_MIN_RUNS) -> list[list[Job]]:
    """The chunks in the same order, the last 2 * slots of them split in halves and the last `slots` of those
    halves split again (none below min_runs): the work still to be handed out shrinks toward the end, so the task
    slots finish within about a quarter chunk of each other instead of a whole one (the paper grid on 2 threads: one
    thread idled 0.85 s at the end on average, up to 2.7 s of a 47 s grid; now 0.16 s). One slot has no tail to
    balance."""
    if slots <= 1:
        return chunks

    def halve(cs: list[list[Job]], k: int) -> list[list[Job]]:
        cut = max(0, len(cs) - k)
        out = cs[:cut]
        for c in cs[cut:]:
            if len(c) >= 2 * min_runs:
                m = (len(c) + 1) // 2
                out += [c[:m], c[m:]]
            else:
                out.append(c)
        return out

    return halve(halve(chunks, 2 * slots), slots)


def _progress_bar(total: int, cfg: EvaluateConfig, skipped: int):
    from tqdm import tqdm

    return tqdm(total=total, unit="run", desc=f"abm evaluate {cfg.campaign}", disable=not cfg.progress,
                dynamic_ncols=True, file=sys.stderr, smoothing=0.1,
                postfix={"stored before": skipped} if skipped else None)


def _check_chunk(tables, chunk: list[Job]) -> None:
    got = tables["runs"]["run_id"].to_list()
    expected = [j.run_id for j in chunk]
    if got != expected:  # the engine and this plan must agree on ids, or resume breaks
        raise RuntimeError(f"engine returned run ids {got[:3]}... for planned {expected[:3]}...")
    labels = tables["runs"]["group"].to_list()
    if labels != [j.group for j in chunk]:
        raise RuntimeError(f"engine labelled groups {sorted(set(labels))}, planned "
                           f"{sorted({j.group for j in chunk})}")


def simulate(cfg: EvaluateConfig, jobs: list[Job], executor: Executor | None = None,
             todo: list[Job] | None = None) -> int:
    """Run every job whose id is not yet stored, as chunks on `executor` (default: the one of
    `cfg.executor`, opened and closed here); this process writes each chunk's tables as its task
    completes, in a writer thread (in order, one chunk at a time), so the next chunks compute while
    one is written (the kernel releases the GIL: with executor=inline too). Returns how many ran."""
    if todo is None:
        todo = pending(cfg, jobs)
    if not todo:
        return 0
    if executor is None:
        with executors.make_executor(cfg.executor, threads=cfg.sim.threads) as ex:
            return simulate(cfg, jobs, ex, todo)
    # coarse chunks, but at least one per task slot so every worker has work
    slots = executors.slots(executor)  # (a Dask cluster's is a query to its scheduler: once for the plan)
    size = max(1, min(int(cfg.sim.batch_size), math.ceil(len(todo) / slots)))
    threads = executors.task_threads(cfg.executor, cfg.sim.threads)
    queue = iter(split_tail(chunks(todo, size), slots))
    inflight: dict = {}

    def top_up() -> None:  # keep every slot busy with one chunk queued behind it, never more in memory
        window = 1 if isinstance(executor, executors.InlineExecutor) else 2 * executors.slots(executor)
        while len(inflight) < window:
            chunk = next(queue, None)
            if chunk is None:
                return
            # another process (a second shell, a sweep) may have stored some of these runs meanwhile
            stored = store.stored_among(cfg.store.root, cfg.campaign, [j.run_id for j in chunk])
            if stored:
                bar.update(sum(j.run_id in stored for j in chunk))
                chunk = [j for j in chunk if j.run_id not in stored]
                if not chunk:
                    continue
            rc = run_config(cfg, chunk[0].fill_ratio, chunk[0].surface, chunk[0].variant)
            fut = executor.submit(executors.run_batch_task, rc, [j.seed for j in chunk],
                                  [j.controller for j in chunk], cfg.record.series_every_s, threads)
            inflight[fut] = chunk

    writes: deque[Future] = deque()  # chunks handed to the writer thread, oldest first

    def write(tables, chunk) -> None:
        # at most one chunk waits behind the one being written (memory); a failed write raises here
        while len(writes) > 1 or (writes and writes[0].done()):
            writes.popleft().result()
        fut = writer.submit(store.write_tables, cfg.store.root, cfg.campaign, tables)
        fut.add_done_callback(lambda f, n=len(chunk): f.cancelled() or f.exception() is not None or bar.update(n))
        writes.append(fut)

    bar = _progress_bar(len(todo), cfg, len(jobs) - len(todo))
    writer = ThreadPoolExecutor(max_workers=1, thread_name_prefix="abm-evaluate-writer")
    try:
        top_up()
        while inflight:
            done, _ = wait(inflight, return_when=FIRST_COMPLETED)
            for fut in done:  # as they complete, in whatever order
                chunk = inflight.pop(fut)
                tables = fut.result()
                _check_chunk(tables, chunk)
                write(tables, chunk)
            top_up()
        while writes:
            writes.popleft().result()
    except BaseException:
        for fut in inflight:
            fut.cancel()
        raise
    finally:
        writer.shutdown(wait=True)  # chunks already handed over are written whole (or not at all)
        bar.close()
    return len(todo)


REPORT_MODULES = ("scipy.stats", "abm.studies.figures")  # matplotlib and scipy.stats: over a second of imports


def preload_report_modules() -> threading.Thread:
    """Import what the report needs in a daemon thread while the grid runs (the kernels do not need the
    GIL), instead of before the grid starts or after it ends."""
    def load() -> None:
        for name in REPORT_MODULES:
            importlib.import_module(name)

    thread = threading.Thread(target=load, name="abm-preload", daemon=True)
    thread.start()
    return thread


def figure_run_ids(cfg: EvaluateConfig, jobs: list[Job]) -> list[str]:
    """The runs the paper's figures draw (a box per group and fill ratio): all of them when the grid has one
    fault setting and surface change; with several (grid.variants over faults or changes), the runs without
    faulty robots on a surface that does not change only (none: no figures)."""
    def setting(variant) -> dict:
        c = apply_variant(cfg, variant)
        change = {} if c.arena.change_at_s is None else {"change": (c.arena.change_at_s, c.arena.change_fill_ratio)}
        return {**api.effective_faults(c.faults), **change}

    settings = {v: setting(v) for v in dict.fromkeys(j.variant for j in jobs)}
    if len({str(sorted(f.items())) for f in settings.values()}) <= 1:
        return [j.run_id for j in jobs]
    return [j.run_id for j in jobs if not settings[j.variant]]


def report(cfg: EvaluateConfig, jobs: list[Job]) -> Path:
    """Summary table (printed, summary.md, summary.parquet) and figures, from the store only."""
    out = Path(cfg.out_dir) / cfg.campaign
    ids = [j.run_id for j in jobs]
    summary = analysis.summarize(cfg.store.root, cfg.campaign, dt_s=cfg.sim.dt_s, n_boot=cfg.n_boot,
                                 seed=cfg.boot_seed, run_ids=ids)
    print(analysis.format_table(summary), flush=True)
    title = (f"abm evaluate — campaign {cfg.campaign}: {summary['n_runs'].sum()} runs of "
             f"{cfg.sim.duration_s:g} s, seeds {cfg.seed}..{cfg.seed + cfg.n_seeds - 1}")
    analysis.write_summary(summary, out, title=title)
    from abm.studies import figures

    paths = {}
    drawn = figure_run_ids(cfg, jobs)
    if drawn:
        paths = figures.save_figures(cfg.store.root, cfg.campaign, out, fitness=cfg.fitness,
                                     n_tiles=cfg.arena.tiles ** 2, run_ids=drawn)
    if cfg.grid.difficulty:
        from abm.studies import difficulty
        from abm.studies import difficulty_figures

        study = difficulty.study(cfg.store.root, cfg.campaign, n_boot=cfg.n_boot, seed=cfg.boot_seed, run_ids=ids)
        print(difficulty.format_study(study, per_cell=False), flush=True)
        difficulty.write_study(study, out, title=f"Difficulty study — campaign {cfg.campaign}")
        paths.update(difficulty_figures.save_figures(study, out, cfg.store.root, cfg.campaign, run_ids=ids))
    if cfg.grid.strategies:
        from abm.studies import strategy_figures
        from abm.studies import strategy_study

        table = strategy_study.study(cfg.store.root, cfg.campaign, n_boot=cfg.n_boot, seed=cfg.boot_seed, run_ids=ids)
        print(strategy_study.format_study(table), flush=True)
        strategy_study.write_study(table, out, title=f"Strategies study — campaign {cfg.campaign}")
        paths.update(strategy_figures.save_figures(table, out))
    if cfg.grid.resilience:
        from abm.studies import resilience_figures
        from abm.studies import strategy_study

        table = strategy_study.study(cfg.store.root, cfg.campaign, n_boot=cfg.n_boot, seed=cfg.boot_seed, run_ids=ids)
        print(strategy_study.format_study(table), flush=True)
        strategy_study.write_study(table, out, title=f"Resilience study — campaign {cfg.campaign}", name="resilience")
        paths.update(resilience_figures.save_figures(table, out))
    if cfg.grid.change:
        from abm.studies import change_figures
        from abm.studies import strategy_study

        table = strategy_study.study(cfg.store.root, cfg.campaign, n_boot=cfg.n_boot, seed=cfg.boot_seed, run_ids=ids)
        print(strategy_study.format_study(table), flush=True)
        strategy_study.write_study(table, out, title=f"Change study — campaign {cfg.campaign}", name="change")
        paths.update(change_figures.save_figures(table, out))
    print(f"abm evaluate: summary and {len(paths)} figures in {out}/", flush=True)
    return out


def check_job(cfg: EvaluateConfig) -> None:
    """A sweep's job checked before the sweep's first job runs (abm.cli.check_sweep): the grid's plan and
    the store's schemas."""
    plan(cfg)
    check_store(cfg, create=False)


def evaluate(cfg: EvaluateConfig) -> Path | None:
    """The whole command on a plain config: validate, check the store, open the executor (a Dask
    scheduler that cannot be reached fails here, before anything is written), run what is missing,
    report."""
    jobs = plan(cfg)
    executors.check_executor(cfg.executor)
    check_store(cfg, create=False)
    todo = pending(cfg, jobs)
    t0 = time.perf_counter()
    if todo:
        with executors.make_executor(cfg.executor, threads=cfg.sim.threads) as ex:
            check_store(cfg)
            if cfg.report:
                store.check_writable(Path(cfg.out_dir) / cfg.campaign)
            print(f"abm evaluate: executor {executors.describe(ex)}", flush=True)
            if cfg.report:
                preload_report_modules()
            n = simulate(cfg, jobs, ex, todo)
        print(f"abm evaluate: {n} runs in {time.perf_counter() - t0:.1f} s", flush=True)
    elif cfg.report:
        store.check_writable(Path(cfg.out_dir) / cfg.campaign)
    if not cfg.report:
        return None
    try:
        return report(cfg, jobs)
    except OSError as exc:  # a full or read-only out_dir: each report file is whole or absent (abm.store.atomic)
        raise store.StoreWriteError(
            f"out_dir={cfg.out_dir!r}: the report could not be written into {Path(cfg.out_dir) / cfg.campaign}/ "
            f"({exc.strerror or exc}); the runs are stored: free space or choose another out_dir and run the "
            "same command again (stored runs are not run again)") from None


register()


@hydra.main(version_base=None, config_path=hydra_conf.CONF_DIR, config_name="evaluate")
def main(dcfg) -> None:
    with hydra_conf.bad_input_exits("evaluate"):
        evaluate(hydra_conf.to_object(dcfg))


if __name__ == "__main__":
    main()
