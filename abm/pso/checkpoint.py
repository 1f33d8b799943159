"""Atomic checkpoints of an optimization: state + params + config hash in `<folder>/checkpoint.npz`.

`save` writes a temp file in the same folder, fsyncs it and `os.replace`s it over the old one, so
a process killed at any moment leaves either the previous or the new checkpoint, never a torn
one. Arrays are stored as npz members `state.<name>`; everything else (scalars, the generator's
bit-generator state, params, config, metadata) as one JSON member `meta`. No pickles.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from abm.store.atomic import atomic_path
from abm.errors import ConfigError
from abm.pso.core import PSOParams, PSOState

FILENAME = "checkpoint.npz"
FORMAT = 1


@dataclass
class Checkpoint:
    state: PSOState
    params: PSOParams
    config_hash: str = ""
    config: dict = field(default_factory=dict)  # the resolved config that made it
    meta: dict = field(default_factory=dict)  # e.g. optimization_id, validated


def config_hash(config: dict) -> str:
    """Stable short hash of a JSON-able config dict."""
    blob = json.dumps(config, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def path(folder: str | os.PathLike) -> Path:
    return Path(folder) / FILENAME


def exists(folder: str | os.PathLike) -> bool:
    return path(folder).is_file()


def save(folder: str | os.PathLike, ckpt: Checkpoint) -> Path:
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    state = ckpt.state
    meta = {
        "format": FORMAT,
        "scalars": {k: getattr(state, k) for k in PSOState.SCALARS},
        "rng_state": state.rng_state,
        "params": ckpt.params.to_dict(),
        "config_hash": ckpt.config_hash,
        "config": ckpt.config,
        "meta": ckpt.meta,
    }
    arrays = {f"state.{k}": getattr(state, k) for k in PSOState.ARRAYS}
    arrays["meta"] = np.array(json.dumps(meta))
    final = path(folder)
    with atomic_path(final) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, **arrays)
    return final


def load(folder: str | os.PathLike) -> Checkpoint:
    """Read `<folder>/checkpoint.npz`; a missing or unreadable one is a ConfigError on `resume`."""
    p = path(folder)
    if not Path(folder).is_dir():
        raise ConfigError("resume", str(folder), "is not a folder")
    if not p.is_file():
        raise ConfigError("resume", str(folder), f"holds no {FILENAME} (not an `abm optimize` run folder)")
    try:
        with np.load(p, allow_pickle=False) as npz:
            meta = json.loads(str(npz["meta"][()]))
            arrays = {k: npz[f"state.{k}"] for k in PSOState.ARRAYS}
    except (OSError, ValueError, KeyError) as exc:
        raise ConfigError("resume", str(folder), f"{FILENAME} is unreadable ({type(exc).__name__})") from None
    if meta.get("format") != FORMAT:
        raise ConfigError("resume", str(folder), f"{FILENAME} has format {meta.get('format')!r}, this abm reads {FORMAT}")
    scalars = meta["scalars"]
    state = PSOState(
        iteration=int(scalars["iteration"]), gbest_fitness=float(scalars["gbest_fitness"]),
        gbest_particle=int(scalars["gbest_particle"]), gbest_n_evals=int(scalars["gbest_n_evals"]),
        seed_counter=int(scalars["seed_counter"]), rng_state=meta["rng_state"], **arrays,
    )
    return Checkpoint(state=state, params=PSOParams.from_dict(meta["params"]),
                      config_hash=meta["config_hash"], config=meta["config"], meta=meta["meta"])
