"""`abm bench`: prints the benchmark table and writes JSON under outputs/bench/."""

from __future__ import annotations

import sys

import hydra

from abm import hydra_conf
from abm.config import RunConfig
from abm.errors import ConfigError

hydra_conf.register()


@hydra.main(version_base=None, config_path=hydra_conf.CONF_DIR, config_name="bench")
def main(cfg) -> None:
    from abm import validate
    from abm import bench
    from abm.bench import scaling as bench_scaling

    b = hydra_conf.to_object(cfg)
    run_cfg = RunConfig(arena=b.arena, robot=b.robot, comms=b.comms, sim=b.sim, fitness=b.fitness)
    run_cfg.sim.duration_s = b.duration_s
    try:
        validate.check_scenario(run_cfg)
        unknown = [p for p in b.presets if p not in bench.PRESETS]
        if unknown:
            raise ConfigError("presets", unknown, f"must be among {sorted(bench.PRESETS)}")
        validate._num("n_runs", b.n_runs, 1, integer=True)
        bench_scaling.check(b)
        bench.check_throughput(b)
    except ConfigError as exc:
        print(f"abm bench: error: {exc}", file=sys.stderr)
        sys.exit(2)
    out = bench.run_bench(run_cfg, list(b.presets), b.n_runs, b.reference_duration_s, b.out_dir,
                          progress=lambda m: print(m, file=sys.stderr), bench=b)
    print(out["table"])
    print(f"json: {out['path']}")
