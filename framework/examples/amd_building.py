"""A 10-story building with an active mass driver on the roof: an illustrative example, not a
published benchmark.

The numbers are chosen here, in kN, t (tonnes), m and s: ten floors of 360 t whose story
stiffnesses fall linearly from 650 MN/m at the ground to 425 MN/m at the roof (first natural
frequency 0.95 Hz), Rayleigh damping of 2 % in the first and third modes, and an active mass
driver of 1 % of the building's mass on the roof, on a spring tuned to 98 % of the first
frequency with 5 % damping.  An LQG compensator is designed on the nominal building with the
third-order Pade model of the mean loop delay (the package's :func:`robustrel.control.design.lqg`:
strain-energy weight, ``R = gamma``), fed by accelerometers on the roof and on floor 5.  Story
masses have a coefficient of variation of 5 %, story stiffnesses 10 %, the delay 10 %; the
excitation is white-noise ground acceleration.  Limit states: stability, the RMS roof
displacement (relative to the ground) and the RMS stroke of the driver.
"""

from __future__ import annotations

from functools import cache

import numpy as np

from robustrel.control.closed_loop import ClosedLoop
from robustrel.control.controllers import Controller
from robustrel.control.delay import Delay
from robustrel.errors import ModelError
from robustrel.limit_states.limit_state import LimitState
from robustrel.limit_states.rms import RMSResponse
from robustrel.limit_states.stability import Stability
from robustrel.reliability.problem import ReliabilityProblem
from robustrel.structures.affine import Affine
from robustrel.structures.damping import RayleighDamping
from robustrel.structures.devices import ActiveMassDriver
from robustrel.structures.linear_structure import LinearStructure
from robustrel.structures.shear_building import story_matrices
from robustrel.uncertainty.distributions import deterministic, normal
from robustrel.uncertainty.domains import positive
from robustrel.uncertainty.parameter_space import Parameter, ParameterSpace

__all__ = ["LIMIT_STATES", "controller", "limit_state", "loop", "nominal", "problem", "space",
           "structure"]

N_STORIES = 10
STORY_MASS = 360.0  # t
#: Story stiffnesses, kN/m, from the ground up.
STORY_STIFFNESS = tuple(650e3 - 25e3 * i for i in range(N_STORIES))
MASS_COV, STIFFNESS_COV = 0.05, 0.10
#: The loop delay: mean (s) and coefficient of variation.
DELAY = (0.020, 0.10)
#: Modal damping ratio of modes 1 and 3 (Rayleigh damping through both).
DAMPING_RATIO = 0.02
#: The driver: mass ratio, tuning ratio to the first frequency and damping ratio.
DRIVER = (0.01, 0.98, 0.05)
#: gamma and the process-to-measurement noise ratio of the LQG design; its sensors.
GAMMA, NOISE_RATIO = 3e-5, 25.0
SENSORS = ("a10", "a5")
#: Two-sided spectral density of the ground acceleration, (m/s^2)^2 s.
SPECTRAL_DENSITY = 1e-3
#: RMS targets: roof displacement (m) and driver stroke (m).
THRESHOLDS = {"roof_drift": 0.016, "stroke": 0.0715}
LIMIT_STATES = ("stability", "roof_drift", "stroke")

MASSES = tuple(f"m{i + 1}" for i in range(N_STORIES))
STIFFNESSES = tuple(f"k{i + 1}" for i in range(N_STORIES))


def _frequencies() -> np.ndarray:
    """Undamped natural frequencies (rad/s) of the nominal building without the driver."""
    K = story_matrices(STIFFNESSES)({k: np.array([v]) for k, v in
                                     zip(STIFFNESSES, STORY_STIFFNESS, strict=True)})[0]
    return np.sqrt(np.linalg.eigvalsh(K / STORY_MASS))


@cache
def structure() -> LinearStructure:
    """The building with the driver (11 degrees of freedom, the driver's labelled
    ``"AMD on 10"``)."""
    w = _frequencies()
    a1 = 2 * DAMPING_RATIO / (w[0] + w[2])
    eye = np.eye(N_STORIES)
    mass = Affine(**{name: np.diag(eye[i]) for i, name in enumerate(MASSES)})
    domains = {name: positive("mass") for name in MASSES}
    domains.update({name: positive("stiffness") for name in STIFFNESSES})
    return LinearStructure(
        mass, story_matrices(STIFFNESSES), damping=RayleighDamping(a1 * w[0] * w[2], a1),
        devices=(ActiveMassDriver(N_STORIES, mass="m_d", stiffness="k_d", damping="c_d"),),
        parameters=(*MASSES, *STIFFNESSES), domains=domains)


def nominal() -> dict[str, float]:
    """Mean of every parameter, the driver's and the delay's included."""
    w1 = _frequencies()[0]
    ratio, tuning, zeta = DRIVER
    md = ratio * N_STORIES * STORY_MASS
    out = dict.fromkeys(MASSES, STORY_MASS)
    out.update(zip(STIFFNESSES, STORY_STIFFNESS, strict=True))
    out.update({"m_d": md, "k_d": md * (tuning * w1) ** 2, "c_d": 2 * zeta * md * tuning * w1,
                "tau": DELAY[0]})
    return out


def space() -> ParameterSpace:
    """Independent Gaussian story masses (5 %), stiffnesses (10 %) and delay (10 %); the
    driver's parameters fixed."""
    mean = nominal()
    params = [Parameter(n, normal(mean[n], MASS_COV * mean[n], name=n), unit="t")
              for n in MASSES]
    params += [Parameter(n, normal(mean[n], STIFFNESS_COV * mean[n], name=n), unit="kN/m")
               for n in STIFFNESSES]
    params.append(Parameter("tau", normal(DELAY[0], DELAY[1] * DELAY[0], name="tau"), unit="s"))
    params += [Parameter(n, deterministic(mean[n]), unit=u)
               for n, u in (("m_d", "t"), ("k_d", "kN/m"), ("c_d", "kN s/m"))]
    return ParameterSpace(params)


@cache
def controller() -> Controller:
    """The LQG compensator designed on the nominal building with the mean delay."""
    from robustrel.control.design import lqg

    return lqg(structure(), nominal(), SENSORS, gamma=GAMMA, delay=Delay("tau"),
               noise_ratio=NOISE_RATIO, control_weight=1.0)


def loop() -> ClosedLoop:
    """The random building under the fixed compensator through the random delay."""
    return ClosedLoop(structure(), controller(), Delay("tau"))


def limit_state(name: str, closed_loop: ClosedLoop | None = None) -> LimitState:
    """``stability``, ``roof_drift`` (RMS ``x10``) or ``stroke`` (RMS ``s1``).

    Parameters
    ----------
    name : str
        One of :data:`LIMIT_STATES`.
    closed_loop : ClosedLoop, optional
        The loop (:func:`loop` by default).
    """
    cl = closed_loop or loop()
    if name == "stability":
        return Stability(cl)
    if name in THRESHOLDS:
        output = "x10" if name == "roof_drift" else "s1"
        return RMSResponse(cl, output, THRESHOLDS[name], spectral_density=SPECTRAL_DENSITY)
    raise ModelError(f"unknown limit state {name!r} of the AMD building; use one of "
                     f"{LIMIT_STATES}")


def problem(name: str) -> ReliabilityProblem:
    """The reliability problem of one limit state.

    Parameters
    ----------
    name : str
        One of :data:`LIMIT_STATES`.
    """
    return ReliabilityProblem(space(), limit_state(name), name=f"amd-building/{name}")
