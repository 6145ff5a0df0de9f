"""Two controlled buildings of our own and an independent crude Monte Carlo reference for them.

The structures are posed through robustrel's public API only (``rr.ShearBuilding`` with
devices, ``robustrel.control.design.lqr`` at the nominal values, ``rr.Delay``,
``rr.ClosedLoop``).  The reference answers use none of robustrel's reliability machinery: the
parameters are sampled with numpy from the stated marginals (written out here from their
means and standard deviations), each sample's closed-loop matrices come from the public
``ClosedLoop.matrices`` and the rest is numpy/scipy: stability from the eigenvalues, the
stationary RMS from the modal solution of ``A X + X A^T + 2 pi E S E^T = 0`` (robustrel's
convention, ``framework/limit_states/stationary_response.py``), checked against
``scipy.linalg.solve_continuous_lyapunov`` on a subset and replaced by it where the
eigenvectors are ill-conditioned, and an exact binomial (Clopper-Pearson) interval.

1. :func:`two_actuator_building`: three stories, active tendons on floors 1 and 2, ONE
   random delay shared by both channels (``rr.Delay("tau")``: the same Pade block, of the same
   delay, on every channel), LQR at the means; 12 random variables.  The RMS roof
   displacement has an instability branch: the delay drives the loop unstable at about
   1.5 times its mean.
2. :func:`braced_building`: three stories, an ``rr.ActiveBrace`` in story 1, LQR at the means,
   a delay around 5 ms, lognormal stiffnesses.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping

import numpy as np
import scipy.linalg
from scipy import stats

import robustrel as rr
from robustrel.control import design

#: Marginals as (kind, mean, standard deviation); kind "normal" or "lognormal" (the lognormal
#: given by the mean and standard deviation of the variable itself, not of its logarithm).
Marginals = Mapping[str, tuple[str, float, float]]


def space(marginals: Marginals, fixed: Mapping[str, float] | None = None) -> rr.ParameterSpace:
    """The robustrel ParameterSpace of ``marginals`` (and deterministic ``fixed`` values)."""
    make = {"normal": rr.normal, "lognormal": rr.lognormal}
    items = {n: make[kind](mean, std, name=n) for n, (kind, mean, std) in marginals.items()}
    items.update({n: rr.deterministic(v) for n, v in (fixed or {}).items()})
    return rr.ParameterSpace(items)


def sample(marginals: Marginals, n: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """``n`` independent samples of every parameter, drawn with numpy (not robustrel)."""
    out = {}
    for name, (kind, mean, std) in marginals.items():
        if kind == "normal":
            out[name] = rng.normal(mean, std, n)
        elif kind == "lognormal":
            s2 = math.log(1.0 + (std / mean) ** 2)  # variance of the logarithm
            out[name] = rng.lognormal(math.log(mean) - 0.5 * s2, math.sqrt(s2), n)
        else:  # pragma: no cover - a typo in this module
            raise ValueError(kind)
    return out


# --------------------------------------------------------------------------------------------
# Structure 1: two tendons, one shared delay
# --------------------------------------------------------------------------------------------

#: Tendon stiffness (both tendons, nominal) and angle; force on the floor -4 k_c cos(alpha) u.
TENDON_STIFFNESS = 200.0
TENDON_ANGLE = 30.0

TWO_ACTUATOR_MARGINALS: dict[str, tuple[str, float, float]] = {
    "m1": ("normal", 1.0, 0.05), "m2": ("normal", 1.0, 0.05), "m3": ("normal", 0.8, 0.04),
    "k1": ("lognormal", 1500.0, 150.0), "k2": ("lognormal", 1300.0, 130.0),
    "k3": ("lognormal", 1000.0, 100.0),
    "c1": ("lognormal", 1.5, 0.3), "c2": ("lognormal", 1.3, 0.26), "c3": ("lognormal", 1.0, 0.2),
    "kc1": ("lognormal", TENDON_STIFFNESS, 20.0), "kc2": ("lognormal", TENDON_STIFFNESS, 20.0),
    "tau": ("normal", 0.010, 0.0015),
}
#: LQR: R = gamma * control_weight * I with the strain-energy state weight.
TWO_ACTUATOR_GAMMA = 1.0
#: The RMS response and its target (m): P(RMS x3 > target) is a few 1e-3.
TWO_ACTUATOR_OUTPUT = "x3"
TWO_ACTUATOR_TARGET = 0.0335


def means(marginals: Marginals) -> dict[str, float]:
    return {n: mean for n, (_, mean, _) in marginals.items()}


def two_actuator_loop() -> rr.ClosedLoop:
    """3-story shear building, tendons on floors 1 and 2, one shared third-order Pade delay,
    LQR designed on the delay-free plant at the means (12 closed-loop states)."""
    structure = rr.ShearBuilding(
        mass=["m1", "m2", "m3"], stiffness=["k1", "k2", "k3"], damping=["c1", "c2", "c3"],
        devices=[rr.ActiveTendon(1, stiffness="kc1", angle=TENDON_ANGLE),
                 rr.ActiveTendon(2, stiffness="kc2", angle=TENDON_ANGLE)])
    gain = design.lqr(structure, means(TWO_ACTUATOR_MARGINALS), gamma=TWO_ACTUATOR_GAMMA,
                      control_weight=TENDON_STIFFNESS)
    return rr.ClosedLoop(structure, gain, rr.Delay("tau", order=3))


# --------------------------------------------------------------------------------------------
# Structure 2: active brace in story 1
# --------------------------------------------------------------------------------------------

BRACE_ANGLE = 30.0
BRACED_MARGINALS: dict[str, tuple[str, float, float]] = {
    "m1": ("normal", 1.0, 0.05), "m2": ("normal", 1.0, 0.05), "m3": ("normal", 1.0, 0.05),
    "k1": ("lognormal", 1200.0, 120.0), "k2": ("lognormal", 1000.0, 100.0),
    "k3": ("lognormal", 800.0, 80.0), "k_b": ("lognormal", 600.0, 60.0),
    "tau": ("normal", 0.005, 0.0008),
}
BRACED_FIXED = {"c1": 1.0, "c2": 1.0, "c3": 1.0}
BRACED_GAMMA = 1.0
BRACED_CONTROL_WEIGHT = 15.0
BRACED_OUTPUT = "d1"
BRACED_TARGET = 0.0197


def braced_loop() -> rr.ClosedLoop:
    """3-story shear building with an active brace (ground to floor 1, at 30 degrees), LQR at
    the means, a third-order Pade delay (9 closed-loop states)."""
    structure = rr.ShearBuilding(
        mass=["m1", "m2", "m3"], stiffness=["k1", "k2", "k3"], damping=["c1", "c2", "c3"],
        devices=[rr.ActiveBrace(0, 1, stiffness="k_b", angle=BRACE_ANGLE)])
    gain = design.lqr(structure, {**means(BRACED_MARGINALS), **BRACED_FIXED},
                      gamma=BRACED_GAMMA, control_weight=BRACED_CONTROL_WEIGHT)
    return rr.ClosedLoop(structure, gain, rr.Delay("tau", order=3))


# --------------------------------------------------------------------------------------------
# The independent crude Monte Carlo reference
# --------------------------------------------------------------------------------------------

def clopper_pearson(k: int, n: int, level: float = 0.99) -> tuple[float, float]:
    """Exact binomial interval of ``k`` successes in ``n`` trials."""
    a = 1.0 - level
    lo = 0.0 if k == 0 else float(stats.beta.ppf(a / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(stats.beta.ppf(1 - a / 2, k + 1, n - k))
    return lo, hi


#: Eigenvector matrices conditioned worse than this (1-norm) go to SciPy's Lyapunov solver.
COND_LIMIT = 1e6


def modal_variance(A: np.ndarray, E: np.ndarray, c: np.ndarray, S: float = 1.0
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Stationary variance of ``y = c z`` for ``z' = A z + E w``, ``w`` white of two-sided
    density ``S`` (covariance ``X`` of ``A X + X A^T + 2 pi S E E^T = 0``), for a stack
    ``A (N, n, n), E (N, n, 1), c (N, n)``; and each sample's largest ``Re lambda``.

    Modal form: ``A = V diag(lambda) V^-1``, ``b = V^-1 E``, ``w = c V``:
    ``var = -2 pi S sum_ij w_i b_i conj(w_j b_j) / (lambda_i + conj(lambda_j))``.  ``inf``
    where the loop is unstable; samples with ill-conditioned ``V`` are solved by SciPy.
    """
    lam, V = np.linalg.eig(A)
    re_max = lam.real.max(axis=1)
    var = np.full(len(A), np.inf)
    stable = np.flatnonzero(re_max < 0)
    if stable.size:
        Vs = V[stable]  # unit columns
        with np.errstate(all="ignore"):
            Vi = np.linalg.inv(Vs)
            cond = np.abs(Vs).sum(axis=1).max(axis=1) * np.abs(Vi).sum(axis=1).max(axis=1)
        b = (Vi @ E[stable].astype(complex))[..., 0]  # (M, n)
        wb = np.einsum("mi,mij->mj", c[stable].astype(complex), Vs) * b  # (M, n)
        ls = lam[stable]
        den = ls[:, :, None] + np.conj(ls)[:, None, :]
        v = -2.0 * np.pi * S * np.einsum("mi,mij,mj->m", wb, 1.0 / den, np.conj(wb),
                                         optimize=True).real
        bad = ~(np.isfinite(cond) & (cond < COND_LIMIT))
        for j in np.flatnonzero(bad):
            i = stable[j]
            X = scipy.linalg.solve_continuous_lyapunov(A[i], -2.0 * np.pi * S * E[i] @ E[i].T)
            v[j] = c[i] @ X @ c[i]
        var[stable] = v
    return var, re_max


def lyapunov_variance(A: np.ndarray, E: np.ndarray, c: np.ndarray, S: float = 1.0) -> np.ndarray:
    """The same variance, one SciPy Bartels-Stewart solve per (stable) sample: the check of
    :func:`modal_variance`."""
    out = np.empty(len(A))
    for i in range(len(A)):
        X = scipy.linalg.solve_continuous_lyapunov(A[i], -2.0 * np.pi * S * E[i] @ E[i].T)
        out[i] = c[i] @ X @ c[i]
    return out


@dataclasses.dataclass(frozen=True)
class CrudeReference:
    """Counts of a crude Monte Carlo run and their 99 % Clopper-Pearson intervals."""

    n: int
    n_rms: int  # RMS >= target or unstable
    n_unstable: int
    max_check_error: float  # modal against SciPy's Lyapunov, relative, on a subset
    elapsed_s: float

    @property
    def p_rms(self) -> float:
        return self.n_rms / self.n

    @property
    def p_unstable(self) -> float:
        return self.n_unstable / self.n

    @property
    def ci_rms(self) -> tuple[float, float]:
        return clopper_pearson(self.n_rms, self.n)

    @property
    def ci_unstable(self) -> tuple[float, float]:
        return clopper_pearson(self.n_unstable, self.n)

    @property
    def unstable_share(self) -> float:
        return self.n_unstable / self.n_rms

    def describe(self) -> str:
        lo, hi = self.ci_rms
        ulo, uhi = self.ci_unstable
        return (f"crude MC n={self.n}: P(RMS>target)={self.p_rms:.4g} [{lo:.4g}, {hi:.4g}] "
                f"({self.n_rms} failures), P(unstable)={self.p_unstable:.4g} "
                f"[{ulo:.4g}, {uhi:.4g}] ({self.n_unstable}), unstable share "
                f"{self.unstable_share:.3f}, modal-vs-scipy {self.max_check_error:.1e}, "
                f"{self.elapsed_s:.0f} s")


def crude_reference(loop: rr.ClosedLoop, marginals: Marginals, fixed: Mapping[str, float],
                    output: str, target: float, n: int, *, seed: int, batch: int = 20_000,
                    checks: int = 200, spectral_density: float = 1.0,
                    log: Callable[[str], None] | None = None) -> CrudeReference:
    """Crude Monte Carlo of ``P(RMS(output) >= target or unstable)`` and of ``P(unstable)``.

    The first ``checks`` stable samples are solved by SciPy as well; the largest relative
    difference is returned (a wrong modal formula would show there).
    """
    import time

    rng = np.random.default_rng(seed)
    t0 = time.perf_counter()
    n_rms = n_unstable = done = 0
    check_error = 0.0
    while done < n:
        m = min(batch, n - done)
        p = sample(marginals, m, rng)
        p.update({k: np.full(m, v) for k, v in fixed.items()})
        cl = loop.matrices(p, outputs=[output])
        var, re_max = modal_variance(cl.A, cl.E, cl.C[:, 0, :], spectral_density)
        unstable = re_max >= 0
        fail = unstable | (np.sqrt(var) >= target)
        n_rms += int(fail.sum())
        n_unstable += int(unstable.sum())
        if done == 0 and checks:
            idx = np.flatnonzero(~unstable)[:checks]
            ref = lyapunov_variance(cl.A[idx], cl.E[idx], cl.C[idx, 0, :], spectral_density)
            check_error = float(np.max(np.abs(var[idx] / ref - 1.0)))
        done += m
        if log:
            log(f"{done}/{n}: {n_rms} RMS failures, {n_unstable} unstable, "
                f"{time.perf_counter() - t0:.0f} s")
    return CrudeReference(n=n, n_rms=n_rms, n_unstable=n_unstable,
                          max_check_error=check_error, elapsed_s=time.perf_counter() - t0)


def problems(loop: rr.ClosedLoop, marginals: Marginals, fixed: Mapping[str, float],
             output: str, target: float
             ) -> tuple[rr.ReliabilityProblem, rr.ReliabilityProblem]:
    """The robustrel problems: RMS of ``output`` exceeding ``target``, and instability."""
    sp = space(marginals, fixed)
    return (rr.ReliabilityProblem(sp, rr.RMSResponse(loop, output, target), name="rms"),
            rr.ReliabilityProblem(sp, rr.Stability(loop), name="stability"))
