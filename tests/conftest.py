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
