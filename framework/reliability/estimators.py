"""Small statistical helpers shared by sampling back-ends (built-in and third-party).

Kept in the core so that plugins need not import each other: the reliability index of a
probability, the Clopper-Pearson interval, an empirical CDF in the form results carry, and the
check of a sampling budget.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy import special, stats

from robustrel.errors import ModelError
from robustrel.uncertainty import standard_normal as standard_normal

__all__ = ["beta_from_log_probability", "beta_from_probability", "check_sampling_budget",
           "clopper_pearson", "empirical_cdf"]


def beta_from_probability(p: float) -> float:
    """``-Phi^{-1}(p)``, with ``+inf`` for ``p <= 0`` and ``-inf`` for ``p >= 1``.

    Parameters
    ----------
    p : float
        A probability.
    """
    if p <= 0:
        return math.inf
    if p >= 1:
        return -math.inf
    return float(-standard_normal.ppf(p))


def beta_from_log_probability(log_p: float) -> float:
    """``-Phi^{-1}(exp(log_p))``: the index of a probability given by its logarithm, finite far
    below the float range (``log_p = -804.6`` gives 40).

    Parameters
    ----------
    log_p : float
        Natural logarithm of a probability (``<= 0``).
    """
    if math.isnan(log_p) or log_p > 0:
        raise ModelError(f"log_p must be a number <= 0, got {log_p!r}")
    return float(-special.ndtri_exp(log_p))


def clopper_pearson(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Exact binomial confidence interval for ``k`` failures in ``n`` trials.

    Parameters
    ----------
    k : int
        Failures.
    n : int
        Trials.
    confidence : float
        Level of the interval.
    """
    if not 0 < confidence < 1 or n < 1 or not 0 <= k <= n:
        raise ModelError(f"clopper_pearson needs 0 <= k <= n, n >= 1 and 0 < confidence < 1; "
                         f"got k={k!r}, n={n!r}, confidence={confidence!r}")
    a = 1.0 - confidence
    lo = 0.0 if k == 0 else float(stats.beta.ppf(a / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(stats.beta.ppf(1 - a / 2, k + 1, n - k))
    return lo, hi


def empirical_cdf(values: np.ndarray, n_points: int = 2000) -> dict[str, np.ndarray]:
    """``{"g": sorted values, "probability": P(G <= g)}`` on at most ``n_points`` points.

    Parameters
    ----------
    values : array_like
        Samples.
    n_points : int
        Most points kept.
    """
    gs = np.sort(np.asarray(values, dtype=float).ravel())
    if gs.size == 0:
        return {}
    idx = np.unique(np.linspace(0, len(gs) - 1, min(n_points, len(gs))).astype(int))
    return {"g": gs[idx], "probability": (idx + 1) / len(gs)}


def cdf_summary(values: np.ndarray, n_points: int = 2000) -> dict[str, Any]:
    """What :func:`merged_cdf` needs of one chunk's values: their number, and their order
    statistics at most ``n_points`` evenly spaced ranks (all of them if there are fewer),
    as JSON values (a checkpoint writes them).

    Parameters
    ----------
    values : array_like
        One chunk's samples.
    n_points : int
        Most order statistics kept.
    """
    gs = np.sort(np.asarray(values, dtype=float).ravel())
    idx = np.unique(np.linspace(0, len(gs) - 1, min(n_points, len(gs))).astype(int))
    return {"n": len(gs), "ranks": idx.tolist(), "g": gs[idx].tolist()}


def merged_cdf(summaries: list[dict[str, Any]], n_points: int = 2000) -> dict[str, np.ndarray]:
    """The empirical CDF of several chunks (:func:`empirical_cdf`'s form) from their summaries.

    Each order statistic kept stands for the ranks from the one kept before it, so one chunk
    gives exactly :func:`empirical_cdf` of its values, and several chunks a CDF within one
    summary step of the pooled one (at most ``1 / n_points`` of each chunk's probability).
    The chunks are pooled in their order, ties kept in it, so the result does not depend on
    where they were computed.

    Parameters
    ----------
    summaries : list of dict
        :func:`cdf_summary` of each chunk, in the chunks' order.
    n_points : int
        Most points kept.
    """
    parts = [s for s in summaries if s["n"]]
    if not parts:
        return {}
    g = np.concatenate([np.asarray(s["g"], dtype=float) for s in parts])
    weight = np.concatenate([np.diff(np.asarray(s["ranks"]), prepend=-1) for s in parts])
    order = np.argsort(g, kind="stable")
    g, cum = g[order], np.cumsum(weight[order])
    total = sum(int(s["n"]) for s in parts)
    if len(parts) == 1:
        return {"g": g, "probability": cum / total}
    idx = np.unique(np.linspace(0, len(g) - 1, min(n_points, len(g))).astype(int))
    return {"g": g[idx], "probability": cum[idx] / total}


def check_sampling_budget(target_cov: float, max_samples: int, batch_size: int) -> None:
    """Raise a :class:`ModelError` naming a non-positive target or budget.

    Parameters
    ----------
    target_cov : float
        Target coefficient of variation.
    max_samples, batch_size : int
        Budget and batch of evaluations.
    """
    if not target_cov > 0:
        raise ModelError(f"target_cov must be > 0, got {target_cov!r}")
    if int(max_samples) < 1 or int(batch_size) < 1:
        raise ModelError(f"max_samples and batch_size must be >= 1, got {max_samples!r}, "
                         f"{batch_size!r}")
