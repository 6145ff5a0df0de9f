"""The figures of the HTML report, as inline SVG: the distribution of a limit state's response
with the tail points of the analyses, the closed-loop pole cloud, and importance-factor bars.

Each function takes plain numbers (the report computes them) and returns SVG markup
(:func:`robustrel.reports.svg.figure_svg`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from robustrel.reports.figures import cdf_label
from robustrel.reports.svg import figure_svg, new_figure, plain

__all__ = ["distribution_svg", "importance_svg", "pole_cloud_svg"]

#: Marker of an analysis' tail point, by method.
_MARKERS = {"FORM": "^", "SORM": "o"}
#: Poles drawn per sample in the cloud (the cloud is a raster inside the SVG).
MAX_CLOUD_POINTS = 200_000


def _tail(values: np.ndarray, above: bool) -> tuple[np.ndarray, np.ndarray]:
    """Points of the empirical exceedance curve P(X > x) (or P(X <= x) when not ``above``)."""
    v = np.sort(values[np.isfinite(values)])
    n = values.size
    if above:
        return v, (n - np.arange(1, v.size + 1)) / n  # the infinite values sort last
    return v, np.arange(1, v.size + 1) / n


def distribution_svg(values: np.ndarray, tail_points: Sequence[Mapping[str, Any]], *,
                     threshold: float, above: bool, xlabel: str, title: str,
                     prefix: str) -> str:
    """The paper's CDF of a response (left) and its tail on a log scale (right).

    Parameters
    ----------
    values : ndarray
        The Monte Carlo sample of the response (``inf`` where it is unbounded).
    tail_points : sequence of mapping
        One per analysis: ``label``, ``method``, ``p`` and optionally ``ci`` (low, high).
    threshold : float
        Where the limit state fails.
    above : bool
        Whether failure is the response exceeding the threshold (else falling below it).
    xlabel, title : str
        Axis label and title.
    prefix : str
        Unique id prefix of the figure on the page.
    """
    v = np.sort(np.asarray(values, dtype=float))
    n = v.size
    finite = v[np.isfinite(v)]
    with new_figure(9.0, 3.4, ncols=2) as (fig, (ax, bx)):
        if finite.size:
            ax.step(finite, np.arange(1, finite.size + 1) / n, where="post", color="0.2",
                    label=plain(cdf_label(f"Monte Carlo, {n} samples", v)))
            x, q = _tail(v, above)
            keep = q > 0
            bx.step(x[keep], q[keep], where="post", color="0.2", label="Monte Carlo")
        for ax_ in (ax, bx):
            ax_.axvline(threshold, color="tab:red", lw=0.8, ls="--")
        for k, tp in enumerate(tail_points):
            p = float(tp["p"])
            if not (np.isfinite(p) and 0 < p < 1):
                continue
            colour = f"C{k % 10}"
            marker = _MARKERS.get(str(tp.get("method")), "s")
            label = plain(f"{tp['label']}: p = {p:.3g}").lstrip("_")  # '_x' hides in legends
            style = {"color": colour, "mfc": "none", "mew": 1.4,
                     "ms": max(12 - 2.5 * k, 4)}  # hollow, smaller each: all seen where they meet
            ax.plot([threshold], [1 - p if above else p], marker, label=label, **style)
            ci = tp.get("ci")
            if ci is not None and float(ci[0]) <= p <= float(ci[1]):
                lo, hi = float(ci[0]), float(ci[1])
                bx.errorbar([threshold], [p], yerr=[[p - max(lo, p * 1e-3)], [hi - p]],
                            fmt=marker, capsize=3, **style)
            else:
                bx.plot([threshold], [p], marker, **style)
        ax.set(xlabel=plain(xlabel), ylabel="cumulative probability", ylim=(0, 1.02))
        bx.set(xlabel=plain(xlabel), yscale="log",
               ylabel=f"P(response {'>' if above else '<='} x)")
        ax.set_title(plain(title))
        bx.set_title("tail, with the analyses' points at the threshold")
        ax.legend(fontsize=7, loc="lower right" if above else "upper left")
        for ax_ in (ax, bx):
            _readable(ax_)
        ax.grid(alpha=0.3)
        bx.grid(alpha=0.3, which="both")
        return figure_svg(fig, prefix, title=title)


def _window(nominal: np.ndarray, cloud: np.ndarray, critical: np.ndarray
            ) -> tuple[float, float, float]:
    """(left, right, top): the quarter of the nominal poles nearest the imaginary axis, and the
    cloud's poles there; widened to hold every pole the answer depends on (``critical``: the
    design points' critical modes) and every sample pole that crossed into the right half."""
    re = np.sort(nominal.real)[::-1]
    near = re[: max(2, (re.size + 3) // 4)]
    must = np.concatenate([critical, cloud[cloud.real >= 0] if cloud.size else cloud])
    must = must[np.isfinite(must)]
    left = 1.3 * min(float(near.min()), float(must.real.min(initial=0.0)), -1e-9)
    inside = cloud[cloud.real >= left] if cloud.size else cloud
    right = max(0.15 * abs(left), 1.1 * float(inside.real.max()) if inside.size else 0.0)
    top = 1.1 * max(float(np.abs(nominal[nominal.real >= left].imag).max(initial=0.0)),
                    float(np.abs(inside.imag).max(initial=0.0)),
                    float(np.abs(must.imag).max(initial=0.0)), 1e-9)
    return left, right, top


def _readable(ax: Any, axes: str = "xy") -> None:
    """Ticks a reader can read: a few on each (linear) axis of ``axes``, plain numbers without
    an offset."""
    from matplotlib.ticker import MaxNLocator, ScalarFormatter

    for axis in [a for n, a in (("x", ax.xaxis), ("y", ax.yaxis)) if n in axes]:
        if axis.get_scale() != "linear":
            continue
        axis.set_major_locator(MaxNLocator(nbins=6))
        fmt = ScalarFormatter(useOffset=False)
        fmt.set_powerlimits((-3, 4))
        axis.set_major_formatter(fmt)
    ax.tick_params(labelsize=8)


def pole_cloud_svg(cloud: np.ndarray, nominal: np.ndarray,
                   design_points: Sequence[tuple[str, np.ndarray]], *, title: str,
                   prefix: str, critical: Sequence[complex] = ()) -> tuple[str, int]:
    """The closed-loop eigenvalues of the samples in the complex plane, the nominal poles and
    those at each design point; returns the SVG and how many sample poles lie off to the left.

    Parameters
    ----------
    cloud : ndarray
        Every eigenvalue of every sample, flattened.
    nominal : ndarray
        The eigenvalues at the mean parameters.
    design_points : sequence of (label, eigenvalues)
        The eigenvalues at each design point.
    title : str
        The title.
    prefix : str
        Unique id prefix of the figure on the page.
    critical : sequence of complex
        Eigenvalues the view must hold (each design point's critical mode, there and at the
        mean); the sample poles in the right half-plane are always held.
    """
    cloud = np.asarray(cloud).ravel()[:MAX_CLOUD_POINTS]
    nominal = np.asarray(nominal).ravel()
    left, right, top = _window(nominal, cloud, np.asarray(critical, dtype=complex).ravel())
    with new_figure(6.5, 4.6) as (fig, ax):
        ax.scatter(cloud.real, cloud.imag, s=2, color="tab:blue", alpha=0.25, lw=0,
                   rasterized=True, label="samples")
        ax.plot(nominal.real, nominal.imag, "x", color="k", ms=7, mew=1.5,
                label="nominal (mean parameters)")
        for k, (label, lam) in enumerate(design_points):
            ax.plot(lam.real, lam.imag, "o", mfc="none", color=f"C{(k + 1) % 10}", ms=8,
                    mew=1.3, label=plain(label))
        ax.axvline(0.0, color="tab:red", lw=0.8)
        ax.set(xlim=(left, right), ylim=(-top, top), xlabel="Re lambda (1/s)",
               ylabel="Im lambda (rad/s)")
        _readable(ax)
        hz = ax.secondary_yaxis("right", functions=(lambda w: w / (2 * np.pi),
                                                    lambda f: 2 * np.pi * f))
        hz.set_ylabel("frequency (Hz)")
        hz.tick_params(labelsize=8)
        ax.set_title(plain(title))
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.16, 1.0))  # off the Hz axis
        ax.grid(alpha=0.3)
        svg = figure_svg(fig, prefix, title=title)
    return svg, int(np.count_nonzero(cloud.real < left))


def _share(v: Any) -> float:
    """A squared importance factor in percent, drawn within [0, 100] (NaN, not drawn, for what
    is no finite number: the table shows it)."""
    try:
        x = 100.0 * float(v)
    except (TypeError, ValueError, OverflowError):
        return float("nan")
    return min(max(x, 0.0), 100.0) if np.isfinite(x) else float("nan")


def importance_svg(groups: Sequence[tuple[str, Mapping[str, float]]], *, title: str,
                   prefix: str) -> str:
    """Horizontal bars of squared importance factors (%), named, one colour per group.

    Parameters
    ----------
    groups : sequence of (label, mapping name -> fraction)
        Each design point's (or the system's) squared importance factors, summing to 1.
    title : str
        The title.
    prefix : str
        Unique id prefix of the figure on the page.
    """
    names = list(dict.fromkeys(n for _, imp in groups for n in imp))
    height = 0.8 / max(len(groups), 1)
    size = 0.8 + 0.2 * len(names) * (1 + 0.3 * (len(groups) - 1))
    with new_figure(5.0, size) as (fig, ax):
        y = np.arange(len(names))
        for k, (label, imp) in enumerate(groups):
            vals = [_share(imp.get(n, 0.0)) for n in names]
            ax.barh(y + (k - (len(groups) - 1) / 2) * height, vals, height=height,
                    color=f"C{k % 10}", label=plain(label))
        ax.set_yticks(y, [plain(n) for n in names])
        ax.invert_yaxis()
        ax.set(xlabel="squared importance factor (%)", xlim=(0, 100))
        _readable(ax, "x")
        ax.set_title(plain(title))
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))  # off the bars
        ax.grid(alpha=0.3, axis="x")
        return figure_svg(fig, prefix, title=title)
