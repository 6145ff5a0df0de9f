"""The ``[controllers.*]`` and ``[limit_states.*]`` tables of a problem file, checked into plain
records: static gains, transfer functions, state-space controllers and LQR/LQG design recipes;
stability and RMS limit states with their thresholds."""

from __future__ import annotations

from collections.abc import Collection
from dataclasses import dataclass
from typing import Any

from robustrel.problem_files.checks import Checker
from robustrel.problem_files.text import Path

__all__ = ["CONTROLLER_KINDS", "LIMIT_STATE_KINDS", "ControllerRecord", "LimitStateRecord",
           "check_controllers", "check_limit_states"]

#: Each kind of controller's required and optional keys.
CONTROLLER_KINDS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "static_gain": (("gain", "sensors"), ("feedback",)),
    "transfer_function": (("numerators", "denominator", "sensors"), ("feedback",)),
    "state_space": (("A", "B", "C", "D", "sensors"), ("feedback",)),
    "lqr": ((), ("gamma", "state_weight", "control_weight", "nominal")),
    "lqg": (("sensors", "gamma"), ("noise_ratio", "state_weight", "control_weight", "nominal",
                                   "delay")),
}
#: Each kind of limit state's required and optional keys.
LIMIT_STATE_KINDS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "stability": ((), ("controllers",)),
    "rms_response": (("output", "threshold"), ("spectral_density", "controllers")),
    "rms_control": (("threshold",), ("signal", "spectral_density", "controllers")),
}


@dataclass(frozen=True)
class ControllerRecord:
    """A checked controller: its kind and its values (numbers, names, flags)."""

    name: str
    kind: str
    values: dict[str, Any]
    path: Path


@dataclass(frozen=True)
class LimitStateRecord:
    """A checked limit state: its kind, what it measures, and a threshold per controller."""

    name: str
    kind: str
    controllers: tuple[str, ...]
    output: str = ""
    thresholds: dict[str, float] | None = None
    spectral_density: Any = 1.0
    path: Path = ()


def _numbers(ck: Checker, value: Any, path: Path, what: str) -> list[list[float]] | None:
    """A matrix of numbers, or a vector as one row."""
    if isinstance(value, list) and value and not any(isinstance(v, list) for v in value):
        row = ck.vector(value, path, what=what)
        return None if row is None else [row]
    m = ck.matrix(value, path, (), what=what)
    return None if m is None else [[float(v) for v in r] for r in m]  # type: ignore[arg-type]


def _polynomials(ck: Checker, t: dict[str, Any], path: Path) -> dict[str, Any] | None:
    nums, p = t["numerators"], (*path, "numerators")
    what = "the numerators: one array of coefficients per sensor, highest power first"
    if not isinstance(nums, list) or not nums or not all(isinstance(n, list) for n in nums):
        ck.error(p, f"must be {what}, or one such array per actuator")
        return None
    mimo = all(isinstance(n, list) for row in nums for n in row) and any(nums)
    rows = nums if mimo else [nums]
    out = [[ck.vector(n, (*p, i, j) if mimo else (*p, j), what="polynomial coefficients")
            for j, n in enumerate(row)] for i, row in enumerate(rows)]
    den = ck.vector(t["denominator"], (*path, "denominator"),
                    what="the common denominator's coefficients, highest power first")
    if den is not None and not den[0]:
        ck.error((*path, "denominator"), "its leading coefficient must not be 0")
        return None
    if den is None or any(v is None for row in out for v in row):
        return None
    widths = {len(row) for row in out}
    if len(widths) != 1:
        ck.error(p, "every actuator's row needs one numerator per sensor")
        return None
    return {"numerators": out, "denominator": den, "mimo": mimo}


def _design(ck: Checker, kind: str, t: dict[str, Any], path: Path,
            parameters: Collection[str]) -> dict[str, Any] | None:
    before = ck.count()
    out: dict[str, Any] = {
        "gamma": ck.number(t.get("gamma", 1.0), (*path, "gamma"), low=0.0, low_open=True,
                           what="the control design parameter gamma")}
    if kind == "lqg":
        out["noise_ratio"] = ck.number(t.get("noise_ratio", 25.0), (*path, "noise_ratio"),
                                       low=0.0, low_open=True, what="process-to-sensor noise")
        out["delay"] = t.get("delay", True)
        if not isinstance(out["delay"], bool):
            ck.error((*path, "delay"), "must be true (design with the file's delay) or false")
    if "state_weight" in t:
        out["state_weight"] = _numbers(ck, t["state_weight"], (*path, "state_weight"),
                                       "the state weight Q, a matrix of numbers")
    if "control_weight" in t:
        v = t["control_weight"]
        out["control_weight"] = (ck.number(v, (*path, "control_weight"), low=0.0, low_open=True)
                                 if not isinstance(v, list) else
                                 _numbers(ck, v, (*path, "control_weight"),
                                          "the control weight R0, a matrix of numbers"))
    nominal = {}
    if "nominal" in t:
        table = ck.table(t["nominal"], (*path, "nominal"), allowed=sorted(parameters),
                         what="parameter values of the design point (the means by default)")
        for name, v in (table or {}).items():
            if name in parameters:
                nominal[name] = ck.number(v, (*path, "nominal", name))
    out["nominal"] = nominal
    return None if ck.count() > before else out


def _check_controller(ck: Checker, name: str, value: Any, path: Path,
                      parameters: Collection[str]) -> ControllerRecord | None:
    kinds = tuple(CONTROLLER_KINDS)
    if not isinstance(value, dict):
        ck.table(value, path, allowed=(), what="a controller")
        return None
    kind = ck.string(value.get("kind"), (*path, "kind"), choices=kinds, what="kind of controller")
    if kind is None:
        return None
    required, optional = CONTROLLER_KINDS[kind]
    t = ck.table(value, path, allowed=("kind", *required, *optional, "sensor_noise"),
                 required=required)
    if t is None or any(k not in t for k in required):
        return None
    before = ck.count()
    values: dict[str, Any] = {}
    if "sensor_noise" in t:  # its size is checked against the sensors when the loop is built
        v = t["sensor_noise"]
        what = "the sensor noise's spectral density"
        values["sensor_noise"] = (ck.vector(v, (*path, "sensor_noise"), what=what)
                                  if isinstance(v, list) else
                                  ck.number(v, (*path, "sensor_noise"), low=0.0, what=what))
    if "sensors" in t:  # checked against the structure's responses when it is built
        s = t["sensors"]
        if isinstance(s, str):
            s = [s]
        if not isinstance(s, list) or not s or not all(isinstance(v, str) for v in s):
            ck.error((*path, "sensors"), "must be an array of response names, e.g. [\"x\", "
                                          "\"v\"] or [\"a1\", \"a2\", \"a3\"]")
            s = None
        elif not all([ck.label(v, (*path, "sensors", i), what="sensor")
                      for i, v in enumerate(s)]):
            s = None
        values["sensors"] = tuple(s) if isinstance(s, list) else None
    if "feedback" in t:
        values["feedback"] = ck.string(t["feedback"], (*path, "feedback"),
                                       choices=("negative", "positive"), what="feedback sign")
    if kind == "static_gain":
        sensors = values.get("sensors")
        values["gain"] = _numbers(ck, t["gain"], (*path, "gain"),
                                  "the gain: one row per actuator, one column per sensor"
                                  + (f", shape (actuators, {len(sensors)}) for the sensors "
                                     f"{', '.join(sensors)}" if sensors else ""))
    elif kind == "transfer_function":
        values.update(_polynomials(ck, t, path) or {})
    elif kind == "state_space":
        for key in "ABCD":
            values[key] = _numbers(ck, t[key], (*path, key), f"the controller's {key} matrix")
    else:
        values.update(_design(ck, kind, t, path, parameters) or {})
    return None if ck.count() > before else ControllerRecord(name, kind, values, path)


def check_controllers(ck: Checker, value: Any, parameters: Collection[str]
                      ) -> dict[str, ControllerRecord] | None:
    """The ``[controllers]`` table: name -> record, in the file's order.

    Parameters
    ----------
    ck : Checker
        Where the errors go.
    value : object
        The table.
    parameters : collection of str
        The file's parameter names.
    """
    path: Path = ("controllers",)
    if not isinstance(value, dict) or not value:
        ck.error(path, "must be a table of at least one controller ([controllers.NAME] with "
                       "kind = \"static_gain\", \"transfer_function\", \"state_space\", \"lqr\" "
                       "or \"lqg\")")
        return None
    out = {}
    ok = ck.distinct(value, path, what="controller name")
    for name, v in value.items():
        if not ck.label(name, (*path, name), what="controller name"):
            continue
        rec = _check_controller(ck, name, v, (*path, name), parameters)
        if rec is not None:
            out[name] = rec
    return out if len(out) == len(value) and ok else None


def _thresholds(ck: Checker, value: Any, path: Path,
                controllers: tuple[str, ...]) -> dict[str, float] | None:
    if not isinstance(value, dict):
        v = ck.number(value, path, low=0.0, low_open=True, what="the target RMS")
        return None if v is None else dict.fromkeys(controllers, v)
    out = {}
    for c, v in value.items():
        if ck.name(c, (*path, c), controllers, what="controller") is not None:
            out[c] = ck.number(v, (*path, c), low=0.0, low_open=True, what="the target RMS")
    for c in controllers:
        if c not in value:
            ck.error(path, f"gives no threshold for controller {c!r}; give one per controller "
                           "or restrict the limit state with controllers = [...]")
    return None if None in out.values() or len(out) < len(controllers) else out


def _check_limit_state(ck: Checker, name: str, value: Any, path: Path,
                       controllers: Collection[str]) -> LimitStateRecord | None:
    kinds = tuple(LIMIT_STATE_KINDS)
    if not isinstance(value, dict):
        ck.table(value, path, allowed=(), what="a limit state")
        return None
    kind = ck.string(value.get("kind"), (*path, "kind"), choices=kinds,
                     what="kind of limit state")
    if kind is None:
        return None
    required, optional = LIMIT_STATE_KINDS[kind]
    t = ck.table(value, path, allowed=("kind", *required, *optional), required=required)
    if t is None or any(k not in t for k in required):
        return None
    before = ck.count()
    which = tuple(controllers)
    if "controllers" in t:
        which = ck.names(t["controllers"], (*path, "controllers"), controllers,
                         what="controller") or ()
    output = ""
    if kind != "stability":
        key = "output" if kind == "rms_response" else "signal"
        output = ck.string(t.get(key, "u"), (*path, key), what="response name") or ""
    thresholds = (_thresholds(ck, t["threshold"], (*path, "threshold"), which)
                  if "threshold" in t else None)
    density: Any = t.get("spectral_density", 1.0)
    if isinstance(density, list):
        density = _numbers(ck, density, (*path, "spectral_density"),
                           "the spectral density matrix of the excitation")
    elif "spectral_density" in t:
        density = ck.number(density, (*path, "spectral_density"), low=0.0, low_open=True,
                            what="the two-sided spectral density of the excitation")
    if ck.count() > before:
        return None
    return LimitStateRecord(name, kind, which, output, thresholds, density, path)


def check_limit_states(ck: Checker, value: Any, controllers: Collection[str]
                       ) -> dict[str, LimitStateRecord] | None:
    """The ``[limit_states]`` table: name -> record, in the file's order.

    Parameters
    ----------
    ck : Checker
        Where the errors go.
    value : object
        The table.
    controllers : collection of str
        The file's controller names.
    """
    path: Path = ("limit_states",)
    if not isinstance(value, dict) or not value:
        ck.error(path, "must be a table of at least one limit state ([limit_states.NAME] with "
                       "kind = \"stability\", \"rms_response\" or \"rms_control\")")
        return None
    out = {}
    ok = ck.distinct(value, path, what="limit-state name")
    for name, v in value.items():
        if not ck.label(name, (*path, name), what="limit-state name"):
            continue
        rec = _check_limit_state(ck, name, v, (*path, name), controllers)
        if rec is not None:
            out[name] = rec
    return out if len(out) == len(value) and ok else None
