"""Every function in train/ and pourgen/render/ fits on a screen (at most MAX_LINES lines,
its docstring included, nested functions counted on their own as well as in their
parent): a longer one mixes steps that should be named parts."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MAX_LINES = 80
CHECKED = ("train", "pourgen/render")


def long_functions(source: str, max_lines: int = MAX_LINES) -> list[tuple[str, int, int]]:
    """``(name, first line, lines)`` of each function or method in ``source`` longer than
    ``max_lines`` (from its ``def`` to its last line; decorators not counted)."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            lines = node.end_lineno - node.lineno + 1
            if lines > max_lines:
                found.append((node.name, node.lineno, lines))
    return found


def test_the_check_sees_methods_and_nested_functions():
    source = ("def short():\n    return 1\n\n\nclass A:\n    @property\n    def m(self):\n"
              + "\n".join(f"        x{i} = {i}" for i in range(4))
              + "\n\n        def inner():\n" + "\n".join(f"            y{i} = {i}" for i in range(4)) + "\n")
    assert long_functions(source, max_lines=4) == [("m", 7, 11), ("inner", 13, 5)]
    assert long_functions(source, max_lines=11) == []


@pytest.mark.parametrize("folder", CHECKED)
def test_no_function_over_the_limit(folder):
    paths = sorted((ROOT / folder).rglob("*.py"))
    assert paths, f"no modules under {folder}"
    found = [f"{path.relative_to(ROOT)}:{line} {name} ({lines} lines)"
             for path in paths for name, line, lines in long_functions(path.read_text(encoding="utf-8"))]
    assert not found, f"functions over {MAX_LINES} lines: " + "; ".join(found)
