"""numba's on-disk cache, keyed by the kernel sources.

numba invalidates a cached function only when its own file changes, not when an njit function it
calls from another module does, so an edited `controller.py` could silently run with a stale,
inlined copy inside the cached kernel. Pointing NUMBA_CACHE_DIR at a folder named by the hash of
every kernel source file makes any edit start a fresh cache. Imported by `abm/__init__.py` before
numba; a NUMBA_CACHE_DIR set by the user wins.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

# The strategies' interface (hook signatures and shared helpers) and the opinion rules' shared machinery key the
# cache too; a strategy module's own hooks do not: numba recompiles a module's functions when that file changes,
# and the kernels take the hooks as first-class functions (a new or edited rule recompiles no kernel).
KERNEL_MODULES = ("kernels/layout.py", "kernels/rng.py", "kernels/betainc.py", "kernels/sensing.py",
                  "kernels/controller.py", "strategies/interface.py", "strategies/opinion.py", "kernels/fsm.py",
                  "kernels/motion.py", "kernels/skip.py", "kernels/cells.py", "kernels/schedule.py", "kernels/radio.py",
                  "kernels/stepped.py", "kernels/events.py", "studies/series_curves.py")


def source_hash(package_dir: Path) -> str:
    h = hashlib.sha256()
    for name in KERNEL_MODULES:
        path = package_dir / name
        if path.exists():
            h.update(name.encode())
            h.update(path.read_bytes())
    return h.hexdigest()[:16]


def configure() -> str:
    if "NUMBA_CACHE_DIR" not in os.environ:
        pkg = Path(__file__).resolve().parent.parent  # the abm package
        os.environ["NUMBA_CACHE_DIR"] = str(pkg / "__pycache__" / f"numba-{source_hash(pkg)}")
    return os.environ["NUMBA_CACHE_DIR"]


# The first command on a machine (or after an edit of a kernel source) compiles the kernels; it says so.
DEFAULT_KERNEL = "events.simulate_batch"  # what a default `abm run` compiles (the event kernel only)
COLD_COMPILE_S = 70  # measured 2026-12-18 on a 2-core machine: 71.6 s for a first `abm run` (the notice's estimate)


def is_cold(name: str = DEFAULT_KERNEL, cache_dir: str | None = None) -> bool:
    """Whether the on-disk cache (default: this process's) has no compiled `name` (module.function)."""
    return not any(Path(cache_dir or configure()).glob(f"*/{name}-*.nbi"))


def say_while_compiling(say, name: str = DEFAULT_KERNEL, every_s: float = 15.0, cache_dir: str | None = None) -> bool:
    """On a cold cache: one line now, then one every `every_s` seconds until the kernel is compiled and cached
    (a daemon thread watching the cache), then one with the time it took. Returns whether the cache was cold."""
    import threading
    import time

    if not is_cold(name, cache_dir):
        return False
    t0 = time.monotonic()
    say(f"abm: compiling the simulation kernels for this machine, once (later commands load them): "
        f"about {COLD_COMPILE_S} s")

    def watch():
        next_say = every_s
        while is_cold(name, cache_dir):
            time.sleep(0.5)
            if time.monotonic() - t0 >= next_say:
                say(f"abm: compiling ... {time.monotonic() - t0:.0f} s")
                next_say += every_s
        say(f"abm: kernels compiled in {time.monotonic() - t0:.0f} s")

    threading.Thread(target=watch, name="abm-compile-notice", daemon=True).start()
    return True
