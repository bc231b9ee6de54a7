"""Delimited text tables (CSV, TSV, whitespace): one row per frame, marker coordinates in columns.

The column mapping says which columns hold what: ``markers`` maps a marker name to its x, y, z columns, and
``time_column``, ``group_column`` (trial) and ``occluded_column`` name the others. Without ``markers``, every
triplet of columns whose names differ only by one letter x/y/z (``hand_x, hand_y, hand_z`` or ``indexXraw,
indexYraw, indexZraw``) is a marker, named by the text before that letter (``hand``, ``index``).

Missing values (``NaN``, ``NA``, ``nan``, ``null`` or an empty field) become NaN. Units are converted to SI.
"""

from __future__ import annotations

import csv
import os
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..exceptions import CaptureError, InvalidParameterError
from .capture import Capture, check_time_order, length_factor, read_lines, time_factor

MISSING = frozenset({"", "nan", "na", "null", "none", "-nan"})
DELIMITERS = {"tab": "\t", "comma": ",", "semicolon": ";", "space": None, "whitespace": None}


def read_table(
    path: str | os.PathLike[str],
    markers: Mapping[str, Sequence[str]] | None = None,
    *,
    time_column: str | None = None,
    time_unit: str = "s",
    length_unit: str = "m",
    group_column: str | None = None,
    occluded_column: str | None = None,
    delimiter: str | None = None,
    rate: float | None = None,
    drop_first_frames: int = 0,
) -> Capture:
    """Read a delimited table of marker positions.

    Args:
        path: the file (``.csv``, ``.tsv``, ``.txt``, ...).
        markers: marker name -> ``(x_column, y_column, z_column)``; ``None`` detects x/y/z column triplets.
        time_column: column of sample times; ``None``: the column named ``time`` (in any case) if there is
            one, else the frames numbered at ``rate``.
        time_unit: unit of ``time_column`` (``"s"`` or ``"ms"``).
        length_unit: unit of the marker columns (``"m"``, ``"cm"``, ``"mm"``).
        group_column: column of trial labels (each trial keeps its own clock); ``None``: one trial.
        occluded_column: column that is non-zero on frames where the markers were not seen (their values
            there are ignored: set to NaN).
        delimiter: a character, or ``"tab"``, ``"comma"``, ``"semicolon"``, ``"whitespace"``; ``None`` picks
            the one of tab, comma, semicolon found most often in the header line (whitespace if none).
        rate: sampling rate (Hz), used only when there is no time column.
        drop_first_frames: frames dropped at the start of every trial (stale frames some systems record).

    Raises:
        CaptureError: unreadable or empty file, missing columns (the message lists the columns found),
            non-numeric values, markers with no valid sample, time that does not increase within a trial.
        UnknownNameError: unknown unit.
    """
    path = Path(path)
    to_m, to_s = length_factor(length_unit), time_factor(time_unit)
    if int(drop_first_frames) < 0:
        raise InvalidParameterError(f"drop_first_frames must be ≥ 0, got {drop_first_frames!r}")
    header, rows, line_numbers, sep = _read_rows(path, delimiter)
    index = {name: k for k, name in enumerate(header)}
    if time_column is None:
        time_column = next((name for name in header if name.lower() == "time"), None)
        if time_column is None and rate is None:
            raise CaptureError(
                f"{path}: no column named 'time'; name the time column or give the frame rate. "
                f"Columns found: {_list(header)}"
            )

    mapping = dict(markers) if markers is not None else detect_markers(header)
    if not mapping:
        raise CaptureError(
            f"{path}: no marker columns found (looked for x/y/z column triplets); give a column mapping. "
            f"Columns found: {_list(header)}"
        )
    wanted: list[str] = []
    for name, columns in mapping.items():
        if isinstance(columns, str) or len(columns) != 3:
            raise CaptureError(f"marker {name!r} needs exactly 3 columns (x, y, z), got {columns!r}")
        wanted.extend(columns)
    for column in (time_column, group_column, occluded_column):
        if column is not None:
            wanted.append(column)
    missing = [c for c in dict.fromkeys(wanted) if c not in index]
    if missing:
        raise CaptureError(
            f"{path}: column{'s' if len(missing) > 1 else ''} {_list(missing)} not found; "
            f"columns found: {_list(header)}"
        )

    def numbers(column: str) -> np.ndarray:
        return _numeric(rows, index[column], column, line_numbers, path)

    if group_column is not None:
        trials = _labels([row[index[group_column]] for row in rows])
    else:
        trials = None
    if time_column is not None:
        times = numbers(time_column) * to_s
    elif rate is not None and np.isfinite(float(rate)) and float(rate) > 0.0:
        times = _frame_times(trials, len(rows), float(rate))
    else:
        raise InvalidParameterError(f"frame rate must be finite and > 0 Hz, got {rate!r}")
    positions = {
        name: np.column_stack([numbers(c) for c in columns]) * to_m for name, columns in mapping.items()
    }
    if occluded_column is not None:
        flags = numbers(occluded_column)
        hidden = np.isfinite(flags) & (flags != 0.0)
        for values in positions.values():
            values[hidden] = np.nan

    keep = _drop_leading(trials, len(rows), int(drop_first_frames))
    times, line_numbers = times[keep], [line_numbers[k] for k in np.flatnonzero(keep)]
    positions = {name: values[keep] for name, values in positions.items()}
    trials = None if trials is None else trials[keep]
    if times.size == 0:
        raise CaptureError(f"{path}: no data rows left after dropping {drop_first_frames} per trial")

    what = f"{path}: " + ("frame times" if time_column is None else f"time column {time_column!r}")
    check_time_order(times, trials, row_name=lambda i: f"line {line_numbers[i]}", what=what)
    for name, values in positions.items():
        if not np.any(np.all(np.isfinite(values), axis=1)):
            raise CaptureError(
                f"{path}: marker {name!r} (columns {_list(mapping[name])}) has no valid sample: "
                "every row is missing or occluded"
            )
    source: dict[str, Any] = {
        "path": str(path),
        "format": "table",
        "delimiter": "whitespace" if sep is None else sep,
        "time_column": time_column,
        "time_unit": time_unit,
        "length_unit": length_unit,
        "group_column": group_column,
        "occluded_column": occluded_column,
        "markers": {name: list(columns) for name, columns in mapping.items()},
        "drop_first_frames": int(drop_first_frames),
    }
    return Capture(times, positions, trials, source)


def detect_markers(header: Sequence[str]) -> dict[str, tuple[str, str, str]]:
    """Marker name -> (x, y, z) columns for every triplet of names differing only by one letter x/y/z."""
    names = set(header)
    found: dict[str, tuple[str, str, str]] = {}
    for column in header:
        for match in re.finditer("[xX]", column):
            k = match.start()
            y = column[:k] + ("Y" if column[k] == "X" else "y") + column[k + 1 :]
            z = column[:k] + ("Z" if column[k] == "X" else "z") + column[k + 1 :]
            if y in names and z in names:
                stem = column[:k].rstrip("_.- ") or column[k + 1 :].strip("_.- ") or "marker"
                name, n = stem, 2
                while name in found:
                    name, n = f"{stem}{n}", n + 1
                found[name] = (column, y, z)
                break
    return found


def _read_rows(path: Path, delimiter: str | None) -> tuple[list[str], list[list[str]], list[int], str | None]:
    lines = read_lines(path, "utf-8-sig", "capture file")
    numbered = [(k + 1, line) for k, line in enumerate(lines) if line.strip() and not line.startswith("#")]
    if not numbered:
        raise CaptureError(f"{path} is empty")
    sep = _delimiter(path, numbered[0][1], delimiter)
    if sep is None:
        parsed = [line.split() for _, line in numbered]
    else:
        # one record per line: a stray quote must not join lines into one record
        parsed = [next(csv.reader([line], delimiter=sep), []) for _, line in numbered]
    header = [name.strip() for name in parsed[0]]
    rows = parsed[1:]
    line_numbers = [n for n, _ in numbered[1:]]
    if not rows:
        raise CaptureError(f"{path} has a header line but no data rows")
    for n, row in zip(line_numbers, rows, strict=True):
        if len(row) != len(header):
            raise CaptureError(f"{path}, line {n}: {len(row)} fields, but the header has {len(header)}")
    return header, rows, line_numbers, sep


def _delimiter(path: Path, header: str, delimiter: str | None) -> str | None:
    if delimiter is not None:
        if delimiter in DELIMITERS:
            return DELIMITERS[delimiter]
        if len(delimiter) != 1:
            raise InvalidParameterError(
                f"delimiter must be one character or one of {', '.join(DELIMITERS)}; got {delimiter!r}"
            )
        return delimiter
    if path.suffix.lower() == ".tsv":
        return "\t"
    counts = {sep: header.count(sep) for sep in ("\t", ",", ";")}
    best = max(counts, key=lambda sep: counts[sep])
    return best if counts[best] else None


def _numeric(
    rows: list[list[str]], column: int, name: str, line_numbers: list[int], path: Path
) -> np.ndarray:
    values = np.empty(len(rows))
    for k, row in enumerate(rows):
        text = row[column].strip()
        if text.lower() in MISSING:
            values[k] = np.nan
            continue
        try:
            values[k] = float(text)
        except ValueError:
            raise CaptureError(
                f"{path}, line {line_numbers[k]}: column {name!r} holds {text!r}, not a number"
            ) from None
    return values


def _labels(texts: list[str]) -> np.ndarray:
    stripped = [t.strip() for t in texts]
    try:
        return np.array([int(t) for t in stripped])
    except ValueError:
        return np.array(stripped)


def _frame_times(trials: np.ndarray | None, count: int, rate: float) -> np.ndarray:
    if trials is None:
        return np.arange(count) / rate
    times = np.empty(count)
    for label in dict.fromkeys(trials.tolist()):
        rows = np.flatnonzero(trials == label)
        times[rows] = np.arange(rows.size) / rate
    return times


def _drop_leading(trials: np.ndarray | None, count: int, n: int) -> np.ndarray:
    keep = np.ones(count, dtype=bool)
    if n == 0:
        return keep
    if trials is None:
        keep[:n] = False
        return keep
    for label in dict.fromkeys(trials.tolist()):
        keep[np.flatnonzero(trials == label)[:n]] = False
    return keep


def _list(names: Sequence[str], limit: int = 40) -> str:
    shown = ", ".join(names[:limit])
    return shown + (f", ... ({len(names) - limit} more)" if len(names) > limit else "")
