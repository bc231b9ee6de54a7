"""Issue 11's human-likeness criteria over measured movements (the dicts of
:func:`qpreach.experiment.movement_result`): as smooth as captured reaches, joints at rest when a reach starts.

The limits come from the caller (``qpreach reproduce``'s ``CRITERIA``): ``smooth_min_chord`` (m),
``max_dimensionless_jerk``, ``max_speed_change`` (fraction of the peak over 10 ms) and
``max_first_step_joint_speed`` (rad/s).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

__all__ = ["smooth_enough", "smoothness"]


def smoothness(movements: Iterable[Mapping[str, Any]], min_chord: float) -> dict[str, float]:
    """The largest dimensionless jerk and 10 ms speed change over the movements whose chord is at least
    ``min_chord`` (m), and the largest first-step joint speed (rad/s) over all of them."""
    movements = list(movements)
    long = [m for m in movements if (m["chord_length"] or 0.0) >= min_chord]
    return {
        "dimensionless_jerk": max((m["dimensionless_jerk"] for m in long), default=0.0),
        "max_speed_change": max((m["max_speed_change"] for m in long), default=0.0),
        "first_step_joint_speed": max((m["first_step_joint_speed"] for m in movements), default=0.0),
    }


def smooth_enough(values: Mapping[str, float], limits: Mapping[str, Any]) -> bool:
    """Whether :func:`smoothness` ``values`` are within ``limits`` (``max_dimensionless_jerk``,
    ``max_speed_change``, ``max_first_step_joint_speed``)."""
    return all(values[key] <= limits["max_" + key.removeprefix("max_")] for key in values)
