"""What the viewer shows of one motion: its hand trajectory, movements and their metrics, read once.

A :class:`Track` is a :class:`~qpreach.motion.Motion` prepared for display: the hand frame (the one asked
for, else the first frame task of the IK that produced it, else the robot's end effector, else the first
captured marker), its positions (m, world) at every sample, its orientations when the task drives them (a
position-only task has no orientation to measure: no ``dr_max``, no rotation boxes, no angular speed), its
hand speed (m/s) and angular speed (rad/s), and one :class:`MovementView` per movement with the metrics of
:mod:`qpreach.metrics` — linearity index, ``dr_max`` and the smoothness measures (dimensionless jerk, SPARC,
largest 10 ms speed change) — measured as ``qpreach reproduce`` and ``qpreach analyze`` measure them: a
simulated movement over its samples ``start … settle`` (:func:`qpreach.experiment.movement_result`), a
captured one as its capture's analysis did. It also holds what the motion records beyond its samples: the
paper's name of a movement (``meta["paper_movements"]``, e.g. ``{"C→E": "3.1"}``), the hand-over instants
(``meta["handovers"]``), the obstacles (``meta["obstacles"]``) and the pairs within detection distance per step
(``meta["collision"]``, :mod:`.contacts`). :func:`load_tracks` reads files or takes motions and collects,
instead of raising, the reason each unreadable one was left out, so that the viewer can report it and keep
serving.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from ..exceptions import MotionFileError, QPReachError, UnknownFrameError, one_line
from ..experiment import movement_result
from ..metrics import MIN_CHORD, movement_metrics, speed_profile
from ..motion import Motion
from ..robot import Robot
from .contacts import CollisionRecord, collision_record

#: Motions may be given as files (``.npz`` written by :meth:`Motion.save`) or as loaded motions.
Source = str | os.PathLike[str] | Motion
#: Extensions of the capture formats :mod:`qpreach.capture` reads: shown with ``--capture``, not as motions.
CAPTURE_EXTENSIONS = {
    ".csv": "CSV table",
    ".tsv": "TSV table",
    ".txt": "text table",
    ".trc": "TRC marker file",
    ".c3d": "C3D file",
}


@dataclass
class MovementView:
    """One movement of a track: sample indices, times (s), goal and metrics of its moving part.

    The moving part runs from ``start`` to ``stop`` (inclusive); the window shown in the plots runs on to
    ``settle``. ``chord`` holds the start position and the goal position of the hand (m, world): the goal of
    the reach when the motion records one for the hand frame, else the position at ``stop``.
    ``linearity_index`` (%), ``dr_max`` (``√2`` rad), ``dimensionless_jerk``, ``sparc`` and
    ``max_speed_change`` (fraction of the peak speed) are those of :func:`qpreach.metrics.movement_metrics`
    (see the module docstring for the samples measured), ``None`` where they are undefined (a chord under
    1 cm, no orientation, too few samples). ``paper`` is the name the paper gives the movement (``"3.1"``), if
    any. ``rotation_angle`` (rad) is the hand's rotation from ``start`` to ``stop`` (the angular-speed
    reference's amplitude).
    """

    label: str
    start: int
    stop: int
    settle: int
    t_start: float
    t_stop: float
    t_settle: float
    chord: np.ndarray
    goal: np.ndarray | None
    linearity_index: float | None
    dr_max: float | None
    rotation_angle: float | None
    final_position_error: float | None = None
    final_orientation_error: float | None = None
    reached: bool = True
    approach: bool = False
    dimensionless_jerk: float | None = None
    sparc: float | None = None
    max_speed_change: float | None = None
    paper: str | None = None
    notes: list[str] = field(default_factory=list)

    @property
    def duration(self) -> float:
        """Duration (s) of the moving part."""
        return self.t_stop - self.t_start

    @property
    def chord_length(self) -> float:
        """Distance (m) from the start position to the goal."""
        return float(np.linalg.norm(self.chord[1] - self.chord[0]))


@dataclass
class Track:
    """A motion prepared for display (see the module docstring).

    Attributes:
        name: short name shown in the page (the file stem).
        source: the file it was read from, or ``"<motion k>"``.
        motion: the motion itself.
        robot: its robot, ``None`` for captured markers without a model.
        frame: the hand frame (or marker) whose path is drawn and measured.
        has_orientation: whether the hand's orientation is measured: a robot frame whose task has
            orientation rows (or a motion that records no task); not a marker, not a position-only task.
        positions: ``(T, 3)`` hand positions (m, world).
        rotations: ``(T, 3, 3)`` hand orientations (world), ``None`` when not measured.
        speed: ``(T,)`` hand speed (m/s), central differences.
        angular_speed: ``(T,)`` norm of the hand's angular velocity (rad/s), ``None`` for markers.
        movements: one view per movement (the whole motion when the file records none).
        threshold: the σ filter threshold ε of the IK (``meta["ik"]["filter"]["threshold"]``), if any.
        handovers: times (s, the motion's clock) of the steps at which the filter handed a held direction
            back to the re-planned reach (``meta["handovers"]``, recorded per movement from its start).
        obstacles: the obstacles the motion avoided (``meta["obstacles"]``, :meth:`qpreach.Obstacle.as_dict`).
        collision: the pairs within detection distance at each step (``meta["collision"]``), if recorded.
    """

    name: str
    source: str
    motion: Motion
    robot: Robot | None
    frame: str
    has_orientation: bool
    positions: np.ndarray
    rotations: np.ndarray | None
    speed: np.ndarray
    angular_speed: np.ndarray | None
    movements: list[MovementView]
    threshold: float | None
    captured: bool = False
    notes: list[str] = field(default_factory=list)
    handovers: np.ndarray = field(default_factory=lambda: np.zeros(0))
    obstacles: list[dict[str, Any]] = field(default_factory=list)
    collision: CollisionRecord | None = None

    def __post_init__(self) -> None:
        self._starts = np.array([m.start for m in self.movements])

    @property
    def t(self) -> np.ndarray:
        """Sample times ``(T,)`` (s)."""
        return self.motion.t

    @property
    def paper_movements(self) -> list[int]:
        """Indices in :attr:`movements` of the movements the paper names (its 3.1, 3.2, ...)."""
        return [m for m, view in enumerate(self.movements) if view.paper is not None]

    def movement_index(self, sample: int) -> int:
        """Index in :attr:`movements` of the movement shown at ``sample``: the last one started by then."""
        return max(int(np.searchsorted(self._starts, sample, side="right")) - 1, 0)


def load_tracks(
    sources: Source | Iterable[Source], frame: str | None = None
) -> tuple[list[Track], list[str]]:
    """Tracks of the readable ``sources`` and one message per source that could not be read or measured.

    A message names the file and the reason (:class:`~qpreach.exceptions.MotionFileError` for a missing or
    corrupt file, a capture file given as a motion, a robot that cannot be rebuilt, ...); nothing is raised
    for a bad source. ``frame`` names the hand frame (or marker) to draw; a motion that has no such frame
    shows its default one, with a message.
    """
    if isinstance(sources, str | os.PathLike | Motion):
        sources = [sources]
    tracks: list[Track] = []
    errors: list[str] = []
    for k, source in enumerate(sources):
        label = f"<motion {k}>" if isinstance(source, Motion) else os.fspath(source)
        try:
            motion = source if isinstance(source, Motion) else _load_motion(Path(label))
            name = Path(label).stem if not isinstance(source, Motion) else _motion_name(motion, k)
            track = make_track(motion, name=name, source=label, frame=frame)
            tracks.append(track)
            errors.extend(one_line(f"{label}: {note}") for note in track.notes)
        except QPReachError as exc:
            errors.append(one_line(f"{label}: {exc}"))
        except (OSError, ValueError, RuntimeError, KeyError, TypeError) as exc:  # inconsistent contents
            errors.append(one_line(f"{label}: cannot be shown ({type(exc).__name__}: {exc})"))
    number_repeated_names(tracks)
    return tracks, errors


def number_repeated_names(tracks: list[Track]) -> None:
    """Rename repeated track names ``name (2)``, ``name (3)``, ...: the page tells tracks apart by name."""
    seen: dict[str, int] = {}
    for track in tracks:
        seen[track.name] = seen.get(track.name, 0) + 1
        if seen[track.name] > 1:
            track.name = f"{track.name} ({seen[track.name]})"


def _load_motion(path: Path) -> Motion:
    """:meth:`Motion.load`, after telling a capture file (read with ``--capture``) from a motion file."""
    kind = CAPTURE_EXTENSIONS.get(path.suffix.lower())
    if kind is not None:
        raise MotionFileError(
            f"is a {kind}, not a qpreach motion: the viewer reads motion files (.npz written by qpreach) and "
            f"shows captured markers beside them with --capture {path}"
        )
    return Motion.load(path)


def _motion_name(motion: Motion, k: int) -> str:
    file = motion.meta.get("file")
    return Path(file).stem if file else f"motion {k}"


def make_track(
    motion: Motion,
    name: str,
    source: str = "",
    frame: str | None = None,
    speed: np.ndarray | None = None,
    measured: list[dict[str, Any] | None] | None = None,
) -> Track:
    """Prepare ``motion`` for display (hand frame, trajectories, movements and metrics).

    ``frame`` (a frame of the robot, or a marker) overrides the default hand frame; if the motion has no such
    frame, the default is shown and :attr:`Track.notes` says why. ``speed`` (m/s, one per sample) replaces
    the central differences of the hand path (a capture's, differentiated where its gaps were conditioned).
    ``measured`` gives, per movement record, the metrics measured elsewhere (a capture's analysis, the
    dictionaries of :func:`qpreach.metrics.movement_metrics`); otherwise the track measures them.
    """
    if motion.t.size < 2:
        raise _error(source or name, f"has {motion.t.size} sample(s); the viewer needs at least 2")
    robot = motion.load_robot() if motion.robot is not None else None
    notes = []
    if (
        frame is not None
        and frame not in motion.markers
        and (robot is None or not robot.model.existFrame(frame))
    ):
        choices = list(motion.markers) + ([] if robot is None else robot.frames)
        notes.append(f"{UnknownFrameError(frame, choices)}; showing the default frame")
        frame = None
    frame, has_orientation = _hand_frame(motion, robot, frame)
    positions = np.asarray(motion.positions(frame), dtype=float)
    rotations = np.asarray(motion.rotations(frame), dtype=float) if has_orientation else None
    threshold = motion.meta.get("ik", {}).get("filter", {}).get("threshold")
    movements = _movements(motion, frame, positions, rotations, measured)
    return Track(
        name=name,
        source=source or name,
        motion=motion,
        robot=robot,
        frame=frame,
        has_orientation=has_orientation,
        positions=positions,
        rotations=rotations,
        speed=speed_profile(motion.t, positions) if speed is None else np.asarray(speed, dtype=float),
        angular_speed=None if rotations is None else angular_speed(motion.t, rotations),
        movements=movements,
        threshold=None if threshold is None else float(threshold),
        captured=robot is None,
        notes=notes,
        handovers=handover_times(motion),
        obstacles=list(motion.meta.get("obstacles", [])),
        collision=collision_record(motion.meta.get("collision"), motion.t.size - 1),
    )


def _error(source: str, message: str) -> MotionFileError:
    return MotionFileError(f"{source} {message}")


def _hand_frame(motion: Motion, robot: Robot | None, frame: str | None = None) -> tuple[str, bool]:
    """The frame to draw and whether its orientation is measured.

    The frame asked for, else the first frame task of the IK, else a target frame, else the end effector;
    for captured data the asked marker, else the first one named like a hand, else the first.
    """
    if robot is None or (frame is not None and frame in motion.markers):
        if not motion.markers:
            raise _error(str(motion.meta.get("file", "motion")), "has neither a robot nor markers")
        return (frame if frame is not None else hand_marker(list(motion.markers))), False
    tasks = [t for t in motion.meta.get("ik", {}).get("tasks", []) if t.get("type") == "frame"]
    candidates = [frame] + [t["frame"] for t in tasks] + list(motion.targets) + [robot.end_effector]
    chosen = next((f for f in candidates if f and robot.model.existFrame(f)), robot.frames[-1])
    return chosen, task_orientation(motion, chosen)


def hand_marker(names: list[str]) -> str:
    """The first of ``names`` that names a hand (hand, wrist, index, finger), else the first."""
    hands = [n for n in names if any(word in n.lower() for word in ("hand", "wrist", "index", "finger"))]
    return (hands or names)[0]


def task_orientation(motion: Motion, frame: str) -> bool:
    """Whether ``frame``'s orientation is a task quantity of ``motion``: a frame task on it with orientation
    rows (a non-zero orientation cost), or no frame task on it recorded at all (nothing says it is not)."""
    tasks = [
        t
        for t in motion.meta.get("ik", {}).get("tasks", [])
        if t.get("type") == "frame" and t.get("frame") == frame
    ]
    if not tasks:
        return True
    return any(np.max(np.atleast_1d(t.get("orientation_cost", 0.0))) > 0.0 for t in tasks)


def angular_speed(times: np.ndarray, rotations: np.ndarray) -> np.ndarray:
    """Norm (rad/s) of the angular velocity of ``rotations`` (T, 3, 3) sampled at ``times`` (T,) (s).

    Central differences on SO(3), as :func:`qpreach.metrics.speed_profile` does in R³:
    ``‖log3(R_{k+1} R_{k−1}ᵀ)‖ / (t_{k+1} − t_{k−1})`` inside, one-sided at both ends.
    """
    t = np.asarray(times, dtype=float)
    n = t.size
    lo = np.clip(np.arange(n) - 1, 0, n - 1)
    hi = np.clip(np.arange(n) + 1, 0, n - 1)
    angles = np.array(
        [np.linalg.norm(pin.log3(rotations[b] @ rotations[a].T)) for a, b in zip(lo, hi, strict=True)]
    )
    return angles / (t[hi] - t[lo])


def handover_times(motion: Motion) -> np.ndarray:
    """Times (s, the motion's clock) of its hand-overs: ``meta["handovers"]`` records each as the movement's
    label and the time since that movement's start; the records come in the order of the movements."""
    movements = motion.movements
    times, m = [], 0
    for record in motion.meta.get("handovers", []) or []:
        while m < len(movements) and movements[m].label != record.get("movement"):
            m += 1
        if m == len(movements):  # a record that names no movement (left from an interrupted reach)
            break
        start = min(max(int(movements[m].start), 0), motion.t.size - 1)
        times.append(float(motion.t[start]) + float(record.get("time", 0.0)))
    return np.array(times)


def _movements(
    motion: Motion,
    frame: str,
    positions: np.ndarray,
    rotations: np.ndarray | None,
    measured: list[dict[str, Any] | None] | None,
) -> list[MovementView]:
    t = motion.t
    last = t.size - 1
    records: list[Any] = motion.movements or [None]
    paper = dict(motion.meta.get("paper_movements", {}) or {})
    views = []
    for k, record in enumerate(records):
        if record is None:  # a motion without movement records is shown as one movement
            label, start, stop, settle, goals = "whole motion", 0, last, last, {}
        else:
            label, goals = record.label, record.goals
            if getattr(record, "approach", False):
                label += " (approach)"
            start, stop, settle = (
                min(max(int(i), 0), last) for i in (record.start, record.stop, record.settle)
            )
        goal = np.asarray(goals[frame], dtype=float) if frame in goals else None
        end = goal[:3, 3] if goal is not None else positions[stop]
        settle = max(settle, stop)
        view = MovementView(
            label=label,
            start=start,
            stop=stop,
            settle=settle,
            t_start=float(t[start]),
            t_stop=float(t[stop]),
            t_settle=float(t[settle]),
            chord=np.stack([positions[start], end]),
            goal=goal,
            linearity_index=None,
            dr_max=None,
            rotation_angle=None,
            paper=None if record is None else paper.get(record.label),
        )
        if record is not None:
            view.final_position_error = record.final_position_error
            view.final_orientation_error = record.final_orientation_error
            view.reached = record.reached
            view.approach = record.approach
        if measured is not None:
            values = measured[k]
        elif record is not None and motion.robot is not None:  # as `qpreach reproduce` and `analyze` do
            values = movement_result(motion, record, frame, rotations is not None)
        else:
            window = slice(start, settle + 1)
            values = movement_metrics(t[window], positions[window], _part(rotations, window))
        _adopt(view, values or {})
        if rotations is not None and stop > start:
            view.rotation_angle = float(np.linalg.norm(pin.log3(rotations[stop] @ rotations[start].T)))
        views.append(view)
    return views


def _part(values: np.ndarray | None, window: slice) -> np.ndarray | None:
    return None if values is None else values[window]


def _adopt(view: MovementView, values: dict[str, Any]) -> None:
    """Take the metrics of ``values`` (a :func:`~qpreach.metrics.movement_metrics` dictionary); say why the
    linearity index is undefined when it is."""
    for key in ("linearity_index", "dr_max", "dimensionless_jerk", "sparc", "max_speed_change"):
        value = values.get(key)
        setattr(view, key, None if value is None else float(value))
    if view.linearity_index is None:
        view.notes.append(f"LI undefined: a chord under {MIN_CHORD * 100:g} cm, or a movement not measured")
