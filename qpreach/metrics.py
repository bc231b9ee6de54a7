"""Metrics of hand paths, rotation paths and time profiles, as the paper uses them to compare motions.

Definitions (paper sections II.D, III.A, IV.B):

- Linearity index ``LI`` (Atkeson & Hollerbach 1985): the largest distance of the path to the straight segment
  joining its end points, divided by the length of that segment, in percent. A point that projects inside the
  segment is at its perpendicular distance; one beyond an end (an overshoot) at its distance to that end.
- Hand-path ratio: path length (polyline through the samples) over chord length, in percent (100 % = straight).
- Rotation distance ``d_r(R₀, R₁) = ‖logm(R₀ᵀ R₁)‖_F = √2 · θ``, θ the angle of ``R₀ᵀ R₁``.
- ``dr_max`` of a rotation path: the largest, over the samples, of the ``d_r`` distance to the closest point of
  the geodesic ``G(s) = exp3(s ω) R₀, s ∈ [0, 1]``, ``ω = log3(R_N R₀ᵀ)``, between its first and last
  orientation. The closest point is exact: ``tr(G(s)ᵀ R) = a + b cos(sθ) + c sin(sθ)`` is a sinusoid of the
  angle ``sθ`` along the great circle, so it has one maximum per turn, found from three samples of the circle.
- Progress: along the chord, the projection ``s = (p − p₀)·c / ‖c‖²`` on the chord ``c = p_N − p₀``; along the
  geodesic, the parameter of the closest point of the (extended) great circle. Both are 0 at the first sample,
  1 at the last, exact on the straight line and on the geodesic, and not clamped (an overshoot shows as s > 1).
- Time-profile error: RMS over time of ``s(t) − s_mj(τ)``, ``s_mj`` the minimum-jerk law (eq. 2) and
  ``τ = (t − t₀)/(t_N − t₀)``, with ``s`` rescaled affinely to run from 0 to 1.
- Speed peak ratio: peak speed over mean speed (path length / duration); 1.875 for minimum jerk.
- Joint-space cost: ``Σ_k √(Δq_kᵀ W_k Δq_k)``, the length of the joint path in the metric ``W`` (the paper's
  inertia metric of eq. 6 when ``W = M(q)``).

Smoothness (section "smoothness" below; none of them is in the paper, they measure how human-like a speed
profile is):

- Dimensionless jerk (Hogan & Sternad 2009): ``√(½ ∫|d³x/dt³|² dt · T⁵ / L²)``, T the duration, L the path
  length; √360 ≈ 18.97 for minimum jerk, whatever the distance and duration.
- SPARC, the spectral arc length of the speed profile (Balasubramanian et al. 2015): ``−∫₀^ω_c
  √((1/ω_c)² + (dV̂/dω)²) dω``, V̂ the magnitude spectrum of the speed normalised by its value at 0 Hz; about
  −1.40 for minimum jerk, more negative for less smooth movements.
- Largest speed change: the largest change of the speed between consecutive 10 ms intervals, as a fraction
  of the peak speed (a jolt shows as a large fraction; minimum jerk gives ``(10/√3)/1.875 · Δ/T``).

Every function takes plain arrays (SI units) and raises :class:`~qpreach.exceptions.InvalidParameterError` on
input it cannot measure (wrong shape, NaN, fewer than 2 samples, zero chord, decreasing time).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike
from scipy.integrate import trapezoid
from scipy.interpolate import make_interp_spline

from .exceptions import InvalidParameterError
from .poses import check_rotations
from .reference import HALF_TURN_TOLERANCE
from .robot import MAX_COORDINATE
from .timelaw import minimum_jerk
from .values import real_array

__all__ = [
    "chord_length",
    "dimensionless_jerk",
    "geodesic_deviation",
    "hand_path_ratio",
    "joint_path_length",
    "linearity_index",
    "max_geodesic_distance",
    "max_speed_change",
    "minimum_jerk",
    "movement_metrics",
    "path_length",
    "progress_along_chord",
    "progress_along_geodesic",
    "rotation_distance",
    "sparc",
    "speed_peak_ratio",
    "speed_profile",
    "time_profile_error",
]


def _points(points: ArrayLike, what: str = "points") -> np.ndarray:
    arr = real_array(points, what)
    if arr.ndim != 2 or arr.shape[1] not in (2, 3):
        raise InvalidParameterError(f"{what} must have shape (N, 3) or (N, 2), got {arr.shape}")
    if arr.shape[0] < 2:
        raise InvalidParameterError(f"{what} needs at least 2 samples, got {arr.shape[0]}")
    if not np.all(np.isfinite(arr)):
        bad = np.flatnonzero(~np.all(np.isfinite(arr), axis=1))
        raise InvalidParameterError(
            f"{what} has non-finite samples at {bad.size} indices (first {bad[0]}); fill or cut gaps first"
        )
    if np.abs(arr).max() > MAX_COORDINATE:
        raise InvalidParameterError(f"{what} has coordinates beyond {MAX_COORDINATE:g} m: not positions")
    return arr


def _chord(arr: np.ndarray, what: str = "path") -> tuple[np.ndarray, float]:
    chord = arr[-1] - arr[0]
    length = float(np.linalg.norm(chord))
    if length <= 1e-12 * max(1.0, float(np.abs(arr).max())):
        raise InvalidParameterError(f"{what} has zero chord (its end points coincide): measure undefined")
    return chord, length


def _rotations(rotations: ArrayLike, what: str = "rotations") -> np.ndarray:
    arr = real_array(rotations, f"{what} ((N, 3, 3) array)")
    if arr.ndim != 3 or arr.shape[1:] != (3, 3):
        raise InvalidParameterError(f"{what} must have shape (N, 3, 3), got {arr.shape}")
    if arr.shape[0] < 2:
        raise InvalidParameterError(f"{what} needs at least 2 samples, got {arr.shape[0]}")
    return check_rotations(arr, what, InvalidParameterError)


def _rotation(rotation: ArrayLike, what: str) -> np.ndarray:
    arr = real_array(rotation, f"{what} (3×3 matrix)")
    if arr.shape != (3, 3):
        raise InvalidParameterError(f"{what} must have shape (3, 3), got {arr.shape}")
    check_rotations(arr[None], what, InvalidParameterError)
    return arr


def _times(times: ArrayLike, count: int) -> np.ndarray:
    t = real_array(times, "times (1-D array, s)")
    if t.shape != (count,):
        raise InvalidParameterError(f"times must have shape ({count},) to match the samples, got {t.shape}")
    if not np.all(np.isfinite(t)):
        raise InvalidParameterError("times have non-finite entries")
    if np.any(np.diff(t) <= 0.0):
        k = int(np.flatnonzero(np.diff(t) <= 0.0)[0])
        raise InvalidParameterError(
            f"times must increase strictly: t[{k}] = {t[k]} ≥ t[{k + 1}] = {t[k + 1]}"
        )
    return t


# --- paths in space ----------------------------------------------------------------------------------------


def _length(arr: np.ndarray) -> float:
    """Length of the polyline through the rows of a checked ``arr``."""
    return float(np.linalg.norm(np.diff(arr, axis=0), axis=1).sum())


def path_length(points: ArrayLike) -> float:
    """Length (m) of the polyline through ``points`` (N, 3)."""
    return _length(_points(points))


def chord_length(points: ArrayLike) -> float:
    """Distance (m) between the first and last of ``points`` (N, 3)."""
    arr = _points(points)
    return float(np.linalg.norm(arr[-1] - arr[0]))


def linearity_index(points: ArrayLike) -> float:
    """Linearity index (%): largest distance of ``points`` (N, 3) to the segment joining its end points ÷ chord.

    0 for a straight path; for a circular arc of angle φ, ``(1 − cos(φ/2)) / (2 sin(φ/2)) × 100``.
    """
    arr = _points(points)
    chord, length = _chord(arr)
    along = np.clip((arr - arr[0]) @ chord / length**2, 0.0, 1.0)
    offsets = arr - (arr[0] + along[:, None] * chord)
    return float(np.linalg.norm(offsets, axis=1).max() / length * 100.0)


def hand_path_ratio(points: ArrayLike) -> float:
    """Path length over chord length (%) of ``points`` (N, 3); 100 for a straight path."""
    arr = _points(points)
    _, length = _chord(arr)
    return _length(arr) / length * 100.0


def progress_along_chord(points: ArrayLike) -> np.ndarray:
    """Progress ``s_k = (p_k − p₀)·c / ‖c‖²`` (N,) of ``points`` along their chord ``c``: 0 first, 1 last."""
    arr = _points(points)
    chord, length = _chord(arr)
    return (arr - arr[0]) @ chord / length**2


# --- rotations -----------------------------------------------------------------------------------------------


def rotation_distance(R0: ArrayLike, R1: ArrayLike) -> float:
    """``d_r(R₀, R₁) = ‖logm(R₀ᵀ R₁)‖_F = √2 · θ`` (θ in rad), the SO(3) distance of paper section III.A."""
    a, b = _rotation(R0, "R0"), _rotation(R1, "R1")
    return float(np.sqrt(2.0) * np.linalg.norm(pin.log3(a.T @ b)))


def _closest_on_great_circle(
    start: np.ndarray, omega: np.ndarray, rotations: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Angle φ* (N,) of the point of ``exp3(φ n) R₀`` (all φ) closest to each rotation, and the 3 trace samples.

    ``tr(G(φ)ᵀ R) = a + b cos φ + c sin φ``, maximal (closest) at ``φ* = atan2(c, b)``.
    """
    axis = omega / np.linalg.norm(omega)
    samples = [
        np.einsum("ij,kij->k", pin.exp3(phi * axis) @ start, rotations) for phi in (0.0, np.pi / 2, np.pi)
    ]
    t0, t90, t180 = samples
    a = 0.5 * (t0 + t180)
    b = 0.5 * (t0 - t180)
    c = t90 - a
    return np.arctan2(c, b), np.stack([a, b, c])


def _deviation(rotations: np.ndarray, omega: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    start = rotations[0]
    theta = float(np.linalg.norm(omega))
    if theta < 1e-12:  # a single orientation: the geodesic is a point
        s = np.zeros(len(rotations))
        angles = np.array([np.linalg.norm(pin.log3(start.T @ r)) for r in rotations])
        return np.sqrt(2.0) * angles, s
    phi, _ = _closest_on_great_circle(start, omega, rotations)
    # Unimodal on the circle: outside [0, θ] the closer end (in angle around the circle) is the closest point.
    inside = np.mod(phi, 2.0 * np.pi) <= theta
    to_start = np.abs(np.angle(np.exp(1j * phi)))
    to_end = np.abs(np.angle(np.exp(1j * (phi - theta))))
    s = np.where(inside, np.mod(phi, 2.0 * np.pi), np.where(to_start <= to_end, 0.0, theta)) / theta
    axis_rotations = [pin.exp3(sk * omega) @ start for sk in s]
    angles = np.array(
        [np.linalg.norm(pin.log3(g.T @ r)) for g, r in zip(axis_rotations, rotations, strict=True)]
    )
    return np.sqrt(2.0) * angles, s


def _endpoint_vector(rotations: np.ndarray) -> np.ndarray:
    return np.array(pin.log3(rotations[-1] @ rotations[0].T))


def geodesic_deviation(rotations: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Per sample, ``d_r`` distance to the closest point of the first-to-last geodesic, and that point's ``s``.

    Args:
        rotations: (N, 3, 3) rotation matrices.

    Returns:
        ``(distances (N,), s (N,))`` with ``s ∈ [0, 1]`` the geodesic parameter of the closest point. When the
        end points are a half turn apart, both geodesics are tried and the one nearer the path is kept.
    """
    arr = _rotations(rotations)
    omega = _endpoint_vector(arr)
    best = _deviation(arr, omega)
    if abs(np.linalg.norm(omega) - np.pi) < HALF_TURN_TOLERANCE:
        other = _deviation(arr, -omega)
        if other[0].max() < best[0].max():
            best = other
    return best


def max_geodesic_distance(rotations: ArrayLike) -> float:
    """``dr_max`` of a rotation path (N, 3, 3): the largest ``d_r`` distance to its end-to-end geodesic."""
    return float(geodesic_deviation(rotations)[0].max())


def progress_along_geodesic(rotations: ArrayLike) -> np.ndarray:
    """Progress (N,) of a rotation path along the geodesic from its first to its last orientation.

    The parameter ``φ*/θ`` of the closest point of the great circle ``exp3(φ n) R₀`` (φ not restricted to
    ``[0, θ]``, taken in the turn centred on the geodesic): 0 first, 1 last, exactly ``s`` on the geodesic.
    """
    arr = _rotations(rotations)
    omega = _endpoint_vector(arr)
    theta = float(np.linalg.norm(omega))
    if theta < 1e-9:
        raise InvalidParameterError("rotation path ends where it starts: progress along it is undefined")
    phi, _ = _closest_on_great_circle(arr[0], omega, arr)
    centred = np.mod(phi - 0.5 * theta + np.pi, 2.0 * np.pi) - np.pi + 0.5 * theta
    s = centred / theta
    s[0], s[-1] = 0.0, 1.0  # exact by definition (the formula gives them to rounding error)
    return s


# --- time profiles -------------------------------------------------------------------------------------------


def time_profile_error(times: ArrayLike, progress: ArrayLike) -> float:
    """RMS over time of ``s(t) − s_mj(τ)``: distance of a progress profile to the minimum-jerk law (eq. 2).

    ``progress`` (N,) is rescaled affinely to run from 0 at the first sample to 1 at the last (a no-op for
    :func:`progress_along_chord` and :func:`progress_along_geodesic`); ``τ = (t − t₀)/(t_N − t₀)``. The mean of
    the squared difference is a trapezoidal time integral divided by the duration, so that it does not depend
    on how densely the samples are spaced. Dimensionless (fraction of the whole move).
    """
    s = real_array(progress, "progress (1-D array)")
    if s.ndim != 1 or s.size < 2:
        raise InvalidParameterError(
            f"progress must be a 1-D array of at least 2 samples, got shape {s.shape}"
        )
    if not np.all(np.isfinite(s)):
        raise InvalidParameterError("progress has non-finite entries")
    t = _times(times, s.size)
    span = s[-1] - s[0]
    if span == 0.0:
        raise InvalidParameterError("progress does not change between the first and last sample")
    s = (s - s[0]) / span
    tau = (t - t[0]) / (t[-1] - t[0])
    squared = (s - np.asarray(minimum_jerk(tau))) ** 2
    return float(np.sqrt(trapezoid(squared, tau)))


def speed_profile(times: ArrayLike, points: ArrayLike) -> np.ndarray:
    """Speed (N,) in m/s of ``points`` (N, 3) sampled at ``times`` (s): norm of the central differences."""
    arr = _points(points)
    t = _times(times, arr.shape[0])
    return np.linalg.norm(np.gradient(arr, t, axis=0), axis=1)


def speed_peak_ratio(times: ArrayLike, points: ArrayLike) -> float:
    """Peak speed over mean speed (path length / duration); 1.875 for minimum jerk, 1 at constant speed.

    The peak is taken on central differences of the samples: give filtered data (noise inflates it).
    """
    arr = _points(points)
    t = _times(times, arr.shape[0])
    length = _length(arr)
    if length == 0.0:
        raise InvalidParameterError("the path does not move: speed ratio undefined")
    mean = length / (t[-1] - t[0])
    return float(speed_profile(t, arr).max() / mean)


# --- smoothness ------------------------------------------------------------------------------------------------

#: SPARC parameters of Balasubramanian et al. (2015), section "Methods": the largest cut-off frequency (Hz),
#: the amplitude threshold of the normalised spectrum below which the arc is not counted, and the zero padding
#: (the FFT has ``2^(⌈log₂ N⌉ + padding)`` points for N samples).
SPARC_CUTOFF = 10.0
SPARC_THRESHOLD = 0.05
SPARC_PADDING = 4
#: Interval (s) of :func:`max_speed_change` in :func:`movement_metrics`.
SPEED_CHANGE_INTERVAL = 0.01
#: Fewest samples a smoothness measure needs (a quintic spline through them).
MIN_SMOOTHNESS_SAMPLES = 6


def _interpolant(t: np.ndarray, arr: np.ndarray) -> Any:
    """The quintic spline through the samples (not-a-knot ends, scipy's ``make_interp_spline``).

    Exact for polynomials of degree ≤ 5 (minimum jerk is one), so its third derivative is the jerk of a
    minimum-jerk movement at any sampling rate; central differences bias the jerk of 5–8 Hz content low (their
    gain is ``(sin ωΔ / ωΔ)³``) and their one-sided end formulas are first order.
    """
    if len(t) < MIN_SMOOTHNESS_SAMPLES:
        raise InvalidParameterError(
            f"a smoothness measure needs at least {MIN_SMOOTHNESS_SAMPLES} samples, got {len(t)}"
        )
    return make_interp_spline(t, arr, k=5)


def dimensionless_jerk(times: ArrayLike, points: ArrayLike) -> float:
    """Dimensionless jerk ``√(½ ∫|d³x/dt³|² dt · T⁵ / L²)`` of a path (Hogan & Sternad 2009, eq. 5 with ½).

    ``T = t_N − t₀`` (s), ``L`` the path length (m, polyline through the samples). Minimum jerk gives
    ``√(½ · 720) = √360 ≈ 18.97`` for any distance and duration; larger is less smooth. The jerk is the third
    derivative of the quintic spline through the samples, squared and integrated exactly (Gauss–Legendre, 3
    points per knot interval: the square of a piecewise quadratic). Give filtered data: noise adds jerk.
    """
    arr = _points(points)
    t = _times(times, arr.shape[0])
    length = float(np.linalg.norm(np.diff(arr, axis=0), axis=1).sum())
    if length == 0.0:
        raise InvalidParameterError("the path does not move: dimensionless jerk undefined")
    jerk = _interpolant(t, arr).derivative(3)
    knots = np.unique(jerk.t)
    nodes, weights = np.polynomial.legendre.leggauss(3)
    middle, half = 0.5 * (knots[1:] + knots[:-1]), 0.5 * np.diff(knots)
    samples = jerk((middle[:, None] + half[:, None] * nodes).ravel())
    squared = float(((half[:, None] * weights).ravel() * np.einsum("ki,ki->k", samples, samples)).sum())
    duration = float(t[-1] - t[0])
    return float(np.sqrt(0.5 * squared * duration**5 / length**2))


def sparc(
    times: ArrayLike,
    speed: ArrayLike,
    cutoff: float = SPARC_CUTOFF,
    threshold: float = SPARC_THRESHOLD,
    padding: int = SPARC_PADDING,
) -> float:
    """Spectral arc length (SPARC) of a speed profile (Balasubramanian, Melendez-Calderon, Roby-Brami & Burdet
    2015, eqs. 2–3).

    ``SPARC = −∫₀^ω_c √((1/ω_c)² + (dV̂/dω)²) dω`` with ``V̂(ω) = |V(ω)| / |V(0)|`` the magnitude spectrum of the
    speed normalised at 0 Hz and ``ω_c = min(cutoff, min{ω : V̂(r) < threshold ∀ r > ω})``: the arc runs up to the
    last frequency below ``cutoff`` (Hz) where the spectrum is still at or above ``threshold``. The spectrum is
    the FFT of the speed zero-padded to ``2^(⌈log₂ N⌉ + padding)`` points; the arc is the polyline through its
    samples with the frequency axis divided by ``ω_c``. Dimensionless, ≤ −1 (−1: a single frequency line);
    minimum jerk gives about −1.40 and a jerkier profile a more negative value.

    Args:
        times: (N,) increasing sample times (s). Uneven samples are first resampled linearly at their mean step.
        speed: (N,) speed (any unit: the spectrum is normalised), e.g. :func:`speed_profile`.
        cutoff: largest cut-off frequency ω_c,max (Hz), 10 Hz in the paper for reaching.
        threshold: amplitude threshold V̄ of the normalised spectrum, 0.05 in the paper.
        padding: extra powers of two of zero padding, 4 in the paper.
    """
    v = np.asarray(speed, dtype=float)
    if v.ndim != 1 or v.size < 2 or not np.all(np.isfinite(v)):
        raise InvalidParameterError(
            f"speed must be a finite 1-D array of at least 2 samples, got shape {v.shape}"
        )
    t = _times(times, v.size)
    for name, value in (("cutoff", cutoff), ("threshold", threshold)):
        if not (np.isfinite(value) and value > 0):
            raise InvalidParameterError(f"SPARC {name} must be finite and > 0, got {value!r}")
    if not isinstance(padding, int | np.integer) or padding < 0:
        raise InvalidParameterError(f"SPARC padding must be an integer ≥ 0, got {padding!r}")
    step = float(t[-1] - t[0]) / (v.size - 1)
    if np.ptp(np.diff(t)) > 1e-6 * step:
        uniform = t[0] + step * np.arange(v.size)
        v, t = np.interp(uniform, t, v), uniform
    count = int(2 ** (int(np.ceil(np.log2(v.size))) + int(padding)))
    magnitude = np.abs(np.fft.rfft(v, count))
    if magnitude[0] <= 0.0:
        raise InvalidParameterError("the speed profile is zero everywhere: SPARC undefined")
    magnitude /= magnitude[0]
    frequency = np.fft.rfftfreq(count, step)
    inside = np.flatnonzero((frequency <= cutoff) & (magnitude >= threshold))
    last = int(inside[-1]) + 1
    f, m = frequency[:last] / frequency[last - 1], magnitude[:last]
    return float(-np.hypot(np.diff(f), np.diff(m)).sum())


def max_speed_change(times: ArrayLike, points: ArrayLike, interval: float = SPEED_CHANGE_INTERVAL) -> float:
    """Largest change of speed between consecutive intervals of ``interval`` s, as a fraction of the peak speed.

    The path is sampled every ``interval`` from its first sample (on the samples themselves when they are that
    far apart; else on the quintic spline through them), the speed of each interval is its chord over
    ``interval`` and the result is ``max_k |v_{k+1} − v_k| / max_k v_k``. A jolt (the speed jumping within one
    interval) shows as a large fraction; minimum jerk over ``T`` gives ``(10/√3)/1.875 · interval/T`` to first
    order (``3.1 %`` for 10 ms over 1 s).
    """
    arr = _points(points)
    t = _times(times, arr.shape[0])
    step = float(interval)
    if not (np.isfinite(step) and step > 0):
        raise InvalidParameterError(f"interval must be finite and > 0 s, got {interval!r}")
    count = int(np.floor((t[-1] - t[0]) / step * (1 + 1e-9))) + 1
    if count < 3:
        raise InvalidParameterError(f"the movement lasts less than two intervals of {step:g} s")
    grid = t[0] + step * np.arange(count)
    if count == len(t) and np.allclose(grid, t, rtol=0.0, atol=1e-9 * step):
        sampled = arr
    else:
        sampled = _interpolant(t, arr)(grid)
    speeds = np.linalg.norm(np.diff(sampled, axis=0), axis=1) / step
    peak = float(speeds.max())
    if peak == 0.0:
        raise InvalidParameterError("the path does not move: speed change undefined")
    return float(np.abs(np.diff(speeds)).max() / peak)


# --- joint space ---------------------------------------------------------------------------------------------


def joint_path_length(q_path: ArrayLike, metric_matrices: ArrayLike | None = None) -> float:
    """Length ``Σ_k √(Δq_kᵀ W_k Δq_k)`` of a joint path in the metric ``W`` (the paper's cost in joint space).

    Args:
        q_path: (T, n) joint positions (rad or m) of joints whose configuration is a vector space (revolute,
            prismatic); for others pass tangent-space increments accumulated by ``pin.difference``.
        metric_matrices: ``None`` (``W = I``), one (n, n) matrix, (T, n, n) per sample (interval ``k`` uses the
            mean of ``W_k`` and ``W_{k+1}``, the trapezoidal rule) or (T − 1, n, n) per interval.
    """
    q = real_array(q_path, "q_path ((T, n) array)")
    if q.ndim != 2 or q.shape[0] < 2:
        raise InvalidParameterError(f"q_path must have shape (T, n) with T ≥ 2, got {q.shape}")
    if not np.all(np.isfinite(q)):
        raise InvalidParameterError("q_path has non-finite entries")
    dq = np.diff(q, axis=0)
    n = q.shape[1]
    if metric_matrices is None:
        quad = np.einsum("ki,ki->k", dq, dq)
    else:
        w = real_array(metric_matrices, "metric_matrices")
        if w.shape == (n, n):
            w = np.broadcast_to(w, (len(dq), n, n))
        elif w.shape == (len(q), n, n):
            w = 0.5 * (w[1:] + w[:-1])
        elif w.shape != (len(dq), n, n):
            raise InvalidParameterError(
                f"metric_matrices must have shape ({n}, {n}), ({len(q)}, {n}, {n}) or "
                f"({len(dq)}, {n}, {n}), got {w.shape}"
            )
        if not np.all(np.isfinite(w)):
            raise InvalidParameterError("metric_matrices have non-finite entries")
        quad = np.einsum("ki,kij,kj->k", dq, w, dq)
        scale = np.einsum("kii->k", np.abs(w)) * np.einsum("ki,ki->k", dq, dq)
        bad = np.flatnonzero(quad < -1e-12 * np.maximum(scale, 1e-300))
        if bad.size:
            raise InvalidParameterError(f"metric is not positive semi-definite at interval {bad[0]}")
    return float(np.sqrt(np.maximum(quad, 0.0)).sum())


# --- one movement ----------------------------------------------------------------------------------------------


#: Hand travel (m) below which a movement has no path shape (a pure rotation): path metrics are ``None``.
MIN_CHORD = 0.01
#: Rotation (rad) below which a movement has no rotation profile: rotation time-profile error is ``None``.
MIN_ANGLE = float(np.radians(1.0))


def movement_metrics(
    times: ArrayLike, points: ArrayLike, rotations: ArrayLike | None = None
) -> dict[str, Any]:
    """Every metric of one movement, as plain floats (JSON-ready); ``None`` where a metric has no meaning.

    Keys: ``duration`` (s), ``path_length``, ``chord_length`` (m), ``linearity_index``, ``hand_path_ratio``
    (%), ``peak_speed``, ``mean_speed`` (m/s), ``speed_peak_ratio``, ``time_profile_error`` (along the chord),
    ``dimensionless_jerk``, ``sparc`` (of the speed profile), ``max_speed_change`` (fraction of the peak, over
    :data:`SPEED_CHANGE_INTERVAL`), ``rotation_angle`` (rad, first to last), ``dr_max``,
    ``rotation_time_profile_error``. Path-shape and smoothness metrics are ``None`` when the chord is shorter
    than :data:`MIN_CHORD` (a pure rotation), smoothness metrics also with fewer than
    :data:`MIN_SMOOTHNESS_SAMPLES` samples or shorter than two speed-change intervals, rotation metrics without
    ``rotations``, and the rotation time profile when the rotation is smaller than :data:`MIN_ANGLE`.
    """
    arr = _points(points)
    t = _times(times, arr.shape[0])
    length = _length(arr)
    duration = float(t[-1] - t[0])
    chord = float(np.linalg.norm(arr[-1] - arr[0]))
    result: dict[str, Any] = {
        "duration": duration,
        "path_length": length,
        "chord_length": chord,
        "linearity_index": None,
        "hand_path_ratio": None,
        "peak_speed": None,
        "mean_speed": length / duration,
        "speed_peak_ratio": None,
        "time_profile_error": None,
        "dimensionless_jerk": None,
        "sparc": None,
        "max_speed_change": None,
        "rotation_angle": None,
        "dr_max": None,
        "rotation_time_profile_error": None,
    }
    if chord >= MIN_CHORD:
        speeds = speed_profile(t, arr)
        result.update(
            linearity_index=linearity_index(arr),
            hand_path_ratio=hand_path_ratio(arr),
            peak_speed=float(speeds.max()),
            speed_peak_ratio=float(speeds.max() / (length / duration)),
            time_profile_error=time_profile_error(t, progress_along_chord(arr)),
        )
        if len(t) >= MIN_SMOOTHNESS_SAMPLES and duration >= 2.0 * SPEED_CHANGE_INTERVAL:
            result.update(
                dimensionless_jerk=dimensionless_jerk(t, arr),
                sparc=sparc(t, speeds),
                max_speed_change=max_speed_change(t, arr),
            )
    if rotations is not None:
        rot = _rotations(rotations)
        if len(rot) != len(arr):
            raise InvalidParameterError(f"{len(rot)} rotations for {len(arr)} positions")
        result["rotation_angle"] = float(np.linalg.norm(pin.log3(rot[0].T @ rot[-1])))
        result["dr_max"] = max_geodesic_distance(rot)
        if result["rotation_angle"] >= MIN_ANGLE:
            result["rotation_time_profile_error"] = time_profile_error(t, progress_along_geodesic(rot))
    return result
