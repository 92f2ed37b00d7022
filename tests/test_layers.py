"""The package's layers (README, Layout): an import goes only to the same layer or a lower one,
and no modules import each other in a circle. Every import of the package's own modules
counts: relative or absolute, inside functions, under TYPE_CHECKING, a lazily exported name
(`from .. import build_brep` is an import of the module tpms_cad._LAZY names), and
importlib.import_module with a constant name. An import hidden in a function is still an arrow."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "tpms_cad"

# lowest first; a module belongs to the first entry that is it or a package holding it
LAYERS = [
    ("base", ["tpms_cad", "errors", "progress", "quiet", "parallel", "occtools"]),
    ("field", ["field"]),
    ("spec", ["spec", "budget"]),
    ("io", ["io"]),
    ("mesh", ["mesh"]),
    ("brep", ["brep"]),
    ("analysis", ["analysis"]),
    ("build", ["build", "results", "outputs"]),
    ("implant", ["implant"]),
    ("api", ["api", "study"]),
    ("cli", ["cli"]),
]


def modules_of(package: Path) -> dict[str, Path]:
    out = {}
    for path in package.rglob("*.py"):
        parts = list(path.relative_to(package.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


def _lazy_names(modules: dict[str, Path], root: str) -> dict[str, str]:
    """The root package's lazily exported names -> the module each comes from (its _LAZY table)."""
    for node in ast.walk(ast.parse(modules[root].read_text(encoding="utf-8"))):
        if isinstance(node, ast.Assign) and any(getattr(t, "id", None) == "_LAZY" for t in node.targets):
            table = ast.literal_eval(node.value)
            return {name: f"{root}.{target}" for name, target in table.items()}
    return {}


def imports_of(modules: dict[str, Path]) -> dict[str, set[str]]:
    """Module -> the package's modules it imports."""
    root = min(modules, key=len)
    lazy = _lazy_names(modules, root)
    graph: dict[str, set[str]] = {}

    def targets(target: str, names: list[str]) -> set[str]:
        found = {f"{target}.{n}" for n in names if f"{target}.{n}" in modules}
        if target == root:
            found |= {lazy[n] for n in names if n in lazy}
            rest = [n for n in names if f"{target}.{n}" not in modules and n not in lazy]
            return found | ({target} if rest else set())
        return found or {target}

    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
        found: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")[: len(package.split(".")) - node.level + 1]
                    target = ".".join(base + ([node.module] if node.module else []))
                elif node.module and (node.module == root or node.module.startswith(root + ".")):
                    target = node.module
                else:
                    continue
                found |= targets(target, [a.name for a in node.names])
            elif isinstance(node, ast.Import):
                found |= {a.name for a in node.names if a.name in modules}
            elif (isinstance(node, ast.Call) and getattr(node.func, "attr", getattr(node.func, "id", None)) == "import_module"
                  and node.args and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str)):
                text = node.args[0].value
                if text.startswith("."):
                    text = package + text
                if text in modules:
                    found.add(text)
        graph[name] = {m for m in found if m in modules} - {name}
    return graph


def layer_of(module: str) -> int:
    short = module.split(".", 1)[1] if "." in module else module
    for rank, (_, members) in enumerate(LAYERS):
        for member in members:
            if module == member or short == member or short.startswith(member + "."):
                return rank
    raise AssertionError(f"{module} is in no layer: add it to LAYERS and to the README's Layout")


def upward_imports(graph: dict[str, set[str]]) -> list[str]:
    return sorted(f"{a} ({LAYERS[layer_of(a)][0]}) imports {b} ({LAYERS[layer_of(b)][0]})"
                  for a, found in graph.items() for b in found if layer_of(b) > layer_of(a))


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    state: dict[str, int] = {}  # 1: on the path, 2: done
    found: list[list[str]] = []

    def visit(node: str, path: list[str]) -> None:
        state[node] = 1
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                found.append(path[path.index(nxt):] + [nxt])
            elif nxt not in state:
                visit(nxt, path + [nxt])
        state[node] = 2

    for module in sorted(graph):
        if module not in state:
            visit(module, [module])
    return found


def test_every_module_has_a_layer():
    for module in modules_of(PACKAGE):
        layer_of(module)


def test_no_import_goes_up_a_layer():
    assert upward_imports(imports_of(modules_of(PACKAGE))) == []


def test_no_modules_import_each_other_in_a_circle():
    assert circles(imports_of(modules_of(PACKAGE))) == []


def test_the_walk_sees_imports_in_functions_and_under_type_checking():
    """The graph is not vacuous: build imports the assembly only inside _build_brep, api the
    fill only inside fill(), results the check's types only under TYPE_CHECKING."""
    graph = imports_of(modules_of(PACKAGE))
    assert "tpms_cad.brep.assemble" in graph["tpms_cad.build"]
    assert "tpms_cad.implant.fill" in graph["tpms_cad.api"]
    assert "tpms_cad.analysis.verify" in graph["tpms_cad.results"]


@pytest.mark.parametrize("source,upward", [
    ("from tpms_cad.api import unit_cell", True),  # absolute
    ("def f():\n    from .. import api", True),  # relative, in a function, a module by name
    ("from .. import build_brep", True),  # a lazily exported name: api
    ("import tpms_cad.api", True),
    ("import importlib\nimportlib.import_module('tpms_cad.api')", True),
    ("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from ..api import unit_cell", True),
    ("from ..errors import InputError", False),
    ("import numpy", False),
])
def test_the_walk_catches_every_form_of_an_upward_import(tmp_path, source, upward):
    """A fake package with the real package's names: field/low.py written with one import."""
    root = tmp_path / "tpms_cad"
    (root / "field").mkdir(parents=True)
    (root / "__init__.py").write_text('_LAZY = {"build_brep": "api"}\n')
    (root / "errors.py").write_text("")
    (root / "api.py").write_text("from .field import low\n")
    (root / "field" / "__init__.py").write_text("")
    (root / "field" / "low.py").write_text(source + "\n")
    graph = imports_of(modules_of(root))
    assert bool(upward_imports(graph)) == upward
    assert bool(circles(graph)) == upward  # api imports field.low, so the upward import closes a circle


def test_no_module_is_over_400_lines():
    """Generated code aside (field/surface_code.py is written by scripts/make_surface_code.py)."""
    long = {str(p.relative_to(PACKAGE)): n for p in PACKAGE.rglob("*.py")
            if p.name != "surface_code.py" and (n := len(p.read_text(encoding="utf-8").splitlines())) > 400}
    assert long == {}


def test_every_public_function_says_its_arguments_returns_and_raises():
    import inspect

    import tpms_cad

    lacking = {}
    for name in tpms_cad.__all__:
        obj = getattr(tpms_cad, name)
        if inspect.isfunction(obj):
            doc = inspect.getdoc(obj) or ""
            missing = [part for part in ("Args:", "Returns:", "Raises:") if part not in doc]
            if missing:
                lacking[name] = missing
    assert lacking == {}
