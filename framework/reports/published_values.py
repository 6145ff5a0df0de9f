"""Published numbers against ours: one record per number, how the two differ, and a footnote
letter for each distinct reason a row lies outside its stated tolerance.

The records are made by a reproduction (:func:`robustrel.paper.reproduction.reproduce` for
Spencer et al.); the terminal text and the HTML page show them the same way through
:func:`difference` and :func:`footnote_marks`.
"""

from __future__ import annotations

import string
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

__all__ = ["Record", "difference", "footnote_marks"]


@dataclass(frozen=True)
class Record:
    """One published number and ours.

    Attributes
    ----------
    table, controller, quantity : str
        What the number is.
    paper : float
        The published value.
    computed : float
        Ours.
    n_evaluations : int, optional
        Evaluations of the method (beta records): the check sample robustrel adds to every
        answer is left out (it is in the result's ``n_evaluations``).
    extra : dict
        Anything else reported with it.
    """

    table: str
    controller: str
    quantity: str
    paper: float
    computed: float
    n_evaluations: int | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def relative_difference(self) -> float:
        """``(computed - paper) / |paper|`` (absolute difference when the paper gives 0)."""
        if self.paper == 0:
            return self.computed - self.paper
        return (self.computed - self.paper) / abs(self.paper)

    def to_dict(self) -> dict[str, Any]:
        """JSON record; ``n_evaluations`` only on beta records."""
        d = asdict(self)
        extra = d.pop("extra")
        if self.n_evaluations is None:
            d.pop("n_evaluations")
        d.update(extra)
        return d


def footnote_marks(rows: Sequence[Record]) -> dict[str, str]:
    """A letter for each distinct reason of the rows outside the stated tolerance, in the order
    the reasons first appear (``a`` .. ``z``, then ``aa``, ``bb``, ...).

    Parameters
    ----------
    rows : sequence of Record
        Records of :func:`robustrel.paper.reproduction.reproduce`.
    """
    letters: dict[str, str] = {}
    for r in rows:
        if r.extra.get("within_tolerance") is False:
            reason = r.extra.get("gap_reason") or "no reason given"
            if reason not in letters:
                n = len(letters)
                letters[reason] = (string.ascii_lowercase[n % 26] * (1 + n // 26))
    return letters


def difference(r: Record) -> str:
    """Ours against the paper's: in points for an importance factor, as a ratio ``x ...`` when
    ours is more than eleven times the paper's, absolutely when the paper's is 0, else in percent.

    Parameters
    ----------
    r : Record
        A record of :func:`robustrel.paper.reproduction.reproduce`.
    """
    if r.quantity.startswith("importance_"):
        return f"{r.computed - r.paper:+.1f} pt"
    if r.paper == 0:
        return f"{r.computed - r.paper:+.4g}"
    if abs(r.relative_difference) > 10 and r.paper > 0:
        return f"x {r.computed / r.paper:.3g}"
    return f"{100 * r.relative_difference:+.2f} %"
