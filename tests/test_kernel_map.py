"""The event loop's map (issue 28: `simulate_run_async` stays written out for speed, its docstring says which
lines do what) names the lines it describes: each entry's line holds what the entry says, so an edit that
moves the code without updating the map fails here."""

from __future__ import annotations

import inspect
import re

from abm.kernels import events

# a word of each entry, in map order, and what its line must contain
EXPECT = [("constants", "dims[D_N]"), ("per-robot state", "x0.copy()"), ("strategy", "the strategy"),
          ("clocks", "clocks"), ("series samples", "series samples"), ("large swarms", "large swarms"),
          ("scheduler loop", "while True"), ("sends of steps", "sends of steps"), ("how far", "limit0"),
          ("matter", "may matter"), ("run, until", "run robot j"), ("timed event", "strat_next[j]"),
          ("observation cycle", "observation cycle"), ("closed-form", "trivial stretches"),
          ("stretch applied", "lim - t"), ("pressed together", "pressed against"), ("one step", "one step t"),
          ("FSM transition", "R_STEPPED"), ("its move", "move"), ("the end", "absorbed < n_steps")]


def test_the_event_loops_map_points_at_its_lines():
    doc = events.simulate_run_async.py_func.__doc__
    entries = re.findall(r"^\s+(\d+)\s{3,}(\S.*)$", doc, re.M)
    assert len(entries) == len(EXPECT)
    lines = inspect.getsource(events).splitlines()
    _, first = inspect.getsourcelines(events.simulate_run_async.py_func)
    previous = first
    for (number, text), (word, code) in zip(entries, EXPECT):
        n = int(number)
        assert word in text, (number, text)
        assert code in lines[n - 1], f"map line {n} ({text!r}) points at {lines[n - 1].strip()!r}"
        assert n > previous
        previous = n


STEPPED = [("constants", "dims[D_N]"), ("cell list", "cell list"), ("poses", "pose and motion"), ("FSM", "controller"),
           ("strategy", "the strategy"), ("stream keys", "stream keys"), ("event queue", "radio event queue"),
           ("clocks", "event mode"), ("step loop", "while True"), ("next step", "if events"), ("(1)", "(1) radio"),
           ("series sample", "series sample"), ("positions", "if not use_cells"), ("(2)", "(2) one FSM"),
           ("timed event", "strat_next[i]"), ("(3)", "(3) moves"), ("next event", "if events"),
           ("outputs", "write_outputs")]


def test_the_stepped_loops_map_points_at_its_lines():
    from abm.kernels import stepped

    doc = stepped.simulate_run.py_func.__doc__
    entries = re.findall(r"^\s+(\d+)\s{3,}(\S.*)$", doc, re.M)
    assert len(entries) == len(STEPPED)
    lines = inspect.getsource(stepped).splitlines()
    previous = 0
    for (number, text), (word, code) in zip(entries, STEPPED):
        n = int(number)
        assert word in text and code in lines[n - 1] and n > previous, (n, text, lines[n - 1].strip())
        previous = n
