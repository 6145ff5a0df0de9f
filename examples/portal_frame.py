"""A three-story, one-bay moment frame that is not a shear building: a general M/C/K model.

Each floor moves sideways as a rigid diaphragm (one lateral degree of freedom) and each of its two
joints rotates; columns and beams are Euler-Bernoulli elements (axially rigid), so the stiffness
matrix of the 9 degrees of freedom depends on the columns' and beams' bending stiffnesses, which
are random.  The rotations carry no mass and are condensed out statically for every sample
(``K = K_uu - K_ut K_tt^-1 K_tu``), which no affine form can express: the stiffness is a
callable of the batch.  The numbers are illustrative (kN, t, m, s): floors of 50 t, stories of
3.5 m, a 6 m bay, column bending stiffness 2e5 kN m^2 and beam 3e5 kN m^2, 10 % coefficient of
variation on each, 5 % on the masses; 2 % modal damping; an actuator force between the ground and
the first floor (an ideal active brace) under LQR state feedback through a random 14 ms delay
(10 %).

Run ``python examples/portal_frame.py`` for FORM and SORM of its stability and of the RMS drift of
the first story.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping

import numpy as np

import robustrel as rr
from robustrel.control import design

N = 3
HEIGHT, SPAN = 3.5, 6.0
MASS, COLUMN_EI, BEAM_EI = 50.0, 2.0e5, 3.0e5
COLUMNS = tuple(f"EIc{i + 1}" for i in range(N))
BEAMS = tuple(f"EIb{i + 1}" for i in range(N))
MASSES = tuple(f"m{i + 1}" for i in range(N))
#: Spectral density of the ground acceleration, (m/s^2)^2 s, and the drift target (m).
SPECTRAL_DENSITY, DRIFT_TARGET = 1e-3, 1.1e-3


def _column(ei: np.ndarray, h: float) -> np.ndarray:
    """Stiffness (N, 4, 4) of a column in (sway at the bottom, rotation at the bottom, sway at the
    top, rotation at the top)."""
    k = np.array([[12, 6 * h, -12, 6 * h], [6 * h, 4 * h * h, -6 * h, 2 * h * h],
                  [-12, -6 * h, 12, -6 * h], [6 * h, 2 * h * h, -6 * h, 4 * h * h]])
    return ei[:, None, None] / h ** 3 * k


def frame_matrix(p: Mapping[str, np.ndarray], n: int = N) -> np.ndarray:
    """The stiffness (N, 3n, 3n) of an n-story frame before condensation: sways ``0..n-1``, then
    the rotations of the left and right joints of floor i at ``n + 2 i`` and ``n + 2 i + 1``.

    Parameters
    ----------
    p : mapping name -> (N,) array
        The batch (``EIc1..``, ``EIb1..``).
    n : int
        Stories.
    """
    eic = np.column_stack([np.asarray(p[f"EIc{i + 1}"], dtype=float) for i in range(n)])
    eib = np.column_stack([np.asarray(p[f"EIb{i + 1}"], dtype=float) for i in range(n)])
    K = np.zeros((len(eic), 3 * n, 3 * n))
    for story in range(n):
        for side in (0, 1):
            top_rot = n + 2 * story + side
            bottom = [None, None] if story == 0 else [story - 1, n + 2 * (story - 1) + side]
            dofs = [bottom[0], bottom[1], story, top_rot]
            ke = _column(eic[:, story], HEIGHT)
            for a, da in enumerate(dofs):
                for b, db in enumerate(dofs):
                    if da is not None and db is not None:
                        K[:, da, db] += ke[:, a, b]
        left, right = n + 2 * story, n + 2 * story + 1
        kb = eib[:, story] / SPAN
        K[:, left, left] += 4 * kb
        K[:, right, right] += 4 * kb
        K[:, left, right] += 2 * kb
        K[:, right, left] += 2 * kb
    return K


def frame_stiffness(p: Mapping[str, np.ndarray]) -> np.ndarray:
    """The condensed lateral stiffness (N, 3, 3) of a batch of bending stiffnesses: the joint
    rotations carry no mass and are eliminated statically, ``K_uu - K_ut K_tt^-1 K_tu``.

    Parameters
    ----------
    p : mapping name -> (N,) array
        The batch.
    """
    K = frame_matrix(p, N)
    uu, tt = slice(0, N), slice(N, 3 * N)
    return K[:, uu, uu] - K[:, uu, tt] @ np.linalg.solve(K[:, tt, tt], K[:, tt, uu])


def structure() -> rr.LinearStructure:
    """The frame: lumped floor masses, the condensed stiffness, 2 % modal damping and an actuator
    between the ground and the first floor."""
    eye = np.eye(N)
    mass = rr.Affine(**{name: np.diag(eye[i]) for i, name in enumerate(MASSES)})
    domains = {name: rr.positive("mass") for name in MASSES}
    domains.update({name: rr.positive("bending stiffness") for name in (*COLUMNS, *BEAMS)})
    actuator = np.zeros((N, 1))
    actuator[0, 0] = 1.0  # kN per unit input, on the first floor (reaction on the ground)
    return rr.LinearStructure(mass, frame_stiffness, actuator, damping=rr.ModalDamping(0.02),
                              parameters=(*MASSES, *COLUMNS, *BEAMS), domains=domains)


def space() -> rr.ParameterSpace:
    """Masses 5 %, bending stiffnesses 10 %, the delay 14 ms +- 10 %."""
    params = {name: rr.normal(MASS, 0.05 * MASS, name=name, unit="t") for name in MASSES}
    params.update({name: rr.normal(COLUMN_EI, 0.1 * COLUMN_EI, name=name, unit="kN m^2")
                   for name in COLUMNS})
    params.update({name: rr.normal(BEAM_EI, 0.1 * BEAM_EI, name=name, unit="kN m^2")
                   for name in BEAMS})
    params["tau"] = rr.normal(0.014, 0.0014, name="tau", unit="s")
    return rr.ParameterSpace(params)


def loop() -> rr.ClosedLoop:
    """LQR on the nominal frame (strain-energy weight, R = 1e-4 per kN^2) through the delay."""
    s = space()
    nominal = dict(zip(s.names, s.means, strict=True))
    gain = design.lqr(structure(), nominal, gamma=1e-4, control_weight=1.0)
    return rr.ClosedLoop(structure(), gain, rr.Delay("tau"))


def problems() -> dict[str, rr.ReliabilityProblem]:
    """Stability and the RMS drift of the first story."""
    cl = loop()
    return {"stability": rr.ReliabilityProblem(space(), rr.Stability(cl), name="frame/stability"),
            "drift": rr.ReliabilityProblem(
                space(), rr.RMSResponse(cl, "d1", DRIFT_TARGET,
                                        spectral_density=SPECTRAL_DENSITY), name="frame/drift")}


def main(methods: tuple[str, ...] = ("form", "sorm")) -> dict[str, rr.ReliabilityResult]:
    """Analyse both limit states with each method and print one line per result.

    Parameters
    ----------
    methods : tuple of str
        Back-ends to run.
    """
    out = {}
    for name, problem in problems().items():
        for method in methods:
            result = rr.analyze(problem, method, seed=0)
            out[f"{name}/{method}"] = result
            print(f"{name:10s} {method:5s} p = {result.failure_probability:.4g}  "
                  f"beta = {result.beta:.4f}  {result.status}  "
                  f"{result.n_evaluations} evaluations")
    return out


if __name__ == "__main__":
    main(tuple(sys.argv[1:]) or ("form", "sorm"))
