"""Particle Swarm Optimization of the controller parameters (SPEC 8): core, checkpoint, history, figure (edge
layer: may import every layer below the commands; tests/test_layers.py)."""
