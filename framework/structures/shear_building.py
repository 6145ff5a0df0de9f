"""The shear building: a :class:`~robustrel.LinearStructure` built from story values.

Floors on story springs and dashpots, excited by a ground acceleration, stated as a problem
file's ``kind = "shear_building"`` structure states it: the floors' masses and the stories'
springs as story values from the ground up, the stories' dashpots (or Rayleigh or modal
damping), the devices and the labels of the floors.  The problem file's builder calls
:class:`ShearBuilding` with its keys as keyword arguments.

Without story values it is the paper's building: ``n_stories = 1`` is the
single-degree-of-freedom structure of section 3.1 of Spencer et al. (1994), ``n_stories = 3``
the building of section 3.2; both carry the active tendon.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from robustrel.errors import ModelError
from robustrel.structures.affine import Affine
from robustrel.structures.damping import ModalDamping, RayleighDamping
from robustrel.structures.devices import ActiveTendon, Device
from robustrel.structures.linear_structure import LinearStructure
from robustrel.structures.structure import Batch
from robustrel.uncertainty.domains import Domain, nonnegative, positive
from robustrel.uncertainty.names import name_problem

__all__ = ["ShearBuilding", "story_matrices"]

#: What a story value of each role defaults its parameter's domain to, in this order (a later
#: role wins for a name that is two things).
_ROLES: dict[str, Domain] = {"mass": positive("mass"), "damping": nonnegative("damping"),
                             "stiffness": positive("stiffness")}
#: A story value read apart: its constant, its affine terms, its other part (or None).
_Story = tuple[float, dict[str, float], Callable[[Batch], Any] | None]


def _whole_number(name: str, value: object, what: str) -> int:
    """``value`` as an int if it is a whole number (``3``, ``3.0``, ``np.int64(3)``); otherwise a
    :class:`ModelError` naming ``name``, the value and what to give (``what``)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ModelError(f"{name} must be {what}, got {value!r} ({type(value).__name__})")
    if not math.isfinite(value) or int(value) != value:
        raise ModelError(f"{name} must be {what}, got {value!r}, which is not a whole number")
    return int(value)


def _pattern(n: int, i: int, *, diagonal: bool) -> np.ndarray:
    """Floor i's unit mass, or story i's unit spring between floor i - 1 (the ground for the
    first) and floor i."""
    T = np.zeros((n, n))
    T[i, i] = 1.0
    if i > 0 and not diagonal:
        T[i - 1, i - 1] += 1.0
        T[i - 1, i] = T[i, i - 1] = -1.0
    return T


def _story_value(where: str, v: Any) -> _Story:
    """A story value as (constant, {parameter: coefficient}, other part or None)."""
    if isinstance(v, str):
        problem = name_problem(v, f"{where}, the name of a parameter,")
        if problem:
            raise ModelError(f"{problem}; a story value is a number, a parameter name, a (1, 1) "
                             "Affine or a callable of the batch")
        return 0.0, {v: 1.0}, None
    if isinstance(v, Affine):
        if v.shape != (1, 1):
            raise ModelError(f"{where} is an Affine of shape {v.shape}; a story value's is (1, 1)")
        return float(v.constant[0, 0]), {k: float(t[0, 0]) for k, t in v.terms.items()}, None
    if callable(v):
        names = getattr(v, "parameter_names", None)
        if names is None or isinstance(names, str):
            raise ModelError(f"{where} is a callable without parameter_names; give it the tuple "
                             "of the parameters it reads")
        return 0.0, {}, v
    if isinstance(v, bool | np.bool_) or not isinstance(v, numbers.Real) \
            or not math.isfinite(v):
        raise ModelError(f"{where} must be a finite number, a parameter name, a (1, 1) Affine or "
                         f"a callable of the batch, got {v!r} ({type(v).__name__})")
    return float(v), {}, None


class _StoryMatrix:
    """``constant + sum_i p[name_i] A_i + sum_k f_k(p) M_k`` over a batch: (N, n, n), for story
    values that are not affine in the parameters."""

    def __init__(self, constant: np.ndarray, linear: Mapping[str, np.ndarray],
                 others: Sequence[tuple[Callable[[Batch], Any], np.ndarray]]) -> None:
        self.constant, self.linear, self.others = constant, dict(linear), tuple(others)
        self.shape: tuple[int, int] = (int(constant.shape[0]), int(constant.shape[1]))
        names = list(self.linear)
        for f, _ in self.others:
            names += list(f.parameter_names)  # type: ignore[attr-defined]
        self.parameter_names = tuple(dict.fromkeys(names))

    def __call__(self, p: Batch) -> np.ndarray:
        N = max((np.size(v) for v in p.values()), default=1)
        out = np.broadcast_to(self.constant, (N, *self.shape)).copy()
        for name, M in self.linear.items():
            out += np.broadcast_to(np.asarray(p[name], dtype=float), (N,))[:, None, None] * M
        with np.errstate(all="ignore"):  # a non-finite entry shows in the results, not here
            for f, M in self.others:
                value = np.broadcast_to(np.reshape(np.asarray(f(p), dtype=float), (-1,)), (N,))
                out += value[:, None, None] * M
        return out


def _story_spec(role: str, values: Sequence[Any], *, diagonal: bool) -> Affine | _StoryMatrix:
    """The matrix of a role's story values: an Affine when every one is affine."""
    n = len(values)
    constant = np.zeros((n, n))
    linear: dict[str, np.ndarray] = {}
    others = []
    for i, v in enumerate(values):
        c, coefs, other = _story_value(f"{role}[{i}]", v)
        if role == "mass" and not coefs and other is None and not c > 0:
            raise ModelError(f"mass[{i}], the mass of floor {i + 1}, is {v!r}: a floor's mass "
                             "must be a finite number > 0 (or a parameter's name)")
        T = _pattern(n, i, diagonal=diagonal)
        if c != 0:
            constant = constant + c * T
        for name, coef in coefs.items():
            if coef != 0 or name not in linear:
                linear[name] = linear.get(name, np.zeros((n, n))) + coef * T
        if other is not None:
            others.append((other, T))
    if others or "constant" in linear:  # (Affine takes its terms as keyword arguments)
        return _StoryMatrix(constant, linear, others)
    return Affine(constant=constant, **linear)


def story_matrices(names: Sequence[Any]) -> Affine | _StoryMatrix:
    """The shear frame's matrix of story springs (or dashpots) ``names``: story i joins floor
    i - 1 (the ground for the first) and floor i.

    Parameters
    ----------
    names : sequence of str or float
        One story value per story, from the ground up: a parameter name or a number (an
        :class:`~robustrel.Affine` when every one is one of these).
    """
    return _story_spec("story", tuple(names), diagonal=False)


def _stories(name: str, values: Any, n: int | None) -> tuple[Any, ...]:
    """Story values as a tuple, one per story (``n`` of them when ``n`` is given)."""
    if isinstance(values, np.ndarray) and values.ndim == 1:
        values = values.tolist()
    if isinstance(values, str | bytes) or not isinstance(values, Sequence) or not values:
        raise ModelError(f"{name} must be a sequence of story values from the ground up (numbers "
                         f"or parameter names, e.g. ['m1', 'm2', 'm3']), got {values!r}")
    if n is not None and len(values) != n:
        raise ModelError(f"{name} has {len(values)} story values but mass has {n}; give one per "
                         "story")
    return tuple(values)


def _paper_names(n: int) -> dict[str, tuple[str, ...]]:
    """The paper's story parameters: ``m, c, k`` for one story, ``m1.., c1.., k1..`` else."""
    sfx = [""] if n == 1 else [str(i + 1) for i in range(n)]
    return {role: tuple(f"{letter}{s}" for s in sfx)
            for role, letter in (("mass", "m"), ("damping", "c"), ("stiffness", "k"))}


def _floors(n_stories: Any, mass: Any, stiffness: Any) -> int:
    """The number of floors: ``n_stories``, or the number of story values of ``mass``."""
    what = ("a positive integer (1 for the single-story structure, 3 for the paper's building)"
            + ("" if mass is not None else "; or give mass and stiffness"))
    if (mass is None) != (stiffness is None):
        raise ModelError("give mass and stiffness together (story values from the ground up), "
                         "or neither for the paper's building of n_stories")
    if mass is not None and n_stories is None:
        return len(_stories("mass", mass, None))
    n = _whole_number("n_stories", n_stories, what)
    if n < 1:
        raise ModelError(f"n_stories must be a positive integer, got {n_stories!r}")
    if mass is not None and len(_stories("mass", mass, None)) != n:
        raise ModelError(f"mass has {len(mass)} story values for n_stories = {n}; give one per "
                         "story (or leave n_stories out)")
    return n


def _tendon_floor(actuator_floor: Any, n: int) -> int:
    floors = f"1..{n}"
    floor = _whole_number("actuator_floor", 1 if actuator_floor is None else actuator_floor,
                          f"the number of a floor in {floors} (1 in the paper)")
    if not 1 <= floor <= n:
        raise ModelError(f"actuator_floor must be in {floors}, got {actuator_floor!r}")
    return floor


class ShearBuilding(LinearStructure):
    """Shear frame excited by ground acceleration: floors on story springs and dashpots, with
    control devices.

    ``M x'' + C x' + K x = B_u u - M 1 xg''`` with the state ``z = [x, x']`` (displacements
    relative to the ground, then velocities): a :class:`~robustrel.LinearStructure` with
    diagonal masses and story springs and dashpots, story i joining floor i - 1 (the ground for
    the first) and floor i.  The keywords are the keys of a problem file's
    ``kind = "shear_building"`` structure, with the same meaning.

    Without ``mass`` and ``stiffness`` it is the paper's building of ``n_stories`` floors (Eqs.
    (18)-(23) of Spencer et al. 1994): parameters ``m, c, k`` for one story and ``m1.., c1..,
    k1..`` otherwise, story dashpots ``c..`` unless ``damping`` is given, and the
    :class:`~robustrel.ActiveTendon` (``k_c``, ``alpha``) on ``actuator_floor`` unless
    ``devices`` are given.  With ``mass`` and ``stiffness`` it is the building they state, as in
    a file: no damping unless ``damping`` is given, and the ``devices`` given.

    A story value that is a parameter's name gives it its physical domain by default: masses
    and stiffnesses > 0, dashpots >= 0.

    Responses: those of a LinearStructure, ``x<i>`` (floor displacement), ``v<i>`` (floor
    velocity), ``d<i>`` (story drift), ``a<i>`` (absolute floor acceleration, with a direct
    feed-through from the actuators), ``f<j>`` and ``s<j>`` (device j's force and stroke);
    ``x``, ``v``, ``d``, ``a`` for a single story.

    Parameters
    ----------
    n_stories : int, optional
        Number of floors (>= 1); the number of ``mass`` values when those are given.
    mass : sequence, optional
        The floors' masses from the ground up, each a number, a parameter name, a (1, 1)
        :class:`~robustrel.Affine` or a callable of the batch returning the story's value for
        every sample (with the tuple of the parameters it reads as ``parameter_names``).
    stiffness : sequence, optional
        The stories' springs, one per floor, story values as ``mass``'s.
    damping : sequence, RayleighDamping or ModalDamping, optional
        The stories' dashpots (story values), or ``RayleighDamping(a0, a1)``, or
        ``ModalDamping(ratios)``.
    devices : sequence of Device, optional
        The actuators (:class:`~robustrel.ActiveTendon`, :class:`~robustrel.ActiveMassDriver`,
        :class:`~robustrel.ActiveBrace`), at least one.
    dof_labels : sequence of str, optional
        A name per floor, for mode shapes (``"1"``, ``"2"``, ... by default).
    domains : mapping name -> Domain, optional
        Physical domains of parameters, replacing the story values' defaults.
    actuator_floor : int, optional
        Floor (1-based) of the paper's tendon when ``devices`` is not given (1, as in the
        paper, for the paper's building).
    """

    def __init__(self, n_stories: int | None = None, *, mass: Sequence[Any] | None = None,
                 stiffness: Sequence[Any] | None = None, damping: Any = None,
                 devices: Sequence[Device] | None = None,
                 dof_labels: Sequence[str] | None = None,
                 domains: Mapping[str, Domain] | None = None,
                 actuator_floor: int | None = None) -> None:
        n = _floors(n_stories, mass, stiffness)
        self.n_stories = n
        paper = mass is None
        if paper:
            names = _paper_names(n)
            mass, stiffness = names["mass"], names["stiffness"]
            damping = names["damping"] if damping is None else damping
        stories = {"mass": _stories("mass", mass, n),
                   "damping": (() if damping is None or isinstance(
                       damping, RayleighDamping | ModalDamping)
                       else _stories("damping", damping, n)),
                   "stiffness": _stories("stiffness", stiffness, n)}
        self.actuator_floor = None
        if devices is not None and actuator_floor is not None:
            raise ModelError("give devices or actuator_floor (the floor of the paper's tendon), "
                             "not both")
        if devices is None and (paper or actuator_floor is not None):
            self.actuator_floor = _tendon_floor(actuator_floor, n)
            devices = (ActiveTendon(self.actuator_floor),)
        if devices is None or (not isinstance(devices, Device) and len(devices) == 0):
            raise ModelError("a ShearBuilding needs devices, e.g. devices=[ActiveTendon(1)] "
                             "(the paper's tendon on floor 1) or [ActiveMassDriver(...)]")
        parameters = {role: _story_names(values) for role, values in stories.items()}
        self.mass_names, self.damping_names, self.stiffness_names = (
            parameters["mass"], parameters["damping"], parameters["stiffness"])
        defaults = {v: _ROLES[role] for role, values in stories.items() for v in values
                    if isinstance(v, str)}
        story_damping = (_story_spec("damping", stories["damping"], diagonal=False)
                         if stories["damping"] else damping)
        super().__init__(
            _story_spec("mass", stories["mass"], diagonal=True),
            _story_spec("stiffness", stories["stiffness"], diagonal=False),
            damping=story_damping, devices=devices,
            parameters=tuple(dict.fromkeys(n for names in parameters.values() for n in names)),
            n_dof=n, domains={**defaults, **(domains or {})}, dof_labels=dof_labels)

    def __repr__(self) -> str:
        if self.actuator_floor is not None:
            return (f"ShearBuilding(n_stories={self.n_stories}, "
                    f"actuator_floor={self.actuator_floor})")
        return f"ShearBuilding(n_stories={self.n_stories}, devices={list(self.devices)})"


def _story_names(values: Sequence[Any]) -> tuple[str, ...]:
    """The parameters a role's story values read, in story order."""
    names: list[str] = []
    for v in values:
        if isinstance(v, str):
            names.append(v)
        elif isinstance(v, Affine):
            names += list(v.parameter_names)
        elif callable(v):
            names += list(getattr(v, "parameter_names", ()))
    return tuple(dict.fromkeys(names))
