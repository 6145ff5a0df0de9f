"""The paper's shear building: a :class:`~robustrel.LinearStructure` built from story values.

``n_stories = 1`` is the single-degree-of-freedom structure of section 3.1 of Spencer et al.
(1994), ``n_stories = 3`` the building of section 3.2; both carry the active tendon.
"""

from __future__ import annotations

import math
import numbers

import numpy as np

from ._devices import ActiveTendon
from ._domains import nonnegative, positive
from ._linear_structures import Affine, LinearStructure
from .errors import ModelError

__all__ = ["ShearBuilding", "story_matrices"]


def _whole_number(name: str, value: object, what: str) -> int:
    """``value`` as an int if it is a whole number (``3``, ``3.0``, ``np.int64(3)``); otherwise a
    :class:`ModelError` naming ``name``, the value and what to give (``what``)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ModelError(f"{name} must be {what}, got {value!r} ({type(value).__name__})")
    if not math.isfinite(value) or int(value) != value:
        raise ModelError(f"{name} must be {what}, got {value!r}, which is not a whole number")
    return int(value)


def story_matrices(names: tuple[str, ...]) -> Affine:
    """The shear frame's matrix of story springs (or dashpots) named ``names``: story i joins
    floor i - 1 (the ground for the first) and floor i.

    Parameters
    ----------
    names : tuple of str
        One parameter name per story, from the ground up.
    """
    n = len(names)
    terms = {}
    for i, name in enumerate(names):
        T = np.zeros((n, n))
        T[i, i] = 1.0
        if i > 0:
            T[i - 1, i - 1] += 1.0
            T[i - 1, i] = T[i, i - 1] = -1.0
        terms[name] = T
    return Affine(**terms)


class ShearBuilding(LinearStructure):
    """Shear frame with an active tendon on one floor, excited by ground acceleration.

    ``M x'' + C x' + K x = b (-4 k_c cos(alpha)) u - M 1 xg''`` with the state ``z = [x, x']``
    (displacements relative to the ground, then velocities), as in Eqs. (18)-(23) of Spencer et al.
    (1994): a :class:`~robustrel.LinearStructure` with diagonal masses, story springs and dashpots
    and an :class:`~robustrel.ActiveTendon`.  Parameters are named ``m, c, k`` for one story and
    ``m1.., c1.., k1..`` otherwise, plus ``k_c`` (tendon stiffness) and ``alpha`` (tendon angle,
    degrees).

    Responses: those of a LinearStructure, ``x<i>`` (floor displacement), ``v<i>`` (floor
    velocity), ``d<i>`` (story drift), ``a<i>`` (absolute floor acceleration, which has a direct
    feed-through from the actuator), ``f1`` and ``s1`` (the tendon's force and the actuator's
    stroke); ``x``, ``v``, ``d``, ``a`` for a single story.

    Parameters
    ----------
    n_stories : int
        Number of floors (>= 1).
    actuator_floor : int
        Floor (1-based) on which the tendon acts; 1 in the paper.
    """

    def __init__(self, n_stories: int = 1, *, actuator_floor: int = 1) -> None:
        self.n_stories = _whole_number("n_stories", n_stories, "a positive integer (1 for the "
                                       "single-story structure, 3 for the paper's building)")
        if self.n_stories < 1:
            raise ModelError(f"n_stories must be a positive integer, got {n_stories!r}")
        floors = f"1..{self.n_stories}"
        self.actuator_floor = _whole_number(
            "actuator_floor", actuator_floor, f"the number of a floor in {floors} (1 in the paper)")
        if not 1 <= self.actuator_floor <= self.n_stories:
            raise ModelError(f"actuator_floor must be in {floors}, got {actuator_floor!r}")
        n = self.n_stories
        sfx = [""] if n == 1 else [str(i + 1) for i in range(n)]
        self.mass_names = tuple(f"m{s}" for s in sfx)
        self.damping_names = tuple(f"c{s}" for s in sfx)
        self.stiffness_names = tuple(f"k{s}" for s in sfx)
        domains = {nm: positive("mass") for nm in self.mass_names}
        domains.update({nm: nonnegative("damping") for nm in self.damping_names})
        domains.update({nm: positive("stiffness") for nm in self.stiffness_names})
        eye = np.eye(n)
        mass = Affine(**{nm: np.diag(eye[i]) for i, nm in enumerate(self.mass_names)})
        super().__init__(
            mass, story_matrices(self.stiffness_names),
            damping=story_matrices(self.damping_names),
            devices=(ActiveTendon(self.actuator_floor),),
            parameters=(*self.mass_names, *self.damping_names, *self.stiffness_names),
            domains=domains)

    def __repr__(self) -> str:
        return f"ShearBuilding(n_stories={self.n_stories}, actuator_floor={self.actuator_floor})"
