"""The core stays in small parts: no function or method of `shapeclone/` over 60 lines of code (its docstring not counted)."""

from __future__ import annotations

import ast
from pathlib import Path

CORE = Path(__file__).resolve().parents[1] / "shapeclone"
LIMIT = 60


def long_functions(source: str, limit: int = LIMIT) -> list[tuple[str, int]]:
    """(name, code lines) of every function in ``source`` longer than ``limit`` lines, docstrings excluded."""
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            first = node.body[0]
            doc = (
                first.end_lineno - first.lineno + 1
                if isinstance(first, ast.Expr)
                and isinstance(getattr(first, "value", None), ast.Constant)
                and isinstance(first.value.value, str)
                else 0
            )
            lines = node.end_lineno - node.lineno + 1 - doc
            if lines > limit:
                out.append((node.name, lines))
    return out


def test_the_checker_counts_code_not_docstrings():
    body = "\n".join(f"    x{i} = {i}" for i in range(61))
    doc = '    """' + "\n" * 30 + '    """\n'
    assert long_functions(f"def f():\n{body}\n") == [("f", 62)]
    assert long_functions(f"def g():\n{doc}    return 1\n") == []


def test_no_core_function_is_over_60_lines():
    found = [
        f"{p.relative_to(CORE.parent)}: {name} ({n} lines)"
        for p in sorted(CORE.rglob("*.py"))
        for name, n in long_functions(p.read_text())
    ]
    assert not found, "split these into named steps: " + "; ".join(found)
