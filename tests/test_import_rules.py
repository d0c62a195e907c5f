"""The import rules of docs/design.md (Layout), read from the source itself.

models imports no systems, diagrams or analysis; systems no diagrams or
analysis; diagrams no analysis; the server side (systems/server) nothing of
the client side (systems/client); no cycles; and imports of the project's own
modules stand at module level, where the dependency graph can be read.
"""

from __future__ import annotations

import ast
import importlib.util
import pathlib

import pytest

import rtvla


def _package_dirs() -> dict[str, pathlib.Path]:
    """Every rtvla (sub)package and its folder, from the installed mapping."""
    dirs = {}
    for name in ["rtvla", "rtvla.systems", "rtvla.diagrams", "rtvla.models", "rtvla.analysis"]:
        spec = importlib.util.find_spec(name)
        dirs[name] = pathlib.Path(spec.submodule_search_locations[0])
    return dirs


def _modules() -> dict[str, pathlib.Path]:
    mods = {}
    for pkg, folder in _package_dirs().items():
        if pkg == "rtvla":  # the CLI package: only its own files, the rest are mapped folders
            files = folder.glob("*.py")
        else:
            files = folder.rglob("*.py")
        for f in files:
            rel = f.relative_to(folder).with_suffix("")
            parts = [p for p in rel.parts if p != "__init__"]
            mods[".".join([pkg, *parts])] = f
    return mods


MODULES = _modules()


def _resolve(name: str) -> str | None:
    """The project module ``name`` is, or is inside (None: not the project's)."""
    while name:
        if name in MODULES:
            return name
        name = name.rpartition(".")[0]
    return None


def _imports(path: pathlib.Path, module: str):
    """(target module, line, at module level) for each import of a project module."""
    tree = ast.parse(path.read_text(), filename=str(path))
    top = set(id(n) for n in tree.body)
    is_pkg = path.name == "__init__.py"
    for node in ast.walk(tree):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = module.split(".")
                anchor = anchor if is_pkg else anchor[:-1]
                anchor = anchor[: len(anchor) - (node.level - 1)]
                base = ".".join(anchor + ([base] if base else []))
            names = [f"{base}.{a.name}" if _resolve(f"{base}.{a.name}") == f"{base}.{a.name}" else base
                     for a in node.names]
        for n in names:
            target = _resolve(n)
            if target and target != module:
                yield target, node.lineno, id(node) in top


EDGES = {m: list(_imports(p, m)) for m, p in MODULES.items()}


def _layer(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in ("systems", "diagrams", "models", "analysis") else "cli"


FORBIDDEN = {
    "models": {"systems", "diagrams", "analysis", "cli"},
    "systems": {"diagrams", "analysis", "cli"},
    "diagrams": {"analysis", "cli"},
    "analysis": {"cli"},
}


def test_the_walk_sees_every_layer():
    layers = {_layer(m) for m in MODULES}
    assert layers == {"systems", "diagrams", "models", "analysis", "cli"}
    assert any(EDGES.values())


@pytest.mark.parametrize("layer", sorted(FORBIDDEN))
def test_layers_import_downwards_only(layer):
    bad = sorted({f"{m}:{line} imports {t}" for m, edges in EDGES.items() if _layer(m) == layer
                  for t, line, _ in edges if _layer(t) in FORBIDDEN[layer]})
    assert not bad, "\n".join(bad)


def test_server_side_imports_nothing_of_the_client_side():
    bad = [f"{m}:{line} imports {t}" for m, edges in EDGES.items() if m.startswith("rtvla.systems.server")
           for t, line, _ in edges if t.startswith("rtvla.systems.client")]
    assert not bad, "\n".join(bad)


# The command line imports each command's modules when that command runs, so
# that `rtvla --help` and a mistyped command answer without loading Drake,
# numba and torch (seconds on these machines): the one exception, and it
# concerns only the CLI (cli and its command modules), which nothing imports.
LAZY_BY_DESIGN = {"rtvla.cli", "rtvla.cli_collect", "rtvla.cli_lists", "rtvla.cli_speed"}
# Modules that import torch (seconds) at their top: loaded
# where they are used, so that a run that needs none of them does not pay.
LAZY_TARGETS = {"rtvla.models.speed.load"}


def test_project_imports_stand_at_module_level():
    bad = sorted({f"{m}:{line} imports {t} inside a function or block" for m, edges in EDGES.items()
                  if m not in LAZY_BY_DESIGN for t, line, top in edges if not top and t not in LAZY_TARGETS})
    assert not bad, "\n".join(bad)


def test_no_import_cycles():
    graph = {m: sorted({t for t, _, _ in edges}) for m, edges in EDGES.items()}
    state: dict[str, int] = {}
    stack: list[str] = []
    cycles = []

    def visit(m):
        state[m] = 1
        stack.append(m)
        for t in graph.get(m, []):
            if state.get(t) == 1:
                cycles.append(" -> ".join(stack[stack.index(t):] + [t]))
            elif t not in state:
                visit(t)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)
    assert not cycles, "\n".join(cycles)


def test_the_checker_finds_a_planted_violation(tmp_path):
    """The walk itself: a function-level import and an upward import are seen."""
    f = tmp_path / "planted.py"
    f.write_text("import numpy\n\ndef g():\n    from rtvla.analysis import summary\n")
    got = list(_imports(f, "rtvla.models.planted"))
    assert got and got[0][0].startswith("rtvla.analysis") and got[0][2] is False
    assert rtvla.__name__ == "rtvla"
