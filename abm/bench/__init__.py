"""`abm bench` (edge layer): this module times the canonical scenario; scaling.py the executors, swarm.py
the large swarms. May import every layer below the commands.

Benchmarks behind the speed claims: kernel single-threaded, batched on all cores, the plain-Python
reference, a second process's start-up with the numba cache warm, and (abm.bench.scaling) one PSO
iteration's batch on executor=local vs executor=dask. Ratios within one run are the
figures to trust on shared machines."""

from __future__ import annotations

import dataclasses
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numba

from abm import api
from abm.kernels import stepped as K
from abm.bench.swarm import bench_swarm_sizes, format_swarm_table, swarm_scenario  # noqa: F401
from abm.config import BenchConfig, ControllerConfig, RunConfig
from abm.engine import batch_inputs, simulate
from abm.world.scenario import Scenario

PRESETS = {
    "empirical": ControllerConfig(),
    "optimized_u_minus": ControllerConfig(name="optimized_u_minus", tau=56, s=178, d_mm=29.0, h=17),
    "optimized_u_plus": ControllerConfig(name="optimized_u_plus", tau=57, s=912, d_mm=51.0, h=10, feedback=True),
}

_STARTUP = (
    "import time; t0 = time.perf_counter(); from abm.config import RunConfig; from abm import api; "
    "c = RunConfig(); c.sim.duration_s = 1.0; api.simulate_config(c, [0]); print(time.perf_counter() - t0)"
)


def _time(fn, repeat: int = 1) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def _reference_module():
    tests = Path(__file__).resolve().parent.parent / "tests"
    if not (tests / "reference.py").exists():
        return None
    sys.path.insert(0, str(tests))
    import reference  # noqa: PLC0415

    return reference


SINGLE_REPEAT = 3  # single-threaded timings per kernel: the best is reported


def bench_kernel(cfg: RunConfig, ctrl: ControllerConfig, n_runs: int, ref_duration_s: float) -> dict:
    sc = Scenario.from_config(cfg)
    n, steps = sc.robot.n, sc.n_steps
    cores = numba.config.NUMBA_NUM_THREADS
    seeds = list(range(n_runs))
    for kernel in ("stepped", "events"):
        simulate(sc, ctrl, [0], threads=1, kernel=kernel)  # compile / load cache
    # single-threaded: best of SINGLE_REPEAT timings of each kernel (the machines are shared: a timing
    # is only ever slowed down by others), taken in turns so both see the same machine
    single = events = float("inf")
    for _ in range(SINGLE_REPEAT):
        single = min(single, _time(lambda: simulate(sc, ctrl, seeds, threads=1, kernel="stepped")))
        events = min(events, _time(lambda: simulate(sc, ctrl, seeds, threads=1, kernel="events")))
    ev = simulate(sc, ctrl, seeds, threads=1, kernel="events")
    n_batch = n_runs * cores
    batched = _time(lambda: simulate(sc, ctrl, list(range(n_batch)), threads=cores, kernel="stepped"))
    row = {
        "preset": ctrl.name, "robots": n, "steps": steps, "cores": cores,
        "s_per_run_1thread": single / n_runs,
        "robot_steps_per_s_1thread": n * steps * n_runs / single,
        "s_per_run_batched": batched / n_batch,
        "robot_steps_per_s_batched": n * steps * n_batch / batched,
        "batch_scaling": (single / n_runs) / (batched / n_batch),
        "events_s_per_run_1thread": events / n_runs,
        "events_vs_stepped": single / events,
        "events_share_stepped": float(ev.robot_int[..., K.R_STEPPED].sum() / (n * steps * n_runs)),
    }
    ref = _reference_module()
    if ref is not None and ref_duration_s > 0:
        short = dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, duration_s=ref_duration_s))
        ssc = Scenario.from_config(short)
        t_ref = _time(lambda: ref.ReferenceRun(ssc, ctrl, 0).run(ssc.n_steps))
        row["reference_robot_steps_per_s"] = n * ssc.n_steps / t_ref
        row["kernel_vs_reference"] = row["robot_steps_per_s_1thread"] / row["reference_robot_steps_per_s"]
    return row


def bench_startup(repeat: int = 3) -> float:
    """Seconds for a fresh process to import abm and finish a 1 s run (numba cache already on disk)."""
    subprocess.run([sys.executable, "-c", _STARTUP], check=True, capture_output=True)  # fill the cache
    times = []
    for _ in range(repeat):
        out = subprocess.run([sys.executable, "-c", _STARTUP], check=True, capture_output=True, text=True)
        times.append(float(out.stdout.strip().splitlines()[-1]))
    return min(times)


_ABM = "import sys; from abm.cli import console; sys.argv[0] = 'abm'; console()"  # the console script


def bench_command_overhead(duration_s: float, n_runs: int, repeat: int = 3) -> dict:
    """`abm run n_seeds=<n_runs>` of canonical runs (the default `abm run` config, `duration_s` each) as
    a user runs it, a fresh process timed from outside (start-up, config, checks, kernel, tables, store
    writes, summary), against the kernel calls of the same batches (abm.engine.simulate, sim.batch_size
    runs each, all threads, their inputs made beforehand as abm run makes them: abm.engine.batch_inputs) in this
    process with the numba cache loaded. `repeat` pairs, the two in turns: the ratio is the median of the pairs'
    ratios (a shared machine's speed drifts by more than the overhead within minutes; a pair sees one speed),
    with their range; command_s and kernel_s are the pairs' medians."""
    import tempfile

    cfg = RunConfig(progress=False)
    cfg.sim.duration_s = float(duration_s)
    sc = Scenario.from_config(cfg)
    seeds = list(range(n_runs))
    bs = int(cfg.sim.batch_size)
    simulate(sc, cfg.controller, [0])  # compile / load cache

    def kernel_calls() -> float:
        total = 0.0
        for i in range(0, n_runs, bs):
            inputs = batch_inputs(sc, cfg.controller, seeds[i:i + bs])  # (abm run: made while the batch before runs)
            t0 = time.perf_counter()
            simulate(sc, cfg.controller, seeds[i:i + bs], inputs=inputs)
            total += time.perf_counter() - t0
        return total

    pairs = []  # (command seconds, kernel seconds)
    with tempfile.TemporaryDirectory(prefix="abm-bench-run-") as tmp:
        for r in range(max(1, int(repeat))):
            kernel = kernel_calls()
            args = ["run", f"n_seeds={n_runs}", f"sim.duration_s={duration_s:g}", f"store.root={Path(tmp) / str(r)}",
                    "progress=false"]
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-c", _ABM, *args], check=True, capture_output=True, cwd=tmp)
            pairs.append((time.perf_counter() - t0, kernel))
    ratios = sorted(c / k for c, k in pairs)
    command = statistics.median(c for c, _ in pairs)
    kernel = statistics.median(k for _, k in pairs)
    return {"runs": n_runs, "duration_s": float(duration_s), "batch_size": bs, "threads": numba.config.NUMBA_NUM_THREADS,
            "command_s": command, "kernel_s": kernel, "overhead_s": command - kernel,
            "ratio": statistics.median(ratios), "ratio_min": ratios[0], "ratio_max": ratios[-1],
            "pairs": [list(p) for p in pairs]}


def bench_thread_scaling(cfg: RunConfig, n_runs: int, threads: int | None = None, repeat: int = 2) -> dict:
    """One batch of `n_runs` canonical runs (empirical controller) on the event kernel with 1 thread and
    with `threads` (None: every core), best of `repeat` each, in turns: the batch's parallel speed-up."""
    sc = Scenario.from_config(cfg)
    ctrl = PRESETS["empirical"]
    used = max(1, min(int(threads or numba.config.NUMBA_NUM_THREADS), numba.config.NUMBA_NUM_THREADS))
    seeds = list(range(n_runs))
    simulate(sc, ctrl, [0], threads=1, kernel="events")  # compile / load cache
    one = many = float("inf")
    for _ in range(repeat):
        one = min(one, _time(lambda: simulate(sc, ctrl, seeds, threads=1, kernel="events")))
        many = min(many, _time(lambda: simulate(sc, ctrl, seeds, threads=used, kernel="events")))
    return {"runs": n_runs, "steps": sc.n_steps, "threads": used, "s_1thread": one, "s_threads": many,
            "scaling": one / many, "efficiency": one / many / used}


def format_throughput(overhead: dict | None, threads: dict | None) -> str:
    lines = []
    if overhead:
        o = overhead
        lines.append(f"whole command: `abm run n_seeds={o['runs']}` ({o['duration_s']:g} s runs) {o['command_s']:.2f} s, "
                     f"its kernel calls in this process {o['kernel_s']:.2f} s ({o['runs']} runs in batches of "
                     f"{o['batch_size']}, {o['threads']} threads; medians of {len(o['pairs'])} pairs in turns): "
                     f"{o['ratio']:.3f}x (pairs {o['ratio_min']:.3f}-{o['ratio_max']:.3f}), overhead {o['overhead_s']:.2f} s")
    if threads:
        t = threads
        lines.append(f"event kernel threads: one batch of {t['runs']} runs, 1 thread {t['s_1thread']:.2f} s, "
                     f"{t['threads']} threads {t['s_threads']:.2f} s: {t['scaling']:.2f}x (efficiency {t['efficiency']:.2f})")
    return "\n".join(lines)


def format_table(rows: list[dict], startup_s: float) -> str:
    head = (f"{'preset':<20} {'s/run 1T':>9} {'Mrs/s 1T':>9} {'s/run all':>10} {'Mrs/s all':>10} "
            f"{'scaling':>8} {'ref Mrs/s':>10} {'kernel/ref':>11} {'events s/run':>13} {'ev/stepped':>11} "
            f"{'ev share':>9}")
    lines = [head, "-" * len(head)]
    for r in rows:
        lines.append(
            f"{r['preset']:<20} {r['s_per_run_1thread']:>9.3f} {r['robot_steps_per_s_1thread'] / 1e6:>9.2f} "
            f"{r['s_per_run_batched']:>10.3f} {r['robot_steps_per_s_batched'] / 1e6:>10.2f} "
            f"{r['batch_scaling']:>7.2f}x {r.get('reference_robot_steps_per_s', float('nan')) / 1e6:>10.4f} "
            f"{r.get('kernel_vs_reference', float('nan')):>10.0f}x {r['events_s_per_run_1thread']:>13.3f} "
            f"{r['events_vs_stepped']:>10.2f}x {r['events_share_stepped']:>9.2f}")
    lines.append(f"second-process start-up with warm numba cache: {startup_s:.2f} s "
                 f"(cores: {numba.config.NUMBA_NUM_THREADS}; Mrs/s = million robot-steps per second; 1T = one thread, "
                 f"best of {SINGLE_REPEAT} timings; 'ev' = sim.kernel=events, 'ev share' = robot-steps it still takes "
                 "one by one)")
    return "\n".join(lines)


def write_json(out_dir: str, payload: dict) -> Path:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    path = out / f"bench-{stamp}.json"
    for target in (path, out / "latest.json"):
        tmp = target.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(payload, indent=2))
        os.replace(tmp, target)
    return path


def run_bench(cfg, presets: list[str], n_runs: int, ref_duration_s: float, out_dir: str, progress=print,
              bench: BenchConfig | None = None) -> dict:
    """Kernel rows, start-up, and (behind `bench.scaling`, default on) the executor scaling section
    of abm.bench.scaling; `bench` defaults to BenchConfig() on cfg's scenario."""
    from abm.bench import scaling as bench_scaling

    if bench is None:
        bench = BenchConfig(arena=cfg.arena, robot=cfg.robot, comms=cfg.comms, sim=cfg.sim, fitness=cfg.fitness)
    bench_scaling.check(bench)
    check_throughput(bench)
    names = strategy_names(bench.strategies)  # (an unknown name: one line before anything runs)
    load = list(os.getloadavg())  # a shared machine: timings are only ever slowed down by others
    rows = []
    for name in presets:
        progress(f"bench: {name} ...")
        rows.append(bench_kernel(cfg, PRESETS[name], n_runs, ref_duration_s))
    startup = bench_startup()
    payload = {
        "machine": {"python": platform.python_version(), "cpu": platform.processor() or platform.machine(),
                    "cores": os.cpu_count(), "numba_threads": numba.config.NUMBA_NUM_THREADS,
                    "numba": numba.__version__, "loadavg_start": load},
        "duration_s": cfg.sim.duration_s, "kernel": rows, "startup_s": startup,
    }
    payload["table"] = format_table(rows, startup)
    if names:
        progress("bench: strategies ...")
        payload["strategies"] = bench_strategies(cfg, names, n_runs)
        payload["table"] += "\n\n" + format_strategy_table(payload["strategies"])
    if bench.swarm_sizes:
        progress("bench: swarm sizes ...")
        payload["swarm_sizes"] = bench_swarm_sizes(cfg, bench.swarm_sizes, bench.swarm_duration_s, PRESETS[presets[0]],
                                                   progress=progress)
        payload["table"] += "\n\n" + format_swarm_table(payload["swarm_sizes"])
    if bench.scaling:
        payload["scaling"] = bench_scaling.bench_scaling(bench, progress=progress)
        payload["table"] += "\n\n" + bench_scaling.format_table(payload["scaling"])
    if bench.thread_scaling:
        progress("bench: event-kernel thread scaling ...")
        payload["thread_scaling"] = bench_thread_scaling(cfg, bench.thread_scaling_runs, bench.thread_scaling_threads,
                                                         bench.thread_scaling_repeat)
    if bench.command_overhead:
        progress("bench: whole-command overhead of abm run ...")
        payload["command_overhead"] = bench_command_overhead(cfg.sim.duration_s, bench.command_overhead_runs,
                                                             bench.command_overhead_repeat)
    if bench.thread_scaling or bench.command_overhead:
        payload["table"] += "\n\n" + format_throughput(payload.get("command_overhead"), payload.get("thread_scaling"))
    payload["machine"]["loadavg_end"] = list(os.getloadavg())
    payload["path"] = str(write_json(out_dir, payload))
    return payload


def strategy_names(chosen) -> list[str]:
    """bench.strategies: null -> every registered strategy (chiu2023 first, the baseline); unknown names are a
    one-line ConfigError."""
    from abm import strategies
    from abm.errors import ConfigError

    names = strategies.names() if chosen is None else list(chosen)
    for name in names:
        if name not in strategies.names():
            raise ConfigError("strategies", name, f"must be among {strategies.names()}")
    return sorted(names, key=lambda n: (n != "chiu2023", n))


def strategy_controller(name: str) -> ControllerConfig:
    """A strategy with its declared defaults on the paper's empirical walk (as grid=strategies runs it)."""
    from abm import strategies

    return strategies.get(name).controller(ControllerConfig(), name=name)


def bench_strategies(cfg: RunConfig, names: list[str], n_runs: int) -> list[dict]:
    """Single-threaded seconds per run of each strategy (default kernel, `n_runs` seeds, best of
    SINGLE_REPEAT, the strategies in turns) and its cost relative to chiu2023 in the same run."""
    sc = Scenario.from_config(cfg)
    seeds = list(range(n_runs))
    ctrls = {name: strategy_controller(name) for name in names}
    for c in ctrls.values():
        simulate(sc, c, [0], threads=1)  # compile / load cache
    best = {name: float("inf") for name in names}
    for _ in range(SINGLE_REPEAT):
        for name, c in ctrls.items():
            best[name] = min(best[name], _time(lambda c=c: simulate(sc, c, seeds, threads=1)))
    base = best.get("chiu2023", float("nan"))
    return [{"strategy": name, "s_per_run_1thread": best[name] / n_runs, "vs_chiu2023": best[name] / base,
             "kernel": "events, timed" if _timed(name) else "events"} for name in names]


def _timed(name: str) -> bool:
    """A strategy with timed events of its own (its events on each robot's clock, in the event kernel)."""
    from abm import strategies

    return strategies.get(name).timed


def format_strategy_table(rows: list[dict]) -> str:
    lines = [f"{'strategy':<12} {'s/run 1T':>9} {'vs chiu2023':>12}  kernel"]
    for r in rows:
        lines.append(f"{r['strategy']:<12} {r['s_per_run_1thread']:>9.4f} {r['vs_chiu2023']:>11.2f}x  {r['kernel']}")
    return "\n".join(lines)


def check_throughput(b: BenchConfig) -> None:
    """The keys of the whole-command and thread-scaling sections (ConfigError naming the key)."""
    from abm import validate
    from abm.errors import ConfigError

    for key in ("command_overhead", "thread_scaling"):
        if not isinstance(getattr(b, key), bool):
            raise ConfigError(key, getattr(b, key), "must be true or false")
    for key in ("command_overhead_runs", "command_overhead_repeat", "thread_scaling_runs", "thread_scaling_repeat"):
        validate._num(key, getattr(b, key), 1, integer=True)
    if b.thread_scaling_threads is not None:
        validate._num("thread_scaling_threads", b.thread_scaling_threads, 1, integer=True, allowed="an integer >= 1 or null (every core)")


def validated(cfg) -> None:
    api.check(cfg)
