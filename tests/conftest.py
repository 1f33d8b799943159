"""Shared fixtures: small configs and the plain-Python reference on the import path."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import pytest

from abm.cli import single_threaded_blas

# as the console script has it, for the test processes and every process they start: no OpenBLAS thread pool
# polling beside the tests (abm.cli imports no numpy: it is not loaded yet here)
single_threaded_blas()

sys.path.insert(0, str(Path(__file__).resolve().parent))

from abm.config import ControllerConfig, RunConfig  # noqa: E402

EMPIRICAL = ControllerConfig()
OPT_U_MINUS = ControllerConfig(name="optimized_u_minus", tau=56, s=178, d_mm=29.0, h=17)
OPT_U_PLUS = ControllerConfig(name="optimized_u_plus", tau=57, s=912, d_mm=51.0, h=10, feedback=True)


def make_cfg(duration_s: float = 60.0, **groups) -> RunConfig:
    cfg = RunConfig()
    cfg.sim.duration_s = duration_s
    cfg.progress = False
    for group, changes in groups.items():
        setattr(cfg, group, dataclasses.replace(getattr(cfg, group), **changes))
    return cfg


@pytest.fixture
def cfg():
    return make_cfg()


WARM_KERNELS = {"events": "events.simulate_run_async", "stepped": "stepped.simulate_run"}


def warm(kernel: str) -> None:
    """Compile (or load) `kernel` for the paper's rule and an opinion rule (a timed, hearing one)."""
    import dataclasses as dc

    from abm.engine import simulate
    from abm.world.scenario import Scenario

    sc = Scenario.from_config(make_cfg(duration_s=2.0))
    for ctrl in (EMPIRICAL, dc.replace(EMPIRICAL, strategy="dmvd")):
        simulate(sc, ctrl, [0], kernel=kernel)


def pytest_configure(config):
    """Before any test (and, under pytest-xdist, in the controller before the workers start): a cold numba
    cache is filled by one process per kernel side by side, so the two kernels compile in parallel once
    instead of once per worker; every test process then loads them from the on-disk cache."""
    if hasattr(config, "workerinput"):
        return
    import os
    import subprocess

    from abm.kernels import numba_cache

    cold = [k for k, name in WARM_KERNELS.items() if numba_cache.is_cold(name)]
    here = str(Path(__file__).resolve().parent)
    procs = [subprocess.Popen([sys.executable, "-c", f"import sys; sys.path.insert(0, {here!r}); "
                               f"import conftest; conftest.warm({k!r})"], env=dict(os.environ))
             for k in cold]
    for p in procs:
        if p.wait() != 0:
            raise pytest.UsageError(f"compiling the kernels for the tests failed (exit {p.returncode})")


@pytest.fixture(scope="session", autouse=True)
def _numba_cache_warm():
    """Load both kernels in this process before any test (from the cache `pytest_configure` filled): a
    test's own subprocess then never pays a compile inside its timeout."""
    for kernel in WARM_KERNELS:
        warm(kernel)
    yield


def abm_here(capsys, *args) -> tuple[int, str, str]:
    """`abm ARGS` in this process (no interpreter start-up, ~2 s of CPU each): (exit status, stdout, stderr).
    For what a command prints and writes, a bad input's one line and exit status 2 above all; what only a
    process shows (the console script's own exit path, signals, locks, pools) keeps its subprocess.
    capsys: pytest's, or None where there is none (a module's fixture): the output is captured here then."""
    import contextlib
    import io

    from abm import cli

    code = 0
    out, err = io.StringIO(), io.StringIO()
    with contextlib.ExitStack() as stack:
        if capsys is None:
            stack.enter_context(contextlib.redirect_stdout(out))
            stack.enter_context(contextlib.redirect_stderr(err))
        try:
            cli.main(["abm", *args])
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else 1
    if capsys is None:
        return code, out.getvalue(), err.getvalue()
    return code, *capsys.readouterr()


def optimize_here(capsys, *args) -> tuple[int, str, str]:
    """`abm optimize ARGS` in this process: (exit status, stdout, stderr)."""
    return abm_here(capsys, "optimize", *args)


def error_lines(err: str) -> list[str]:
    """The lines of a command's stderr that are not blank."""
    return [ln for ln in err.splitlines() if ln.strip()]


def one_line(err: str) -> str:
    """A command's stderr that must be one line (blank lines aside): that line."""
    lines = error_lines(err)
    assert len(lines) == 1, err
    return lines[0]


def evaluate_small(root, kind: str, workers: int):
    """`abm evaluate` of 2 fill ratios x 3 seeds x 30 s into `root` (campaign c) on executor `kind`."""
    from abm.commands import evaluate as ev
    from abm.config import SimConfig, StoreConfig
    from abm.executors import ExecutorConfig

    cfg = ev.EvaluateConfig(n_seeds=3, campaign="c", report=False, progress=False, store=StoreConfig(root=str(root)),
                            sim=SimConfig(duration_s=30.0, batch_size=4),
                            executor=ExecutorConfig(kind=kind, workers=workers))
    cfg.grid.fill_ratios = [0.48, 0.52]
    ev.evaluate(cfg)
    return root


def execute_notebook(path, monkeypatch, **env) -> tuple[object, list[dict]]:
    """Run a notebook of notebooks/ top to bottom with `env` (ABM_STORE=..., ABM_CAMPAIGN=...) set: (the executed
    notebook, every output of its code cells)."""
    import nbformat
    from nbclient import NotebookClient

    for key, value in env.items():
        monkeypatch.setenv(key, str(value))
    nb = nbformat.read(path, as_version=4)
    NotebookClient(nb, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(Path(path).parent)}}).execute()
    return nb, [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
