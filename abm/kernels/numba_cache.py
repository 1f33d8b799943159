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
