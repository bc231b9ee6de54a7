"""Movement segmentation by a speed threshold on the (filtered) marker speed.

Rule, for speed ``v`` sampled at times ``t``:

1. Candidate movements are the local maxima of ``v`` of at least ``min_peak_speed`` (m/s), taken from the
   fastest down; a peak inside a movement already found belongs to it. The first and last samples count as
   maxima when the speed falls away from them (a recording cut during a movement).
2. Around a peak of speed ``v_p`` the threshold is ``fraction · v_p`` (5 % by default), or the absolute
   ``threshold`` (m/s) when one is given. The movement runs from the last sample below the threshold before
   the peak (onset) to the first sample below it after the peak (offset), both included: its end points are
   at rest by this threshold.
3. A movement is rejected, with the reason recorded, when the speed is still above the threshold at the
   start or end of the recording (``start_in_motion``, ``end_in_motion``), when a missing sample interrupts
   it (``gap``), when it runs into a faster movement without the speed falling below its threshold between
   them (``not_separated``), or when it lasts less than ``min_duration`` (``too_short``).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from ..exceptions import InvalidParameterError
from ..values import real_array, real_number


class Segment(NamedTuple):
    """One movement: samples ``start..stop`` (both included) around the speed peak at ``peak``.

    ``code`` is ``None`` for an accepted movement, else one of ``start_in_motion``, ``end_in_motion``,
    ``gap``, ``not_separated``, ``too_short`` (or a code added by the caller), with ``reason`` in words.
    """

    start: int
    stop: int
    peak: int
    peak_speed: float
    threshold: float
    code: str | None = None
    reason: str | None = None

    @property
    def accepted(self) -> bool:
        return self.code is None

    def rejected(self, code: str, reason: str, override: bool = False) -> Segment:
        """This segment, marked rejected; the first reason given is kept unless ``override``."""
        return self if self.code is not None and not override else self._replace(code=code, reason=reason)


def segment_movements(
    times: ArrayLike,
    speed: ArrayLike,
    *,
    fraction: float = 0.05,
    threshold: float | None = None,
    min_peak_speed: float = 0.1,
    min_duration: float = 0.1,
) -> list[Segment]:
    """Movements of a speed signal (see the module docstring for the rule), in time order.

    Args:
        times: (T,) strictly increasing times (s).
        speed: (T,) speed (m/s), NaN where unknown.
        fraction: onset/offset threshold as a fraction of each movement's peak speed, in (0, 1).
        threshold: absolute onset/offset threshold (m/s); replaces ``fraction`` when given.
        min_peak_speed: slowest peak that makes a movement (m/s).
        min_duration: shortest accepted movement (s).
    """
    from scipy.signal import find_peaks

    t = real_array(times, "times (s)")
    v = real_array(speed, "speed (m/s)")
    if t.ndim != 1 or v.shape != t.shape:
        raise InvalidParameterError(f"times and speed must be 1-D of equal length, got {t.shape}, {v.shape}")
    if np.any(np.diff(t) <= 0.0) or not np.all(np.isfinite(t)):
        raise InvalidParameterError("times must be finite and strictly increasing")
    fraction = real_number(fraction, "fraction", low=0.0, high=1.0)
    if not 0.0 < fraction < 1.0:
        raise InvalidParameterError(f"fraction must lie in (0, 1), got {fraction!r}")
    if threshold is not None and not real_number(threshold, "threshold (m/s)") > 0.0:
        raise InvalidParameterError(f"threshold must be > 0 m/s, got {threshold!r}")
    min_peak_speed = real_number(min_peak_speed, "min_peak_speed (m/s)")
    min_duration = real_number(min_duration, "min_duration (s)", low=0.0)
    if not min_peak_speed > 0.0:
        raise InvalidParameterError(f"min_peak_speed must be > 0 m/s, got {min_peak_speed!r}")
    known = np.isfinite(v)
    # pad with -inf so that a recording cut while the speed still rises has its last sample as a peak
    padded = np.concatenate(([-np.inf], np.where(known, v, -np.inf), [-np.inf]))
    peaks = find_peaks(padded, height=float(min_peak_speed))[0] - 1
    owner = np.full(t.size, -1)  # index into `found` of the movement that holds each sample
    found: list[Segment] = []
    for peak in sorted(peaks, key=lambda k: -v[k]):
        if owner[peak] >= 0:
            continue
        level = float(threshold) if threshold is not None else float(fraction) * float(v[peak])
        start, start_issue = _walk(v, known, owner, peak, -1, level)
        stop, stop_issue = _walk(v, known, owner, peak, +1, level)
        segment = Segment(int(start), int(stop), int(peak), float(v[peak]), level)
        for issue in (start_issue, stop_issue):
            if issue is not None:
                segment = segment.rejected(*issue)
        if t[stop] - t[start] < float(min_duration):
            segment = segment.rejected(
                "too_short", f"too short: {t[stop] - t[start]:.3f} s < {float(min_duration):.3f} s"
            )
        owner[start : stop + 1] = np.where(owner[start : stop + 1] < 0, len(found), owner[start : stop + 1])
        found.append(segment)
    return sorted(found, key=lambda s: s.start)


def _walk(
    v: np.ndarray, known: np.ndarray, owner: np.ndarray, peak: int, step: int, level: float
) -> tuple[int, tuple[str, str] | None]:
    """From ``peak`` towards ``step``, the first sample below ``level``, or where and why the walk stopped."""
    k = peak
    while True:
        nxt = k + step
        speeds = f"{v[k]:.3f} m/s there, threshold {level:.3f} m/s"
        if nxt < 0:
            return k, ("start_in_motion", f"in motion when the recording starts ({speeds})")
        if nxt >= v.size:
            return k, ("end_in_motion", f"still in motion when the recording ends ({speeds})")
        if not known[nxt]:
            side = "onset" if step < 0 else "offset"
            return k, ("gap", f"marker missing before the {side} ({speeds})")
        if v[nxt] < level:
            return nxt, None
        if owner[nxt] >= 0:
            return k, ("not_separated", "speed does not fall below the threshold before a faster movement")
        k = nxt
