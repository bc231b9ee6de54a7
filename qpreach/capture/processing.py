"""Signal conditioning of marker trajectories: gap filling, uniform resampling, zero-lag low-pass filtering.

The usual order for a recording: :func:`fill_gaps` on the recorded times (short occlusions only), then
:func:`resample_uniform` (the filter assumes a constant rate; cameras drop frames), then :func:`lowpass`.
A sample is missing when any of its coordinates is NaN; NaN stays NaN through every step.
"""

from __future__ import annotations

import numbers
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from ..exceptions import InvalidParameterError, UnknownNameError
from ..values import real_array, real_number

GAP_METHODS = ("linear", "cubic", "pchip")
#: narrowest low-pass cutoff, as a fraction of the sampling rate: below about 1e-9 the Butterworth design's
#: initial conditions are singular (scipy's LinAlgError); a cutoff a millionth of the rate is a unit error
MIN_CUTOFF_RATIO = 1e-6
#: highest Butterworth order per pass (order 1000 overflows in the design)
MAX_ORDER = 10
#: most samples a signal is conditioned at (resampling, filtering, speed): about 140 bytes each at the peak of
#: an analysis (measured: 491 MB for 3.58 million samples)
MAX_SAMPLES = 5_000_000
BYTES_PER_SAMPLE = 140


class Gap(NamedTuple):
    """A run of missing samples ``[start, stop)`` whose first sample is at ``start_time`` (s).

    ``duration`` (s) is the time between the valid samples that bracket the run, or, at an end of the
    recording (``edge``), the time the run covers. Edge gaps are never filled (nothing to interpolate from).
    """

    start: int
    stop: int
    start_time: float
    duration: float
    edge: bool


class GapFill(NamedTuple):
    """Result of :func:`fill_gaps`: the values and the gaps filled and left missing."""

    values: np.ndarray
    filled: list[Gap]
    unfilled: list[Gap]


def _signal(values: ArrayLike, count: int | None = None) -> np.ndarray:
    arr = real_array(values, "values")
    if arr.ndim not in (1, 2) or arr.shape[0] == 0:
        raise InvalidParameterError(f"values must have shape (T,) or (T, k), got {arr.shape}")
    if count is not None and arr.shape[0] != count:
        raise InvalidParameterError(f"values have {arr.shape[0]} samples for {count} times")
    return arr


def _increasing_times(times: ArrayLike) -> np.ndarray:
    t = real_array(times, "times (s)")
    if t.ndim != 1 or t.size == 0 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0.0):
        raise InvalidParameterError("times must be a finite, strictly increasing 1-D array of seconds")
    return t


def missing_runs(times: ArrayLike, values: ArrayLike) -> list[Gap]:
    """Every run of missing samples (a sample is missing when any coordinate is NaN)."""
    t = _increasing_times(times)
    arr = _signal(values, t.size)
    missing = ~np.all(np.isfinite(arr.reshape(t.size, -1)), axis=1)
    edges = np.diff(np.concatenate(([0], missing.astype(np.int8), [0])))
    gaps = []
    for start, stop in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True):
        edge = start == 0 or stop == t.size
        if edge:
            duration = float(t[stop - 1] - t[start])
        else:
            duration = float(t[stop] - t[start - 1])
        gaps.append(Gap(int(start), int(stop), float(t[start]), duration, bool(edge)))
    return gaps


def fill_gaps(times: ArrayLike, values: ArrayLike, max_gap: float, method: str = "cubic") -> GapFill:
    """Interpolate the runs of missing samples lasting at most ``max_gap`` seconds.

    Args:
        times: (T,) strictly increasing times (s).
        values: (T,) or (T, k) samples, NaN where missing.
        max_gap: longest gap filled (s), measured between the valid samples around it.
        method: ``"cubic"`` (a not-a-knot cubic spline through every valid sample), ``"pchip"`` (shape
            preserving, no overshoot) or ``"linear"``.

    Returns:
        :class:`GapFill`; longer gaps and gaps at either end stay NaN and are listed in ``unfilled``.
    """
    from scipy.interpolate import CubicSpline, PchipInterpolator

    if method not in GAP_METHODS:
        raise UnknownNameError("gap-filling method", method, GAP_METHODS)
    limit = real_number(max_gap, "max_gap (s)", low=0.0)
    t = _increasing_times(times)
    arr = _signal(values, t.size).copy()
    gaps = missing_runs(t, arr)
    filled = [g for g in gaps if not g.edge and g.duration <= limit]
    unfilled = [g for g in gaps if g not in filled]
    if not filled:
        return GapFill(arr, [], unfilled)
    flat = arr.reshape(t.size, -1)
    valid = np.all(np.isfinite(flat), axis=1)
    rows = np.concatenate([np.arange(g.start, g.stop) for g in filled])
    if method == "linear" or valid.sum() < 4:
        for j in range(flat.shape[1]):
            flat[rows, j] = np.interp(t[rows], t[valid], flat[valid, j])
    else:
        kind = CubicSpline if method == "cubic" else PchipInterpolator
        flat[rows] = kind(t[valid], flat[valid], axis=0)(t[rows])
    return GapFill(flat.reshape(arr.shape), filled, unfilled)


def sampling_rate(times: ArrayLike) -> float:
    """Nominal rate (Hz): one over the median time step."""
    t = _increasing_times(times)
    if t.size < 2:
        raise InvalidParameterError("a sampling rate needs at least 2 samples")
    return 1.0 / float(np.median(np.diff(t)))


def is_uniform(times: ArrayLike, tolerance: float = 1e-3) -> bool:
    """Whether every time step is within ``tolerance`` (relative) of the median step."""
    t = _increasing_times(times)
    if t.size < 3:
        return True
    steps = np.diff(t)
    median = float(np.median(steps))
    return bool(np.all(np.abs(steps - median) <= tolerance * median))


def resample_uniform(
    times: ArrayLike, values: ArrayLike, rate: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Linear interpolation of ``values`` on the uniform grid ``t₀ + k / rate`` covering ``times``.

    ``rate`` defaults to :func:`sampling_rate`. A grid point between (or on) samples of which one is missing
    is missing.
    """
    t = _increasing_times(times)
    arr = _signal(values, t.size)
    hz = sampling_rate(t) if rate is None else real_number(rate, "rate (Hz)")
    if not np.isfinite(hz) or hz <= 0.0:
        raise InvalidParameterError(f"rate must be finite and > 0 Hz, got {rate!r}")
    samples = (t[-1] - t[0]) * hz + 1.0
    if samples > MAX_SAMPLES:
        raise InvalidParameterError(
            f"resampling {t[-1] - t[0]:.6g} s at {hz:g} Hz would give {samples:.3g} samples, more than the "
            f"{MAX_SAMPLES:,} (about {MAX_SAMPLES * BYTES_PER_SAMPLE / 2**30:.1f} GiB) qpreach conditions at once; "
            "lower the rate"
        )
    grid = t[0] + np.arange(int(np.floor((t[-1] - t[0]) * hz * (1 + 1e-12))) + 1) / hz
    flat = arr.reshape(t.size, -1)
    out = np.column_stack([np.interp(grid, t, flat[:, j]) for j in range(flat.shape[1])])
    # np.interp mixes a NaN neighbour in, except exactly on a sample: mark both neighbours' intervals.
    missing = ~np.all(np.isfinite(flat), axis=1)
    if missing.any():
        right = np.clip(np.searchsorted(t, grid, side="left"), 0, t.size - 1)
        left = np.clip(np.searchsorted(t, grid, side="right") - 1, 0, t.size - 1)
        out[missing[left] | missing[right]] = np.nan
    return grid, out.reshape((grid.size, *arr.shape[1:]))


def lowpass(values: ArrayLike, rate: float, cutoff: float, order: int = 2) -> np.ndarray:
    """Zero-lag Butterworth low-pass: ``scipy.signal.butter`` (second-order sections) run forward and back.

    Args:
        values: (T,) or (T, k) uniformly sampled; each run of finite samples between NaN gaps is filtered on
            its own (runs of fewer than 2 samples are returned as they are).
        rate: sampling rate (Hz).
        cutoff: design cutoff of each pass (Hz), below the Nyquist rate ``rate / 2``. Forward-backward
            filtering squares the magnitude response: no phase lag, gain ``|H(f)|²`` (−6 dB at the cutoff),
            effective order ``2 · order``.
        order: order of the Butterworth design.
    """
    from scipy.signal import butter, sosfiltfilt

    hz, fc = real_number(rate, "rate (Hz)"), real_number(cutoff, "cutoff (Hz)")
    if not np.isfinite(hz) or hz <= 0.0:
        raise InvalidParameterError(f"rate must be finite and > 0 Hz, got {rate!r}")
    if not (0.0 < fc < hz / 2.0):
        raise InvalidParameterError(
            f"cutoff must lie in (0, {hz / 2:g}) Hz (the Nyquist rate), got {cutoff!r}"
        )
    if fc < MIN_CUTOFF_RATIO * hz:
        raise InvalidParameterError(
            f"cutoff {fc:g} Hz is below {MIN_CUTOFF_RATIO:g} of the sampling rate {hz:g} Hz: the filter "
            "cannot be computed that narrow (samples too close in time? check the time unit)"
        )
    if not (isinstance(order, numbers.Integral) and not isinstance(order, bool) and 1 <= order <= MAX_ORDER):
        raise InvalidParameterError(
            f"filter order must be from 1 to {MAX_ORDER} (higher Butterworth orders lose precision), got {order!r}"
        )
    sos = butter(int(order), fc, btype="low", fs=hz, output="sos")
    arr = _signal(values)
    flat = arr.reshape(arr.shape[0], -1).copy()
    valid = np.all(np.isfinite(flat), axis=1)
    edges = np.diff(np.concatenate(([0], valid.astype(np.int8), [0])))
    pad = 3 * (2 * len(sos) + 1)  # scipy's default pad length for these sections
    for start, stop in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True):
        if stop - start >= 2:
            flat[start:stop] = sosfiltfilt(sos, flat[start:stop], axis=0, padlen=min(pad, stop - start - 1))
    return flat.reshape(arr.shape)
