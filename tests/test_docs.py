"""The tutorial and the README are executable: every ```python block runs, in order, in one
namespace per page; the tutorial's numbers are the ones its text states; the bash blocks name
real commands and files; the tutorial's problem file checks and states the same problem."""

from __future__ import annotations

import contextlib
import io
import re
import shlex
from pathlib import Path

import pytest

import robustrel
from robustrel.cli.commands import _parser

ROOT = Path(__file__).resolve().parents[1]
TUTORIAL = ROOT / "docs" / "tutorial.md"
README = ROOT / "README.md"


def _blocks(path: Path, lang: str) -> list[str]:
    return re.findall(rf"^```{lang}\n(.*?)^```", path.read_text(), flags=re.S | re.M)


def _run_page(path: Path) -> tuple[dict, str]:
    ns: dict = {"__name__": "__docs__"}
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        for block in _blocks(path, "python"):
            exec(compile(block, str(path), "exec"), ns)
    return ns, out.getvalue()


@pytest.fixture(scope="module")
def tutorial(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("tutorial")
    (toml,) = _blocks(TUTORIAL, "toml")
    (tmp / "two_story.toml").write_text(toml)  # the reader saves the file the page shows
    with contextlib.chdir(tmp):
        ns, printed = _run_page(TUTORIAL)
    return ns, printed, tmp


def test_tutorial_runs_and_sorm_lies_in_the_sampling_intervals(tutorial):
    ns, printed, _ = tutorial
    text = TUTORIAL.read_text()
    for name in ("sorm_stab", "sorm_drift", "is_stab", "is_drift"):
        assert ns[name].status == "converged", (name, ns[name].messages)
    for s, r in ((ns["sorm_stab"], ns["is_stab"]), (ns["sorm_drift"], ns["is_drift"])):
        assert 1e-3 <= s.failure_probability <= 1e-2
        lo, hi = r.ci
        assert lo <= s.failure_probability <= hi
        # the numbers the page states are the ones it computes
        assert f"p = {s.failure_probability:.3e}, beta = {s.beta:.3f}" in text
        assert f"{r.failure_probability:.3e} [{lo:.3e}, {hi:.3e}]" in text
    assert printed.count("inside: True") == 2
    assert max(ns["sorm_stab"].importance, key=ns["sorm_stab"].importance.get) == "tau"
    drift_at_mean = ns["drift_at_mean"][0, 0]
    assert f"about {drift_at_mean:.3f} in RMS" in text


def test_tutorial_problem_file_states_the_same_problem(tutorial):
    ns, _, tmp = tutorial
    assert ns["from_file"].failure_probability == pytest.approx(
        ns["sorm_stab"].failure_probability, rel=1e-9)
    from robustrel.cli import main

    out = io.StringIO()
    with contextlib.chdir(tmp), contextlib.redirect_stdout(out):
        assert main(["check", "two_story.toml"]) == 0
    assert out.getvalue().strip() in TUTORIAL.read_text().replace("\n", " ").replace("`", "")


def test_readme_python_blocks_run():
    blocks = _blocks(README, "python")
    assert blocks
    with contextlib.chdir(ROOT):
        ns, _ = _run_page(README)
    assert ns["result"].status == "converged"


def _commands(path: Path) -> list[list[str]]:
    cmds = []
    for block in _blocks(path, "bash"):
        for line in block.splitlines():
            line = line.split("#", 1)[0].strip()
            for part in filter(None, (p.strip() for p in line.split("&&"))):
                cmds.append(shlex.split(part))
    return cmds


@pytest.mark.parametrize("page", [TUTORIAL, README], ids=["tutorial", "README"])
def test_bash_blocks_name_real_commands_and_files(page):
    cmds = _commands(page)
    assert cmds
    parser = _parser()
    made = {"two_story.toml"}  # the file the tutorial has the reader save
    for argv in cmds:
        if argv[0] == "robustrel":
            args = parser.parse_args(argv[1:])  # exits (SystemExit) on an unknown command/option
            file = getattr(args, "file", None)
            if file is not None:
                assert file in made or (ROOT / file).is_file(), (page.name, argv)
        elif argv[:3] == ["python", "-m", "pip"]:
            assert argv[3] == "install"
            extras = re.fullmatch(r"\.\[(.*)\]", argv[-1])
            if extras:
                assert extras.group(1) == "all"
                assert "editable_mode=strict" in argv, (page.name, argv)  # see the README
        elif argv[:3] == ["python", "-m", "pytest"]:
            pass
        elif argv in (["python3", "-m", "venv", ".venv"], [".", ".venv/bin/activate"]):
            pass
        else:
            pytest.fail(f"{page.name}: unknown command {argv}")


def test_the_readme_starts_with_two_commands_that_make_the_venv():
    """On a fresh Debian only python3 exists and its Python is externally managed: each of the
    README's first two commands makes and activates a virtual environment before installing."""
    blocks = re.findall(r"```bash\n(.*?)```", README.read_text(), flags=re.S)[:2]
    assert len(blocks) == 2
    for block, last in zip(blocks, ("robustrel reproduce", "python -m pytest"), strict=True):
        steps = [s.strip() for s in block.strip().split("&&")]
        assert steps[:2] == ["python3 -m venv .venv", ". .venv/bin/activate"], steps
        assert steps[-1].startswith(last), steps


def test_backends_named_by_the_tutorial_are_registered():
    assert {"form", "sorm", "mcs", "is"} <= set(robustrel.backends())


def test_cli_reference_names_every_command_and_option():
    import argparse

    text = (ROOT / "docs" / "reference" / "cli.md").read_text()
    parser = _parser()
    (sub,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    for name, cmd in sub.choices.items():
        assert f"## `robustrel {name}`" in text, name
        for action in cmd._actions:
            for opt in action.option_strings:
                if opt not in ("-h", "--help"):
                    assert opt in text, (name, opt)
            if action.choices and not action.option_strings:
                for choice in action.choices:
                    assert choice in text, (name, choice)


def test_howto_compare_block_runs():
    with contextlib.chdir(ROOT):
        _run_page(ROOT / "docs" / "how-to" / "compare.md")


@pytest.mark.parametrize("backend", ["form", "sorm", "is", "mcs"])
def test_howto_pytest_fixture_example_passes(backend):
    ns, _ = _run_page(ROOT / "docs" / "how-to" / "pytest-fixture.md")
    from robustrel.reliability.registry import get_registry

    ns["test_every_backend_answers"](get_registry().create(backend))
