"""Short functions (issue 12, item 5): no function or method in src/waterborne is longer than 100 lines
unless its docstring says why it is kept whole."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "waterborne"
MAX_LINES = 100
#: A docstring that keeps a long function whole must say so and give a reason ("kept whole: ...").
KEPT_WHOLE = re.compile(r"kept whole\W+\w+", re.IGNORECASE)

#: Functions allowed over the limit, by "path under src/waterborne::qualified name" (none left).
EXEMPT: set[str] = set()


def long_functions(source: str, limit: int = MAX_LINES) -> list[tuple[str, int, int]]:
    """(qualified name, lines, first line) of every function or method in ``source`` longer than
    ``limit`` lines (from its ``def`` to its last line) whose docstring does not keep it whole."""
    out: list[tuple[str, int, int]] = []

    def walk(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                name = prefix + child.name
                n = child.end_lineno - child.lineno + 1
                if n > limit and not KEPT_WHOLE.search(ast.get_docstring(child) or ""):
                    out.append((name, n, child.lineno))
                walk(child, name + ".")
            elif isinstance(child, ast.ClassDef):
                walk(child, prefix + child.name + ".")
            else:
                walk(child, prefix)

    walk(ast.parse(source), "")
    return out


def test_no_function_over_100_lines():
    """Every function and method under src/waterborne has at most 100 lines, or says in its docstring why it is kept whole."""
    offenders = []
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE).as_posix()
        for name, n, line in long_functions(path.read_text(encoding="utf-8")):
            if f"{rel}::{name}" not in EXEMPT:
                offenders.append(f"{rel}:{line} {name} ({n} lines)")
    assert not offenders, (
        f"{len(offenders)} function(s) over {MAX_LINES} lines; split them into named steps or say "
        "'kept whole: <reason>' in the docstring:\n  " + "\n  ".join(offenders)
    )


def _source(body_lines: int, doc: str) -> str:
    body = "".join(f"    x{k} = {k}\n" for k in range(body_lines))
    return f"class A:\n    def f(self):\n        {doc!r}\n" + body.replace("    x", "        x")


@pytest.mark.parametrize(
    ("body_lines", "doc", "flagged"),
    [
        (98, "Short enough.", False),  # def + docstring + 98 = 100 lines
        (99, "One line too many.", True),
        (150, "Kept whole: a numerical inner loop, every call would cost time.", False),
        (150, "kept whole", True),  # no reason given
    ],
)
def test_the_check_counts_def_to_last_line_and_honours_kept_whole(body_lines, doc, flagged):
    """The check measures from the def to the last line, names methods by class, and accepts 'kept whole' only with a reason."""
    found = long_functions(_source(body_lines, doc))
    assert bool(found) is flagged
    if flagged:
        assert found[0][0] == "A.f" and found[0][1] == body_lines + 2
