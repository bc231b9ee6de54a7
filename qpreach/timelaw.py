"""Time laws: the progress ``s(τ) ∈ [0, 1]`` along a geodesic as a function of normalised time ``τ = t / T``.

Two laws are offered:

- ``"minimum_jerk"``: ``s(τ) = 10τ³ − 15τ⁴ + 6τ⁵``, the paper's eq. (2) (Flash & Hogan 1985): the profile that
  minimises ``∫ (d³x/dt³)² dt`` on a straight line with zero velocity and acceleration at both ends. Its speed
  ``ds/dτ = 30τ²(1 − τ)²`` is bell-shaped, symmetric about ``τ = ½``, with peak ``15/8 = 1.875`` times the mean.
- ``"constant_speed"``: ``s(τ) = τ``, the slerp of the paper's section III.A, kept as the baseline the paper argues
  against (its velocity jumps at both ends, so its acceleration is a pair of impulses that no sample shows).

Every function clamps ``τ`` to ``[0, 1]``: before the start the progress is 0, after the end it is 1, and every
derivative is 0 outside ``[0, 1]``. Functions are vectorised: an array in gives an array out (same shape), a
scalar in gives a ``float`` out.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from .exceptions import InvalidParameterError, UnknownNameError

Profile = Callable[[ArrayLike], "float | np.ndarray"]


def _clamped(tau: ArrayLike) -> tuple[np.ndarray, np.ndarray, bool]:
    """``(τ clipped to [0, 1], mask of τ inside [0, 1], input was a scalar)``; NaN is rejected."""
    arr = np.asarray(tau, dtype=float)
    if np.isnan(arr).any():
        raise InvalidParameterError("normalised time τ contains NaN")
    inside = (arr >= 0.0) & (arr <= 1.0)
    return np.clip(arr, 0.0, 1.0), inside, arr.ndim == 0


def _out(values: np.ndarray, scalar: bool) -> float | np.ndarray:
    return float(values) if scalar else values


def minimum_jerk(tau: ArrayLike) -> float | np.ndarray:
    """Minimum-jerk progress ``s(τ) = 10τ³ − 15τ⁴ + 6τ⁵`` (paper eq. 2), ``τ`` clamped to ``[0, 1]``."""
    t, _, scalar = _clamped(tau)
    return _out(t**3 * (10.0 + t * (-15.0 + 6.0 * t)), scalar)


def minimum_jerk_velocity(tau: ArrayLike) -> float | np.ndarray:
    """``ds/dτ = 30τ²(1 − τ)²`` (0 outside ``[0, 1]``); peak 1.875 at ``τ = ½``."""
    t, _, scalar = _clamped(tau)
    return _out(30.0 * t**2 * (1.0 - t) ** 2, scalar)


def minimum_jerk_acceleration(tau: ArrayLike) -> float | np.ndarray:
    """``d²s/dτ² = 60τ(1 − τ)(1 − 2τ)`` (0 outside ``[0, 1]``); extrema ``±10/√3`` at ``τ = (3 ∓ √3)/6``."""
    t, _, scalar = _clamped(tau)
    return _out(60.0 * t * (1.0 - t) * (1.0 - 2.0 * t), scalar)


def minimum_jerk_jerk(tau: ArrayLike) -> float | np.ndarray:
    """``d³s/dτ³ = 60 − 360τ + 360τ²`` inside ``[0, 1]`` (60 at both ends, −30 at ``τ = ½``), 0 outside."""
    t, inside, scalar = _clamped(tau)
    return _out(np.where(inside, 60.0 + t * (-360.0 + 360.0 * t), 0.0), scalar)


def constant_speed(tau: ArrayLike) -> float | np.ndarray:
    """Constant-speed (slerp) progress ``s(τ) = τ``, ``τ`` clamped to ``[0, 1]``."""
    t, _, scalar = _clamped(tau)
    return _out(t, scalar)


def constant_speed_velocity(tau: ArrayLike) -> float | np.ndarray:
    """``ds/dτ = 1`` inside ``[0, 1]``, 0 outside (a velocity step at both ends)."""
    _, inside, scalar = _clamped(tau)
    return _out(inside.astype(float), scalar)


def _zero(tau: ArrayLike) -> float | np.ndarray:
    """Zero derivative (the constant-speed law's acceleration and jerk away from its end impulses)."""
    t, _, scalar = _clamped(tau)
    return _out(np.zeros_like(t), scalar)


class TimeLaw(NamedTuple):
    """A progress law ``s(τ)`` with its first three derivatives with respect to ``τ``.

    Attributes:
        name: registry name (``"minimum_jerk"`` or ``"constant_speed"``).
        position: ``s(τ)``, dimensionless, 0 at ``τ ≤ 0`` and 1 at ``τ ≥ 1``.
        velocity: ``ds/dτ``.
        acceleration: ``d²s/dτ²``.
        jerk: ``d³s/dτ³``.
        peak_ratio: ``max ds/dτ``, i.e. the peak speed over the mean speed of a move covered with this law.
        description: one line for listings.
    """

    name: str
    position: Profile
    velocity: Profile
    acceleration: Profile
    jerk: Profile
    peak_ratio: float
    description: str

    def derivative(self, tau: ArrayLike, order: int = 0) -> float | np.ndarray:
        """``dᵏs/dτᵏ`` at ``τ`` for ``order`` k in 0..3."""
        profiles = (self.position, self.velocity, self.acceleration, self.jerk)
        if order not in range(len(profiles)):
            raise InvalidParameterError(f"derivative order must be 0, 1, 2 or 3, got {order!r}")
        return profiles[order](tau)

    def of_time(self, t: ArrayLike, duration: float, order: int = 0) -> float | np.ndarray:
        """``dᵏs/dtᵏ`` at time ``t`` (s) of a move lasting ``duration`` (s): ``T⁻ᵏ · dᵏs/dτᵏ(t / T)``."""
        duration = check_duration(duration)
        return self.derivative(np.asarray(t, dtype=float) / duration, order) / duration**order


TIME_LAWS: dict[str, TimeLaw] = {
    law.name: law
    for law in (
        TimeLaw(
            "minimum_jerk",
            minimum_jerk,
            minimum_jerk_velocity,
            minimum_jerk_acceleration,
            minimum_jerk_jerk,
            1.875,
            "s = 10τ³ − 15τ⁴ + 6τ⁵, bell-shaped speed (paper eq. 2)",
        ),
        TimeLaw(
            "constant_speed",
            constant_speed,
            constant_speed_velocity,
            _zero,
            _zero,
            1.0,
            "s = τ, constant speed (slerp baseline)",
        ),
    )
}


def get_time_law(law: str | TimeLaw) -> TimeLaw:
    """The :class:`TimeLaw` named ``law`` (a :class:`TimeLaw` is returned as is).

    Raises:
        UnknownNameError: ``law`` is not a registered name; the message lists :data:`TIME_LAWS`.
    """
    if isinstance(law, TimeLaw):
        return law
    if not isinstance(law, str) or law not in TIME_LAWS:
        raise UnknownNameError("time law", law, TIME_LAWS)
    return TIME_LAWS[law]


def check_duration(duration: float, what: str = "duration") -> float:
    """``duration`` as a float, or :class:`InvalidParameterError` unless it is finite and > 0 (s)."""
    try:
        value = float(duration)
    except (TypeError, ValueError):
        raise InvalidParameterError(f"{what} must be a number of seconds, got {duration!r}") from None
    if not np.isfinite(value) or value <= 0.0:
        raise InvalidParameterError(f"{what} must be finite and > 0 s, got {duration!r}")
    return value


class MinimumJerkSegment(NamedTuple):
    """The minimum-jerk motion from a moving state to rest: ``x(0) = x₀, ẋ(0) = v₀, ẍ(0) = a₀`` to
    ``x(T) = x₁, ẋ(T) = ẍ(T) = 0``.

    Minimising ``∫₀ᵀ |d³x/dt³|² dt`` under these six boundary conditions gives, per coordinate, the quintic
    (Flash & Hogan 1985; the same Euler–Lagrange equation ``d⁶x/dt⁶ = 0`` as the paper's eq. 2, which is the
    case ``v₀ = a₀ = 0``)::

        x(t) = x₀ + v₀ t + ½ a₀ t² + c₃ t³ + c₄ t⁴ + c₅ t⁵,   Δ = x₁ − x₀
        c₃ = (20 Δ − 12 v₀ T − 3 a₀ T²) / (2 T³)
        c₄ = (−30 Δ + 16 v₀ T + 3 a₀ T²) / (2 T⁴)
        c₅ = (12 Δ − 6 v₀ T − a₀ T²) / (2 T⁵)

    Times are clamped to ``[0, T]``: the segment rests at ``x₁`` afterwards. Coordinates are any vector
    (positions in m, rotation vectors in rad); build it with :func:`minimum_jerk_segment`.
    """

    start: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    goal: np.ndarray
    duration: float
    coefficients: np.ndarray  # (3, ...): c₃, c₄, c₅

    def at(self, t: float, order: int = 0) -> np.ndarray:
        """``dᵏx/dtᵏ`` at time ``t`` (s) for ``order`` k in 0..3."""
        if order not in range(4):
            raise InvalidParameterError(f"derivative order must be 0, 1, 2 or 3, got {order!r}")
        if t >= self.duration:
            return self.goal.copy() if order == 0 else np.zeros_like(self.goal)
        t = max(float(t), 0.0)
        # all six coefficients of the quintic, lowest power first
        c = (self.start, self.velocity, 0.5 * self.acceleration, *self.coefficients)
        value = np.zeros_like(self.goal)
        for power in range(order, 6):
            factor = math.perm(power, order)  # d^k/dt^k t^p = p!/(p−k)! t^(p−k)
            value = value + factor * c[power] * t ** (power - order)
        return value


def minimum_jerk_segment(
    start: ArrayLike, velocity: ArrayLike, acceleration: ArrayLike, goal: ArrayLike, duration: float
) -> MinimumJerkSegment:
    """The :class:`MinimumJerkSegment` from ``(start, velocity, acceleration)`` to rest at ``goal`` in
    ``duration`` s (arrays of one shape, finite)."""
    T = check_duration(duration, "segment duration")
    x0, v0, a0, x1 = (np.asarray(v, dtype=float) for v in (start, velocity, acceleration, goal))
    if not (x0.shape == v0.shape == a0.shape == x1.shape):
        raise InvalidParameterError(
            f"segment boundary values need one shape, got {x0.shape}, {v0.shape}, {a0.shape}, {x1.shape}"
        )
    if not all(np.all(np.isfinite(v)) for v in (x0, v0, a0, x1)):
        raise InvalidParameterError("segment boundary values must be finite")
    d = x1 - x0
    coefficients = np.stack(
        [
            (20.0 * d - 12.0 * v0 * T - 3.0 * a0 * T**2) / (2.0 * T**3),
            (-30.0 * d + 16.0 * v0 * T + 3.0 * a0 * T**2) / (2.0 * T**4),
            (12.0 * d - 6.0 * v0 * T - a0 * T**2) / (2.0 * T**5),
        ]
    )
    return MinimumJerkSegment(x0, v0, a0, x1, T, coefficients)
