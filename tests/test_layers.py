"""The package's layers (README, Layout): an import goes only to the same layer or a lower one,
and no modules import each other in a circle. Every relative import counts, also those inside
functions and under TYPE_CHECKING: an import hidden in a function is still an arrow."""

from __future__ import annotations

import ast
from pathlib import Path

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


def _modules() -> dict[str, Path]:
    out = {}
    for path in PACKAGE.rglob("*.py"):
        parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


def _imports(modules: dict[str, Path]) -> dict[str, set[str]]:
    """Module -> the package modules it imports (relative imports; `from . import x` names x)."""
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
        found: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
                subs = [f"{target}.{a.name}" for a in node.names if f"{target}.{a.name}" in modules]
                found.update(subs or [target])
            elif isinstance(node, ast.Import):
                found.update(a.name for a in node.names if a.name in modules)
        graph[name] = found - {name}
    return graph


def layer_of(module: str) -> int:
    short = module.split(".", 1)[1] if "." in module else module
    for rank, (_, members) in enumerate(LAYERS):
        for member in members:
            if module == member or short == member or short.startswith(member + "."):
                return rank
    raise AssertionError(f"{module} is in no layer: add it to LAYERS and to the README's Layout")


def test_every_module_has_a_layer():
    for module in _modules():
        layer_of(module)


def test_no_import_goes_up_a_layer():
    graph = _imports(_modules())
    upward = sorted(f"{a} ({LAYERS[layer_of(a)][0]}) imports {b} ({LAYERS[layer_of(b)][0]})"
                    for a, targets in graph.items() for b in targets if layer_of(b) > layer_of(a))
    assert upward == []


def test_no_modules_import_each_other_in_a_circle():
    graph = _imports(_modules())
    state: dict[str, int] = {}  # 1: on the path, 2: done
    circles: list[list[str]] = []

    def visit(node: str, path: list[str]) -> None:
        state[node] = 1
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                circles.append(path[path.index(nxt):] + [nxt])
            elif nxt not in state:
                visit(nxt, path + [nxt])
        state[node] = 2

    for module in sorted(graph):
        if module not in state:
            visit(module, [module])
    assert circles == []


def test_the_walk_sees_an_import_inside_a_function(tmp_path):
    """The graph is not vacuous: api imports the fill's modules only inside fill()."""
    graph = _imports(_modules())
    assert "tpms_cad.implant.fill" in graph["tpms_cad.api"]
    assert "tpms_cad.build" in graph["tpms_cad.implant.fill"]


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
