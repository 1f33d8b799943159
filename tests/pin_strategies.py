"""Writes tests/data/strategy_pins.json: 48 runs of each built-in strategy (600 s; 2 walks x 2 fill
ratios x 12 seeds) on the code of the day it was run. tests/test_strategy_pins.py holds every later
code to them, on both kernels. Run: python tests/pin_strategies.py (only to re-pin on purpose)."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from abm.engine import simulate  # noqa: E402
from abm.kernels.layout import R_STEPPED  # noqa: E402 - the last counter: how a kernel stepped, not a result
from abm.world.scenario import Scenario  # noqa: E402
from conftest import EMPIRICAL, OPT_U_MINUS, make_cfg  # noqa: E402

OUT = Path(__file__).parent / "data" / "strategy_pins.json"
DURATION_S = 600.0
SEEDS = list(range(100, 112))
FILLS = (0.48, 0.52)
WALKS = {"empirical": EMPIRICAL, "optimized_u_minus": OPT_U_MINUS}
# the strategies' presets (conf/strategy/<name>.yaml) on top of a walk
PRESETS = {
    "chiu2023": {},
    "individual": {"feedback": False},
    "ebert2020": {"alpha0": 1.0, "beta0": 1.0, "p_c": 0.95, "feedback": True, "h": 0},
    "dmvd": {"feedback": False},
    "dmmd": {"feedback": False},
    "dc": {"feedback": False},
}


def controller(strategy: str, walk: str):
    return dataclasses.replace(WALKS[walk], strategy=strategy, **PRESETS[strategy])


def digest(res, b: int) -> dict:
    n = res.n_decisions[b]
    decs = [[int(s), int(v)] for i in range(len(n)) for s, v in zip(res.dec_step[b, i, :n[i]], res.dec_val[b, i, :n[i]])]
    return {"fitness": float(res.fitness[b]), "n_decisions": int(n.sum()),
            "decisions_sha": hashlib.sha256(json.dumps(decs).encode()).hexdigest()[:20],
            "counters_sha": hashlib.sha256(np.ascontiguousarray(res.robot_int[b, :, :R_STEPPED]).tobytes()).hexdigest()[:20]}


def runs(strategy: str, kernel: str) -> list[dict]:
    out = []
    for walk in WALKS:
        for f in FILLS:
            sc = Scenario.from_config(make_cfg(duration_s=DURATION_S, arena={"fill_ratio": f}))
            res = simulate(sc, controller(strategy, walk), SEEDS, kernel=kernel)
            for b, seed in enumerate(SEEDS):
                out.append({"walk": walk, "fill_ratio": f, "seed": seed, **digest(res, b)})
    return out


if __name__ == "__main__":
    pins = {}
    for name in PRESETS:
        ev, st = runs(name, "events"), runs(name, "stepped")
        assert ev == st, name
        pins[name] = ev
        print(name, sum(p["n_decisions"] for p in ev), "decisions")
    OUT.write_text(json.dumps({"duration_s": DURATION_S, "runs": pins}, indent=0))
