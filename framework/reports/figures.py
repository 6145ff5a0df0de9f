"""Monte Carlo distribution functions of the paper's figures, as data and as PNG files.

The data functions need only NumPy; writing PNG files needs matplotlib (extra ``plot``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from robustrel.control.closed_loop import ClosedLoop
from robustrel.errors import ModelError
from robustrel.limit_states.stationary_response import rms
from robustrel.reports.atomic_files import atomic_save
from robustrel.uncertainty.parameter_space import ParameterSpace

__all__ = ["cdf_label", "monte_carlo_rms", "plot_cdfs"]


def monte_carlo_rms(loop: ClosedLoop, space: ParameterSpace, output: str, *, n_samples: int,
                    seed: int = 0, spectral_density: Any = 1.0) -> np.ndarray:
    """Sorted Monte Carlo sample (n,) of the stationary RMS of ``output`` (inf if unstable)."""
    if n_samples < 1:
        raise ModelError(f"n_samples must be >= 1, got {n_samples!r}")
    _, x = space.sample(n_samples, np.random.default_rng(seed))
    values = rms(loop, space.as_mapping(x), [output], spectral_density)[:, 0]
    return np.sort(values)


def cdf_label(label: str, values: Any, infinite: str = "unstable, RMS infinite") -> str:
    """``label``, followed where some values are not finite by where its CDF stops and why.

    Parameters
    ----------
    label : str
        The curve's name.
    values : array_like
        Its sample.
    infinite : str
        What a non-finite value means.
    """
    v = np.asarray(values, dtype=float)
    n_inf = int(np.count_nonzero(~np.isfinite(v)))
    if not n_inf:
        return label
    top = 1.0 - n_inf / v.size
    return f"{label} (stops at {top:.3g}: {100 * n_inf / v.size:.2g} % {infinite})"


def plot_cdfs(samples: Mapping[str, np.ndarray], path: str | Path, *, xlabel: str, title: str,
              xlim: Sequence[float] | None = None) -> Path:
    """Empirical CDFs of several samples on one axis, written as a PNG file.

    A sample with infinite values (unstable systems, whose RMS is infinite) has a curve that
    stops below 1; its legend entry says where and why.

    Parameters
    ----------
    samples : mapping label -> array_like
        The samples, one curve each.
    path : str or Path
        The PNG file.
    xlabel, title : str
        The axis label and the title.
    xlim : (float, float), optional
        The horizontal range.
    """
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as exc:  # pragma: no cover - exercised without the plot extra
        raise ModelError("figures need matplotlib: pip install 'robustrel[plot]'") from exc
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(6, 4.2))
    for label, values in samples.items():
        v = np.sort(np.asarray(values, dtype=float))
        ax.step(v, np.arange(1, len(v) + 1) / len(v), where="post", label=cdf_label(label, v))
    ax.set_xlabel(xlabel)
    ax.set_ylabel("cumulative probability")
    if xlim is not None:
        ax.set_xlim(*xlim)
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    ax.set_title(title)
    fig.tight_layout()
    fmt = Path(path).suffix.lstrip(".").lower() or "png"  # png, or svg for a web page
    atomic_save(path, lambda fh: fig.savefig(fh, format=fmt, dpi=120))
    plt.close(fig)
    return path
