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


@pytest.mark.slow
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


@pytest.mark.slow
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


def _module_name(path: Path, root: Path = ROOT) -> str:
    rel = path.relative_to(root).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def _project_imports(path: Path, packages, root: Path = ROOT, module_level: bool = False) -> set[str]:
    """Project modules ``path`` imports anywhere (module level, functions, methods: the whole AST;
    only the module's top-level statements with ``module_level``), relative imports resolved;
    ``from pkg import name`` counts ``pkg`` and, if it is one, ``pkg.name``."""
    tree = ast.parse(path.read_text())
    nodes = tree.body if module_level else ast.walk(tree)
    here = _module_name(path, root)
    base = here if path.name == "__init__.py" else here.rsplit(".", 1)[0]
    out = set()
    for node in nodes:
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                root_parts = base.split(".")
                root_parts = root_parts[: len(root_parts) - (node.level - 1)]
                mod = ".".join(root_parts + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            out.add(mod)
            out.update(f"{mod}.{a.name}" for a in node.names)  # `from . import x` imports module x
    return {m for m in out if m.split(".")[0] in packages}


def import_graph(packages, root: Path = ROOT, module_level: bool = False) -> dict[str, set[str]]:
    """module -> project modules it imports (function-level imports included unless ``module_level``).

    A package's ``__init__`` re-exports its modules: an edge from a module to a package that
    contains it is the module's own package being loaded first, not a circle of definitions, so
    those edges are left out.
    """
    modules = {_module_name(p, root): p for pkg in packages for p in (root / pkg).rglob("*.py")}
    graph = {}
    for m, p in modules.items():
        deps = {d for d in _project_imports(p, packages, root, module_level) if d in modules and d != m}
        graph[m] = {d for d in deps if not m.startswith(d + ".")}
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import circle of ``graph`` as ``[a, b, ..., a]``, or None (iterative depth-first search)."""
    state = {}
    for start in sorted(graph):
        if start in state:
            continue
        stack = [(start, iter(sorted(graph[start])))]
        path = [start]
        state[start] = 1
        while stack:
            node, deps = stack[-1]
            for d in deps:
                if state.get(d) == 1:
                    return path[path.index(d):] + [d]
                if d not in state and d in graph:
                    state[d] = 1
                    path.append(d)
                    stack.append((d, iter(sorted(graph[d]))))
                    break
            else:
                stack.pop()
                path.pop()
                state[node] = 2
    return None


def _cycle_message(cycle) -> str:
    return "import circle (module or function level): " + " -> ".join(cycle)


@pytest.mark.slow
def test_no_import_circle_between_modules():
    """No circle in the import graph of the project's modules, function-level imports included
    (a lazy import back into a caller is a circle of dependencies even when it loads)."""
    cycle = find_cycle(import_graph(tuple(LAYERS)))
    assert cycle is None, _cycle_message(cycle)


def test_no_module_level_import_circle_in_any_package():
    """Load-time circles (module-level imports only), all four packages."""
    cycle = find_cycle(import_graph(LAYERS, module_level=True))
    assert cycle is None, _cycle_message(cycle)


def test_the_cycle_detector_finds_a_planted_function_level_circle(tmp_path):
    pkg = tmp_path / "planted"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("def f():\n    from .b import g\n    return g()\n")
    (pkg / "b.py").write_text("def g():\n    from planted import a\n    return a\n")
    (pkg / "c.py").write_text("import planted.a\n")
    assert find_cycle(import_graph(["planted"], root=tmp_path, module_level=True)) is None  # lazy imports only
    graph = import_graph(["planted"], root=tmp_path)
    assert graph["planted.a"] == {"planted.b"} and graph["planted.b"] == {"planted.a"}
    cycle = find_cycle(graph)
    assert cycle is not None and set(cycle) == {"planted.a", "planted.b"} and cycle[0] == cycle[-1]
    assert "planted.a -> planted.b -> planted.a" in _cycle_message(find_cycle({"planted.a": {"planted.b"},
                                                                               "planted.b": {"planted.a"}}))
    (pkg / "b.py").write_text("def g():\n    return 1\n")
    assert find_cycle(import_graph(["planted"], root=tmp_path)) is None


# -- the public API: one home per name ---------------------------------------------------------

def _exports():
    """(package, name, object) of every name of the four packages' ``__all__``."""
    import importlib

    for pkg in LAYERS:
        mod = importlib.import_module(pkg)
        for name in mod.__all__:
            yield pkg, name, getattr(mod, name)


def test_no_object_is_exported_by_two_packages():
    """Materials come from ``rve``, the Richardson limit from ``solvers``, ...: never from two packages."""
    import inspect

    seen = {}
    for pkg, name, obj in _exports():
        if not (inspect.isclass(obj) or inspect.isfunction(obj)):
            continue
        assert id(obj) not in seen, f"{pkg}.{name} is exported again as {seen[id(obj)]}"
        seen[id(obj)] = f"{pkg}.{name}"


def test_packages_export_no_error_classes():
    """Errors live in ``rve.errors`` (the topic subclasses in their modules); warnings a user filters
    stay at package level."""
    for pkg, name, obj in _exports():
        is_error = isinstance(obj, type) and issubclass(obj, Exception) and not issubclass(obj, Warning)
        assert not is_error, f"{pkg}.{name} exports an error class: reach it by its module (rve.errors, ...)"


def _module_all(tree) -> list[str]:
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "__all__" for t in node.targets):
            return list(ast.literal_eval(node.value))
    return []


@pytest.mark.slow
def test_a_module_all_lists_only_what_the_module_defines():
    """A module's ``__all__`` names what it defines, or what it publishes from a private module of
    its package (``studies.cli`` and the exit codes of ``studies._cli_common``); re-exports of
    another public module would give a name two homes."""
    for layer in LAYERS:
        for path in (ROOT / layer).rglob("*.py"):
            if path.name == "__init__.py":
                continue
            tree = ast.parse(path.read_text())
            defined, private = set(), set()
            for node in tree.body:
                if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                    defined.add(node.name)
                elif isinstance(node, (ast.Assign, ast.AnnAssign)):
                    targets = node.targets if isinstance(node, ast.Assign) else [node.target]
                    defined.update(n.id for t in targets for n in ast.walk(t) if isinstance(n, ast.Name))
                elif isinstance(node, ast.ImportFrom) and node.level and (node.module or "").startswith("_"):
                    private.update(a.asname or a.name for a in node.names)
            foreign = [n for n in _module_all(tree) if n not in defined | private]
            assert not foreign, f"{path.relative_to(ROOT)} re-exports {foreign} from a public module"
