"""Names that read as what they are, and hostile problem files (issue 23, items 10 and 11).

A name (a parameter, a response, a sensor, a degree of freedom, a controller, a limit state) is
refused unless it prints, is its own NFKC form and folds to no other name of its collection:
Python reads ``𝑘`` (U+1D458 MATHEMATICAL ITALIC SMALL K) as ``k``, so a fixed spring pasted
from a PDF would otherwise become the random one.  Problem files are read in linear time,
may start with a byte-order mark, may not nest arrays deeper than a matrix needs, and may not
hold an empty gain, a Pade order whose realisation is unstable, or an expression that is
undefined where an analysis evaluates it.  Everything goes through the public API.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from problem_texts import SDOF_LQR

import robustrel as rr
from robustrel.cli import main
from robustrel.plugin import Backend

#: The paper's SDOF tendon structure under its LQR gains, with a stability limit state.
SDOF = SDOF_LQR + """
[limit_states.stability]
kind = "stability"
"""

#: Two stories: a random story spring k and a fixed one, written as the file says.
TWO_STORIES = """\
[parameters]
m1 = 10.0
m2 = 10.0
k = { distribution = "normal", mean = 8000.0, std = 800.0 }
FIXED = 6000.0
tau = { distribution = "normal", mean = 0.010, std = 0.001 }

[structure]
kind = "shear_building"
mass = ["m1", "m2"]
stiffness = ["k", "FIXED"]
damping = { kind = "modal", ratios = 0.02 }

[[structure.devices]]
kind = "active_brace"
lower = 0
upper = 1
stiffness = 2000.0

[delay]
parameter = "tau"

[controllers.p]
kind = "static_gain"
gain = [[-0.1, -0.01]]
sensors = ["v1", "v2"]

[limit_states.stability]
kind = "stability"
"""


@pytest.fixture
def no_analysis(monkeypatch):
    """Fails the test if any back-end is asked to analyse."""
    calls = []

    def spy(self, problem, *, seed=None):
        calls.append(problem.name)
        raise AssertionError(f"{self.name} analysed {problem.name} from a refused file")

    monkeypatch.setattr(Backend, "analyze", spy)
    return calls


def _write(tmp_path: Path, text: str, name: str = "problem.toml",
           encoding: str = "utf-8") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding=encoding)
    return path


def _issues(path: Path) -> list:
    with pytest.raises(rr.ModelError) as info:
        rr.load_problem_file(path)
    return list(info.value.issues)


def _checked(tmp_path: Path, text: str, capsys, no_analysis) -> tuple[list, str]:
    """A refused file's issues and what ``robustrel check`` wrote on standard error (exit 2)."""
    path = _write(tmp_path, text)
    issues = _issues(path)
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err
    assert no_analysis == []
    return issues, err


def _about(issues: list, key: str) -> list[str]:
    found = [i.message for i in issues if i.key == key]
    assert found, f"no issue about {key}: {[i.format() for i in issues]}"
    return found


def _line(text: str, snippet: str) -> int:
    return next(i + 1 for i, line in enumerate(text.splitlines()) if snippet in line)


# ------------------------------------------------------------------------------- names
def test_a_math_italic_k_beside_a_random_k_is_refused_not_read_as_k(tmp_path, capsys,
                                                                    no_analysis):
    text = TWO_STORIES.replace("FIXED", "\"\N{MATHEMATICAL ITALIC SMALL K}\"", 1).replace(
        '"FIXED"', '"\N{MATHEMATICAL ITALIC SMALL K}"')
    issues, err = _checked(tmp_path, text, capsys, no_analysis)
    param = _about(issues, 'parameters."\N{MATHEMATICAL ITALIC SMALL K}"')
    assert any("U+1D458 MATHEMATICAL ITALIC SMALL K" in m and "U+006B" in m and "write 'k'" in m
               for m in param)
    assert any("'k'" in m and "read as one name" in m for m in param)
    story = _about(issues, "structure.stiffness[1]")[0]
    assert "U+1D458" in story and "Python reads as 'k'" in story
    assert "U+1D458" in err
    # the same file with the fixed spring named plainly: two springs, one of them random
    pf = rr.load_problem_file(_write(tmp_path, TWO_STORIES, "plain.toml"))
    assert pf.space.random_names == ("k", "tau") and "FIXED" in pf.structure.parameter_names


def test_the_micro_sign_and_greek_mu_are_two_names_that_look_alike(tmp_path, capsys,
                                                                  no_analysis):
    text = SDOF.replace("k_c = 2124.0", "k_c = 2124.0\n\"\N{MICRO SIGN}\" = 1.0\n"
                                        "\"\N{GREEK SMALL LETTER MU}\" = 2.0")
    issues, _ = _checked(tmp_path, text, capsys, no_analysis)
    messages = " ".join(_about(issues, 'parameters."\N{MICRO SIGN}"'))
    assert "U+00B5 MICRO SIGN" in messages and "U+03BC GREEK SMALL LETTER MU" in messages
    with pytest.raises(rr.ModelError, match=r"U\+00B5 MICRO SIGN.*U\+03BC|U\+03BC.*U\+00B5"):
        rr.ParameterSpace({"\N{GREEK SMALL LETTER MU}": rr.normal(1.0, 0.1),
                           "\N{MICRO SIGN}": rr.normal(1.0, 0.1)})


@pytest.mark.parametrize("name, fragment", [
    ("\N{MATHEMATICAL ITALIC SMALL K}", "U+1D458 MATHEMATICAL ITALIC SMALL K"),
    ("\N{MICRO SIGN}", "U+00B5 MICRO SIGN"),
    ("\N{LATIN SMALL LIGATURE FI}x", "U+FB01 LATIN SMALL LIGATURE FI"),
    ("e\N{COMBINING ACUTE ACCENT}", "U+0301 COMBINING ACUTE ACCENT"),
    ("k\N{ZERO WIDTH SPACE}", "U+200B ZERO WIDTH SPACE"),
    ("k\n", "U+000A LINE FEED"),
    ("k\x1b", "U+001B ESCAPE"),
])
def test_a_parameter_name_that_does_not_read_as_itself_is_refused(name, fragment):
    with pytest.raises(rr.ModelError) as info:
        rr.ParameterSpace({name: rr.normal(1.0, 0.1)})
    assert fragment in str(info.value)
    with pytest.raises(rr.ModelError, match=re.escape(fragment)):
        rr.Parameter(name, rr.normal(1.0, 0.1))


def test_names_that_fold_to_one_are_refused_in_a_space():
    with pytest.raises(rr.ModelError, match=r"'k' and 'K' read as one name"):
        rr.ParameterSpace([rr.Parameter("k", rr.normal(1.0, 0.1)),
                           rr.Parameter("K", rr.normal(1.0, 0.1))])
    with pytest.raises(rr.ModelError, match=re.escape("U+03C2 GREEK SMALL LETTER FINAL SIGMA")):
        rr.ParameterSpace({"\N{GREEK SMALL LETTER SIGMA}": rr.normal(1.0, 0.1),
                           "\N{GREEK SMALL LETTER FINAL SIGMA}": rr.normal(1.0, 0.1)})
    assert rr.ParameterSpace({"k": rr.normal(1.0, 0.1), "k2": rr.normal(1.0, 0.1)}).n_random == 2


def test_a_name_written_in_an_expression_is_read_as_written(tmp_path, capsys, no_analysis):
    text = SDOF.replace('stiffness = ["k"]',
                        'stiffness = ["1.0 * \N{MATHEMATICAL ITALIC SMALL K}"]')
    issues, _ = _checked(tmp_path, text, capsys, no_analysis)
    message = _about(issues, "structure.stiffness[0]")[0]
    assert "U+1D458" in message and "write 'k'" in message


def test_a_controller_name_with_a_newline_and_an_escape_cannot_forge_a_row(tmp_path, capsys,
                                                                           no_analysis):
    text = SDOF.replace("[controllers.lqr]",
                        '[controllers."lqr\\n\\u001b[32mlqr  form  converged"]')
    issues, err = _checked(tmp_path, text, capsys, no_analysis)
    assert any("U+000A LINE FEED" in i.message for i in issues)
    assert "\x1b" not in err and len(err.strip().splitlines()) == len(issues)


@pytest.mark.parametrize("old, new, key, fragment", [
    ("[limit_states.stability]", '[limit_states."stab\\u0007"]',
     'limit_states."stab\\u0007"', "U+0007 BELL"),
    ("[controllers.lqr]", "[controllers.LQR]\nkind = \"static_gain\"\ngain = [-1.0, -0.07]\n"
     "sensors = [\"x\", \"v\"]\n\n[controllers.lqr]", "controllers.lqr", "read as one name"),
    ('sensors = ["x", "v"]', 'sensors = ["x", "v\\t"]', "controllers.lqr.sensors[1]",
     "U+0009 CHARACTER TABULATION"),
    ("[parameters]", 'title = "run\\u001b[2J"\n[parameters]', "title", "U+001B ESCAPE"),
    ('k = { distribution = "normal", mean = 7934.0, std = 793.4 }',
     'k = { distribution = "normal", mean = 7934.0, std = 793.4, unit = "N/m\\u001b" }',
     "parameters.k.unit", "U+001B ESCAPE"),
])
def test_names_and_labels_of_a_file_are_refused_at_their_key(tmp_path, capsys, no_analysis,
                                                             old, new, key, fragment):
    issues, _ = _checked(tmp_path, SDOF.replace(old, new), capsys, no_analysis)
    assert any(fragment in m for m in _about(issues, key))


def test_degree_of_freedom_labels_and_responses_read_as_what_they_are():
    with pytest.raises(rr.ModelError, match=re.escape("U+001B ESCAPE")):
        rr.ShearBuilding(1, dof_labels=["roof\x1b[1A"])
    with pytest.raises(rr.ModelError, match="given twice"):
        rr.ShearBuilding(mass=[1.0, 1.0], stiffness=["k1", "k2"], dof_labels=["a", "a"],
                         devices=[rr.ActiveTendon(1)])
    with pytest.raises(rr.ModelError, match=re.escape("U+000A LINE FEED")):
        rr.StaticGain([1.0], ["x\n"])
    with pytest.raises(rr.ModelError, match=re.escape("U+1D70F")):
        rr.Delay("\N{MATHEMATICAL ITALIC SMALL TAU}")
    with pytest.raises(rr.ModelError, match=re.escape("U+1D458")):
        rr.ActiveBrace(0, 1, stiffness="\N{MATHEMATICAL ITALIC SMALL K}")
    with pytest.raises(rr.ModelError, match=re.escape("U+1D458")):
        rr.Affine(**{"\N{MATHEMATICAL ITALIC SMALL K}": [[1.0]]})


# ------------------------------------------------------------------------ hostile files
def _big_linear(n: int, planted: str = "") -> str:
    """A valid file with an n-degree-of-freedom chain of springs, its three matrices written
    out in full with 16 significant digits; ``planted`` replaces the last damping entry."""
    def cell(v: float) -> str:
        return f"{v:.15e}"

    def matrix(f) -> str:
        return "[\n" + ",\n".join("  [" + ", ".join(f(i, j) for j in range(n)) + "]"
                                  for i in range(n)) + "\n]"

    def stiffness(i: int, j: int) -> str:
        if i == j == 0:
            return '"k1 + 1000.0"'
        if i == j:
            return cell(2000.0 if i < n - 1 else 1000.0)
        return cell(-1000.0 if abs(i - j) == 1 else 0.0)

    def damping(i: int, j: int) -> str:
        return planted if planted and i == j == n - 1 else cell(0.5 if i == j else 0.0)

    return f"""title = "chain"
[parameters]
k1 = {{ distribution = "normal", mean = 1000.0, std = 100.0, domain = "positive" }}
tau = {{ distribution = "normal", mean = 0.01, std = 0.001 }}

[structure]
kind = "linear"
mass = {matrix(lambda i, j: cell(2.0 + 0.001 * i if i == j else 0.0))}
stiffness = {matrix(stiffness)}
damping = {matrix(damping)}
actuators = [{", ".join("[1.0]" if i == 0 else "[0.0]" for i in range(n))}]

[delay]
parameter = "tau"

[controllers.p]
kind = "static_gain"
gain = [[-0.5]]
sensors = ["v1"]

[limit_states.stability]
kind = "stability"
"""


def _reads_the_big_file(tmp_path: Path, n: int, *, planted: bool = True) -> None:
    text = _big_linear(n)
    pf = rr.load_problem_file(_write(tmp_path, text, "big.toml"))
    p = {"k1": np.array([1100.0]), "tau": np.array([0.01])}
    M, C, K, _, _ = pf.structure.second_order(p)
    assert M.shape == (1, n, n) and np.allclose(np.diag(M[0]), 2.0 + 0.001 * np.arange(n))
    assert K[0, 0, 0] == 2100.0 and K[0, n - 1, n - 1] == 1000.0 and np.allclose(C[0],
                                                                                0.5 * np.eye(n))
    if not planted:
        return
    bad = _big_linear(n, planted='"c_missing"')
    issues = _issues(_write(tmp_path, bad, "bad.toml"))
    issue = next(i for i in issues if i.key == f"structure.damping[{n - 1}][{n - 1}]")
    assert issue.line == _line(bad, '"c_missing"') and "unknown name 'c_missing'" in issue.message


def test_a_large_matrix_is_read_with_the_line_of_its_last_entry(tmp_path):
    _reads_the_big_file(tmp_path, 120)  # about 1 MB


@pytest.mark.slow  # about 10 MB: some seconds, most of them the TOML parser's
def test_a_ten_megabyte_problem_file_is_checked_in_linear_time(tmp_path):
    assert len(_big_linear(380)) > 9.5e6
    _reads_the_big_file(tmp_path, 380, planted=False)  # (the line lookup was quadratic)


def test_a_byte_order_mark_at_the_start_is_skipped(tmp_path):
    plain = rr.load_problem_file(_write(tmp_path, SDOF, "plain.toml"))
    marked = rr.load_problem_file(_write(tmp_path, SDOF, "marked.toml", encoding="utf-8-sig"))
    assert marked.space.names == plain.space.names and list(marked.loops) == ["lqr"]
    assert main(["check", str(tmp_path / "marked.toml")]) == 0


def test_a_byte_order_mark_inside_the_file_is_named(tmp_path):
    text = SDOF.replace("[structure]", "\ufeff[structure]")
    issue = _issues(_write(tmp_path, text))[0]
    assert "U+FEFF" in issue.message and "byte-order mark" in issue.message
    assert issue.line == _line(text, "[structure]")


@pytest.mark.parametrize("depth", [4, 600])
def test_arrays_nested_deeper_than_a_matrix_needs_are_refused(tmp_path, depth):
    text = SDOF.replace("gain = [-1.0969, -0.07169]",
                        "gain = " + "[" * depth + "1.0" + "]" * depth)
    issues = _issues(_write(tmp_path, text))
    assert len(issues) == 1 and "nested more than 3 deep" in issues[0].message
    assert issues[0].key.startswith("controllers.lqr.gain")
    assert issues[0].line == _line(text, "gain = ")


def test_an_empty_gain_says_it_is_empty_and_what_shape_it_needs(tmp_path, capsys, no_analysis):
    issues, _ = _checked(tmp_path, SDOF.replace("gain = [-1.0969, -0.07169]", "gain = [[]]"),
                         capsys, no_analysis)
    message = _about(issues, "controllers.lqr.gain")[0]
    assert "is empty" in message and "(actuators, 2)" in message and "x, v" in message
    assert "row 0 has 0 entries" not in message


def test_a_pade_order_whose_realisation_is_unstable_is_refused(tmp_path, capsys, no_analysis):
    text = SDOF.replace('parameter = "tau"', 'parameter = "tau"\norder = 100')
    issues, _ = _checked(tmp_path, text, capsys, no_analysis)
    message = _about(issues, "delay.order")[0]
    assert "100" in message and "unstable" in message
    with pytest.raises(rr.ModelError, match="Pade order 100 is above"):
        rr.Delay("tau", order=100)


def test_an_expression_undefined_in_the_tail_is_refused_naming_the_region(tmp_path, capsys,
                                                                         no_analysis):
    text = SDOF.replace('stiffness = ["k"]', 'stiffness = ["k + 0*sqrt(k - 6500)"]')
    issues, _ = _checked(tmp_path, text, capsys, no_analysis)
    message = _about(issues, "structure.stiffness[0]")[0]
    assert "undefined (NaN)" in message and "k below about 6500" in message
    assert "domain = [6500, inf]" in message


def test_an_expression_restricted_to_its_domain_is_accepted(tmp_path):
    text = SDOF.replace('stiffness = ["k"]', 'stiffness = ["k + 0*sqrt(k - 6500)"]').replace(
        "std = 793.4 }", 'std = 793.4, domain = [6500, inf] }')
    pf = rr.load_problem_file(_write(tmp_path, text))
    result = rr.analyze(pf.problem("lqr", "stability"), "mcs", max_samples=2000,
                        batch_size=1000, seed=1)
    assert np.isfinite(result.failure_probability)


def test_an_expression_undefined_beyond_the_probe_fails_loudly_where_it_is_evaluated(tmp_path):
    text = SDOF.replace('stiffness = ["k"]', 'stiffness = ["k + 0*sqrt(k - 600)"]')
    pf = rr.load_problem_file(_write(tmp_path, text))  # k = 600 is 9.2 deviations down
    point = {"m": 16.69, "c": 9.02, "k": 590.0, "tau": 0.02, "k_c": 2124.0, "alpha": 36.0}
    with pytest.raises(rr.ModelError) as info:
        pf.loops["lqr"].matrices(point)
    message = str(info.value)
    assert "'k + 0*sqrt(k - 600)' of structure.stiffness[0] is undefined (NaN) at k = 590" \
        in message


def test_a_fixed_mass_of_zero_is_refused_at_its_key(tmp_path, capsys, no_analysis):
    text = SDOF.replace('m = { distribution = "normal", mean = 16.69, std = 1.669 }', "m = 0.0")
    issues, err = _checked(tmp_path, text, capsys, no_analysis)
    assert "is fixed at 0.0" in _about(issues, "parameters.m")[0] and "> 0" in err
    assert "LinAlgError" not in err and "Singular matrix" not in err
