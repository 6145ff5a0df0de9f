"""The longest function and the longest module of ``framework/`` and ``plugins/``.

A function's length is counted from its ``def`` line to its last line (docstring, comments
and nested functions included); a module's is its number of lines.  The house rule is at most
80 lines a function and 500 a module (``tests/test_house_rules.py`` holds the code to it).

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


def function_lengths() -> list[tuple[int, str]]:
    """``(lines, "file:line name")`` of every function and method, longest first."""
    out = []
    for path in modules():
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                assert node.end_lineno is not None
                out.append((node.end_lineno - node.lineno + 1,
                            f"{path.relative_to(ROOT)}:{node.lineno} {node.name}"))
    return sorted(out, reverse=True)


def module_lengths() -> list[tuple[int, str]]:
    """``(lines, file)`` of every module, longest first."""
    return sorted(((len(p.read_text().splitlines()), str(p.relative_to(ROOT)))
                   for p in modules()), reverse=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--top", type=int, default=5, help="how many of each to list (5)")
    args = parser.parse_args()
    functions, files = function_lengths(), module_lengths()
    print(f"longest function: {functions[0][0]} lines, {functions[0][1]} (rule: <= 80)")
    print(f"longest module:   {files[0][0]} lines, {files[0][1]} (rule: <= 500)")
    print("\nfunctions:")
    for n, where in functions[: args.top]:
        print(f"  {n:5d}  {where}")
    print("modules:")
    for n, where in files[: args.top]:
        print(f"  {n:5d}  {where}")


if __name__ == "__main__":
    main()
