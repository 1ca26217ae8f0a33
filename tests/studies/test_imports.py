"""The modules of ``studies`` import each other without a circle, function-level imports included."""

import ast
import os
import subprocess
import sys
from pathlib import Path

import pytest

STUDIES = Path(__file__).resolve().parents[2] / "studies"


def _imports(source: str) -> set[str]:
    """Modules of ``studies`` that ``source`` imports anywhere (top level or inside functions)."""
    out = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ImportFrom) and node.level == 1:
            out |= {node.module.split(".")[0]} if node.module else {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("studies."):
            out.add(node.module.split(".")[1])
    return out


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import circle of ``graph`` (module -> imported modules), or None."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m):
        state[m] = 1
        stack.append(m)
        for n in sorted(graph.get(m, ())):
            if state.get(n) == 1:
                return stack[stack.index(n):] + [n]
            if n not in state and (found := visit(n)):
                return found
        stack.pop()
        state[m] = 2
        return None

    for m in sorted(graph):
        if m not in state and (found := visit(m)):
            return found
    return None


def _graph() -> dict[str, set[str]]:
    return {p.stem: _imports(p.read_text()) for p in STUDIES.glob("*.py")}


def test_no_import_circle_in_studies():
    assert _cycle(_graph()) is None


def test_a_planted_circle_is_found():
    g = _graph()
    g["cli_strength"] = g["cli_strength"] | {"cli"}  # what `main` of cli_strength once did
    assert _cycle(g) is not None
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None


@pytest.mark.slow  # a fresh interpreter (about 3 s)
def test_import_studies_registers_every_built_in_computation():
    """``import studies`` alone is enough to load any example study (the strength family registers
    its computation when its module is imported)."""
    code = ("import studies; from studies.computations import computations; "
            "print(sorted(computations())); studies.load_study('examples/strength_study.toml')")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=STUDIES.parent,
                         env={**os.environ, "PYTHONPATH": str(STUDIES.parent)}, check=True).stdout
    assert "'strength'" in out
