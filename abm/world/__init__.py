"""Layer 3, the world: what a run simulates, from its config and seed — the scenario (arena, robots,
initial poses, per-run stream keys, controller arrays), the surface patterns and their difficulty
metrics, and the paper's fitness.

May import: abm.kernels, abm.strategies, abm.world, and the base modules abm.config, abm.errors,
abm.versions. Never the store, the studies, the commands or the CLI (tests/test_layers.py).
"""
