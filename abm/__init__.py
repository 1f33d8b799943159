"""abm: discrete-event agent-based simulation and PSO tuning of surface-inspecting robot swarms."""

from abm.kernels import numba_cache as _numba_cache

_numba_cache.configure()  # before anything imports numba

__version__ = "0.1.0"
