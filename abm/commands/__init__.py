"""The edge: one module per `abm` verb (run, evaluate, optimize, replay, store, bench, strategies), each a
Hydra task over the config dataclasses of abm.config (cli.py dispatches). May import every layer; nothing
below the edge imports a command (tests/test_layers.py)."""
