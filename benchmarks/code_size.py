"""The longest function and the longest module of ``framework/`` and ``plugins/``, in lines of code.

Lines of code are the lines that hold code: docstrings, comment-only lines and blank lines are
not counted, so that a docstring never has to be shortened to fit.  A function's lines run from
its ``def`` to its last line (nested functions included).  The house rule is at most 80 lines of
code a function and 500 a module (``tests/test_house_rules.py`` holds the code to it).

Run ``python benchmarks/code_size.py [--top N]``.
"""

from __future__ import annotations

import argparse
import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
FOLDERS = ("framework", "plugins")


def modules() -> list[Path]:
    """Every Python file of the package's two folders."""
    return sorted(p for folder in FOLDERS for p in (ROOT / folder).rglob("*.py"))


def code_lines(source: str) -> set[int]:
    """The numbers (from 1) of the lines of ``source`` that hold code.

    Parameters
    ----------
    source : str
        A module's text.
    """
    tree = ast.parse(source)
    docstrings: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef):
            body = node.body
            if (body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant)
                    and isinstance(body[0].value.value, str)):
                assert body[0].end_lineno is not None
                docstrings.update(range(body[0].lineno, body[0].end_lineno + 1))
    return {i for i, line in enumerate(source.splitlines(), start=1)
            if line.strip() and not line.strip().startswith("#") and i not in docstrings}


def function_lengths() -> list[tuple[int, str]]:
    """``(lines of code, "file:line name")`` of every function and method, longest first."""
    out = []
    for path in modules():
        source = path.read_text()
        code = code_lines(source)
        for node in ast.walk(ast.parse(source, filename=str(path))):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                assert node.end_lineno is not None
                n = len(code & set(range(node.lineno, node.end_lineno + 1)))
                out.append((n, f"{path.relative_to(ROOT)}:{node.lineno} {node.name}"))
    return sorted(out, reverse=True)


def module_lengths() -> list[tuple[int, str]]:
    """``(lines of code, file)`` of every module, longest first."""
    return sorted(((len(code_lines(p.read_text())), str(p.relative_to(ROOT)))
                   for p in modules()), reverse=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--top", type=int, default=5, help="how many of each to list (5)")
    args = parser.parse_args()
    functions, files = function_lengths(), module_lengths()
    print(f"longest function: {functions[0][0]} lines of code, {functions[0][1]} (rule: <= 80)")
    print(f"longest module:   {files[0][0]} lines of code, {files[0][1]} (rule: <= 500)")
    print("\nfunctions:")
    for n, where in functions[: args.top]:
        print(f"  {n:5d}  {where}")
    print("modules:")
    for n, where in files[: args.top]:
        print(f"  {n:5d}  {where}")


if __name__ == "__main__":
    main()
