"""The layout of the package: folders named for what they hold, a short top level, a docstring
in every package saying what it holds and may import, every package installed, and the layer
contracts that ``lint-imports`` holds (kept by the code; broken on purpose in a copy, they fail).
"""

from __future__ import annotations

import ast
import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())

#: The most modules the top level of ``framework/`` may hold (``__init__`` and ``__main__`` too).
MAX_TOP_LEVEL_MODULES = 12


def _package_folders() -> list[Path]:
    """Every folder of ``framework/`` and ``plugins/`` (the template's too)."""
    out = []
    for top in ("framework", "plugins"):
        for folder in [ROOT / top, *sorted((ROOT / top).rglob("*"))]:
            if folder.is_dir() and folder.name != "__pycache__":
                out.append(folder)
    return out


def _dotted(folder: Path) -> str:
    rel = folder.relative_to(ROOT)
    if rel.parts[0] == "framework":
        return ".".join(("robustrel", *rel.parts[1:]))
    return ".".join(("robustrel", "plugins", *rel.parts[1:]))


def test_the_top_level_of_the_package_is_short():
    modules = sorted(p.name for p in (ROOT / "framework").glob("*.py"))
    assert len(modules) <= MAX_TOP_LEVEL_MODULES, modules


@pytest.mark.parametrize("folder", _package_folders(), ids=lambda p: str(p.relative_to(ROOT)))
def test_every_folder_says_what_it_holds(folder: Path):
    init = folder / "__init__.py"
    assert init.exists(), f"{folder.relative_to(ROOT)} has no __init__.py"
    doc = ast.get_docstring(ast.parse(init.read_text()))
    assert doc and len(doc.split()) >= 8, f"{init.relative_to(ROOT)}: no docstring of what it holds"


def test_the_architecture_map_is_short_and_names_every_folder():
    text = (ROOT / "docs" / "architecture.md").read_text()
    assert len(text.splitlines()) <= 200
    folders = [f for top in ("framework", "plugins") for f in (ROOT / top).rglob("*")
               if f.is_dir() and f.name != "__pycache__"]
    unnamed = [str(f.relative_to(ROOT)) for f in folders if f"{f.name}/" not in text]
    assert not unnamed, f"docs/architecture.md does not name {unnamed}"


def test_every_package_folder_is_installed():
    listed = set(PYPROJECT["tool"]["setuptools"]["packages"])
    folders = {_dotted(f) for f in _package_folders()}
    assert folders == listed, (f"not in pyproject's packages: {sorted(folders - listed)}; "
                               f"listed but no such folder: {sorted(listed - folders)}")


def test_the_contracts_are_the_three_asked_for_and_the_cycle_rule():
    contracts = {c["type"]: c for c in PYPROJECT["tool"]["importlinter"]["contracts"]}
    layers = contracts["layers"]["layers"]
    assert layers[0] == "robustrel.cli"
    assert "robustrel.uncertainty" in layers[-3]
    forbidden = [c for c in PYPROJECT["tool"]["importlinter"]["contracts"]
                 if c["type"] == "forbidden"]
    assert any(set(c["forbidden_modules"]) >= {"robustrel.plugins", "openturns", "chaospy"}
               for c in forbidden)
    assert any(c["source_modules"] == ["robustrel.plugins"] for c in forbidden)
    assert "acyclic_siblings" in contracts


# ---- lint-imports, on a copy of the installed layout ----------------------------------------

def _installed_copy(tmp: Path) -> Path:
    """``framework/`` as ``robustrel/`` with ``plugins/`` inside it (the installed layout), and
    the project's pyproject.toml beside it."""
    shutil.copytree(ROOT / "framework", tmp / "robustrel",
                    ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(ROOT / "plugins", tmp / "robustrel" / "plugins",
                    ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", tmp / "pyproject.toml")
    return tmp


def _lint_imports(tree: Path) -> subprocess.CompletedProcess[str]:
    exe = shutil.which("lint-imports", path=str(Path(sys.executable).parent)) or shutil.which(
        "lint-imports")
    if exe is None:
        pytest.fail("lint-imports is not installed: install the test extra (pip install -e "
                    "'.[test]'), which brings import-linter")
    env = {**os.environ, "PYTHONPATH": str(tree)}
    return subprocess.run([exe, "--no-cache"], cwd=tree, env=env, capture_output=True,
                          text=True, timeout=120)


def _add_import(tree: Path, module: str, line: str) -> None:
    path = tree / Path(*module.split(".")).with_suffix(".py")
    text = path.read_text()
    anchor = "from __future__ import annotations\n"
    assert anchor in text, path
    path.write_text(text.replace(anchor, anchor + "\n" + line + "\n", 1))


@pytest.fixture(scope="module")
def installed_copy(tmp_path_factory):
    return _installed_copy(tmp_path_factory.mktemp("layout"))


def test_the_code_keeps_every_contract(installed_copy):
    out = _lint_imports(installed_copy)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "4 kept, 0 broken" in out.stdout, out.stdout


@pytest.mark.parametrize(("module", "line", "contract"), [
    ("robustrel.uncertainty.distributions", "import robustrel.cli.commands",
     "Layers: an import points down"),
    ("robustrel.reliability.problem", "import robustrel.plugins.sampling",
     "The core never imports a plugin"),
    ("robustrel.reports.svg", "import openturns", "The core never imports a plugin"),
    ("robustrel.plugins.sampling", "import robustrel.reliability.results",
     "Plugins import only robustrel and robustrel.plugin"),
    ("robustrel.structures.devices", "import robustrel.structures.linear_structure",
     "No import cycles"),
], ids=["upward", "core-to-plugin", "core-to-openturns", "plugin-to-core", "cycle"])
def test_a_broken_contract_fails_lint_imports(tmp_path, module, line, contract):
    tree = _installed_copy(tmp_path)
    _add_import(tree, module, line)
    out = _lint_imports(tree)
    assert out.returncode != 0, out.stdout
    broken = out.stdout.split("Broken contracts")[-1]
    assert contract in broken, out.stdout
