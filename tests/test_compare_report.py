"""Cross-method comparison: rows, agreement flags, a raising back-end, JSON and Markdown output."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

import robustrel
import robustrel.plugin
from robustrel.cli import main
from robustrel.compare import compare
from robustrel.paper import spencer1994 as sp
from robustrel.plugin import Backend, Capabilities
from robustrel.reports.comparison import format_rows, write_json, write_markdown

FIELDS = {"controller", "limit_state", "backend", "method", "status", "probability", "beta",
          "ci_low", "ci_high", "n_evaluations", "wall_s", "agrees", "agreement", "message",
          "nesting"}


class Explodes(Backend):
    name = "explodes"
    method = "none"
    capabilities = Capabilities()

    def __init__(self) -> None:
        pass

    def _analyze(self, problem, rng):
        raise ZeroDivisionError("deliberately broken")


def _rows():
    reg = robustrel.plugin.get_registry()
    backends = [reg.create("sorm"), reg.create("form"), Explodes(),
                reg.create("is", target_cov=0.1),
                reg.create("mcs", max_samples=20_000, batch_size=10_000)]
    return compare(sp.sdof_problem("phase", "stability"), backends,
                   case={"controller": "phase", "limit_state": "stability"}, seed=1)


def test_compare_keeps_every_row_and_flags_honestly(tmp_path):
    rows = _rows()
    by = {r.backend: r for r in rows}
    assert list(by) == ["sorm", "form", "explodes", "is", "mcs"]
    assert by["explodes"].status == "error" and "deliberately broken" in by["explodes"].message
    assert not by["explodes"].agrees
    # the consensus is IS's interval, the only converged sampling answer: the design-point
    # answers are judged against it, IS itself by nothing but its own interval
    assert by["sorm"].agrees and by["form"].agrees
    assert by["is"].agreement == "unchecked" and not by["is"].agrees
    lo, hi = by["is"].ci_low, by["is"].ci_high
    assert lo <= by["sorm"].probability <= hi
    # p ~ 6e-5 is far below what 20,000 crude samples resolve: it stops early and says what
    # it bounds, not agreeing
    assert by["mcs"].status == "not_converged" and not by["mcs"].agrees
    assert "stopped early" in by["mcs"].message and "p <= " in by["mcs"].message
    # ... but its interval overlaps the consensus: underpowered, not a disagreement
    assert by["mcs"].ci_low <= hi and lo <= by["mcs"].ci_high
    assert by["mcs"].agreement == "consistent but underpowered"
    assert "overlaps the consensus" in by["mcs"].message
    assert by["explodes"].agreement == "failed"
    out = tmp_path / "rows.json"
    write_json(rows, out)
    data = json.loads(out.read_text())
    assert len(data) == 5 and all(set(d) == FIELDS for d in data)
    assert data[2]["probability"] is None and data[0]["ci_low"] is None
    assert all(d["nesting"] is None for d in data)  # no problems given: not checked
    text = format_rows(rows)
    assert "phase / stability" in text and "explodes" in text
    assert "consensus [" in text and "the interval of is" in text
    files = write_markdown(rows, tmp_path / "report.md")
    md = (tmp_path / "report.md").read_text()
    assert "| sorm |" in md and "**failed**" in md and "consistent but underpowered" in md
    assert "**Consensus** \\[" in md and "| unchecked |" in md
    pytest.importorskip("matplotlib")
    assert any(f.suffix == ".png" and f.stat().st_size > 1000 for f in files)


def test_cli_backends_json(tmp_path, capsys):
    out = tmp_path / "b.json"
    assert main(["backends", "--json", str(out)]) == 0
    assert "form" in capsys.readouterr().out
    data = json.loads(out.read_text())
    names = {d["name"] for d in data}
    assert {"form", "sorm", "mcs", "is"} <= names
    for d in data:
        assert set(d) >= {"name", "plugin", "version", "capabilities"}
        assert isinstance(d["capabilities"], list)
    form = next(d for d in data if d["name"] == "form")
    assert form["plugin"] == "form_sorm" and "design_point" in form["capabilities"]


@pytest.mark.slow  # a command-line subprocess
def test_cli_compare_json(tmp_path):
    out = tmp_path / "c.json"
    proc = subprocess.run(
        [sys.executable, "-m", "robustrel", "compare", "spencer1994-sdof", "--controller",
         "lqr", "--limit-state", "rms_control", "--backends", "sorm,form,is,mcs",
         "--option", "mcs.max_samples=50000", "--json", str(out)],
        check=True, capture_output=True, text=True)
    assert "lqr / rms_control" in proc.stdout
    data = json.loads(out.read_text())
    assert [d["backend"] for d in data] == ["sorm", "form", "is", "mcs"]
    mcs = data[3]
    # p ~ 0.13: crude Monte Carlo converges and agrees with SORM
    assert mcs["status"] == "converged" and mcs["agrees"] and mcs["ci_low"] < mcs["ci_high"]


def test_asking_for_a_missing_capability_is_a_clear_error():
    problem = sp.sdof_problem("lqr", "rms_control")
    with pytest.raises(robustrel.CapabilityError, match="'mcs' cannot provide 'design_point'"):
        robustrel.analyze(problem, "mcs", require=["design_point"])
    with pytest.raises(robustrel.CapabilityError, match="unknown capability 'speed'"):
        robustrel.analyze(problem, "form", require=["speed"])
    res = robustrel.analyze(problem, "form", require=["design_point", "importance_factors"])
    assert res.design_points


def test_a_sampled_answer_overlapping_the_consensus_is_never_marked_disagrees():
    from robustrel.compare import agreement_class

    evidence = robustrel.analyze(sp.sdof_problem("lqr", "stability"), "is", seed=1)
    assert evidence.status == "converged"
    # crude Monte Carlo far short of its precision: its wide interval overlaps the evidence's
    short = robustrel.analyze(sp.sdof_problem("lqr", "stability"), "mcs", seed=3,
                              max_samples=3000, batch_size=3000)
    assert short.status == "not_converged"
    assert short.ci[0] <= evidence.ci[1] and evidence.ci[0] <= short.ci[1]
    assert agreement_class(short, evidence)[0] == "consistent but underpowered"
    # an interval that misses the evidence's disagrees, whatever its status
    shifted = robustrel.analyze(sp.sdof_problem("lqr", "rms_displacement"), "is", seed=1)
    assert shifted.ci[0] > short.ci[1]
    assert agreement_class(short, shifted)[0] == "disagrees"
    # nothing to judge against: unchecked, never agrees
    assert agreement_class(evidence, None)[0] == "unchecked"
