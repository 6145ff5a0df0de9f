"""Terminal output: short reprs with details on request, named design-point
coordinates, pandas frames of results and comparisons, wrapped comparison tables, and every
figure the README promises."""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

import numpy as np
import pytest

from robustrel import DesignPoint, ReliabilityResult
from robustrel.compare import ComparisonRow, compare, to_dataframe
from robustrel.paper import spencer1994 as sp
from robustrel.reliability.registry import get_registry
from robustrel.reports.comparison import format_rows
from robustrel.reports.figures import cdf_label

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def sorm_result() -> ReliabilityResult:
    problem = sp.sdof_problem("lqr", "stability")
    return get_registry().create("sorm").analyze(problem, seed=0)


def test_result_repr_is_one_short_line(sorm_result):
    text = repr(sorm_result)
    assert "\n" not in text and len(text) < 120, text
    assert re.fullmatch(r"ReliabilityResult\(method='SORM', p=\d\.\d{3}e-\d\d, beta=\d\.\d{4}, "
                        r"status='converged', evaluations=\d+\)", text), text
    dp = sorm_result.design_points[0]
    assert repr(dp) == (f"DesignPoint(component={dp.component}, label={dp.label!r}, "
                        f"beta={dp.beta:.4f}, converged=True)")


def test_describe_gives_the_details_without_arrays(sorm_result):
    text = sorm_result.describe()
    assert text.count("\n") >= 5
    for name in ("m", "c", "k", "tau", "k_c", "alpha"):
        assert f" {name} = " in text
    assert "importance (%)" in text and "messages:" in text and "diagnostics:" in text
    assert "gradient" in text  # named ...
    gradient = sorm_result.design_points[0].details["gradient"]
    assert f"{gradient[0]!r}" not in text  # ... not printed
    assert len(text) < 4000  # no Hessians or gradients dumped


def test_design_point_coordinates_are_named(sorm_result):
    dp = sorm_result.design_points[0]
    problem = sp.sdof_problem("lqr", "stability")
    assert dp.names == problem.space.names
    assert list(dp.coordinates) == list(problem.space.names)
    assert np.allclose(list(dp.coordinates.values()), dp.x)
    assert list(dp.standard_coordinates) == list(problem.space.random_names)
    assert np.allclose(list(dp.standard_coordinates.values()), dp.u)
    back = ReliabilityResult.from_json(sorm_result.to_json()).design_points[0]
    assert back.names == dp.names and back.coordinates == dp.coordinates


def test_old_records_without_names_still_load():
    dp = DesignPoint(u=[1.0, 2.0], x=[3.0, 4.0, 5.0], alpha=[0.6, 0.8], beta=2.0,
                     importance={"a": 0.36, "b": 0.64})
    record = dp.to_dict()
    del record["names"]
    old = DesignPoint.from_dict(record)
    assert old.names == () and list(old.coordinates) == ["x[0]", "x[1]", "x[2]"]
    assert old.standard_coordinates == {"a": 1.0, "b": 2.0}
    with pytest.raises(dataclasses.FrozenInstanceError):
        old.names = ("p", "q", "r")  # type: ignore[misc]
    from robustrel import RobustrelError

    with pytest.raises(RobustrelError, match="names"):
        DesignPoint(u=[1.0], x=[1.0, 2.0], alpha=[1.0], beta=1.0, importance={"a": 1.0},
                    names=("a",))


def test_result_to_dataframe(sorm_result):
    pd = pytest.importorskip("pandas")
    frame = sorm_result.to_dataframe()
    assert isinstance(frame, pd.DataFrame) and len(frame) == len(sorm_result.design_points)
    names = sp.sdof_problem("lqr", "stability").space
    expected = (["component", "label", "beta", "probability", "converged"]
                + [f"x_{n}" for n in names.names] + [f"importance_{n}" for n in names.random_names])
    assert list(frame.columns) == expected
    assert frame["beta"].iloc[0] == sorm_result.design_points[0].beta


def _row(backend: str, message: str, **kw) -> ComparisonRow:
    base = dict(case={"controller": "lqr", "limit_state": "stability"}, backend=backend,
                method="SORM", status="converged", probability=3.5e-4, beta=3.39, ci_low=None,
                ci_high=None, n_evaluations=100, wall_s=0.1, agrees=True, message=message)
    base.update(kw)
    return ComparisonRow(**base)


def test_comparison_to_dataframe():
    pytest.importorskip("pandas")
    rows = [_row("sorm", ""), _row("mcs", "p = 0", method="MCS", probability=None, beta=None,
                                   ci_low=0.0, ci_high=1e-3, agrees=False)]
    frame = to_dataframe(rows)
    assert list(frame.columns) == ["controller", "limit_state", "backend", "method", "status",
                                   "probability", "beta", "ci_low", "ci_high", "n_evaluations",
                                   "wall_s", "agrees", "agreement", "message"]
    assert list(frame["backend"]) == ["sorm", "mcs"] and math.isnan(frame["beta"].iloc[1])
    assert list(frame["agrees"]) == [True, False]


def test_comparison_of_real_backends_to_dataframe():
    pytest.importorskip("pandas")
    rows = compare(sp.sdof_problem("lqr", "stability"), ["form", "sorm"],
                   case={"controller": "lqr"})
    frame = to_dataframe(rows)
    # two design-point answers and no sampled interval: nothing to judge them by
    assert list(frame["backend"]) == ["form", "sorm"]
    assert (frame["agreement"] == "unchecked").all() and not frame["agrees"].any()


def test_table_wraps_long_messages_beside_the_row():
    words = " ".join(f"word{i:02d}" for i in range(40))
    rows = [_row("sorm", ""), _row("mcs", words, agrees=False)]
    text = format_rows(rows, width=140)
    lines = text.splitlines()
    assert re.findall(r"word\d\d", text) == words.split()  # nothing cut, in order
    start = lines[1].index("message")
    wrapped = [ln for ln in lines if "word" in ln]
    assert len(wrapped) >= 3 and all(ln.index("word") == start for ln in wrapped)
    assert max(len(ln) for ln in lines) <= 140


def test_narrow_table_puts_messages_under_their_rows():
    words = " ".join(f"word{i:02d}" for i in range(40))
    rows = [_row("sorm", ""), _row("mcs", words, agrees=False)]
    text = format_rows(rows, width=60)
    lines = text.splitlines()
    assert re.findall(r"word\d\d", text) == words.split()
    wrapped = [ln for ln in lines if "word" in ln]
    assert len(wrapped) >= 5
    assert all(ln.startswith("    word") and len(ln) <= 60 for ln in wrapped)
    assert lines.index(wrapped[0]) == 1 + [ln.split()[0] for ln in lines].index("mcs")
    assert not lines[1].rstrip().endswith("message")  # no empty message column


def test_table_uses_the_terminal_width(monkeypatch):
    rows = [_row("mcs", " ".join(["long message"] * 30), agrees=False)]
    for columns in (70, 150):
        monkeypatch.setenv("COLUMNS", str(columns))
        lines = format_rows(rows).splitlines()
        assert max(len(ln) for ln in lines if "long message" in ln) <= columns
        assert sum("long message" in ln for ln in lines) >= 3


def test_cdf_label_says_where_and_why_a_curve_stops():
    assert cdf_label("LQR", [1.0, 2.0]) == "LQR"
    label = cdf_label("accel", [1.0] * 98 + [math.inf] * 2)
    assert "stops at 0.98" in label and "2 % unstable" in label and "infinite" in label


def test_every_figure_the_readme_promises_is_written(tmp_path):
    pytest.importorskip("matplotlib")
    from robustrel.paper.reproduction import figures

    readme = (ROOT / "README.md").read_text()
    commands = re.findall(r"robustrel reproduce (\S+) --figures", readme)
    assert commands
    written = []
    for example in commands:
        written += figures(example, str(tmp_path), n_samples=200)
    numbers = {int(m) for f in written for m in re.findall(r"fig(\d+)\.png$", f)}
    promised = set()
    for a, b in re.findall(r"Figures (\d+)-(\d+)", readme):
        promised |= set(range(int(a), int(b) + 1))
    assert promised == {4, 5, 7, 8, 9} and promised <= numbers
    for f in written:
        assert Path(f).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
