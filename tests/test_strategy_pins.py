"""The six built-in strategies stay bit-identical to their pins (tests/data/strategy_pins.json, written by
tests/pin_strategies.py from the code before strategies became plug-ins): 48 runs each, on both kernels."""

from __future__ import annotations

import json

import pytest

from pin_strategies import OUT, PRESETS, runs

PINS = json.loads(OUT.read_text())["runs"]


@pytest.mark.parametrize("kernel", ["events", "stepped"])
@pytest.mark.parametrize("strategy", sorted(PRESETS))
def test_strategy_runs_are_their_pins(strategy, kernel):
    got = runs(strategy, kernel)
    want = PINS[strategy]
    assert len(want) == 48
    for g, w in zip(got, want, strict=True):
        assert g == w, (strategy, kernel, w["walk"], w["fill_ratio"], w["seed"])
