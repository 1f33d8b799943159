"""`abm strategies`: every decision strategy abm can run — the built-in ones and the installed plug-ins
(entry-point group `abm.strategies`) — with where it comes from, its summary, its parameters (bounds,
default, searchable by PSO) and whether it is timed. `--json` prints the same as one JSON document.
Plug-ins left out (a broken import or declaration, a clash of names) are listed last, one line each."""

from __future__ import annotations

import json
import sys


def describe() -> list[dict]:
    from abm import strategies
    from abm.strategies.base import controller_fields

    fields = controller_fields()
    out = []
    for name in strategies.names():
        s = strategies.get(name)
        out.append({
            "name": name, "source": s.source, "module": s.module, "summary": s.summary, "timed": s.timed,
            "messages": s.messages, "final_decisions": s.final_decisions, "uses_radio": s.uses_radio,
            "state_slots": {"int": list(s.int_slots), "float": list(s.float_slots)},
            "params": [{"name": p.name, "key": f"controller.{p.name}" if p.name in fields else
                        f"controller.params.{p.name}", "kind": p.kind.__name__, "lo": p.lo, "hi": p.hi,
                        "default": p.default, "searchable": p.searchable,
                        "pso_bounds": list(p.pso_bounds) if p.searchable else None, "doc": p.doc}
                       for p in s.params],
            "fixed": s.fixed,
        })
    return out


def format_table(rows: list[dict]) -> str:
    lines = []
    for r in rows:
        kind = "timed" if r["timed"] else "per observation"
        lines.append(f"{r['name']}  [{r['source']}; {kind}; messages: {r['messages']}]")
        lines.append(f"    {r['summary']}")
        for p in r["params"]:
            search = f"  PSO [{p['pso_bounds'][0]:g}, {p['pso_bounds'][1]:g}]" if p["searchable"] else ""
            lines.append(f"    {p['key']:<40} {p['kind']:<5} [{p['lo']:g}, {p['hi']:g}]  default {p['default']!r}"
                         f"{search}")
        if r["fixed"]:
            lines.append("    fixed: " + ", ".join(f"controller.{k}={v!r}" for k, v in r["fixed"].items()))
    return "\n".join(lines)


def main(args: list[str]) -> int:
    from abm import strategies

    bad = [a for a in args if a not in ("--json",)]
    if bad:
        print(f"abm strategies: error: argument {bad[0]!r} is unknown: the only option is --json", file=sys.stderr)
        return 2
    rows = describe()
    if "--json" in args:
        print(json.dumps({"strategies": rows, "left_out": strategies.PROBLEMS}, indent=1, default=str))
    else:
        print(format_table(rows))
        for line in strategies.PROBLEMS:
            print(line)
    return 0
