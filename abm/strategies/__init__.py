"""Decision strategies: the rules a robot uses at its observation cycle to turn samples and messages
into a decision (STRATEGIES.md). One module per strategy declares a `STRATEGY` (abm.strategies.base):
its parameters, state, hooks (abm.strategies.interface) and plain-Python reference. This registry holds
the built-in ones and every plug-in installed in the environment: a distribution that names a module
in the entry-point group `abm.strategies` (`name = "package.module"`, the module defining `STRATEGY`).

Plug-ins are found on first use. One that fails to import, declares an invalid strategy or clashes with
a registered name is left out with one line on stderr naming it and its package; the others still load.
A strategy reads its parameters from the controller config (abm.strategies.base); choosing it
(`strategy=<name>`: conf/strategy/<name>.yaml, or the config node registered for a plug-in) sets
`controller.strategy` and its defaults. Writing one: docs/strategies.md.

Layer 2: may import abm.kernels, abm.strategies and the base modules (abm.config, abm.errors); imported by the
kernels only through abm.strategies.interface (tests/test_layers.py).
"""

from __future__ import annotations

import importlib
import sys

from abm.strategies.base import Param, Strategy

ENTRY_POINT_GROUP = "abm.strategies"
BUILT_IN = ("chiu2023", "individual", "ebert2020", "dmvd", "dmmd", "dc")

REGISTRY: dict[str, Strategy] = {}
PROBLEMS: list[str] = []  # one line per plug-in left out
_discovered = False


def register(strategy: Strategy) -> Strategy:
    """Add a strategy (its declaration was validated when it was made). A name already taken by another
    strategy is a ValueError."""
    if not isinstance(strategy, Strategy):
        raise ValueError(f"{strategy!r} is not an abm.strategies.Strategy")
    old = REGISTRY.get(strategy.name)
    if old is not None and old is not strategy:
        raise ValueError(f"strategy {strategy.name!r} is registered twice ({old.source} and {strategy.source})")
    REGISTRY[strategy.name] = strategy
    return strategy


def _load_built_ins() -> None:
    import dataclasses

    for name in BUILT_IN:
        module = importlib.import_module(f"abm.strategies.{name}")
        register(dataclasses.replace(module.STRATEGY, module=module.__name__))


def load_plugin(name: str, module_name: str, dist: str) -> Strategy:
    """Import a plug-in's module and register its STRATEGY under `name` (ValueError/ImportError else)."""
    import dataclasses

    module = importlib.import_module(module_name)
    strategy = getattr(module, "STRATEGY", None)
    if not isinstance(strategy, Strategy):
        raise ValueError(f"module {module_name} defines no STRATEGY = abm.strategies.Strategy(...)")
    if strategy.name != name:
        raise ValueError(f"its entry point is named {name!r} but its STRATEGY is {strategy.name!r}")
    if name in REGISTRY:
        raise ValueError(f"the name {name!r} is taken ({REGISTRY[name].source})")
    return register(dataclasses.replace(strategy, source=f"package {dist}", module=module_name))


def discover() -> None:
    """Register the built-ins and the installed plug-ins (once per process)."""
    global _discovered
    if _discovered:
        return
    _discovered = True
    if not REGISTRY:
        _load_built_ins()
    from importlib.metadata import entry_points

    for ep in entry_points(group=ENTRY_POINT_GROUP):
        dist = ep.dist.name if ep.dist is not None else "?"
        if ep.name in REGISTRY and REGISTRY[ep.name].module == ep.value:
            continue
        try:
            load_plugin(ep.name, ep.value, dist)
        except Exception as exc:  # a broken plug-in must not break the others
            line = f"abm: strategy plug-in {ep.name!r} (package {dist}) left out: {type(exc).__name__}: {exc}"
            line = " ".join(line.split())
            PROBLEMS.append(line)
            print(line, file=sys.stderr)


def names() -> list[str]:
    discover()
    return sorted(REGISTRY)


def get(name: str) -> Strategy:
    from abm.errors import ConfigError

    discover()
    if name not in REGISTRY:
        raise ConfigError("controller.strategy", name, f"must be one of {names()}")
    return REGISTRY[name]


_load_built_ins()

__all__ = ["Param", "Strategy", "REGISTRY", "register", "names", "get", "discover", "ENTRY_POINT_GROUP"]
