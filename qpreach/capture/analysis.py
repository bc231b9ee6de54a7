"""From a capture to measured movements: condition, segment and measure one marker, trial by trial.

For every trial: fill short gaps (:func:`~qpreach.capture.processing.fill_gaps`) on the recorded times,
resample to a uniform rate, low-pass (zero-lag Butterworth), differentiate to the speed, segment
(:func:`~qpreach.capture.segmentation.segment_movements`) and measure each accepted movement with
:func:`qpreach.metrics.movement_metrics` on the filtered positions.

*The reach* of a trial is its first outgoing movement: the first movement (in time) that ends farther from
where the marker was at the trial's first valid sample than it started, ignoring the movements rejected as
too short, too small or not separated (speed bumps, not movements). If that movement is rejected (the
recording started during it, an occlusion interrupts it, ...), the trial has no measured reach and says why.
"""

from __future__ import annotations

import numbers
from typing import Any, NamedTuple

import numpy as np

from ..exceptions import (
    CaptureError,
    InvalidParameterError,
    QPReachError,
    UnknownNameError,
    format_choices,
)
from ..metrics import movement_metrics
from .capture import Capture, TrialLabel
from .processing import (
    BYTES_PER_SAMPLE,
    GAP_METHODS,
    MAX_ORDER,
    MAX_SAMPLES,
    MIN_CUTOFF_RATIO,
    Gap,
    fill_gaps,
    is_uniform,
    lowpass,
    resample_uniform,
    sampling_rate,
)
from .segmentation import Segment, segment_movements

SELECTIONS = ("all", "reach")
#: rejection codes that mark a speed bump rather than a movement (never taken as the reach)
NOT_MOVEMENTS = frozenset({"too_short", "too_small", "not_separated"})
#: quantities summarised by median and interquartile range
SUMMARISED = (
    "linearity_index",
    "duration",
    "speed_peak_ratio",
    "hand_path_ratio",
    "time_profile_error",
    "dimensionless_jerk",
    "sparc",
    "max_speed_change",
)


class AnalysisSettings(NamedTuple):
    """Conditioning and segmentation parameters (SI units).

    Attributes:
        marker: marker to analyse (``None``: the capture's only marker).
        max_gap: longest occlusion filled (s).
        gap_method: ``"cubic"``, ``"pchip"`` or ``"linear"``.
        rate: resampling rate (Hz); ``None``: one over the median time step of each trial. A trial is
            conditioned at most at :data:`~qpreach.capture.processing.MAX_SAMPLES` samples (checked for every trial before any work).
        cutoff: Butterworth design cutoff (Hz).
        order: Butterworth order (each pass).
        fraction: onset/offset threshold as a fraction of the movement's peak speed.
        threshold: absolute onset/offset threshold (m/s), replaces ``fraction`` when set.
        min_peak_speed: slowest peak that makes a movement (m/s).
        min_duration: shortest movement (s).
        min_distance: shortest chord of a movement (m).
        select: ``"all"`` movements, or the ``"reach"`` of each trial, for the summary.
    """

    marker: str | None = None
    max_gap: float = 0.1
    gap_method: str = "cubic"
    rate: float | None = None
    cutoff: float = 8.0
    order: int = 2
    fraction: float = 0.05
    threshold: float | None = None
    min_peak_speed: float = 0.1
    min_duration: float = 0.1
    min_distance: float = 0.02
    select: str = "all"


class Movement(NamedTuple):
    """One segmented movement of a trial.

    ``metrics`` is the dict of :func:`qpreach.metrics.movement_metrics` (``None`` when rejected); ``start`` and
    ``stop`` index the trial's conditioned samples; times are as recorded (s).
    """

    trial: TrialLabel | None
    number: int
    segment: Segment
    start_time: float
    end_time: float
    metrics: dict[str, Any] | None
    is_reach: bool = False

    @property
    def accepted(self) -> bool:
        return self.segment.accepted

    @property
    def code(self) -> str | None:
        return self.segment.code

    @property
    def reason(self) -> str | None:
        return self.segment.reason


class TrialAnalysis(NamedTuple):
    """Conditioned signals and movements of one trial.

    ``reach`` is the trial's reach (accepted or not) or ``None``; ``reach_code``/``reach_reason`` say why no
    reach was measured (``None`` when one was).
    """

    trial: TrialLabel | None
    times: np.ndarray
    positions: np.ndarray
    speed: np.ndarray
    movements: list[Movement]
    reach: Movement | None
    reach_code: str | None
    reach_reason: str | None
    filled: list[Gap]
    unfilled: list[Gap]


class CaptureAnalysis(NamedTuple):
    """Every trial's analysis, the settings used and the capture's source description."""

    trials: list[TrialAnalysis]
    settings: AnalysisSettings
    source: dict[str, Any]

    def selected(self) -> list[Movement]:
        """The movements the summary is about: every movement, or each trial's reach."""
        if self.settings.select == "reach":
            return [trial.reach for trial in self.trials if trial.reach is not None]
        return [m for trial in self.trials for m in trial.movements]

    def summary(self) -> dict[str, Any]:
        """Counts, rejection reasons, and median / interquartile range of the accepted selected movements."""
        chosen = self.selected()
        accepted = [m for m in chosen if m.accepted]
        rejected: dict[str, int] = {}
        if self.settings.select == "reach":
            for trial in self.trials:
                if trial.reach_code is not None:
                    rejected[trial.reach_code] = rejected.get(trial.reach_code, 0) + 1
            considered = len(self.trials)
        else:
            for m in chosen:
                if m.code is not None:
                    rejected[m.code] = rejected.get(m.code, 0) + 1
            considered = len(chosen)
        result: dict[str, Any] = {
            "select": self.settings.select,
            "trials": len(self.trials),
            "considered": considered,
            "accepted": len(accepted),
            "rejected": dict(sorted(rejected.items())),
        }
        for key in SUMMARISED:  # a metric a movement cannot have (too few samples) is left out
            values = np.array([m.metrics[key] for m in accepted if m.metrics[key] is not None], dtype=float)
            result[key] = _distribution(values)
        return result

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description: source, settings, per-trial movements, summary."""
        trials = []
        for trial in self.trials:
            trials.append(
                {
                    "trial": trial.trial,
                    "reach": None if trial.reach is None else trial.reach.number,
                    "reach_rejected": trial.reach_code,
                    "reach_reason": trial.reach_reason,
                    "gaps_filled": len(trial.filled),
                    "gaps_unfilled": [
                        {"start_time": g.start_time, "duration": g.duration, "edge": g.edge}
                        for g in trial.unfilled
                    ],
                    "movements": [_movement_dict(m) for m in trial.movements],
                }
            )
        return {
            "source": self.source,
            "settings": self.settings._asdict(),
            "trials": trials,
            "summary": self.summary(),
        }


def _movement_dict(m: Movement) -> dict[str, Any]:
    return {
        "number": m.number,
        "reach": m.is_reach,
        "start_time": m.start_time,
        "end_time": m.end_time,
        "peak_speed": m.segment.peak_speed,
        "threshold": m.segment.threshold,
        "status": "accepted" if m.accepted else "rejected",
        "code": m.code,
        "reason": m.reason,
        "metrics": m.metrics,
    }


def _distribution(values: np.ndarray) -> dict[str, float | None]:
    if values.size == 0:
        return {"median": None, "q1": None, "q3": None, "iqr": None, "min": None, "max": None}
    q1, median, q3 = np.percentile(values, [25, 50, 75])
    return {
        "median": float(median),
        "q1": float(q1),
        "q3": float(q3),
        "iqr": float(q3 - q1),
        "min": float(values.min()),
        "max": float(values.max()),
    }


def check_settings(settings: AnalysisSettings) -> AnalysisSettings:
    """``settings`` if every value is in range, else :class:`InvalidParameterError` / :class:`UnknownNameError`."""
    if settings.select not in SELECTIONS:
        raise UnknownNameError("selection", settings.select, SELECTIONS)
    if settings.gap_method not in GAP_METHODS:
        raise UnknownNameError("gap-filling method", settings.gap_method, GAP_METHODS)
    if settings.marker is not None and not isinstance(settings.marker, str):
        raise InvalidParameterError(f"marker must be a marker name, got {settings.marker!r}")
    positive = {"cutoff": settings.cutoff, "min_peak_speed": settings.min_peak_speed}
    optional = {"rate": settings.rate, "threshold": settings.threshold}
    positive.update({name: value for name, value in optional.items() if value is not None})
    nonnegative = {
        "max_gap": settings.max_gap,
        "min_duration": settings.min_duration,
        "min_distance": settings.min_distance,
    }
    for name, value in positive.items():
        if not (_real(value) and np.isfinite(value) and value > 0.0):
            what = "rate (the resampling rate, Hz)" if name == "rate" else name
            raise InvalidParameterError(f"{what} must be a finite number > 0, got {value!r}")
    for name, value in nonnegative.items():
        if not (_real(value) and np.isfinite(value) and value >= 0.0):
            raise InvalidParameterError(f"{name} must be a finite number ≥ 0, got {value!r}")
    if not (_real(settings.fraction) and 0.0 < settings.fraction < 1.0):
        raise InvalidParameterError(f"fraction must be a number in (0, 1), got {settings.fraction!r}")
    if not (isinstance(settings.order, numbers.Integral) and 1 <= settings.order <= MAX_ORDER):
        raise InvalidParameterError(
            f"order must be a whole number from 1 to {MAX_ORDER}, got {settings.order!r}"
        )
    return settings


def _real(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def analyze_capture(
    capture: Capture, settings: AnalysisSettings | None = None, **overrides: Any
) -> CaptureAnalysis:
    """Condition, segment and measure one marker of ``capture``, trial by trial (see the module docstring).

    Args:
        capture: the recording.
        settings: :class:`AnalysisSettings` (defaults when ``None``).
        **overrides: fields of :class:`AnalysisSettings` to change.

    Raises:
        UnknownNameError: unknown marker (the message lists the capture's markers), selection or method.
        InvalidParameterError: a setting out of range, or no marker chosen in a capture of several.
        CaptureError: the marker has no valid sample in the whole capture.
    """
    base = AnalysisSettings() if settings is None else settings
    unknown = sorted(set(overrides) - set(AnalysisSettings._fields))
    if unknown:
        raise UnknownNameError("analysis setting", unknown[0], AnalysisSettings._fields)
    config = check_settings(base._replace(**overrides))
    marker = config.marker
    if marker is None:
        if len(capture.markers) != 1:
            raise InvalidParameterError(
                f"the capture has {len(capture.markers)} markers, choose the one to analyse: "
                f"{format_choices(capture.markers)}"
            )
        marker = capture.marker_names[0]
    points = capture.marker(marker)
    if not np.any(np.all(np.isfinite(points), axis=1)):
        raise CaptureError(
            f"marker {marker!r} has no valid sample in {capture.source.get('path', 'the capture')}"
        )
    config = config._replace(marker=marker)
    parts = capture.split()
    rates = [_conditioning_rate(label, part.times, config) for label, part in parts]  # all, before any work
    trials = [
        _analyze_trial(label, part, marker, config, rate)
        for (label, part), rate in zip(parts, rates, strict=True)
    ]
    return CaptureAnalysis(trials, config, dict(capture.source))


def _conditioning_rate(label: TrialLabel | None, times: np.ndarray, config: AnalysisSettings) -> float:
    """The uniform rate (Hz) a trial is conditioned at, checked to give at most :data:`MAX_SAMPLES` samples
    and to be one the low-pass filter can work at."""
    where = "" if label is None else f" of trial {label!r}"
    if times.size < 2:
        return 0.0  # too short to condition; _analyze_trial reports it
    rate = sampling_rate(times) if config.rate is None else float(config.rate)
    span = float(times[-1] - times[0])
    samples = span * rate + 1.0
    if samples > MAX_SAMPLES:
        what = (
            f"the resampling rate {rate:g} Hz" if config.rate is not None else f"its median rate {rate:g} Hz"
        )
        raise InvalidParameterError(
            f"{what} would give {samples:.3g} samples for the {span:.6g} s{where}, more than the "
            f"{MAX_SAMPLES:,} (about {MAX_SAMPLES * BYTES_PER_SAMPLE / 2**30:.1f} GiB) qpreach conditions at "
            "once; lower the rate"
        )
    if config.cutoff < MIN_CUTOFF_RATIO * rate:
        raise InvalidParameterError(
            f"cutoff {config.cutoff:g} Hz is less than {MIN_CUTOFF_RATIO:g} of the sampling rate {rate:g} "
            f"Hz{where} (samples {1.0 / rate:.3g} s apart): check the time unit, or resample"
        )
    return rate


def _analyze_trial(
    label: TrialLabel | None, capture: Capture, marker: str, config: AnalysisSettings, rate: float
) -> TrialAnalysis:
    t_raw, p_raw = capture.times, capture.marker(marker)
    empty = np.empty(0)
    valid = int(np.all(np.isfinite(p_raw), axis=1).sum())
    if valid < 4:
        code, reason = "no_data", f"marker {marker!r} has {valid} valid samples in this trial (fewer than 4)"
        return TrialAnalysis(label, empty, np.empty((0, 3)), empty, [], None, code, reason, [], [])
    gaps = fill_gaps(t_raw, p_raw, config.max_gap, config.gap_method)
    if config.rate is None and is_uniform(t_raw):
        t, p = t_raw, gaps.values
    else:
        t, p = resample_uniform(t_raw, gaps.values, rate)
    if config.cutoff >= rate / 2.0:
        where = "" if label is None else f" of trial {label!r}"
        raise InvalidParameterError(
            f"cutoff {config.cutoff:g} Hz is not below the Nyquist rate {rate / 2:g} Hz{where}: "
            "check the time unit, or lower the cutoff"
        )
    p = lowpass(p, rate, config.cutoff, config.order)
    speed = np.linalg.norm(np.gradient(p, t, axis=0), axis=1)
    segments = segment_movements(
        t,
        speed,
        fraction=config.fraction,
        threshold=config.threshold,
        min_peak_speed=config.min_peak_speed,
        min_duration=config.min_duration,
    )
    movements = []
    for number, segment in enumerate(segments, start=1):
        a, b = segment.start, segment.stop
        chord = float(np.linalg.norm(p[b] - p[a]))
        if chord < config.min_distance:  # a speed bump, whatever else is wrong with it
            segment = segment.rejected(
                "too_small",
                f"too small: chord {chord * 1000:.1f} mm < {config.min_distance * 1000:.1f} mm",
                override=True,
            )
        if segment.code == "gap":
            segment = segment.rejected("gap", _gap_reason(segment, t, gaps.unfilled, config), override=True)
        metrics = None
        if segment.accepted:
            try:
                metrics = movement_metrics(t[a : b + 1], p[a : b + 1])
            except QPReachError as exc:
                segment = segment.rejected("metric_error", f"cannot be measured: {exc}")
        movements.append(Movement(label, number, segment, float(t[a]), float(t[b]), metrics))

    reach, code, reason = _find_reach(movements, p, config)
    if reach is not None:
        movements[reach.number - 1] = reach = reach._replace(is_reach=True)
    return TrialAnalysis(label, t, p, speed, movements, reach, code, reason, gaps.filled, gaps.unfilled)


def _gap_reason(segment: Segment, t: np.ndarray, unfilled: list[Gap], config: AnalysisSettings) -> str:
    """Name the occlusion that cut ``segment``: the unfilled gap just past the onset or offset it stopped at."""
    side = "onset" if "onset" in (segment.reason or "") else "offset"
    if side == "offset":
        candidates = [g for g in unfilled if g.start_time >= t[segment.stop] - 1e-9]
        gap = min(candidates, key=lambda g: g.start_time) if candidates else None
    else:
        candidates = [g for g in unfilled if g.start_time <= t[segment.start]]
        gap = max(candidates, key=lambda g: g.start_time) if candidates else None
    if gap is None:
        return segment.reason or "marker missing during the movement"
    return (
        f"marker occluded for {gap.duration:.3f} s from {gap.start_time:.3f} s, before the {side} "
        f"(gaps over {config.max_gap:g} s are not filled)"
    )


def _find_reach(
    movements: list[Movement], p: np.ndarray, config: AnalysisSettings
) -> tuple[Movement | None, str | None, str | None]:
    origin = p[np.flatnonzero(np.all(np.isfinite(p), axis=1))[0]]
    for m in movements:
        if m.code in NOT_MOVEMENTS:
            continue
        a, b = m.segment.start, m.segment.stop
        if np.linalg.norm(p[b] - origin) > np.linalg.norm(p[a] - origin):
            if m.accepted:
                return m, None, None
            return m, m.code, m.reason
    return (
        None,
        "no_movement",
        f"no outgoing movement with a peak speed ≥ {config.min_peak_speed:g} m/s, lasting ≥ "
        f"{config.min_duration:g} s over ≥ {config.min_distance * 1000:g} mm",
    )
