"""Plain-text accounts of result records (``describe()`` of results and design points)."""

from __future__ import annotations

import numbers
from collections.abc import Mapping
from typing import Any

__all__ = ["describe_point", "describe_result"]


def _brief(v: Any) -> str:
    return format(v, ".4g") if isinstance(v, float) else str(v)


def _pairs(values: Mapping[str, Any]) -> str:
    """``name = value, ...`` with four significant digits."""
    return ", ".join(f"{k} = {_brief(float(v))}" for k, v in values.items()) or "-"


def describe_point(dp: Any) -> str:
    """Several lines on one design point (gradients and Hessians named, not printed).

    Parameters
    ----------
    dp : DesignPoint
        The point.
    """
    state = "converged" if dp.converged else "NOT converged"
    head = (f"design point of component {dp.component}"
            + (f" ({dp.label})" if dp.label else "")
            + f": beta = {dp.beta:.4f}, p = {dp.probability:.4g}, {state}"
            + ("" if dp.physical else ", outside the physical domain"))
    lines = [head, "  x: " + _pairs(dp.coordinates), "  u: " + _pairs(dp.standard_coordinates),
             "  importance (%): " + _pairs({k: 100 * v for k, v in dp.importance.items()}),
             f"  residual {dp.residual:.2e}, alignment {dp.alignment:.2e}"]
    scalars = {k: v for k, v in dp.details.items() if isinstance(v, numbers.Number | str)}
    others = [k for k in dp.details if k not in scalars]
    if scalars:
        lines.append("  details: " + ", ".join(f"{k} = {_brief(v)}"
                                               for k, v in scalars.items()))
    if others:
        lines.append("  more details: " + ", ".join(others))
    return "\n".join(lines)


def describe_result(r: Any) -> str:
    """Several lines on one result, its design points included.

    Parameters
    ----------
    r : ReliabilityResult
        The result.
    """
    lines = [f"{r.method} (back-end {r.backend!r}): p = {r.failure_probability:.4g}, "
             f"beta = {r.beta:.4f}, status {r.status}"]
    if r.ci is not None:
        lines.append(f"  95 % interval [{r.ci[0]:.4g}, {r.ci[1]:.4g}]")
    lines.append(f"  {r.n_evaluations} evaluations ({r.method_evaluations} by the "
                 f"method), {r.elapsed_s:.2f} s"
                 + ("" if r.seed is None else f", seed {r.seed}"))
    if r.importance:
        lines.append("  importance (%): " + _pairs(
            {k: 100 * v for k, v in r.importance.items()}))
    if r.approximations:
        lines.append("  approximations: " + ", ".join(
            f"{k} {'refused' if v is None else format(v, '.4g')}"
            for k, v in r.approximations.items()))
    for i, dp in enumerate(r.design_points, 1):
        lines += [f"{i}. " + dp.describe().replace("\n", "\n   ")]
    if r.messages:
        lines += ["messages:"] + [f"  - {m}" for m in r.messages]
    if r.diagnostics:
        lines.append("diagnostics: " + ", ".join(r.diagnostics))
    return "\n".join(lines)
