"""The paper's examples, ready-made: Spencer et al. (1994), section 3.1 (SDOF) and its numbers.

``sdof_problem("kalman", "stability")`` is the stability analysis of the Kalman-filter controlled
single-degree-of-freedom tendon structure, with the random parameters of Table 1 and the
controllers of Table 2.  The published values travel with the package (``reference()``); nothing
here reads them to compute a result.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from functools import cache
from importlib import resources
from typing import Any

import numpy as np

from robustrel.control.closed_loop import ClosedLoop
from robustrel.control.controllers import Controller, LTIController, StaticGain
from robustrel.control.delay import Delay
from robustrel.errors import ModelError
from robustrel.limit_states.limit_state import LimitState
from robustrel.limit_states.rms import RMSControl, RMSResponse
from robustrel.limit_states.stability import Stability
from robustrel.reliability.problem import ReliabilityProblem
from robustrel.structures.shear_building import ShearBuilding
from robustrel.uncertainty.distributions import deterministic, normal
from robustrel.uncertainty.parameter_space import Parameter, ParameterSpace

__all__ = [
    "SDOF_CONTROLLERS",
    "SDOF_LIMIT_STATES",
    "reference",
    "sdof_controller",
    "sdof_limit_state",
    "sdof_loop",
    "sdof_nominal_rms",
    "sdof_problem",
    "sdof_space",
    "threedof_controller",
    "threedof_limit_state",
    "threedof_loop",
    "threedof_problem",
    "threedof_space",
]

SDOF_CONTROLLERS = ("lqr", "phase", "kalman")
SDOF_LIMIT_STATES = ("stability", "rms_displacement", "rms_control")
#: Table 1: means and standard deviations (inch, lbf, s; tau in seconds, alpha in degrees).
SDOF_TABLE1 = {
    "m": (16.69, 1.669), "c": (9.02, 0.902), "k": (7934.0, 793.4), "tau": (0.020, 0.002),
    "k_c": (2124.0, 0.0), "alpha": (36.0, 0.0),
}
#: Targets of Tables 5 and 6 (inch).
SDOF_THRESHOLDS = {"rms_displacement": 0.018, "rms_control": 0.055}
#: gamma of the performance index J = k sigma_x^2 + gamma k_c sigma_u^2 (Table 3 uses 1).
TABLE3_GAMMA = 1.0


@cache
def reference() -> dict[str, Any]:
    """The paper's published numbers and the conventions needed to reproduce them."""
    text = resources.files(__package__).joinpath("spencer1994.json").read_text()
    return json.loads(text)


#: Units of the paper's parameters (inch, pound-force, second), by the first letter of the name.
UNITS = {"m": "lbf s^2/in", "c": "lbf s/in", "k": "lbf/in", "t": "s", "a": "degrees"}


def _gaussian_space(table: Mapping[str, tuple[float, float]], label: str,
                    overrides: Mapping[str, tuple[float, float]]) -> ParameterSpace:
    """Independent Gaussians from (mean, std) pairs; std 0 makes a parameter deterministic."""
    table = dict(table)
    for name, value in overrides.items():
        if name not in table:
            raise ModelError(f"unknown {label} parameter {name!r}; use one of {list(table)}")
        table[name] = value
    return ParameterSpace([Parameter(n, normal(mu, sd, name=n) if sd > 0 else deterministic(mu),
                                     unit=UNITS[n[0]]) for n, (mu, sd) in table.items()])


def sdof_space(**overrides: tuple[float, float]) -> ParameterSpace:
    """Table 1 as a ParameterSpace: m, c, k, tau independent Gaussian; k_c, alpha fixed.

    ``overrides`` replaces (mean, std) of a parameter, e.g. ``tau=(0.001, 0.0001)``.

    Parameters
    ----------
    **overrides : (float, float)
        (mean, std) of a parameter to replace, e.g. ``tau=(0.001, 0.0001)``.
    """
    return _gaussian_space(SDOF_TABLE1, "SDOF", overrides)


def sdof_controller(name: str) -> Controller:
    """Table 2 controller ``lqr``, ``phase`` or ``kalman``; u = -(k_x(s) x + k_v(s) x').

    Parameters
    ----------
    name : str
        ``lqr``, ``phase`` or ``kalman``.
    """
    c = reference()["sdof"]["table2_controllers"]
    if name not in SDOF_CONTROLLERS:
        raise ModelError(f"unknown SDOF controller {name!r}; use one of {SDOF_CONTROLLERS}")
    if name in ("lqr", "phase"):
        return StaticGain([c[name]["k_x"], c[name]["k_v"]], sensors=("x", "v"))
    kal = c["kalman"]
    return LTIController.from_polynomials([kal["k_x_num"], kal["k_v_num"]], kal["den"],
                                          sensors=("x", "v"))


def sdof_loop(controller: str, *, pade_order: int = 3) -> ClosedLoop:
    """The SDOF structure under ``controller`` through a Pade model of the random delay.

    Parameters
    ----------
    controller : str
        A controller of Table 2.
    pade_order : int
        Order of the Pade model of the delay.
    """
    return ClosedLoop(ShearBuilding(1), sdof_controller(controller),
                      Delay("tau", order=pade_order))


def sdof_limit_state(limit_state: str, loop: ClosedLoop) -> LimitState:
    """``stability``, ``rms_displacement`` (0.018 in) or ``rms_control`` (0.055 in).

    Parameters
    ----------
    limit_state : str
        ``stability``, ``rms_displacement`` or ``rms_control``.
    loop : ClosedLoop
        The loop it is asked of.
    """
    if limit_state == "stability":
        return Stability(loop)
    if limit_state == "rms_displacement":
        return RMSResponse(loop, "x", SDOF_THRESHOLDS[limit_state])
    if limit_state == "rms_control":
        return RMSControl(loop, SDOF_THRESHOLDS[limit_state])
    raise ModelError(f"unknown SDOF limit state {limit_state!r}; use one of {SDOF_LIMIT_STATES}")


def sdof_problem(controller: str, limit_state: str, *, pade_order: int = 3,
                 space: ParameterSpace | None = None) -> ReliabilityProblem:
    """The reliability problem of one (controller, limit state) cell of Tables 4-6.

    Parameters
    ----------
    controller : str
        A controller of Table 2.
    limit_state : str
        ``stability``, ``rms_displacement`` or ``rms_control``.
    pade_order : int
        Order of the Pade model of the delay.
    space : ParameterSpace, optional
        Table 1 by default.
    """
    loop = sdof_loop(controller, pade_order=pade_order)
    return ReliabilityProblem(space or sdof_space(), sdof_limit_state(limit_state, loop),
                              name=f"spencer1994-sdof/{controller}/{limit_state}")


def sdof_nominal_rms(controller: str) -> dict[str, float]:
    """Table 3 quantities at the mean parameters: sigma_x, sigma_xdot, sigma_u and J.

    Parameters
    ----------
    controller : str
        A controller of Table 2.
    """
    from robustrel.limit_states.stationary_response import rms

    space = sdof_space()
    means = dict(zip(space.names, space.means, strict=True))
    sx, sv, su = rms(sdof_loop(controller), means, ["x", "v", "u"])[0]
    J = means["k"] * sx ** 2 + TABLE3_GAMMA * means["k_c"] * su ** 2
    if not np.isfinite(J):
        raise ModelError(f"controller {controller!r} is unstable at the mean parameters")
    return {"sigma_x": float(sx), "sigma_xdot": float(sv), "sigma_u": float(su), "J": float(J)}


# ---------------------------------------------------------------------- three-story building
THREEDOF_CONTROLLERS = ("state_feedback_g200", "accel_feedback_g200", "accel_feedback_g5000")
THREEDOF_LIMIT_STATES = ("stability", "rms_displacement", "rms_control")
#: Table 7 (inch, lbf, s; tau in seconds, alpha in degrees).
THREEDOF_TABLE7 = {
    "m1": (5.6, 0.56), "m2": (5.6, 0.56), "m3": (5.6, 0.56),
    "c1": (2.6, 0.26), "c2": (6.3, 0.63), "c3": (0.35, 0.035),
    "k1": (5034.0, 503.4), "k2": (10965.0, 1096.5), "k3": (6135.0, 613.5),
    "tau": (0.036, 0.0036), "k_c": (2124.0, 0.0), "alpha": (36.0, 0.0),
}
#: Sensors and gamma of the three LQG controllers of section 3.2.
THREEDOF_DESIGNS = {
    "state_feedback_g200": (("x1", "x2", "x3", "v1", "v2", "v3"), 200.0),
    "accel_feedback_g200": (("a1", "a2", "a3"), 200.0),
    "accel_feedback_g5000": (("a1", "a2", "a3"), 5000.0),
}
#: Targets of Tables 9 (top-floor RMS displacement) and 10 (RMS control), inch.
THREEDOF_THRESHOLDS = {
    "rms_displacement": {"state_feedback_g200": 0.16, "accel_feedback_g200": 0.16,
                         "accel_feedback_g5000": 0.30},
    "rms_control": {"state_feedback_g200": 8.5e-3, "accel_feedback_g200": 8.5e-3,
                    "accel_feedback_g5000": 3.0e-3},
}


def threedof_space(**overrides: tuple[float, float]) -> ParameterSpace:
    """Table 7 as a ParameterSpace: ten independent Gaussians; k_c and alpha fixed.

    Parameters
    ----------
    **overrides : (float, float)
        (mean, std) of a parameter to replace, e.g. ``tau=(0.001, 0.0001)``.
    """
    return _gaussian_space(THREEDOF_TABLE7, "3DOF", overrides)


def _means(space: ParameterSpace) -> dict[str, float]:
    return dict(zip(space.names, space.means, strict=True))


def threedof_controller(name: str, *, design_delay: float | None = None,
                        pade_order: int = 3) -> Controller:
    """One of the three LQG compensators of section 3.2, designed on the nominal building with
    the Pade model of the delay (``design_delay`` seconds; the mean, 36 ms, by default).

    Parameters
    ----------
    name : str
        ``state_feedback_g200``, ``accel_feedback_g200`` or ``accel_feedback_g5000``.
    design_delay : float, optional
        The delay of the design model, seconds.
    pade_order : int
        Order of its Pade model.
    """
    from robustrel.control.design import lqg

    if name not in THREEDOF_DESIGNS:
        raise ModelError(f"unknown 3DOF controller {name!r}; use one of {THREEDOF_CONTROLLERS}")
    sensors, gamma = THREEDOF_DESIGNS[name]
    nominal = _means(threedof_space())
    if design_delay is not None:
        nominal["tau"] = float(design_delay)
    return lqg(ShearBuilding(3), nominal, sensors, gamma=gamma,
               delay=Delay("tau", order=pade_order))


#: Spectral density of the noise on every sensor of the three-story loops: the ground
#: acceleration's (1) over the ratio of 25 the paper states for the Kalman filters.  The paper's
#: RMS responses count it: with it, Table 10's state-feedback row (4.450 against 4.446, the same
#: importance factors), Table 9's (2.431 against 2.432) and the text's 65 % come out.
THREEDOF_SENSOR_NOISE = 1.0 / 25.0


def threedof_loop(controller: str | Controller, *, pade_order: int = 3,
                  sensor_noise: float | None = THREEDOF_SENSOR_NOISE) -> ClosedLoop:
    """The random building under a fixed controller through a Pade block of the random delay,
    its sensors' noise driving the controller.

    Parameters
    ----------
    controller : str or Controller
        A controller of section 3.2, or any strictly proper one (or give ``sensor_noise=None``).
    pade_order : int
        Order of the Pade model of the delay.
    sensor_noise : float or None
        Spectral density of the noise on every sensor (:data:`THREEDOF_SENSOR_NOISE`).
    """
    ctrl = threedof_controller(controller) if isinstance(controller, str) else controller
    return ClosedLoop(ShearBuilding(3), ctrl, Delay("tau", order=pade_order),
                      sensor_noise=sensor_noise)


def threedof_limit_state(limit_state: str, loop: ClosedLoop, controller: str) -> LimitState:
    """``stability``, ``rms_displacement`` (top floor, Table 9) or ``rms_control`` (Table 10).

    Parameters
    ----------
    limit_state : str
        ``stability``, ``rms_displacement`` or ``rms_control``.
    loop : ClosedLoop
        The loop it is asked of.
    controller : str
        The controller's name (it sets the RMS targets).
    """
    if limit_state == "stability":
        return Stability(loop)
    if limit_state not in THREEDOF_THRESHOLDS:
        raise ModelError(f"unknown 3DOF limit state {limit_state!r}; use one of "
                         f"{THREEDOF_LIMIT_STATES}")
    threshold = THREEDOF_THRESHOLDS[limit_state][controller]
    if limit_state == "rms_displacement":
        return RMSResponse(loop, "x3", threshold)
    return RMSControl(loop, threshold)


def threedof_problem(controller: str, limit_state: str, *, pade_order: int = 3,
                     space: ParameterSpace | None = None) -> ReliabilityProblem:
    """The reliability problem of one (controller, limit state) cell of Tables 8-10.

    Parameters
    ----------
    controller : str
        A controller of section 3.2.
    limit_state : str
        ``stability``, ``rms_displacement`` or ``rms_control``.
    pade_order : int
        Order of the Pade model of the delay.
    space : ParameterSpace, optional
        Table 7 by default.
    """
    loop = threedof_loop(controller, pade_order=pade_order)
    return ReliabilityProblem(space or threedof_space(),
                              threedof_limit_state(limit_state, loop, controller),
                              name=f"spencer1994-3dof/{controller}/{limit_state}")
