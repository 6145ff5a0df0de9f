"""Python and problem files say the same thing the same way: a shear building with devices and
damping built in Python is the one a file states (the file's builder calls ShearBuilding), a
distribution's unit reaches where a file's does, the file's keys are the Python keywords, and
the public modules export only their own names."""

from __future__ import annotations

import inspect
import re
from pathlib import Path

import numpy as np
import pytest

import robustrel as rr
from robustrel.control import design
from robustrel.paper import spencer1994 as sp
from robustrel.problem_files.controls import CONTROLLER_KINDS, LIMIT_STATE_KINDS
from robustrel.problem_files.problem_file import ProblemFile, parse_problem_file
from robustrel.problem_files.schema import DISTRIBUTIONS
from robustrel.problem_files.state_space import STATE_SPACE_KEYS
from robustrel.problem_files.structure import DEVICES, STRUCTURE_KINDS
from robustrel.reports.html_content import parameter_rows

ROOT = Path(__file__).resolve().parent.parent

#: The parameters of the three cases: a TOML marginal and its mean (a parameter that a case's
#: structure does not read is written fixed, at its mean: a random one would be an error).
PARAMETERS = {
    "m1": ('{ distribution = "normal", mean = 100.0, std = 5.0, unit = "t" }', 100.0),
    "m2": ('{ distribution = "normal", mean = 100.0, std = 5.0, unit = "t" }', 100.0),
    "m3": ('{ distribution = "normal", mean = 90.0, std = 4.5, unit = "t" }', 90.0),
    "c1": ('{ distribution = "normal", mean = 40.0, std = 4.0 }', 40.0),
    "c2": ('{ distribution = "normal", mean = 40.0, std = 4.0 }', 40.0),
    "c3": ('{ distribution = "normal", mean = 30.0, std = 3.0 }', 30.0),
    "k1": ('{ distribution = "lognormal", mean = 1.2e5, std = 1.2e4, unit = "kN/m" }', 1.2e5),
    "k2": ('{ distribution = "lognormal", mean = 1.0e5, std = 1.0e4, unit = "kN/m" }', 1.0e5),
    "k3": ('{ distribution = "lognormal", mean = 0.8e5, std = 0.8e4, unit = "kN/m", '
           'domain = [1.0, inf] }', 0.8e5),
    "a1": ('{ distribution = "uniform", low = 4.0e-4, high = 6.0e-4 }', 5.0e-4),
    "m_d": ("3.0", 3.0),
    "k_d": ("800.0", 800.0),
    "k_b": ('{ distribution = "normal", mean = 2.0e4, std = 2.0e3 }', 2.0e4),
    "k_c": ("2124.0", 2124.0),
    "alpha": ("36.0", 36.0),
    "tau": ('{ distribution = "normal", mean = 0.02, std = 0.002, unit = "s" }', 0.02),
}


def _tail(channels: int) -> str:
    """A delay, a velocity feedback of the roof on every actuator channel, stability."""
    gain = ", ".join("[0.0, 0.0, 0.0, 0.0, 0.0, 1.0e-3]" for _ in range(channels))
    return f"""
[delay]
parameter = "tau"

[controllers.velocity]
kind = "static_gain"
gain = [{gain}]
sensors = ["x1", "x2", "x3", "v1", "v2", "v3"]

[limit_states.stability]
kind = "stability"
"""


#: Three stories, Rayleigh damping with a random coefficient, a mass driver on the roof and a
#: brace between floors 1 and 2, labelled floors.
RAYLEIGH = """
[structure]
kind = "shear_building"
mass = ["m1", "m2", "m3"]
stiffness = ["k1", "k2", "k3"]
damping = { kind = "rayleigh", a0 = 0.15, a1 = "a1" }
dof_labels = ["first", "second", "roof"]

[[structure.devices]]
kind = "active_mass_driver"
floor = 3
mass = "m_d"
stiffness = "k_d"
damping = 20.0

[[structure.devices]]
kind = "active_brace"
lower = 1
upper = 2
stiffness = "k_b"
angle = 30.0
"""

#: Story dashpots and story values that are numbers and expressions (affine and not), the
#: paper's tendon on floor 2.
STORIES = """
[structure]
kind = "shear_building"
mass = ["m1", "m2", 95.0]
stiffness = ["k1", "0.5 * k2 + 0.5 * k1", "k3 * sqrt(m3 / 90)"]
damping = ["c1", "c2", "c3"]

[[structure.devices]]
kind = "active_tendon"
floor = 2
"""

#: Modal damping, one ratio per mode, the default tendon on floor 1.
MODAL = """
[structure]
kind = "shear_building"
mass = ["m1", "m2", "m3"]
stiffness = ["k1", "k2", "k3"]
damping = { kind = "modal", ratios = [0.02, 0.03, 0.05] }

[[structure.devices]]
kind = "active_tendon"
floor = 1
"""


class _Sqrt:
    """``k3 * sqrt(m3 / 90)`` of a batch: a story value that is not affine."""

    parameter_names = ("k3", "m3")

    def __call__(self, p):
        return np.asarray(p["k3"]) * np.sqrt(np.asarray(p["m3"]) / 90)


def _python(case: str) -> rr.ShearBuilding:
    if case == "rayleigh":
        return rr.ShearBuilding(
            mass=["m1", "m2", "m3"], stiffness=["k1", "k2", "k3"],
            damping=rr.RayleighDamping(0.15, "a1"),
            devices=[rr.ActiveMassDriver(3, mass="m_d", stiffness="k_d", damping=20.0),
                     rr.ActiveBrace(1, 2, stiffness="k_b", angle=30.0)],
            dof_labels=["first", "second", "roof"],
            domains={"k3": rr.Domain(lower=1.0, what="k3")})
    if case == "stories":
        return rr.ShearBuilding(
            mass=["m1", "m2", 95.0],
            stiffness=["k1", rr.Affine(k2=[[0.5]], k1=[[0.5]]), _Sqrt()],
            damping=["c1", "c2", "c3"], devices=[rr.ActiveTendon(2)],
            domains={"k3": rr.Domain(lower=1.0, what="k3")})
    return rr.ShearBuilding(
        mass=["m1", "m2", "m3"], stiffness=["k1", "k2", "k3"],
        damping=rr.ModalDamping([0.02, 0.03, 0.05]), devices=[rr.ActiveTendon(1)],
        domains={"k3": rr.Domain(lower=1.0, what="k3")})


FILES = {"rayleigh": RAYLEIGH, "stories": STORIES, "modal": MODAL}


def _file(case: str) -> ProblemFile:
    """The case's problem file, parsed and built."""
    python = _python(case)
    read = {*python.parameter_names, "tau"}
    lines = [f"{n} = {spec if n in read else mean}"
             for n, (spec, mean) in PARAMETERS.items()]
    text = "[parameters]\n" + "\n".join(lines) + "\n" + FILES[case] + _tail(python.n_inputs)
    return parse_problem_file(text, f"{case}.toml")


def _batch(space: rr.ParameterSpace, n: int = 9) -> dict[str, np.ndarray]:
    return space.as_mapping(space.sample(n, np.random.default_rng(4))[1])


def _same(a: rr.ShearBuilding, b: rr.ShearBuilding, p: dict) -> None:
    """The two structures have the same matrices, entry for entry, and the same names."""
    check = np.testing.assert_array_equal
    for x, y in zip(a.second_order(p)[:4], b.second_order(p)[:4], strict=True):
        check(x, y)
    for x, y in zip(a.matrices(p), b.matrices(p), strict=True):
        check(x, y)
    for x, y in zip(a.outputs(p, a.output_names), b.outputs(p, b.output_names), strict=True):
        check(x, y)
    assert a.parameter_names == b.parameter_names
    assert a.domains == b.domains
    assert a.output_names == b.output_names and a.dof_labels == b.dof_labels
    assert a.physical(p)[0].tolist() == b.physical(p)[0].tolist()


@pytest.mark.parametrize("case", list(FILES))
def test_a_python_shear_building_is_the_files(case):
    pf = _file(case)
    assert type(pf.structure) is rr.ShearBuilding  # the file's builder calls ShearBuilding
    _same(_python(case), pf.structure, _batch(pf.space))


def test_story_values_that_are_expressions_stay_affine_where_they_can():
    pf = _file("stories")
    s = pf.structure
    assert isinstance(s.mass, rr.Affine) and isinstance(s.damping, rr.Affine)
    assert not isinstance(s.stiffness, rr.Affine)  # sqrt(m3 / 90): evaluated over the batch
    p = _batch(pf.space)
    K = s.second_order(p)[2]
    np.testing.assert_allclose(K[:, 2, 2], p["k3"] * np.sqrt(p["m3"] / 90), rtol=1e-14)
    np.testing.assert_allclose(K[:, 0, 0], p["k1"] + 0.5 * (p["k1"] + p["k2"]), rtol=1e-14)
    M = s.second_order(p)[0]
    assert np.all(M[:, 2, 2] == 95.0)


@pytest.mark.parametrize("n, file", [(1, "spencer1994_sdof.toml"), (3, "spencer1994_3dof.toml")])
def test_the_papers_building_is_its_files_bit_for_bit(n, file):
    pf = rr.load_problem_file(ROOT / "examples" / file)
    ours = rr.ShearBuilding(n)
    _same(ours, pf.structure, _batch(pf.space))
    sfx = [""] if n == 1 else [str(i + 1) for i in range(n)]
    spelled = rr.ShearBuilding(mass=[f"m{s}" for s in sfx], stiffness=[f"k{s}" for s in sfx],
                               damping=[f"c{s}" for s in sfx],
                               devices=[rr.ActiveTendon(1, stiffness="k_c", angle="alpha")])
    _same(ours, spelled, _batch(pf.space))


def test_shear_building_keywords_are_checked():
    with pytest.raises(rr.ModelError, match="mass and stiffness together"):
        rr.ShearBuilding(mass=["m1", "m2"])
    with pytest.raises(rr.ModelError, match="stiffness has 1 story values but mass has 2"):
        rr.ShearBuilding(mass=["m1", "m2"], stiffness=["k"], devices=[rr.ActiveTendon(1)])
    with pytest.raises(rr.ModelError, match="needs devices"):
        rr.ShearBuilding(mass=["m1", "m2"], stiffness=["k1", "k2"])
    with pytest.raises(rr.ModelError, match="not both"):
        rr.ShearBuilding(2, devices=[rr.ActiveTendon(1)], actuator_floor=2)
    with pytest.raises(rr.ModelError, match="n_stories = 3"):
        rr.ShearBuilding(3, mass=["m1", "m2"], stiffness=["k1", "k2"],
                         devices=[rr.ActiveTendon(1)])
    with pytest.raises(rr.ModelError, match=r"stiffness\[1\]"):
        rr.ShearBuilding(mass=["m1", "m2"], stiffness=["k1", "k 2"],
                         devices=[rr.ActiveTendon(1)])
    b = rr.ShearBuilding(mass=["m1", "m2"], stiffness=["k1", "k2"], devices=[rr.ActiveTendon(2)])
    assert b.damping is None and b.n_stories == 2 and b.actuator_floor is None


# ------------------------------------------------------------------------------------ units
UNIT_FILE = """\
[parameters]
x = { distribution = "normal", mean = 10.0, std = 1.5, unit = "kN" }
"""


@pytest.mark.parametrize("make", [
    lambda: rr.normal(10.0, 1.5, unit="kN"),
    lambda: rr.lognormal(10.0, 1.5, unit="kN"),
    lambda: rr.uniform(8.0, 12.0, unit="kN"),
    lambda: rr.truncated_normal(10.0, 1.5, 0.0, unit="kN"),
    lambda: rr.deterministic(10.0, unit="kN"),
    lambda: rr.marginal("normal", 10.0, 1.5, unit="kN"),
    lambda: rr.marginal("gumbel_r", 10.0, 1.5, unit="kN"),
    lambda: rr.normal(10.0, 0.0, unit="kN"),  # a zero spread: deterministic, the unit kept
], ids=["normal", "lognormal", "uniform", "truncated_normal", "deterministic", "marginal",
        "scipy", "fixed"])
def test_a_distributions_unit_reaches_where_a_files_does(make):
    from robustrel.problem_files.build import build_space
    from robustrel.problem_files.checks import Checker
    from robustrel.problem_files.schema import check_parameters
    from robustrel.problem_files.text import KeyLines, read_toml

    ck = Checker(KeyLines(UNIT_FILE))
    records = check_parameters(ck, read_toml(UNIT_FILE, "u.toml")["parameters"])
    from_file = build_space(ck, records, None)
    dist = make()
    assert dist.unit == "kN"
    spaces = [rr.ParameterSpace({"x": dist, "y": rr.normal(1.0, 0.1)}),
              rr.ParameterSpace([rr.Parameter("x", dist), rr.Parameter("y", rr.normal(1.0, 0.1))])]
    for space in spaces:
        assert space["x"].unit == from_file["x"].unit == "kN"
        assert parameter_rows(space)[0]["unit"] == parameter_rows(from_file)[0]["unit"] == "kN"
    assert spaces[0].with_parameter("x", rr.normal(9.0, 1.0))["x"].unit == "kN"


def test_a_unit_given_twice_must_agree():
    assert rr.Parameter("x", rr.normal(1.0, 0.1, unit="kN"), "kN").unit == "kN"
    assert rr.Parameter("x", rr.normal(1.0, 0.1), "kN").unit == "kN"
    with pytest.raises(rr.ModelError, match="give the unit once"):
        rr.Parameter("x", rr.normal(1.0, 0.1, unit="kN"), "t")
    with pytest.raises(rr.ModelError, match="unit of 'x' must be a string"):
        rr.normal(1.0, 0.1, name="x", unit=3)


# ------------------------------------------------------------- one name per concept
def _keywords(fn) -> set[str]:
    return set(inspect.signature(fn).parameters) - {"self", "cls"}


@pytest.mark.parametrize("kind, fn", [("lqr", design.lqr), ("lqg", design.lqg)])
def test_a_design_recipes_keys_are_the_designs_keywords(kind, fn):
    required, optional = CONTROLLER_KINDS[kind]
    assert set(required) | set(optional) <= _keywords(fn)
    assert "weights" not in _keywords(design.lqr)  # renamed state_weight, as in the file


def test_the_files_other_keys_are_the_python_keywords():
    pairs = [
        (set(STRUCTURE_KINDS["shear_building"]) - {"kind"}, rr.ShearBuilding),
        (set(STRUCTURE_KINDS["linear"]) - {"kind"}, rr.LinearStructure),
        (set(STATE_SPACE_KEYS) - {"kind"}, rr.StateSpaceStructure),
        ({"a0", "a1"}, rr.RayleighDamping),
        ({"ratios"}, rr.ModalDamping),
        ({"parameter", "order"}, rr.Delay),
        (set(CONTROLLER_KINDS["static_gain"][0] + CONTROLLER_KINDS["static_gain"][1]),
         rr.StaticGain),
        (set(CONTROLLER_KINDS["transfer_function"][0]
             + CONTROLLER_KINDS["transfer_function"][1]), rr.LTIController.from_polynomials),
        ({"sensor_noise"}, rr.ClosedLoop),
    ]
    for kind, cls in (("active_tendon", rr.ActiveTendon),
                      ("active_mass_driver", rr.ActiveMassDriver),
                      ("active_brace", rr.ActiveBrace)):
        pairs.append((set(DEVICES[kind][0]) | set(DEVICES[kind][1]), cls))
    for kind, cls in (("rms_response", rr.RMSResponse), ("rms_control", rr.RMSControl)):
        required, optional = LIMIT_STATE_KINDS[kind]
        pairs.append(((set(required) | set(optional)) - {"controllers"}, cls))
    for kind, (required, optional) in DISTRIBUTIONS.items():
        pairs.append((set(required) | set(optional) | {"unit"}, getattr(rr, kind)))
    for keys, fn in pairs:
        assert keys <= _keywords(fn), (fn, keys - _keywords(fn))


# ---------------------------------------------------------------------- public modules
def test_the_design_module_exports_only_its_own_names():
    names = set(design.__all__)
    assert not names & {"np", "Any", "Mapping", "Sequence", "control", "annotations"}
    for name in names:
        obj = getattr(design, name)
        assert not inspect.ismodule(obj)
        assert getattr(obj, "__module__", design.__name__) == design.__name__ or \
            isinstance(obj, float), name
    own = {n for n, f in vars(design).items()
           if inspect.isfunction(f) and f.__module__ == design.__name__ and n[0] != "_"}
    assert own <= names


def test_the_structures_page_uses_the_public_api_only():
    page = (ROOT / "docs" / "structures.md").read_text()
    blocks = re.findall(r"^```python\n(.*?)^```", page, flags=re.S | re.M)
    imports = re.findall(r"^\s*(?:from|import) (\S+)", "\n".join(blocks), flags=re.M)
    assert set(imports) <= {"numpy", "robustrel"}, imports
    ns: dict = {}
    exec(compile(blocks[0], "structures.md", "exec"), ns)
    general = ns["structure"]
    exec(compile(blocks[1], "structures.md", "exec"), ns)  # the same, as a ShearBuilding
    shear = ns["structure"]
    p = {n: np.array([1.0, 1.2]) for n in ("m1", "m2", "m_d")}
    p.update({n: np.array([800.0, 900.0]) for n in ("k1", "k2", "k_d")})
    p["c_d"] = np.array([3.0, 4.0])
    for a, b in zip(general.matrices(p), shear.matrices(p), strict=True):
        np.testing.assert_array_equal(a, b)
    assert general.domains == shear.domains
    exec(compile(blocks[2], "structures.md", "exec"), ns)
    q = _batch(sp.threedof_space())
    for a, b in zip(ns["paper"].matrices(q), rr.ShearBuilding(3).matrices(q), strict=True):
        np.testing.assert_array_equal(a, b)


def test_the_structures_page_checks_a_loop_by_its_matrices(capsys):
    page = (ROOT / "docs" / "structures.md").read_text()
    blocks = re.findall(r"^```python\n(.*?)^```", page, flags=re.S | re.M)
    ns: dict = {}
    exec(compile(blocks[0], "structures.md", "exec"), ns)  # the imports
    exec(compile(blocks[-1], "structures.md", "exec"), ns)
    assert capsys.readouterr().out.strip() == "(5, 5) (2, 5) True"
    assert ns["cl"].outputs == ("x", "u")
