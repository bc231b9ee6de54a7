"""Task gains: rates in 1/s, and the fraction of an error they remove in one step of ``dt`` seconds.

A gain ``k`` (1/s) is the rate of the first-order decay ``ė = −k e``. Over one step of ``dt`` the exact decay
removes the fraction ``1 − exp(−k dt)`` of the error: the same error is left after one second whatever the
control rate, and ``k = ∞`` removes the whole error in every step. (mink's and pink's task gains are that
fraction itself, a number in (0, 1] whose effect depends on the rate.)
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from ..exceptions import InvalidParameterError
from ..values import real_array

__all__ = ["check_rates", "fraction_per_step"]


def check_rates(value: float | npt.ArrayLike, what: str, zero: bool) -> float | np.ndarray:
    """``value`` (1/s) as a float or a 1-D float array if every entry is in ``(0, ∞]`` (``[0, ∞]`` with ``zero``).

    Raises :class:`InvalidParameterError` naming ``what`` otherwise (NaN, negative, wrong shape, not numbers).
    """
    rates = np.array(real_array(value, what))
    low = "0 <=" if zero else "0 <"
    if rates.ndim > 1 or rates.size == 0 or np.isnan(rates).any() or (rates < 0.0).any():
        raise InvalidParameterError(f"{what} must be {low} k <= inf (1/s, scalar or 1-D), got {value!r}")
    if not zero and (rates == 0.0).any():
        raise InvalidParameterError(f"{what} must be {low} k <= inf (1/s, scalar or 1-D), got {value!r}")
    return float(rates) if rates.ndim == 0 else rates


def fraction_per_step(rate: float | np.ndarray, dt: float) -> float | np.ndarray:
    """``1 − exp(−k dt)``: the fraction of an error that a gain ``k`` (1/s) removes in ``dt`` seconds."""
    if isinstance(rate, float):
        return -math.expm1(-rate * dt)
    return -np.expm1(-rate * dt)
