"""The package's data flows one way: a module imports only from lower layers or its own
subpackage, and no subpackage has an import cycle (read from the source, lazy imports included)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "polnav"

#: top-level part of the package -> layer (lower imports nothing higher; equal ranks are peers
#: that may not import each other)
LAYERS = {
    "errors": 0,
    "geometry": 1, "timeconv": 1, "parallel": 1, "progress": 1, "checks": 1,
    "observations": 2, "imu": 2,
    "sun": 3, "geomag": 3, "sky": 4, "optics": 5, "camera": 6, "io": 7, "compass": 8,
    "filter": 9, "sim": 9,
    "pipeline": 10, "viz": 10,
    "estimate": 11, "recording": 11,
    "demo": 12, "replay": 12, "mavlink": 12,
    "companion": 13,  # the live pipeline on a MAVLink link
    "bench": 14,  # measures everything below it, the replay and the companion included
    "cli": 15, "__main__": 16,
}


def _modules() -> dict[str, Path]:
    out = {}
    for p in ROOT.rglob("*.py"):
        parts = p.relative_to(ROOT.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = p
    return out


def _imports(name: str, path: Path) -> set[str]:
    """Every polnav module ``name`` imports, at the top or inside functions."""
    tree = ast.parse(path.read_text())
    pkg = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.startswith("polnav")}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")
                base = base[: len(base) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if mod.startswith("polnav"):
                found.add(mod)
                found |= {f"{mod}.{a.name}" for a in node.names}
    return found


MODULES = _modules()
GRAPH = {m: {i for i in _imports(m, p) if i in MODULES and i != m} for m, p in MODULES.items()}


def _part(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def test_every_module_has_a_layer():
    missing = sorted({_part(m) for m in MODULES if m != "polnav"} - set(LAYERS))
    assert not missing, f"modules with no layer in tests/test_layers.py: {missing}"


@pytest.mark.parametrize("module", sorted(m for m in MODULES if m != "polnav"))
def test_imports_point_down_the_layers(module):
    me = _part(module)
    bad = []
    for dep in sorted(GRAPH[module]):
        other = _part(dep)
        if dep == "polnav" or other == me:
            continue
        if LAYERS.get(other, 99) >= LAYERS[me]:
            bad.append(dep)
    assert not bad, f"{module} (layer {LAYERS[me]}) imports from a layer at or above its own: {bad}"


def test_no_import_cycles():
    state: dict[str, int] = {}
    cycles = []

    def visit(m: str, stack: list[str]) -> None:
        state[m] = 1
        for d in sorted(GRAPH[m]):
            if state.get(d) == 1:
                cycles.append(stack[stack.index(d):] + [d] if d in stack else [m, d])
            elif d not in state:
                visit(d, stack + [d])
        state[m] = 2

    for m in sorted(GRAPH):
        if m not in state:
            visit(m, [m])
    assert not cycles, "import cycles: " + "; ".join(" -> ".join(c) for c in cycles)
