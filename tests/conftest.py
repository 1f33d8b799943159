"""Shared fixtures: small configs and the plain-Python reference on the import path."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from abm.config import ControllerConfig, RunConfig  # noqa: E402

EMPIRICAL = ControllerConfig()
OPT_U_MINUS = ControllerConfig(name="optimized_u_minus", tau=56, s=178, d_mm=29.0, h=17)
OPT_U_PLUS = ControllerConfig(name="optimized_u_plus", tau=57, s=912, d_mm=51.0, h=10, feedback=True)


def make_cfg(duration_s: float = 60.0, **groups) -> RunConfig:
    cfg = RunConfig()
    cfg.sim.duration_s = duration_s
    cfg.progress = False
    for group, changes in groups.items():
        setattr(cfg, group, dataclasses.replace(getattr(cfg, group), **changes))
    return cfg


@pytest.fixture
def cfg():
    return make_cfg()


@pytest.fixture(scope="session", autouse=True)
def _numba_cache_warm():
    """Compile the kernels once, in this process, before any test: a fresh clone's first subprocess would
    otherwise pay the cold compile (a minute or more on a loaded 2-core machine) inside its own timeout.
    The on-disk cache (abm.kernels.numba_cache) then serves every test process."""
    import dataclasses as dc

    from abm.engine import simulate
    from abm.world.scenario import Scenario

    sc = Scenario.from_config(make_cfg(duration_s=2.0))
    for kernel in ("events", "stepped"):
        for ctrl in (EMPIRICAL, dc.replace(EMPIRICAL, strategy="dmvd")):
            simulate(sc, ctrl, [0], kernel=kernel)
    yield


def evaluate_small(root, kind: str, workers: int):
    """`abm evaluate` of 2 fill ratios x 3 seeds x 30 s into `root` (campaign c) on executor `kind`."""
    from abm.commands import evaluate as ev
    from abm.config import SimConfig, StoreConfig
    from abm.executors import ExecutorConfig

    cfg = ev.EvaluateConfig(n_seeds=3, campaign="c", report=False, progress=False, store=StoreConfig(root=str(root)),
                            sim=SimConfig(duration_s=30.0, batch_size=4),
                            executor=ExecutorConfig(kind=kind, workers=workers))
    cfg.grid.fill_ratios = [0.48, 0.52]
    ev.evaluate(cfg)
    return root
