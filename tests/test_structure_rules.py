"""The size rules of docs/design.md (Layout): no file in systems/ over 300
lines, no function over 80 lines outside a solver kernel named here."""

import ast
import importlib.util
import pathlib

import pytest

# A solver kernel kept whole: one pass over the active set, whose steps share
# state that helpers would have to pass around on every iteration (its
# module says so).
KERNELS = {("rtvla.models.mpc.dense", "_gi")}


def _folder(package: str) -> pathlib.Path:
    return pathlib.Path(importlib.util.find_spec(package).submodule_search_locations[0])


FOLDERS = {p: _folder(p) for p in ("rtvla", "rtvla.systems", "rtvla.diagrams", "rtvla.models", "rtvla.analysis")}


def _files():
    for pkg, folder in FOLDERS.items():
        for f in (folder.glob("*.py") if pkg == "rtvla" else folder.rglob("*.py")):
            yield pkg + "." + ".".join(p for p in f.relative_to(folder).with_suffix("").parts if p != "__init__"), f


def test_no_file_in_systems_over_300_lines():
    long = {str(f): len(f.read_text().splitlines()) for f in FOLDERS["rtvla.systems"].rglob("*.py")}
    assert {f: n for f, n in long.items() if n > 300} == {}


def test_no_function_over_80_lines_but_the_named_kernels():
    long = {}
    for module, f in _files():
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > 80 and (module.rstrip("."), node.name) not in KERNELS:
                    long[f"{module}.{node.name}"] = n
    assert long == {}


@pytest.mark.parametrize("module, name", sorted(KERNELS))
def test_the_named_kernels_exist(module, name):
    f = next(f for m, f in _files() if m == module)
    assert any(isinstance(n, ast.FunctionDef) and n.name == name for n in ast.walk(ast.parse(f.read_text())))
