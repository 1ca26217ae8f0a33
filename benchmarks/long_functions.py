"""The longest functions of the packages (numba kernel modules ``*/_kernels*.py`` left out).

    python benchmarks/long_functions.py [--limit 60] [PACKAGE ...]

Prints every function longer than ``--limit`` lines (``def`` to its last line, docstring
included) with its length without the docstring, and exits 1 if there is any.
"""

from __future__ import annotations

import argparse
import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def function_lengths(package: str):
    """(path, qualified name, lines, lines without the docstring) of every function of ``package``."""
    for path in sorted((ROOT / package).rglob("*.py")):
        if path.name.startswith("_kernels"):
            continue
        tree = ast.parse(path.read_text())
        stack = [(tree, "")]
        while stack:
            node, prefix = stack.pop()
            for child in ast.iter_child_nodes(node):
                name = f"{prefix}{getattr(child, 'name', '')}"
                if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    total = child.end_lineno - child.lineno + 1
                    body = child.body
                    first = body[0] if body and isinstance(body[0], ast.Expr) else None
                    value = getattr(first, "value", None)
                    doc = first if isinstance(value, ast.Constant) and isinstance(value.value, str) else None
                    code = total - (doc.end_lineno - doc.lineno + 1 if doc else 0)
                    yield path.relative_to(ROOT), name, total, code
                if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                    stack.append((child, name + "."))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--limit", type=int, default=60)
    p.add_argument("packages", nargs="*", default=["lattice"])
    args = p.parse_args(argv)
    long = [r for pkg in args.packages for r in function_lengths(pkg) if r[2] > args.limit]
    for path, name, total, code in sorted(long, key=lambda r: -r[2]):
        print(f"{total:4d} lines ({code:4d} without the docstring)  {path}:{name}")
    return 1 if long else 0


if __name__ == "__main__":
    sys.exit(main())
