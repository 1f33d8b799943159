"""Every `abm ...` command in the README and in docs/*.md still composes (issue 28: "every command in them
still works as written").

The commands are the lines of fenced code blocks (``` or ~~~) that start with `abm`, a line ending in a
backslash joined with the next. A line is split with `shlex.split(..., comments=True)` (so a trailing
`# ...` is dropped) and cut at the first `|`, `&&`, `||` or `;`. Lines with a shell variable (`$`) or a
placeholder (`<...>`) are skipped: they are not runnable as written.

Each command is checked the way `abm.cli.main` checks it before running anything, without running it:
- `abm strategies` (not a Hydra verb): the verb is known and its module imports;
- `abm store <action> ...`: the action is one of `cli.STORE_ACTIONS`, rewritten to `action=<action>`;
- every other word must be a verb of `cli.VERBS`; `cli.check_group_choices` must accept the presets,
  and `cli.compose(verb, args)` must give `err is None` and a config.
- Sweeps (`-m`): `cli.compose` hands those to Hydra (it returns (None, None)), so here the sweep is expanded
  with Hydra's basic sweeper (as `cli.check_sweep` does) and every job composed with `cli.compose`.
- `hydra...` overrides (`hydra/launcher=joblib`, `hydra.launcher.n_jobs=2`), which `cli.compose` drops,
  are composed too, with the hydra node (so a launcher that is not installed, or a key it lacks, fails).

Nothing is simulated and nothing is written: no numba compile (the suite's warm-up fixture is replaced
here), a few seconds in all.
"""

from __future__ import annotations

import importlib
import re
import shlex
from pathlib import Path

import pytest

from abm import cli

ROOT = Path(__file__).resolve().parent.parent
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
FENCE = re.compile(r"^\s*(```|~~~)")
PLACEHOLDER = re.compile(r"<[^<>\s]*>|\$")
SHELL_ENDS = ("|", "&&", "||", ";")


@pytest.fixture(scope="session", autouse=True)
def _numba_cache_warm():
    """The suite's fixture compiles the kernels; composing configs needs none."""
    yield


def fenced_lines(path: Path):
    """(line number, text) of every line inside a fenced code block, continuation lines joined."""
    inside, pending, start = False, "", 0
    for lineno, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        if FENCE.match(line):
            inside = not inside
            continue
        if not inside:
            continue
        if not pending:
            start = lineno
        if line.rstrip().endswith("\\"):
            pending += line.rstrip()[:-1] + " "
            continue
        yield start, pending + line
        pending = ""


def documented_commands():
    """(where, line, skipped) for every `abm` line of a fenced block; skipped: a variable or placeholder."""
    found = []
    for path in PAGES:
        for lineno, line in fenced_lines(path):
            text = line.strip()
            if not re.match(r"abm(\s|$)", text):
                continue
            skipped = bool(PLACEHOLDER.search(text.split("#", 1)[0]))
            found.append((f"{path.relative_to(ROOT)}:{lineno}", text, skipped))
    return found


COMMANDS = documented_commands()
CHECKED = [(where, text) for where, text, skipped in COMMANDS if not skipped]


def words_of(text: str) -> list[str]:
    words = shlex.split(text, comments=True)
    for k, word in enumerate(words):
        if word in SHELL_ENDS:
            return words[:k]
    return words


def sweep_jobs(args: list[str]) -> list[list[str]]:
    """A multirun's jobs, as Hydra's basic sweeper expands them (its cartesian product)."""
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
    from hydra.core.override_parser.overrides_parser import OverridesParser

    overrides = [a for a in args if not a.startswith("-") and not a.lstrip("+~").startswith("hydra")]
    parsed = OverridesParser.create().parse_overrides(overrides)
    return [list(job) for batch in BasicSweeper.split_arguments(parsed, None) for job in batch]


def compose_with_hydra(verb: str, job: list[str], hydra_args: list[str]) -> None:
    """A job's overrides together with its `hydra...` ones, composed with the hydra node."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir

    with initialize_config_dir(config_dir=str(cli.conf_dir()), version_base=None):
        hydra_compose(config_name=cli.CONFIG_NAMES.get(verb, verb), overrides=[*job, *hydra_args],
                      return_hydra_config=True)


def check_command(text: str) -> None:
    words = words_of(text)
    assert words and words[0] == "abm", text
    assert len(words) >= 2, f"no verb: {text}"
    verb, args = words[1], words[2:]
    if verb == "strategies":
        assert not args, f"abm strategies takes no overrides: {text}"
        importlib.import_module("abm.commands.strategies")
        return
    assert verb in cli.VERBS, f"verb {verb!r} is unknown: one of {[*cli.VERBS, 'strategies']}"
    if verb == "store":
        assert args and args[0] in cli.STORE_ACTIONS, f"store action unknown: {text}"
        args = [f"action={args[0]}", *args[1:]]
    err = cli.check_group_choices(args)
    assert err is None, err
    importlib.import_module(cli.VERBS[verb])  # registers the verb's schemas, as cli.main does
    flags = [a for a in args if a.startswith("-")]
    assert set(flags) <= {"-m", "--multirun"}, f"flags other than -m: {flags}"
    hydra_args = [a for a in args if a.lstrip("+~").startswith("hydra")]
    if flags:
        assert cli.compose(verb, args) == (None, None)
        jobs = sweep_jobs(args)
        assert len(jobs) >= 1
    else:
        jobs = [[a for a in args if a not in hydra_args]]
    for job in jobs:
        cfg, err = cli.compose(verb, job)
        assert err is None, f"{err} (job: {' '.join(job)})"
        assert cfg is not None
        if hydra_args:
            compose_with_hydra(verb, job, hydra_args)


def test_commands_found():
    """The extraction finds the documented commands (a broken extractor must not pass by finding none)."""
    verbs = {words_of(text)[1] for _, text in CHECKED}
    assert len(CHECKED) >= 60, len(CHECKED)
    assert verbs >= {*cli.VERBS, "strategies"}, verbs
    assert any("-m" in words_of(text) for _, text in CHECKED)


_RESULTS: dict[tuple[str, ...], Exception | None] = {}


@pytest.mark.parametrize("where,text", CHECKED, ids=[where for where, _ in CHECKED])
def test_documented_command_composes(where, text):
    key = tuple(words_of(text))  # a command documented twice (README tour and its page) is composed once
    if key not in _RESULTS:
        try:
            check_command(text)
            _RESULTS[key] = None
        except Exception as exc:  # noqa: BLE001 - re-raised for every place the command is documented
            _RESULTS[key] = exc
    if _RESULTS[key] is not None:
        raise _RESULTS[key]


@pytest.mark.parametrize("text", [
    "abm run controler=empirical",  # a renamed or misspelt key
    "abm run controller=nosuchpreset",
    "abm run -m arena.fill_ratio=0.48,0.52 arena.fil_ratio=0.5",
    "abm store nosuchaction",
    "abm nosuchverb",
    "abm run -m controller=empirical hydra/launcher=nosuchlauncher",
])
def test_a_broken_command_fails(text):
    """The check is not vacuous: commands that would not compose fail it."""
    with pytest.raises(Exception):
        check_command(text)


def test_setup_section_has_two_commands():
    """The README's set-up section keeps exactly the two fresh-machine commands, both Makefile targets."""
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    section = readme.split("## Set up on a fresh machine", 1)[1].split("\n## ", 1)[0]
    block = section.split("```", 2)[1]
    commands = [ln.split("#", 1)[0].strip() for ln in block.splitlines()[1:] if ln.strip()]
    assert commands == ["make run", "make test"], commands
    makefile = (ROOT / "Makefile").read_text(encoding="utf-8")
    assert re.search(r"^run:", makefile, re.M) and re.search(r"^test:", makefile, re.M)


def anchors(path: Path) -> set[str]:
    """The heading anchors GitHub gives a page: lower case, punctuation dropped, spaces to hyphens."""
    text = path.read_text(encoding="utf-8")
    text = re.sub(r"^```.*?^```", "", text, flags=re.S | re.M)  # no headings inside code blocks
    heads = re.findall(r"^#{1,6} (.+)$", text, flags=re.M)
    return {re.sub(r"[^\w\- ]", "", h.strip().lower()).replace(" ", "-") for h in heads}


def test_relative_links_exist():
    """Links between the README and docs pages point at files, and headings, that exist (a moved page or a
    renamed heading breaks them)."""
    missing = []
    for path in PAGES:
        for target in re.findall(r"\]\(([^)\s]+)\)", path.read_text(encoding="utf-8")):
            if re.match(r"[a-z]+:", target):
                continue
            file, _, anchor = target.partition("#")
            dest = (path.parent / file) if file else path
            if not dest.exists():
                missing.append(f"{path.relative_to(ROOT)} -> {target}")
            elif anchor and dest.suffix == ".md" and anchor not in anchors(dest):
                missing.append(f"{path.relative_to(ROOT)} -> {target} (no such heading)")
    assert not missing, missing
