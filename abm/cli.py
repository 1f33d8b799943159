"""The `abm` console script: `abm <verb> [hydra overrides]`, each verb a Hydra app.

Config-group choices (e.g. `controller=foo`) are checked here first so an unknown preset gets a
one-line error instead of Hydra's multi-line report.
"""

from __future__ import annotations

import atexit
import gc
import importlib
import os
import sys
import threading
from pathlib import Path

VERBS = {
    "run": "abm.commands.run",
    "bench": "abm.commands.bench",
    "evaluate": "abm.commands.evaluate",
    "optimize": "abm.commands.optimize",
    "replay": "abm.commands.replay",
    "store": "abm.commands.store",
}
CONFIG_NAMES = {"store": "store_admin"}  # a verb whose config is not conf/<verb>.yaml
STORE_ACTIONS = ("info", "verify", "repair", "compact")

USAGE = ("usage: abm {" + ",".join(VERBS) + "} [key=value ...] [-m for a multirun sweep]\n"
         "       abm store {" + ",".join(STORE_ACTIONS) + "} [store.root=...] [campaign=...]\n"
         "       abm strategies   (every decision strategy: where it comes from, its parameters)")


def conf_dir() -> Path:
    return Path(__file__).resolve().parent.parent / "conf"


def group_options(group: str) -> list[str]:
    folder = conf_dir() / group
    options = {p.stem for p in folder.glob("*.yaml")}
    if group == "strategy":  # installed plug-ins have a preset too (abm.hydra_conf.plugin_presets)
        from abm import strategies

        options |= set(strategies.names())
    return sorted(options)


def check_group_choices(args: list[str]) -> str | None:
    """Return a one-line error for an unknown preset of a known config group, else None."""
    for arg in args:
        if arg.startswith("-") or "=" not in arg:
            continue
        key, value = arg.split("=", 1)
        key = key.lstrip("+~")
        if "/" in key or "." in key or key.startswith("hydra"):
            continue
        if not (conf_dir() / key).is_dir():
            continue
        options = group_options(key)
        for choice in value.split(","):
            if choice and choice not in options:
                return f"{key}={choice!r} is not a preset: one of {options}"
    return None


# Verbs whose Hydra job does nothing but configure logging and call the task (conf/<verb>.yaml: run dir
# ".", no output subdir, no chdir, and the task reads no HydraConfig): a plain single run of one of them is
# composed once, here, and its task called directly, instead of Hydra composing the same config twice
# more (0.25-0.35 s of every command, measured 2026-12-16). Sweeps (-m), flags and hydra.* overrides go
# through Hydra.
DIRECT_VERBS = ("run", "evaluate", "bench", "replay", "store")


def compose(verb: str, args: list[str], with_hydra: bool = False):
    """(config, None) for a single run's overrides, (None, one-line error) if they do not compose, (None, None)
    for a multirun or a command line with flags (Hydra composes those itself). with_hydra: keep the `hydra`
    node (its job_logging)."""
    if any(a in ("-m", "--multirun") or a.startswith("-") for a in args):
        return None, None
    overrides = [a for a in args if not a.lstrip("+~").startswith("hydra")]
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from omegaconf import OmegaConf

    try:
        with initialize_config_dir(config_dir=str(conf_dir()), version_base=None):
            cfg = hydra_compose(config_name=CONFIG_NAMES.get(verb, verb), overrides=overrides,
                                return_hydra_config=with_hydra)
            OmegaConf.to_object(task_config(cfg) if with_hydra else cfg)
    except Exception as exc:  # Hydra/OmegaConf report several lines; keep the first, which names the key
        text = str(exc) if exc.__cause__ is None else f"{exc}\n{exc.__cause__}"
        lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
        keep = [ln for ln in lines if not ln.startswith(("object_type", "reference_type", "Set the environment"))]
        return None, "; ".join(keep[:3]) or type(exc).__name__
    return cfg, None


def check_sweep(verb: str, module, args: list[str]) -> str | None:
    """A multirun's jobs (the basic sweeper's cartesian product of the overrides) each composed and checked
    by the verb's `check_job` before Hydra starts the first: a one-line error naming the job, else None.
    Left to Hydra: verbs without `check_job`, another sweeper, sweeps it alone can expand (ranges, choices
    of a config group Hydra must resolve) or that do not compose."""
    check = getattr(module, "check_job", None)
    if check is None or not any(a in ("-m", "--multirun") for a in args):
        return None
    if any(a.lstrip("+~").startswith("hydra/sweeper") for a in args):
        return None
    overrides = [a for a in args if not a.startswith("-") and not a.lstrip("+~").startswith("hydra")]
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
    from omegaconf import OmegaConf

    from abm.errors import ConfigError
    from abm.store import StoreError

    try:
        jobs = BasicSweeper.split_arguments(OverridesParser.create().parse_overrides(overrides), None)[0]
    except Exception:  # Hydra reports it
        return None
    with initialize_config_dir(config_dir=str(conf_dir()), version_base=None):
        for k, job in enumerate(jobs):
            try:
                cfg = OmegaConf.to_object(hydra_compose(config_name=CONFIG_NAMES.get(verb, verb), overrides=job))
            except Exception:  # Hydra reports it
                return None
            try:
                check(cfg)
            except (ConfigError, StoreError) as exc:
                return f"{exc} (sweep job {k} of {len(jobs)}: {' '.join(job)}; no job was run)"
    return None


def task_config(cfg):
    """A copy of a composed config without its `hydra` node, as Hydra hands it to the task."""
    from omegaconf import open_dict, read_write

    task = cfg.copy()
    with read_write(task), open_dict(task):
        del task["hydra"]
    return task


def run_direct(module, cfg) -> None:
    """What Hydra's run of a DIRECT_VERBS task does that shows: the job's logging config, then the task on
    the config without its `hydra` node."""
    import logging.config

    from omegaconf import OmegaConf

    logging.config.dictConfig(OmegaConf.to_container(cfg.hydra.job_logging, resolve=True))
    module.main.__wrapped__(task_config(cfg))


def main(argv: list[str] | None = None, freeze_gc: bool = False) -> None:
    """The `abm` command line. freeze_gc (the console script): once the verb's modules are imported and its
    config composed, every object so far leaves the garbage collector's view (gc.freeze): numba's, scipy's
    and matplotlib's modules are hundreds of thousands of objects that each full collection would walk
    again (`abm evaluate` of the paper grid: five full collections, 0.27-0.30 s of CPU, 0.14-0.17 s frozen);
    then the collector, which the console script turns off before the imports, is on again. (Its collections
    during the imports and the compose took 0.09 s of a 1.5 s `abm run`, 2026-12-24; the ~12,000 objects of
    cyclic garbage they leave, about 1.5 MiB, stay frozen with the rest.)"""
    argv = list(sys.argv if argv is None else argv)
    if len(argv) >= 2 and argv[1] == "strategies":
        from abm.commands import strategies as strategies_verb

        sys.exit(strategies_verb.main(argv[2:]))
    if len(argv) < 2 or argv[1] not in VERBS:
        got = argv[1] if len(argv) > 1 else ""
        if got in ("-h", "--help"):
            print(USAGE)
            return
        print(f"abm: verb {got!r} is unknown: one of {[*VERBS, 'strategies']}\n{USAGE}", file=sys.stderr)
        sys.exit(2)
    verb = argv[1]
    if verb == "store":  # `abm store <action> ...` -> action=<action>
        action = argv[2] if len(argv) > 2 else ""
        if action not in STORE_ACTIONS:
            print(f"abm store: action {action!r} is unknown: one of {list(STORE_ACTIONS)}\n{USAGE}", file=sys.stderr)
            sys.exit(2)
        argv = [argv[0], verb, f"action={action}", *argv[3:]]
    err = check_group_choices(argv[2:])
    if err:
        print(f"abm {verb}: error: {err}", file=sys.stderr)
        sys.exit(2)
    if verb in ("run", "evaluate", "optimize", "replay", "bench"):  # (before the imports: rules compile on import)
        from abm.kernels import numba_cache

        numba_cache.say_while_compiling(lambda line: print(line, file=sys.stderr, flush=True))
    module = importlib.import_module(VERBS[verb])  # registers its schemas
    args = argv[2:]
    direct = verb in DIRECT_VERBS and not any(a.lstrip("+~").startswith("hydra") for a in args)
    cfg, err = compose(verb, args, with_hydra=direct)
    if err:
        print(f"abm {verb}: error: {err}", file=sys.stderr)
        sys.exit(2)
    if freeze_gc:
        gc.freeze()
        gc.enable()  # (the console script starts with the collector off; a sweep's checks compose every job)
    err = None if cfg is not None else check_sweep(verb, module, args)
    if err:
        print(f"abm {verb}: error: {err}", file=sys.stderr)
        sys.exit(2)
    if direct and cfg is not None:
        run_direct(module, cfg)
        return
    sys.argv = [f"abm {verb}"] + args
    module.main()


# OpenBLAS, which numpy and scipy each load a copy of, starts a thread per further core when it loads, and those
# threads poll for work before they sleep: 0.2 s of CPU in every process that imports scipy.linalg on the 2-core
# test machine (numba imports it to check for BLAS), taken from whatever else runs, Dask workers and test
# processes beside it. abm calls no BLAS routine (its arrays are elementwise and its kernels numba's own).
BLAS_THREADS = "OPENBLAS_NUM_THREADS"


def single_threaded_blas() -> None:
    """OpenBLAS without its thread pool in this process and the processes it starts, unless the user set
    OPENBLAS_NUM_THREADS. Effective only before numpy is first imported (the console script's first step)."""
    os.environ.setdefault(BLAS_THREADS, "1")


def console() -> None:
    """The `abm` console script: `main()`, then the process ends without tearing the interpreter down.

    After a verb returns, Python's own shutdown joins the threads still running, runs the atexit
    handlers (logging, rerun's recording flush, Dask) and then frees every module and object one by
    one; with numba's kernels, matplotlib and scipy loaded that last part alone takes 0.35-0.5 s of
    every command (measured 2026-12-16: `abm evaluate` of the paper grid 31.1 s -> 30.6 s). Here the
    first two run as they would, stdout and stderr are flushed, and the process exits with status 0.
    An error still leaves through the normal path (its exit status and traceback unchanged), except a
    reader of stdout that went away (`abm run ... | head -1`): one line on stderr and exit status 141, as a
    SIGPIPE would give, instead of a traceback (what was handed to the store's writer is written whole)."""
    single_threaded_blas()
    gc.disable()  # until main() freezes the objects of the imports (freeze_gc)
    try:
        main(freeze_gc=True)
        sys.stdout.flush()
    except BrokenPipeError:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # nothing more reaches the pipe
        print("abm: stdout was closed by its reader (broken pipe): stopped", file=sys.stderr, flush=True)
        sys.exit(141)
    threading._shutdown()  # what interpreter shutdown does first: non-daemon threads finish
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(0)


if __name__ == "__main__":
    console()
