"""The public surface: ``robustrel.__all__`` in the groups the API reference shows (the
reference is generated from it, and names each entry once), every public module with an
``__all__`` of its own names, and documentation and examples that import public modules only.
"""

from __future__ import annotations

import ast
import importlib
import importlib.util
import inspect
import re
import types
import typing
from pathlib import Path

import pytest
from public_api import PLUGIN_MODULES, PUBLIC_MODULES

import robustrel

ROOT = Path(__file__).resolve().parent.parent


def _api_reference():
    path = ROOT / "docs" / "api_reference.py"
    spec = importlib.util.spec_from_file_location("api_reference", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_reference_names_every_public_name_once_in_its_group():
    ref = _api_reference()
    grouped = ref.groups(ref.package_source())
    names = [n for _, group in grouped for n in group]
    assert names == list(robustrel.__all__)  # the same names, in the same order
    assert all(group for _, group in grouped), grouped
    text = ref.markdown()
    blocks = re.findall(r"^::: robustrel\.(\w+)$", text, flags=re.M)
    assert blocks == names
    assert f"exports {len(robustrel.__all__)} names, in {len(grouped)} groups" in text
    assert [t for t, _ in grouped] == re.findall(r"^### (.+)$", text, flags=re.M)


def test_the_reference_page_holds_the_generated_section():
    ref = _api_reference()
    page = (ROOT / "docs" / "reference" / "api.md").read_text()
    assert page.count(ref.MARKER) == 1
    assert "::: robustrel." not in page.split("## `robustrel.control.design`")[0], (
        "the robustrel section is generated: list no name of it by hand")


@pytest.mark.parametrize("name", PUBLIC_MODULES + PLUGIN_MODULES)
def test_a_public_module_exports_its_own_names_only(name):
    module = importlib.import_module(name)
    assert hasattr(module, "__all__"), f"{name} has no __all__"
    for attr in module.__all__:
        obj = getattr(module, attr)  # every entry exists
        if isinstance(obj, types.ModuleType):  # one of robustrel's own (standard_normal)
            assert obj.__name__.startswith("robustrel."), f"{name}.__all__ exports {attr}"
            continue
        origin = getattr(obj, "__module__", None) or ""
        assert origin != "typing" and obj not in (typing.Any,), f"{name}.__all__: {attr}"
        if inspect.isclass(obj) or inspect.isfunction(obj):
            assert origin.startswith("robustrel"), f"{name}.__all__ exports {attr} of {origin}"


def _python_blocks(markdown: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", markdown, flags=re.S)


def _documents() -> list[tuple[str, str]]:
    """(label, Python source) of every code the docs, the README and the examples show."""
    out = [(str(p.relative_to(ROOT)), p.read_text())
           for p in sorted((ROOT / "examples").glob("*.py"))]
    for md in [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]:
        out += [(f"{md.relative_to(ROOT)} block {i + 1}", code)
                for i, code in enumerate(_python_blocks(md.read_text()))]
    return out


def _is_module(name: str) -> bool:
    try:
        return importlib.util.find_spec(name) is not None
    except ModuleNotFoundError:  # a name inside a module, not a module
        return False


def _robustrel_imports(source: str) -> list[str]:
    names = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            base = node.module
            names.append(base)
            # ``from robustrel.paper import spencer1994`` imports a module too
            names += [f"{base}.{a.name}" for a in node.names
                      if _is_module(f"{base}.{a.name}")] if base.startswith("robustrel") else []
    return [n for n in names if n.split(".")[0] == "robustrel"]


@pytest.mark.parametrize(("label", "source"), _documents(), ids=lambda v: v if len(v) < 60 else "")
def test_docs_and_examples_import_public_modules_only(label, source):
    for name in _robustrel_imports(source):
        assert not any(part.startswith("_") for part in name.split(".")), (
            f"{label} imports the private module {name}")
        if _is_module(name) and name not in PUBLIC_MODULES + PLUGIN_MODULES:
            # a package imported for one of its public modules (``from robustrel.paper import
            # spencer1994``) is fine; any other module is the implementation
            parents = [m for m in PUBLIC_MODULES + PLUGIN_MODULES if m.startswith(name + ".")]
            assert parents, f"{label} imports {name}, which is not a public module"


def test_the_public_surface_is_found_in_the_documents():
    """The scan above reads real imports (it would miss nothing by reading no code)."""
    imports = {n for _, src in _documents() for n in _robustrel_imports(src)}
    assert {"robustrel", "robustrel.control.design", "robustrel.plugin"} <= imports, imports
