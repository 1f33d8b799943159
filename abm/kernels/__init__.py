"""Layer 1, the kernels: the numba-compiled simulation of SPEC 2-7 and its helpers — the time-stepped loop
(stepped.py) with its synchronous event mode, the per-robot-clock event loop (events.py), closed-form skip
geometry (skip.py), the FSM's rare transitions (fsm.py), motion, radio, sensing, the controller's sensor
rules, the cell list and clock heap, counter-based random streams (rng.py), the regularized incomplete beta
(betainc.py), the array layouts (layout.py) and the on-disk cache key (numba_cache.py).

Arrays in, arrays out: no config object, no file, no store. May import: abm.kernels only, and the strategy
hook interface (abm.strategies.interface: the hooks' signatures and shared constants). Imported by
abm.strategies, abm.world, abm.engine and above (tests/test_layers.py checks the direction).
"""
