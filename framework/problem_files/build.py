"""Building a checked problem file's robustrel objects, each error attributed to its key.

What only a built object can tell (a correlation matrix that is not positive definite, a sensor
the structure does not have, a controller with more outputs than the structure has actuators, a
design that fails, a back-end's option out of range, a random parameter that nothing reads) is
found here, before anything is computed, and recorded against the key of the file it comes
from.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from robustrel.control.closed_loop import ClosedLoop
from robustrel.control.controllers import Controller, LTIController, StaticGain
from robustrel.control.delay import Delay
from robustrel.errors import RobustrelError
from robustrel.limit_states.limit_state import LimitState
from robustrel.limit_states.rms import RMSControl, RMSResponse
from robustrel.limit_states.stability import Stability
from robustrel.problem_files.checks import Checker
from robustrel.problem_files.controls import ControllerRecord, LimitStateRecord
from robustrel.problem_files.schema import (
    BackendRecord,
    CorrelationRecord,
    DelayRecord,
    ParameterRecord,
)
from robustrel.problem_files.text import Path
from robustrel.reliability.problem import ReliabilityProblem
from robustrel.structures.structure import Structure
from robustrel.uncertainty.distributions import (
    deterministic,
    lognormal,
    normal,
    truncated_normal,
    uniform,
)
from robustrel.uncertainty.parameter_space import Parameter, ParameterSpace

__all__ = ["attempt", "build_backends", "build_controller", "build_delay", "build_limit_state",
           "build_problem", "build_space"]

_FACTORIES: dict[str, Callable[..., Any]] = {
    "normal": normal, "lognormal": lognormal, "uniform": uniform,
    "truncated_normal": truncated_normal, "deterministic": deterministic}
_ERRORS = (RobustrelError, ValueError, TypeError, ArithmeticError, np.linalg.LinAlgError)


def attempt(ck: Checker, path: Path, fn: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
    """``fn(*args, **kwargs)``, or None after recording its error against ``path``.

    Parameters
    ----------
    ck : Checker
        Where the errors go.
    path : tuple of str or int
        The key the call builds.
    fn : callable
        The constructor.
    *args, **kwargs
        Its arguments.
    """
    try:
        return fn(*args, **kwargs)
    except _ERRORS as exc:
        ck.error(path, str(exc) or type(exc).__name__)
        return None


def build_space(ck: Checker, records: Mapping[str, ParameterRecord],
                corr: CorrelationRecord | None) -> ParameterSpace | None:
    """The parameter space of the checked parameters and correlations.

    Parameters
    ----------
    ck : Checker
        Where the errors go.
    records : mapping name -> ParameterRecord
        The parameters, in order.
    corr : CorrelationRecord or None
        The correlations.
    """
    params = []
    for r in records.values():
        dist = attempt(ck, r.path, _FACTORIES[r.distribution], *r.arguments.values(),
                       name=r.name, unit=r.unit)
        p = None if dist is None else attempt(ck, r.path, Parameter, r.name, dist)
        if p is not None:
            params.append(p)
    if len(params) < len(records):
        return None
    if corr is None:
        return attempt(ck, ("parameters",), ParameterSpace, params)
    random = [r.name for r in records.values() if r.is_random]
    if corr.matrix is not None:
        R = np.array(corr.matrix, dtype=float)
    else:
        R = np.eye(len(random))
        for a, b, v in corr.pairs:
            R[random.index(a), random.index(b)] = R[random.index(b), random.index(a)] = v
    build = ParameterSpace if corr.of == "copula" else ParameterSpace.nataf
    return attempt(ck, corr.path, build, params, R)


def build_delay(ck: Checker, record: DelayRecord, structure: Structure | None) -> Delay | None:
    """The loop delay, its channels checked against the structure's actuators.

    Parameters
    ----------
    ck : Checker
        Where the errors go.
    record : DelayRecord
        The checked ``[delay]`` table.
    structure : Structure or None
        The structure, when it could be built.
    """
    names = record.parameters[0] if len(record.parameters) == 1 else record.parameters
    delay = attempt(ck, ("delay",), Delay, names, order=record.order)
    if delay is not None and structure is not None:
        if attempt(ck, ("delay", "parameter"), delay.channel_names,
                   structure.n_inputs) is None:
            return None
    return delay


def _sensors_ok(ck: Checker, rec: ControllerRecord, structure: Structure) -> bool:
    ok = True
    for i, s in enumerate(rec.values.get("sensors") or ()):
        if s not in structure.output_names:
            ck.name(s, (*rec.path, "sensors", i), structure.output_names, what="response")
            ok = False
    return ok


def _nominal(space: ParameterSpace, overrides: Mapping[str, float]) -> dict[str, float]:
    means = dict(zip(space.names, space.means, strict=True))
    means.update(overrides)
    return means


def _make(rec: ControllerRecord, structure: Structure, space: ParameterSpace | None,
          delay: Delay | None) -> Controller:
    v = rec.values
    feedback = v.get("feedback") or "negative"
    sensors = v.get("sensors")
    if rec.kind == "static_gain":
        return StaticGain(v["gain"], sensors, feedback=feedback)
    if rec.kind == "transfer_function" and not v["mimo"]:
        return LTIController.from_polynomials(v["numerators"][0], v["denominator"], sensors,
                                              feedback=feedback)
    if rec.kind == "transfer_function":
        import control  # imported where it is used (it loads matplotlib and scipy.signal)

        dens = [[v["denominator"] for _ in row] for row in v["numerators"]]
        return LTIController(control.tf(v["numerators"], dens), sensors, feedback=feedback)
    if rec.kind == "state_space":
        import control

        return LTIController(control.ss(*(np.array(v[k], dtype=float) for k in "ABCD")),
                             sensors, feedback=feedback)
    if space is None:
        raise ValueError("the parameters could not be built, so neither can the design point")
    nominal = _nominal(space, v["nominal"])
    weights = {"state_weight": v.get("state_weight"), "control_weight": v.get("control_weight"),
               "gamma": v["gamma"]}
    from robustrel.control import design  # (it imports python-control)

    if rec.kind == "lqr":
        return design.lqr(structure, nominal, **weights)
    return design.lqg(structure, nominal, sensors, delay=delay if v["delay"] else None,
                      noise_ratio=v["noise_ratio"], **weights)


_SIZE_KEYS = {"static_gain": "gain", "transfer_function": "numerators", "state_space": "D"}


def _key_of(rec: ControllerRecord, message: str) -> Path:
    """The key a controller's error is about: the value it names first, else the
    controller."""
    found = [(m.start(), key) for key in rec.values
             if (m := re.search(rf"\b{re.escape(key)}\b", message))]
    return (*rec.path, min(found)[1]) if found else rec.path


def build_controller(ck: Checker, rec: ControllerRecord, structure: Structure,
                     space: ParameterSpace | None, delay: Delay | None
                     ) -> tuple[Controller, ClosedLoop] | None:
    """The controller (designed, for a recipe) and its closed loop.

    Parameters
    ----------
    ck : Checker
        Where the errors go.
    rec : ControllerRecord
        The checked controller.
    structure : Structure
        The structure.
    space : ParameterSpace or None
        The parameters (the design point of a recipe is their means).
    delay : Delay or None
        The loop delay.
    """
    if not _sensors_ok(ck, rec, structure):
        return None
    try:
        controller = _make(rec, structure, space, delay)
    except _ERRORS as exc:
        ck.error(_key_of(rec, str(exc)), str(exc))
        return None
    r = controller.realization().D.shape[0]
    if r != structure.n_inputs:
        key = _SIZE_KEYS.get(rec.kind)
        ck.error(rec.path + ((key,) if key else ()),
                 f"the controller has {r} output{'s' if r != 1 else ''} (one per row) but the "
                 f"structure has {structure.n_inputs} actuator channel"
                 f"{'s' if structure.n_inputs != 1 else ''}; give one row per actuator")
        return None
    noise = rec.values.get("sensor_noise")
    loop = attempt(ck, rec.path + (("sensor_noise",) if noise is not None else ()), ClosedLoop,
                   structure, controller, delay, sensor_noise=noise)
    return None if loop is None else (controller, loop)


def build_limit_state(ck: Checker, rec: LimitStateRecord, controller: str,
                      loop: ClosedLoop) -> LimitState | None:
    """The limit state ``rec`` asked of one controller's loop.

    Parameters
    ----------
    ck : Checker
        Where the errors go.
    rec : LimitStateRecord
        The checked limit state.
    controller : str
        The controller's name (it picks the threshold).
    loop : ClosedLoop
        Its closed loop.
    """
    if rec.kind == "stability":
        return attempt(ck, rec.path, Stability, loop)
    key = "output" if rec.kind == "rms_response" else "signal"
    if rec.output not in loop.output_names:
        ck.name(rec.output, (*rec.path, key), loop.output_names, what="response")
        return None
    density = rec.spectral_density
    if isinstance(density, list):
        density = np.array(density, dtype=float)
    assert rec.thresholds is not None
    threshold = rec.thresholds[controller]
    if rec.kind == "rms_response":
        return attempt(ck, rec.path, RMSResponse, loop, rec.output, threshold,
                       spectral_density=density)
    return attempt(ck, rec.path, RMSControl, loop, threshold, spectral_density=density,
                   signal=rec.output)


def build_problem(ck: Checker, space: ParameterSpace, limit_state: LimitState,
                  rec: LimitStateRecord, controller: str, name: str
                  ) -> ReliabilityProblem | None:
    """The reliability problem of one (controller, limit state), checked at the mean (None,
    silently, when a random parameter is read by nothing: that is reported with the loops).

    Parameters
    ----------
    ck : Checker
        Where the errors go.
    space : ParameterSpace
        The parameters.
    limit_state : LimitState
        The limit state.
    rec : LimitStateRecord
        Its record (for the key of an error).
    controller : str
        The controller's name.
    name : str
        The problem's label.
    """
    read = set(limit_state.parameter_names)
    if any(n not in read for n in space.random_names):
        return None  # reported once per parameter with the loops (load_problem_file)
    try:
        return ReliabilityProblem(space, limit_state, name=name)
    except _ERRORS as exc:
        ck.error(rec.path, f"with controller {controller!r}: {exc}")
        return None


def build_backends(ck: Checker, records: list[BackendRecord], registry: Any) -> dict[str, Any]:
    """The back-ends, constructed (which validates their options) but not run.

    Parameters
    ----------
    ck : Checker
        Where the errors go.
    records : list of BackendRecord
        The checked ``[backends]`` tables.
    registry : BackendRegistry
        The registered back-ends.
    """
    out = {}
    for rec in records:
        try:
            out[rec.name] = registry.create(rec.name, **rec.options)
        except _ERRORS as exc:
            m = re.search(r"option (\w+)|argument '(\w+)'", str(exc))
            key = next((g for g in (m.groups() if m else ()) if g), None)
            ck.error(rec.path + ((key,) if key in rec.options else ()), str(exc))
    return out
