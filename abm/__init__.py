"""abm: discrete-event agent-based simulation and PSO tuning of surface-inspecting robot swarms."""

__version__ = "0.1.0"
