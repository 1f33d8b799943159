"""`abm replay`: re-simulate runs of a config and record each for the rerun viewer (abm.replay).

Same keys as `abm run` (seed, n_seeds, controller=..., arena.fill_ratio=..., sim.duration_s=...,
store.root) plus record.rrd_dir and record.rrd_every_steps. Prints one `.rrd` path per run, the
last one on the last line. Exit 2 on bad input, 1 if a replayed fitness differs from the stored one.
"""

from __future__ import annotations

import sys

import hydra

import abm.hydra_conf
from abm import replay
from abm.errors import ConfigError

abm.hydra_conf.register()


def _error(msg: str, code: int) -> None:
    print(f"abm replay: error: {' '.join(str(msg).split())}", file=sys.stderr)
    sys.exit(code)


@hydra.main(version_base=None, config_path=abm.hydra_conf.CONF_DIR, config_name="replay")
def main(cfg) -> None:
    try:
        run_cfg = abm.hydra_conf.to_object(cfg)
        results = replay.replay_runs(run_cfg)
    except (ConfigError, ValueError) as exc:
        _error(str(exc), 2)
    except OSError as exc:  # the .rrd could not be written
        _error(f"record.rrd_dir={cfg.record.rrd_dir!r}: {exc}", 2)
    differ = [r for r in results if r.store_match is False]
    for r in results:
        for line in replay.describe(r):
            print(line)
    for r in results:
        print(r.path)
    sys.stdout.flush()
    if differ:
        r = differ[0]
        stored = ", ".join(f"{f!r} ({c})" for c, f in r.stored_fitness if f != r.fitness)
        _error(f"run {r.run_id} seed {r.seed}: replayed fitness {r.fitness!r} differs from the stored "
               f"fitness {stored} in store.root={run_cfg.store.root!r}", 1)


if __name__ == "__main__":
    main()
