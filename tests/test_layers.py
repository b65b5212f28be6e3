"""The import graph keeps its shape: wings import only downwards, one module per I/O library,
no circles, no module much over 600 lines (issue 17).

Imports are read from the source (``ast``), including those inside functions.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

WINGS = ["errors", "mission", "swarm", "autopilot", "protocol", "runtime", "export", "watch",
         "sim", "cli"]
"""``agent``'s wings, lowest first (agent/__init__.py)."""
MAY_IMPORT = {
    "errors": set(),
    "mission": {"errors"},
    "swarm": {"errors"},
    "autopilot": {"errors"},
    "protocol": {"errors", "mission", "swarm"},
    "runtime": {"errors", "mission", "swarm", "autopilot", "protocol"},
    "export": {"errors", "mission"},
    "watch": {"errors", "mission", "swarm", "protocol"},
    "sim": {"errors", "mission", "swarm", "autopilot", "protocol", "runtime", "export", "watch"},
    "cli": set(WINGS),
}
MAX_LINES = 600
WHOLE = {
    "agent.autopilot.vehicle": "the MAVSDK adapter is the one module that imports mavsdk (house "
    "rule): connect, streams, rates, watchdog, uploads and commands share one library's objects "
    "and error mapping; its pure parts are agent.autopilot.state and mission_items",
}
"""Modules longer than ``MAX_LINES`` on purpose, and why they are better whole."""


def _modules(package: str) -> dict[str, Path]:
    out = {}
    for path in sorted((ROOT / package).rglob("*.py")):
        parts = path.relative_to(ROOT).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = path
    return out


MODULES = {**_modules("agent"), **_modules("planners"), **_modules("sitl")}


def _imports(path: Path) -> Iterator[str]:
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.module
            yield from (f"{node.module}.{a.name}" for a in node.names)
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) \
                and node.func.attr == "import_module" and node.args \
                and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str):
            yield node.args[0].value


def _internal(path: Path) -> set[str]:
    return {name for name in _imports(path) if name in MODULES}


def _wing(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if parts[0] == "agent" and len(parts) > 1 and parts[1] in WINGS else None


def test_every_agent_module_is_in_a_wing() -> None:
    loose = [m for m in MODULES if m.startswith("agent.") and _wing(m) is None
             and m != "agent.__main__"]
    assert not loose


@pytest.mark.parametrize("module", sorted(m for m in MODULES if _wing(m)))
def test_wings_import_only_downwards(module: str) -> None:
    wing = _wing(module)
    assert wing is not None
    allowed = MAY_IMPORT[wing] | {wing}
    wrong = sorted(t for t in _internal(MODULES[module])
                   if _wing(t) is not None and _wing(t) not in allowed)
    assert not wrong, f"{module} ({wing}) imports {wrong}; allowed: {sorted(allowed)}"


def test_planners_and_sitl_never_import_the_agent() -> None:
    wrong = {m: sorted(t for t in _internal(p) if t.startswith("agent"))
             for m, p in MODULES.items() if not m.startswith("agent")}
    assert not {m: t for m, t in wrong.items() if t}
    wrong_planners = {m: sorted(t for t in _internal(p) if t.startswith("sitl"))
                      for m, p in MODULES.items() if m.startswith("planners")}
    assert not {m: t for m, t in wrong_planners.items() if t}


@pytest.mark.parametrize(("library", "owner"), [("zenoh", "agent.swarm.bus"),
                                                ("mavsdk", "agent.autopilot.vehicle")])
def test_one_module_imports_each_io_library(library: str, owner: str) -> None:
    users = sorted(m for m, p in MODULES.items()
                   if any(i == library or i.startswith(f"{library}.") for i in _imports(p)))
    assert users == [owner]


def test_no_import_circles() -> None:
    graph = {m: {t for t in _internal(p) if t in MODULES and t != m} for m, p in MODULES.items()}
    # a package's __init__ importing its own modules is not a circle of the design
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    circles: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                circles.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    assert not circles


def test_no_module_is_much_over_600_lines() -> None:
    big = {m: n for m, p in MODULES.items()
           if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_LINES
           and m not in WHOLE}
    assert not big
