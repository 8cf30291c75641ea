"""Query options: how one query checks a cell, kept apart from the cell (as coal keeps the
margin in its `CollisionRequest`, not in the geometry).

    options = QueryOptions(padding=0.005)     # check at the cell's margin + 5 mm
    state_status(cell, q, ws, options)
    check_batch(cell, states, options=QueryOptions(margin=0.0, mode=CheckMode.MINIMUM))
    QueryOptions(margins=(PairMargin("right/finger_*", "obstacle/target", 0.002),))  # one pair lower

A cell is never copied to change its margin: every function that checks takes the options.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from typing import TYPE_CHECKING

from ._core.layout import MODE_ALL, MODE_MINIMUM, MODE_VERDICT
from .errors import BadInput

if TYPE_CHECKING:
    from .model import Cell


class CheckMode(IntEnum):
    """How much of the pair sweep a check computes exactly."""

    VERDICT = MODE_VERDICT  # stop at the first pair below the margin
    MINIMUM = MODE_MINIMUM  # exact minimum, exact distance of every pair below the margin
    ALL = MODE_ALL  # exact distance of every pair


@dataclass(frozen=True, slots=True)
class QueryOptions:
    """The options of a query (frozen; the defaults check as the cell says).

    `margin` (m): the margin to check at instead of the cell's (None: the cell's; pairs with a
    margin of their own, `[[collision.margin]]`, keep theirs); `padding`
    (m): added to that margin (the planner keeps this much more clearance than it approves
    at); `mode`: how much `check_batch` computes exactly; `explain`: `check` reports every
    pair's exact distance and relation; `margins`: margins of named pairs for this query
    (`beatguard.margins.PairMargin`: up always, down only as far as the cell's
    `[[collision.margin]]` `lowest` lets them; `margin_table` refuses the rest).
    """

    margin: float | None = None
    padding: float = 0.0
    mode: CheckMode = CheckMode.VERDICT
    explain: bool = False
    margins: tuple = ()

    def __post_init__(self) -> None:
        if self.margin is not None and not self.margin >= 0.0:  # NaN too
            raise BadInput(f"margin: expected a number >= 0 (m), got {self.margin!r}", field="margin")
        if not self.padding >= 0.0:
            raise BadInput(f"padding: expected a number >= 0 (m), got {self.padding!r}", field="padding")
        object.__setattr__(self, "mode", CheckMode(self.mode))
        from .margins import PairMargin

        margins = tuple(self.margins)
        for i, m in enumerate(margins):
            if not isinstance(m, PairMargin):
                raise BadInput(f"margins[{i}]: expected a PairMargin(a, b, margin), got {m!r}", field=f"margins[{i}]")
        object.__setattr__(self, "margins", margins)

    def margin_for(self, cell: Cell) -> float:
        """The margin (m) this query checks `cell` at: its own (or `margin`) plus `padding` (a
        pair with a margin of its own, or padded shapes, adds its offset: `beatguard.margins`)."""
        base = cell.margin if self.margin is None else self.margin
        return base + self.padding if self.padding else base


DEFAULT_OPTIONS = QueryOptions()

__all__ = ["DEFAULT_OPTIONS", "CheckMode", "QueryOptions"]
