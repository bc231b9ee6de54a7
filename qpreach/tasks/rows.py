"""What the row tasks (frame, relative-frame, centre-of-mass) share: their selected rows and costs, their gain.

A row task adds rows to the step's least-squares objective: a subset of the 6 rows ``(vx, vy, vz, wx, wy, wz)``
of a 6×nv Jacobian, each scaled by its cost, and the fraction ``1 − exp(−k dt)`` of its error that its gain ``k``
(1/s) asks for in a step (:mod:`qpreach.tasks.gain`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from ..exceptions import InvalidParameterError
from ..values import MAX_COST, MIN_COST, real_array
from .gain import check_rates

__all__ = ["RowTask", "TaskRows", "check_costs"]


class TaskRows(NamedTuple):
    """Which of the 6 Jacobian rows (vx, vy, vz, wx, wy, wz) a task uses, and their costs."""

    index: np.ndarray  # int, selected rows of the 6×nv Jacobian
    weight: np.ndarray  # cost of each selected row


def check_costs(value: float | npt.ArrayLike, name: str) -> np.ndarray:
    """``value`` as 3 costs (a scalar broadcast), each 0 or from :data:`~qpreach.values.MIN_COST` to
    :data:`~qpreach.values.MAX_COST`; else
    :class:`InvalidParameterError`."""
    try:
        cost = np.broadcast_to(real_array(value, name), (3,)).copy()
    except (InvalidParameterError, ValueError):
        cost = np.full(3, np.nan)  # not real numbers, or not 1 or 3 of them
    if not np.all((cost == 0.0) | ((cost >= MIN_COST) & (cost <= MAX_COST))):  # NaN fails too
        raise InvalidParameterError(
            f"{name} must be finite, 0 or from {MIN_COST:g} to {MAX_COST:g} (scalar or 3 values; outside, the "
            f"step's arithmetic loses the rows to rounding or overflows), got {value!r}"
        )
    return cost


class RowTask:
    """Base of the row tasks: ``rows`` (:class:`TaskRows`), a validated ``gain`` (1/s) and what follows."""

    rows: TaskRows
    #: how the gain is named in error messages
    _gain_name = "task gain"

    @property
    def gain(self) -> float:
        """k > 0 (1/s), ``inf`` for the whole error in every step; assignable (validated)."""
        return self._gain

    @gain.setter
    def gain(self, value: float) -> None:
        rate = check_rates(value, self._gain_name, zero=False)
        if not isinstance(rate, float):
            raise InvalidParameterError(f"{self._gain_name} must be one number of 1/s, got {value!r}")
        self._gain = rate

    @property
    def dim(self) -> int:
        """Number of rows this task adds to the stacked Jacobian."""
        return int(self.rows.index.size)

    @property
    def has_position(self) -> bool:
        """Whether the task has position rows."""
        return bool(np.any(self.rows.index < 3))

    @property
    def has_orientation(self) -> bool:
        """Whether the task has orientation rows."""
        return bool(np.any(self.rows.index >= 3))
