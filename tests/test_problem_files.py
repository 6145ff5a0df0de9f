"""Problem files: the paper's two files state the built-in problems exactly,
every kind of bad file is refused before anything is computed with its key and line, and
expressions are checked, never evaluated by Python."""

from __future__ import annotations

import builtins
from pathlib import Path

import numpy as np
import pytest

import robustrel as rr
from robustrel.cli import main
from robustrel.control import design
from robustrel.paper import spencer1994 as sp
from robustrel.plugin import Backend

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"
SDOF_FILE = EXAMPLES / "spencer1994_sdof.toml"
THREEDOF_FILE = EXAMPLES / "spencer1994_3dof.toml"

#: A small valid file: the paper's SDOF structure under its LQR gains.
BASE = """\
title = "mini"
[parameters]
m = { distribution = "normal", mean = 16.69, std = 1.669 }
c = { distribution = "normal", mean = 9.02, std = 0.902 }
k = { distribution = "normal", mean = 7934.0, std = 793.4 }
tau = { distribution = "normal", mean = 0.020, std = 0.002 }
k_c = 2124.0
alpha = 36.0

[structure]
kind = "shear_building"
mass = ["m"]
damping = ["c"]
stiffness = ["k"]

[[structure.devices]]
kind = "active_tendon"
floor = 1

[delay]
parameter = "tau"
order = 3

[controllers.lqr]
kind = "static_gain"
gain = [-1.0969, -0.07169]
sensors = ["x", "v"]

[limit_states.stability]
kind = "stability"

[backends.form]
sample_check = 0
"""

#: A two-degree-of-freedom M/C/K structure with matrix entries that are expressions.
LINEAR = """\
[parameters]
m1 = { distribution = "normal", mean = 2.0, std = 0.2, domain = "positive" }
m2 = 1.5
k1 = { distribution = "lognormal", mean = 1000.0, std = 100.0 }
k2 = { distribution = "uniform", low = 800.0, high = 1200.0 }

[structure]
kind = "linear"
mass = [["m1", 0.0],
        [0.0, "m2"]]
stiffness = [["k1 + k2", "-k2"],
             ["-k2", "k2"]]
damping = { kind = "rayleigh", a0 = 0.1, a1 = 0.001 }
actuators = [[1.0],
             [0.0]]

[controllers.p]
kind = "static_gain"
gain = [[10.0, 0.0, 1.0, 0.0]]
sensors = ["x1", "x2", "v1", "v2"]

[limit_states.rms]
kind = "rms_response"
output = "x2"
threshold = 0.05

[backends.form]
"""


def _write(tmp_path: Path, text: str, name: str = "case.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _line(text: str, snippet: str, nth: int = 1) -> int:
    """The 1-based line of the nth line of ``text`` containing ``snippet``."""
    hits = [i + 1 for i, line in enumerate(text.splitlines()) if snippet in line]
    return hits[nth - 1]


def _points(space: rr.ParameterSpace, n: int = 6, seed: int = 1) -> dict[str, np.ndarray]:
    u = np.random.default_rng(seed).standard_normal((n, space.n_random))
    return space.as_mapping(space.to_physical(u))


@pytest.fixture
def no_analysis(monkeypatch):
    """Fails the test if any back-end is asked to analyse."""
    calls = []

    def spy(self, problem, *, seed=None):
        calls.append((self.name, problem.name))
        raise AssertionError(f"{self.name} analysed {problem.name} from a refused file")

    monkeypatch.setattr(Backend, "analyze", spy)
    return calls


def refused(tmp_path: Path, text: str, capsys, no_analysis) -> list:
    """The issues of a refused file, checked through ``robustrel run`` (exit 2, every issue one
    line on standard error, no back-end called) and ``load_problem_file``."""
    path = _write(tmp_path, text)
    with pytest.raises(rr.ModelError) as info:
        rr.load_problem_file(path)
    issues = list(info.value.issues)
    assert main(["run", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == len(issues)
    for line, issue in zip(err, issues, strict=True):
        assert line.startswith(f"robustrel: error: {path}:{issue.line}: {issue.key}: ")
    assert no_analysis == []
    return issues


def _one(issues: list, key: str):
    found = [i for i in issues if i.key == key]
    assert found, f"no issue about {key}: {[i.format() for i in issues]}"
    return found[0]


# ------------------------------------------------------------------- the paper's two files
def test_the_sdof_file_states_the_builtin_problems_exactly():
    pf = rr.load_problem_file(SDOF_FILE)
    assert [c for c in pf.controllers] == list(sp.SDOF_CONTROLLERS)
    assert list(pf.limit_states) == list(sp.SDOF_LIMIT_STATES)
    assert list(pf.backends) == ["form", "sorm"]
    p = _points(sp.sdof_space())
    for c in sp.SDOF_CONTROLLERS:
        ours, theirs = pf.loops[c].assemble(p), sp.sdof_loop(c).assemble(p)
        np.testing.assert_array_equal(ours.A, theirs.A)
        np.testing.assert_array_equal(ours.E, theirs.E)
        np.testing.assert_array_equal(ours.U, theirs.U)
        assert pf.loops[c].domains == sp.sdof_loop(c).domains
    assert pf.space.names == sp.sdof_space().names


def test_the_sdof_file_reproduces_the_builtin_form_and_sorm_answers():
    """Every (controller, limit state) with FORM and SORM, without the check sample (the
    answer's own search is compared; the check sample would only double the time)."""
    pf = rr.load_problem_file(SDOF_FILE)
    assert len(pf.problems) == 9
    for (c, ls), problem in pf.problems.items():
        for method in ("form", "sorm"):
            ours = rr.analyze(problem, method, seed=pf.seed, sample_check=0)
            ref = rr.analyze(sp.sdof_problem(c, ls), method, seed=0, sample_check=0)
            assert ours.status == ref.status == "converged", (c, ls, method)
            assert ours.beta == pytest.approx(ref.beta, rel=1e-9), (c, ls, method)
            assert ours.failure_probability == pytest.approx(ref.failure_probability,
                                                              rel=1e-9), (c, ls, method)


def test_the_3dof_file_designs_the_builtin_controllers():
    pf = rr.load_problem_file(THREEDOF_FILE)
    p = _points(sp.threedof_space())
    for c in sp.THREEDOF_CONTROLLERS:
        ours, theirs = pf.loops[c].assemble(p), sp.threedof_loop(c).assemble(p)
        np.testing.assert_array_equal(ours.A, theirs.A)
        np.testing.assert_array_equal(ours.E, theirs.E)
        for ls in sp.THREEDOF_LIMIT_STATES:
            mine = pf.problem(c, ls).limit_state
            ref = sp.threedof_problem(c, ls).limit_state
            assert type(mine) is type(ref)
            assert getattr(mine, "threshold", None) == getattr(ref, "threshold", None)
            assert getattr(mine, "output", None) == getattr(ref, "output", None)


def _relative(a: rr.ReliabilityResult, b: rr.ReliabilityResult) -> float:
    return max(abs(a.beta - b.beta) / abs(b.beta),
               abs(a.failure_probability - b.failure_probability) / b.failure_probability)


@pytest.mark.slow  # 36 analyses of the three-story loops, about a minute
def test_the_3dof_file_reproduces_the_builtin_form_and_sorm_answers():
    """To 1e-9 relative in p and beta, every (controller, limit state, method)."""
    pf = rr.load_problem_file(THREEDOF_FILE)
    for (c, ls), problem in pf.problems.items():
        for method in ("form", "sorm"):
            ours = rr.analyze(problem, method, seed=pf.seed, sample_check=0)
            ref = rr.analyze(sp.threedof_problem(c, ls), method, seed=0, sample_check=0)
            assert ours.status == ref.status, (c, ls, method)
            assert _relative(ours, ref) <= 1e-9, (c, ls, method)


def test_check_prints_one_line_and_exits_0(capsys):
    assert main(["check", str(SDOF_FILE)]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert len(out) == 1 and "ok" in out[0] and "9 problem(s)" in out[0]


# ------------------------------------------------------------------- refused files
def test_an_unknown_key_is_named_with_its_line(tmp_path, capsys, no_analysis):
    text = BASE.replace('kind = "shear_building"', 'kind = "shear_building"\nstiffnes = ["k"]')
    text = text.replace('title = "mini"', 'title = "mini"\ncolour = "red"')
    issues = refused(tmp_path, text, capsys, no_analysis)
    issue = _one(issues, "structure.stiffnes")
    assert issue.line == _line(text, "stiffnes =")
    assert "did you mean 'stiffness'" in issue.message
    assert _one(issues, "colour").line == 2


def test_a_negative_standard_deviation_is_named(tmp_path, capsys, no_analysis):
    text = BASE.replace("std = 793.4", "std = -793.4")
    issue = _one(refused(tmp_path, text, capsys, no_analysis), "parameters.k.std")
    assert issue.line == _line(text, "std = -793.4")
    assert ">= 0" in issue.message


def test_a_matrix_of_the_wrong_shape_is_named(tmp_path, capsys, no_analysis):
    text = LINEAR.replace('             ["-k2", "k2"]]', '             ["-k2", "k2"],\n'
                                                       '             [1.0, 2.0]]')
    issue = _one(refused(tmp_path, text, capsys, no_analysis), "structure.stiffness")
    assert issue.line == _line(text, "stiffness = ")
    assert "(3, 2)" in issue.message and "(2, 2)" in issue.message
    ragged = LINEAR.replace('[0.0, "m2"]]', '[0.0, "m2", 1.0]]')
    issue = _one(refused(tmp_path, ragged, capsys, no_analysis), "structure.mass[1]")
    assert issue.line == _line(ragged, '[0.0, "m2", 1.0]]')


def test_a_controller_that_does_not_fit_the_structure_is_named(tmp_path, capsys, no_analysis):
    two_rows = BASE.replace("gain = [-1.0969, -0.07169]",
                            "gain = [[-1.0969, -0.07169], [1.0, 2.0]]")
    issue = _one(refused(tmp_path, two_rows, capsys, no_analysis), "controllers.lqr.gain")
    assert issue.line == _line(two_rows, "gain = ")
    assert "2 outputs" in issue.message and "1 actuator channel" in issue.message
    three_columns = BASE.replace("gain = [-1.0969, -0.07169]", "gain = [-1.0969, -0.07169, 1]")
    issue = _one(refused(tmp_path, three_columns, capsys, no_analysis), "controllers.lqr.gain")
    assert "3 columns" in issue.message
    sensor = BASE.replace('sensors = ["x", "v"]', 'sensors = ["x", "w"]')
    issue = _one(refused(tmp_path, sensor, capsys, no_analysis), "controllers.lqr.sensors[1]")
    assert issue.line == _line(sensor, 'sensors = ["x", "w"]') and "'w'" in issue.message


def test_an_unknown_backend_or_option_is_named(tmp_path, capsys, no_analysis):
    text = BASE.replace("sample_check = 0", "sample_check = 0\nbogus = 1\nmax_iterations = "
                        "\"many\"\n\n[backends.nope]\n")
    issues = refused(tmp_path, text, capsys, no_analysis)
    assert _one(issues, "backends.form.bogus").line == _line(text, "bogus = 1")
    assert _one(issues, "backends.form.max_iterations").line == _line(text, "max_iterations")
    issue = _one(issues, "backends.nope")
    assert issue.line == _line(text, "[backends.nope]") and "registered back-ends" in issue.message


def test_a_correlation_matrix_that_is_not_positive_definite_is_named(tmp_path, capsys,
                                                                     no_analysis):
    text = BASE.replace("[structure]", '[correlation]\npairs = [["m", "k", 0.9], '
                        '["k", "c", 0.9],\n         ["m", "c", -0.9]]\n\n[structure]')
    issue = _one(refused(tmp_path, text, capsys, no_analysis), "correlation.pairs")
    assert issue.line == _line(text, "pairs = ")
    assert "not positive definite" in issue.message
    fixed = rr.load_problem_file(_write(tmp_path, text.replace("-0.9", "0.8"), "fixed.toml"))
    R = fixed.space.correlation
    assert R[0, 2] == R[2, 0] == 0.9 and R[0, 1] == 0.8  # over m, c, k, tau


def test_an_expression_naming_an_unknown_parameter_is_named(tmp_path, capsys, no_analysis):
    text = LINEAR.replace('[0.0, "m2"]]', '["mm", "m2"]]')
    issue = _one(refused(tmp_path, text, capsys, no_analysis), "structure.mass[1][0]")
    assert issue.line == _line(text, '["mm", "m2"]]')
    assert "unknown name 'mm'" in issue.message


@pytest.mark.parametrize("expression, what", [
    ("__import__('os').system('echo hacked')", "call"),
    ("eval('1 + 1')", "call"),
    ("open('/etc/passwd')", "call"),
    ("m1.real", "Attribute"),
    ("(1).__class__", "Attribute"),
    ("m1.__class__.__bases__", "Attribute"),
    ("__builtins__", "unknown name '__builtins__'"),
    ("_m1", "unknown name '_m1'"),
    ("[m1][0]", "Subscript"),
    ("lambda: 0", "Lambda"),
    ("sqrt(m1, m1)", "call"),
])
def test_an_expression_that_calls_or_reaches_an_attribute_is_refused(tmp_path, capsys,
                                                                     no_analysis, expression,
                                                                     what):
    text = LINEAR.replace('"k1 + k2"', f'"{expression}"')  # (a basic TOML string)
    issue = _one(refused(tmp_path, text, capsys, no_analysis), "structure.stiffness[0][0]")
    assert issue.line == _line(text, "stiffness = ")
    assert what in issue.message


def test_a_toml_syntax_error_names_its_line(tmp_path, capsys, no_analysis):
    text = BASE.replace("order = 3", "order = = 3")
    issues = refused(tmp_path, text, capsys, no_analysis)
    assert len(issues) == 1 and issues[0].key == "TOML syntax"
    assert issues[0].line == _line(text, "order = = 3") and "column" in issues[0].message


@pytest.mark.parametrize("old, new, key", [
    ("std = 793.4", 'std = "big"', "parameters.k.std"),
    ("order = 3", "order = 2.5", "delay.order"),
    ('sensors = ["x", "v"]', "sensors = 3", "controllers.lqr.sensors"),
    ('mass = ["m"]', 'mass = "m"', "structure.mass"),
    ("floor = 1", "floor = 2", "structure.devices[0].floor"),
    ('kind = "stability"', 'kind = "stabilty"', "limit_states.stability.kind"),
    ("sample_check = 0", "sample_check = -1", "backends.form.sample_check"),
    ('title = "mini"', "title = 3\nseed = -2", "seed"),
])
def test_wrong_types_and_values_are_named(tmp_path, capsys, no_analysis, old, new, key):
    text = BASE.replace(old, new)
    issue = _one(refused(tmp_path, text, capsys, no_analysis), key)
    assert issue.line == _line(text, new.splitlines()[-1])


def test_every_error_of_a_file_is_reported_at_once(tmp_path, capsys, no_analysis):
    text = (BASE.replace("std = 793.4", "std = -1.0").replace("order = 3", "order = 0")
            .replace('sensors = ["x", "v"]', 'sensors = ["x", "v"]\nfeedback = "sideways"'))
    keys = {i.key for i in refused(tmp_path, text, capsys, no_analysis)}
    assert {"parameters.k.std", "delay.order", "controllers.lqr.feedback"} <= keys


def test_a_random_parameter_nothing_reads_is_named(tmp_path, capsys, no_analysis):
    text = BASE.replace("k_c = 2124.0", 'k_c = 2124.0\nzeta = { distribution = "normal", '
                        "mean = 1.0, std = 0.1 }")
    issue = _one(refused(tmp_path, text, capsys, no_analysis), "parameters.zeta")
    assert issue.line == _line(text, "zeta = ")


def test_an_rms_limit_state_unstable_at_the_mean_is_named(tmp_path, capsys, no_analysis):
    text = BASE.replace("gain = [-1.0969, -0.07169]", "gain = [-1.0969, 5.0]").replace(
        '[limit_states.stability]\nkind = "stability"',
        '[limit_states.effort]\nkind = "rms_control"\nthreshold = 0.05')
    issue = _one(refused(tmp_path, text, capsys, no_analysis), "limit_states.effort")
    assert "unstable at the mean" in issue.message


# ------------------------------------------------------------------- matrices and expressions
def test_affine_entries_make_an_affine_matrix_equal_to_the_hand_built_structure(tmp_path):
    pf = rr.load_problem_file(_write(tmp_path, LINEAR))
    s = pf.structure
    assert isinstance(s.mass, rr.Affine) and isinstance(s.stiffness, rr.Affine)
    hand = rr.LinearStructure(
        rr.Affine(m1=[[1, 0], [0, 0]], m2=[[0, 0], [0, 1]]),
        rr.Affine(k1=[[1, 0], [0, 0]], k2=[[1, -1], [-1, 1]]), [[1.0], [0.0]],
        damping=rr.RayleighDamping(0.1, 0.001))
    p = _points(pf.space)
    for a, b in zip(s.matrices(p), hand.matrices(p), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-14, atol=0)
    assert s.domains["m1"] == rr.Domain(lower=0.0, lower_open=True, what="m1")
    assert pf.space["k1"].distribution.dist.name == "lognorm"


def test_other_entries_are_evaluated_over_the_batch_without_eval(tmp_path, monkeypatch):
    text = LINEAR.replace('"k1 + k2"', '"k1 * sqrt(k2 / 1000) + k2"')
    seen: list[str] = []
    for name in ("eval", "exec"):  # (ast.parse compiles to a tree only: not spied on)
        real = getattr(builtins, name)

        def spy(*args, _real=real, **kwargs):
            seen.append(str(args[0])[:80])
            return _real(*args, **kwargs)

        monkeypatch.setattr(builtins, name, spy)
    pf = rr.load_problem_file(_write(tmp_path, text))
    p = _points(pf.space, n=7)
    K = pf.structure.second_order(p)[2]
    monkeypatch.undo()
    assert not any("k1" in s or "sqrt" in s for s in seen), seen
    assert not isinstance(pf.structure.stiffness, rr.Affine)
    assert K.shape == (7, 2, 2)
    np.testing.assert_allclose(K[:, 0, 0], p["k1"] * np.sqrt(p["k2"] / 1000) + p["k2"],
                               rtol=1e-14)
    np.testing.assert_allclose(K[:, 0, 1], -p["k2"], rtol=1e-14)


def test_devices_recipes_and_other_controllers_build(tmp_path):
    """A five-story shear building with Rayleigh damping and a mass driver, under an LQR
    design, a state-space and a transfer-function controller with two sensors."""
    text = """\
[parameters]
m = { distribution = "normal", mean = 100.0, std = 5.0 }
k = { distribution = "normal", mean = 1.0e5, std = 1.0e4 }
m_d = 3.0
[structure]
kind = "shear_building"
mass = ["m", "m", "m"]
stiffness = ["k", "k", "0.9 * k"]
damping = { kind = "rayleigh", a0 = 0.2, a1 = 0.0005 }
[[structure.devices]]
kind = "active_mass_driver"
floor = 3
mass = "m_d"
stiffness = 500.0
damping = 20.0
[controllers.design]
kind = "lqr"
gamma = 1.0e-4
control_weight = 1.0
[controllers.ss]
kind = "state_space"
A = [[-50.0]]
B = [[1.0, 0.0]]
C = [[20.0]]
D = [[0.0, 0.05]]
sensors = ["a3", "v3"]
[controllers.tf]
kind = "transfer_function"
numerators = [[20.0], [0.05, 2.5]]
denominator = [1.0, 50.0]
sensors = ["a3", "v3"]
[limit_states.drift]
kind = "rms_response"
output = "x3"
threshold = { design = 1.0, ss = 1.0, tf = 1.0 }
spectral_density = 1.0e-3
[limit_states.stroke]
kind = "rms_response"
output = "s1"
threshold = 1.0
controllers = ["design"]
[backends.form]
"""
    pf = rr.load_problem_file(_write(tmp_path, text))
    s = pf.structure
    assert s.n_total_dof == 4 and s.dof_labels[-1] == "AMD on 3"
    assert set(pf.problems) == {("design", "drift"), ("ss", "drift"), ("tf", "drift"),
                                ("design", "stroke")}
    means = dict(zip(pf.space.names, pf.space.means, strict=True))
    hand = design.lqr(s, means, gamma=1e-4, control_weight=1.0)
    np.testing.assert_array_equal(pf.controllers["design"].realization().D,
                                  hand.realization().D)
    p = _points(pf.space)
    g_ss = pf.controllers["ss"].system()
    g_tf = pf.controllers["tf"].system()
    for w in (0.5, 5.0, 50.0):
        np.testing.assert_allclose(g_ss(1j * w), g_tf(1j * w), rtol=1e-10)
    K = s.second_order(p)[2]
    np.testing.assert_allclose(K[:, 2, 2], 0.9 * p["k"] + 500.0, rtol=1e-14)


STATE_SPACE = BASE.replace("""[structure]
kind = "shear_building"
mass = ["m"]
damping = ["c"]
stiffness = ["k"]

[[structure.devices]]
kind = "active_tendon"
floor = 1
""", """[structure]
kind = "state_space"
A = [[0.0, 1.0],
     ["-k / m", "-c / m"]]
B = [[0.0],
     ["-4 * k_c * cos(alpha * 3.141592653589793 / 180) / m"]]
E = [[0.0],
     [-1.0]]
outputs = { x = [1.0, 0.0], v = { row = [0.0, 1.0] }, f = { row = [0, 0], feedthrough = [2.0] } }
""")


def test_a_state_space_structure_states_the_sdof_loop(tmp_path):
    pf = rr.load_problem_file(_write(tmp_path, STATE_SPACE))
    assert isinstance(pf.structure, rr.StateSpaceStructure)
    assert {"x", "v", "f", "z1", "z2"} <= set(pf.structure.output_names)
    p = _points(sp.sdof_space())
    ours, theirs = pf.loops["lqr"].assemble(p), sp.sdof_loop("lqr").assemble(p)
    np.testing.assert_allclose(ours.A, theirs.A, rtol=1e-13, atol=1e-10)
    np.testing.assert_allclose(ours.E, theirs.E, rtol=1e-13, atol=0)
    C, D = pf.structure.outputs(p, ["f"])
    assert np.all(C == 0) and np.all(D == 2.0)
    ref = rr.analyze(sp.sdof_problem("lqr", "stability"), "form", sample_check=0)
    got = rr.analyze(pf.problem("lqr", "stability"), "form", sample_check=0)
    assert got.beta == pytest.approx(ref.beta, rel=1e-6)


def test_a_state_space_row_of_the_wrong_length_is_named(tmp_path, capsys, no_analysis):
    text = STATE_SPACE.replace("x = [1.0, 0.0]", "x = [1.0, 0.0, 3.0]")
    issue = _one(refused(tmp_path, text, capsys, no_analysis), "structure.outputs.x")
    assert issue.line == _line(text, "outputs = ") and "2 entries" in issue.message


def test_the_amd_file_states_the_builders_problem():
    from robustrel.examples import amd_building as ab

    pf = rr.load_problem_file(EXAMPLES / "amd_building.toml")
    assert pf.space.names == ab.space().names
    assert list(pf.backends) == ["sorm", "is"]
    p = _points(ab.space(), n=8, seed=3)
    ours, theirs = pf.loops["lqg"].assemble(p), ab.loop().assemble(p)
    scale = np.abs(theirs.A).max()
    np.testing.assert_allclose(ours.A, theirs.A, rtol=1e-12, atol=1e-12 * scale)
    np.testing.assert_allclose(ours.E, theirs.E, rtol=1e-12, atol=0)
    assert pf.loops["lqg"].domains == ab.loop().domains
    for name in ab.LIMIT_STATES:
        mine, ref = pf.problem("lqg", name).limit_state, ab.limit_state(name)
        assert type(mine) is type(ref)
        for attr in ("output", "threshold", "spectral_density"):
            assert getattr(mine, attr, None) == getattr(ref, attr, None), (name, attr)


def test_lines_are_told_through_comments_quotes_and_multi_line_values(tmp_path, capsys,
                                                                     no_analysis):
    text = LINEAR.replace('[parameters]', '''description = """
a [table] = "in a string"
"""
[parameters]  # [not.a.header]''').replace(
        'stiffness = [["k1 + k2", "-k2"],\n             ["-k2", "k2"]]',
        'stiffness = [  # a comment with [brackets] and "quotes"\n'
        '    ["k1 + k2", "-k2"],\n'
        '    # a row later:\n'
        '    [\'-k2\', "k2 * zz"],\n'
        ']')
    text = text.replace("m2 = 1.5", '"m2" = 1.5')
    issue = _one(refused(tmp_path, text, capsys, no_analysis), "structure.stiffness[1][1]")
    assert issue.line == _line(text, '"k2 * zz"')
    assert "unknown name 'zz'" in issue.message
