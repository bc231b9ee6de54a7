"""Study specifications (TOML): who reaches (subjects), where (targets), how (task, tuning, rate).

A spec (see ``tasks/study_shelf.toml``)::

    name = "shelf"                 # required; also: title
    task = "position"              # or "pose" (the hand keeps its start orientation turned by heading_deg)
    frame = "right_hand"           # the driven frame; start_posture = "rest"
    rate_hz = 100.0                # control rate
    duration_s = 1.2               # or mean_speed_m_s (+ min_duration_s); settle_max_s = 1.0
    tuning = "tuning.toml"         # optional, relative to the spec; default: the shipped tasks/tuning.toml
    population = "ansur2"          # table of the percentile subjects (qpreach/data/anthropometry)

    [[subjects]]                   # a percentile of the population (stature and mass at that percentile) ...
    sex = "female"
    percentile = 5
    [[subjects]]                   # ... or explicit
    name = "tall"
    stature_m = 1.95
    mass_kg = 95.0

    [targets]
    reference = "seat"             # target coordinates relative to the seat surface below the mid-hip
                                   # point (a fixed workplace), or "world" (the subject's mid-hip point)
    heading_deg = 0.0              # pose tasks: hand heading about the vertical at every target
    points = { A = [0.40, -0.20, 0.50] }          # named points (m), and/or a grid:
    grid = { origin_m = [0.5, -0.6, 0.3], column_step_m = [0, 0.1, 0], row_step_m = [0, 0, 0.2],
             columns = 7, rows = 5 }              # targets r1c1 (at the origin) ... r5c7

The seat surface lies ``human23.seat_height(stature)`` below the mid-hip point (0.08 m at 1.741 m, scaled): a
shelf fixed in the workplace is at the same seat coordinates for every subject, at different world ones.
Every key is checked: unknown keys, missing ones, wrong types, a percentile out of [1, 99], empty targets, an
unknown frame or posture give a :class:`~qpreach.exceptions.TaskFileError` that names the file and the valid
choices.
"""

from __future__ import annotations

import os
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from ..exceptions import QPReachError, TaskFileError, format_choices
from ..experiment import Tuning, load_tuning, task_file
from ..robot import load_robot
from .population import SEXES, available_populations, percentile_subject

__all__ = ["ReachSettings", "StudySpec", "StudyTarget", "Subject", "load_spec", "shipped_studies"]

TASK_KINDS = ("position", "pose")
REFERENCES = ("seat", "world")
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")

_TOP_KEYS = {
    "name": str,
    "title": str,
    "task": str,
    "frame": str,
    "start_posture": str,
    "rate_hz": (int, float),
    "duration_s": (int, float),
    "mean_speed_m_s": (int, float),
    "min_duration_s": (int, float),
    "settle_max_s": (int, float),
    "tuning": str,
    "population": str,
    "subjects": list,
    "targets": dict,
}
_SUBJECT_KEYS = {
    "name": str,
    "sex": str,
    "percentile": (int, float),
    "stature_m": (int, float),
    "mass_kg": (int, float),
}
_TARGET_KEYS = {"reference": str, "heading_deg": (int, float), "points": dict, "grid": dict}
_GRID_KEYS = {"origin_m": list, "column_step_m": list, "row_step_m": list, "columns": int, "rows": int}


class Subject(NamedTuple):
    """A subject: stature (m) and body mass (kg); ``sex``/``percentile`` when taken from a population table."""

    name: str
    stature: float
    mass: float
    sex: str | None = None
    percentile: int | None = None
    population: str | None = None


class StudyTarget(NamedTuple):
    """A target: ``position`` (m) in the spec's ``reference`` frame; grid targets know their row and column
    (from 1) and their coordinates ``u``, ``v`` (m) along the grid's column and row steps."""

    name: str
    position: tuple[float, float, float]
    reference: str
    row: int | None = None
    column: int | None = None
    u: float | None = None
    v: float | None = None

    def world(self, subject: Subject) -> np.ndarray:
        """World position (m) of the target for ``subject`` (seat coordinates move with the subject's hips)."""
        position = np.array(self.position, dtype=float)
        if self.reference == "seat":
            from ..robots import human23

            position[2] += human23.seat_height(subject.stature)
        return position


class ReachSettings(NamedTuple):
    """How every reach of a study is driven: task kind and frame, start posture, control rate (Hz), duration
    (s) or mean speed (m/s) with its minimum duration (s), longest settling (s), heading (rad, pose tasks)."""

    task: str
    frame: str
    start_posture: str
    rate: float
    duration: float | None
    mean_speed: float | None
    min_duration: float
    settle_max: float
    heading: float


@dataclass(frozen=True)
class StudySpec:
    """A parsed study spec (see the module documentation for the file format)."""

    name: str
    title: str
    path: str
    reach: ReachSettings
    tuning: Tuning
    tuning_path: str
    population: str
    subjects: tuple[Subject, ...]
    targets: tuple[StudyTarget, ...]

    def as_dict(self) -> dict[str, Any]:
        """Plain data (JSON-ready) describing the spec."""
        return {
            "name": self.name,
            "title": self.title,
            "path": self.path,
            "reach": self.reach._asdict(),
            "tuning": self.tuning.as_dict(),
            "tuning_path": self.tuning_path,
            "population": self.population,
            "subjects": [s._asdict() for s in self.subjects],
            "targets": [t._asdict() for t in self.targets],
        }


def _check_keys(table: dict[str, Any], allowed: dict[str, Any], where: str) -> None:
    unknown = sorted(set(table) - set(allowed))
    if unknown:
        raise TaskFileError(
            f"{where}: unknown key{'s' if len(unknown) > 1 else ''} {', '.join(map(repr, unknown))}; "
            f"valid keys: {format_choices(allowed)}"
        )
    for key, kind in allowed.items():
        if key in table:
            value = table[key]
            numeric = kind in (int, (int, float))
            if not isinstance(value, kind) or (numeric and isinstance(value, bool)):
                name = "a number" if kind == (int, float) else f"a {getattr(kind, '__name__', kind)}"
                if kind is int:
                    name = "a whole number"
                raise TaskFileError(f"{where}: {key!r} must be {name}, got {value!r}")


def _positive(value: float, key: str, where: str) -> float:
    if not (np.isfinite(value) and value > 0):
        raise TaskFileError(f"{where}: {key!r} must be a finite number > 0, got {value!r}")
    return float(value)


def _vector(value: Any, key: str, where: str) -> tuple[float, float, float]:
    ok = isinstance(value, list) and len(value) == 3
    ok = ok and all(isinstance(v, int | float) and not isinstance(v, bool) and np.isfinite(v) for v in value)
    if not ok:
        raise TaskFileError(f"{where}: {key!r} must be 3 finite numbers (m), got {value!r}")
    return (float(value[0]), float(value[1]), float(value[2]))


def _name(value: str, what: str, where: str) -> str:
    if not _NAME.match(value):
        raise TaskFileError(
            f"{where}: {what} name {value!r} must start with a letter or digit and hold only letters, digits, "
            "'_', '.', '-'"
        )
    return value


def _subject(entry: Any, k: int, population: str, where: str) -> Subject:
    at = f"{where}: subjects[{k}]"
    if not isinstance(entry, dict):
        raise TaskFileError(f"{at} must be a table, got {entry!r}")
    _check_keys(entry, _SUBJECT_KEYS, at)
    explicit = {"stature_m", "mass_kg"} & set(entry)
    try:
        if "percentile" in entry:
            if explicit:
                raise TaskFileError(f"{at}: give a percentile or stature_m and mass_kg, not both")
            if "sex" not in entry:
                raise TaskFileError(f"{at}: a percentile subject needs 'sex' ({', '.join(SEXES)})")
            person = percentile_subject(population, entry["sex"], entry["percentile"])
            default = f"{person.sex}_p{person.percentile:02d}"
            subject = Subject(default, person.stature, person.mass, person.sex, person.percentile, population)
        elif explicit == {"stature_m", "mass_kg"}:
            sex = entry.get("sex")
            if sex is not None and sex not in SEXES:
                raise TaskFileError(f"{at}: sex {sex!r} is not one of {', '.join(SEXES)}")
            from ..robots import human23

            checked = human23.subject_parameters(stature=entry["stature_m"], mass=entry["mass_kg"])
            default = f"s{checked['stature']:g}m_{checked['mass']:g}kg"
            subject = Subject(default, checked["stature"], checked["mass"], sex)
        else:
            raise TaskFileError(f"{at}: give sex and percentile, or stature_m and mass_kg")
    except TaskFileError as exc:
        if str(exc).startswith(where):
            raise
        raise TaskFileError(f"{at}: {exc}") from None
    except QPReachError as exc:
        raise TaskFileError(f"{at}: {exc}") from None
    return subject._replace(name=_name(entry.get("name", subject.name), "subject", at))


def _targets(table: dict[str, Any], where: str) -> tuple[list[StudyTarget], float]:
    at = f"{where}: [targets]"
    _check_keys(table, _TARGET_KEYS, at)
    reference = table.get("reference", "seat")
    if reference not in REFERENCES:
        raise TaskFileError(f"{at}: reference {reference!r} is not one of {', '.join(REFERENCES)}")
    targets = []
    for name, value in table.get("points", {}).items():
        position = _vector(value, f"points.{name}", at)
        targets.append(StudyTarget(_name(name, "target", at), position, reference))
    if "grid" in table:
        grid = table["grid"]
        _check_keys(grid, _GRID_KEYS, f"{at} grid")
        for key in _GRID_KEYS:
            if key not in grid:
                raise TaskFileError(f"{at} grid: missing key {key!r}")
        origin, du, dv = (np.array(_vector(grid[k], k, f"{at} grid")) for k in list(_GRID_KEYS)[:3])
        for key in ("columns", "rows"):
            if grid[key] < 1:
                raise TaskFileError(f"{at} grid: {key!r} must be at least 1, got {grid[key]}")
        for row in range(grid["rows"]):
            for column in range(grid["columns"]):
                position = origin + column * du + row * dv
                targets.append(
                    StudyTarget(
                        f"r{row + 1}c{column + 1}",
                        (float(position[0]), float(position[1]), float(position[2])),
                        reference,
                        row + 1,
                        column + 1,
                        float(column * np.linalg.norm(du)),
                        float(row * np.linalg.norm(dv)),
                    )
                )
    if not targets:
        raise TaskFileError(f"{at}: the target list is empty; give points = {{ NAME = [x, y, z] }} or a grid")
    names = [t.name for t in targets]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise TaskFileError(f"{at}: target names repeated: {', '.join(repeated)}")
    heading = float(np.radians(table.get("heading_deg", 0.0)))
    return targets, heading


def shipped_studies() -> list[str]:
    """Names of the study specs shipped in ``tasks/`` (``study_shelf``)."""
    folder = task_file()
    return sorted(p.stem for p in folder.glob("study_*.toml"))


def load_spec(path: str | os.PathLike[str]) -> StudySpec:
    """Parse and check a study spec (TOML): a path, or the name of a shipped spec (:func:`shipped_studies`).

    Raises :class:`~qpreach.exceptions.TaskFileError` on bad input.
    """
    path = Path(path)
    if not path.exists() and str(path) in shipped_studies():
        path = task_file(f"{path}.toml")
    where = str(path)
    try:
        with open(path, "rb") as handle:
            data = tomllib.load(handle)
    except FileNotFoundError:
        raise TaskFileError(
            f"study spec not found: {path} (shipped studies: {format_choices(shipped_studies())})"
        ) from None
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise TaskFileError(f"cannot read study spec {path}: {exc}") from None
    _check_keys(data, _TOP_KEYS, where)
    for key in ("name", "subjects", "targets"):
        if key not in data:
            raise TaskFileError(f"{where}: missing key {key!r}")
    task = data.get("task", "position")
    if task not in TASK_KINDS:
        raise TaskFileError(f"{where}: task {task!r} is not one of {', '.join(TASK_KINDS)}")
    if ("duration_s" in data) == ("mean_speed_m_s" in data):
        raise TaskFileError(f"{where}: give exactly one of duration_s and mean_speed_m_s")
    population = data.get("population", "ansur2")
    if population not in available_populations():
        raise TaskFileError(
            f"{where}: unknown population {population!r}; valid populations: "
            f"{format_choices(available_populations())}"
        )
    if not data["subjects"]:
        raise TaskFileError(f"{where}: the subject list is empty")
    subjects = [_subject(entry, k, population, where) for k, entry in enumerate(data["subjects"])]
    names = [s.name for s in subjects]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise TaskFileError(f"{where}: subject names repeated: {', '.join(repeated)} (give each a name)")
    targets, heading = _targets(data["targets"], where)

    tuning_path = path.parent / data["tuning"] if "tuning" in data else None
    try:
        tuning = load_tuning(tuning_path)
    except TaskFileError as exc:
        raise TaskFileError(f"{where}: tuning: {exc}") from None
    frame, posture = data.get("frame", "right_hand"), data.get("start_posture", "rest")
    reference = load_robot("human23")
    try:
        reference.frame_id(frame)
        reference.posture(posture)
    except QPReachError as exc:
        raise TaskFileError(f"{where}: {exc}") from None
    duration = data.get("duration_s")
    speed = data.get("mean_speed_m_s")
    return StudySpec(
        name=_name(data["name"], "study", where),
        title=data.get("title", ""),
        path=str(path),
        reach=ReachSettings(
            task=task,
            frame=frame,
            start_posture=posture,
            rate=_positive(data.get("rate_hz", 100.0), "rate_hz", where),
            duration=None if duration is None else _positive(duration, "duration_s", where),
            mean_speed=None if speed is None else _positive(speed, "mean_speed_m_s", where),
            min_duration=_positive(data.get("min_duration_s", 0.5), "min_duration_s", where),
            settle_max=_positive(data.get("settle_max_s", 1.0), "settle_max_s", where),
            heading=heading,
        ),
        tuning=tuning,
        tuning_path="" if tuning_path is None else str(tuning_path),
        population=population,
        subjects=tuple(subjects),
        targets=tuple(targets),
    )
