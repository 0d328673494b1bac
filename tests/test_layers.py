"""The package's layers run one way: no module imports a higher layer, and no two modules import each other.

Every import of a ``ridechaos`` module counts, at module level or inside a function (a lazy import is still a
dependency).  :data:`LAYERS` is the order docs/architecture.md draws; a new module belongs to the layer of its
package (or, for a top-level module, is named here).
"""

from __future__ import annotations

import ast
from pathlib import Path

import ridechaos

ROOT = Path(ridechaos.__file__).resolve().parent

#: Lowest first.  A module's layer is the first entry that is the module or one of its packages.
LAYERS = (
    ("base", ("ridechaos._version", "ridechaos.errors", "ridechaos.registry", "ridechaos._digest",
              "ridechaos.config", "ridechaos._cache", "ridechaos._jit", "ridechaos.io", "ridechaos.outputs",
              "ridechaos._checkpoint")),
    ("integrate", ("ridechaos.integrate",)),
    ("models", ("ridechaos.roads", "ridechaos.models")),
    ("runs", ("ridechaos.validity", "ridechaos.metrics", "ridechaos.simulation")),
    ("analysis", ("ridechaos.analysis",)),
    ("control", ("ridechaos.control",)),
    ("studies", ("ridechaos.studies", "ridechaos.plots", "ridechaos.explore", "ridechaos.fmu")),
    ("report", ("ridechaos.report",)),
    ("cli", ("ridechaos.cli", "ridechaos.__main__", "ridechaos")),
)


def _name(path: Path) -> str:
    parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_name(p): p for p in ROOT.rglob("*.py")}


def layer(module: str) -> int:
    for i, (_, prefixes) in enumerate(LAYERS):
        if any(module == p or module.startswith(p + ".") for p in prefixes if p != "ridechaos"):
            return i
    if module == "ridechaos":
        return len(LAYERS) - 1
    raise AssertionError(f"{module}: in no layer of tests/test_layers.py")


def imports(module: str) -> set[str]:
    """The ridechaos modules ``module`` imports (the package __init__ only when it is imported by name)."""
    path = MODULES[module]
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            subs = [f"{target}.{a.name}" for a in node.names if f"{target}.{a.name}" in MODULES]
            if subs:
                out.update(subs)
            elif target in MODULES and (target != "ridechaos" or node.module):
                out.add(target)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name in MODULES)
    out.discard(module)
    return {m for m in out if m != "ridechaos" or module == "ridechaos.cli"}


GRAPH = {m: imports(m) for m in MODULES}


def test_every_module_has_a_layer():
    for m in MODULES:
        layer(m)


def test_no_import_from_a_lower_layer_to_a_higher_one():
    bad = [f"{m} ({LAYERS[layer(m)][0]}) imports {d} ({LAYERS[layer(d)][0]})"
           for m, deps in GRAPH.items() for d in deps if layer(d) > layer(m)]
    assert not bad, "\n".join(sorted(bad))


def test_no_import_circle():
    state: dict[str, int] = {}
    stack: list[str] = []
    circles = []

    def visit(m):
        state[m] = 1
        stack.append(m)
        for d in sorted(GRAPH[m]):
            if state.get(d) == 1:
                circles.append(" -> ".join(stack[stack.index(d):] + [d]))
            elif d not in state:
                visit(d)
        stack.pop()
        state[m] = 2

    for m in sorted(GRAPH):
        if m not in state:
            visit(m)
    assert not circles, "\n".join(circles)


def test_the_check_sees_a_violation(tmp_path):
    """The parser finds relative, absolute and function-level imports (so the tests above can fail)."""
    assert "ridechaos.control.closedloop" in GRAPH["ridechaos.control.robustness"]
    assert "ridechaos.io" in GRAPH["ridechaos.simulation"]  # imported inside functions only
    assert layer("ridechaos.cli") > layer("ridechaos.control.pyragas") > layer("ridechaos.integrate.rk")
