"""The package's layers import downward only (README "Layout"; each package's __init__ says what it may
import): kernels <- strategies <- world <- store <- studies <- the edge (api, engine, commands, pso, bench,
cli, ...). Checked on every import statement of every module, those inside functions included."""

from __future__ import annotations

import ast
from pathlib import Path

PKG = Path(__file__).resolve().parent.parent / "abm"
BASE = {"abm", "abm.config", "abm.errors", "abm.versions"}  # importable from every layer
LAYERS = ("kernels", "strategies", "world", "store", "studies")
ALLOWED = {
    "kernels": {"kernels", "strategies.interface"},
    "strategies": {"kernels", "strategies"},
    "world": {"kernels", "strategies", "world"},
    "store": {"kernels", "strategies", "world", "store"},
    "studies": {"kernels", "strategies", "world", "store", "studies"},
}
MAX_TOP_LEVEL_MODULES = 15


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(PKG.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _imports(path: Path) -> set[str]:
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.split(".")[0] == "abm"}
        elif isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "abm" and not node.level:
            out.add(node.module)
            out |= {f"{node.module}.{a.name}" for a in node.names}  # `from abm import kernels` names a module
    return out


def _target(name: str) -> str | None:
    """The layer (or 'base', or None for the edge) of an imported dotted name."""
    parts = name.split(".")
    if name in BASE or len(parts) >= 2 and f"abm.{parts[1]}" in BASE:
        return "base"
    if len(parts) >= 2 and parts[1] in LAYERS:
        if parts[1] == "strategies" and len(parts) >= 3 and parts[2] == "interface":
            return "strategies.interface"
        return parts[1]
    return None  # an edge module


def test_layers_import_downward_only():
    bad = []
    for path in sorted(PKG.rglob("*.py")):
        mod = _module_name(path)
        parts = mod.split(".")
        layer = parts[1] if len(parts) > 1 and parts[1] in LAYERS else None
        if layer is None:
            continue  # the edge may import anything
        for name in sorted(_imports(path)):
            t = _target(name)
            if t == "base":
                continue
            allowed = ALLOWED[layer] | ({"strategies.interface"} if "strategies" in ALLOWED[layer] else set())
            if t is None or t not in allowed:
                bad.append(f"{mod} imports {name} ({t or 'the edge'})")
    assert bad == [], "\n".join(bad)


def test_the_top_level_holds_few_modules():
    top = sorted(p.stem for p in PKG.glob("*.py"))
    assert len(top) <= MAX_TOP_LEVEL_MODULES, top
    for pkg in ("kernels", "world", "store", "studies", "bench", "strategies", "pso", "commands"):
        doc = ast.get_docstring(ast.parse((PKG / pkg / "__init__.py").read_text()))
        assert doc and ("import" in doc or pkg in ("pso", "commands", "strategies")), pkg
