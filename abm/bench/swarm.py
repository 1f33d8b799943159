"""`abm bench` swarm sizes: cost per robot-step of the event kernel as the swarm grows at the paper's
density, with the paper's unlimited radio and with local radio (`comms=local`), beside the stepped
kernel in the same run (the ratio that travels between machines), and each size's peak memory.

Every timing is single-threaded over enough seeds for SWARM_MIN_ROBOT_STEPS robot-steps. The stepped
kernel with unlimited radio enqueues n - 1 events per message (O(n^2) per step): beyond
STEPPED_UNLIMITED_MAX robots it is not timed.
"""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
import time

from abm.config import ControllerConfig, RunConfig
from abm.world.scenario import Scenario

SWARM_MIN_ROBOT_STEPS = 20_000_000  # per timing (4 robots x 300 s: 134 seeds)
SWARM_MAX_SEEDS = 400
STEPPED_UNLIMITED_MAX = 1000
LOCAL_RANGE_M = 0.1  # conf/comms/local.yaml

VARIANTS = (("events", "unlimited"), ("events", "local"), ("stepped", "unlimited"), ("stepped", "local"))


def swarm_scenario(cfg: RunConfig, n: int, duration_s: float, range_m: float | None = None) -> Scenario:
    """n robots at the paper's density (4 per m^2) with 6.25 cm tiles (conf/swarm/n<N>.yaml); range_m:
    the radio range (None: cfg's)."""
    tiles = int(round(cfg.arena.tiles * math.sqrt(n / cfg.robot.n)))
    arena = dataclasses.replace(cfg.arena, tiles=tiles, size_m=tiles * cfg.arena.size_m / cfg.arena.tiles)
    robot = dataclasses.replace(cfg.robot, n=n, placement="sequential" if n > cfg.robot.n else cfg.robot.placement)
    comms = cfg.comms if range_m is None else dataclasses.replace(cfg.comms, range_m=float(range_m))
    return Scenario(arena, robot, comms, dataclasses.replace(cfg.sim, duration_s=duration_s), cfg.fitness)


_PEAK = (
    "import json, resource, sys; from abm.bench.swarm import peak_child; "
    "print(json.dumps(peak_child(*json.loads(sys.argv[1]))))"
)


def peak_child(n: int, duration_s: float, range_m: float | None) -> dict:
    """In a fresh process: peak RSS (bytes) after one single-threaded event-kernel run of n robots."""
    import resource

    from abm.config import ControllerConfig
    from abm.engine import simulate

    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    sc = swarm_scenario(RunConfig(), n, duration_s, range_m)
    simulate(sc, ControllerConfig(), [0], threads=1, kernel="events")
    return {"rss_before_bytes": before, "peak_rss_bytes": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024}


def peak_rss(n: int, duration_s: float, range_m: float | None) -> dict:
    out = subprocess.run([sys.executable, "-c", _PEAK, json.dumps([n, duration_s, range_m])], check=True,
                         capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _time(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def bench_swarm_sizes(cfg: RunConfig, sizes, duration_s: float, ctrl: ControllerConfig, memory: bool = True,
                      progress=print) -> list[dict]:
    """One row per swarm size: ns per robot-step of each of VARIANTS, the event kernel's cost relative to
    the first size with unlimited radio and to the stepped kernel, and (memory) the peak RSS per robot of a
    fresh process running one event-kernel run with local radio."""
    from abm.engine import simulate

    rows = []
    for n in sizes:
        n = int(n)
        progress(f"bench: swarm of {n} robots ...")
        scs = {radio: swarm_scenario(cfg, n, duration_s, None if radio == "unlimited" else LOCAL_RANGE_M)
               for radio in ("unlimited", "local")}
        steps = scs["local"].n_steps
        n_seeds = max(1, min(SWARM_MAX_SEEDS, math.ceil(SWARM_MIN_ROBOT_STEPS / (n * steps))))
        seeds = list(range(1, 1 + n_seeds))
        row = {"robots": n, "arena_m": scs["local"].arena.size_m, "steps": steps, "seeds": n_seeds}
        for kernel, radio in VARIANTS:
            key = f"{kernel}_{radio}_ns_per_robot_step"
            if kernel == "stepped" and radio == "unlimited" and n > STEPPED_UNLIMITED_MAX:
                row[key] = None
                continue
            sc = scs[radio]
            simulate(sc, ctrl, [0], threads=1, kernel=kernel)  # compile / load cache
            t = _time(lambda: simulate(sc, ctrl, seeds, threads=1, kernel=kernel))
            row[key] = t / (n * steps * n_seeds) * 1e9
        if memory:
            mem = peak_rss(n, duration_s, LOCAL_RANGE_M)
            row["peak_rss_bytes"] = mem["peak_rss_bytes"]
        rows.append(row)
    base = rows[0]["events_unlimited_ns_per_robot_step"] if rows else float("nan")
    base_rss = rows[0].get("peak_rss_bytes") if rows else None
    for r in rows:
        for radio in ("unlimited", "local"):
            ev = r[f"events_{radio}_ns_per_robot_step"]
            st = r[f"stepped_{radio}_ns_per_robot_step"]
            r[f"events_{radio}_vs_first"] = ev / base
            r[f"events_{radio}_vs_stepped"] = ev / st if st else None
        if base_rss is not None and r["robots"] > rows[0]["robots"]:
            r["rss_per_robot_bytes"] = (r["peak_rss_bytes"] - base_rss) / (r["robots"] - rows[0]["robots"])
    return rows


def _f(v, fmt: str, width: int) -> str:
    return f"{'n/a':>{width}}" if v is None else f"{v:>{width}{fmt}}"


def format_swarm_table(rows: list[dict]) -> str:
    head = (f"{'robots':>7} {'arena (m)':>9} {'seeds':>6} {'ev unl ns/rs':>13} {'vs first':>9} {'ev/st':>6} "
            f"{'ev loc ns/rs':>13} {'vs first':>9} {'ev/st':>6} {'st unl ns/rs':>13} {'st loc ns/rs':>13} "
            f"{'KB/robot':>9}")
    lines = [head, "-" * len(head)]
    for r in rows:
        rss = r.get("rss_per_robot_bytes")
        lines.append(
            f"{r['robots']:>7} {r['arena_m']:>9.2f} {r['seeds']:>6} "
            f"{_f(r['events_unlimited_ns_per_robot_step'], '.1f', 13)} {_f(r['events_unlimited_vs_first'], '.2f', 8)}x "
            f"{_f(r['events_unlimited_vs_stepped'], '.2f', 6)} "
            f"{_f(r['events_local_ns_per_robot_step'], '.1f', 13)} {_f(r['events_local_vs_first'], '.2f', 8)}x "
            f"{_f(r['events_local_vs_stepped'], '.2f', 6)} "
            f"{_f(r['stepped_unlimited_ns_per_robot_step'], '.1f', 13)} {_f(r['stepped_local_ns_per_robot_step'], '.1f', 13)} "
            f"{_f(None if rss is None else rss / 1024, '.1f', 9)}")
    lines.append(
        f"(1 thread, the paper's density, each timing over enough seeds for {SWARM_MIN_ROBOT_STEPS / 1e6:g} M "
        f"robot-steps (at most {SWARM_MAX_SEEDS}); ns/rs = nanoseconds per robot-step; ev = sim.kernel=events, "
        f"st = stepped; unl = unlimited radio, loc = comms=local ({LOCAL_RANGE_M} m); vs first: against the first "
        f"row's events with unlimited radio; stepped with unlimited radio not timed above {STEPPED_UNLIMITED_MAX} "
        "robots (n - 1 events per message); KB/robot: peak RSS of a fresh process running one event-kernel run "
        "with local radio, less the first row's, per added robot)")
    return "\n".join(lines)
