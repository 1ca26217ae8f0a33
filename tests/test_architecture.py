"""Repository rules checked mechanically: one-way imports, fastmath in one place, I/O at the edges."""

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LAYERS = ["rve", "lattice", "solvers", "studies"]


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split(".")[0])
    return names


@pytest.mark.parametrize("layer", LAYERS)
def test_no_upward_imports(layer):
    above = set(LAYERS[LAYERS.index(layer) + 1:])
    for path in (ROOT / layer).rglob("*.py"):
        bad = _imports(path) & above
        assert not bad, f"{path.relative_to(ROOT)} imports {sorted(bad)} (a layer above {layer})"


def test_fastmath_is_configured_in_one_place():
    pattern = re.compile(r"fastmath\s*=\s*(True|False|\{)")
    for layer in LAYERS:
        for path in (ROOT / layer).rglob("*.py"):
            if path.name == "_config.py":
                continue
            assert not pattern.search(path.read_text()), f"hard-coded fastmath in {path.relative_to(ROOT)}"


def test_pyvista_and_h5py_only_in_io_modules():
    for layer in LAYERS:
        for path in (ROOT / layer).rglob("*.py"):
            if path.name in ("io.py", "viz.py", "cli.py", "figures.py"):
                continue
            mods = _imports(path)
            assert not mods & {"pyvista", "h5py"}, f"{path.relative_to(ROOT)} imports pyvista/h5py"


def test_every_package_is_listed_for_installation():
    """pyproject lists packages explicitly: a new subpackage must be added there or a wheel misses it."""
    import tomllib

    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {
        ".".join(p.parent.relative_to(ROOT).parts)
        for layer in LAYERS
        for p in (ROOT / layer).rglob("__init__.py")
    }
    assert found <= listed, f"packages missing from pyproject.toml: {sorted(found - listed)}"


def _module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def _module_level_imports(path: Path, package: str) -> set[str]:
    """Project modules imported at module level (function-local imports cannot form load-time circles)."""
    tree = ast.parse(path.read_text())
    here = _module_name(path)
    base = here if path.name == "__init__.py" else here.rsplit(".", 1)[0]
    out = set()
    for node in tree.body:
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                root = base.split(".")
                root = root[: len(root) - (node.level - 1)]
                mod = ".".join(root + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            out.add(mod)
            out.update(f"{mod}.{a.name}" for a in node.names)  # `from . import x` imports module x
    return {m for m in out if m.split(".")[0] in LAYERS}


def test_no_import_circle_between_modules():
    modules = {_module_name(p): p for layer in LAYERS for p in (ROOT / layer).rglob("*.py")}
    graph = {m: {d for d in _module_level_imports(p, m) if d in modules and d != m} for m, p in modules.items()}
    # a package's __init__ re-exports its modules: an edge module -> its own package is not a circle
    # of definitions, so leave those out, then look for a cycle by depth-first search
    for m in graph:
        graph[m] = {d for d in graph[m] if not m.startswith(d + ".")}
    state, stack = {}, []

    def visit(m):
        state[m] = 1
        stack.append(m)
        for d in sorted(graph[m]):
            if state.get(d) == 1:
                raise AssertionError("import circle: " + " -> ".join(stack[stack.index(d):] + [d]))
            if d not in state:
                visit(d)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)
