"""The project's import graph: no cycles, and lower layers never import higher ones.

Built from the sources (ast), so every import counts: module level, inside
functions, relative and ``from package import submodule`` alike.  The layers,
low to high (a module may import its own layer and the ones below):

    lcp < contact < planning < robots < tasks < systems < baselines < diagrams < experiments < cli

and, whatever the ranks, ``lcp``, ``contact``, ``planning`` and ``systems`` never import a
robot or task module (robots are data handed in; tasks name robots).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: package folder -> dotted package name (the top-level diagrams/ folder ships as cimpc_drake.diagrams)
SOURCES = {ROOT / "cimpc_drake": "cimpc_drake", ROOT / "diagrams": "cimpc_drake.diagrams"}
LAYERS = ("lcp", "contact", "planning", "robots", "tasks", "systems", "baselines", "diagrams", "experiments", "cli")
#: rooms that must never import robot or task modules
NO_ROBOTS = ("lcp", "contact", "planning", "systems")


def _modules() -> dict[str, Path]:
    out = {}
    for folder, pkg in SOURCES.items():
        for path in folder.rglob("*.py"):
            if any(part.startswith(".") or part in ("build", "__pycache__") for part in path.parts):
                continue
            rel = path.relative_to(folder).with_suffix("")
            parts = [p for p in rel.parts if p != "__init__"]
            name = ".".join([pkg, *parts])
            if pkg == "cimpc_drake" and parts[:1] == ["diagrams"]:
                continue  # not a source folder of its own
            out[name] = path
    return out


def _is_package(path: Path) -> bool:
    return path.name == "__init__.py"


def import_graph() -> dict[str, set[str]]:
    """module -> the project modules it imports (anywhere in the file)."""
    mods = _modules()
    graph: dict[str, set[str]] = {}
    for name, path in mods.items():
        tree = ast.parse(path.read_text(), filename=str(path))
        base = name if _is_package(path) else name.rpartition(".")[0]
        deps: set[str] = set()

        def add(target: str, names=()):
            subs = [f"{target}.{n}" for n in names if f"{target}.{n}" in mods]
            deps.update(subs)  # from package import submodule
            folder = mods[target].parent if target in mods and _is_package(mods[target]) else None
            ext = [n for n in names if folder is not None and f"{target}.{n}" not in mods and any(folder.glob(f"{n}.*"))]  # a compiled leaf (.so, .c)
            if names and len(subs) + len(ext) == len(names):
                return  # only submodules: the package's own __init__ is not what is used
            parts = target.split(".")  # the module itself, or the nearest enclosing module
            while parts and ".".join(parts) not in mods:
                parts.pop()
            if parts:
                deps.add(".".join(parts))

        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                for a in node.names:
                    if a.name.startswith("cimpc_drake"):
                        add(a.name)
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    anchor = base.split(".")
                    anchor = anchor[: len(anchor) - (node.level - 1)]
                    target = ".".join(anchor + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                if target.startswith("cimpc_drake"):
                    add(target, [a.name for a in node.names])
        deps.discard(name)
        graph[name] = deps
    return graph


#: top-level modules below every layer (shared utilities); any other top-level module
#: (cimpc_drake.cli and its plumbing) belongs to the cli layer
UTILITIES = ("cimpc_drake", "cimpc_drake.resources", "cimpc_drake.constants")


def room(module: str) -> str | None:
    """The layer of ``module`` (None: a top-level utility module, below every layer)."""
    if module in UTILITIES:
        return None
    parts = module.split(".")
    if len(parts) == 2 and parts[1] not in LAYERS:
        return "cli"  # top-level command-line plumbing
    r = parts[1]
    return r if r in LAYERS else None


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle (as a list of modules, first = last), or None."""
    WHITE, GREY, BLACK = 0, 1, 2
    color = {m: WHITE for m in graph}
    stack: list[str] = []

    def visit(m):
        color[m] = GREY
        stack.append(m)
        for d in sorted(graph.get(m, ())):
            if d not in color:
                continue
            if color[d] == GREY:
                return stack[stack.index(d):] + [d]
            if color[d] == WHITE:
                found = visit(d)
                if found:
                    return found
        stack.pop()
        color[m] = BLACK
        return None

    for m in sorted(graph):
        if color[m] == WHITE:
            found = visit(m)
            if found:
                return found
    return None


def layering_violations(graph: dict[str, set[str]]) -> list[str]:
    bad = []
    for m, deps in sorted(graph.items()):
        rm = room(m)
        for d in sorted(deps):
            rd = room(d)
            if rm in NO_ROBOTS and rd in ("robots", "tasks"):
                bad.append(f"{m} imports {d} ({rm} never imports robot or task modules)")
            elif rd is not None and (rm is None or LAYERS.index(rd) > LAYERS.index(rm)):
                bad.append(f"{m} ({rm or 'top level'}) imports the higher layer {d} ({rd})")
    return bad


def test_the_graph_sees_function_level_and_relative_imports():
    g = import_graph()
    assert "cimpc_drake.lcp.kkt" in g and "cimpc_drake.diagrams.gait" in g
    # relative import (diagrams/gait.py: from .common import ...)
    assert "cimpc_drake.diagrams.common" in g["cimpc_drake.diagrams.gait"]
    # function-level import (AddSimulatedRobot imports the systems inside the function)
    assert "cimpc_drake.contact.plant" in g["cimpc_drake.diagrams.common"]


def test_cycle_and_layer_checks_catch_what_they_should():
    """The checks themselves on a made-up graph (so that a clean project is not a vacuous pass)."""
    g = {"cimpc_drake.planning.a": {"cimpc_drake.planning.b"}, "cimpc_drake.planning.b": {"cimpc_drake.planning.a"},
         "cimpc_drake.resources": {"cimpc_drake.contact.x"}, "cimpc_drake.run_command": {"cimpc_drake.diagrams.d"},
         "cimpc_drake.diagrams.d": set(),
         "cimpc_drake.contact.x": {"cimpc_drake.robots.r"}, "cimpc_drake.robots.r": set(),
         "cimpc_drake.systems.s": {"cimpc_drake.tasks.t"}, "cimpc_drake.tasks.t": set()}
    assert find_cycle(g) is not None
    bad = layering_violations(g)
    assert any("contact.x imports" in b for b in bad) and any("systems.s" in b for b in bad)
    assert any("resources" in b for b in bad)  # a utility never imports a layer
    assert not any("run_command" in b for b in bad)  # top-level CLI plumbing sits in the cli layer


def test_no_import_cycle():
    cycle = find_cycle(import_graph())
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_lower_layers_never_import_higher_ones():
    bad = layering_violations(import_graph())
    assert not bad, "\n".join(bad)


def test_importing_the_task_registry_builds_no_motion():
    """Motions are built on first use, not at import (a fresh interpreter)."""
    import subprocess
    import sys

    code = ("import cimpc_drake.tasks.registry as r; assert not r._BUILT, r._BUILT; "
            "r.get_motion('hopper_forward'); print(sorted(r._BUILT))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "['hopper_forward']"


def test_dependencies_are_declared_and_used():
    """Every third-party package the package imports is declared (a runtime dependency, or an
    extra for an optional feature, e.g. ``plot`` for ``cimpc run --plot``), and every declared
    runtime dependency is imported somewhere in the package."""
    import re
    import sys
    from importlib.metadata import packages_distributions

    tomllib = pytest.importorskip("tomllib")
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]

    def names(reqs):
        return {re.split(r"[<>=!~ \[;]", d, maxsplit=1)[0].lower() for d in reqs}

    declared = names(project["dependencies"])
    extras = set().union(*map(names, project.get("optional-dependencies", {}).values()))
    dists = packages_distributions()
    imported: dict[str, str] = {}
    for path in _modules().values():
        for node in ast.walk(ast.parse(path.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else (
                [node.module] if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module else [])
            for n in names:
                top = n.split(".")[0]
                if top == "cimpc_drake" or top in sys.stdlib_module_names:
                    continue
                for dist in dists.get(top, [top]):
                    imported[dist.lower()] = f"{top} ({path.relative_to(ROOT)})"
    missing = sorted(set(imported) - declared - extras)
    assert not missing, "imported but not declared: " + ", ".join(imported[m] for m in missing)
    unused = sorted(declared - set(imported))
    assert not unused, "declared but never imported: " + ", ".join(unused)
