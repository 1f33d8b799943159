"""`python tests/warm_kernels.py events|stepped`: compile (or load) one simulation kernel into numba's cache, so
that the test workers load it instead of each compiling it again. `make test` runs both in the background,
side by side, while pip installs the test extras (a fresh clone: about a minute of compiling off the tests'
wall time). Nothing else is written."""

from __future__ import annotations

import sys


def main(kernel: str) -> None:
    from abm.config import RunConfig
    from abm.engine import simulate
    from abm.world.scenario import Scenario

    if kernel not in ("events", "stepped"):
        raise SystemExit(f"warm_kernels: kernel={kernel!r}: one of events, stepped")
    cfg = RunConfig()
    cfg.sim.duration_s = 2 * cfg.sim.dt_s
    simulate(Scenario.from_config(cfg), cfg.controller, [0], kernel=kernel)


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "")
