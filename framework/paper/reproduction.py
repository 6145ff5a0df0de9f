"""Side-by-side reproduction of the paper's tables: published value, ours, relative difference.

``reproduce("spencer1994-sdof")`` recomputes Tables 3-6 of Spencer et al. (1994) from the model
alone and pairs every number with the published one.  The published values are read from the
copy shipped with the package and are used only for the comparison columns.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from robustrel.errors import ModelError
from robustrel.paper import spencer1994 as sp
from robustrel.paper.gaps import annotate
from robustrel.paper.reproduction_text import format_records
from robustrel.reliability.analyze import analyze
from robustrel.reliability.registry import get_registry
from robustrel.reports.published_values import Record
from robustrel.uncertainty import standard_normal as standard_normal

__all__ = ["Record", "format_records", "match_design_points", "reproduce", "reproduce_3dof",
           "reproduce_sdof"]


_TABLES = {"4": ("stability", "table4_stability"),
           "5": ("rms_displacement", "table5_rms_displacement"),
           "6": ("rms_control", "table6_rms_control")}


def reproduce_sdof(*, method: str = "sorm", formula: str = "paraboloid",
                   progress: Callable[[str], None] | None = None) -> list[Record]:
    """Tables 3-6 of the SDOF example, every number paired with the published one.

    Parameters
    ----------
    method : str
        The registered back-end of the tables.
    formula : str
        The SORM formula (with ``method='sorm'``).
    progress : callable, optional
        Called with a line before each analysis.
    """
    ref = sp.reference()["sdof"]
    records: list[Record] = []
    t3 = ref["table3_nominal_rms"]
    for c in sp.SDOF_CONTROLLERS:
        ours = sp.sdof_nominal_rms(c)
        for q, paper in zip(t3["columns"], t3[c], strict=True):
            records.append(Record("3", c, q, paper, ours[q]))
    names = ref["importance_columns"]
    options = {"formula": formula} if method == "sorm" else {}
    for table, (ls, key) in _TABLES.items():
        for c in sp.SDOF_CONTROLLERS:
            if progress:
                progress(f"Table {table}: {c} / {ls}")
            res = analyze(sp.sdof_problem(c, ls), method, **options)
            pub = ref[key][c]
            if not res.design_points:  # e.g. Monte Carlo: the probability, no point rows
                note = {"status": res.status, "method_note": f"{method!r} reports no design "
                        "point: its system probability is shown, without importance factors"}
                records += [Record(table, c, "beta", pub["beta"], res.beta,
                                   n_evaluations=res.method_evaluations, extra=note),
                            Record(table, c, "p", pub["p"], res.failure_probability, extra=note)]
                continue
            # the paper reports the SORM value of the most probable design point (PROBAN, one
            # point); the series-system answer over every design point found is kept beside it
            dp = res.design_points[0]
            p1 = dp.probability
            formulas = dict(dp.details.get("sorm", {}))
            formulas["form"] = float(standard_normal.sf(dp.beta))
            system = {"system_beta": res.beta, "system_p": res.failure_probability,
                      "n_design_points": len(res.design_points)}
            records.append(Record(table, c, "beta", pub["beta"], float(-standard_normal.ppf(p1)),
                                  n_evaluations=res.method_evaluations,
                                  extra={"status": res.status, "wall_s": round(res.elapsed_s, 4),
                                         **system}))
            records.append(Record(table, c, "p", pub["p"], p1,
                                  extra={"formulas": formulas, **system}))
            for name, paper in zip(names, pub["importance"], strict=True):
                records.append(Record(table, c, f"importance_{name}", paper,
                                      100.0 * dp.importance.get(name, 0.0)))
    return records


def threedof_figures(folder: str, *, n_samples: int = 5_000, seed: int = 0,
                     fmt: str = "png") -> list[str]:
    """Figures 7, 8 and 9: Monte Carlo CDFs of max Re lambda, of the top-floor RMS displacement
    (with the uncontrolled building) and of the RMS control action, as ``fmt`` files (``png``
    or ``svg``)."""
    from pathlib import Path

    from robustrel.control.closed_loop import ClosedLoop
    from robustrel.control.controllers import StaticGain
    from robustrel.limit_states.stability import Stability
    from robustrel.reports.figures import monte_carlo_rms, plot_cdfs
    from robustrel.structures.shear_building import ShearBuilding

    labels = {"state_feedback_g200": "Structural state feedback, gamma=200",
              "accel_feedback_g200": "Acceleration feedback, gamma=200",
              "accel_feedback_g5000": "Acceleration feedback, gamma=5000"}
    space = sp.threedof_space()
    loops = {c: sp.threedof_loop(c) for c in sp.THREEDOF_CONTROLLERS}
    _, x = space.sample(n_samples, np.random.default_rng(seed))
    batch = space.as_mapping(x)
    re = {labels[c]: np.sort(Stability(loop).max_real_part(batch)) for c, loop in loops.items()}
    folder_path = Path(folder)
    out = [str(plot_cdfs(re, folder_path / f"spencer1994-3dof-fig7.{fmt}",
                         xlabel="max Re lambda (1/s)",
                         title=f"Fig. 7: CDF of max Re lambda ({n_samples} samples)",
                         xlim=(-1.5, 0.5)))]
    x3 = {labels[c]: monte_carlo_rms(loop, space, "x3", n_samples=n_samples, seed=seed)
          for c, loop in loops.items()}
    bare = ClosedLoop(ShearBuilding(3), StaticGain([[0.0]], sensors=("x1",)))
    x3["Uncontrolled"] = monte_carlo_rms(bare, space, "x3", n_samples=n_samples, seed=seed)
    out.append(str(plot_cdfs(x3, folder_path / f"spencer1994-3dof-fig8.{fmt}",
                             xlabel="top-floor RMS displacement, sigma_x3 (in)",
                             title=f"Fig. 8: CDF of top-floor RMS displacement ({n_samples})",
                             xlim=(0.05, 0.65))))
    uu = {labels[c]: 1e3 * monte_carlo_rms(loop, space, "u", n_samples=n_samples, seed=seed)
          for c, loop in loops.items()}
    out.append(str(plot_cdfs(uu, folder_path / f"spencer1994-3dof-fig9.{fmt}",
                             xlabel="RMS control action, sigma_u (in x 1e-3)",
                             title=f"Fig. 9: CDF of RMS control action ({n_samples})",
                             xlim=(0.0, 10.0))))
    return out


def sdof_figures(folder: str, *, n_samples: int = 20_000, seed: int = 0,
                 fmt: str = "png") -> list[str]:
    """Figures 4 and 5 of the paper: Monte Carlo CDFs of the RMS displacement and RMS control
    action of the three SDOF controllers, as ``fmt`` files (``png`` or ``svg``) in ``folder``."""
    from pathlib import Path

    from robustrel.reports.figures import monte_carlo_rms, plot_cdfs

    labels = {"lqr": "LQR", "phase": "Phase-corrected", "kalman": "Kalman filter"}
    space = sp.sdof_space()
    out = []
    for fig, output, xlabel, xlim in (
            ("fig4", "x", "RMS displacement response, sigma_x (in)", (0.010, 0.026)),
            ("fig5", "u", "RMS control action, sigma_u (in)", (0.036, 0.070))):
        samples = {labels[c]: monte_carlo_rms(sp.sdof_loop(c), space, output,
                                              n_samples=n_samples, seed=seed)
                   for c in sp.SDOF_CONTROLLERS}
        title = f"{fig[:3].title()}. {fig[3:]}: CDF of {output!r} ({n_samples} Monte Carlo samples)"
        out.append(str(plot_cdfs(samples, Path(folder) / f"spencer1994-sdof-{fig}.{fmt}",
                                 xlabel=xlabel, title=title, xlim=xlim)))
    return out


#: Smallest cosine between |alpha| patterns for a design point to count as the paper's.
MATCH_COSINE = 0.9


def match_design_points(paper_points: Sequence[Mapping[str, Any]], ours: Sequence[Any],
                        names: Sequence[str]) -> tuple[list[Any], list[float]]:
    """Pair each published design point with ours by the pattern of importance factors.

    The paper gives no coordinates, only squared importance factors: the pairing maximises the
    cosine between the vectors of |alpha| (greedy over all pairs).  Returns the pairs and their
    cosines (a pair below :data:`MATCH_COSINE` is not the paper's point).

    Parameters
    ----------
    paper_points : sequence of mapping
        Published points, each with its ``importance`` (percent) in the order of ``names``.
    ours : sequence of DesignPoint
        The design points found.
    names : sequence of str
        The random parameters, in the paper's order.
    """
    def vec(imp: Sequence[float]) -> np.ndarray:
        v = np.sqrt(np.maximum(np.asarray(imp, dtype=float), 0.0))
        return v / max(np.linalg.norm(v), 1e-300)

    published = np.array([vec(pp["importance"]) for pp in paper_points])
    found = np.array([vec([d.importance.get(n, 0.0) for n in names]) for d in ours])
    S = published @ found.T
    cos = S.copy()
    out: list[Any] = [None] * len(paper_points)
    sims = [0.0] * len(paper_points)
    while S.size and S.max() > -np.inf:
        i, j = np.unravel_index(np.argmax(S), S.shape)
        out[i], sims[i] = ours[j], float(cos[i, j])
        S[i, :] = -np.inf
        S[:, j] = -np.inf
    return out, sims


def _point_records(table: str, controller: str, label: Any, pub: Mapping[str, Any], dp: Any,
                   names: Sequence[str], n_evaluations: int | None,
                   extra: Mapping[str, Any]) -> list[Record]:
    p = dp.probability
    beta, imp = float(-standard_normal.ppf(p)), dp.importance
    extra = {**extra, **{k: dp.details[k] for k in ("frequency_hz", "mode_shape")
                         if k in dp.details}}
    grad = dp.details.get("gradient")
    if grad is not None and pub.get("threshold") and "note" not in extra:
        # g = ln(threshold / sigma): d beta / d ln(threshold) = 1 / |grad g|, so the paper's
        # beta corresponds to this relative change of the nominal RMS (to first order)
        change = math.expm1(-(pub["beta"] - beta) * float(np.linalg.norm(grad)))
        extra = {**extra, "rms_change_for_paper_beta_percent": 100.0 * change}
    tag = {"design_point": label} if label is not None else {}
    recs = [Record(table, controller, "beta", pub["beta"], beta, n_evaluations=n_evaluations,
                   extra={**tag, **extra}),
            Record(table, controller, "p", pub["p"], p, extra=dict(tag))]
    recs += [Record(table, controller, f"importance_{n}", paper, 100.0 * imp.get(n, math.nan),
                    extra=dict(tag)) for n, paper in zip(names, pub["importance"], strict=True)]
    return recs


def reproduce_3dof(*, method: str = "sorm", formula: str = "paraboloid",
                   progress: Callable[[str], None] | None = None) -> list[Record]:
    """Tables 8-10 of the three-story building and the nominal claims of section 3.2.

    Parameters
    ----------
    method : str
        The registered back-end of the tables.
    formula : str
        The SORM formula (with ``method='sorm'``).
    progress : callable, optional
        Called with a line before each analysis.

    Returns
    -------
    list of Record
    """
    from robustrel.reliability.analyze import analyze as run

    if not get_registry().get(method).capabilities.design_point:
        raise ModelError(f"reproduce spencer1994-3dof pairs the paper's design points with ours"
                         f", and back-end {method!r} finds none: use --method sorm or form")
    ref = sp.reference()["three_dof"]
    names = ref["importance_columns"]
    options = {"formula": formula} if method == "sorm" else {}
    records: list[Record] = []
    for c in sp.THREEDOF_CONTROLLERS:
        if progress:
            progress(f"Table 8: {c} / stability")
        res = run(sp.threedof_problem(c, "stability"), method, **options)
        pub = ref["table8_stability"][c]
        matched, sims = match_design_points(pub["design_points"], res.design_points, names)
        for k, (pp, dp, cos) in enumerate(zip(pub["design_points"], matched, sims, strict=True),
                                          start=1):
            note = {}
            if dp is None or cos < MATCH_COSINE:
                dp = res.design_points[0]
                note = {"note": "no design point with the paper's importance pattern; the most "
                                "probable one is shown"}
            records += _point_records("8", c, k, pp, dp, names, res.method_evaluations,
                                      {"status": res.status, "label": dp.label,
                                       "pattern_cosine": cos, **note})
        is_res = run(sp.threedof_problem(c, "stability"), "is", seed=0)
        series = {"status": res.status, "n_design_points": len(res.design_points),
                  "importance_sampling_p": is_res.failure_probability,
                  "importance_sampling_ci": list(is_res.ci or ()),
                  "importance_sampling_evaluations": is_res.n_evaluations}
        sys_pub = pub["series"]
        records.append(Record("8", c, "beta", sys_pub["beta"], res.beta,
                              n_evaluations=res.method_evaluations,
                              extra={"design_point": "series", **series}))
        records.append(Record("8", c, "p", sys_pub["p"], res.failure_probability,
                              extra={"design_point": "series", **series}))
        records += [Record("8", c, f"importance_{n}", paper, 100.0 * res.importance.get(n, 0.0),
                           extra={"design_point": "series"})
                    for n, paper in zip(names, sys_pub["importance"], strict=True)]
    for table, ls, key in (("9", "rms_displacement", "table9_top_floor_rms_displacement"),
                           ("10", "rms_control", "table10_rms_control")):
        for c in sp.THREEDOF_CONTROLLERS:
            if progress:
                progress(f"Table {table}: {c} / {ls}")
            res = run(sp.threedof_problem(c, ls), method, **options)
            pub = ref[key][c]
            (dp,), (cos,) = match_design_points([pub], res.design_points, names)
            system = {"system_beta": res.beta, "system_p": res.failure_probability,
                      "n_design_points": len(res.design_points), "status": res.status,
                      "most_probable_beta": float(-standard_normal.ppf(
                          res.design_points[0].probability)), "pattern_cosine": cos}
            if cos < MATCH_COSINE:
                dp = res.design_points[0]
                system["note"] = ("no design point with the paper's importance pattern; the "
                                  "most probable one is shown")
            records += _point_records(table, c, None, pub, dp, names, res.method_evaluations,
                                      system)
    records += _nominal_claims()
    if progress:
        progress("text: 1 ms mean delay")
    records += delay_1ms_claim(method=method)
    return records


def _nominal_claims() -> list[Record]:
    """The text's nominal claims: gamma = 5000 against the uncontrolled building and against
    the gamma = 200 controllers."""
    from robustrel.control.closed_loop import ClosedLoop
    from robustrel.control.controllers import StaticGain
    from robustrel.limit_states.stationary_response import rms
    from robustrel.structures.shear_building import ShearBuilding

    records: list[Record] = []
    space = sp.threedof_space()
    means = dict(zip(space.names, space.means, strict=True))
    bare = ClosedLoop(ShearBuilding(3), StaticGain([[0.0]], sensors=("x1",)))
    x3_bare = rms(bare, means, ["x3"])[0, 0]
    nominal = {c: rms(sp.threedof_loop(c), means, ["x3", "u"])[0] for c in sp.THREEDOF_CONTROLLERS}
    g5 = nominal["accel_feedback_g5000"]
    records.append(Record("text", "accel_feedback_g5000", "top_floor_rms_reduction_percent",
                          47.0, 100.0 * (1.0 - g5[0] / x3_bare),
                          extra={"uncontrolled_rms_x3": x3_bare, "rms_x3": g5[0]}))
    for other in ("state_feedback_g200", "accel_feedback_g200"):
        records.append(Record("text", "accel_feedback_g5000",
                              f"rms_control_reduction_percent_vs_{other}", 65.0,
                              100.0 * (1.0 - g5[1] / nominal[other][1]),
                              extra={"rms_u": g5[1], f"rms_u_{other}": nominal[other][1]}))
    return records


def delay_1ms_claim(*, method: str = "sorm") -> list[Record]:
    """The text's claim for a 1 ms mean delay (10 % COV): probability of instability of the
    acceleration-feedback controllers, kept as designed for 36 ms and redesigned for 1 ms."""
    from robustrel.limit_states.stability import Stability
    from robustrel.reliability.analyze import analyze as run
    from robustrel.reliability.problem import ReliabilityProblem

    ref = sp.reference()["three_dof"]["table8_stability"]["text_tau_1ms"]
    space = sp.threedof_space(tau=(0.001, 0.0001))
    out = []
    for c in ("accel_feedback_g200", "accel_feedback_g5000"):
        for variant, ctrl in (("kept", sp.threedof_controller(c)),
                              ("redesigned", sp.threedof_controller(c, design_delay=0.001))):
            problem = ReliabilityProblem(space, Stability(sp.threedof_loop(ctrl)))
            res = run(problem, method)
            out.append(Record("text", c, f"p_instability_tau_1ms_{variant}", ref[c],
                              res.failure_probability, n_evaluations=res.method_evaluations,
                              extra={"beta": res.beta, "status": res.status}))
    return out


_REPRODUCERS: dict[str, Callable[..., list[Record]]] = {"spencer1994-sdof": reproduce_sdof,
                                                        "spencer1994-3dof": reproduce_3dof}
_FIGURES: dict[str, Callable[..., list[str]]] = {"spencer1994-sdof": sdof_figures,
                                                 "spencer1994-3dof": threedof_figures}


def figures(example: str, folder: str, **options: Any) -> list[str]:
    """Write the Monte Carlo figures of a built-in example; returns the files."""
    try:
        fn = _FIGURES[example]
    except KeyError:
        raise ModelError(f"no figures for {example!r}; available: {sorted(_FIGURES)}") from None
    return fn(folder, **options)


def reproduce(example: str, **options: Any) -> list[Record]:
    """Run a built-in reproduction by name (``spencer1994-sdof``).

    Parameters
    ----------
    example : str
        ``spencer1994-sdof`` or ``spencer1994-3dof``.
    **options
        Passed to the example's reproduction (``method``, ``formula``, ``progress``).

    Returns
    -------
    list of Record
        Each with ``within_tolerance``, ``tolerance`` and, outside the tolerance,
        ``gap_reason`` in its ``extra`` (:mod:`robustrel.paper.gaps`).
    """
    try:
        fn = _REPRODUCERS[example]
    except KeyError:
        raise ModelError(
            f"unknown example {example!r}; available: {sorted(_REPRODUCERS)}") from None
    records = fn(**options)
    # within_tolerance, tolerance and, outside it, gap_reason in extra
    annotate(records, options.get("method", "sorm"))
    return records
