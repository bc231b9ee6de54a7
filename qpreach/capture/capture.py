"""The :class:`Capture` container (marker trajectories in SI units) and the unit tables of the importers."""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..exceptions import CaptureError, InvalidParameterError, UnknownNameError
from ..paths import input_file

#: metres per unit of length
LENGTH_UNITS: dict[str, float] = {"m": 1.0, "cm": 1e-2, "mm": 1e-3}
#: seconds per unit of time
TIME_UNITS: dict[str, float] = {"s": 1.0, "ms": 1e-3}

TrialLabel = int | str
#: largest marker coordinate accepted (m): beyond it a value is a corrupt sample or a unit error, and it would
#: overflow the speed computation
MAX_COORDINATE = 1e6


def length_factor(unit: str) -> float:
    """Metres per ``unit`` (``"m"``, ``"cm"``, ``"mm"``); :class:`UnknownNameError` lists the units."""
    key = unit.strip().lower() if isinstance(unit, str) else unit
    if key not in LENGTH_UNITS:
        raise UnknownNameError("length unit", unit, LENGTH_UNITS)
    return LENGTH_UNITS[key]


def time_factor(unit: str) -> float:
    """Seconds per ``unit`` (``"s"``, ``"ms"``); :class:`UnknownNameError` lists the units."""
    key = unit.strip().lower() if isinstance(unit, str) else unit
    if key not in TIME_UNITS:
        raise UnknownNameError("time unit", unit, TIME_UNITS)
    return TIME_UNITS[key]


def check_time_order(
    times: np.ndarray,
    trials: np.ndarray | None,
    row_name: Callable[[int], str] = lambda i: f"frame {i}",
    what: str = "time",
) -> None:
    """Raise :class:`CaptureError` unless ``times`` are finite and strictly increase within every trial."""
    bad = np.flatnonzero(~np.isfinite(times))
    if bad.size:
        raise CaptureError(f"{what} is missing or not finite at {row_name(int(bad[0]))}")
    groups = [(None, np.arange(times.size))] if trials is None else _groups(trials)
    for label, rows in groups:
        steps = np.diff(times[rows])
        wrong = np.flatnonzero(steps <= 0.0)
        if wrong.size:
            i, j = int(rows[wrong[0]]), int(rows[wrong[0] + 1])
            where = "" if label is None else f" in trial {label!r}"
            raise CaptureError(
                f"{what} does not increase{where}: {times[i]:.9g} s at {row_name(i)}, then {times[j]:.9g} s "
                f"at {row_name(j)} ({wrong.size} such steps); give a monotonic time column"
            )


def read_lines(path: str | os.PathLike[str], encoding: str = "utf-8", what: str = "file") -> list[str]:
    """The lines of a text file, or :class:`CaptureError` naming it (see :func:`qpreach.paths.input_file`;
    unreadable, not text in ``encoding``)."""
    path = input_file(path, what, CaptureError)
    try:
        return path.read_text(encoding=encoding).splitlines()
    except UnicodeDecodeError as exc:
        raise CaptureError(
            f"{what} {path} is not {encoding} text: byte {exc.object[exc.start : exc.start + 1]!r} at offset "
            f"{exc.start}"
        ) from None
    except OSError as exc:
        raise CaptureError(f"cannot read {what} {path}: {exc.strerror or exc}") from None


def output_times(times: ArrayLike) -> np.ndarray:
    """Sample times (s) of a file to write: a non-empty, finite, strictly increasing 1-D array, else
    :class:`InvalidParameterError` (a caller's argument, not a capture, is at fault)."""
    t = np.asarray(times, dtype=float)
    if t.ndim != 1 or t.size == 0:
        raise InvalidParameterError(f"times must be a non-empty 1-D array, got shape {t.shape}")
    try:
        check_time_order(t, None)
    except CaptureError as exc:
        raise InvalidParameterError(str(exc)) from None
    return t


def _groups(trials: np.ndarray) -> list[tuple[TrialLabel, np.ndarray]]:
    """``(label, row indices)`` of every trial, in order of first appearance."""
    labels, first, inverse = np.unique(trials, return_index=True, return_inverse=True)
    order = np.argsort(first)
    return [(_plain(labels[k]), np.flatnonzero(inverse == k)) for k in order]


def _plain(label: Any) -> TrialLabel:
    return label.item() if isinstance(label, np.generic) else label


@dataclass(frozen=True)
class Capture:
    """Marker trajectories of one recording, in SI units.

    Attributes:
        times: (T,) sample times in seconds, strictly increasing within each trial.
        markers: marker name -> (T, 3) positions in metres; a row of NaN where the marker was not seen.
        trials: (T,) trial (group) label of every sample, ``None`` for a single-trial recording. Labels are
            ``int`` when the file's labels are all integers, ``str`` otherwise.
        source: where the data came from (``path``, ``format``, units and columns of the file, ...).
    """

    times: np.ndarray
    markers: dict[str, np.ndarray]
    trials: np.ndarray | None = None
    source: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        try:
            self._check()
        except CaptureError as exc:
            path = self.source.get("path") if isinstance(self.source, dict) else None
            if path is None or str(exc).startswith(str(path)):
                raise
            raise CaptureError(f"{path}: {exc}") from None

    def _check(self) -> None:
        times = np.asarray(self.times, dtype=float)
        if times.ndim != 1 or times.size == 0:
            raise CaptureError(f"capture times must be a non-empty 1-D array, got shape {times.shape}")
        markers = {}
        for name, values in self.markers.items():
            arr = np.asarray(values, dtype=float)
            if arr.shape != (times.size, 3):
                raise CaptureError(f"marker {name!r} has shape {arr.shape}; expected ({times.size}, 3)")
            far = np.flatnonzero(np.any(np.abs(np.nan_to_num(arr, nan=0.0)) > MAX_COORDINATE, axis=1))
            if far.size:
                k = int(far[0])
                raise CaptureError(
                    f"marker {name!r} is at {arr[k].tolist()} m at frame {k} (t = {times[k]:.6g} s): a "
                    f"coordinate beyond {MAX_COORDINATE:g} m is not a position ({far.size} such frames); "
                    "check the file and its length unit"
                )
            markers[str(name)] = arr
        if not markers:
            raise CaptureError("a capture needs at least one marker")
        trials = None
        if self.trials is not None:
            trials = np.asarray(self.trials)
            if trials.shape != times.shape:
                raise CaptureError(f"trial labels have shape {trials.shape}; expected {times.shape}")
        check_time_order(times, trials)
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "markers", markers)
        object.__setattr__(self, "trials", trials)

    @property
    def n_frames(self) -> int:
        return int(self.times.size)

    @property
    def marker_names(self) -> list[str]:
        return list(self.markers)

    def marker(self, name: str) -> np.ndarray:
        """(T, 3) positions of marker ``name`` (m); :class:`UnknownNameError` lists the markers."""
        if name not in self.markers:
            raise UnknownNameError("marker", name, self.markers)
        return self.markers[name]

    @property
    def trial_labels(self) -> list[TrialLabel | None]:
        """Trial labels in order of first appearance (``[None]`` for a single-trial capture)."""
        if self.trials is None:
            return [None]
        return [label for label, _ in _groups(self.trials)]

    def trial(self, label: TrialLabel | None) -> Capture:
        """The samples of one trial, as a single-trial capture."""
        for candidate, capture in self.split():
            if candidate == label:
                return capture
        raise UnknownNameError("trial", label, [str(x) for x in self.trial_labels])

    def split(self) -> list[tuple[TrialLabel | None, Capture]]:
        """``(label, single-trial capture)`` for every trial, in order of first appearance."""
        if self.trials is None:
            return [(None, self)]
        return [
            (
                label,
                Capture(
                    self.times[rows],
                    {name: values[rows] for name, values in self.markers.items()},
                    None,
                    {**self.source, "trial": label},
                ),
            )
            for label, rows in _groups(self.trials)
        ]
