"""Rules of the house, checked from the source: the plugin seam, the size of functions and
modules, and parameters documented in every public docstring."""

from __future__ import annotations

import ast
import importlib
import importlib.util
import inspect
from pathlib import Path

import pytest
from public_api import PUBLIC_MODULES

ROOT = Path(__file__).resolve().parent.parent


def _imports(path: Path) -> list[tuple[int, str]]:
    """(relative level, module) of every import in a file."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            out += [(0, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            out.append((node.level, node.module or ""))
    return out


@pytest.mark.parametrize("path", sorted((ROOT / "plugins").rglob("*.py")),
                         ids=lambda p: str(p.relative_to(ROOT / "plugins")))
def test_built_in_plugins_import_only_robustrel_and_the_plugin_api(path):
    depth = len(path.relative_to(ROOT / "plugins").parts)  # 1 in plugins/, 2 in a subfolder
    for level, module in _imports(path):
        if level == 0 and module.split(".")[0] == "robustrel":
            assert module in ("robustrel", "robustrel.plugin"), (
                f"{path.name} imports {module}: plugins use robustrel and robustrel.plugin only")
        assert level <= depth, f"{path} reaches outside robustrel.plugins with a relative import"


@pytest.mark.parametrize("path", sorted((ROOT / "framework").rglob("*.py")),
                         ids=lambda p: str(p.relative_to(ROOT)))
def test_the_core_imports_no_plugin_nor_their_libraries(path):
    for level, module in _imports(path):
        top = module.split(".")[0]
        assert top not in ("openturns", "chaospy"), f"{path} imports {module}"
        assert not module.startswith("robustrel.plugins"), f"{path} imports {module}"
        assert not (level and module.split(".")[0] == "plugins"), f"{path} imports a plugin"


def _code_size():
    spec = importlib.util.spec_from_file_location("code_size", ROOT / "benchmarks" / "code_size.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_functions_and_modules_stay_small():
    size = _code_size()
    functions, files = size.function_lengths(), size.module_lengths()
    assert functions[0][0] <= 80, f"longest function: {functions[0]}"
    assert files[0][0] <= 500, f"longest module: {files[0]}"


def _documented(*docs: str | None) -> set[str]:
    """Names listed in the Parameters (or, for records, Attributes) sections of numpydoc
    docstrings."""
    names: set[str] = set()
    for doc in docs:
        lines = inspect.cleandoc(doc or "").splitlines()
        i = 0
        while i < len(lines) - 1:
            title = lines[i].strip() in ("Parameters", "Attributes")
            if not (title and set(lines[i + 1].strip()) == {"-"}):
                i += 1
                continue
            indent = len(lines[i]) - len(lines[i].lstrip())
            i += 2
            while i < len(lines):
                line = lines[i]
                if i + 1 < len(lines) and set(lines[i + 1].strip()) == {"-"}:
                    break  # the title of the next section
                if line.strip() and len(line) - len(line.lstrip()) == indent:
                    head = line.strip().split(" : ")[0].rstrip(":")
                    names |= {n.strip().lstrip("*") for n in head.split(",")}
                i += 1
    return names


def _parameters(fn) -> list[str]:
    try:
        sig = inspect.signature(fn)
    except (TypeError, ValueError):
        return []
    return [n for n, p in sig.parameters.items() if n not in ("self", "cls")]


def _public_callables():
    """(label, callable, docstring that must document its parameters)."""
    seen = set()
    for name in PUBLIC_MODULES:
        module = importlib.import_module(name)
        for attr in getattr(module, "__all__", ()):
            obj = getattr(module, attr)
            if id(obj) in seen or inspect.ismodule(obj) or not callable(obj):
                continue
            seen.add(id(obj))
            if inspect.isclass(obj):
                if not obj.__module__.startswith("robustrel"):
                    continue
                init = obj.__dict__.get("__init__")
                protocol = getattr(obj, "_is_protocol", False)  # an interface: no constructor
                if init is not None and not hasattr(init, "__wrapped__") and not protocol:
                    yield f"{obj.__qualname__}()", init, (obj.__doc__, init.__doc__)
                for meth_name, meth in vars(obj).items():
                    if (meth_name.startswith("_") or not inspect.isfunction(meth)
                            or not meth.__doc__):
                        continue
                    yield f"{obj.__qualname__}.{meth_name}", meth, (meth.__doc__,)
            elif getattr(obj, "__module__", "").startswith("robustrel"):
                yield f"{name}.{attr}", obj, (obj.__doc__,)


def test_public_functions_document_their_parameters():
    missing = []
    for label, fn, docs in _public_callables():
        if not any(docs):
            missing.append(f"{label}: no docstring")
            continue
        want = _parameters(fn)
        have = _documented(*docs)
        lacking = [n for n in want if n not in have]
        if lacking:
            missing.append(f"{label}: {', '.join(lacking)}")
    assert not missing, "parameters not documented:\n" + "\n".join(missing)
