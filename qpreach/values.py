"""Checks of numeric arguments: every real number type is accepted, nothing else is taken for a number.

``float()`` and ``np.asarray(..., dtype=float)`` accept too much and too little at once: ``True`` becomes 1, a
complex number loses its imaginary part with only a warning, ``np.int64`` fails an ``isinstance(x, float)``
test, and a ragged list or a text raises a raw ``ValueError``. :func:`real_number` and :func:`real_array` accept
exactly the real numbers (Python and numpy integers and floats, not bools) and raise the caller's
:class:`~qpreach.exceptions.QPReachError` naming the argument otherwise.
"""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np

from .exceptions import InvalidParameterError, QPReachError

__all__ = ["MAX_COST", "MIN_COST", "is_real", "real_array", "real_number"]

#: Largest cost (weight) of a task row or of the posture term. Rows are metres times their cost and the QP's
#: Hessian grows as its square: beyond 1e6 its conditioning against the posture cost passes 1e14 (daqp failed
#: on a cost of 1e20, and a cost of 1.8e154 overflowed).
MAX_COST = 1e6
#: Smallest non-zero cost: 1/MAX_COST (a position cost of 1e-160 overflowed 1/σ² in the step).
MIN_COST = 1.0 / MAX_COST


def _shown(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def is_real(value: Any) -> bool:
    """Whether ``value`` is a real number of any type (Python or numpy integer or float), not a bool."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool | np.bool_)


def real_number(
    value: Any,
    what: str,
    error: type[QPReachError] = InvalidParameterError,
    low: float = -math.inf,
    high: float = math.inf,
    finite: bool = True,
) -> float:
    """``value`` as a float if it is a real number (not a bool) in ``[low, high]``, finite unless ``finite`` is
    false; else ``error`` naming ``what``, the range and the value."""
    if not is_real(value):
        raise error(f"{what} must be a real number, got {type(value).__name__} {_shown(value)}")
    number = float(value)
    if (finite and not math.isfinite(number)) or not low <= number <= high:
        span = (
            f"from {low:g} to {high:g}"
            if math.isfinite(low) and math.isfinite(high)
            else (f"≥ {low:g}" if math.isfinite(low) else f"≤ {high:g}" if math.isfinite(high) else "finite")
        )
        raise error(f"{what} must be {'a finite number ' if finite else ''}{span}, got {_shown(value)}")
    return number


def real_array(value: Any, what: str, error: type[QPReachError] = InvalidParameterError) -> np.ndarray:
    """``value`` as a float array if it holds real numbers only (integers and floats, of any shape; not bools,
    complex numbers, text, ``None`` or ragged lists), else ``error`` naming ``what``."""
    if isinstance(value, np.ndarray) and value.dtype.kind in "iuf":
        return value.astype(float, copy=False)
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError):  # ragged nested sequences
        raise error(f"{what} must be numeric (an array of real numbers), got {_shown(value)}") from None
    if arr.dtype.kind == "O" and all(
        isinstance(v, numbers.Real) and not isinstance(v, bool | np.bool_) for v in arr.ravel()
    ):  # Python integers beyond int64
        try:
            return arr.astype(float)
        except OverflowError:
            raise error(f"{what} holds a number too large for a float: {_shown(value)}") from None
    if arr.dtype.kind == "c":
        raise error(f"{what} must be numeric (real numbers), got complex values {_shown(value)}")
    if arr.dtype.kind not in "iuf":
        kind = "true/false values" if arr.dtype.kind == "b" else f"{type(value).__name__} {_shown(value)}"
        raise error(f"{what} must be numeric (real numbers), got {kind}")
    return arr.astype(float, copy=False)
