"""Particle Swarm Optimization of the controller parameters (SPEC 8): core, checkpoint, history, figure."""
